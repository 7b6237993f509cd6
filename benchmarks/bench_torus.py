"""Accuracy tables for the torus (no timings): ``python benchmarks/bench_torus.py``.

1. Tessellation to a tolerance: the segments chosen for several ε, the measured largest distance,
   and the per-direction sags (each ≤ ε/2; with one segment fewer, > ε/2).
2. Frame error against the analytic torus frame, by tessellation level, interior and seam
   vertices apart: Lengyel's method, and the fixed "tangent = up" rule (up = +z, and the notes'
   up = +y; errors over the vertices where the rule works, its fallbacks counted apart). Data for
   the speed/accuracy chart.
3. Displacement: face-averaged normals against the closed-form normal as the mesh is refined,
   and the observed order of convergence.

Prints Markdown tables (docs/torus.md quotes them).
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from normaltools.displacement import displace_torus
from normaltools.frames import fixed_up_tangents, frame_errors, lengyel_tangents
from normaltools.torus import measure_torus_error, tessellate_torus, torus_segments_for_tolerance
from normaltools.vectors import angle_degrees

MAJOR, MINOR = 1.0, 0.25


def tessellation_table(backend):
    print("| ε | segments (n_s × n_t) | vertices | measured max distance | ring sag | tube sag "
          "| ring sag with n_s − 1 | tube sag with n_t − 1 |")
    print("|---|---|---|---|---|---|---|---|")
    for tolerance in (1e-1, 1e-2, 1e-3, 1e-4):
        n_s, n_t = torus_segments_for_tolerance(MAJOR, MINOR, tolerance)
        mesh = tessellate_torus(MAJOR, MINOR, tolerance=tolerance, dtype=np.float64, backend=backend)
        error = measure_torus_error(mesh)
        fewer_s = measure_torus_error(tessellate_torus(MAJOR, MINOR, segments=(n_s - 1, n_t), dtype=np.float64, backend=backend))
        fewer_t = measure_torus_error(tessellate_torus(MAJOR, MINOR, segments=(n_s, n_t - 1), dtype=np.float64, backend=backend))
        print(f"| {tolerance:g} | {n_s} × {n_t} | {mesh.vertex_count:,} | {error.max_distance:.4g} "
              f"({error.max_distance / tolerance:.3f} ε) | {error.ring_edges / tolerance:.3f} ε "
              f"| {error.tube_edges / tolerance:.3f} ε | {fewer_s.ring_edges / tolerance:.3f} ε "
              f"| {fewer_t.tube_edges / tolerance:.3f} ε |")


def frame_error_table(backend):
    print("| segments | vertices | Lengyel interior max / mean | Lengyel seam max / mean "
          "| Lengyel welded seam max | fixed-up +z: error (min–max) / fallbacks "
          "| fixed-up +y: max / mean / fallbacks |")
    print("|---|---|---|---|---|---|---|")
    for n in (8, 16, 32, 64, 128, 256):
        mesh = tessellate_torus(MAJOR, MINOR, segments=(2 * n, n), uv_scale=(2, 1), backend=backend)
        lengyel = lengyel_tangents(mesh.positions, mesh.normals, mesh.uv, mesh.indices, backend=backend)
        errors = frame_errors(lengyel.tangents, mesh.tangents, mesh.normals).tangent
        welded = lengyel_tangents(mesh.positions, mesh.normals, mesh.uv, mesh.indices, weld=mesh.weld,
                                  backend=backend)
        welded_errors = frame_errors(welded.tangents, mesh.tangents, mesh.normals).tangent
        up_z = fixed_up_tangents(mesh.normals, up=(0, 0, 1), backend=backend)
        z_errors = frame_errors(up_z.tangents, mesh.tangents, mesh.normals).tangent[up_z.status == 0]
        up_y = fixed_up_tangents(mesh.normals, up=(0, 1, 0), backend=backend)
        y_errors = frame_errors(up_y.tangents, mesh.tangents, mesh.normals).tangent[up_y.status == 0]
        interior, seam = ~mesh.seam, mesh.seam
        print(f"| {2 * n} × {n} | {mesh.vertex_count:,} "
              f"| {errors[interior].max():.4f}° / {errors[interior].mean():.4f}° "
              f"| {errors[seam].max():.3f}° / {errors[seam].mean():.3f}° | {welded_errors[seam].max():.4f}° "
              f"| {z_errors.min():.3f}°–{z_errors.max():.3f}° / {up_z.fallback_count} "
              f"| {y_errors.max():.1f}° / {y_errors.mean():.1f}° / {up_y.fallback_count} |")


def convergence_table(backend):
    rows, columns = 16, 32
    r, c = np.mgrid[0:rows, 0:columns] + 0.5
    height = (0.5 + 0.3 * np.sin(2 * np.pi * c / columns) * np.cos(4 * np.pi * r / rows)
              + 0.2 * np.cos(2 * np.pi * (3 * c / columns + r / rows))).astype(np.float32)
    print("| segments | max angle averaged vs exact | mean | observed order |")
    print("|---|---|---|---|")
    previous = None
    for n in (16, 32, 64, 128, 256):
        mesh = tessellate_torus(1.0, 0.3, segments=(2 * n, n), dtype=np.float64, backend=backend)
        displaced = displace_torus(mesh, height.astype(np.float64), scale=0.05, prefilter=False, backend=backend)
        angle = angle_degrees(displaced.averaged_normals, displaced.mesh.normals)
        order = "" if previous is None else f"{math.log2(previous / angle.max()):.2f}"
        print(f"| {2 * n} × {n} | {angle.max():.4g}° | {angle.mean():.3g}° | {order} |")
        previous = angle.max()


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--backend", choices=("auto", "opencl", "numpy"), default=None)
    args = parser.parse_args(argv)
    print(f"## Tessellation to a tolerance (M = {MAJOR}, N = {MINOR}, float64 positions)\n")
    tessellation_table(args.backend)
    print(f"\n## Frame error against the analytic frame (M = {MAJOR}, N = {MINOR}, uv scale 2 × 1)\n")
    frame_error_table(args.backend)
    print("\n## Displaced torus (M = 1, N = 0.3, k = 0.05, 32 × 16 map, no prefilter): "
          "averaged normals → closed form\n")
    convergence_table(args.backend)


if __name__ == "__main__":
    main()
