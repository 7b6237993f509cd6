"""Speed of tangent frames, tessellation and displacement on a 1M-triangle torus.

    python benchmarks/bench_frames.py [--segments 1000 500] [--repeat 3]

Reports, in one run, the best of ``--repeat`` wall-clock times (after a warm-up that builds the
kernels) for:

- Lengyel's tangent frames: OpenCL (end to end: host-side vertex → triangle adjacency, transfers,
  the two kernels) and, separately, the adjacency build alone; the NumPy reference;
- the analytic frame (``torus_surface`` on every distinct vertex): OpenCL and NumPy;
- the fixed "tangent = up" rule: OpenCL and NumPy;
- tessellation, and displacement by a 1024² height map (prefilter, B-spline sampling, exact normals,
  welded face-averaged normals): OpenCL and NumPy.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np


def best_time(function, repeat):
    times = []
    for _ in range(repeat):
        started = time.perf_counter()
        function()
        times.append(time.perf_counter() - started)
    return min(times)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--segments", type=int, nargs=2, default=(1000, 500), metavar=("NS", "NT"))
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--height-size", type=int, default=1024)
    args = parser.parse_args(argv)

    from normaltools import runtime
    from normaltools.displacement import displace_torus
    from normaltools.frames import fixed_up_tangents, lengyel_tangents, vertex_triangle_adjacency
    from normaltools.torus import tessellate_torus, torus_surface

    info = runtime.device_info()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPU cores; "
          f"OpenCL: {info['platform_version']}, {info['device'].strip()} ({info['compute_units']} compute units)")
    n_s, n_t = args.segments
    mesh = tessellate_torus(1.0, 0.25, segments=(n_s, n_t), uv_scale=(4, 1), backend="numpy")
    print(f"torus {n_s} × {n_t}: {mesh.triangle_count:,} triangles, {mesh.vertex_count:,} vertices; "
          f"best of {args.repeat}\n")
    rows = []

    def measure(what, backend, function):
        function()  # warm-up: kernel build, first allocation
        seconds = best_time(function, args.repeat)
        rows.append((what, backend, seconds))
        print(f"| {what} | {backend} | {seconds * 1e3:9.1f} ms |", flush=True)

    print("| what | backend | time |")
    print("|---|---|---|")
    lengyel_arguments = (mesh.positions, mesh.normals, mesh.uv, mesh.indices)
    measure("Lengyel frames", "opencl", lambda: lengyel_tangents(*lengyel_arguments, backend="opencl"))
    measure("  of which vertex→triangle adjacency (host)", "numpy",
            lambda: vertex_triangle_adjacency(mesh.indices, mesh.vertex_count))
    measure("Lengyel frames", "numpy", lambda: lengyel_tangents(*lengyel_arguments, backend="numpy"))
    t, s = np.meshgrid(np.arange(n_t, dtype=np.float32) / n_t, np.arange(n_s, dtype=np.float32) / n_s, indexing="ij")
    for backend in ("opencl", "numpy"):
        measure("analytic frame (torus_surface)", backend,
                lambda: torus_surface(s, t, major=1.0, minor=0.25, backend=backend))
    for backend in ("opencl", "numpy"):
        measure("fixed-up rule (Gram–Schmidt)", backend,
                lambda: fixed_up_tangents(mesh.normals, up=(0, 0, 1), backend=backend))
    for backend in ("opencl", "numpy"):
        measure("tessellation", backend,
                lambda: tessellate_torus(1.0, 0.25, segments=(n_s, n_t), uv_scale=(4, 1), backend=backend))
    size = args.height_size
    r, c = np.mgrid[0:size, 0:size] + 0.5
    height = (0.5 + 0.5 * np.sin(2 * np.pi * 7 * c / size) * np.sin(2 * np.pi * 5 * r / size)).astype(np.float32)
    for backend in ("opencl", "numpy"):
        measure(f"displacement ({size}² map, prefilter, both normals)", backend,
                lambda: displace_torus(mesh, height, scale=0.02, backend=backend))
    for backend in ("opencl", "numpy"):
        measure("tessellation + displacement", backend,
                lambda: displace_torus(tessellate_torus(1.0, 0.25, segments=(n_s, n_t), uv_scale=(4, 1),
                                                        backend=backend), height, scale=0.02, backend=backend))


if __name__ == "__main__":
    main()
