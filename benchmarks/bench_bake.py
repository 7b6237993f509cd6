"""Baking: MikkTSpace (OpenCL, NumPy) against the original mikktspace.c on 1M-triangle tori, and
the 2048² bake of a 1M-triangle displaced torus onto a 5k-triangle torus (BVH build, uv raster,
rays per second, total): a thin caller of ``normaltools bench --only bake``.

    python benchmarks/bench_bake.py --quick
    python benchmarks/bench_bake.py                          # docs/bake.md's figures
    python benchmarks/bench_bake.py --set bake.original_c=0  # without the C
    python benchmarks/bench_bake.py --set bake.parts=mikktspace  # MikkTSpace against the C only

The measuring lives in ``normaltools/bench/bake.py``; the original C is the tests' oracle
(``tests/oracles.py`` builds it on first use), called through ``benchmarks/mikktspace_peer.c``
(gcc -O2). Other arguments (``--out``, ``--compare``, ``--no-charts``) are the command's.
"""

import sys

from normaltools.cli.main import main

if __name__ == "__main__":
    sys.exit(main(["bench", "--only", "bake", *sys.argv[1:]]))
