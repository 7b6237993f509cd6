"""Roughness from the spread of a normal mip chain: the vMF rule on fields whose spread is known in
closed form, Filament's roughness-prefilter as an independent check of its rule, Toksvig."""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest

from normaltools import normal_mip_chain, roughness_mip_chain, spread_roughness, toksvig_exponent
from normaltools.errors import InvalidDataError, UsageError


def _checkerboard(theta, size=16):
    # Neighbouring texels tilt by ±θ about y: every 2×2 footprint averages to (0, 0, cos θ),
    # so |n̄| = cos θ exactly at every level ≥ 1.
    n = np.zeros((size, size, 3))
    sign = (np.indices((size, size)).sum(axis=0) % 2) * 2 - 1
    n[..., 0] = np.sin(theta) * sign
    n[..., 2] = np.cos(theta)
    return n.astype(np.float32)


@pytest.mark.parametrize("degrees", [2, 10, 30, 60])
@pytest.mark.parametrize("alpha", [0.0, 0.2, 0.5])
def test_vmf_rule_on_a_checkerboard_in_closed_form(degrees, alpha):
    theta = np.radians(degrees)
    chain = normal_mip_chain(_checkerboard(theta), backend="numpy")
    levels = roughness_mip_chain(chain, roughness=alpha, backend="numpy")
    # κ = (3r − r³)/(1 − r²) with r = cos θ; α'² = α² + 2/κ = α² + 2 sin²θ / (3 cos θ − cos³θ)
    c = np.cos(theta)
    expected = np.sqrt(min(1.0, alpha**2 + 2 * np.sin(theta) ** 2 / (3 * c - c**3)))
    assert levels[0].dtype == np.float32 and np.allclose(levels[0], alpha)
    for level in levels[1:]:
        assert np.allclose(level, expected, atol=2e-6), (level.ravel()[0], expected)


def test_constant_map_keeps_its_roughness_and_map_levels_average_variance():
    flat = np.broadcast_to(np.array([0.3, 0.4, np.sqrt(0.75)], np.float32), (8, 8, 3))
    chain = normal_mip_chain(flat, backend="numpy")
    for level in roughness_mip_chain(chain, roughness=0.35, backend="numpy"):
        assert np.allclose(level, 0.35, atol=1e-6)
    alpha = np.zeros((8, 8))
    alpha[:, ::2] = 0.6  # α² averages to 0.18 over every 2×2 footprint
    levels = roughness_mip_chain(chain, roughness_map=alpha, backend="numpy")
    assert np.allclose(levels[0], alpha) and np.allclose(levels[1], np.sqrt(0.18), atol=1e-6)


@pytest.mark.stability
def test_degenerate_spreads_stay_finite():
    r = np.array([0.0, 1e-9, 0.5, 1.0, 1.0 + 1e-6])
    alpha = spread_roughness(r, 0.1)
    assert np.isfinite(alpha).all() and alpha[0] == 1.0 and alpha[-1] == pytest.approx(0.1)
    assert (np.diff(alpha) <= 0).all()  # shorter averages (wider spread) are rougher
    with pytest.raises(UsageError):
        spread_roughness(r, 1.5)
    with pytest.raises(UsageError):
        spread_roughness(r, 0.1, rule="toksvig")
    with pytest.raises(InvalidDataError):
        spread_roughness([np.nan], 0.1)


def test_toksvig_exponent_closed_form():
    assert toksvig_exponent(1.0, 64.0) == pytest.approx(64.0)
    assert toksvig_exponent(0.99, 100.0) == pytest.approx(100 * 0.99 / (0.99 + 100 * 0.01))
    assert toksvig_exponent(0.0, 100.0) == 0.0


def _read_r32_dds(path):
    data = path.read_bytes()
    offset = 148 if data[84:88] == b"DX10" else 128
    assert data[84:88] != b"DX10" or int.from_bytes(data[128:132], "little") == 41  # DXGI_FORMAT_R32_FLOAT
    return np.frombuffer(data, np.float32, offset=offset)


@pytest.mark.skipif(
    shutil.which("roughness-prefilter") is None,
    reason="Filament's roughness-prefilter (Debian libfilament-tools) is not installed",
)
@pytest.mark.parametrize("degrees", [5, 20])
@pytest.mark.parametrize("alpha", [0.0, 0.5])
def test_filament_rule_matches_roughness_prefilter(tmp_path, degrees, alpha):
    from normaltools import write_image

    normals = _checkerboard(np.radians(degrees))
    write_image(tmp_path / "n.exr", normals * 0.5 + 0.5)
    subprocess.run(
        [
            "roughness-prefilter",
            "-r",
            str(alpha),
            "-f",
            "dds",
            "-c",
            "32",
            str(tmp_path / "n.exr"),
            str(tmp_path / "r.dds"),
        ],
        check=True,
        capture_output=True,
    )
    chain = normal_mip_chain(normals, backend="numpy")
    ours = roughness_mip_chain(chain, roughness=alpha, rule="filament", backend="numpy")
    vmf = roughness_mip_chain(chain, roughness=alpha, backend="numpy")
    for k in (1, 2):
        theirs = _read_r32_dds(tmp_path / f"r_{k}.dds")
        assert np.allclose(theirs, ours[k].ravel()[0], atol=2e-5), (k, theirs[:3], ours[k].ravel()[0])
        assert vmf[k].ravel()[0] > theirs[0]  # the vMF rule adds four times the variance (uncapped)


def test_filament_rule_in_closed_form_without_the_tool():
    """The Filament rule as measured from libfilament-tools' roughness-prefilter (the module
    docstring; the comparison with the tool itself runs only where it is installed): α'² =
    α² + min(1/(2κ), 0.04), κ = (3r − r³)/(1 − r²), on both sides of the cap (1/(2κ) = 0.04 at
    r ≈ 0.917) and at r = 0 (κ = 0: the cap)."""
    r = np.array([1.0, 0.999, 0.99, 0.98, 0.95, 0.9, 0.5, 0.0])
    kappa = (3 * r - r**3) / np.where(r < 1, 1 - r**2, 1.0)
    added = np.where(r < 1, np.minimum(1 / (2 * np.where(kappa > 0, kappa, 1.0)), 0.04), 0.0)
    added = np.where(r == 0, 0.04, added)
    for alpha in (0.0, 0.3):
        expected = np.sqrt(alpha**2 + added)
        np.testing.assert_allclose(spread_roughness(r, alpha, rule="filament"), expected, rtol=1e-12, atol=1e-15)
    assert (added[:5] < 0.04).all() and (added[5:] == 0.04).all()
