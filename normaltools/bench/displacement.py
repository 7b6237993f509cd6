"""Displacement normals: the closed form against face averaging, error by mesh resolution.

A torus (M = 1, N = 0.3) displaced by k = 0.05 times a smooth 32 × 16 periodic map (no prefilter,
so the surface is the same at every resolution): the area-weighted face-averaged normals against
the closed-form normal of the displaced surface at the vertices, as the mesh is refined; the
observed order of convergence is log2 of the error ratio between successive doublings (a fit over
the finer levels is the headline). The closed form itself is checked against the cross product of
the displaced partials by ``tests/test_displacement.py``. Time: ``displace_torus`` (both normals)
on OpenCL and NumPy at each level.
"""

from __future__ import annotations

import math

import numpy as np

from . import harness

NAME = "displacement"
TITLE = "displacement normals: face averaging against the closed form by resolution"
IN_FULL_RUN = True

MAJOR, MINOR, SCALE = 1.0, 0.3, 0.05


def height_map():
    rows, columns = 16, 32
    r, c = np.mgrid[0:rows, 0:columns] + 0.5
    return (
        0.5
        + 0.3 * np.sin(2 * np.pi * c / columns) * np.cos(4 * np.pi * r / rows)
        + 0.2 * np.cos(2 * np.pi * (3 * c / columns + r / rows))
    )


def run(session) -> harness.Result:
    import normaltools as nt
    from normaltools.vectors import angle_degrees

    result = harness.Result(TITLE)
    queue = session.queue
    height = height_map()
    levels = session.pick((16, 32, 64, 128), (16, 32, 64, 128, 256, 512))
    rows, contenders, work = [], {}, {}
    for n in levels:
        mesh = nt.tessellate_torus(MAJOR, MINOR, segments=(2 * n, n), dtype=np.float64, backend="numpy")
        displaced = nt.displace_torus(mesh, height, scale=SCALE, prefilter=False, backend="numpy")
        angle = angle_degrees(displaced.averaged_normals, displaced.mesh.normals)
        rows.append(
            {
                "segments": [2 * n, n],
                "vertices": mesh.vertex_count,
                "max": float(angle.max()),
                "mean": float(angle.mean()),
            }
        )
        mesh32 = nt.tessellate_torus(MAJOR, MINOR, segments=(2 * n, n), backend="numpy")
        height32 = height.astype(np.float32)
        for backend in (["opencl"] if queue is not None else []) + ["numpy"]:
            options = {"queue": queue} if backend == "opencl" else {"backend": "numpy"}
            name = f"displace {2 * n}×{n} {backend}"
            contenders[name] = lambda m=mesh32, h=height32, o=options: nt.displace_torus(
                m, h, scale=SCALE, prefilter=False, **o
            )
            work[name] = mesh.vertex_count / 1e6
        session.tick()
    for previous, row in zip(rows, rows[1:]):
        row["order"] = math.log2(previous["max"] / row["max"])
    finer = rows[len(rows) // 2 - 1 :]
    slope = -np.polyfit(np.log([row["segments"][1] for row in finer]), np.log([row["max"] for row in finer]), 1)[0]
    result.figures["averaged_vs_closed_form"] = rows
    result.figures["observed_order"] = float(slope)
    result.add_timings(
        harness.interleaved(contenders, repeats=session.pick(3, 5), step=session.tick), work=work, unit="M vertices"
    )
    segments = [row["segments"][1] for row in rows]
    reference = [rows[0]["max"] * (segments[0] / n) ** 2 for n in segments]
    result.charts.append(
        harness.curves_chart(
            "displacement_convergence",
            "Displaced torus: face-averaged normals against the closed form",
            "segments around the tube n (grid 2n × n)",
            "angle to the closed-form normal (°)",
            [
                {
                    "label": f"max (observed order {slope:.2f})",
                    "x": segments,
                    "y": [row["max"] for row in rows],
                    "style": "solid",
                },
                {"label": "mean", "x": segments, "y": [row["mean"] for row in rows], "style": "solid"},
                {"label": "second order (∝ 1/n²)", "x": segments, "y": reference, "style": "dashed"},
            ],
            note=f"M = {MAJOR:g}, N = {MINOR:g}, k = {SCALE:g}, 32 × 16 map, no prefilter; the closed form is exact",
        )
    )
    result.headline_ratio("observed convergence order of face averaging", slope, "")
    return result
