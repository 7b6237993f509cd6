"""The normal-map operations: blend, normal → height, curvature and inspect, error against closed
forms where one is defined, throughput against the NumPy reference (and a peer for blend).

- **blend**: base and detail are the exact normals of two analytic slope fields (p₁, q₁) and
  (p₂, q₂) (sinusoids of different periods); the closed form of "detail heights added to the base"
  is normalize(−(p₁ + p₂), −(q₁ + q₂), 1), which ``partial-derivative`` computes and the other
  methods approximate. RNM has its own closed form too — the detail rotated by the rotation taking
  +z to the base (Rodrigues, float64) — given in the figures. Every method on OpenCL and NumPy,
  array → array; the peer Filament ``normal-blending`` (RNM, Debian ``libfilament-tools``) file →
  file on 8-bit PNGs against our own file → file path, when installed.
- **normal → height**: the exact normals of a band-limited sinusoid (wrap, the ideal derivative),
  of a DCT cosine field (reflect, ideal), and the Sobel normals of the same sinusoid integrated
  with the Sobel filter's own response; error: the largest height difference over the amplitude.
- **curvature**: a sphere cap of radius R, whose mean curvature is 1/R inside the cap (closed form),
  at σ = 0, 1 and (1, 3) texels; error: the largest |κ − 1/R| inside, relative to 1/R.
- **inspect**: no closed form (a verdict): OpenCL against the NumPy reference on an 8-bit map.
- the FFT choice behind normal → height: float64 ``rfft2`` of one slope plane, scipy.fft with
  workers against one worker and numpy.fft.

Settings: ``size`` (default 256 quick, 1024 full; 4096 as docs/normalmaps.md measured).
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from ..vectors import unit_or
from . import harness

NAME = "normalmaps"
TITLE = "normal-map operations: blend, normal → height, curvature, inspect"
IN_FULL_RUN = True

DEFAULT_BLEND = "rnm"


def _unit(v):
    return unit_or(v)


def blend_fields(size):
    """(base, detail, summed-heights truth, RNM truth), float32 / float64 (size, size, 3)."""
    rows, cols = np.mgrid[0:size, 0:size].astype(np.float64)
    w1, w2 = 2 * np.pi / (size / 4), 2 * np.pi / 11.0
    p1, q1 = 0.8 * np.cos(w1 * cols) * np.cos(w1 * rows), -0.8 * np.sin(w1 * cols) * np.sin(w1 * rows)
    p2, q2 = 0.5 * np.cos(w2 * cols + 1.0), 0.5 * np.cos(w2 * rows + 2.0)
    base = _unit(np.stack([-p1, -q1, np.ones_like(p1)], -1))
    detail = _unit(np.stack([-p2, -q2, np.ones_like(p2)], -1))
    summed = _unit(np.stack([-(p1 + p2), -(q1 + q2), np.ones_like(p1)], -1))
    # RNM's closed form: rotate the detail by the rotation taking +z to the base (axis z × b).
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, base)
    sine = np.linalg.norm(axis, axis=-1, keepdims=True)
    cosine = base[..., 2:3]
    k = unit_or(axis, min_length=0.0)
    rotated = (
        detail * cosine + np.cross(k, detail) * sine + k * np.sum(k * detail, axis=-1, keepdims=True) * (1 - cosine)
    )
    return base.astype(np.float32), detail.astype(np.float32), summed, rotated


def run(session) -> harness.Result:
    import normaltools as nt
    from normaltools.blend import BLEND_METHODS
    from normaltools.vectors import angle_degrees

    result = harness.Result(TITLE)
    queue = session.queue
    size = int(session.options.get("size", session.pick(256, 1024)))
    megapixels = size * size / 1e6
    kinds = (["opencl"] if queue is not None else []) + ["numpy"]

    def options(kind):
        return {"queue": queue} if kind == "opencl" else {"backend": "numpy"}

    # --- blend ------------------------------------------------------------------------------
    base, detail, summed, rotated = blend_fields(size)
    blend_errors = {}
    for method in BLEND_METHODS:
        got = nt.blend_normals(base, detail, method=method, **options(kinds[0]))
        blend_errors[method] = dict(
            harness.error_stats(angle_degrees(got, summed)),
            rnm_closed_form_max=float(angle_degrees(got, rotated).max()),
        )
    session.tick()
    result.figures["blend_angle_to_summed_heights"] = blend_errors
    contenders = {}
    for method in BLEND_METHODS:
        for kind in kinds:
            contenders[f"blend {method} {kind}"] = lambda m=method, o=options(kind): nt.blend_normals(
                base, detail, method=m, **o
            )

    # --- normal → height ----------------------------------------------------------------------
    rows, cols = np.mgrid[0:size, 0:size].astype(np.float64)
    amplitude, strength = 0.05 * size / 16, 4.0
    w = 2 * np.pi * 3 / size
    sine = amplitude * np.sin(w * cols) * np.cos(2 * w * rows)
    sine_normals = _unit(
        np.stack(
            [
                -strength * amplitude * w * np.cos(w * cols) * np.cos(2 * w * rows),
                -strength * amplitude * 2 * w * np.sin(w * cols) * np.sin(2 * w * rows),
                np.ones_like(sine),
            ],
            -1,
        )
    ).astype(np.float32)
    wc = np.pi * 5 / size
    cosine = amplitude * np.cos(wc * (cols + 0.5)) * np.cos(wc * (rows + 0.5))
    cosine_normals = _unit(
        np.stack(
            [
                -strength * -amplitude * wc * np.sin(wc * (cols + 0.5)) * np.cos(wc * (rows + 0.5)),
                strength * -amplitude * wc * np.cos(wc * (cols + 0.5)) * np.sin(wc * (rows + 0.5)),
                np.ones_like(cosine),
            ],
            -1,
        )
    ).astype(np.float32)
    sobel_normals = nt.height_to_normal(
        sine.astype(np.float32), strength=strength, filter="sobel3", border="wrap", backend="numpy"
    )
    cases = {
        "ideal, wrap": (sine_normals, None, "wrap", sine),
        "ideal, reflect": (cosine_normals, None, "reflect", cosine),
        "sobel3, wrap": (sobel_normals, "sobel3", "wrap", sine),
    }
    integrate_errors = {}
    for case, (normals, filter, border, truth) in cases.items():
        for kind in kinds:
            got = nt.normal_to_height(normals, strength=strength, filter=filter, border=border, **options(kind))
            integrate_errors[f"{case} {kind}"] = float(np.abs(got - (truth - truth.mean())).max() / amplitude)
            contenders[f"normal2height {case} {kind}"] = lambda n=normals, f=filter, b=border, o=options(kind): (
                nt.normal_to_height(n, strength=strength, filter=f, border=b, **o)
            )
    session.tick()
    result.figures["normal2height_max_error_over_amplitude"] = integrate_errors

    # --- curvature ----------------------------------------------------------------------------
    radius = size / 3
    x, v = cols - size / 2, -(rows - size / 2)
    distance = np.hypot(x, v)
    inside = distance < np.sqrt(0.8) * radius
    z = np.sqrt(np.maximum(radius * radius - x * x - v * v, 0))
    cap = np.where(inside[..., None], np.stack([x, v, z], -1) / radius, [0.0, 0.0, 1.0]).astype(np.float32)
    curvature_errors = {}
    for scales in ((0,), (1,), (1, 3)):
        interior = distance < np.sqrt(0.8) * radius - (int(4 * max(scales) + 0.5) + 2)
        for kind in kinds:
            got = nt.normal_curvature(cap, scales=scales, **options(kind))
            name = f"curvature σ={','.join(map(str, scales))} {kind}"
            curvature_errors[name] = float(np.abs(got[interior] * radius - 1).max())
            contenders[name] = lambda s=scales, o=options(kind): nt.normal_curvature(cap, scales=s, **o)
    session.tick()
    result.figures["curvature_max_relative_error"] = curvature_errors

    # --- inspect ------------------------------------------------------------------------------
    stored = nt.encode_normals(summed.astype(np.float32))
    for kind in kinds:
        contenders[f"inspect {kind}"] = lambda o=options(kind): nt.inspect_normal_map(stored, **o)

    # --- the FFT choice of normal → height: scipy.fft with workers against numpy.fft --------------
    import os

    import scipy.fft

    plane = np.random.default_rng(0).normal(size=(size, size))
    workers = os.cpu_count() or 1
    contenders[f"FFT rfft2 scipy.fft workers={workers}"] = lambda: scipy.fft.rfft2(plane, workers=workers)
    contenders["FFT rfft2 scipy.fft 1 worker"] = lambda: scipy.fft.rfft2(plane)
    contenders["FFT rfft2 numpy.fft"] = lambda: np.fft.rfft2(plane)

    # --- the blend peer, file → file ----------------------------------------------------------
    peer = shutil.which("normal-blending")
    folder = Path(tempfile.mkdtemp(prefix="normaltools-bench-"))
    try:
        nt.write_image(folder / "base.png", nt.encode_normals(base))
        nt.write_image(folder / "detail.png", nt.encode_normals(detail))

        def ours():
            out = folder / "ours.png"
            out.unlink(missing_ok=True)
            b = nt.decode_normals(nt.read_image(folder / "base.png"))
            d = nt.decode_normals(nt.read_image(folder / "detail.png"))
            nt.write_image(out, nt.encode_normals(nt.blend_normals(b, d, **options(kinds[0]))))

        contenders["blend rnm file → file (normaltools)"] = ours
        if peer:
            contenders["blend rnm file → file (Filament normal-blending, peer)"] = lambda: subprocess.run(
                [peer, str(folder / "base.png"), str(folder / "detail.png"), str(folder / "peer.png")],
                check=True,
                capture_output=True,
            )
        else:
            result.skipped["filament normal-blending"] = "not installed (apt-get install libfilament-tools)"
        seconds = harness.interleaved(contenders, repeats=session.pick(3, 5), step=session.tick)
        if peer:
            from normaltools.inspect import srgb_to_linear

            # normal-blending writes its PNG through linear → sRGB: undone before comparing
            peer_out = nt.decode_normals(
                srgb_to_linear(nt.read_image(folder / "peer.png")[:, :, :3].astype(np.float32) / 255)
            )
            ours_out = nt.decode_normals(nt.read_image(folder / "ours.png"))
            result.figures["peer_blend"] = {
                "angle_to_summed_heights": harness.error_stats(angle_degrees(peer_out, summed)),
                "ours_8bit_angle_to_summed_heights": harness.error_stats(angle_degrees(ours_out, summed)),
                "agreement_with_ours": harness.error_stats(angle_degrees(peer_out, ours_out)),
            }
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    result.add_timings(seconds, work=megapixels, unit="Mpx")

    backend = kinds[0]
    points = [
        {
            "label": f"{method} {kind}",
            "x": result.timings[f"blend {method} {kind}"].per_second,
            "y": blend_errors[method]["max"],
            "group": method,
            "default": method == DEFAULT_BLEND and kind == backend,
        }
        for method in BLEND_METHODS
        for kind in kinds
    ]
    result.charts.append(
        harness.tradeoff_chart(
            "normalmaps_blend",
            f"Blending: max angle to the summed-heights normal against throughput ({size}²)",
            "megapixels per second (median)",
            "max angle to normalize(−(p₁+p₂), −(q₁+q₂), 1) (°)",
            points,
            y_floor=1e-4,
            note="errors against the partial-derivative closed form; RNM matches its own (rotation) closed form",
        )
    )
    points = [
        {
            "label": name,
            "x": result.timings[f"normal2height {name}"].per_second,
            "y": error,
            "group": name.rsplit(" ", 1)[0],
            "default": name == f"ideal, wrap {backend}",
        }
        for name, error in integrate_errors.items()
    ]
    result.charts.append(
        harness.tradeoff_chart(
            "normalmaps_normal2height",
            f"Normal → height: height error against throughput ({size}²)",
            "megapixels per second (median)",
            "max |h − h_exact| / amplitude",
            points,
            y_floor=1e-9,
        )
    )
    points = [
        {
            "label": name.replace("curvature ", ""),
            "x": result.timings[name].per_second,
            "y": error,
            "group": name.rsplit(" ", 1)[1],
            "default": name == f"curvature σ=1 {backend}",
        }
        for name, error in curvature_errors.items()
    ]
    result.charts.append(
        harness.tradeoff_chart(
            "normalmaps_curvature",
            f"Curvature of a sphere cap (R = {radius:.0f} texels): error against throughput ({size}²)",
            "megapixels per second (median)",
            "max |κ·R − 1| inside the cap",
            points,
            y_floor=1e-7,
        )
    )
    if queue is not None:
        for what in ("blend rnm", "curvature σ=1", "inspect", "normal2height ideal, wrap"):
            result.headline_ratio(
                f"{what}: NumPy / OpenCL time",
                result.timings[f"{what} numpy"].median / result.timings[f"{what} opencl"].median,
            )
    if peer:
        result.headline_ratio(
            "blend file → file: Filament normal-blending / normaltools time",
            result.timings["blend rnm file → file (Filament normal-blending, peer)"].median
            / result.timings["blend rnm file → file (normaltools)"].median,
        )
    return result
