"""Weak ground under the gain criterion: where a relative gain error says little.

The gain error of a channel is relative (:mod:`selector.spec`),

    e(f) = | |W_a(jw)| - |W_e(jw)| | / d(f),    d = max(|W_e(jw)|, floor * max_f |W_e|),

so it weighs every frequency alike, however small the exact gain there.  Two situations make it
a weak measure of the model, and :func:`ground_warnings` names them:

1. *Binding at a weak gain*: the channel's largest error is reached where ``|W_e|`` is below
   ``weak`` (default 1 %) of the channel's peak, and the floor does not cover it.  The selection
   is then decided by a response that is negligible next to the resonance; ``--floor weak``
   measures errors there against ``weak`` times the peak instead.
2. *A near-zero exact gain in the band* (a notch, or a structural cancellation): ``min |W_e|``
   below ``notch`` (default ``1e-6``) of the peak, floor not covering it.  The relative error
   there is amplified by ``peak / |W_e|``; at ``|W_e| ~ 1e-16`` it is rounding noise printed as
   an error of ``1e17 %``.

Both tests are relative to the channel's own peak on the band, so they do not depend on the
units of the channel.  A non-finite exact gain (a root of ``det M`` on the imaginary axis) is
reported too.  Pure function of arrays; no engine, no search.
"""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np

__all__ = ["ground_warnings", "WEAK", "NOTCH"]

#: Binding-frequency test: ``|W_e(f_binding)| < WEAK * peak``.
WEAK = 0.01
#: Near-zero test: ``min |W_e| < NOTCH * peak``.
NOTCH = 1e-6


def _binding(value) -> tuple[float, float]:
    """``(max error, at_hz)`` from a :class:`~selector.selection.result.ChannelError`, a pair,
    or a bare frequency."""
    if hasattr(value, "at_hz"):
        return float(getattr(value, "max", math.nan)), float(value.at_hz)
    if isinstance(value, (tuple, list)):
        return float(value[0]), float(value[1])
    return math.nan, float(value)


def ground_warnings(f_hz, exact: Mapping[str, np.ndarray], binding: Mapping[str, object], *,
                    floor: float = 0.0, weak: float = WEAK,
                    notch: float = NOTCH) -> tuple[str, ...]:
    """Warnings where the relative gain error stands on weak ground (module docstring).

    Parameters
    ----------
    f_hz : array_like of float
        The frequency grid (Hz) of the exact gains.
    exact : mapping channel -> complex ndarray
        Exact gains ``W_e(j 2 pi f)`` on ``f_hz``.
    binding : mapping channel -> ChannelError, ``(max_error, at_hz)`` or ``at_hz``
        Each channel's largest error and where it is reached (channels absent here get only the
        near-zero test).
    floor : float
        The scoring floor in use (``d = max(|W_e|, floor * peak)``).
    weak, notch : float
        Thresholds of the two tests, relative to the channel's peak ``max |W_e|``.

    Returns
    -------
    tuple of str
        One warning per finding, naming channel, frequency and ratio, with the floor to try.

    Examples
    --------
    >>> f = np.linspace(0.5, 50, 100)
    >>> W = 1 / (1 + 1j * f / 2) ** 3                        # falls to ~6e-5 of its peak at 50 Hz
    >>> ground_warnings(f, {"W": W}, {"W": (0.04, 50.0)})[0][:60]
    'W: the largest gain error (4.00 %) is at 50 Hz, where |W| is'
    >>> ground_warnings(f, {"W": W}, {"W": (0.04, 50.0)}, floor=0.01)
    ()
    """
    f = np.asarray(f_hz, dtype=float).ravel()
    out: list[str] = []
    for ch, W in exact.items():
        mag = np.abs(np.asarray(W)).ravel()
        bad = ~np.isfinite(mag)
        if bad.any():
            out.append(f"{ch}: the exact gain is not finite at {f[bad][0]:.4g} Hz (a root of "
                       "det M on the imaginary axis): the gain errors there are undefined")
            mag = np.where(bad, np.nan, mag)
        if not np.isfinite(mag).any():
            continue
        k_peak = int(np.nanargmax(mag))
        peak, f_peak = float(mag[k_peak]), float(f[k_peak])
        if peak == 0.0:
            out.append(f"{ch}: the exact gain is zero on the whole band: no relative error exists")
            continue
        if ch in binding:
            err, at = _binding(binding[ch])
            ratio = float(np.interp(at, f, np.nan_to_num(mag, nan=peak))) / peak
            if max(ratio, floor) < weak:
                what = "the largest gain error" + ("" if math.isnan(err) else
                                                   f" ({100 * err:.2f} %)")
                out.append(f"{ch}: {what} is at {at:.4g} Hz, where |W| is {100 * ratio:.2g} % "
                           f"of its peak ({peak:.4g} at {f_peak:.4g} Hz): the criterion is "
                           "decided by a negligible response; consider the floor setting "
                           f"{weak:g} (errors relative to {weak:g} x the peak where |W| is "
                           "smaller)")
        k_min = int(np.nanargmin(mag))
        low = float(mag[k_min]) / peak
        if max(low, floor) < notch:
            out.append(f"{ch}: the exact gain nearly vanishes at {f[k_min]:.4g} Hz (|W| = "
                       f"{mag[k_min]:.3g}, {low:.2g} of its peak): relative errors near it are "
                       f"amplified up to {1 / max(low, 1e-300):.2g} times and meaningless; set "
                       f"a floor (e.g. floor {weak:g})")
    return tuple(out)
