"""The blend, normal2height, curvature and inspect commands, through main() and the script."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from comparison import assert_close

from normaltools import blend_normals, decode_normals, height_to_normal_map, read_image, write_image
from normaltools.cli.main import main


@pytest.fixture
def maps(tmp_path):
    rows, cols = np.mgrid[0:40, 0:56]
    h = (np.sin(2 * np.pi * cols / 28) * np.sin(2 * np.pi * rows / 20) + 1) / 2
    base = write_image(tmp_path / "base.png", height_to_normal_map(h.astype(np.float32), strength=4))
    detail = write_image(
        tmp_path / "detail.png",
        height_to_normal_map(np.random.default_rng(0).random((8, 8)).astype(np.float32), strength=2),
    )
    directx = write_image(tmp_path / "dx.png", height_to_normal_map(h.astype(np.float32), strength=4, y="directx"))
    return tmp_path, base, detail, directx, h


def test_blend_writes_what_the_library_computes(maps):
    folder, base, detail, _, _ = maps
    out = folder / "out.png"
    assert main(["blend", str(base), str(detail), str(out), "--tile", "7", "5", "-q"]) == 0
    expected = blend_normals(decode_normals(read_image(base)), decode_normals(read_image(detail)), tile=(7, 5))
    assert_close(decode_normals(read_image(out)), expected, atol=0.01)
    assert main(["blend", str(base), str(detail), str(out)]) == 2  # exists, no --overwrite
    assert main(["blend", str(base), str(detail), str(base), "--overwrite"]) == 2  # the input
    assert main(["blend", str(base), str(folder / "missing.png"), str(folder / "x.png")]) == 1
    assert not (folder / "x.png").exists()


def test_normal2height_16_bit_prints_and_stores_scale(maps, capsys):
    folder, base, _, _, h = maps
    out = folder / "h.png"
    assert main(["normal2height", str(base), str(out), "--strength", "4", "--filter", "sobel3"]) == 0
    printed = capsys.readouterr().out
    assert "residual" in printed and "code/65535" in printed
    code = read_image(out)[:, :, 0]
    assert code.dtype == np.uint16 and code.min() == 0 and code.max() == 65535
    float_out = folder / "h.exr"
    assert main(["normal2height", str(base), str(float_out), "--strength", "4", "--filter", "sobel3", "-q"]) == 0
    heights = read_image(float_out)[:, :, 0]
    assert heights.dtype == np.float32 and abs(float(heights.mean())) < 1e-6
    low, high = float(heights.min()), float(heights.max())
    assert_close(low + (high - low) * code / 65535.0, heights, atol=(high - low) / 65535)
    assert_close(heights, h - h.mean(), atol=0.05)  # from 8-bit normals: 5% of the range
    assert main(["normal2height", str(base), str(folder / "h.jpg")]) == 2


def test_curvature_mask_and_raw(maps):
    folder, base, _, _, _ = maps
    assert main(["curvature", str(base), str(folder / "k.png"), "--scales", "1", "2", "--gain", "8", "-q"]) == 0
    mask = read_image(folder / "k.png")
    assert mask.dtype == np.uint8 and mask.shape == (40, 56, 1)
    assert main(["curvature", str(base), str(folder / "k.exr"), "-q"]) == 0
    assert read_image(folder / "k.exr").dtype == np.float32
    assert main(["curvature", str(base), str(folder / "k2.png"), "--scales", "-1"]) == 2


def test_inspect_json_and_fix(maps, capsys):
    folder, _, _, directx, _ = maps
    assert main(["inspect", str(directx), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["convention"]["verdict"] == "directx"
    fixed = folder / "fixed.png"
    assert main(["inspect", str(directx), "--fix", str(fixed)]) == 0
    assert "convention  directx" in capsys.readouterr().out
    assert main(["inspect", str(fixed), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["convention"]["verdict"] == "opengl"
    assert main(["inspect", str(directx), "--fix", str(directx)]) == 2


def test_inspect_fix_into_a_float_format_stores_what_the_format_holds(maps, capsys):
    # --fix fixed.exr of an 8-bit map failed: "cannot store 8-bit; it stores half, float".
    folder, _, _, directx, _ = maps
    fixed = folder / "fixed.exr"
    assert main(["inspect", str(directx), "--fix", str(fixed)]) == 0
    stored = read_image(fixed)
    assert stored.dtype == np.float16
    in_png = folder / "fixed.png"
    assert main(["inspect", str(directx), "--fix", str(in_png)]) == 0
    capsys.readouterr()
    # the same repaired vectors: the half-float map against the 8-bit one, within 8-bit rounding
    assert_close(decode_normals(stored), decode_normals(read_image(in_png)), atol=2 / 255)


def test_installed_script_runs_inspect(maps):
    folder, base, _, _, _ = maps
    script = Path(sys.executable).with_name("normaltools")
    assert script.exists(), "the normaltools script is not installed beside this Python"
    result = subprocess.run([str(script), "inspect", str(base)], capture_output=True, text=True, cwd=folder)
    assert result.returncode == 0 and "convention  opengl" in result.stdout


@pytest.mark.parametrize("encoding", ["rgb", "xy", "oct"])
def test_commands_read_every_encoding(tmp_path, encoding):
    rows, cols = np.mgrid[0:24, 0:30]
    h = ((np.sin(2 * np.pi * cols / 15) * np.sin(2 * np.pi * rows / 12) + 1) / 2).astype(np.float32)
    stored = height_to_normal_map(h, strength=4, encoding=encoding, bits=16)
    if stored.shape[2] == 2:
        stored = np.concatenate([stored, np.zeros_like(stored[:, :, :1])], axis=2)
    path = write_image(tmp_path / "n.png", stored)
    assert (
        main(
            [
                "normal2height",
                str(path),
                str(tmp_path / "h.exr"),
                "--encoding",
                encoding,
                "--strength",
                "4",
                "--filter",
                "sobel3",
                "-q",
            ]
        )
        == 0
    )
    heights = read_image(tmp_path / "h.exr")[:, :, 0]
    assert_close(heights, h - h.mean(), atol=2e-3)
    assert main(["curvature", str(path), str(tmp_path / "k.exr"), "--encoding", encoding, "-q"]) == 0
    assert main(["inspect", str(path), "--json"]) == 0


def test_normal2height_metadata_in_the_file(maps):
    import OpenImageIO as oiio

    folder, base, _, _, _ = maps
    for name in ("h.png", "h.tif"):
        assert main(["normal2height", str(base), str(folder / name), "--bits", "16", "-q"]) == 0
        spec = oiio.ImageInput.open(str(folder / name)).spec()
        description = spec.getattribute("ImageDescription")
        assert description.startswith("normaltools height: h = ")
