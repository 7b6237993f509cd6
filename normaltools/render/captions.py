"""Captions drawn into pictures meant to be looked at (``preview``'s columns say which reading of
the green channel they show). The glyphs come from Pillow's default font (no font file of our
own); the text is white on a darkened box, drawn on the linear image before its sRGB encoding.
"""

from __future__ import annotations

import numpy as np

__all__ = ["BOX_SHADE", "caption"]

#: Darkening of the box behind a caption (the picture's values are multiplied by this).
BOX_SHADE = 0.3


def caption(image, text: str, *, points: int | None = None) -> np.ndarray:
    """``image`` (H, W, 3) float32, linear, with ``text`` written in its top left corner.

    ``points``: the font size, by default a sixteenth of the smaller side (at least 10). Text
    wider than the image is cut at its right edge.
    """
    from PIL import Image, ImageDraw, ImageFont

    image = np.array(image, dtype=np.float32, copy=True)
    rows, cols = image.shape[:2]
    points = points or max(10, min(rows, cols) // 16)
    try:
        font = ImageFont.load_default(size=points)  # Pillow ≥ 10.1: a scalable font
    except TypeError:
        font = ImageFont.load_default()
    margin = max(2, points // 3)
    mask = Image.new("L", (cols, rows), 0)
    draw = ImageDraw.Draw(mask)
    left, top, right, bottom = draw.textbbox((margin, margin), text, font=font)
    box = (
        slice(max(0, top - margin // 2), min(rows, bottom + margin // 2)),
        slice(max(0, left - margin // 2), min(cols, right + margin // 2)),
    )
    draw.text((margin, margin), text, fill=255, font=font)
    coverage = np.asarray(mask, np.float32)[:, :, None] / 255
    image[box] *= np.float32(BOX_SHADE)
    return image * (1 - coverage) + coverage
