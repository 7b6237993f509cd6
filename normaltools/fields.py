"""Checks shared by the operations on normal maps (blend, normal → height, curvature, inspect),
and their decoding from a stored image. The check of the normal field itself (an ``(H, W, 3)``
array of finite real vectors, computed in float32) is ``vectors.normal_field``.
"""

from __future__ import annotations

import numpy as np

from .choices import Y_CONVENTIONS
from .errors import InvalidDataError, UsageError

__all__ = [
    "check_y",
    "finite_number",
    "normals_from_image",
]


def check_y(y: str, *, name: str = "y") -> str:
    """``y`` when it is ``"opengl"`` or ``"directx"``; raises `UsageError` naming ``name`` otherwise."""
    if y not in Y_CONVENTIONS:
        raise UsageError(f"{name} must be 'opengl' or 'directx', not {y!r}")
    return y


def finite_number(value, *, name: str) -> float:
    """``value`` as a finite float; raises `UsageError` naming ``name`` otherwise.

    Parameters
    ----------
    value : object
        Anything ``float()`` takes.
    name : str
        The option's name, for the message.

    Returns
    -------
    float
    """
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise UsageError(f"{name} must be a number, not {value!r}") from None
    if not np.isfinite(value):
        raise UsageError(f"{name} must be finite, not {value}")
    return value


def normals_from_image(image, *, encoding: str = "rgb", backend: str | None = None, queue=None) -> np.ndarray:
    """Decoded normals of a stored map as ``read_image`` returns it.

    rgb takes the first three channels (alpha is ignored); xy and oct the first two (a third
    channel, B = 0 as two-channel maps are written, is ignored).

    Parameters
    ----------
    image : (H, W, C) ndarray
        Stored texels, any dtype ``decode_normals`` takes.
    encoding : {"rgb", "xy", "oct"}
        One of ``ENCODINGS``.
    backend : {"auto", "opencl", "numpy"}, optional
    queue : pyopencl.CommandQueue, optional

    Returns
    -------
    normals : (H, W, 3) float32
    """
    from .choices import ENCODINGS
    from .codec import decode_normals

    if encoding not in ENCODINGS:
        raise UsageError(f"encoding must be one of {', '.join(ENCODINGS)}, not {encoding!r}")
    image = np.asarray(image)
    if image.ndim == 2:
        image = image[:, :, np.newaxis]
    channels = ENCODINGS[encoding][0]
    if image.ndim != 3 or image.shape[2] < channels:
        raise InvalidDataError(
            f"an {encoding} normal map has at least {channels} channels; this image has "
            f"{image.shape[2] if image.ndim == 3 else 'no'} (is it a height map?)"
        )
    stored = np.ascontiguousarray(image[:, :, :channels])
    if stored.dtype == np.float64:
        stored = stored.astype(np.float32)
    return decode_normals(stored, encoding=encoding, backend=backend, queue=queue)
