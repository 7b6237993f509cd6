"""Block encoding and decoding, format by format: the dispatch layer under ``normaltools.blocks``.

Each function here is one format's encoder or decoder, named by a row of the texture-format
registry (``blocks.textures.TEXTURE_FORMATS``), which holds the public functions. BC5 (UNORM,
SNORM) of normals and BC4 (UNORM, SNORM) of one scalar channel run as the OpenCL kernels of
``kernels/blocks.cl`` or their NumPy reference (``normaltools.reference.blocks``, the same algorithm
step for step); BC3n and BC1 are NumPy only (comparison and legacy formats); BC7, EAC RG11 and
ASTC 4×4 go to maintained libraries (``normaltools.blocks.external``). Every format is decoded by
the project's own D3D-rule decoder (the BC family) or by the library's decoder.
"""

from __future__ import annotations

import numpy as np

from .. import runtime
from ..errors import InvalidDataError, UsageError

__all__ = [
    "QUALITIES",
    "check_scalars",
    "check_quality",
    "block_grid",
    "encode_bc5",
    "encode_bc4",
    "encode_bc3n",
    "encode_bc1",
    "encode_external",
    "decode_reference",
    "decode_external",
    "kernel_options",
    "program_variants",
]

#: Encoder qualities.
QUALITIES = {
    "fast": "range endpoints and two weighted least-squares refits; indices chosen jointly for the angle",
    "normal": "endpoints searched within ±2 codes of the range; indices chosen jointly for the angle",
    "best": "±3 codes, then one ±1 step of each endpoint on the rebuilt normal's error (BC4: ±4 codes)",
}
#: The kernel's defines per quality: RADIUS is BC5's search, SCALAR_RADIUS BC4's (which has no
#: polish step to follow it, so its best searches farther).
_KERNEL_QUALITY = {
    "fast": {"RADIUS": 0, "SCALAR_RADIUS": 0, "SECOND_REFIT": None},
    "normal": {"RADIUS": 2, "SCALAR_RADIUS": 2, "JOINT": None},
    "best": {"RADIUS": 3, "SCALAR_RADIUS": 4, "JOINT": None, "POLISH": None},
}
#: The kernel's signedness per variant: UNORM, SNORM.
_SIGNEDNESS = (False, True)


def check_scalars(values):
    """(H, W) or (H, W, 1) finite values → (H, W) float (float64 stays float64, else float32),
    contiguous; ``InvalidDataError`` otherwise."""
    values = np.asarray(values)
    if values.ndim == 3 and values.shape[2] == 1:
        values = values[:, :, 0]
    if values.ndim != 2 or 0 in values.shape:
        raise InvalidDataError(f"a one-channel texture is an (H, W) array; got shape {values.shape}")
    if not (np.issubdtype(values.dtype, np.floating) or np.issubdtype(values.dtype, np.integer)):
        raise InvalidDataError(f"texture values are numbers, not {values.dtype}")
    values = np.ascontiguousarray(values, dtype=np.float64 if values.dtype == np.float64 else np.float32)
    if not np.isfinite(values).all():
        raise InvalidDataError("the values contain NaN or infinite values")
    return values


def check_quality(quality: str) -> None:
    """Raise `UsageError` unless ``quality`` is one of `QUALITIES`."""
    if quality not in QUALITIES:
        raise UsageError(f"quality must be one of {', '.join(QUALITIES)}, not {quality!r}")


def block_grid(height: int, width: int) -> tuple[int, int]:
    """Blocks down and across for an image: ``ceil(n / 4)`` each."""
    return -(-int(height) // 4), -(-int(width) // 4)


# --- per-format encoders: (values, *, quality, backend, queue) → (BH, BW, bytes) uint8 ---------


def encode_bc5(normals, *, signed: bool, quality: str = "normal", backend=None, queue=None) -> np.ndarray:
    """BC5 UNORM (SNORM if ``signed``): the ``blocks.cl`` kernel or its NumPy reference."""
    format = "bc5s" if signed else "bc5"

    def numpy():
        from ..reference import blocks as reference

        return reference.encode_two_channel(normals, format=format, quality=quality)

    return runtime.dispatch(
        backend,
        queue,
        numpy=numpy,
        opencl=lambda queue: _opencl_encode(
            queue, "encode_bc5", normals.reshape(-1), normals.shape[:2], 16, signed, quality
        ),
    )


def encode_bc4(values, *, signed: bool, quality: str = "normal", backend=None, queue=None) -> np.ndarray:
    """BC4 UNORM (values in [0, 1]) or SNORM (``signed``, [−1, 1]) of (H, W) scalars: the kernel
    ``encode_bc4`` (BC5's per-channel encoder on one channel) or its NumPy reference."""
    values = np.ascontiguousarray(values, dtype=np.float32)

    def numpy():
        from ..reference import blocks as reference

        return reference.encode_bc4(values, signed=signed, quality=quality)

    return runtime.dispatch(
        backend,
        queue,
        numpy=numpy,
        opencl=lambda queue: _opencl_encode(
            queue, "encode_bc4", values.reshape(-1), values.shape[:2], 8, signed, quality
        ),
    )


def encode_bc3n(normals, *, quality: str = "normal", backend=None, queue=None) -> np.ndarray:
    """BC3n / DXT5nm (NumPy only: a comparison and legacy format)."""
    from ..reference import blocks as reference

    return reference.encode_two_channel(normals, format="bc3n", quality=quality)


def encode_bc1(normals, *, quality: str = "normal", backend=None, queue=None) -> np.ndarray:
    """BC1 of rgb = n·0.5 + 0.5 (NumPy only; ``quality`` does not apply)."""
    from ..reference import blocks as reference

    return reference.encode_bc1(normals)


def encode_external(normals, *, format: str, quality: str = "normal", backend=None, queue=None) -> np.ndarray:
    """BC7, EAC RG11, ASTC 4×4 through their libraries (``normaltools.blocks.external``)."""
    from . import external

    return external.encode(normals, format=format, quality=quality)


# --- per-format decoders: (blocks, *, height, width) → (height, width, C) float64 channels --------


def decode_reference(blocks, *, format: str, height: int, width: int) -> np.ndarray:
    """The BC family by the project's own D3D-rule decoder (``normaltools.reference.blocks``)."""
    from ..reference import blocks as reference

    return reference.decode_channels(blocks, format=format, height=height, width=width)


def decode_external(blocks, *, format: str, height: int, width: int) -> np.ndarray:
    """BC7, EAC RG11, ASTC 4×4 by ``texture2ddecoder``."""
    from . import external

    return external.decode(blocks, format=format, height=height, width=width)


def kernel_options(signed: bool, quality: str) -> tuple[str, ...]:
    """The build options of ``kernels/blocks.cl`` (BC5 and BC4; SNORM if ``signed``) at ``quality``."""
    defines = dict(_KERNEL_QUALITY[quality])
    if signed:
        defines["SIGNED"] = None
    return runtime.build_options(defines)


def program_variants(device) -> list[tuple[str, tuple[str, ...]]]:
    """Every program variant this module can build: signedness × qualities (one program holds
    both kernels)."""
    return [("blocks", kernel_options(signed, quality)) for signed in _SIGNEDNESS for quality in _KERNEL_QUALITY]


def _opencl_encode(queue, kernel_name, values, shape, block_bytes, signed, quality):
    height, width = shape
    rows, columns = block_grid(height, width)
    kernel = runtime.get_kernel(queue.context, "blocks", kernel_name, kernel_options(signed, quality))
    in_place = runtime.zero_copy_device(queue)  # a CPU device reads the values where they lie
    host, source = runtime.host_buffer(queue, values, access="read", in_place=in_place)
    blocks, target = runtime.host_buffer(
        queue, runtime.aligned_empty((rows * columns * block_bytes,), np.uint8), access="write", in_place=in_place
    )
    kernel(queue, (columns, rows), None, source, np.int32(height), np.int32(width), target)
    runtime.fetch_outputs(queue, [blocks], [target], in_place=in_place)
    del host  # kept alive until the kernel finished
    return blocks.reshape(rows, columns, block_bytes)
