"""GPU block formats: angular error against bits per texel, with encode and decode throughput.

The map: heights of band-limited noise (seeded) through ``height_to_normal`` (Sobel), so it has
flat areas, slopes and creases like a baked map (``benchmarks/bench_blocks.py`` used the same).
Every block format of ``normaltools.blocks`` — BC5 (``fast`` and ``normal``; ``best`` only with
``--set blocks.best=1``: its errors, not its time, which the ``photos`` part has), BC5 SNORM, BC3n, BC1 and, where the
``[formats]`` extra is installed, BC7 and EAC RG11 (etcpak) and ASTC 4×4 (astcenc) — is encoded,
decoded by the project's D3D-rule decoder and measured as the angle to the float normals (mean,
p99, max). The texel encodings of ``normaltools.codec`` on the same map (xy 8-bit: 16 bits per
texel; rgb 8-bit: 24) are the uncompressed reference points. Peers: etcpak's and quicktex's BC5
encoders (in-process, fed the 8-bit x, y they take), NVIDIA Texture Tools' ``nvcompress -bc5
-normal -nomips`` (Debian libnvtt-bin, timed as a process: its PNG read and DDS write are included,
so its time is an upper bound of its encoder's), each when installed; our encoder fed the same
8-bit x, y (the figures); the NumPy reference of the BC5 encoder on a corner of the map; and the
cost of a full mip chain (``encode_mip_chain``) against level 0 alone.

The ``photos`` part (issue 20's maps; in the full run, ``--set blocks.photos=1`` with
``--quick``): scikit-image's brick, grass, gravel, camera, moon, astronaut's luminance and a seeded
uniform-noise field (512² each), each through ``height_to_normal`` at strength 8, sobel3, wrap,
encoded by our BC5 ``fast``, ``normal``, ``best`` and the same peers (nvcompress given the 8-bit RGB
PNG of the map), decoded by the project's decoder: mean, p99, max angle per map per encoder, with
each encode's median wall and CPU time (``photos``).

Settings: ``size`` (default 128 quick, 512 full; 4096 as docs/blocks.md measured), ``best``,
``photos`` (0 or 1; default 0 quick, 1 full), ``photo_repeats`` (timed rounds per photo map,
default 1 quick, 3 full).
"""

from __future__ import annotations

import resource
import shutil
import subprocess
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from . import harness

NAME = "blocks"
TITLE = "GPU block formats: error against bits per texel, encode/decode throughput"
IN_FULL_RUN = True

#: (label, format, quality) of the encoders measured; library formats join when installed.
ENCODERS = (
    ("bc5 fast", "bc5", "fast"),
    ("bc5 normal", "bc5", "normal"),
    ("bc5s normal", "bc5s", "normal"),
    ("bc3n fast", "bc3n", "fast"),
    ("bc3n normal", "bc3n", "normal"),
    ("bc1", "bc1", "normal"),
)
LIBRARY = (
    ("bc7 (etcpak)", "bc7", "normal"),
    ("eac-rg11 (etcpak)", "eac-rg11", "normal"),
    ("astc4x4 medium (astcenc)", "astc4x4", "normal"),
)
DEFAULT = "bc5 normal"


def test_map(size, seed=7):
    """Normals of band-limited noise heights (float32, (size, size, 3))."""
    from scipy import ndimage

    from normaltools import height_to_normal

    rng = np.random.default_rng(seed)
    heights = np.zeros((size, size))
    for sigma, weight in ((size / 64, 1.0), (size / 512, 0.25), (2.0, 0.05)):
        heights += weight * ndimage.gaussian_filter(rng.normal(size=(size, size)), max(sigma, 0.5), mode="wrap") * sigma
    heights = (heights - heights.min()) / np.ptp(heights)
    return height_to_normal(heights.astype(np.float32), strength=size / 64, backend="numpy")


def bits_per_texel(format):
    from normaltools.blocks import BLOCK_FORMATS

    return BLOCK_FORMATS[format][0] * 8 / 16


def error_chart(errors, size):
    """Mean and p99 against bits per texel. The formats at 8 bits per texel are drawn side by side
    (0.3 apart, in order of mean error, centred on 8) so that their labels can be read."""
    rows = sorted(errors.items(), key=lambda item: (item[1]["bits_per_texel"], item[1]["mean"]))
    eight = [label for label, row in rows if row["bits_per_texel"] == 8]
    x = [
        row["bits_per_texel"] + (0.3 * (eight.index(label) - (len(eight) - 1) / 2) if label in eight else 0)
        for label, row in rows
    ]
    series = [
        {
            "label": "mean",
            "group": "mean",
            "style": "markers",
            "x": x,
            "y": [row["mean"] for _, row in rows],
            "labels": [label for label, _ in rows],
        },
        {"label": "p99", "group": "p99", "style": "markers", "x": x, "y": [row["p99"] for _, row in rows]},
    ]
    return harness.curves_chart(
        "blocks_error_vs_bits",
        f"Block formats and texel encodings: angular error against bits per texel ({size}² map)",
        "bits per texel",
        "angle (°)",
        series,
        x_scale="linear",
        note="4 bits: bc1; 8: bc5, bc3n, bc7, eac, astc 4×4 and the peers, side by side around 8 in order of "
        "mean error; 16: xy 8-bit; 24: rgb 8-bit (uncompressed)",
    )


def xy8_of(normals):
    """The 8-bit x, y of a normal map, (H, W, 2) uint8: what a PNG holds and the peers read."""
    return np.rint((normals[:, :, :2] * 0.5 + 0.5) * 255).astype(np.uint8)


def peer_encoders(normals, folder, skipped, *, nvcompress_fast=False) -> dict[str, Callable[[], np.ndarray]]:
    """label → a call returning the peer's (H/4, W/4, 16) BC5 blocks of ``normals``, for each
    installed peer (``skipped`` gets why the others are not): etcpak and quicktex in-process on
    the 8-bit x, y; ``nvcompress -bc5 -normal -nomips`` (and with ``-fast``) as a process on the
    8-bit RGB PNG of ``encode_normals(normals)`` written into ``folder``, its DDS read back."""
    import normaltools as nt

    height, width = normals.shape[:2]
    xy8 = xy8_of(normals)
    rgba = np.ascontiguousarray(
        np.concatenate(
            [xy8, np.zeros((height, width, 1), np.uint8), np.full((height, width, 1), 255, np.uint8)], axis=2
        )
    )
    peers = {}
    try:
        import etcpak

        peers["etcpak compress_bc5 (peer)"] = lambda: np.frombuffer(
            etcpak.compress_bc5(rgba.tobytes(), width, height), np.uint8
        ).reshape(height // 4, width // 4, 16)
    except ImportError:
        skipped["etcpak"] = "not installed (pip install etcpak)"
    try:
        # an optional peer, in no extra: measured where installed
        from quicktex import RawTexture  # pyright: ignore[reportMissingImports, reportAttributeAccessIssue]
        from quicktex.s3tc.bc5 import BC5Encoder  # pyright: ignore[reportMissingImports, reportAttributeAccessIssue]

        encoder, raw = BC5Encoder(0, 1), RawTexture.frombytes(rgba.tobytes(), width, height)
        peers["quicktex BC5Encoder (peer)"] = lambda: np.frombuffer(encoder.encode(raw).tobytes(), np.uint8).reshape(
            height // 4, width // 4, 16
        )
    except ImportError:
        skipped["quicktex"] = "not installed (pip install quicktex)"
    if shutil.which("nvcompress"):
        png = nt.write_image(folder / "n.png", nt.encode_normals(normals))
        variants = [("nvcompress -bc5 -normal (peer, a process)", [])]
        if nvcompress_fast:
            variants.append(("nvcompress -bc5 -normal -fast (peer, a process)", ["-fast"]))
        for label, extra in variants:

            def nvcompress(extra=extra, out=folder / f"nv{len(extra)}.dds"):
                out.unlink(missing_ok=True)
                subprocess.run(
                    ["nvcompress", "-bc5", "-normal", "-nomips", *extra, str(png), str(out)],
                    check=True,
                    capture_output=True,
                )
                return nt.read_texture(out).levels[0]

            peers[label] = nvcompress
    else:
        skipped["nvcompress"] = "not installed (apt-get install libnvtt-bin)"
    return peers


#: The photo-derived maps of issue 20 (the ``photos`` part): scikit-image's samples (astronaut by
#: its Rec. 709 luminance, as ``height2normal`` reads an RGB image) and a seeded uniform-noise field.
PHOTO_MAPS = ("brick", "grass", "gravel", "camera", "moon", "astronaut", "noise")
#: The seed and size of the ``noise`` map's uniform heights in [0, 1).
PHOTO_NOISE_SEED, PHOTO_NOISE_SIZE = 20, 512
#: How every photo map becomes normals (``height2normal``'s options).
PHOTO_OPTIONS = {"strength": 8.0, "filter": "sobel3", "border": "wrap"}
#: Our encoders on the photo maps.
PHOTO_QUALITIES = ("fast", "normal", "best")


def photo_normals(name):
    """(512, 512, 3) float32 normals of one of ``PHOTO_MAPS``: its heights (the sample's 8-bit
    values, or the noise) through ``height_to_normal`` with ``PHOTO_OPTIONS`` (NumPy reference)."""
    from normaltools import height_to_normal

    if name == "noise":
        rng = np.random.default_rng(PHOTO_NOISE_SEED)
        heights = rng.uniform(size=(PHOTO_NOISE_SIZE, PHOTO_NOISE_SIZE)).astype(np.float32)
    else:
        from skimage import data

        heights = getattr(data, name)()
    return height_to_normal(heights, **PHOTO_OPTIONS, backend="numpy")


def cpu_seconds() -> float:
    """CPU time of this process (every thread, the OpenCL runtime's included) and its finished
    children (a peer run as a process)."""
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + children.ru_utime + children.ru_stime


def photos(session, result, compute) -> None:
    """The ``photos`` part: every map of ``PHOTO_MAPS`` encoded by our BC5 ``fast``, ``normal``,
    ``best`` and each installed peer, decoded by the project's decoder; figures ``photos``
    (map → encoder → mean, p99, max angle against the float normals, median wall and CPU seconds
    per encode), ``photos fast against nvcompress`` (where ``fast`` is worse in mean or p99) and
    timings ``photos MAP: ENCODER encode``. CPU seconds count the runtime's threads and, for
    nvcompress, its process."""
    import normaltools as nt
    from normaltools.vectors import angle_degrees

    repeats = int(session.options.get("photo_repeats", session.pick(1, 3)))
    folder = Path(tempfile.mkdtemp(prefix="normaltools-bench-photos-"))
    table = {}
    try:
        for name in PHOTO_MAPS:
            normals = photo_normals(name)
            height, width = normals.shape[:2]
            encoders: dict[str, Callable[[], np.ndarray]] = {
                f"bc5 {quality}": (
                    lambda quality=quality, normals=normals: nt.encode_blocks(
                        normals, format="bc5", quality=quality, **compute
                    )
                )
                for quality in PHOTO_QUALITIES
            }
            (folder / name).mkdir()
            encoders.update(peer_encoders(normals, folder / name, result.skipped))
            rows = {}
            for label, encode in encoders.items():  # also the warm-up round of the timing below
                back = nt.decode_blocks(encode(), format="bc5", height=height, width=width)
                rows[label] = harness.error_stats(angle_degrees(back, normals))
            cpu = {label: [] for label in encoders}

            def timed(encode, samples):
                def call():
                    start = cpu_seconds()
                    encode()
                    samples.append(cpu_seconds() - start)

                return call

            seconds = harness.interleaved(
                {label: timed(encode, cpu[label]) for label, encode in encoders.items()},
                repeats=repeats,
                warmup=0,
                step=session.tick,
            )
            for label in encoders:
                rows[label].update(median_s=float(np.median(seconds[label])), cpu_s=float(np.median(cpu[label])))
            result.add_timings(
                {f"photos {name}: {label} encode": samples for label, samples in seconds.items()},
                work=height * width / 1e6,
                unit="Mpx",
            )
            table[name] = rows
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    result.figures["photos"] = table
    result.figures["photos options"] = dict(PHOTO_OPTIONS, noise_seed=PHOTO_NOISE_SEED, maps=list(PHOTO_MAPS))
    nvcompress = "nvcompress -bc5 -normal (peer, a process)"
    if all(nvcompress in rows for rows in table.values()):
        result.figures["photos fast against nvcompress"] = {
            name: [stat for stat in ("mean", "p99") if rows["bc5 fast"][stat] > rows[nvcompress][stat]]
            for name, rows in table.items()
        }
    for quality in ("fast", "best"):
        result.headline_ratio(
            f"photos: bc5 {quality} / bc5 normal CPU time (median over the maps)",
            np.median([rows[f"bc5 {quality}"]["cpu_s"] / rows["bc5 normal"]["cpu_s"] for rows in table.values()]),
        )


def run(session) -> harness.Result:
    import normaltools as nt
    from normaltools.vectors import angle_degrees

    result = harness.Result(TITLE)
    queue = session.queue
    size = int(session.options.get("size", session.pick(128, 512)))
    normals = test_map(size)
    compute = {"queue": queue} if queue is not None else {"backend": "numpy"}
    encoders = list(ENCODERS)
    if session.options.get("best"):
        encoders.append(("bc5 best", "bc5", "best"))
    for label, format, quality in LIBRARY:
        try:
            nt.encode_blocks(normals[:4, :4], format=format, quality=quality)
            encoders.append((label, format, quality))
        except Exception as error:  # the [formats] extra is missing: its error names it
            result.skipped[label] = str(error).splitlines()[0]
    errors, blocks = {}, {}
    for label, format, quality in encoders:
        blocks[label] = nt.encode_blocks(normals, format=format, quality=quality, **compute)
        back = nt.decode_blocks(blocks[label], format=format, height=size, width=size)
        errors[label] = dict(
            harness.error_stats(angle_degrees(back, normals)),
            bits_per_texel=bits_per_texel(format),
            format=format,
            quality=quality,
        )
        session.tick()
    for label, encoding, bits, per_texel in (
        ("xy 8-bit (uncompressed)", "xy", 8, 16),
        ("rgb 8-bit (uncompressed)", "rgb", 8, 24),
    ):
        back = nt.decode_normals(
            nt.encode_normals(normals, encoding=encoding, bits=bits, backend="numpy"),
            encoding=encoding,
            backend="numpy",
        )
        errors[label] = dict(harness.error_stats(angle_degrees(back, normals)), bits_per_texel=per_texel)
    result.figures["error"] = errors
    result.figures["size"] = size

    # Peers take the 8-bit x, y (what a PNG holds); our encoder is fed the same for a fair error.
    folder = Path(tempfile.mkdtemp(prefix="normaltools-bench-"))
    peers = peer_encoders(normals, folder, result.skipped, nvcompress_fast=True)
    for label, encode in peers.items():
        back = nt.decode_blocks(encode(), format="bc5", height=size, width=size)
        errors[label] = dict(harness.error_stats(angle_degrees(back, normals)), bits_per_texel=8.0, format="bc5")

    # Our encoder fed the same 8-bit x, y: how much of a peer's error is its input's.
    quantized = xy8_of(normals).astype(np.float32) / 255 * 2 - 1
    quantized = np.concatenate([quantized, np.sqrt(np.maximum(0, 1 - np.sum(quantized**2, -1, keepdims=True)))], -1)
    back = nt.decode_blocks(
        nt.encode_blocks(quantized, format="bc5", quality="normal", **compute), format="bc5", height=size, width=size
    )
    result.figures["bc5 normal fed 8-bit x, y"] = harness.error_stats(angle_degrees(back, normals))

    megapixels = size * size / 1e6
    contenders: dict[str, Callable[[], object]]
    contenders = {
        f"{label} encode": (lambda f=format, q=quality: nt.encode_blocks(normals, format=f, quality=q, **compute))
        for label, format, quality in encoders
        if quality != "best"
    }
    contenders.update({f"{label} encode": run for label, run in peers.items()})
    corner = normals[:32, :32]
    contenders["bc5 fast encode, NumPy reference (32² corner)"] = lambda: nt.encode_blocks(
        corner, format="bc5", quality="fast", backend="numpy"
    )
    contenders["bc5 fast mip chain (encode_mip_chain)"] = lambda: nt.encode_mip_chain(
        normals, format="bc5", quality="fast", **compute
    )
    for label, format, _quality in encoders:
        contenders[f"{label} decode"] = lambda b=blocks[label], f=format: nt.decode_blocks(
            b, format=f, height=size, width=size
        )
    work = {name: (32 * 32 / 1e6 if "corner" in name else megapixels) for name in contenders}
    try:
        seconds = harness.interleaved(contenders, repeats=session.pick(3, 5), step=session.tick)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    result.add_timings(seconds, work=work, unit="Mpx")

    points = []
    for label, row in errors.items():
        timing = result.timings.get(f"{label} encode")
        if timing is None:
            continue
        points.append(
            {
                "label": label,
                "x": timing.per_second,
                "y": row["mean"],
                "group": row.get("format", label),
                "default": label == DEFAULT,
                "bits": row["bits_per_texel"],
            }
        )
    result.charts.append(
        harness.tradeoff_chart(
            "blocks_encode",
            f"Block formats: mean angular error against encode throughput ({size}² map)",
            "megapixels encoded per second (median)",
            "mean angle to the float normals (°)",
            points,
            note="★: bc5 normal, the default; peers fed 8-bit x, y",
        )
    )
    points = [
        {
            "label": label,
            "x": result.timings[f"{label} decode"].per_second,
            "y": errors[label]["mean"],
            "group": errors[label]["format"],
            "default": label == DEFAULT,
        }
        for label, _, _ in encoders
    ]
    result.charts.append(
        harness.tradeoff_chart(
            "blocks_decode",
            f"Block formats: mean angular error against decode throughput ({size}² map, NumPy decoder)",
            "megapixels decoded per second (median)",
            "mean angle to the float normals (°)",
            points,
        )
    )
    result.charts.append(error_chart(errors, size))
    if int(session.options.get("photos", session.pick(0, 1))):
        photos(session, result, compute)
    result.headline_ratio("bc5 normal mean error", errors["bc5 normal"]["mean"], "°")
    result.headline_ratio("bc5 normal p99 error", errors["bc5 normal"]["p99"], "°")
    result.headline_ratio(
        "bc5 fast / bc5 normal encode rate",
        result.timings["bc5 fast encode"].per_second / result.timings["bc5 normal encode"].per_second,
    )
    result.headline_ratio(
        "bc5 fast: full mip chain / level 0 alone",
        result.timings["bc5 fast mip chain (encode_mip_chain)"].median / result.timings["bc5 fast encode"].median,
    )
    if "nvcompress -bc5 -normal (peer, a process) encode" in result.timings:
        result.headline_ratio(
            "nvcompress (a process) / bc5 normal encode time",
            result.timings["nvcompress -bc5 -normal (peer, a process) encode"].median
            / result.timings["bc5 normal encode"].median,
        )
    if "etcpak compress_bc5 (peer) encode" in result.timings:
        result.headline_ratio(
            "bc5 fast / etcpak BC5 encode time",
            result.timings["bc5 fast encode"].median / result.timings["etcpak compress_bc5 (peer) encode"].median,
        )
    return result
