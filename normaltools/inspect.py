"""What is this normal map? Green convention, sRGB damage, encoding, tiling and statistics, each
with a verdict, a confidence in [0, 1] and the figures behind it (docs/conventions.md, "Reading a
normal map"; the JSON schema is in docs/normalmaps.md).

- **convention**: the curl test. Read as OpenGL, ``p = −n.x/n.z``, ``q = +n.y/n.z``; with
  ``a = ∂p/∂row`` and ``b = ∂q/∂col`` (``kernels/inspect.cl``), a height-derived map has
  ``a ≈ b`` under its own reading, so ``E_gl = Σ(a − b)²`` is small for OpenGL maps and
  ``E_dx = Σ(a + b)²`` for DirectX maps. ``d = (E_dx − E_gl)/(E_dx + E_gl)`` ∈ [−1, 1] is the
  confidence; |d| < 0.5 (energy ratio below 3) or no mixed-derivative content says "unknown".
- **srgb**: three readings of the stored values — as they are, after linear → sRGB (undoing a
  decode through sRGB: flat 128 read as 0.216) and after sRGB → linear (undoing a save through
  sRGB: flat 128 stored as 188). The reading that restores unit lengths (rgb) or centres the
  two channels (xy, oct: the median slope of a height-derived map is near 0) is the verdict.
- **encoding**: three channels with B ≠ 0 are rgb (or not a normal map when no reading gives
  unit lengths); two channels (or B = 0) are xy when codes lie outside the diamond
  |x| + |y| ≤ 1 but inside the disc, oct when codes lie outside the disc, and otherwise the
  decoding whose slope field is curl-free.
- **tiling**: the wrap seam (last column against the first, last row against the first)
  compared with the neighbour differences beside it (columns 0–1 and W−2 – W−1; rows alike).
- **statistics**: length histogram, fraction with z < 0, steepest slope, bits in use.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field

import numpy as np

from . import runtime
from .choices import Y_CONVENTIONS
from .errors import InvalidDataError, UsageError

__all__ = [
    "SRGB_VERDICTS",
    "CONVENTION_THRESHOLD",
    "ENCODING_THRESHOLD",
    "SEAM_TILES",
    "SEAM_BROKEN",
    "NOT_NORMAL_LENGTH_ERROR",
    "SAMPLE_SIDE",
    "Finding",
    "NormalMapReport",
    "srgb_to_linear",
    "linear_to_srgb",
    "inspect_normal_map",
    "curl_terms",
    "curl_energies",
    "repair_normal_map",
    "energy_options",
    "program_variants",
    "FLOAT_LIMIT",
    "unit_values",
    "strided_sample",
    "srgb_scores",
]

#: The srgb verdicts → the transfer that repairs the stored values.
SRGB_VERDICTS = {
    "none": "no sRGB transfer was applied",
    "decoded": "the map was decoded through sRGB → linear (flat 128 reads 0.216); repair: linear → sRGB",
    "encoded": "the map was saved through linear → sRGB (flat 128 stored as 188); repair: sRGB → linear",
}
#: |d| below this (an energy ratio below 3) leaves the convention unknown.
CONVENTION_THRESHOLD = 0.5
#: The two-channel decodings' curl fractions must differ by this much (1 − smaller/larger) to
#: decide: 8-bit quantization adds the same curl to both, so gentle maps differ by little.
ENCODING_THRESHOLD = 0.1
#: Seam ratios below this tile, above SEAM_BROKEN do not; between, unknown. A tiling map's seam
#: is one more neighbour difference (ratio ≈ 1); a cut through a smooth field is a jump (√2 times
#: the spread of the normals over the neighbour difference: ≥ 2.2 in the sweep of the tests).
SEAM_TILES, SEAM_BROKEN = 1.5, 2.0
#: A reading whose median length error exceeds this is not a normal map.
NOT_NORMAL_LENGTH_ERROR = 0.1
#: The sRGB test reads at most this many texels per axis (strided).
SAMPLE_SIDE = 256
#: Float values beyond ± this are read as ± this: no stored normal map holds them (its codes lie
#: in [0, 1]), and the squares of larger ones (1e30) overflow float32.
FLOAT_LIMIT = 1e6


@dataclass(frozen=True)
class Finding:
    """One finding: the verdict, how sure (0 to 1), and the numbers it rests on."""

    verdict: str
    confidence: float
    figures: dict = field(default_factory=dict)


@dataclass(frozen=True)
class NormalMapReport:
    """``inspect_normal_map``'s answer, one ``Finding`` per question."""

    convention: Finding
    srgb: Finding
    encoding: Finding
    tiling: Finding
    statistics: Finding

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def to_json(self, **options) -> str:
        return json.dumps(self.to_dict(), **options)

    def summary(self) -> str:
        """A one-screen human summary."""
        lines = []
        for name in ("encoding", "convention", "srgb", "tiling", "statistics"):
            finding = getattr(self, name)
            lines.append(f"{name:<11} {finding.verdict} (confidence {finding.confidence:.2f})")
        c, s, t, st = self.convention.figures, self.srgb.figures, self.tiling.figures, self.statistics.figures
        if "energy_ratio" in c:
            lines.append(
                f"  curl energy OpenGL {c['curl_energy_opengl']:.3g}, DirectX "
                f"{c['curl_energy_directx']:.3g} (ratio {c['energy_ratio']:.3g}), "
                f"{c['texels_used']} texels used"
            )
        if "repair" in s:
            lines.append(f"  sRGB: {s['repair']}")
        if "seam_ratio_columns" in t:
            lines.append(f"  seam ratio columns {t['seam_ratio_columns']:.2f}, rows {t['seam_ratio_rows']:.2f}")
        if st:
            lines.append(
                f"  {st['width']}×{st['height']}, {st['stored']}, {st['effective_bits']} bits in use; "
                f"z < 0: {100 * st['fraction_z_negative']:.2f}%, steepest "
                f"{st['steepest_degrees']:.1f}°, median |length − 1| {st['median_length_error']:.4f}"
            )
        return "\n".join(lines)


def srgb_to_linear(c):
    """The sRGB transfer function undone: encoded values in [0, 1] to linear, as float32."""
    c = np.asarray(c, dtype=np.float32)
    return np.where(c <= 0.04045, c / 12.92, ((np.maximum(c, 0.04045) + 0.055) / 1.055) ** 2.4).astype(np.float32)


def linear_to_srgb(v):
    """The sRGB transfer function: linear values in [0, 1] to encoded, as float32."""
    v = np.asarray(v, dtype=np.float32)
    return np.where(v <= 0.0031308, v * 12.92, 1.055 * np.maximum(v, 0.0031308) ** (1 / 2.4) - 0.055).astype(np.float32)


#: srgb verdict → the function that repairs values in [0, 1].
_REPAIRS = {"none": lambda c: np.asarray(c, np.float32), "decoded": linear_to_srgb, "encoded": srgb_to_linear}


def unit_values(image):
    """An image's values as float32 in [0, 1] for unsigned integers (code / max), else as stored."""
    image = np.asarray(image)
    if image.dtype.kind == "u":
        return image.astype(np.float32) / np.float32(np.iinfo(image.dtype).max)
    return image.astype(np.float32)


def _stored_image(image):
    image = np.asarray(image)
    if image.ndim == 2:
        image = image[:, :, np.newaxis]
    if image.ndim != 3 or 0 in image.shape:
        raise InvalidDataError(f"a normal map is an (H, W, C) image; got shape {image.shape}")
    if image.dtype.name not in ("uint8", "uint16", "float16", "float32", "float64"):
        raise InvalidDataError(f"stored maps are uint8, uint16 or float, not {image.dtype}")
    if image.dtype.kind == "f" and not np.isfinite(image).all():
        raise InvalidDataError("the map contains NaN or infinite values")
    if image.dtype.kind == "f" and float(np.max(np.abs(image))) > FLOAT_LIMIT:
        image = np.clip(image, -FLOAT_LIMIT, FLOAT_LIMIT)
    return image


def _colour_channels(image):
    """(values (H, W, 2 or 3) in [0, 1]-ish, layout): layout is "grey", "two", or "three"."""
    count = image.shape[2]
    if count == 1:
        return None, "grey"
    if count == 2 or (count >= 3 and not np.any(image[:, :, 2])):
        return image[:, :, :2], "two"
    return image[:, :, :3], "three"


def _decode(values, encoding, backend, queue, stored=None):
    from .codec import decode_normals

    if stored is not None:
        values = np.ascontiguousarray(stored)
        if values.dtype.kind == "f":
            values = np.clip(values, 0, 1)
    else:
        values = np.clip(values, 0, 1).astype(np.float32)
    return decode_normals(values, encoding=encoding, renormalize=True, backend=backend, queue=queue)


def inspect_normal_map(image, *, backend: str | None = None, queue=None) -> NormalMapReport:
    """Tell what a stored normal map is.

    Parameters
    ----------
    image : (H, W) or (H, W, C) array_like
        The map as read from its file (``read_image``): uint8, uint16 or float values in [0, 1].
        Three or four channels are rgb(a); two channels, or three with B = 0, are xy or oct.
    backend : {"auto", "opencl", "numpy"}, optional
    queue : pyopencl.CommandQueue, optional

    Returns
    -------
    NormalMapReport
        ``convention`` ("opengl", "directx", "unknown"), ``srgb`` ("none", "decoded",
        "encoded"), ``encoding`` ("rgb", "xy", "oct", "xy-or-oct", "not a normal map"),
        ``tiling`` ("tiles", "does not tile", "unknown"), ``statistics`` ("normalized",
        "not normalized"); each with a confidence and its figures (docs/normalmaps.md).
    """
    image = _stored_image(image)
    return runtime.dispatch(
        backend,
        queue,
        opencl=lambda queue: _inspect(image, "opencl", queue),
        numpy=lambda: _inspect(image, "numpy", None),
    )


def _inspect(image, backend, queue) -> NormalMapReport:
    """``inspect_normal_map`` with its decodes and curl energies on ``backend``."""
    values, layout = _colour_channels(image)
    statistics = _statistics(image, values, layout)
    if layout == "grey":
        nothing = Finding("unknown", 0.0, {"reason": "one channel: a grey image, not a normal map"})
        return NormalMapReport(
            nothing,
            Finding("unknown", 0.0, {"reason": "one channel"}),
            Finding("not a normal map", 1.0, {"channels": 1}),
            nothing,
            Finding(statistics.pop("verdict"), 1.0, statistics),
        )
    assert values is not None  # only a grey image has none (returned above)
    unit = unit_values(values)
    srgb = _srgb_finding(unit, layout)
    repaired = _REPAIRS[srgb.verdict](unit)
    # without an sRGB repair the codec decodes the stored codes themselves (fewer bytes to read)
    stored = values if srgb.verdict == "none" and values.dtype.name in ("uint8", "uint16", "float32") else None
    encoding, normals = _encoding_finding(repaired, layout, srgb, backend, queue, stored=stored)
    convention = (
        _convention_finding(normals, backend, queue)
        if normals is not None
        else Finding("unknown", 0.0, {"reason": "not a normal map"})
    )
    tiling = _tiling_finding(normals if normals is not None else repaired)
    return NormalMapReport(convention, srgb, encoding, tiling, Finding(statistics.pop("verdict"), 1.0, statistics))


def strided_sample(unit):
    """Every k-th row and column of ``unit``, so at most about ``SAMPLE_SIDE``² texels."""
    rows, cols = unit.shape[:2]
    return unit[:: max(1, rows // SAMPLE_SIDE), :: max(1, cols // SAMPLE_SIDE)]


def srgb_scores(unit, layout):
    """Per sRGB reading (``SRGB_VERDICTS``' repairs): how far the strided sample's vectors are
    from unit length read that way (median |length − 1|; ``layout`` "two": x, y only)."""
    sample = strided_sample(unit).reshape(-1, unit.shape[2])
    scores = {}
    for verdict, repair in _REPAIRS.items():
        c = repair(sample) * 2 - 1
        if layout == "three":
            scores[verdict] = float(np.median(np.abs(np.linalg.norm(c, axis=1) - 1)))
        else:  # a height-derived map's median slope is near 0
            scores[verdict] = float(abs(np.median(c[:, 0])) + abs(np.median(c[:, 1])))
    return scores


def _srgb_finding(unit, layout):
    scores = srgb_scores(unit, layout)
    ranked = sorted(scores, key=scores.__getitem__)
    best, second = ranked[0], ranked[1]
    confidence = 1.0 - scores[best] / scores[second] if scores[second] > 0 else 0.0
    criterion = "median |length − 1|" if layout == "three" else "|median x| + |median y|"
    return Finding(
        best,
        float(np.clip(confidence, 0, 1)),
        {"criterion": criterion, "scores": scores, "repair": SRGB_VERDICTS[best]},
    )


def _encoding_finding(repaired, layout, srgb, backend, queue, stored=None):
    if layout == "three":
        error = srgb.figures["scores"][srgb.verdict]
        if error > NOT_NORMAL_LENGTH_ERROR:
            return Finding(
                "not a normal map",
                float(min(1.0, error / (2 * NOT_NORMAL_LENGTH_ERROR))),
                {"median_length_error": error, "limit": NOT_NORMAL_LENGTH_ERROR},
            ), None
        confidence = float(np.clip(1 - error / NOT_NORMAL_LENGTH_ERROR, 0, 1))
        normals = _decode(repaired, "rgb", backend, queue, stored)
        return Finding("rgb", confidence, {"median_length_error": error}), normals
    c = repaired * 2 - 1
    tolerance = 4.0 / 255  # two 8-bit steps per coordinate
    radius2 = c[..., 0] ** 2 + c[..., 1] ** 2
    outside_disc = float(np.mean(radius2 > (1 + tolerance) ** 2))
    outside_diamond = float(
        np.mean((np.abs(c[..., 0]) + np.abs(c[..., 1]) > 1 + tolerance) & (radius2 <= (1 + tolerance) ** 2))
    )
    figures: dict[str, object] = {"outside_disc": outside_disc, "outside_diamond_inside_disc": outside_diamond}
    if outside_disc > 1e-3:
        normals = _decode(repaired, "oct", backend, queue, stored)
        return Finding("oct", float(min(1.0, outside_disc / 1e-2)), figures), normals
    if outside_diamond > 1e-3:
        normals = _decode(repaired, "xy", backend, queue, stored)
        return Finding("xy", float(min(1.0, outside_diamond / 1e-2)), figures), normals
    decoded = {name: _decode(repaired, name, backend, queue, stored) for name in ("xy", "oct")}
    fractions = {}
    for name, normals in decoded.items():
        e_gl, e_dx, total, _ = _curl_energies(normals, backend, queue)
        fractions[name] = (
            min(e_gl, e_dx) / total if total > _MIXED_FLOOR * normals.shape[0] * normals.shape[1] else None
        )
    figures["curl_fraction"] = fractions
    if fractions["xy"] is None or fractions["oct"] is None:
        figures["reason"] = "every code is inside the diamond and the map has no mixed-derivative content"
        return Finding("xy-or-oct", 0.0, figures), decoded["xy"]
    best, worst = sorted(fractions, key=fractions.__getitem__)
    confidence = 1.0 - fractions[best] / fractions[worst] if fractions[worst] > 0 else 0.0
    if confidence < ENCODING_THRESHOLD:
        figures["reason"] = "both decodings are about as curl-free"
        return Finding("xy-or-oct", float(confidence), figures), decoded[best]
    return Finding(best, float(confidence), figures), decoded[best]


#: Mean (a² + b²) per texel below this is no mixed-derivative content.
_MIXED_FLOOR = 1e-10


def curl_terms(normals, *, backend=None, queue=None):
    """The per-texel curl terms (a, b, valid) of ``reference/inspect.py``, on either backend."""
    from .vectors import normal_field

    def numpy():
        from .reference import inspect as reference

        return reference.curl_terms(normals)

    normals = normal_field(normals)
    return runtime.dispatch(backend, queue, opencl=lambda queue: _opencl_curl_terms(queue, normals), numpy=numpy)


def curl_energies(normals, *, backend=None, queue=None):
    """Per-row sums of (a − b)², (a + b)², a² + b² and texels used: (H, 4) float64."""
    from .vectors import normal_field

    def numpy():
        from .reference import inspect as reference

        return reference.curl_energies(normals)

    normals = normal_field(normals)
    return runtime.dispatch(backend, queue, opencl=lambda queue: _opencl_curl_energies(queue, normals), numpy=numpy)


def _curl_energies(normals, backend, queue):
    e_gl, e_dx, total, used = curl_energies(normals, backend=backend, queue=queue).sum(axis=0)
    return float(e_gl), float(e_dx), float(total), int(round(used))


def _convention_finding(normals, backend, queue):
    e_gl, e_dx, total, used = _curl_energies(normals, backend, queue)
    figures = {
        "curl_energy_opengl": e_gl,
        "curl_energy_directx": e_dx,
        "texels_used": used,
        "texels_masked": int(normals.shape[0] * normals.shape[1] - used),
    }
    if used == 0 or total <= _MIXED_FLOOR * used:
        figures.update(
            energy_ratio=1.0, asymmetry=0.0, reason="no mixed-derivative content (e.g. purely axis-aligned features)"
        )
        return Finding("unknown", 0.0, figures)
    asymmetry = (e_dx - e_gl) / (e_dx + e_gl)
    ratio = max(e_gl, e_dx) / max(min(e_gl, e_dx), 1e-300)
    figures.update(energy_ratio=float(min(ratio, 1e300)), asymmetry=float(asymmetry))
    if abs(asymmetry) < CONVENTION_THRESHOLD:
        figures["reason"] = "the two curl energies differ by less than 3×"
        return Finding("unknown", float(abs(asymmetry)), figures)
    return Finding("opengl" if asymmetry > 0 else "directx", float(abs(asymmetry)), figures)


def _tiling_finding(normals):
    rows, cols = normals.shape[:2]
    figures = {}
    ratios = []
    for name, axis, n in (("columns", 1, cols), ("rows", 0, rows)):
        if n < 3:
            figures[f"seam_ratio_{name}"] = 1.0
            continue
        first = np.take(normals, 0, axis=axis)
        last = np.take(normals, n - 1, axis=axis)
        # the seam against the neighbour differences beside it, on either side
        inside_first = np.take(normals, 1, axis=axis) - first
        inside_last = last - np.take(normals, n - 2, axis=axis)
        interior = float(np.sqrt(0.5 * np.mean(np.sum(inside_first**2 + inside_last**2, axis=-1))))
        seam = float(np.sqrt(np.mean(np.sum((first - last) ** 2, axis=-1))))
        ratio = seam / interior if interior > 0 else (1.0 if seam == 0 else math.inf)
        figures[f"seam_ratio_{name}"] = float(min(ratio, 1e300))
        figures[f"seam_difference_{name}"] = seam
        figures[f"neighbour_difference_{name}"] = interior
        ratios.append(ratio)
    if not ratios:
        return Finding("unknown", 0.0, {**figures, "reason": "too small to tell"})
    worst = max(ratios)
    if worst <= SEAM_TILES:
        return Finding("tiles", float(np.clip((SEAM_BROKEN - worst) / (SEAM_BROKEN - 1), 0, 1)), figures)
    if worst >= SEAM_BROKEN:
        return Finding("does not tile", float(np.clip((worst - SEAM_TILES) / (4 * SEAM_BROKEN), 0, 1)), figures)
    return Finding("unknown", 0.0, figures)


def _effective_bits(image):
    if image.dtype == np.uint8:
        return 8
    if image.dtype == np.uint16:
        if not np.any(image % 257):
            return 8
        combined = np.bitwise_or.reduce(image.reshape(-1))
        trailing = (int(combined) & -int(combined)).bit_length() - 1 if combined else 16
        return 16 - trailing
    for bits in (8, 16):
        scaled = image.astype(np.float64) * (2**bits - 1)
        if np.all(np.abs(scaled - np.rint(scaled)) < 1e-3):
            return bits
    return 11 if image.dtype == np.float16 else 24


def _statistics(image, values, layout):
    rows, cols, channels = image.shape
    stats = {
        "width": int(cols),
        "height": int(rows),
        "channels": int(channels),
        "stored": image.dtype.name,
        "effective_bits": _effective_bits(image[:, :, : (2 if layout == "two" else 3)]),
    }
    if layout == "grey":
        stats.update(
            verdict="not normalized",
            median_length_error=1.0,
            fraction_z_negative=0.0,
            steepest_degrees=0.0,
            length_histogram={"edges": [], "counts": []},
        )
        return stats
    c = unit_values(values) * np.float32(2) - np.float32(1)
    x, y = c[..., 0], c[..., 1]
    if layout == "three":
        z = c[..., 2]
        length = np.sqrt(x * x + y * y + z * z)
    else:
        length = np.ones(c.shape[:2], np.float32)
        z = np.sqrt(np.maximum(0, 1 - x * x - y * y))
    # 40 bins of 0.05 over [0, 2] (longer vectors in the last)
    counts = np.bincount(np.minimum((length * 20).astype(np.int64), 39).ravel(), minlength=40)
    # the steepest texel has the smallest cos = z / |v|; its angle in float64
    steepest = int(np.argmin(z / np.maximum(length, np.float32(1e-12))))
    sx, sy, sz = (float(v.flat[steepest]) for v in (x, y, z))
    stats.update(
        median_length_error=float(np.median(np.abs(length - 1))),
        fraction_z_negative=float(np.count_nonzero(z < 0) / z.size),
        steepest_degrees=float(np.degrees(np.arctan2(math.hypot(sx, sy), sz))),
        length_histogram={"edges": [float(e) for e in np.linspace(0, 2, 41)], "counts": [int(k) for k in counts]},
    )
    stats["verdict"] = "normalized" if stats["median_length_error"] < 0.01 else "not normalized"
    return stats


def repair_normal_map(
    image, report: NormalMapReport, *, y: str = "opengl", bits=None, backend: str | None = None, queue=None
) -> np.ndarray:
    """The map with its findings repaired: sRGB undone, green flipped to ``y`` (when the report's
    convention is the other one), vectors renormalized; same channel layout.

    Parameters
    ----------
    image : (H, W, C) ndarray
        The stored map, as ``read_image`` returns it.
    report : NormalMapReport
        ``inspect_normal_map``'s report on ``image``.
    y : {"opengl", "directx"}
        The convention wanted.
    bits : {8, 16, "half", "float"}, optional
        Storage of the result; default the input's. Other channels such as alpha keep their unit
        value.
    backend : {"auto", "opencl", "numpy"}, optional
    queue : pyopencl.CommandQueue, optional

    Returns
    -------
    (H, W, C) ndarray

    Raises
    ------
    InvalidDataError
        The report calls the map not a normal map, or could not decide its two-channel encoding.
    """
    if y not in Y_CONVENTIONS:
        raise UsageError(f"y must be 'opengl' or 'directx', not {y!r}")
    from .codec import STORAGE, encode_normals

    image = _stored_image(image)
    encoding = report.encoding.verdict
    if encoding not in ("rgb", "xy", "oct"):
        raise InvalidDataError(f"cannot repair: the encoding is {encoding!r}")
    values, layout = _colour_channels(image)
    repaired = _REPAIRS[report.srgb.verdict](unit_values(values))
    if bits is None:
        bits = {"uint8": 8, "uint16": 16, "float16": "half"}.get(image.dtype.name, "float")
    elif bits not in STORAGE:
        raise UsageError(f"bits must be one of {', '.join(map(str, STORAGE))}, not {bits!r}")

    def recode(backend, queue):
        normals = _decode(repaired, encoding, backend, queue)
        if report.convention.verdict in Y_CONVENTIONS and report.convention.verdict != y:
            normals[..., 1] = -normals[..., 1]
        return encode_normals(normals, encoding=encoding, bits=bits, backend=backend, queue=queue)

    encoded = runtime.dispatch(
        backend, queue, opencl=lambda queue: recode("opencl", queue), numpy=lambda: recode("numpy", None)
    )
    dtype = np.dtype(STORAGE[bits][0])
    if image.dtype == dtype:
        out = image.copy()
    elif dtype.kind == "u":  # the other channels (alpha) keep their unit value
        out = np.rint(np.clip(unit_values(image), 0, 1) * np.iinfo(dtype).max).astype(dtype)
    else:
        out = unit_values(image).astype(dtype)
    out[:, :, : encoded.shape[2]] = encoded
    return out


def energy_options(device) -> tuple[str, ...]:
    """The build options of ``kernels/inspect.cl``'s curl energies on ``device`` (float64 sums
    where it has doubles); the per-texel terms take none."""
    return runtime.build_options(runtime.device_real_type(device, np.float64)[0])


def program_variants(device) -> list[tuple[str, tuple[str, ...]]]:
    """Every program variant this module can build."""
    return [("inspect", options) for options in dict.fromkeys((energy_options(device), ()))]


def _opencl_curl_energies(queue, normals):
    import pyopencl as cl

    rows, cols = normals.shape[:2]
    _, real = runtime.real_type(queue, np.float64)
    kernel = runtime.get_kernel(queue.context, "inspect", "curl_energies", energy_options(queue.device))
    mf = cl.mem_flags
    normals = runtime.aligned_host_array(queue, normals)
    source = cl.Buffer(queue.context, mf.READ_ONLY | mf.USE_HOST_PTR, hostbuf=normals)
    sums = np.empty((rows, 4), real)
    sums_buffer = cl.Buffer(queue.context, mf.WRITE_ONLY, sums.nbytes)
    kernel(queue, (rows,), None, source, np.int32(cols), np.int32(rows), sums_buffer)
    cl.enqueue_copy(queue, sums, sums_buffer)
    return sums.astype(np.float64)


def _opencl_curl_terms(queue, normals):
    import pyopencl as cl

    rows, cols = normals.shape[:2]
    kernel = runtime.get_kernel(queue.context, "inspect", "curl_terms", ())
    mf = cl.mem_flags
    source = cl.Buffer(queue.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=normals)
    a = np.empty((rows, cols), np.float32)
    b = np.empty((rows, cols), np.float32)
    valid = np.empty((rows, cols), np.uint8)
    buffers = [cl.Buffer(queue.context, mf.WRITE_ONLY, x.nbytes) for x in (a, b, valid)]
    kernel(queue, (cols, rows), None, source, np.int32(cols), np.int32(rows), *buffers)
    for host, device in zip((a, b, valid), buffers):
        cl.enqueue_copy(queue, host, device)
    return a, b, valid.astype(bool)
