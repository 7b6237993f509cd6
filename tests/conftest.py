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
def queue(request):
    """A command queue on one OpenCL device, shared by the whole session."""
    if request.param is None:
        pytest.skip("NORMALTOOLS_TEST_NO_OPENCL=1: OpenCL tests not run")
    import pyopencl as cl

    device = request.param
    if device not in _QUEUES:
        _QUEUES[device] = cl.CommandQueue(cl.Context([device]))
    return _QUEUES[device]


@pytest.fixture
def rng(request):
    """A generator seeded from the test's name: reproducible, different per test."""
    seed = sum(ord(c) * (i + 1) for i, c in enumerate(request.node.nodeid)) % 2**32
    return np.random.default_rng(seed)
