"""Throughput and scale (issue 13), measured against baselines in the same, interleaved run.

    python benchmarks/bench_scale.py --library            # 4096² float32 → RGBA8: kernel, call, call with out=
    python benchmarks/bench_scale.py --batch              # 6 × 2048² 16-bit PNG: --jobs 1, --jobs 2, xargs -P2
    python benchmarks/bench_scale.py --png                # PNG writers on grainy, smooth, brick maps: time, size
    python benchmarks/bench_scale.py --end-to-end         # 4096² 16-bit PNG → 8-bit PNG vs oiiotool in.png -o out.png
    python benchmarks/bench_scale.py --stream 32768       # SIZE² 16-bit TIFF and PNG, streamed: time, peak memory

The machine these numbers come from is shared (two cores, other people's work running at once), so
every comparison is a ratio of contenders run round-robin in one run, best of ``--repeat``; the
milliseconds themselves move with the load. Peak memory is ``/usr/bin/time -f %M`` (maximum
resident set size of the process).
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

from normaltools.bench.harness import interleaved
from normaltools.bench.height import kernel_alone


def interleaved_best(contenders, repeat):
    """Best time in ms of each callable, run round-robin ``repeat`` times (the suite's harness)."""
    return {name: min(seconds) * 1e3 for name, seconds in interleaved(contenders, repeats=repeat).items()}


def _relief(rows, cols, rng, seed_row=0, noise=0.02):
    """Smooth relief with some grain, as uint16: a stand-in for a terrain or a texture."""
    r = np.arange(seed_row, seed_row + rows, dtype=np.float32)[:, None]
    c = np.arange(cols, dtype=np.float32)[None, :]
    h = 0.5 + 0.3 * np.sin(r / 40.0) * np.cos(c / 33.0)
    if noise:
        h = h + noise * rng.standard_normal((rows, cols)).astype(np.float32)
    return np.clip(h * 65535, 0, 65535).astype(np.uint16)


def _normaltools():
    return shutil.which("normaltools") or str(Path(sys.executable).with_name("normaltools"))


def _timed(command, **kwargs):
    """(seconds, peak resident kilobytes, CPU seconds: user + system) of a command."""
    with tempfile.NamedTemporaryFile("r", suffix=".time") as report:
        started = time.perf_counter()
        subprocess.run(["/usr/bin/time", "-o", report.name, "-f", "%M %U %S", *command], check=True, **kwargs)
        seconds = time.perf_counter() - started
        peak, user, system = report.read().split()[-3:]
        return seconds, int(peak), float(user) + float(system)


def library(args):
    import normaltools as nt
    from normaltools import runtime

    queue = runtime.default_queue()
    n = args.size or 4096
    heights = np.random.default_rng(0).random((n, n), dtype=np.float32)
    run_kernel = kernel_alone(heights, queue, 8.0)
    out = np.empty((n, n, 4), np.uint8)
    times = interleaved_best({
        "kernel alone": run_kernel,
        "height_to_normal_map": lambda: nt.height_to_normal_map(heights, alpha=True, queue=queue),
        "height_to_normal_map(out=)": lambda: nt.height_to_normal_map(heights, alpha=True, queue=queue, out=out),
    }, args.repeat)
    print(f"{n}² float32 → RGBA8, Sobel 3×3, wrap; best of {args.repeat} interleaved; {os.cpu_count()} cores (shared)")
    for name, ms in times.items():
        print(f"  {name:28s} {ms:8.2f} ms  {ms / times['kernel alone']:5.2f}× the kernel")


def batch(args):
    folder = Path(tempfile.mkdtemp(prefix="bench-scale-"))
    try:
        inputs, out = folder / "in", folder / "out"
        inputs.mkdir()
        out.mkdir()
        rng = np.random.default_rng(1)
        from normaltools import write_image

        for i in range(6):
            write_image(inputs / f"h{i}.png", _relief(2048, 2048, rng, seed_row=100 * i))
        tool = _normaltools()
        files = sorted(str(p) for p in inputs.iterdir())
        commands = {
            "--jobs 1": [tool, "height2normal", str(inputs), "--out-dir", str(out), "-q", "--jobs", "1"],
            "--jobs 2": [tool, "height2normal", str(inputs), "--out-dir", str(out), "-q", "--jobs", "2"],
            "xargs -P2": ["sh", "-c", f"printf '%s\\n' {' '.join(files)} | xargs -P2 -n1 {tool} height2normal -q "
                          f"--out-dir {out}"],
            "--jobs 2 --png-level 1": [tool, "height2normal", str(inputs), "--out-dir", str(out), "-q", "--jobs", "2",
                                       "--png-level", "1"],
        }
        best = {name: (float("inf"), 0, 0) for name in commands}
        for _ in range(args.repeat):
            for name, command in commands.items():
                best[name] = min(best[name], _timed(command))
        print(f"6 × 2048² 16-bit PNG → 8-bit PNG; best of {args.repeat} interleaved rounds; "
              f"{os.cpu_count()} cores (shared); load average {os.getloadavg()[0]:.1f}")
        for name, (seconds, peak, cpu) in best.items():
            print(f"  {name:24s} {seconds:6.2f} s  {best['--jobs 1'][0] / seconds:5.2f}× --jobs 1's throughput  "
                  f"CPU {cpu:6.2f} s  peak {peak / 1024:6.0f} MiB (per process)")
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _oiio_png(path, pixels, level, filter_code):
    """A PNG by OpenImageIO's writer (libpng) as ``write_image`` wrote them before the package's
    own writer: Raw colour space, the given zlib level and filter."""
    import OpenImageIO as oiio

    height, width, channels = pixels.shape
    spec = oiio.ImageSpec(width, height, channels, {1: "uint8", 2: "uint16"}[pixels.itemsize])
    spec.attribute("oiio:ColorSpace", "Raw")
    spec.attribute("png:compressionLevel", level)
    spec.attribute("png:filter", filter_code)
    output = oiio.ImageOutput.create(str(path))
    assert output.open(str(path), spec) and output.write_image(np.ascontiguousarray(pixels)) and output.close()


def _png_maps(n):
    """The three normal maps of the size checks (docs/scale.md): grain, smooth relief, and the
    brick sample's normal map as ``normaltools height2normal samples/brick.png`` writes it."""
    from normaltools import height_to_normal_map, read_image

    folder = Path(tempfile.mkdtemp(prefix="bench-brick-"))
    try:
        subprocess.run([_normaltools(), "height2normal", str(Path(__file__).parents[1] / "samples" / "brick.png"),
                        str(folder / "brick_normal.png"), "-q"], check=True)
        brick = read_image(folder / "brick_normal.png")
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return {"grainy": height_to_normal_map(_relief(n, n, np.random.default_rng(3))),
            "smooth": height_to_normal_map(_relief(n, n, None, noise=0)), "brick (256²)": brick}


def png_encoders(args):
    """The package's PNG writer against OpenImageIO's (libpng) at the settings it had as the
    default (level 4, Paeth), and against writers from PyPI where installed."""
    import struct
    from concurrent.futures import ThreadPoolExecutor

    from normaltools import read_image
    from normaltools.io import png

    n = args.size or 4096
    maps = _png_maps(n)
    folder = Path(tempfile.mkdtemp(prefix="bench-png-"))
    target = folder / "e.png"

    def oiio(level, filter_code):
        def run(pixels):
            _oiio_png(target, pixels, level, filter_code)
            return target.read_bytes()
        return run

    def ours(level, threads=None):
        def run(pixels):
            if threads is None:
                return b"".join(png.png_chunks(pixels, level=level))
            shared, png._pool = png._pool, ThreadPoolExecutor(threads)
            try:
                return b"".join(png.png_chunks(pixels, level=level))
            finally:
                png._pool.shutdown()
                png._pool = shared
        return run

    base = "OpenImageIO level 4 Paeth (before)"
    cores = len(os.sched_getaffinity(0))
    contenders = {base: oiio(4, 128), "OpenImageIO level 1 Paeth": oiio(1, 128),
                  "OpenImageIO level 6 adaptive": oiio(6, 0),
                  f"normaltools level 4 (default), {cores} threads": ours(4),
                  "normaltools level 4, 1 thread": ours(4, 1),
                  "normaltools level 1": ours(1), "normaltools level 2": ours(2), "normaltools level 9": ours(9)}
    try:
        import deflate

        def libdeflate_up(level):
            def run(pixels):  # a PNG by hand: Up filter in NumPy, one libdeflate zlib stream
                height, width, channels = pixels.shape
                rows = pixels.reshape(height, width * channels)
                raw = np.empty((height, width * channels + 1), np.uint8)
                raw[:, 0] = 2
                raw[0, 1:] = rows[0]
                np.subtract(rows[1:], rows[:-1], out=raw[1:, 1:])
                header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
                return (png.SIGNATURE + png.chunk(b"IHDR", header)
                        + png.chunk(b"IDAT", deflate.zlib_compress(raw.tobytes(), level)) + png.chunk(b"IEND", b""))
            return run

        contenders["libdeflate level 1, Up filter"] = libdeflate_up(1)
        contenders["libdeflate level 6, Up filter"] = libdeflate_up(6)
    except ImportError:
        print("  (pip install deflate to measure a libdeflate-based writer)")
    try:
        import fpng

        contenders["fpng"] = lambda pixels: bytes(fpng.from_ndarray(pixels))
    except ImportError:
        print("  (pip install fpng to measure fpng)")
    try:
        import cv2

        contenders["OpenCV level 4"] = lambda pixels: cv2.imencode(
            ".png", pixels[:, :, ::-1], [cv2.IMWRITE_PNG_COMPRESSION, 4])[1].tobytes()
    except ImportError:
        pass
    print(f"{n}² normal maps (8-bit RGB) to PNG, in memory; best of {args.repeat} interleaved; {cores} cores "
          f"(shared); load average {os.getloadavg()[0]:.1f}; time and size relative to {base}")
    try:
        for name, pixels in maps.items():
            best = {key: float("inf") for key in contenders}
            sizes = {}
            for _ in range(args.repeat):
                for key, run in contenders.items():
                    started = time.perf_counter()
                    data = run(pixels)
                    best[key] = min(best[key], time.perf_counter() - started)
                    sizes[key] = len(data)
            for key in contenders:  # every contender writes a PNG that decodes to the same pixels
                (folder / "check.png").write_bytes(contenders[key](pixels))
                assert np.array_equal(read_image(folder / "check.png"), pixels), key
            base_time, base_size = best[base], sizes[base]
            print(f" {name} map:")
            for key in contenders:
                print(f"  {key:42s} {best[key] * 1e3:7.0f} ms {best[key] / base_time:5.2f}× time  "
                      f"{sizes[key] / 1e6:8.3f} MB {sizes[key] / base_size:6.3f}× size")
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def end_to_end(args):
    """``height2normal in.png out.png`` against ``oiiotool in.png -o out.png`` (4096² 16-bit PNG
    with grain → 8-bit PNG), as commands; then the same conversion's steps in one process, to
    show where the time goes (the 16-bit decode by OpenImageIO, serial, is the largest)."""
    from normaltools import height_to_normal_map, read_image, write_image

    folder = Path(tempfile.mkdtemp(prefix="bench-e2e-"))
    try:
        n = args.size or 4096
        source = write_image(folder / "in.png", _relief(n, n, np.random.default_rng(2)))
        tool = _normaltools()
        oiiotool = shutil.which("oiiotool") or str(Path(sys.executable).with_name("oiiotool"))
        commands = {
            "oiiotool in.png -o out.png": [oiiotool, str(source), "-o", str(folder / "o.png")],
            "height2normal": [tool, "height2normal", str(source), str(folder / "n.png"), "-q", "--overwrite"],
            "height2normal --png-level 1": [tool, "height2normal", str(source), str(folder / "n1.png"), "-q",
                                            "--overwrite", "--png-level", "1"],
            "height2normal --stream": [tool, "height2normal", str(source), str(folder / "s.png"), "-q",
                                       "--overwrite", "--stream"],
        }
        best = {name: (float("inf"), 0, 0) for name in commands}
        steps = {"read_image (16-bit PNG decode)": float("inf"), "height_to_normal_map": float("inf"),
                 "write_image (8-bit PNG encode)": float("inf")}
        for _ in range(args.repeat):
            for name, command in commands.items():
                best[name] = min(best[name], _timed(command))
            started = time.perf_counter()
            heights = read_image(source)
            read = time.perf_counter()
            normals = height_to_normal_map(heights)
            computed = time.perf_counter()
            write_image(folder / "p.png", normals)
            written = time.perf_counter()
            for step, seconds in zip(steps, (read - started, computed - read, written - computed)):
                steps[step] = min(steps[step], seconds)
        print(f"{n}² 16-bit PNG → 8-bit PNG, best of {args.repeat} interleaved; {os.cpu_count()} cores (shared); "
              f"load average {os.getloadavg()[0]:.1f}")
        base = best["oiiotool in.png -o out.png"]
        for name, (seconds, peak, cpu) in best.items():
            print(f"  {name:30s} {seconds:6.2f} s  {seconds / base[0]:5.2f}× oiiotool  CPU {cpu:6.2f} s "
                  f"({cpu / base[2]:5.2f}×)  peak {peak / 1024:6.0f} MiB")
        sizes = {name: (folder / name).stat().st_size for name in ("o.png", "n.png", "n1.png")}
        print(f"  files: oiiotool {sizes['o.png'] / 1e6:.2f} MB (16-bit), height2normal {sizes['n.png'] / 1e6:.2f} MB, "
              f"--png-level 1 {sizes['n1.png'] / 1e6:.2f} MB")
        total = sum(steps.values())
        print(f" the conversion's steps in one process (best of {args.repeat}; share of their sum; "
              "over oiiotool's time):")
        for step, seconds in steps.items():
            print(f"  {step:32s} {seconds:6.2f} s  {seconds / total:5.1%}  {seconds / base[0]:5.2f}× oiiotool")
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def stream(args):
    """A SIZE² 16-bit heightfield, written by bands (it is never whole in memory here either),
    streamed to an 8-bit PNG from a tiled TIFF, a striped TIFF and a PNG (wrap: two decoding
    passes; clamp: one)."""
    from normaltools.io.bands import write_bands

    n = args.stream
    folder = Path(args.folder or tempfile.mkdtemp(prefix="bench-stream-"))
    folder.mkdir(parents=True, exist_ok=True)
    try:
        rng = np.random.default_rng(5)
        band = 512

        def bands():
            for r0 in range(0, n, band):
                yield _relief(min(band, n - r0), n, rng, seed_row=r0)[:, :, None]

        started = time.perf_counter()
        sources = {"png": folder / "h.png", "tif": folder / "h.tif"}
        for path in sources.values():
            if not (args.folder and path.exists()):  # --folder keeps them for the next run
                write_bands(path, bands(), width=n, height=n, channels=1, dtype=np.uint16)
        print(f"{n}² 16-bit heightfield ({n * n / 2**30:.2f} Gi pixels) written in {time.perf_counter() - started:.0f} s: "
              + ", ".join(f"{p.name} {p.stat().st_size / 2**30:.2f} GiB" for p in sources.values()))
        tool = _normaltools()
        runs = {
            "TIFF → 8-bit PNG, wrap": [str(sources["tif"]), "--border", "wrap"],
            "PNG → 8-bit PNG, clamp (one decoding pass)": [str(sources["png"]), "--border", "clamp"],
            "PNG → 8-bit PNG, wrap (two decoding passes)": [str(sources["png"]), "--border", "wrap"],
            "TIFF → 16-bit PNG, wrap": [str(sources["tif"]), "--border", "wrap", "--bits", "16"],
        }
        if args.quick:
            runs = dict(list(runs.items())[:3])
        for name, arguments in runs.items():
            out = folder / "n.png"
            seconds, peak, cpu = _timed([tool, "height2normal", arguments[0], str(out), *arguments[1:], "--overwrite", "-q",
                                    "--stream",
                                    "--png-level", str(args.png_level)])
            print(f"  {name:45s} {seconds:7.1f} s  CPU {cpu:7.1f} s  peak {peak / 1024:6.0f} MiB  "
                  f"output {out.stat().st_size / 2**30:.2f} GiB")
            out.unlink()
    finally:
        if not args.folder:
            shutil.rmtree(folder, ignore_errors=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--library", action="store_true")
    parser.add_argument("--batch", action="store_true")
    parser.add_argument("--png", action="store_true")
    parser.add_argument("--end-to-end", action="store_true")
    parser.add_argument("--stream", type=int, metavar="SIZE", default=None)
    parser.add_argument("--quick", action="store_true", help="with --stream: only the first three runs")
    parser.add_argument("--png-level", type=int, default=1, help="with --stream (default 1)")
    parser.add_argument("--folder", help="with --stream: where the big files go (kept)")
    parser.add_argument("--size", type=int, default=None)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    if not (args.library or args.batch or args.png or args.end_to_end or args.stream):
        args.library = True
    for wanted, run in ((args.library, library), (args.batch, batch), (args.png, png_encoders),
                        (args.end_to_end, end_to_end), (args.stream, stream)):
        if wanted:
            run(args)


if __name__ == "__main__":
    main()
