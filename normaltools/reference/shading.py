"""NumPy reference of tangent-space shading (docs/conventions.md, "Shading (tangent space)"), for clarity.

Per pixel, with the interpolated vertex normal vN and tangent vT (not renormalized) and the
vertex sign w:

- the map's normal n_t: bilinear with repeat wrapping at uv (texel centres at
  ((col + ½)/W, 1 − (row + ½)/H)), renormalized; (0, 0, 1) where there is no map or no direction;
  with a mip chain, trilinear: the unnormalized bilinear samples of levels ⌊λ⌋ and ⌊λ⌋ + 1 blended
  by λ − ⌊λ⌋, then renormalized (λ = log₂ of the texel footprint, ≤ 0 = level 0);
- the per-pixel frame ``B = w·cross(vN, vT)``; world lighting uses
  ``n = normalize(n_t.x·vT + n_t.y·B + n_t.z·vN)`` with ``l = normalize(L)``, ``v = normalize(V)``;
  tangent lighting (the notes' way) rotates L and V by the rows vT, B, vN and uses n_t;
- ``h = normalize(l + v)``; diffuse ``max(n·l, 0)``; specular ``max(n·h, 0)^shininess`` where
  ``n·l > 0``, else 0;
- colour = ambient·albedo + (1 − shadow)·light·(kd·diffuse·albedo + ks·specular·specular colour).

"normalize" of a zero vector is the zero vector (so a light at the shaded point, or l = −v, adds
nothing), never NaN. The kernel (``kernels/shading.cl``) follows the same operation order.
"""

from __future__ import annotations

import numpy as np


def safe_normalize(x):
    """x/|x| along the last axis, zero where |x| = 0."""
    length2 = np.sum(x * x, axis=-1, keepdims=True)
    ok = length2 > 0
    return np.where(ok, x / np.sqrt(np.where(ok, length2, 1)), 0).astype(x.dtype)


def interpolate_surface(positions, normals, tangents, uv, indices, triangle, barycentric):
    """Attributes at ray hits: ``(position, normal, tangent, uv)`` with (1 − b1 − b2, b1, b2) weights.

    The normal and tangent xyz are interpolated and not renormalized; w is vertex 0's (a
    triangle's three corners share it on a well-formed mesh). Misses (triangle −1) get zeros.
    """
    hit = triangle >= 0
    corners = indices[np.where(hit, triangle, 0)]
    b1 = barycentric[:, 0:1].astype(np.float32)
    b2 = barycentric[:, 1:2].astype(np.float32)
    b0 = np.float32(1) - b1 - b2

    def blend(values):
        v = values[corners]
        return (b0 * v[:, 0] + b1 * v[:, 1] + b2 * v[:, 2]).astype(np.float32)

    position = blend(positions)
    normal = blend(normals)
    tangent = np.concatenate([blend(tangents[:, :3]), tangents[corners[:, 0], 3:4]], axis=1)
    coords = blend(uv)
    mask = hit[:, None]
    return (
        np.where(mask, position, 0),
        np.where(mask, normal, 0),
        np.where(mask, tangent, 0),
        np.where(mask, coords, 0),
    )


def bilinear(texture, uv):
    """Bilinear, repeat-wrapped samples of an (H, W, 3) float32 texture at (P, 2) uv, not renormalized.

    Texel (row, col) sits at uv ((col + ½)/W, 1 − (row + ½)/H); the blend is a + (b − a)·f, so
    equal texels come back exactly.
    """
    rows, columns = texture.shape[:2]
    x = uv[:, 0].astype(np.float32) * np.float32(columns) - np.float32(0.5)
    y = (np.float32(1) - uv[:, 1].astype(np.float32)) * np.float32(rows) - np.float32(0.5)
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    c0 = np.mod(x0.astype(np.int64), columns)
    r0 = np.mod(y0.astype(np.int64), rows)
    c1, r1 = (c0 + 1) % columns, (r0 + 1) % rows
    a, b = texture[r0, c0], texture[r0, c1]
    c, d = texture[r1, c0], texture[r1, c1]
    top = a + (b - a) * fx
    bottom = c + (d - c) * fx
    return (top + (bottom - top) * fy).astype(np.float32)


def _unit_or_flat(n):
    n = safe_normalize(n.astype(np.float32))
    n[np.all(n == 0, axis=-1)] = (0, 0, 1)
    return n


def sample_normal_map(normal_map, uv):
    """Bilinear, repeat-wrapped, renormalized samples of an (H, W, 3) float32 map at (P, 2) uv."""
    return _unit_or_flat(bilinear(normal_map, uv))


def sample_mip_chain(chain, uv, lod):
    """Trilinear samples: levels floor(λ) and floor(λ) + 1 (λ clamped to the chain) blended
    linearly, then renormalized; λ ≤ 0 is level 0's bilinear sample exactly."""
    top = len(chain) - 1
    lod = np.clip(np.asarray(lod, np.float32), 0, top)
    k0 = np.floor(lod).astype(np.int64)
    k1 = np.minimum(k0 + 1, top)
    f = (lod - k0).astype(np.float32)[:, None]
    s0 = np.zeros((len(uv), 3), np.float32)
    s1 = np.zeros((len(uv), 3), np.float32)
    for k, level in enumerate(chain):
        for pick, out in ((k0 == k, s0), (k1 == k, s1)):
            if pick.any():
                out[pick] = bilinear(level, uv[pick])
    return _unit_or_flat(s0 + (s1 - s0) * f)


def _dot(a, b):
    return np.sum(a * b, axis=-1)


def shade(
    position,
    normal,
    tangent,
    uv,
    hit,
    *,
    eye,
    light,
    directional,
    light_color,
    albedo,
    specular_color,
    ambient,
    diffuse,
    specular,
    shininess,
    background,
    normal_map=None,
    lighting="world",
    shadow=None,
    given_lh=None,
    mip_chain=None,
    lod=None,
):
    """Linear colours (P, 3) and world shading normals (P, 3) of the pixels; see the module notes.

    ``given_lh`` is an optional pair (l, h) of (P, 3) vectors that replaces ``normalize()`` (the
    cube map variant), in the space ``lighting`` names. ``mip_chain`` (levels, level 0 first) with
    per-pixel ``lod`` samples trilinearly instead of ``normal_map``.
    """
    f32 = np.float32
    vn, vt, w = normal.astype(f32), tangent[:, :3].astype(f32), tangent[:, 3:4].astype(f32)
    b = w * np.cross(vn, vt)
    if mip_chain is not None:
        n_t = sample_mip_chain(mip_chain, uv, lod)
    elif normal_map is not None:
        n_t = sample_normal_map(normal_map, uv)
    else:
        n_t = np.tile(np.array([0, 0, 1], f32), (len(position), 1))
    n_world = safe_normalize(n_t[:, 0:1] * vt + n_t[:, 1:2] * b + n_t[:, 2:3] * vn)
    big_l = (
        np.broadcast_to(np.asarray(light, f32), position.shape) if directional else np.asarray(light, f32) - position
    )
    big_v = np.asarray(eye, f32) - position
    if lighting == "tangent":

        def rotate(x):
            return np.stack([_dot(x, vt), _dot(x, b), _dot(x, vn)], axis=-1)

        big_l, big_v, n = rotate(big_l), rotate(big_v), n_t
    else:
        n = n_world
    if given_lh is None:
        l_unit = safe_normalize(big_l.astype(f32))
        h = safe_normalize(l_unit + safe_normalize(big_v.astype(f32)))
    else:
        l_unit, h = (np.asarray(x, f32) for x in given_lh)
    n_dot_l = _dot(n, l_unit)
    n_dot_h = _dot(n, h)
    diffuse_term = np.maximum(n_dot_l, 0)
    lit_specular = (n_dot_l > 0) & (n_dot_h > 0)
    specular_term = np.where(lit_specular, np.power(np.where(lit_specular, n_dot_h, 1), f32(shininess)), 0)
    lit = np.ones(len(position), f32) if shadow is None else (~np.asarray(shadow, bool)).astype(f32)
    albedo, specular_color, light_color = (np.asarray(c, f32) for c in (albedo, specular_color, light_color))
    color = f32(ambient) * albedo + lit[:, None] * light_color * (
        f32(diffuse) * diffuse_term[:, None] * albedo
        + f32(specular) * specular_term[:, None].astype(f32) * specular_color
    )
    hit = np.asarray(hit, bool)[:, None]
    color = np.where(hit, color, np.asarray(background, f32)).astype(f32)
    return color, np.where(hit, n_world, 0).astype(f32)
