"""Tangent frames on the torus: error against the analytic frame versus time: a thin caller of ``normaltools bench --only frames``.

    python benchmarks/bench_frames.py [--quick] [--out DIR] [--compare OLD.json]

The measuring lives in ``normaltools/bench/`` (``frames.py``).
"""

import sys

from normaltools.cli.main import main

if __name__ == "__main__":
    sys.exit(main(["bench", "--only", "frames", *sys.argv[1:]]))
