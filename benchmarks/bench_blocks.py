"""BC5 encoders on the same normal map, in one run: speed (megapixels per second) and the angle of
the rebuilt normal (mean, p99, max), plus what a full mip chain costs relative to level 0.

Run ``python benchmarks/bench_blocks.py`` (4096², every quality and every peer found; ``--size``,
``--qualities``, ``--best-size`` to shorten). Peers: NVIDIA Texture Tools 2.0.8's ``nvcompress
-bc5 -normal -nomips`` (Debian libnvtt-bin; timed as a process, so its PNG read and DDS write are
included: its time is an upper bound of its encoder's), and etcpak's and quicktex's BC5 encoders
(PyPI). Every output is decoded by the project's D3D-rule decoder and measured the same way.
The map: heights of band-limited noise (seeded) through ``height_to_normal`` (Sobel, strength 8),
so it has flat areas, slopes and creases like a baked map. normaltools times are array → blocks
(upload, kernel, download), best of ``--repeats``; peers get the same 8-bit x, y (or the 8-bit rgb
PNG nvcompress reads). On a shared machine, compare within one run only.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np


def test_map(size, seed=7):
    from scipy import ndimage

    from normaltools import height_to_normal

    rng = np.random.default_rng(seed)
    heights = np.zeros((size, size))
    for sigma, weight in ((size / 64, 1.0), (size / 512, 0.25), (2.0, 0.05)):
        heights += weight * ndimage.gaussian_filter(rng.normal(size=(size, size)), sigma, mode="wrap") * sigma
    heights = (heights - heights.min()) / np.ptp(heights)
    return height_to_normal(heights.astype(np.float32), strength=size / 64)


def angular_error(normals, decoded, chunk=512):
    from normaltools.vectors import angle_degrees

    errors = [angle_degrees(normals[r:r + chunk], decoded[r:r + chunk]).astype(np.float32)
              for r in range(0, normals.shape[0], chunk)]
    error = np.concatenate(errors).ravel()
    return float(error.mean()), float(np.percentile(error, 99)), float(error.max())


def xy8_normals(normals):
    """The normals as an 8-bit x, y texture holds them (round to nearest), z rebuilt."""
    from normaltools.reference.blocks import rebuild_z

    xy = np.rint((normals[:, :, :2] * 0.5 + 0.5) * 255) / 255 * 2 - 1
    return rebuild_z(xy).astype(np.float32)


def timed(run, repeats):
    run()
    best = np.inf
    result = None
    for _ in range(repeats):
        start = time.perf_counter()
        result = run()
        best = min(best, time.perf_counter() - start)
    return best, result


def peers(normals, folder, repeats):
    """name → (seconds, blocks) for every peer that is installed."""
    size = normals.shape[0]
    xy8 = np.rint((normals[:, :, :2] * 0.5 + 0.5) * 255).astype(np.uint8)
    rgba = np.concatenate([xy8, np.zeros((size, size, 1), np.uint8), np.full((size, size, 1), 255, np.uint8)], axis=2)
    rgba = np.ascontiguousarray(rgba)
    found = {}
    if shutil.which("nvcompress"):
        from normaltools import encode_normals, read_texture, write_image

        png = write_image(Path(folder) / "n.png", encode_normals(normals))
        for name, extra in (("nvcompress -bc5 -normal", []), ("nvcompress -bc5 -normal -fast", ["-fast"])):
            out = Path(folder) / "nv.dds"

            def run(extra=extra, out=out):
                subprocess.run(["nvcompress", "-bc5", "-normal", "-nomips", *extra, str(png), str(out)],
                               check=True, capture_output=True)
                return read_texture(out).levels[0]

            found[name] = timed(run, max(1, repeats // 2))
    try:
        import etcpak

        found["etcpak compress_bc5"] = timed(
            lambda: np.frombuffer(etcpak.compress_bc5(rgba.tobytes(), size, size), np.uint8).reshape(size // 4, size // 4, 16),
            repeats)
    except ImportError:
        pass
    try:
        from quicktex import RawTexture
        from quicktex.s3tc.bc5 import BC5Encoder

        encoder = BC5Encoder(0, 1)
        raw = RawTexture.frombytes(rgba.tobytes(), size, size)
        found["quicktex BC5Encoder"] = timed(
            lambda: np.frombuffer(encoder.encode(raw).tobytes(), np.uint8).reshape(size // 4, size // 4, 16), repeats)
    except ImportError:
        pass
    return found


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--size", type=int, default=4096)
    parser.add_argument("--best-size", type=int, default=None,
                        help="size for quality best (default --size; it takes minutes at 4096²)")
    parser.add_argument("--qualities", default="fast,normal,best")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--no-mips", action="store_true", help="skip the mip chain measurement")
    parser.add_argument("--no-peers", action="store_true", help="skip nvcompress, etcpak and quicktex")
    args = parser.parse_args(argv)

    from normaltools import decode_blocks, encode_blocks, encode_mip_chain
    from normaltools.runtime import default_queue, device_info

    queue = default_queue()
    info = device_info(queue)
    print(f"device: {info['device']} ({info['compute_units']} compute units), {info['platform']}")
    normals = test_map(args.size)
    megapixels = args.size * args.size / 1e6
    print(f"map: {args.size}² ({megapixels:.1f} MP) normals from band-limited noise heights")
    print(f"{'encoder':34s} {'MP/s':>8s} {'seconds':>8s} {'mean°':>7s} {'p99°':>7s} {'max°':>7s}")

    def report(name, seconds, blocks, normals=normals):
        h, w = normals.shape[:2]
        mean, p99, largest = angular_error(normals, decode_blocks(blocks, format="bc5", height=h, width=w))
        print(f"{name:34s} {h * w / 1e6 / seconds:8.2f} {seconds:8.2f} {mean:7.3f} {p99:7.3f} {largest:7.3f}",
              flush=True)

    with tempfile.TemporaryDirectory() as folder:
        results = {}
        for quality in args.qualities.split(","):
            sample = normals
            if quality == "best" and args.best_size and args.best_size < args.size:
                sample = normals[:args.best_size, :args.best_size]
            repeats = 1 if quality == "best" else args.repeats
            seconds, blocks = timed(lambda q=quality, s=sample: encode_blocks(s, format="bc5", quality=q, queue=queue),
                                    repeats)
            label = f"normaltools bc5 {quality}" + ("" if sample is normals else f" ({sample.shape[0]}²)")
            report(label, seconds, blocks, sample)
            results[quality] = seconds
            if sample is normals and not args.no_peers:
                # The peers read 8-bit x, y (etcpak, quicktex) or 8-bit rgb (nvcompress): the same
                # encoder fed 8-bit x, y shows how much of their error is that input's.
                quantized = xy8_normals(normals)
                seconds, blocks = timed(lambda q=quality: encode_blocks(quantized, format="bc5", quality=q,
                                                                        queue=queue), 1)
                report(f"normaltools bc5 {quality}, 8-bit x,y in", seconds, blocks)
        for name, (seconds, blocks) in ({} if args.no_peers else peers(normals, folder, args.repeats)).items():
            report(name, seconds, blocks)
    if not args.no_mips:
        quality = "fast" if "fast" in args.qualities else args.qualities.split(",")[0]
        # Interleaved: level 0 alone and the whole chain take turns, best of each.
        level0 = chain = np.inf
        for _ in range(max(2, args.repeats)):
            start = time.perf_counter()
            encode_blocks(normals, format="bc5", quality=quality, queue=queue)
            level0 = min(level0, time.perf_counter() - start)
            start = time.perf_counter()
            levels, _ = encode_mip_chain(normals, format="bc5", quality=quality, queue=queue)
            chain = min(chain, time.perf_counter() - start)
        print(f"full mip chain ({len(levels)} levels, quality {quality}): {chain:.2f} s = "
              f"{chain / level0:.2f}× level 0 alone ({level0:.2f} s), interleaved best of {max(2, args.repeats)}")


if __name__ == "__main__":
    main()
