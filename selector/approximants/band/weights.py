"""Frequency weights ``w(x)`` of the weighted fits ``Bwm,n``: samples, identity, interpolation."""

from __future__ import annotations

import hashlib

import numpy as np

from ...errors import InputError

__all__ = ["WEIGHT_POINTS", "WEIGHT_DIGITS", "normalize_weights", "weights_tag", "weight_on"]

#: Samples of a weight ``w(x)`` on ``x = band * linspace(0, 1, WEIGHT_POINTS)`` (fit_weighted).
WEIGHT_POINTS = 65
#: Significant digits the weight samples are rounded to (identity, hash and cache key).
WEIGHT_DIGITS = 3


def normalize_weights(weights, what: str = "weighted band-optimal approximant") -> tuple:
    """Weight samples as a hashable tuple: positive, finite, max 1, :data:`WEIGHT_DIGITS` digits.

    Only the shape of ``w`` matters to the minimax fit (scaling ``w`` scales the error), so the
    samples are divided by their maximum; rounding makes the fit (and its name) reproducible
    from weights computed with rounding noise.

    Examples
    --------
    >>> w = normalize_weights(np.linspace(1.0, 3.0, WEIGHT_POINTS))
    >>> w[0], w[-1], len(w)
    (0.333, 1.0, 65)
    """
    w = np.asarray(weights, float).ravel()
    if w.size != WEIGHT_POINTS or not np.all(np.isfinite(w)) or not np.all(w > 0):
        raise InputError(f"{what}: weights must be {WEIGHT_POINTS} positive finite samples "
                         f"on [0, band]")
    w = w / w.max()
    return tuple(float(f"{v:.{WEIGHT_DIGITS}g}") for v in w)


def weights_tag(weights) -> str:
    """Short deterministic hash (6 hex digits) of normalized weights, shown in names.

    Examples
    --------
    >>> len(weights_tag(normalize_weights(np.ones(WEIGHT_POINTS))))
    6
    """
    text = ",".join(repr(v) for v in weights)
    return hashlib.sha1(text.encode()).hexdigest()[:6]


def weight_on(weights, x, band: float) -> np.ndarray:
    """Weight samples (on the fixed grid of ``[0, band]``) interpolated linearly at ``x``.

    Examples
    --------
    >>> float(weight_on((0.5, 1.0), 1.5, 2.0))
    0.875
    """
    nodes = np.linspace(0.0, band, len(weights))
    return np.interp(x, nodes, np.asarray(weights, float))
