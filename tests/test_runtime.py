"""The OpenCL runtime: device choice, program cache, backend fallback, packaging of kernels."""

from __future__ import annotations

import importlib.metadata
import importlib.resources
import logging
import time
import uuid

import numpy as np
import pyopencl as cl
import pytest

from normaltools import runtime
from normaltools.errors import OpenCLUnavailableError, UsageError


def test_program_cache_is_keyed_by_context_file_and_options(queue):
    a = runtime.get_program(queue.context, "codec", runtime.build_options({"ENCODING_RGB": None, "STORAGE_FLOAT": None}))
    b = runtime.get_program(queue.context, "codec", runtime.build_options({"STORAGE_FLOAT": None, "ENCODING_RGB": None}))
    c = runtime.get_program(queue.context, "codec", runtime.build_options({"ENCODING_XY": None, "STORAGE_FLOAT": None}))
    assert a is b and a is not c
    other = cl.Context([queue.device])
    assert runtime.get_program(other, "codec", runtime.build_options({"ENCODING_RGB": None, "STORAGE_FLOAT": None})) is not a
    runtime.clear_program_cache()
    assert runtime.get_program(queue.context, "codec", runtime.build_options({"ENCODING_RGB": None, "STORAGE_FLOAT": None})) is not a


def test_build_options_are_stable():
    assert runtime.build_options({"B": 2, "A": None}) == ("-DA", "-DB=2")


def test_kernels_are_package_data():
    folder = importlib.resources.files("normaltools.kernels")
    for name in ("common.h", "height.cl", "codec.cl", "copy.cl"):
        assert folder.joinpath(name).is_file()


def test_no_top_level_cli_or_kernels_package_is_installed():
    files = importlib.metadata.files("normaltools") or []
    tops = {str(f).split("/")[0] for f in files if not str(f).startswith("..")}
    assert "cli" not in tops and "kernels" not in tops


def test_copy_kernel_moves_the_bytes(queue, rng):
    """The benchmark's memory floor must really copy what it claims to."""
    width, options = runtime.choose_vector_width(queue.context, "copy")
    source = rng.random(width * 37, dtype=np.float32)
    mf = cl.mem_flags
    src = cl.Buffer(queue.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=source)
    dst = cl.Buffer(queue.context, mf.WRITE_ONLY, source.nbytes)
    kernel = runtime.get_kernel(queue.context, "copy", "copy_words", options)
    kernel(queue, (37,), None, src, dst, np.int32(37))
    target = np.empty(source.size, np.uint32)
    cl.enqueue_copy(queue, target, dst)
    assert (target == source.view(np.uint32)).all()


def test_backend_choice(queue, monkeypatch):
    assert runtime.resolve_backend("numpy") == ("numpy", None)
    assert runtime.resolve_backend("opencl", queue) == ("opencl", queue)
    assert runtime.resolve_backend(None, queue)[0] == "opencl"
    monkeypatch.setenv(runtime.BACKEND_ENV, "numpy")
    assert runtime.resolve_backend(None) == ("numpy", None)
    # an explicit queue wins over the environment: kernel tests cannot silently test NumPy
    assert runtime.resolve_backend(None, queue) == ("opencl", queue)
    assert runtime.resolve_backend("numpy", queue) == ("numpy", None)
    monkeypatch.setenv(runtime.BACKEND_ENV, "gpu")
    with pytest.raises(UsageError, match="NORMALTOOLS_BACKEND must be one of"):
        runtime.resolve_backend(None)
    with pytest.raises(UsageError, match="backend must be one of"):
        runtime.resolve_backend("cuda")


def test_without_a_device_auto_falls_back_once_and_opencl_fails(monkeypatch, caplog):
    monkeypatch.setattr(runtime, "_default_queues", {
        runtime._device_choice(): OpenCLUnavailableError("no OpenCL device could be created (simulated)")})
    monkeypatch.setattr(runtime, "_warned_fallback", False)
    with caplog.at_level(logging.WARNING, logger="normaltools"):
        assert runtime.resolve_backend("auto") == ("numpy", None)
        assert runtime.resolve_backend(None) == ("numpy", None)
    assert caplog.text.count("using the NumPy reference") == 1
    with pytest.raises(OpenCLUnavailableError, match="simulated"):
        runtime.resolve_backend("opencl")
    assert not runtime.opencl_available()
    from normaltools import height_to_normal

    normals = height_to_normal(np.zeros((3, 3), np.float32))  # still works, in NumPy
    assert normals.dtype == np.float32


def test_kernels_are_cached_per_thread(queue):
    import threading

    options = runtime.build_options({"ENCODING_RGB": None, "STORAGE_FLOAT": None})
    here = runtime.get_kernel(queue.context, "codec", "encode_normals", options)
    assert runtime.get_kernel(queue.context, "codec", "encode_normals", options) is here
    elsewhere = []
    thread = threading.Thread(target=lambda: elsewhere.append(
        runtime.get_kernel(queue.context, "codec", "encode_normals", options)))
    thread.start()
    thread.join()
    assert elsewhere[0] is not here


def test_device_info(queue):
    info = runtime.device_info(queue)
    assert info["compute_units"] >= 1 and info["device"] and info["platform"]


def test_a_build_log_of_a_good_build_is_logged_not_warned(queue, monkeypatch, caplog):
    # PoCL's clang notes on good builds (AVX ABI remarks on CPUs without AVX-512) used to reach
    # every command's stderr as pyopencl's CompilerWarning.
    import warnings

    # A source of its own each run: a build from a cached binary has nothing to say.
    source = (f'#warning "a note from the build"\n// {uuid.uuid4()}\n'
              '__kernel void k(__global float *x) { x[0] = 1.0f; }\n')
    monkeypatch.setattr(runtime, "kernel_source", lambda name: source)
    monkeypatch.setenv(runtime.PROOF_ENV, "off")  # the prover child reads the real kernels
    runtime.clear_program_cache()
    try:
        with warnings.catch_warnings(record=True) as shown, caplog.at_level(logging.DEBUG, logger="normaltools"):
            warnings.simplefilter("always")
            program = runtime.get_program(queue.context, "a_noted_build", ())
    finally:
        runtime.clear_program_cache()
    assert program.k.num_args == 1
    assert not [w for w in shown if issubclass(w.category, cl.CompilerWarning)]
    assert any("a note from the build" in record.getMessage() for record in caplog.records)


def test_a_cached_program_follows_a_changed_header(queue, monkeypatch, tmp_path):
    # Programs are kept as binaries on disk (pyopencl's cache): editing an included header (as
    # common.h is included by every kernel) must rebuild, not load the old binary.
    monkeypatch.setattr(runtime, "kernels_dir", lambda: str(tmp_path))
    monkeypatch.setenv(runtime.PROOF_ENV, "off")  # the prover child reads the real kernels
    tag = uuid.uuid4().hex
    monkeypatch.setattr(runtime, "kernel_source", lambda name: (
        f'#include "value_{tag}.h"\n__kernel void k(__global float *x) {{ x[0] = VALUE; }}\n'))

    def value_built():
        runtime.clear_program_cache()
        try:
            program = runtime.get_program(queue.context, "header_test", ())
        finally:
            runtime.clear_program_cache()
        out = cl.Buffer(queue.context, cl.mem_flags.WRITE_ONLY, 4)
        program.k(queue, (1,), None, out)
        result = np.empty(1, np.float32)
        cl.enqueue_copy(queue, result, out)
        return float(result[0])

    header = tmp_path / f"value_{tag}.h"
    header.write_text("#define VALUE 1.5f\n")
    assert value_built() == 1.5
    assert value_built() == 1.5  # from the cache
    header.write_text("#define VALUE 2.5f\n")
    assert value_built() == 2.5


@pytest.mark.parametrize("device", ["present", "missing"])
def test_the_queue_prepared_in_the_background_is_the_one_used(monkeypatch, device):
    # height2normal starts PoCL in a thread while its input decodes: default_queue() must wait
    # for that thread and give its queue, or raise what it met, exactly as if made in place.
    import threading

    made = []
    started = threading.Event()

    def default_context():
        started.wait(5)  # slow, as PoCL's start is
        made.append(threading.current_thread().name)
        if device == "missing":
            raise RuntimeError("no platform (simulated)")
        return real_context

    real_context = cl.Context([runtime.chosen_device()])
    monkeypatch.setattr(runtime, "_default_context", default_context)
    monkeypatch.setattr(runtime, "_default_queues", {})
    monkeypatch.setattr(runtime, "_preparing", None)
    monkeypatch.setattr(runtime, "_warned_fallback", False)
    runtime.prepare_default_queue()  # returns before the context exists
    assert made == []
    runtime.prepare_default_queue()  # a second call starts nothing more
    started.set()
    if device == "present":
        queue = runtime.default_queue()
        assert queue.context == real_context
        assert runtime.resolve_backend("auto") == ("opencl", queue)
    else:
        with pytest.raises(OpenCLUnavailableError, match="simulated"):
            runtime.default_queue()
        assert runtime.resolve_backend("auto") == ("numpy", None)
    assert made == ["normaltools-opencl-start"]


def test_backend_names_are_checked_without_a_device(monkeypatch):
    monkeypatch.setenv(runtime.BACKEND_ENV, "cuda")
    with pytest.raises(UsageError, match="NORMALTOOLS_BACKEND"):
        runtime.backend_name(None)
    with pytest.raises(UsageError, match="backend must be one of"):
        runtime.backend_name("gpu")
    monkeypatch.delenv(runtime.BACKEND_ENV)
    assert runtime.backend_name(None) == "auto"
    assert runtime.backend_name("numpy") == "numpy"


def test_builds_in_several_threads_keep_their_notes_to_the_log(queue, monkeypatch):
    # catch_warnings is process-wide: overlapping builds in a threaded batch let a build note
    # escape as a CompilerWarning (seen in tests of --jobs and dask's threads).
    import threading
    import warnings

    run = uuid.uuid4().hex
    monkeypatch.setenv(runtime.PROOF_ENV, "off")  # the prover child reads the real kernels
    monkeypatch.setattr(runtime, "kernel_source", lambda name: (
        f'#warning "a note from {name}"\n// {run}\n__kernel void k(__global float *x) {{ x[0] = 1.0f; }}\n'))
    built_program = runtime._built_program
    inside, most = [], []

    def slow_build(*args):  # a build as long as a cold one, with the GIL released meanwhile
        inside.append(1)
        most.append(len(inside))
        time.sleep(0.05)
        try:
            return built_program(*args)
        finally:
            inside.pop()

    monkeypatch.setattr(runtime, "_built_program", slow_build)
    runtime.clear_program_cache()
    barrier = threading.Barrier(4)

    def build(k):
        barrier.wait()
        runtime.get_program(queue.context, f"threaded_{k}", ())

    try:
        with warnings.catch_warnings(record=True) as shown:
            warnings.simplefilter("always")
            threads = [threading.Thread(target=build, args=(k,)) for k in range(4)]
            for thread in threads:
                thread.start()
            for thread in threads:
                thread.join()
    finally:
        runtime.clear_program_cache()
    assert not [w for w in shown if issubclass(w.category, cl.CompilerWarning)]
    assert max(most) == 1  # one build at a time: their catch_warnings windows never overlap
