"""Shared fixtures: one command queue per OpenCL device, seeded random generators.

Every test that takes the ``queue`` fixture (or ``compute``, ``session_queue``) is parametrized
over the OpenCL devices found (ids are the platform's first word and the device's name). The
device used when none is named (``runtime.default_device()``: PoCL where its compiler builds, else Intel's)
runs all of them; every other device (Intel's CPU runtime, a dependency on Linux x86-64; a GPU) runs
only the kernel-vs-reference tests, the modules marked ``kernels`` (``pytestmark``), which compare
each kernel with its NumPy reference and closed forms: what a second implementation can get
wrong. The rest (the CLI, streaming, dask, the runtime's caches) exercise host code that is the
same on every device and would double the suite's time. ``NORMALTOOLS_TEST_DEVICES=all`` runs
every test on every device.

A device whose compiler builds nothing on this machine (``runtime.compiler_works``: PoCL's LLVM 14
on a CPU newer than it, such as AMD's Zen 5) is left out, and the session's header says so and
why; the library does not use it either. ``NORMALTOOLS_FALLBACK=error`` is set for the session:
a kernel that does not run on the device under test fails its test instead of being replaced by
its NumPy reference, so a kernel test never compares the reference with itself.

Finding no OpenCL device that builds is an error here, not a skip: the package installs PoCL (and
Intel's runtime on Linux x86-64), so a missing device means a broken install. Set ``NORMALTOOLS_TEST_NO_OPENCL=1`` to run only the NumPy tests on
a machine without one.
"""

from __future__ import annotations

import os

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


def pytest_collection_modifyitems(config, items):
    """Leave the tests of unmarked modules, and the NumPy cases of every module, to the default
    device (module docstring)."""
    if os.environ.get(DEVICES_ENV) == "all" or len(_DEVICES) < 2:
        return
    kept, left = [], []
    for item in items:
        params = item.callspec.params if hasattr(item, "callspec") else {}
        device = params.get("device")
        if not any(device is candidate for candidate in _DEVICES) or device is _DEFAULT_DEVICE:
            kept.append(item)  # no device parameter (or a test's own parameter of that name)
        elif item.get_closest_marker("kernels") and not _is_numpy_case(params):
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


#: Parameters naming a test's backend; their "numpy" case needs no device.
_BACKEND_PARAMETERS = ("backend", "run", "compute")


def _is_numpy_case(params) -> bool:
    return any(params.get(name) == "numpy" for name in _BACKEND_PARAMETERS)


@pytest.fixture
def queue(request, device):
    """A command queue on one OpenCL device, shared by the whole session.

    The NumPy case of a test parametrized by backend (a ``backend``, ``run`` or ``compute``
    parameter or fixture equal to "numpy") gets None instead of a skip, so every NumPy test runs
    without a device.
    """
    callspec = getattr(request.node, "callspec", None)
    params = callspec.params if callspec is not None else {}
    if _is_numpy_case(params):
        return None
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


@pytest.fixture(params=["numpy", "opencl"])
def compute(request, device):
    """Both backends as keyword arguments: ``{"backend": "numpy"}`` (no device needed) or
    ``{"queue": queue}`` on every device, for closed-form tests that hold for either."""
    if request.param == "numpy":
        return {"backend": "numpy"}
    return {"queue": _queue_on(device)}
