"""Height → normal: every filter × backend, its peers, and each stencil's error against theory.

Accuracy: band-limited periodic fields ``h = A sin(ωc) sin(ωr)``, ω = 2π/P, for a sweep of
periods P, with A chosen so that the steepest slope is 45° (strength 8): the angle between each
texel's normal and the closed-form one, as mean, p99 and max. The theory beside it: the stencil's
frequency response applied to the exact gradient — derivative gain D(ω)/ω times the cross-axis
smoothing S(ω) (and the forward difference's half-texel shift) — which the measured curve should
meet to float32 rounding.

Speed, interleaved in one run: ``height_to_normal`` (float normals) per filter on OpenCL and on the
NumPy reference, with the peers a user might reach for — the OpenCV pipeline (cv2.Sobel / Scharr,
normalize) and scikit-image's ``sobel_h``/``scharr_h``/``prewitt_h`` (and ``_v``) — plus the
fused RGBA8 path against the copy floor, the kernel alone, gcc -O3 native C (when gcc is there),
the OpenCV pipeline and the NumPy reference (the measurements of the old
``benchmarks/bench_height.py``). Peers are normalized to unit ramp gain by a calibration on a
ramp, and their errors are measured like ours, on the interior (their borders are not ``wrap``).
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from ..vectors import unit_or
from . import harness

NAME = "height"
TITLE = "height → normal: filters × backend, peers, stencil theory"
IN_FULL_RUN = True

FILTERS = ("forward", "central", "sobel3", "scharr", "prewitt", "sobel5", "spectral")
DEFAULT_FILTER = "sobel3"
PERIODS = (3, 4, 6, 8, 12, 16, 24, 32, 48, 64, 96)
FIELD = 192  # a multiple of every period: each field is exactly periodic
STRENGTH = 8.0
#: The summary that the trade-off chart plots: fields with detail at least this many texels wide.
SUMMARY_PERIOD = 8
INTERIOR = 3  # texels left out at each edge when peers (other borders) are compared


def stencil_response(filter, omega):
    """(derivative gain relative to the exact ω, cross-axis smoothing, shift in texels)."""
    w = np.asarray(omega, dtype=np.float64)
    if filter == "forward":
        return np.sin(w / 2) / (w / 2), np.ones_like(w), 0.5
    gain = {
        "central": np.sin(w) / w,
        "sobel3": np.sin(w) / w,
        "scharr": np.sin(w) / w,
        "prewitt": np.sin(w) / w,
        "sobel5": (2 * np.sin(w) + np.sin(2 * w)) / (4 * w),
        "spectral": np.ones_like(w),
    }[filter]
    smoothing = {
        "central": np.ones_like(w),
        "spectral": np.ones_like(w),
        "sobel3": (1 + np.cos(w)) / 2,
        "scharr": (5 + 3 * np.cos(w)) / 8,
        "prewitt": (1 + 2 * np.cos(w)) / 3,
        "sobel5": (6 + 8 * np.cos(w) + 2 * np.cos(2 * w)) / 16,
    }[filter]
    return gain, smoothing, 0.0


def sinusoid(period, size=FIELD):
    """(heights, exact normals) of the 45°-steepest field of ``period`` on a ``size``² grid."""
    w = 2 * np.pi / period
    amplitude = 1.0 / (STRENGTH * w)
    rows, cols = np.mgrid[0:size, 0:size].astype(np.float64)
    heights = amplitude * np.sin(w * cols) * np.sin(w * rows)
    return heights, _normals(
        STRENGTH * amplitude * w * np.cos(w * cols) * np.sin(w * rows),
        STRENGTH * amplitude * w * np.sin(w * cols) * np.cos(w * rows),
    )


def theoretical_normals(filter, period, size=FIELD):
    """The normals a stencil with ``stencil_response`` gives on ``sinusoid(period)``, in closed form."""
    w = 2 * np.pi / period
    gain, smoothing, shift = (float(v) if np.ndim(v) == 0 else v for v in stencil_response(filter, w))
    gain, smoothing = float(gain), float(smoothing)
    amplitude = 1.0 / (STRENGTH * w)
    rows, cols = np.mgrid[0:size, 0:size].astype(np.float64)
    slope = STRENGTH * amplitude * w * gain * smoothing
    if shift:  # the forward difference: no smoothing, each derivative half a texel ahead
        return _normals(
            slope * np.cos(w * (cols + shift)) * np.sin(w * rows), slope * np.sin(w * cols) * np.cos(w * (rows + shift))
        )
    return _normals(slope * np.cos(w * cols) * np.sin(w * rows), slope * np.sin(w * cols) * np.cos(w * rows))


def _normals(d_col, d_row):
    """n = (−d_col, +d_row, 1) normalized (OpenGL), from slopes already times the strength."""
    n = np.stack([-d_col, d_row, np.ones_like(d_col)], axis=-1)
    return unit_or(n)


def _angles(normals, exact, interior=0):
    from normaltools.vectors import angle_degrees

    if interior:
        normals, exact = normals[interior:-interior, interior:-interior], exact[interior:-interior, interior:-interior]
    return angle_degrees(normals, exact)


# --- peers ----------------------------------------------------------------------------------------


def opencv_gradient(kind):
    """cv2 derivatives (∂/∂col, ∂/∂row) of ``kind`` sobel3 | scharr | sobel5, unnormalized."""
    import cv2

    def gradient(heights):
        if kind == "scharr":
            return cv2.Scharr(heights, cv2.CV_32F, 1, 0), cv2.Scharr(heights, cv2.CV_32F, 0, 1)
        size = 5 if kind == "sobel5" else 3
        return (cv2.Sobel(heights, cv2.CV_32F, 1, 0, ksize=size), cv2.Sobel(heights, cv2.CV_32F, 0, 1, ksize=size))

    return gradient


def skimage_gradient(kind):
    """scikit-image's ``{kind}_v`` (∂/∂col) and ``{kind}_h`` (∂/∂row), unnormalized."""
    from skimage import filters

    across, down = getattr(filters, f"{kind}_v"), getattr(filters, f"{kind}_h")
    return lambda heights: (across(heights), down(heights))


def calibrated(gradient):
    """``heights → float32 unit normals`` from a peer's gradient, scaled to unit ramp gain (the
    peer's own sign and scale measured on h = column and h = row, away from the border)."""
    ramp = np.mgrid[0:16, 0:16].astype(np.float32)
    gain_col = float(gradient(ramp[1])[0][8, 8])
    gain_row = float(gradient(ramp[0])[1][8, 8])

    def normals(heights):
        d_col, d_row = gradient(heights)
        x = (-STRENGTH / gain_col) * d_col
        y = (STRENGTH / gain_row) * d_row
        inverse = 1.0 / np.sqrt(x * x + y * y + 1.0)
        return np.stack([x * inverse, y * inverse, inverse], axis=-1).astype(np.float32)

    return normals


PEERS = {  # name → (the filter it computes, gradient factory, module it needs)
    "OpenCV Sobel 3×3": ("sobel3", lambda: opencv_gradient("sobel3")),
    "OpenCV Scharr": ("scharr", lambda: opencv_gradient("scharr")),
    "OpenCV Sobel 5×5": ("sobel5", lambda: opencv_gradient("sobel5")),
    "scikit-image sobel_h/v": ("sobel3", lambda: skimage_gradient("sobel")),
    "scikit-image scharr_h/v": ("scharr", lambda: skimage_gradient("scharr")),
    "scikit-image prewitt_h/v": ("prewitt", lambda: skimage_gradient("prewitt")),
}


def opencv_pipeline(heights, strength):
    """What a user would write with OpenCV: wrap-pad, Sobel, normalize, pack RGBA8."""
    import cv2

    padded = cv2.copyMakeBorder(heights, 1, 1, 1, 1, cv2.BORDER_WRAP)
    scale = strength / 8.0
    gx = cv2.Sobel(padded, cv2.CV_32F, 1, 0, ksize=3)[1:-1, 1:-1]
    gy = cv2.Sobel(padded, cv2.CV_32F, 0, 1, ksize=3)[1:-1, 1:-1]
    nx = cv2.multiply(gx, -scale)
    ny = cv2.multiply(gy, scale)
    inverse = 1.0 / cv2.sqrt(cv2.add(cv2.add(cv2.multiply(nx, nx), cv2.multiply(ny, ny)), 1.0))
    channels = [cv2.convertScaleAbs(cv2.multiply(c, inverse), alpha=127.5, beta=127.5) for c in (nx, ny)]
    channels.append(cv2.convertScaleAbs(inverse, alpha=127.5, beta=127.5))
    channels.append(np.full_like(channels[0], 255))
    return cv2.merge(channels)


NATIVE_SOURCE = r"""
#include <math.h>
#include <stddef.h>
#include <stdint.h>
static inline uint32_t pixel(float dc, float dr, float s) {
    float nx = -s * dc * 0.125f, ny = s * dr * 0.125f;
    float inv = 1.0f / sqrtf(nx * nx + ny * ny + 1.0f);
    uint32_t x = (uint32_t)((nx * inv * 0.5f + 0.5f) * 255.0f + 0.5f);
    uint32_t y = (uint32_t)((ny * inv * 0.5f + 0.5f) * 255.0f + 0.5f);
    uint32_t z = (uint32_t)((inv * 0.5f + 0.5f) * 255.0f + 0.5f);
    return x | y << 8 | z << 16 | 0xff000000u;
}
static inline uint32_t at(const float *u, const float *m, const float *d, int l, int c, int r, float s) {
    float dc = (u[r] - u[l]) + 2.0f * (m[r] - m[l]) + (d[r] - d[l]);
    float dr = (d[l] - u[l]) + 2.0f * (d[c] - u[c]) + (d[r] - u[r]);
    return pixel(dc, dr, s);
}
void bake(const float *h, uint32_t *out, int rows, int cols, float s) {
    #pragma omp parallel for schedule(static)
    for (int r = 0; r < rows; ++r) {
        const float *u = h + (size_t)(r == 0 ? rows - 1 : r - 1) * cols;
        const float *m = h + (size_t)r * cols;
        const float *d = h + (size_t)(r == rows - 1 ? 0 : r + 1) * cols;
        uint32_t *o = out + (size_t)r * cols;
        o[0] = at(u, m, d, cols - 1, 0, 1, s);
        for (int c = 1; c < cols - 1; ++c)   /* branch-free: gcc vectorizes this loop */
            o[c] = at(u, m, d, c - 1, c, c + 1, s);
        o[cols - 1] = at(u, m, d, cols - 2, cols - 1, 0, s);
    }
}
"""


def native_c_contender(heights, strength):
    """The fused loop in C (gcc -O3 -march=native -ffast-math -fopenmp): the bar for "as fast as
    native". Rounds half up instead of to even (a speed reference only). ``(run, None)`` or
    ``(None, why not)``."""
    compiler = shutil.which("gcc")
    if compiler is None:
        return None, "gcc not found"
    with tempfile.TemporaryDirectory(prefix="normaltools-bench-") as folder:
        source, library = Path(folder) / "bake.c", Path(folder) / "bake.so"
        source.write_text(NATIVE_SOURCE)
        built = subprocess.run(
            [
                compiler,
                "-O3",
                "-march=native",
                "-ffast-math",
                "-fopenmp",
                "-shared",
                "-fPIC",
                str(source),
                "-o",
                str(library),
                "-lm",
            ],
            capture_output=True,
            text=True,
        )
        if built.returncode != 0:
            return None, f"gcc failed: {built.stderr.strip().splitlines()[-1:]}"
        bake = ctypes.CDLL(str(library)).bake  # stays loaded after the file is gone
    out = np.empty(heights.shape, np.uint32)
    rows, cols = heights.shape
    pointer = ctypes.c_void_p

    def run():
        bake(
            pointer(heights.ctypes.data),
            pointer(out.ctypes.data),
            ctypes.c_int(rows),
            ctypes.c_int(cols),
            ctypes.c_float(strength),
        )

    return run, None


def kernel_alone(heights, queue, strength):
    """The fused Sobel 3×3 → RGBA8 kernel with its buffers made once (what the library adds on
    top is host allocation, checks and transfers)."""
    import pyopencl as cl

    from normaltools import height as height_module
    from normaltools import runtime
    from normaltools.borders import border_index

    rows, width = heights.shape
    mf = cl.mem_flags
    context = queue.context
    source = cl.Buffer(context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=heights)
    target = cl.Buffer(context, mf.WRITE_ONLY, rows * width * 4)
    per_item = height_module.ROWS_PER_ITEM
    vw, build = height_module.kernel_build(queue, height_module.kernel_defines("sobel3", "float32", 8, 4))
    kernel = runtime.get_kernel(context, "height", "height_to_normal", build)
    row_table = cl.Buffer(
        context,
        mf.READ_ONLY | mf.COPY_HOST_PTR,
        hostbuf=border_index(np.arange(-1, rows + 1), rows, "wrap").astype(np.int32),
    )
    col_table = cl.Buffer(
        context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=height_module.column_table(width, 1, "wrap", vw)
    )
    global_size = (-(-width // vw), -(-rows // per_item))
    local_size = height_module.local_size(global_size)
    flag = cl.Buffer(context, mf.READ_WRITE | mf.COPY_HOST_PTR, hostbuf=np.zeros(1, np.int32))

    def run():
        kernel(
            queue,
            global_size,
            local_size,
            source,
            row_table,
            col_table,
            np.int32(width),
            np.int32(rows),
            np.float32(-strength),
            np.float32(strength),
            target,
            flag,
        )
        queue.finish()

    return run


# --- the workload ---------------------------------------------------------------------------------


def accuracy(session, result):
    """Per filter and period: measured and theoretical error; per peer: measured error."""
    import normaltools as nt

    queue = session.queue
    backend = "opencl" if queue is not None else "numpy"
    measured, theory, peers = {}, {}, {}
    peer_normals = {name: calibrated(factory()) for name, (_, factory) in PEERS.items()}
    for period in PERIODS:
        heights, exact = sinusoid(period)
        heights32 = heights.astype(np.float32)
        for filter in FILTERS:
            normals = nt.height_to_normal(heights32, filter=filter, strength=STRENGTH, backend=backend, queue=queue)
            measured.setdefault(filter, []).append(harness.error_stats(_angles(normals, exact)))
            theory.setdefault(filter, []).append(
                harness.error_stats(_angles(theoretical_normals(filter, period), exact))
            )
        for name, normals in peer_normals.items():
            peers.setdefault(name, []).append(harness.error_stats(_angles(normals(heights32), exact, INTERIOR)))
        session.tick()
    result.figures["periods"] = list(PERIODS)
    result.figures["field"] = {
        "size": FIELD,
        "strength": STRENGTH,
        "steepest_slope_degrees": 45.0,
        "summary_periods_from": SUMMARY_PERIOD,
    }
    result.figures["error_measured"] = measured
    result.figures["error_theory"] = theory
    result.figures["error_peers"] = peers
    keep = [i for i, period in enumerate(PERIODS) if period >= SUMMARY_PERIOD]
    summary = {}
    for name, rows in list(measured.items()) + list(peers.items()):
        summary[name] = {key: max(rows[i][key] for i in keep) for key in ("mean", "p99", "max")}
    result.figures["error_summary"] = summary
    return summary


def speed(session, result):
    import normaltools as nt

    queue = session.queue
    n = session.options.get("size", session.pick(1024, 2048))
    repeats = session.pick(3, 5)
    heights = np.random.default_rng(0).random((n, n), dtype=np.float32)
    megapixels = n * n / 1e6
    contenders, filter_of = {}, {}
    moved = 0  # the copy floor's bytes, with a device
    if queue is not None:
        floor, moved = harness.copy_floor(queue, n * n * 8)  # 4 B read + 12 B written per texel
        contenders["copy floor"] = floor
    for filter in FILTERS:
        if queue is not None and filter != "spectral":
            contenders[f"{filter} opencl"] = lambda filter=filter: nt.height_to_normal(
                heights, filter=filter, queue=queue
            )
            filter_of[f"{filter} opencl"] = filter
        contenders[f"{filter} numpy"] = lambda filter=filter: nt.height_to_normal(
            heights, filter=filter, backend="numpy"
        )
        filter_of[f"{filter} numpy"] = filter
    for name, (filter, factory) in PEERS.items():
        contenders[name] = lambda normals=calibrated(factory()): normals(heights)
        filter_of[name] = filter
    seconds = harness.interleaved(contenders, repeats=repeats, step=session.tick)
    nbytes = {name: n * n * 16 for name in contenders if name.endswith("opencl")}
    result.add_timings(seconds, work=megapixels, unit="Mpx", nbytes=nbytes)
    if queue is not None:
        result.set_floor("copy floor", moved)
    result.figures["speed_size"] = n
    return filter_of


def fused(session, result):
    """The fused RGBA8 path against the memory floor and native code (Sobel 3×3, wrap)."""
    import normaltools as nt

    queue = session.queue
    n = session.options.get("fused_size", session.pick(1024, 4096))
    repeats = session.pick(3, 7)
    heights = np.random.default_rng(1).random((n, n), dtype=np.float32)
    strength = STRENGTH
    contenders = {}
    moved = 0  # the copy floor's bytes, with a device
    if queue is not None:
        floor, moved = harness.copy_floor(queue, n * n * 4)
        contenders["rgba8: copy floor"] = floor
        contenders["rgba8: kernel alone"] = kernel_alone(heights, queue, strength)
        contenders["rgba8: library"] = lambda: nt.height_to_normal_map(
            heights, alpha=True, strength=strength, queue=queue
        )
    native, why = native_c_contender(heights, strength)
    if native is None:
        result.skipped["native C (gcc -O3, OpenMP)"] = why
    else:
        contenders["rgba8: native C (gcc -O3, OpenMP)"] = native
    contenders["rgba8: OpenCV pipeline"] = lambda: opencv_pipeline(heights, strength)
    contenders["rgba8: numpy reference"] = lambda: nt.height_to_normal_map(
        heights, alpha=True, strength=strength, backend="numpy"
    )
    seconds = harness.interleaved(contenders, repeats=repeats, step=session.tick)
    result.add_timings(seconds, work=n * n / 1e6, unit="Mpx", nbytes=dict.fromkeys(contenders, n * n * 8))
    result.figures["fused_size"] = n
    if queue is not None:
        # The float-normal floor above is replaced by this one only for the rgba8 contenders.
        bandwidth = moved / np.median(seconds["rgba8: copy floor"])
        for name in contenders:
            timing = result.timings[name]
            timing.floor_ratio = timing.median / (timing.bytes / bandwidth)
        result.timings["rgba8: copy floor"].bytes = moved
        kernel = result.timings["rgba8: kernel alone"].median
        result.headline_ratio(
            f"fused rgba8 kernel / copy floor ({n}²)", result.timings["rgba8: kernel alone"].floor_ratio
        )
        result.headline_ratio("library (array → array) / copy floor", result.timings["rgba8: library"].floor_ratio)
        if native is not None:
            result.headline_ratio(
                "kernel / native C", kernel / result.timings["rgba8: native C (gcc -O3, OpenMP)"].median
            )
        result.headline_ratio("OpenCV pipeline / kernel", result.timings["rgba8: OpenCV pipeline"].median / kernel)
        result.headline_ratio("NumPy reference / kernel", result.timings["rgba8: numpy reference"].median / kernel)


def run(session) -> harness.Result:
    result = harness.Result(TITLE)
    summary = accuracy(session, result)
    filter_of = speed(session, result)
    fused(session, result)
    points = []
    for name, filter in filter_of.items():
        backend = name.rsplit(" ", 1)[-1] if name.endswith(("opencl", "numpy")) else "peers"
        error = summary[filter if backend != "peers" else name]["max"]
        points.append(
            {
                "label": name,
                "x": result.timings[name].per_second,
                "y": error,
                "group": backend,
                "default": name == f"{DEFAULT_FILTER} {'opencl' if session.queue is not None else 'numpy'}",
            }
        )
    n = result.figures["speed_size"]
    result.charts.append(
        harness.tradeoff_chart(
            "filters_speed_accuracy",
            f"Height → normal: speed against accuracy ({n}² float32 → float normals)",
            "megapixels per second (median of the repeats)",
            f"max angle to the exact normal, periods ≥ {SUMMARY_PERIOD} texels (°)",
            points,
            y_floor=1e-5,
            note="spectral: exact for band-limited periodic fields (errors below 1e-5° drawn at 1e-5°)",
        )
    )
    frequencies = [1 / p for p in PERIODS]
    series = []
    for filter in FILTERS:
        series.append(
            {
                "label": f"{filter} measured",
                "x": frequencies,
                "style": "solid",
                "group": filter,
                "y": [max(row["max"], 1e-6) for row in result.figures["error_measured"][filter]],
            }
        )
        series.append(
            {
                "label": f"{filter} theory",
                "x": frequencies,
                "style": "dashed",
                "group": filter,
                "y": [max(row["max"], 1e-6) for row in result.figures["error_theory"][filter]],
            }
        )
    result.charts.append(
        harness.curves_chart(
            "filters_error_vs_frequency",
            "Each stencil's error against frequency: measured (solid) and its closed form (dashed)",
            "frequency (cycles per texel)",
            "max angle to the exact normal (°)",
            series,
            note="45°-steepest h = A sin(2πc/P) sin(2πr/P); theory: the stencil's response D(ω)·S(ω) on the exact gradient; "
            "errors below 1e-6° (spectral: exact) drawn at 1e-6°",
        )
    )
    best = min(summary, key=lambda name: summary[name]["max"] if name in FILTERS and name != "spectral" else np.inf)
    result.headline_ratio(
        f"max error of {DEFAULT_FILTER} for periods ≥ {SUMMARY_PERIOD}", summary[DEFAULT_FILTER]["max"], "°"
    )
    result.headline_ratio(f"most accurate finite difference: {best}", summary[best]["max"], "°")
    return result
