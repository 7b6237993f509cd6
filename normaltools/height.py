"""Height field → tangent-space normal map.

``n = normalize(−s·∂h/∂u, −s·∂h/∂v, 1)``: u is the column, v grows upward (v = −row), and the
derivatives are in height units per texel, so in image terms ``n.x = −s·∂h/∂col`` and
``n.y = +s·∂h/∂row`` in the OpenGL convention (green up, the default); DirectX negates ``n.y``.

``strength`` has one meaning for every filter: it is the height of the full range [0, 1] measured
in texels. With strength 8, white stands 8 texel widths above black; a ramp that rises 1/8 per
texel makes a 45° slope. Every filter is normalized to unit ramp gain, so the same strength gives
the same slope whichever filter smooths it.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from . import runtime
from .borders import border_index, check_border
from .choices import BORDERS, CHANNELS, FILTERS, Y_CONVENTIONS  # noqa: F401 (re-exported)
from .errors import InvalidDataError, UsageError
from .fields import finite_number
from .height_filters import DEFAULT_FILTER, HEIGHT_FILTERS, LOCAL_FILTERS, height_filter, is_global_filter
from .runtime import aligned_empty, fetch_outputs, zero_copy_device  # noqa: F401 (tests patch zero_copy_device)

__all__ = [
    "DEFAULT_STRENGTH",
    "MAX_BAND_BYTES",
    "MAX_SLOPE",
    "MAX_HEIGHT",
    "ROWS_PER_ITEM",
    "height_from_image",
    "height_to_normal",
    "height_to_normal_map",
    "height_band_to_normal_map",
    "height_band_to_normal",
    "check_options",
    "unit_heights",
    "filter_radius",
    "column_table",
    "kernel_defines",
    "program_variants",
    "kernel_build",
    "local_size",
    "HeightOptions",
    "nodata_to_nan",
]

log = logging.getLogger("normaltools")

#: Default strength (texels of height for the full range): visible relief on typical maps.
DEFAULT_STRENGTH = 8.0

#: Largest size in bytes of one band (input + output) handed to the device; bigger images are
#: processed in bands of rows with their halo, so no buffer exceeds the device's limits.
MAX_BAND_BYTES = 512 * 2**20

#: Largest slope (strength × height step per texel) either backend accepts: its square must fit
#: float32 with room to spare, or the kernel's normalization would lose the normal.
MAX_SLOPE = 1e18

#: Largest |height| (float32's largest value): heights are computed as float32.
MAX_HEIGHT = float(np.finfo(np.float32).max)

_LUMINANCE = np.array([0.2126, 0.7152, 0.0722], dtype=np.float32)

#: Integer dtypes the kernel reads directly, and the scale that maps them to [0, 1].
_KERNEL_HEIGHT_TYPES = {"uint8": ("uchar", 1 / 255), "uint16": ("ushort", 1 / 65535), "float32": ("float", 1.0)}
_OUTPUTS = {  # (encoding bits) → (kernel define, dtype)
    "float": ("OUTPUT_FLOAT3", np.float32),
    8: ("OUTPUT_UNORM8", np.uint8),
    16: ("OUTPUT_UNORM16", np.uint16),
}
#: Output rows each work item of the height kernel computes (its ``ROWS_PER_ITEM`` define).
ROWS_PER_ITEM = 8  # 8 beat 16 and 4 in every same-run A/B on PoCL (≈ 10–15%)


@dataclass(frozen=True)
class HeightOptions:
    """The options of height → normal, checked together once (a ``UsageError`` names the first
    bad one) and passed as a whole: ``height_to_normal(h, **options.keywords())``.

    Attributes
    ----------
    strength : float
        Height of the range [0, 1] in texels (a float once checked).
    filter : str
        One of ``FILTERS`` (``height_filters.HEIGHT_FILTERS``).
    border : str
        One of ``BORDERS``.
    y : {"opengl", "directx"}
    channel : str
        One of ``CHANNELS``, for images with several channels.
    invert_height : bool
        Treat dark as high.
    replace_nonfinite : float, optional
        Replace NaN and infinite heights by this value instead of failing.
    """

    strength: float = DEFAULT_STRENGTH
    filter: str = DEFAULT_FILTER
    border: str = "wrap"
    y: str = "opengl"
    channel: str = "luminance"
    invert_height: bool = False
    replace_nonfinite: float | None = None

    def __post_init__(self):
        strength = check_options(
            strength=self.strength,
            filter=self.filter,
            border=self.border,
            y=self.y,
            channel=self.channel,
            replace_nonfinite=self.replace_nonfinite,
        )
        object.__setattr__(self, "strength", strength)
        object.__setattr__(self, "invert_height", bool(self.invert_height))

    def keywords(self) -> dict:
        """The options as the keyword arguments of ``height_to_normal`` and its relatives."""
        return {field.name: getattr(self, field.name) for field in fields(self)}


def height_from_image(image, *, channel: str = "luminance") -> np.ndarray:
    """One height channel from a 2-D array or an ``(H, W, C)`` image.

    Parameters
    ----------
    image : (H, W) or (H, W, C) array_like
        C = 1 (grey), 2 (grey, alpha), 3 (RGB) or 4 (RGBA).
    channel : str
        One of ``CHANNELS``. On grey images the colour choices all give the grey channel.

    Returns
    -------
    height : (H, W) ndarray
        A single stored channel keeps its dtype; combinations are float32 in [0, 1] for
        integer images (uint8 / 255, uint16 / 65535).
    """
    image = np.asarray(image)
    if not isinstance(channel, str) or channel not in CHANNELS:
        raise UsageError(f"channel must be one of {', '.join(CHANNELS)}, not {channel!r}")
    if image.ndim == 2:
        if channel == "a":
            raise InvalidDataError("the height has no alpha channel (it has one channel); choose another channel")
        return image
    if image.ndim != 3:
        raise InvalidDataError(f"a height field is (H, W) or (H, W, C); got an array of shape {image.shape}")
    count = image.shape[2]
    if count not in (1, 2, 3, 4):
        raise InvalidDataError(
            f"a height image has 1 to 4 channels (grey, grey + alpha, RGB, RGBA); "
            f"this one has {count} (shape {image.shape})"
        )
    color = [0] if count in (1, 2) else [0, 1, 2]
    alpha = {2: 1, 4: 3}.get(count)
    if channel == "a":
        if alpha is None:
            raise InvalidDataError(f"the image has no alpha channel ({count} channels); choose r, g, b or luminance")
        return image[:, :, alpha]
    if channel in ("r", "g", "b") or len(color) == 1:
        index = color[min("rgb".index(channel), len(color) - 1)] if channel in "rgb" else color[0]
        return image[:, :, index]
    rgb = unit_heights(image[:, :, color])
    if channel == "luminance":
        return rgb @ _LUMINANCE
    if channel == "average":
        return rgb.mean(axis=2, dtype=np.float32)
    return rgb.max(axis=2)


def height_to_normal(
    height,
    *,
    strength: float = DEFAULT_STRENGTH,
    filter: str = "sobel3",
    border: str = "wrap",
    y: str = "opengl",
    invert_height: bool = False,
    channel: str = "luminance",
    replace_nonfinite: float | None = None,
    backend: str | None = None,
    queue=None,
) -> np.ndarray:
    """Tangent-space unit normals of a height field.

    Parameters
    ----------
    height : (H, W) or (H, W, C) array_like
        Any real dtype: unsigned integers map to [0, 1] (uint8 / 255, uint16 / 65535), signed
        integers from their minimum to their maximum; floats are used as they are.
    strength : float
        Height of the range [0, 1] in texels (see the module docstring); negative flips relief.
    filter : str
        One of ``FILTERS`` (default Sobel 3×3).
    border : str
        One of ``borders.BORDERS``: wrap (tileable, default), clamp, mirror, reflect.
    y : {"opengl", "directx"}
        Green up (OpenGL, default) or down (DirectX).
    invert_height : bool
        Treat dark as high.
    channel : str
        For multi-channel images, one of ``CHANNELS``.
    replace_nonfinite : float, optional
        Replace NaN and infinite heights by this value instead of failing.
    backend : {"auto", "opencl", "numpy"}, optional
    queue : pyopencl.CommandQueue, optional

    Returns
    -------
    normals : (H, W, 3) float32
        Unit vectors (x, y, z), z > 0.

    Notes
    -----
    The spectral filter always runs in NumPy (an FFT); it needs ``border="wrap"``.
    """
    return _bake(
        height,
        bits="float",
        channels=3,
        strength=strength,
        filter=filter,
        border=border,
        y=y,
        invert_height=invert_height,
        channel=channel,
        replace_nonfinite=replace_nonfinite,
        backend=backend,
        queue=queue,
    )


def height_to_normal_map(
    height,
    *,
    encoding: str = "rgb",
    bits=8,
    alpha: bool = False,
    strength: float = DEFAULT_STRENGTH,
    filter: str = "sobel3",
    border: str = "wrap",
    y: str = "opengl",
    invert_height: bool = False,
    channel: str = "luminance",
    replace_nonfinite: float | None = None,
    out: np.ndarray | None = None,
    backend: str | None = None,
    queue=None,
) -> np.ndarray:
    """Height field → encoded normal map, ready to write: ``encode_normals(height_to_normal(...))``.

    RGB at 8 or 16 bits runs as one fused OpenCL kernel (no float image in between); other
    encodings compose the two steps. ``alpha=True`` adds an opaque alpha channel to RGB.

    Parameters
    ----------
    out : (H, W, C) ndarray, optional
        Where to put the result: C-contiguous, writeable, of exactly the shape and dtype the call
        returns (C = 2 for xy/oct, 3 or 4 for rgb; ``codec.STORAGE`` gives the dtype). On the
        CPU device of the fused path the kernel writes into it directly, so a pipeline that
        reuses its output arrays pays no allocation and no first touch (docs/scale.md).
        Anything else is refused with ``UsageError``. The result is bit-identical to a call
        without ``out``.

    Returns
    -------
    encoded : (H, W, C) ndarray
        uint8, uint16, float16 or float32 as ``bits`` says (see ``codec.encode_normals``);
        ``out`` itself when given.
    """
    from . import codec

    codec.check_encoding(encoding, bits, alpha=alpha)
    options: dict[str, Any] = dict(
        strength=strength,
        filter=filter,
        border=border,
        y=y,
        invert_height=invert_height,
        channel=channel,
        replace_nonfinite=replace_nonfinite,
    )
    if out is not None:
        _check_out(out, np.shape(height)[:2], (4 if alpha else 3) if encoding == "rgb" else 2, codec.STORAGE[bits][0])
    return _normal_map(height, encoding, bits, alpha, options, out, backend, queue)


def _normal_map(height, encoding, bits, alpha, options, out, backend, queue):
    """The encoded map of a whole image or a band (``options`` are ``_bake``'s): the fused kernel
    for rgb at 8 or 16 bits with a local filter on OpenCL, else float normals, then encoded."""

    def compute(kind, queue):
        if kind == "opencl" and encoding == "rgb" and bits in (8, 16) and not is_global_filter(options["filter"]):
            return _bake(
                height, bits=bits, channels=4 if alpha else 3, backend="opencl", queue=queue, out=out, **options
            )
        normals = _bake(height, bits="float", channels=3, backend=kind, queue=queue, **options)
        return _into(out, _encoded(normals, encoding, bits, alpha, kind, queue))

    return runtime.dispatch(
        backend, queue, opencl=lambda queue: compute("opencl", queue), numpy=lambda: compute("numpy", None)
    )


def _encoded(normals, encoding, bits, alpha, kind, queue):
    """``codec.encode_normals`` of float normals, with an opaque alpha channel when asked."""
    from . import codec

    encoded = codec.encode_normals(normals, encoding=encoding, bits=bits, backend=kind, queue=queue)
    return codec.with_opaque_alpha(encoded) if alpha else encoded


def _into(out, encoded):
    """``encoded``, or ``out`` holding it when the caller gave one."""
    if out is None:
        return encoded
    out[...] = encoded
    return out


def height_band_to_normal_map(
    band,
    *,
    halo: int,
    encoding: str = "rgb",
    bits=8,
    alpha: bool = False,
    strength: float = DEFAULT_STRENGTH,
    filter: str = "sobel3",
    border: str = "wrap",
    y: str = "opengl",
    invert_height: bool = False,
    channel: str = "luminance",
    replace_nonfinite: float | None = None,
    backend: str | None = None,
    queue=None,
) -> np.ndarray:
    """``height_to_normal_map`` of a band of rows that carries its halo: the streaming step.

    ``band`` holds the rows to convert plus ``halo`` (``filter_radius(filter)``) rows above and
    below, already gathered by the border rule from the rows of the whole image (wrap: the last
    rows above the first band). ``border`` then applies to the columns only. The result, of the
    rows without their halo, is bit-identical to those rows of the whole image's result, on
    either backend. The global spectral filter needs the whole image and is refused.
    """
    from . import codec

    codec.check_encoding(encoding, bits, alpha=alpha)
    _check_band(band, halo, filter)  # (refuses the spectral filter)
    options: dict[str, Any] = dict(
        strength=strength,
        filter=filter,
        border=border,
        y=y,
        invert_height=invert_height,
        channel=channel,
        replace_nonfinite=replace_nonfinite,
        halo=halo,
    )
    return _normal_map(band, encoding, bits, alpha, options, None, backend, queue)


def height_band_to_normal(
    band,
    *,
    halo: int,
    strength: float = DEFAULT_STRENGTH,
    filter: str = "sobel3",
    border: str = "wrap",
    y: str = "opengl",
    invert_height: bool = False,
    channel: str = "luminance",
    replace_nonfinite: float | None = None,
    backend: str | None = None,
    queue=None,
) -> np.ndarray:
    """``height_to_normal`` (float unit normals) of a band that carries its halo of rows; see
    ``height_band_to_normal_map``."""
    _check_band(band, halo, filter)
    return _bake(
        band,
        bits="float",
        channels=3,
        strength=strength,
        filter=filter,
        border=border,
        y=y,
        invert_height=invert_height,
        channel=channel,
        replace_nonfinite=replace_nonfinite,
        backend=backend,
        queue=queue,
        halo=halo,
    )


def _check_band(band, halo, filter):
    if is_global_filter(filter):
        raise UsageError(
            "the spectral filter is global (an FFT of the whole image); it cannot run by "
            "bands or chunks: choose a local filter"
        )
    if not isinstance(filter, str) or filter not in FILTERS:
        raise UsageError(f"filter must be one of {', '.join(FILTERS)}, not {filter!r}")
    if halo != filter_radius(filter):
        raise UsageError(f"a band for the {filter} filter carries {filter_radius(filter)} halo rows, not {halo}")
    if np.shape(band)[0] <= 2 * halo:
        raise InvalidDataError(f"a band of {np.shape(band)[0]} rows has no rows inside its halo of {halo}")


def _check_out(out, shape, channels, dtype) -> None:
    """Refuse an ``out=`` array the call cannot write its result into as it is."""
    if not isinstance(out, np.ndarray):
        raise UsageError(f"out must be a NumPy array, not {type(out).__name__}")
    expected = (*shape, channels)
    if out.shape != expected:
        raise UsageError(f"out has shape {out.shape}; this call writes {expected}")
    if out.dtype != np.dtype(dtype):
        raise UsageError(f"out has dtype {out.dtype}; this call writes {np.dtype(dtype)}")
    if not out.flags.c_contiguous or not out.flags.writeable:
        raise UsageError("out must be a C-contiguous, writeable array (np.empty of the shape and dtype)")


def check_options(
    *,
    strength=DEFAULT_STRENGTH,
    filter="sobel3",
    border="wrap",
    y="opengl",
    channel="luminance",
    replace_nonfinite=None,
) -> float:
    """Validate height → normal options without any data (``UsageError`` on the first bad one);
    returns the strength as a float. Batch front ends call it once before the first file."""
    if not isinstance(filter, str) or filter not in FILTERS:
        raise UsageError(f"filter must be one of {', '.join(FILTERS)}, not {filter!r}")
    check_border(border)
    if not isinstance(y, str) or y not in Y_CONVENTIONS:
        raise UsageError(f"y must be 'opengl' or 'directx', not {y!r}")
    if not isinstance(channel, str) or channel not in CHANNELS:
        raise UsageError(f"channel must be one of {', '.join(CHANNELS)}, not {channel!r}")
    if is_global_filter(filter) and border != "wrap":
        raise UsageError("the spectral filter assumes a periodic height field; use border='wrap' or another filter")
    strength = finite_number(strength, name="strength")
    if replace_nonfinite is not None:
        _replacement(replace_nonfinite)
    return strength


def _bake(
    height,
    *,
    bits,
    channels,
    strength,
    filter,
    border,
    y,
    invert_height,
    channel,
    replace_nonfinite,
    backend,
    queue,
    out=None,
    halo=0,
):
    """Float normals (``bits="float"``, either backend) or fused unorm RGB (OpenCL only)."""
    strength = check_options(
        strength=strength, filter=filter, border=border, y=y, channel=channel, replace_nonfinite=replace_nonfinite
    )
    values, scale = _kernel_values(height_from_image(height, channel=channel))
    s = -strength * scale if invert_height else strength * scale
    sx, sy = -s, (s if y == "opengl" else -s)

    checked = []  # the heights checked (and replaced) once, whichever backends run

    def checked_values():
        if not checked:
            checked.append(_checked_values(values, replace_nonfinite))
        return checked[0]

    def numpy():
        assert bits == "float", "the fused unorm path is OpenCL only"
        return _reference_normals(checked_values(), scale, strength, filter, border, y, invert_height, halo)

    def opencl(queue):
        if is_global_filter(filter):
            log.info("the spectral filter runs in NumPy (FFT)")
            return numpy()
        if replace_nonfinite is None:
            heights = values
        else:  # the program first: one that does not run fails before the heights are replaced
            kernel_build(queue, kernel_defines(filter, values.dtype.name, bits, channels))  # (and said so)
            heights = checked_values()
        result, finite = _opencl_height_to_normal(
            queue, heights, filter=filter, border=border, sx=sx, sy=sy, bits=bits, channels=channels, out=out, halo=halo
        )
        if finite:
            return result
        # A slope was NaN or beyond MAX_SLOPE: NaN heights (counted here), a slope that is too
        # steep, or float32 arithmetic that overflowed on heights or a strength the float64
        # reference holds (±3.4e38 with strength 1e-30; a flat field with strength 1e300). The
        # reference decides, so both backends accept and refuse the same inputs.
        normals = _reference_normals(
            _checked_values(heights, None), scale, strength, filter, border, y, invert_height, halo
        )
        if bits == "float":
            return normals
        return _into(out, _encoded(normals, "rgb", bits, channels == 4, "numpy", None))

    return runtime.dispatch(backend, queue, opencl=opencl, numpy=numpy)


def _reference_normals(values, scale, strength, filter, border, y, invert_height, halo=0):
    """The float64 reference's normals, or ``InvalidDataError`` where a slope exceeds MAX_SLOPE.

    ``halo`` > 0: ``values`` carries that many gathered rows above and below; the rows inside
    read only rows of the band, so the reference's own row padding never reaches them.
    """
    from .reference import height as reference

    with np.errstate(over="ignore", invalid="ignore"):  # judged below, never returned
        normals = reference.height_to_normal(
            values.astype(np.float64) * scale,
            strength=strength,
            filter=filter,
            border=border,
            y=y,
            invert_height=invert_height,
        )
    if halo:
        normals = np.ascontiguousarray(normals[halo:-halo])
    if not float(normals[..., 2].min()) >= 1 / MAX_SLOPE:  # n.z = 1/sqrt(1 + slope²); NaN too
        raise _steep(strength)
    return normals


def _steep(strength):
    return InvalidDataError(
        f"slopes exceed {MAX_SLOPE:g} (strength {strength:g} × the height step per "
        "texel); rescale the heights or lower the strength"
    )


def _kernel_values(height):
    """(values the kernel can read, scale to [0, 1]): uint8/uint16 stay, the rest become float32."""
    height = np.asarray(height)
    if height.ndim != 2:
        raise InvalidDataError(f"a height field is two-dimensional; got shape {height.shape}")
    if height.size == 0:
        raise InvalidDataError(f"the height field is empty ({height.shape[1]}x{height.shape[0]} pixels)")
    if not height.dtype.isnative:  # the kernel reads native byte order
        height = height.astype(height.dtype.newbyteorder("="))
    if height.dtype.name in ("uint8", "uint16"):
        return np.ascontiguousarray(height), _KERNEL_HEIGHT_TYPES[height.dtype.name][1]
    if height.dtype == np.float32:  # already the kernel's type: no copy (unit_heights would make one)
        return np.ascontiguousarray(height), 1.0
    if height.dtype.kind == "f" and height.dtype.itemsize > 4:
        largest = float(np.max(np.where(np.isfinite(height), np.abs(height), 0.0)))
        if largest > MAX_HEIGHT:
            beyond = np.isfinite(height) & (np.abs(height) > MAX_HEIGHT)
            raise _beyond(largest, height.size, int(np.count_nonzero(beyond)))
    return np.ascontiguousarray(unit_heights(height)), 1.0


def _checked_values(values, replace_nonfinite):
    """``values`` with non-finite heights counted (an error) or replaced, and huge ones refused."""
    if values.dtype.kind != "f":
        return values
    # min and max see every NaN and infinity (NaN propagates), in two fast passes; only a bad
    # field pays for counting.
    low, high = float(values.min()), float(values.max())
    if not (math.isfinite(low) and math.isfinite(high)):
        finite = np.isfinite(values)
        bad = int(values.size - np.count_nonzero(finite))
        if replace_nonfinite is None:
            raise InvalidDataError(
                f"{bad} of {values.size} heights are NaN or infinite; fix the input or ask to "
                "replace them (replace_nonfinite=value, --replace-nonfinite VALUE)"
            )
        values = np.where(finite, values, _replacement(replace_nonfinite))
        log.warning("replaced %d non-finite heights by %s", bad, replace_nonfinite)
        low, high = float(values.min()), float(values.max())
    return values


def _beyond(largest, size, count):
    return InvalidDataError(
        f"{count} of {size} heights are beyond float32 (up to {largest:.3g}; the computation is "
        f"float32, whose largest value is {MAX_HEIGHT:.3g}); rescale them (and raise strength instead)"
    )


def _replacement(replace_nonfinite):
    try:
        replacement = float(replace_nonfinite)
    except (TypeError, ValueError):
        raise UsageError(f"replace_nonfinite must be a number, not {replace_nonfinite!r}") from None
    if not math.isfinite(replacement):
        raise UsageError(f"replace_nonfinite must be finite, not {replace_nonfinite}")
    if abs(replacement) > MAX_HEIGHT:
        raise UsageError(
            f"replace_nonfinite {replacement:g} is beyond float32 (the heights' type, "
            f"largest value {MAX_HEIGHT:.3g}); choose a smaller value"
        )
    return np.float32(replacement)


def unit_heights(array, *, keep_float64: bool = False) -> np.ndarray:
    """The dtype policy for heights, written once: integers map to [0, 1] as float32 (unsigned
    from 0 to their maximum, uint8 / 255 and uint16 / 65535; signed from their minimum to their
    maximum); floats are used as they are, in float32 (float64 too with ``keep_float64``).

    Parameters
    ----------
    array : array_like
        Heights of any real dtype.
    keep_float64 : bool
        Keep float64 input as float64.

    Returns
    -------
    ndarray
        float32 (or float64), of ``array``'s shape.
    """
    array = np.asarray(array)
    if array.dtype.kind == "b":
        return array.astype(np.float32)
    if array.dtype.kind == "u":
        return array.astype(np.float32) / np.float32(np.iinfo(array.dtype).max)
    if array.dtype.kind == "i":
        info = np.iinfo(array.dtype)
        return ((array.astype(np.float64) - info.min) / (info.max - info.min)).astype(np.float32)
    if array.dtype.kind != "f":
        raise InvalidDataError(f"heights must be real numbers, not {array.dtype}")
    if keep_float64 and array.dtype == np.float64:
        return array
    with np.errstate(over="ignore"):  # beyond float32 is infinite, which the callers refuse as such
        return array.astype(np.float32)


def nodata_to_nan(heights, nodata) -> np.ndarray:
    """``unit_heights(heights)`` with GDAL's nodata texels NaN (non-finite heights: refused, or
    replaced by ``replace_nonfinite``). The stored values are compared with ``nodata`` before the
    scaling (an integer DEM's nodata 1000 is the stored 1000, not 1000/65535); every block of
    one image goes through here whether or not it holds a nodata texel, so all are scaled alike
    (the streaming and the tiled conversions, ``stream.py`` and ``dask.py``). Images of several
    channels are returned as they are: georeferenced rasters with nodata are single-band (H, W)
    or (H, W, 1)."""
    heights = np.asarray(heights)
    if heights.ndim != 2 and not (heights.ndim == 3 and heights.shape[2] == 1):
        return heights
    scaled = unit_heights(heights, keep_float64=True)
    missing = heights == nodata
    if np.any(missing):
        scaled = np.where(missing, scaled.dtype.type(np.nan), scaled)
    return scaled


def filter_radius(filter: str) -> int:
    """How many texels past its own a local filter reads (the halo of a band)."""
    return height_filter(filter).radius


def column_table(width: int, radius: int, border: str, vector_width: int) -> np.ndarray:
    """The kernel's column table: the column every strip position reads, −R .. W + VECTOR_WIDTH + R.

    Positions past the halo belong to lanes that are never stored and only need valid indices.
    """
    positions = np.arange(-radius, width + vector_width + radius)
    return border_index(np.minimum(positions, width - 1 + radius), width, border).astype(np.int32)


def kernel_defines(filter: str, height_type: str, bits, channels: int) -> dict:
    """The ``-D`` defines of ``kernels/height.cl`` but ``VECTOR_WIDTH``: a filter of ``FILTERS``
    (not spectral), the heights' dtype name (uint8, uint16, float32), the output (``bits``:
    "float" normals or 8/16-bit unorm) and its channels (3, or 4 for unorm RGBA)."""
    define, _ = _OUTPUTS[bits]
    return {
        **HEIGHT_FILTERS[filter].kernel_defines(),
        "HEIGHT_T": _KERNEL_HEIGHT_TYPES[height_type][0],
        define: None,
        "CHANNELS": 3 if bits == "float" else channels,
        "ROWS_PER_ITEM": ROWS_PER_ITEM,
        "MAX_SLOPE_SQUARED": f"{MAX_SLOPE**2:.9g}f",
    }


def program_variants(device) -> list[tuple[str, tuple[str, ...]]]:
    """Every program variant this module can build on ``device``: filters × height types ×
    outputs × channels × the vector widths tried there (``runtime.program_variants``)."""
    variants = {}
    for filter in LOCAL_FILTERS:  # (not spectral: NumPy's FFT)
        for height_type in _KERNEL_HEIGHT_TYPES:
            for bits in _OUTPUTS:
                for channels in (3, 4):
                    defines = kernel_defines(filter, height_type, bits, channels)
                    for options in runtime.vector_width_variants(device, defines).values():
                        variants[("height", options)] = None
    return list(variants)


def kernel_build(queue, options: dict) -> tuple[int, tuple[str, ...]]:
    """The vector width and build options of ``kernels/height.cl`` with the ``-D`` ``options``
    (all but ``VECTOR_WIDTH``) on ``queue``'s device: the widest width whose program is proven
    there (``runtime.choose_vector_width``)."""
    return runtime.choose_vector_width(queue.context, "height", options)


def local_size(global_size):
    """Work groups of up to 64 strips along a row (measured best on PoCL); any width divides."""
    return (math.gcd(global_size[0], 64), 1)


_small_buffers: dict = {}  # (context, key) → read-only device buffer of a small table, reused


def _table_buffer(context, key, make):
    """A read-only buffer of a small table (column table), built once per context and key."""
    import pyopencl as cl

    buffer = _small_buffers.get((context, key))
    if buffer is None:
        if len(_small_buffers) > 64:
            _small_buffers.clear()
        buffer = cl.Buffer(context, cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR, hostbuf=make())
        _small_buffers[(context, key)] = buffer
    return buffer


def _opencl_height_to_normal(queue, values, *, filter, border, sx, sy, bits, channels, out=None, halo=0):
    """Dispatch: tables, bands, buffers and the launch of ``kernels/height.cl``.

    ``halo`` > 0: ``values`` holds the output rows plus ``halo`` rows above and below, already
    gathered by the caller (the streaming path); the border then applies to columns only.
    Returns the output and whether every slope was finite.
    """
    import pyopencl as cl

    rows, width = values.shape
    rows -= 2 * halo
    radius = filter_radius(filter)
    assert halo in (0, radius), "a band carries exactly the filter's halo"
    _, dtype = _OUTPUTS[bits]
    out_channels = 3 if bits == "float" else channels
    output = aligned_empty((rows, width, out_channels), dtype) if out is None else out
    context = queue.context
    vector_width, build = kernel_build(queue, kernel_defines(filter, values.dtype.name, bits, channels))
    kernel = runtime.get_kernel(context, "height", "height_to_normal", build)
    in_place = zero_copy_device(queue)

    col_buffer = _table_buffer(
        context,
        ("columns", width, radius, border, vector_width),
        lambda: column_table(width, radius, border, vector_width),
    )
    mf = cl.mem_flags
    # The kernel raises this flag where a slope is not finite (NaN or infinite heights, or an
    # overflowing strength), which saves a pass over the heights on the host.
    flag = np.zeros(1, np.int32)
    flag_buffer = cl.Buffer(context, mf.READ_WRITE | mf.COPY_HOST_PTR, hostbuf=flag)

    bytes_per_row = width * (values.itemsize + output.itemsize * out_channels)
    budget = min(MAX_BAND_BYTES, queue.device.max_mem_alloc_size // 2)
    band = max(1, min(rows, budget // bytes_per_row))
    targets, output_buffers = [], []
    keep = []  # the bands' host arrays (a gathered band among them) must outlive the enqueued kernels
    for r0 in range(0, rows, band):
        r1 = min(rows, r0 + band)
        if halo:
            needed = np.arange(r0, r1 + 2 * halo)
        else:
            needed = border_index(np.arange(r0 - radius, r1 + radius), rows, border)
        lo, hi = int(needed.min()), int(needed.max()) + 1
        if hi - lo <= (r1 - r0) + 2 * radius:
            source, row_table = values[lo:hi], needed - lo  # a view: no copy
        else:  # wrap around a band edge: gather just the rows this band reads
            source, row_table = np.ascontiguousarray(values[needed]), np.arange(len(needed))
        row_buffer = cl.Buffer(context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=row_table.astype(np.int32))
        target = output[r0:r1]
        # CPU device: the arrays are the buffers (the kernel makes the first touch); a GPU: one
        # transfer each way
        source, source_buffer = runtime.host_buffer(queue, source, access="read", in_place=in_place)
        _, output_buffer = runtime.host_buffer(queue, target, access="write", in_place=in_place)
        global_size = (-(-width // vector_width), -(-(r1 - r0) // ROWS_PER_ITEM))
        with np.errstate(over="ignore"):  # a scale beyond float32 is inf: the kernel flags it
            scale_x, scale_y = np.float32(sx), np.float32(sy)
        kernel(
            queue,
            global_size,
            local_size(global_size),
            source_buffer,
            row_buffer,
            col_buffer,
            np.int32(width),
            np.int32(r1 - r0),
            scale_x,
            scale_y,
            output_buffer,
            flag_buffer,
        )
        targets.append(target)
        output_buffers.append(output_buffer)
        keep.append((source, source_buffer))
    fetch_outputs(queue, targets, output_buffers, in_place=in_place)
    cl.enqueue_copy(queue, flag, flag_buffer)  # blocking
    return output, not flag[0]
