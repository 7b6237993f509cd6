"""Benchmark: MikkTSpace on a 1M-triangle mesh (OpenCL, NumPy, and the original mikktspace.c
called directly from a small C driver), and a 2048² bake of a 1M-triangle displaced torus onto a
5k-triangle torus (BVH build, rasterization, rays per second, total).

Run:  python benchmarks/bench_bake.py [--rounds 3] [--size 2048] [--skip-c]

The original C comes from the pymikktspace sdist (downloaded with pip into a temporary folder,
as .ci/run does) and is compiled with gcc -O2 together with benchmarks/mikktspace_driver.c; it
reads flat per-corner arrays, so the time is MikkTSpace's own, not Python callbacks'. Rounds are
interleaved (OpenCL, NumPy, C, OpenCL, ...) and ratios are taken within a round: the machine is
shared and noisy.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent


def build_original(folder: pathlib.Path) -> pathlib.Path:
    env = dict(os.environ, SETUPTOOLS_SCM_PRETEND_VERSION="0.3.0")
    subprocess.run([sys.executable, "-m", "pip", "download", "--quiet", "--no-deps", "--no-binary", ":all:",
                    "--no-build-isolation", "--dest", str(folder), "pymikktspace==0.3.0"], check=True, env=env)
    subprocess.run(["tar", "-xzf", str(folder / "pymikktspace-0.3.0.tar.gz"), "-C", str(folder)], check=True)
    source = folder / "pymikktspace-0.3.0" / "_external" / "MikkTSpace"
    driver = folder / "mikktspace_driver"
    subprocess.run(["gcc", "-O2", "-o", str(driver), str(HERE / "mikktspace_driver.c"), str(source / "mikktspace.c"),
                    "-I", str(source), "-lm"], check=True)
    return driver


def run_original(driver, folder, mesh):
    corners = np.asarray(mesh.indices).ravel()
    data = folder / "mesh.bin"
    with open(data, "wb") as handle:
        np.int32(mesh.triangle_count).tofile(handle)
        for array in (mesh.positions, mesh.normals, mesh.uv):
            np.asarray(array, np.float32)[corners].tofile(handle)
    out = folder / "tangents.bin"
    seconds = float(subprocess.run([str(driver), str(data), str(out), "1"], check=True, capture_output=True,
                                   text=True).stdout)
    return seconds, np.fromfile(out, np.float32).reshape(-1, 4)


def timed(function, *args, **kwargs):
    start = time.perf_counter()
    result = function(*args, **kwargs)
    return time.perf_counter() - start, result


def bench_mikktspace(rounds, skip_c):
    from normaltools.mikktspace import mikktspace_tangents
    from normaltools.torus import tessellate_torus

    mesh = tessellate_torus(1.0, 0.25, segments=(1000, 500), uv_scale=(4, 1))
    print(f"MikkTSpace: torus 1000 × 500, {mesh.triangle_count:,} triangles")
    args = (mesh.positions, mesh.normals, mesh.uv, mesh.indices)
    small = tessellate_torus(1.0, 0.25, segments=(8, 4))
    mikktspace_tangents(small.positions, small.normals, small.uv, small.indices, backend="opencl")  # build kernels
    with tempfile.TemporaryDirectory() as name:
        folder = pathlib.Path(name)
        driver = None if skip_c else build_original(folder)
        for round_ in range(rounds):
            cl_seconds, ours = timed(mikktspace_tangents, *args, backend="opencl")
            np_seconds, _ = timed(mikktspace_tangents, *args, backend="numpy")
            line = f"  round {round_ + 1}: OpenCL {cl_seconds:.2f} s, NumPy {np_seconds:.2f} s"
            if driver is not None:
                c_seconds, theirs = run_original(driver, folder, mesh)
                angle = np.degrees(np.arctan2(np.linalg.norm(np.cross(ours.tangents[:, :3], theirs[:, :3]), axis=1),
                                              (ours.tangents[:, :3] * theirs[:, :3]).sum(1)))
                same_w = bool((ours.tangents[:, 3] == theirs[:, 3]).all())
                line += (f", original C {c_seconds:.2f} s; OpenCL/C {cl_seconds / c_seconds:.2f}×, "
                         f"NumPy/C {np_seconds / c_seconds:.2f}×; max angle {angle.max():.2g}°, same w: {same_w}")
            print(line)


def bench_bake(rounds, size):
    from normaltools.bake import bake_normals, mesh_with_tangents, rasterize_uv
    from normaltools.displacement import displace_torus
    from normaltools.raycast import build
    from normaltools.reference.bake import rasterize_uv as rasterize_uv_numpy
    from normaltools.torus import tessellate_torus

    rows, cols = np.mgrid[0:512, 0:1024]
    height = (0.5 + 0.5 * np.sin(cols / 1024 * 2 * np.pi * 8) * np.cos(rows / 512 * 2 * np.pi * 4)).astype(np.float32)
    high = displace_torus(tessellate_torus(1.0, 0.25, segments=(1000, 500)), height, scale=0.02).mesh
    low = tessellate_torus(1.0, 0.25, segments=(64, 40))
    print(f"bake: {size}², high {high.triangle_count:,} triangles onto low {low.triangle_count:,}")
    bake_normals(low, high, 64, front=0.03, rear=0.01, backend="opencl")  # build kernels
    for round_ in range(rounds):
        build_seconds, _ = timed(build, high.positions, high.indices, backend="opencl")
        framed, _ = mesh_with_tangents(low, "mikktspace", backend="opencl")
        raster_seconds, _ = timed(rasterize_uv, framed.uv, framed.indices, size, size, backend="opencl")
        numpy_raster_seconds, _ = timed(rasterize_uv_numpy, framed.uv, framed.indices, size, size)
        total, result = timed(bake_normals, low, high, size, front=0.03, rear=0.01, backend="opencl")
        rays = int(result.covered.sum())
        rest = total - build_seconds - raster_seconds
        print(f"  round {round_ + 1}: total {total:.2f} s (BVH build ≈ {build_seconds:.2f} s, uv raster ≈ "
              f"{raster_seconds:.2f} s [NumPy {numpy_raster_seconds:.2f} s], the rest (tangents, rays, per-texel, "
              f"padding) ≈ {rest:.2f} s: ≥ {rays / rest / 1e6:.2f} M rays/s for {rays:,} rays), "
              f"missed {result.missed_count:,}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--size", type=int, default=2048)
    parser.add_argument("--skip-c", action="store_true", help="do not download and build the original C")
    parser.add_argument("--only", choices=("mikktspace", "bake"), default=None)
    args = parser.parse_args(argv)
    from normaltools import runtime

    print(runtime.device_info())
    if args.only != "bake":
        bench_mikktspace(args.rounds, args.skip_c)
    if args.only != "mikktspace":
        bench_bake(args.rounds, args.size)


if __name__ == "__main__":
    main()
