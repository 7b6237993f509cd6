"""Height → normal speed, measured against references in the same run.

    python benchmarks/bench_height.py              # 4096² float32 → RGBA8, Sobel 3×3, wrap
    python benchmarks/bench_height.py --size 2048 --repeat 20
    python benchmarks/bench_height.py --filters --chart docs/images/filters_speed_accuracy.svg
    python benchmarks/bench_height.py --end-to-end # CLI on a 16-bit PNG vs oiiotool; peak memory

Each figure is the best of ``--repeat`` runs, and the runs of all contenders are interleaved, so a
burst of load on a shared machine hits them alike. Ratios matter more than milliseconds:
- copy: an OpenCL kernel that reads 4 bytes and writes 4 bytes per texel (the memory floor);
- kernel: ``kernels/height.cl`` alone, buffers allocated once;
- library: ``height_to_normal_map`` from a NumPy array to a NumPy array (checks, transfers);
- numpy: the reference; opencv: cv2.Sobel + normalize + pack, as a user would write it.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def interleaved_best(contenders, repeat):
    """Best time in ms of each callable, running them round-robin ``repeat`` times."""
    best = {name: float("inf") for name in contenders}
    for run in contenders.values():  # warm up: builds, first-touch of memory
        run()
    for _ in range(repeat):
        for name, run in contenders.items():
            start = time.perf_counter()
            run()
            best[name] = min(best[name], time.perf_counter() - start)
    return {name: seconds * 1e3 for name, seconds in best.items()}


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


def kernel_contenders(heights, queue, strength):
    import pyopencl as cl

    from normaltools import height as height_module
    from normaltools import runtime
    from normaltools.borders import border_index

    rows, width = heights.shape
    mf = cl.mem_flags
    context = queue.context
    source = cl.Buffer(context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=heights)
    target = cl.Buffer(context, mf.WRITE_ONLY, rows * width * 4)
    copy = runtime.get_kernel(context, "copy", "copy_words")
    vectors = rows * width // 16  # copy.cl moves whole 16-lane vectors: 4096² is a multiple
    vw, per_item = height_module._VECTOR_WIDTH, height_module._ROWS_PER_ITEM
    options = {"FILTER_SOBEL3": None, "HEIGHT_T": "float", "OUTPUT_UNORM8": None, "CHANNELS": 4,
               "VECTOR_WIDTH": vw, "ROWS_PER_ITEM": per_item,
               "MAX_SLOPE_SQUARED": f"{height_module.MAX_SLOPE ** 2:.9g}f"}
    kernel = runtime.get_kernel(context, "height", "height_to_normal", runtime.build_options(options))
    row_table = cl.Buffer(context, mf.READ_ONLY | mf.COPY_HOST_PTR,
                          hostbuf=border_index(np.arange(-1, rows + 1), rows, "wrap").astype(np.int32))
    col_table = cl.Buffer(context, mf.READ_ONLY | mf.COPY_HOST_PTR,
                          hostbuf=height_module.column_table(width, 1, "wrap"))
    global_size = (-(-width // vw), -(-rows // per_item))
    local_size = height_module._local_size(global_size)
    flag = cl.Buffer(context, mf.READ_WRITE | mf.COPY_HOST_PTR, hostbuf=np.zeros(1, np.int32))

    def run_copy():
        copy(queue, (vectors,), None, source, target, np.int32(vectors))
        queue.finish()

    def run_kernel():
        kernel(queue, global_size, local_size, source, row_table, col_table, np.int32(width),
               np.int32(rows), np.float32(-strength), np.float32(strength), target, flag)
        queue.finish()

    return run_copy, run_kernel


def native_c_contender(heights, strength):
    """The same loop in C (gcc -O3 -march=native -ffast-math -fopenmp), when gcc is there: the bar
    for "as fast as native". Rounds half up instead of to even (a speed reference only)."""
    import ctypes

    compiler = shutil.which("gcc")
    if compiler is None:
        return None
    source = r"""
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
    folder = Path(tempfile.mkdtemp(prefix="normaltools-bench-"))
    (folder / "bake.c").write_text(source)
    library = folder / "bake.so"
    built = subprocess.run([compiler, "-O3", "-march=native", "-ffast-math", "-fopenmp", "-shared", "-fPIC",
                            str(folder / "bake.c"), "-o", str(library), "-lm"], capture_output=True)
    if built.returncode != 0:
        shutil.rmtree(folder, ignore_errors=True)
        return None
    bake = ctypes.CDLL(str(library)).bake
    shutil.rmtree(folder, ignore_errors=True)  # the library stays loaded
    out = np.empty(heights.shape, np.uint32)
    pointer = ctypes.c_void_p
    rows, cols = heights.shape

    def run():
        bake(pointer(heights.ctypes.data), pointer(out.ctypes.data), ctypes.c_int(rows), ctypes.c_int(cols),
             ctypes.c_float(strength))

    return run


def throughput(args):
    import normaltools as nt
    from normaltools import runtime
    from normaltools.vectors import angle_degrees

    queue = runtime.default_queue()
    info = runtime.device_info(queue)
    rng = np.random.default_rng(0)
    n = args.size
    heights = rng.random((n, n), dtype=np.float32)
    strength = 8.0
    run_copy, run_kernel = kernel_contenders(heights, queue, strength)
    contenders = {
        "copy (floor)": run_copy,
        "kernel": run_kernel,
        "library": lambda: nt.height_to_normal_map(heights, alpha=True, strength=strength, queue=queue),
    }
    native = native_c_contender(heights, strength)
    if native is not None:
        contenders["native C (gcc -O3, OpenMP)"] = native
    contenders["opencv"] = lambda: opencv_pipeline(heights, strength)
    slow = {"numpy reference": lambda: nt.height_to_normal_map(heights, alpha=True, strength=strength, backend="numpy")}
    print(f"{n}×{n} float32 → RGBA8, Sobel 3×3, wrap, strength {strength:g}")
    print(f"device: {info['device']} ({info['compute_units']} compute units), {info['platform_version']}")
    print(f"cores: {os.cpu_count()}, best of {args.repeat} interleaved runs")
    times = interleaved_best(contenders, args.repeat)
    times.update(interleaved_best(slow, max(1, args.repeat // 5)))
    floor = times["copy (floor)"]
    for name, ms in times.items():
        print(f"  {name:30s} {ms:9.2f} ms   {ms / floor:6.2f}× copy   {times['opencv'] / ms:6.2f}× faster than OpenCV"
              if name != "copy (floor)" else f"  {name:30s} {ms:9.2f} ms   "
              f"({heights.nbytes * 2 / ms / 1e6:.1f} GB/s read + write)")
    kernel_map = nt.height_to_normal_map(heights, alpha=True, strength=strength, queue=queue)
    reference_map = nt.height_to_normal_map(heights, alpha=True, strength=strength, backend="numpy")
    opencv_map = opencv_pipeline(heights, strength)
    print(f"  agreement: kernel vs reference max {np.abs(kernel_map.astype(int) - reference_map).max()} LSB; "
          f"OpenCV vs reference max {np.abs(opencv_map.astype(int) - reference_map).max()} LSB; "
          f"float normals max angle {angle_degrees(nt.height_to_normal(heights, queue=queue), nt.height_to_normal(heights, backend='numpy')).max():.2e}°")


PERIODS = (4, 8, 16, 32, 64)


def filters_table(args):
    """Per filter: time at --size² and the error on sinusoid fields against the exact normal."""
    import normaltools as nt
    from normaltools import runtime
    from normaltools.vectors import angle_degrees

    queue = runtime.default_queue()
    n = args.size
    heights = np.random.default_rng(0).random((n, n), dtype=np.float32)
    rows, cols = np.mgrid[0:256, 0:256].astype(np.float64)
    print(f"time: {n}×{n} float32 → float normals, wrap (best of {max(1, args.repeat // 3)}); error: max angle "
          "to the exact normal of h = 0.1·sin(2πc/P)·sin(2πr/P), strength 8, 256×256")
    print(f"  {'filter':10s} {'ms':>9s} " + " ".join(f"{'P=' + str(p):>9s}" for p in PERIODS))
    results = {}
    for filter in ("forward", "central", "sobel3", "scharr", "prewitt", "sobel5", "spectral"):
        times = interleaved_best({filter: lambda: nt.height_to_normal(heights, filter=filter, queue=queue)},
                                 max(1, args.repeat // 3))
        errors = []
        for period in PERIODS:
            w = 2 * np.pi / period
            field = 0.1 * np.sin(w * cols) * np.sin(w * rows)
            exact = np.stack([-8 * 0.1 * w * np.cos(w * cols) * np.sin(w * rows),
                              8 * 0.1 * w * np.cos(w * rows) * np.sin(w * cols), np.ones_like(field)], axis=-1)
            normals = nt.height_to_normal(field.astype(np.float32), filter=filter, strength=8, queue=queue)
            errors.append(float(angle_degrees(normals, exact).max()))
        results[filter] = (times[filter], errors)
        print(f"  {filter:10s} {times[filter]:9.2f} " + " ".join(f"{e:9.4f}" for e in errors))
    if args.chart:
        write_chart(args.chart, results, n)
        print(f"wrote {args.chart}")


def write_chart(path, results, size, periods=(8, 32)):
    """An SVG scatter of time against error (both log scales), one marker per filter and period."""
    width, height, margin = 640, 400, 70
    times = [t for t, _ in results.values()]
    errors = [max(e[PERIODS.index(p)], 1e-5) for _, e in results.values() for p in periods]
    t_lo, t_hi = np.log10(min(times) / 1.5), np.log10(max(times) * 1.5)
    e_lo, e_hi = np.log10(min(errors) / 3), np.log10(max(errors) * 3)

    def x(t):
        return margin + (np.log10(t) - t_lo) / (t_hi - t_lo) * (width - 2 * margin)

    def y(e):
        return height - margin - (np.log10(max(e, 1e-5)) - e_lo) / (e_hi - e_lo) * (height - 2 * margin)

    colours = {periods[0]: "#d62728", periods[1]: "#1f77b4"}
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" font-family="sans-serif" font-size="12">',
             f'<rect width="{width}" height="{height}" fill="white"/>',
             f'<line x1="{margin}" y1="{height - margin}" x2="{width - margin}" y2="{height - margin}" stroke="black"/>',
             f'<line x1="{margin}" y1="{margin}" x2="{margin}" y2="{height - margin}" stroke="black"/>',
             f'<text x="{width / 2}" y="{height - 25}" text-anchor="middle">time for {size}² → float normals (ms, log)</text>',
             f'<text x="18" y="{height / 2}" transform="rotate(-90 18 {height / 2})" text-anchor="middle">'
             'max error vs exact normal (degrees, log)</text>']
    for decade in range(int(np.floor(e_lo)), int(np.ceil(e_hi)) + 1):
        if e_lo <= decade <= e_hi:
            parts.append(f'<text x="{margin - 6}" y="{y(10.0 ** decade) + 4}" text-anchor="end">1e{decade}</text>')
    for decade in range(int(np.floor(t_lo)), int(np.ceil(t_hi)) + 1):
        for step in (1, 2, 5):
            t = step * 10.0 ** decade
            if t_lo <= np.log10(t) <= t_hi:
                parts.append(f'<text x="{x(t)}" y="{height - margin + 16}" text-anchor="middle">{t:g}</text>')
    for name, (t, errors_) in results.items():
        for period in periods:
            e = errors_[PERIODS.index(period)]
            parts.append(f'<circle cx="{x(t):.1f}" cy="{y(e):.1f}" r="4" fill="{colours[period]}"/>')
        parts.append(f'<text x="{x(t) + 7:.1f}" y="{y(errors_[PERIODS.index(periods[0])]) - 6:.1f}">{name}</text>')
    for i, period in enumerate(periods):
        parts.append(f'<circle cx="{width - 150}" cy="{margin + 18 * i}" r="4" fill="{colours[period]}"/>')
        parts.append(f'<text x="{width - 140}" y="{margin + 4 + 18 * i}">sinusoid period {period} texels</text>')
    parts.append("</svg>")
    Path(path).write_text("\n".join(parts) + "\n")


def peak_memory(command):
    """Peak resident memory in bytes of one child process (its own rusage, from wait4)."""
    child = subprocess.Popen(command)
    _, status, usage = os.wait4(child.pid, 0)
    child.returncode = os.waitstatus_to_exitcode(status)
    if child.returncode != 0:
        raise SystemExit(f"{command[0]} failed with status {child.returncode}")
    return usage.ru_maxrss * 1024


def end_to_end(args):
    """The CLI on a 16-bit PNG → 8-bit PNG against oiiotool's pure I/O; peak memory at 8192²."""
    import normaltools as nt

    folder = Path(tempfile.mkdtemp(prefix="normaltools-e2e-"))
    n = args.size
    rng = np.random.default_rng(1)
    from scipy.ndimage import gaussian_filter

    heights = gaussian_filter(rng.random((n, n)), 3, mode="wrap")
    heights = (heights - heights.min()) / np.ptp(heights)
    source = nt.write_image(folder / "in.png", np.rint(heights * 65535).astype(np.uint16))
    script = shutil.which("normaltools", path=str(Path(sys.executable).parent)) or "normaltools"
    oiiotool = shutil.which("oiiotool", path=str(Path(sys.executable).parent)) or shutil.which("oiiotool")
    commands = {"normaltools height2normal": [script, "height2normal", str(source), str(folder / "out.png"), "-q",
                                              "--overwrite"]}
    if oiiotool:
        commands["oiiotool in.png -o out.png"] = [oiiotool, str(source), "-o", str(folder / "copy.png")]
    best = {name: float("inf") for name in commands}
    for _ in range(max(1, args.repeat // 4)):
        for name, command in commands.items():
            start = time.perf_counter()
            subprocess.run(command, check=True)
            best[name] = min(best[name], time.perf_counter() - start)
    print(f"{n}×{n} 16-bit PNG → 8-bit RGB PNG, whole processes, best of {max(1, args.repeat // 4)}")
    for name, seconds in best.items():
        print(f"  {name:32s} {seconds:7.2f} s")
    if oiiotool:
        print(f"  ratio: {best['normaltools height2normal'] / best['oiiotool in.png -o out.png']:.2f}× oiiotool")
    if args.memory_size:
        m = args.memory_size
        tile = np.rint(heights * 65535).astype(np.uint16)
        big = nt.write_image(folder / "big.png", np.tile(tile, (-(-m // n), -(-m // n)))[:m, :m])
        peak = peak_memory([script, "height2normal", str(big), str(folder / "big_out.png"), "-q"])
        budget = 3 * 4 * m * m + 300 * 2**20
        print(f"  peak memory, {m}×{m} 16-bit → 8-bit: {peak / 2**20:.0f} MiB "
              f"(budget 3·4 B·pixels + 300 MB = {budget / 2**20:.0f} MiB)")
    shutil.rmtree(folder, ignore_errors=True)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=4096)
    parser.add_argument("--repeat", type=int, default=15)
    parser.add_argument("--filters", action="store_true", help="per-filter time and accuracy")
    parser.add_argument("--end-to-end", action="store_true", help="CLI vs oiiotool; peak memory")
    parser.add_argument("--chart", metavar="SVG", help="with --filters: write the time/error chart here")
    parser.add_argument("--memory-size", type=int, default=8192, help="size of the peak-memory run (0: skip)")
    args = parser.parse_args(argv)
    if args.filters:
        filters_table(args)
    elif args.end_to_end:
        end_to_end(args)
    else:
        throughput(args)


if __name__ == "__main__":
    main()
