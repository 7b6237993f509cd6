"""What kind of image a command was given, and whether it fits where it goes: a height map, a
normal map or a colour picture, told apart by ``inspect``'s reading (docs/conventions.md,
"Reading a normal map"), and outputs that lose a normal map (JPEG).

A command given the wrong kind still runs (a height map may be colourful on purpose) but says so
in one warning on the ``normaltools`` logger; with ``strict=True`` the warning is an
``InvalidDataError`` instead, raised before anything is written.

- **height** (grey): one or two channels (grey, grey + alpha), or R = G = B.
- **normal map**: three channels whose vectors have unit length under one of inspect's sRGB
  readings (the median |length − 1| within ``inspect.NOT_NORMAL_LENGTH_ERROR``: the rule by which
  ``inspect`` calls a map rgb rather than "not a normal map"), or B = 0 with R, G centred on the
  flat code (the two-channel encodings of a height-derived map).
- **colour**: anything else (an albedo, a photograph).

Only a strided sample of at most ``inspect.SAMPLE_SIDE``² texels is read, as inspect's sRGB test
does, so the check costs little beside the command.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from .errors import InvalidDataError

__all__ = ["KINDS", "TWO_CHANNEL_CENTRE", "LOSSY_OUTPUTS", "image_kind", "check_kind", "check_normal_map_output"]

log = logging.getLogger("normaltools")

#: The kinds ``image_kind`` tells apart ("unknown": NaN or infinite texels).
KINDS = ("height", "normal map", "colour", "unknown")

#: B = 0 images whose |median x| + |median y| (codes mapped to [−1, 1]) is below this are taken
#: as two-channel normal maps: a height-derived map's slopes centre on 0.
TWO_CHANNEL_CENTRE = 0.1

#: Output extensions that store a normal map lossily, with what is lost.
LOSSY_OUTPUTS = {
    ".jpg": "JPEG is lossy: its 8×8 blocks and chroma subsampling bend the vectors (use .png)",
    ".jpeg": "JPEG is lossy: its 8×8 blocks and chroma subsampling bend the vectors (use .png)",
}

#: (expected, found) → (what the image looks like, what the command does with it anyway).
_MISMATCHES = {
    ("height", "colour"): ("a colour image, not a grey height map", "its luminance is taken as the height"),
    ("height", "normal map"): (
        "a normal map, not a height map (its texels have unit length)",
        "its luminance is taken as the height, which makes nonsense of the relief",
    ),
    ("normal map", "colour"): (
        "a colour image, not a normal map (its texels are far from unit length)",
        "it is read as a normal map anyway",
    ),
    ("normal map", "height"): ("a grey image (a height map?), not a normal map", "it is read as a normal map anyway"),
}


def image_kind(image) -> str:
    """``"height"``, ``"normal map"`` or ``"colour"`` for an image as ``read_image`` returns it.

    Parameters
    ----------
    image : (H, W) or (H, W, C) array_like
        uint8, uint16 or float values in [0, 1].

    Returns
    -------
    str
        One of ``KINDS`` (the module docstring gives the rules).
    """
    from .inspect import NOT_NORMAL_LENGTH_ERROR, srgb_scores, strided_sample, unit_values

    image = np.asarray(image)
    if image.ndim == 2 or image.shape[2] < 3 or 0 in image.shape:
        return "height"
    sample = strided_sample(image[:, :, :3])
    if sample.dtype.kind == "f" and not np.isfinite(sample).all():
        return "unknown"  # NaN or infinite texels: the command's own check refuses them
    if sample.dtype.kind == "f":
        sample = np.clip(sample, -1.0, 2.0)  # beyond this no reading gives unit lengths anyway
    if np.all(sample[:, :, 0] == sample[:, :, 1]) and np.all(sample[:, :, 1] == sample[:, :, 2]):
        return "height"
    unit = unit_values(sample)
    if not np.any(sample[:, :, 2]):
        scores = srgb_scores(unit[:, :, :2], "two")
        return "normal map" if min(scores.values()) < TWO_CHANNEL_CENTRE else "colour"
    scores = srgb_scores(unit, "three")
    return "normal map" if min(scores.values()) <= NOT_NORMAL_LENGTH_ERROR else "colour"


def check_kind(image, expected: str, *, name, strict: bool = False) -> str:
    """Warn (one line naming ``name``) when ``image`` is not of the ``expected`` kind
    ("height" or "normal map"); ``strict``: raise ``InvalidDataError`` instead. Returns the kind
    found."""
    found = image_kind(image)
    mismatch = _MISMATCHES.get((expected, found))
    if mismatch is not None:
        looks, anyway = mismatch
        _complain(f"{name}: looks like {looks}", anyway, strict)
    return found


def check_normal_map_output(path, *, strict: bool = False) -> None:
    """Warn (``strict``: raise ``InvalidDataError``) when ``path`` names a lossy format for a
    normal map."""
    reason = LOSSY_OUTPUTS.get(Path(path).suffix.lower())
    if reason is not None:
        _complain(f"{path}: {reason}", "written anyway", strict)


def _complain(message: str, anyway: str, strict: bool) -> None:
    if strict:
        raise InvalidDataError(f"{message}; refused (strict)")
    log.warning("%s; %s", message, anyway)
