"""NumPy reference for normal → height (least-squares integration of the slope field): written
for clarity, not speed; the ground truth ``normaltools/integrate.py`` is tested against.

Slopes (docs/conventions.md, "Normal → height"), strength s in texels:
``p = ∂h/∂col = −n.x/(s·n.z)``, ``q = ∂h/∂row = +n.y/(s·n.z)`` (OpenGL; DirectX negates q).
A texel with ``n.z ≤ 0.001·|n|`` (beyond 89.94°, or of zero length) has no finite slope: its p and
q are 0.

Frankot–Chellappa: with P, Q the DFTs of p and q and Dc, Dr the 2-D frequency responses of the
derivative, ``H = (conj(Dc)·P + conj(Dr)·Q) / (|Dc|² + |Dr|²)``, H(0) = 0. Here the response of
a filter is measured, not written down: it is the DFT of the filter applied (by
``reference.height.gradient``, wrap border) to a unit impulse. ``filter=None`` is the ideal
derivative of the band-limited interpolant, the same as the "spectral" filter (i·ω, 0 at an even
length's Nyquist bin). A frequency where the filter's gain relative to the ideal derivative is
below 10⁻³ (``|Dc|² + |Dr|² < 1e-6·(ωc² + ωr²)``) carries no slope that float32 normals could
hold (their ≈ 1e-7 relative noise would be amplified past 1e-4): its height is not determined
and is set to 0 (they are counted).

``border="reflect"`` extends h evenly across each edge (the edge texel repeated): the slope fields
are extended to a (2H, 2W) periodic field, p odd across column edges and even across row edges,
q the reverse, and integrated as above; the first quadrant is the height.

The residual ``‖D·h − (p, q)‖ / ‖(p, q)‖`` (Parseval: summed over frequencies) says how far the
slope field is from any height field under this derivative.
"""

from __future__ import annotations

import numpy as np

from .height import gradient

#: A texel with n.z at most this fraction of its length has no finite slope.
MIN_Z = 1e-3
#: Frequencies whose |Dc|² + |Dr|² is below this fraction of ωc² + ωr² are not determined.
MIN_GAIN_SQUARED = 1e-6


def slopes(normals, *, strength=1.0, y="opengl"):
    """(H, W, 3) normals → (p, q, invalid): float64 slopes and the mask of texels without one."""
    n = np.asarray(normals, dtype=np.float64)
    x, yy, z = n[..., 0], n[..., 1], n[..., 2]
    length = np.sqrt(x * x + yy * yy + z * z)
    invalid = z <= MIN_Z * length
    safe_z = np.where(invalid, 1.0, z) * strength
    p = np.where(invalid, 0.0, -x / safe_z)
    q = np.where(invalid, 0.0, yy / safe_z)
    if y == "directx":
        q = -q
    return p, q, invalid


def derivative_response(shape, filter=None):
    """(Dc, Dr): the DFTs of the filter's column and row derivatives of a unit impulse."""
    impulse = np.zeros(shape)
    impulse[0, 0] = 1.0
    d_col, d_row = gradient(impulse, filter=filter or "spectral", border="wrap")
    return np.fft.fft2(d_col), np.fft.fft2(d_row)


def even_extension(p, q):
    """(2H, 2W) slope fields of the even extension of h: p odd across column edges, even across
    row edges; q the reverse."""
    p_ext = np.block([[p, -p[:, ::-1]], [p[::-1, :], -p[::-1, ::-1]]])
    q_ext = np.block([[q, q[:, ::-1]], [-q[::-1, :], -q[::-1, ::-1]]])
    return p_ext, q_ext


def normal_to_height(normals, *, strength=1.0, y="opengl", border="wrap", filter=None):
    """(H, W, 3) normals → (height (H, W) float64 with mean 0, residual, undetermined count,
    invalid-texel count)."""
    p, q, invalid = slopes(normals, strength=strength, y=y)
    rows, cols = p.shape
    if border == "reflect":
        p, q = even_extension(p, q)
    P, Q = np.fft.fft2(p), np.fft.fft2(q)
    Dc, Dr = derivative_response(p.shape, filter)
    denominator = np.abs(Dc) ** 2 + np.abs(Dr) ** 2
    w_row = 2 * np.pi * np.fft.fftfreq(p.shape[0])[:, None]
    w_col = 2 * np.pi * np.fft.fftfreq(p.shape[1])[None, :]
    determined = denominator >= MIN_GAIN_SQUARED * (w_col**2 + w_row**2)
    determined &= denominator > 0
    determined[0, 0] = False  # the mean: H(0) = 0
    H = np.where(determined, (np.conj(Dc) * P + np.conj(Dr) * Q) / np.where(determined, denominator, 1.0), 0)
    height = np.fft.ifft2(H).real[:rows, :cols]
    total = np.sum(np.abs(P) ** 2 + np.abs(Q) ** 2)
    misfit = np.sum(np.abs(Dc * H - P) ** 2 + np.abs(Dr * H - Q) ** 2)
    residual = float(np.sqrt(misfit / total)) if total > 0 else 0.0
    undetermined = int(np.count_nonzero(~determined)) - 1
    if border == "reflect":  # count frequencies of the (H, W) cosine basis, not of the extension
        undetermined = _cosine_undetermined(determined, rows, cols)
    return height - height.mean(), residual, undetermined, int(np.count_nonzero(invalid))


def _cosine_undetermined(determined, rows, cols):
    """Undetermined cosine frequencies (k, l), 0 ≤ k < W, 0 ≤ l < H, except (0, 0)."""
    block = ~determined[:rows, :cols]
    return int(np.count_nonzero(block)) - int(block[0, 0])
