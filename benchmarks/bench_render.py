"""The renderer (BVH builds, primary and shadow rays against Embree, shading, the whole frame) and
the tessellation a render needs (frame time against screen-space error, ``--segments auto``): a
thin caller of ``normaltools bench --only rendering tessellation``.

    python benchmarks/bench_render.py --quick
    python benchmarks/bench_render.py --set rendering.size=1024        # docs/render.md's frame

The measuring lives in ``normaltools/bench/rendering.py`` and ``tessellation.py``; other arguments
(``--out``, ``--compare``, ``--no-charts``) are the command's.
"""

import sys

from normaltools.cli.main import main

if __name__ == "__main__":
    sys.exit(main(["bench", "--only", "rendering", "tessellation", *sys.argv[1:]]))
