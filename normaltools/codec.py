"""Normals to and from their stored forms: RGB (the notes' ``n·0.5 + 0.5``), two-channel XY, and
octahedral; at 8 or 16 bits (unorm, round to nearest) or as half or float.

Encode and decode are an inverse pair: ``decode_normals(encode_normals(n))`` returns ``n`` within
the storage's quantization (bounds in the tests and the README). A decoded vector with no
direction (shorter than 0.01) becomes the flat normal (0, 0, 1) and is reported, never NaN.
"""

from __future__ import annotations

import math
from typing import Literal, overload

import numpy as np

from . import runtime
from .choices import ENCODINGS  # noqa: F401 (re-exported)
from .errors import InvalidDataError, UsageError
from .vectors import normal_field

__all__ = [
    "STORAGE",
    "STORED_FLOAT_RANGE",
    "MAX_UNIT_COMPONENT",
    "MAX_VECTORS",
    "check_encoding",
    "opaque_value",
    "with_opaque_alpha",
    "encode_normals",
    "decode_normals",
    "kernel_options",
    "program_variants",
]


#: bits → (NumPy dtype, kernel define).
STORAGE = {
    8: (np.uint8, "STORAGE_UNORM8"),
    16: (np.uint16, "STORAGE_UNORM16"),
    "half": (np.float16, "STORAGE_HALF"),
    "float": (np.float32, "STORAGE_FLOAT"),
}
#: Stored float values a decode accepts: [0, 1] with room for filtering overshoot.
STORED_FLOAT_RANGE = (-1.0, 2.0)
#: Largest |component| rgb and xy encode: unit vectors, with room for float rounding.
MAX_UNIT_COMPONENT = 1.001
#: The kernels index vectors with 32-bit ints.
MAX_VECTORS = 2**31 - 1

_STORAGE_BY_DTYPE = {np.dtype(dtype).name: bits for bits, (dtype, _) in STORAGE.items()}


def _check_count(count):
    if count > MAX_VECTORS:
        raise UsageError(
            f"{count:,} normals in one call is more than the {MAX_VECTORS:,} the kernels index; split the array"
        )


def check_encoding(encoding: str, bits, *, alpha: bool = False) -> None:
    """Raise `UsageError` unless ``encoding`` is one of `ENCODINGS` and ``bits`` a storage it has.

    Parameters
    ----------
    encoding : str
        One of ``ENCODINGS``.
    bits : {8, 16, "half", "float"}
        The storage (``STORAGE``).
    alpha : bool
        An opaque alpha channel is asked for too: only rgb has one.
    """
    if not isinstance(encoding, str) or encoding not in ENCODINGS:
        raise UsageError(f"encoding must be one of {', '.join(ENCODINGS)}, not {encoding!r}")
    try:
        known = bits in STORAGE and not isinstance(bits, bool)
    except TypeError:  # unhashable: a list or a dict
        known = False
    if not known:
        raise UsageError(f"bits must be 8, 16, 'half' or 'float', not {bits!r}")
    if alpha and encoding != "rgb":
        raise UsageError("alpha is only added to rgb encodings")


def opaque_value(dtype):
    """The alpha value of an opaque texel in this storage."""
    dtype = np.dtype(dtype)
    return np.iinfo(dtype).max if dtype.kind == "u" else dtype.type(1)


def with_opaque_alpha(encoded) -> np.ndarray:
    """Encoded rgb texels with an opaque alpha channel appended.

    Parameters
    ----------
    encoded : (H, W, 3) ndarray
        Stored texels, of any ``STORAGE`` dtype.

    Returns
    -------
    (H, W, 4) ndarray
        ``encoded``'s dtype; alpha is ``opaque_value`` of it.
    """
    opaque = np.full(encoded.shape[:2] + (1,), opaque_value(encoded.dtype), encoded.dtype)
    return np.concatenate([encoded, opaque], axis=2)


def encode_normals(normals, *, encoding: str = "rgb", bits=8, backend: str | None = None, queue=None) -> np.ndarray:
    """Store unit normals.

    Parameters
    ----------
    normals : (..., 3) array_like
        Unit vectors: rgb and xy store them as given and refuse a component beyond
        ``MAX_UNIT_COMPONENT`` (1.001) in magnitude, which is no normal; oct projects any
        non-zero finite vector (scaled by a power of two first, so huge ones do not overflow).
    encoding : {"rgb", "xy", "oct"}
    bits : {8, 16, "half", "float"}
        uint8 / uint16 unorm (round to nearest, ties to even: flat → (128, 128, 255)),
        float16 or float32 holding the range-compressed values.

    Returns
    -------
    encoded : (..., 3) for rgb, (..., 2) for xy and oct; dtype from ``bits``.
    """
    check_encoding(encoding, bits)
    normals = normal_field(normals, image=False, floats_only=False)
    _check_count(normals.size // 3)
    if encoding == "oct" and not np.abs(normals).max(axis=-1, initial=0).all():
        raise InvalidDataError("octahedral encoding needs non-zero vectors; found zero-length normals")
    if encoding != "oct" and normals.size:
        largest = float(np.abs(normals).max())
        if largest > MAX_UNIT_COMPONENT:
            raise InvalidDataError(
                f"{encoding} stores unit normals as they are, but a component is {largest:.3g} (outside "
                "[-1, 1]); normalize the normals first, or use the oct encoding, which takes any direction"
            )

    def numpy():
        from .reference import codec as reference

        return reference.encode_normals(normals, encoding=encoding, bits=bits)

    return runtime.dispatch(
        backend,
        queue,
        numpy=numpy,
        opencl=lambda queue: _opencl_encode(queue, normals, encoding, bits) if normals.size else numpy(),
    )


@overload
def decode_normals(
    encoded,
    *,
    encoding: str = ...,
    renormalize: bool = ...,
    return_invalid: Literal[False] = ...,
    backend: str | None = ...,
    queue=...,
) -> np.ndarray: ...
@overload
def decode_normals(
    encoded,
    *,
    encoding: str = ...,
    renormalize: bool = ...,
    return_invalid: Literal[True],
    backend: str | None = ...,
    queue=...,
) -> tuple[np.ndarray, np.ndarray]: ...
def decode_normals(
    encoded,
    *,
    encoding: str = "rgb",
    renormalize: bool = True,
    return_invalid: bool = False,
    backend: str | None = None,
    queue=None,
):
    """Expand stored normals back to vectors.

    Parameters
    ----------
    encoded : (..., 3) for rgb or (..., 2) for xy and oct
        uint8 or uint16 (unorm) or float16 / float32 (range-compressed values); the dtype says
        which.
    renormalize : bool
        Rescale rgb and xy vectors to unit length (octahedral decodes are always unit).
    return_invalid : bool
        Also return the mask of texels that had no direction.

    Returns
    -------
    normals : (..., 3) float32
    invalid : (...) bool, only with ``return_invalid``
        True where the stored vector was shorter than 0.01; those normals are (0, 0, 1).
    """
    if not isinstance(encoding, str) or encoding not in ENCODINGS:
        raise UsageError(f"encoding must be one of {', '.join(ENCODINGS)}, not {encoding!r}")
    encoded = np.asarray(encoded)
    channels = ENCODINGS[encoding][0]
    if encoded.ndim < 1 or encoded.shape[-1] != channels:
        raise InvalidDataError(f"{encoding} normals have {channels} channels; got shape {encoded.shape}")
    bits = _STORAGE_BY_DTYPE.get(encoded.dtype.name)
    if bits is None:
        raise InvalidDataError(f"stored normals are uint8, uint16, float16 or float32, not {encoded.dtype}")
    if not encoded.dtype.isnative:  # the kernel reads native byte order
        encoded = encoded.astype(encoded.dtype.newbyteorder("="))
    if encoded.dtype.kind == "f" and encoded.size:
        low, high = float(encoded.min()), float(encoded.max())
        if not (math.isfinite(low) and math.isfinite(high)):
            raise InvalidDataError("stored normals contain NaN or infinite values")
        if low < STORED_FLOAT_RANGE[0] or high > STORED_FLOAT_RANGE[1]:
            raise InvalidDataError(
                f"stored normals range from {low:.3g} to {high:.3g}; range-compressed normals lie in "
                f"[0, 1] (values outside {list(STORED_FLOAT_RANGE)} are not normals)"
            )
    _check_count(encoded.size // channels)

    def numpy():
        from .reference import codec as reference

        return reference.decode_normals(encoded, encoding=encoding, renormalize=renormalize)

    normals, invalid = runtime.dispatch(
        backend,
        queue,
        numpy=numpy,
        opencl=lambda queue: (
            _opencl_decode(queue, np.ascontiguousarray(encoded), encoding, bits, renormalize)
            if encoded.size
            else numpy()
        ),
    )
    return (normals, invalid) if return_invalid else normals


def kernel_options(encoding: str, bits) -> tuple[str, ...]:
    """The build options of ``kernels/codec.cl`` for an encoding and a storage (``STORAGE``)."""
    return runtime.build_options({f"ENCODING_{encoding.upper()}": None, STORAGE[bits][1]: None})


def program_variants(device) -> list[tuple[str, tuple[str, ...]]]:
    """Every program variant this module can build: encodings × storages."""
    return [("codec", kernel_options(encoding, bits)) for encoding in ENCODINGS for bits in STORAGE]


def _kernel(queue, encoding, bits, name):
    return runtime.get_kernel(queue.context, "codec", name, kernel_options(encoding, bits))


def _opencl_encode(queue, normals, encoding, bits):
    import pyopencl.array as cl_array

    count = normals.size // 3
    dtype = STORAGE[bits][0]
    shape = normals.shape[:-1] + (ENCODINGS[encoding][0],)
    source = cl_array.to_device(queue, normals.reshape(-1))
    target = cl_array.empty(queue, int(np.prod(shape)), dtype)
    _kernel(queue, encoding, bits, "encode_normals")(queue, (count,), None, source.data, np.int32(count), target.data)
    return target.get().reshape(shape)


def _opencl_decode(queue, encoded, encoding, bits, renormalize):
    count = encoded.size // ENCODINGS[encoding][0]
    in_place = runtime.zero_copy_device(queue)  # a CPU device reads and writes the host arrays
    host, source = runtime.host_buffer(queue, encoded.reshape(-1), access="read", in_place=in_place)
    outputs = [
        runtime.host_buffer(queue, runtime.aligned_empty((size,), dtype), access="write", in_place=in_place)
        for size, dtype in ((count * 3, np.float32), (count, np.uint8))
    ]
    (normals, normals_buffer), (invalid, invalid_buffer) = outputs
    _kernel(queue, encoding, bits, "decode_normals")(
        queue, (count,), None, source, np.int32(count), np.int32(bool(renormalize)), normals_buffer, invalid_buffer
    )
    runtime.fetch_outputs(queue, [normals, invalid], [normals_buffer, invalid_buffer], in_place=in_place)
    del host  # kept alive until the kernel finished
    shape = encoded.shape[:-1]
    return normals.reshape(shape + (3,)), invalid.reshape(shape).astype(bool)
