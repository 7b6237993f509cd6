"""Shared fixtures: one command queue per OpenCL device, the backends under test, seeded random
generators.

Every test that takes the ``queue`` fixture (or ``session_queue``) is parametrized over the OpenCL
devices found (ids are the platform's first word and the device's name). A test that holds for
either backend takes the ``backend`` fixture instead: a ``Backend`` whose ``options`` are the
library's keyword arguments, ``{"backend": "numpy"}`` once (no device needed) and
``{"queue": queue}`` on every device (ids ``numpy`` and ``opencl-<device>``).

The device used when none is named (``runtime.default_device()``: PoCL where its compiler builds,
else Intel's) runs all of them; every other device (Intel's CPU runtime, a dependency on Linux
x86-64; a GPU) runs only the OpenCL cases of the kernel-vs-reference tests, the modules marked
``kernels`` (``pytestmark``), which compare each kernel with its NumPy reference and closed forms:
what a second implementation can get wrong. The rest (the CLI, streaming, dask, the runtime's
caches) exercise host code that is the same on every device and would double the suite's time.
``NORMALTOOLS_TEST_DEVICES=all`` runs every test on every device.

A device whose compiler builds nothing on this machine (``runtime.compiler_works``: PoCL's LLVM 14
on a CPU newer than it, such as AMD's Zen 5) is left out, and the session's header says so and
why; the library does not use it either. ``NORMALTOOLS_FALLBACK=error`` is set for the session:
a kernel that does not run on the device under test fails its test instead of being replaced by
its NumPy reference, so a kernel test never compares the reference with itself.

Finding no OpenCL device that builds is an error here, not a skip: the package installs PoCL (and
Intel's runtime on Linux x86-64), so a missing device means a broken install. Set
``NORMALTOOLS_TEST_NO_OPENCL=1`` to run only the NumPy tests on a machine without one: every
``queue`` test and ``backend`` OpenCL case is then skipped, every NumPy case runs.
"""

from __future__ import annotations

import os
from typing import NamedTuple

import numpy as np
import pytest

#: ``all``: every device runs every test (default: other devices run the ``kernels`` modules).
DEVICES_ENV = "NORMALTOOLS_TEST_DEVICES"

os.environ["NORMALTOOLS_FALLBACK"] = "error"  # module docstring; test_fallback.py sets it back


def _devices():
    """The devices under test, the default one, and (device, reason) for each one left out."""
    if os.environ.get("NORMALTOOLS_TEST_NO_OPENCL") == "1":
        return [], None, []
    import pyopencl as cl

    from normaltools import runtime  # first: it registers Intel's runtime before pyopencl looks

    try:
        devices = [device for _, _, device in runtime.opencl_devices()]
    except cl.Error as error:
        raise RuntimeError(
            f"no OpenCL platform ({error}); the install should provide PoCL "
            "(set NORMALTOOLS_TEST_NO_OPENCL=1 to test the NumPy paths only)"
        ) from error
    if not devices:
        raise RuntimeError("no OpenCL device found; the install should provide PoCL")
    verdicts = [(device, runtime.compiler_works(device)) for device in devices]
    left_out = [(device, verdict.reason) for device, verdict in verdicts if not verdict.ok]
    devices = [device for device, verdict in verdicts if verdict.ok]
    if not devices:
        raise RuntimeError(
            "no OpenCL device builds programs here: "
            + "; ".join(f"{_device_id(device)}: {reason}" for device, reason in left_out)
        )
    chosen = runtime.chosen_device()  # NORMALTOOLS_DEVICE's, else the default
    if chosen not in devices:
        raise RuntimeError(f"the chosen device {_device_id(chosen)} builds no program here")
    return devices, next(device for device in devices if device == chosen), left_out


def _device_id(device):
    return f"{device.platform.name.split()[0]}:{device.name.strip()}"


_DEVICES, _DEFAULT_DEVICE, _LEFT_OUT = _devices()
_QUEUES = {}  # device → (context, queue): Intel's runtime ties a queue's context to its object


def pytest_report_header(config):
    lines = [
        f"OpenCL devices under test: {', '.join(map(_device_id, _DEVICES)) or 'none'}"
        + (f" (default {_device_id(_DEFAULT_DEVICE)})" if _DEFAULT_DEVICE is not None else "")
    ]
    lines += [
        f"left out: {_device_id(device)}: its compiler builds nothing here ({reason})" for device, reason in _LEFT_OUT
    ]
    return lines


class BackendCase(NamedTuple):
    """One parameter of the ``backend`` fixture: a backend and, for OpenCL, its device."""

    name: str
    device: object = None


_BACKEND_CASES = [BackendCase("numpy")] + [BackendCase("opencl", device) for device in _DEVICES or [None]]


def _backend_case_id(case: BackendCase) -> str:
    return (
        case.name
        if case.name == "numpy"
        else f"opencl-{_device_id(case.device) if case.device is not None else 'no-opencl'}"
    )


def _device_and_backend(item):
    """The devices an item runs on (the ``device`` fixture's, the ``backend`` fixture's) and its
    ``backend`` case, from the fixtures' own parameters (a test's own parameter of either name
    is neither)."""
    params = item.callspec.params if hasattr(item, "callspec") else {}
    case = params.get("backend") if "backend" in item.fixturenames else None
    case = case if any(case is candidate for candidate in _BACKEND_CASES) else None
    devices = [params.get("device") if "device" in item.fixturenames else None, case.device if case else None]
    return [device for device in devices if any(device is candidate for candidate in _DEVICES)], case


def pytest_collection_modifyitems(config, items):
    """Leave the tests of unmarked modules, and the NumPy cases of every module, to the default
    device (module docstring)."""
    if os.environ.get(DEVICES_ENV) == "all" or len(_DEVICES) < 2:
        return
    kept, left = [], []
    for item in items:
        devices, case = _device_and_backend(item)
        if all(device is _DEFAULT_DEVICE for device in devices):
            kept.append(item)  # the default device, or none
        elif item.get_closest_marker("kernels") and not (case is not None and case.name == "numpy"):
            kept.append(item)
        else:
            left.append(item)
    if left:
        config.hook.pytest_deselected(items=left)
        items[:] = kept


@pytest.fixture(scope="session", params=_DEVICES or [None], ids=_device_id if _DEVICES else ["no-opencl"])
def device(request):
    """One OpenCL device per parametrization, or None with ``NORMALTOOLS_TEST_NO_OPENCL=1``."""
    return request.param


def _queue_on(device):
    if device is None:
        pytest.skip("NORMALTOOLS_TEST_NO_OPENCL=1: OpenCL tests not run")
    import pyopencl as cl

    if device not in _QUEUES:
        context = cl.Context([device])
        _QUEUES[device] = context, cl.CommandQueue(context)
    return _QUEUES[device][1]


@pytest.fixture
def queue(device):
    """A command queue on one OpenCL device, shared by the whole session (skips without a device)."""
    return _queue_on(device)


@pytest.fixture(scope="session")
def session_queue(device):
    """The same queue for fixtures of a wider scope (skips without a device)."""
    return _queue_on(device)


@pytest.fixture
def rng(request):
    """A generator seeded from the test's name: reproducible, different per test."""
    seed = sum(ord(c) * (i + 1) for i, c in enumerate(request.node.nodeid)) % 2**32
    return np.random.default_rng(seed)


class Backend(NamedTuple):
    """The backend a ``backend`` test runs on, as the library's keyword arguments choose it."""

    #: "numpy" or "opencl".
    name: str
    #: The command queue on the device under test; None for NumPy.
    queue: object = None

    @property
    def options(self) -> dict:
        """``{"backend": "numpy"}`` or ``{"queue": queue}``: what to pass a library function."""
        return {"backend": "numpy"} if self.name == "numpy" else {"queue": self.queue}


@pytest.fixture(params=_BACKEND_CASES, ids=_backend_case_id)
def backend(request) -> Backend:
    """NumPy once, needing no device, and OpenCL on every device (module docstring), for tests
    that hold for either backend: call the library with ``**backend.options``."""
    case = request.param
    if case.name == "numpy":
        return Backend("numpy")
    return Backend("opencl", _queue_on(case.device))
