"""Shared fixtures: one command queue per OpenCL device, seeded random generators.

Every kernel-vs-reference test takes the ``queue`` fixture and so runs once per device found
(ids are the device names). Finding no OpenCL device is an error here, not a skip: the package
installs PoCL, so a missing device means a broken install. Set ``NORMALTOOLS_TEST_NO_OPENCL=1``
to run only the NumPy tests on a machine without one.
"""

from __future__ import annotations

import os

import numpy as np
import pytest


def _devices():
    if os.environ.get("NORMALTOOLS_TEST_NO_OPENCL") == "1":
        return []
    import pyopencl as cl

    try:
        devices = [device for platform in cl.get_platforms() for device in platform.get_devices()]
    except cl.Error as error:
        raise RuntimeError(
            f"no OpenCL platform ({error}); the install should provide PoCL "
            "(set NORMALTOOLS_TEST_NO_OPENCL=1 to test the NumPy paths only)"
        ) from error
    if not devices:
        raise RuntimeError("no OpenCL device found; the install should provide PoCL")
    return devices


_DEVICES = _devices()
_QUEUES = {}


def _device_id(device):
    return f"{device.platform.name.split()[0]}:{device.name.strip()}"


@pytest.fixture(scope="session", params=_DEVICES or [None], ids=_device_id if _DEVICES else ["no-opencl"])
def device(request):
    """One OpenCL device per parametrization, or None with ``NORMALTOOLS_TEST_NO_OPENCL=1``."""
    return request.param


def _queue_on(device):
    if device is None:
        pytest.skip("NORMALTOOLS_TEST_NO_OPENCL=1: OpenCL tests not run")
    import pyopencl as cl

    if device not in _QUEUES:
        _QUEUES[device] = cl.CommandQueue(cl.Context([device]))
    return _QUEUES[device]


#: Parameters naming a test's backend; their "numpy" case needs no device.
_BACKEND_PARAMETERS = ("backend", "run", "compute")


@pytest.fixture
def queue(request, device):
    """A command queue on one OpenCL device, shared by the whole session.

    The NumPy case of a test parametrized by backend (a ``backend``, ``run`` or ``compute``
    parameter or fixture equal to "numpy") gets None instead of a skip, so every NumPy test runs
    without a device.
    """
    callspec = getattr(request.node, "callspec", None)
    params = callspec.params if callspec is not None else {}
    if any(params.get(name) == "numpy" for name in _BACKEND_PARAMETERS):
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
