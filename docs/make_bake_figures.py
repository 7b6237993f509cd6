"""Make the texture-set pictures of docs/bake.md (run: ``python docs/make_bake_figures.py``;
``--maps normal,height`` for some of them): every map of ``choices.BAKE_MAPS`` baked by
``bake_maps`` at 128² onto the sample torus (64 × 40, 5,120 triangles, the ``bake-torus`` low
mesh), from

- ``images/bake_maps_torus.png``: the plain torus tessellated finer (256 × 128);
- ``images/bake_maps_displaced_torus.png``: the torus displaced by ``samples/brick.png`` × 0.02
  along its normal (``displace_torus``, 512 × 256, exact normals), the ``bake-torus`` high mesh.

HIGH's triangles are put in four groups by their quarter of the ring (s), so that ``id`` shows
four colours; AO and thickness rays reach ``AO_DISTANCE`` (1.5). Shown as stored: normal, bent and world-normal (n + 1)/2, position as RGB, ao,
cavity and thickness grey, id its colours; height grey from its smallest to its largest value,
curvature a diverging map symmetric about 0 (blue concave, red convex).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
SIZE = 128
#: Longer than the default (0.1 of the box diagonal, 0.36 here), so that the inner ring sees the
#: other side of the tube (1.5 away across the hole) and the ao map shows it.
AO_DISTANCE = 1.5


def torus_pair(displace):
    from normaltools.displacement import displace_torus
    from normaltools.height import height_from_image
    from normaltools.io import read_image
    from normaltools.torus import measure_torus_error, tessellate_torus

    low = tessellate_torus(1.0, 0.25, segments=(64, 40))
    chord = float(measure_torus_error(low).max_distance)
    if displace:
        height = height_from_image(read_image(ROOT / "samples" / "brick.png"), channel="luminance")
        plain = tessellate_torus(1.0, 0.25, segments=(512, 256))
        displaced = displace_torus(plain, height, scale=displace)
        high = displaced.mesh
        outward, inward = float(displaced.displacement.max()), float(-displaced.displacement.min())
    else:
        high = tessellate_torus(1.0, 0.25, segments=(256, 128))
        outward = inward = 0.0
    centroids = np.asarray(high.positions, np.float64)[np.asarray(high.indices)].mean(axis=1)
    ring = np.arctan2(centroids[:, 1], centroids[:, 0]) % (2 * np.pi)
    high = high.replace(
        groups=np.minimum((ring / (np.pi / 2)).astype(np.int32), 3), group_names=("q1", "q2", "q3", "q4")
    )
    margin = 0.1 * max(outward + inward, chord) + 1e-6
    return low, high, outward + chord + margin, inward + chord + margin


def shown(name, values):
    """An (H, W, 3) float picture in [0, 1] of a map."""
    from matplotlib import colormaps

    if name in ("normal", "bent", "world-normal"):
        return (values + 1) / 2
    if name in ("position", "id"):
        return values
    if name == "height":
        low, high = float(values.min()), float(values.max())
        grey = (values - low) / (high - low if high > low else 1.0)
        return np.repeat(grey[..., None], 3, axis=2)
    if name == "curvature":
        reach = float(np.percentile(np.abs(values), 99)) or 1.0
        return colormaps["RdBu_r"](np.clip(0.5 + 0.5 * values / reach, 0, 1))[..., :3]
    return np.repeat(np.clip(values, 0, 1)[..., None], 3, axis=2)


def figure(path, title, maps, result):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    columns = 5
    rows = -(-len(maps) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(columns * 1.6, rows * 1.75), dpi=100, squeeze=False)
    for axis in axes.ravel():
        axis.axis("off")
    for axis, name in zip(axes.ravel(), maps):
        axis.imshow(shown(name, result.get(name)), interpolation="nearest")
        axis.set_title(name, fontsize=8)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv=None):
    from normaltools.choices import BAKE_MAPS
    from normaltools.texture_set import bake_maps

    argv = sys.argv[1:] if argv is None else argv
    maps = tuple(BAKE_MAPS)
    if "--maps" in argv:
        maps = tuple(argv[argv.index("--maps") + 1].split(","))
    for displace, name, title in (
        (0.0, "bake_maps_torus.png", "the torus 256 × 128 onto 64 × 40"),
        (0.02, "bake_maps_displaced_torus.png", "the torus displaced by brick.png × 0.02 onto 64 × 40"),
    ):
        low, high, front, rear = torus_pair(displace)
        result = bake_maps(low, high, SIZE, maps=maps, front=front, rear=rear, ao_rays=64, ao_distance=AO_DISTANCE)
        path = HERE / "images" / name
        figure(
            path, f"{title}, {SIZE}², {', '.join(maps) if len(maps) < len(BAKE_MAPS) else 'every map'}", maps, result
        )
        print(f"wrote {path} ({path.stat().st_size:,} bytes)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
