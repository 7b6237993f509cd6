"""``normaltools convert`` and the texture outputs of ``height2normal``: round trips through
DDS and KTX2, mips unit and seamless, roughness beside the map, refusals before any work."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from normaltools import (
    decode_normals,
    decode_texture,
    encode_normals,
    height_to_normal,
    read_image,
    read_texture,
    write_image,
)
from normaltools.blocks import QUALITIES, TEXTURE_FORMATS
from normaltools.cli import texture_output
from normaltools.cli.main import main
from normaltools.vectors import angle_degrees


def _tiling_normals(shape=(48, 40)):
    r, c = np.mgrid[0 : shape[0], 0 : shape[1]]
    v = np.stack(
        [0.4 * np.sin(2 * np.pi * c / shape[1]), 0.3 * np.cos(2 * np.pi * 2 * r / shape[0]), np.ones(shape)], axis=-1
    )
    return (v / np.linalg.norm(v, axis=-1, keepdims=True)).astype(np.float32)


@pytest.fixture
def normal_png(tmp_path):
    return write_image(tmp_path / "n.png", encode_normals(_tiling_normals(), bits=16))


def _digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_cli_names_agree_with_the_library():
    assert texture_output.FORMAT_NAMES == tuple(TEXTURE_FORMATS)
    assert texture_output.QUALITY_NAMES == tuple(QUALITIES)
    from normaltools.mips import MIP_FILTERS

    assert texture_output.MIP_FILTER_NAMES == tuple(MIP_FILTERS)


@pytest.mark.parametrize("extension", [".dds", ".ktx2"])
@pytest.mark.parametrize(
    "format,bound",
    [("bc5", 1.0), ("bc5s", 1.0), ("bc3n", 2.0), ("bc1", 6.0), ("rgba8", 0.5), ("rg16", 0.01), ("rgba16f", 0.1)],
)
def test_image_to_texture_to_image_round_trip(tmp_path, normal_png, format, bound, extension):
    before = _digest(normal_png)
    texture = tmp_path / f"t{extension}"
    assert main(["convert", str(normal_png), str(texture), "--format", format, "--mips", "-q"]) == 0
    assert _digest(normal_png) == before
    back = tmp_path / "back.png"
    assert main(["convert", str(texture), str(back), "--bits", "16", "-q"]) == 0
    original = decode_normals(read_image(normal_png))
    error = angle_degrees(original, decode_normals(read_image(back)))
    assert error.max() <= bound, error.max()


def test_mips_are_unit_seamless_and_renormalized(tmp_path, normal_png):
    path = tmp_path / "t.ktx2"
    assert main(["convert", str(normal_png), str(path), "--format", "rg16", "--mips", "-q"]) == 0
    texture = read_texture(path)
    assert len(texture.levels) == 6  # 48×40 → 24×20 → 12×10 → 6×5 → 3×2 → 1×1
    original = decode_normals(read_image(normal_png))
    from normaltools import normal_mip_chain

    chain = normal_mip_chain(original, backend="numpy")
    for k, (level, truth) in enumerate(zip(texture.levels, chain)):
        h, w = level.shape[:2]
        normals = decode_texture(level, format="rg16", height=h, width=w)
        # every stored texel is unit within 16-bit quantization, along the renormalized average
        assert np.allclose(np.linalg.norm(normals, axis=-1), 1, atol=1e-4)
        assert angle_degrees(normals, truth).max() <= 0.01, k
    # Seamless with wrap: the chain of the tile shifted by 8 columns is the shifted chain, code
    # for code, at every level the shift divides (the seam is an ordinary place).
    shifted_png = write_image(tmp_path / "shifted.png", np.roll(read_image(normal_png), 8, axis=1))
    shifted_path = tmp_path / "s.ktx2"
    assert main(["convert", str(shifted_png), str(shifted_path), "--format", "rg16", "--mips", "-q"]) == 0
    for k, (level, moved) in enumerate(zip(texture.levels[:4], read_texture(shifted_path).levels)):
        assert np.array_equal(moved, np.roll(level, 8 >> k, axis=1)), k


def test_flip_y_and_input_encoding(tmp_path):
    n = _tiling_normals((16, 12))
    xy = write_image(
        tmp_path / "xy.png",
        np.concatenate([encode_normals(n, encoding="xy", bits=16), np.zeros((16, 12, 1), np.uint16)], axis=2),
    )
    out = tmp_path / "flipped.png"
    assert main(["convert", str(xy), str(out), "--input-encoding", "xy", "--flip-y", "--bits", "16", "-q"]) == 0
    flipped = decode_normals(read_image(out))
    assert angle_degrees(flipped, n * np.array([1, -1, 1], np.float32)).max() < 0.01


def test_block_texture_converts_back(tmp_path, normal_png):
    dds = tmp_path / "t.dds"
    assert main(["convert", str(normal_png), str(dds), "-q"]) == 0  # bc5 by default
    assert read_texture(dds).format == "bc5"
    ktx2 = tmp_path / "t.ktx2"
    assert main(["convert", str(dds), str(ktx2), "--format", "bc5s", "-q"]) == 0
    again = read_texture(ktx2)
    normals = decode_texture(again.levels[0], format="bc5s", height=again.height, width=again.width)
    assert angle_degrees(normals, decode_normals(read_image(normal_png))).max() < 1.5


def test_height2normal_writes_textures_with_roughness(tmp_path):
    rows, cols = np.mgrid[0:32, 0:32]
    heights = write_image(tmp_path / "h.png", np.rint((np.sin(cols / 3.0) * 0.5 + 0.5) * 65535).astype(np.uint16))
    out = tmp_path / "h.dds"
    assert (
        main(
            [
                "height2normal",
                str(heights),
                str(out),
                "--mips",
                "--quality",
                "fast",
                "--roughness",
                "0.2",
                "--strength",
                "2",
                "-q",
            ]
        )
        == 0
    )
    texture = read_texture(out)
    assert texture.format == "bc5" and len(texture.levels) == 6
    expected = height_to_normal(read_image(heights), strength=2)
    level0 = decode_texture(texture.levels[0], format="bc5", height=32, width=32)
    assert angle_degrees(level0, expected).mean() < 0.5
    roughness = read_texture(tmp_path / "h_roughness.dds")
    assert roughness.format == "r8" and len(roughness.levels) == 6
    assert (roughness.levels[0] == round(0.2 * 255)).all()
    assert roughness.levels[1].mean() > roughness.levels[0].mean() + 1  # the ripple's spread adds roughness
    from normaltools import normal_mip_chain, spread_roughness
    from normaltools.mips import spread_lengths

    chain = normal_mip_chain(expected, backend="numpy")
    for k in (1, 2, 3):  # the file carries the rule applied to the chain's spread, rounded to 8 bits
        truth = np.rint(spread_roughness(spread_lengths(chain[k]), 0.2) * 255)
        assert np.abs(roughness.levels[k][..., 0].astype(int) - truth).max() <= 1


@pytest.mark.parametrize(
    "arguments,message",
    [
        (["--format", "bc5", "--encoding", "rgb"], "contradicts"),
        (["--format", "rgba8", "--bits", "16"], "contradicts"),
        (["--bits", "8"], "contradicts"),  # bc5 by default: a block format fixes its precision
        (["--format", "astc4x4"], "ktx2"),
        (["--roughness", "2"], "[0, 1]"),
        (["--roughness-out", "x_r.dds"], "needs --roughness"),
        (["--roughness", "0.3", "--roughness-out", "r.ktx2"], "same container"),
    ],
)
def test_texture_usage_errors_before_any_work(tmp_path, normal_png, capsys, arguments, message):
    out = tmp_path / "o.dds"
    assert main(["convert", str(normal_png), str(out), *arguments]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists() and not list(tmp_path.glob("*_r*"))


def test_image_output_refuses_texture_options_and_existing_files(tmp_path, normal_png, capsys):
    assert main(["convert", str(normal_png), str(tmp_path / "o.png"), "--mips"]) == 2
    assert main(["convert", str(normal_png), str(normal_png)]) == 2
    existing = write_image(tmp_path / "e.png", np.zeros((2, 2, 3), np.uint8))
    assert main(["convert", str(normal_png), str(existing)]) == 2
    assert main(["convert", str(normal_png), str(existing), "--overwrite", "-q"]) == 0
    assert main(["convert", str(tmp_path / "missing.png"), str(tmp_path / "m.dds")]) == 1
    capsys.readouterr()


def test_cubemap_command_writes_ktx2(tmp_path):
    path = tmp_path / "cube.ktx2"
    assert main(["cubemap", str(path), "--size", "8"]) == 0
    texture = read_texture(path)
    assert texture.cube and texture.format == "rgba8" and texture.levels[0].shape == (6, 8, 8, 4)
    from normaltools.reference.cubemap import normalization_cubemap

    assert np.array_equal(texture.levels[0][..., :3], normalization_cubemap(8))


# --- one channel (heights, roughness, AO): bc4, bc4s, r8 --------------------------------------------


def _within_block_bound(decoded, truth, scale):
    """Per 4×4 block (edge texels repeated), in codes (``scale``·v): the RMS error is at most
    (ceil(max) − floor(min))/14, the largest error of the range encoding (its endpoints the codes
    around the block's range, the eight-value palette's steps 1/7 of that), whose squared error
    bounds the encoder's (tests/test_blocks.py)."""
    from normaltools.reference.blocks import blocks_of

    t = blocks_of(truth[:, :, None] * scale).reshape(-1, 16)
    d = blocks_of(decoded.astype(np.float64)[:, :, None] * scale).reshape(-1, 16)
    bound = (np.ceil(t.max(axis=1)) - np.floor(t.min(axis=1))) / 14 + 1e-3
    return bool((np.sqrt(np.mean((d - t) ** 2, axis=1)) <= bound).all())


def _smooth_heights(shape=(32, 32)):
    r, c = np.mgrid[0 : shape[0], 0 : shape[1]]
    return 0.5 + 0.3 * np.sin(2 * np.pi * c / shape[1]) * np.cos(2 * np.pi * r / shape[0])


@pytest.mark.parametrize("extension", [".dds", ".ktx2"])
@pytest.mark.parametrize("format", ["bc4", "bc4s", "r8"])
def test_one_channel_image_to_texture_mips_are_plain_averages(tmp_path, format, extension):
    # A 16-bit grey height: level k of the file holds the plain mean of each 2^k × 2^k block of the
    # heights (closed form; nothing renormalized), within the format's precision.
    heights = _smooth_heights()
    png = write_image(tmp_path / "h.png", np.rint(heights * 65535).astype(np.uint16))
    out = tmp_path / f"h{extension}"
    assert main(["convert", str(png), str(out), "--format", format, "--mips", "-q"]) == 0
    texture = read_texture(out)
    assert texture.format == format and len(texture.levels) == 6
    stored = np.rint(heights * 65535) / 65535
    for k, level in enumerate(texture.levels):
        size = 32 >> k
        truth = stored.reshape(size, 1 << k, size, 1 << k).mean(axis=(1, 3))
        decoded = decode_texture(level, format=format, height=size, width=size)
        assert decoded.dtype == np.float32 and decoded.shape == (size, size)
        if format == "r8":  # rounds to nearest
            assert np.abs(decoded - truth).max() * 255 <= 0.5 + 1e-4, k
        else:
            assert _within_block_bound(decoded, truth, 127.0 if format == "bc4s" else 255.0), k


def test_bc4_levels_agree_with_texture2ddecoder(tmp_path):
    import texture2ddecoder

    png = write_image(tmp_path / "h.png", np.rint(_smooth_heights((64, 48)) * 255).astype(np.uint8))
    assert (
        main(["convert", str(png), str(tmp_path / "h.dds"), "--format", "bc4", "--mips", "--quality", "best", "-q"])
        == 0
    )
    texture = read_texture(tmp_path / "h.dds")
    for k, level in enumerate(texture.levels[:4]):  # whole blocks: 64×48 … 8×6 (padded)
        rows, columns = level.shape[:2]
        bgra = np.frombuffer(texture2ddecoder.decode_bc4(level.tobytes(), columns * 4, rows * 4), np.uint8)
        theirs = bgra.reshape(rows * 4, columns * 4, 4)[:, :, 2]
        h, w = texture.level_size(k)
        ours = decode_texture(level, format="bc4", height=h, width=w)
        assert np.abs(ours * 255 - theirs[:h, :w]).max() <= 1.0


def test_one_channel_round_trip_and_signed_values(tmp_path):
    heights = _smooth_heights((20, 28))
    png = write_image(tmp_path / "h.png", np.rint(heights * 65535).astype(np.uint16))
    assert main(["convert", str(png), str(tmp_path / "h.ktx2"), "--format", "bc4", "-q"]) == 0
    assert main(["convert", str(tmp_path / "h.ktx2"), str(tmp_path / "back.png"), "-q"]) == 0
    back = read_image(tmp_path / "back.png")
    assert back.dtype == np.uint16 and back.shape == (20, 28, 1)  # 16 bits by default: BC4 holds more than 8
    stored = np.rint(heights * 65535) / 65535
    assert _within_block_bound(back[:, :, 0] / 65535, stored, 255.0)
    signed = write_image(tmp_path / "d.exr", (2 * heights - 1).astype(np.float32))
    assert main(["convert", str(signed), str(tmp_path / "d.dds"), "--format", "bc4s", "--mips", "-q"]) == 0
    texture = read_texture(tmp_path / "d.dds")
    decoded = decode_texture(texture.levels[0], format="bc4s", height=20, width=28)
    assert decoded.min() < -0.5 and _within_block_bound(decoded, (2 * heights - 1).astype(np.float32), 127.0)


@pytest.mark.parametrize(
    "command,message",
    [
        (["height2normal", "{png}", "{out}", "--format", "bc4"], "stores one channel, not normals"),
        (["height2normal", "{png}", "{out}", "--format", "bc4s", "--mips"], "convert HEIGHT OUT --format bc4s"),
        (["convert", "{png}", "{out}", "--format", "bc4", "--flip-y"], "--flip-y applies to normal maps only"),
        (["convert", "{png}", "{out}", "--format", "bc4", "--roughness", "0.3"], "--roughness applies"),
        (["convert", "{png}", "{out}", "--format", "r8", "--encoding", "xy"], "--encoding applies"),
        (["convert", "{png}", "{out}", "--format", "bc4", "--input-encoding", "rgb"], "--input-encoding applies"),
    ],
)
def test_one_channel_usage_errors_before_any_work(tmp_path, capsys, command, message):
    png = write_image(tmp_path / "h.png", np.zeros((8, 8), np.uint8))
    out = tmp_path / "o.dds"
    assert main([a.format(png=png, out=out) for a in command]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_values_outside_the_formats_range_are_refused(tmp_path, capsys):
    exr = write_image(tmp_path / "h.exr", np.full((8, 8), 3.5, np.float32))
    assert main(["convert", str(exr), str(tmp_path / "o.dds"), "--format", "bc4"]) == 1
    assert "rescale" in capsys.readouterr().err and not (tmp_path / "o.dds").exists()
    normals = write_image(tmp_path / "n.png", encode_normals(_tiling_normals((8, 8))))
    assert main(["convert", str(normals), str(tmp_path / "n.dds"), "-q"]) == 0
    assert main(["convert", str(tmp_path / "n.dds"), str(tmp_path / "v.dds"), "--format", "bc4"]) == 1
    assert "normal map, not one channel" in capsys.readouterr().err


def test_the_library_writes_what_the_command_line_writes(tmp_path, normal_png):
    # A pipeline author gets the same files by importing the library: write_normal_texture
    # (with the roughness chain beside it) and write_scalar_texture.
    from normaltools import write_normal_texture, write_scalar_texture
    from normaltools.height import unit_heights

    assert main(["convert", str(normal_png), str(tmp_path / "cli.dds"), "--mips", "--roughness", "0.3", "-q"]) == 0
    normals = np.array(decode_normals(read_image(normal_png)), dtype=np.float32)
    written = write_normal_texture(tmp_path / "lib.dds", normals, mips=True, roughness=0.3)
    assert written.roughness_path == tmp_path / "lib_roughness.dds" and written.levels == 6
    assert _digest(tmp_path / "lib.dds") == _digest(tmp_path / "cli.dds")
    assert _digest(tmp_path / "lib_roughness.dds") == _digest(tmp_path / "cli_roughness.dds")
    heights = write_image(tmp_path / "h.png", np.rint(_smooth_heights((24, 20)) * 65535).astype(np.uint16))
    assert main(["convert", str(heights), str(tmp_path / "cli.ktx2"), "--format", "bc4s", "--mips", "-q"]) == 0
    write_scalar_texture(tmp_path / "lib.ktx2", unit_heights(read_image(heights)[:, :, 0]), format="bc4s", mips=True)
    assert _digest(tmp_path / "lib.ktx2") == _digest(tmp_path / "cli.ktx2")


def test_an_existing_default_roughness_file_needs_overwrite(tmp_path, normal_png, capsys):
    # OUT_roughness.EXT is an output like OUT: with a named OUT it is not replaced without
    # --overwrite (convert: before any work; height2normal: before either file is written).
    beside = write_image(tmp_path / "t_roughness.png", np.zeros((2, 2), np.uint8))  # any existing file
    beside = beside.rename(tmp_path / "t_roughness.dds")
    before = _digest(beside)
    assert main(["convert", str(normal_png), str(tmp_path / "t.dds"), "--mips", "--roughness", "0.3"]) == 2
    assert "t_roughness.dds exists; add --overwrite" in capsys.readouterr().err
    assert not (tmp_path / "t.dds").exists() and _digest(beside) == before
    heights = write_image(tmp_path / "h.png", np.rint(_smooth_heights((16, 16)) * 65535).astype(np.uint16))
    assert main(["height2normal", str(heights), str(tmp_path / "t.dds"), "--roughness", "0.3"]) != 0
    err = capsys.readouterr().err
    assert "t_roughness.dds" in err and "--overwrite" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "t.dds").exists() and _digest(beside) == before
    assert main(["convert", str(normal_png), str(tmp_path / "t.dds"), "--roughness", "0.3", "--overwrite", "-q"]) == 0
    assert read_texture(beside).format == "r8"
    # default outputs (NAME_normal.*) are always replaced, and so is their roughness file
    for _ in range(2):
        assert main(["height2normal", str(heights), "--format", "bc5", "--roughness", "0.3", "-q"]) == 0
    assert (tmp_path / "h_normal_roughness.dds").exists()


def test_a_texture_input_beyond_max_pixels_is_one_line(tmp_path, capsys):
    from normaltools.io import Texture
    from normaltools.io.dds import dds_header

    path = tmp_path / "big.dds"
    with open(path, "wb") as file:
        file.write(dds_header(Texture("bc5", 32768, 32768, [np.zeros((1, 1, 16), np.uint8)])))
        file.truncate(file.tell() + 32768 * 32768)
    assert main(["convert", str(path), str(tmp_path / "o.png"), "--max-pixels", "16777216"]) == 1
    err = capsys.readouterr().err.strip()
    assert "32768x32768" in err and "--max-pixels" in err and len(err.splitlines()) == 1
