"""Tessellation of the torus: triangles against the largest distance to the true surface.

A sweep of grids (2n × n, close to the ring/tube ratio √((M + N)/N) ≈ 2.2 the tolerance rule
picks, and n × n) measured with ``measure_torus_error``, and the grids ``torus_segments_for_tolerance``
chooses for a few tolerances ε — the marked points, each within its ε with the fewest segments.
Time: ``tessellate_torus`` on OpenCL and NumPy at the chosen grids.

Render time (with an OpenCL device): the renderer's torus scene (M = 6, N = 2, eye (0, −18, 10),
W × W pixels: 128² quick, 384² full, setting ``render_size``) at a sweep of grids n_s × n_s/2 and at
the grid ``--segments auto`` picks (``torus_segments_for_camera``: the chord error projected below
half a pixel at the nearest depth), each measured by ``verify_torus_tessellation`` (the largest
distance from a mesh hit to the true torus, in pixels at that depth) against its frame time
(``render`` without shadows, the BVH built once per scene, interleaved).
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
            sweep[f"{shape} {segments[0]}×{segments[1]}"] = {
                "shape": shape,
                "segments": list(segments),
                "triangles": mesh.triangle_count,
                "max_distance": error.max_distance,
            }
        session.tick()
    chosen = {}
    tolerances = session.pick((1e-1, 1e-2, 1e-3), (1e-1, 1e-2, 1e-3, 1e-4))
    contenders, work = {}, {}
    for tolerance in tolerances:
        mesh = nt.tessellate_torus(MAJOR, MINOR, tolerance=tolerance, dtype=np.float64, backend="numpy")
        error = nt.measure_torus_error(mesh)
        n_s, n_t = mesh.segments
        # The rule's budget, per direction: each sag within ε/2, and beyond it with one segment fewer.
        fewer_s = nt.measure_torus_error(
            nt.tessellate_torus(MAJOR, MINOR, segments=(max(3, n_s - 1), n_t), dtype=np.float64, backend="numpy")
        )
        fewer_t = nt.measure_torus_error(
            nt.tessellate_torus(MAJOR, MINOR, segments=(n_s, max(3, n_t - 1)), dtype=np.float64, backend="numpy")
        )
        chosen[f"{tolerance:g}"] = {
            "tolerance": tolerance,
            "segments": [n_s, n_t],
            "triangles": mesh.triangle_count,
            "vertices": mesh.vertex_count,
            "max_distance": error.max_distance,
            "ring_sag": error.ring_edges,
            "tube_sag": error.tube_edges,
            "ring_sag_one_fewer": fewer_s.ring_edges,
            "tube_sag_one_fewer": fewer_t.tube_edges,
        }
        for backend in (["opencl"] if queue is not None else []) + ["numpy"]:
            options = {"queue": queue} if backend == "opencl" else {"backend": "numpy"}
            name = f"tessellate ε={tolerance:g} {backend}"
            contenders[name] = lambda o=options, t=tolerance: nt.tessellate_torus(MAJOR, MINOR, tolerance=t, **o)
            work[name] = mesh.triangle_count / 1e6
        session.tick()
    result.figures["sweep"] = sweep
    result.figures["chosen"] = chosen
    result.add_timings(
        harness.interleaved(contenders, repeats=session.pick(3, 5), step=session.tick), work=work, unit="M triangles"
    )
    series = []
    for shape in ("2n × n", "n × n"):
        rows = [row for row in sweep.values() if row["shape"] == shape]
        series.append(
            {
                "label": f"grids {shape}",
                "x": [row["triangles"] for row in rows],
                "y": [row["max_distance"] for row in rows],
                "style": "solid",
            }
        )
    rows = list(chosen.values())
    series.append(
        {
            "label": "chosen for ε (torus_segments_for_tolerance)",
            "x": [row["triangles"] for row in rows],
            "y": [row["max_distance"] for row in rows],
            "style": "markers",
            "labels": [f"ε={row['tolerance']:g}: {row['segments'][0]}×{row['segments'][1]}" for row in rows],
        }
    )
    series.append(
        {
            "label": "ε itself",
            "x": [row["triangles"] for row in rows],
            "y": [row["tolerance"] for row in rows],
            "style": "dashed",
        }
    )
    result.charts.append(
        harness.curves_chart(
            "tessellation_error_vs_triangles",
            f"Torus (M = {MAJOR:g}, N = {MINOR:g}): triangles against the largest distance to the true surface",
            "triangles",
            "max distance to the surface (units of M)",
            series,
            note="marked: the fewest segments within each tolerance ε (ε/2 per direction)",
        )
    )
    points = [
        {
            "label": f"{row['shape']} {row['segments'][0]}×{row['segments'][1]}",
            "x": row["triangles"],
            "y": row["max_distance"],
            "group": row["shape"],
        }
        for row in sweep.values()
    ]
    points += [
        {
            "label": f"chosen ε={row['tolerance']:g}",
            "x": row["triangles"],
            "y": row["max_distance"],
            "group": "chosen by tolerance",
            "default": row["tolerance"] == DEFAULT_TOLERANCE,
        }
        for row in rows
    ]
    result.charts.append(
        harness.tradeoff_chart(
            "tessellation_tradeoff",
            "Torus tessellation: cost (triangles) against geometric error",
            "triangles",
            "max distance to the surface",
            points,
            higher_x_is_better=False,
            note=f"★: --tolerance {DEFAULT_TOLERANCE:g}",
        )
    )
    if queue is not None:
        _render_sweep(session, result)
    else:
        result.skipped["render time"] = "no OpenCL device"
    default = chosen.get(f"{DEFAULT_TOLERANCE:g}")
    if default:
        result.headline_ratio(
            f"ε = {DEFAULT_TOLERANCE:g}: measured max distance / ε", default["max_distance"] / DEFAULT_TOLERANCE
        )
    return result


def _render_sweep(session, result):
    """Frame time against screen-space error for a sweep of grids and the ``--segments auto`` pick."""
    from normaltools.frames import Mesh
    from normaltools.render import (
        brick_normal_map,
        render,
        torus_scene,
        torus_segments_for_camera,
        verify_torus_tessellation,
    )
    from normaltools.render.scenes import TORUS, torus_camera

    queue = session.queue
    size = int(session.options.get("render_size", session.pick(128, 384)))
    camera = torus_camera((size, size))
    normal_map = brick_normal_map(128)
    auto, epsilon = torus_segments_for_camera(camera, TORUS["major"], TORUS["minor"])
    grids: list[tuple[int, ...]]
    grids = [(n, n // 2) for n in session.pick((16, 32, 64, 224), (16, 32, 48, 64, 96, 128, 224, 384))]
    grids.append(tuple(auto))
    rows, contenders = {}, {}
    for segments in grids:
        label = f"{segments[0]}×{segments[1]}" + (" (auto)" if segments == tuple(auto) else "")
        scene = torus_scene(segments=segments, camera=camera, normal_map=normal_map, queue=queue)
        assert isinstance(scene.surface, Mesh)  # segments given: tessellated
        check = verify_torus_tessellation(scene.surface, camera, queue=queue)
        rows[label] = {
            "segments": list(segments),
            "triangles": scene.surface.triangle_count,
            "max_pixels": check.max_pixels,
            "off_silhouette": check.off_silhouette,
            "auto": segments == tuple(auto),
        }
        contenders[f"render {label}"] = lambda scene=scene: render(scene, queue=queue)
        session.tick()
    seconds = harness.interleaved(contenders, repeats=session.pick(3, 5), step=session.tick)
    result.add_timings(seconds, work=size * size / 1e6, unit="M pixels")
    for label, row in rows.items():
        row["frame_ms"] = result.timings[f"render {label}"].median * 1e3
    dense = rows.get("224×112")
    auto_row = next(row for row in rows.values() if row["auto"])
    result.figures["render_sweep"] = {"size": size, "auto_segments": list(auto), "auto_epsilon": epsilon, "grids": rows}
    points = [
        {
            "label": f"{label}: {row['triangles']:,} tris",
            "x": row["frame_ms"],
            "y": row["max_pixels"],
            "group": "--segments auto" if row["auto"] else "fixed grids",
            "default": row["auto"],
        }
        for label, row in rows.items()
    ]
    result.charts.append(
        harness.tradeoff_chart(
            "tessellation_render",
            f"Torus render ({size}²): frame time against the largest screen-space chord error",
            "frame time (ms, median; BVH built once per scene)",
            "max distance to the true torus (pixels)",
            points,
            higher_x_is_better=False,
            note=f"★: --segments auto = {auto[0]}×{auto[1]} (chord error ≤ ½ pixel at the nearest depth, ε = {epsilon:.3g})",
        )
    )
    result.headline_ratio(f"--segments auto at {size}²: max screen error", auto_row["max_pixels"], "px")
    if dense:
        result.headline_ratio("--segments auto: triangles / 224×112's", auto_row["triangles"] / dense["triangles"])
        result.headline_ratio("--segments auto: frame time / 224×112's", auto_row["frame_ms"] / dense["frame_ms"])
