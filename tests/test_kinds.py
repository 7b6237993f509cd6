"""Wrong-kind inputs and lossy normal-map outputs (normaltools/kinds.py): one warning line, the
command still runs; with --strict an error, nothing written."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from normaltools import encode_normals, height_to_normal, write_image
from normaltools.cli.main import main
from normaltools.errors import InvalidDataError
from normaltools.kinds import check_kind, check_normal_map_output, image_kind


def _heights(size=64):
    rows, cols = np.mgrid[0:size, 0:size]
    return (0.5 + 0.25 * np.sin(2 * np.pi * cols / 16) * np.cos(2 * np.pi * rows / 32)).astype(np.float32)


def _albedo(size=64, seed=1):
    """A brick wall's colours: red-brown bricks, grey mortar, a little noise."""
    rng = np.random.default_rng(seed)
    rows, cols = np.mgrid[0:size, 0:size]
    mortar = ((rows % 16) < 2) | (((cols + 8 * ((rows // 16) % 2)) % 32) < 2)
    colour = np.where(mortar[..., None], [0.75, 0.72, 0.68], [0.70, 0.33, 0.25]) + rng.normal(0, 0.04, (size, size, 3))
    return np.rint(np.clip(colour, 0, 1) * 255).astype(np.uint8)


def _normal_map(encoding="rgb"):
    normals = height_to_normal(_heights(), strength=8, backend="numpy")
    encoded = encode_normals(normals, encoding=encoding, bits=8, backend="numpy")
    if encoded.shape[2] == 2:
        encoded = np.concatenate([encoded, np.zeros_like(encoded[:, :, :1])], axis=2)
    return encoded


KINDS = {
    "grey": (lambda: np.rint(_heights() * 255).astype(np.uint8)[:, :, None], "height"),
    "grey+alpha": (lambda: np.dstack([np.rint(_heights() * 255).astype(np.uint8)] * 2), "height"),
    "grey as rgb": (lambda: np.dstack([np.rint(_heights() * 255).astype(np.uint8)] * 3), "height"),
    "float grey": (lambda: _heights()[:, :, None], "height"),
    "albedo": (_albedo, "colour"),
    "albedo rgba": (lambda: np.dstack([_albedo(), np.full((64, 64), 255, np.uint8)]), "colour"),
    "rgb normal map": (_normal_map, "normal map"),
    "xy normal map": (lambda: _normal_map("xy"), "normal map"),
    "red to yellow, no blue": (
        lambda: np.dstack(
            [
                np.full((64, 64), 220, np.uint8),
                np.tile(np.arange(64, dtype=np.uint8) * 4, (64, 1)),
                np.zeros((64, 64), np.uint8),
            ]
        ),
        "colour",
    ),
}


@pytest.mark.parametrize("name", KINDS)
def test_image_kind(name):
    make, kind = KINDS[name]
    assert image_kind(make()) == kind


def test_check_kind_warns_once_or_raises_when_strict(caplog):
    with caplog.at_level(logging.WARNING, logger="normaltools"):
        assert check_kind(_albedo(), "height", name="wall.png") == "colour"
        assert check_kind(_heights(), "height", name="h.exr") == "height"
    assert [r.getMessage() for r in caplog.records] == [
        "wall.png: looks like a colour image, not a grey height map; its luminance is taken as the height"
    ]
    with pytest.raises(InvalidDataError, match=r"^n\.png: looks like a normal map, not a height map .*refused"):
        check_kind(_normal_map(), "height", name="n.png", strict=True)
    with pytest.raises(InvalidDataError, match=r"^a\.png: looks like a colour image, not a normal map"):
        check_kind(_albedo(), "normal map", name="a.png", strict=True)
    check_kind(_normal_map(), "normal map", name="n.png", strict=True)


@pytest.mark.parametrize("name", ["out.jpg", "OUT.JPEG"])
def test_a_jpeg_normal_map_output_is_lossy(name, caplog):
    with caplog.at_level(logging.WARNING, logger="normaltools"):
        check_normal_map_output(name)
        check_normal_map_output("out.png")
    assert len(caplog.records) == 1 and caplog.records[0].getMessage().startswith(f"{name}: JPEG is lossy")
    with pytest.raises(InvalidDataError, match="refused"):
        check_normal_map_output(name, strict=True)


@pytest.fixture
def files(tmp_path):
    write_image(tmp_path / "albedo.png", _albedo())
    write_image(tmp_path / "normal.png", _normal_map())
    write_image(tmp_path / "height.png", np.rint(_heights() * 65535).astype(np.uint16))
    return tmp_path


def _stderr_lines(capsys):
    return [line for line in capsys.readouterr().err.splitlines() if line]


@pytest.mark.parametrize(
    "arguments, expected",
    [
        (["height2normal", "albedo.png", "out.png"], "albedo.png: looks like a colour image"),
        (["height2normal", "normal.png", "out.png"], "normal.png: looks like a normal map, not a height map"),
        (["height2normal", "height.png", "out.jpg"], "out.jpg: JPEG is lossy"),
        (
            ["preview", "--size", "16", "albedo.png", "out.png"],
            "albedo.png: looks like a colour image, not a normal map",
        ),
        (["blend", "normal.png", "albedo.png", "out.png"], "albedo.png: looks like a colour image, not a normal map"),
        (["blend", "normal.png", "normal.png", "out.jpg"], "out.jpg: JPEG is lossy"),
    ],
    ids=[
        "height2normal-albedo",
        "height2normal-normal-map",
        "height2normal-jpeg",
        "preview-albedo",
        "blend-albedo",
        "blend-jpeg",
    ],
)
def test_wrong_kinds_warn_in_one_line_and_run_or_are_refused_when_strict(
    files, capsys, monkeypatch, arguments, expected
):
    monkeypatch.chdir(files)
    assert main([*arguments, "-q"]) == 0
    lines = _stderr_lines(capsys)
    assert len(lines) == 1 and lines[0].startswith(expected), lines
    output = files / arguments[-1]
    assert output.is_file()
    output.unlink()
    before = {p.name: p.read_bytes() for p in files.iterdir()}
    assert main([*arguments, "-q", "--strict"]) == 1
    lines = _stderr_lines(capsys)
    assert len(lines) == 1 and expected in lines[0] and lines[0].endswith("refused (strict)"), lines
    assert {p.name: p.read_bytes() for p in files.iterdir()} == before  # nothing written, inputs untouched


def test_right_kinds_say_nothing(files, capsys, monkeypatch):
    monkeypatch.chdir(files)
    assert main(["height2normal", "height.png", "n2.png", "-q", "--strict"]) == 0
    assert main(["preview", "normal.png", "p.png", "--size", "16", "-q", "--strict"]) == 0
    assert main(["blend", "normal.png", "n2.png", "b.png", "-q", "--strict"]) == 0
    assert _stderr_lines(capsys) == []


def _zarr_store(path, image, chunks):
    import zarr

    array = zarr.create_array(store=str(path), shape=image.shape, chunks=chunks, dtype=image.dtype)
    array[...] = image
    return path


@pytest.mark.parametrize(
    "source, target",
    [("albedo.png", "out.zarr"), ("albedo.zarr", "out.zarr"), ("normal.zarr", "out.tif")],
    ids=["png-to-zarr", "zarr-to-zarr", "normal-map-zarr-to-tiff"],
)
def test_a_tiled_conversion_warns_or_refuses_the_wrong_kind_too(files, capsys, monkeypatch, source, target):
    """A conversion by tiles (a zarr store in or out) tells the input's kind from its first tiles,
    as the whole and the banded conversions do from the image and its top rows."""
    monkeypatch.chdir(files)
    _zarr_store(files / "albedo.zarr", _albedo(), (32, 32, 3))
    _zarr_store(files / "normal.zarr", _normal_map(), (32, 32, 3))
    looks = "a normal map, not a height map" if source.startswith("normal") else "a colour image"
    assert main(["height2normal", source, target, "-q"]) == 0
    lines = _stderr_lines(capsys)
    assert len(lines) == 1 and lines[0].startswith(f"{source}: looks like {looks}"), lines
    assert (files / target).exists()
    assert main(["height2normal", source, "again" + target[3:], "-q", "--strict"]) == 1
    lines = _stderr_lines(capsys)
    assert len(lines) == 1 and lines[0].endswith("refused (strict)"), lines
    assert not (files / ("again" + target[3:])).exists()


def test_a_tiled_kind_check_reads_only_the_first_tiles(files, capsys, monkeypatch):
    """The kind comes from the store's top-left chunks: with a corrupt chunk at the far corner,
    --strict refuses the colour image for its kind before any task reaches that chunk."""
    monkeypatch.chdir(files)
    image = np.tile(_albedo(), (8, 8, 1))  # 512 × 512
    store = _zarr_store(files / "big.zarr", image, (64, 64, 3))
    corner = [p for p in store.rglob("*") if p.is_file() and p.parts[-3:] == ("7", "7", "0")]
    assert len(corner) == 1, sorted(p.relative_to(store) for p in store.rglob("*"))
    corner[0].write_bytes(b"not a chunk")
    assert main(["height2normal", "big.zarr", "out.zarr", "-q", "--strict"]) == 1
    lines = _stderr_lines(capsys)
    assert len(lines) == 1 and "looks like a colour image" in lines[0] and lines[0].endswith("refused (strict)")


def test_a_tiled_conversion_on_a_scheduler_warns_too(files, capsys, monkeypatch):
    """--scheduler sends a TIFF by tiles to the workers: the kind is told on the client first."""
    monkeypatch.chdir(files)
    write_image(files / "albedo.tif", _albedo())
    assert main(["height2normal", "albedo.tif", "out.tif", "-q", "--strict", "--scheduler", "local:1"]) == 1
    lines = [line for line in _stderr_lines(capsys) if "albedo.tif" in line]
    assert len(lines) == 1 and "looks like a colour image" in lines[0] and lines[0].endswith("refused (strict)")
    assert not (files / "out.tif").exists()


def test_a_batch_on_a_scheduler_refuses_the_wrong_kind_per_file(files, capfd, monkeypatch):
    """A batch on --scheduler converts each file whole in a worker, through the same check: with
    --strict the colour image is refused (its line comes back to the client), the height map
    converts."""
    monkeypatch.chdir(files)
    arguments = ["height2normal", "albedo.png", "height.png", "--out-dir", "out", "-q", "--strict"]
    assert main([*arguments, "--scheduler", "local:1"]) == 1
    err = capfd.readouterr().err
    assert "albedo.png: looks like a colour image, not a grey height map; refused (strict)" in err
    assert sorted(path.name for path in (files / "out").iterdir()) == ["height_normal.png"]
