"""NumPy reference for the per-texel step of ``inspect_normal_map``: the two curl terms of the
slope field, written for clarity, not speed; the ground truth ``kernels/inspect.cl`` is tested
against.

Read as OpenGL, slopes are ``p = −n.x/n.z`` and ``q = +n.y/n.z`` (docs/conventions.md, "Reading a normal
map"). With central differences, ``a = ∂p/∂row`` and ``b = ∂q/∂col``; the curl is ``a − b`` under
the OpenGL reading and ``a + b`` under the DirectX one (q changes sign). A texel contributes only
when its four neighbours have ``n.z > 0.1·|n|`` (slopes below 10) and the opposite neighbours
are less than 45° apart (no jump, e.g. a UV-island border); border texels never contribute.
"""

from __future__ import annotations

import numpy as np

MIN_Z = 0.1
JUMP_COSINE = float(np.cos(np.radians(45.0)))


def curl_terms(normals):
    """(H, W, 3) normals → (a, b, valid): float64 (H, W) planes and the bool mask of texels used."""
    n = np.asarray(normals, dtype=np.float64)
    rows, cols = n.shape[:2]
    length = np.linalg.norm(n, axis=-1)
    unit = n / np.where(length > 0, length, 1)[..., None]
    steep = ~(n[..., 2] > MIN_Z * length)
    z = np.where(steep, 1.0, n[..., 2])
    p = -n[..., 0] / z
    q = n[..., 1] / z
    a = np.zeros((rows, cols))
    b = np.zeros((rows, cols))
    valid = np.zeros((rows, cols), dtype=bool)
    if rows < 3 or cols < 3:
        return a, b, valid
    inner = (slice(1, -1), slice(1, -1))
    up, down = (slice(0, -2), slice(1, -1)), (slice(2, None), slice(1, -1))
    left, right = (slice(1, -1), slice(0, -2)), (slice(1, -1), slice(2, None))
    a[inner] = (p[down] - p[up]) / 2
    b[inner] = (q[right] - q[left]) / 2
    ok = ~(steep[up] | steep[down] | steep[left] | steep[right])
    ok &= np.sum(unit[up] * unit[down], axis=-1) >= JUMP_COSINE
    ok &= np.sum(unit[left] * unit[right], axis=-1) >= JUMP_COSINE
    valid[inner] = ok
    a[~valid] = 0
    b[~valid] = 0
    return a, b, valid


def curl_energies(normals):
    """Per-row sums of (a − b)², (a + b)², a² + b² and of the texels used: an (H, 4) float64
    array (columns: OpenGL curl, DirectX curl, mixed energy, count)."""
    a, b, valid = curl_terms(normals)
    return np.stack(
        [
            np.sum((a - b) ** 2, axis=1),
            np.sum((a + b) ** 2, axis=1),
            np.sum(a * a + b * b, axis=1),
            np.sum(valid, axis=1).astype(np.float64),
        ],
        axis=1,
    )
