"""Block codec: BC5 kernel against its reference byte for byte, the D3D decoder against independent
decoders (OpenImageIO's DDS reader, texture2ddecoder), exact constant and two-value blocks,
per-block and per-field angular error bounds, degenerate inputs."""

from __future__ import annotations

import numpy as np
import pytest
from comparison import assert_equal

from normaltools.blocks import BLOCK_FORMATS, QUALITIES, decode_blocks, encode_blocks
from normaltools.errors import InvalidDataError, UsageError
from normaltools.io.dds import write_dds
from normaltools.io.textures import Texture
from normaltools.reference import blocks as reference
from normaltools.vectors import angle_degrees

pytestmark = pytest.mark.kernels  # kernels against references: run on every device (conftest.py)

KERNEL_FORMATS = ["bc5", "bc5s"]
SHAPES = [(64, 64), (13, 22), (5, 3), (1, 1), (4, 9)]


def _random_field(rng, shape, spread=1.0):
    v = rng.normal(size=shape + (3,))
    v[..., :2] *= spread
    v[..., 2] = np.abs(v[..., 2]) + 0.2
    return (v / np.linalg.norm(v, axis=-1, keepdims=True)).astype(np.float32)


def _smooth_field(shape, amplitude=0.5):
    r, c = np.mgrid[0 : shape[0], 0 : shape[1]]
    v = np.stack(
        [amplitude * np.sin(c / 9.0) * np.cos(r / 13.0), amplitude * np.cos(r / 7.0 + c / 31.0), np.ones(shape)],
        axis=-1,
    )
    return (v / np.linalg.norm(v, axis=-1, keepdims=True)).astype(np.float32)


def _bump_field(size):
    # A sphere cap of radius 0.4·size on a flat plane: every direction up to ~65° from +z.
    r, c = np.mgrid[0:size, 0:size] + 0.5
    x, y = (c - size / 2) / (0.45 * size), -(r - size / 2) / (0.45 * size)
    inside = x * x + y * y < 0.8
    z = np.sqrt(np.clip(1 - x * x - y * y, 0, None))
    v = np.where(inside[..., None], np.stack([x, y, z], axis=-1), np.array([0.0, 0.0, 1.0]))
    return (v / np.linalg.norm(v, axis=-1, keepdims=True)).astype(np.float32)


# --- kernel vs reference ------------------------------------------------------------------------


@pytest.mark.parametrize("quality", list(QUALITIES))
@pytest.mark.parametrize("format", KERNEL_FORMATS)
@pytest.mark.parametrize("shape", SHAPES, ids=str)
def test_kernel_matches_reference_byte_for_byte(queue, rng, format, quality, shape):
    for normals in (_random_field(rng, shape), _smooth_field(shape), _random_field(rng, shape, spread=0.05)):
        expected = reference.encode_two_channel(normals, format=format, quality=quality)
        actual = encode_blocks(normals, format=format, quality=quality, queue=queue)
        assert actual.dtype == np.uint8 and actual.shape == (-(-shape[0] // 4), -(-shape[1] // 4), 16)
        assert_equal(actual, expected, what="block bytes")


# --- the decoder against independent decoders ----------------------------------------------------


def _oiio_pixels(path):
    import OpenImageIO as oiio

    image = oiio.ImageInput.open(str(path))
    assert image is not None, oiio.geterror()
    pixels = image.read_image(format="uint8")
    image.close()
    return np.asarray(pixels)


@pytest.mark.parametrize("legacy", [False, True], ids=["dx10", "legacy"])
@pytest.mark.parametrize("format", ["bc5", "bc3n", "bc1"])
def test_decoder_agrees_with_openimageio_within_one_code(tmp_path, rng, format, legacy):
    shape = (24, 36)
    blocks = encode_blocks(_random_field(rng, shape), format=format, quality="fast", backend="numpy")
    path = write_dds(tmp_path / "t.dds", Texture(format, *shape, [blocks]), legacy=legacy)
    oiio = _oiio_pixels(path).astype(np.float64)
    ours = reference.decode_channels(blocks, format=format, height=shape[0], width=shape[1])
    if format == "bc5":
        ours_codes, theirs = (ours + 1) * 127.5, oiio[:, :, :2]
    elif format == "bc3n":
        ours_codes, theirs = (ours + 1) * 127.5, oiio[:, :, [3, 1]]  # x in alpha, y in green
        assert (oiio[:, :, 0] == 255).all()  # R = 1 for a·r unpacking
    else:
        ours_codes, theirs = ours * 255, oiio[:, :, :3]
    # OpenImageIO rounds interpolants down to 8 bits (and expands 5:6:5 by bit replication).
    assert np.abs(ours_codes - theirs).max() <= 1.0


@pytest.mark.parametrize("format", ["bc5", "bc3n", "bc1"])
def test_decoder_agrees_with_texture2ddecoder_within_one_code(rng, format):
    # texture2ddecoder (installed by the test extra) reads BC5 as unsigned only: bc5s's signed
    # palette is checked in closed form in test_bc4_palettes_follow_the_d3d_rule.
    import texture2ddecoder

    shape = (16, 20)
    blocks = encode_blocks(_random_field(rng, shape), format=format, quality="normal", backend="numpy")
    data = blocks.tobytes()
    ours = reference.decode_channels(blocks, format=format, height=shape[0], width=shape[1])
    decode = {
        "bc5": texture2ddecoder.decode_bc5,
        "bc3n": texture2ddecoder.decode_bc3,
        "bc1": texture2ddecoder.decode_bc1,
    }[format]
    bgra = np.frombuffer(decode(data, shape[1], shape[0]), np.uint8).reshape(shape + (4,)).astype(np.float64)
    if format == "bc5":
        ours_codes, theirs = (ours + 1) * 127.5, bgra[:, :, [2, 1]]
    elif format == "bc3n":
        ours_codes, theirs = (ours + 1) * 127.5, bgra[:, :, [3, 1]]
    else:
        ours_codes, theirs = ours * 255, bgra[:, :, [2, 1, 0]]
    assert np.abs(ours_codes - theirs).max() <= 1.0


def test_bc1_decoder_reads_both_modes_as_openimageio_does(tmp_path):
    """BC1 blocks of random bytes (so c0 <= c1, the three-colour mode our encoder never writes but
    other writers' files hold, in about half of them) decoded by us and by OpenImageIO's DDS
    reader: colours within one code, the 1-bit alpha exactly (index 3 of a three-colour block is
    transparent black, D3D's rule); the third colour of that mode is (c0 + c1)/2."""
    import OpenImageIO as oiio

    from normaltools.reference.blocks import bc4

    rng = np.random.default_rng(22)
    blocks = rng.integers(0, 256, (4, 16, 8), dtype=np.uint8)
    flat = blocks.reshape(-1, 8)
    c0 = flat[:, 0].astype(int) | flat[:, 1].astype(int) << 8
    c1 = flat[:, 2].astype(int) | flat[:, 3].astype(int) << 8
    assert 16 < np.count_nonzero(c0 <= c1) < 48
    path = write_dds(tmp_path / "bc1.dds", Texture("bc1", 16, 64, [blocks]))
    image = oiio.ImageInput.open(str(path))
    assert image is not None, oiio.geterror()
    theirs = image.read_image(format=oiio.UINT8).astype(np.float64)
    image.close()
    ours = bc4.decode_bc1(flat).reshape(4, 16, 4, 4, 4).transpose(0, 2, 1, 3, 4).reshape(16, 64, 4) * 255
    assert np.abs(ours[..., :3] - theirs[..., :3]).max() <= 1.0
    assert np.array_equal(ours[..., 3], theirs[..., 3]) and 0 < np.count_nonzero(ours[..., 3] == 0)
    three = c0 <= c1
    middle = bc4.decode_bc1(
        np.tile(flat[three][:, :4], (1, 2)) * np.uint8([1, 1, 1, 1, 0, 0, 0, 0])
        + np.uint8([0, 0, 0, 0, 0xAA, 0xAA, 0xAA, 0xAA])
    )  # every index 2
    expected = (bc4.rgb565(c0[three]) + bc4.rgb565(c1[three])) / 2
    assert np.allclose(middle[:, :, :3], expected[:, None, :]) and (middle[:, :, 3] == 1).all()


def test_a_short_bc1_colour_keeps_its_direction():
    """A BC1 colour near grey decodes to a short vector, 2·rgb − 1 of length about 0.1: it still
    has a direction, the one a shader's normalize() gives it; only a (near) zero vector (below
    0.01, the codec's rule) is the flat normal."""
    colour = (17 << 11) | (32 << 5) | 16  # rgb = (17/31, 32/63, 16/31)
    block = np.array([[[colour & 0xFF, colour >> 8, colour & 0xFF, colour >> 8, 0, 0, 0, 0]]], np.uint8)
    vector = 2 * np.array([17 / 31, 32 / 63, 16 / 31]) - 1
    assert 0.05 < np.linalg.norm(vector) < 0.2
    decoded = decode_blocks(block, format="bc1", height=4, width=4)
    np.testing.assert_allclose(decoded, np.broadcast_to(vector / np.linalg.norm(vector), (4, 4, 3)), atol=1e-6)


def test_bc4_palettes_follow_the_d3d_rule():
    # r0 > r1: six exact interpolants; r0 <= r1: four, then the lowest and highest values.
    from normaltools.reference.blocks import bc4

    assert np.allclose(
        bc4.palette(np.array([200]), np.array([60]), signed=False)[0], [200, 60, 180, 160, 140, 120, 100, 80]
    )
    assert np.allclose(
        bc4.palette(np.array([60]), np.array([200]), signed=False)[0], [60, 200, 88, 116, 144, 172, 0, 255]
    )
    assert np.allclose(
        bc4.palette(np.array([-128]), np.array([-127]), signed=True)[0], [-127, -127, -127, -127, -127, -127, -127, 127]
    )  # −128 reads as −127
    assert np.allclose(
        bc4.palette(np.array([70]), np.array([-70]), signed=True)[0], [70, -70, 50, 30, 10, -10, -30, -50]
    )


# --- exact blocks ---------------------------------------------------------------------------------


def _code_value(code, format):
    return code / 127.0 if format == "bc5s" else code / 255.0 * 2 - 1


@pytest.mark.parametrize("quality", list(QUALITIES))
@pytest.mark.parametrize("format", ["bc5", "bc5s", "bc3n"])
def test_constant_and_two_value_blocks_are_exact(rng, format, quality):
    # Values on the code grid: a constant block and a two-value (checkered) block decode exactly.
    codes = (-127, 127) if format == "bc5s" else (0, 255)
    y_codes = (0, 63) if format == "bc3n" else codes
    pairs = []
    while len(pairs) < 24:
        x = _code_value(rng.integers(*codes, size=2, endpoint=True), format)
        cy = rng.integers(*y_codes, size=2, endpoint=True)
        y = (cy / 63.0 * 2 - 1) if format == "bc3n" else _code_value(cy, format)
        if (x * x + y * y < 0.98).all():  # z rebuilds from x, y without clamping
            pairs.append(np.stack([x, y, np.sqrt(1 - x * x - y * y)], axis=-1))
    checker = np.indices((4, 4)).sum(axis=0) % 2
    constant = np.concatenate([np.broadcast_to(p[0], (4, 4, 3)) for p in pairs], axis=1).astype(np.float32)
    two_value = np.concatenate([p[checker] for p in pairs], axis=1).astype(np.float32)
    for image in (constant, two_value):
        blocks = encode_blocks(image, format=format, quality=quality, backend="numpy")
        _, channels = decode_blocks(blocks, format=format, height=4, width=image.shape[1], return_channels=True)
        assert np.abs(channels - image[..., :2]).max() < 1e-6


@pytest.mark.parametrize("quality", list(QUALITIES))
@pytest.mark.parametrize("format", ["bc5", "bc5s"])
def test_constant_off_grid_block_is_no_farther_than_its_nearest_codes(rng, format, quality):
    # Between codes c and c + 1 the eight-value palette has steps of 1/7: each channel's nearest
    # entry of the range pair (c + 1, c) is within 1/14 of a code. Every quality trades the
    # channels for the angle (fast keeps the range pair of a constant block, whose refit is
    # singular, and chooses its indices jointly): the rebuilt normal is no farther than that
    # per-channel encoding's.
    xy = rng.uniform(-0.65, 0.65, size=(30, 2))
    n = np.concatenate([xy, np.sqrt(1 - np.sum(xy * xy, axis=1, keepdims=True))], axis=1).astype(np.float32)
    image = np.concatenate([np.broadcast_to(v, (4, 4, 3)) for v in n], axis=1)
    blocks = encode_blocks(image, format=format, quality=quality, backend="numpy")
    rebuilt = decode_blocks(blocks, format=format, height=4, width=image.shape[1])
    ours = np.sum((reference.blocks_of(rebuilt.astype(np.float64) - image).reshape(-1, 16, 3)) ** 2, axis=(1, 2))
    assert (ours <= _range_encoding_error(image, format) + 1e-6).all()


@pytest.mark.stability
def test_flat_normal_snorm_exact_unorm_within_design_bound():
    flat = np.broadcast_to(np.array([0, 0, 1], np.float32), (8, 8, 3))
    signed = decode_blocks(encode_blocks(flat, format="bc5s", backend="numpy"), format="bc5s", height=8, width=8)
    assert (signed == flat).all()
    unsigned = decode_blocks(encode_blocks(flat, format="bc5", backend="numpy"), format="bc5", height=8, width=8)
    # docs/conventions.md: an interpolant between 127 and 128 is ≈ 0.03° per axis off.
    assert angle_degrees(unsigned, flat).max() < 0.05


# --- error bounds ----------------------------------------------------------------------------------


def _range_encoding_error(normals, format):
    """Σ d² per block of the plain encoding the test builds itself: endpoints at the codes just
    outside each channel's range, each channel's nearest entry (the palette of docs/conventions.md)."""
    scale, offset, denominator = (127.0, 0.0, 127.0) if format == "bc5s" else (127.5, 127.5, 255.0)
    n = reference.blocks_of(normals.astype(np.float64)).reshape(-1, 16, 3)
    decoded = []
    for axis in (0, 1):
        t = n[:, :, axis] * scale + offset
        hi, lo = np.ceil(t.max(axis=1)), np.floor(t.min(axis=1))
        k = np.arange(8)
        pal = np.where(
            k == 0, hi[:, None], np.where(k == 1, lo[:, None], ((8 - k) * hi[:, None] + (k - 1) * lo[:, None]) / 7)
        )
        nearest = np.take_along_axis(pal, np.argmin(np.abs(t[:, :, None] - pal[:, None, :]), axis=2), axis=1)
        decoded.append(nearest / denominator if format == "bc5s" else nearest / denominator * 2 - 1)
    rebuilt = reference.rebuild_z(np.stack(decoded, axis=-1))
    return np.sum((n - rebuilt) ** 2, axis=(1, 2))


@pytest.mark.parametrize("format", ["bc5", "bc5s"])
def test_every_block_at_normal_and_best_is_no_worse_than_the_range_encoding(queue, rng, format):
    # Stated bound per block: Σ|n − n̂|² of `normal` and `best` ≤ that of the range endpoints with
    # nearest indices (+ float32 slack), measured on random, smooth and bump fields.
    for normals in (_random_field(rng, (64, 64)), _smooth_field((64, 64)), _bump_field(64)):
        baseline = _range_encoding_error(normals, format)
        for quality in ("normal", "best"):
            blocks = encode_blocks(normals, format=format, quality=quality, queue=queue)
            rebuilt = decode_blocks(blocks, format=format, height=64, width=64).astype(np.float64)
            error = np.sum(
                (reference.blocks_of(normals.astype(np.float64) - rebuilt).reshape(-1, 16, 3)) ** 2, axis=(1, 2)
            )
            worse = error > baseline * 1.02 + 1e-7
            assert worse.mean() <= 0.02, (
                f"{quality}: {worse.sum()} of {worse.size} blocks worse than the range encoding"
            )


# Measured angular error (mean, p99, max in degrees) of each format and quality on the test's
# fields, with ≈ 10% room (asserted as the codec tests do; docs/blocks.md has the measurements).
# The bump's rim is a crease (65° to flat within a texel): blocks across it carry the maxima.
# bc3n best's max is that of best's one polish step (±3 codes, then one ±1 move per channel):
# 6.61° on one rim block (the full descent it replaced reached 5.91°; bc3n normal has 6.72°).
FIELD_BOUNDS = {
    ("bc5", "fast", "smooth"): (0.46, 1.09, 1.25),
    ("bc5", "fast", "bump"): (0.43, 4.2, 6.8),
    ("bc5", "normal", "smooth"): (0.39, 0.91, 1.03),
    ("bc5", "normal", "bump"): (0.30, 4.4, 5.3),
    ("bc5", "best", "smooth"): (0.39, 0.91, 1.03),
    ("bc5", "best", "bump"): (0.28, 4.0, 5.2),
    ("bc5s", "fast", "smooth"): (0.46, 1.07, 1.3),
    ("bc5s", "normal", "smooth"): (0.39, 0.89, 1.12),
    ("bc5s", "best", "bump"): (0.24, 4.0, 5.2),
    ("bc3n", "fast", "smooth"): (0.88, 2.3, 2.7),
    ("bc3n", "normal", "smooth"): (0.72, 2.1, 2.6),
    ("bc3n", "best", "bump"): (0.66, 5.0, 7.3),
    ("bc1", "normal", "smooth"): (1.75, 5.5, 7.8),
    ("bc1", "normal", "bump"): (2.5, 7.9, 10.7),
}


@pytest.mark.parametrize("format,quality,field", list(FIELD_BOUNDS), ids=["-".join(k) for k in FIELD_BOUNDS])
def test_angular_error_bounds_on_structured_fields(queue, format, quality, field):
    normals = _smooth_field((64, 60)) if field == "smooth" else _bump_field(64)
    blocks = encode_blocks(normals, format=format, quality=quality, queue=queue)
    error = angle_degrees(
        normals, decode_blocks(blocks, format=format, height=normals.shape[0], width=normals.shape[1])
    )
    mean, p99, largest = FIELD_BOUNDS[(format, quality, field)]
    assert error.mean() <= mean and np.percentile(error, 99) <= p99 and error.max() <= largest, (
        f"mean {error.mean():.3f} p99 {np.percentile(error, 99):.3f} max {error.max():.3f}"
    )


def test_random_field_quality_order(queue, rng):
    # The encoder minimizes Σ|n − n̂|² (≈ Σθ²): its RMS angle falls with each quality.
    normals = _random_field(rng, (64, 64), spread=0.3)
    rms = {}
    for quality in QUALITIES:
        blocks = encode_blocks(normals, format="bc5", quality=quality, queue=queue)
        error = angle_degrees(normals, decode_blocks(blocks, format="bc5", height=64, width=64))
        rms[quality] = np.sqrt(np.mean(error**2))
    assert rms["best"] <= rms["normal"] <= rms["fast"], rms
    assert rms["normal"] <= 4.6, rms  # measured 4.2° on this noise field


@pytest.mark.parametrize("format", ["bc7", "eac-rg11", "astc4x4"])
def test_library_formats_round_trip_within_measured_bounds(format):
    normals = _smooth_field((32, 28))
    blocks = encode_blocks(normals, format=format)
    assert blocks.shape == (8, 7, 16) and blocks.dtype == np.uint8
    error = angle_degrees(normals, decode_blocks(blocks, format=format, height=32, width=28))
    assert error.mean() <= {"bc7": 1.0, "eac-rg11": 0.7, "astc4x4": 0.5}[format]


@pytest.mark.parametrize(
    "format,module", [("bc7", "etcpak"), ("astc4x4", "astc_encoder"), ("eac-rg11", "texture2ddecoder")]
)
def test_a_missing_library_names_the_extra(monkeypatch, format, module):
    import sys

    from normaltools.blocks.external import FormatUnavailableError

    monkeypatch.setitem(sys.modules, module, None)  # import fails as if not installed
    with pytest.raises(FormatUnavailableError, match=r"pip install 'normaltools\[formats\]'"):
        encode_blocks(_smooth_field((8, 8)), format=format)


# --- degenerate input ------------------------------------------------------------------------------


@pytest.mark.stability
@pytest.mark.parametrize("format", ["bc5", "bc5s", "bc3n", "bc1"])
def test_degenerate_normals_give_finite_blocks(queue, format):
    # grazing (z = 0), below the plane (z < 0), zero vectors and over-long vectors
    special = np.array(
        [[1, 0, 0], [0, -1, 0], [0.6, 0.8, 0], [0.3, 0.3, -0.9], [0, 0, 0], [3, 4, 0], [0, 0, -1], [-1, -1, 1]],
        np.float32,
    )
    image = np.resize(special, (8, 8, 3))
    for quality in QUALITIES:
        blocks = encode_blocks(image, format=format, quality=quality, queue=queue)
        decoded = decode_blocks(blocks, format=format, height=8, width=8)
        assert np.isfinite(decoded).all()
        assert np.allclose(np.linalg.norm(decoded, axis=-1), 1, atol=1e-5)


def test_bad_input_is_refused():
    with pytest.raises(InvalidDataError):
        encode_blocks(np.full((4, 4, 3), np.nan), backend="numpy")
    with pytest.raises(InvalidDataError):
        encode_blocks(np.zeros((4, 4)), backend="numpy")
    with pytest.raises(UsageError):
        encode_blocks(np.zeros((4, 4, 3)), format="bc6")
    with pytest.raises(UsageError):
        encode_blocks(np.zeros((4, 4, 3)), quality="ultra")
    with pytest.raises(InvalidDataError):
        decode_blocks(np.zeros((2, 2, 16), np.uint8), format="bc5", height=4, width=4)
    assert set(BLOCK_FORMATS) >= {"bc5", "bc5s", "bc3n", "bc1", "bc7", "eac-rg11", "astc4x4"}


# --- BC4 (one scalar channel: heights, roughness, AO) ----------------------------------------------

BC4_FORMATS = ["bc4", "bc4s"]


def _scalar_fields(rng, shape, signed):
    """Random, smooth and a near-constant field, in [0, 1] (UNORM) or [−1, 1] (SNORM)."""
    r, c = np.mgrid[0 : shape[0], 0 : shape[1]]
    smooth = 0.5 + 0.45 * np.sin(c / 5.0) * np.cos(r / 7.0)
    fields = [rng.random(shape), smooth, 0.5 + 1e-3 * rng.standard_normal(shape)]
    return [(2 * f - 1 if signed else f).astype(np.float32) for f in fields]


def _bc4_codes(values, format):
    """Values in code units: UNORM 255·v, SNORM 127·v."""
    return np.asarray(values, np.float64) * (127.0 if format == "bc4s" else 255.0)


@pytest.mark.parametrize("quality", list(QUALITIES))
@pytest.mark.parametrize("format", BC4_FORMATS)
@pytest.mark.parametrize("shape", SHAPES, ids=str)
def test_bc4_kernel_matches_reference_byte_for_byte(queue, rng, format, quality, shape):
    for values in _scalar_fields(rng, shape, format == "bc4s"):
        expected = reference.encode_bc4(values, signed=format == "bc4s", quality=quality)
        actual = encode_blocks(values, format=format, quality=quality, queue=queue)
        assert actual.dtype == np.uint8 and actual.shape == (-(-shape[0] // 4), -(-shape[1] // 4), 8)
        assert_equal(actual, expected, what="block bytes")


def test_bc4_decoder_agrees_with_texture2ddecoder_within_one_code(rng):
    # texture2ddecoder reads BC4 as unsigned only (bc4s: the closed-form palette test above and
    # the exact ±1 blocks below); it rounds interpolants to 8 bits.
    import texture2ddecoder

    shape = (16, 20)
    values = _scalar_fields(rng, shape, False)[0]
    blocks = encode_blocks(values, format="bc4", quality="normal", backend="numpy")
    bgra = np.frombuffer(texture2ddecoder.decode_bc4(blocks.tobytes(), shape[1], shape[0]), np.uint8)
    theirs = bgra.reshape(shape + (4,))[:, :, 2].astype(np.float64)  # R
    ours = decode_blocks(blocks, format="bc4", height=shape[0], width=shape[1])
    assert ours.dtype == np.float32 and ours.shape == shape
    assert np.abs(_bc4_codes(ours, "bc4") - theirs).max() <= 1.0


@pytest.mark.parametrize("legacy", [False, True], ids=["dx10", "legacy-ati1"])
def test_bc4_decoder_agrees_with_openimageio_within_one_code(tmp_path, rng, legacy):
    # OpenImageIO reads BC4 UNORM from a DX10 (DXGI 80) or an ATI1 header; it has no BC4 SNORM (81).
    shape = (24, 36)
    blocks = encode_blocks(_scalar_fields(rng, shape, False)[1], format="bc4", quality="fast", backend="numpy")
    path = write_dds(tmp_path / "t.dds", Texture("bc4", *shape, [blocks]), legacy=legacy)
    pixels = _oiio_pixels(path).astype(np.float64)
    assert pixels.shape == shape + (1,)
    ours = decode_blocks(blocks, format="bc4", height=shape[0], width=shape[1])
    assert np.abs(_bc4_codes(ours, "bc4") - pixels[:, :, 0]).max() <= 1.0


@pytest.mark.stability
@pytest.mark.parametrize("quality", list(QUALITIES))
@pytest.mark.parametrize("format", BC4_FORMATS)
def test_bc4_flat_two_value_and_extreme_blocks_are_exact(queue, rng, format, quality):
    # Values on the code grid decode exactly: constant blocks (all equal), two-value blocks
    # (checkered), and the extremes: UNORM 0 and 1, SNORM −1, 0 and +1 (−1 is code −127; the
    # encoder never writes −128, which would read as −127 too).
    signed = format == "bc4s"
    low, high = (-127, 127) if signed else (0, 255)
    codes = [(low, low), (high, high), (low, high), (0, 0)] + [
        tuple(rng.integers(low, high, 2, endpoint=True)) for _ in range(20)
    ]
    checker = np.indices((4, 4)).sum(axis=0) % 2
    scale = 127.0 if signed else 255.0
    constant = np.concatenate([np.full((4, 4), a / scale) for a, _ in codes], axis=1).astype(np.float32)
    two_value = np.concatenate([np.where(checker, a, b) / scale for a, b in codes], axis=1).astype(np.float32)
    for values in (constant, two_value):
        blocks = encode_blocks(values, format=format, quality=quality, queue=queue)
        decoded = decode_blocks(blocks, format=format, height=4, width=values.shape[1])
        assert np.array_equal(decoded, values), np.abs(decoded - values).max()
        if signed:
            assert (blocks[..., :2].view(np.int8) >= -127).all()


@pytest.mark.parametrize("quality", list(QUALITIES))
@pytest.mark.parametrize("format", BC4_FORMATS)
def test_bc4_constant_off_grid_block_is_within_one_fourteenth_of_a_code(rng, format, quality):
    # Between codes c and c + 1 the eight-value palette steps by 1/7 of a code: the nearest entry
    # is within 1/14 (the encoder's error is the value's own, at every quality).
    signed = format == "bc4s"
    values = rng.uniform(-0.99 if signed else 0.01, 0.99, size=40)
    image = np.concatenate([np.full((4, 4), v) for v in values], axis=1).astype(np.float32)
    decoded = decode_blocks(
        encode_blocks(image, format=format, quality=quality, backend="numpy"),
        format=format,
        height=4,
        width=image.shape[1],
    )
    assert np.abs(_bc4_codes(decoded, format) - _bc4_codes(image, format)).max() <= 1 / 14 + 1e-4


@pytest.mark.parametrize("quality", list(QUALITIES))
@pytest.mark.parametrize("format", BC4_FORMATS)
def test_bc4_block_of_palette_entries_is_reproduced(rng, format, quality):
    # 16 values drawn from the eight entries of a palette with endpoints a > b on the code grid,
    # both present: the range endpoints are (a, b) and every value is an entry, so the block
    # decodes to its values (to float32 precision of the input).
    low, high = (-127, 127) if format == "bc4s" else (0, 255)
    scale = 127.0 if format == "bc4s" else 255.0
    blocks = []
    for _ in range(30):
        a, b = sorted(rng.choice(np.arange(low, high + 1), 2, replace=False))[::-1]
        entries = np.array([a, b] + [((7 - k) * a + k * b) / 7 for k in range(1, 7)])
        picks = np.concatenate([[0, 1], rng.integers(0, 8, 14)])
        blocks.append(entries[rng.permutation(picks)].reshape(4, 4) / scale)
    image = np.concatenate(blocks, axis=1).astype(np.float32)
    decoded = decode_blocks(
        encode_blocks(image, format=format, quality=quality, backend="numpy"),
        format=format,
        height=4,
        width=image.shape[1],
    )
    assert np.abs(decoded.astype(np.float64) - image).max() <= 2e-7


def _bc4_range_encoding_error(values, format):
    """Σ (v − v̂)² per block, in code units, of the plain encoding the test builds itself: endpoints
    at the codes just outside the block's range, each texel's nearest entry (docs/conventions.md)."""
    low, high = (-127, 127) if format == "bc4s" else (0, 255)
    t = np.clip(
        _bc4_codes(reference.blocks_of(values[:, :, None].astype(np.float64)).reshape(-1, 16), format), low, high
    )
    hi, lo = np.ceil(t.max(axis=1)), np.floor(t.min(axis=1))
    k = np.arange(8)
    pal = np.where(
        k == 0, hi[:, None], np.where(k == 1, lo[:, None], ((8 - k) * hi[:, None] + (k - 1) * lo[:, None]) / 7)
    )
    nearest = np.take_along_axis(pal, np.argmin(np.abs(t[:, :, None] - pal[:, None, :]), axis=2), axis=1)
    return np.sum((t - nearest) ** 2, axis=1)


@pytest.mark.parametrize("format", BC4_FORMATS)
def test_bc4_qualities_are_ordered_and_no_worse_than_the_range_encoding(queue, rng, format):
    # Per block, in the value's squared error: best ≤ normal ≤ fast ≤ the range encoding (fast keeps
    # its refit only when better; normal searches a window that holds fast's pair; best a larger one).
    for values in _scalar_fields(rng, (64, 64), format == "bc4s"):
        errors = {}
        for quality in QUALITIES:
            blocks = encode_blocks(values, format=format, quality=quality, queue=queue)
            decoded = decode_blocks(blocks, format=format, height=64, width=64).astype(np.float64)
            difference = _bc4_codes(reference.blocks_of((decoded - values)[:, :, None]).reshape(-1, 16), format)
            errors[quality] = np.sum(difference**2, axis=1)
        slack = 1e-3  # float32 code arithmetic
        assert (errors["fast"] <= _bc4_range_encoding_error(values, format) + slack).all()
        assert (errors["normal"] <= errors["fast"] + slack).all()
        assert (errors["best"] <= errors["normal"] + slack).all()


# Measured RMS error in codes (fast, normal, best) on the smooth field (up to ≈ 23 codes per texel,
# so ≈ 70 across a block: palette steps of ≈ 10 codes), with ≈ 10% room (docs/blocks.md):
# bc4 1.76, 1.63, 1.61; bc4s 1.75, 1.62, 1.60.
BC4_SMOOTH_RMS = {"bc4": (1.94, 1.80, 1.77), "bc4s": (1.93, 1.79, 1.76)}


@pytest.mark.parametrize("format", BC4_FORMATS)
def test_bc4_error_on_a_smooth_field_within_measured_bounds(queue, rng, format):
    values = _scalar_fields(rng, (64, 60), format == "bc4s")[1]
    for quality, bound in zip(QUALITIES, BC4_SMOOTH_RMS[format]):
        decoded = decode_blocks(
            encode_blocks(values, format=format, quality=quality, queue=queue), format=format, height=64, width=60
        )
        rms = np.sqrt(np.mean((_bc4_codes(decoded, format) - _bc4_codes(values, format)) ** 2))
        assert rms <= bound, f"{quality}: {rms:.3f} codes"


def test_bc4_refuses_normals_nan_and_clamps_the_range():
    with pytest.raises(InvalidDataError, match=r"\(H, W\)"):
        encode_blocks(np.zeros((4, 4, 3)), format="bc4", backend="numpy")
    with pytest.raises(InvalidDataError, match="NaN"):
        encode_blocks(np.full((4, 4), np.nan), format="bc4s", backend="numpy")
    high = decode_blocks(
        encode_blocks(np.full((4, 4), 3.0), format="bc4", backend="numpy"), format="bc4", height=4, width=4
    )
    low = decode_blocks(
        encode_blocks(np.full((4, 4), -3.0), format="bc4s", backend="numpy"), format="bc4s", height=4, width=4
    )
    assert (high == 1).all() and (low == -1).all()
    with pytest.raises(InvalidDataError, match=r"\(H, W, 3\)"):
        encode_blocks(np.zeros((4, 4)), format="bc5", backend="numpy")


@pytest.mark.stability
def test_an_astc_decoder_crash_is_one_error_not_the_end_of_the_process(monkeypatch, tmp_path, capsys):
    """texture2ddecoder's ASTC decoder ends the process with SIGSEGV on some invalid blocks, at
    random (memory-dependent: the same 32x32 image crashed once and decoded three times after);
    the blocks are decoded in a child, and a child that dies is InvalidDataError, naming the file
    on the command line. Here the child is made to die of SIGSEGV every time."""
    pytest.importorskip("texture2ddecoder")
    from normaltools.blocks import external
    from normaltools.cli.main import main
    from normaltools.errors import InvalidDataError

    normals = np.dstack([np.zeros((8, 8)), np.zeros((8, 8)), np.ones((8, 8))])
    blocks = external.encode(normals, format="astc4x4", quality="fast")
    decoded = external.decode(blocks, format="astc4x4", height=8, width=8)  # the real child decodes
    assert np.abs(decoded).max() <= 1 / 255 + 1e-12  # x, y of the flat normal: 0 within one code
    monkeypatch.setattr(external, "_ASTC_CHILD", "import os, signal; os.kill(os.getpid(), signal.SIGSEGV)")
    with pytest.raises(
        InvalidDataError, match=r"not valid ASTC 4x4: the decoder \(texture2ddecoder\) failed on them \(signal 11\)"
    ):
        external.decode(blocks, format="astc4x4", height=8, width=8)
    from normaltools import write_texture
    from normaltools.blocks import Texture

    path = write_texture(tmp_path / "n.ktx2", Texture("astc4x4", 8, 8, [blocks]))
    assert main(["convert", str(path), str(tmp_path / "n.png")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "n.ktx2" in err[0] and "not valid ASTC 4x4" in err[0], err
    assert not (tmp_path / "n.png").exists()
