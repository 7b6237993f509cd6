"""Animated PNG (APNG) output: 8-bit RGB frames encoded by Pillow, published all or nothing.

OpenImageIO writes still PNGs only; Pillow's PNG plugin writes the APNG chunks (acTL, fcTL,
fdAT) with ``save_all=True``. The file is encoded in memory and written by
``chunks.write_chunks``, staged through ``publish.publication`` like every other output (the
``overwrite`` policy and transactions of ``write_image``). Frames are tagged sRGB (an ``sRGB`` chunk, perceptual intent), as the still
pictures of ``render`` and ``preview`` are.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from ..errors import UsageError
from .chunks import write_chunks
from .images import check_output_path

__all__ = [
    "encode_apng",
    "write_apng",
]


def encode_apng(frames, *, duration_ms=80, loop=0) -> bytes:
    """The bytes of an animated PNG.

    Parameters
    ----------
    frames : sequence of (H, W, 3) uint8 ndarray
        The frames, all of one size.
    duration_ms : int
        Milliseconds each frame shows.
    loop : int
        Times the animation plays (0: forever).

    Returns
    -------
    bytes
    """
    from PIL import Image, PngImagePlugin

    frames = [np.ascontiguousarray(frame) for frame in frames]
    if not frames:
        raise UsageError("an animated PNG needs at least one frame")
    shape = frames[0].shape
    for frame in frames:
        if frame.dtype != np.uint8 or frame.ndim != 3 or frame.shape[2] != 3 or frame.shape != shape:
            raise UsageError(
                f"animated PNG frames must be (H, W, 3) uint8 of one size, not {frame.dtype} {frame.shape}"
            )
    duration_ms = int(duration_ms)
    if not 1 <= duration_ms <= 65535:
        raise UsageError(f"the frame duration must lie in 1..65535 ms, not {duration_ms}")
    images = [Image.fromarray(frame, "RGB") for frame in frames]
    info = PngImagePlugin.PngInfo()
    info.add(b"sRGB", b"\x00")
    buffer = io.BytesIO()
    # default_image=False: the first frame is part of the animation; disposal and blend: each
    # frame replaces the whole canvas, so a decoder needs no state between frames.
    images[0].save(
        buffer,
        format="PNG",
        save_all=True,
        append_images=images[1:],
        duration=duration_ms,
        loop=int(loop),
        disposal=0,
        blend=0,
        pnginfo=info,
        optimize=False,
    )
    return buffer.getvalue()


def write_apng(path, frames, *, duration_ms=80, loop=0, inputs=(), overwrite=True, transaction=None) -> Path:
    """Write ``frames`` as one animated PNG at ``path``, all or nothing.

    Parameters
    ----------
    path : str or os.PathLike
    frames : sequence of (H, W, 3) uint8 ndarray
        As for ``encode_apng``.
    duration_ms : int
        As for ``encode_apng``.
    loop : int
        As for ``encode_apng``.
    inputs : sequence of paths
        As for ``write_image``.
    overwrite : bool
        As for ``write_image``.
    transaction : Transaction, optional
        As for ``write_image``.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    path = check_output_path(path, inputs=inputs)
    if path.suffix.lower() != ".png":
        raise UsageError(f"{path}: an animated PNG is written to a .png name")
    data = encode_apng(frames, duration_ms=duration_ms, loop=loop)
    return write_chunks(path, [data], inputs=inputs, overwrite=overwrite, transaction=transaction)
