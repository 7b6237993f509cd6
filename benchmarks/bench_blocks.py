"""GPU block formats (BC5 fast/normal, BC5s, BC3n, BC1, BC7/EAC/ASTC where installed): a thin
caller of ``normaltools bench --only blocks``.

    python benchmarks/bench_blocks.py --quick
    python benchmarks/bench_blocks.py --set blocks.size=4096            # docs/blocks.md's size
    python benchmarks/bench_blocks.py --set blocks.size=1024 --set blocks.best=1   # + quality best

Error (mean, p99, max angle) against bits per texel, encode and decode throughput, the peers found
(etcpak, quicktex, nvcompress as a process), our encoder fed their 8-bit x, y, and a full mip
chain's cost against level 0. The measuring lives in ``normaltools/bench/blocks.py``; other
arguments (``--out``, ``--compare``, ``--no-charts``) are the command's.
"""

import sys

from normaltools.cli.main import main

if __name__ == "__main__":
    sys.exit(main(["bench", "--only", "blocks", *sys.argv[1:]]))
