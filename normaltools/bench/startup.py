"""Start-up: what a short command costs beyond its work, warm and cold.

Two commands users run on small files, ``normaltools height2normal`` of the brick sample (256²,
16-bit) and ``normaltools convert`` of a 512² normal map to BC5 DDS, each timed three ways in the
same interleaved rounds:

- **the process**: the command as a new process, warm (a first, untimed run filled PoCL's or
  pyopencl's binary cache and the runtime's verdict cache);
- **its compute**: the same command line run through ``cli.main.main`` inside this process,
  where every import, the device, its context and the built programs are already there: what
  is left is reading, computing and writing;
- the process's **start-up** = process minus compute (medians), the figure the target speaks
  of (≤ 0.3 s).

Beside them: ``python -c pass`` and ``python -c "import numpy, pyopencl, OpenImageIO"`` as
processes (what any Python tool with these libraries pays), ``nvcompress -bc5 -normal`` where it
is installed, and one **cold** run of each command with empty caches (a fresh
``XDG_CACHE_HOME``: every program it needs proven in a child and built, as after installing).

The children run with ``PYTHONDONTWRITEBYTECODE`` removed from their environment: an installed
package has its bytecode compiled at install time, and a checkout that may not write it would be
timed recompiling every module.

The same ``convert`` of a large map (``large``², default 4096, 1024 with --quick) as a process
against ``nvcompress -bc5 -normal -nomips`` on the same PNG, and the library's part of it
(``read_image``, ``decode_normals``, ``write_normal_texture``) in process, in rounds of their own.

Options (``Session.options``): ``repeat`` (interleaved rounds, default 7, 3 with --quick),
``cold`` (1: also time the cold runs, default; 0 skips them), ``large`` (0 skips the large map)
and ``large_repeat`` (default 3, 2 with --quick).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from . import harness

NAME = "startup"
TITLE = "start-up: a warm command's process time over its compute; the cold first run"
IN_FULL_RUN = True

HEIGHT = "height2normal brick.png (256², 16-bit)"
CONVERT = "convert n.png n.dds --format bc5 (512²)"
PYTHON = "python -c pass"
IMPORTS = "python -c 'import numpy, pyopencl, OpenImageIO'"
NVCOMPRESS = "nvcompress -bc5 -normal -nomips n.png (peer, 512²)"


def brick_sample(folder: Path) -> Path:
    """The repository's ``samples/brick.png`` where this is a checkout, else scikit-image's brick
    photograph cropped to 256² (the file the README's first command converts is the former)."""
    checkout = Path(__file__).resolve().parents[2] / "samples" / "brick.png"
    if checkout.is_file():
        return checkout
    import skimage.data

    import normaltools as nt

    return nt.write_image(folder / "brick.png", skimage.data.brick()[:256, :256])


def child_environment(cache_home: Path | None = None) -> dict:
    """The environment of a timed child: bytecode may be written; ``cache_home`` (cold runs)
    replaces the cache folder of pyopencl, PoCL and normaltools alike."""
    env = {key: value for key, value in os.environ.items() if key != "PYTHONDONTWRITEBYTECODE"}
    if cache_home is not None:
        env["XDG_CACHE_HOME"] = str(cache_home)
        for folder in ("NORMALTOOLS_CACHE_DIR", "POCL_CACHE_DIR", "PYOPENCL_CACHE_DIR"):
            env.pop(folder, None)
    return env


def _process(command, env):
    def run():
        subprocess.run(command, check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    return run


def _in_process(argv):
    from normaltools.cli.main import main  # pyright: ignore[reportMissingImports] (cli/ installs as normaltools.cli)

    def run():
        if main(argv) != 0:
            raise RuntimeError(f"normaltools {' '.join(argv)} failed in process")

    return run


def _large_map(session, result, folder, size, repeats, script, env, nvcompress) -> dict:
    """``convert --format bc5`` of a size² map as a process, nvcompress on it, and the library's
    steps in process (one interleaved group); returns the medians and ratios."""
    from scipy.ndimage import gaussian_filter

    import normaltools as nt

    rng = np.random.default_rng(6)
    heights = gaussian_filter(rng.random((size, size)), 3, mode="wrap")
    source = nt.write_image(folder / "large.png", nt.height_to_normal_map(heights / np.ptp(heights), strength=8.0))
    process = f"convert large.png --format bc5 ({size}²): process"
    library = f"read_image + decode_normals + write_normal_texture bc5 ({size}², library, in process)"
    peer = f"nvcompress -bc5 -normal -nomips large.png (peer, {size}²)"
    contenders = {
        process: _process(
            [*script, "convert", str(source), str(folder / "large.dds"), "--format", "bc5", "-q", "--overwrite"], env
        )
    }

    def in_process():
        normals = nt.decode_normals(nt.read_image(source))
        nt.write_normal_texture(folder / "lib.dds", normals, format="bc5", overwrite=True)

    contenders[library] = in_process
    if nvcompress:
        contenders[peer] = _process(
            [nvcompress, "-silent", "-nomips", "-bc5", "-normal", str(source), str(folder / "nvl.dds")], env
        )
    seconds = harness.interleaved(contenders, repeats=repeats, warmup=1, step=session.tick)
    result.add_timings(seconds, work=size * size / 1e6, unit="Mpx")
    figures = {"size": size, "process_s": result.timings[process].median, "library_s": result.timings[library].median}
    if nvcompress:
        figures["nvcompress_s"] = result.timings[peer].median
        for name in (process, library):
            result.headline_ratio(f"{name} / nvcompress's time", result.timings[name].median / figures["nvcompress_s"])
    return figures


def run(session) -> harness.Result:
    import normaltools as nt

    result = harness.Result(TITLE)
    repeats = int(session.options.get("repeat", session.pick(3, 7)))
    cold = bool(int(session.options.get("cold", 1)))
    folder = Path(tempfile.mkdtemp(prefix="normaltools-startup-"))
    try:
        script = [sys.executable, "-m", "normaltools"]
        brick = brick_sample(folder)
        normals = folder / "n.png"
        rng = np.random.default_rng(5)
        from scipy.ndimage import gaussian_filter

        heights = gaussian_filter(rng.random((512, 512)), 2, mode="wrap")
        nt.write_image(normals, nt.height_to_normal_map(heights / np.ptp(heights), strength=8.0))
        arguments = {
            HEIGHT: ["height2normal", str(brick), str(folder / "h.png"), "-q", "--overwrite"],
            CONVERT: ["convert", str(normals), str(folder / "n.dds"), "--format", "bc5", "-q", "--overwrite"],
        }
        env = child_environment()
        contenders = {}
        for name, argv in arguments.items():
            contenders[f"{name}: process"] = _process([*script, *argv], env)
            contenders[f"{name}: compute (in process)"] = _in_process(argv)
        contenders[PYTHON] = _process([sys.executable, "-c", "pass"], env)
        contenders[IMPORTS] = _process([sys.executable, "-c", "import numpy, pyopencl, OpenImageIO"], env)
        nvcompress = shutil.which("nvcompress")
        if nvcompress:
            contenders[NVCOMPRESS] = _process(
                [nvcompress, "-silent", "-nomips", "-bc5", "-normal", str(normals), str(folder / "nv.dds")], env
            )
        else:
            result.skipped[NVCOMPRESS] = "nvcompress not found (Debian's libnvtt-bin)"
        load_before = os.getloadavg()[0]
        seconds = harness.interleaved(contenders, repeats=repeats, warmup=1, step=session.tick)
        result.add_timings(seconds)
        startup = {}
        for name in arguments:
            process = result.timings[f"{name}: process"].median
            compute = result.timings[f"{name}: compute (in process)"].median
            startup[name] = {"process_s": process, "compute_s": compute, "startup_s": process - compute}
            result.headline_ratio(f"{name}: start-up (process − compute)", process - compute, unit="s")
        if cold:
            for name, argv in arguments.items():
                cache = Path(tempfile.mkdtemp(prefix="cache-", dir=folder))
                started = time.perf_counter()
                _process([*script, *argv], child_environment(cache))()
                startup[name]["cold_process_s"] = time.perf_counter() - started
                result.headline_ratio(
                    f"{name}: cold first run (empty caches)", startup[name]["cold_process_s"], unit="s"
                )
                session.tick()
        if nvcompress:
            result.headline_ratio(
                f"{CONVERT} process / nvcompress's",
                result.timings[f"{CONVERT}: process"].median / result.timings[NVCOMPRESS].median,
            )
        large = int(session.options.get("large", session.pick(1024, 4096)))
        if large:
            large_repeats = int(session.options.get("large_repeat", session.pick(2, 3)))
            startup["large"] = _large_map(session, result, folder, large, large_repeats, script, env, nvcompress)
        result.figures["startup"] = startup
        result.figures["load_average"] = {"before": load_before, "after": os.getloadavg()[0]}
        result.figures["bytecode_written"] = True
        result.figures["brick"] = str(brick.name if brick.parent != folder else "skimage brick 256²")
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return result
