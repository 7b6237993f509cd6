"""The OpenCL runtime: device choice, program cache, backend fallback, packaging of kernels."""

from __future__ import annotations

import importlib.metadata
import importlib.resources
import json
import logging
import os
import shutil
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import numpy as np
import pyopencl as cl
import pytest

from normaltools import runtime
from normaltools.errors import KernelUnavailableError, OpenCLUnavailableError, UsageError

_SAMPLES = Path(__file__).resolve().parent.parent / "samples"


def test_program_cache_is_keyed_by_context_file_and_options(queue):
    a = runtime.get_program(
        queue.context, "codec", runtime.build_options({"ENCODING_RGB": None, "STORAGE_FLOAT": None})
    )
    b = runtime.get_program(
        queue.context, "codec", runtime.build_options({"STORAGE_FLOAT": None, "ENCODING_RGB": None})
    )
    c = runtime.get_program(queue.context, "codec", runtime.build_options({"ENCODING_XY": None, "STORAGE_FLOAT": None}))
    assert a is b and a is not c
    other = cl.Context([queue.device])
    assert (
        runtime.get_program(other, "codec", runtime.build_options({"ENCODING_RGB": None, "STORAGE_FLOAT": None}))
        is not a
    )
    runtime.clear_program_cache()
    assert (
        runtime.get_program(
            queue.context, "codec", runtime.build_options({"ENCODING_RGB": None, "STORAGE_FLOAT": None})
        )
        is not a
    )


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
    monkeypatch.setattr(
        runtime,
        "_default_queues",
        {runtime._device_choice(): OpenCLUnavailableError("no OpenCL device could be created (simulated)")},
    )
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
    thread = threading.Thread(
        target=lambda: elsewhere.append(runtime.get_kernel(queue.context, "codec", "encode_normals", options))
    )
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
    source = (
        f'#warning "a note from the build"\n// {uuid.uuid4()}\n__kernel void k(__global float *x) {{ x[0] = 1.0f; }}\n'
    )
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
    monkeypatch.setattr(
        runtime,
        "kernel_source",
        lambda name: f'#include "value_{tag}.h"\n__kernel void k(__global float *x) {{ x[0] = VALUE; }}\n',
    )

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
    monkeypatch.setattr(
        runtime,
        "kernel_source",
        lambda name: (
            f'#warning "a note from {name}"\n// {run}\n__kernel void k(__global float *x) {{ x[0] = 1.0f; }}\n'
        ),
    )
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


# --- proofs in a child process ---------------------------------------------------------------------


@pytest.fixture
def private_verdicts(monkeypatch, tmp_path):
    """A verdict cache of the test's own (fake failures must not reach the user's cache), and a
    fresh prover and program cache, so that every proof really runs."""
    monkeypatch.setenv(runtime.CACHE_ENV, str(tmp_path / "cache"))
    monkeypatch.delenv(runtime.PROOF_ENV, raising=False)
    monkeypatch.setattr(runtime, "_verdicts", {})
    monkeypatch.setattr(runtime, "_warned", set())
    monkeypatch.setattr(runtime, "_prover", None)
    runtime.clear_program_cache()
    yield tmp_path / "cache" / "kernel-verdicts"
    if runtime._prover is not None:
        runtime._prover.close()
    runtime.clear_program_cache()


def test_a_good_program_is_proven_once_and_its_verdict_kept(queue, private_verdicts, monkeypatch):
    width, options = runtime.choose_vector_width(queue.context, "copy")
    verdict = runtime.cached_verdict(queue.device, "copy", options)
    assert verdict is not None and verdict.ok
    kept = [json.loads(path.read_text()) for path in private_verdicts.glob("*.json")]
    assert [(record["program"], record["options"], record["ok"]) for record in kept] == [("copy", list(options), True)]
    # Kept on disk: another process (here: a forgotten in-memory verdict) starts no prover.
    monkeypatch.setattr(runtime, "_verdicts", {})
    monkeypatch.setattr(runtime, "_get_prover", lambda: pytest.fail("a kept verdict was proven again"))
    assert runtime.prove_program(queue.device, "copy", options).ok


@pytest.mark.stability
def test_a_compiler_crash_in_the_child_is_a_refused_program_not_a_dead_process(queue, private_verdicts, monkeypatch):
    monkeypatch.setenv(runtime.PROOF_CRASH_ENV, "copy")
    options = runtime.build_options({"VECTOR_WIDTH": 8})
    with pytest.raises(KernelUnavailableError, match=r"kernels/copy.cl .* crashed \(SIGSEGV\)"):
        runtime.get_program(queue.context, "copy", options)
    [record] = [json.loads(path.read_text()) for path in private_verdicts.glob("*.json")]
    assert record["ok"] is False and "SIGSEGV" in record["reason"]
    # The prover is started again for the next proof, which succeeds.
    monkeypatch.delenv(runtime.PROOF_CRASH_ENV)
    assert runtime.get_program(queue.context, "copy", options).copy_words.num_args == 3


@pytest.mark.stability
def test_the_next_variant_replaces_one_that_fails_with_one_warning(queue, private_verdicts, monkeypatch, caplog):
    monkeypatch.setenv(runtime.PROOF_CRASH_ENV, "copy:-DVECTOR_WIDTH=16")
    monkeypatch.setattr(runtime, "vector_widths", lambda device: (16, 8))
    with caplog.at_level(logging.WARNING, logger="normaltools"):
        first = runtime.choose_vector_width(queue.context, "copy")
        again = runtime.choose_vector_width(queue.context, "copy")
    assert first == again == (8, ("-DVECTOR_WIDTH=8",))
    [warning] = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert "kernels/copy.cl" in warning and "-DVECTOR_WIDTH=16" in warning and "crashed (SIGSEGV)" in warning
    assert "using -DVECTOR_WIDTH=8 instead" in warning


@pytest.mark.stability
def test_when_every_variant_fails_the_error_names_each(queue, private_verdicts, monkeypatch):
    monkeypatch.setenv(runtime.PROOF_CRASH_ENV, "copy")
    monkeypatch.setattr(runtime, "vector_widths", lambda device: (16, 8))
    with pytest.raises(KernelUnavailableError) as caught:
        runtime.choose_vector_width(queue.context, "copy")
    assert caught.value.program == "copy"
    assert [reason.split(" does not run")[0] for reason in caught.value.reasons] == [
        "-DVECTOR_WIDTH=16",
        "-DVECTOR_WIDTH=8",
    ]


@pytest.mark.stability
def test_a_runaway_compiler_is_stopped_at_the_timeout(queue, private_verdicts, monkeypatch):
    monkeypatch.setenv(runtime.PROOF_HANG_ENV, "copy")
    monkeypatch.setenv(runtime.PROOF_TIMEOUT_ENV, "1.5")
    started = time.monotonic()
    verdict = runtime.prove_program(queue.device, "copy", runtime.build_options({"VECTOR_WIDTH": 8}))
    assert not verdict.ok and verdict.reason == "the device compiler ran past 1.5 s"
    assert time.monotonic() - started < 10
    assert runtime._prover._child is None  # killed, not left running


def test_a_failed_build_is_a_verdict_with_the_compilers_first_error(queue, private_verdicts):
    verdict = runtime.prove_program(queue.device, "copy", runtime.build_options({"VECTOR_WIDTH": 5}))
    assert not verdict.ok and "VECTOR_WIDTH must be 8 or 16" in verdict.reason


def test_the_verdict_follows_the_source_options_and_device_driver(queue, monkeypatch):
    key = runtime.verdict_key(queue.device, "copy", ("-DVECTOR_WIDTH=8",))
    assert key != runtime.verdict_key(queue.device, "copy", ("-DVECTOR_WIDTH=16",))
    source = runtime.kernel_source("copy")
    monkeypatch.setattr(runtime, "kernel_source", lambda name: source + "\n// edited\n")
    assert key != runtime.verdict_key(queue.device, "copy", ("-DVECTOR_WIDTH=8",))


def test_avx512_devices_under_llvm_14_get_8_lanes_and_others_16_first(monkeypatch):
    class Platform:
        def __init__(self, version):
            self.version = version

    class Device:
        def __init__(self, native, version):
            self.native_vector_width_float = native
            self.platform = Platform(version)

    pocl14 = "OpenCL 3.0 PoCL 3.0-rc2  Linux, Release, RELOC, LLVM 14.0.6, SLEEF, DISTRO, POCL_DEBUG"
    pocl17 = "OpenCL 3.0 PoCL 5.0  Linux, Release, RELOC, LLVM 17.0.6, SLEEF, DISTRO"
    monkeypatch.delenv(runtime.VECTOR_WIDTH_ENV, raising=False)
    assert runtime.vector_widths(Device(16, pocl14)) == (8,)  # AVX-512, LLVM 14: 16 lanes crash
    assert runtime.vector_widths(Device(8, pocl14)) == (16, 8)  # AVX2: two registers, measured best
    assert runtime.vector_widths(Device(16, pocl17)) == (16, 8)
    assert runtime.vector_widths(Device(16, "OpenCL 3.0 LINUX")) == (16, 8)  # not PoCL: proofs decide
    monkeypatch.setenv(runtime.VECTOR_WIDTH_ENV, "16")
    assert runtime.vector_widths(Device(16, pocl14)) == (16,)
    monkeypatch.setenv(runtime.VECTOR_WIDTH_ENV, "12")
    with pytest.raises(UsageError, match="NORMALTOOLS_VECTOR_WIDTH"):
        runtime.vector_widths(Device(8, pocl14))


def _prover_of(pid: int, within: float = 60.0) -> int:
    """The pid of process ``pid``'s prover child, once it runs."""
    deadline = time.monotonic() + within
    while time.monotonic() < deadline:
        for entry in os.listdir("/proc"):
            if not entry.isdigit():
                continue
            try:
                with open(f"/proc/{entry}/stat", encoding="utf-8") as stat:
                    parent = int(stat.read().rsplit(")", 1)[1].split()[1])
                with open(f"/proc/{entry}/cmdline", "rb") as cmdline:
                    arguments = cmdline.read().split(b"\0")
            except (OSError, ValueError, IndexError):
                continue
            if parent == pid and b"--prover" in arguments:
                return int(entry)
        time.sleep(0.05)
    pytest.fail("the prover child never started")


@pytest.mark.stability
@pytest.mark.parametrize(
    "signum, status, word", [(signal.SIGTERM, 143, "terminated"), (signal.SIGINT, 130, "interrupted")]
)
def test_a_signal_during_a_kernel_proof_ends_the_command_at_once(tmp_path, signum, status, word):
    # A compile that never ends (as PoCL's LLVM 14 runs away on some 16-lane code): the command
    # must still end within a second or two of SIGTERM or Ctrl-C, with its one line, no output
    # file and no compiler left running.
    heights = tmp_path / "h.png"
    output = tmp_path / "n.png"
    shutil.copy(_SAMPLES / "brick.png", heights)
    environment = dict(
        os.environ,
        NORMALTOOLS_CACHE_DIR=str(tmp_path / "cache"),
        NORMALTOOLS_PROOF_HANG="height",
        NORMALTOOLS_BACKEND="auto",
    )
    process = subprocess.Popen(
        [sys.executable, "-m", "normaltools", "height2normal", str(heights), str(output)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=environment,
        cwd=tmp_path,
    )  # not the checkout, whose normaltools/ is not installed
    try:
        prover = _prover_of(process.pid)
        time.sleep(0.5)  # inside the proof
        sent = time.monotonic()
        process.send_signal(signum)
        _, stderr = process.communicate(timeout=30)
        took = time.monotonic() - sent
    finally:
        process.kill()
    assert process.returncode == status
    assert took < 2.0, f"ended {took:.2f} s after the signal"
    assert stderr.decode().strip() == f"normaltools height2normal: {word}"
    assert not output.exists()
    deadline = time.monotonic() + 5
    while os.path.exists(f"/proc/{prover}") and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not os.path.exists(f"/proc/{prover}"), "the prover outlived its command"


def test_the_compilers_chatter_on_a_first_build_goes_to_the_debug_log_only(tmp_path):
    # clang inside PoCL prints "N warnings generated." on a cold build of height.cl, on the
    # process's own file descriptor 2; a command must not show it, and --debug must.
    shutil.copy(_SAMPLES / "brick.png", tmp_path / "h.png")

    def first_run(*extra):
        cold = tmp_path / f"cold{len(extra)}"  # every cache empty: PoCL's, pyopencl's, the verdicts
        environment = dict(
            os.environ,
            NORMALTOOLS_CACHE_DIR=str(cold / "normaltools"),
            XDG_CACHE_HOME=str(cold),
            POCL_CACHE_DIR=str(cold / "pocl"),
        )
        environment.pop("NORMALTOOLS_BACKEND", None)
        done = subprocess.run(
            [
                sys.executable,
                "-m",
                "normaltools",
                *extra,
                "height2normal",
                str(tmp_path / "h.png"),
                str(tmp_path / f"n{len(extra)}.png"),
            ],
            capture_output=True,
            env=environment,
            timeout=300,
            cwd=tmp_path,
        )
        assert done.returncode == 0, done.stderr
        return done.stderr.decode()

    assert first_run() == ""
    assert "proved kernels/height.cl" in first_run("--debug")


def test_what_the_prover_prints_goes_to_the_debug_log(queue, private_verdicts, monkeypatch, tmp_path, caplog):
    # The compiler's notes ("16 warnings generated.", on hosts whose builds have any) reach the
    # prover's standard error; a stand-in prover prints such a line and answers.
    stand_in = tmp_path / "prover.py"
    stand_in.write_text(
        "import json, sys\n"
        "for line in sys.stdin:\n"
        "    print('16 warnings generated.', file=sys.stderr, flush=True)\n"
        "    print(json.dumps({'ok': True}), flush=True)\n"
    )
    monkeypatch.setattr(runtime, "prover_command", lambda: [sys.executable, str(stand_in)])
    with caplog.at_level(logging.DEBUG, logger="normaltools"):
        assert runtime.prove_program(queue.device, "copy", ("-DVECTOR_WIDTH=8",)).ok
    assert any(
        r.levelno == logging.DEBUG and "proving kernels/copy.cl: 16 warnings generated." in r.getMessage()
        for r in caplog.records
    )
