"""Hostile and odd inputs of issue 22, command by command: each is refused in one line naming the
file, with a non-zero exit, no output (partial or hidden) and its inputs untouched; or, where
the input is merely unusual (a mesh with no normals), the command does what it can.

One parametrized test per class of failure, one case per reproduction of the issue.
"""

from __future__ import annotations

import numpy as np
import pytest

from normaltools.cli.main import main
from normaltools.io import read_image


def _folder_state(folder):
    """Every name under ``folder`` (hidden ones included) with its bytes (links: their target)."""
    state = {}
    for path in sorted(folder.rglob("*")):
        if path.is_symlink():
            state[str(path.relative_to(folder))] = ("link", str(path.readlink()))
        elif path.is_file():
            state[str(path.relative_to(folder))] = path.read_bytes()
        else:
            state[str(path.relative_to(folder))] = "other"
    return state


def refused(folder, capsys, arguments, *, expect, status=1):
    """Run ``arguments`` in ``folder``: exit ``status``, one stderr line holding ``expect``, the
    folder as it was."""
    before = _folder_state(folder)
    assert main(arguments) == status
    lines = [line for line in capsys.readouterr().err.splitlines() if line]
    assert len(lines) == 1, lines
    assert expect in lines[0], lines[0]
    assert "internal error" not in lines[0]
    assert _folder_state(folder) == before
    return lines[0]


# ---------------------------------------------------------------------------------------------
# render MESH: what a mesh file lacks is computed, what cannot be drawn is refused

TRIANGLE = "v 0 0 0\nv 1 0 0\nv 0 1 0\n"
MESHES_THAT_RENDER = {
    "one triangle": TRIANGLE + "f 1 2 3\n",
    "one triangle with uv": TRIANGLE + "vt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n",
    "uv all at one point": TRIANGLE + "vt 0 0\nvt 0 0\nvt 0 0\nf 1/1 2/2 3/3\n",
    "zero-length normals": TRIANGLE + "vn 0 0 0\nvn 0 0 0\nvn 0 0 0\nf 1//1 2//2 3//3\n",
    "far from the origin": "v 1e7 1e7 1e7\nv 10000001 1e7 1e7\nv 1e7 10000001 1e7\nf 1 2 3\n",
    "tiny": "v 0 0 0\nv 1e-9 0 0\nv 0 1e-9 0\nf 1 2 3\n",
}


@pytest.mark.parametrize("case", MESHES_THAT_RENDER)
def test_render_of_a_mesh_without_normals_or_tangents(tmp_path, monkeypatch, capsys, case):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "m.obj").write_text(MESHES_THAT_RENDER[case])
    assert main(["render", "m.obj", "out.png", "--size", "24", "24", "-q"]) == 0, capsys.readouterr().err
    assert capsys.readouterr().err == ""
    picture = read_image(tmp_path / "out.png")
    assert len(np.unique(picture.reshape(-1, 3), axis=0)) > 1  # the triangle shows


MESHES_REFUSED = {
    "degenerate": (TRIANGLE.replace("v 0 1 0", "v 2 0 0") + "f 1 2 3\n", "zero area"),
    "one point": ("v 0 0 0\nv 0 0 0\nv 0 0 0\nf 1 2 3\n", "zero area"),
    "no faces": (TRIANGLE, "no triangles"),
    "huge": ("v 0 0 0\nv 1e30 0 0\nv 0 1e30 0\nf 1 2 3\n", "beyond ±1e+18"),
    "smaller than float32 resolves": ("v 0 0 0\nv 1e-30 0 0\nv 0 1e-30 0\nf 1 2 3\n", "scale it up"),
}


@pytest.mark.parametrize("case", MESHES_REFUSED)
def test_render_refuses_a_mesh_with_nothing_to_draw_in_one_line(tmp_path, monkeypatch, capsys, case):
    monkeypatch.chdir(tmp_path)
    text, expect = MESHES_REFUSED[case]
    (tmp_path / "m.obj").write_text(text)
    line = refused(tmp_path, capsys, ["render", "m.obj", "out.png", "--size", "24", "24"], expect=expect)
    assert line.startswith("normaltools render: error: m.obj: ")
