"""Public fits: :func:`fit_band`, :func:`fit_weighted` and their approximants; the caches.

A fit is a plain value, a deterministic function of ``(m, n, band, weights)``: it is looked up
in memory, then in the persistent cache (:mod:`.store`), and fitted (:func:`.fitter.fit`) only
when neither has it.  The warm start a fit uses is itself such a fit (the one of order
``n - 1`` on the same band with the same weights), so the result does not depend on what was
cached.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from functools import lru_cache

from ..core import rational
from . import store
from .fitter import BandFit, fit as _fit
from .labels import check_orders, round_band
from .starts import raised
from .weights import normalize_weights

__all__ = ["fit_band", "fit_weighted", "band_optimal", "band_optimal_weighted", "clear_caches",
           "FitCounts", "fit_counts"]


@dataclass(frozen=True)
class FitCounts:
    """How the fits asked for in this process were obtained (since the last clear).

    Attributes
    ----------
    fitted : int
        Fits computed.
    from_disk : int
        Fits read from the persistent cache.
    solves : int
        Convex solves of the computed fits.
    """

    fitted: int = 0
    from_disk: int = 0
    solves: int = 0


_counts = {"fitted": 0, "from_disk": 0, "solves": 0}
_count_lock = threading.Lock()


def fit_counts() -> FitCounts:
    """Counters of the fits computed / read from disk in this process (see :class:`FitCounts`).

    Examples
    --------
    >>> before = fit_counts().fitted
    >>> _ = fit_band(1, 1, 0.75); _ = fit_band(1, 1, 0.75)
    >>> fit_counts().fitted - before <= 1          # at most one fit, none when on disk
    True
    """
    with _count_lock:
        return FitCounts(**_counts)


def _warm(m, n, band, weights):
    """Warm start of a fit: the fit one order lower (same band and weights), raised.

    A weighted fit is not started from the uniform one as well: measured on the candidate sets
    of the example engines, that start changes the weighted errors by less than 1e-3 relative
    (usually not at all) and costs the uniform fits, half the work of ``+Bw`` alone.
    """
    if n < 2:
        return []
    low = _cached(min(m, n - 1), n - 1, band, weights)
    return [raised(low.name, low.num, low.den, low.error, band, m == n)]


@lru_cache(maxsize=4096)
def _cached(m, n, band, weights) -> BandFit:
    got = store.load(m, n, band, weights)
    if got is not None:
        with _count_lock:
            _counts["from_disk"] += 1
        return got
    got = _fit(m, n, band, weights, _warm(m, n, band, weights))
    with _count_lock:
        _counts["fitted"] += 1
        _counts["solves"] += got.solves
    store.save(got)
    return got


def fit_band(m: int, n: int, band: float) -> BandFit:
    """Fit ``Bm,n`` on ``x in [0, band]`` (band rounded by :func:`round_band`); cached.

    Parameters
    ----------
    m, n : int
        Degrees, ``0 <= m <= n <= MAX_ORDER``; ``m == n`` gives the all-pass form.
    band : float
        ``(omega tau)max = 2 pi fmax tau`` of the delay.

    Returns
    -------
    BandFit

    Raises
    ------
    InputError
        Bad orders or band.
    NumericalError
        The fitted denominator is not Hurwitz (never expected: every iterate is checked).

    Examples
    --------
    >>> f = fit_band(2, 2, 6.0)
    >>> f.name, f.error < f.start_error
    ('B2,2@6', True)
    """
    check_orders(m, n)
    return _cached(int(m), int(n), round_band(band, f"band-optimal approximant B{m},{n}"), None)


def fit_weighted(m: int, n: int, band: float, weights) -> BandFit:
    """Fit ``Bwm,n``: minimize ``max_x w(x) |F(jx) - exp(-jx)|`` on ``[0, band]``; cached.

    The same method as :func:`fit_band` (every residual and Jacobian row multiplied by
    ``w(x)``; for the all-pass form ``w(x) |dphi(x)|``), from the same Padé/Paynter starts
    and the weighted fit one order lower.  The search uses the engine's
    first-order sensitivity to the delay as ``w``
    (:func:`selector.selection.candidates.sensitivity_weights`):
    ``W - W_e ~ sum_l dW/dF_l (F - e^{-jx})``, so ``w |F - e^{-jx}|`` bounds the linearized
    relative gain error and the fit spends its freedom where the engine is sensitive.

    Parameters
    ----------
    m, n, band :
        As in :func:`fit_band`.
    weights : array_like
        :data:`WEIGHT_POINTS` positive samples of ``w`` on ``x = band * linspace(0, 1, K)``
        (normalized and rounded by :func:`normalize_weights`); linear in between.

    Returns
    -------
    BandFit
        Named ``Bwm,n@band#tag``, ``tag`` = :func:`weights_tag`.

    Examples
    --------
    >>> import numpy as np
    >>> w = fit_weighted(1, 2, 3.0, np.linspace(1.0, 0.2, 65))
    >>> w.name.startswith("Bw1,2@3#"), w.error < w.start_error
    (True, True)
    """
    check_orders(m, n)
    what = f"weighted band-optimal approximant Bw{m},{n}"
    return _cached(int(m), int(n), round_band(band, what), normalize_weights(weights, what))


def band_optimal(m: int, n: int, band: float):
    """The approximant ``Bm,n@band`` with the interface of every other family.

    Dispatched from ``selector.approximants.approximant("B2,2", band=10.05)``.  The band is
    part of the identity: the name is ``B2,2@10.05`` (band rounded to 4 significant digits)
    and ``family == "B"``.  The same object for the same rounded band.

    Examples
    --------
    >>> a = band_optimal(2, 2, 10.0512)
    >>> a.name, a.family, a.order, a is band_optimal(2, 2, 10.05)
    ('B2,2@10.05', 'B', 2, True)
    """
    check_orders(m, n)
    return _band_approximant(int(m), int(n),
                             round_band(band, f"band-optimal approximant B{m},{n}"))


@lru_cache(maxsize=4096)
def _band_approximant(m, n, band):
    fit = fit_band(m, n, band)
    return rational(fit.name, fit.num, fit.den, family="B")


def band_optimal_weighted(m: int, n: int, band: float, weights):
    """The approximant ``Bwm,n@band#tag`` of :func:`fit_weighted` (family ``"Bw"``).

    Its name holds a hash of the weights, not the weights: it is defined by its coefficients,
    which a lock file or JSON result records (``selector.approximants.rational(name, num, den,
    family="Bw")`` rebuilds it); ``approximant("Bw...")`` refuses the bare name.

    Examples
    --------
    >>> import numpy as np
    >>> a = band_optimal_weighted(1, 2, 3.0, np.linspace(1.0, 0.2, 65))
    >>> a.family, a.name == fit_weighted(1, 2, 3.0, np.linspace(1.0, 0.2, 65)).name
    ('Bw', True)
    """
    check_orders(m, n)
    what = f"weighted band-optimal approximant Bw{m},{n}"
    return _weighted_approximant(int(m), int(n), round_band(band, what),
                                 normalize_weights(weights, what))


@lru_cache(maxsize=4096)
def _weighted_approximant(m, n, band, weights):
    fit = _cached(m, n, band, weights)
    return rational(fit.name, fit.num, fit.den, family="Bw")


def clear_caches(disk: bool = False) -> None:
    """Forget the fits held in memory (and the counters); with ``disk``, the persistent ones.

    The next request refits (or reads the persistent cache): the same coefficients, new
    objects.

    Examples
    --------
    >>> clear_caches()
    >>> fit_counts().fitted
    0
    """
    _cached.cache_clear()
    _band_approximant.cache_clear()
    _weighted_approximant.cache_clear()
    with _count_lock:
        for k in _counts:
            _counts[k] = 0
    folder = store.cache_dir() if disk else None
    if folder is not None and folder.is_dir():
        for path in folder.glob("*.json"):
            try:
                path.unlink()
            except OSError:
                pass
