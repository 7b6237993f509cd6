"""Geometry at device speed (issue 13): ``torus_surface``, ``tessellate_torus`` and welded
``lengyel_tangents`` at 1M triangles (segments 1000 × 500, 501,501 vertices), OpenCL and NumPy
interleaved in one run, medians; the kernel share is the OpenCL kernels' profiled time (queue
with profiling) over the OpenCL call's wall time. ``torus_surface`` is also timed against its write
floors, in the same interleaved loop: allocating its six (V, 3) float32 outputs and filling them
with a constant, 72 bytes per point and nothing computed, once with ``aligned_empty`` (as the
OpenCL path allocates: memory the allocator may recycle from the previous call) and once in a new
anonymous mapping (fresh pages, each faulted in and zeroed by the kernel first). NumPy's time over
a floor is the most any writer of those outputs could gain over the reference here.

    python benchmarks/bench_geometry.py [--repeats N] [--only torus_surface]
"""

import argparse
import mmap
import statistics
import time

import numpy as np

import normaltools as nt
from normaltools import runtime
from normaltools.torus import TorusSurface

SEGMENTS = (1000, 500)  # 2·1000·500 = 1,000,000 triangles


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--only", help="run only the function of this name (e.g. torus_surface)")
    args = parser.parse_args()
    import pyopencl as cl

    _, queue = runtime.resolve_backend("opencl", None)
    profiling = cl.CommandQueue(queue.context, properties=cl.command_queue_properties.PROFILING_ENABLE)
    mesh = nt.tessellate_torus(1.0, 0.25, segments=SEGMENTS, uv_scale=(4, 1), backend="numpy")
    s, t = mesh.parameters[:, 0], mesh.parameters[:, 1]
    weld = mesh.weld

    def write_floor():
        for _ in TorusSurface._fields:
            runtime.aligned_empty((len(s), 3), np.float32).fill(1.0)

    def fresh_write_floor():
        nbytes = len(s) * 3 * 4
        for _ in TorusSurface._fields:
            np.frombuffer(mmap.mmap(-1, nbytes, flags=mmap.MAP_PRIVATE), np.float32).fill(1.0)

    cases = {
        "torus_surface": lambda **o: nt.torus_surface(s, t, major=1.0, minor=0.25, **o),
        "tessellate_torus": lambda **o: nt.tessellate_torus(1.0, 0.25, segments=SEGMENTS, uv_scale=(4, 1), **o),
        "lengyel_tangents (weld)": lambda **o: nt.lengyel_tangents(
            mesh.positions, mesh.normals, mesh.uv, mesh.indices, weld=weld, **o
        ),
    }
    events = []
    original = cl.Kernel.__call__

    def recording(self, *a, **k):
        event = original(self, *a, **k)
        events.append(event)
        return event

    print(f"{mesh.triangle_count:,} triangles, {mesh.vertex_count:,} vertices; medians of {args.repeats}")
    print(f"{'function':28s} {'opencl ms':>10s} {'numpy ms':>10s} {'speedup':>8s} {'kernel share':>13s}")
    for name, call in cases.items():
        if args.only and not name.startswith(args.only):
            continue
        call(backend="opencl", queue=profiling)  # build / warm up
        times = {"opencl": [], "numpy": [], "floor": [], "fresh floor": []}
        shares = []
        for _ in range(args.repeats):
            if name == "torus_surface":
                for floor, write in (("floor", write_floor), ("fresh floor", fresh_write_floor)):
                    start = time.perf_counter()
                    write()
                    times[floor].append(time.perf_counter() - start)
            for backend in ("opencl", "numpy"):
                options = {"backend": backend, "queue": profiling} if backend == "opencl" else {"backend": "numpy"}
                events.clear()
                cl.Kernel.__call__ = recording
                try:
                    start = time.perf_counter()
                    call(**options)
                    elapsed = time.perf_counter() - start
                finally:
                    cl.Kernel.__call__ = original
                times[backend].append(elapsed)
                if backend == "opencl":
                    kernel = sum((e.profile.end - e.profile.start) for e in events) * 1e-9
                    shares.append(kernel / elapsed)
        o, n = statistics.median(times["opencl"]), statistics.median(times["numpy"])
        print(f"{name:28s} {o * 1e3:10.1f} {n * 1e3:10.1f} {n / o:7.2f}x {statistics.median(shares):12.0%}")
        for floor, label in (("floor", "aligned_empty"), ("fresh floor", "fresh pages")):
            if times[floor]:
                f = statistics.median(times[floor])
                print(f"{'  72 B/point, ' + label:28s} {f * 1e3:10.1f} {'':10s} {n / f:7.2f}x")


if __name__ == "__main__":
    main()
