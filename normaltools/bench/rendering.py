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

- ray casting on the three meshes of issue 20 (``RAY_MESHES``: torus 50k, torus 1M, icosphere
  1.3M; 1024² primary rays full, the 50k torus at 256² quick): primary rays (``cast`` and
  ``cast_camera``), shadow rays (any hit, towards ``RAY_LIGHT``) and bake-like rays (short, back
  along the normal) against Embree, wall and process CPU time (the runtime's threads count in it),
  ours also on a one-compute-unit sub-device (one worker thread, as Embree's one thread per call);
  on the first mesh every other round runs beside a CPU-bound process in its own session, and the
  JSON gives each contender's rate beside it over its rate alone (``figures.ray_meshes``).

Embree is the compute-bound peer (skipped, and said so, without embreex). Settings: ``size``,
``segments`` (n_s, as "224"; n_t = n_s / 2), ``reference_rays``; ``meshes`` (comma-separated names
of ``RAY_MESHES``, empty to skip the part), ``ray_size``.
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
    if session.options.get("meshes", True) != "":
        _ray_meshes(session, result, raycast)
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


# --- ray casting on the three meshes (issue 20) -------------------------------------------------

#: The meshes of the ray-casting comparison: name → (what, triangles).
RAY_MESHES = {
    "torus 50k": "the notes' torus, 224 × 112 segments (50,176 triangles)",
    "torus 1M": "the notes' torus, 1000 × 500 segments (1,000,000 triangles)",
    "icosphere 1.3M": "an icosahedron subdivided 8 times, radius 5 (1,310,720 triangles)",
}
#: Where the light of the shadow rays stands (the torus scene's).
RAY_LIGHT = (10.0, -10.0, 15.0)


def _ray_mesh(name, size):
    from normaltools.raycast import Camera
    from normaltools.render.scenes import icosphere, torus_camera
    from normaltools.torus import tessellate_torus

    if name == "icosphere 1.3M":
        sphere = icosphere(8, radius=5.0)
        positions, indices = sphere.positions.astype(np.float32), sphere.indices
        return (
            positions,
            indices,
            Camera(eye=(0, -14, 6), target=(0, 0, 0), up=(0, 0, 1), fov=45, width=size, height=size),
        )
    mesh = tessellate_torus(6, 2, segments=(224, 112) if name == "torus 50k" else (1000, 500))
    return np.asarray(mesh.positions, np.float32), np.asarray(mesh.indices, np.int32), torus_camera((size, size))


def _secondary_rays(positions, indices, origins, directions, hits):
    """Shadow rays (from 1e-3 above each primary hit towards ``RAY_LIGHT``, tmax 1) and bake-like
    rays (from 0.05 above each hit back along the face normal, tmax 0.1), in pixel order."""
    hit = hits.hit
    corners = positions[indices[hits.triangle[hit]]]
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    normal *= -np.sign((normal * directions[hit]).sum(axis=1, keepdims=True))  # towards the eye
    point = origins[hit] + hits.t[hit, None] * directions[hit]
    shadow_origins = (point + 1e-3 * normal).astype(np.float32)
    towards = (np.asarray(RAY_LIGHT, np.float32) - shadow_origins).astype(np.float32)
    bake_origins = (point + 0.05 * normal).astype(np.float32)
    return shadow_origins, towards, bake_origins, (-normal).astype(np.float32)


def _one_compute_unit_queue(queue):
    """A queue on a one-compute-unit sub-device of ``queue``'s device, and the sub-devices and
    context, which must outlive it (Intel's runtime invalidates the context once they are
    released); None where the device cannot be partitioned. Meant as one worker thread, as
    Embree's one thread per call; but on Intel's CPU runtime (Zen 5, 2 cores) the calling thread
    works beside the sub-device's worker: its casts took CPU time twice their wall time, as the
    whole device's (docs/render.md). One thread is ``CL_CONFIG_CPU_TBB_NUM_WORKERS=1`` in the
    environment of a process of its own."""
    import pyopencl as cl

    try:
        devices = queue.device.create_sub_devices([cl.device_partition_property.EQUALLY, 1])
        context = cl.Context(devices[:1])
        return cl.CommandQueue(context), (devices, context)
    except cl.Error:
        return None, None


def _timed_rounds(contenders, *, repeats, step, spinner_rounds=False):
    """Round-robin timings with wall and process CPU time (the runtime's threads count in it):
    ``{(name, loaded): [(wall, cpu), ...]}``; with ``spinner_rounds``, every other round runs
    beside one CPU-bound process in its own session (``python -c 'while True: pass'``: as another
    user's job, a scheduling group of its own)."""
    import subprocess
    import sys
    import time

    for run in contenders.values():
        run()
    samples = {}
    for round_index in range(repeats * (2 if spinner_rounds else 1)):
        loaded = spinner_rounds and round_index % 2 == 1
        spinner = (
            subprocess.Popen([sys.executable, "-c", "while True: pass"], start_new_session=True) if loaded else None
        )
        try:
            if spinner is not None:
                time.sleep(0.3)  # let it reach the scheduler's steady state
            for name, run in contenders.items():
                cpu, wall = time.process_time(), time.perf_counter()
                run()
                samples.setdefault((name, loaded), []).append((time.perf_counter() - wall, time.process_time() - cpu))
                step()
        finally:
            if spinner is not None:
                spinner.kill()
                spinner.wait()
    return samples


def _median(values):
    return float(np.median(values))


def _ray_contenders(raycast, bvh, camera, rays, queue, single, embree):
    """The casts of one mesh: ours on every compute unit and on one, Embree's, by ray kind."""
    (origins, directions), (shadow_origins, towards), (bake_origins, inward) = rays
    ones, bake_tmax = np.ones(len(towards), np.float32), np.full(len(inward), 0.1, np.float32)
    contenders = {
        "primary, ours (cast)": lambda: raycast.cast(bvh, origins, directions, queue=queue),
        "primary, ours (cast_camera)": lambda: raycast.cast_camera(bvh, camera, queue=queue),
        "shadow, ours": lambda: raycast.occluded(bvh, shadow_origins, towards, tmin=1e-6, tmax=1.0, queue=queue),
        "bake, ours": lambda: raycast.cast(bvh, bake_origins, inward, tmax=bake_tmax, queue=queue),
    }
    if single is not None:
        contenders |= {
            "primary, ours one compute unit (cast_camera)": lambda: raycast.cast_camera(bvh, camera, queue=single),
            "shadow, ours one compute unit": lambda: raycast.occluded(
                bvh, shadow_origins, towards, tmin=1e-6, tmax=1.0, queue=single
            ),
            "bake, ours one compute unit": lambda: raycast.cast(
                bvh, bake_origins, inward, tmax=bake_tmax, queue=single
            ),
        }
    if embree is not None:
        contenders |= {
            "primary, Embree (peer)": lambda: embree.run(origins, directions, output=1),
            "shadow, Embree (peer)": lambda: embree.run(shadow_origins, towards, dists=ones, query="OCCLUDED"),
            "bake, Embree (peer)": lambda: embree.run(bake_origins, inward, dists=bake_tmax, output=1),
        }
    return contenders


def _ray_meshes(session, result, raycast):
    """Primary, shadow and bake rays on ``RAY_MESHES`` (1024² primary rays full, 256² quick) against
    Embree, wall and CPU time; on the first mesh also beside a second CPU-bound process."""
    import os

    queue = session.queue
    size = int(session.options.get("ray_size", session.pick(256, 1024)))
    names = str(session.options.get("meshes", session.pick("torus 50k", ",".join(RAY_MESHES)))).split(",")
    single, _alive = _one_compute_unit_queue(queue)
    if single is None:
        result.skipped["one compute unit"] = "the device cannot be partitioned into one-unit sub-devices"
    try:
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh
    except ImportError:
        rtcore_scene = TriangleMesh = None
    figures = {"primary_rays": f"{size}²", "load_average_before": os.getloadavg()[0]}
    for index, name in enumerate(names):
        positions, indices, camera = _ray_mesh(name, size)
        bvh = raycast.build(positions, indices, queue=queue)
        origins, directions = (a.reshape(-1, 3).copy() for a in camera.rays())
        hits = raycast.cast(bvh, origins, directions, queue=queue)
        shadow_origins, towards, bake_origins, inward = _secondary_rays(positions, indices, origins, directions, hits)
        embree = None
        agreement = {}
        if rtcore_scene is not None and TriangleMesh is not None:
            embree = rtcore_scene.EmbreeScene()  # pyright: ignore[reportAttributeAccessIssue] (compiled, no stubs)
            TriangleMesh(embree, positions[indices])
            embree_hit = embree.run(origins, directions, output=1)["primID"] >= 0
            blocked = raycast.occluded(bvh, shadow_origins, towards, tmin=1e-6, tmax=1.0, queue=queue)
            embree_blocked = (
                embree.run(shadow_origins, towards, dists=np.ones(len(towards), np.float32), query="OCCLUDED") == 0
            )
            agreement = {
                "primary_hit_miss_differences": int(np.count_nonzero(hits.hit != embree_hit)),
                "shadow_occluded_differences": int(np.count_nonzero(blocked != embree_blocked)),
            }
        rays = ((origins, directions), (shadow_origins, towards), (bake_origins, inward))
        contenders = _ray_contenders(raycast, bvh, camera, rays, queue, single, embree)
        count = {"primary": len(origins), "shadow": len(towards), "bake": len(inward)}
        session.tick()
        samples = _timed_rounds(contenders, repeats=session.pick(3, 5), step=session.tick, spinner_rounds=index == 0)
        load = os.getloadavg()[0]
        timings = {}
        for (contender, loaded), values in samples.items():
            timings.setdefault(contender, {})["loaded" if loaded else "alone"] = {
                "wall_seconds": _median([wall for wall, _ in values]),
                "cpu_seconds": _median([cpu for _, cpu in values]),
            }
        alone = {}
        for (contender, loaded), values in samples.items():
            if not loaded:
                alone[f"{name}: {contender} rays"] = [wall for wall, _ in values]
        result.add_timings(
            alone, work={f"{name}: {c} rays": count[c.split(",")[0]] / 1e6 for c in contenders}, unit="M rays"
        )
        ratios = {}
        if embree is not None:
            for kind in count:
                peer = timings[f"{kind}, Embree (peer)"]
                for contender in contenders:
                    if contender.startswith(kind) and "Embree" not in contender:
                        ours = timings[contender]
                        ratios[contender] = {
                            f"{clock}_{state}": peer[state][f"{clock}_seconds"] / ours[state][f"{clock}_seconds"]
                            for state in ours
                            for clock in ("wall", "cpu")
                        }
                        if "loaded" in ours:  # rate beside the spinner / rate without it
                            ratios[contender]["drop"] = ours["alone"]["wall_seconds"] / ours["loaded"]["wall_seconds"]
                            ratios[contender]["peer_drop"] = (
                                peer["alone"]["wall_seconds"] / peer["loaded"]["wall_seconds"]
                            )
        figures[name] = {
            "mesh": RAY_MESHES.get(name, name),
            "triangles": len(indices),
            "rays": count,
            "wide_depth": bvh.wide_depth,
            "load_average_after": load,
            "agreement_with_embree": agreement,
            "median_seconds": timings,
            "ours_over_embree_rate": ratios,
        }
        for contender, ratio in ratios.items():
            result.headline_ratio(f"{name} {contender} / Embree rate (wall)", ratio["wall_alone"])
            if "drop" in ratio:
                result.headline_ratio(
                    f"{name} {contender}: rate beside a CPU-bound process / alone (Embree's: {ratio['peer_drop']:.2f})",
                    ratio["drop"],
                )
    result.figures["ray_meshes"] = figures
