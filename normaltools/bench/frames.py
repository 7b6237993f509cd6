"""Tangent frames on the torus: error against the analytic frame versus time, by tessellation.

Methods: the analytic frame (``torus_surface`` on the distinct grid points: the truth, error 0),
Lengyel's per-triangle frames with the seam duplicates apart or welded, and the notes' fixed
"tangent = up" rule (up = +z) with the Duff et al. fallback where N ∥ up — on OpenCL and on the
NumPy reference — and MikkTSpace (``mikktspace_tangents``, OpenCL and NumPy; its tangents are per
face corner, each compared with the analytic frame at the corner's vertex). Error: the largest and
the mean tangent angle over every vertex (every corner for MikkTSpace), seams included (M = 1,
N = 0.25, uv scale 2 × 1). Throughput is mesh vertices per second for every method. Compute-bound:
the NumPy reference is the peer; MikkTSpace is the standard the bakers use.
"""

from __future__ import annotations

import numpy as np

from . import harness

NAME = "frames"
TITLE = "tangent frames: error against the analytic frame versus time"
IN_FULL_RUN = True

MAJOR, MINOR = 1.0, 0.25
UV_SCALE = (2, 1)
METHODS = ("analytic", "lengyel", "lengyel welded", "fixed-up +z", "mikktspace")
DEFAULT = "lengyel welded"


def run(session) -> harness.Result:
    import normaltools as nt
    from normaltools.mikktspace import mikktspace_tangents

    result = harness.Result(TITLE)
    queue = session.queue
    levels = session.pick((16, 64, 256), (8, 16, 32, 64, 128, 256, 512))
    backends = (["opencl"] if queue is not None else []) + ["numpy"]
    errors = {}
    contenders, work = {}, {}
    for n in levels:
        mesh = nt.tessellate_torus(MAJOR, MINOR, segments=(2 * n, n), uv_scale=UV_SCALE, backend="numpy")
        t, s = np.meshgrid(
            np.arange(n, dtype=np.float32) / n, np.arange(2 * n, dtype=np.float32) / (2 * n), indexing="ij"
        )
        arguments = (mesh.positions, mesh.normals, mesh.uv, mesh.indices)
        corners = np.asarray(mesh.indices).ravel()
        for backend in backends:
            options = {"queue": queue} if backend == "opencl" else {"backend": "numpy"}
            methods = {
                "analytic": lambda o=options, s=s, t=t: nt.torus_surface(s, t, major=MAJOR, minor=MINOR, **o),
                "lengyel": lambda o=options, a=arguments: nt.lengyel_tangents(*a, **o),
                "lengyel welded": lambda o=options, a=arguments, m=mesh: nt.lengyel_tangents(*a, weld=m.weld, **o),
                "fixed-up +z": lambda o=options, m=mesh: nt.fixed_up_tangents(m.normals, up=(0, 0, 1), **o),
                "mikktspace": lambda o=options, a=arguments: mikktspace_tangents(*a, **o),
            }
            for method, run_method in methods.items():
                name = f"{method} {backend} {2 * n}×{n}"
                contenders[name] = run_method
                work[name] = mesh.vertex_count / 1e6
                if backend == backends[0]:
                    if method == "analytic":
                        angles = np.zeros(1)
                        fallbacks = 0
                    elif method == "mikktspace":  # per face corner: the analytic frame of the corner's vertex
                        frames = run_method()
                        angles = nt.frame_errors(frames.tangents, mesh.tangents[corners], mesh.normals[corners]).tangent
                        fallbacks = frames.fallback_count
                    else:
                        frames = run_method()
                        angles = nt.frame_errors(frames.tangents, mesh.tangents, mesh.normals).tangent
                        fallbacks = frames.fallback_count
                    errors[f"{method} {2 * n}×{n}"] = {
                        "method": method,
                        "segments": [2 * n, n],
                        "vertices": mesh.vertex_count,
                        "max": float(angles.max()),
                        "mean": float(angles.mean()),
                        "fallbacks": fallbacks,
                    }
        session.tick()
    result.figures["tangent_error"] = errors
    seconds = harness.interleaved(contenders, repeats=session.pick(3, 5), step=session.tick)
    result.add_timings(seconds, work=work, unit="M vertices")
    points = []
    for name, timing in result.timings.items():
        method_backend, level = name.rsplit(" ", 1)
        method, backend = method_backend.rsplit(" ", 1)
        error = errors[f"{method} {level}"]
        points.append(
            {
                "label": name,
                "x": timing.per_second,
                "y": max(error["max"], 1e-4),
                "on_front": method != "analytic",
                "group": f"{method} ({backend})",
                "default": method == DEFAULT and backend == backends[0] and level == f"{2 * levels[-1]}×{levels[-1]}",
            }
        )
    result.charts.append(
        harness.tradeoff_chart(
            "frames_speed_accuracy",
            "Tangent frames on the torus: error against the analytic frame versus speed",
            "million vertices per second (median)",
            "max tangent angle to the analytic frame, seams included (°)",
            points,
            y_floor=1e-4,
            note="analytic: exact, the torus only (drawn at 1e-4°, not on the front: meshes have no closed form); "
            "fixed-up +z ignores uv (its frame is rotated against the map's)",
        )
    )
    series = []
    for method in METHODS[1:]:
        rows = [errors[f"{method} {2 * n}×{n}"] for n in levels]
        series.append(
            {
                "label": method,
                "x": [row["vertices"] for row in rows],
                "y": [row["max"] for row in rows],
                "style": "solid",
                "group": method,
            }
        )
    result.charts.append(
        harness.curves_chart(
            "frames_error_vs_vertices",
            "Tangent frames: max error against the analytic frame by tessellation",
            "vertices",
            "max tangent angle (°)",
            series,
        )
    )
    finest = f"{2 * levels[-1]}×{levels[-1]}"
    result.headline_ratio(f"Lengyel welded max error at {finest}", errors[f"lengyel welded {finest}"]["max"], "°")
    result.headline_ratio(f"Lengyel unwelded max error at {finest} (seams)", errors[f"lengyel {finest}"]["max"], "°")
    result.headline_ratio(f"MikkTSpace max error at {finest}", errors[f"mikktspace {finest}"]["max"], "°")
    result.headline_ratio(
        f"MikkTSpace / Lengyel welded time at {finest} ({backends[0]})",
        result.timings[f"mikktspace {backends[0]} {finest}"].median
        / result.timings[f"lengyel welded {backends[0]} {finest}"].median,
    )
    if queue is not None:
        result.headline_ratio(
            f"Lengyel welded numpy / opencl at {finest}",
            result.timings[f"lengyel welded numpy {finest}"].median
            / result.timings[f"lengyel welded opencl {finest}"].median,
        )
    return result
