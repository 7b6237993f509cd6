"""Height → normal on every OpenCL device found, side by side: PoCL and Intel's CPU runtime.

The same heights, in one interleaved run, on each device: the fused Sobel 3×3 → RGBA8 kernel with
its buffers made once (``height.kernel_alone``), the library call ``height_to_normal_map`` (host
array in, RGBA8 array out: allocation, checks and transfers included), and each device's copy
floor for the kernel's bytes (4 read + 4 written per texel). Round-robin over devices, so a burst
of load on a shared machine falls on every device alike. The headline is each other device's
time over the first device's (the one used when none is named: PoCL, where it is installed).

Install Intel's runtime with ``pip install 'normaltools[intel]'``; with one device the table has
its rows alone. Settings (``--set devices.KEY=VALUE``): ``size`` (default 4096, 1024 with --quick).
"""

from __future__ import annotations

import numpy as np

from . import harness
from .height import STRENGTH, kernel_alone

NAME = "devices"
TITLE = "height → normal on every OpenCL device (PoCL, Intel's CPU runtime)"
IN_FULL_RUN = True


def _queues(session):
    """Label → queue for every device, the session's device first (its queue is reused)."""
    import pyopencl as cl

    from normaltools import runtime

    first = session.queue.device
    found = sorted(runtime.opencl_devices(), key=lambda entry: entry[2] != first)
    queues, contexts = {}, []
    for p, d, device in found:
        if device == first:
            queue = session.queue
        else:
            contexts.append(cl.Context([device]))  # held: Intel's runtime ties a queue's context to it
            queue = cl.CommandQueue(contexts[-1])
        queues[f"{p}:{d} {device.platform.name.strip()}"] = queue
    return queues, contexts


def run(session) -> harness.Result:
    import normaltools as nt
    from normaltools.errors import KernelUnavailableError

    result = harness.Result(TITLE)
    if session.queue is None:
        result.skipped["every device"] = "no OpenCL device (or --backend numpy)"
        return result
    n = session.options.get("size", session.pick(1024, 4096))
    heights = np.random.default_rng(2).random((n, n), dtype=np.float32)
    queues, contexts = _queues(session)
    contenders, moved = {}, {}
    for label, queue in queues.items():
        try:
            floor, moved[label] = harness.copy_floor(queue, n * n * 4)
            kernel = kernel_alone(heights, queue, STRENGTH)
        except KernelUnavailableError as error:
            result.skipped[label] = str(error)
            continue
        contenders[f"{label}: copy floor"] = floor
        contenders[f"{label}: rgba8 kernel alone"] = kernel
        contenders[f"{label}: rgba8 library"] = lambda queue=queue: nt.height_to_normal_map(
            heights, alpha=True, strength=STRENGTH, queue=queue
        )
        session.tick()
    seconds = harness.interleaved(contenders, repeats=session.pick(3, 7), step=session.tick)
    result.add_timings(seconds, work=n * n / 1e6, unit="Mpx", nbytes=dict.fromkeys(contenders, n * n * 8))
    for label in moved:  # each device's contenders against its own floor
        bandwidth = moved[label] / result.timings[f"{label}: copy floor"].median
        for name, timing in result.timings.items():
            if name.startswith(f"{label}: "):
                timing.floor_ratio = timing.median / (timing.bytes / bandwidth)
        result.timings[f"{label}: copy floor"].bytes = moved[label]
    result.figures["size"] = n
    result.figures["devices"] = {label: _describe(queue) for label, queue in queues.items()}
    timed = [label for label in queues if label in moved]
    for other in timed[1:]:
        for part in ("rgba8 kernel alone", "rgba8 library", "copy floor"):
            ratio = result.timings[f"{other}: {part}"].median / result.timings[f"{timed[0]}: {part}"].median
            result.headline_ratio(f"{part} ({n}²): {other} time / {timed[0]} time", ratio)
    return result


def _describe(queue) -> dict:
    from normaltools import runtime

    info = runtime.device_info(queue)
    return {
        key: info[key]
        for key in (
            "platform",
            "platform_version",
            "device",
            "driver_version",
            "compute_units",
            "native_vector_width_float",
            "vector_widths",
        )
    }
