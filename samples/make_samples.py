"""Make the sample height fields in this folder (run: ``python samples/make_samples.py``).

- ``brick.png``: a tileable brick wall in the spirit of the Cg Tutorial's — running bond, bevelled
  bricks standing out of mortar grooves, a little surface grain; 256×256, 16-bit.
- ``bump.png``: one Gaussian bump in the middle of a flat field; 128×128, 16-bit (clamp borders).
- ``sinusoid.png``: h = ½ + ½·sin(2πc/32)·sin(2πr/16), periodic; 128×128, 16-bit.

Everything is seeded and deterministic; the files are small enough to keep in the repository.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def brick_wall(size=256, brick=(32, 64), mortar=3, bevel=5, seed=7):
    """Heights in [0, 1]: bricks at ~0.9 with bevelled edges, mortar at ~0.15."""
    from scipy.ndimage import gaussian_filter

    rows, cols = np.mgrid[0:size, 0:size].astype(np.float64)
    course = rows // brick[0]
    offset = np.where(course % 2 == 1, brick[1] / 2, 0.0)  # running bond
    local_r = rows % brick[0]
    local_c = (cols + offset) % brick[1]
    # distance to the nearest mortar line, inside the brick
    edge = np.minimum.reduce([local_r, brick[0] - 1 - local_r, local_c, brick[1] - 1 - local_c])
    inside = np.clip((edge - mortar + 1) / bevel, 0.0, 1.0)
    profile = inside * inside * (3 - 2 * inside)  # smoothstep bevel
    rng = np.random.default_rng(seed)
    grain = gaussian_filter(rng.standard_normal((size, size)), 1.5, mode="wrap")
    grain /= np.abs(grain).max()
    # each brick sits at a slightly different height
    brick_id = (course * 131 + (cols + offset) // brick[1]).astype(np.int64)
    lift = np.random.default_rng(seed + 1).uniform(-0.04, 0.04, brick_id.max() + 1)[brick_id]
    heights = 0.15 + (0.75 + lift) * profile + 0.03 * grain
    return np.clip(heights, 0.0, 1.0)


def gaussian_bump(size=128, sigma=14.0):
    rows, cols = np.mgrid[0:size, 0:size].astype(np.float64)
    centre = (size - 1) / 2
    return 0.1 + 0.8 * np.exp(-((rows - centre) ** 2 + (cols - centre) ** 2) / (2 * sigma**2))


def sinusoid(size=128, periods=(16, 32)):
    rows, cols = np.mgrid[0:size, 0:size].astype(np.float64)
    return 0.5 + 0.5 * np.sin(2 * np.pi * cols / periods[1]) * np.sin(2 * np.pi * rows / periods[0])


SAMPLES = {"brick.png": brick_wall, "bump.png": gaussian_bump, "sinusoid.png": sinusoid}


def to_unorm16(heights):
    return np.rint(np.clip(heights, 0, 1) * 65535).astype(np.uint16)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out-dir", default=str(HERE), help="where to write (default: this folder)")
    args = parser.parse_args(argv)
    from normaltools import write_image

    for name, make in SAMPLES.items():
        path = Path(args.out_dir) / name
        write_image(path, to_unorm16(make()))
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
