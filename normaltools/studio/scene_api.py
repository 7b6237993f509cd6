"""The studio's API for the lit 3D view: scenes (meshes with their tangent frames), cameras,
lights and materials as ``normaltools render`` builds them, and the normal map's texels.

Both answers are one binary *pack* (``pack_arrays``), little-endian::

    uint32  n          length of the JSON header in bytes (a multiple of 4)
    n bytes JSON       UTF-8, padded with spaces; "arrays": {name: {"offset", "dtype", "shape"}}
    arrays             each at 4 + n + its "offset" (a multiple of 4: offsets count from the
                       end of the header), C order, dtype "float32" or "uint32"

``POST /api/scene`` body ``{"scene": "wall"|"torus"|"plane"|"sphere"|<mesh document id>,
"tangents": "analytic"|"lengyel"|"mikktspace", "width": W, "height": H, "uv_scale": [a, b]}``
→ arrays ``positions`` (V, 3), ``normals`` (V, 3), ``tangents`` (V, 4: xyz and the sign w),
``uv`` (V, 2) float32 and ``indices`` (T, 3) uint32 — the mesh ``render`` draws — and in the
header ``camera`` {eye, target, up, fov, width, height}, ``light`` {position, directional,
color}, ``material`` {ambient, diffuse, specular, shininess, albedo, specular_color},
``background``, ``bounds`` {centre, radius}, ``triangles`` and ``name``.

``GET /api/normalmap?id=<normal document>|brick`` → arrays ``level0`` … ``level{K}``, float32
(H_k, W_k, 3): the decoded map (``codec.decode_normals``, as ``normaltools render --normal-map``
reads a file) and ``mips.normal_mip_chain(..., border="wrap", filter="box")``'s levels, the
chain ``render`` samples trilinearly; header ``levels`` (K + 1), ``width``, ``height``.
"""

from __future__ import annotations

import json
import math

import numpy as np

from ..errors import UsageError
from ..frames import Mesh
from .server import Response, Studio, StudioError, route

__all__ = [
    "MAX_VIEW_SIZE",
    "SCENE_NAMES",
    "closed_outward",
    "normalmap",
    "pack_arrays",
    "scene",
    "scene_pack",
    "studio_normal_maps",
    "studio_scene",
    "unpack_arrays",
]

#: Scenes the view draws besides a user's mesh: render's wall and torus, preview's plane and sphere.
SCENE_NAMES = ("wall", "torus", "plane", "sphere")

#: Largest view size the scene route builds for (the torus's tessellation grows with it).
MAX_VIEW_SIZE = 8192


def pack_arrays(header: dict, arrays: dict) -> bytes:
    """One pack (the layout in the module notes) of ``header`` and named arrays."""
    described, offset, blobs = {}, 0, []
    for name, array in arrays.items():
        array = np.ascontiguousarray(array)
        if array.dtype not in (np.float32, np.uint32):
            raise TypeError(f"{name}: a pack holds float32 or uint32 arrays, not {array.dtype}")
        described[name] = {"offset": offset, "dtype": str(array.dtype), "shape": list(array.shape)}
        blobs.append(array.astype(array.dtype.newbyteorder("<"), copy=False).tobytes())
        offset += len(blobs[-1])  # 4-byte elements: every offset stays a multiple of 4
    text = json.dumps({**header, "arrays": described}, allow_nan=False).encode()
    text += b" " * (-len(text) % 4)
    return np.uint32(len(text)).astype("<u4").tobytes() + text + b"".join(blobs)


def unpack_arrays(data: bytes) -> tuple[dict, dict]:
    """The header and arrays of a pack (for tests and tools)."""
    length = int(np.frombuffer(data[:4], "<u4")[0])
    header = json.loads(data[4 : 4 + length])
    arrays = {}
    for name, entry in header["arrays"].items():
        count = math.prod(entry["shape"])
        dtype = np.dtype(entry["dtype"]).newbyteorder("<")
        arrays[name] = np.frombuffer(data, dtype, count, 4 + length + entry["offset"]).reshape(entry["shape"])
    return header, arrays


def _mesh_of(document) -> Mesh:
    """A mesh document's ``Mesh`` with normals: the file's rule for missing ones (as ``render``)."""
    from ..frames import with_missing_normals

    contents = document.mesh
    if isinstance(contents, Mesh):
        return with_missing_normals(contents, "smooth")
    return with_missing_normals(contents.mesh, contents.missing_normals)


def studio_scene(studio: Studio | None, name: str, *, size=(512, 512), tangents="analytic", compute=None):
    """The ``render.Scene`` the view draws (no normal map): ``build_scene``'s wall, the torus of
    ``torus_scene`` (``--segments auto`` for this camera and size, ``tangents``), the plane and
    sphere of ``preview_scenes``, or a mesh document framed as ``render`` frames a mesh file,
    with MikkTSpace tangents (the baker's basis) where the file has none."""
    from ..render import build_scene, mesh_scene, preview_scenes, torus_scene

    compute = compute or {}
    width, height = size
    if name == "wall":
        return build_scene("wall", size=size, **compute).scenes[0]
    if name == "torus":
        # build_scene's torus without the check against the exact ray cast (a second full cast)
        return torus_scene(size=size, segments="auto", tangents=tangents, **compute)
    if name in ("plane", "sphere"):
        scene = preview_scenes(None, size=max(width, height))[SCENE_NAMES.index(name) - 2]
        camera = scene.camera
        from ..raycast import Camera

        return scene.replace(camera=Camera(camera.eye, camera.target, camera.up, camera.fov, width, height))
    if studio is None:
        raise UsageError(f"unknown scene {name!r}")
    document = studio.document(name, kind="mesh")
    mesh = _mesh_of(document)
    if mesh.tangents is None and mesh.uv is not None:
        from ..mikktspace import mikktspace_mesh

        mesh, _, _ = mikktspace_mesh(mesh, **compute)
    scene = mesh_scene(mesh, size=size, **compute)
    return scene.replace(name=document.name)


def closed_outward(positions, indices) -> bool:
    """Whether a mesh bounds a solid, wound outward: with its corners welded by position (to
    2⁻²⁰ of its size, as the viewer welds them), every directed edge appears exactly once and its
    reverse exactly once (closed and consistently oriented), and its signed volume is positive.
    From an eye outside such a mesh no back face is ever the nearest surface, so the interactive
    frames may cull back faces (the picture does not change; docs/studio.md, "The 3D view")."""
    positions = np.asarray(positions, np.float64)
    indices = np.asarray(indices, np.int64).reshape(-1, 3)
    if len(indices) == 0:
        return False
    size = max(float(np.ptp(positions, axis=0).max()), 1e-30)
    _, welded = np.unique(np.round(positions / (size * 2.0**-20)), axis=0, return_inverse=True)
    corners = welded.reshape(-1)[indices]
    edges = np.concatenate([corners[:, [0, 1]], corners[:, [1, 2]], corners[:, [2, 0]]])
    if np.any(edges[:, 0] == edges[:, 1]):
        return False
    directed, counts = np.unique(edges, axis=0, return_counts=True)
    if np.any(counts != 1):
        return False
    reverse = np.unique(edges[:, ::-1], axis=0)
    if len(reverse) != len(directed) or not np.array_equal(directed, reverse):
        return False
    a, b, c = (positions[indices[:, k]] for k in range(3))
    return bool(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() > 0)


def scene_pack(scene, *, uv_scale=(1.0, 1.0)) -> bytes:
    """The pack of a scene's mesh, camera, light and material (``POST /api/scene``'s answer)."""
    mesh = scene.surface
    assert isinstance(mesh, Mesh) and mesh.normals is not None and mesh.tangents is not None and mesh.uv is not None
    positions = np.asarray(mesh.positions, np.float32)
    low, high = positions.min(axis=0).astype(np.float64), positions.max(axis=0).astype(np.float64)
    camera, light, material = scene.camera, scene.light, scene.material
    uv = np.asarray(mesh.uv, np.float32)
    if tuple(uv_scale) != (1.0, 1.0):
        uv = (uv * np.asarray(uv_scale, np.float32)).astype(np.float32)
    header = {
        "format": "normaltools-scene/1",
        "name": scene.name,
        "triangles": int(len(mesh.indices)),
        "camera": {
            "eye": list(camera.eye),
            "target": list(camera.target),
            "up": list(camera.up),
            "fov": float(camera.fov),
            "width": camera.width,
            "height": camera.height,
        },
        "light": {"position": list(light.position), "directional": bool(light.directional), "color": list(light.color)},
        "material": {
            "ambient": material.ambient,
            "diffuse": material.diffuse,
            "specular": material.specular,
            "shininess": material.shininess,
            "albedo": list(material.albedo),
            "specular_color": list(material.specular_color),
        },
        "background": [float(c) for c in scene.background],
        "bounds": {"centre": list((low + high) / 2), "radius": float(np.linalg.norm(high - low) / 2)},
        "uv_scale": [float(s) for s in uv_scale],
        "closed": closed_outward(positions, mesh.indices),
    }
    arrays = {
        "positions": positions,
        "normals": np.asarray(mesh.normals, np.float32),
        "tangents": np.asarray(mesh.tangents, np.float32),
        "uv": uv,
        "indices": np.asarray(mesh.indices, np.int64).astype(np.uint32),
    }
    return pack_arrays(header, arrays)


def _size(options) -> tuple[int, int]:
    size = []
    for key in ("width", "height"):
        value = options.get(key, 512)
        if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= MAX_VIEW_SIZE:
            raise StudioError(400, f"{key} must be a whole number in 1..{MAX_VIEW_SIZE}, not {value!r}")
        size.append(value)
    return size[0], size[1]


@route("POST", "/api/scene")
def scene(studio: Studio, request) -> Response:
    """``POST /api/scene``: the scene pack (the module notes) of a sample scene or a mesh document."""
    from ..choices import TANGENT_FRAMES

    options = request.json()
    allowed = {"scene", "tangents", "width", "height", "uv_scale"}
    unknown = set(options) - allowed
    if unknown:
        raise StudioError(400, f"unknown options {', '.join(sorted(unknown))}; known: {', '.join(sorted(allowed))}")
    name = options.get("scene", "wall")
    if not isinstance(name, str):
        raise StudioError(400, f"scene must be one of {', '.join(SCENE_NAMES)} or a mesh document's id")
    tangents = options.get("tangents", "analytic")
    if tangents not in TANGENT_FRAMES:
        raise StudioError(400, f"tangents must be one of {', '.join(TANGENT_FRAMES)}, not {tangents!r}")
    uv_scale = options.get("uv_scale", [1.0, 1.0])
    if (
        not isinstance(uv_scale, list)
        or len(uv_scale) != 2
        or not all(isinstance(s, (int, float)) and not isinstance(s, bool) and 0 < s < 1e6 for s in uv_scale)
    ):
        raise StudioError(400, f"uv_scale must be two positive numbers, not {uv_scale!r}")
    size = _size(options)
    if name not in SCENE_NAMES and name not in studio.documents:
        raise StudioError(404, f"no scene or mesh document {name!r}; the scenes are {', '.join(SCENE_NAMES)}")
    with studio.compute_lock:
        built = studio_scene(studio, name, size=size, tangents=tangents, compute={"backend": studio.backend})
    return Response(200, scene_pack(built, uv_scale=tuple(float(s) for s in uv_scale)), "application/octet-stream")


def studio_normal_maps(studio: Studio | None, identifier: str, *, compute=None) -> list[np.ndarray]:
    """The decoded map of a normal document (or ``"brick"``: ``render``'s default brick map) and
    its ``normal_mip_chain`` (box, wrap): level 0 first, float32 (H_k, W_k, 3)."""
    from ..codec import decode_normals
    from ..mips import normal_mip_chain
    from ..render import brick_normal_map

    compute = compute or {}
    if identifier == "brick":
        normals = brick_normal_map(**compute)
    else:
        if studio is None:
            raise UsageError(f"unknown normal map {identifier!r}")
        document = studio.document(identifier, kind="normal")
        pixels = document.pixels
        if pixels is None or pixels.shape[2] < 3:
            raise StudioError(400, f"{document.name}: a normal map needs three channels")
        normals = decode_normals(pixels[:, :, :3], **compute)
    return normal_mip_chain(np.asarray(normals, np.float32), border="wrap", filter="box", **compute)


@route("GET", "/api/normalmap")
def normalmap(studio: Studio, request) -> Response:
    """``GET /api/normalmap?id=``: the pack of a normal document's (or the brick map's) decoded mip chain."""
    identifier = request.query.get("id") or "brick"
    with studio.compute_lock:
        chain = studio_normal_maps(studio, identifier, compute={"backend": studio.backend})
    header = {
        "format": "normaltools-normalmap/1",
        "id": identifier,
        "levels": len(chain),
        "width": int(chain[0].shape[1]),
        "height": int(chain[0].shape[0]),
    }
    arrays = {f"level{k}": np.asarray(level, np.float32) for k, level in enumerate(chain)}
    return Response(200, pack_arrays(header, arrays), "application/octet-stream")
