"""The derivative filters of height → normal, in one table: taps, radius, frequency response,
kernel defines and CLI name of each (docs/conventions.md, "Height → normal").

Every local filter is separable: a derivative along the axis, written as differences
``Σ w·(h[c + ahead] − h[c − behind]) / derivative_divisor`` (a flat field then gives exactly 0),
times a symmetric smoothing across it, ``Σ s_j·h[r + j] / Σ s``. Both are scaled to unit gain
on a ramp (h = column gives ∂h/∂col = 1 exactly), so one strength means one slope whichever
filter runs. ``spectral`` is the exact derivative of the band-limited periodic interpolant
(an FFT, NumPy only): it has no taps.

``kernels/height.cl`` and ``kernels/integrate.cl`` take a filter only as the ``-D`` defines of
``kernel_defines``; ``normal_to_height`` inverts ``frequency_response``. A new filter is one row
here. The module imports no NumPy (``choices`` reads the names); the responses import it when
called.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "HeightFilter",
    "HEIGHT_FILTERS",
    "DEFAULT_FILTER",
    "LOCAL_FILTERS",
    "is_global_filter",
    "height_filter",
]


@dataclass(frozen=True)
class HeightFilter:
    """One derivative filter.

    Attributes
    ----------
    description : str
        One line for ``--help``.
    differences : tuple of (weight, ahead, behind), or None
        The derivative ``Σ weight·(h[c + ahead] − h[c − behind]) / derivative_divisor`` in
        integer weights; None for the ideal (spectral) derivative.
    smoothing : tuple of int
        Integer taps across the derivative, centred (odd length, symmetric).
    """

    description: str
    differences: tuple[tuple[int, int, int], ...] | None
    smoothing: tuple[int, ...] = (1,)

    @property
    def is_global(self) -> bool:
        """True for the spectral derivative: it reads the whole image (no bands, no tiles)."""
        return self.differences is None

    @property
    def radius(self) -> int:
        """How many texels past its own the filter reads (the halo of a band); 0 if global."""
        if self.differences is None:
            return 0
        return max(max(max(ahead, behind) for _, ahead, behind in self.differences), len(self.smoothing) // 2)

    @property
    def derivative_divisor(self) -> int:
        """``Σ weight·(ahead + behind)``: the derivative's gain on a ramp, divided out."""
        return sum(weight * (ahead + behind) for weight, ahead, behind in self.differences or ((1, 1, 0),))

    @property
    def smoothing_divisor(self) -> int:
        """``Σ smoothing``: the smoothing's gain on a constant, divided out."""
        return sum(self.smoothing)

    @property
    def derivative_taps(self) -> tuple[int, ...]:
        """The derivative's integer taps at offsets −radius .. +radius (not yet divided)."""
        radius = self.radius
        taps = [0] * (2 * radius + 1)
        for weight, ahead, behind in self.differences or ():
            taps[radius + ahead] += weight
            taps[radius - behind] -= weight
        return tuple(taps)

    @property
    def smoothing_taps(self) -> tuple[int, ...]:
        """The smoothing's integer taps at offsets −radius .. +radius (zero-padded)."""
        pad = self.radius - len(self.smoothing) // 2
        return (0,) * pad + tuple(self.smoothing) + (0,) * pad

    def derivative_response(self, omega):
        """d(ω), the derivative's response to ``e^{iωc}`` (complex; NumPy arrays broadcast):
        ``Σ w·(e^{i·ahead·ω} − e^{−i·behind·ω}) / divisor``; the ideal derivative is ``iω``, 0 at
        |ω| = π (an even length's Nyquist bin, whose sine vanishes at the samples)."""
        import numpy as np

        omega = np.asarray(omega, dtype=np.float64)
        if self.differences is None:
            return 1j * np.where(np.abs(omega) == np.pi, 0.0, omega)
        total = np.zeros(omega.shape, np.complex128)
        for weight, ahead, behind in self.differences:
            total += weight * (np.exp(1j * ahead * omega) - np.exp(-1j * behind * omega))
        return total / self.derivative_divisor

    def smoothing_response(self, omega):
        """R(ω), the smoothing's (real) response: ``(s_0 + 2 Σ_j s_j cos(jω)) / Σ s``."""
        import numpy as np

        omega = np.asarray(omega, dtype=np.float64)
        middle = len(self.smoothing) // 2
        total = np.full(omega.shape, float(self.smoothing[middle]))
        for j in range(1, middle + 1):
            total += 2 * self.smoothing[middle + j] * np.cos(j * omega)
        return total / self.smoothing_divisor

    def frequency_response(self, omega_col, omega_row):
        """(Dc, Dr): the responses of ∂/∂col and ∂/∂row at angular frequencies (ωc, ωr) per
        texel, ``Dc = d(ωc)·R(ωr)`` and ``Dr = d(ωr)·R(ωc)``; what ``normal_to_height`` inverts."""
        return (
            self.derivative_response(omega_col) * self.smoothing_response(omega_row),
            self.derivative_response(omega_row) * self.smoothing_response(omega_col),
        )

    def kernel_defines(self) -> dict:
        """The ``-D`` defines that give ``kernels/height.cl`` and ``kernels/integrate.cl`` this
        filter: ``FILTER_IDEAL`` for the spectral derivative, else its radius, its taps at offsets
        −radius .. +radius, its differences and its divisors (comma-separated integer lists)."""
        if self.differences is None:
            return {"FILTER_IDEAL": None}

        def listed(values):
            return ",".join(str(value) for value in values)

        return {
            "FILTER_RADIUS": self.radius,
            "FILTER_DERIVATIVE": listed(self.derivative_taps),
            "FILTER_DIFFERENCES": len(self.differences),
            "FILTER_WEIGHTS": listed(weight for weight, _, _ in self.differences),
            "FILTER_AHEAD": listed(ahead for _, ahead, _ in self.differences),
            "FILTER_BEHIND": listed(behind for _, _, behind in self.differences),
            "FILTER_DERIVATIVE_DIVISOR": self.derivative_divisor,
            "FILTER_SMOOTHING": listed(self.smoothing_taps),
            "FILTER_SMOOTHING_DIVISOR": self.smoothing_divisor,
        }


#: Every height filter, by its CLI and library name (the first local one is not the default:
#: ``DEFAULT_FILTER`` is).
HEIGHT_FILTERS = {
    # h[c+1] − h[c]: one-sided, so the result sits half a texel right of (and below) the texel
    "forward": HeightFilter("forward difference h[c+1] − h[c]; cheapest, shifted half a texel", ((1, 1, 0),)),
    # (h[c+1] − h[c−1]) / 2
    "central": HeightFilter("central difference (h[c+1] − h[c−1]) / 2; no smoothing", ((1, 1, 1),)),
    # [−1 0 1] ⊗ [1 2 1] / 8
    "sobel3": HeightFilter("Sobel 3×3: [−1 0 1] ⊗ [1 2 1] / 8 (the default)", ((1, 1, 1),), (1, 2, 1)),
    # [−1 0 1] ⊗ [3 10 3] / 32
    "scharr": HeightFilter(
        "Scharr 3×3: [−1 0 1] ⊗ [3 10 3] / 32; the most rotation-invariant 3×3", ((1, 1, 1),), (3, 10, 3)
    ),
    # [−1 0 1] ⊗ [1 1 1] / 6
    "prewitt": HeightFilter("Prewitt 3×3: [−1 0 1] ⊗ [1 1 1] / 6", ((1, 1, 1),), (1, 1, 1)),
    # [−1 −2 0 2 1] ⊗ [1 4 6 4 1] / 128: differences 2·(h[c+1] − h[c−1]) + (h[c+2] − h[c−2])
    "sobel5": HeightFilter(
        "Sobel 5×5: [−1 −2 0 2 1] ⊗ [1 4 6 4 1] / 128; smoothest", ((2, 1, 1), (1, 2, 2)), (1, 4, 6, 4, 1)
    ),
    # i·ω on the FFT of the whole image
    "spectral": HeightFilter("FFT derivative, exact for band-limited periodic heights (wrap only; NumPy)", None),
}

#: The filter used unless one is named.
DEFAULT_FILTER = "sobel3"

#: The filters that run by bands, tiles and OpenCL (all but the global spectral one).
LOCAL_FILTERS = tuple(name for name, row in HEIGHT_FILTERS.items() if not row.is_global)


def is_global_filter(name) -> bool:
    """Whether a filter reads the whole image (spectral): no bands, tiles, chunks or OpenCL.

    Parameters
    ----------
    name : str
        A filter's name.

    Returns
    -------
    bool
        True for a global filter; False for the local ones and for names that are not filters
        (checked elsewhere).
    """
    row = HEIGHT_FILTERS.get(name) if isinstance(name, str) else None
    return row is not None and row.is_global


def height_filter(name) -> HeightFilter:
    """The table row of ``name``; ``UsageError`` naming the choices for anything else."""
    row = HEIGHT_FILTERS.get(name) if isinstance(name, str) else None
    if row is None:
        from .errors import UsageError

        raise UsageError(f"filter must be one of {', '.join(HEIGHT_FILTERS)}, not {name!r}")
    return row
