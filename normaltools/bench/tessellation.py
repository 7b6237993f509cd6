"""Tessellation of the torus: triangles against the largest distance to the true surface.

A sweep of grids (2n × n, close to the ring/tube ratio √((M + N)/N) ≈ 2.2 the tolerance rule
picks, and n × n) measured with ``measure_torus_error``, and the grids ``torus_segments_for_tolerance``
chooses for a few tolerances ε — the marked points, each within its ε with the fewest segments.
Time: ``tessellate_torus`` on OpenCL and NumPy at the chosen grids (render time joins once a
renderer exists).
"""

from __future__ import annotations

import numpy as np

from . import harness

NAME = "tessellation"
TITLE = "torus tessellation: triangles against max geometric error"
IN_FULL_RUN = True

MAJOR, MINOR = 1.0, 0.25
DEFAULT_TOLERANCE = 1e-3


def run(session) -> harness.Result:
    import normaltools as nt

    result = harness.Result(TITLE)
    queue = session.queue
    sweep = {}
    for n in session.pick((4, 8, 16, 32, 64, 128), (3, 4, 6, 8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256)):
        for shape, segments in (("2n × n", (2 * n, n)), ("n × n", (n, n))):
            mesh = nt.tessellate_torus(MAJOR, MINOR, segments=segments, dtype=np.float64, backend="numpy")
            error = nt.measure_torus_error(mesh)
            sweep[f"{shape} {segments[0]}×{segments[1]}"] = {"shape": shape, "segments": list(segments),
                                                             "triangles": mesh.triangle_count,
                                                             "max_distance": error.max_distance}
        session.tick()
    chosen = {}
    tolerances = session.pick((1e-1, 1e-2, 1e-3), (1e-1, 1e-2, 1e-3, 1e-4))
    contenders, work = {}, {}
    for tolerance in tolerances:
        mesh = nt.tessellate_torus(MAJOR, MINOR, tolerance=tolerance, dtype=np.float64, backend="numpy")
        error = nt.measure_torus_error(mesh)
        n_s, n_t = mesh.segments
        # The rule's budget, per direction: each sag within ε/2, and beyond it with one segment fewer.
        fewer_s = nt.measure_torus_error(nt.tessellate_torus(MAJOR, MINOR, segments=(max(3, n_s - 1), n_t), dtype=np.float64,
                                                             backend="numpy"))
        fewer_t = nt.measure_torus_error(nt.tessellate_torus(MAJOR, MINOR, segments=(n_s, max(3, n_t - 1)), dtype=np.float64,
                                                             backend="numpy"))
        chosen[f"{tolerance:g}"] = {"tolerance": tolerance, "segments": [n_s, n_t], "triangles": mesh.triangle_count,
                                    "vertices": mesh.vertex_count, "max_distance": error.max_distance,
                                    "ring_sag": error.ring_edges, "tube_sag": error.tube_edges,
                                    "ring_sag_one_fewer": fewer_s.ring_edges, "tube_sag_one_fewer": fewer_t.tube_edges}
        for backend in (["opencl"] if queue is not None else []) + ["numpy"]:
            options = {"queue": queue} if backend == "opencl" else {"backend": "numpy"}
            name = f"tessellate ε={tolerance:g} {backend}"
            contenders[name] = lambda o=options, t=tolerance: nt.tessellate_torus(MAJOR, MINOR, tolerance=t, **o)
            work[name] = mesh.triangle_count / 1e6
        session.tick()
    result.figures["sweep"] = sweep
    result.figures["chosen"] = chosen
    result.add_timings(harness.interleaved(contenders, repeats=session.pick(3, 5), step=session.tick),
                       work=work, unit="M triangles")
    series = []
    for shape in ("2n × n", "n × n"):
        rows = [row for row in sweep.values() if row["shape"] == shape]
        series.append({"label": f"grids {shape}", "x": [row["triangles"] for row in rows],
                       "y": [row["max_distance"] for row in rows], "style": "solid"})
    rows = list(chosen.values())
    series.append({"label": "chosen for ε (torus_segments_for_tolerance)", "x": [row["triangles"] for row in rows],
                   "y": [row["max_distance"] for row in rows], "style": "markers",
                   "labels": [f"ε={row['tolerance']:g}: {row['segments'][0]}×{row['segments'][1]}" for row in rows]})
    series.append({"label": "ε itself", "x": [row["triangles"] for row in rows], "y": [row["tolerance"] for row in rows],
                   "style": "dashed"})
    result.charts.append(harness.curves_chart(
        "tessellation_error_vs_triangles", f"Torus (M = {MAJOR:g}, N = {MINOR:g}): triangles against the largest "
        "distance to the true surface", "triangles", "max distance to the surface (units of M)", series,
        note="marked: the fewest segments within each tolerance ε (ε/2 per direction)"))
    points = [{"label": f"{row['shape']} {row['segments'][0]}×{row['segments'][1]}", "x": row["triangles"],
               "y": row["max_distance"], "group": row["shape"]} for row in sweep.values()]
    points += [{"label": f"chosen ε={row['tolerance']:g}", "x": row["triangles"], "y": row["max_distance"],
                "group": "chosen by tolerance", "default": row["tolerance"] == DEFAULT_TOLERANCE} for row in rows]
    result.charts.append(harness.tradeoff_chart(
        "tessellation_tradeoff", "Torus tessellation: cost (triangles) against geometric error", "triangles",
        "max distance to the surface", points, higher_x_is_better=False,
        note=f"★: --tolerance {DEFAULT_TOLERANCE:g}"))
    default = chosen.get(f"{DEFAULT_TOLERANCE:g}")
    if default:
        result.headline_ratio(f"ε = {DEFAULT_TOLERANCE:g}: measured max distance / ε",
                              default["max_distance"] / DEFAULT_TOLERANCE)
    return result
