"""The detection sweep of ``inspect_normal_map``: maps made by ``height_to_normal_map`` from many
height fields, in both conventions, with and without an sRGB round trip, in rgb / xy / oct.
``python tests/inspect_sweep.py`` prints the detection rates; tests/test_inspect.py asserts them.
"""

from __future__ import annotations

import itertools

import numpy as np

from normaltools import height_to_normal_map, inspect_normal_map
from normaltools.inspect import linear_to_srgb, srgb_to_linear

SHAPE = (48, 64)
#: The derivative filter of each field, in turn (every filter that works with both borders).
FILTERS = ("sobel3", "central", "scharr", "prewitt", "sobel5")


def _smooth(rng, shape, width):
    rows, cols = shape
    spectrum = np.fft.fft2(rng.normal(size=shape))
    ky, kx = np.fft.fftfreq(rows)[:, None], np.fft.fftfreq(cols)[None, :]
    h = np.fft.ifft2(spectrum * np.exp(-(kx**2 + ky**2) * (np.pi * width) ** 2)).real
    return (h - h.min()) / (h.max() - h.min())


def height_fields(seed=0):
    """(name, heights, tiles, has mixed-derivative content) for the sweep."""
    rng = np.random.default_rng(seed)
    rows, cols = np.mgrid[0 : SHAPE[0], 0 : SHAPE[1]].astype(np.float64)
    fields = []
    for i in range(3):
        fields.append((f"smooth{i}", _smooth(rng, SHAPE, 6 + 3 * i), True, True))
    for a, b in ((1, 1), (2, 3), (4, 2)):
        h = np.sin(2 * np.pi * a * cols / SHAPE[1]) * np.sin(2 * np.pi * b * rows / SHAPE[0])
        fields.append((f"sinusoid{a}x{b}", (h + 1) / 2, True, True))
    bumps = np.zeros(SHAPE)
    for _ in range(6):
        r0, c0 = rng.uniform(0, SHAPE[0]), rng.uniform(0, SHAPE[1])
        dr = np.minimum(np.abs(rows - r0), SHAPE[0] - np.abs(rows - r0))
        dc = np.minimum(np.abs(cols - c0), SHAPE[1] - np.abs(cols - c0))
        bumps += np.exp(-(dr**2 + dc**2) / (2 * 4.0**2))
    fields.append(("bumps", bumps / bumps.max(), True, True))
    axis = (np.sin(2 * np.pi * 3 * cols / SHAPE[1]) + np.cos(2 * np.pi * 2 * rows / SHAPE[0]) + 2) / 4
    fields.append(("axis-aligned", axis, True, False))
    for i in range(2):  # crops of a larger field: they do not tile
        big = _smooth(rng, (3 * SHAPE[0], 3 * SHAPE[1]), 8)
        crop = big[SHAPE[0] : 2 * SHAPE[0], SHAPE[1] : 2 * SHAPE[1]]
        fields.append((f"crop{i}", (crop - crop.min()) / (crop.max() - crop.min()), False, True))
    return fields


def _damage(encoded, srgb):
    unit = encoded.astype(np.float32) / 255
    if srgb == "decoded":  # read through sRGB → linear and saved again
        unit = srgb_to_linear(unit)
    elif srgb == "encoded":  # saved through linear → sRGB
        unit = linear_to_srgb(unit)
    return np.rint(unit * 255).astype(np.uint8)


def sweep(*, seed=0, backend=None):
    """Every case with its expected and found verdicts (the random fields drawn from ``seed``)."""
    results = []
    fields = height_fields(seed)
    filters = {name: FILTERS[i % len(FILTERS)] for i, (name, *_) in enumerate(fields)}
    for (name, h, tiles, mixed), y, srgb, encoding in itertools.product(
        fields, ("opengl", "directx"), ("none", "decoded", "encoded"), ("rgb", "xy", "oct")
    ):
        border = "wrap" if tiles else "reflect"
        encoded = height_to_normal_map(
            h.astype(np.float32),
            strength=6,
            encoding=encoding,
            y=y,
            border=border,
            filter=filters[name],
            backend=backend,
        )
        if encoded.shape[2] == 2:  # written as R, G with B = 0
            encoded = np.concatenate([encoded, np.zeros_like(encoded[:, :, :1])], axis=2)
        report = inspect_normal_map(_damage(encoded, srgb), backend=backend)
        expected = {
            "convention": (y,) if mixed else ("unknown",),
            "srgb": (srgb,),
            "encoding": (encoding,) if (encoding == "rgb" or mixed) else (encoding, "xy-or-oct"),
            "tiling": ("tiles",) if tiles else ("does not tile",),
        }
        found = {key: getattr(report, key).verdict for key in expected}
        results.append({"case": f"{name}/{filters[name]}/{y}/{srgb}/{encoding}", "expected": expected, "found": found})
    return results


def rates(results):
    """Finding → (right, total), and the list of misses."""
    table, misses = {}, []
    for result in results:
        for key, allowed in result["expected"].items():
            right, total = table.get(key, (0, 0))
            ok = result["found"][key] in allowed
            table[key] = (right + ok, total + 1)
            if not ok:
                misses.append(f"{result['case']}: {key} {result['found'][key]!r}, expected {allowed}")
    return table, misses


def main():
    """Seed 0 is the sweep the thresholds were set on; seeds 1 and 2 are held out."""
    for seed in (0, 1, 2):
        table, misses = rates(sweep(seed=seed))
        print(f"seed {seed}" + (" (thresholds set on this one)" if seed == 0 else " (held out)"))
        for key, (right, total) in table.items():
            print(f"  {key:<11} {right}/{total} = {100 * right / total:.1f}%")
        for miss in misses:
            print("  miss:", miss)


if __name__ == "__main__":
    main()
