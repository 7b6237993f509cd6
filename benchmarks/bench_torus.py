"""Torus tessellation (triangles vs error) and displacement normals (convergence): a thin caller of ``normaltools bench --only tessellation displacement``.

    python benchmarks/bench_torus.py [--quick] [--out DIR] [--compare OLD.json]

The measuring lives in ``normaltools/bench/`` (``tessellation.py`` ``displacement.py``).
"""

import sys

from normaltools.cli.main import main

if __name__ == "__main__":
    sys.exit(main(["bench", "--only", "tessellation", "displacement", *sys.argv[1:]]))
