"""The one OpenCL runtime module: device choice, program cache, kernel loading, backend choice.

Library functions never create a context per call: they take an optional ``queue`` and otherwise
share the queue made here once, on the device ``NORMALTOOLS_DEVICE`` names (``--device`` on the
command line), else the one ``PYOPENCL_CTX`` names, else the first device whose compiler builds
programs here, PoCL before Intel's CPU runtime (``default_device``). Importing this module
registers Intel's runtime (a dependency on Linux x86-64) with the loader, before pyopencl first
lists platforms (``_register_intel_runtime``).
Kernels are the ``.cl`` files of the ``normaltools.kernels`` package, built with ``-I`` pointing
at that folder (for the shared headers, ``common.h`` and the others) plus ``-D`` options, and cached per (context, kernel
file, options) in memory and, as binaries, on disk through pyopencl's cache (``_built_program``: PoCL's own cache costs a clang pass per program on every start).
"""

from __future__ import annotations

import atexit
import contextlib
import hashlib
import importlib.resources
import json
import logging
import math
import os
import select
import signal
import subprocess
import sys
import tempfile
import threading
import time
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple, cast

if TYPE_CHECKING:
    import numpy as np
    import pyopencl as cl
    from pyopencl.typing import WaitList

    class _Kernel(cl.Kernel):
        """``get_kernel``'s ``pyopencl.Kernel``, whose call takes any argument (for the checker only).

        pyopencl's annotations disagree with themselves: ``Array.data`` is typed
        ``MemoryObjectHolder | SVMPointer | None``, which ``Kernel.__call__``'s ``KernelArg`` does
        not accept (it names ``Buffer``), so its documented ``kernel(queue, shape, None,
        array.data)`` fails them. Which arguments a kernel takes is its ``.cl`` file's to say.
        """

        def __call__(
            self,
            queue: cl.CommandQueue,
            global_work_size: tuple[int, ...],
            local_work_size: tuple[int, ...] | None,
            *args: object,
            wait_for: WaitList = None,
            g_times_l: bool = False,
            allow_empty_ndrange: bool = False,
            global_offset: tuple[int, ...] | None = None,
        ) -> cl.Event: ...


from .choices import BACKENDS
from .errors import KernelUnavailableError, OpenCLUnavailableError, UsageError

__all__ = [
    "BACKEND_ENV",
    "DEVICE_ENV",
    "core_count",
    "kernels_dir",
    "kernel_source",
    "ICD_FILENAMES_ENV",
    "ICD_VENDORS_ENV",
    "INTEL_LIBRARY",
    "INTEL_PLATFORM",
    "intel_library",
    "registered_by_normaltools",
    "opencl_devices",
    "device_label",
    "find_device",
    "default_device",
    "CANARY_PROGRAM",
    "compiler_works",
    "chosen_device",
    "default_queue",
    "prepare_default_queue",
    "opencl_available",
    "backend_name",
    "resolve_backend",
    "dispatch",
    "FALLBACK_ENV",
    "FALLBACK_POLICIES",
    "fallback_policy",
    "build_options",
    "get_program",
    "CACHE_ENV",
    "PROOF_TIMEOUT_ENV",
    "DEFAULT_PROOF_TIMEOUT",
    "PROOF_ENV",
    "PROOF_CRASH_ENV",
    "PROOF_HANG_ENV",
    "Verdict",
    "cache_dir",
    "verdict_key",
    "cached_verdict",
    "prove_program",
    "choose_variant",
    "choose_vector_width",
    "prover_command",
    "known_verdicts",
    "get_kernel",
    "clear_program_cache",
    "real_type",
    "device_real_type",
    "VECTOR_WIDTH_ENV",
    "VECTOR_WIDTHS",
    "vector_widths",
    "vector_width_variants",
    "PROGRAM_MODULES",
    "program_variants",
    "prove_variants",
    "device_info",
    "zero_copy_device",
    "aligned_empty",
    "aligned_host_array",
    "host_buffer",
    "fetch_outputs",
]

log = logging.getLogger("normaltools")

#: Environment variable that sets the default backend (``auto`` when unset).
BACKEND_ENV = "NORMALTOOLS_BACKEND"

#: Environment variable naming the device of the shared queue (``--device`` sets it for a
#: command): see ``find_device``. It takes precedence over pyopencl's ``PYOPENCL_CTX``.
DEVICE_ENV = "NORMALTOOLS_DEVICE"

_lock = threading.Lock()
#: Device choice (NORMALTOOLS_DEVICE, PYOPENCL_CTX) → (context, queue), or the exception met
#: making them. The context is held beside its queue: Intel's runtime does not count a queue's
#: hold on its context, so the context's handle dies with the last Context object.
_default_queues: dict = {}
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
    """The folder holding the installed ``.cl`` files and their headers (``common.h``, …)."""
    return str(importlib.resources.files("normaltools.kernels"))


def kernel_source(name: str) -> str:
    """The text of ``kernels/<name>.cl``."""
    path = importlib.resources.files("normaltools.kernels").joinpath(f"{name}.cl")
    return path.read_text(encoding="utf-8")


# --- OpenCL implementations and the device choice ---------------------------------------------
#
# pyopencl's wheel bundles the ocl-icd loader, which reads the ICD files of its vendor folder
# (OCL_ICD_VENDORS, else /etc/OpenCL/vendors) and then those beside itself, where PoCL's is.
# Intel's CPU runtime (intel-opencl-rt, a dependency on Linux x86-64) installs libintelocl.so in
# <prefix>/lib with an ICD file naming a placeholder (/opt/anaconda1anaconda2anaconda3/lib/...),
# which conda's post-link script rewrites and pip never does, so no loader finds it. The loader
# also reads OCL_ICD_FILENAMES (as Khronos's does), once, at the first platform query: naming the
# library there on import of this module registers it in this process and, through the
# environment, in its children (the prover, a cluster's workers), which see the same platforms
# in the same order. libintelocl.so's RUNPATH is $ORIGIN, where intel-cmplr-lib-rt and tbb put
# their libraries, so nothing has to be preloaded.

#: The ICD library names ocl-icd loads before its vendor folders' (``:``-separated).
ICD_FILENAMES_ENV = "OCL_ICD_FILENAMES"
#: ocl-icd's vendor folder (or a single ICD file to load alone).
ICD_VENDORS_ENV = "OCL_ICD_VENDORS"
INTEL_LIBRARY = "libintelocl.so"
#: The platform name of Intel's CPU runtime.
INTEL_PLATFORM = "Intel(R) OpenCL"


def intel_library() -> Path | None:
    """Intel's CPU runtime library as pip installs it, or None: the wheel puts it
    two folders above the ``site-packages`` it installs into (``<prefix>/lib``), whichever of
    this Python's (a virtual environment, ``--user``, ``/usr/local``) that is."""
    for entry in sys.path:
        if entry.endswith(("site-packages", "dist-packages")):
            candidate = Path(entry).parent.parent / INTEL_LIBRARY
            if candidate.is_file():
                return candidate
    return None


def _vendor_folder_names_intel() -> bool:
    """Whether the loader's vendor folder already names Intel's runtime (a system install)."""
    folder = Path(os.environ.get("OPENCL_VENDOR_PATH") or "/etc/OpenCL/vendors")
    try:
        return any(INTEL_LIBRARY in entry.read_text(errors="replace") for entry in folder.glob("*.icd"))
    except OSError:
        return False


def _register_intel_runtime() -> None:
    """Name Intel's CPU runtime in ``OCL_ICD_FILENAMES`` where it is installed and nobody chose
    the ICDs: where ``OCL_ICD_FILENAMES`` or ``OCL_ICD_VENDORS`` is set, the user's ICDs are kept
    exactly (add libintelocl.so to them to see Intel's runtime), and where the vendor folder
    already names it, it is not named twice. (An empty ``OCL_ICD_FILENAMES`` counts as unset: the
    wheel's loader then ends the process with SIGSEGV at exit, with or without normaltools.)"""
    if os.environ.get(ICD_FILENAMES_ENV) or os.environ.get(ICD_VENDORS_ENV):
        return
    library = intel_library()
    if library is not None and not _vendor_folder_names_intel():
        os.environ[ICD_FILENAMES_ENV] = str(library)


_register_intel_runtime()


def registered_by_normaltools(platform) -> bool:
    """Whether ``platform`` is Intel's CPU runtime as this module registered it (in this process
    or its parent): such a platform comes after the others in the default choice (``default_device``)."""
    library = intel_library()
    return (
        library is not None
        and os.environ.get(ICD_FILENAMES_ENV) == str(library)
        and platform.name.strip() == INTEL_PLATFORM
    )


def opencl_devices() -> list:
    """Every OpenCL device as ``(platform index, device index, device)``, in the loader's order:
    that of ``pyopencl.get_platforms()``, ``PYOPENCL_CTX`` and ``normaltools info``."""
    import pyopencl as cl

    found = []
    for p, platform in enumerate(cl.get_platforms()):
        try:
            devices = platform.get_devices()
        except cl.Error:  # a platform without devices
            continue
        found.extend((p, d, device) for d, device in enumerate(devices))
    return found


def device_label(p: int, d: int, device) -> str:
    """``0:1 Portable Computing Language: pthread-AMD EPYC``, as lists of devices show it."""
    return f"{p}:{d} {device.platform.name.strip()}: {device.name.strip()}"


def find_device(spec: str):
    """The device ``spec`` names: ``P:D`` (indices, as ``normaltools info`` lists them), ``P``
    (that platform's first device), or a platform named by a part of its name, vendor or version
    (any case: ``pocl``, ``intel``), optionally followed by ``:D``, a device index or a part of its
    name. The first match in the loader's order wins. ``UsageError`` (listing every device) where
    nothing matches."""
    found = opencl_devices()
    platform_part, _, device_part = spec.strip().partition(":")
    platform_part, device_part = platform_part.strip().casefold(), device_part.strip().casefold()

    def platform_matches(p, platform):
        if platform_part.isdigit():
            return p == int(platform_part)
        text = " ".join((platform.name, platform.vendor, platform.version)).casefold()
        return platform_part in text

    def device_matches(d, device):
        if not device_part:
            return True
        return d == int(device_part) if device_part.isdigit() else device_part in device.name.casefold()

    for p, d, device in found:
        if platform_part and platform_matches(p, device.platform) and device_matches(d, device):
            return device
    listing = ", ".join(device_label(*entry) for entry in found) or "none"
    raise UsageError(f"no OpenCL device matches {spec!r} ({DEVICE_ENV} or --device); the devices are: {listing}")


def default_device():
    """The device used when none is named: the first whose compiler builds programs here
    (``compiler_works``), in the loader's order but with the platform this module registered
    (Intel's runtime) last, so that PoCL, which the package installs everywhere, is the default
    wherever it works. PoCL's LLVM 14 knows no CPU newer than it (AMD's family 26, Zen 5, gets
    "unknown target CPU 'generic'" for every program): there, Intel's runtime is used. Where no
    device builds, ``OpenCLUnavailableError`` (the ``auto`` backend then uses NumPy)."""
    found = opencl_devices()
    if not found:
        raise LookupError("no OpenCL device found")
    ordered = sorted((entry[2] for entry in found), key=lambda device: registered_by_normaltools(device.platform))
    reasons = []
    for device in ordered:
        verdict = compiler_works(device)
        if verdict.ok:
            if reasons:
                log.debug("using %s: %s", device.name.strip(), "; ".join(reasons))
            return device
        reasons.append(
            f"{device.platform.name.strip()} ({device.name.strip()}) cannot build programs here: {verdict.reason}"
        )
    raise OpenCLUnavailableError("no OpenCL device builds programs here: " + "; ".join(reasons))


#: The program every device must build before it is chosen by default (``compiler_works``).
CANARY_PROGRAM = "copy"


def compiler_works(device) -> Verdict:
    """Whether ``device``'s compiler builds programs on this machine at all: the verdict of its
    smallest program (``kernels/copy.cl`` at the narrowest vector width the device tries), proven
    in the prover like every other and kept in the verdict cache, so it costs one child process
    per machine and driver, then a file read."""
    width = min(vector_widths(device))
    return prove_program(device, CANARY_PROGRAM, build_options({"VECTOR_WIDTH": width}))


def chosen_device():
    """The device of the shared queue: ``NORMALTOOLS_DEVICE``'s (``find_device``), else
    ``default_device()``. (Where only ``PYOPENCL_CTX`` is set, pyopencl chooses; see
    ``default_queue``.)"""
    spec = os.environ.get(DEVICE_ENV, "").strip()
    return find_device(spec) if spec else default_device()


def default_queue():
    """The shared command queue, created on first use on the chosen device (``chosen_device``).

    One queue per choice: a changed ``NORMALTOOLS_DEVICE`` gets its own.

    Returns
    -------
    pyopencl.CommandQueue

    Raises
    ------
    OpenCLUnavailableError
        No OpenCL device works.
    UsageError
        ``NORMALTOOLS_DEVICE`` names no device.
    """
    preparing = _preparing
    if preparing is not None and preparing is not threading.current_thread():
        preparing.join()  # prepare_default_queue's thread makes it (or meets the error)
    choice = _device_choice()
    with _lock:
        made = _default_queues.get(choice)
        if made is None:
            made = _default_queues[choice] = _new_default_queue()
        if isinstance(made, Exception):
            raise type(made)(str(made))
        return made[1]


def _device_choice() -> tuple:
    return os.environ.get(DEVICE_ENV, "").strip(), os.environ.get("PYOPENCL_CTX")


def _new_default_queue():
    """``(context, queue)`` on the chosen device, or the exception that stopped it."""
    try:
        import pyopencl as cl

        context = _default_context()
        return context, cl.CommandQueue(context)
    except (UsageError, OpenCLUnavailableError) as exc:  # already says what to do
        return exc
    except Exception as exc:  # any failure to find a platform or device means "unavailable"
        return OpenCLUnavailableError(
            f"no OpenCL device could be created ({type(exc).__name__}: {exc}); "
            f"install pocl-binary-distribution, or name a device with {DEVICE_ENV}"
        )


def _default_context():
    """A context on ``chosen_device()``, or pyopencl's choice where ``PYOPENCL_CTX`` alone is set."""
    import pyopencl as cl

    if not os.environ.get(DEVICE_ENV, "").strip() and os.environ.get("PYOPENCL_CTX") is not None:
        return cl.create_some_context(interactive=False)
    return cl.Context([chosen_device()])


def prepare_default_queue() -> None:
    """Start creating the shared queue in a background thread and return at once.

    Importing pyopencl and starting PoCL take a few tenths of a second; a command that first
    decodes its input (which releases the GIL) calls this before reading, so the two overlap.
    ``default_queue`` waits for the thread and returns its queue or raises what it met.
    """
    global _preparing
    with _lock:
        if _preparing is not None or _device_choice() in _default_queues:
            return
        _preparing = threading.Thread(target=_create_quietly, name="normaltools-opencl-start", daemon=True)
        _preparing.start()


def _create_quietly() -> None:
    try:
        default_queue()
    except (OpenCLUnavailableError, UsageError):
        pass  # kept in _default_queues for the caller of default_queue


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


def dispatch(backend: str | None, queue, *, opencl, numpy):
    """Run a computation on the chosen backend: ``opencl(queue)`` or ``numpy()``.

    The backend is chosen as ``resolve_backend`` chooses it. Where the OpenCL path meets a kernel
    that does not run on the device (``KernelUnavailableError``: its proof failed), an ``auto``
    backend says so in one warning per kernel and returns ``numpy()``; an explicit
    ``backend="opencl"`` (argument or environment) raises it, and so does any backend where
    ``NORMALTOOLS_FALLBACK=error`` (the tests set it: a kernel test must never compare the
    reference with itself because the kernel quietly did not run).
    """
    kind, queue = resolve_backend(backend, queue)
    if kind == "numpy":
        return numpy()
    try:
        return opencl(queue)
    except KernelUnavailableError as exc:
        if backend_name(backend) == "opencl" or fallback_policy() == "error":
            raise
        _warn_once(("numpy", exc.program, str(exc)), "%s; using the NumPy reference instead", exc)
        return numpy()


#: ``numpy`` (the default): a kernel that does not run on the device is replaced by its NumPy
#: reference under the ``auto`` backend; ``error``: ``KernelUnavailableError`` instead.
FALLBACK_ENV = "NORMALTOOLS_FALLBACK"
FALLBACK_POLICIES = ("numpy", "error")


def fallback_policy() -> str:
    """``NORMALTOOLS_FALLBACK``'s value (``numpy`` when unset); ``UsageError`` for another."""
    policy = os.environ.get(FALLBACK_ENV, "").strip() or "numpy"
    if policy not in FALLBACK_POLICIES:
        raise UsageError(f"{FALLBACK_ENV} must be one of {', '.join(FALLBACK_POLICIES)}, not {policy!r}")
    return policy


def build_options(defines: dict | None = None) -> tuple[str, ...]:
    """``-D`` options from a mapping, in a stable order (the order is part of the cache key)."""
    options = []
    defines = defines or {}
    for key in sorted(defines):
        value = defines[key]
        options.append(f"-D{key}" if value is None else f"-D{key}={value}")
    return tuple(options)


def get_program(context, name: str, options: tuple[str, ...] = ()):
    """The built program for ``kernels/<name>.cl`` with ``options``, cached per context.

    The program is first proven on each device of ``context`` (``prove_program``: built where a
    device-compiler crash cannot end this process); ``KernelUnavailableError`` where a proof
    failed. The build here then loads what the proof left in the caches.
    """
    key = (context, name, tuple(options))
    program = _programs.get(key)
    if program is not None:
        return program
    for device in context.devices:
        verdict = prove_program(device, name, options)
        if not verdict.ok:
            raise KernelUnavailableError(
                f"kernels/{name}.cl ({' '.join(options) or 'no options'}) does not run on "
                f"{device.name.strip()}: {verdict.reason}",
                program=name,
                reasons=(verdict.reason,),
            )
    # One build at a time: warnings.catch_warnings below swaps process-wide state, so two
    # threads' builds (a threaded batch, dask's threads) must not overlap, or a note escapes.
    with _build_lock:
        program = _programs.get(key)
        if program is not None:  # built by another thread meanwhile
            return program
        program = _build_quietly(context, name, options)
        _programs[key] = program
    return program


def _build_quietly(context, name: str, options: tuple[str, ...]):
    """Build ``kernels/<name>.cl``; the compiler's notes (its log, and what clang prints on
    the process's standard error, such as "16 warnings generated.") go to the debug log."""
    import pyopencl as cl

    include = kernels_dir()
    source = kernel_source(name)
    # A successful build's log is no news for the user (PoCL's clang notes, e.g. AVX ABI
    # remarks about float16 vectors on CPUs without AVX-512): logged at debug level, not
    # shown as a warning on every command; a failed build still raises with its log.
    with warnings.catch_warnings(record=True) as notes, _stderr_to_debug_log(f"building kernels/{name}.cl"):
        warnings.simplefilter("always", cl.CompilerWarning)
        program = cl.Program(_interruptible(lambda: _built_program(context, source, _full_options(options), include)))
    for note in notes:
        if not issubclass(note.category, cl.CompilerWarning):
            warnings.warn_explicit(note.message, note.category, note.filename, note.lineno)
    if notes and log.isEnabledFor(logging.DEBUG):
        for device in context.devices:
            build_log = str(program.get_build_info(device, cl.program_build_info.LOG)).strip()
            log.debug("building kernels/%s.cl on %s: %s", name, device.name, build_log)
    return program


def _full_options(options) -> list[str]:
    """The options every build gets before the caller's: the kernels' folder and OpenCL C 1.2."""
    include = kernels_dir()
    include_option = f'-I"{include}"' if " " in include else f"-I{include}"
    return [include_option, "-cl-std=CL1.2", *options]


def _interruptible(work):
    """``work()`` in a helper thread while this one waits, so that a signal (SIGTERM, Ctrl-C)
    arriving during a long device compile is acted on within a fraction of a second rather
    than when the compile returns (Python runs signal handlers only between bytecodes of the
    main thread). The helper is a daemon: an interrupted compile is abandoned with the process."""
    if threading.current_thread() is not threading.main_thread():
        return work()
    outcome = {}

    def run():
        try:
            outcome["value"] = work()
        except BaseException as exc:  # handed to the waiting thread
            outcome["error"] = exc

    helper = threading.Thread(target=run, name="normaltools-build", daemon=True)
    helper.start()
    while helper.is_alive():
        helper.join(0.1)
    if "error" in outcome:
        raise outcome["error"]
    return outcome["value"]


@contextlib.contextmanager
def _stderr_to_debug_log(what: str):
    """Send what native code writes to file descriptor 2 during the block to the debug log:
    clang inside the OpenCL driver prints its diagnostics ("16 warnings generated.") straight to
    the process's standard error, past Python (``native.captured_native_stderr``)."""
    from .native import captured_native_stderr

    with captured_native_stderr() as captured:
        yield
    if captured.text:
        log.debug("%s: %s", what, captured.text)


def _built_program(context, source: str, options: list[str], include: str):
    """The program built through pyopencl's binary cache (keyed by source, options, device and
    the included headers' contents). pyopencl leaves PoCL's programs to PoCL's own cache, but a
    hit there still preprocesses and hashes the source with clang: ≈ 80-120 ms per program on
    this kind of machine, against ≈ 3 ms to load the binary pyopencl kept, which is most of a
    command's start-up. ``PYOPENCL_NO_CACHE`` turns it off, as it does for pyopencl."""
    from pyopencl import _PYOPENCL_NO_CACHE
    from pyopencl.cache import create_built_program_from_source_cached

    # pyopencl reads os.environ["PYOPENCL_CACHE_FAILURE_FATAL"] where its cache fails (an
    # unwritable folder, say): unset, that lookup raises KeyError instead of building uncached.
    os.environ.setdefault("PYOPENCL_CACHE_FAILURE_FATAL", "")

    program, _ = create_built_program_from_source_cached(
        context,
        source,
        " ".join(options).encode(),
        cache_dir=False if _PYOPENCL_NO_CACHE else None,
        include_path=[include],
    )
    return program


# --- proofs: each program variant built first in a child process ------------------------------
#
# A device compiler can crash (PoCL 3.0's LLVM 14 segfaults or aborts on 16-wide vectors for
# AVX-512 CPUs) or run away; in this process that would end the user's command with a signal
# and no message. So the first build of each program variant on a device happens in a child
# process, the prover, whose verdict is kept on disk; the build in this process then loads
# what the child left in pyopencl's and PoCL's caches. The cache holds verdicts only.

#: Environment variable: the folder of normaltools' own cache (the verdicts live in
#: ``kernel-verdicts/`` inside it); default ``$XDG_CACHE_HOME/normaltools`` or ``~/.cache/normaltools``.
CACHE_ENV = "NORMALTOOLS_CACHE_DIR"
#: Environment variable: seconds a proof may take before its compiler is called runaway.
PROOF_TIMEOUT_ENV = "NORMALTOOLS_PROOF_TIMEOUT"
DEFAULT_PROOF_TIMEOUT = 300.0
#: Environment variable: ``off`` builds without proofs (an embedding application whose
#: ``sys.executable`` is not a Python interpreter; a crash then ends the process).
PROOF_ENV = "NORMALTOOLS_PROOF"
#: Environment variables for tests: programs (``name`` or ``name:-DOPTION``, comma-separated)
#: whose proof child kills itself with SIGSEGV, as a crashing compiler would, or hangs, as a
#: runaway one does.
PROOF_CRASH_ENV = "NORMALTOOLS_PROOF_CRASH"
PROOF_HANG_ENV = "NORMALTOOLS_PROOF_HANG"

_VERDICT_FORMAT = 1
_verdicts: dict = {}  # verdict key → Verdict, for this process
_prover = None
_prover_lock = threading.Lock()


class Verdict(NamedTuple):
    """Whether a program variant builds on a device, why not, and how long its proof took."""

    ok: bool
    reason: str = ""
    seconds: float = 0.0


def cache_dir() -> Path:
    """normaltools' own cache folder (``NORMALTOOLS_CACHE_DIR``, else the XDG cache home)."""
    configured = os.environ.get(CACHE_ENV)
    if configured:
        return Path(configured)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "normaltools"


def _device_identity(device) -> dict:
    return {
        "platform": device.platform.name.strip(),
        "platform_version": device.platform.version.strip(),
        "device": device.name.strip(),
        "device_version": device.version.strip(),
        "driver": device.driver_version.strip(),
    }


def _headers_text() -> str:
    folder = importlib.resources.files("normaltools.kernels")
    return "".join(
        f"{entry.name}\n{entry.read_text(encoding='utf-8')}"
        for entry in sorted(folder.iterdir(), key=lambda e: e.name)
        if entry.name.endswith(".h")
    )


def verdict_key(device, name: str, options) -> str:
    """What a verdict depends on: the device and its driver version, the kernel source and the
    headers it may include, the options (the install folder's ``-I`` aside), and the crash hook."""
    identity = _device_identity(device)
    hooks = [os.environ.get(PROOF_CRASH_ENV, ""), os.environ.get(PROOF_HANG_ENV, "")]
    material = json.dumps([_VERDICT_FORMAT, identity, name, list(options), hooks])
    digest = hashlib.sha256(material.encode())
    digest.update(kernel_source(name).encode())
    digest.update(_headers_text().encode())
    return digest.hexdigest()[:40]


def _verdict_path(key: str) -> Path:
    return cache_dir() / "kernel-verdicts" / f"{key}.json"


def cached_verdict(device, name: str, options) -> Verdict | None:
    """The verdict kept for this variant on ``device``, or None where it was not tried yet."""
    key = verdict_key(device, name, options)
    if key in _verdicts:
        return _verdicts[key]
    try:
        record = json.loads(_verdict_path(key).read_text(encoding="utf-8"))
        verdict = Verdict(bool(record["ok"]), str(record.get("reason", "")), float(record.get("seconds", 0.0)))
    except (OSError, ValueError, KeyError, TypeError):
        return None
    _verdicts[key] = verdict
    return verdict


def _store_verdict(device, name: str, options, verdict: Verdict) -> None:
    key = verdict_key(device, name, options)
    _verdicts[key] = verdict
    path = _verdict_path(key)
    record = {
        "ok": verdict.ok,
        "reason": verdict.reason,
        "seconds": round(verdict.seconds, 3),
        "program": name,
        "options": list(options),
        **_device_identity(device),
        "when": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    try:  # written whole, then renamed: a reader sees a complete verdict or none
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(
            "w", dir=path.parent, prefix=".", suffix=".tmp", delete=False, encoding="utf-8"
        ) as staged:
            json.dump(record, staged)
        os.replace(staged.name, path)
    except OSError as exc:  # an unwritable cache costs a proof per process, nothing more
        log.debug("could not keep the verdict for kernels/%s.cl: %s", name, exc)


def prove_program(device, name: str, options=()) -> Verdict:
    """The verdict for ``kernels/<name>.cl`` with ``options`` on ``device``: kept from an earlier
    proof, or found now by building it (and so compiling every kernel in it) in the prover, a
    child process. A crash, a compiler running past ``NORMALTOOLS_PROOF_TIMEOUT`` seconds or a
    failed build is a failed verdict, kept like a good one."""
    options = tuple(options)
    verdict = cached_verdict(device, name, options)
    if verdict is not None:
        return verdict
    if os.environ.get(PROOF_ENV, "").lower() == "off":
        return Verdict(True, "not proven (NORMALTOOLS_PROOF=off)")
    with _prover_lock:
        verdict = cached_verdict(device, name, options)  # proven by another thread meanwhile
        if verdict is not None:
            return verdict
        verdict = _get_prover().prove(device, name, options)
        if verdict is None:  # no child could be started: build here, unproven, as before
            return Verdict(True, "not proven (no prover process)")
        _store_verdict(device, name, options, verdict)
    if verdict.ok:
        log.debug("proved kernels/%s.cl %s on %s in %.2f s", name, " ".join(options), device.name, verdict.seconds)
    else:
        log.debug("kernels/%s.cl %s fails on %s: %s", name, " ".join(options), device.name, verdict.reason)
    return verdict


def choose_variant(context, name: str, variants: dict):
    """The first of ``variants`` (key → build options, best first) whose program is proven on
    every device of ``context``: returns ``(key, options)``. A variant passed over is said once
    in a warning; ``KernelUnavailableError`` when none is proven."""
    reasons = []
    for key, options in variants.items():
        failures = [(device, prove_program(device, name, options)) for device in context.devices]
        failures = [(device, verdict) for device, verdict in failures if not verdict.ok]
        if not failures:
            if reasons:
                _warn_once(
                    ("variant", name, tuple(options)),
                    "kernels/%s.cl: %s; using %s instead",
                    name,
                    "; ".join(reasons),
                    _describe(options),
                )
            return key, options
        device, verdict = failures[0]
        reasons.append(f"{_describe(options)} does not run on {device.name.strip()} ({verdict.reason})")
    raise KernelUnavailableError(
        f"kernels/{name}.cl: no variant runs here: " + "; ".join(reasons), program=name, reasons=tuple(reasons)
    )


def choose_vector_width(context, name: str, options: dict | None = None) -> tuple[int, tuple[str, ...]]:
    """The vector width and build options of ``kernels/<name>.cl`` built with ``options`` plus
    ``VECTOR_WIDTH``: the widest of ``vector_widths`` whose program is proven on every device
    of ``context`` (``choose_variant``)."""
    variants = vector_width_variants(context.devices[0], options)
    for device in context.devices[1:]:  # the widths every device tries
        variants = {width: built for width, built in variants.items() if width in vector_widths(device)}
    if not variants:
        width = min(VECTOR_WIDTHS)
        variants = {width: build_options({**(options or {}), "VECTOR_WIDTH": width})}
    return choose_variant(context, name, variants)


def _describe(options) -> str:
    return " ".join(option for option in options if option.startswith("-D")) or "the default build"


_warned: set = set()


def _warn_once(key, message, *args) -> None:
    if key not in _warned:
        _warned.add(key)
        log.warning(message, *args)


def _get_prover():
    global _prover
    if _prover is None:
        _prover = _Prover()
        atexit.register(_prover.close)
    return _prover


class _Prover:
    """The child process that builds program variants on request (one JSON line each way).

    Started at the first proof a process needs and kept for the next ones; started again after
    a variant killed it. Its standard error (the compiler's chatter) goes to the debug log. This
    process waits for each answer in short slices, so a signal is acted on at once; the child is
    killed then, and when a proof runs past the timeout.
    """

    def __init__(self):
        self._child = None
        self._errors = None

    def _start(self) -> bool:
        if self._errors is None:
            self._errors = tempfile.TemporaryFile()
        environment = dict(os.environ, PYTHONUNBUFFERED="1", NORMALTOOLS_PROVER_KERNELS=kernels_dir())
        try:
            self._child = subprocess.Popen(
                prover_command(),
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=self._errors,
                env=environment,
                preexec_fn=_child_ignores_interrupts,
            )
        except OSError as exc:
            log.debug("no prover process (%s): programs are built unproven", exc)
            self._child = None
            return False
        return True

    def prove(self, device, name: str, options) -> Verdict | None:
        if self._child is None or self._child.poll() is not None:
            if not self._start():
                return None
        request = {
            "device": _device_identity(device),
            "index": _device_index(device),
            "name": name,
            "options": list(options),
        }
        started = time.monotonic()
        timeout = float(os.environ.get(PROOF_TIMEOUT_ENV) or DEFAULT_PROOF_TIMEOUT)
        assert self._child is not None and self._child.stdin is not None  # started, with pipes
        try:
            self._child.stdin.write((json.dumps(request) + "\n").encode())
            self._child.stdin.flush()
            line = self._answer(started + timeout)
        except BaseException:  # Ctrl-C, SIGTERM: the compile must not outlive the command
            self._kill()
            raise
        finally:
            self._log_chatter(name)
        seconds = time.monotonic() - started
        if line is None:  # ran past the timeout
            self._kill()
            return Verdict(False, f"the device compiler ran past {timeout:g} s", seconds)
        if not line:  # the child died
            status = self._child.wait()
            self._kill()  # closes its pipes
            return Verdict(False, f"the device compiler crashed ({_status_name(status)})", seconds)
        answer = json.loads(line)
        if "internal" in answer:
            raise RuntimeError(f"the kernel prover could not build kernels/{name}.cl: {answer['internal']}")
        return Verdict(bool(answer["ok"]), str(answer.get("reason", "")), seconds)

    def _answer(self, deadline: float):
        """The child's answer line; b'' when it died, None past the deadline."""
        assert self._child is not None and self._child.stdout is not None  # started, with pipes
        pipe = self._child.stdout
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            ready, _, _ = select.select([pipe], [], [], min(remaining, 0.2))
            if ready:
                return pipe.readline()

    def close(self):
        """End the child (at exit): its input closes, so it leaves its loop."""
        if self._child is not None:
            assert self._child.stdin is not None and self._child.stdout is not None  # started with pipes
            with contextlib.suppress(OSError):
                self._child.stdin.close()
            try:
                self._child.wait(2)
            except subprocess.TimeoutExpired:
                self._kill()
            for pipe in (self._child.stdout,) if self._child is not None else ():
                pipe.close()
            self._child = None
        if self._errors is not None:
            self._errors.close()
            self._errors = None

    def _kill(self):
        if self._child is not None:
            with contextlib.suppress(OSError):
                self._child.kill()
            self._child.wait()
            assert self._child.stdin is not None and self._child.stdout is not None  # started with pipes
            for pipe in (self._child.stdin, self._child.stdout):
                with contextlib.suppress(OSError):
                    pipe.close()
            self._child = None

    def _log_chatter(self, name: str):
        if self._errors is None:
            return
        self._errors.seek(0)
        text = self._errors.read().decode("utf-8", "replace").strip()
        self._errors.seek(0)
        self._errors.truncate()
        if text:
            log.debug("proving kernels/%s.cl: %s", name, text)


def prover_command() -> list[str]:
    """The prover's command line: this interpreter running this module's ``_serve_proofs``.

    ``-P`` keeps the working folder off ``sys.path``: run from a source checkout, ``-m`` would
    otherwise import the checkout's ``normaltools/`` (which has no ``kernels`` package: setup
    maps it in at install) instead of the installed package this process runs.
    """
    return [sys.executable, "-P", "-m", "normaltools.runtime", "--prover"]


def _child_ignores_interrupts():
    """The prover ignores Ctrl-C (the terminal sends it to the whole process group); its parent
    kills it instead, once the parent has been interrupted."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _status_name(status: int) -> str:
    if status < 0:
        try:
            return signal.Signals(-status).name
        except ValueError:
            return f"signal {-status}"
    return f"exit status {status}"


def _device_index(device) -> list[int]:
    """``[platform index, device index]`` of ``device`` in the loader's order (``opencl_devices``)."""
    return next(([p, d] for p, d, candidate in opencl_devices() if candidate == device), [-1, -1])


def _serve_proofs() -> int:
    """The prover's loop (``python -m normaltools.runtime --prover``): one request per line,
    a program built on the named device, one answer per line. A compiler crash ends this
    process, which is the point."""
    import pyopencl as cl

    contexts = {}

    def hooked(variable, name, options):
        entries = [entry.strip() for entry in os.environ.get(variable, "").split(",") if entry.strip()]
        return any(entry == name or entry in {f"{name}:{option}" for option in options} for entry in entries)

    expected = os.environ.get("NORMALTOOLS_PROVER_KERNELS")
    for line in sys.stdin:
        request = json.loads(line)
        if expected and os.path.realpath(kernels_dir()) != os.path.realpath(expected):
            print(
                json.dumps({"internal": f"the prover reads the kernels of {kernels_dir()}, not {expected}"}), flush=True
            )
            continue
        platform_index, device_index = request["index"]
        try:
            device = cl.get_platforms()[platform_index].get_devices()[device_index]
            if _device_identity(device) != request["device"]:
                raise LookupError("the device list differs in the prover")
        except (IndexError, LookupError, cl.Error) as exc:
            print(json.dumps({"ok": False, "reason": f"the prover cannot find the device ({exc})"}), flush=True)
            continue
        name, options = request["name"], tuple(request["options"])
        if hooked(PROOF_CRASH_ENV, name, options):
            signal.signal(signal.SIGSEGV, signal.SIG_DFL)  # PoCL handles SIGSEGV itself; a sent one returns
            os.kill(os.getpid(), signal.SIGSEGV)
        while hooked(PROOF_HANG_ENV, name, options):
            time.sleep(1)
        context = contexts.get(device.int_ptr)
        if context is None:
            context = contexts[device.int_ptr] = cl.Context([device])
        try:
            program = _built_program(context, kernel_source(name), _full_options(options), kernels_dir())
            program.get_info(cl.program_info.BINARIES)  # PoCL generates every kernel's code here
            answer = {"ok": True}
        except cl.Error as exc:
            first = next((text for text in str(exc).splitlines() if "error" in text.lower()), str(exc))
            answer = {"ok": False, "reason": f"the build failed: {' '.join(first.split())[:300]}"}
        except Exception as exc:  # not the device's verdict (a missing source, say): not kept
            answer = {"ok": False, "internal": f"{type(exc).__name__}: {exc}"}
        print(json.dumps(answer), flush=True)
    return 0


def known_verdicts() -> list[dict]:
    """Every verdict kept in the cache, as recorded (program, options, device, ok, reason)."""
    folder = cache_dir() / "kernel-verdicts"
    records = []
    for path in sorted(folder.glob("*.json")) if folder.is_dir() else ():
        with contextlib.suppress(OSError, ValueError):
            records.append(json.loads(path.read_text(encoding="utf-8")))
    return records


def get_kernel(context, name: str, kernel_name: str, options: tuple[str, ...] = ()) -> _Kernel:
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
    return cast("_Kernel", kernel)


def clear_program_cache() -> None:
    """Forget every built program and kernel (tests use this to check rebuilds)."""
    _programs.clear()
    _kernels.__dict__.pop("cache", None)


def real_type(queue, dtype):
    """``-D`` defines and NumPy dtype of a kernel's ``real`` (common.h).

    float64 computes in double where the device has ``cl_khr_fp64``; everything else, and float64
    on a device without it, computes in float (the caller converts the results back).
    """
    return device_real_type(queue.device, dtype)


def device_real_type(device, dtype) -> tuple[dict[str, str | None], np.dtype]:
    """``real_type`` on ``device``: the ``-D`` defines and NumPy dtype of a kernel's ``real``."""
    import numpy as np

    if np.dtype(dtype) == np.float64 and "cl_khr_fp64" in device.extensions:
        return {"REAL_IS_DOUBLE": None}, np.dtype(np.float64)
    return {}, np.dtype(np.float32)


#: Environment variable that fixes the lanes of the kernels' explicit float vectors (8 or 16).
VECTOR_WIDTH_ENV = "NORMALTOOLS_VECTOR_WIDTH"
VECTOR_WIDTHS = (16, 8)


def vector_widths(device) -> tuple[int, ...]:
    """The lanes of the kernels' explicit float vectors worth trying on ``device``, best first.

    16 lanes are two registers on a CPU whose native float vector has 8 (AVX2), which measured
    fastest there; on an AVX-512 CPU 16 lanes are one register, and PoCL's LLVM before 15 cannot
    lower them (its AVX-512 code generation crashes on 16-wide sqrt, comparisons and lane
    extraction), so 8 comes first there. ``NORMALTOOLS_VECTOR_WIDTH`` fixes the width. Every
    width still has its program proven (``prove_program``), and the next one is used where a
    proof fails.
    """
    forced = os.environ.get(VECTOR_WIDTH_ENV)
    if forced:
        if forced not in {str(w) for w in VECTOR_WIDTHS}:
            raise UsageError(f"{VECTOR_WIDTH_ENV} must be one of {', '.join(map(str, VECTOR_WIDTHS))}, not {forced!r}")
        return (int(forced),)
    if device.native_vector_width_float >= 16 and _llvm_major(device) in range(1, 15):
        return (8,)
    return VECTOR_WIDTHS


def vector_width_variants(device, options: dict | None = None) -> dict[int, tuple[str, ...]]:
    """The build options of a program with ``options`` plus each ``VECTOR_WIDTH`` that
    ``choose_vector_width`` tries on ``device``, best first (width → options)."""
    return {
        width: build_options({**(options or {}), "VECTOR_WIDTH": width})
        for width in VECTOR_WIDTHS
        if width in vector_widths(device)
    }


#: The modules whose kernels the library builds; each has ``program_variants(device)``, the
#: (kernel file, build options) of every program it can ask ``get_program`` for on ``device``.
#: Named here rather than imported (they import this module); tests/test_fallback.py checks that
#: every program the library builds is among them.
PROGRAM_MODULES = (
    "normaltools.height",
    "normaltools.codec",
    "normaltools.blend",
    "normaltools.cubemap",
    "normaltools.curvature",
    "normaltools.integrate",
    "normaltools.inspect",
    "normaltools.frames",
    "normaltools.mikktspace",
    "normaltools.torus",
    "normaltools.displacement",
    "normaltools.mips",
    "normaltools.bake",
    "normaltools.shading",
    "normaltools.raycast.cast",
    "normaltools.occlusion",
    "normaltools.render.frame",
    "normaltools.blocks.encoder",
    "normaltools.io.png",
    "normaltools.bench.harness",
)


def program_variants(device) -> list[tuple[str, tuple[str, ...]]]:
    """Every program variant (kernel file, build options) the library can build on ``device``,
    in ``PROGRAM_MODULES`` order, each once: what ``normaltools info --probe`` proves.

    Options that follow the data (a BVH's stack, a mip chain's levels, a filter's taps) are
    listed for every value the library can reach; each module's ``program_variants`` says how.
    """
    import importlib

    variants = {}
    for module in PROGRAM_MODULES:
        for name, options in importlib.import_module(module).program_variants(device):
            variants.setdefault((name, tuple(options)), None)
    return list(variants)


def prove_variants(device, variants=None) -> list[tuple[str, tuple[str, ...], Verdict]]:
    """``prove_program`` of each of ``variants`` (default ``program_variants(device)``) on
    ``device``: (kernel file, options, verdict) each, kept verdicts reused."""
    variants = program_variants(device) if variants is None else variants
    return [(name, tuple(options), prove_program(device, name, options)) for name, options in variants]


def _llvm_major(device) -> int:
    """The LLVM major version a PoCL platform names in its version string, else 0."""
    import re

    match = re.search(r"LLVM (\d+)", device.platform.version)
    return int(match.group(1)) if match and "PoCL" in device.platform.version else 0


def device_info(queue=None, *, device=None) -> dict:
    """Platform, device, driver, compute units, memory and float vector widths of a device, for
    ``normaltools info`` and benchmark reports.

    Parameters
    ----------
    queue : pyopencl.CommandQueue, optional
        Its device (default the shared queue's).
    device : pyopencl.Device, optional
        This device instead.

    Returns
    -------
    dict
        Names to values; ``vector_widths`` are those the kernels try, best first
        (``vector_widths``).
    """
    if device is None:
        device = (queue if queue is not None else default_queue()).device
    return {
        "platform": device.platform.name,
        "platform_version": device.platform.version,
        "device": device.name,
        "device_version": device.version,
        "driver_version": device.driver_version,
        "compute_units": device.max_compute_units,
        "global_memory_bytes": device.global_mem_size,
        "max_allocation_bytes": device.max_mem_alloc_size,
        "native_vector_width_float": device.native_vector_width_float,
        "vector_widths": list(vector_widths(device)),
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
    return raw[offset : offset + nbytes].view(dtype).reshape(shape)


def aligned_host_array(queue, array):
    """``array``, or an aligned copy of it, for a ``USE_HOST_PTR`` buffer on ``queue``'s device.

    OpenCL lets a device copy a host-pointer buffer whose pointer is off its base address
    alignment (``CL_DEVICE_MEM_BASE_ADDR_ALIGN``: 128 bytes on both CPU runtimes here), and
    Intel's CPU runtime does, at the buffer's creation (NumPy's large arrays start 16 bytes past
    a page): 4096² heights 64 bytes off cost 200 ms there against 73 ms aligned, and 102 ms with
    this copy made first.
    PoCL uses any host pointer in place (measured: a kernel reads writes made after the buffer's
    creation at every offset), so its arrays are never copied. A read-write array's results are
    then in the copy this returns."""
    import numpy as np

    device = queue.device
    alignment = max(1, device.mem_base_addr_align // 8)
    if array.ctypes.data % alignment == 0 or "PoCL" in device.platform.version:
        return array
    copy = aligned_empty(array.shape, array.dtype)
    np.copyto(copy, array)
    return copy


def host_buffer(queue, array, *, access: str, in_place: bool):
    """``(host, buffer)``: the buffer a kernel on ``queue`` uses for the host ``array``, and the
    host array that then holds its data.

    ``access`` is ``"read"``, ``"read_write"`` or ``"write"`` (the kernel only writes: nothing is
    copied in). ``in_place`` (``zero_copy_device``: a CPU device) makes the buffer the host memory
    itself (``USE_HOST_PTR``), through ``aligned_host_array`` for an input, so ``host`` may be an
    aligned copy of ``array``; an output is used as it is. Otherwise an input is copied to the
    device (``COPY_HOST_PTR``) and an output gets a device buffer of its size. Keep ``host``
    alive until the kernels finish; ``fetch_outputs(..., in_place=in_place)`` brings what they
    wrote into it."""
    import pyopencl as cl

    mf = cl.mem_flags
    flags = {"read": mf.READ_ONLY, "read_write": mf.READ_WRITE, "write": mf.WRITE_ONLY}[access]
    if in_place:
        host = array if access == "write" else aligned_host_array(queue, array)
        return host, cl.Buffer(queue.context, flags | mf.USE_HOST_PTR, hostbuf=host)
    if access == "write":
        return array, cl.Buffer(queue.context, flags, array.nbytes)
    return array, cl.Buffer(queue.context, flags | mf.COPY_HOST_PTR, hostbuf=array)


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


if __name__ == "__main__" and sys.argv[1:] == ["--prover"]:
    sys.exit(_serve_proofs())
