"""Candidate approximants per slot: closed forms, band-optimal ``Bm,n`` and engine-weighted ``Bwm,n``.

Every slot (a delay, or a link with ``per_link``) is offered the same closed-form candidates --
``none`` (the delay dropped) and every distinct function of the chosen families up to
``max_order`` (:func:`selector.approximants.candidates`) -- and, with ``B`` in the families, its
own band-optimal fits on (fractions of) its band ``x_max = 2 pi fmax tau``; with ``Bw``, fits
weighted by the engine's first-order sensitivity to that slot (:func:`sensitivity_weights`).
"""

from __future__ import annotations

import numpy as np

from ..approximants import approximant, candidates as closed_form
from ..errors import NumericalError
from ..spec import ScoringSpec

__all__ = ["common_candidates", "band_candidates", "weighted_candidates", "sensitivity_weights",
           "rhp_warnings"]


def rhp_warnings(picked) -> list[str]:
    """One warning per distinct approximant of a set with right-half-plane poles (the
    approximated system cannot be simulated as is).

    Examples
    --------
    >>> from selector.approximants import approximant
    >>> rhp_warnings([approximant("P1,1"), approximant("T0,5")])[0][:32]
    'T0,5 has 2 right-half-plane pole'
    """
    return [f"{a.name} has {a.rhp_poles} right-half-plane pole(s): the approximated system "
            "cannot be integrated in time as is"
            for a in {a.name: a for a in picked}.values() if getattr(a, "rhp_poles", 0)]


def common_candidates(spec: ScoringSpec) -> tuple:
    """The closed-form candidates every slot is offered, ``none`` first.

    Examples
    --------
    >>> from selector.spec import ScoringSpec
    >>> [a.name for a in common_candidates(ScoringSpec(fmax=50.0, max_order=1))]
    ['none', 'T0,1', 'P1,1']
    """
    cands = list(closed_form(spec.max_order, spec.families.closed))
    if not any(a.name == "none" for a in cands):
        cands.insert(0, approximant("none"))
    return tuple(cands)


# The fits' package (selector.approximants.band) loads in the functions that fit: only when the
# families ask for fits (a fast start, issue 22).

def _band_orders(max_order: int) -> range:
    from ..approximants.band import MAX_ORDER
    return range(1, min(int(max_order), MAX_ORDER) + 1)


def _distinct_fits(fit, specs, exclude=()) -> tuple:
    """``fit(m, n, band)`` for each spec, leaving out non-Hurwitz fits and repeated functions."""
    seen = set(exclude)
    out = []
    for m, n, band in specs:
        try:
            a = fit(m, n, band)
        except NumericalError:      # not Hurwitz: never offered
            continue
        if a.rhp_poles or a.key in seen:
            continue
        seen.add(a.key)
        out.append(a)
    return tuple(out)


def band_candidates(x_max: float, max_order: int, fractions=(1.0,), exclude=()) -> tuple:
    """Band-optimal candidates ``Bm,n@(f x_max)`` of one delay, ``m in {0, n-1, n}``.

    ``n = 1..min(max_order, selector.approximants.band.MAX_ORDER)`` and ``f`` in
    ``fractions``: the low-pass ``B0,n`` (the shape of ``T0,n``/``Pi0,n``), ``Bn-1,n`` (Padé's
    best low-pass numerator) and the all-pass ``Bn,n``.  Every fit is Hurwitz (checked by the
    fit; a fit that fails is left out) and cached in memory and on disk
    (:func:`selector.approximants.band.fit_band`), so a search refits nothing it or an earlier
    process has fitted.  Fits equal to an ``exclude`` function (same :attr:`Approximant.key`)
    or to an earlier fit are dropped.  Ordered by order, then by fraction.

    Examples
    --------
    >>> [a.name for a in band_candidates(1.0, 1)]
    ['B0,1@1', 'B1,1@1']
    """
    from ..approximants.band import band_optimal, round_band
    specs = ((m, n, round_band(float(f) * float(x_max)))
             for n in _band_orders(max_order) for f in fractions for m in sorted({0, n - 1, n}))
    return _distinct_fits(band_optimal, specs, exclude)


def sensitivity_weights(evaluator, slot: int, x_max: float) -> np.ndarray:
    """Engine sensitivity to slot ``slot``'s delay factor, sampled for the weighted fit.

    To first order in ``Δ = F - e^{-jωτ}`` (the Woodbury form of
    :class:`~selector.selection.evaluate.LowRankEvaluator` at ``Δ = 0``), channel ``c`` changes
    by ``dW_c = -sum_{l in slot} P_ref[c, l] Y_ref[l, c] Δ``, so the relative gain error is
    about ``w(ωτ) |Δ|`` with ``w = max_c |sum_l P_ref[c, l] Y_ref[l, c]| / d_c``.  Sampled at
    ``x = x_max * linspace(0, 1, WEIGHT_POINTS)`` (``f = x / (2 pi tau)``, linear interpolation
    on the scoring grid), floored at 1e-3 of its maximum (the fit needs w > 0).
    """
    from ..approximants.band import WEIGHT_POINTS
    sl = evaluator.slots[slot]
    links = list(sl.links)
    d = np.einsum("fcl,flc->fc", evaluator._Po[:, :, links], evaluator._Y[:, links, :])
    w = np.max(np.abs(d) / evaluator.denom, axis=1)                 # (nf,)
    x = np.linspace(0.0, x_max, WEIGHT_POINTS)
    wx = np.interp(x / (2 * np.pi * sl.tau), evaluator.f_hz, w)
    if not (np.all(np.isfinite(wx)) and wx.max() > 0):
        raise NumericalError(f"delay '{sl.label}': the engine sensitivity to it is zero or not "
                             "finite on the band; its weighted fit cannot be made")
    return np.maximum(wx, 1e-3 * wx.max())


def weighted_candidates(x_max: float, max_order: int, weights, exclude=()) -> tuple:
    """Engine-weighted band-optimal candidates ``Bwm,n@x_max#tag``, ``m in {0, n-1, n}``.

    Like :func:`band_candidates` (full band only) with the fits of
    :func:`selector.approximants.band.fit_weighted` for the given weight samples (each also
    started from the weighted fit of the order below).  The approximants are plain values: a
    ``Bw`` name alone does not resolve (``approximant("Bw...")`` refuses it); keep the objects,
    or their coefficients (locks).
    """
    from ..approximants.band import band_optimal_weighted, round_band
    band = round_band(float(x_max))
    specs = ((m, n, band) for n in _band_orders(max_order) for m in sorted({0, n - 1, n}))
    return _distinct_fits(lambda m, n, b: band_optimal_weighted(m, n, b, weights), specs, exclude)
