"""Starting points of a fit and the stability tests every iterate passes.

The Padé and Paynter starts are the exact closed forms of :mod:`selector.approximants.
coefficients` (paper eqs. 12, 15-17), rounded to float once; the raised start lifts the fit one
order lower to the wanted order.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np

from .. import coefficients as cf

__all__ = ["pade", "paynter", "starts", "raised", "damping", "hurwitz", "HURWITZ_MARGIN"]

_P = np.polynomial.polynomial
#: Roots must satisfy ``Re < -margin*|root|`` (robust to rounding).
HURWITZ_MARGIN = 1e-7


def _floats(p) -> np.ndarray:
    return np.array([float(c) for c in p])


def pade(m: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Padé ``Pm,n`` of ``exp(-z)`` (eq. 15), ascending float coefficients of the exact ones.

    Examples
    --------
    >>> [list(map(float, c)) for c in pade(1, 1)]
    [[1.0, -0.5], [1.0, 0.5]]
    """
    num, den = cf.pade(m, n)
    return _floats(num), _floats(den)


def paynter(m: int, n: int):
    """Paynter ``Pi0,n`` (eq. 16) or ``Pin,n`` (eq. 17) as floats; None for other ``m``.

    ``Pin,n = Paynter_n(-z/2) / Paynter_n(z/2)`` with the degree-n polynomial of eq. (12).

    Examples
    --------
    >>> num, den = paynter(0, 2)
    >>> num.tolist(), round(float(den[2]) * 3.141592653589793 ** 2, 12)
    ([1.0], 4.0)
    """
    if m == 0:
        return np.array([1.0]), _floats(cf.paynter_exp(n))
    if m == n:
        den = cf.scale(cf.paynter_exp(n), Fraction(1, 2))
        return _floats(cf.reflect(den)), _floats(den)
    return None


def damping(alpha) -> float:
    """Smallest damping ratio ``-Re(p)/|p|`` of the roots of ``alpha`` (ascending).

    ``-inf`` when the degree drops (leading coefficient negligible).

    Examples
    --------
    >>> round(damping([1.0, 1.0, 1.0]), 6)          # z^2 + z + 1: zeta = 1/2
    0.5
    """
    alpha = np.asarray(alpha, float)
    if abs(alpha[-1]) <= 1e-12 * np.max(np.abs(alpha)):
        return -np.inf
    r = np.roots(alpha[::-1])
    return float(np.min(-r.real / np.abs(r)))


def hurwitz(alpha, margin: float = HURWITZ_MARGIN) -> bool:
    """Denominator (ascending) of full degree with every root in ``Re < -margin*|root|``.

    Examples
    --------
    >>> hurwitz([1.0, 0.5]), hurwitz([1.0, -0.5])
    (True, False)
    """
    return damping(alpha) > margin


def starts(m: int, n: int) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """Hurwitz Padé/Paynter starts ``(name, num, den)`` of the same degrees.

    ``P0,n`` (i.e. ``T0,n``) is not Hurwitz for ``n >= 5`` and is left out; ``Pi0,1 = P0,1``
    and ``Pi1,1 = P1,1`` are not repeated.

    Examples
    --------
    >>> [s[0] for s in starts(3, 3)], [s[0] for s in starts(0, 5)]
    (['P3,3', 'Pi3,3'], ['Pi0,5'])
    """
    out = [(f"P{m},{n}", *pade(m, n))]
    pay = paynter(m, n)
    if pay is not None and n > 1:
        out.append((f"Pi{m},{n}", *pay))
    return [s for s in out if damping(s[2]) > 0]


def raised(name: str, num, den, error: float, band: float, allpass: bool):
    """Start of order ``n`` from a fit ``num/den`` of order ``n - 1`` times a fast section.

    ``F_{n-1} / (1 + c z)`` (low-pass) or ``F_{n-1} (1 - c z)/(1 + c z)`` (all-pass, ``m = n``),
    with the pole ``-1/c`` far above the band so the added error is about the lower fit's:
    order ``n`` then never does markedly worse than order ``n - 1``, also where the Padé start
    is unstable (``P0,n``, n >= 5) and the Paynter one is poor.

    Examples
    --------
    >>> s = raised("B0,1@1", [1.0], [1.0, 1.0], 0.5, 1.0, allpass=False)
    >>> s[0], s[2].tolist()
    ('B0,1@1*fast', [1.0, 1.005, 0.005])
    """
    c = 0.01 * min(max(error, 1e-6), 1.0) / (band * (2 if allpass else 1))
    den_n = _P.polymul(den, [1.0, c])
    num_n = _P.polymul(num, [1.0, -c]) if allpass else np.array(num, float)
    return (f"{name}*fast", num_n, den_n)
