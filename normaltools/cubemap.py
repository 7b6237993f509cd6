"""Normalization cube maps (Cg Tutorial, chapter 8): build one, sample it as a GPU does, measure
its error against exact normalization, and choose the smallest one that a scene's error budget
allows.

A normalization cube map stores, in each texel, the unit vector through that texel's centre; a
shader looks a vector up instead of normalizing it. The faces, texel centres and lookup rules are
those of docs/conventions.md ("Normalization cube map"). Every function runs as an OpenCL kernel
(``kernels/cubemap.cl``) or as the NumPy reference (``normaltools.reference.cubemap``).

Dtype policy: the cube's dtype is its storage's (uint8, int8, uint16, float16, float32);
lookups decode by dtype and return float32; error figures are degrees, as Python floats.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from . import runtime
from .choices import CUBEMAP_CHOICE_STORAGES, CUBEMAP_FILTERS, CUBEMAP_STORAGES
from .codec import STORED_FLOAT_RANGE
from .cube_texels import STORAGE_DTYPES, decode_texels, face_direction, texel_directions
from .errors import InvalidDataError, UsageError
from .reference import cubemap as reference
from .vectors import angle_degrees, unit_or

__all__ = [
    "FACE_NAMES",
    "FILTERS",
    "MAX_FACE_SIZE",
    "MAX_CHOSEN_SIZE",
    "CubemapError",
    "CubemapChoice",
    "check_face_size",
    "storage_dtype",
    "normalization_cubemap",
    "cubemap_lookup",
    "cubemap_error",
    "storage_floor",
    "choose_cubemap",
    "build_variant",
    "build_variants",
    "lookup_options",
    "program_variants",
    "STORAGES",
    "CHOICE_STORAGES",
]

#: Face order of every cube in normaltools, and the names of the face files.
FACE_NAMES = ("posx", "negx", "posy", "negy", "posz", "negz")

#: Texel storages: name -> what a texel stores; lookup filters: name -> what a lookup returns.
STORAGES = CUBEMAP_STORAGES
FILTERS = CUBEMAP_FILTERS

#: Largest face size accepted (6 x 8192^2 texels is 1.2 GB as unorm8, 4.8 GB as float).
MAX_FACE_SIZE = 8192

#: Largest face size ``choose_cubemap`` considers by default.
MAX_CHOSEN_SIZE = 2048

#: The storages ``choose_cubemap`` tries when none are named (cg and snorm8 only on request).
CHOICE_STORAGES = CUBEMAP_CHOICE_STORAGES

_STORAGE = {name: np.dtype(dtype) for name, dtype in STORAGE_DTYPES.items()}
_STORAGE_DEFINES = {
    "unorm8": "STORAGE_UNORM8",
    "cg": "STORAGE_CG",
    "snorm8": "STORAGE_SNORM8",
    "unorm16": "STORAGE_UNORM16",
    "half": "STORAGE_HALF",
    "float": "STORAGE_FLOAT",
}
#: How a lookup decodes a cube, by its dtype (the Cg storage decodes as unorm8).
_DECODING_DEFINES = {
    np.dtype(np.uint8): "STORAGE_UNORM8",
    np.dtype(np.int8): "STORAGE_SNORM8",
    np.dtype(np.uint16): "STORAGE_UNORM16",
    np.dtype(np.float16): "STORAGE_HALF",
    np.dtype(np.float32): "STORAGE_FLOAT",
}
_FILTER_DEFINES = {"nearest": "FILTER_NEAREST", "bilinear": "FILTER_BILINEAR"}

#: Measured geometric error (float storage) as (constant, power): max error ~ constant / N**power
#: degrees. Used only as the first guess of a size search; the choice itself is measured.
_GEOMETRIC_ERROR = {
    ("nearest", False): (81.03, 1),  # half a texel diagonal at the face centre: sqrt(2)/N rad
    ("nearest", True): (81.03, 1),
    ("bilinear", False): (28.65, 1),  # clamped edge band: half a texel at the edge, 1/(2N) rad
    ("bilinear", True): (13.4, 1),  # seamless: set by the cells at the cube corners
}

_SPAN = 16  # texels of a row per work item of the unorm8 build kernel (two rows, six faces)
_CHUNK = 1 << 22  # directions per lookup call while measuring (48 MB of float32 each way)
_FLOOR_SIZE = 128
_floors: dict = {}


class CubemapError(NamedTuple):
    """Angular error of cube map lookups against exact normalization, in degrees."""

    max: float  #: over the random directions and the half-texel lattice (where maxima lie)
    p99: float  #: 99th percentile over uniformly random directions
    rms: float  #: root mean square over uniformly random directions
    samples: int  #: random directions used
    lattice_points: int  #: lattice directions used (0 when not measured)


class CubemapChoice(NamedTuple):
    """The smallest cube map meeting an error target, with its measured error."""

    size: int
    storage: str
    error: CubemapError
    nbytes: int  #: 6 * size**2 * 3 * bytes per channel

    @property
    def encoding(self) -> str:
        """Deprecated name of ``storage`` (kept for one release)."""
        _deprecated("CubemapChoice.encoding", "storage")
        return self.storage


# --- validation -----------------------------------------------------------------------------------


def _deprecated(old: str, new: str) -> None:
    import warnings

    warnings.warn(
        f"{old} is deprecated (a cube map's texel format is its storage, not an encoding, "
        f"which is the codec's word); use {new}",
        DeprecationWarning,
        stacklevel=3,
    )


def _renamed(old_keywords: dict, function: str, old: str, new: str, value):
    """``value``, or the one deprecated keyword ``old`` of ``old_keywords`` (with a warning)."""
    unknown = set(old_keywords) - {old}
    if unknown:
        raise TypeError(f"{function}() got an unexpected keyword argument {sorted(unknown)[0]!r}")
    if old in old_keywords:
        _deprecated(f"{function}({old}=...)", f"{new}=")
        return old_keywords[old]
    return value


def check_face_size(size) -> int:
    """``size`` as an int if it is a usable face size (1 to ``MAX_FACE_SIZE``), else ``UsageError``."""
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)):
        if isinstance(size, (float, np.floating)) and float(size).is_integer():
            size = int(size)
        else:
            raise UsageError(f"the face size must be a whole number of texels, not {size!r}")
    size = int(size)
    if size <= 0:
        raise UsageError(f"the face size must be at least 1 texel, not {size}")
    if size > MAX_FACE_SIZE:
        raise UsageError(
            f"a face size of {size} is too large (at most {MAX_FACE_SIZE}: 6 x {size}^2 texels); "
            "a normalization cube map rarely needs more than 512"
        )
    return size


def storage_dtype(storage) -> np.dtype:
    """The dtype a storage's texels are stored in."""
    return _STORAGE[_check_storage(storage)]


def _check_storage(storage) -> str:
    if not isinstance(storage, str) or storage not in STORAGES:
        raise UsageError(f"storage must be one of {', '.join(STORAGES)}, not {storage!r}")
    return storage


def _check_filter(filter, seamless) -> tuple[str, bool]:
    if not isinstance(filter, str) or filter not in FILTERS:
        raise UsageError(f"filter must be one of {', '.join(FILTERS)}, not {filter!r}")
    if not isinstance(seamless, (bool, np.bool_)):
        raise UsageError(f"seamless must be True or False, not {seamless!r}")
    return filter, bool(seamless)


def _check_cube(cube) -> np.ndarray:
    cube = np.asarray(cube)
    if cube.ndim != 4 or cube.shape[0] != 6 or cube.shape[1] != cube.shape[2] or cube.shape[3] not in (3, 4):
        raise InvalidDataError(f"a cube map is an array of shape (6, N, N, 3) or (6, N, N, 4), not {cube.shape}")
    if cube.shape[1] == 0:
        raise InvalidDataError("the cube map has no texels (N = 0)")
    if cube.dtype not in _DECODING_DEFINES:
        known = ", ".join(dtype.name for dtype in _DECODING_DEFINES)
        raise InvalidDataError(f"cube map texels must be {known}, not {cube.dtype}")
    if cube.dtype.kind == "f":
        if not np.isfinite(cube).all():
            raise InvalidDataError("the cube map has non-finite texels (NaN or infinity)")
        low, high = float(cube[..., :3].min()), float(cube[..., :3].max())
        if low < STORED_FLOAT_RANGE[0] or high > STORED_FLOAT_RANGE[1]:
            raise InvalidDataError(
                f"float cube map texels range from {low:.3g} to {high:.3g}; range-compressed vectors "
                f"lie in [0, 1] (values outside {list(STORED_FLOAT_RANGE)} are not normalization "
                "cube map texels)"
            )
    return np.ascontiguousarray(cube)


def _check_directions(directions) -> np.ndarray:
    directions = np.asarray(directions)
    if directions.ndim == 0 or directions.shape[-1] != 3:
        raise InvalidDataError(f"directions must be an array of shape (..., 3), not {directions.shape}")
    if not (np.issubdtype(directions.dtype, np.floating) or np.issubdtype(directions.dtype, np.integer)):
        raise InvalidDataError(f"directions must be numbers, not {directions.dtype}")
    if directions.dtype != np.float32:
        # Scale each direction by a power of two (exact) so that its largest |component| is in
        # [0.5, 1) before rounding to float32: a lookup depends only on the direction, and a
        # float64 direction beyond float32's range must not overflow to infinity (or vanish).
        directions = directions.astype(np.float64)
        largest = np.max(np.abs(directions), axis=-1, keepdims=True)
        usable = np.isfinite(largest) & (largest > 0)
        _, exponent = np.frexp(np.where(usable, largest, 1.0))
        directions = np.ldexp(directions, -exponent)
    return np.ascontiguousarray(directions, dtype=np.float32)


def _check_degrees(value, what) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise UsageError(f"{what} must be a number of degrees, not {value!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise UsageError(f"{what} must be a positive number of degrees, not {value}")
    return value


# --- public functions -----------------------------------------------------------------------------


def normalization_cubemap(size, *, storage="unorm8", backend=None, queue=None, **deprecated) -> np.ndarray:
    """Build a normalization cube map.

    Parameters
    ----------
    size : int
        Face size N in texels, 1 to ``MAX_FACE_SIZE``.
    storage : str
        Texel storage, one of ``STORAGES``. (``encoding=`` is its deprecated name, accepted
        with a ``DeprecationWarning`` for one release.)
    backend : {None, "auto", "opencl", "numpy"}
    queue : pyopencl.CommandQueue, optional

    Returns
    -------
    cube : (6, N, N, 3) ndarray
        Faces +X, -X, +Y, -Y, +Z, -Z; each texel is normalize(direction through its centre),
        range compressed (``n/2 + 1/2``) except for snorm8, which stores ``n``. dtype uint8
        (unorm8, cg), int8 (snorm8), uint16 (unorm16), float16 (half) or float32 (float).

    Notes
    -----
    Texel (column i, row j) has ``sc = 2(i + 0.5)/N - 1``, ``tc = 2(j + 0.5)/N - 1`` and the
    direction ``+X (1, -tc, -sc)``, ``-X (-1, -tc, sc)``, ``+Y (sc, 1, tc)``, ``-Y (sc, -1, -tc)``,
    ``+Z (sc, -tc, 1)``, ``-Z (-sc, -tc, -1)``. Integer storages round to nearest except ``cg``,
    which reproduces the Cg Tutorial's ``128 + 127 v`` truncated. Decoded as unorm8 that is
    ``(254/255) v`` plus the same +-1/255 rounding noise as unorm8: zero stores 128, -1 stores 1
    (decoding to -253/255). The bias is radial — vectors come back 0.4% short (N.L 0.4% dark)
    but are not tilted, so its angular error equals unorm8's.
    """
    size = check_face_size(size)
    storage = _check_storage(_renamed(deprecated, "normalization_cubemap", "encoding", "storage", storage))
    return runtime.dispatch(
        backend,
        queue,
        opencl=lambda queue: _build_opencl(queue, size, storage),
        numpy=lambda: reference.normalization_cubemap(size, storage),
    )


def cubemap_lookup(cube, directions, *, filter="bilinear", seamless=True, backend=None, queue=None):
    """Sample a cube map the way a GPU does and decode the result to vectors.

    Parameters
    ----------
    cube : (6, N, N, 3) or (6, N, N, 4) ndarray
        uint8 (unorm, also the cg storage), int8 (snorm), uint16 (unorm), float16 or float32
        (range compressed); a fourth channel is ignored.
    directions : (..., 3) array_like
        Lookup directions, any length (computed in float32; other dtypes are first scaled by
        a power of two, which is exact, so any finite nonzero float64 direction has one).
    filter : {"nearest", "bilinear"}
    seamless : bool
        Bilinear only. True blends across face edges (the neighbouring face's texels) and corners
        (the mean of the three corner texels), as ``GL_TEXTURE_CUBE_MAP_SEAMLESS`` and D3D10+ do;
        False clamps to the face's edge texels, as the Cg demo's ``GL_CLAMP_TO_EDGE`` did.
    backend : {None, "auto", "opencl", "numpy"}
    queue : pyopencl.CommandQueue, optional

    Returns
    -------
    vectors : (..., 3) float32 ndarray
        The filtered texels expanded to [-1, 1] (``2 c - 1``), not renormalized: a bilinear
        result is slightly shorter than 1. A direction with no direction — zero, (float32
        input) below the smallest normal float32 in every component, or with a NaN or infinite
        component — gives the zero vector, never NaN.

    Notes
    -----
    Face selection: the major axis is the largest ``|component|``, ties going to the earlier
    axis in x, y, z order. Then ``+X sc = -rz, tc = -ry``; ``-X sc = rz, tc = -ry``;
    ``+Y sc = rx, tc = rz``; ``-Y sc = rx, tc = -rz``; ``+Z sc = rx, tc = -ry``;
    ``-Z sc = -rx, tc = -ry``; ``s = (sc/|ma| + 1)/2``, ``t = (tc/|ma| + 1)/2``. Nearest takes
    texel ``floor(s N)``; bilinear blends the texels around ``s N - 0.5``.
    """
    cube = _check_cube(cube)
    directions = _check_directions(directions)
    filter, seamless = _check_filter(filter, seamless)
    shape = directions.shape
    flat = directions.reshape(-1, 3)
    vectors = runtime.dispatch(
        backend,
        queue,
        numpy=lambda: reference.cubemap_lookup(cube, flat, filter, seamless),
        opencl=lambda queue: _lookup_opencl(queue, cube, flat, filter, seamless),
    )
    return vectors.reshape(shape)


def cubemap_error(
    cube,
    *,
    filter="bilinear",
    seamless=True,
    samples=1_000_000,
    lattice=True,
    seed=0,
    backend=None,
    queue=None,
) -> CubemapError:
    """Angular error of lookups in ``cube`` against exact normalization.

    Parameters
    ----------
    cube : (6, N, N, C) ndarray
        As for ``cubemap_lookup``.
    filter : str
        As for ``cubemap_lookup``.
    seamless : bool
    samples : int
        Uniformly random directions (normalized Gaussian vectors, seeded with ``seed``).
    lattice : bool
        Also look up the half-texel lattice of every face (texel centres, edge midpoints and
        corners: ``6 (2N + 1)^2`` directions), where the maxima lie — the nearest error peaks at
        texel corners, the clamped one on face edges, bilinear interpolation at cell centres —
        so that ``max`` is the true maximum rather than a sample of it.
    seed : int
        Whole number >= 0 (NumPy's ``default_rng``).
    backend : {"auto", "opencl", "numpy"}, optional
        As for ``cubemap_lookup``.
    queue : pyopencl.CommandQueue, optional

    Returns
    -------
    CubemapError
        ``max`` over both sets of directions; ``p99`` and ``rms`` over the random ones only (the
        lattice is not uniform on the sphere).
    """
    cube = _check_cube(cube)
    filter, seamless = _check_filter(filter, seamless)
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
        raise UsageError(f"samples must be a positive whole number, not {samples!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise UsageError(f"seed must be a whole number >= 0, not {seed!r}")
    return runtime.dispatch(
        backend,
        queue,
        numpy=lambda: _cubemap_error(cube, filter, seamless, samples, lattice, seed, None),
        opencl=lambda queue: _cubemap_error(cube, filter, seamless, samples, lattice, seed, queue),
    )


def _cubemap_error(cube, filter, seamless, samples, lattice, seed, queue) -> CubemapError:
    """``cubemap_error`` with its lookups on ``queue``, or in NumPy for None."""

    def errors(directions):
        if queue is None:
            vectors = reference.cubemap_lookup(cube, directions, filter, seamless)
        else:
            vectors = _lookup_opencl(queue, cube, directions, filter, seamless)
        return angle_degrees(vectors, directions)

    rng = np.random.default_rng(seed)
    random_errors = []
    for start in range(0, int(samples), _CHUNK):
        count = min(_CHUNK, int(samples) - start)
        directions = rng.standard_normal((count, 3))
        directions = unit_or(directions)
        random_errors.append(errors(directions.astype(np.float32)))
    random_errors = np.concatenate(random_errors)
    worst = float(random_errors.max())
    lattice_points = 0
    if lattice:
        for directions in _lattice_directions(cube.shape[1]):
            worst = max(worst, float(errors(directions).max()))
            lattice_points += len(directions)
    return CubemapError(
        max=worst,
        p99=float(np.percentile(random_errors, 99)),
        rms=float(np.sqrt(np.mean(random_errors**2))),
        samples=int(samples),
        lattice_points=lattice_points,
    )


def storage_floor(storage, *, backend=None, queue=None) -> float:
    """The error of a storage's texels themselves, in degrees: no face size gets below it.

    Measured as the largest angle between a stored texel (decoded) and the exact direction
    through its centre, over every texel of a cube of size 128 (about 98,000 texels), and
    remembered per storage. For unorm8 it is close to the bound ``sqrt(3)/255`` rad = 0.39°.
    """
    storage = _check_storage(storage)
    if not isinstance(storage, str) or storage not in _floors:
        cube = normalization_cubemap(_FLOOR_SIZE, storage=storage, backend=backend, queue=queue)
        exact = texel_directions(_FLOOR_SIZE)
        _floors[storage] = float(angle_degrees(decode_texels(cube), exact).max())
    return _floors[storage]


def choose_cubemap(
    max_error,
    *,
    filter="bilinear",
    seamless=True,
    storages=None,
    max_size=MAX_CHOSEN_SIZE,
    samples=200_000,
    seed=0,
    backend=None,
    queue=None,
    **deprecated,
) -> CubemapChoice:
    """The smallest cube map whose measured maximum error meets ``max_error`` for a filter.

    "Model no more than a scene needs": for each candidate storage, the smallest face size whose
    measured maximum error (``cubemap_error`` with the lattice) is at most ``max_error``, found by
    growing a first guess from the error's closed form and then bisecting; of those, the one with
    the fewest bytes (ties: the earlier storage).

    Parameters
    ----------
    max_error : float
        Degrees.
    filter : str
        The filtering the shader will use (as for ``cubemap_lookup``).
    seamless : bool
    storages : sequence of str, optional
        Candidates; default ``CHOICE_STORAGES`` (unorm8, unorm16, half, float). (``encodings=``
        is its deprecated name, for one release.)
    max_size : int
        Largest face size to consider.
    samples : int
        Random directions per measurement (the lattice is always used).
    seed : int
    backend : {"auto", "opencl", "numpy"}, optional
        As for ``cubemap_lookup``.
    queue : pyopencl.CommandQueue, optional

    Returns
    -------
    CubemapChoice

    Raises
    ------
    UsageError
        ``max_error`` is below the storage floor of every candidate (the message names the
        floor), or no size up to ``max_size`` meets it.
    """
    target = _check_degrees(max_error, "the maximum error")
    filter, seamless = _check_filter(filter, seamless)
    storages = _renamed(deprecated, "choose_cubemap", "encodings", "storages", storages)
    candidates = tuple(CHOICE_STORAGES if storages is None else storages)
    if not candidates:
        raise UsageError("no candidate storages given")
    for storage in candidates:
        _check_storage(storage)
    max_size = check_face_size(max_size)

    def choose(backend, queue):
        return _choose(target, filter, seamless, candidates, max_size, samples, seed, backend, queue)

    return runtime.dispatch(
        backend, queue, opencl=lambda queue: choose("opencl", queue), numpy=lambda: choose("numpy", None)
    )


def _choose(target, filter, seamless, candidates, max_size, samples, seed, backend, queue) -> CubemapChoice:
    """``choose_cubemap`` with every build and lookup on ``backend``."""
    floors = {storage: storage_floor(storage, backend=backend, queue=queue) for storage in candidates}
    reachable = [storage for storage in candidates if floors[storage] < target]
    if not reachable:
        finest = min(candidates, key=floors.__getitem__)
        finer = [name for name in CHOICE_STORAGES if storage_floor(name, backend=backend, queue=queue) < target]
        advice = f"; choose a finer storage ({', '.join(finer)})" if finer else ""
        raise UsageError(
            f"a maximum error of {target:g}° is below the storage floor of {finest} "
            f"({floors[finest]:.3g}°: its texels alone are off by that much){advice}"
        )

    def measure(size, storage):
        cube = normalization_cubemap(size, storage=storage, backend=backend, queue=queue)
        return cubemap_error(
            cube,
            filter=filter,
            seamless=seamless,
            samples=samples,
            seed=seed,
            backend=backend,
            queue=queue,
        )

    best = None
    for storage in reachable:
        found = _smallest_size(
            lambda size, storage=storage: measure(size, storage), target, floors[storage], filter, seamless, max_size
        )
        if found is None:
            continue
        size, error = found
        nbytes = 6 * size * size * 3 * _STORAGE[storage].itemsize
        if best is None or nbytes < best.nbytes:
            best = CubemapChoice(size=size, storage=storage, error=error, nbytes=nbytes)
    if best is None:
        advice = {
            "nearest": "bilinear filtering",
            "clamped bilinear": "seamless filtering (the clamped edge band sets the error)",
            "seamless bilinear": "a larger maximum size (max_size=, --max-size; the cells at the cube "
            "corners set the error, about 13.4°/N)",
        }[_describe_filter(filter, seamless)]
        raise UsageError(
            f"no face size up to {max_size} reaches a maximum error of {target:g}° with "
            f"{_describe_filter(filter, seamless)} filtering in {', '.join(reachable)}; "
            f"allow a larger error, or use {advice}"
        )
    return best


def _describe_filter(filter, seamless) -> str:
    if filter == "nearest":
        return "nearest"
    return "seamless bilinear" if seamless else "clamped bilinear"


def _smallest_size(measure, target, floor, filter, seamless, max_size):
    """Smallest size whose measured max error is within target, assuming it shrinks with size."""
    constant, power = _GEOMETRIC_ERROR[(filter, seamless)]
    if constant / max_size**power > target:  # even the largest size misses: do not measure
        return None
    budget = max(target - floor, target / 4)
    guess = min(max(1, math.ceil((constant / budget) ** (1 / power))), max_size)
    results = {}

    def passes(size):
        if size not in results:
            results[size] = measure(size)
        return results[size].max <= target

    if passes(guess):
        low, high = 0, guess
        while low == 0 and high > 1:
            smaller = high // 2
            if passes(smaller):
                high = smaller
            else:
                low = smaller
    else:
        low, high = guess, None
        while high is None:
            if low >= max_size:
                return None
            larger = min(max_size, math.ceil(low * 1.5))
            if passes(larger):
                high = larger
            else:
                low = larger
    while high - low > 1:
        middle = (low + high) // 2
        if passes(middle):
            high = middle
        else:
            low = middle
    return high, results[high]


def _lattice_directions(size):
    """The half-texel lattice of every face, in chunks of at most about ``_CHUNK`` directions."""
    coordinate = (np.arange(2 * size + 1) / size - 1).astype(np.float32)  # sc, tc in [-1, 1]
    rows_per_chunk = max(1, _CHUNK // len(coordinate))
    for face in range(6):
        for start in range(0, len(coordinate), rows_per_chunk):
            tc, sc = np.meshgrid(coordinate[start : start + rows_per_chunk], coordinate, indexing="ij")
            directions = face_direction(np.full(sc.shape, face), sc, tc)
            yield np.ascontiguousarray(directions.reshape(-1, 3))


# --- OpenCL dispatch --------------------------------------------------------------------------------


def _build_opencl(queue, size, storage):
    import pyopencl as cl

    span, options = build_variant(queue, storage, span=storage == "unorm8" and size % _SPAN == 0)
    program = runtime.get_program(queue.context, "cubemap", options)
    cube = np.empty((6, size, size, 3), dtype=_STORAGE[storage])
    buffer = cl.Buffer(queue.context, cl.mem_flags.WRITE_ONLY, cube.nbytes)
    # (x, y) = (column, row); every work item writes all six faces. The unorm8 kernel builds 16
    # texels of row j and of row N - 1 - j.
    if span:
        kernel = cl.Kernel(program, "build_cubemap_unorm8_span16")
        kernel(queue, (size // _SPAN, size // 2), None, buffer, np.int32(size))
    else:
        kernel = cl.Kernel(program, "build_cubemap")
        kernel(queue, (size, size), None, buffer, np.int32(size))
    cl.enqueue_copy(queue, cube, buffer)
    return cube


def build_variant(queue, storage: str, *, span: bool) -> tuple[int, tuple[str, ...]]:
    """The span width (16 or 0) and build options of the cube-map build program on ``queue``'s
    device. The 16-texel unorm8 kernel is compiled only where it is wanted (``span``), the device
    takes 16-lane vectors (``runtime.vector_widths``) and its program is proven; otherwise the
    program holds the per-texel kernel alone, which gives the same bits."""
    return runtime.choose_variant(queue.context, "cubemap", build_variants(queue.device, storage, span=span))


def build_variants(device, storage: str, *, span: bool) -> dict[int, tuple[str, ...]]:
    """The build programs ``build_variant`` tries on ``device``, best first (span width → options)."""
    base = {"STORAGE": _STORAGE_DEFINES[storage]}
    variants = {}
    if span and 16 in runtime.vector_widths(device):
        variants[_SPAN] = runtime.build_options({**base, "SPAN": _SPAN})
    variants[0] = runtime.build_options(base)
    return variants


def lookup_options(dtype, filter: str, seamless: bool, channels: int) -> tuple[str, ...]:
    """The build options of the lookup program for a cube of ``dtype`` and ``channels``."""
    return runtime.build_options(
        {
            "STORAGE": _DECODING_DEFINES[np.dtype(dtype)],
            "FILTER": _FILTER_DEFINES[filter],
            "SEAMLESS": int(seamless),
            "CHANNELS": channels,
        }
    )


def program_variants(device) -> list[tuple[str, tuple[str, ...]]]:
    """Every program variant this module can build: the builds of every storage (with and
    without the span kernel) and the lookups of every storage × filter × seams × channels."""
    variants = {}
    for storage in STORAGES:
        for span in (True, False):
            variants.update(dict.fromkeys(build_variants(device, storage, span=span).values()))
    for dtype in _DECODING_DEFINES:
        for filter in FILTERS:
            for seamless in (False, True):
                for channels in (3, 4):
                    variants[lookup_options(dtype, filter, seamless, channels)] = None
    return [("cubemap", options) for options in variants]


def _lookup_opencl(queue, cube, directions, filter, seamless):
    import pyopencl as cl

    count = len(directions)
    vectors = np.empty((count, 3), dtype=np.float32)
    if count == 0:
        return vectors
    if count >= 2**31:
        raise UsageError(f"at most 2**31 - 1 directions per lookup, not {count}")
    options = lookup_options(cube.dtype, filter, seamless, cube.shape[3])
    program = runtime.get_program(queue.context, "cubemap", options)
    flags = cl.mem_flags
    cube_buffer = cl.Buffer(queue.context, flags.READ_ONLY | flags.COPY_HOST_PTR, hostbuf=cube)
    direction_buffer = cl.Buffer(queue.context, flags.READ_ONLY | flags.COPY_HOST_PTR, hostbuf=directions)
    vector_buffer = cl.Buffer(queue.context, flags.WRITE_ONLY, vectors.nbytes)
    kernel = cl.Kernel(program, "lookup_cubemap")
    # Round the global size up (the kernel ignores the extra items) so that the device can pick
    # a good work-group size whatever the count's factors are.
    global_size = -(-count // 256) * 256
    kernel(
        queue,
        (global_size,),
        None,
        cube_buffer,
        np.int32(cube.shape[1]),
        direction_buffer,
        vector_buffer,
        np.int32(count),
    )
    cl.enqueue_copy(queue, vectors, vector_buffer)
    return vectors
