"""Baking: MikkTSpace against the original C, and a high → low bake of a displaced torus.

As ``benchmarks/bench_bake.py`` measured it:

- MikkTSpace (``mikktspace_tangents``, OpenCL and NumPy) against the original ``mikktspace.c``
  on three meshes: the torus of 1000 × 500 segments (1,000,000 triangles; 300 × 150 quick;
  M = 1, N = 0.25, uv scale 4 × 1), the same torus with seams and degenerates
  (``seams_and_degenerates``: uv mirrored about u = 2, a tenth of the vertices duplicated and
  used by a fifth of the triangles, collapsed edges, zero uv areas, repeated and flipped
  triangles) and a small torus of 100 × 50 (10,000 triangles; 30 × 15 quick). The original is the
  one the tests build (``tests/oracles.py``: pymikktspace 0.3.0 compiles ``mikktspace.c`` into
  its extension, cached in normaltools' cache folder), called in this process through
  ``benchmarks/mikktspace_peer.c`` (gcc -O2, a shared library whose callbacks read flat per-corner
  arrays made beforehand, as a C caller would hold them; pymikktspace's own callbacks go through
  Python objects and would time those). Every contender runs round-robin, so each ratio (ours /
  the C's median, per mesh and backend) is measured under the same load; the load average before
  and after is recorded. Accuracy: the largest tangent angle from the C's tangents and whether
  every w agrees, and for the plain tori the largest angle from the analytic frame (per corner,
  seams included). The C peer is skipped, and said so, without gcc or the oracle.
- the bake (``bake_normals``, OpenCL): a 2048² map (256² quick) of a displaced torus (1000 × 500
  segments full, 200 × 100 quick; a sin·cos height, scale 0.02) onto a 64 × 40 torus (front 0.03,
  rear 0.01): the high mesh's BVH build, the uv raster (OpenCL and the NumPy reference) and the
  whole bake, interleaved. Rays per second: the covered texels over the bake's median time less
  the build's and the raster's medians (a lower bound: the rest also makes the tangents, the
  per-texel frames and the padding).

- ambient occlusion and thickness (``occlusion.ambient_occlusion``, ``occlusion.thickness``,
  OpenCL) at points on the same displaced torus as the bake's high mesh (1,000,000 triangles;
  40,000 quick): ``points`` (65,536; 4,096 quick) seeded uniform points on its surface, in
  triangle (grid) order as a bake's texels meet them, with its interpolated vertex normals, ``rays`` (64) each, the default distance (0.1 of the diagonal) and
  offset, against Embree (embreex) casting the same rays in the same run, interleaved: the
  directions made beforehand by the NumPy reference's generator (``reference.occlusion.
  directions``, untimed, in float32), ``occluded`` queries for AO and ``intersect`` for thickness
  (the nearest hit's distance). Ours makes its rays in the kernel; Embree's time is its
  ``run`` alone (embreex loops ``rtcOccluded1``/``rtcIntersect1`` on the calling thread; ours runs
  on every core of the device: the process CPU time per call is recorded beside the wall time).
  Also the BVH build the bake uses (``raycast.build``'s default, LBVH, on the device) against
  Embree's scene build (scene, mesh and the commit the first query makes). Ratios: our rays per
  second over Embree's, our build time over Embree's; the AO difference from Embree's rays.

- the whole normal + AO bake (``bake_maps(maps=("normal", "ao"))``, OpenCL; part ``bake_ao``): a
  ``size``² map (2048²; 256² quick) of the 64 × 40 torus from the same 1M-triangle high mesh,
  ``rays`` AO rays per hit texel (64; 16 quick), against Embree's ray time plus our non-ray time,
  all in one run: the bake's own rays (``bake.bake_rays``) and the AO rays of its hit points cast by
  ours (``raycast.cast``, ``occlusion.ambient_occlusion``) and by Embree (``intersect``, then
  ``occluded`` with the reference generator's directions, made a chunk of points at a time,
  untimed), interleaved. Our non-ray time is the whole bake's median less our two ray times'
  medians; the ratio is the whole bake over (that + Embree's two ray times). Embree's AO answer
  is compared with ours texel by texel.

Settings: ``parts`` (``mikktspace,bake,ao``, the default, or any of them with ``bake_ao``), ``size`` (the bake),
``segments`` (n_s of the large MikkTSpace meshes and of the high mesh; n_t = n_s / 2),
``repeats`` (MikkTSpace rounds: 3 quick, 5 full), ``original_c`` (0: without the C), ``points``
and ``rays`` (the AO part).
"""

from __future__ import annotations

import ctypes
import importlib.util
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from . import harness

NAME = "bake"
TITLE = "baking: MikkTSpace against the original C, the bake of a displaced torus"
IN_FULL_RUN = True

SOURCE_TREE = Path(__file__).resolve().parents[2]
PEER = SOURCE_TREE / "benchmarks" / "mikktspace_peer.c"
ORACLES = SOURCE_TREE / "tests" / "oracles.py"


def _original_c(folder: Path):
    """``(run, None)``: ``run(positions, normals, uv)`` (per corner, float32) → (F·3, 4) tangents by
    the tests' original mikktspace.c; or ``(None, why)``."""
    compiler = shutil.which("gcc")
    if compiler is None:
        return None, "gcc not found"
    for needed in (PEER, ORACLES):
        if not needed.exists():
            return None, f"{needed} not found (a source checkout has it)"
    try:
        spec = importlib.util.spec_from_file_location("normaltools_test_oracles", ORACLES)
        assert spec is not None and spec.loader is not None  # a .py file that exists (checked above)
        oracles = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(oracles)
        loaded = oracles._load_mikktspace()
    except ImportError as error:  # pytest, which the oracles module reports through
        return None, f"tests/oracles.py could not be imported ({error}): pip install 'normaltools[test]'"
    if isinstance(loaded, str):
        return None, loaded
    # the oracles' build of the original C (pymikktspace), a compiled module the checker cannot read
    from mikktspace import mikktspace_c  # pyright: ignore[reportAttributeAccessIssue]

    ctypes.CDLL(mikktspace_c.__file__, mode=ctypes.RTLD_GLOBAL)  # its genTangSpaceDefault, for the peer
    library = folder / "mikktspace_peer.so"
    built = subprocess.run(
        [compiler, "-O2", "-shared", "-fPIC", "-o", str(library), str(PEER)], capture_output=True, text=True
    )
    if built.returncode != 0:
        return None, f"gcc failed: {built.stderr.strip().splitlines()[-1:]}"
    peer = ctypes.CDLL(str(library))
    floats = ctypes.POINTER(ctypes.c_float)
    peer.mikktspace_corners.argtypes = [ctypes.c_int, floats, floats, floats, floats]

    def run(positions, normals, uv):
        tangents = np.empty((len(positions), 4), np.float32)
        if (
            peer.mikktspace_corners(
                len(positions) // 3, *(a.ctypes.data_as(floats) for a in (positions, normals, uv, tangents))
            )
            != 1
        ):
            raise RuntimeError("genTangSpaceDefault failed")
        return tangents

    return run, None


def seams_and_degenerates(mesh, seed=1):
    """``(positions, normals, uv, indices)``: ``mesh`` (a torus) with what a real mesh brings:
    uv mirrored about u = 2 (mirrored tangents meet), a tenth of its vertices duplicated bit for
    bit and used by a fifth of the triangles (more seams to weld), one vertex in 200 moved onto its
    neighbour (degenerate triangles), one in 200 given vertex 0's uv (zero uv areas), a position
    with −0, and 1,000 triangles with a repeated corner, 500 flipped copies and 300 repeated
    triangles appended (edges of three and four triangles)."""
    rng = np.random.default_rng(seed)
    positions, normals, uv = (np.array(a, np.float32) for a in (mesh.positions, mesh.normals, mesh.uv))
    indices = np.array(mesh.indices, np.int64)
    uv[:, 0] = np.abs(uv[:, 0] - 2)
    count = len(positions)
    copies = rng.choice(count, count // 10, replace=False)
    positions, normals, uv = (np.concatenate([a, a[copies]]) for a in (positions, normals, uv))
    remap = np.full(count, -1)
    remap[copies] = count + np.arange(len(copies))
    chosen = rng.choice(len(indices), len(indices) // 5, replace=False)
    corners = indices[chosen]
    moved = remap[corners] >= 0
    corners[moved] = remap[corners][moved]
    indices[chosen] = corners
    collapsed = rng.choice(count, count // 200, replace=False)
    positions[collapsed] = positions[(collapsed + 1) % count]
    uv[rng.choice(count, count // 200, replace=False)] = uv[0]
    positions[5] *= -0.0
    repeated = rng.integers(0, len(positions), (1000, 3))
    repeated[:, 1] = repeated[:, 0]
    indices = np.concatenate([indices, repeated, indices[:500, ::-1], indices[:300]])
    return positions, normals, uv, indices.astype(np.int32)


def _angles(ours, theirs):
    t, c = ours[:, :3].astype(np.float64), theirs[:, :3].astype(np.float64)
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(t, c), axis=1), (t * c).sum(1)))


def _mikktspace(session, result, backends):
    """MikkTSpace's part: timings, ``figures["mikktspace"]`` and the ratios to the C."""
    import normaltools as nt
    from normaltools.mikktspace import mikktspace_tangents

    queue = session.queue
    n_s = int(session.options.get("segments", session.pick(300, 1000)))
    small = session.pick(30, 100)
    repeats = int(session.options.get("repeats", session.pick(3, 5)))
    meshes, analytic = {}, {}
    for label, segments in ((f"torus {n_s}×{n_s // 2}", n_s), (f"torus {small}×{small // 2}", small)):
        mesh = nt.tessellate_torus(1.0, 0.25, segments=(segments, segments // 2), uv_scale=(4, 1), backend="numpy")
        meshes[label] = (mesh.positions, mesh.normals, mesh.uv, mesh.indices)
        analytic[label] = mesh
    seamed = f"torus {n_s}×{n_s // 2} with seams and degenerates"
    meshes[seamed] = seams_and_degenerates(analytic[f"torus {n_s}×{n_s // 2}"])
    contenders, work, figures = {}, {}, {}
    folder = Path(tempfile.mkdtemp(prefix="normaltools-bench-"))
    try:
        original, why = (
            (None, "not asked for (original_c=0)")
            if not int(session.options.get("original_c", 1))
            else _original_c(folder)
        )
        if original is None:
            result.skipped["original mikktspace.c"] = why
        for label, arguments in meshes.items():
            triangles = len(arguments[3])
            figure: dict[str, object] = {"triangles": triangles}
            figures[label] = figure
            corners = np.asarray(arguments[3]).ravel()
            flat = [np.ascontiguousarray(np.asarray(a, np.float32)[corners]) for a in arguments[:3]]
            theirs = original(*flat) if original else None
            for backend in backends:
                options = {"queue": queue} if backend == "opencl" else {"backend": "numpy"}
                name = f"mikktspace {backend}, {label}"
                contenders[name] = lambda a=arguments, o=options: mikktspace_tangents(*a, **o)
                work[name] = triangles / 1e6
                ours = contenders[name]().tangents
                if label in analytic:
                    mesh = analytic[label]
                    figure[f"{backend} max_from_analytic"] = float(
                        nt.frame_errors(ours, mesh.tangents[corners], mesh.normals[corners]).tangent.max()
                    )
                if theirs is not None:
                    both = (np.linalg.norm(ours[:, :3], axis=1) > 0) & (np.linalg.norm(theirs[:, :3], axis=1) > 0)
                    figure[f"{backend} max_from_original_c"] = float(_angles(ours[both], theirs[both]).max())
                    figure[f"{backend} same_w_as_original_c"] = bool((ours[:, 3] == theirs[:, 3]).all())
                    figure[f"{backend} corners_with_other_w_than_original_c"] = int((ours[:, 3] != theirs[:, 3]).sum())
                    figure[f"{backend} corners_bit_identical_to_original_c"] = int(
                        (ours.view(np.uint32) == theirs.view(np.uint32)).all(axis=1).sum()
                    )
            if original:
                name = f"mikktspace original C (peer), {label}"
                contenders[name] = lambda f=flat: original(*f)
                work[name] = triangles / 1e6
            session.tick()
        load_before = os.getloadavg()
        seconds = harness.interleaved(contenders, repeats=repeats, step=session.tick)
        load_after = os.getloadavg()
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    result.add_timings(seconds, work=work, unit="M triangles")
    result.figures["mikktspace"] = {
        "meshes": figures,
        "repeats": repeats,
        "load_average_before": list(load_before),
        "load_average_after": list(load_after),
        "cores": os.cpu_count(),
    }
    if original:
        for label, figure in figures.items():
            peer = result.timings[f"mikktspace original C (peer), {label}"].median
            for backend in backends:
                ratio = result.timings[f"mikktspace {backend}, {label}"].median / peer
                figure[f"{backend} / original C time"] = ratio
                result.headline_ratio(f"MikkTSpace {backend} / original C time, {label}", ratio)
        # (with zero uv areas the adoption order differs from the original's: docs/bake.md)
        for backend in backends:
            result.headline_ratio(
                f"MikkTSpace {backend} max tangent angle from the original C on the tori",
                max(figures[label][f"{backend} max_from_original_c"] for label in analytic),
                "°",
            )


def _displaced_torus(segments):
    """The bake's high mesh: the torus (1, 0.25) of segments × segments/2, displaced by 0.02 of a
    sin·cos height (8 × 4 periods)."""
    import normaltools as nt
    from normaltools.displacement import displace_torus

    rows, cols = np.mgrid[0:512, 0:1024]
    height = (0.5 + 0.5 * np.sin(cols / 1024 * 2 * np.pi * 8) * np.cos(rows / 512 * 2 * np.pi * 4)).astype(np.float32)
    return displace_torus(nt.tessellate_torus(1.0, 0.25, segments=(segments, segments // 2)), height, scale=0.02).mesh


def _surface_points(mesh, count, seed=2):
    """``count`` seeded uniform points on ``mesh`` (triangles by area, uniform barycentrics), in
    triangle order, and its vertex normals interpolated there, normalized: as the bake's hits and
    normals."""
    rng = np.random.default_rng(seed)
    corners = np.asarray(mesh.positions, np.float64)[mesh.indices]
    area = np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1)
    # sorted: the tessellation's triangles are in grid order, so the points come in surface order,
    # as a bake meets its hits texel by texel (neighbouring work-items then share the tree's nodes)
    triangle = np.sort(rng.choice(len(area), size=count, p=area / area.sum()))
    b = rng.random((count, 2))
    b = np.where(b.sum(axis=1, keepdims=True) > 1, 1 - b, b)
    weights = np.stack([1 - b[:, 0] - b[:, 1], b[:, 0], b[:, 1]], axis=1)
    points = (weights[:, :, None] * corners[triangle]).sum(axis=1)
    normals = (weights[:, :, None] * np.asarray(mesh.normals, np.float64)[mesh.indices[triangle]]).sum(axis=1)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return points.astype(np.float32), normals.astype(np.float32)


def _ambient_occlusion(session, result):
    import time

    from normaltools import occlusion
    from normaltools.raycast import build
    from normaltools.reference.occlusion import directions

    queue = session.queue
    high = _displaced_torus(int(session.options.get("segments", session.pick(200, 1000))))
    count = int(session.options.get("points", session.pick(4096, 65536)))
    rays = int(session.options.get("rays", occlusion.DEFAULT_RAYS))
    points, normals = _surface_points(high, count)
    bvh = build(high.positions, high.indices, queue=queue)
    distance = occlusion.default_distance(high.positions)
    offset = occlusion.default_offset(bvh)
    total = count * rays
    contenders = {
        "BVH build (LBVH, the bake's)": lambda: build(high.positions, high.indices, queue=queue),
        "AO rays ours": lambda: occlusion.ambient_occlusion(
            bvh, points, normals, rays=rays, distance=distance, queue=queue
        ),
        "thickness rays ours": lambda: occlusion.thickness(
            bvh, points, normals, rays=rays, distance=distance, queue=queue
        ),
    }
    work = {name: total / 1e6 for name in contenders}
    work["BVH build (LBVH, the bake's)"] = high.triangle_count / 1e6
    figures = {"triangles": high.triangle_count, "points": count, "rays_per_point": rays, "distance": distance}
    try:
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh
    except ImportError:
        result.skipped["embreex"] = "not installed (pip install embreex)"
    else:
        corners = np.ascontiguousarray(np.asarray(high.positions, np.float32)[high.indices])
        up = directions(normals, rays, 0).astype(np.float32).reshape(-1, 3)
        down = directions(-normals.astype(np.float64), rays, 0).astype(np.float32).reshape(-1, 3)
        origin_up = np.repeat(points + np.float32(offset) * normals, rays, axis=0)
        origin_down = np.repeat(points - np.float32(offset) * normals, rays, axis=0)
        reach = np.full(total, distance, np.float32)

        def embree_build():
            scene = rtcore_scene.EmbreeScene()  # pyright: ignore[reportAttributeAccessIssue] (compiled, no stubs)
            TriangleMesh(scene, corners)
            scene.run(origin_up[:1], up[:1], output=1)  # the first query commits the scene
            return scene

        scene = embree_build()
        contenders["BVH build Embree (peer)"] = embree_build
        contenders["AO rays Embree (peer)"] = lambda: scene.run(origin_up, up, dists=reach, query="OCCLUDED")
        contenders["thickness rays Embree (peer)"] = lambda: scene.run(origin_down, down, dists=reach, output=1)
        work["BVH build Embree (peer)"] = high.triangle_count / 1e6
        work["AO rays Embree (peer)"] = work["thickness rays Embree (peer)"] = total / 1e6
        ours = contenders["AO rays ours"]().ao
        theirs = (scene.run(origin_up, up, dists=reach, query="OCCLUDED") < 0).reshape(count, rays).mean(axis=1)
        figures["ao_mean_abs_difference_from_embree"] = float(np.abs(ours - theirs).mean())
        figures["ao_points_differing_from_embree"] = int(np.count_nonzero(np.abs(ours - theirs) > 1e-6))
    session.tick()
    seconds = harness.interleaved(contenders, repeats=session.pick(3, 3), step=session.tick)
    cpu = {}
    for name, call in contenders.items():  # process CPU time of one more call (the runtime's threads count)
        start = time.process_time()
        call()
        cpu[name] = time.process_time() - start
    figures["cpu_seconds_per_call"] = cpu
    for unit in ("M triangles", "M rays"):
        result.add_timings(
            {name: value for name, value in seconds.items() if (name.startswith("BVH")) == (unit == "M triangles")},
            work=work,
            unit=unit,
        )
    result.figures["ao"] = figures
    timings = result.timings
    for kind in ("AO", "thickness"):
        if f"{kind} rays Embree (peer)" in timings:
            result.headline_ratio(
                f"{kind} rays: ours / Embree rate",
                timings[f"{kind} rays Embree (peer)"].median / timings[f"{kind} rays ours"].median,
            )
    if "BVH build Embree (peer)" in timings:
        result.headline_ratio(
            f"BVH build at {high.triangle_count:,} triangles: ours (LBVH) / Embree time",
            timings["BVH build (LBVH, the bake's)"].median / timings["BVH build Embree (peer)"].median,
        )


def _bake_with_ao(session, result):
    """The whole normal + AO bake against Embree's ray time plus our non-ray time (module docstring)."""
    import time

    import normaltools as nt
    from normaltools import occlusion
    from normaltools.bake import bake_rays, cast_bake_rays, normals_at_hits
    from normaltools.raycast import cast
    from normaltools.reference.occlusion import directions
    from normaltools.texture_set import bake_maps

    queue = session.queue
    size = int(session.options.get("size", session.pick(256, 2048)))
    rays_per_point = int(session.options.get("rays", session.pick(16, occlusion.DEFAULT_RAYS)))
    high = _displaced_torus(int(session.options.get("segments", session.pick(200, 1000))))
    low = nt.tessellate_torus(1.0, 0.25, segments=(64, 40))
    front, rear = 0.03, 0.01
    try:
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh
    except ImportError:
        result.skipped["bake_ao"] = "embreex is not installed (pip install embreex): nothing to compare with"
        return

    def whole():
        return bake_maps(
            low, high, size, maps=("normal", "ao"), ao_rays=rays_per_point, front=front, rear=rear, queue=queue
        )

    baked = whole()
    shared = bake_rays(
        low,
        high,
        size,
        tangents="mikktspace",
        front=front,
        rear=rear,
        cage=None,
        supersample=1,
        backend="opencl",
        queue=queue,
    )
    detailed = shared.high
    points, normals = [], []
    for part, hits in cast_bake_rays(shared, backend="opencl", queue=queue):
        hit = hits.triangle >= 0
        b = hits.barycentric[hit].astype(np.float64)
        corners = np.asarray(detailed.positions, np.float64)[detailed.indices[hits.triangle[hit]]]
        weights = np.stack([1 - b[:, 0] - b[:, 1], b[:, 0], b[:, 1]], axis=1)  # the hit point, as the bake's
        points.append((weights[:, :, None] * corners).sum(axis=1))
        world, _ = normals_at_hits(shared, part, hits, True, "opencl", queue)
        normals.append(world[hit])
    points = np.concatenate(points).astype(np.float32)
    normals = np.concatenate(normals).astype(np.float32)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    assert baked.ao_distance is not None  # asked for "ao"
    distance = float(baked.ao_distance)
    offset = occlusion.default_offset(shared.bvh)
    corners = np.ascontiguousarray(np.asarray(high.positions, np.float32)[high.indices])
    scene = rtcore_scene.EmbreeScene()  # pyright: ignore[reportAttributeAccessIssue] (compiled, no stubs)
    TriangleMesh(scene, corners)
    chunk = max(1, (1 << 22) // rays_per_point)  # points per Embree call: 4M rays of directions at a time
    embree_ao = np.empty(len(points), np.float32)
    ours_ao = [np.empty(0, np.float32)]  # the last AO of ours, to compare with Embree's

    def embree_ao_rays():
        seconds = 0.0
        for begin in range(0, len(points), chunk):
            end = min(len(points), begin + chunk)
            up = directions(normals[begin:end], rays_per_point, 0, first=begin).astype(np.float32).reshape(-1, 3)
            origin = np.repeat(points[begin:end] + np.float32(offset) * normals[begin:end], rays_per_point, axis=0)
            reach = np.full(len(up), distance, np.float32)
            start = time.perf_counter()
            blocked = scene.run(origin, up, dists=reach, query="OCCLUDED")
            seconds += time.perf_counter() - start
            embree_ao[begin:end] = (blocked < 0).reshape(-1, rays_per_point).mean(axis=1)
        return seconds

    def timed(call):
        start = time.perf_counter()
        call()
        return time.perf_counter() - start

    contenders = {
        "normal+AO bake ours": lambda: timed(whole),
        "bake rays ours": lambda: timed(
            lambda: cast(shared.bvh, shared.origins, shared.directions, tmax=shared.tmax, queue=queue)
        ),
        "AO rays ours": lambda: timed(
            lambda: ours_ao.__setitem__(
                0,
                occlusion.ambient_occlusion(
                    shared.bvh, points, normals, rays=rays_per_point, distance=distance, queue=queue
                ).ao,
            )
        ),
        "bake rays Embree (peer)": lambda: timed(
            lambda: scene.run(shared.origins, shared.directions, dists=shared.tmax, output=1)
        ),
        "AO rays Embree (peer)": embree_ao_rays,
    }
    repeats = session.pick(2, 2)
    seconds = {name: [] for name in contenders}
    contenders["bake rays Embree (peer)"]()  # Embree's commit (our kernels were built by the first bake)
    session.tick()
    for _ in range(repeats):
        for name, call in contenders.items():
            seconds[name].append(call())  # each returns its own (ray) time: Embree's excludes the directions
            session.tick()
    ao_rays = len(points) * rays_per_point
    result.add_timings(
        {name: seconds[name] for name in ("normal+AO bake ours",)}, work=size * size / 1e6, unit="M texels"
    )
    result.add_timings(
        {name: seconds[name] for name in ("bake rays ours", "bake rays Embree (peer)")},
        work=len(shared.origins) / 1e6,
        unit="M rays",
    )
    result.add_timings(
        {name: seconds[name] for name in ("AO rays ours", "AO rays Embree (peer)")}, work=ao_rays / 1e6, unit="M rays"
    )
    median = {name: float(np.median(values)) for name, values in seconds.items()}
    ours_rays = median["bake rays ours"] + median["AO rays ours"]
    non_ray = median["normal+AO bake ours"] - ours_rays
    embree_rays = median["bake rays Embree (peer)"] + median["AO rays Embree (peer)"]
    ours = occlusion.ambient_occlusion(
        shared.bvh, points, normals, rays=rays_per_point, distance=distance, queue=queue
    ).ao
    result.figures["bake_ao"] = {
        "size": size,
        "high_triangles": high.triangle_count,
        "ao_rays_per_texel": rays_per_point,
        "hit_texels": len(points),
        "ao_rays": ao_rays,
        "ao_distance": distance,
        "seconds_median": median,
        "non_ray_seconds": non_ray,
        "bake_phases_seconds": dict(baked.seconds),
        "ao_mean_abs_difference_from_embree": float(np.abs(ours - embree_ao).mean()),
        "ao_points_differing_from_embree": int(np.count_nonzero(np.abs(ours - embree_ao) > 1e-6)),
    }
    result.headline_ratio(
        f"normal+AO bake {size}², {rays_per_point} AO rays: ours / (Embree's rays + our non-ray time)",
        median["normal+AO bake ours"] / (non_ray + embree_rays),
    )
    result.headline_ratio(
        "AO rays in the bake: ours / Embree rate", median["AO rays Embree (peer)"] / median["AO rays ours"]
    )


def run(session) -> harness.Result:
    import normaltools as nt
    from normaltools.bake import bake_normals, mesh_with_tangents, rasterize_uv
    from normaltools.raycast import build
    from normaltools.reference.bake import rasterize_uv as rasterize_uv_numpy

    result = harness.Result(TITLE)
    queue = session.queue
    backends = (["opencl"] if queue is not None else []) + ["numpy"]
    repeats = session.pick(3, 3)

    parts = str(session.options.get("parts", "mikktspace,bake,ao")).split(",")
    if "mikktspace" in parts:
        _mikktspace(session, result, backends)
    if "ao" not in parts:
        result.skipped["ao"] = "not asked for (parts)"
    elif queue is None:
        result.skipped["ao"] = "no OpenCL device: the occlusion kernels are what is measured"
    else:
        _ambient_occlusion(session, result)

    if "bake_ao" not in parts:
        result.skipped["bake_ao"] = "not asked for (parts)"
    elif queue is None:
        result.skipped["bake_ao"] = "no OpenCL device: the bake's kernels are what is measured"
    else:
        _bake_with_ao(session, result)

    # --- the bake ----------------------------------------------------------------------------
    if "bake" not in parts:
        result.skipped["bake"] = "not asked for (parts)"
    elif queue is None:
        result.skipped["bake"] = "no OpenCL device: the bake's kernels are what is measured"
    else:
        size = int(session.options.get("size", session.pick(256, 2048)))
        high_s = int(session.options.get("segments", session.pick(200, 1000)))
        high = _displaced_torus(high_s)
        low = nt.tessellate_torus(1.0, 0.25, segments=(64, 40))
        framed, _ = mesh_with_tangents(low, "mikktspace", queue=queue)
        baked = bake_normals(low, high, size, front=0.03, rear=0.01, queue=queue)
        rays = int(baked.covered.sum())
        session.tick()
        bake_contenders = {
            "BVH build (high mesh)": lambda: build(high.positions, high.indices, queue=queue),
            "uv raster opencl": lambda: rasterize_uv(framed.uv, framed.indices, size, size, queue=queue),
            "uv raster numpy": lambda: rasterize_uv_numpy(framed.uv, framed.indices, size, size),
            "bake total opencl": lambda: bake_normals(low, high, size, front=0.03, rear=0.01, queue=queue),
        }
        bake_seconds = harness.interleaved(bake_contenders, repeats=repeats, step=session.tick)
        result.add_timings(
            {"BVH build (high mesh)": bake_seconds["BVH build (high mesh)"]},
            work=high.triangle_count / 1e6,
            unit="M triangles",
        )
        result.add_timings(
            {name: bake_seconds[name] for name in bake_contenders if name != "BVH build (high mesh)"},
            work=size * size / 1e6,
            unit="M texels",
        )
        timings = result.timings
        rest = (
            timings["bake total opencl"].median
            - timings["BVH build (high mesh)"].median
            - timings["uv raster opencl"].median
        )
        result.figures["bake"] = {
            "size": size,
            "high_triangles": high.triangle_count,
            "low_triangles": low.triangle_count,
            "rays": rays,
            "missed": baked.missed_count,
            "rays_per_second_lower_bound": rays / rest if rest > 0 else None,
        }
        result.headline_ratio(f"bake {size}² total", timings["bake total opencl"].median, "s")
        result.headline_ratio("bake BVH build", timings["BVH build (high mesh)"].median, "s")
        if rest > 0:
            result.headline_ratio("bake rays per second (lower bound)", rays / rest / 1e6, "M rays/s")

    return result
