"""Curves of zeros of a smooth map ``F: R^(n+1) -> R^n``: Newton refinement and pseudo-arclength
continuation.

Pure mathematics on callables: nothing here knows an engine.  The stability map
(:mod:`selector.batch.stability_map`) traces with it the crossing curves
``det M(j omega; x, y) = 0`` (``n = 2``: the real and imaginary parts, unknowns ``omega, x,
y``) and the real-root curves ``det M(0; x, y) = 0`` (``n = 1``), in coordinates scaled so that
the plane is the unit square.

The Jacobian is a central difference (step :data:`FD_STEP` in the scaled coordinates); the
corrector is Newton on ``F(u) = 0`` with the pseudo-arclength condition
``t . (u - u_pred) = 0`` (Keller); the tangent ``t`` is the null vector of the Jacobian
(its last right singular vector), oriented along the previous one.  A curve ends where it
leaves the box (the last point refined onto the edge), closes on itself, or cannot be followed
(the step would fall below ``h_min``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..arrays import frozen

__all__ = ["Trace", "jacobian", "newton", "solve_on", "trace"]

#: Central-difference step of the Jacobian, in the scaled coordinates.
FD_STEP = 1e-6
#: Newton stops when the step is below this (scaled coordinates).
STEP_TOL = 1e-11


@dataclass(frozen=True)
class Trace:
    """One traced curve: the points in order and how it ended.

    Attributes
    ----------
    points : ndarray, shape (k, n + 1)
    closed : bool
        It came back to its first point.
    ends : tuple of str
        How each end stopped: ``"edge"`` (left the box, last point on the edge), ``"closed"``,
        ``"lost"`` (could not be followed), ``"limit"`` (:func:`trace`'s ``max_points``).
    """

    points: np.ndarray
    closed: bool
    ends: tuple[str, ...]

    def __post_init__(self):
        object.__setattr__(self, "points", frozen(np.asarray(self.points, float)))


def jacobian(F, u, step: float = FD_STEP) -> np.ndarray:
    """Central-difference Jacobian of ``F`` at ``u``; shape ``(n, len(u))``.

    Examples
    --------
    >>> J = jacobian(lambda u: np.array([u[0] ** 2 + u[1]]), np.array([1.0, 2.0]))
    >>> np.round(J, 6).tolist()
    [[2.0, 1.0]]
    """
    u = np.asarray(u, float)
    cols = []
    for k in range(u.size):
        e = np.zeros_like(u)
        e[k] = step
        cols.append((np.asarray(F(u + e)) - np.asarray(F(u - e))) / (2 * step))
    return np.array(cols).T


def newton(G, u0, *, maxiter: int = 12, tol: float = STEP_TOL, max_step: float | None = None):
    """Newton on a square system ``G(u) = 0`` (finite-difference Jacobian).

    Returns ``(u, converged, iterations)``; ``max_step`` bounds the distance from ``u0``
    (a step beyond it is a failure: another branch).

    Examples
    --------
    >>> u, ok, _ = newton(lambda u: np.array([u[0] ** 2 - 2.0]), np.array([1.0]))
    >>> ok, round(float(u[0]), 12)
    (True, 1.414213562373)
    """
    u = np.array(u0, float)
    for it in range(1, maxiter + 1):
        g = np.asarray(G(u), float)
        if not np.all(np.isfinite(g)):
            return u, False, it
        J = jacobian(G, u)
        try:
            du = np.linalg.solve(J, -g)
        except np.linalg.LinAlgError:
            return u, False, it
        if not np.all(np.isfinite(du)):
            return u, False, it
        u = u + du
        if max_step is not None and np.max(np.abs(u - u0)) > max_step:
            return u, False, it
        if np.max(np.abs(du)) <= tol * max(1.0, float(np.max(np.abs(u)))):
            return u, True, it
    return u, False, maxiter


def solve_on(F, u0, fixed: int, value: float, **kw):
    """A zero of ``F`` with coordinate ``fixed`` held at ``value`` (``n`` equations, ``n``
    unknowns): :func:`newton` from ``u0``.  Returns ``(u, converged)``."""
    u0 = np.array(u0, float)
    free = [k for k in range(u0.size) if k != fixed]

    def G(v):
        u = u0.copy()
        u[free] = v
        u[fixed] = value
        return F(u)

    v, ok, _ = newton(G, u0[free], **kw)
    u = u0.copy()
    u[free] = v
    u[fixed] = value
    return u, ok


def _tangent(J, previous=None):
    t = np.linalg.svd(J)[2][-1]
    if previous is not None and t @ previous < 0:
        t = -t
    return t / np.linalg.norm(t)


def _inside(u, lower, upper):
    return bool(np.all(u >= lower) and np.all(u <= upper))


def _to_edge(F, a, b, lower, upper):
    """The point where the segment a -> b (a inside, b outside) leaves the box, refined onto
    the edge it crosses (or the segment's own crossing when the refinement fails)."""
    d = b - a
    with np.errstate(divide="ignore", invalid="ignore"):
        tl = np.where(d < 0, (lower - a) / d, np.inf)
        tu = np.where(d > 0, (upper - a) / d, np.inf)
    t_out = np.minimum(tl, tu)
    k = int(np.argmin(t_out))
    s = float(np.clip(t_out[k], 0.0, 1.0))
    guess = a + s * d
    value = lower[k] if d[k] < 0 else upper[k]
    u, ok = solve_on(F, guess, k, float(value), max_step=2 * np.max(np.abs(d)) + 1e-9)
    return u if ok and _inside(u, lower - 1e-9, upper + 1e-9) else guess


def _branch(F, u0, t0, lower, upper, h0, h_min, h_max, max_points):
    """Points from ``u0`` along ``t0`` until the box edge, a loop, a loss or the limit."""
    pts = [u0]
    u, t, h = u0, t0, h0
    while len(pts) < max_points:
        pred = u + h * t

        def G(v, t=t, pred=pred):
            return np.r_[F(v), t @ (v - pred)]

        v, ok, it = newton(G, pred, maxiter=8, max_step=h)
        if not ok:
            h *= 0.5
            if h < h_min:
                return pts, "lost"
            continue
        if not _inside(v, lower, upper):
            pts.append(_to_edge(F, u, v, lower, upper))
            return pts, "edge"
        t = _tangent(jacobian(F, v), t)
        # closed: back near the first point, moving the same way
        if len(pts) > 3 and np.max(np.abs(v - u0)) < 1.5 * h and t @ t0 > 0:
            pts.append(u0)
            return pts, "closed"
        pts.append(v)
        u = v
        h = min(h * 1.5, h_max) if it <= 3 else h
    return pts, "limit"


def trace(F, u0, lower, upper, *, h0: float = 0.01, h_min: float = 1e-5, h_max: float = 0.03,
          max_points: int = 2000) -> Trace:
    """The curve of zeros of ``F`` through ``u0``, both ways, inside the box ``lower <= u <=
    upper``.

    Parameters
    ----------
    F : callable
        ``F(u) -> ndarray (n,)`` for ``u`` of shape ``(n + 1,)``; smooth, regular on the curve.
    u0 : array_like
        A zero of ``F`` (refined already, e.g. by :func:`newton` or :func:`solve_on`).
    lower, upper : array_like
        The box (use ``-inf``/``inf`` for an unbounded coordinate).
    h0, h_min, h_max : float
        First, smallest and largest arclength step (scaled coordinates).
    max_points : int
        Per direction.

    Returns
    -------
    Trace

    Examples
    --------
    The unit circle ``x^2 + y^2 = 1`` in the box ``y >= 0``: a half circle, edge to edge.

    >>> tr = trace(lambda u: np.array([u[0] ** 2 + u[1] ** 2 - 1]), [0.0, 1.0],
    ...            [-2.0, 0.0], [2.0, 2.0], h_max=0.05)
    >>> tr.ends, np.round(tr.points[[0, -1]], 9).tolist()
    (('edge', 'edge'), [[1.0, 0.0], [-1.0, 0.0]])
    >>> bool(np.allclose(np.hypot(*tr.points.T), 1.0))
    True
    """
    u0 = np.asarray(u0, float)
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    t0 = _tangent(jacobian(F, u0))
    fwd, end_f = _branch(F, u0, t0, lower, upper, h0, h_min, h_max, max_points)
    if end_f == "closed":
        return Trace(np.array(fwd), True, ("closed", "closed"))
    bwd, end_b = _branch(F, u0, -t0, lower, upper, h0, h_min, h_max, max_points)
    pts = np.array(bwd[::-1] + fwd[1:])
    return Trace(pts, False, (end_b, end_f))
