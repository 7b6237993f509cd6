"""Rendering: primary rays against Embree, shading against its reference, the whole frame.

The notes' torus scene (M = 6, N = 2, eye (0, −18, 10), fov 45°, light (10, −10, 15)) tessellated
to ``segments`` (224 × 112 = 50,176 triangles full, 96 × 48 quick), one ray per pixel of a W × W
frame (512² full, 128² quick), as ``benchmarks/bench_render.py`` measured it:

- BVH build: LBVH (the default; Morton order, Karras hierarchy kernel) and binned SAH, against
  Embree's (embreex: scene, mesh and the first commit);
- primary rays: ``raycast.cast`` on both trees (OpenCL traversal, transfers included) against
  Embree on the same rays, and the NumPy reference (brute force, float64) on a sample of them;
  accuracy: the fraction of sampled rays whose hit/miss differs from that reference;
- ``raycast.cast_camera`` on the scene's tree (LBVH): the rays made in the kernel from the
  camera, nothing transferred but the hits, against Embree on the same rays (made on the host);
- shading: ``interpolate_surface`` + ``shade`` (kernel) against the NumPy ``shade`` on a sample,
  accuracy the largest colour difference from it there;
- shadow rays: ``raycast.occluded`` against Embree's occlusion query;
- the whole ``render`` without shadows (BVH and mip chain already built, as for every later frame):
  the device-resident frame (the default, ``render.frame``) and the step-by-step path
  (``resident=False``: host arrays between the stages), interleaved in the same rounds.

Embree is the compute-bound peer (skipped, and said so, without embreex). Settings: ``size``,
``segments`` (n_s, as "224"; n_t = n_s / 2), ``reference_rays``.
"""

from __future__ import annotations

import numpy as np

from ..vectors import unit_or
from . import harness

NAME = "rendering"
TITLE = "rendering: primary rays against Embree, shading, the whole frame"
IN_FULL_RUN = True


def run(session) -> harness.Result:
    from normaltools import raycast
    from normaltools.frames import Mesh
    from normaltools.reference import raycast as reference_raycast
    from normaltools.render import brick_normal_map, render, torus_scene
    from normaltools.render.scenes import torus_camera
    from normaltools.shading import interpolate_surface, shade

    result = harness.Result(TITLE)
    queue = session.queue
    if queue is None:
        result.skipped["rendering"] = "no OpenCL device: the renderer's kernels are what is measured"
        return result
    size = int(session.options.get("size", session.pick(128, 512)))
    n_s = int(session.options.get("segments", session.pick(96, 224)))
    camera = torus_camera((size, size))
    scene = torus_scene(segments=(n_s, n_s // 2), camera=camera, normal_map=brick_normal_map(), queue=queue)
    mesh = scene.surface
    assert isinstance(mesh, Mesh)  # segments given: tessellated
    origins, directions = camera.rays()
    origins, directions = origins.reshape(-1, 3).copy(), directions.reshape(-1, 3).copy()
    count = len(origins)
    corners = mesh.positions[mesh.indices].astype(np.float32)
    lbvh = raycast.build(mesh.positions, mesh.indices, method="lbvh", queue=queue)
    sah = raycast.build(mesh.positions, mesh.indices, method="sah")
    render(scene, queue=queue)  # builds and keeps the scene's BVH and mip chain
    session.tick()

    sample = np.arange(0, count, max(1, count // int(session.options.get("reference_rays", session.pick(100, 400)))))
    reference = reference_raycast.cast_nearest(corners, origins[sample], directions[sample])
    reference_hit = np.asarray(reference[0]) >= 0  # (t, triangle, barycentric): t = −1 on a miss
    hits = raycast.cast(lbvh, origins, directions, queue=queue)
    accuracy = {
        "lbvh": float(np.mean(hits.hit[sample] != reference_hit)),
        "sah": float(np.mean(raycast.cast(sah, origins, directions, queue=queue).hit[sample] != reference_hit)),
        "reference": 0.0,
    }
    camera_hits = raycast.cast_camera(scene.bvh(queue=queue), camera, queue=queue)
    accuracy["cast_camera"] = float(np.mean(camera_hits.hit.reshape(-1)[sample] != reference_hit))

    surface = interpolate_surface(mesh, hits, queue=queue)
    picked = np.flatnonzero(surface.hit)[:: max(1, int(surface.hit.sum()) // session.pick(2000, 20000))]
    part = type(surface)(*(np.ascontiguousarray(a[picked]) for a in surface))
    ours = shade(part, eye=camera.eye, light=scene.light, normal_map=scene.normal_map, queue=queue).color
    expected = shade(part, eye=camera.eye, light=scene.light, normal_map=scene.normal_map, backend="numpy").color
    result.figures["shading_max_difference_from_reference"] = float(np.abs(ours - expected).max())

    hit = surface.hit
    normal = unit_or(surface.normal[hit])
    shadow_origins = (surface.position[hit] + 1e-3 * normal).astype(np.float32)
    towards = (np.asarray(scene.light.position, np.float32) - shadow_origins).astype(np.float32)

    contenders = {
        "BVH build lbvh": lambda: raycast.build(mesh.positions, mesh.indices, method="lbvh", queue=queue),
        "BVH build sah": lambda: raycast.build(mesh.positions, mesh.indices, method="sah"),
        "primary rays lbvh": lambda: raycast.cast(lbvh, origins, directions, queue=queue),
        "primary rays sah": lambda: raycast.cast(sah, origins, directions, queue=queue),
        "primary rays NumPy reference (sample)": lambda: reference_raycast.cast_nearest(
            corners, origins[sample], directions[sample]
        ),
        "shading (interpolate + shade) opencl": lambda: shade(
            interpolate_surface(mesh, hits, queue=queue),
            eye=camera.eye,
            light=scene.light,
            normal_map=scene.normal_map,
            queue=queue,
        ),
        "shade NumPy reference (sample)": lambda: shade(
            part, eye=camera.eye, light=scene.light, normal_map=scene.normal_map, backend="numpy"
        ),
        "shadow rays lbvh": lambda: raycast.occluded(lbvh, shadow_origins, towards, tmin=1e-6, tmax=1.0, queue=queue),
        "primary rays lbvh cast_camera (rays made in the kernel)": lambda: raycast.cast_camera(
            scene.bvh(queue=queue), camera, queue=queue
        ),
        "frame (render, no shadows)": lambda: render(scene, queue=queue),
        "frame step by step (render resident=False, no shadows)": lambda: render(scene, resident=False, queue=queue),
    }
    work = {name: count / 1e6 for name in contenders}
    work["primary rays NumPy reference (sample)"] = len(sample) / 1e6
    work["shade NumPy reference (sample)"] = len(picked) / 1e6
    work["shadow rays lbvh"] = len(shadow_origins) / 1e6
    work["BVH build lbvh"] = work["BVH build sah"] = mesh.triangle_count / 1e6
    try:
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh

        def embree_build():
            embree = rtcore_scene.EmbreeScene()  # pyright: ignore[reportAttributeAccessIssue] (compiled, no stubs)
            TriangleMesh(embree, corners)
            embree.run(origins[:1], directions[:1], output=1)  # the first query commits the scene
            return embree

        embree = embree_build()
        embree_hit = embree.run(origins, directions, output=1)["primID"] >= 0
        accuracy["embree"] = float(np.mean(embree_hit[sample] != reference_hit))
        contenders["BVH build Embree (peer)"] = embree_build
        contenders["primary rays Embree (peer)"] = lambda: embree.run(origins, directions, output=1)
        contenders["shadow rays Embree (peer)"] = lambda: embree.run(
            shadow_origins, towards, dists=np.ones(len(towards), np.float32), query="OCCLUDED"
        )
        work["BVH build Embree (peer)"] = mesh.triangle_count / 1e6
        work["primary rays Embree (peer)"] = count / 1e6
        work["shadow rays Embree (peer)"] = len(shadow_origins) / 1e6
    except ImportError:
        result.skipped["embreex"] = "not installed (pip install embreex)"
    session.tick()
    seconds = harness.interleaved(contenders, repeats=session.pick(3, 5), step=session.tick)

    def unit(name):
        return (
            "M triangles"
            if name.startswith("BVH")
            else "M pixels"
            if name.startswith(("shad", "frame")) and not name.startswith("shadow")
            else "M rays"
        )

    for kind in ("M triangles", "M pixels", "M rays"):
        result.add_timings(
            {name: samples for name, samples in seconds.items() if unit(name) == kind}, work=work, unit=kind
        )
    result.figures["scene"] = {
        "size": size,
        "triangles": mesh.triangle_count,
        "rays": count,
        "reference_sample": len(sample),
        "shading_sample": len(picked),
    }
    result.figures["hit_miss_disagreement_with_reference"] = accuracy

    labels = {
        "lbvh": "primary rays lbvh",
        "sah": "primary rays sah",
        "embree": "primary rays Embree (peer)",
        "cast_camera": "primary rays lbvh cast_camera (rays made in the kernel)",
        "reference": "primary rays NumPy reference (sample)",
    }
    points = [
        {
            "label": name,
            "x": result.timings[labels[name]].per_second,
            "y": accuracy[name],
            "group": "peer" if name == "embree" else name,
            "default": name == "lbvh",
            "on_front": name != "reference",
        }
        for name in accuracy
        if labels[name] in result.timings
    ]
    result.charts.append(
        harness.tradeoff_chart(
            "rendering_primary_rays",
            f"Primary rays ({size}², {mesh.triangle_count:,} triangles): hit/miss disagreement "
            "with the float64 brute force against rays per second",
            "million rays per second (median)",
            "fraction of sampled rays disagreeing with the reference",
            points,
            y_floor=1e-4,
            note=f"{len(sample)} sampled rays; 0 drawn at the floor; ★ LBVH, the default",
        )
    )
    shading_points = [
        {
            "label": "interpolate + shade (OpenCL)",
            "x": result.timings["shading (interpolate + shade) opencl"].per_second,
            "y": max(result.figures["shading_max_difference_from_reference"], 1e-8),
            "group": "opencl",
            "default": True,
        },
        {
            "label": "shade (NumPy reference)",
            "x": result.timings["shade NumPy reference (sample)"].per_second,
            "y": 1e-8,
            "group": "numpy",
            "on_front": False,
        },
    ]
    result.charts.append(
        harness.tradeoff_chart(
            "rendering_shading",
            "Shading: largest colour difference from the NumPy reference against pixels per second",
            "million pixels per second (median)",
            "max |colour − reference|",
            shading_points,
            y_floor=1e-8,
            note="the reference is the truth here (drawn at the floor)",
        )
    )
    if "primary rays Embree (peer)" in result.timings:
        result.headline_ratio(
            "primary rays: ours (LBVH) / Embree rate",
            result.timings["primary rays Embree (peer)"].median / result.timings["primary rays lbvh"].median,
        )
        result.headline_ratio(
            "primary rays: ours (cast_camera, LBVH) / Embree rate",
            result.timings["primary rays Embree (peer)"].median
            / result.timings["primary rays lbvh cast_camera (rays made in the kernel)"].median,
        )
        result.headline_ratio(
            "shadow rays: ours / Embree rate",
            result.timings["shadow rays Embree (peer)"].median / result.timings["shadow rays lbvh"].median,
        )
    result.headline_ratio("frame time", result.timings["frame (render, no shadows)"].median * 1e3, "ms")
    result.headline_ratio(
        "frame time, step by step (resident=False)",
        result.timings["frame step by step (render resident=False, no shadows)"].median * 1e3,
        "ms",
    )
    result.headline_ratio(
        "frame: device-resident / step-by-step time",
        result.timings["frame (render, no shadows)"].median
        / result.timings["frame step by step (render resident=False, no shadows)"].median,
    )
    return result
