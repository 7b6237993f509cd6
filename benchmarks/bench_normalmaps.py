"""Speed of the normal-map operations, OpenCL vs NumPy vs a peer, in one interleaved run.

    python benchmarks/bench_normalmaps.py               # 4096², 3 rounds
    python benchmarks/bench_normalmaps.py --size 1024 --repeat 5

Each figure is the best of ``--repeat`` rounds, the contenders of an operation run round-robin
(a burst of load on a shared machine hits them alike):
- blend (RNM): ``blend_normals`` on OpenCL and NumPy, array → array; and the peer Filament
  ``normal-blending`` (Debian ``libfilament-tools``, RNM) on 8-bit PNGs, file → file, against our
  own file → file path (read, decode, blend, encode, write). Skipped, and said so, when the peer
  is not installed.
- normal → height (wrap and reflect): the OpenCL slopes + scipy.fft path vs the numpy.fft
  reference; and the FFT choice alone: scipy.fft.rfft2 with workers vs numpy.fft.rfft2.
- curvature (σ = 1 and 2, averaged) and inspect: OpenCL vs NumPy.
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


OPERATIONS = ("blend", "peer", "height", "fft", "curvature", "inspect")


def interleaved_best(contenders, repeat):
    best = {name: float("inf") for name in contenders}
    for run in contenders.values():
        run()
    for _ in range(repeat):
        for name, run in contenders.items():
            start = time.perf_counter()
            run()
            best[name] = min(best[name], time.perf_counter() - start)
    return {name: seconds * 1e3 for name, seconds in best.items()}


def report(title, times):
    fastest = min(times.values())
    print(title)
    for name, ms in times.items():
        print(f"  {name:<34} {ms:10.1f} ms  {ms / fastest:6.2f}×")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=4096)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--only", nargs="+", choices=OPERATIONS, default=OPERATIONS,
                        help="run only these operations")
    args = parser.parse_args(argv)
    only = set(args.only)

    import scipy.fft

    from normaltools import (blend_normals, decode_normals, encode_normals, height_to_normal, inspect_normal_map,
                             normal_curvature, normal_to_height, read_image, runtime, write_image)

    n = args.size
    rng = np.random.default_rng(0)
    spectrum = np.fft.rfft2(rng.normal(size=(n, n)).astype(np.float32))
    ky, kx = np.fft.fftfreq(n)[:, None], np.fft.rfftfreq(n)[None, :]
    h = np.fft.irfft2(spectrum * np.exp(-(kx ** 2 + ky ** 2) * (n / 8) ** 2 * 40), s=(n, n)).astype(np.float32)
    h = (h - h.min()) / (h.max() - h.min())
    base = height_to_normal(h, strength=8)
    detail = height_to_normal(np.ascontiguousarray(h[::-1, ::-1]), strength=2)
    info = runtime.device_info()
    print(f"{n}×{n}, best of {args.repeat}; device {info['device']} ({info['compute_units']} units); "
          f"{os.cpu_count()} CPUs (shared machine: compare ratios, not milliseconds)")

    if "blend" in only:
        report("blend, RNM, array → array", interleaved_best({
            "opencl": lambda: blend_normals(base, detail, backend="opencl"),
            "numpy reference": lambda: blend_normals(base, detail, backend="numpy"),
        }, args.repeat))
    if "peer" in only:
        blend_peer(base, detail, args.repeat)
    if "height" in only:
        for border in ("wrap", "reflect"):
            report(f"normal → height, {border}, sobel3", interleaved_best({
                "opencl (slopes, division) + scipy.fft": lambda: normal_to_height(
                    base, border=border, filter="sobel3", backend="opencl"),
                "numpy reference (numpy.fft)": lambda: normal_to_height(
                    base, border=border, filter="sobel3", backend="numpy"),
            }, args.repeat))
    if "fft" in only:
        p = rng.normal(size=(n, n))
        report("the FFT alone: float64 rfft2 of one slope plane", interleaved_best({
            f"scipy.fft, workers={os.cpu_count()}": lambda: scipy.fft.rfft2(p, workers=os.cpu_count()),
            "scipy.fft, 1 worker": lambda: scipy.fft.rfft2(p),
            "numpy.fft": lambda: np.fft.rfft2(p),
        }, args.repeat))
    if "curvature" in only:
        report("curvature, scales (1, 2)", interleaved_best({
            "opencl": lambda: normal_curvature(base, scales=(1, 2), backend="opencl"),
            "numpy reference": lambda: normal_curvature(base, scales=(1, 2), backend="numpy"),
        }, args.repeat))
    if "inspect" in only:
        stored = encode_normals(base)
        report("inspect (8-bit rgb map)", interleaved_best({
            "opencl": lambda: inspect_normal_map(stored, backend="opencl"),
            "numpy reference": lambda: inspect_normal_map(stored, backend="numpy"),
        }, args.repeat))


def blend_peer(base, detail, repeat):
    from normaltools import blend_normals, decode_normals, encode_normals, read_image, write_image

    peer = shutil.which("normal-blending")
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        write_image(folder / "base.png", encode_normals(base))
        write_image(folder / "detail.png", encode_normals(detail))

        def ours():
            out = folder / "ours.png"
            out.unlink(missing_ok=True)
            b = decode_normals(read_image(folder / "base.png"))
            d = decode_normals(read_image(folder / "detail.png"))
            write_image(out, encode_normals(blend_normals(b, d)))

        contenders = {"normaltools file → file (OpenCL)": ours}
        if peer:
            contenders["filament normal-blending (peer)"] = lambda: subprocess.run(
                [peer, str(folder / "base.png"), str(folder / "detail.png"), str(folder / "peer.png")],
                check=True, capture_output=True)
        report("blend, RNM, 8-bit PNG file → file", interleaved_best(contenders, repeat))
        if not peer:
            print("  (peer skipped: normal-blending not installed; apt-get install libfilament-tools)")
        else:
            ours_out = decode_normals(read_image(folder / "ours.png"))
            from normaltools.inspect import srgb_to_linear
            from normaltools.vectors import angle_degrees

            # normal-blending writes 8-bit PNGs through linear → sRGB (flat 128 comes back as
            # 188; `normaltools inspect` says "encoded"): undo it before comparing
            peer_codes = read_image(folder / "peer.png")[:, :, :3]
            peer_out = decode_normals(srgb_to_linear(peer_codes.astype(np.float32) / 255))
            angle = angle_degrees(ours_out, peer_out)
            print(f"  agreement with the peer (its sRGB write undone): median {np.median(angle):.3f}°, "
                  f"max {angle.max():.3f}°")



if __name__ == "__main__":
    sys.exit(main())
