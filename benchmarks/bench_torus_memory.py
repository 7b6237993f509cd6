"""Peak memory of ``normaltools torus`` per output format:
``python benchmarks/bench_torus_memory.py [--segments 2000 1000] [--backend numpy]``.

Each run is a fresh process (the CLI's ``main`` on one format); its peak resident set size comes
from ``wait4``. A run with 8 x 8 segments gives the baseline (interpreter, NumPy, OpenImageIO,
OpenCL when used), subtracted from the others. Printed per format: the peak above the baseline,
in MB and in bytes per vertex, beside the mesh's own bytes (float32 positions, normals, uv,
tangents and int32 indices) and the budget 3 x mesh + 100 MB.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

CHILD = "import sys; from normaltools.cli.main import main; sys.exit(main(sys.argv[1:]))"


def peak_rss(argv) -> tuple[float, float]:
    """(peak RSS in bytes, seconds) of one CLI run in a child process."""
    started = time.perf_counter()
    child = subprocess.Popen([sys.executable, "-c", CHILD, *argv], stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(child.pid, 0)
    child.returncode = os.waitstatus_to_exitcode(status)
    if child.returncode != 0:
        raise SystemExit(f"{' '.join(argv)}: exit {child.returncode}")
    return usage.ru_maxrss * 1024.0, time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--segments", type=int, nargs=2, default=(2000, 1000))
    parser.add_argument("--backend", default="numpy")
    parser.add_argument("--formats", nargs="+", default=[".glb", ".gltf", ".ply", ".obj"])
    args = parser.parse_args()
    ns, nt = args.segments
    vertices = (ns + 1) * (nt + 1)
    mesh_bytes = vertices * (12 + 12 + 8 + 16) + 2 * ns * nt * 3 * 4
    with tempfile.TemporaryDirectory() as folder:
        base, _ = peak_rss(
            ["torus", os.path.join(folder, "b.glb"), "--segments", "8", "8", "--backend", args.backend, "-q"]
        )
        print(
            f"{vertices:,} vertices, mesh {mesh_bytes / 1e6:.0f} MB ({mesh_bytes / vertices:.0f} B/vertex), "
            f"baseline RSS {base / 1e6:.0f} MB, backend {args.backend}; "
            f"budget 3 x mesh + 100 MB = {(3 * mesh_bytes + 100e6) / 1e6:.0f} MB\n"
        )
        print("| format | peak above baseline | per vertex | × mesh | time |")
        print("|---|---|---|---|---|")
        for extension in args.formats:
            target = os.path.join(folder, "t" + extension)
            peak, seconds = peak_rss(["torus", target, "--segments", str(ns), str(nt), "--backend", args.backend, "-q"])
            os.unlink(target)
            extra = peak - base
            print(
                f"| {extension} | {extra / 1e6:.0f} MB | {extra / vertices:.0f} B | "
                f"{extra / mesh_bytes:.2f} | {seconds:.1f} s |"
            )


if __name__ == "__main__":
    main()
