"""Choosing the OpenCL device: ``NORMALTOOLS_DEVICE`` and ``--device``, their precedence over
``PYOPENCL_CTX``, the one-line error for a name that matches nothing, ``normaltools info``'s list,
and the registration of Intel's CPU runtime with the ICD loader (here and in child processes)."""

from __future__ import annotations

import gc
import json
import os
import subprocess
import sys

import pyopencl as cl
import pytest

from normaltools import runtime
from normaltools.cli.main import main
from normaltools.errors import UsageError

DEVICES = runtime.opencl_devices()


def _spec(entry):
    p, d, _ = entry
    return f"{p}:{d}"


@pytest.fixture
def no_device_choice(monkeypatch):
    monkeypatch.delenv(runtime.DEVICE_ENV, raising=False)
    monkeypatch.delenv("PYOPENCL_CTX", raising=False)


@pytest.mark.parametrize("entry", DEVICES, ids=_spec)
def test_a_device_is_found_by_its_indices_and_its_platform_name(entry):
    p, d, device = entry
    assert runtime.find_device(f"{p}:{d}") == device
    first_of_platform = next(found for found in DEVICES if found[0] == p)[2]
    assert runtime.find_device(str(p)) == first_of_platform
    word = device.platform.name.split()[0].upper()  # any case: "PORTABLE", "INTEL(R)"
    matches = [
        found
        for found in DEVICES
        if word.casefold()
        in " ".join((found[2].platform.name, found[2].platform.vendor, found[2].platform.version)).casefold()
    ]
    assert runtime.find_device(word) == matches[0][2]  # the first match in the loader's order
    assert runtime.find_device(f"{p}:{device.name.strip().lower()}") == device


def test_pocl_is_found_by_the_name_users_know():
    pocl = [device for _, _, device in DEVICES if "PoCL" in device.platform.version]
    assert pocl, "PoCL is a dependency of the package: it must be found"
    assert runtime.find_device("pocl") == pocl[0]


@pytest.mark.parametrize("spec", ["no such device", "9:0", "0:9", "pocl:no such name"])
def test_a_name_matching_nothing_lists_every_device(spec):
    with pytest.raises(UsageError) as raised:
        runtime.find_device(spec)
    message = str(raised.value)
    assert repr(spec) in message and runtime.DEVICE_ENV in message
    for entry in DEVICES:
        assert runtime.device_label(*entry) in message


@pytest.mark.parametrize("entry", DEVICES, ids=_spec)
def test_the_shared_queue_follows_the_environment_and_keeps_its_context(entry, no_device_choice, monkeypatch):
    monkeypatch.setenv(runtime.DEVICE_ENV, _spec(entry))
    queue = runtime.default_queue()
    gc.collect()
    # Intel's runtime does not count a queue's hold on its context: the runtime holds the context
    assert queue.device == entry[2] and queue.context.devices == [entry[2]]
    assert runtime.default_queue() is queue
    assert runtime.resolve_backend(None) == ("opencl", queue)


def test_normaltools_device_takes_precedence_over_pyopencl_ctx(no_device_choice, monkeypatch):
    chosen = DEVICES[-1]
    monkeypatch.setenv("PYOPENCL_CTX", "no platform has this name")  # pyopencl would fail on it
    monkeypatch.setenv(runtime.DEVICE_ENV, _spec(chosen))
    assert runtime.default_queue().device == chosen[2]


def test_pyopencl_ctx_alone_is_pyopencl_s_choice(no_device_choice, monkeypatch):
    chosen = DEVICES[-1]
    monkeypatch.setenv("PYOPENCL_CTX", _spec(chosen))
    assert runtime.default_queue().device == chosen[2]
    monkeypatch.setenv("PYOPENCL_CTX", "no platform has this name")
    with pytest.raises(Exception, match="did not match"):  # pyopencl's message, as before
        runtime.default_queue()


def test_without_a_choice_the_default_device_is_used(no_device_choice):
    default = runtime.default_device()
    assert runtime.chosen_device() == default
    assert runtime.default_queue().device == default
    # the registered platform (Intel's) only where no other device's compiler builds here
    others = [device for _, _, device in DEVICES if not runtime.registered_by_normaltools(device.platform)]
    assert not runtime.registered_by_normaltools(default.platform) or not any(
        runtime.compiler_works(device).ok for device in others
    )


def test_the_default_passes_over_the_registered_platform(monkeypatch):
    first = DEVICES[0][2]
    monkeypatch.setattr(runtime, "registered_by_normaltools", lambda platform: platform == first.platform)
    ordered = [device for _, _, device in DEVICES if device.platform != first.platform] + [first]
    # the first, in that order, whose compiler builds (a device that builds nothing is passed over)
    assert runtime.default_device() == next(device for device in ordered if runtime.compiler_works(device).ok)


def test_an_unknown_name_in_the_environment_is_a_usage_error_even_for_auto(no_device_choice, monkeypatch):
    monkeypatch.setenv(runtime.DEVICE_ENV, "no such device")
    with pytest.raises(UsageError, match="no OpenCL device matches"):
        runtime.resolve_backend(None)  # not a silent fall-back to NumPy
    assert runtime.resolve_backend("numpy") == ("numpy", None)


# --- the command line ------------------------------------------------------------------------------


@pytest.mark.parametrize("where", ["before", "after", "equals"])
def test_device_option_before_or_after_the_command(where, no_device_choice, capsys):
    chosen = DEVICES[-1]
    argv = {
        "before": ["--device", _spec(chosen), "info"],
        "after": ["info", "--device", _spec(chosen)],
        "equals": ["info", f"--device={_spec(chosen)}"],
    }[where]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert f"* {runtime.device_label(*chosen)} " in out
    for entry in DEVICES:
        assert runtime.device_label(*entry) in out
    assert runtime.DEVICE_ENV not in os.environ  # restored after the command


def test_device_option_takes_precedence_over_the_environment(no_device_choice, monkeypatch, capsys):
    monkeypatch.setenv(runtime.DEVICE_ENV, "no such device")
    assert main(["info", "--device", _spec(DEVICES[0])]) == 0
    assert f"* {runtime.device_label(*DEVICES[0])} " in capsys.readouterr().out


def test_an_unknown_device_is_one_line_and_exit_2(no_device_choice, capsys):
    assert main(["info", "--device", "no such device"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert err.startswith("normaltools info: error: no OpenCL device matches 'no such device'")
    for entry in DEVICES:
        assert runtime.device_label(*entry) in err
    assert main(["info", "--device"]) == 2


def test_info_lists_driver_and_vector_widths(no_device_choice, capsys):
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("platform: ") and "compute units: " in out and "global memory: " in out
    listed = [line for line in out.splitlines() if line[:2] in ("* ", "  ")]
    assert len(listed) == len(DEVICES) and sum(line.startswith("*") for line in listed) == 1
    for line, (_, _, device) in zip(listed, DEVICES):
        widths = ", ".join(map(str, runtime.vector_widths(device)))
        assert f"driver {device.driver_version}" in line and f"kernels try {widths})" in line
        assert f"native {device.native_vector_width_float}" in line


def test_help_states_the_precedence(capsys):
    assert main(["--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "--device NAME" in text and "NORMALTOOLS_DEVICE" in text and "PYOPENCL_CTX" in text


# --- registering Intel's runtime -------------------------------------------------------------------


def test_a_child_process_sees_the_same_devices_in_the_same_order():
    # The prover and a cluster's workers find devices by (platform, device) index.
    listing = (
        "import json; from normaltools import runtime; "
        "print(json.dumps([runtime.device_label(*e) for e in runtime.opencl_devices()]))"
    )
    child = subprocess.run([sys.executable, "-c", listing], capture_output=True, text=True, check=True)
    assert json.loads(child.stdout) == [runtime.device_label(*entry) for entry in DEVICES]


@pytest.mark.parametrize("setting", [None, "empty", "OCL_ICD_FILENAMES", "OCL_ICD_VENDORS", "vendor folder"])
def test_registration_keeps_the_user_s_icd_settings(setting, monkeypatch, tmp_path):
    library = tmp_path / "lib" / runtime.INTEL_LIBRARY
    monkeypatch.setattr(runtime, "intel_library", lambda: library)
    for name in ("OCL_ICD_FILENAMES", "OCL_ICD_VENDORS"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("OPENCL_VENDOR_PATH", str(tmp_path / "vendors"))
    if setting == "vendor folder":  # a system install already names it
        (tmp_path / "vendors").mkdir()
        (tmp_path / "vendors" / "intel.icd").write_text("/opt/intel/lib/libintelocl.so\n")
    elif setting == "empty":  # as if unset (the loader would crash at exit on an empty list)
        monkeypatch.setenv("OCL_ICD_FILENAMES", "")
    elif setting is not None:
        monkeypatch.setenv(setting, "/the/user/s/choice.so")
    runtime._register_intel_runtime()
    expected = {None: str(library), "empty": str(library), "OCL_ICD_FILENAMES": "/the/user/s/choice.so"}.get(setting)
    assert os.environ.get("OCL_ICD_FILENAMES") == expected


def test_intel_s_runtime_is_found_where_the_extra_installs_it():
    library = runtime.intel_library()
    try:
        import importlib.metadata

        installed = importlib.metadata.distribution("intel-opencl-rt")
    except importlib.metadata.PackageNotFoundError:
        assert library is None
        return
    recorded = [entry for entry in installed.files if entry.name == runtime.INTEL_LIBRARY]
    assert library is not None and library.resolve() == installed.locate_file(recorded[0]).resolve()
    assert any(device.platform.name.strip() == runtime.INTEL_PLATFORM for _, _, device in DEVICES)


def test_a_platform_without_devices_is_left_out(monkeypatch):
    class Empty:
        def get_devices(self):
            raise cl.LogicError("clGetDeviceIDs failed: DEVICE_NOT_FOUND")

    real = cl.get_platforms()
    monkeypatch.setattr(cl, "get_platforms", lambda: [Empty(), *real])
    assert [device for _, _, device in runtime.opencl_devices()] == [device for _, _, device in DEVICES]
    assert [p for p, _, _ in runtime.opencl_devices()] == [p + 1 for p, _, _ in DEVICES]


@pytest.mark.parametrize("entry", DEVICES, ids=_spec)
@pytest.mark.parametrize("offset", [0, 16, 64, 128])
def test_host_arrays_are_used_in_place_where_the_device_would_not_copy_them(entry, offset):
    # The buffer is the host array itself (writes made after its creation are in it) where the
    # array is returned as it is, and an aligned copy is returned where the device would copy
    # it (Intel's CPU runtime, off CL_DEVICE_MEM_BASE_ADDR_ALIGN).
    import numpy as np

    device = entry[2]
    context = cl.Context([device])
    queue = cl.CommandQueue(context)
    raw = runtime.aligned_empty((1024 + 64,), np.float32)
    array = raw[offset // 4 : offset // 4 + 1024]
    array[:] = np.arange(1024, dtype=np.float32)
    used = runtime.aligned_host_array(queue, array)
    np.testing.assert_array_equal(used, array)
    mf = cl.mem_flags
    buffer = cl.Buffer(context, mf.READ_ONLY | mf.USE_HOST_PTR, hostbuf=used)
    used += 1  # after the buffer's creation: seen by the kernel only where it is used in place
    seen = np.empty_like(used)
    cl.enqueue_copy(queue, seen, buffer)
    np.testing.assert_array_equal(seen, used)
    if used is array:
        assert offset % (device.mem_base_addr_align // 8) == 0 or "PoCL" in device.platform.version
    else:
        assert used.ctypes.data % 4096 == 0


@pytest.mark.parametrize("entry", DEVICES, ids=_spec)
@pytest.mark.parametrize("in_place", [True, False], ids=["in-place", "copied"])
def test_host_buffers_carry_inputs_in_and_outputs_back(entry, in_place):
    # runtime.host_buffer both ways: an input's buffer holds its values, and what the device writes
    # to a write or read-write buffer is in the returned host array after fetch_outputs.
    import numpy as np

    device = entry[2]
    context = cl.Context([device])
    queue = cl.CommandQueue(context)
    values = np.arange(1000, dtype=np.float32)
    source, source_buffer = runtime.host_buffer(queue, values.copy(), access="read", in_place=in_place)
    output = np.zeros_like(values)
    written, output_buffer = runtime.host_buffer(queue, output, access="write", in_place=in_place)
    updated, updated_buffer = runtime.host_buffer(queue, np.zeros_like(values), access="read_write", in_place=in_place)
    assert written is output
    for buffer in (output_buffer, updated_buffer):
        assert bool(buffer.flags & cl.mem_flags.USE_HOST_PTR) == in_place
        cl.enqueue_copy(queue, buffer, source_buffer)  # the device writes the values
    runtime.fetch_outputs(queue, [written, updated], [output_buffer, updated_buffer], in_place=in_place)
    for array in (source, written, updated):
        np.testing.assert_array_equal(array, values)
