"""One large image by tiles on a LocalCluster (issue 13): a thin caller of ``normaltools bench
--only cluster``.

    python benchmarks/bench_cluster.py                  # 8192² 16-bit tiled TIFF → 8-bit tiled TIFF
    python benchmarks/bench_cluster.py --size 16384 --repeat 1 --backend opencl

``--size``, ``--tile``, ``--repeat``, ``--backend`` (the workers', default numpy) and ``--sample``
become ``--set cluster.KEY=VALUE``; other arguments (``--quick``, ``--out``, ``--compare``,
``--no-charts``) are the command's. The measuring, and what the per-tile costs mean, live in
``normaltools/bench/cluster.py``.
"""

import argparse
import sys

from normaltools.cli.main import main

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--size", type=int)
    parser.add_argument("--tile", type=int)
    parser.add_argument("--repeat", type=int)
    parser.add_argument("--backend", choices=("numpy", "opencl"))
    parser.add_argument("--sample", type=int)
    args, rest = parser.parse_known_args()
    settings = [f"cluster.{key}={value}" for key, value in vars(args).items() if value is not None]
    sys.exit(
        main(["bench", "--only", "cluster", *(item for setting in settings for item in ("--set", setting)), *rest])
    )
