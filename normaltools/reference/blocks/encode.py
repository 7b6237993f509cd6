"""NumPy reference encoders for normal maps in BC5 (UNORM, SNORM), BC3n and BC1, and for one
scalar channel in BC4 (UNORM, SNORM): written for clarity, not speed; the ground truth the OpenCL
``blocks.cl`` BC5 and BC4 kernels are tested against.

Two-channel formats (BC5, BC3n) store x and y; the shader rebuilds ``z = sqrt(max(0, 1 − x² −
y²))``. The error that matters is the angle between the original unit normal n and the rebuilt
one, so the encoder measures ``d² = |n − n̂|²`` (``2 − 2 cos θ``, computed as a difference so that
it keeps its precision at small angles), with ``n̂`` the rebuilt normal, normalized where
``x² + y² > 1``. Per block (4 × 4 texels, edge texels replicated past the image):

1. Targets in code units, per channel: UNORM ``t = (v + 1)·127.5`` in [0, 255], SNORM ``t = 127·v``
   in [−127, 127], BC1 green ``t = (v + 1)·31.5`` in [0, 63]; ``hi = ceil(max t)``,
   ``lo = floor(min t)`` (so a constant block is bracketed by the codes either side of it).
2. Endpoints (a ≥ b, written r0 = a, r1 = b: the 8-value palette, or a constant when a = b):
   separable weighted error ``Σ w (t − p)²`` with the first-order angular weights
   ``w = 1 + v²/max(z, 0.1)²`` (``|∂n̂/∂x|²``) and each texel's nearest palette entry.
   - the centre (ca, cb): (hi, lo), then one weighted least-squares refit of the two endpoints
     for the chosen indices (rounded, clamped; kept if better);
   - ``fast``: the centre refitted once more the same way (kept if better);
   - ``normal``: the best of every (ca + i, cb + j), ``|i|, |j| ≤ 2``;
   - ``best``: ``|i|, |j| ≤ 3``, then (after step 3's finalists) one polish step on the true
     ``Σ d²`` per channel, x then y: of the four moves of one endpoint by ±1, the one with the
     lowest ``Σ d²`` below the current pair's, with the other channel's indices fixed.
3. Indices: every quality chooses the pair (x index, y index) of each texel that minimizes ``d²``
   jointly among each channel's three nearest entries (9 pairs; the per-channel nearest pair is
   one of them, so no texel is farther than with nearest indices). ``fast`` does so for its twice
   refitted centre; ``normal`` and ``best`` first choose per channel between the searched pair and
   the range pair (hi, lo) by that joint ``Σ d²`` (four finalists) — so no block is worse than
   the plain range encoding.

BC4 (``encode_bc4``) is one such channel on its own, a scalar rather than a normal's component:
targets UNORM ``t = 255·v`` for v in [0, 1], SNORM ``t = 127·v`` for v in [−1, 1] (clamped), unit
weights (the error is the value's, not an angle's), step 2's search at the quality's radius, and
each texel's nearest entry. ``best`` searches ±4 codes (``SCALAR_SEARCH_RADIUS``); there is no
normal to polish on.

Ties go to the first candidate in the order written (i then j ascending; indices ascending): the
kernel follows the same order. Arithmetic is float32 as in the kernel.
"""

from __future__ import annotations

import numpy as np

from . import bc4

#: Channel kinds: (code of v: scale, offset), code range, palette entries, decode denominator.
CHANNELS = {
    "unorm8": dict(scale=127.5, offset=127.5, low=0, high=255, entries=8),
    "snorm8": dict(scale=127.0, offset=0.0, low=-127, high=127, entries=8),
    "unorm6": dict(scale=31.5, offset=31.5, low=0, high=63, entries=4),
}
#: BC4's scalar channels: code of v = scale·v, v in [0, 1] (UNORM) or [−1, 1] (SNORM).
SCALAR_CHANNELS = {False: dict(kind="unorm8", scale=255.0, low=0.0), True: dict(kind="snorm8", scale=127.0, low=-1.0)}
#: Two-channel formats → (x channel, y channel).
FORMAT_CHANNELS = {"bc5": ("unorm8", "unorm8"), "bc5s": ("snorm8", "snorm8"), "bc3n": ("unorm8", "unorm6")}
#: Endpoint search radius per quality (two-channel formats; ``best`` then polishes).
SEARCH_RADIUS = {"fast": 0, "normal": 2, "best": 3}
#: BC4's endpoint search radius per quality (no polish follows it).
SCALAR_SEARCH_RADIUS = {"fast": 0, "normal": 2, "best": 4}
MIN_Z = np.float32(0.1)
F32 = np.float32


def blocks_of(image):
    """(H, W, C) → (BH, BW, 16, C): 4×4 blocks, texel i = 4·row + col, edge texels replicated."""
    h, w = image.shape[:2]
    padded = np.pad(image, [(0, -h % 4), (0, -w % 4), (0, 0)], mode="edge")
    bh, bw = padded.shape[0] // 4, padded.shape[1] // 4
    return padded.reshape(bh, 4, bw, 4, -1).transpose(0, 2, 1, 3, 4).reshape(bh, bw, 16, -1)


def image_of(blocks, height, width):
    """(BH, BW, 16, C) → (height, width, C): the inverse of ``blocks_of`` (padding dropped)."""
    bh, bw = blocks.shape[:2]
    image = blocks.reshape(bh, bw, 4, 4, -1).transpose(0, 2, 1, 3, 4).reshape(bh * 4, bw * 4, -1)
    return image[:height, :width]


def palette_f32(a, b, entries):
    """Encoder palette for endpoints a ≥ b (B,) float32 → (B, entries) float32, code units."""
    a = a[:, None]
    b = b[:, None]
    if entries == 8:
        k = np.arange(1, 7, dtype=F32)[None, :]
        inner = ((F32(7) - k) * a + k * b) / F32(7)
    else:
        k = np.arange(1, 3, dtype=F32)[None, :]
        inner = ((F32(3) - k) * a + k * b) / F32(3)
    return np.concatenate([a, b, inner], axis=1).astype(F32)


def decoded(p, kind):
    """Palette values in code units → channel values in [−1, 1] (float32)."""
    c = CHANNELS[kind]
    if kind == "snorm8":
        return (p / F32(127)).astype(F32)
    return (p / F32(c["high"]) * F32(2) - F32(1)).astype(F32)


def _nearest(t, pal):
    """(B, 16) targets, (B, E) palette → indices (B, 16) and squared distances (B, 16)."""
    d = (t[:, :, None] - pal[:, None, :]) ** 2
    index = np.argmin(d, axis=2)
    return index, np.take_along_axis(d, index[:, :, None], axis=2)[:, :, 0]


def _weighted_error(t, w, a, b, entries):
    _, d = _nearest(t, palette_f32(a, b, entries))
    return np.sum(w * d, axis=1, dtype=F32)


def _refit(t, w, a, b, kind):
    """One weighted least-squares fit of (a, b) for the current nearest indices."""
    c = CHANNELS[kind]
    entries = c["entries"]
    index, _ = _nearest(t, palette_f32(a, b, entries))
    steps = F32(entries - 1)
    frac = np.where(index == 0, F32(0), np.where(index == 1, F32(1), (index - 1).astype(F32) / steps))
    alpha, beta = F32(1) - frac, frac  # p = alpha·a + beta·b
    saa = np.sum(w * alpha * alpha, axis=1, dtype=F32)
    sab = np.sum(w * alpha * beta, axis=1, dtype=F32)
    sbb = np.sum(w * beta * beta, axis=1, dtype=F32)
    sat = np.sum(w * alpha * t, axis=1, dtype=F32)
    sbt = np.sum(w * beta * t, axis=1, dtype=F32)
    det = saa * sbb - sab * sab
    ok = det > F32(1e-6) * (saa * sbb + F32(1e-30))
    safe = np.where(ok, det, F32(1))
    fa = np.clip(np.rint((sbb * sat - sab * sbt) / safe), c["low"], c["high"]).astype(F32)
    fb = np.clip(np.rint((saa * sbt - sab * sat) / safe), c["low"], c["high"]).astype(F32)
    ok &= fa >= fb
    better = ok & (_weighted_error(t, w, fa, fb, entries) < _weighted_error(t, w, a, b, entries))
    return np.where(better, fa, a), np.where(better, fb, b)


def _search(t, w, kind, radius):
    c = CHANNELS[kind]
    hi = np.clip(np.ceil(t.max(axis=1)), c["low"], c["high"]).astype(F32)
    lo = np.clip(np.floor(t.min(axis=1)), c["low"], c["high"]).astype(F32)
    centre_a, centre_b = _refit(t, w, hi, lo, kind)
    if radius == 0:
        return centre_a, centre_b, hi, lo
    best_a, best_b = centre_a.copy(), centre_b.copy()
    best = np.full(t.shape[0], np.inf, dtype=F32)
    for i in range(-radius, radius + 1):
        for j in range(-radius, radius + 1):
            a = np.clip(centre_a + F32(i), c["low"], c["high"]).astype(F32)
            b = np.clip(centre_b + F32(j), c["low"], c["high"]).astype(F32)
            error = np.where(a >= b, _weighted_error(t, w, a, b, c["entries"]), F32(np.inf))
            better = error < best
            best = np.where(better, error, best)
            best_a = np.where(better, a, best_a)
            best_b = np.where(better, b, best_b)
    return best_a, best_b, hi, lo


def _distance2(n, X, Y):
    """|n − rebuild(X, Y)|² for n (..., 3) broadcast against X, Y (float32)."""
    x, y, z = n[..., 0], n[..., 1], n[..., 2]
    s = X * X + Y * Y
    inside = s < F32(1)
    Z = np.sqrt(np.maximum(F32(1) - s, F32(0)))
    r = F32(1) / np.sqrt(np.maximum(s, F32(1)))
    dx = np.where(inside, x - X, x - X * r)
    dy = np.where(inside, y - Y, y - Y * r)
    dz = np.where(inside, z - Z, z)
    return (dx * dx + dy * dy + dz * dz).astype(F32)


#: Joint index choice looks at each channel's three nearest entries (9 pairs, not 64).
CANDIDATES = 3


def _candidates(v, pal):
    """(B, 16) values, (B, E) palette → (B, 16, K) indices of the K nearest entries, ties to the lower index."""
    d = (v[:, :, None] - pal[:, None, :]) ** 2
    return np.argsort(d, axis=2, kind="stable")[:, :, : min(CANDIDATES, pal.shape[1])]


def _joint(n, px, py):
    """Per texel the (x, y) index pair, among each channel's nearest entries, minimizing d²;
    returns the indices and the block's Σ d²."""
    cx = _candidates(np.clip(n[:, :, 0], F32(-1), F32(1)), px)
    cy = _candidates(np.clip(n[:, :, 1], F32(-1), F32(1)), py)
    X = np.take_along_axis(np.broadcast_to(px[:, None, :], (px.shape[0], 16, px.shape[1])), cx, axis=2)
    Y = np.take_along_axis(np.broadcast_to(py[:, None, :], (py.shape[0], 16, py.shape[1])), cy, axis=2)
    k = cy.shape[2]
    d = _distance2(n[:, :, None, None, :], X[:, :, :, None], Y[:, :, None, :])
    flat = d.reshape(d.shape[0], 16, -1)
    choice = np.argmin(flat, axis=2)
    ix = np.take_along_axis(cx, (choice // k)[:, :, None], axis=2)[:, :, 0]
    iy = np.take_along_axis(cy, (choice % k)[:, :, None], axis=2)[:, :, 0]
    cost = np.sum(np.take_along_axis(flat, choice[:, :, None], axis=2)[:, :, 0], axis=1, dtype=F32)
    return ix, iy, cost


def _joint_indices(n, px, py):
    ix, iy, _ = _joint(n, px, py)
    return ix, iy


def _joint_cost(n, px, py):
    return _joint(n, px, py)[2]


def _channel_cost(n, pal_moving, other_values, moving_is_x):
    """Σ over texels of min over the moving channel's entries of d², the other channel fixed."""
    if moving_is_x:
        d = _distance2(n[:, :, None, :], pal_moving[:, None, :], other_values[:, :, None])
    else:
        d = _distance2(n[:, :, None, :], other_values[:, :, None], pal_moving[:, None, :])
    return np.sum(d.min(axis=2), axis=1, dtype=F32)


#: The polish step's moves (Δa, Δb): one endpoint by ±1, in the kernel's order.
MOVES = [(-1, 0), (0, -1), (0, 1), (1, 0)]


def _polish(n, a, b, kind, other_values, moving_is_x):
    """One step per block: the move of ``MOVES`` with the lowest channel cost below the current."""
    c = CHANNELS[kind]
    best = _channel_cost(n, decoded(palette_f32(a, b, c["entries"]), kind), other_values, moving_is_x)
    best_a, best_b = a, b
    for i, j in MOVES:
        na = np.clip(a + F32(i), c["low"], c["high"]).astype(F32)
        nb = np.clip(b + F32(j), c["low"], c["high"]).astype(F32)
        cost = _channel_cost(n, decoded(palette_f32(na, nb, c["entries"]), kind), other_values, moving_is_x)
        better = (na >= nb) & (cost < best)
        best = np.where(better, cost, best)
        best_a = np.where(better, na, best_a)
        best_b = np.where(better, nb, best_b)
    return best_a, best_b


def encode_two_channel(normals, *, format="bc5", quality="normal"):
    """(H, W, 3) unit normals → (BH, BW, 16) uint8 blocks of ``format`` (bc5, bc5s, bc3n)."""
    n = blocks_of(np.asarray(normals, dtype=F32))
    bh, bw = n.shape[:2]
    n = n.reshape(-1, 16, 3)
    kinds = FORMAT_CHANNELS[format]
    v = np.clip(n[:, :, :2], F32(-1), F32(1))
    zz = np.maximum(n[:, :, 2], MIN_Z) ** 2
    ends, ranges = [], []
    for axis, kind in enumerate(kinds):
        c = CHANNELS[kind]
        t = (v[:, :, axis] * F32(c["scale"]) + F32(c["offset"])).astype(F32)
        w = (F32(1) + v[:, :, axis] ** 2 / zz).astype(F32)
        a, b, hi, lo = _search(t, w, kind, SEARCH_RADIUS[quality])
        if quality == "fast":
            a, b = _refit(t, w, a, b, kind)
        ends.append((a, b))
        ranges.append((hi, lo))
    (ax, bx), (ay, by) = ends
    px = lambda: decoded(palette_f32(ax, bx, CHANNELS[kinds[0]]["entries"]), kinds[0])  # noqa: E731
    py = lambda: decoded(palette_f32(ay, by, CHANNELS[kinds[1]]["entries"]), kinds[1])  # noqa: E731
    if quality == "fast":
        ix, iy = _joint_indices(n, px(), py())
    else:
        # Finalists: each channel's searched pair or its range pair (hi, lo), by the joint d².
        # The range pair with joint indices is never worse than the range pair with nearest
        # indices, so no block ends worse than that plain encoding.
        best = np.full(n.shape[0], np.inf, dtype=F32)
        chosen = [e.copy() for e in (ax, bx, ay, by)]
        for use_x, use_y in ((ends[0], ends[1]), (ranges[0], ends[1]), (ends[0], ranges[1]), (ranges[0], ranges[1])):
            cost = _joint_cost(
                n,
                decoded(palette_f32(*use_x, entries=CHANNELS[kinds[0]]["entries"]), kinds[0]),
                decoded(palette_f32(*use_y, entries=CHANNELS[kinds[1]]["entries"]), kinds[1]),
            )
            better = cost < best
            best = np.where(better, cost, best)
            chosen = [np.where(better, new, old) for new, old in zip((*use_x, *use_y), chosen)]
        ax, bx, ay, by = chosen
        ix, iy = _joint_indices(n, px(), py())
        if quality == "best":
            ax, bx = _polish(n, ax, bx, kinds[0], np.take_along_axis(py(), iy, axis=1), True)
            ix, iy = _joint_indices(n, px(), py())
            ay, by = _polish(n, ay, by, kinds[1], np.take_along_axis(px(), ix, axis=1), False)
            ix, iy = _joint_indices(n, px(), py())
    out = _pack(format, ax, bx, ix, ay, by, iy)
    return out.reshape(bh, bw, 16)


def encode_bc4(values, *, signed=False, quality="normal"):
    """(H, W) scalars → (BH, BW, 8) uint8 BC4 blocks (UNORM: v in [0, 1]; ``signed``: SNORM, [−1, 1])."""
    scalar = SCALAR_CHANNELS[signed]
    v = blocks_of(np.asarray(values, dtype=F32)[:, :, None])
    bh, bw = v.shape[:2]
    v = np.clip(v.reshape(-1, 16), F32(scalar["low"]), F32(1))
    t = (v * F32(scalar["scale"])).astype(F32)
    w = np.ones_like(t)
    a, b, _, _ = _search(t, w, scalar["kind"], SCALAR_SEARCH_RADIUS[quality])
    index, _ = _nearest(t, palette_f32(a, b, 8))
    return bc4.pack_bc4(a.astype(np.int64), b.astype(np.int64), index, signed=signed).reshape(bh, bw, 8)


def _pack(format, ax, bx, ix, ay, by, iy):
    ax, bx, ay, by = (np.asarray(e).astype(np.int64) for e in (ax, bx, ay, by))
    if format in ("bc5", "bc5s"):
        signed = format == "bc5s"
        return np.concatenate(
            [bc4.pack_bc4(ax, bx, ix, signed=signed), bc4.pack_bc4(ay, by, iy, signed=signed)], axis=1
        )
    # BC3n: x in the alpha block, y in BC1 green (R = 31: Unity's a·r unpacking reads x), B = 0.
    c0 = (31 << 11) | (ay << 5)
    c1 = (31 << 11) | (by << 5)
    return np.concatenate([bc4.pack_bc4(ax, bx, ix, signed=False), bc4.pack_bc1(c0, c1, iy)], axis=1)


def encode_bc1(normals):
    """(H, W, 3) unit normals → (BH, BW, 8) BC1 blocks of rgb = n·0.5 + 0.5 (four-colour mode).

    Endpoints are the block's extremes along its principal axis (power iteration on the colour
    covariance), quantized to 5:6:5; each texel takes the nearest of the four colours.
    """
    rgb = blocks_of((np.asarray(normals, dtype=np.float64) * 0.5 + 0.5).clip(0, 1))
    bh, bw = rgb.shape[:2]
    rgb = rgb.reshape(-1, 16, 3)
    mean = rgb.mean(axis=1, keepdims=True)
    centred = rgb - mean
    cov = np.einsum("bic,bid->bcd", centred, centred)
    axis = np.ones((rgb.shape[0], 3))
    for _ in range(8):
        axis = np.einsum("bcd,bd->bc", cov, axis)
        axis /= np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-12)
    proj = np.einsum("bic,bc->bi", centred, axis)
    lo = mean[:, 0] + proj.min(axis=1)[:, None] * axis
    hi = mean[:, 0] + proj.max(axis=1)[:, None] * axis
    scale = np.array([31.0, 63.0, 31.0])

    def pack565(c):
        q = np.rint(np.clip(c, 0, 1) * scale).astype(np.int64)
        return (q[:, 0] << 11) | (q[:, 1] << 5) | q[:, 2]

    c0, c1 = pack565(hi), pack565(lo)
    swap = c0 < c1
    c0, c1 = np.where(swap, c1, c0), np.where(swap, c0, c1)
    a, b = bc4.rgb565(c0), bc4.rgb565(c1)
    pal = np.stack([a, b, (2 * a + b) / 3, (a + 2 * b) / 3], axis=1)
    d = np.sum((rgb[:, :, None, :] - pal[:, None, :, :]) ** 2, axis=3)
    index = np.where((c0 == c1)[:, None], 0, np.argmin(d, axis=2))
    return bc4.pack_bc1(c0, c1, index).reshape(bh, bw, 8)
