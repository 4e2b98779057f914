"""Errors of a rational ``F(z) = num(z)/den(z)`` against ``exp(-z)`` on the band ``z = jx``.

The phase error is unwrapped exactly from the roots (:func:`factor_phase`), so it is right for
any grid spacing; every function is vectorized over the grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["BandErrors", "band_errors", "factor_phase", "fine_grid", "objective"]

_P = np.polynomial.polynomial


@dataclass(frozen=True)
class BandErrors:
    """Max errors of ``F(jx)`` against ``exp(-jx)`` on ``x in [0, band]``.

    Attributes
    ----------
    amplitude : float
        ``max | |F(jx)| - 1 |``.
    phase : float
        ``max |arg F(jx) + x|`` in radians, phase unwrapped from ``x = 0``.
    absolute : float
        ``max |F(jx) - exp(-jx)|``.
    """

    amplitude: float
    phase: float
    absolute: float

    @property
    def phase_deg(self) -> float:
        return math.degrees(self.phase)


def fine_grid(band: float) -> np.ndarray:
    """The verification grid of ``[0, band]``: at least 4001 points, 400 per unit of ``x``."""
    return np.linspace(0.0, band, max(4001, int(400 * band) + 1))


def factor_phase(x, roots) -> np.ndarray:
    """Continuous ``sum_k arg(1 - jx/r_k)`` over the roots, shape of ``x``.

    Each factor is 1 at ``x = 0`` and, written as ``(jx - r)/(-r)`` for Re r < 0 or
    ``(r - jx)/r`` for Re r > 0, has a numerator in one open half-plane, so its ``arctan2``
    never wraps: the phase is unwrapped exactly, independently of the grid spacing.

    Examples
    --------
    >>> float(factor_phase(np.array([1.0]), [-1.0])[0]) == math.atan(1.0)
    True
    """
    x = np.asarray(x, float)
    r = np.asarray(roots, complex).reshape(1, -1)
    if r.size == 0:
        return np.zeros_like(x)
    xs = x.reshape(-1, 1)
    sgn = np.where(r.real > 0, 1.0, -1.0)              # factor (sgn*(r - jx)) / (sgn*r)
    top = sgn * (r - 1j * xs)
    return np.sum(np.angle(top) - np.angle(sgn * r), axis=1).reshape(x.shape)


def _trimmed(c):
    return np.trim_zeros(np.asarray(c, float), "b")


def _phase_error(num, den, x):
    """``arg F(jx) + x`` unwrapped (from the roots)."""
    return factor_phase(x, np.roots(num[::-1])) - factor_phase(x, np.roots(den[::-1])) + x


def band_errors(num, den, band: float, x=None) -> BandErrors:
    """Amplitude, phase and complex errors of ``num/den`` (ascending in z) on ``[0, band]``.

    ``num[0] / den[0]`` must be 1 (``F(0) = 1``).  The phase is unwrapped exactly from the
    roots (:func:`factor_phase`).  Vectorized over :func:`fine_grid` unless ``x`` is given.

    Examples
    --------
    >>> e = band_errors([1, -0.5], [1, 0.5], 3.0)        # P1,1: |F| = 1, x - 2 atan(x/2)
    >>> abs(e.phase - (3.0 - 2 * math.atan(1.5))) < 1e-12, e.amplitude < 1e-15
    (True, True)
    """
    x = fine_grid(band) if x is None else np.asarray(x, float)
    num, den = _trimmed(num), _trimmed(den)
    F = _P.polyval(1j * x, num) / _P.polyval(1j * x, den)
    return BandErrors(amplitude=float(np.max(np.abs(np.abs(F) - 1))),
                      phase=float(np.max(np.abs(_phase_error(num, den, x)))),
                      absolute=float(np.max(np.abs(F - np.exp(-1j * x)))))


def objective(num, den, allpass: bool, x, wt=None) -> float:
    """The fitted objective on the grid ``x``: ``max wt |dphi|`` (all-pass) or ``max wt |F - e|``.

    ``wt`` (same shape as ``x``) defaults to 1.

    Examples
    --------
    >>> x = np.linspace(0.0, 2.0, 2001)
    >>> p11 = objective([1.0, -0.5], [1.0, 0.5], True, x)       # P1,1: x - 2 atan(x/2)
    >>> abs(p11 - (2.0 - 2 * math.atan(1.0))) < 1e-12
    True
    """
    num, den = _trimmed(num), _trimmed(den)
    if allpass:
        err = _phase_error(num, den, x)
    else:
        err = _P.polyval(1j * x, num) / _P.polyval(1j * x, den) - np.exp(-1j * x)
    return float(np.max(np.abs(err) if wt is None else wt * np.abs(err)))
