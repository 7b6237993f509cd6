"""MikkTSpace against the original C (pymikktspace, which the test run builds on first use: see
``tests/oracles.py``), kernel against reference, and the vertex split."""

import numpy as np
import pytest
from oracles import mikktspace_original

from normaltools.frames import FrameStatus, Mesh
from normaltools.mikktspace import mikktspace_mesh, mikktspace_tangents, split_vertices
from normaltools.torus import tessellate_torus


def original_tangents(positions, normals, uv, indices):
    """The original's per-corner output: the mesh unindexed, so every corner is its own slot."""
    corners = np.asarray(indices).ravel()
    p = np.ascontiguousarray(np.asarray(positions, np.float32)[corners]).ravel()
    n = np.ascontiguousarray(np.asarray(normals, np.float32)[corners]).ravel()
    t = np.ascontiguousarray(np.asarray(uv, np.float32)[corners]).ravel()
    out = mikktspace_original().gen_default(list(range(len(corners))), p, n, t)
    assert out is not None
    return np.asarray(out, np.float32).reshape(-1, 4)


def angles(a, b):
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a[:, :3], b[:, :3]), axis=1), (a[:, :3] * b[:, :3]).sum(1)))


def grid_mesh(rows, cols, rng, *, jitter=0.2, flip=None, mirror=False):
    """A bumpy grid, quads split along either diagonal, normals from a smooth height."""
    y, x = np.mgrid[0 : rows + 1, 0 : cols + 1].astype(np.float64)
    x += rng.uniform(-jitter, jitter, x.shape)
    y += rng.uniform(-jitter, jitter, y.shape)
    z = 0.3 * np.sin(0.7 * x) * np.cos(0.5 * y)
    positions = np.stack([x, y, z], -1).reshape(-1, 3)
    gx = 0.3 * 0.7 * np.cos(0.7 * x) * np.cos(0.5 * y)
    gy = -0.3 * 0.5 * np.sin(0.7 * x) * np.sin(0.5 * y)
    normals = np.stack([-gx, -gy, np.ones_like(gx)], -1).reshape(-1, 3)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    u = x / cols
    if mirror:
        u = np.abs(x - cols / 2) / cols
    uv = np.stack([u + rng.uniform(-0.01, 0.01, x.shape), y / rows], -1).reshape(-1, 2)
    faces = []
    flip = rng.random((rows, cols)) < 0.5 if flip is None else np.full((rows, cols), flip)
    for r in range(rows):
        for c in range(cols):
            a, b, cc, d = (
                r * (cols + 1) + c,
                r * (cols + 1) + c + 1,
                (r + 1) * (cols + 1) + c + 1,
                (r + 1) * (cols + 1) + c,
            )
            faces += [(a, b, cc), (a, cc, d)] if not flip[r, c] else [(a, b, d), (b, cc, d)]
    return positions, normals, uv, np.array(faces, np.int32)


def check_against_original(positions, normals, uv, indices, backend, tolerance):
    ours = mikktspace_tangents(positions, normals, uv, indices, **backend.options)
    theirs = original_tangents(positions, normals, uv, indices)
    assert np.isfinite(ours.tangents).all()
    np.testing.assert_array_equal(ours.tangents[:, 3], theirs[:, 3])
    nonzero = np.linalg.norm(theirs[:, :3], axis=1) > 0
    np.testing.assert_array_equal(np.linalg.norm(ours.tangents[:, :3], axis=1) > 0, nonzero)
    assert angles(ours.tangents[nonzero], theirs[nonzero]).max() <= tolerance
    # identical splits: corners of one vertex share a tangent in ours exactly where in theirs
    mesh = Mesh(positions=np.asarray(positions, np.float32), indices=indices, normals=normals, uv=uv)
    ours_split, _ = split_vertices(mesh, ours.tangents)
    theirs_split, _ = split_vertices(mesh, theirs)
    np.testing.assert_array_equal(ours_split.indices, theirs_split.indices)
    return ours


@pytest.mark.parametrize("segments,uv_scale", [((16, 8), (4, 1)), ((24, 12), (1, 1)), ((12, 6), (-2, 1))])
def test_torus_matches_original(backend, segments, uv_scale):
    m = tessellate_torus(1.0, 0.25, segments=segments, uv_scale=uv_scale)
    frames = check_against_original(m.positions, m.normals, m.uv, m.indices, backend, 0.005)
    assert (frames.tangents[:, 3] == np.sign(uv_scale[0] * uv_scale[1])).all()
    assert (frames.status == 0).all()


@pytest.mark.parametrize("flip", [False, True, None])
def test_grid_matches_original_quads_split_either_way(backend, flip):
    rng = np.random.default_rng(3)
    check_against_original(*grid_mesh(9, 13, rng, flip=flip), backend, 0.005)


@pytest.mark.stability
def test_mirrored_uv_splits_like_original(backend):
    rng = np.random.default_rng(4)
    positions, normals, uv, indices = grid_mesh(6, 10, rng, jitter=0.0, mirror=True, flip=False)
    frames = check_against_original(positions, normals, uv, indices, backend, 0.005)
    assert (frames.tangents[:, 3] == 1).any() and (frames.tangents[:, 3] == -1).any()
    assert frames.count(FrameStatus.MIRRORED_UV) > 0
    split, new_to_old = split_vertices(
        Mesh(positions=positions, indices=indices, normals=normals, uv=uv), frames.tangents
    )
    # the mirror line x = 5 (column 5: 7 rows of vertices) is split in two, nothing else
    assert split.vertex_count == len(positions) + 7
    assert set(np.flatnonzero(np.bincount(new_to_old) == 2) % 11) == {5}


def test_hard_edges_match_original(backend):
    """A cube: shared positions, per-face normals and uv (24 vertices)."""
    positions, normals, uv, faces = [], [], [], []
    for axis in range(3):
        for side in (-1.0, 1.0):
            n = np.zeros(3)
            n[axis] = side
            a, b = np.eye(3)[(axis + 1) % 3], np.eye(3)[(axis + 2) % 3]
            if side < 0:
                a, b = b, a
            base = len(positions)
            for du, dv in ((0, 0), (1, 0), (1, 1), (0, 1)):
                positions.append(n + (2 * du - 1) * a + (2 * dv - 1) * b)
                normals.append(n)
                uv.append((du, dv))
            faces += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    positions, normals, uv = (np.array(x, np.float32) for x in (positions, normals, uv))
    # and smooth normals on the same positions: a second cube, welded by position only
    frames = check_against_original(positions, normals, uv, np.array(faces, np.int32), backend, 0.005)
    assert (frames.status == 0).all()
    smooth = positions / np.linalg.norm(positions, axis=1, keepdims=True)
    check_against_original(positions, smooth, uv, np.array(faces, np.int32), backend, 0.005)


@pytest.mark.stability
def test_degenerate_triangles_and_slivers_match_original(backend):
    rng = np.random.default_rng(5)
    positions, normals, uv, indices = grid_mesh(7, 9, rng)
    positions = positions.astype(np.float32)
    # collapse some edges (degenerate by position), a zero-uv-area triangle, a sliver
    positions[12] = positions[13]
    positions[40] = positions[41]
    uv = uv.astype(np.float32)
    uv[25] = uv[26]
    positions[55, :2] = (positions[54, :2] + positions[56, :2]) / 2
    extra = np.array([[3, 3, 4], [30, 31, 30]], np.int32)  # repeated indices
    indices = np.concatenate([indices, extra])
    frames = check_against_original(positions, normals, uv, indices, backend, 0.1)
    assert np.isfinite(frames.tangents).all()


@pytest.mark.stability
def test_isolated_degenerate_gets_original_default(backend):
    """A lone degenerate triangle: no good corner to copy from, the default (1, 0, 0), w = −1."""
    p = np.array([[0, 0, 0], [0, 0, 0], [1, 0, 0]], np.float32)
    n = np.array([[0, 0, 1]] * 3, np.float32)
    uv = np.array([[0, 0], [0, 1], [1, 0]], np.float32)
    idx = np.array([[0, 1, 2]], np.int32)
    frames = mikktspace_tangents(p, n, uv, idx, **backend.options)
    np.testing.assert_array_equal(frames.tangents, original_tangents(p, n, uv, idx))
    np.testing.assert_array_equal(frames.tangents, [[1, 0, 0, -1]] * 3)
    assert (frames.status == FrameStatus.NO_CONTRIBUTION).all()


def test_kernel_matches_reference(queue):
    rng = np.random.default_rng(6)
    args = grid_mesh(11, 17, rng)
    a = mikktspace_tangents(*args, backend="numpy")
    b = mikktspace_tangents(*args, queue=queue)
    np.testing.assert_array_equal(a.tangents[:, 3], b.tangents[:, 3])
    np.testing.assert_array_equal(a.status, b.status)
    assert angles(a.tangents, b.tangents).max() < 1e-3


def test_torus_is_close_to_analytic_frame():
    """docs/conventions.md: MikkTSpace ≈ 0.0000° at 16×8 (uv 4 × 1) against the analytic torus frame."""
    m = tessellate_torus(1.0, 0.25, segments=(16, 8), uv_scale=(4, 1))
    frames = mikktspace_tangents(m.positions, m.normals, m.uv, m.indices, backend="numpy")
    corners = np.asarray(m.indices).ravel()
    interior = ~m.seam[corners]  # seam vertices are split by uv and see one side only
    analytic = np.asarray(m.tangents)[corners]
    assert angles(frames.tangents[interior], analytic[interior]).max() < 0.001


def test_split_vertices_keeps_unsplit_meshes_and_carries_tangents():
    m = tessellate_torus(1.0, 0.25, segments=(8, 4))
    split, new_to_old, frames = mikktspace_mesh(m)
    assert split.vertex_count == m.vertex_count
    np.testing.assert_array_equal(new_to_old, np.arange(m.vertex_count))
    np.testing.assert_array_equal(split.tangents[np.asarray(split.indices).ravel()], frames.tangents)


def test_bad_input_is_refused():
    from normaltools.errors import InvalidDataError, UsageError

    with pytest.raises(UsageError):
        mikktspace_tangents(np.zeros((3, 3)), np.zeros((2, 3)), np.zeros((3, 2)), [[0, 1, 2]])
    with pytest.raises(InvalidDataError):
        mikktspace_tangents(np.full((3, 3), np.nan), np.zeros((3, 3)), np.zeros((3, 2)), [[0, 1, 2]])


def test_torus_and_render_offer_mikktspace(tmp_path):
    from normaltools.cli.main import main
    from normaltools.io import read_image, read_mesh
    from normaltools.render.scenes import torus_mesh

    out = tmp_path / "t.glb"
    assert (
        main(["torus", str(out), "--segments", "12", "6", "--uv-scale", "-1", "1", "--tangents", "mikktspace", "-q"])
        == 0
    )
    mesh = read_mesh(out).mesh
    frames = mikktspace_tangents(mesh.positions, mesh.normals, mesh.uv, mesh.indices, backend="numpy")
    written = np.asarray(mesh.tangents)[np.asarray(mesh.indices).ravel()]
    assert angles(written, frames.tangents).max() < 1e-3 and (written[:, 3] == -1).all()
    image = tmp_path / "r.png"
    assert main(["render", "torus", str(image), "--size", "32", "24", "--tangents", "mikktspace", "-q"]) == 0
    assert read_image(image).shape[:2] == (24, 32)
    scene_mesh = torus_mesh((12, 6), tangents="mikktspace")
    assert scene_mesh.tangents is not None and scene_mesh.vertex_count == torus_mesh((12, 6)).vertex_count
