"""Identity of a band-optimal fit: its degrees and its band, rounded as it is fitted and named."""

from __future__ import annotations

import math

import numpy as np

from ...errors import InputError

__all__ = ["MAX_ORDER", "BAND_DIGITS", "round_band", "band_label", "check_orders"]

#: Highest denominator degree accepted (tested up to 6; 7-10 work, the error saturates).
MAX_ORDER = 10
#: Significant digits of the band kept in the fit and shown in the name (``B2,2@10.05``).
BAND_DIGITS = 4


def round_band(band: float, what: str = "band-optimal approximant") -> float:
    """The band ``(omega tau)max`` rounded to :data:`BAND_DIGITS` significant digits.

    The rounded value is the band a ``Bm,n`` is fitted on and the one its name shows, so two
    delays whose bands agree to 4 digits share one fit (relative change at most 5e-4).

    Examples
    --------
    >>> round_band(2 * 3.141592653589793 * 50 * 0.011)
    3.456
    """
    try:
        band = float(band)
    except (TypeError, ValueError):
        raise InputError(f"{what}: band {band!r} is not a number") from None
    if not math.isfinite(band) or band <= 0:
        raise InputError(f"{what}: band (omega*tau)max must be a positive finite number, "
                         f"got {band!r}")
    return float(f"{band:.{BAND_DIGITS}g}")


def band_label(band: float) -> str:
    """Text of the rounded band as shown in names.

    Examples
    --------
    >>> band_label(10.0512), band_label(3.4561), band_label(12.0)
    ('10.05', '3.456', '12')
    """
    return np.format_float_positional(round_band(band), trim="-")


def check_orders(m, n) -> None:
    """Raise a one-line :class:`InputError` unless ``0 <= m <= n`` and ``1 <= n <= MAX_ORDER``.

    Examples
    --------
    >>> check_orders(2, 3)
    >>> check_orders(3, 2)
    Traceback (most recent call last):
    ...
    selector.errors.InputError: band-optimal approximant B3,2: need 0 <= m <= n and 1 <= n <= 10
    """
    if not (isinstance(m, (int, np.integer)) and isinstance(n, (int, np.integer))):
        raise InputError(f"band-optimal approximant B{m},{n}: orders must be integers")
    if not 0 <= m <= n or not 1 <= n <= MAX_ORDER:
        raise InputError(f"band-optimal approximant B{m},{n}: need 0 <= m <= n and "
                         f"1 <= n <= {MAX_ORDER}")
