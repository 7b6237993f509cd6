"""The project's one mip builder (docs/conventions.md, "Mipmaps of normal maps"): ``mip_chain`` of
any field — one scalar channel (heights, roughness, AO) or vectors — and ``normal_mip_chain``, its
wrapper for normal maps.

Level k + 1 comes from level k, per axis to ``max(1, n // 2)`` texels: an even axis averages texel
pairs (box over 2×2); an odd axis ``n = 2m + 1`` uses the 3-tap polyphase box whose weights
``(m − i, m, i + 1) / n`` are the areas of source texels ``2i, 2i + 1, 2i + 2`` under output texel
``i`` (its footprint ``[i·n/m, (i + 1)·n/m)``). So each level is the area average of the level
above, taken as constant over each of its texels: for power-of-two sizes exactly the mean of the
level-0 block of 2^k × 2^k texels, and in general a weighted mean of level-0 texels with
non-negative weights (the product of the per-level area matrices). ``kaiser`` is a Kaiser-windowed sinc (radius 3 output texels, β = 4) sampled at the
source texel centres and normalized to unit sum; only its taps reach past the edge, so ``border``
(wrap, clamp, reflect, mirror; docs/conventions.md's names) matters for it alone: the box footprints tile
the image exactly.

Each level holds the plain averages carried down from level 0, each channel on its own. For
normals they are *unnormalized*: callers renormalize what they store, and ``|n̄|`` is the spread of the level-0 normals under the footprint (≤ 1 for the box,
a convex combination; the Kaiser filter's negative lobes can push it slightly past 1, see
``spread_lengths``).
"""

from __future__ import annotations

import numpy as np

from . import runtime
from .borders import BORDERS, border_index, check_border
from .errors import InvalidDataError, UsageError

#: Mip filters.
MIP_FILTERS = {
    # area average: exact footprint means, lengths ≤ 1 (the spread), the default
    "box": "box over 2×2 (3-tap polyphase box on odd sizes): exact footprint averages",
    # sharper, less blur; negative lobes can make |n̄| slightly exceed 1
    "kaiser": "Kaiser-windowed sinc, radius 3 output texels, beta 4: sharper than box",
}

#: Kaiser filter: support radius in output texels and window shape.
KAISER_RADIUS = 3.0
KAISER_BETA = 4.0


def mip_level_count(height: int, width: int) -> int:
    """Levels of a full chain down to 1×1 with ``max(1, n // 2)`` per axis."""
    return int(max(height, width)).bit_length()


def mip_sizes(height: int, width: int, levels: int | np.integer | None = None) -> list[tuple[int, int]]:
    """``(height, width)`` of each level, level 0 first."""
    count = mip_level_count(height, width) if levels is None else min(levels, mip_level_count(height, width))
    sizes = [(int(height), int(width))]
    while len(sizes) < count:
        h, w = sizes[-1]
        sizes.append((max(1, h // 2), max(1, w // 2)))
    return sizes


def tap_count(n: int, *, filter: str = "box") -> int:
    """Taps per output texel of one axis of ``n`` texels (``downsample_taps``'s second axis)."""
    if n == 1:
        return 1
    if filter == "box":
        return 2 if n % 2 == 0 else 3
    return int(np.ceil(2 * (KAISER_RADIUS * (n / (n // 2))))) + 1


def downsample_taps(n: int, *, filter: str = "box", border: str = "wrap"):
    """Source indices and weights of each output texel of one axis of ``n`` texels.

    Returns
    -------
    indices : (max(1, n // 2), T) int32, in ``[0, n)`` after the border rule
    weights : (max(1, n // 2), T) float64, each row summing to 1
    """
    if n == 1:
        return np.zeros((1, 1), np.int32), np.ones((1, 1))
    m = n // 2
    i = np.arange(m)
    if filter == "box":
        if n % 2 == 0:
            indices = np.stack([2 * i, 2 * i + 1], axis=1)
            weights = np.full((m, 2), 0.5)
        else:
            indices = np.stack([2 * i, 2 * i + 1, 2 * i + 2], axis=1)
            weights = np.stack([m - i, np.full(m, m), i + 1], axis=1) / n
        return indices.astype(np.int32), weights
    scale = n / m  # source texels per output texel
    centre = (i + 0.5) * scale  # output texel centres in source coordinates
    reach = KAISER_RADIUS * scale
    first = np.floor(centre - 0.5 - reach).astype(np.int64) + 1
    taps = tap_count(n, filter=filter)
    positions = first[:, None] + np.arange(taps)[None, :]
    distance = (positions + 0.5 - centre[:, None]) / scale  # in output texels
    inside = np.abs(distance) < KAISER_RADIUS
    window = np.i0(KAISER_BETA * np.sqrt(np.clip(1 - (distance / KAISER_RADIUS) ** 2, 0, 1))) / np.i0(KAISER_BETA)
    weights = np.where(inside, np.sinc(distance) * window, 0.0)
    weights /= weights.sum(axis=1, keepdims=True)
    return border_index(positions, n, border).astype(np.int32), weights


def mip_chain(
    values,
    *,
    border: str = "wrap",
    filter: str = "box",
    levels: int | None = None,
    backend: str | None = None,
    queue=None,
) -> list[np.ndarray]:
    """The mip chain of any field of values: a scalar (H, W) or vectors (H, W, C).

    Parameters
    ----------
    values : (H, W) or (H, W, C) array_like
        Level 0 (floats or integers; computed and returned as float32).
    border : {"wrap", "clamp", "reflect", "mirror"}
        Where the taps that fall outside the image read (only the Kaiser filter's do).
    filter : {"box", "kaiser"}
    levels : int, optional
        How many levels to return (level 0 included); default down to 1×1.

    Returns
    -------
    chain : list of (H_k, W_k) or (H_k, W_k, C) float32
        ``H_{k+1} = max(1, H_k // 2)``, likewise W; each channel filtered on its own, nothing
        renormalized: the plain weighted averages of level 0.

    Notes
    -----
    Per axis, ``out[i] = Σ_t w[i, t] · in[index[i, t]]`` with the taps of ``downsample_taps``;
    the 2-D filter is the product of the row and column filters.
    """
    values = np.asarray(values)
    if values.ndim not in (2, 3) or values.shape[0] < 1 or values.shape[1] < 1 or 0 in values.shape[2:]:
        raise InvalidDataError(f"a mip chain is made of an (H, W) or (H, W, C) array; got shape {values.shape}")
    return _chain(values, border, filter, levels, backend, queue, what="the field")


def _chain(values, border, filter, levels, backend, queue, *, what):
    check_border(border)
    if filter not in MIP_FILTERS:
        raise UsageError(f"mip filter must be one of {', '.join(MIP_FILTERS)}, not {filter!r}")
    if not (np.issubdtype(values.dtype, np.floating) or np.issubdtype(values.dtype, np.integer)):
        raise InvalidDataError(f"{what} holds numbers, not {values.dtype}")
    if levels is not None and (isinstance(levels, bool) or not isinstance(levels, (int, np.integer)) or levels < 1):
        raise UsageError(f"levels must be a positive integer, not {levels!r}")
    level0 = np.ascontiguousarray(values, dtype=np.float32)
    if not np.isfinite(level0).all():
        raise InvalidDataError(f"{what} contains NaN or infinite values")
    sizes = mip_sizes(*level0.shape[:2], levels=levels)

    def numpy():
        from .reference import mips as reference

        return reference.mip_chain(level0, border=border, filter=filter, levels=len(sizes))

    return runtime.dispatch(
        backend,
        queue,
        numpy=numpy,
        opencl=lambda queue: _opencl_chain(queue, level0, sizes, border, filter) if len(sizes) > 1 else [level0],
    )


def normal_mip_chain(
    normals,
    *,
    border: str = "wrap",
    filter: str = "box",
    levels: int | None = None,
    backend: str | None = None,
    queue=None,
) -> list[np.ndarray]:
    """The mip chain of a normal map, as unnormalized float vectors (``mip_chain`` of (H, W, 3)).

    Parameters
    ----------
    normals : (H, W, 3) array_like
        Level 0: unit normals (floats; returned as float32, as given).
    border : str
        As for ``mip_chain``.
    filter : str
    levels : int, optional
    backend : {"auto", "opencl", "numpy"}, optional
    queue : pyopencl.CommandQueue, optional

    Returns
    -------
    chain : list of (H_k, W_k, 3) float32
        Level k ≥ 1 holds the averages of the level-0 vectors, not renormalized: ``|n̄| < 1``
        measures their spread. Renormalize what you store.
    """
    normals = np.asarray(normals)
    if normals.ndim != 3 or normals.shape[2] != 3 or normals.shape[0] < 1 or normals.shape[1] < 1:
        raise InvalidDataError(f"a normal map is an (H, W, 3) array; got shape {normals.shape}")
    return _chain(normals, border, filter, levels, backend, queue, what="the normal map")


def spread_lengths(level) -> np.ndarray:
    """``|n̄|`` of each texel of an unnormalized level, clipped to [0, 1] (Kaiser can overshoot)."""
    level = np.asarray(level, dtype=np.float32)
    return np.clip(np.sqrt(np.sum(level * level, axis=-1)), 0, 1)


def kernel_options(row_taps: int, column_taps: int) -> tuple[str, ...]:
    """The build options of ``kernels/mips.cl`` for the taps of the rows and of the columns."""
    return runtime.build_options({"ROW_TAPS": row_taps, "COLUMN_TAPS": column_taps})


def program_variants(device) -> list[tuple[str, tuple[str, ...]]]:
    """Every program variant this module can build: per filter, every pair of the tap counts its
    axes can have (an axis of 1 texel has one tap). An axis of n texels has ``n / (n // 2)``
    source texels per output, a value that is 2 or approaches 2 from above as odd n grows, so
    the tap counts of n up to 1024 are all there are. The channel count is a kernel argument."""
    variants = {}
    for filter in MIP_FILTERS:
        taps = sorted({tap_count(n, filter=filter) for n in range(1, 1025)})
        for row_taps in taps:
            for column_taps in taps:
                variants[kernel_options(row_taps, column_taps)] = None
    return [("mips", options) for options in variants]


def _opencl_chain(queue, level0, sizes, border, filter):
    import pyopencl.array as cl_array

    chain = [level0]
    trailing = level0.shape[2:]
    channels = int(np.prod(trailing, dtype=np.int64))
    source = cl_array.to_device(queue, level0.reshape(-1))
    for (h, w), (out_h, out_w) in zip(sizes, sizes[1:]):
        row_index, row_weight = downsample_taps(h, filter=filter, border=border)
        col_index, col_weight = downsample_taps(w, filter=filter, border=border)
        options = kernel_options(row_index.shape[1], col_index.shape[1])
        tables = [
            cl_array.to_device(queue, np.ascontiguousarray(a, dtype))
            for a, dtype in (
                (row_index, np.int32),
                (row_weight, np.float32),
                (col_index, np.int32),
                (col_weight, np.float32),
            )
        ]
        target = cl_array.empty(queue, out_h * out_w * channels, np.float32)
        kernel = runtime.get_kernel(queue.context, "mips", "downsample", options)
        kernel(
            queue,
            (out_w, out_h),
            None,
            source.data,
            np.int32(w),
            np.int32(channels),
            *[t.data for t in tables],
            target.data,
        )
        chain.append(target.get().reshape((out_h, out_w) + trailing))
        source = target
    return chain


__all__ = [
    "BORDERS",
    "MIP_FILTERS",
    "downsample_taps",
    "mip_chain",
    "mip_level_count",
    "mip_sizes",
    "normal_mip_chain",
    "spread_lengths",
    "KAISER_RADIUS",
    "KAISER_BETA",
    "tap_count",
    "kernel_options",
    "program_variants",
]
