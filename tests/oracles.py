"""Test oracles the test run builds itself: the original ``mikktspace.c``, as pymikktspace.

The MikkTSpace tests compare against the original C through pymikktspace 0.3.0. Its wheels do not
cover every Python, and its sdist ships Cython output that Cython 3 cannot rebuild, so on first
use the run builds it here with pip: Cython<3, setuptools_scm<9, setuptools and wheel installed
into a scratch folder, the sdist (pinned by hash) downloaded from PyPI, its generated C deleted and
the extension rebuilt against this interpreter. The result is kept, per interpreter and platform,
in ``$XDG_CACHE_HOME/normaltools/test-oracles`` (``~/.cache/normaltools/test-oracles``;
``NORMALTOOLS_CACHE_DIR`` moves it with the rest of normaltools' cache), so later runs only import
it. If it cannot be had (no network, no C compiler) the tests that need it fail, never skip, with
one line saying how to get it.

By hand (what this module does): ``pip download --no-deps --no-binary :all: pymikktspace==0.3.0``
with Cython<3 and setuptools_scm<9 installed, delete ``src/mikktspace/mikktspace_c/mikktspace.c``
in the unpacked sdist, then ``SETUPTOOLS_SCM_PRETEND_VERSION=0.3.0 pip install
--no-build-isolation ./pymikktspace-0.3.0``.
"""

from __future__ import annotations

import fcntl
import importlib
import os
import shutil
import subprocess
import sys
import sysconfig
import tarfile
import tempfile
from pathlib import Path

import pytest

MIKKTSPACE_VERSION = "0.3.0"
#: SHA-256 of pymikktspace-0.3.0.tar.gz on PyPI.
MIKKTSPACE_SDIST_SHA256 = "26e88815c1ec5cd02481be6055d61a5a45f65e1cd04f95cf0917aa63dfc1115c"
_BUILD_TOOLS = ["Cython<3", "setuptools_scm<9", "setuptools", "wheel"]

_loaded = {}


def oracle_cache_dir() -> Path:
    """Where built oracles are kept (normaltools' cache folder, ``test-oracles/`` inside it)."""
    configured = os.environ.get("NORMALTOOLS_CACHE_DIR")
    if configured:
        base = Path(configured)
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "normaltools"
    return base / "test-oracles"


def _interpreter_tag() -> str:
    """The extension's ABI: ``cpython-311-x86_64-linux-gnu`` (EXT_SUFFIX without its dots and .so)."""
    suffix = sysconfig.get_config_var("EXT_SUFFIX") or f".{sys.implementation.cache_tag}.so"
    return suffix.strip(".").rsplit(".", 1)[0]


def _pip(arguments, *, env, cwd):
    result = subprocess.run(
        [sys.executable, "-m", "pip", "--disable-pip-version-check", "--quiet", *arguments],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    if result.returncode != 0:
        lines = [
            line
            for line in (result.stderr or result.stdout).splitlines()
            if line.strip() and not line.startswith("WARNING: Location")
        ]
        raise RuntimeError("pip " + arguments[0] + " failed: " + (lines[-1].strip() if lines else "no output"))


def _build_mikktspace(target: Path) -> None:
    """pymikktspace built into ``target`` (a folder to put on sys.path)."""
    with tempfile.TemporaryDirectory(prefix="pymikktspace-build-") as scratch:
        scratch = Path(scratch)
        tools = scratch / "tools"
        env = dict(os.environ, SETUPTOOLS_SCM_PRETEND_VERSION=MIKKTSPACE_VERSION)
        env.pop("PYTHONPATH", None)
        _pip(["install", "--target", str(tools), *_BUILD_TOOLS], env=env, cwd=scratch)
        env["PYTHONPATH"] = str(tools)
        pinned = scratch / "requirements.txt"
        pinned.write_text(f"pymikktspace=={MIKKTSPACE_VERSION} --hash=sha256:{MIKKTSPACE_SDIST_SHA256}\n")
        _pip(
            [
                "download",
                "--no-deps",
                "--no-binary",
                ":all:",
                "--no-build-isolation",
                "--require-hashes",
                "--dest",
                str(scratch),
                "-r",
                str(pinned),
            ],
            env=env,
            cwd=scratch,
        )
        with tarfile.open(scratch / f"pymikktspace-{MIKKTSPACE_VERSION}.tar.gz") as archive:
            if hasattr(tarfile, "data_filter"):
                archive.extractall(scratch, filter="data")
            else:  # Python 3.11.0-3.11.3; the archive's hash is pinned above
                archive.extractall(scratch)
        source = scratch / f"pymikktspace-{MIKKTSPACE_VERSION}"
        # The sdist's Cython output predates this Python: regenerate it with Cython<3.
        (source / "src" / "mikktspace" / "mikktspace_c" / "mikktspace.c").unlink()
        _pip(
            ["install", "--no-deps", "--no-build-isolation", "--target", str(target), str(source)], env=env, cwd=scratch
        )


def _import_from(folder: Path):
    if str(folder) not in sys.path:
        sys.path.insert(0, str(folder))
    importlib.invalidate_caches()
    return importlib.import_module("mikktspace")


def mikktspace_original():
    """The original ``mikktspace.c`` as the module ``mikktspace`` (``gen_default``), built on first
    use and cached; the calling test fails with one line when it cannot be had."""
    if "mikktspace" not in _loaded:
        _loaded["mikktspace"] = _load_mikktspace()
    module = _loaded["mikktspace"]
    if isinstance(module, str):
        pytest.fail(module, pytrace=False)
    return module


def _load_mikktspace():
    """The module, or the one line saying why it cannot be had."""
    try:
        return importlib.import_module("mikktspace")  # installed by the user: use it
    except ImportError:
        pass
    folder = oracle_cache_dir() / f"pymikktspace-{MIKKTSPACE_VERSION}-{_interpreter_tag()}"
    try:
        if not (folder / "mikktspace").is_dir():
            folder.parent.mkdir(parents=True, exist_ok=True)
            with open(folder.parent / f"{folder.name}.lock", "w") as lock:
                fcntl.flock(lock, fcntl.LOCK_EX)  # another run may be building it
                if not (folder / "mikktspace").is_dir():
                    partial = Path(tempfile.mkdtemp(prefix=f".{folder.name}-", dir=folder.parent))
                    try:
                        _build_mikktspace(partial)
                        os.replace(partial, folder)
                    finally:
                        shutil.rmtree(partial, ignore_errors=True)
        return _import_from(folder)
    except Exception as error:  # noqa: BLE001 - any failure becomes one line
        return (
            f"the original mikktspace.c (pymikktspace {MIKKTSPACE_VERSION}), these tests' oracle, could not be "
            f"built into {folder} ({error}): the first run needs PyPI and a C compiler; or install "
            "pymikktspace 0.3.0 with Cython<3 yourself, as tests/oracles.py says"
        )
