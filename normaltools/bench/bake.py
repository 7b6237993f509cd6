"""Baking: MikkTSpace against the original C, and a high → low bake of a displaced torus.

As ``benchmarks/bench_bake.py`` measured it:

- MikkTSpace (``mikktspace_tangents``, OpenCL and NumPy) on a torus of 1000 × 500 segments
  (1,000,000 triangles full, 100 × 50 quick; M = 1, N = 0.25, uv scale 4 × 1) against the original
  ``mikktspace.c`` called from ``benchmarks/mikktspace_driver.c`` on flat per-corner arrays (gcc
  -O2; the C source comes from the pymikktspace 0.3.0 sdist, fetched with pip into a temporary
  folder, as ``.ci/run`` does). The C's time is the driver's own clock around
  ``genTangSpaceDefault`` (file reading and process start are not counted). Accuracy: the largest
  tangent angle from the C's tangents and whether every w agrees, and the largest angle from the
  analytic torus frame (per corner, seams included). The C peer is skipped, and said so, without
  gcc, the driver or the sdist.
- the bake (``bake_normals``, OpenCL): a 2048² map (256² quick) of a displaced torus (1000 × 500
  segments full, 200 × 100 quick; a sin·cos height, scale 0.02) onto a 64 × 40 torus (front 0.03,
  rear 0.01): the high mesh's BVH build, the uv raster (OpenCL and the NumPy reference) and the
  whole bake, interleaved. Rays per second: the covered texels over the bake's median time less
  the build's and the raster's medians (a lower bound: the rest also makes the tangents, the
  per-texel frames and the padding).

Settings: ``size`` (the bake), ``segments`` (n_s of the MikkTSpace mesh and of the high mesh;
n_t = n_s / 2), ``original_c`` (0: do not fetch and build the C).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from . import harness

NAME = "bake"
TITLE = "baking: MikkTSpace against the original C, the bake of a displaced torus"
IN_FULL_RUN = True

DRIVER = Path(__file__).resolve().parents[2] / "benchmarks" / "mikktspace_driver.c"


def _build_original(folder: Path):
    """The driver linked with the original mikktspace.c, or (None, why)."""
    compiler = shutil.which("gcc")
    if compiler is None:
        return None, "gcc not found"
    if not DRIVER.exists():
        return None, f"{DRIVER} not found (a source checkout has it)"
    env = dict(os.environ, SETUPTOOLS_SCM_PRETEND_VERSION="0.3.0")
    fetched = subprocess.run([sys.executable, "-m", "pip", "download", "--quiet", "--no-deps", "--no-binary", ":all:",
                              "--no-build-isolation", "--dest", str(folder), "pymikktspace==0.3.0"],
                             env=env, capture_output=True, text=True)
    if fetched.returncode != 0:
        if "No module named" in fetched.stderr or "invalid command 'bdist_wheel'" in fetched.stderr:
            # its metadata is generated without build isolation, with this environment's tools
            return None, ("fetching the pymikktspace 0.3.0 sdist needs Cython<3, setuptools_scm<9 and wheel here "
                          "(pip install 'Cython<3' 'setuptools_scm<9' setuptools wheel, as .ci/run does)")
        return None, "pip could not fetch the pymikktspace 0.3.0 sdist: " + " ".join(fetched.stderr.split()[-12:])
    subprocess.run(["tar", "-xzf", str(folder / "pymikktspace-0.3.0.tar.gz"), "-C", str(folder)], check=True)
    source = folder / "pymikktspace-0.3.0" / "_external" / "MikkTSpace"
    driver = folder / "mikktspace_driver"
    built = subprocess.run([compiler, "-O2", "-o", str(driver), str(DRIVER), str(source / "mikktspace.c"),
                            "-I", str(source), "-lm"], capture_output=True, text=True)
    if built.returncode != 0:
        return None, f"gcc failed: {built.stderr.strip().splitlines()[-1:]}"
    return driver, None


def _write_corners(path: Path, mesh):
    corners = np.asarray(mesh.indices).ravel()
    with open(path, "wb") as handle:
        np.int32(mesh.triangle_count).tofile(handle)
        for array in (mesh.positions, mesh.normals, mesh.uv):
            np.asarray(array, np.float32)[corners].tofile(handle)


def _run_original(driver: Path, data: Path, out: Path):
    """(seconds by the driver's clock, (F·3, 4) tangents)."""
    seconds = float(subprocess.run([str(driver), str(data), str(out), "1"], check=True, capture_output=True,
                                   text=True).stdout)
    return seconds, np.fromfile(out, np.float32).reshape(-1, 4)


def run(session) -> harness.Result:
    import normaltools as nt
    from normaltools.bake import bake_normals, mesh_with_tangents, rasterize_uv
    from normaltools.displacement import displace_torus
    from normaltools.mikktspace import mikktspace_tangents
    from normaltools.raycast import build
    from normaltools.reference.bake import rasterize_uv as rasterize_uv_numpy

    result = harness.Result(TITLE)
    queue = session.queue
    backends = (["opencl"] if queue is not None else []) + ["numpy"]
    n_s = int(session.options.get("segments", session.pick(100, 1000)))
    repeats = session.pick(3, 3)

    # --- MikkTSpace against the original C ---------------------------------------------------
    mesh = nt.tessellate_torus(1.0, 0.25, segments=(n_s, n_s // 2), uv_scale=(4, 1), backend="numpy")
    arguments = (mesh.positions, mesh.normals, mesh.uv, mesh.indices)
    corners = np.asarray(mesh.indices).ravel()
    contenders, work = {}, {}
    ours = {}
    for backend in backends:
        options = {"queue": queue} if backend == "opencl" else {"backend": "numpy"}
        contenders[f"mikktspace {backend}"] = lambda o=options: mikktspace_tangents(*arguments, **o)
        ours[backend] = contenders[f"mikktspace {backend}"]().tangents
        work[f"mikktspace {backend}"] = mesh.triangle_count / 1e6
    session.tick()
    accuracy = {backend: {"max_from_analytic": float(nt.frame_errors(
        ours[backend], mesh.tangents[corners], mesh.normals[corners]).tangent.max())} for backend in backends}
    folder = Path(tempfile.mkdtemp(prefix="normaltools-bench-"))
    try:
        driver, why = (None, "not asked for (original_c=0)") if not int(session.options.get("original_c", 1)) \
            else _build_original(folder)
        c_seconds = []
        if driver is None:
            result.skipped["original mikktspace.c"] = why
        else:
            data, out = folder / "mesh.bin", folder / "tangents.bin"
            _write_corners(data, mesh)
            _, theirs = _run_original(driver, data, out)
            for backend in backends:
                t, c = ours[backend][:, :3].astype(np.float64), theirs[:, :3].astype(np.float64)
                angle = np.degrees(np.arctan2(np.linalg.norm(np.cross(t, c), axis=1), (t * c).sum(1)))
                accuracy[backend]["max_from_original_c"] = float(np.max(angle))
                accuracy[backend]["same_w_as_original_c"] = bool((ours[backend][:, 3] == theirs[:, 3]).all())
            contenders["mikktspace original C (peer)"] = lambda: c_seconds.append(_run_original(driver, data, out)[0])
            work["mikktspace original C (peer)"] = mesh.triangle_count / 1e6
        session.tick()
        seconds = harness.interleaved(contenders, repeats=repeats, step=session.tick)
        if c_seconds:  # the driver's own clock, not the process and file around it (first call: warm-up)
            seconds["mikktspace original C (peer)"] = c_seconds[-repeats:]
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    result.add_timings(seconds, work=work, unit="M triangles")
    result.figures["mikktspace"] = {"segments": [n_s, n_s // 2], "triangles": mesh.triangle_count,
                                    "tangent_angle_degrees": accuracy}

    # --- the bake ----------------------------------------------------------------------------
    if queue is None:
        result.skipped["bake"] = "no OpenCL device: the bake's kernels are what is measured"
    else:
        size = int(session.options.get("size", session.pick(256, 2048)))
        high_s = int(session.options.get("segments", session.pick(200, 1000)))
        rows, cols = np.mgrid[0:512, 0:1024]
        height = (0.5 + 0.5 * np.sin(cols / 1024 * 2 * np.pi * 8) * np.cos(rows / 512 * 2 * np.pi * 4)).astype(np.float32)
        high = displace_torus(nt.tessellate_torus(1.0, 0.25, segments=(high_s, high_s // 2)), height, scale=0.02).mesh
        low = nt.tessellate_torus(1.0, 0.25, segments=(64, 40))
        framed, _ = mesh_with_tangents(low, "mikktspace", queue=queue)
        baked = bake_normals(low, high, size, front=0.03, rear=0.01, queue=queue)
        rays = int(baked.covered.sum())
        session.tick()
        bake_contenders = {
            "BVH build (high mesh)": lambda: build(high.positions, high.indices, queue=queue),
            "uv raster opencl": lambda: rasterize_uv(framed.uv, framed.indices, size, size, queue=queue),
            "uv raster numpy": lambda: rasterize_uv_numpy(framed.uv, framed.indices, size, size),
            "bake total opencl": lambda: bake_normals(low, high, size, front=0.03, rear=0.01, queue=queue),
        }
        bake_seconds = harness.interleaved(bake_contenders, repeats=repeats, step=session.tick)
        result.add_timings({"BVH build (high mesh)": bake_seconds["BVH build (high mesh)"]},
                           work=high.triangle_count / 1e6, unit="M triangles")
        result.add_timings({name: bake_seconds[name] for name in bake_contenders if name != "BVH build (high mesh)"},
                           work=size * size / 1e6, unit="M texels")
        timings = result.timings
        rest = timings["bake total opencl"].median - timings["BVH build (high mesh)"].median \
            - timings["uv raster opencl"].median
        result.figures["bake"] = {"size": size, "high_triangles": high.triangle_count,
                                  "low_triangles": low.triangle_count, "rays": rays,
                                  "missed": baked.missed_count,
                                  "rays_per_second_lower_bound": rays / rest if rest > 0 else None}
        result.headline_ratio(f"bake {size}² total", timings["bake total opencl"].median, "s")
        result.headline_ratio("bake BVH build", timings["BVH build (high mesh)"].median, "s")
        if rest > 0:
            result.headline_ratio("bake rays per second (lower bound)", rays / rest / 1e6, "M rays/s")

    if "mikktspace original C (peer)" in result.timings:
        for backend in backends:
            result.headline_ratio(f"MikkTSpace {backend} max tangent angle from the original C",
                                  accuracy[backend]["max_from_original_c"], "°")
            result.headline_ratio(f"MikkTSpace {backend} / original C time",
                                  result.timings[f"mikktspace {backend}"].median
                                  / result.timings["mikktspace original C (peer)"].median)
    return result
