"""Normalization cube maps: build against its floor, lookups against normalize(), error by size: a thin caller of ``normaltools bench --only cubemap``.

    python benchmarks/bench_cubemap.py [--quick] [--out DIR] [--compare OLD.json]

The measuring lives in ``normaltools/bench/`` (``cubemap.py``).
"""

import sys

from normaltools.cli.main import main

if __name__ == "__main__":
    sys.exit(main(["bench", "--only", "cubemap", *sys.argv[1:]]))
