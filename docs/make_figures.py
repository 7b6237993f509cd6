"""Make every picture in docs/images (run: ``python docs/make_figures.py``; ``--no-bench`` for the
brick picture alone).

``images/brick_before_after.png``: the brick sample's height field beside the normal map that
``normaltools height2normal samples/brick.png`` makes of it (default options). Every chart, and
``images/bench.json`` with their data: the full benchmark run, ``normaltools bench --out
docs/images`` (several minutes; see docs/benchmarks.md).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def before_after(height_path, gap=8):
    from normaltools import height_to_normal_map, read_image

    heights = read_image(height_path)
    normals = height_to_normal_map(heights)
    grey = np.rint(heights[:, :, 0].astype(np.float64) / np.iinfo(heights.dtype).max * 255).astype(np.uint8)
    grey = np.repeat(grey[:, :, np.newaxis], 3, axis=2)
    spacer = np.full((grey.shape[0], gap, 3), 255, np.uint8)
    return np.concatenate([grey, spacer, normals], axis=1)


def main(argv=None):
    import sys

    from normaltools import write_image
    from normaltools.cli.main import main as normaltools

    argv = sys.argv[1:] if argv is None else argv
    path = HERE / "images" / "brick_before_after.png"
    write_image(path, before_after(ROOT / "samples" / "brick.png"))
    print(f"wrote {path}")
    if "--no-bench" not in argv:
        return normaltools(["bench", "--out", str(HERE / "images")])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
