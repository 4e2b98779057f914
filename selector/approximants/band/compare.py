"""The comparison table of ``select-approximants table --families B``: ``Bm,n`` next to Padé and
Paynter of the same degrees, by their max errors on the band."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .api import fit_band
from .labels import MAX_ORDER, check_orders, round_band
from .metrics import band_errors
from .starts import pade, paynter

__all__ = ["BandRow", "compare_band", "compare_orders", "band_row"]


@dataclass(frozen=True)
class BandRow:
    """One line of :func:`compare_band`: an approximant's max errors on the band.

    ``phase_deg`` is unwrapped, ``amplitude`` is ``max | |F| - 1 |``, ``absolute`` is
    ``max |F - exp(-jx)|``; ``rhp_poles``/``rhp_zeros`` count roots in Re >= 0 (z-plane).
    """

    name: str
    family: str
    m: int
    n: int
    band: float
    amplitude: float
    phase_deg: float
    absolute: float
    rhp_poles: int
    rhp_zeros: int


def _rhp(c) -> int:
    c = np.asarray(c, float)
    return int(np.sum(np.roots(c[::-1]).real >= 0)) if len(c) > 1 else 0


def band_row(name: str, family: str, m: int, n: int, band: float, num, den) -> BandRow:
    """The :class:`BandRow` of ``num/den`` (ascending in z) on ``[0, band]``.

    Examples
    --------
    >>> import math
    >>> r = band_row("P1,1", "P", 1, 1, 3.0, [1, -0.5], [1, 0.5])
    >>> abs(r.phase_deg - math.degrees(3.0 - 2 * math.atan(1.5))) < 1e-9, r.rhp_zeros
    (True, 1)
    """
    e = band_errors(num, den, band)
    return BandRow(name, family, m, n, band, e.amplitude, e.phase_deg, e.absolute,
                   _rhp(den), _rhp(num))


def compare_band(order: int, band: float, ms=None) -> list[BandRow]:
    """Max errors on ``[0, band]`` of ``Bm,n``, Padé ``Pm,n`` and Paynter of the same order.

    Parameters
    ----------
    order : int
        Denominator degree ``n`` (states per link).
    band : float
        ``(omega tau)max``; rounded as in :func:`round_band` for every row.
    ms : iterable of int, optional
        Numerator degrees; default ``(0, n-1, n)`` (deduplicated).  Paynter rows appear for
        ``m = 0`` and ``m = n`` (``Pi0,n``, ``Pin,n``).

    Returns
    -------
    list of BandRow
        For each ``m``: ``Pm,n``, the Paynter one if any, then ``Bm,n@band``.

    Examples
    --------
    >>> [r.name for r in compare_band(1, 2.0)]
    ['P0,1', 'Pi0,1', 'B0,1@2', 'P1,1', 'Pi1,1', 'B1,1@2']
    """
    check_orders(0, order)
    band = round_band(band)
    n = int(order)
    ms = sorted({0, n - 1, n} if ms is None else {int(m) for m in ms})
    rows = []
    for m in ms:
        check_orders(m, n)
        rows.append(band_row(f"P{m},{n}", "P", m, n, band, *pade(m, n)))
        pay = paynter(m, n)
        if pay is not None:
            rows.append(band_row(f"Pi{m},{n}", "Pi", m, n, band, *pay))
        fit = fit_band(m, n, band)
        rows.append(band_row(fit.name, "B", m, n, band, fit.num, fit.den))
    return rows


def compare_orders(x_max: float, max_order: int) -> list[BandRow]:
    """:func:`compare_band` rows for the orders ``1..max_order`` (capped at :data:`MAX_ORDER`).

    Examples
    --------
    >>> len(compare_orders(2.0, 2))                # 6 rows at order 1, 8 at order 2
    14
    """
    return [r for n in range(1, min(int(max_order), MAX_ORDER) + 1)
            for r in compare_band(n, x_max)]
