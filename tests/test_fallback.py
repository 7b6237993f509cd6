"""A kernel whose proof fails: the NumPy reference in its place, one warning, never a crash.

``NORMALTOOLS_PROOF_CRASH`` makes the prover (the child process that builds each program variant
first) kill itself with SIGSEGV for the programs it names, as a crashing device compiler would.
Each test that sets it gets a private verdict cache, a fresh prover and a cleared program cache,
so the fake failures stay in the test. Also here: the vector-width ladder, and the enumeration of
every program variant (``runtime.program_variants``) against what the library builds.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from comparison import assert_equal

from normaltools import runtime
from normaltools.errors import KernelUnavailableError, OpenCLUnavailableError, UsageError


@pytest.fixture
def crash(monkeypatch, tmp_path):
    """``crash("name")`` or ``crash("name:-DOPTION")``: from now on the named programs' proofs
    crash. Verdicts go to a private cache, a new prover starts with the hook, and the programs,
    verdicts and warnings this process has seen are forgotten (so each program is proven again)."""
    monkeypatch.setenv(runtime.CACHE_ENV, str(tmp_path / "cache"))
    monkeypatch.setenv(runtime.FALLBACK_ENV, "numpy")  # the library's default (conftest sets error)
    monkeypatch.setattr(runtime, "_prover", None)
    monkeypatch.setattr(runtime, "_verdicts", {})
    monkeypatch.setattr(runtime, "_warned", set())
    runtime.clear_program_cache()

    def set_crash(programs):
        monkeypatch.setenv(runtime.PROOF_CRASH_ENV, programs)
        if runtime._prover is not None:  # a prover started before reads the hook no more
            runtime._prover.close()
            runtime._prover = None

    yield set_crash
    if runtime._prover is not None:
        runtime._prover.close()
    runtime.clear_program_cache()  # nothing built under the hook outlives the test


def _warnings(caplog):
    return [record.getMessage() for record in caplog.records if record.levelno >= logging.WARNING]


def _assert_identical(actual, expected):
    """Arrays equal bit for bit (dtype and shape too), through tuples, lists and bytes."""
    if isinstance(expected, (bytes, str)):
        assert actual == expected
    elif isinstance(expected, (tuple, list)):
        assert type(actual) is type(expected) and len(actual) == len(expected)
        for a, e in zip(actual, expected):
            _assert_identical(a, e)
    else:
        assert_equal(actual, expected)


# --- the representative calls -------------------------------------------------------------------


def _heights():
    rows, cols = np.mgrid[0:21, 0:34]
    return np.rint(255 * (0.5 + 0.5 * np.sin(rows / 3.0) * np.cos(cols / 5.0))).astype(np.uint8)


def _normals(seed=0, shape=(13, 17)):
    rng = np.random.default_rng(seed)
    normals = rng.normal(size=shape + (3,)) + [0, 0, 2.5]
    return (normals / np.linalg.norm(normals, axis=-1, keepdims=True)).astype(np.float32)


def _height_map(**compute):
    from normaltools import height_to_normal_map

    return height_to_normal_map(_heights(), **compute)


def _encode(**compute):
    from normaltools import encode_normals

    return encode_normals(_normals(), encoding="oct", bits=16, **compute)


def _decode(**compute):
    from normaltools import decode_normals

    rgb = np.rint(255 * (_normals() * 0.5 + 0.5)).astype(np.uint8)
    return decode_normals(rgb, return_invalid=True, **compute)


def _cubemap(**compute):
    from normaltools.cubemap import normalization_cubemap

    return normalization_cubemap(16, storage="unorm16", **compute)


def _blend(**compute):
    from normaltools.blend import blend_normals

    return blend_normals(_normals(1), _normals(2, (5, 7)), method="rnm", **compute)


def _wall():
    from normaltools import raycast
    from normaltools.render.scenes import quad

    mesh = quad((-1, -1, 0), (2, 0, 0), (0, 2, 0), segments=(3, 2))
    return mesh, raycast.build(mesh.positions, mesh.indices, backend="numpy")


def _ray_cast(**compute):
    from normaltools import raycast

    _, bvh = _wall()
    rng = np.random.default_rng(3)
    origins = np.tile(np.float32([0, 0, 3]), (40, 1))
    directions = (rng.uniform(-0.5, 0.5, (40, 3)) + [0, 0, -1]).astype(np.float32)
    return tuple(raycast.cast(bvh, origins, directions, **compute))


def _render(**compute):
    from normaltools.render import render
    from normaltools.render.scenes import wall_scene

    scene = wall_scene(size=(24, 16), normal_map=_normals(4, (16, 16)))
    result = render(scene, **compute)
    return result.image, result.coverage


def _png(**compute):
    from normaltools.io.png import png_chunks

    pixels = np.rint(255 * (_normals(5, (9, 23)) * 0.5 + 0.5)).astype(np.uint8)
    return b"".join(png_chunks(pixels, **compute))


def _png_by_bands(**compute):
    from normaltools.io.png import PngWriter

    pixels = np.rint(65535 * (_normals(6, (12, 11)) * 0.5 + 0.5)).astype(np.uint16)
    writer = PngWriter(11, 12, 3, np.uint16, **compute)
    data = b"".join(b"".join(writer.write(pixels[start : start + 5])) for start in range(0, 12, 5))
    assert writer.complete
    return data


@dataclasses.dataclass(frozen=True)
class Case:
    kernel: str  # the kernels/<kernel>.cl whose proof crashes
    run: object  # run(backend=..., queue=...) → what to compare


CASES = {
    "height2normal map": Case("height", _height_map),
    "codec encode": Case("codec", _encode),
    "codec decode": Case("codec", _decode),
    "cube map build": Case("cubemap", _cubemap),
    "blend": Case("blend", _blend),
    "ray cast": Case("raycast", _ray_cast),
    "render": Case("render", _render),
    "PNG writer": Case("png", _png),
    "PNG writer by bands": Case("png", _png_by_bands),
}


@pytest.mark.parametrize("case", CASES.values(), ids=CASES)
def test_a_kernel_whose_proof_crashes_gives_the_numpy_result_with_one_warning(case, queue, crash, caplog):
    expected = case.run(backend="numpy")
    crash(case.kernel)
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="normaltools"):
        actual = case.run(queue=queue)
    _assert_identical(actual, expected)
    said = _warnings(caplog)
    assert len(said) == 1, said
    assert f"kernels/{case.kernel}.cl" in said[0] and "using the NumPy reference instead" in said[0]
    assert "crashed (SIGSEGV)" in said[0]
    with pytest.raises(KernelUnavailableError, match=f"kernels/{case.kernel}.cl") as raised:
        case.run(backend="opencl", queue=queue)
    assert raised.value.program == case.kernel


def test_replaced_heights_are_said_once_when_the_kernel_falls_back(queue, crash, caplog):
    from normaltools import height_to_normal_map

    heights = _heights().astype(np.float32) / 255
    heights[3, 4] = np.nan
    expected = height_to_normal_map(heights, replace_nonfinite=0.5, backend="numpy")
    crash("height")
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="normaltools"):
        assert_equal(height_to_normal_map(heights, replace_nonfinite=0.5, queue=queue), expected)
    said = _warnings(caplog)
    assert len(said) == 2 and said.count("replaced 1 non-finite heights by 0.5") == 1, said
    assert any("kernels/height.cl" in line for line in said)


def test_the_environment_asking_for_opencl_raises_too(queue, crash, monkeypatch):
    crash("codec")
    monkeypatch.setenv(runtime.BACKEND_ENV, "opencl")
    with pytest.raises(KernelUnavailableError):
        _encode(queue=queue)


def test_the_error_policy_raises_where_auto_would_fall_back(queue, crash, monkeypatch):
    from normaltools import height_to_normal

    crash("height")
    monkeypatch.setenv(runtime.FALLBACK_ENV, "error")
    with pytest.raises(KernelUnavailableError, match="kernels/height.cl"):
        height_to_normal(_heights(), queue=queue)
    monkeypatch.setenv(runtime.FALLBACK_ENV, "sometimes")
    with pytest.raises(UsageError, match="NORMALTOOLS_FALLBACK must be one of numpy, error"):
        height_to_normal(_heights(), queue=queue)


# --- the default device: the first whose compiler builds ---------------------------------------


@pytest.fixture
def no_device_named(monkeypatch):
    for name in (runtime.DEVICE_ENV, "PYOPENCL_CTX", runtime.BACKEND_ENV):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setattr(runtime, "_default_queues", {})
    monkeypatch.setattr(runtime, "_warned_fallback", False)


def test_a_device_whose_compiler_builds_nothing_is_passed_over(crash, no_device_named, monkeypatch):
    devices = [device for _, _, device in runtime.opencl_devices()]
    if len(devices) < 2:
        pytest.fail("this test needs two OpenCL devices; the test extra installs PoCL and Intel's runtime")
    first = sorted(devices, key=lambda device: runtime.registered_by_normaltools(device.platform))[0]
    # The canary fails on the first device only: its proof is made to fail through the verdict cache.
    real = runtime.compiler_works
    monkeypatch.setattr(
        runtime,
        "compiler_works",
        lambda device: runtime.Verdict(False, "unknown target CPU") if device == first else real(device),
    )
    chosen = runtime.default_device()
    assert chosen != first and runtime.compiler_works(chosen).ok
    assert runtime.default_queue().device == chosen


def test_where_no_compiler_builds_auto_uses_numpy_with_one_warning(crash, no_device_named, caplog):
    from normaltools import height_to_normal

    crash("copy")  # the canary crashes on every device: no device builds programs
    with caplog.at_level(logging.WARNING, logger="normaltools"):
        normals = height_to_normal(_heights())
        height_to_normal(_heights())
    warnings = [record.getMessage() for record in caplog.records if record.levelno == logging.WARNING]
    assert len(warnings) == 1, warnings
    assert "no OpenCL device builds programs here" in warnings[0] and "using the NumPy reference" in warnings[0]
    assert_equal(normals, height_to_normal(_heights(), backend="numpy"))
    with pytest.raises(OpenCLUnavailableError, match="no OpenCL device builds programs here"):
        height_to_normal(_heights(), backend="opencl")


def test_a_proof_that_crashed_is_kept_and_said_once(queue, crash, caplog):
    crash("blend")
    expected = _blend(backend="numpy")
    with caplog.at_level(logging.WARNING, logger="normaltools"):
        for _ in range(3):
            _assert_identical(_blend(queue=queue), expected)
    assert len(_warnings(caplog)) == 1
    failed = [record for record in runtime.known_verdicts() if record["program"] == "blend"]
    assert failed and not any(record["ok"] for record in failed)
    assert all("crashed" in record["reason"] for record in failed)


def test_the_vector_width_ladder_takes_8_lanes_where_16_crash(queue, crash, monkeypatch, caplog):
    from normaltools import height

    expected = _height_map(queue=queue)  # this host's own width
    crash("height:-DVECTOR_WIDTH=16")
    monkeypatch.setattr(runtime, "vector_widths", lambda device: (16, 8))
    defines = height.kernel_defines("sobel3", "uint8", 8, 3)
    with caplog.at_level(logging.WARNING, logger="normaltools"):
        width, options = height.kernel_build(queue, defines)
        actual = _height_map(queue=queue)
    assert width == 8 and "-DVECTOR_WIDTH=8" in options
    assert_equal(actual, expected)
    said = _warnings(caplog)
    assert len(said) == 1, said
    assert said[0].startswith("kernels/height.cl: ") and "VECTOR_WIDTH=16" in said[0]
    assert said[0].endswith("VECTOR_WIDTH=8 instead")
    assert not runtime.prove_program(queue.device, "height", runtime.build_options({**defines, "VECTOR_WIDTH": 16})).ok


# --- the command line ---------------------------------------------------------------------------


@pytest.fixture
def height_png(tmp_path):
    from normaltools import write_image

    return write_image(tmp_path / "bump.png", _heights())


def _expected_file(height_png):
    from normaltools import height_to_normal_map, read_image

    return height_to_normal_map(read_image(height_png), backend="numpy")


def test_cli_uses_numpy_with_one_warning_line(height_png, tmp_path, crash, monkeypatch, capsys):
    from normaltools import read_image
    from normaltools.cli.main import main

    crash("height")
    monkeypatch.setattr(logging.getLogger(), "handlers", [])  # as outside pytest: warnings on stderr
    out = tmp_path / "out.png"
    assert main(["height2normal", str(height_png), str(out)]) == 0
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1, lines
    assert "kernels/height.cl" in lines[0] and "using the NumPy reference instead" in lines[0]
    assert_equal(read_image(out), _expected_file(height_png))


def test_installed_script_uses_numpy_with_one_warning_line(height_png, tmp_path):
    from normaltools import read_image

    script = shutil.which("normaltools", path=str(Path(sys.executable).parent))
    command = [script] if script else [sys.executable, "-m", "normaltools"]
    environment = dict(os.environ, **{runtime.PROOF_CRASH_ENV: "height", runtime.CACHE_ENV: str(tmp_path / "cache")})
    environment.pop(runtime.BACKEND_ENV, None)
    environment.pop(runtime.FALLBACK_ENV, None)
    out = tmp_path / "out.png"
    done = subprocess.run(
        [*command, "height2normal", str(height_png), str(out)],
        capture_output=True,
        text=True,
        env=environment,
        timeout=300,
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    lines = done.stderr.splitlines()
    assert len(lines) == 1, lines
    assert "kernels/height.cl" in lines[0] and "using the NumPy reference instead" in lines[0]
    assert_equal(read_image(out), _expected_file(height_png))


# --- every program variant ------------------------------------------------------------------------


@pytest.fixture
def built(monkeypatch):
    """The (kernel file, options) of every program proven or built from now on."""
    seen = set()
    get_program, prove_program = runtime.get_program, runtime.prove_program

    def recording_get_program(context, name, options=()):
        seen.add((name, tuple(options)))
        return get_program(context, name, options)

    def recording_prove_program(device, name, options=()):
        seen.add((name, tuple(options)))
        return prove_program(device, name, options)

    monkeypatch.setattr(runtime, "get_program", recording_get_program)
    monkeypatch.setattr(runtime, "prove_program", recording_prove_program)
    runtime.clear_program_cache()  # kernels kept from earlier tests would skip get_program
    return seen


def _sweep(queue):
    """Each public function that runs a kernel, with each value of each option that changes a
    program's build options, once, on tiny inputs."""
    from normaltools import (
        decode_normals,
        encode_blocks,
        encode_normals,
        fixed_up_tangents,
        height_to_normal,
        height_to_normal_map,
        lengyel_tangents,
        normal_mip_chain,
        occlusion,
        raycast,
        tessellate_torus,
        torus_surface,
        vertex_normals,
    )
    from normaltools.bake import bake_normals, object_to_tangent_map, tangent_to_object_map
    from normaltools.bench.harness import copy_floor
    from normaltools.blend import BLEND_METHODS, blend_normals
    from normaltools.codec import ENCODINGS, STORAGE
    from normaltools.cubemap import FILTERS as CUBE_FILTERS
    from normaltools.cubemap import STORAGES as CUBE_STORAGES
    from normaltools.cubemap import cubemap_lookup, normalization_cubemap
    from normaltools.curvature import normal_curvature
    from normaltools.displacement import displace_torus
    from normaltools.height import FILTERS
    from normaltools.inspect import curl_terms, inspect_normal_map
    from normaltools.integrate import normal_to_height
    from normaltools.io.png import paeth_filter
    from normaltools.mikktspace import mikktspace_tangents
    from normaltools.mips import MIP_FILTERS
    from normaltools.render import render
    from normaltools.render.scenes import quad, wall_scene
    from normaltools.shading import LIGHTING, Light, interpolate_surface, shade

    compute = {"queue": queue}
    heights = _heights()
    for filter in FILTERS:
        if filter != "spectral":
            height_to_normal(heights, filter=filter, **compute)
    for dtype in (np.uint8, np.uint16, np.float32):
        height_to_normal_map(heights.astype(dtype), **compute)
    for bits in (8, 16):
        for alpha in (False, True):
            height_to_normal_map(heights, bits=bits, alpha=alpha, **compute)

    normals = _normals()
    for encoding in ENCODINGS:
        for bits in STORAGE:
            decode_normals(
                encode_normals(normals, encoding=encoding, bits=bits, **compute), encoding=encoding, **compute
            )

    for method in BLEND_METHODS:
        blend_normals(normals, _normals(2, (5, 7)), method=method, **compute)
    blend_normals(normals, normals, mask=np.ones((3, 3)), **compute)  # masked, aligned detail

    directions = _normals(3, (40,))
    for storage in CUBE_STORAGES:
        cube = normalization_cubemap(16, storage=storage, **compute)
        for filter in CUBE_FILTERS:
            for seamless in (False, True):
                cubemap_lookup(cube, directions, filter=filter, seamless=seamless, **compute)
        opaque = np.concatenate([cube, cube[..., :1]], axis=3)
        cubemap_lookup(opaque, directions, **compute)

    normal_curvature(normals, scales=(0.0, 1.0), **compute)
    for filter in (None, *FILTERS):
        normal_to_height(normals, filter=filter, **compute)
    normal_to_height(normals, border="reflect", **compute)
    rgb = np.rint(255 * (normals * 0.5 + 0.5)).astype(np.uint8)
    inspect_normal_map(rgb, **compute)
    curl_terms(normals, **compute)

    for dtype in (np.float32, np.float64):
        torus = tessellate_torus(3.0, 1.0, segments=(6, 4), dtype=dtype, **compute)
        weld = np.asarray(torus.weld)
        lengyel_tangents(torus.positions, torus.normals, torus.uv, torus.indices, **compute)
        lengyel_tangents(torus.positions, torus.normals, torus.uv, torus.indices, weld=weld, **compute)
        vertex_normals(torus.positions, torus.indices, weld=weld, **compute)
        for method in ("gram-schmidt", "cross"):
            fixed_up_tangents(torus.normals, method=method, **compute)
        turns = np.array([0.25, 2.0**50], dtype)
        torus_surface(turns, turns, major=3.0, minor=1.0, **compute)  # float32 and float64 large turns
        torus_surface(turns[:1], turns[:1], major=3.0, minor=1.0, **compute)
        displace_torus(torus, heights[:4, :6], scale=0.01, **compute)
    mikktspace_tangents(torus.positions, torus.normals, torus.uv, torus.indices, **compute)

    for filter in MIP_FILTERS:
        normal_mip_chain(_normals(4, (7, 12)), filter=filter, **compute)
    for format in ("bc5", "bc5s"):
        for quality in ("fast", "normal", "best"):
            encode_blocks(_normals(5, (8, 8)), format=format, quality=quality, **compute)
    for dtype in ("u1", "<u2", ">u2"):
        for channels in (1, 2, 3, 4):
            paeth_filter(np.arange(2 * 5 * channels, dtype=dtype).reshape(2, 5, channels), **compute)

    low = quad((-1, -1, 0), (2, 0, 0), (0, 2, 0), segments=(2, 2))
    high = quad((-1, -1, 0.01), (2, 0, 0), (0, 2, 0), segments=(3, 3))
    bake_normals(low, high, 8, tangents="lengyel", **compute)
    object_to_tangent_map(normals[:8, :8], low, tangents="lengyel", **compute)
    tangent_to_object_map(normals[:8, :8], low, tangents="lengyel", **compute)

    mesh, bvh = _wall()
    origins = np.tile(np.float32([0, 0, 3]), (6, 1))
    rays = (origins, np.tile(np.float32([0.1, 0, -1]), (6, 1)))
    hits = raycast.cast(bvh, *rays, **compute)
    raycast.occluded(bvh, *rays, **compute)
    occlusion.ambient_occlusion(bvh, rays[0], rays[1], rays=4, distance=1.0, **compute)
    occlusion.thickness(bvh, rays[0], rays[1], rays=4, distance=1.0, **compute)
    cube = normalization_cubemap(16, **compute)
    surface = interpolate_surface(mesh, hits, **compute)
    chain = normal_mip_chain(_normals(6, (8, 8)), **compute)
    for lighting in LIGHTING:
        for light in (Light(), Light((0, 0, 1), directional=True)):
            shade(surface, eye=(0, 0, 3), light=light, lighting=lighting, **compute)
            shade(
                surface,
                eye=(0, 0, 3),
                light=light,
                lighting=lighting,
                normal_map=chain,
                lod=np.zeros(len(hits.t)),
                normalize="cubemap",
                cubemap=cube,
                **compute,
            )
    for supersample in (1, 2):
        render(wall_scene(size=(8, 6), normal_map=chain[0]), supersample=supersample, **compute)
        raycast.cast_camera(bvh, wall_scene(size=(8, 6)).camera, supersample=supersample, **compute)
    copy_floor(queue, 4096)[0]()


def test_every_program_the_library_builds_is_among_program_variants(queue, built):
    _sweep(queue)
    listed = runtime.program_variants(queue.device)
    assert len(listed) == len(set(listed)), "a variant is listed twice"
    missing = sorted(built - set(listed))
    assert not missing, f"built but not in runtime.program_variants: {missing}"
    assert {name for name, _ in built} == {name for name, _ in listed}, "the sweep left a kernel file out"


def test_program_variants_follow_the_device(queue, monkeypatch):
    from normaltools.height_filters import LOCAL_FILTERS

    listed = runtime.program_variants(queue.device)
    heights = [options for name, options in listed if name == "height"]
    filters = len(LOCAL_FILTERS)
    assert len(heights) == filters * 3 * 5 * len(runtime.vector_widths(queue.device))  # filters, types, outputs
    monkeypatch.setattr(runtime, "vector_widths", lambda device: (16, 8))
    wider = runtime.program_variants(queue.device)
    assert len([1 for name, _ in wider if name == "height"]) == 2 * filters * 3 * 5
    assert ("cubemap", ("-DSPAN=16", "-DSTORAGE=STORAGE_UNORM8")) in wider
    assert set(listed) <= set(wider)
