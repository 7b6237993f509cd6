"""The pinhole camera: primary rays and the projection of points to pixels.

Convention (docs/render.md, "Camera"): a right-handed world; ``forward = normalize(target − eye)``,
``right = normalize(forward × up)``, ``true_up = right × forward``. The image is W × H square
pixels, aspect W/H, vertical field of view ``fov`` degrees: with ``k = tan(fov/2)``, the image
point (x, y) in pixel units (x to the right from the left edge, y down from the top edge) looks
along ``forward + k·(2x/W − 1)·(W/H)·right + k·(1 − 2y/H)·true_up``. Pixel (col, row) is sampled
through its centre (col + ½, row + ½), row 0 at the top; N×N supersampling samples
(col + (i + ½)/N, row + (j + ½)/N), i, j = 0..N−1, and averages them (box filter).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..errors import UsageError

__all__ = [
    "Camera",
]


def _vector(name, value):
    try:
        vector = np.asarray(value, dtype=np.float64).reshape(3)
    except (TypeError, ValueError):
        raise UsageError(f"{name} must be three numbers, not {value!r}") from None
    if not np.isfinite(vector).all():
        raise UsageError(f"{name} must be finite, not {tuple(vector)}")
    return vector


@dataclasses.dataclass(frozen=True)
class Camera:
    """A pinhole camera.

    Parameters
    ----------
    eye, target, up : (3,) array_like
        Where it stands, what it looks at, which way is up (not parallel to the view).
    fov : float
        Vertical field of view in degrees, 0 < fov < 180.
    width, height : int
        Image size in pixels.
    """

    eye: tuple
    target: tuple
    up: tuple
    fov: float
    width: int
    height: int

    def __post_init__(self):
        eye, target, up = _vector("eye", self.eye), _vector("target", self.target), _vector("up", self.up)
        object.__setattr__(self, "eye", tuple(eye))
        object.__setattr__(self, "target", tuple(target))
        object.__setattr__(self, "up", tuple(up))
        if not (0 < float(self.fov) < 180):
            raise UsageError(f"the field of view must lie between 0 and 180 degrees, not {self.fov}")
        for name in ("width", "height"):
            value = getattr(self, name)
            if int(value) != value or not 1 <= int(value) <= 32768:
                raise UsageError(f"image {name} must be a whole number in 1..32768, not {value}")
            object.__setattr__(self, name, int(value))
        forward = target - eye
        if np.linalg.norm(forward) == 0:
            raise UsageError("the eye and the target are the same point")
        forward = forward / np.linalg.norm(forward)
        right = np.cross(forward, up)
        if np.linalg.norm(right) <= 1e-9 * np.linalg.norm(up):
            raise UsageError("up is parallel to the view direction; choose another up")

    def basis(self):
        """``(forward, right, true_up)`` unit vectors, float64."""
        eye, target, up = (np.array(v) for v in (self.eye, self.target, self.up))
        forward = (target - eye) / np.linalg.norm(target - eye)
        right = np.cross(forward, up)
        right /= np.linalg.norm(right)
        return forward, right, np.cross(right, forward)

    def directions_at(self, x, y):
        """Unnormalized float64 ray directions through image points (x, y) in pixel units."""
        forward, right, true_up = self.basis()
        k = math.tan(math.radians(self.fov) / 2)
        sx = k * (2 * np.asarray(x, np.float64) / self.width - 1) * (self.width / self.height)
        sy = k * (1 - 2 * np.asarray(y, np.float64) / self.height)
        return forward + sx[..., None] * right + sy[..., None] * true_up

    def rays(self, supersample: int = 1):
        """Primary rays, ``(origins, directions)`` as (H, W, S, 3) float32, S = supersample².

        Directions are unit length; sample ``j·N + i`` of a pixel is at
        (col + (i + ½)/N, row + (j + ½)/N).
        """
        n = int(supersample)
        if n != supersample or n < 1:
            raise UsageError(f"supersample must be a whole number >= 1, not {supersample}")
        offsets = (np.arange(n) + 0.5) / n
        forward, right, true_up = self.basis()
        k = math.tan(math.radians(self.fov) / 2)
        # The two screen coordinates separate: (H·n) row terms plus (W·n) column terms, summed.
        y = (np.arange(self.height)[:, None] + offsets[None, :]).reshape(-1)
        x = (np.arange(self.width)[:, None] + offsets[None, :]).reshape(-1)
        sx = k * (2 * x / self.width - 1) * (self.width / self.height)
        sy = k * (1 - 2 * y / self.height)
        column_part = (forward + sx[:, None] * right).astype(np.float32)  # (W·n, 3)
        row_part = (sy[:, None] * true_up).astype(np.float32)  # (H·n, 3)
        directions = row_part.reshape(self.height, n, 1, 1, 3) + column_part.reshape(1, 1, self.width, n, 3)
        directions = directions.transpose(0, 2, 1, 3, 4).reshape(self.height, self.width, n * n, 3)
        directions /= np.sqrt(np.einsum("...i,...i->...", directions, directions))[..., None]
        origins = np.broadcast_to(np.array(self.eye, np.float32), directions.shape)
        return origins, np.ascontiguousarray(directions, dtype=np.float32)

    def project(self, points):
        """Image coordinates (x, y) in pixel units of world points, and whether each is in front.

        The inverse of ``directions_at``: a point on the ray through (x, y) projects to (x, y).
        """
        forward, right, true_up = self.basis()
        relative = np.asarray(points, np.float64) - np.array(self.eye)
        depth = relative @ forward
        k = math.tan(math.radians(self.fov) / 2)
        safe = np.where(depth > 0, depth, 1)
        sx = (relative @ right) / safe / (k * self.width / self.height)
        sy = (relative @ true_up) / safe / k
        x = (sx + 1) * self.width / 2
        y = (1 - sy) * self.height / 2
        return np.stack([x, y], axis=-1), depth > 0

    def pixel_footprint(self, distance):
        """World size of one pixel at ``distance`` along the view axis."""
        return 2 * distance * math.tan(math.radians(self.fov) / 2) / self.height
