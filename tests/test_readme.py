"""The README's library example runs as written (from the repository root, as a reader would)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_library_example_runs(tmp_path, monkeypatch):
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "the README has no Python example"
    monkeypatch.chdir(tmp_path)
    (tmp_path / "samples").symlink_to(ROOT / "samples")
    for block in blocks:
        exec(compile(block, "README.md", "exec"), {})
    assert (tmp_path / "brick_normal.png").is_file() and (tmp_path / "torus.glb").is_file()
