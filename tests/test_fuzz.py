"""A quick, seeded round of the readers' fuzzer (tests/fuzz_readers.py; run that file for longer
rounds): every mutated file is either read into a valid result or refused with one of the
package's errors naming it, and nothing reaches standard error."""

from __future__ import annotations

import fuzz_readers
import pytest


def test_every_seed_file_is_read(tmp_path, capfd):
    """The fuzzer's valid files of every format are read: the checks refuse only corruption."""
    seeds = fuzz_readers.seed_files(tmp_path)
    assert {path.suffix for path in seeds} >= {
        ".png",
        ".jpg",
        ".tif",
        ".exr",
        ".tga",
        ".dds",
        ".ktx",
        ".glb",
        ".gltf",
        ".obj",
        ".ply",
    }
    assert [fuzz_readers.read_and_check(path) for path in seeds] == ["ok"] * len(seeds)
    assert capfd.readouterr().err == ""


@pytest.mark.stability
def test_fuzzed_files_are_read_or_refused_cleanly(tmp_path, capfd):
    counts, findings = fuzz_readers.fuzz(600, 2026, tmp_path)
    assert findings == []
    assert sum(counts.values()) == 600
    outcomes = {outcome for _, outcome in counts}
    assert outcomes == {"ok", "refused"}  # mutants of both kinds were met
    assert capfd.readouterr().err == ""  # no native library line, no warning


@pytest.mark.stability
def test_fuzzed_meshes_that_read_also_render(tmp_path, capfd):
    """``--render``: every mesh that reads is rendered as ``normaltools render MESH`` does. Seed
    2213 of 20,000 met a glTF with tangents and no uv ('shading needs a mesh with normals,
    tangents and uv', unnamed) and 2214-2216 normals of length 1e23-1e38 or tangent w of 1e38
    (NumPy's overflow warnings); the files of those findings are made here by hand."""
    import numpy as np

    from normaltools.frames import Mesh
    from normaltools.render import mesh_scene, render

    counts, findings = fuzz_readers.fuzz(600, 2213, tmp_path, render=True)
    assert findings == [] and sum(counts.values()) == 600
    positions = np.float32([[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    indices = np.int32([[0, 1, 2]])
    normals = np.float32([[0, 0, 1]] * 3)
    tangents = np.float32([[1, 0, 0, 1]] * 3)
    uv = np.float32([[0, 0], [1, 0], [0, 1]])
    cases = {
        "tangents without uv": Mesh(positions, indices, normals=normals, tangents=tangents),
        "normals of length 3e38": Mesh(positions, indices, normals=normals * np.float32(3e38), uv=uv),
        "tangent w of 1e38": Mesh(
            positions, indices, normals=normals, tangents=tangents * np.float32([1, 1, 1, 1e38]), uv=uv
        ),
        "tangents of length 4e23": Mesh(
            positions, indices, normals=normals, tangents=tangents * np.float32([4e23, 1, 1, 1]), uv=uv
        ),
        "zero tangents": Mesh(positions, indices, normals=normals, tangents=tangents * 0, uv=uv),
    }
    import warnings

    for name, mesh in cases.items():
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            picture = render(mesh_scene(mesh, size=(8, 8), backend="numpy"), backend="numpy").image
        assert np.isfinite(picture).all() and picture.max() > 0, name
    assert capfd.readouterr().err == ""
