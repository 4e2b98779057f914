"""Argument-principle counting of the roots of ``det M`` with step control.

The winding number of ``det M(s)`` along a closed contour counts the roots inside it.  The
phase is sampled adaptively: ``|d arg det M / ds| <= |t(s)|``, ``t = tr(M^-1 M') = (log det M)'``,
so an interval ``[a, b]`` is accepted when ``|b - a| max(|t(a)|, |t(b)|) <= dphi`` and the phase
increment agrees with the trapezoidal ``Im int t ds``; otherwise it is bisected.  The count is
certified in that sense (it relies on ``|t|`` being controlled by nearby zeros of the entire
function ``det M`` away from root clusters much tighter than the step), not by interval
arithmetic.  Evaluation is overflow-free (:mod:`.characteristic`).
"""

from __future__ import annotations

import numpy as np

from ... import clock
from ...model import Engine
from .characteristic import fast_evaluator, phase_and_t

__all__ = ["winding_number", "count_in_box", "box_vertices"]


def winding_number(engine: Engine, vertices, *, max_rounds: int = 60,
                   max_points: int = 200_000, dphi: float = np.pi / 4, fast=None):
    """Winding number of ``det M(s)`` along a closed polygon (counter-clockwise).

    Step control: an interval ``[a, b]`` is accepted when ``|b - a| max(|t(a)|, |t(b)|) <= dphi``
    (``t = tr(M^-1 M')`` bounds ``|d arg det M / ds|``) and the phase increment of ``det M``
    agrees to 0.2 rad with the trapezoidal ``Im int t ds``; otherwise it is bisected.  All
    failing intervals are bisected together (vectorized).

    ``fast``: ``None`` chooses the sparse-LU or low-rank evaluator
    (:func:`.characteristic.fast_evaluator`); ``False`` forces dense LU; an evaluator is reused.

    Returns
    -------
    count : int or None
        ``None`` when the refinement did not settle (a root on or extremely near the contour,
        or ``det M`` not finite on it).
    raw : float
        The accumulated phase over 2 pi (should be close to an integer; NaN if not finite).
    n_points : int

    Examples
    --------
    >>> from selector.model import Engine
    >>> e = Engine(name="x", variables=("x",), inputs=(), equations=("e",), D=[[1.0]],
    ...            B=[[1.0]], C=[[0.0]], E=np.zeros((1, 0)), links=[("x", "d")], delays={"d": 1.0})
    >>> winding_number(e, [-2 - 1j, 1 - 1j, 1 + 1j, -2 + 1j])[0]       # the root s = -1
    1
    """
    v = np.asarray(vertices, dtype=complex)
    v = np.r_[v, v[:1]]
    per_edge = 16
    u = np.linspace(0.0, 1.0, per_edge, endpoint=False)
    pts = (v[:-1, None] + (v[1:] - v[:-1])[:, None] * u).ravel()
    pts = np.r_[pts, v[:1]]
    if fast is None:
        fast = fast_evaluator(engine) or False
    phi, t = phase_and_t(engine, pts, fast)
    for _ in range(max_rounds):
        clock.check()
        h = pts[1:] - pts[:-1]
        ta, tb = t[:-1], t[1:]
        with np.errstate(all="ignore"):
            bound = np.abs(h) * np.maximum(np.abs(ta), np.abs(tb))
            trap = np.imag(0.5 * (ta + tb) * h)
        dp = np.angle(np.exp(1j * (phi[1:] - phi[:-1])))
        ok = (bound <= dphi) & (np.abs(dp - trap) <= 0.2) & np.isfinite(bound) & np.isfinite(dp)
        if ok.all():
            raw = dp.sum() / (2 * np.pi)
            count = int(np.round(raw))
            return (count if abs(raw - count) < 0.05 else None), raw, pts.size
        if pts.size > max_points:
            break
        bad = np.flatnonzero(~ok)
        mid = 0.5 * (pts[bad] + pts[bad + 1])
        pm, tm = phase_and_t(engine, mid, fast)
        pts = np.insert(pts, bad + 1, mid)
        phi = np.insert(phi, bad + 1, pm)
        t = np.insert(t, bad + 1, tm)
    dp = np.angle(np.exp(1j * np.diff(phi)))
    raw = dp.sum() / (2 * np.pi)
    return None, (float(raw) if np.isfinite(raw) else float("nan")), pts.size


def box_vertices(box) -> np.ndarray:
    """Counter-clockwise corners of ``box = (re_min, re_max, im_min, im_max)``."""
    x0, x1, y0, y1 = box
    return np.array([x0 + 1j * y0, x1 + 1j * y0, x1 + 1j * y1, x0 + 1j * y1])


def count_in_box(engine: Engine, box, fast=None) -> int | None:
    """Roots (with multiplicity) in ``box = (re_min, re_max, im_min, im_max)`` by the argument principle.

    Examples
    --------
    >>> from selector.model import Engine
    >>> e = Engine(name="x", variables=("x",), inputs=(), equations=("e",), D=[[1.0]],
    ...            B=[[1.0]], C=[[0.0]], E=np.zeros((1, 0)), links=[("x", "d")], delays={"d": 1.0})
    >>> count_in_box(e, (-0.5, 0.5, -1.0, 1.0))                       # s = -1 is outside
    0
    """
    return winding_number(engine, box_vertices(box), fast=fast)[0]
