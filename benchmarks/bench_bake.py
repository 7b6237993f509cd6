"""Baking: MikkTSpace (OpenCL, NumPy) against the original mikktspace.c on a 1M-triangle torus, and
the 2048² bake of a 1M-triangle displaced torus onto a 5k-triangle torus (BVH build, uv raster,
rays per second, total): a thin caller of ``normaltools bench --only bake``.

    python benchmarks/bench_bake.py --quick
    python benchmarks/bench_bake.py                          # docs/bake.md's figures
    python benchmarks/bench_bake.py --set bake.original_c=0  # without fetching and building the C

The measuring lives in ``normaltools/bench/bake.py``; the original C is compiled with gcc -O2
together with ``benchmarks/mikktspace_driver.c`` (fetching its sdist needs ``pip install 'Cython<3'
'setuptools_scm<9' setuptools wheel``, as ``.ci/run`` does). Other arguments (``--out``,
``--compare``, ``--no-charts``) are the command's.
"""

import sys

from normaltools.cli.main import main

if __name__ == "__main__":
    sys.exit(main(["bench", "--only", "bake", *sys.argv[1:]]))
