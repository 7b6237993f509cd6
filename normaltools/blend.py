"""Blend a detail normal map into a base: RNM, UDN, Whiteout, partial derivative, linear.

The formulas are docs/conventions.md's ("Blending normal maps"); ``normaltools/reference/blend.py`` states
them in full and is the ground truth of ``kernels/blend.cl``. Inputs are decoded unit normals;
texels with z < 0 are treated as grazing (z = 0) and zero-length texels as flat, so every result
is a finite unit vector.
"""

from __future__ import annotations

import numpy as np

from . import runtime
from .choices import BLEND_METHODS  # noqa: F401 (re-exported)
from .errors import InvalidDataError, UsageError
from .fields import check_y, finite_number
from .runtime import aligned_empty, fetch_outputs, zero_copy_device
from .vectors import normal_field

__all__ = [
    "check_blend_options",
    "blend_normals",
    "kernel_options",
    "program_variants",
]


def check_blend_options(*, method="rnm", strength=1.0, tile=(1, 1), y="opengl", detail_y=None):
    """Validate blend options without data (``blend_normals`` runs the same checks).

    Parameters
    ----------
    method : str
        One of ``BLEND_METHODS``.
    strength : float
        Finite detail strength.
    tile : (float, float)
        Positive, finite repeats of the detail map along x and y.
    y : {"opengl", "directx"}
        Green convention of the base map.
    detail_y : {"opengl", "directx"}, optional
        The detail's convention when it differs from ``y``.

    Returns
    -------
    strength : float
    tile : (float, float)

    Raises
    ------
    UsageError
        An option outside its choices or range.
    """
    if method not in BLEND_METHODS:
        raise UsageError(f"method must be one of {', '.join(BLEND_METHODS)}, not {method!r}")
    strength = finite_number(strength, name="strength")
    check_y(y)
    if detail_y is not None:
        check_y(detail_y, name="detail_y")
    try:
        tile_x, tile_y = (float(t) for t in tile)
    except (TypeError, ValueError):
        raise UsageError(f"tile is two numbers (X, Y), not {tile!r}") from None
    if not (np.isfinite(tile_x) and np.isfinite(tile_y) and tile_x > 0 and tile_y > 0):
        raise UsageError(f"tile repeats must be positive and finite, not {tile!r}")
    return strength, (tile_x, tile_y)


def blend_normals(
    base,
    detail,
    *,
    method: str = "rnm",
    strength: float = 1.0,
    mask=None,
    tile=(1, 1),
    y: str = "opengl",
    detail_y: str | None = None,
    backend: str | None = None,
    queue=None,
) -> np.ndarray:
    """Blend ``detail`` into ``base``.

    Parameters
    ----------
    base : (H, W, 3) array_like
        Tangent-space normals (decoded; any length, renormalized here).
    detail : (h, w, 3) array_like
        Detail normals, any size: sampled bilinearly with wrapping, repeated ``tile`` times.
    method : str
        One of ``BLEND_METHODS``: "rnm" (default), "udn", "whiteout", "partial-derivative",
        "linear".
    strength : float
        Scales the detail's slopes (0: the base unchanged, 1: as given, 2: twice as steep).
    mask : (h', w') array_like, optional
        Grey weights in [0, 1] (integers map to [0, 1]), resampled bilinearly to the base's size,
        multiplying the strength per texel.
    tile : (float, float)
        How many times the detail repeats across the base, along x (columns) and y (rows).
    y : {"opengl", "directx"}
        Green convention of the base and of the result.
    detail_y : {"opengl", "directx"}, optional
        The detail's convention when it differs from ``y`` (its green is then flipped).
    backend : {"auto", "opencl", "numpy"}, optional
    queue : pyopencl.CommandQueue, optional

    Returns
    -------
    blended : (H, W, 3) float32
        Unit normals.

    Notes
    -----
    Every method is symmetric under flipping green on both inputs, so ``y`` matters only through
    ``detail_y``. Texels with z < 0 count as z = 0 and zero-length texels as (0, 0, 1), which keeps
    RNM's denominator ``1 + n1.z`` at least 1.
    """
    strength, tile = check_blend_options(method=method, strength=strength, tile=tile, y=y, detail_y=detail_y)
    base = normal_field(base, what="base normals")
    detail = normal_field(detail, what="detail normals")
    if mask is not None:
        mask = _mask_field(mask)
    flip = detail_y is not None and detail_y != y

    def numpy():
        from .reference import blend as reference

        return reference.blend_normals(
            base, detail, method=method, strength=strength, mask=mask, tile=tile, flip_detail_y=flip
        )

    return runtime.dispatch(
        backend,
        queue,
        numpy=numpy,
        opencl=lambda queue: _opencl_blend(
            queue, base, detail, method=method, strength=strength, mask=mask, tile=tile, flip=flip
        ),
    )


def _mask_field(mask):
    from .height import unit_heights

    mask = np.asarray(mask)
    if mask.ndim == 3 and mask.shape[2] == 1:
        mask = mask[:, :, 0]
    if mask.ndim != 2 or 0 in mask.shape:
        raise InvalidDataError(f"the mask is one grey channel (h, w); got shape {mask.shape}")
    mask = np.ascontiguousarray(unit_heights(mask))
    if not np.isfinite(mask).all():
        raise InvalidDataError("the mask contains NaN or infinite values")
    return mask


def kernel_options(method: str, *, masked: bool, aligned: bool) -> tuple[str, ...]:
    """The build options of ``kernels/blend.cl``: a method, with a mask, with the detail's texel
    centres on the base's (``aligned``: one read per sample, not four)."""
    options = {f"METHOD_{method.upper().replace('-', '_')}": None}
    if masked:
        options["HAS_MASK"] = None
    if aligned:
        options["DETAIL_ALIGNED"] = None
    return runtime.build_options(options)


def program_variants(device) -> list[tuple[str, tuple[str, ...]]]:
    """Every program variant this module can build: methods × mask × aligned detail."""
    return [
        ("blend", kernel_options(method, masked=masked, aligned=aligned))
        for method in BLEND_METHODS
        for masked in (False, True)
        for aligned in (False, True)
    ]


def _opencl_blend(queue, base, detail, *, method, strength, mask, tile, flip):
    rows, cols = base.shape[:2]
    dh, dw = detail.shape[:2]
    aligned = (
        tile[0] * dw == cols and tile[1] * dh == rows and float(tile[0]).is_integer() and float(tile[1]).is_integer()
    )
    kernel = runtime.get_kernel(
        queue.context, "blend", "blend_normals", kernel_options(method, masked=mask is not None, aligned=aligned)
    )
    # On a CPU device the host arrays are the buffers (USE_HOST_PTR); elsewhere one copy each way.
    in_place = zero_copy_device(queue)
    mask_array = mask if mask is not None else np.ones((1, 1), np.float32)
    (base, base_buffer), (detail, detail_buffer), (mask_array, mask_buffer) = (
        runtime.host_buffer(queue, x, access="read", in_place=in_place) for x in (base, detail, mask_array)
    )
    output, out_buffer = runtime.host_buffer(
        queue, aligned_empty((rows, cols, 3), np.float32), access="write", in_place=in_place
    )
    mh, mw = mask_array.shape
    kernel(
        queue,
        (cols, rows),
        None,
        base_buffer,
        np.int32(cols),
        np.int32(rows),
        detail_buffer,
        np.int32(dw),
        np.int32(dh),
        np.float32(tile[0] * dw / cols),
        np.float32(tile[1] * dh / rows),
        np.float32(-1.0 if flip else 1.0),
        mask_buffer,
        np.int32(mw),
        np.int32(mh),
        np.float32(mw / cols),
        np.float32(mh / rows),
        np.float32(strength),
        out_buffer,
    )
    fetch_outputs(queue, [output], [out_buffer], in_place=in_place)
    return output
