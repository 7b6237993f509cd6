"""The sample scenes: the notes' brick wall, wall and floor (right and wrong frames), the torus,
bump mapping beside displacement, a mirrored-uv mesh, any mesh, and the preview objects.

Every scene uses ambient 0.1, diffuse 0.8, specular 0.5, shininess 32 and a white light unless
told otherwise (``Material()``, ``Light``). Each function returns ``Scene`` objects for
``render``; scenes shown side by side come as a tuple, left to right.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from ..choices import SCENES as SCENE_NAMES
from ..errors import InvalidDataError, UsageError
from ..frames import Mesh
from ..raycast import Camera
from ..shading import Light, Material
from .renderer import AnalyticTorus, Scene

__all__ = [
    "TORUS",
    "SCENES",
    "brick_height",
    "brick_normal_map",
    "quad",
    "merge",
    "wall_scene",
    "two_planes_meshes",
    "two_planes_scenes",
    "torus_camera",
    "torus_segments_for_camera",
    "torus_mesh",
    "torus_scene",
    "bump_vs_displaced_scenes",
    "mirrored_mesh",
    "mirrored_scenes",
    "prepare_mesh",
    "mesh_scene",
    "uv_sphere",
    "icosphere",
    "preview_scenes",
    "TessellationCheck",
    "verify_torus_tessellation",
    "AutoTessellation",
    "BuiltScene",
    "build_scene",
    "MAX_COORDINATE",
    "MIN_EXTENT",
    "RENDER_BYTES_PER_TRIANGLE",
    "check_render_size",
    "check_renderable",
]

#: The notes' torus scene: radii, uv repeats, camera and light.
TORUS = {
    "major": 6.0,
    "minor": 2.0,
    "uv_scale": (6.0, 2.0),
    "eye": (0.0, -18.0, 10.0),
    "target": (0.0, 0.0, 0.0),
    "up": (0.0, 0.0, 1.0),
    "fov": 45.0,
    "light": (10.0, -10.0, 15.0),
}
#: What ``normaltools render --list`` prints: the scene names (``choices.SCENES``) and mesh files.
SCENES = {**SCENE_NAMES, "MESH FILE": "any .glb/.gltf/.obj/.ply mesh, with an optional normal map"}


def brick_height(size=256, brick=(32, 64), mortar=3, bevel=5):
    """A tileable running-bond brick height field in [0, 1] (bricks ≈ 0.9, mortar 0.15), (size, size).

    The same bricks as ``samples/brick.png`` without its grain, so the library needs no file.
    """
    rows, cols = np.mgrid[0:size, 0:size].astype(np.float64) * (256 / size)
    course = rows // brick[0]
    offset = np.where(course % 2 == 1, brick[1] / 2, 0.0)
    local_r = rows % brick[0]
    local_c = (cols + offset) % brick[1]
    edge = np.minimum.reduce([local_r, brick[0] - 1 - local_r, local_c, brick[1] - 1 - local_c])
    inside = np.clip((edge - mortar + 1) / bevel, 0.0, 1.0)
    return (0.15 + 0.75 * inside * inside * (3 - 2 * inside)).astype(np.float32)


def brick_normal_map(size=256, *, strength=3.0, backend=None, queue=None) -> np.ndarray:
    """The brick height field as decoded tangent-space normals (Sobel, wrap, OpenGL), (size, size, 3)."""
    from ..height import height_to_normal

    return height_to_normal(
        brick_height(size), strength=strength * size / 256, filter="sobel3", border="wrap", backend=backend, queue=queue
    )


def quad(corner, edge_u, edge_v, *, uv_scale=(1.0, 1.0), segments=(1, 1)) -> Mesh:
    """A planar quad ``corner + a·edge_u + b·edge_v`` (a, b ∈ [0, 1]) with uv = (a·su, b·sv).

    N = normalize(edge_u × edge_v), T = normalize(edge_u); the tangents' w makes B point along
    +v (``w = sign((N × T)·edge_v)``), so any orientation is a correct frame.
    """
    corner, edge_u, edge_v = (np.asarray(x, np.float64) for x in (corner, edge_u, edge_v))
    nu, nv = segments
    b, a = np.meshgrid(np.linspace(0, 1, nv + 1), np.linspace(0, 1, nu + 1), indexing="ij")
    positions = corner + a[..., None] * edge_u + b[..., None] * edge_v
    normal = np.cross(edge_u, edge_v)
    normal /= np.linalg.norm(normal)
    tangent = edge_u / np.linalg.norm(edge_u)
    w = math.copysign(1.0, float(np.dot(np.cross(normal, tangent), edge_v)))
    count = (nu + 1) * (nv + 1)
    j, i = np.mgrid[0:nv, 0:nu]
    v00 = j * (nu + 1) + i
    indices = np.stack(
        [np.stack([v00, v00 + 1, v00 + nu + 2], -1), np.stack([v00, v00 + nu + 2, v00 + nu + 1], -1)], axis=2
    ).reshape(-1, 3)
    return Mesh(
        positions=positions.reshape(-1, 3).astype(np.float32),
        indices=indices.astype(np.int32),
        normals=np.tile(normal, (count, 1)).astype(np.float32),
        tangents=np.tile([*tangent, w], (count, 1)).astype(np.float32),
        uv=(np.stack([a, b], -1).reshape(-1, 2) * uv_scale).astype(np.float32),
    )


def merge(meshes) -> Mesh:
    """One mesh from several (indices offset)."""
    offsets = np.cumsum([0] + [m.vertex_count for m in meshes[:-1]])
    return Mesh(
        positions=np.concatenate([m.positions for m in meshes]),
        indices=np.concatenate([m.indices + o for m, o in zip(meshes, offsets)]).astype(np.int32),
        normals=np.concatenate([m.normals for m in meshes]),
        tangents=np.concatenate([m.tangents for m in meshes]),
        uv=np.concatenate([m.uv for m in meshes]),
    )


def _map(normal_map):
    return brick_normal_map() if normal_map is None else normal_map


def wall_scene(*, size=(256, 256), normal_map=None, light=None, material=Material()) -> Scene:
    """The notes' brick wall: a 2 × 2 quad in the XY plane facing +Z, T = +X, B = +Y, map once."""
    mesh = quad((-1, -1, 0), (2, 0, 0), (0, 2, 0))
    camera = Camera(eye=(0, 0, 2.6), target=(0, 0, 0), up=(0, 1, 0), fov=45, width=size[0], height=size[1])
    return Scene("wall", camera, mesh, _map(normal_map), light or Light((0.8, 0.9, 1.2)), material)


def two_planes_meshes(*, correct=True):
    """The wall (z = −1, facing +Z) and the floor (y = 0, facing +Y, T = +X, B = −Z: docs/conventions.md's
    floor); ``correct=False`` gives the floor the wall's frame (N = +Z, T = +X): the notes' mistake
    of using the map's normal as the world normal."""
    wall = quad((-1, 0, -1), (2, 0, 0), (0, 2, 0), uv_scale=(1, 1))
    floor = quad((-1, 0, 1), (2, 0, 0), (0, 0, -2), uv_scale=(1, 1))
    if not correct:
        floor = floor.replace(
            normals=np.tile(np.array([0, 0, 1], np.float32), (floor.vertex_count, 1)),
            tangents=np.tile(np.array([1, 0, 0, 1], np.float32), (floor.vertex_count, 1)),
        )
    return merge([wall, floor])


def two_planes_scenes(*, size=(256, 256), normal_map=None, light=None, material=Material()):
    """(correct frames, the notes' mistake): wall and floor seen from the front and above."""
    camera = Camera(eye=(0, 1.6, 3.2), target=(0, 0.55, -0.2), up=(0, 1, 0), fov=45, width=size[0], height=size[1])
    light = light or Light((0.3, 1.4, 1.2))
    normal_map = _map(normal_map)
    return tuple(
        Scene(f"two-planes ({label})", camera, two_planes_meshes(correct=correct), normal_map, light, material)
        for label, correct in (("correct frames", True), ("map as world normal", False))
    )


def torus_camera(size, *, eye=TORUS["eye"], target=TORUS["target"], up=TORUS["up"], fov=TORUS["fov"]):
    """The torus scenes' camera for a ``(width, height)`` picture (`TORUS`'s view unless given)."""
    return Camera(eye=eye, target=target, up=up, fov=fov, width=size[0], height=size[1])


def torus_segments_for_camera(camera: Camera, major, minor, *, pixels=0.5):
    """Segments whose chord error projects below ``pixels`` pixels from ``camera``, and that error.

    The nearest a torus point gets to the eye is d = distance(eye, torus); a world length ε at
    depth ≥ d·cos(α) (α the half diagonal field of view) covers at most ε / footprint pixels, so
    ε = pixels · footprint(d·cos α), and ``torus_segments_for_tolerance`` keeps the mesh within ε.
    """
    from ..torus import torus_segments_for_tolerance
    from ..torus_distance import distance_to_torus

    eye = np.asarray(camera.eye)
    distance = float(distance_to_torus(eye, major=major, minor=minor))
    if distance <= 0:
        raise UsageError("the eye is on the torus; move it")
    half_height = math.tan(math.radians(camera.fov) / 2)
    half_diagonal = math.atan(half_height * math.hypot(1, camera.width / camera.height))
    epsilon = pixels * camera.pixel_footprint(distance * math.cos(half_diagonal))
    return torus_segments_for_tolerance(major, minor, epsilon), epsilon


#: Peak bytes a render holds per triangle (the mesh and its frames, the BVH, the kernels' copies):
#: ``render torus --segments 1200 1200`` (2.88 M triangles) peaked at 3.2 GB on OpenCL, 600 600
#: at 0.93 GB (``/usr/bin/time -f %M``), ≈ 1050 B per triangle above the interpreter.
RENDER_BYTES_PER_TRIANGLE = 1100


def check_render_size(triangles: int, *, what: str = "the mesh", error: type[Exception] = InvalidDataError) -> None:
    """Refuse (``error``) a render of more triangles than the memory available holds
    (``RENDER_BYTES_PER_TRIANGLE`` each), before anything is built."""
    from ..io.images import available_memory

    needed, available = int(triangles) * RENDER_BYTES_PER_TRIANGLE, available_memory()
    if needed > available:
        raise error(
            f"{what}: {int(triangles):,} triangles take about {needed / 2**30:.1f} GiB to render, "
            f"more than the {available / 2**30:.1f} GiB of memory available"
        )


def _check_torus_segments(segments, *, tori=1) -> None:
    """``check_render_size`` for ``tori`` tori of ``segments`` (n_s, n_t), as a usage error
    (segments that are not two whole numbers are the tessellation's to refuse)."""
    if (
        isinstance(segments, (tuple, list))
        and len(segments) == 2
        and all(isinstance(n, (int, np.integer)) for n in segments)
    ):
        what = (
            f"a torus of {segments[0]} × {segments[1]} segments"
            if tori == 1
            else f"{tori} tori of {segments[0]} × {segments[1]} segments"
        )
        check_render_size(2 * tori * int(segments[0]) * int(segments[1]), what=what, error=UsageError)


def torus_mesh(
    segments,
    *,
    major=TORUS["major"],
    minor=TORUS["minor"],
    uv_scale=TORUS["uv_scale"],
    tangents="analytic",
    backend=None,
    queue=None,
):
    """The tessellated torus with analytic vertex frames, Lengyel's welded across the seams, or MikkTSpace's."""
    from ..torus import tessellate_torus

    _check_torus_segments(segments)
    mesh = tessellate_torus(major, minor, segments=segments, uv_scale=uv_scale, backend=backend, queue=queue)
    if tangents == "lengyel":
        mesh, _ = mesh.with_lengyel_tangents(weld=mesh.weld, backend=backend, queue=queue)
    elif tangents == "mikktspace":
        from ..mikktspace import mikktspace_mesh

        split, new_to_old, _ = mikktspace_mesh(mesh, backend=backend, queue=queue)
        # the torus's corners agree at every vertex (its seams are duplicated), so nothing splits
        # and the TorusMesh keeps its grid; any split returns the split Mesh
        if split.vertex_count == mesh.vertex_count and (new_to_old == np.arange(mesh.vertex_count)).all():
            mesh = mesh.replace(tangents=split.tangents)
        else:
            mesh = split
    elif tangents != "analytic":
        raise UsageError(f"tangents must be analytic, lengyel or mikktspace, not {tangents!r}")
    return mesh


def torus_scene(
    *,
    size=(256, 256),
    segments: str | tuple[int, ...] = "auto",
    tangents="analytic",
    normal_map=None,
    camera=None,
    light=None,
    material=Material(),
    backend=None,
    queue=None,
) -> Scene:
    """The notes' torus: M = 6, N = 2 in the z = 0 plane, the map repeated 6 × 2, eye (0, −18, 10),
    up +z, fov 45°, point light (10, −10, 15).

    ``segments``: ``"auto"`` (chord error below half a pixel, ``torus_segments_for_camera``),
    ``(n_s, n_t)``, or ``"exact"`` for the analytically ray-cast torus with its analytic frame.
    """
    camera = camera or torus_camera(size)
    light = light or Light(TORUS["light"])
    major, minor, uv_scale = TORUS["major"], TORUS["minor"], TORUS["uv_scale"]
    if isinstance(segments, str) and segments == "exact":
        surface = AnalyticTorus(major, minor, uv_scale)
    else:
        if isinstance(segments, str) and segments == "auto":
            segments, _ = torus_segments_for_camera(camera, major, minor)
        elif isinstance(segments, str):
            raise UsageError(f"segments must be 'auto', 'exact' or (n_s, n_t), not {segments!r}")
        surface = torus_mesh(segments, tangents=tangents, backend=backend, queue=queue)
    return Scene("torus", camera, surface, _map(normal_map), light, material)


def bump_vs_displaced_scenes(
    *,
    size=(256, 256),
    height=None,
    scale=0.25,
    segments=(384, 128),
    camera=None,
    light=None,
    material=Material(),
    backend=None,
    queue=None,
):
    """(bump-mapped torus, displaced torus) from one height map (``bump_and_displacement``).

    The default height is ``brick_height(128)`` repeated 6 × 2, so 384 × 128 segments give one
    vertex per texel; render with ``shadows=True`` to see self-shadowing only on the displaced one.
    """
    from ..displacement import bump_and_displacement
    from ..torus import tessellate_torus

    height = brick_height(128) if height is None else height
    _check_torus_segments(segments, tori=2)
    mesh = tessellate_torus(
        TORUS["major"], TORUS["minor"], segments=segments, uv_scale=TORUS["uv_scale"], backend=backend, queue=queue
    )
    pair = bump_and_displacement(mesh, height, scale=scale, backend=backend, queue=queue)
    camera = camera or torus_camera(size)
    light = light or Light(TORUS["light"])
    return (
        Scene("bump-mapped", camera, pair.bump_mesh, pair.normal_map, light, material),
        Scene("displaced", camera, pair.displaced.mesh, None, light, material),
    )


def mirrored_mesh(*, honour_w=True) -> Mesh:
    """A 2 × 2 plane (XY, +Z) whose uv runs 0 → 1 over x ∈ [−1, 0] and mirrors back 1 → 0 over
    x ∈ [0, 1]: the right half has T = −X and w = −1 (split seam vertices). ``honour_w=False``
    sets w = +1 there, which flips B and so the map's green axis on the mirrored half."""
    left = quad((-1, -1, 0), (1, 0, 0), (0, 2, 0))
    right = quad((1, -1, 0), (-1, 0, 0), (0, 2, 0))  # u grows towards −x
    # The right quad was built facing −Z (edge_u × edge_v); turn it to face +Z keeping T = −X.
    assert right.normals is not None  # quad() makes normals and tangents
    right = right.replace(normals=-right.normals, indices=right.indices[:, ::-1].copy())
    assert right.tangents is not None
    w = -1.0 if honour_w else 1.0
    tangents = right.tangents.copy()
    tangents[:, 3] = w
    return merge([left, right.replace(tangents=tangents)])


def mirrored_scenes(*, size=(256, 256), normal_map=None, light=None, material=Material()):
    """(w honoured, w ignored) renders of ``mirrored_mesh`` under the wall's camera."""
    camera = Camera(eye=(0, 0, 2.6), target=(0, 0, 0), up=(0, 1, 0), fov=45, width=size[0], height=size[1])
    light = light or Light((0.0, 1.2, 1.0))
    normal_map = _map(normal_map)
    return tuple(
        Scene(f"mirrored ({label})", camera, mirrored_mesh(honour_w=honour), normal_map, light, material)
        for label, honour in (("w honoured", True), ("w ignored", False))
    )


def _unit_where_far(vectors, unit, valid):
    """``vectors`` with the rows far from unit length (|length − 1| > 1e-3; a file's 4.5e23
    overflows the shading's squares) replaced by ``unit``'s; rows near it are kept bit for bit."""
    length = np.linalg.norm(np.asarray(vectors, np.float64), axis=1)
    far = valid & (np.abs(length - 1) > 1e-3)
    return np.where(far[:, None], unit, vectors).astype(vectors.dtype) if far.any() else vectors


def prepare_mesh(mesh: Mesh, *, backend=None, queue=None) -> Mesh:
    """A mesh ready to shade: vertex normals where missing or of zero length (``smooth_normals``, as
    the bake computes them) and made unit where far from it; Lengyel tangents if missing or of
    zero length (uv needed), otherwise zero uv and Duff's orthonormal frame (no map can be
    applied meaningfully); a tangent's w is taken as its sign, tangents without uv get zero uv."""
    from ..frames import lengyel_tangents, orthonormal_basis, smooth_normals
    from ..vectors import unitize

    if mesh.normals is None:
        mesh = mesh.replace(normals=smooth_normals(mesh.positions, mesh.indices, backend=backend, queue=queue))
    else:
        normals = np.asarray(mesh.normals)
        unit, valid = unitize(normals)
        if not valid.all():  # a file's (0, 0, 0) normals: the computed ones there
            computed = smooth_normals(mesh.positions, mesh.indices, backend=backend, queue=queue)
            normals = np.where(valid[:, None], normals, computed).astype(normals.dtype)
        mesh = mesh.replace(normals=_unit_where_far(normals, unit, valid))
    if mesh.tangents is not None:
        tangents = np.asarray(mesh.tangents)
        if not unitize(tangents[:, :3])[1].all():  # a file's (0, 0, 0) tangents: computed instead
            mesh = mesh.replace(tangents=None)
        else:  # w is a sign (B = w·cross(N, T)): a file's 1e38 is +1
            unit, valid = unitize(tangents[:, :3])
            signs = np.where(tangents[:, 3] < 0, -1, 1).astype(tangents.dtype)[:, None]
            fixed = np.concatenate([_unit_where_far(tangents[:, :3], unit, valid), signs], axis=1)
            if not np.array_equal(fixed, tangents):
                mesh = mesh.replace(tangents=fixed)
    if mesh.tangents is not None and mesh.uv is None:  # tangents without uv: no map applies
        mesh = mesh.replace(uv=np.zeros((mesh.vertex_count, 2), np.float32))
    if mesh.tangents is None:
        if mesh.uv is not None:
            frames = lengyel_tangents(mesh.positions, mesh.normals, mesh.uv, mesh.indices, backend=backend, queue=queue)
            mesh = mesh.replace(tangents=frames.tangents)
        else:
            b1, _ = orthonormal_basis(mesh.normals)
            tangents = np.concatenate([b1, np.ones((len(b1), 1))], axis=1).astype(np.float32)
            mesh = mesh.replace(tangents=tangents, uv=np.zeros((mesh.vertex_count, 2), np.float32))
    return mesh


#: Largest |coordinate| of a mesh to render (MikkTSpace's and the bake's bound): the ray cast's
#: float32 squared distances and cross products stay finite below it.
MAX_COORDINATE = 1e18
#: Smallest extent (the bounding box's largest side) of a mesh to render: the ray cast's float32
#: products of coordinates underflow below ≈ 1e-15 (a unit triangle scaled to 1e-16 showed
#: nothing), so smaller meshes are refused, with three orders of magnitude to spare.
MIN_EXTENT = 1e-12


def check_renderable(mesh: Mesh) -> None:
    """``InvalidDataError`` for a mesh that shows nothing or cannot be ray cast: no triangles,
    coordinates beyond ±``MAX_COORDINATE``, no triangle with an area, or less than ``MIN_EXTENT``
    across."""
    positions = np.asarray(mesh.positions, np.float64)
    indices = np.asarray(mesh.indices)
    if indices.size == 0 or len(positions) == 0:
        raise InvalidDataError("the mesh has no triangles: there is nothing to render")
    if np.abs(positions).max() > MAX_COORDINATE:
        raise InvalidDataError(
            f"the mesh has coordinates beyond ±{MAX_COORDINATE:g}, which overflow the ray "
            "cast's float32 arithmetic; scale it down"
        )
    if (
        indices.ndim == 2
        and indices.shape[1] == 3
        and np.issubdtype(indices.dtype, np.integer)
        and 0 <= indices.min()
        and indices.max() < len(positions)
    ):
        corners = positions[indices]
        areas = np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1)
        if not np.any(areas > 0):
            raise InvalidDataError(
                f"every one of the mesh's {len(indices):,} triangles has zero area: there is nothing to render"
            )
    extent = float(np.max(positions.max(axis=0) - positions.min(axis=0)))
    if extent < MIN_EXTENT:
        raise InvalidDataError(
            f"the mesh is {extent:.3g} across, smaller than the {MIN_EXTENT:g} a float32 ray cast resolves; scale it up"
        )


def mesh_scene(
    mesh: Mesh,
    *,
    size=(256, 256),
    normal_map=None,
    camera=None,
    light=None,
    material=Material(),
    backend=None,
    queue=None,
) -> Scene:
    """Any mesh, framed from +Z (y up, glTF's front) unless a camera is given; no map by default.
    Missing normals and tangents are computed as ``prepare_mesh`` says; a mesh with nothing to
    render is refused (``check_renderable``)."""
    check_renderable(mesh)
    check_render_size(len(mesh.indices))
    mesh = prepare_mesh(mesh, backend=backend, queue=queue)
    low, high = mesh.positions.min(axis=0).astype(np.float64), mesh.positions.max(axis=0).astype(np.float64)
    centre = (low + high) / 2
    radius = float(np.linalg.norm(high - low)) / 2
    if camera is None:
        distance = radius / math.sin(math.radians(45) / 2) * 1.05
        camera = Camera(
            eye=centre + distance * np.array([0.25, 0.35, 0.9]) / np.linalg.norm([0.25, 0.35, 0.9]),
            target=centre,
            up=(0, 1, 0),
            fov=45,
            width=size[0],
            height=size[1],
        )
    light = light or Light(tuple(np.asarray(camera.eye) + radius * np.array([2.0, 2.0, 0.0])))
    return Scene("mesh", camera, mesh, normal_map, light, material)


def uv_sphere(segments=(64, 32), *, uv_scale=(2.0, 1.0)) -> Mesh:
    """The unit sphere P = (sin θ cos φ, sin θ sin φ, −cos θ), φ = 2πs, θ = πt, with the analytic
    frame T = ∂P/∂s/|…|, B = ∂P/∂t/|…| = N × T (w = +1), uv = (a·s, b·t); seam and poles duplicated."""
    ns, nt = segments
    t, s = np.meshgrid(np.linspace(0, 1, nt + 1), np.linspace(0, 1, ns + 1), indexing="ij")
    phi, theta = 2 * np.pi * s, np.pi * t
    normal = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), -np.cos(theta)], -1)
    tangent = np.stack([-np.sin(phi), np.cos(phi), np.zeros_like(phi)], -1)
    count = (ns + 1) * (nt + 1)
    j, i = np.mgrid[0:nt, 0:ns]
    v00 = j * (ns + 1) + i
    indices = np.stack(
        [np.stack([v00, v00 + 1, v00 + ns + 2], -1), np.stack([v00, v00 + ns + 2, v00 + ns + 1], -1)], axis=2
    ).reshape(-1, 3)
    # Drop the zero-area triangles at the poles.
    corners = normal.reshape(-1, 3)[indices]
    area = np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1)
    indices = indices[area > 1e-12]
    return Mesh(
        positions=normal.reshape(-1, 3).astype(np.float32),
        indices=indices.astype(np.int32),
        normals=normal.reshape(-1, 3).astype(np.float32),
        tangents=np.concatenate([tangent.reshape(-1, 3), np.ones((count, 1))], 1).astype(np.float32),
        uv=(np.stack([s, t], -1).reshape(-1, 2) * uv_scale).astype(np.float32),
    )


def icosphere(level: int, *, radius=1.0, centre=(0.0, 0.0, 0.0)) -> Mesh:
    """A sphere of ``radius`` about ``centre`` from the regular icosahedron, each triangle split
    into four ``level`` times with the new (edge-midpoint) vertices pushed onto the sphere:
    20·4^level triangles, counter-clockwise seen from outside, every vertex exactly on the sphere
    (float64 positions), radial unit normals, no uv. The inscribed polyhedron: its faces lie
    within the sphere, its smallest face distance from the centre being the tessellation's error."""
    if isinstance(level, bool) or not isinstance(level, (int, np.integer)) or not 0 <= level <= 10:
        raise UsageError(f"level must be a whole number in 0..10, not {level!r}")
    golden = (1 + 5**0.5) / 2
    unit = np.array(
        [[-1, golden, 0], [1, golden, 0], [-1, -golden, 0], [1, -golden, 0], [0, -1, golden], [0, 1, golden],
         [0, -1, -golden], [0, 1, -golden], [golden, 0, -1], [golden, 0, 1], [-golden, 0, -1], [-golden, 0, 1]],
        np.float64,
    )  # fmt: skip
    faces = np.array(
        [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6],
         [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10],
         [8, 6, 7], [9, 8, 1]],
        np.int64,
    )  # fmt: skip
    unit /= np.linalg.norm(unit, axis=1, keepdims=True)
    for _ in range(int(level)):
        edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
        unique, inverse = np.unique(edges, axis=0, return_inverse=True)
        middle = unit[unique].mean(axis=1)
        middle /= np.linalg.norm(middle, axis=1, keepdims=True)
        ab, bc, ca = inverse.reshape(3, -1) + len(unit)
        unit = np.concatenate([unit, middle])
        a, b, c = faces.T
        faces = np.concatenate([np.stack(k, 1) for k in ((a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca))])
    return Mesh(
        positions=float(radius) * unit + np.asarray(centre, np.float64),
        indices=faces.astype(np.int32),
        normals=unit,
    )


def preview_scenes(normal_map, *, size=192, light=None, material=Material()):
    """Three scenes carrying ``normal_map``: a plane, a sphere and a torus.

    Parameters
    ----------
    normal_map : (H, W, 3) array_like
        Tangent-space unit normals.
    size : int
        Width and height of each picture.
    light : Light, optional
        Default a point light up, right and in front.
    material : Material

    Returns
    -------
    (Scene, Scene, Scene)
        Plane, sphere, torus.
    """
    from ..torus import tessellate_torus

    light = light or Light((2.5, -4.0, 3.0))
    front = Camera(eye=(0, -3.4, 0), target=(0, 0, 0), up=(0, 0, 1), fov=40, width=size, height=size)
    above = Camera(eye=(0, -3.0, 2.2), target=(0, 0, 0), up=(0, 0, 1), fov=40, width=size, height=size)
    plane = quad((-1, 0, -1), (2, 0, 0), (0, 0, 2))  # N = X × Z = −Y, towards the eye; B = +Z
    sphere = uv_sphere()
    torus = tessellate_torus(1.0, 0.42, segments=(96, 48), uv_scale=(3.0, 1.0))
    return (
        Scene("plane", front, plane, normal_map, light, material),
        Scene("sphere", front, sphere, normal_map, light, material),
        Scene("torus", above, torus, normal_map, light, material),
    )


class TessellationCheck(NamedTuple):
    """How a tessellated torus render differs from the exact ray cast (``verify_torus_tessellation``)."""

    #: Largest distance from a mesh hit to the true surface, in pixels at that depth.
    max_pixels: float
    #: Pixels hit by one and not the other.
    mismatched: int
    #: Of those, pixels farther than one pixel from the exact silhouette (should be 0).
    off_silhouette: int


def verify_torus_tessellation(mesh, camera: Camera, *, backend=None, queue=None) -> TessellationCheck:
    """Cast the camera's pixel-centre rays at the mesh and at the exact torus and compare."""
    from .. import raycast
    from ..torus_distance import distance_to_torus
    from .analytic import cast_torus

    origins, directions = camera.rays()
    origins, directions = origins.reshape(-1, 3), directions.reshape(-1, 3)
    hits = raycast.cast(raycast.build(mesh.positions, mesh.indices), origins, directions, backend=backend, queue=queue)
    exact = cast_torus(origins, directions, major=mesh.major, minor=mesh.minor) >= 0
    points = origins[hits.hit].astype(np.float64) + hits.t[hits.hit, None] * directions[hits.hit]
    forward = camera.basis()[0]
    depth = (points - np.asarray(camera.eye)) @ forward
    pixels = distance_to_torus(points, major=mesh.major, minor=mesh.minor) / camera.pixel_footprint(depth)
    mismatch = (hits.hit != exact).reshape(camera.height, camera.width)
    mask = exact.reshape(camera.height, camera.width)
    padded = np.pad(mask, 1, mode="edge")
    windows = [
        padded[1 + dy : 1 + dy + camera.height, 1 + dx : 1 + dx + camera.width]
        for dy in (-1, 0, 1)
        for dx in (-1, 0, 1)
    ]
    band = np.any(windows, axis=0) & ~np.all(windows, axis=0)
    # The silhouette may lie just outside the frame: border pixels count as on it.
    band[[0, -1], :] = True
    band[:, [0, -1]] = True
    return TessellationCheck(
        float(pixels.max()) if len(pixels) else 0.0, int(mismatch.sum()), int((mismatch & ~band).sum())
    )


class AutoTessellation(NamedTuple):
    """What ``segments="auto"`` chose for the torus and how it was checked (``build_scene``)."""

    segments: tuple  #: (n_s, n_t) chosen: chord error below half a pixel
    chord_error: float  #: the largest distance that keeps, in the scene's units
    fine_segments: tuple  #: (n_s, n_t) at tolerance 0.001, for comparison
    check: TessellationCheck  #: the chosen mesh's render against the exact ray cast


class BuiltScene(NamedTuple):
    """A sample scene (or a mesh file's) ready for ``render``: ``build_scene``'s result."""

    scenes: tuple  #: the ``Scene`` objects, left to right (``side_by_side`` of their renders)
    folded_vertices: int | None  #: where a displaced torus folds (None: not displaced)
    tessellation: AutoTessellation | None  #: the torus's automatic tessellation (None: not chosen)


def build_scene(
    name,
    *,
    size=(256, 256),
    normal_map=None,
    material=Material(),
    eye=None,
    target=None,
    up=None,
    fov=None,
    light=None,
    directional=False,
    tangents="analytic",
    segments: str | tuple[int, ...] = "auto",
    height=None,
    displace=None,
    backend=None,
    queue=None,
) -> BuiltScene:
    """The scene ``normaltools render NAME`` draws: a name of ``choices.SCENES`` or a mesh file.

    Parameters
    ----------
    name : str or path
        wall, two-planes, torus, bump-vs-displaced, mirrored, or a .glb/.gltf/.obj/.ply file.
    size : (int, int)
        Width and height of each picture in pixels.
    normal_map : (H, W, 3) array_like, optional
        Decoded tangent-space normals; default: each scene's own (the brick map; none on a mesh).
    material : Material
    eye : 3 floats, optional
        The camera's position (default the scene's camera's, as for the three below).
    target : 3 floats, optional
        The point the camera looks at.
    up : 3 floats, optional
        The camera's up direction.
    fov : float, optional
        The vertical field of view in degrees.
    light : 3 floats, optional
        A point light there (with ``directional``, the direction towards the light).
    directional : bool
        The light is directional (the scene's own light's position becomes its direction).
    tangents : {"analytic", "lengyel", "mikktspace"}
        The torus's vertex frames (``choices.TANGENT_FRAMES``).
    segments : "auto", "exact" or (n_s, n_t)
        The torus's tessellation: half a pixel of chord error (checked against the exact ray
        cast), the analytic ray-cast torus, or fixed.
    height : (H, W) array_like, optional
        Torus and bump-vs-displaced: the height map, displaced by ``displace`` (given together).
    displace : float, optional
        The displacement's ``scale`` (``displace_torus``).
    backend : {"auto", "opencl", "numpy"}, optional
        As everywhere.
    queue : pyopencl.CommandQueue, optional

    Returns
    -------
    BuiltScene
        The scenes, left to right, and what building them found (folds, the tessellation chosen).
    """
    from pathlib import Path

    from ..io.mesh import MESH_FORMATS

    mesh_file = Path(str(name)).suffix.lower() in MESH_FORMATS
    if not mesh_file and name not in SCENE_NAMES:
        raise UsageError(f"unknown scene {name!r}; choose one of {', '.join(SCENE_NAMES)} or a mesh file")
    if (height is None) != (displace is None):
        raise UsageError("height and displace go together: give both, or neither")
    if height is not None and name not in ("torus", "bump-vs-displaced"):
        raise UsageError("height and displace apply to the torus and bump-vs-displaced scenes")
    compute: dict[str, Any] = {"backend": backend, "queue": queue}
    size = tuple(size)
    kwargs: dict[str, Any] = {"size": size, "material": material}
    folded, tessellation = None, None

    def camera_for(default: Camera) -> Camera:
        return Camera(
            eye=default.eye if eye is None else eye,
            target=default.target if target is None else target,
            up=default.up if up is None else up,
            fov=default.fov if fov is None else fov,
            width=size[0],
            height=size[1],
        )

    if name == "wall":
        scenes = [wall_scene(normal_map=normal_map, **kwargs)]
    elif name == "two-planes":
        scenes = list(two_planes_scenes(normal_map=normal_map, **kwargs))
    elif name == "mirrored":
        scenes = list(mirrored_scenes(normal_map=normal_map, **kwargs))
    elif name == "torus":
        camera = camera_for(torus_camera(size))
        scene = torus_scene(
            segments=segments, tangents=tangents, normal_map=normal_map, camera=camera, **kwargs, **compute
        )
        if height is not None:
            from ..displacement import displace_torus

            if isinstance(segments, str) and segments == "exact":
                raise UsageError("segments 'exact' draws the undisplaced analytic torus; give (n_s, n_t) or 'auto'")
            assert isinstance(scene.surface, Mesh)  # tessellated: "exact" is refused above
            displaced = displace_torus(scene.surface, height, scale=displace, **compute)
            scene = scene.replace(surface=displaced.mesh)
            folded = displaced.folded_count
        if isinstance(segments, str) and segments == "auto":
            from ..torus import torus_segments_for_tolerance

            chosen, epsilon = torus_segments_for_camera(camera, TORUS["major"], TORUS["minor"])
            fine = torus_segments_for_tolerance(TORUS["major"], TORUS["minor"], 0.001)
            check = verify_torus_tessellation(torus_mesh(chosen, **compute), camera, **compute)
            tessellation = AutoTessellation(tuple(chosen), epsilon, tuple(fine), check)
        scenes = [scene]
    elif name == "bump-vs-displaced":
        extra = {} if isinstance(segments, str) and segments in ("auto", "exact") else {"segments": segments}
        scenes = list(
            bump_vs_displaced_scenes(
                height=height,
                scale=displace or 0.25,
                camera=camera_for(torus_camera(size)),
                **extra,
                **kwargs,
                **compute,
            )
        )
    else:
        from ..frames import with_missing_normals
        from ..io import read_mesh

        contents = read_mesh(name)  # a glTF without NORMAL is drawn flat, as the spec says
        mesh = with_missing_normals(contents.mesh, contents.missing_normals, **compute)
        try:
            scene = mesh_scene(mesh, normal_map=normal_map, **kwargs, **compute)
        except InvalidDataError as error:  # a mesh with nothing to render: said with its file's name
            raise InvalidDataError(f"{name}: {error}") from None
        scenes = [scene.replace(camera=camera_for(scene.camera))]
    if light is not None:
        scenes = [s.replace(light=Light(tuple(light), directional=directional)) for s in scenes]
    elif directional:
        scenes = [s.replace(light=Light(s.light.position, directional=True)) for s in scenes]
    if name in ("wall", "two-planes", "mirrored"):
        scenes = [s.replace(camera=camera_for(s.camera)) for s in scenes]
    return BuiltScene(tuple(scenes), folded, tessellation)
