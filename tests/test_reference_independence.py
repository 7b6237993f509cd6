"""The OpenCL paths never call into ``normaltools.reference`` (issue 19, "References stay independent").

A kernel is tested against its NumPy reference; should the OpenCL path itself call reference code,
a bug there would show up on both sides of the comparison and pass. Each case here runs one public
function on the OpenCL backend with the reference package and every submodule made to raise on
import and on attribute access (the library's own bindings to them too), and checks that the
function still returns its result. The real modules are restored after each case.

Host steps both backends share live in NumPy-only library modules (``HOST_STEP_MODULES``), which
a reference may import; their own tests hold them against the original C or closed forms.

Not here, because they still use the reference on the OpenCL path (left for their owners): the
height filters' ``spectral`` (no kernel: ``height_to_normal`` runs the reference) and the recheck
of a map whose kernel slopes were not finite (the float64 reference decides); the uv rasterizer
on devices without fp64 and 64-bit atomics (``bake.rasterize_uv``); inputs with nothing to
compute (empty arrays: codec, frames, shading, png ask the reference for the empty result); and
the block codec's host paths with no kernel (``decode_blocks``, bc1/bc3n, ``blocks.external``).
"""

from __future__ import annotations

import importlib
import importlib.util
import pkgutil
import sys
import types
from pathlib import Path

import numpy as np
import pytest

import normaltools

#: The NumPy-only library modules that hold the host steps both backends share.
HOST_STEP_MODULES = [
    "frame_rules",
    "mikktspace_topology",
    "cube_texels",
    "torus_distance",
    "height_prefilter",
    "dilation",
]

#: What a case reports when it touched the reference: ``(module, attribute)``.
_touched: list[tuple[str, str]] = []


class ReferenceUsed(AssertionError):
    """An OpenCL path reached ``normaltools.reference``."""


class _ForbiddenModule(types.ModuleType):
    """Stands in for a reference module: any attribute raises ``ReferenceUsed``."""

    def __getattr__(self, name):
        if name.startswith("__"):  # repr, pickling, introspection
            raise AttributeError(name)
        _touched.append((self.__name__, name))
        raise ReferenceUsed(f"an OpenCL path used {self.__name__}.{name}")


def _forbidden_function(module_name, name):
    def forbidden(*args, **kwargs):
        _touched.append((module_name, name))
        raise ReferenceUsed(f"an OpenCL path called {module_name}.{name}")

    return forbidden


def _library_modules():
    """Every library module (the reference, the benchmarks, which compare with it, and the optional
    dask glue left out)."""
    names = [info.name for info in pkgutil.walk_packages(normaltools.__path__, "normaltools.")]
    skipped = ("normaltools.reference", "normaltools.bench", "normaltools.__main__", "normaltools.dask")
    return [importlib.import_module(name) for name in names if not name.startswith(skipped)]


def forbid_reference(monkeypatch):
    """From here on, ``normaltools.reference`` and its submodules raise, through ``sys.modules`` and
    through every library module's own binding; ``monkeypatch.undo()`` restores them."""
    modules = _library_modules()
    for info in pkgutil.walk_packages(
        importlib.import_module("normaltools.reference").__path__, "normaltools.reference."
    ):
        importlib.import_module(info.name)
    for name in [
        name for name in sys.modules if name == "normaltools.reference" or name.startswith("normaltools.reference.")
    ]:
        monkeypatch.setitem(sys.modules, name, _ForbiddenModule(name))
    for module in [normaltools, *modules]:
        for attribute, value in list(vars(module).items()):
            if isinstance(value, types.ModuleType):
                if value.__name__.startswith("normaltools.reference"):
                    monkeypatch.setattr(module, attribute, _ForbiddenModule(value.__name__))
            elif callable(value) and getattr(value, "__module__", "").startswith("normaltools.reference"):
                monkeypatch.setattr(module, attribute, _forbidden_function(value.__module__, attribute))
    _touched.clear()


@pytest.fixture
def no_reference(monkeypatch):
    forbid_reference(monkeypatch)
    yield
    monkeypatch.undo()


# --- inputs, made in NumPy ------------------------------------------------------------------------


def _height(size=(24, 20)):
    rows, columns = np.mgrid[: size[0], : size[1]]
    return (0.5 + 0.25 * np.sin(2 * np.pi * columns / size[1]) * np.cos(2 * np.pi * rows / size[0])).astype(np.float32)


def _normals(size=(24, 20)):
    rows, columns = np.mgrid[: size[0], : size[1]]
    n = np.stack(
        [0.3 * np.sin(2 * np.pi * columns / size[1]), 0.2 * np.cos(2 * np.pi * rows / size[0]), np.ones(size)], axis=-1
    )
    return (n / np.linalg.norm(n, axis=-1, keepdims=True)).astype(np.float32)


def _grid_mesh(segments=8, mirrored=False):
    """A bumpy square in the z = 0 plane with uv, v up (mirrored: the right half's u runs back)."""
    from normaltools.frames import Mesh

    u, v = np.meshgrid(np.linspace(0, 1, segments + 1), np.linspace(0, 1, segments + 1))
    z = 0.05 * np.sin(2 * np.pi * u) * np.sin(2 * np.pi * v)
    positions = np.stack([u, v, z], axis=-1).reshape(-1, 3).astype(np.float32)
    uv = np.stack([np.where(u > 0.5, 1 - u, u) if mirrored else u, v], axis=-1).reshape(-1, 2).astype(np.float32)
    rows = segments + 1
    quads = [
        (j * rows + i, j * rows + i + 1, (j + 1) * rows + i + 1, (j + 1) * rows + i)
        for j in range(segments)
        for i in range(segments)
    ]
    indices = np.array([(a, b, c) for a, b, c, _ in quads] + [(a, c, d) for a, _, c, d in quads], np.int32)
    normals = np.tile(np.float32([0, 0, 1]), (len(positions), 1))
    return Mesh(positions=positions, indices=indices, normals=normals, uv=uv)


def _rays(count=64):
    rng = np.random.default_rng(3)
    origins = np.column_stack([rng.uniform(0.1, 0.9, (count, 2)), np.ones(count)]).astype(np.float32)
    directions = np.tile(np.float32([0, 0, -1]), (count, 1))
    return origins, directions


# --- the cases: one per public function with an OpenCL path ----------------------------------------


def _run(queue, name):
    """The call of case ``name`` on ``queue``."""
    import normaltools as nt
    from normaltools import (
        bake,
        blend,
        codec,
        cubemap,
        curvature,
        displacement,
        fields,
        frames,
        inspect,
        integrate,
        mikktspace,
        mips,
        occlusion,
        raycast,
        render,
        roughness,
        shading,
        torus,
    )
    from normaltools.blocks import textures
    from normaltools.io import png

    mesh = _grid_mesh()
    compute = {"backend": "opencl", "queue": queue}
    if name == "height_to_normal":
        return nt.height_to_normal(_height(), **compute)
    if name == "height_to_normal_map":
        return nt.height_to_normal_map(_height(), bits=16, **compute)
    if name == "encode_normals":
        return codec.encode_normals(_normals(), encoding="oct", bits=16, **compute)
    if name == "decode_normals":
        return codec.decode_normals(np.full((8, 8, 3), 128, np.uint8), **compute)
    if name == "normals_from_image":
        return fields.normals_from_image(np.full((8, 8, 3), 128, np.uint8), **compute)
    if name == "blend_normals":
        return blend.blend_normals(_normals(), _normals()[::-1].copy(), **compute)
    if name == "normal_curvature":
        return curvature.normal_curvature(_normals(), scales=(1.0, 2.0), **compute)
    if name == "normal_to_height":
        return integrate.normal_to_height(_normals(), **compute)
    if name == "normal_to_height_reflect":
        return integrate.normal_to_height(_normals(), border="reflect", **compute)
    if name == "normal_mip_chain":
        return mips.normal_mip_chain(_normals(), filter="kaiser", **compute)
    if name == "normal_mip_chain_one_level":
        return mips.normal_mip_chain(_normals(), levels=1, **compute)
    if name == "encode_blocks":
        return textures.encode_blocks(_normals(), format="bc5", **compute)
    if name == "encode_blocks_bc5s":
        return textures.encode_blocks(_normals(), format="bc5s", quality="best", **compute)
    if name == "encode_blocks_bc4":
        return textures.encode_blocks(_normals()[:, :, 0] * 0.5 + 0.5, format="bc4", **compute)
    if name == "encode_blocks_bc4s":
        return textures.encode_blocks(_normals()[:, :, 1], format="bc4s", quality="best", **compute)
    if name == "mip_chain_scalar":
        return mips.mip_chain(_normals()[:, :, 2].copy(), filter="kaiser", **compute)
    if name == "encode_texture_rgba8":
        return textures.encode_texture(_normals(), format="rgba8", **compute)
    if name == "roughness_mip_chain":
        return roughness.roughness_mip_chain(mips.normal_mip_chain(_normals(), **compute), roughness=0.3, **compute)
    if name == "encode_mip_chain":
        return textures.encode_mip_chain(_normals(), format="bc5", **compute)
    if name == "normalization_cubemap":
        return cubemap.normalization_cubemap(8, **compute)
    if name == "cubemap_lookup":
        return cubemap.cubemap_lookup(cubemap.normalization_cubemap(8, **compute), _normals(), **compute)
    if name == "cubemap_error":
        return cubemap.cubemap_error(cubemap.normalization_cubemap(8, **compute), samples=1000, **compute)
    if name == "storage_floor":
        cubemap._floors.pop("unorm16", None)
        return cubemap.storage_floor("unorm16", **compute)
    if name == "choose_cubemap":
        return cubemap.choose_cubemap(2.0, storages=("unorm8",), samples=1000, **compute)
    if name == "lengyel_tangents":
        return frames.lengyel_tangents(mesh.positions, mesh.normals, mesh.uv, mesh.indices, **compute)
    if name == "fixed_up_tangents":
        return frames.fixed_up_tangents(_normals().reshape(-1, 3), up=(0, 0, 1), **compute)
    if name == "vertex_normals":
        return frames.vertex_normals(mesh.positions, mesh.indices, **compute)
    if name == "orthonormal_basis":
        return frames.orthonormal_basis(_normals())
    if name == "orthogonalize_tangents":
        tangents = np.tile(np.float32([0, 0, 1, 1]), (16, 1))
        return frames.orthogonalize_tangents(tangents, np.tile(np.float32([0, 0, 1]), (16, 1)))
    if name == "mikktspace_tangents":
        mirrored = _grid_mesh(mirrored=True)
        return mikktspace.mikktspace_tangents(
            mirrored.positions, mirrored.normals, mirrored.uv, mirrored.indices, **compute
        )
    if name == "mikktspace_mesh":
        return mikktspace.mikktspace_mesh(mesh, **compute)
    if name == "torus_surface":
        s, t = np.meshgrid(np.linspace(0, 1, 9), np.linspace(0, 1, 7))
        return torus.torus_surface(s, t, major=1.0, minor=0.25, **compute)
    if name == "tessellate_torus":
        return torus.tessellate_torus(1.0, 0.25, segments=(16, 8), **compute)
    if name == "measure_torus_error":
        return torus.measure_torus_error(torus.tessellate_torus(1.0, 0.25, segments=(16, 8), **compute))
    if name == "displace_torus":
        return displacement.displace_torus(
            torus.tessellate_torus(1.0, 0.25, segments=(32, 16), **compute), _height(), scale=0.05, **compute
        )
    if name == "bump_and_displacement":
        return displacement.bump_and_displacement(
            torus.tessellate_torus(1.0, 0.25, segments=(32, 16), **compute), _height(), scale=0.05, **compute
        )
    if name in ("build_lbvh", "build_sah"):
        return raycast.build(mesh.positions, mesh.indices, method=name[6:], **compute)
    if name == "cast":
        return raycast.cast(raycast.build(mesh.positions, mesh.indices, **compute), *_rays(), **compute)
    if name == "occluded":
        return raycast.occluded(raycast.build(mesh.positions, mesh.indices, **compute), *_rays(), **compute)
    if name in ("ambient_occlusion", "thickness"):
        bvh = raycast.build(mesh.positions, mesh.indices, **compute)
        return getattr(occlusion, name)(bvh, *_rays(), rays=8, distance=0.5, **compute)
    if name == "cast_camera":
        camera = raycast.Camera(
            eye=(0.5, 0.5, 2.0), target=(0.5, 0.5, 0.0), up=(0, 1, 0), fov=45.0, width=16, height=12
        )
        return raycast.cast_camera(raycast.build(mesh.positions, mesh.indices, **compute), camera, **compute)
    if name == "interpolate_surface":
        bvh = raycast.build(mesh.positions, mesh.indices, **compute)
        framed = bake.mesh_with_tangents(mesh, "mikktspace", **compute)[0]
        return shading.interpolate_surface(framed, raycast.cast(bvh, *_rays(), **compute), **compute)
    if name == "shade":
        framed = bake.mesh_with_tangents(mesh, "mikktspace", **compute)[0]
        bvh = raycast.build(framed.positions, framed.indices, **compute)
        surface = shading.interpolate_surface(framed, raycast.cast(bvh, *_rays(), **compute), **compute)
        return shading.shade(surface, eye=(0.5, 0.5, 2.0), normal_map=_normals(), **compute)
    if name.startswith("render_"):
        scene = name[len("render_") :]
        if scene == "torus":
            built = render.torus_scene(size=(24, 16), segments="auto", tangents="mikktspace", **compute)
        elif scene == "torus_exact":
            built = render.torus_scene(size=(24, 16), segments="exact")
        elif scene == "bump_vs_displaced":
            built = render.bump_vs_displaced_scenes(size=(24, 16), height=_height(), segments=(48, 16), **compute)[1]
        elif scene == "mirrored":
            built = render.mirrored_scenes(size=(24, 16))[0]
        elif scene == "two_planes":
            built = render.two_planes_scenes(size=(24, 16))[0]
        elif scene == "mesh":
            built = render.mesh_scene(
                render.scenes.prepare_mesh(render.uv_sphere((16, 8)), **compute), size=(24, 16), normal_map=_normals()
            )
        else:
            built = render.wall_scene(size=(24, 16), normal_map=_normals())
        cube = cubemap.normalization_cubemap(8, **compute) if scene == "wall" else None
        return render.render(
            built, shadows=True, normalize="cubemap" if cube is not None else "math", cubemap=cube, **compute
        )
    if name == "verify_torus_tessellation":
        camera = render.scenes.torus_camera((24, 16))
        segments, _ = render.torus_segments_for_camera(camera, 6.0, 2.0)
        return render.verify_torus_tessellation(
            torus.tessellate_torus(6.0, 2.0, segments=segments, **compute), camera, **compute
        )
    if name == "rasterize_uv":
        return bake.rasterize_uv(mesh.uv, mesh.indices, 16, 16, **compute)
    if name in ("bake_normals", "bake_normals_object", "bake_normals_lengyel"):
        high = _grid_mesh(24)
        return bake.bake_normals(
            mesh,
            high,
            16,
            front=0.1,
            rear=0.1,
            padding=2,
            space="object" if name.endswith("object") else "tangent",
            tangents="lengyel" if name.endswith("lengyel") else "mikktspace",
            **compute,
        )
    if name == "object_to_tangent_map":
        return bake.object_to_tangent_map(_normals((16, 16)), mesh, **compute)
    if name == "tangent_to_object_map":
        return bake.tangent_to_object_map(_normals((16, 16)), mesh, **compute)
    if name == "inspect_normal_map":
        return inspect.inspect_normal_map(codec.encode_normals(_normals(), **compute), **compute)
    if name == "repair_normal_map":
        image = codec.encode_normals(_normals(), **compute)
        return inspect.repair_normal_map(image, inspect.inspect_normal_map(image, **compute), **compute)
    if name == "curl_energies":
        return inspect.curl_energies(_normals(), **compute)
    if name == "paeth_filter":
        return png.paeth_filter(np.arange(24 * 20 * 3, dtype=np.uint8).reshape(24, 20, 3), **compute)
    if name == "png_chunks":
        return b"".join(png.png_chunks(np.arange(24 * 20 * 3, dtype=np.uint8).reshape(24, 20, 3), **compute))
    raise AssertionError(f"no case {name}")


#: One per public function with an OpenCL path (and the variants that take another path).
CASES = [
    "height_to_normal",
    "height_to_normal_map",
    "encode_normals",
    "decode_normals",
    "normals_from_image",
    "blend_normals",
    "normal_curvature",
    "normal_to_height",
    "normal_to_height_reflect",
    "normal_mip_chain",
    "normal_mip_chain_one_level",
    "encode_blocks",
    "encode_blocks_bc5s",
    "encode_blocks_bc4",
    "encode_blocks_bc4s",
    "mip_chain_scalar",
    "encode_texture_rgba8",
    "roughness_mip_chain",
    "encode_mip_chain",
    "normalization_cubemap",
    "cubemap_lookup",
    "cubemap_error",
    "storage_floor",
    "choose_cubemap",
    "lengyel_tangents",
    "fixed_up_tangents",
    "vertex_normals",
    "orthonormal_basis",
    "orthogonalize_tangents",
    "mikktspace_tangents",
    "mikktspace_mesh",
    "torus_surface",
    "tessellate_torus",
    "measure_torus_error",
    "displace_torus",
    "bump_and_displacement",
    "build_lbvh",
    "build_sah",
    "cast",
    "occluded",
    "ambient_occlusion",
    "thickness",
    "cast_camera",
    "interpolate_surface",
    "shade",
    "render_wall",
    "render_two_planes",
    "render_torus",
    "render_torus_exact",
    "render_bump_vs_displaced",
    "render_mirrored",
    "render_mesh",
    "verify_torus_tessellation",
    "rasterize_uv",
    "bake_normals",
    "bake_normals_object",
    "bake_normals_lengyel",
    "object_to_tangent_map",
    "tangent_to_object_map",
    "inspect_normal_map",
    "repair_normal_map",
    "curl_energies",
    "paeth_filter",
    "png_chunks",
]


@pytest.mark.parametrize("name", CASES)
def test_opencl_path_runs_with_the_reference_made_to_raise(name, queue, no_reference):
    result = _run(queue, name)
    assert result is not None
    assert not _touched, f"the OpenCL path used the reference and hid the error: {_touched}"


def test_writers_run_with_the_reference_made_to_raise(queue, no_reference, tmp_path, monkeypatch):
    """The PNG writer (its Paeth filter on OpenCL) and the streamed height → normal conversion,
    through files, on the default device."""
    from normaltools.io import write_image
    from normaltools.stream import stream_height_to_normal_map

    monkeypatch.setenv("NORMALTOOLS_BACKEND", "opencl")
    written = write_image(tmp_path / "normals.png", np.arange(24 * 20 * 3, dtype=np.uint8).reshape(24, 20, 3))
    assert written.stat().st_size > 0
    heights = tmp_path / "height.png"
    write_image(heights, (_height() * 65535).astype(np.uint16))
    assert stream_height_to_normal_map(heights, tmp_path / "streamed.png", band_rows=8, backend="opencl") is not None
    assert (tmp_path / "streamed.png").stat().st_size > 0
    assert not _touched, f"the OpenCL path used the reference and hid the error: {_touched}"


def test_a_one_level_mip_chain_is_level_zero_on_both_backends(queue):
    """The OpenCL path returns level 0 itself where there is nothing to filter (it had asked the
    reference for it): the same bits as the NumPy backend."""
    from normaltools import mips

    normals = _normals()
    kernel = mips.normal_mip_chain(normals, levels=1, queue=queue)
    reference = mips.normal_mip_chain(normals, levels=1, backend="numpy")
    assert len(kernel) == len(reference) == 1 and kernel[0].dtype == reference[0].dtype == np.float32
    np.testing.assert_array_equal(kernel[0], reference[0])
    one_texel = mips.normal_mip_chain(normals[:1, :1], queue=queue)
    np.testing.assert_array_equal(one_texel[0], mips.normal_mip_chain(normals[:1, :1], backend="numpy")[0])


@pytest.mark.parametrize("name", HOST_STEP_MODULES)
def test_host_step_modules_are_numpy_only(name):
    """They import neither the OpenCL runtime nor pyopencl nor a reference (STYLE §13: no import
    that runs back up)."""
    import ast

    source = Path(importlib.util.find_spec(f"normaltools.{name}").origin).read_text(encoding="utf-8")
    imported = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            imported |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            imported.add("." * node.level + (node.module or ""))
    allowed = {"__future__", "enum", "typing", ".frame_rules"}
    assert all(module in allowed or module.split(".")[0] in ("numpy", "scipy") for module in imported), imported


def test_the_forbidden_reference_raises_and_is_restored(monkeypatch):
    """The trick itself: inside, the reference raises on import and on use; afterwards it works."""
    from normaltools import frames

    real = importlib.import_module("normaltools.reference.frames")
    forbid_reference(monkeypatch)
    with pytest.raises(ReferenceUsed):
        from normaltools.reference import frames as forbidden  # noqa: F401
    codec = importlib.import_module("normaltools.reference.codec")
    with pytest.raises(ReferenceUsed):
        codec.encode_normals(np.zeros((1, 1, 3)))
    with pytest.raises(ReferenceUsed):
        frames.reference.lengyel_tangents(None, None, None, None)
    _touched.clear()
    monkeypatch.undo()
    from normaltools.reference import frames as restored

    assert restored is real and frames.reference is real
    assert restored.orthonormal_basis(np.float32([[0, 0, 1]]))[0].shape == (1, 3)
