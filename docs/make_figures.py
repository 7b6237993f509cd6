"""Make the pictures the README shows (run: ``python docs/make_figures.py``).

``images/brick_before_after.png``: the brick sample's height field beside the normal map that
``normaltools height2normal samples/brick.png`` makes of it (default options).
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


def main():
    from normaltools import write_image

    path = HERE / "images" / "brick_before_after.png"
    write_image(path, before_after(ROOT / "samples" / "brick.png"))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
