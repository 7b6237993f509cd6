"""Height → normal speed and accuracy: a thin caller of ``normaltools bench --only height``.

    python benchmarks/bench_height.py                 # filters × backend, peers, fused RGBA8 vs floor
    python benchmarks/bench_height.py --quick
    python benchmarks/bench_height.py --set height.fused_size=4096 --set height.size=2048
    python benchmarks/bench_height.py --end-to-end    # the CLI on a 16-bit PNG vs oiiotool; peak memory

The measuring lives in ``normaltools/bench/height.py`` (and ``end_to_end.py``); other arguments
(``--out``, ``--compare``, ``--no-charts``) are the command's.
"""

import sys

from normaltools.cli.main import main

if __name__ == "__main__":
    argv = sys.argv[1:]
    workload = "end_to_end" if "--end-to-end" in argv else "height"
    sys.exit(main(["bench", "--only", workload, *(a for a in argv if a != "--end-to-end")]))
