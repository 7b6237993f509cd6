"""Normalization cube maps: face size × filter × storage, lookup error against lookups per second,
with ``normalize()`` as the reference point; the build against a write-only floor.

Error: ``cubemap_error`` (random directions plus the half-texel lattice, where the maxima lie) of
each (size, filter, storage). Speed: the lookup kernel alone over the same random directions
(buffers on the device, queue drained), interleaved with an OpenCL kernel that calls
``normalize()`` on them — the instruction a cube map lookup replaces. The build of a unorm8 cube
takes turns with a kernel making the same stores and no arithmetic (the old
``benchmarks/bench_cubemap.py``'s measurement). ``choose_cubemap`` answers a few error targets;
its pick for 0.5° (seamless bilinear, the default filtering) is the marked point.
"""

from __future__ import annotations

import numpy as np

from . import harness

NAME = "cubemap"
TITLE = "normalization cube map: lookup error against lookups/s, build against its floor"
IN_FULL_RUN = True

FILTERS = {
    "nearest": ("nearest", True),
    "bilinear clamped": ("bilinear", False),
    "bilinear seamless": ("bilinear", True),
}
DEFAULT_TARGET = 0.5


def _lookup_runs(queue, cube, size, directions, filters):
    """name → callable running the lookup kernel for each filter; and the normalize() run."""
    import pyopencl as cl

    from normaltools import cubemap, runtime

    flags = cl.mem_flags
    count = len(directions)
    direction_buffer = cl.Buffer(queue.context, flags.READ_ONLY | flags.COPY_HOST_PTR, hostbuf=directions)
    vector_buffer = cl.Buffer(queue.context, flags.WRITE_ONLY, directions.nbytes)
    cube_buffer = cl.Buffer(queue.context, flags.READ_ONLY | flags.COPY_HOST_PTR, hostbuf=np.ascontiguousarray(cube))
    runs = {}
    for name in filters:
        filter, seamless = FILTERS[name]
        options = cubemap.lookup_options(cube.dtype, filter, seamless, 3)
        kernel = runtime.get_kernel(queue.context, "cubemap", "lookup_cubemap", options)

        def lookup(kernel=kernel):
            kernel(queue, (count,), None, cube_buffer, np.int32(size), direction_buffer, vector_buffer, np.int32(count))
            queue.finish()

        runs[name] = lookup
    return runs, (direction_buffer, vector_buffer)


def _normalize_run(queue, directions):
    import pyopencl as cl

    from normaltools import cubemap, runtime

    flags = cl.mem_flags
    count = len(directions)
    source = cl.Buffer(queue.context, flags.READ_ONLY | flags.COPY_HOST_PTR, hostbuf=directions)
    target = cl.Buffer(queue.context, flags.WRITE_ONLY, directions.nbytes)
    # the float build's program (its normalize_vectors kernel is the benchmark's reference point)
    kernel = runtime.get_kernel(
        queue.context, "cubemap", "normalize_vectors", cubemap.build_variants(queue.device, "float", span=False)[0]
    )

    def run():
        kernel(queue, (count,), None, source, target, np.int32(count))
        queue.finish()

    return run


SPAN_BUILD = "build unorm8 (16-texel spans, two rows: the library's path)"
SPAN_FLOOR = "write-only, same stores as the span build"


def build(session, result, size):
    """The unorm8 build against a kernel that only makes the same stores."""
    import pyopencl as cl

    from normaltools import cubemap, runtime
    from normaltools.reference import cubemap as reference

    queue = session.queue
    span, options = cubemap.build_variant(queue, "unorm8", span=True)
    program = runtime.get_program(queue.context, "cubemap", options)
    buffer = cl.Buffer(queue.context, cl.mem_flags.WRITE_ONLY, 6 * size * size * 3)
    kernels = (
        {
            SPAN_BUILD: ("build_cubemap_unorm8_span16", (size // 16, size // 2)),
            SPAN_FLOOR: ("fill_cubemap_span16", (size // 16, size, 6)),
        }
        if span
        else {}
    )
    texel_floor = "write-only, one texel per work item"
    texel_build = "build, one texel position per work item (other storages)"
    kernels.update({texel_floor: ("fill_cubemap", (size, size, 6)), texel_build: ("build_cubemap", (size, size))})
    # Where the device runs no 16-lane span build (runtime.vector_widths), the library builds
    # per texel: that build and its floor are the pair.
    build_label, floor_label = (SPAN_BUILD, SPAN_FLOOR) if span else (texel_build, texel_floor)
    runs = {}
    for label, (name, global_size) in kernels.items():
        kernel = cl.Kernel(program, name)

        def run(kernel=kernel, global_size=global_size):
            kernel(queue, global_size, None, buffer, np.int32(size))
            queue.finish()

        runs[label] = run
    # The span build and its floor take turns; the others are timed apart: a kernel of several ms
    # slows the one after it (up to 2x measured), which would flatter a ratio.
    pair = {label: runs.pop(label) for label in (build_label, floor_label)}
    megatexels = 6 * size * size / 1e6
    result.add_timings(
        harness.interleaved(pair, repeats=session.pick(5, 10), step=session.tick),
        work=megatexels,
        unit="M texels",
        nbytes=6 * size * size * 3,
    )
    result.add_timings(
        harness.interleaved(runs, repeats=session.pick(3, 5), step=session.tick),
        work=megatexels,
        unit="M texels",
        nbytes=6 * size * size * 3,
    )
    result.add_timings(
        harness.interleaved(
            {"build: numpy reference": lambda: reference.normalization_cubemap(size)},
            repeats=session.pick(1, 3),
            warmup=0,
            step=session.tick,
        ),
        work=megatexels,
        unit="M texels",
    )
    result.set_floor(floor_label, 6 * size * size * 3)
    result.headline_ratio(f"build 6 × {size}² unorm8 / write-only floor", result.timings[build_label].floor_ratio)


def run(session) -> harness.Result:
    from normaltools import cubemap

    result = harness.Result(TITLE)
    queue = session.queue
    backend = "opencl" if queue is not None else "numpy"
    sizes = session.pick((16, 64, 256), (8, 16, 32, 64, 128, 256, 512))
    storages = session.pick(("unorm8", "float"), ("unorm8", "unorm16", "half", "float"))
    samples = session.pick(100_000, 300_000)
    targets = session.pick((DEFAULT_TARGET,), (2.0, 1.0, DEFAULT_TARGET, 0.1))
    choices = {}
    for target in targets:
        try:
            choice = cubemap.choose_cubemap(target, filter="bilinear", seamless=True, backend=backend, queue=queue)
            choices[f"{target:g}"] = {
                "size": choice.size,
                "storage": choice.storage,
                "nbytes": choice.nbytes,
                "max": choice.error.max,
            }
        except Exception as error:  # a refusal is an answer too  # noqa: BLE001
            choices[f"{target:g}"] = {"refused": str(error)}
        session.tick()
    result.figures["choose_cubemap_bilinear_seamless"] = choices
    chosen = choices.get(f"{DEFAULT_TARGET:g}", {})
    configurations = [(size, storage) for size in sizes for storage in storages]
    if "size" in chosen and (chosen["size"], chosen["storage"]) not in configurations:
        configurations.append((chosen["size"], chosen["storage"]))  # the marked point is measured too
    errors = {}
    for size, storage in configurations:
        cube = cubemap.normalization_cubemap(size, storage=storage, backend=backend, queue=queue)
        for name, (filter, seamless) in FILTERS.items():
            error = cubemap.cubemap_error(
                cube, filter=filter, seamless=seamless, samples=samples, backend=backend, queue=queue
            )
            errors[f"{name} {storage} {size}"] = {"size": size, "storage": storage, "filter": name, **error._asdict()}
        session.tick()
    result.figures["lookup_error"] = errors
    if queue is None:
        result.skipped["lookup and build timings"] = "no OpenCL device"
        return result

    count = 1 << 20
    directions = np.random.default_rng(0).standard_normal((count, 3)).astype(np.float32)
    contenders = {"normalize()": _normalize_run(queue, directions)}
    keep = []
    for size, storage in configurations:
        cube = cubemap.normalization_cubemap(size, storage=storage, queue=queue)
        runs, buffers = _lookup_runs(queue, cube, size, directions, FILTERS)
        keep.append(buffers)
        for name, run_lookup in runs.items():
            contenders[f"{name} {storage} {size}"] = run_lookup
    seconds = harness.interleaved(contenders, repeats=session.pick(3, 4), step=session.tick)
    result.add_timings(seconds, work=count / 1e6, unit="M lookups")
    normalize = result.timings["normalize()"]
    points = []
    for name, error in errors.items():
        points.append(
            {
                "label": name,
                "x": result.timings[name].per_second,
                "y": error["max"],
                "group": error["filter"],
                "default": (
                    error["filter"] == "bilinear seamless"
                    and error["size"] == chosen.get("size")
                    and error["storage"] == chosen.get("storage")
                ),
            }
        )
    result.charts.append(
        harness.tradeoff_chart(
            "cubemap_speed_accuracy",
            "Normalization cube map: lookup error against lookups per second",
            "million lookups per second (kernel alone, median)",
            "max angle to normalize(v) (°)",
            points,
            reference={"label": "normalize(): exact", "x": normalize.per_second},
            note=f"★: choose_cubemap({DEFAULT_TARGET}) for seamless bilinear; labels: filter storage face size",
        )
    )
    slowest = max(result.timings[name].median for name in errors)
    fastest = min(result.timings[name].median for name in errors)
    result.headline_ratio("fastest lookup / normalize()", fastest / normalize.median)
    result.headline_ratio("slowest lookup / normalize()", slowest / normalize.median)
    build(session, result, session.pick(256, 1024))
    return result
