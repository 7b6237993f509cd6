"""Roughness from the spread of a normal map's mips (docs/conventions.md, "Mipmaps of normal maps").

The length ``r = |n̄|`` of a level's unnormalized average normal (``normal_mip_chain``) measures
how spread the level-0 normals under its footprint are. Fitting a von Mises–Fisher distribution
(Han et al. 2007) gives the concentration ``κ = (3r − r³)/(1 − r²)``, whose per-axis angular
variance is ``1/κ``; convolving a GGX/Beckmann lobe of per-axis slope variance ``α²/2`` with it
gives the project's rule (``rule="vmf"``)::

    α'² = α² + 2/κ = α² + 2(1 − r²)/(3r − r³)      (clamped to α' ≤ 1; r = 0 gives α' = 1)

with α the GGX roughness (alpha, not "perceptual" roughness). Filament's ``roughness-prefilter``
(libfilament-tools 1.x, measured on checkerboards of ±θ normals, where r = cos θ exactly) adds
``min(1/(2κ), 0.04)`` instead (``rule="filament"``): a quarter of the vMF variance, capped. Both
are here; ``vmf`` is the default and the one the command line uses. Toksvig (2005) is the same
idea for a Blinn–Phong exponent s: ``s' = s·r/(r + s(1 − r))`` (``toksvig_exponent``).
"""

from __future__ import annotations

import numpy as np

from .errors import InvalidDataError, UsageError

__all__ = [
    "ROUGHNESS_RULES",
    "FILAMENT_CAP",
    "inverse_concentration",
    "spread_roughness",
    "toksvig_exponent",
    "roughness_mip_chain",
    "encode_roughness",
]

#: Roughness prefilter rules: how each widens α from the mean normal length.
ROUGHNESS_RULES = {
    "vmf": "α'² = α² + 2/κ, κ = (3r − r³)/(1 − r²) (docs/conventions.md; moment matching)",
    "filament": "α'² = α² + min(1/(2κ), 0.04), as Filament's roughness-prefilter",
}
#: Filament's cap on the added variance.
FILAMENT_CAP = 0.04


def _lengths(lengths):
    r = np.asarray(lengths, dtype=np.float64)
    if not np.isfinite(r).all():
        raise InvalidDataError("normal lengths contain NaN or infinite values")
    return np.clip(r, 0.0, 1.0)


def inverse_concentration(lengths) -> np.ndarray:
    """``1/κ`` of the vMF fit to mean lengths ``r`` in [0, 1]: 0 at r = 1, +inf at r = 0."""
    r = _lengths(lengths)
    numerator = 1.0 - r * r
    denominator = 3.0 * r - r**3
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(denominator > 0, numerator / np.where(denominator > 0, denominator, 1.0), np.inf)


def spread_roughness(lengths, roughness, *, rule: str = "vmf") -> np.ndarray:
    """GGX roughness α' of texels whose average normal has length ``lengths``, base ``roughness``.

    Parameters
    ----------
    lengths : array_like
        ``|n̄|`` of unnormalized mip texels (clipped to [0, 1]).
    roughness : float or array_like
        Base GGX α in [0, 1] (a number, or a map broadcast against ``lengths``).
    rule : {"vmf", "filament"}

    Returns
    -------
    roughness : ndarray (float64), in [α, 1]
    """
    if rule not in ROUGHNESS_RULES:
        raise UsageError(f"roughness rule must be one of {', '.join(ROUGHNESS_RULES)}, not {rule!r}")
    alpha = np.asarray(roughness, dtype=np.float64)
    if not np.isfinite(alpha).all() or alpha.min(initial=0) < 0 or alpha.max(initial=0) > 1:
        raise UsageError("roughness must lie in [0, 1]")
    variance = inverse_concentration(lengths)
    added = 2.0 * variance if rule == "vmf" else np.minimum(0.5 * variance, FILAMENT_CAP)
    return np.sqrt(np.minimum(alpha * alpha + added, 1.0))


def toksvig_exponent(lengths, exponent) -> np.ndarray:
    """Toksvig's Blinn–Phong exponent ``s' = s·r/(r + s(1 − r))`` for mean lengths ``r``.

    Parameters
    ----------
    lengths : array_like
        Mean normal lengths ``r`` in [0, 1] (a mip chain's, ``spread_lengths``).
    exponent : float
        The Blinn–Phong exponent ``s`` at full length.

    Returns
    -------
    ndarray
        ``s'``, of ``lengths``' shape.
    """
    r = _lengths(lengths)
    s = np.asarray(exponent, dtype=np.float64)
    denominator = r + s * (1.0 - r)
    return np.where(denominator > 0, s * r / np.where(denominator > 0, denominator, 1.0), 0.0)


def roughness_mip_chain(
    chain,
    *,
    roughness=0.0,
    roughness_map=None,
    rule: str = "vmf",
    border: str = "wrap",
    filter: str = "box",
    backend=None,
    queue=None,
) -> list[np.ndarray]:
    """The roughness of every level of a normal mip chain.

    Parameters
    ----------
    chain : list of (H_k, W_k, 3) arrays
        ``normal_mip_chain``'s levels (unnormalized).
    roughness : float
        Base GGX α where there is no map.
    roughness_map : (H, W) array_like, optional
        Base α per level-0 texel; its levels average α² over the same footprints (``mip_chain``
        of the scalar α²), so variances add.

    Returns
    -------
    levels : list of (H_k, W_k) float32 in [0, 1]; level 0 is the base roughness itself.
    """
    from .mips import mip_chain, spread_lengths

    if roughness_map is None:
        base = [np.float64(roughness)] * len(chain)
    else:
        alpha = np.asarray(roughness_map, dtype=np.float64)
        if alpha.ndim == 3 and alpha.shape[2] >= 1:
            alpha = alpha[:, :, 0]
        if alpha.shape != chain[0].shape[:2]:
            raise InvalidDataError(
                f"the roughness map is {alpha.shape[1]}×{alpha.shape[0]}; the normal map is "
                f"{chain[0].shape[1]}×{chain[0].shape[0]}"
            )
        if not np.isfinite(alpha).all() or alpha.min() < 0 or alpha.max() > 1:
            raise InvalidDataError("roughness map values must lie in [0, 1]")
        levels = mip_chain(alpha * alpha, border=border, filter=filter, levels=len(chain), backend=backend, queue=queue)
        base = [np.sqrt(np.clip(level, 0, 1)) for level in levels]
    out = []
    for k, (level, alpha) in enumerate(zip(chain, base)):
        lengths = np.ones(level.shape[:2]) if k == 0 else spread_lengths(level)
        out.append(spread_roughness(lengths, alpha, rule=rule).astype(np.float32))
    return out


def encode_roughness(levels) -> list[np.ndarray]:
    """Roughness levels → (H_k, W_k, 1) uint8 (round to nearest), the ``r8`` texture format."""
    from .blocks import encode_texture

    return [encode_texture(np.asarray(level, np.float64), format="r8") for level in levels]
