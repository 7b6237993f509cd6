"""The one OpenCL runtime module: device choice, program cache, kernel loading, backend choice.

Library functions never create a context per call: they take an optional ``queue`` and otherwise
share the queue made here once. The device is chosen by ``pyopencl.create_some_context``, so
``PYOPENCL_CTX`` is honoured. Kernels are the ``.cl`` files of the ``normaltools.kernels`` package,
built with ``-I`` pointing at that folder (for the shared ``common.h``) plus ``-D`` options, and
cached per (context, kernel file, options) in memory and, as binaries, on disk through pyopencl's
cache (``_built_program``: PoCL's own cache costs a clang pass per program on every start).
"""

from __future__ import annotations

import importlib.resources
import logging
import math
import os
import threading
import warnings

from .choices import BACKENDS
from .errors import OpenCLUnavailableError, UsageError

log = logging.getLogger("normaltools")

#: Environment variable that sets the default backend (``auto`` when unset).
BACKEND_ENV = "NORMALTOOLS_BACKEND"

_lock = threading.Lock()
_default_queue = None
_default_queue_error: str | None = None
_preparing = None  # the thread of prepare_default_queue, once started
_programs: dict = {}
_build_lock = threading.Lock()
_kernels = threading.local()  # kernel objects carry their arguments: one set per thread
_warned_fallback = False


def core_count() -> int:
    """The cores this process may run on (its affinity), at least 1: the size of the thread pools
    (PNG deflate, tiles on this machine) and the default of ``--jobs``."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def kernels_dir() -> str:
    """The folder holding the installed ``.cl`` files and ``common.h``."""
    return str(importlib.resources.files("normaltools.kernels"))


def kernel_source(name: str) -> str:
    """The text of ``kernels/<name>.cl``."""
    path = importlib.resources.files("normaltools.kernels").joinpath(f"{name}.cl")
    return path.read_text(encoding="utf-8")


def default_queue():
    """The shared command queue, created on first use; raises ``OpenCLUnavailableError``."""
    global _default_queue, _default_queue_error
    preparing = _preparing
    if preparing is not None and preparing is not threading.current_thread():
        preparing.join()  # prepare_default_queue's thread makes it (or meets the error)
    with _lock:
        if _default_queue is not None:
            return _default_queue
        if _default_queue_error is not None:
            raise OpenCLUnavailableError(_default_queue_error)
        try:
            import pyopencl as cl

            context = cl.create_some_context(interactive=False)
            _default_queue = cl.CommandQueue(context)
        except Exception as exc:  # any failure to find a platform or device means "unavailable"
            _default_queue_error = (
                f"no OpenCL device could be created ({type(exc).__name__}: {exc}); "
                "install pocl-binary-distribution or set PYOPENCL_CTX"
            )
            raise OpenCLUnavailableError(_default_queue_error) from exc
        return _default_queue


def prepare_default_queue() -> None:
    """Start creating the shared queue in a background thread and return at once.

    Importing pyopencl and starting PoCL take a few tenths of a second; a command that first
    decodes its input (which releases the GIL) calls this before reading, so the two overlap.
    ``default_queue`` waits for the thread and returns its queue or raises what it met.
    """
    global _preparing
    with _lock:
        if _default_queue is not None or _default_queue_error is not None or _preparing is not None:
            return
        _preparing = threading.Thread(target=_create_quietly, name="normaltools-opencl-start", daemon=True)
        _preparing.start()


def _create_quietly() -> None:
    try:
        default_queue()
    except OpenCLUnavailableError:
        pass  # kept in _default_queue_error for the caller of default_queue


def opencl_available() -> bool:
    """Whether the shared queue exists or can be created."""
    try:
        default_queue()
    except OpenCLUnavailableError:
        return False
    return True


def backend_name(backend: str | None) -> str:
    """``backend``, or for None the ``NORMALTOOLS_BACKEND`` environment variable, else ``"auto"``;
    ``UsageError`` for a name that is not a backend. Looks for no device."""
    if backend is None:
        backend = os.environ.get(BACKEND_ENV, "auto") or "auto"
        if backend not in BACKENDS:
            raise UsageError(f"{BACKEND_ENV} must be one of {', '.join(BACKENDS)}, not {backend!r}")
    elif backend not in BACKENDS:
        raise UsageError(f"backend must be one of {', '.join(BACKENDS)}, not {backend!r}")
    return backend


def resolve_backend(backend: str | None, queue=None):
    """Choose the backend: returns ``("opencl", queue)`` or ``("numpy", None)``.

    ``None`` means the ``NORMALTOOLS_BACKEND`` environment variable, else ``"auto"``. ``"auto"``
    uses OpenCL when a device exists and otherwise says so once and uses NumPy; ``"opencl"``
    makes a missing device an error. Passing a ``queue`` implies OpenCL, whatever the environment
    says (only an explicit ``backend="numpy"`` overrides it).
    """
    global _warned_fallback
    if backend is not None and backend not in BACKENDS:
        raise UsageError(f"backend must be one of {', '.join(BACKENDS)}, not {backend!r}")
    if backend == "numpy":
        return "numpy", None
    if queue is not None:  # an explicit queue wins over the environment
        return "opencl", queue
    backend = backend_name(backend)
    if backend == "numpy":
        return "numpy", None
    try:
        return "opencl", default_queue()
    except OpenCLUnavailableError as exc:
        if backend == "opencl":
            raise
        if not _warned_fallback:
            log.warning("%s; using the NumPy reference instead", exc)
            _warned_fallback = True
        return "numpy", None


def build_options(defines: dict | None = None) -> tuple[str, ...]:
    """``-D`` options from a mapping, in a stable order (the order is part of the cache key)."""
    options = []
    for key in sorted(defines or {}):
        value = defines[key]
        options.append(f"-D{key}" if value is None else f"-D{key}={value}")
    return tuple(options)


def get_program(context, name: str, options: tuple[str, ...] = ()):
    """The built program for ``kernels/<name>.cl`` with ``options``, cached per context."""
    key = (context, name, tuple(options))
    program = _programs.get(key)
    if program is not None:
        return program
    # One build at a time: warnings.catch_warnings below swaps process-wide state, so two
    # threads' builds (a threaded batch, dask's threads) must not overlap, or a note escapes.
    with _build_lock:
        program = _programs.get(key)
        if program is not None:  # built by another thread meanwhile
            return program
        import pyopencl as cl

        include = kernels_dir()
        include_option = f'-I"{include}"' if " " in include else f"-I{include}"
        source = kernel_source(name)
        # A successful build's log is no news for the user (PoCL's clang notes, e.g. AVX ABI
        # remarks about float16 vectors on CPUs without AVX-512): logged at debug level, not
        # shown as a warning on every command; a failed build still raises with its log.
        with warnings.catch_warnings(record=True) as notes:
            warnings.simplefilter("always", cl.CompilerWarning)
            program = cl.Program(_built_program(context, source, [include_option, "-cl-std=CL1.2", *options],
                                                include))
        for note in notes:
            if not issubclass(note.category, cl.CompilerWarning):
                warnings.warn_explicit(note.message, note.category, note.filename, note.lineno)
        if notes and log.isEnabledFor(logging.DEBUG):
            for device in context.devices:
                build_log = program.get_build_info(device, cl.program_build_info.LOG).strip()
                log.debug("building kernels/%s.cl on %s: %s", name, device.name, build_log)
        _programs[key] = program
    return program


def _built_program(context, source: str, options: list[str], include: str):
    """The program built through pyopencl's binary cache (keyed by source, options, device and
    the included headers' contents). pyopencl leaves PoCL's programs to PoCL's own cache, but a
    hit there still preprocesses and hashes the source with clang: ≈ 80-120 ms per program on
    this kind of machine, against ≈ 3 ms to load the binary pyopencl kept, which is most of a
    command's start-up. ``PYOPENCL_NO_CACHE`` turns it off, as it does for pyopencl."""
    from pyopencl import _PYOPENCL_NO_CACHE
    from pyopencl.cache import create_built_program_from_source_cached

    program, _ = create_built_program_from_source_cached(
        context, source, " ".join(options).encode(), cache_dir=False if _PYOPENCL_NO_CACHE else None,
        include_path=[include])
    return program


def get_kernel(context, name: str, kernel_name: str, options: tuple[str, ...] = ()):
    """The kernel ``kernel_name`` of ``kernels/<name>.cl`` built with ``options``, cached.

    Kernel objects carry their arguments, so one is kept per (context, file, options, name) and
    per thread (setting arguments on a shared kernel from two threads would race), rather than
    retrieved anew on each call.
    """
    cache = _kernels.__dict__.setdefault("cache", {})
    key = (context, name, tuple(options), kernel_name)
    kernel = cache.get(key)
    if kernel is None:
        import pyopencl as cl

        kernel = cl.Kernel(get_program(context, name, options), kernel_name)
        cache[key] = kernel
    return kernel


def clear_program_cache() -> None:
    """Forget every built program and kernel (tests use this to check rebuilds)."""
    _programs.clear()
    _kernels.__dict__.pop("cache", None)


def real_type(queue, dtype):
    """``-D`` defines and NumPy dtype of a kernel's ``real`` (common.h).

    float64 computes in double where the device has ``cl_khr_fp64``; everything else, and float64
    on a device without it, computes in float (the caller converts the results back).
    """
    import numpy as np

    if np.dtype(dtype) == np.float64 and "cl_khr_fp64" in queue.device.extensions:
        return {"REAL_IS_DOUBLE": None}, np.dtype(np.float64)
    return {}, np.dtype(np.float32)


def device_info(queue=None) -> dict:
    """Platform, device and its compute units, for ``normaltools info`` and benchmark reports."""
    queue = queue if queue is not None else default_queue()
    device = queue.device
    return {
        "platform": device.platform.name,
        "platform_version": device.platform.version,
        "device": device.name,
        "device_version": device.version,
        "compute_units": device.max_compute_units,
        "global_memory_bytes": device.global_mem_size,
        "max_allocation_bytes": device.max_mem_alloc_size,
    }


def zero_copy_device(queue) -> bool:
    """Whether the kernels use host arrays in place on ``queue``'s device (``USE_HOST_PTR``).

    True on CPU devices (PoCL's among them), whose "device memory" is the host's: the kernel
    reads the caller's heights and writes the output array directly, no transfer and no staging
    copy. False on GPUs and accelerators, where a host pointer buffer would be read across the bus
    by every work item: there the heights are copied to device buffers once and the result
    copied back (the copying path). Decided by the device type, not by measurement.
    """
    import pyopencl as cl

    return bool(queue.device.type & cl.device_type.CPU)


#: Alignment of the outputs the dispatch layers allocate: a page, so a host-pointer buffer starts on one
#: (PoCL needs 128 bytes to use a host pointer in place; pages also let the kernel's first touch
#: map whole pages).
_ALIGNMENT = 4096


def aligned_empty(shape, dtype):
    """``np.empty(shape, dtype)`` whose data starts on an ``_ALIGNMENT`` boundary."""
    import numpy as np

    dtype = np.dtype(dtype)
    nbytes = math.prod(shape) * dtype.itemsize
    raw = np.empty(nbytes + _ALIGNMENT, np.uint8)
    offset = (-raw.ctypes.data) % _ALIGNMENT
    return raw[offset:offset + nbytes].view(dtype).reshape(shape)


def fetch_outputs(queue, hosts, buffers, *, in_place: bool) -> None:
    """Make each kernel output visible in its host array and wait: with ``USE_HOST_PTR`` buffers
    (``in_place``) a map (a no-op on PoCL's CPU device), otherwise a copy back."""
    import pyopencl as cl

    for host, buffer in zip(hosts, buffers):
        if in_place:
            mapped, _ = cl.enqueue_map_buffer(queue, buffer, cl.map_flags.READ, 0, host.shape, host.dtype)
            mapped.base.release(queue)
        else:
            cl.enqueue_copy(queue, host, buffer)
    queue.finish()
