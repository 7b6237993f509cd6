"""Throughput and scale (issue 13): the library call against its kernel, batches of files against
``xargs -P2``, the PNG writer against OpenImageIO's libpng and others, and one image too large
for memory streamed from disk; every comparison in one interleaved run.

Not part of the default run (it writes hundreds of MB of files): name it, ``normaltools bench
--only scale``. Options (``Session.options``, ``--set scale.KEY=VALUE``):

``parts``
    comma-separated, of ``library``, ``batch``, ``png``, ``stream`` (default
    ``library,batch,png``; ``stream`` joins when ``stream`` is set).
``size``
    the library and PNG image side (default 4096, 512 with --quick).
``batch_size``, ``batch_count``
    the batch's files: ``batch_count`` × ``batch_size``² 16-bit PNG (default 6 × 2048², 4 × 256²
    with --quick).
``repeat``
    interleaved rounds (default 5, 2 with --quick).
``stream``
    SIZE: a SIZE² 16-bit heightfield, written by bands, streamed to an 8-bit PNG from a tiled
    TIFF and a PNG, clamp and wrap (one run each; three runs with --quick). 0 (the default)
    skips it.
``stream_png_level``
    the streamed outputs' zlib level (default 1).
``folder``
    where the stream part's big inputs go, kept for the next run (default a temporary folder).

Processes are timed with their CPU time (user + system) and peak resident memory
(``/usr/bin/time``, see ``end_to_end.process_usage``; for a process that starts others, the
largest of them: *per process*).
"""

from __future__ import annotations

import os
import shutil
import struct
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from . import harness
from .end_to_end import normaltools_script, process_contenders

NAME = "scale"
TITLE = "scale: the call against its kernel, batches against xargs, PNG writers, streaming"
IN_FULL_RUN = False

PARTS = ("library", "batch", "png", "stream")
DEFAULT_PARTS = "library,batch,png"


def relief(rows, cols, rng, seed_row=0, noise=0.02):
    """Smooth relief with some grain, as uint16: a stand-in for a terrain or a texture."""
    r = np.arange(seed_row, seed_row + rows, dtype=np.float32)[:, None]
    c = np.arange(cols, dtype=np.float32)[None, :]
    h = 0.5 + 0.3 * np.sin(r / 40.0) * np.cos(c / 33.0)
    if noise:
        h = h + noise * rng.standard_normal((rows, cols)).astype(np.float32)
    return np.clip(h * 65535, 0, 65535).astype(np.uint16)


def chosen_parts(session):
    from normaltools.errors import UsageError

    parts = [part.strip() for part in str(session.options.get("parts", DEFAULT_PARTS)).split(",") if part.strip()]
    unknown = [part for part in parts if part not in PARTS]
    if unknown:
        raise UsageError(f"--set scale.parts: unknown part {', '.join(unknown)} (parts are {', '.join(PARTS)})")
    if session.options.get("stream", 0) and "stream" not in parts:
        parts.append("stream")
    if "stream" in parts and not session.options.get("stream", 0):
        raise UsageError("--set scale.parts=stream needs the image side: --set scale.stream=SIZE (e.g. 32768)")
    return parts


def run(session) -> harness.Result:
    result = harness.Result(TITLE)
    result.figures["load_average"] = os.getloadavg()[0]
    for part in chosen_parts(session):
        {"library": library, "batch": batch, "png": png_writers, "stream": stream}[part](session, result)
    return result


def _repeats(session):
    return int(session.options.get("repeat", session.pick(2, 5)))


def library(session, result):
    """4096² float32 → RGBA8, Sobel 3×3, wrap: the kernel alone, the call, the call with out=."""
    import normaltools as nt

    from .height import kernel_alone

    if session.queue is None:
        result.skipped["library"] = "no OpenCL device: the library part times the kernel against the call"
        return
    queue = session.queue
    n = int(session.options.get("size", session.pick(512, 4096)))
    heights = np.random.default_rng(0).random((n, n), dtype=np.float32)
    out = np.empty((n, n, 4), np.uint8)
    contenders = {
        "library: kernel alone": kernel_alone(heights, queue, 8.0),
        "library: height_to_normal_map": lambda: nt.height_to_normal_map(heights, alpha=True, queue=queue),
        "library: height_to_normal_map(out=)": lambda: nt.height_to_normal_map(
            heights, alpha=True, queue=queue, out=out
        ),
    }
    result.add_timings(
        harness.interleaved(contenders, repeats=_repeats(session), step=session.tick), work=n * n / 1e6, unit="Mpx"
    )
    result.figures["library"] = {"size": n}
    kernel = result.timings["library: kernel alone"].median
    for name in ("height_to_normal_map", "height_to_normal_map(out=)"):
        result.headline_ratio(
            f"{name} / the kernel alone ({n}² float32 → RGBA8)", result.timings[f"library: {name}"].median / kernel
        )


def batch(session, result):
    """N × M² 16-bit PNG → 8-bit PNG: --jobs 1, --jobs 2, xargs -P2, --jobs 2 --png-level 1."""
    import normaltools as nt

    tool = normaltools_script()
    if tool is None:
        result.skipped["batch"] = "the normaltools script is not installed beside Python"
        return
    n = int(session.options.get("batch_size", session.pick(256, 2048)))
    count = int(session.options.get("batch_count", session.pick(4, 6)))
    folder = Path(tempfile.mkdtemp(prefix="normaltools-scale-batch-"))
    try:
        inputs, out = folder / "in", folder / "out"
        inputs.mkdir()
        out.mkdir()
        rng = np.random.default_rng(1)
        for i in range(count):
            nt.write_image(inputs / f"h{i}.png", relief(n, n, rng, seed_row=100 * i))
        files = sorted(str(p) for p in inputs.iterdir())
        command = [tool, "height2normal", str(inputs), "--out-dir", str(out), "-q"]
        commands = {
            "batch: --jobs 1": [*command, "--jobs", "1"],
            "batch: --jobs 2": [*command, "--jobs", "2"],
            "batch: xargs -P2": [
                "sh",
                "-c",
                f"printf '%s\\n' {' '.join(files)} | xargs -P2 -n1 {tool} height2normal -q --out-dir {out}",
            ],
            "batch: --jobs 2 --png-level 1": [*command, "--jobs", "2", "--png-level", "1"],
        }
        contenders, usage = process_contenders(commands)
        result.add_timings(
            harness.interleaved(contenders, repeats=_repeats(session), warmup=0, step=session.tick),
            work=count * n * n / 1e6,
            unit="Mpx",
        )
        result.figures["batch"] = {"files": count, "size": n, "processes": usage}
        single = result.timings["batch: --jobs 1"].median
        for name in commands:
            if name != "batch: --jobs 1":
                result.headline_ratio(
                    f"{name[7:]} throughput / --jobs 1's ({count} × {n}² 16-bit PNG)",
                    single / result.timings[name].median,
                )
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
    if output is None:
        raise RuntimeError(f"OpenImageIO could not write {path}: {oiio.geterror()}")
    if not (output.open(str(path), spec) and output.write_image(np.ascontiguousarray(pixels)) and output.close()):
        raise RuntimeError(f"OpenImageIO could not write {path}: {oiio.geterror()}")


def _png_maps(n, result):
    """The three normal maps of the size checks (docs/scale.md): grain, smooth relief, and the
    brick sample's normal map as ``normaltools height2normal samples/brick.png`` writes it."""
    from normaltools import height_to_normal_map, read_image

    maps = {
        "grainy": height_to_normal_map(relief(n, n, np.random.default_rng(3))),
        "smooth": height_to_normal_map(relief(n, n, None, noise=0)),
    }
    brick, tool = Path(__file__).parents[2] / "samples" / "brick.png", normaltools_script()
    if not brick.exists() or tool is None:
        result.skipped["png: brick map"] = (
            "samples/brick.png or the normaltools script is not here (a source checkout has them)"
        )
        return maps
    folder = Path(tempfile.mkdtemp(prefix="normaltools-scale-brick-"))
    try:
        subprocess.run([tool, "height2normal", str(brick), str(folder / "brick_normal.png"), "-q"], check=True)
        maps["brick"] = read_image(folder / "brick_normal.png")
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return maps


def _png_contenders(folder, result):
    """Name → (pixels → PNG bytes): the package's writer, OpenImageIO's, and PyPI writers where
    installed (libdeflate, fpng, OpenCV)."""
    from normaltools.io import png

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
            with png.deflate_threads(threads):
                return b"".join(png.png_chunks(pixels, level=level))

        return run

    cores = len(os.sched_getaffinity(0))
    contenders = {}
    try:
        import OpenImageIO  # noqa: F401

        contenders.update(
            {
                BASE_PNG: oiio(4, 128),
                "OpenImageIO level 1 Paeth": oiio(1, 128),
                "OpenImageIO level 6 adaptive": oiio(6, 0),
            }
        )
    except ImportError:
        result.skipped["png: OpenImageIO"] = "OpenImageIO is not installed (pip install OpenImageIO)"
    contenders.update(
        {
            f"normaltools level 4 (default), {cores} threads": ours(4),
            "normaltools level 4, 1 thread": ours(4, 1),
            "normaltools level 1": ours(1),
            "normaltools level 2": ours(2),
            "normaltools level 9": ours(9),
        }
    )
    try:
        import deflate  # pyright: ignore[reportMissingImports] (an optional peer, in no extra)

        def libdeflate_up(level):
            def run(pixels):  # a PNG by hand: Up filter in NumPy, one libdeflate zlib stream
                height, width, channels = pixels.shape
                rows = pixels.reshape(height, width * channels)
                raw = np.empty((height, width * channels + 1), np.uint8)
                raw[:, 0] = 2
                raw[0, 1:] = rows[0]
                np.subtract(rows[1:], rows[:-1], out=raw[1:, 1:])
                header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
                return (
                    png.SIGNATURE
                    + png.chunk(b"IHDR", header)
                    + png.chunk(b"IDAT", deflate.zlib_compress(raw.tobytes(), level))
                    + png.chunk(b"IEND", b"")
                )

            return run

        contenders["libdeflate level 1, Up filter"] = libdeflate_up(1)
        contenders["libdeflate level 6, Up filter"] = libdeflate_up(6)
    except ImportError:
        result.skipped["png: libdeflate"] = "pip install deflate to measure a libdeflate-based writer"
    try:
        import fpng  # pyright: ignore[reportMissingImports] (an optional peer, in no extra)

        contenders["fpng"] = lambda pixels: bytes(fpng.from_ndarray(pixels))
    except ImportError:
        result.skipped["png: fpng"] = "pip install fpng to measure fpng"
    try:
        import cv2

        contenders["OpenCV level 4"] = lambda pixels: cv2.imencode(
            ".png", pixels[:, :, ::-1], [cv2.IMWRITE_PNG_COMPRESSION, 4]
        )[1].tobytes()
    except ImportError:
        result.skipped["png: OpenCV"] = "OpenCV is not installed"
    return contenders


#: The writer the PNG part compares against: OpenImageIO at what ``write_image`` used before.
BASE_PNG = "OpenImageIO level 4 Paeth (before)"


def png_writers(session, result):
    """The package's PNG writer against OpenImageIO's (libpng) at the settings it had as the
    default (level 4, Paeth), and against writers from PyPI where installed: time and size."""
    from normaltools import read_image

    n = int(session.options.get("size", session.pick(512, 4096)))
    folder = Path(tempfile.mkdtemp(prefix="normaltools-scale-png-"))
    figures = result.figures["png"] = {"size": n, "base": BASE_PNG, "bytes": {}}
    try:
        contenders = _png_contenders(folder, result)
        for map_name, pixels in _png_maps(n, result).items():
            sizes = {}

            def timed(key, write, pixels=pixels, sizes=sizes):
                return lambda: sizes.__setitem__(key, len(write(pixels)))

            timed_writers = {f"png {map_name}: {key}": timed(key, write) for key, write in contenders.items()}
            seconds = harness.interleaved(timed_writers, repeats=_repeats(session), step=session.tick)
            result.add_timings(seconds, work=pixels.shape[0] * pixels.shape[1] / 1e6, unit="Mpx")
            for key, write in contenders.items():  # every writer's PNG decodes to the same pixels
                (folder / "check.png").write_bytes(write(pixels))
                if not np.array_equal(read_image(folder / "check.png"), pixels):
                    raise RuntimeError(f"png {map_name}: {key} wrote a PNG that does not decode to its pixels")
            figures["bytes"][map_name] = sizes
            if BASE_PNG in contenders:
                cores = len(os.sched_getaffinity(0))
                ours = f"normaltools level 4 (default), {cores} threads"
                base = result.timings[f"png {map_name}: {BASE_PNG}"].median
                result.headline_ratio(
                    f"png {map_name}: {ours} time / {BASE_PNG}'s",
                    result.timings[f"png {map_name}: {ours}"].median / base,
                )
                result.headline_ratio(f"png {map_name}: {ours} size / {BASE_PNG}'s", sizes[ours] / sizes[BASE_PNG])
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def stream(session, result):
    """A SIZE² 16-bit heightfield, written by bands (it is never whole in memory here either),
    streamed to an 8-bit PNG from a tiled TIFF and a PNG (wrap: two decoding passes; clamp: one);
    one run each, with its CPU time, peak memory and output size."""
    from normaltools.io.bands import write_bands

    tool = normaltools_script()
    if tool is None:
        result.skipped["stream"] = "the normaltools script is not installed beside Python"
        return
    n = int(session.options["stream"])
    level = int(session.options.get("stream_png_level", 1))
    keep = session.options.get("folder")
    folder = Path(str(keep) if keep else tempfile.mkdtemp(prefix="normaltools-scale-stream-"))
    folder.mkdir(parents=True, exist_ok=True)
    try:
        rng = np.random.default_rng(5)
        band = 512

        def bands():
            for r0 in range(0, n, band):
                yield relief(min(band, n - r0), n, rng, seed_row=r0)[:, :, None]

        started = time.perf_counter()
        sources = {"png": folder / "h.png", "tif": folder / "h.tif"}
        for path in sources.values():
            if not (keep and path.exists()):  # folder= keeps them for the next run
                write_bands(path, bands(), width=n, height=n, channels=1, dtype=np.uint16)
        figures = result.figures["stream"] = {
            "size": n,
            "png_level": level,
            "inputs_written_s": time.perf_counter() - started,
            "input_bytes": {name: path.stat().st_size for name, path in sources.items()},
            "processes": {},
            "output_bytes": {},
        }
        runs = {
            "stream: TIFF → 8-bit PNG, wrap": [str(sources["tif"]), "--border", "wrap"],
            "stream: PNG → 8-bit PNG, clamp (one decoding pass)": [str(sources["png"]), "--border", "clamp"],
            "stream: PNG → 8-bit PNG, wrap (two decoding passes)": [str(sources["png"]), "--border", "wrap"],
            "stream: TIFF → 16-bit PNG, wrap": [str(sources["tif"]), "--border", "wrap", "--bits", "16"],
        }
        if session.quick:
            runs = dict(list(runs.items())[:3])
        out = folder / "n.png"
        for name, arguments in runs.items():
            contenders, usage = process_contenders(
                {
                    name: [
                        tool,
                        "height2normal",
                        arguments[0],
                        str(out),
                        *arguments[1:],
                        "--overwrite",
                        "-q",
                        "--stream",
                        "--png-level",
                        str(level),
                    ]
                }
            )
            result.add_timings(
                harness.interleaved(contenders, repeats=1, warmup=0, step=session.tick), work=n * n / 1e6, unit="Mpx"
            )
            figures["processes"].update(usage)
            figures["output_bytes"][name] = out.stat().st_size
            out.unlink()
    finally:
        if not keep:
            shutil.rmtree(folder, ignore_errors=True)
