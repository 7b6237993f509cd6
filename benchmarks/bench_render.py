"""Renderer speed: ``python benchmarks/bench_render.py [--size 1024] [--rounds 3]``.

The notes' torus scene (M = 6, N = 2, eye (0, −18, 10), fov 45°, light (10, −10, 15)) tessellated
to ≈ 50k triangles, a W×W frame (default 1024²), one ray per pixel:

- BVH build: ours (host binned SAH in NumPy; and the LBVH: Morton order, Karras hierarchy kernel)
  against Embree's (embreex, scene + mesh + first commit), each including the four-wide collapse;
- primary rays: ``raycast.cast`` (OpenCL traversal, transfers included) against Embree on the same
  rays, and the NumPy reference (brute force) on a sample of them, rates extrapolated;
  ``raycast.cast_camera`` (the rays made in the kernel, nothing transferred but the hits);
  (the rows below use the SAH tree unless they say LBVH; ``render`` uses the default, LBVH);
- shading: attribute interpolation + ``shade`` (kernel) and the NumPy reference;
- shadow rays: ``raycast.occluded`` against Embree's occlusion query on the same rays;
- the whole ``render`` of the frame without shadows (rays, cast, interpolation, trilinear shading),
  the scene's BVH and mip chain already built (they are built once per scene): the
  device-resident frame (the default, ``render.frame``) and the step-by-step path
  (``resident=False``: host arrays between the stages), interleaved.

Every round runs all of them back to back (the machine is shared and noisy); ratios are taken
within a round, and the table shows each figure's median over the rounds. Prints Markdown.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np


def _timed(function):
    start = time.perf_counter()
    result = function()
    return time.perf_counter() - start, result


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=1024)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--segments", type=int, nargs=2, default=(224, 112), help="torus tessellation (50,176 triangles)")
    parser.add_argument("--reference-rays", type=int, default=300, help="rays for the NumPy reference's rate")
    args = parser.parse_args(argv)

    from embreex import rtcore_scene
    from embreex.mesh_construction import TriangleMesh

    from normaltools import raycast
    from normaltools.reference import raycast as reference_raycast
    from normaltools.render import brick_normal_map, render, torus_scene
    from normaltools.render.scenes import torus_camera
    from normaltools.runtime import default_queue, device_info
    from normaltools.shading import interpolate_surface, shade

    queue = default_queue()
    camera = torus_camera((args.size, args.size))
    scene = torus_scene(segments=tuple(args.segments), camera=camera, normal_map=brick_normal_map(), queue=queue)
    mesh = scene.surface
    origins, directions = camera.rays()
    origins, directions = origins.reshape(-1, 3).copy(), directions.reshape(-1, 3).copy()
    count = len(origins)
    corners = mesh.positions[mesh.indices].astype(np.float32)
    # Warm up: kernels compiled, caches filled.
    bvh = raycast.build(mesh.positions, mesh.indices, method="sah")
    raycast.cast(bvh, origins[:1000], directions[:1000], queue=queue)
    raycast.occluded(bvh, origins[:1000], directions[:1000], queue=queue)
    render(scene, queue=queue)  # builds and keeps the scene's BVH and mip chain: frames reuse them

    raycast.build(mesh.positions, mesh.indices, method="lbvh", queue=queue)
    figures = {key: [] for key in ("build", "lbvh_build", "lbvh_primary", "embree_build", "primary",
                                   "embree_primary", "reference_primary",
                                   "shading", "reference_shading", "shadow", "embree_shadow", "frame",
                                   "camera_primary", "steps_frame")}
    load_before = os.getloadavg()[0]
    for _ in range(args.rounds):
        seconds, bvh = _timed(lambda: raycast.build(mesh.positions, mesh.indices, method="sah"))
        figures["build"].append(seconds)
        seconds, lbvh = _timed(lambda: raycast.build(mesh.positions, mesh.indices, method="lbvh", queue=queue))
        figures["lbvh_build"].append(seconds)

        def embree_build():
            embree = rtcore_scene.EmbreeScene()
            TriangleMesh(embree, corners)
            embree.run(origins[:1], directions[:1], output=1)  # the first query commits the scene
            return embree

        seconds, embree = _timed(embree_build)
        figures["embree_build"].append(seconds)
        seconds, hits = _timed(lambda: raycast.cast(bvh, origins, directions, queue=queue))
        figures["primary"].append(seconds)
        seconds, embree_hits = _timed(lambda: embree.run(origins, directions, output=1))
        figures["embree_primary"].append(seconds)
        seconds, _ = _timed(lambda: raycast.cast(lbvh, origins, directions, queue=queue))
        figures["lbvh_primary"].append(seconds)
        seconds, camera_hits = _timed(lambda: raycast.cast_camera(scene.bvh(queue=queue), camera, queue=queue))
        figures["camera_primary"].append(seconds)
        sample = slice(0, count, max(1, count // args.reference_rays))
        seconds, _ = _timed(lambda: reference_raycast.cast_nearest(corners, origins[sample], directions[sample]))
        figures["reference_primary"].append(seconds / len(origins[sample]) * count)

        def shading():
            surface = interpolate_surface(mesh, hits, queue=queue)
            return surface, shade(surface, eye=camera.eye, light=scene.light, normal_map=scene.normal_map, queue=queue)

        seconds, (surface, _) = _timed(shading)
        figures["shading"].append(seconds)
        picked = np.flatnonzero(surface.hit)[:: max(1, count // 20000)]
        part = type(surface)(*(np.ascontiguousarray(a[picked]) for a in surface))
        seconds, _ = _timed(lambda: shade(part, eye=camera.eye, light=scene.light, normal_map=scene.normal_map,
                                          backend="numpy"))
        figures["reference_shading"].append(seconds / len(picked) * count)

        hit = surface.hit
        normal = surface.normal[hit] / np.linalg.norm(surface.normal[hit], axis=1, keepdims=True)
        shadow_origins = (surface.position[hit] + 1e-3 * normal).astype(np.float32)
        towards = (np.asarray(scene.light.position, np.float32) - shadow_origins).astype(np.float32)
        seconds, blocked = _timed(lambda: raycast.occluded(bvh, shadow_origins, towards, tmin=1e-6, tmax=1.0,
                                                           queue=queue))
        figures["shadow"].append(seconds)
        seconds, embree_blocked = _timed(lambda: embree.run(shadow_origins, towards, dists=np.ones(len(towards), np.float32),
                                                           query="OCCLUDED"))
        figures["embree_shadow"].append(seconds)
        seconds, _ = _timed(lambda: render(scene, queue=queue))
        figures["frame"].append(seconds)
        seconds, _ = _timed(lambda: render(scene, resident=False, queue=queue))
        figures["steps_frame"].append(seconds)
    load_after = os.getloadavg()[0]
    agree = np.count_nonzero(hits.hit == (embree_hits["primID"] >= 0)) / count
    camera_agree = np.count_nonzero(camera_hits.hit.reshape(-1) == (embree_hits["primID"] >= 0)) / count
    shadow_agree = np.count_nonzero(blocked == (np.asarray(embree_blocked) >= 0)) / len(blocked) \
        if np.asarray(embree_blocked).dtype != bool else np.count_nonzero(blocked == embree_blocked) / len(blocked)

    def median(key):
        return statistics.median(figures[key])

    def ratio(a, b):
        return statistics.median([x / y for x, y in zip(figures[a], figures[b])])

    info = device_info(queue)
    print(f"Torus scene, {mesh.triangle_count:,} triangles, {args.size}² rays ({count:,}), {args.rounds} interleaved "
          f"rounds (medians), {info['device']} ({info['compute_units']} compute units), machine shared "
          f"(load average {load_before:.1f} before, {load_after:.1f} after).\n")
    print("| stage | ours | Embree (embreex) | ours / Embree | NumPy reference |")
    print("|---|---|---|---|---|")
    print(f"| BVH build, SAH | {median('build') * 1e3:.0f} ms ({len(bvh.wide_nodes):,} wide nodes, "
          f"depth {bvh.wide_depth}) | {median('embree_build') * 1e3:.0f} ms | {ratio('build', 'embree_build'):.1f}× "
          "the time | – |")
    print(f"| BVH build, LBVH (the default) | {median('lbvh_build') * 1e3:.0f} ms ({len(lbvh.wide_nodes):,} wide nodes, depth "
          f"{lbvh.wide_depth}) | | {ratio('lbvh_build', 'embree_build'):.1f}× the time | – |")
    rate = count / median("primary") / 1e6
    print(f"| primary rays, SAH tree | {median('primary') * 1e3:.0f} ms ({rate:.2f} M rays/s) | "
          f"{median('embree_primary') * 1e3:.0f} ms ({count / median('embree_primary') / 1e6:.2f} M rays/s) | "
          f"{1 / ratio('primary', 'embree_primary'):.2f}× Embree's rate | "
          f"{median('reference_primary'):.0f} s (brute force, extrapolated) |")
    print(f"| primary rays, LBVH tree | {median('lbvh_primary') * 1e3:.0f} ms "
          f"({count / median('lbvh_primary') / 1e6:.2f} M rays/s) | | {1 / ratio('lbvh_primary', 'embree_primary'):.2f}× "
          f"Embree's rate ({ratio('lbvh_primary', 'primary'):.2f}× the SAH tree's time) | – |")
    print(f"| primary rays, LBVH tree, rays made in the kernel (`cast_camera`) | {median('camera_primary') * 1e3:.0f} ms "
          f"({count / median('camera_primary') / 1e6:.2f} M rays/s) | | "
          f"**{1 / ratio('camera_primary', 'embree_primary'):.2f}× Embree's rate** | – |")
    print(f"| shading (interpolate + shade) | {median('shading') * 1e3:.0f} ms | – | – | "
          f"{median('reference_shading') * 1e3:.0f} ms (shade only, extrapolated) |")
    print(f"| shadow rays ({len(shadow_origins):,}) | {median('shadow') * 1e3:.0f} ms | "
          f"{median('embree_shadow') * 1e3:.0f} ms | {1 / ratio('shadow', 'embree_shadow'):.2f}× Embree's rate | – |")
    print(f"| whole frame, no shadows (`render`, device-resident) | **{median('frame') * 1e3:.0f} ms** | – | "
          f"{ratio('frame', 'embree_primary'):.2f}× Embree's primary cast | – |")
    print(f"| whole frame, no shadows, step by step (`resident=False`) | {median('steps_frame') * 1e3:.0f} ms | – | "
          f"{ratio('steps_frame', 'embree_primary'):.2f}× Embree's primary cast; the resident frame takes "
          f"{ratio('frame', 'steps_frame'):.2f}× its time | – |")
    print(f"\nHit/miss agreement with Embree: primary {agree:.5f} (`cast_camera` {camera_agree:.5f}), "
          f"shadow {shadow_agree:.5f}. Frames per round: " + ", ".join(f"{x * 1e3:.0f}" for x in figures["frame"])
          + " ms; Embree's primary cast: " + ", ".join(f"{x * 1e3:.0f}" for x in figures["embree_primary"]) + " ms.")


if __name__ == "__main__":
    main()
