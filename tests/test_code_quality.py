"""The type checker over the package and the CLI, as pyproject.toml's ``[tool.pyright]`` configures it,
and ruff's lint and format over every Python file (``[tool.ruff]``)."""

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_pyright_is_clean():
    # this Python's environment: its installed packages are what the imports resolve to
    run = subprocess.run(
        [sys.executable, "-m", "pyright", "--outputjson", "--project", str(ROOT), "--pythonpath", sys.executable],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    try:
        report = json.loads(run.stdout)
    except json.JSONDecodeError:
        raise AssertionError(
            f"pyright did not run (exit {run.returncode}): {run.stdout[-2000:]}{run.stderr[-2000:]}"
        ) from None
    errors = [d for d in report["generalDiagnostics"] if d["severity"] == "error"]
    listed = "\n".join(
        f"{os.path.relpath(d['file'], ROOT)}:{d['range']['start']['line'] + 1}: "
        f"{d['message'].splitlines()[0]} ({d.get('rule', 'no rule')})"
        for d in errors
    )
    assert not errors, f"pyright reports {len(errors)} errors:\n{listed}"
    assert report["summary"]["filesAnalyzed"] > 0


def _ruff(*arguments):
    return subprocess.run(
        [sys.executable, "-m", "ruff", *arguments], cwd=ROOT, capture_output=True, text=True, timeout=300
    )


def test_ruff_finds_nothing():
    """The lint rules of pyproject.toml's [tool.ruff.lint] on every Python file of the repository."""
    run = _ruff("check", "--output-format", "concise", ".")
    assert run.returncode == 0, run.stdout[-4000:] + run.stderr[-2000:]


def test_every_file_is_formatted():
    """``ruff format`` would change nothing (run it to fix a failure)."""
    run = _ruff("format", "--check", ".")
    assert run.returncode == 0, run.stdout[-4000:] + run.stderr[-2000:]
