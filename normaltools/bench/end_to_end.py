"""End to end: ``normaltools height2normal`` on a 16-bit PNG against ``oiiotool in.png -o out.png``
(pure image I/O), whole processes; and the command's peak memory on a large image.

Not part of the default run (it writes tens of MB of PNGs and takes a while): name it,
``normaltools bench --only end_to_end``. Options (``Session.options``): ``size`` (default 4096,
1024 with --quick) and ``memory_size`` (8192; 0 skips the peak-memory run).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from . import harness

NAME = "end_to_end"
TITLE = "end to end: the CLI on a 16-bit PNG against oiiotool; peak memory"
IN_FULL_RUN = False


def peak_memory(command):
    """Peak resident memory in bytes of one child process (its own rusage, from wait4)."""
    child = subprocess.Popen(command, stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(child.pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError(f"{command[0]} failed with status {os.waitstatus_to_exitcode(status)}")
    return usage.ru_maxrss * 1024


def run(session) -> harness.Result:
    import normaltools as nt
    from scipy.ndimage import gaussian_filter

    result = harness.Result(TITLE)
    n = session.options.get("size", session.pick(1024, 4096))
    memory_size = session.options.get("memory_size", session.pick(0, 8192))
    folder = Path(tempfile.mkdtemp(prefix="normaltools-e2e-"))
    try:
        heights = gaussian_filter(np.random.default_rng(1).random((n, n)), 3, mode="wrap")
        heights = np.rint((heights - heights.min()) / np.ptp(heights) * 65535).astype(np.uint16)
        source = nt.write_image(folder / "in.png", heights)
        script = shutil.which("normaltools", path=str(Path(sys.executable).parent)) or shutil.which("normaltools")
        oiiotool = shutil.which("oiiotool", path=str(Path(sys.executable).parent)) or shutil.which("oiiotool")
        commands = {}
        if script is None:
            result.skipped["normaltools height2normal"] = "the normaltools script is not installed beside Python"
        else:
            commands["normaltools height2normal"] = [script, "height2normal", str(source), str(folder / "out.png"),
                                                     "-q", "--overwrite"]
        if oiiotool is None:
            result.skipped["oiiotool in.png -o out.png"] = "oiiotool not found"
        else:
            commands["oiiotool in.png -o out.png"] = [oiiotool, str(source), "-o", str(folder / "copy.png")]
        contenders = {name: (lambda c=command: subprocess.run(c, check=True, stdout=subprocess.DEVNULL))
                      for name, command in commands.items()}
        seconds = harness.interleaved(contenders, repeats=session.pick(2, 4), warmup=0, step=session.tick)
        result.add_timings(seconds, work=n * n / 1e6, unit="Mpx")
        result.figures["size"] = n
        if len(contenders) == 2:
            result.headline_ratio(f"CLI / oiiotool copy ({n}² 16-bit PNG → 8-bit PNG)",
                                  result.timings["normaltools height2normal"].median
                                  / result.timings["oiiotool in.png -o out.png"].median)
        if memory_size and script is not None:
            big = nt.write_image(folder / "big.png", np.tile(heights, (-(-memory_size // n),) * 2)[:memory_size, :memory_size])
            peak = peak_memory([script, "height2normal", str(big), str(folder / "big_out.png"), "-q"])
            budget = 3 * 4 * memory_size**2 + 300 * 2**20
            result.figures["peak_memory"] = {"size": memory_size, "bytes": peak, "budget_bytes": budget}
            result.headline_ratio(f"peak memory at {memory_size}² / budget (3·4 B·pixels + 300 MB)", peak / budget)
            session.tick()
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return result
