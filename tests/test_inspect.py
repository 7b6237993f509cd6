"""inspect_normal_map: the curl kernel vs its reference, the detection sweep, special inputs,
the JSON report and the repair."""

from __future__ import annotations

import json

import numpy as np
import pytest
from comparison import assert_close
from inspect_sweep import height_fields, rates, sweep

from normaltools import height_to_normal_map, inspect_normal_map, repair_normal_map
from normaltools.inspect import curl_energies, curl_terms, linear_to_srgb, srgb_to_linear

pytestmark = pytest.mark.kernels  # kernels against references: run on every device (conftest.py)


@pytest.mark.parametrize("shape", [(33, 45), (1, 1), (1, 9), (7, 1), (3, 3), (16, 40)])
def test_curl_kernel_matches_reference(queue, rng, shape):
    normals = rng.normal(size=shape + (3,)).astype(np.float32)
    normals[..., 2] = np.abs(normals[..., 2]) + 0.3
    normals.reshape(-1, 3)[::7] = (0.3, 0.1, -0.2)  # some steep texels, masked
    a, b, valid = curl_terms(normals, queue=queue)
    ra, rb, rvalid = curl_terms(normals, backend="numpy")
    assert (valid == rvalid).all()
    assert_close(a, ra, atol=1e-5, rtol=1e-5)
    assert_close(b, rb, atol=1e-5, rtol=1e-5)
    sums = curl_energies(normals, queue=queue)
    expected = curl_energies(normals, backend="numpy")
    assert sums.shape == (shape[0], 4) and sums.dtype == np.float64
    assert_close(sums, expected, rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("seed", [0, 1], ids=["tuning-seed", "held-out-seed"])
def test_detection_sweep(capsys, seed):
    """Every finding on maps the project makes; a miss may only be "unknown", never wrong."""
    results = sweep(seed=seed)
    table, misses = rates(results)
    with capsys.disabled():
        print()
        for key, (right, total) in table.items():
            print(f"inspect sweep, seed {seed}: {key:<11} {right}/{total} = {100 * right / total:.1f}%")
    assert table["convention"][0] == table["convention"][1]
    assert table["srgb"][0] == table["srgb"][1]
    assert table["encoding"][0] >= 0.95 * table["encoding"][1]
    assert table["tiling"][0] >= 0.95 * table["tiling"][1]
    for result in results:
        for key, found in result["found"].items():
            if found not in result["expected"][key]:
                assert found in ("unknown", "xy-or-oct"), (result["case"], key, found)


def test_axis_aligned_map_is_unknown_convention():
    name, h, _, mixed = [f for f in height_fields() if f[0] == "axis-aligned"][0]
    report = inspect_normal_map(height_to_normal_map(h.astype(np.float32), strength=6))
    assert report.convention.verdict == "unknown" and report.convention.confidence < 0.5


def test_grey_and_noise_are_not_normal_maps(rng):
    grey = rng.integers(0, 255, (20, 30), dtype=np.uint8)
    assert inspect_normal_map(grey).encoding.verdict == "not a normal map"
    noise = rng.integers(0, 255, (20, 30, 3), dtype=np.uint8)
    report = inspect_normal_map(noise)
    assert report.encoding.verdict == "not a normal map"
    assert report.convention.verdict == "unknown"


@pytest.mark.stability
@pytest.mark.parametrize("shape", [(1, 1), (1, 7), (5, 1), (2, 2)])
def test_tiny_maps_give_finite_unknowns(shape):
    flat = np.zeros(shape + (3,), np.uint8) + np.array([128, 128, 255], np.uint8)
    report = inspect_normal_map(flat)
    assert report.convention.verdict == "unknown"
    text = report.to_json()
    assert "NaN" not in text and "Infinity" not in text


def test_statistics_and_json_schema(rng):
    h = height_fields()[0][1].astype(np.float32)
    eight = height_to_normal_map(h, strength=6)
    sixteen = eight.astype(np.uint16) * 257  # 8-bit data in a 16-bit file
    report = inspect_normal_map(sixteen)
    assert report.statistics.figures["effective_bits"] == 8
    assert inspect_normal_map(height_to_normal_map(h, strength=6, bits=16)).statistics.figures["effective_bits"] == 16
    data = json.loads(report.to_json())
    assert set(data) == {"convention", "srgb", "encoding", "tiling", "statistics"}
    for finding in data.values():
        assert set(finding) == {"verdict", "confidence", "figures"}
        assert 0 <= finding["confidence"] <= 1
    stats = data["statistics"]["figures"]
    assert sum(stats["length_histogram"]["counts"]) == h.size
    flipped = eight.copy()
    flipped[:4, :, 2] = 60  # z < 0 in the first four rows
    assert inspect_normal_map(flipped).statistics.figures["fraction_z_negative"] == pytest.approx(4 / h.shape[0])


@pytest.mark.parametrize("srgb", ["none", "decoded", "encoded"])
def test_repair_restores_the_opengl_map(srgb):
    h = height_fields()[1][1].astype(np.float32)
    truth = height_to_normal_map(h, strength=6)
    damaged = height_to_normal_map(h, strength=6, y="directx").astype(np.float32) / 255
    damaged = {"none": damaged, "decoded": srgb_to_linear(damaged), "encoded": linear_to_srgb(damaged)}[srgb]
    damaged = np.rint(damaged * 255).astype(np.uint8)
    report = inspect_normal_map(damaged)
    assert (report.convention.verdict, report.srgb.verdict) == ("directx", srgb)
    fixed = repair_normal_map(damaged, report)
    assert fixed.dtype == np.uint8 and fixed.shape == truth.shape
    # sRGB round trips lose low bits in 8 bits: the repaired codes are within a few steps
    limit = 2 if srgb == "none" else 12  # renormalizing and mirroring green move codes by a step
    assert np.abs(fixed.astype(int) - truth.astype(int)).max() <= limit
    assert inspect_normal_map(fixed).convention.verdict == "opengl"


@pytest.mark.stability
def test_zero_length_and_negative_z_texels_stay_finite():
    h = height_fields()[0][1].astype(np.float32)
    stored = height_to_normal_map(h, strength=6)
    stored[5:9, 5:9] = (128, 128, 128)  # no direction
    stored[20:22, :] = (128, 128, 0)  # z = −1
    report = inspect_normal_map(stored)
    text = report.to_json()
    assert "NaN" not in text and "Infinity" not in text
    assert report.convention.verdict == "opengl"  # the masked texels do not hide the answer
    assert report.statistics.figures["fraction_z_negative"] > 0
    fixed = repair_normal_map(stored, report)
    assert fixed.dtype == np.uint8 and fixed.shape == stored.shape


def test_float_and_sixteen_bit_maps(rng):
    h = height_fields()[2][1].astype(np.float32)
    for bits in (16, "half", "float"):
        for y in ("opengl", "directx"):
            report = inspect_normal_map(height_to_normal_map(h, strength=6, bits=bits, y=y))
            assert (report.convention.verdict, report.encoding.verdict, report.srgb.verdict) == (y, "rgb", "none")


def test_the_convention_is_unknown_below_an_energy_ratio_of_three():
    """The documented rule (docs/normalmaps.md): the convention is decided only where one
    reading's curl energy is at least 3 times the other's (|asymmetry| ≥ 0.5, since the ratio is
    (1 + |d|)/(1 − |d|)). The maps add the slopes of an OpenGL map of h1 and a DirectX map of
    a·h2 (exact: the sum of two height fields' slopes), so the ratio runs from about 5 to 1.2 as
    a grows, through the band between 1.5 and 3 a looser threshold would decide."""
    from scipy import ndimage

    from normaltools import encode_normals, height_to_normal, inspect_normal_map

    def field(seed):
        noise = np.random.default_rng(seed).normal(size=(96, 96))
        return (ndimage.gaussian_filter(noise, 4, mode="wrap") * 40).astype(np.float32)

    base = height_to_normal(field(1), strength=1, backend="numpy")
    ratios = []
    for a in (0.4, 0.5, 0.6, 0.7, 1.0, 1.3):
        other = height_to_normal(a * field(2), strength=1, y="directx", backend="numpy")
        slopes = base[..., :2] / base[..., 2:] + other[..., :2] / other[..., 2:]
        normals = np.concatenate([slopes, np.ones_like(slopes[..., :1])], axis=-1)
        normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
        image = encode_normals(normals.astype(np.float32), bits=16, backend="numpy")
        finding = inspect_normal_map(image, backend="numpy").convention
        ratio, asymmetry = finding.figures["energy_ratio"], finding.figures["asymmetry"]
        assert ratio == pytest.approx((1 + abs(asymmetry)) / (1 - abs(asymmetry)), rel=1e-6)
        expected = "unknown" if ratio < 3 else ("opengl" if asymmetry > 0 else "directx")
        assert finding.verdict == expected, (a, ratio)
        ratios.append(ratio)
    assert max(ratios) > 3 and any(1.5 < ratio < 3 for ratio in ratios), ratios


@pytest.mark.parametrize("ratio, verdict", [(1.2, "tiles"), (1.7, "unknown"), (2.4, "does not tile")])
def test_the_tiling_verdict_follows_the_seam_ratio_thresholds(ratio, verdict):
    """docs/normalmaps.md: a seam ratio up to 1.5 tiles, from 2 does not, between is unknown. The
    map tilts along the columns only (every row the same: the row seam is 0), angle 0 at column 0,
    α at column 1, then up to (ratio + 1)·α at column W − 2 and back to ratio·α at W − 1: the
    seam is a chord of ratio·α against neighbour chords of α, a ratio of
    sin(ratio·α/2)/sin(α/2) in closed form."""
    from normaltools import encode_normals

    alpha, width = 0.05, 24
    angles = np.concatenate([[0.0], np.linspace(alpha, (ratio + 1) * alpha, width - 2), [ratio * alpha]])
    row = np.stack([np.sin(angles), np.zeros(width), np.cos(angles)], axis=-1)
    image = encode_normals(np.tile(row, (16, 1, 1)).astype(np.float32), bits=16, backend="numpy")
    finding = inspect_normal_map(image, backend="numpy").tiling
    exact = np.sin(ratio * alpha / 2) / np.sin(alpha / 2)
    assert finding.figures["seam_ratio_columns"] == pytest.approx(exact, rel=2e-3)
    assert finding.figures["seam_ratio_rows"] == 1.0
    assert finding.verdict == verdict
