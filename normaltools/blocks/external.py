"""BC7, EAC RG11 and ASTC 4×4 through maintained libraries (the optional ``[formats]`` extra).

- BC7: ``etcpak.compress_bc7`` on rgb = n·0.5 + 0.5 (8-bit, round to nearest), alpha 255;
- EAC RG11: ``etcpak.compress_eac_rg`` on x, y as 8-bit unorm (etcpak takes 8-bit input, so the
  11-bit format holds 8-bit precision here);
- ASTC 4×4 LDR: ARM's astcenc through ``astc-encoder-py`` in its normal-map mode
  (``ASTCENC_FLG_MAP_NORMAL``, swizzle RRRG: x in RGB, y in alpha), presets fast → FAST,
  normal → MEDIUM, best → THOROUGH. etcpak has no quality setting: ``quality`` is ignored there.

Decoding uses ``texture2ddecoder`` (a separate implementation; etcpak's own decompressors crash
on this platform). Images are padded to whole blocks by repeating the edge texels, as the
project's own encoder does.
"""

from __future__ import annotations

import numpy as np

from ..errors import NormaltoolsError

__all__ = [
    "EXTRA",
    "NEEDS",
    "FormatUnavailableError",
    "encode",
    "decode",
]

#: The optional packages each format needs, and the extra that installs them.
EXTRA = "formats"
NEEDS = {
    "bc7": ("etcpak", "texture2ddecoder"),
    "eac-rg11": ("etcpak", "texture2ddecoder"),
    "astc4x4": ("astc_encoder", "texture2ddecoder"),
}
_ASTC_PRESETS = {"fast": "FAST", "normal": "MEDIUM", "best": "THOROUGH"}


class FormatUnavailableError(NormaltoolsError):
    """A texture format's library is not installed (exit status 1)."""


def _module(name, format):
    import importlib

    try:
        return importlib.import_module(name)
    except ImportError:
        package = {"astc_encoder": "astc-encoder-py"}.get(name, name)
        raise FormatUnavailableError(
            f"{format} needs the optional package {package}: pip install 'normaltools[{EXTRA}]'"
        ) from None


#: The child that decodes ASTC: texture2ddecoder's ASTC decoder reads past its tables on some
#: invalid blocks and ends the process with SIGSEGV (random 4x4 blocks did, in 6 of 8 runs of 200
#: 32x32 images), so untrusted blocks are decoded where a crash cannot take the command with it.
_ASTC_CHILD = """
import sys, texture2ddecoder
width, height = (int(v) for v in sys.argv[1:3])
sys.stdout.buffer.write(texture2ddecoder.decode_astc(sys.stdin.buffer.read(), width, height, 4, 4))
"""


def _decode_astc_in_a_child(data: bytes, width: int, height: int) -> bytes:
    """texture2ddecoder's ASTC 4x4 decode of ``data`` (BGRA8, ``width`` × ``height``), run in a
    child Python (``_ASTC_CHILD``); ``InvalidDataError`` where the decoder crashes or fails."""
    import subprocess
    import sys

    from ..errors import InvalidDataError

    done = subprocess.run(
        [sys.executable, "-I", "-c", _ASTC_CHILD, str(width), str(height)], input=data, capture_output=True, timeout=600
    )
    if done.returncode != 0 or len(done.stdout) != width * height * 4:
        how = f"signal {-done.returncode}" if done.returncode < 0 else f"exit {done.returncode}"
        raise InvalidDataError(
            f"its ASTC blocks are not valid ASTC 4x4: the decoder (texture2ddecoder) failed on them ({how})"
        )
    return done.stdout


def _padded_unorm8(channels):
    from ..reference.blocks import blocks_of, image_of

    blocks = blocks_of(channels)
    height, width = blocks.shape[0] * 4, blocks.shape[1] * 4
    image = image_of(blocks, height, width)
    return np.ascontiguousarray(np.rint(np.clip(image, 0, 1) * 255).astype(np.uint8)), height, width


def encode(normals, *, format, quality="normal"):
    """(H, W, 3) unit normals → (BH, BW, 16) uint8 blocks."""
    h, w = normals.shape[:2]
    rows, columns = -(-h // 4), -(-w // 4)
    compressed = 0.5 * np.asarray(normals, np.float64) + 0.5
    if format in ("bc7", "eac-rg11"):
        etcpak = _module("etcpak", format)
        _module("texture2ddecoder", format)
        if format == "bc7":
            rgba = np.concatenate([compressed, np.ones((h, w, 1))], axis=2)
        else:
            rgba = np.concatenate([compressed[:, :, :2], np.zeros((h, w, 1)), np.ones((h, w, 1))], axis=2)
        image, height, width = _padded_unorm8(rgba)
        encoder = etcpak.compress_bc7 if format == "bc7" else etcpak.compress_eac_rg
        data = encoder(image.tobytes(), width, height)
    elif format == "astc4x4":
        astc = _module("astc_encoder", format)
        _module("texture2ddecoder", format)
        rgba = np.concatenate([compressed[:, :, :2], np.zeros((h, w, 1)), np.ones((h, w, 1))], axis=2)
        image, height, width = _padded_unorm8(rgba)
        preset = getattr(astc.ASTCQualityPreset, _ASTC_PRESETS[quality])
        config = astc.ASTCConfig(astc.ASTCProfile.LDR, 4, 4, 1, preset, astc.ASTCConfigFlags.MAP_NORMAL)
        context = astc.ASTCContext(config)
        data = context.compress(
            astc.ASTCImage(astc.ASTCType.U8, width, height, 1, image.tobytes()), astc.ASTCSwizzle.from_str("RRRG")
        )
    else:
        raise ValueError(format)
    return np.frombuffer(data, dtype=np.uint8).reshape(rows, columns, 16).copy()


def decode(blocks, *, format, height, width):
    """Blocks → (height, width, C) float64: rgb in [0, 1] (bc7) or x, y in [−1, 1]."""
    decoder = _module("texture2ddecoder", format)
    rows, columns = blocks.shape[:2]
    data = np.ascontiguousarray(blocks).tobytes()
    if format == "bc7":
        raw = decoder.decode_bc7(data, columns * 4, rows * 4)
    elif format == "eac-rg11":
        raw = decoder.decode_eacrg(data, columns * 4, rows * 4)
    else:
        raw = _decode_astc_in_a_child(data, columns * 4, rows * 4)
    bgra = np.frombuffer(raw, dtype=np.uint8).reshape(rows * 4, columns * 4, 4)[:height, :width] / 255.0
    if format == "bc7":
        return bgra[:, :, [2, 1, 0]]
    if format == "eac-rg11":
        return bgra[:, :, [2, 1]] * 2 - 1
    return bgra[:, :, [2, 3]] * 2 - 1  # ASTC normal mode: x in RGB, y in alpha
