"""Normalization cube maps: build speed, lookup speed against normalize(), and error against size.

Run ``python benchmarks/bench_cubemap.py`` (``--quick`` for a shorter table). Every ratio is
measured in the same run on the same device, so it holds for that device; times are the best of
several runs of the kernel alone (buffers already on the device, queue drained).

1. Build 6 x 1024^2 unorm8 against a kernel that only writes the same bytes (same stores), and
   against a write-only kernel with one texel per work item; the build and its floor take turns
   (interleaved best of ``--repeats``), ``--build-only`` stops there.
2. Lookups of 16M random directions per filter against an OpenCL kernel calling normalize().
3. Error of lookups against exact normalization: max (random directions plus the half-texel
   lattice), p99 and RMS by face size, filter and encoding, beside the closed forms.
4. What ``choose_cubemap`` picks for a few error targets.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np


def best_time(queue, run, repeats):
    run()
    queue.finish()
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        queue.finish()
        best = min(best, time.perf_counter() - start)
    return best


def best_times_interleaved(queue, runs, repeats):
    """Best time of each of ``runs`` (label -> callable), taking turns so that a noisy neighbour
    slows every kernel alike rather than one of them."""
    for run in runs.values():
        run()
    queue.finish()
    best = dict.fromkeys(runs, math.inf)
    for _ in range(repeats):
        for label, run in runs.items():
            start = time.perf_counter()
            run()
            queue.finish()
            best[label] = min(best[label], time.perf_counter() - start)
    return best


SPAN_BUILD = "build (16-texel spans, two rows, six faces: the library's path)"
SPAN_FLOOR = "write-only, same stores as the span build"
GENERIC_BUILD = "build (one texel position per work item, six faces: other encodings, N not 16k)"


def bench_build(queue, size, repeats):
    import pyopencl as cl

    from normaltools import runtime

    program = runtime.get_program(queue.context, "cubemap", runtime.build_options({"ENCODING": "ENCODING_UNORM8"}))
    buffer = cl.Buffer(queue.context, cl.mem_flags.WRITE_ONLY, 6 * size * size * 3)
    span = 16
    kernels = {
        SPAN_BUILD: ("build_cubemap_unorm8_span16", (size // span, size // 2)),
        SPAN_FLOOR: ("fill_cubemap_span16", (size // span, size, 6)),
        "write-only, one texel per work item": ("fill_cubemap", (size, size, 6)),
        GENERIC_BUILD: ("build_cubemap", (size, size)),
    }
    runs = {}
    for label, (name, global_size) in kernels.items():
        kernel = cl.Kernel(program, name)
        runs[label] = lambda kernel=kernel, global_size=global_size: kernel(
            queue, global_size, None, buffer, np.int32(size)
        )
    # The span build and its write-only floor take turns; the slower kernels are timed on their
    # own afterwards: interleaved, a kernel of several ms slows the one that runs after it (by
    # up to 2x measured), which would flatter the ratio.
    times = best_times_interleaved(queue, {label: runs.pop(label) for label in (SPAN_BUILD, SPAN_FLOOR)}, repeats)
    for label, run in runs.items():
        times[label] = best_time(queue, run, max(3, repeats // 3))
    floor = times[SPAN_FLOOR]
    megabytes = 6 * size * size * 3 / 1e6
    print(f"\n## Build: 6 x {size}^2 unorm8 ({megabytes:.1f} MB), best of {repeats} interleaved runs\n")
    print("| kernel | ms | GB/s | x write-only (same stores) |")
    print("|---|---:|---:|---:|")
    for label, seconds in times.items():
        print(f"| {label} | {seconds * 1e3:.2f} | {megabytes / 1e3 / seconds:.1f} | {seconds / floor:.2f} |")
    from normaltools.reference import cubemap as reference

    start = time.perf_counter()
    reference.normalization_cubemap(size)
    print(f"\nNumPy reference: {(time.perf_counter() - start) * 1e3:.0f} ms")
    return times


def bench_lookups(queue, count, cube_size, repeats):
    import pyopencl as cl

    from normaltools import cubemap, runtime

    rng = np.random.default_rng(0)
    directions = rng.standard_normal((count, 3)).astype(np.float32)
    flags = cl.mem_flags
    direction_buffer = cl.Buffer(queue.context, flags.READ_ONLY | flags.COPY_HOST_PTR, hostbuf=directions)
    vector_buffer = cl.Buffer(queue.context, flags.WRITE_ONLY, directions.nbytes)
    program = runtime.get_program(queue.context, "cubemap", runtime.build_options({"ENCODING": "ENCODING_FLOAT"}))
    normalize = cl.Kernel(program, "normalize_vectors")
    baseline = best_time(
        queue, lambda: normalize(queue, (count,), None, direction_buffer, vector_buffer, np.int32(count)), repeats
    )
    print(f"\n## Lookups: {count:,} random directions, unorm8 cube of {cube_size}^2 faces\n")
    print("| kernel | ms | M lookups/s | x normalize() time |")
    print("|---|---:|---:|---:|")
    print(f"| normalize() | {baseline * 1e3:.1f} | {count / baseline / 1e6:.0f} | 1.00 |")
    cube = cubemap.normalization_cubemap(cube_size, queue=queue)
    cube_buffer = cl.Buffer(queue.context, flags.READ_ONLY | flags.COPY_HOST_PTR, hostbuf=cube)
    results = {"normalize": baseline}
    for label, filter_define, seamless in (
        ("nearest", "FILTER_NEAREST", 1),
        ("bilinear, clamped", "FILTER_BILINEAR", 0),
        ("bilinear, seamless", "FILTER_BILINEAR", 1),
    ):
        options = runtime.build_options(
            {"ENCODING": "ENCODING_UNORM8", "FILTER": filter_define, "SEAMLESS": seamless, "CHANNELS": 3}
        )
        lookup = cl.Kernel(runtime.get_program(queue.context, "cubemap", options), "lookup_cubemap")
        seconds = best_time(
            queue,
            lambda: lookup(
                queue, (count,), None, cube_buffer, np.int32(cube_size), direction_buffer, vector_buffer, np.int32(count)
            ),
            repeats,
        )
        results[label] = seconds
        print(f"| lookup, {label} | {seconds * 1e3:.1f} | {count / seconds / 1e6:.0f} | {seconds / baseline:.2f} |")
    return results


CLOSED_FORMS = {  # max error in degrees for float storage, as a function of N
    ("nearest", True): ("atan(sqrt(2)/N) ~ 81.0/N", lambda n: math.degrees(math.atan(math.sqrt(2) / n))),
    ("bilinear", False): ("45 - atan(1 - 1/N) ~ 28.6/N", lambda n: 45 - math.degrees(math.atan(1 - 1 / n))),
    ("bilinear", True): ("corners ~ 13.4/N (inside a face ~ 19/N^2)", lambda n: 13.4 / n),
}


def bench_errors(sizes, encodings, samples):
    from normaltools import cubemap

    print(f"\n## Error against exact normalization ({samples:,} random directions + the half-texel lattice)\n")
    print("max is over both sets; p99 and RMS over the random directions. Degrees.\n")
    print("| filter | encoding | N | max | p99 | RMS | closed form (float) | bytes |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for (filter, seamless), (formula, closed_form) in CLOSED_FORMS.items():
        label = filter if filter == "nearest" else f"bilinear {'seamless' if seamless else 'clamped'}"
        for encoding in encodings:
            for size in sizes:
                cube = cubemap.normalization_cubemap(size, encoding=encoding)
                error = cubemap.cubemap_error(cube, filter=filter, seamless=seamless, samples=samples)
                nbytes = cube.nbytes
                print(
                    f"| {label} | {encoding} | {size} | {error.max:.4g} | {error.p99:.4g} | {error.rms:.4g} "
                    f"| {closed_form(size):.4g} | {nbytes:,} |"
                )
        print(f"| {label}: closed form {formula} | | | | | | | |")
    print("\nStorage floors (largest error of the stored texels themselves, N = 128):\n")
    for encoding in encodings:
        print(f"- {encoding}: {cubemap.storage_floor(encoding):.4g}°")


def bench_choices(targets):
    from normaltools import cubemap

    print("\n## choose_cubemap: the smallest cube map for a target\n")
    print("| target | filter | picked | bytes | measured max |")
    print("|---:|---|---|---:|---:|")
    for target in targets:
        for filter, seamless in (("nearest", True), ("bilinear", False), ("bilinear", True)):
            label = filter if filter == "nearest" else f"bilinear {'seamless' if seamless else 'clamped'}"
            try:
                choice = cubemap.choose_cubemap(target, filter=filter, seamless=seamless)
            except Exception as error:  # a refusal is an answer too
                print(f"| {target:g}° | {label} | refused: {error} | | |")
                continue
            print(
                f"| {target:g}° | {label} | {choice.encoding} {choice.size}^2 | {choice.nbytes:,} "
                f"| {choice.error.max:.3g}° |"
            )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer sizes, encodings and samples")
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--build-only", action="store_true", help="only the build against the write-only floor")
    args = parser.parse_args()

    from normaltools import cubemap, runtime

    queue = runtime.default_queue()
    info = runtime.device_info(queue)
    print("# normaltools cube map benchmark\n")
    print(f"Device: {info['device']} ({info['platform_version']}), {info['compute_units']} compute units")

    build = bench_build(queue, 1024, args.repeats)
    if args.build_only:
        floor, span_build = build[SPAN_FLOOR], build[SPAN_BUILD]
        print(f"\nBuild 6 x 1024^2 unorm8: {span_build / floor:.2f}x the write-only kernel with the same stores")
        return
    lookups = bench_lookups(queue, 1 << 24, 64, max(3, args.repeats // 3))
    if args.quick:
        bench_errors([16, 64, 256], ["unorm8", "float"], 200_000)
        bench_choices([1.0])
    else:
        bench_errors([8, 16, 32, 64, 128, 256, 512], list(cubemap.ENCODINGS), 1_000_000)
        bench_choices([2.0, 1.0, 0.5, 0.1])

    floor, span_build = build[SPAN_FLOOR], build[SPAN_BUILD]
    print("\n## Answers\n")
    print(
        f"- Build 6 x 1024^2 unorm8: {span_build / floor:.2f}x the write-only kernel with the same "
        f"stores ({span_build * 1e3:.1f} ms vs {floor * 1e3:.1f} ms)."
    )
    slowest = max((v, k) for k, v in lookups.items() if k != "normalize")
    fastest = min((v, k) for k, v in lookups.items() if k != "normalize")
    print(
        f"- normalize() beats every cube map lookup on this device: {fastest[0] / lookups['normalize']:.1f}x "
        f"({fastest[1]}) to {slowest[0] / lookups['normalize']:.1f}x ({slowest[1]}) faster."
    )


if __name__ == "__main__":
    main()
