"""The convex step of every iteration: a discrete minimax problem solved by Clarabel.

Every step of the fit (:mod:`.fitter`) is

    minimize_u  max_i |c_i + M_i u|   subject to  |u_k| <= r  [and  G_i u >= h_i]

over the points ``i`` of the fitting grid: real residuals (the all-pass phase; an LP, with the
branch constraint ``G u >= h`` of the reweighted step) or complex ones (the low-pass error; an
SOCP with one 3-dimensional second-order cone per point).  In epigraph form, with ``x = (u, t)``,
minimize ``t`` subject to ``(t, Re(c_i + M_i u), Im(c_i + M_i u))`` in the second-order cone (or
``-t <= c_i + M_i u <= t``).

Clarabel's work grows with the number of cones, while a minimax solution is determined by a few
active points (about ``p + 1`` for ``p`` unknowns, Chebyshev's alternation).  So the problem is
solved by *exchange* (the discrete Remez / cutting-plane scheme, Cheney's "Introduction to
Approximation Theory", ch. 2): solve on a working set of points (the local maxima of ``|c|``,
i.e. of the current error, and a few spread points), evaluate the model on the whole grid, add
the local maxima of the points that exceed the working optimum, and repeat.  The working
optimum is a lower bound of the full one and the last solution is feasible on the full grid
within a relative :data:`EXCHANGE_TOL`, so the result is the full-grid optimum to that
accuracy (and to Clarabel's own ``1e-8``).  Clarabel's Python interface is called directly with
the problem data (no modelling layer, no compilation): a solve of a working set takes a few
tenths of a millisecond.

Near a minimax point the Jacobian ``M`` is nearly rank-deficient and the error tiny, while
Clarabel's tolerances are partly absolute; so the problem is posed in the orthonormal basis of
``M``'s range, ``M = U S V^T``, ``w = S V^T u / s`` with ``s = max |c|``: the residual becomes
``c/s + U w``, of order one and well conditioned, and the box on ``u`` becomes unit-normed rows
on ``w`` (rows too loose to ever bind are left out).

Clarabel is never warm-started and the working set is a function of the data only, so a step
(and the fit) is deterministic.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import clarabel
import numpy as np
import scipy.sparse as sp

__all__ = ["Step", "MinimaxProblem", "minimax_step", "EXCHANGE_TOL"]

#: Relative excess of the model's max on the full grid over the working-set optimum accepted.
EXCHANGE_TOL = 1e-9
_MAX_ROUNDS = 12          # exchange rounds before the full grid is solved at once
_SPREAD = 8               # evenly spread points always in the working set (besides the maxima)
_LOOSE = 1e6              # constraints w >= -_LOOSE (unit rows) are left out as never active
_RANK_TOL = 1e-13         # singular values of M below this times the largest are dropped


@dataclass(frozen=True, eq=False)
class Step:
    """A solved step: ``u``, the model's max ``max_i |c_i + M_i u|`` on the full grid, and
    the indices of the final working set (``points``) and how many convex solves it took."""

    u: np.ndarray
    value: float
    points: np.ndarray
    solves: int


@lru_cache(maxsize=None)
def _fixed(p: int):
    """Clarabel's pieces that depend only on the number of unknowns: settings, P = 0, q."""
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    q = np.zeros(p + 1)
    q[p] = 1.0
    return settings, sp.csc_matrix((p + 1, p + 1)), q


@lru_cache(maxsize=256)
def _dense_pattern(R: int, C: int):
    return (np.tile(np.arange(R, dtype=np.int32), C),
            np.arange(0, R * C + 1, R, dtype=np.int32))


def _csc(A):
    """A dense matrix as Clarabel's CSC (every entry stored: the columns are dense anyway)."""
    R, C = A.shape
    return sp.csc_matrix((A.T.ravel(), *_dense_pattern(R, C)), shape=(R, C))


def _solve(Ms, cs, Gs, hs):
    """One Clarabel solve: ``min t`` s.t. ``|cs + Ms w| <= t`` and ``Gs w >= hs``."""
    k, p = Ms.shape
    kg = len(hs)
    settings, P, q = _fixed(p)
    cplx = np.iscomplexobj(Ms)
    rows = 3 * k if cplx else 2 * k
    A = np.zeros((rows + kg, p + 1))
    b = np.empty(rows + kg)
    if cplx:                                    # (t, Re, Im) in the second-order cone
        A[0:rows:3, p], b[0:rows:3] = -1.0, 0.0
        A[1:rows:3, :p], b[1:rows:3] = -Ms.real, cs.real
        A[2:rows:3, :p], b[2:rows:3] = -Ms.imag, cs.imag
        cones = [clarabel.SecondOrderConeT(3)] * k + [clarabel.NonnegativeConeT(kg)]
    else:                                       # -t <= c + M w <= t
        A[:k, :p], A[:k, p], b[:k] = Ms, -1.0, -cs
        A[k:rows, :p], A[k:rows, p], b[k:rows] = -Ms, -1.0, cs
        cones = [clarabel.NonnegativeConeT(rows + kg)]
    A[rows:, :p], b[rows:] = -Gs, -hs                           # h - G w <= 0
    sol = clarabel.DefaultSolver(P, q, _csc(A), b, cones, settings).solve()
    if str(sol.status) not in ("Solved", "AlmostSolved"):
        return None
    x = np.asarray(sol.x, float)
    if not np.all(np.isfinite(x)):
        return None
    return x[:p], float(x[p])


def _peaks(v):
    """Indices of the local maxima of ``v`` (ends included), largest first."""
    if v.size < 3:
        return np.argsort(-v, kind="stable")
    inner = np.flatnonzero((v[1:-1] >= v[:-2]) & (v[1:-1] >= v[2:])) + 1
    cand = np.concatenate(([0], inner, [v.size - 1]))
    return cand[np.argsort(-v[cand], kind="stable")]


@lru_cache(maxsize=64)
def _spread(K: int) -> np.ndarray:
    return np.linspace(0, K - 1, min(K, _SPREAD)).round().astype(int)


def _add_peaks(mask, value, bad, count):
    """Put into ``mask`` the ``count`` largest local maxima of ``value`` among ``bad`` points;
    False when none is new."""
    pk = _peaks(np.where(bad, value, -np.inf))
    pk = pk[bad[pk] & ~mask[pk]][:count]
    mask[pk] = True
    return pk.size > 0


class MinimaxProblem:
    """``min_u max_i |c_i + M_i u|`` [s.t. ``G u >= h``, ``L u >= l``], ready for any box.

    Everything but the box ``|u|_inf <= r`` is prepared once -- the orthonormal basis (see the
    module docstring) and the constraints in it -- so a trust region that only shrinks its
    radius re-solves without redoing it.  ``empty`` when there is nothing to minimize (``c = 0``
    or ``M = 0``).
    """

    def __init__(self, M, c, G=None, h=None, L=None, l=None):
        M = np.asarray(M)
        c = np.asarray(c)
        p = M.shape[1]
        L = np.zeros((0, p)) if L is None else np.asarray(L, float).reshape(-1, p)
        l = np.zeros(0) if l is None else np.asarray(l, float).ravel()
        self.p, self.empty = p, True
        s = float(np.max(np.abs(c)))
        if not (np.isfinite(s) and s > 0):
            return
        stacked = np.vstack([M.real, M.imag]) if np.iscomplexobj(M) else M
        U, sig, Vt = np.linalg.svd(stacked, full_matrices=False)
        keep = sig > _RANK_TOL * sig[0] if sig.size and sig[0] > 0 else np.zeros(0, bool)
        if not np.any(keep):
            return
        U, T = U[:, keep], Vt[keep].T / sig[keep] * s       # u = T w
        self.empty, self.s, self.T, self.c = False, s, T, c / s
        self.M = U[:M.shape[0]] + 1j * U[M.shape[0]:] if np.iscomplexobj(M) else U
        # the box |u_k| <= r as rows of T (unit norm: bound -r / norm), L u >= l in w
        rows = np.vstack([-T, T])
        self.box_norm = np.maximum(np.linalg.norm(rows, axis=1), 1e-300)
        self.box = rows / self.box_norm[:, None]
        self.L, self.l = _unit_rows(L @ T, l)
        self.G, self.h = (None, None) if G is None else _unit_rows(np.asarray(G) @ T,
                                                                 np.asarray(h, float))

    def solve(self, radius: float, seed=()) -> Step | None:
        """The step within ``|u|_inf <= radius``; None when Clarabel reports no solution."""
        if self.empty:
            return None
        bound = -float(radius) / self.box_norm
        # |U w| <= |c/s| + t, so |w| stays O(sqrt K): a unit row with a bound far below
        # -_LOOSE cannot be active (a trust region wider than the problem); Clarabel dislikes it
        near = bound >= -_LOOSE
        Lw = np.vstack([self.box[near], self.L])
        lw = np.concatenate([bound[near], self.l])
        step = _exchange(self.M, self.c, self.G, self.h, seed, Lw, lw)
        if step is None:
            return None
        return Step(u=self.T @ step.u, value=self.s * step.value, points=step.points,
                    solves=step.solves)


def minimax_step(M, c, radius: float, G=None, h=None, seed=(), L=None, l=None) -> Step | None:
    """Solve ``min_u max_i |c_i + M_i u|``, ``|u|_inf <= radius`` [, ``G u >= h``] by exchange.

    Parameters
    ----------
    M, c : ndarray
        ``(K, p)`` and ``(K,)``, both real (LP) or both complex (SOCP).
    radius : float
        Half-width of the box on ``u`` (the trust region).
    G, h : ndarray, optional
        ``(K, p)`` and ``(K,)``: linear constraints ``G_i u >= h_i`` per grid point (exchanged
        like the residuals).
    seed : sequence of int, optional
        Grid indices to start the working set with (e.g. the previous step's active points).
    L, l : ndarray, optional
        ``(q, p)`` and ``(q,)``: a few more constraints ``L u >= l``, always imposed.

    Returns
    -------
    Step or None
        None when Clarabel reports no solution (or there is nothing to minimize).

    Examples
    --------
    >>> M = np.array([[1.0], [1.0], [1.0]])
    >>> s = minimax_step(M, np.array([-1.0, 0.0, 3.0]), 10.0)      # min_u max |c_i + u|
    >>> round(float(s.u[0]), 6), round(s.value, 6)
    (-1.0, 2.0)
    >>> s = minimax_step(M, np.array([-1.0, 0.0, 3.0]), 10.0, L=np.array([[-1.0]]), l=[2.0])
    >>> round(float(s.u[0]), 6), round(s.value, 6)                  # u <= -2
    (-2.0, 3.0)
    >>> s = minimax_step(M, np.array([-1.0, 0.0, 3.0]), 0.5)       # the box: u >= -0.5
    >>> round(float(s.u[0]), 6), round(s.value, 6)
    (-0.5, 2.5)
    """
    return MinimaxProblem(M, c, G, h, L, l).solve(radius, seed)


def _unit_rows(A, b):
    """``A x >= b`` with every row of ``A`` scaled to unit norm (zero rows kept as they are)."""
    norm = np.linalg.norm(A, axis=1)
    norm = np.where(norm > 0, norm, 1.0)
    return A / norm[:, None], b / norm


def _exchange(M, c, G, h, seed, L, l):
    K, p = M.shape
    idx = np.zeros(K, bool)                  # the working set of residual points
    idx[_peaks(np.abs(c))[:3 * (p + 1)]] = True
    idx[_spread(K)] = True
    idx[np.asarray(seed, int)] = True
    gidx = np.zeros(K, bool)                 # and of branch constraints
    if G is not None:
        gidx[np.argsort(-h, kind="stable")[:p + 1]] = True      # least slack at u = 0
    solves = 0
    for rounds in range(_MAX_ROUNDS + 1):
        if rounds == _MAX_ROUNDS:            # slow exchange: the whole grid at once
            idx[:] = True
            gidx[:] = G is not None
        Gs = L if G is None else np.vstack([G[gidx], L])
        hs = l if G is None else np.concatenate([h[gidx], l])
        sol = _solve(M[idx], c[idx], Gs, hs)
        solves += 1
        if sol is None:
            return None
        u, t = sol
        res = np.abs(c + M @ u)
        worst = float(res.max())
        more = _add_peaks(idx, res, res > t + EXCHANGE_TOL * max(t, 1e-300), p + 1)
        if G is not None:
            slack = G @ u - h
            more |= _add_peaks(gidx, -slack, slack < -1e-9 * (1.0 + np.abs(h)), p + 1)
        if not more or rounds == _MAX_ROUNDS:
            return Step(u=u, value=max(worst, t), points=np.flatnonzero(idx), solves=solves)
    raise AssertionError("unreachable")
