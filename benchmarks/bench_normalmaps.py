"""The normal-map operations (blend, normal → height, curvature, inspect; the FFT choice; Filament's
``normal-blending`` peer where installed): a thin caller of ``normaltools bench --only normalmaps``.

    python benchmarks/bench_normalmaps.py --quick
    python benchmarks/bench_normalmaps.py --set normalmaps.size=4096    # docs/normalmaps.md's size

Errors against closed forms where one is defined, OpenCL against the NumPy reference, interleaved.
The measuring lives in ``normaltools/bench/normalmaps.py``; other arguments (``--out``,
``--compare``, ``--no-charts``) are the command's.
"""

import sys

from normaltools.cli.main import main

if __name__ == "__main__":
    sys.exit(main(["bench", "--only", "normalmaps", *sys.argv[1:]]))
