"""End to end: ``normaltools height2normal`` on a 16-bit PNG against ``oiiotool in.png -o out.png``
(pure image I/O), whole processes, with ``--png-level 1`` and ``--stream`` beside the default,
each with its CPU time and peak memory; the same conversion's steps in one process (read,
compute, write: where the time goes); and the command's peak memory on a large image.

Not part of the default run (it writes tens of MB of PNGs and takes a while): name it,
``normaltools bench --only end_to_end``. Options (``Session.options``): ``size`` (default 4096,
1024 with --quick), ``repeat`` (interleaved rounds, default 4, 2 with --quick) and
``memory_size`` (8192; 0 skips the peak-memory run).

CPU time (user + system) and peak resident memory of a process are ``/usr/bin/time``'s
(``process_usage``).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from . import harness

NAME = "end_to_end"
TITLE = "end to end: the CLI on a 16-bit PNG against oiiotool; peak memory"
IN_FULL_RUN = False

CLI = "normaltools height2normal"
OIIOTOOL = "oiiotool in.png -o out.png"
#: The in-process steps, timed inside one contender's call (their sum is that call's time).
STEPS = ("step: read_image (16-bit PNG decode)", "step: height_to_normal_map", "step: write_image (8-bit PNG encode)")


#: GNU time: it reports its child's rusage, not its own; a child of this process would carry this
#: process's resident set (exec keeps the high-water mark of the memory it replaces).
TIME = "/usr/bin/time"


def process_usage(command):
    """``(CPU seconds, peak resident bytes)`` of one command: user + system time of it and the
    processes it waited for; the largest resident set among them (per process, not summed).

    Through ``/usr/bin/time`` where it exists; else from this process's ``wait4``, whose peak is
    then at least this process's resident set when it started the command.
    """
    if os.path.exists(TIME):
        with tempfile.NamedTemporaryFile("r", suffix=".time") as report:
            subprocess.run([TIME, "-o", report.name, "-f", "%M %U %S", *command], check=True, stdout=subprocess.DEVNULL)
            peak, user, system = report.read().split()[-3:]
        return float(user) + float(system), int(peak) * 1024
    child = subprocess.Popen(command, stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(child.pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError(f"{command[0]} failed with status {os.waitstatus_to_exitcode(status)}")
    return usage.ru_utime + usage.ru_stime, usage.ru_maxrss * 1024


def peak_memory(command):
    """Peak resident memory in bytes of one command (``process_usage``)."""
    return process_usage(command)[1]


def process_contenders(commands):
    """``(contenders, usage)`` for ``harness.interleaved``: each command as a callable that runs it
    and appends its CPU seconds and peak resident bytes to ``usage[name]`` (``{"cpu_s": [...],
    "peak_bytes": [...]}``, one entry per run, warm-up runs included)."""
    usage = {name: {"cpu_s": [], "peak_bytes": []} for name in commands}

    def runner(name, command):
        def run():
            cpu, peak = process_usage(command)
            usage[name]["cpu_s"].append(cpu)
            usage[name]["peak_bytes"].append(peak)

        return run

    return {name: runner(name, command) for name, command in commands.items()}, usage


def normaltools_script():
    """The ``normaltools`` script beside this Python (else on PATH), or None."""
    return shutil.which("normaltools", path=str(Path(sys.executable).parent)) or shutil.which("normaltools")


def run(session) -> harness.Result:
    from scipy.ndimage import gaussian_filter

    import normaltools as nt

    result = harness.Result(TITLE)
    n = session.options.get("size", session.pick(1024, 4096))
    memory_size = session.options.get("memory_size", session.pick(0, 8192))
    repeats = int(session.options.get("repeat", session.pick(2, 4)))
    folder = Path(tempfile.mkdtemp(prefix="normaltools-e2e-"))
    try:
        heights = gaussian_filter(np.random.default_rng(1).random((n, n)), 3, mode="wrap")
        heights = np.rint((heights - heights.min()) / np.ptp(heights) * 65535).astype(np.uint16)
        source = nt.write_image(folder / "in.png", heights)
        script = normaltools_script()
        oiiotool = shutil.which("oiiotool", path=str(Path(sys.executable).parent)) or shutil.which("oiiotool")
        commands, outputs = {}, {}
        if script is None:
            result.skipped["normaltools height2normal"] = "the normaltools script is not installed beside Python"
        else:
            for name, extra, out in (
                (CLI, [], "out.png"),
                (f"{CLI} --png-level 1", ["--png-level", "1"], "out1.png"),
                (f"{CLI} --stream", ["--stream"], "outs.png"),
            ):
                commands[name] = [script, "height2normal", str(source), str(folder / out), "-q", "--overwrite", *extra]
                outputs[name] = folder / out
        if oiiotool is None:
            result.skipped[OIIOTOOL] = "oiiotool not found"
        else:
            commands[OIIOTOOL] = [oiiotool, str(source), "-o", str(folder / "copy.png")]
            outputs[OIIOTOOL] = folder / "copy.png"
        contenders, usage = process_contenders(commands)
        steps = {name: [] for name in STEPS}

        def in_process():  # the conversion's steps in this process: where the time goes
            started = time.perf_counter()
            loaded = nt.read_image(source)
            read = time.perf_counter()
            normals = nt.height_to_normal_map(loaded)
            computed = time.perf_counter()
            nt.write_image(folder / "p.png", normals, overwrite=True)
            written = time.perf_counter()
            for name, seconds in zip(STEPS, (read - started, computed - read, written - computed)):
                steps[name].append(seconds)

        contenders["in process: read + compute + write"] = in_process
        seconds = harness.interleaved(contenders, repeats=repeats, warmup=0, step=session.tick)
        seconds.update(steps)
        result.add_timings(seconds, work=n * n / 1e6, unit="Mpx")
        result.figures["size"] = n
        result.figures["processes"] = usage
        result.figures["output_bytes"] = {name: path.stat().st_size for name, path in outputs.items()}
        result.figures["load_average"] = os.getloadavg()[0]
        if OIIOTOOL in commands:
            base = result.timings[OIIOTOOL].median
            base_cpu = float(np.median(usage[OIIOTOOL]["cpu_s"]))
            for name in commands:
                if name != OIIOTOOL:
                    result.headline_ratio(
                        f"{name} / oiiotool copy ({n}² 16-bit PNG → 8-bit PNG)", result.timings[name].median / base
                    )
                    result.headline_ratio(
                        f"{name} CPU time / oiiotool copy's", float(np.median(usage[name]["cpu_s"])) / base_cpu
                    )
            for name in STEPS:
                result.headline_ratio(f"{name} / oiiotool copy", result.timings[name].median / base)
        if memory_size and script is not None:
            big = nt.write_image(
                folder / "big.png", np.tile(heights, (-(-memory_size // n),) * 2)[:memory_size, :memory_size]
            )
            peak = peak_memory([script, "height2normal", str(big), str(folder / "big_out.png"), "-q"])
            budget = 3 * 4 * memory_size**2 + 300 * 2**20
            result.figures["peak_memory"] = {"size": memory_size, "bytes": peak, "budget_bytes": budget}
            result.headline_ratio(f"peak memory at {memory_size}² / budget (3·4 B·pixels + 300 MB)", peak / budget)
            session.tick()
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return result
