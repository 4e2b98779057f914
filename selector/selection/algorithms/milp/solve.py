"""The MILP step of the upper-bound search (:mod:`.search`): the cheapest set the linear model
allows, functions of the search's :class:`~.state.State`.

With one-hot binary variables ``x_ic`` (slot ``i`` takes candidate ``c``) and the linear model
``z(x) = z0 + sum_ic dz_ic x_ic`` of :mod:`.linear`, the error constraint
``|z| <= tol' d`` (``tol' = tol (1 - margin)``, ``d`` the error denominator) becomes the rows

    Re(u z0) / d + sum_ic Re(u dz_ic) / d x_ic <= tol',

with ``u = ±1`` for the modulus (both sides of ``| |W| - |W_e| | <= tol' d``) and, for the
complex metric, outer-approximation cuts of the disc (``u`` along a solution's predicted ``z``
where it leaves the disc).  Rows are added lazily: every row used before at a witness frequency
(a pool), the center's peaks and the rows the LP relaxation over every witness row holds at
their bound; then, after each solve, the peaks where the solution's predicted error exceeds
``tol'``; re-solve until the solution is model-feasible.  The MILP (``scipy.optimize.milp``,
HiGHS) minimizes the added states ``sum_ic cost_ic x_ic`` under a cap one below the
incumbent, a trust region (at least ``n - K`` slots keep the center's candidate) and no-good
cuts; near-duplicate candidates are left out (:meth:`.linear.LinearModel.columns`).  For
``K <= 2`` the model is enumerated instead (no MILP).
"""

from __future__ import annotations

import numpy as np

from .exact import peaks_above
from .linear import LinearModel
from .state import State

__all__ = ["propose", "changes", "rows_of", "add_cut"]


#: Most one- or two-slot changes enumerated in place of a MILP (trust region <= 2).
ENUMERATE_MAX = 400_000


def propose(S: State, model: LinearModel, cuts: dict, cap: float, K: int, nogoods: list,
            rounds: int = 40):
    """Cheapest row that the model predicts within ``tol (1 - margin)``.

    ``cuts`` maps ``(part, grid index, channel, angle)`` to the unit ``u`` of the row
    ``Re(u z) <= tol' den`` (mutated: lazy rows are added where a solution's predicted
    error exceeds ``tol'``).  Returns ``(row, predicted max)`` or None.
    """
    from scipy.optimize import Bounds, LinearConstraint
    from scipy.sparse import coo_array

    if K <= 2:
        got = _enumerate(S, model, cap, K, nogoods)
        if got is not False:
            return got
    keep = model.columns()
    sl, ca = np.nonzero(keep)
    nv = len(sl)
    var = -np.ones(keep.shape, int)
    var[sl, ca] = np.arange(nv)
    tol_eff = S.tol * (1.0 - S.cfg.margin)
    c = S.cost[sl, ca].astype(float)                  # the added states of x
    integrality = np.ones(nv)
    bounds = Bounds(np.zeros(nv), np.ones(nv))
    # one candidate per slot
    fixed = [LinearConstraint(coo_array((np.ones(nv), (sl, np.arange(nv))),
                                        shape=(S.n, nv)), 1, 1)]
    if np.isfinite(cap):                                 # cheaper than the incumbent
        fixed.append(LinearConstraint(c[None], -np.inf, cap))
    if K < S.n:                                       # the trust region
        a = np.zeros(nv)
        a[var[np.arange(S.n), model.center]] = 1
        fixed.append(LinearConstraint(a[None], S.n - K, np.inf))
    # no-good cuts: sum over the slots of [x_i = r_i] <= n - 1
    ng = [r for r in nogoods if (var[np.arange(S.n), r] >= 0).all()]
    if ng:
        ng = np.asarray(ng)
        r = np.repeat(np.arange(len(ng)), S.n)
        fixed.append(LinearConstraint(
            coo_array((np.ones(ng.size), (r, var[np.tile(np.arange(S.n), len(ng)),
                                                ng.ravel()])), shape=(len(ng), nv)),
            -np.inf, S.n - 1))
    gap = S.cfg.gap
    if S.cfg.lp_rows:
        _lp_rows(S, model, cuts, sl, ca, c, integrality, bounds, fixed, tol_eff)
    for _ in range(rounds):
        cons = list(fixed)
        if cuts:
            A, b = _cut_rows(S, model, list(cuts.values()), sl, ca, tol_eff)
            cons.append(LinearConstraint(A, -np.inf, b))
        left = S.left()
        if left <= 0:
            return None
        S.milps += 1
        xs = _solve(c, integrality, bounds, cons, max(0.05, min(S.solve_cap, left)),
                    gap, S.cfg.presolve)
        if xs is None:
            return None
        x = xs[:nv] > 0.5
        row = np.empty(S.n, int)
        row[sl[x]] = ca[x]
        worst, added = 0.0, 0
        for k in range(len(S.parts)):
            z = model.predict_z(row, k)[0]                         # (nfw, nch)
            e = np.abs(z) / model.den[k]
            worst = max(worst, float(e.max()))
            for jj, ch in peaks_above(e, tol_eff * (1 + 1e-7), 10):
                added += add_cut(S, cuts, k, int(model.fidx[k][jj]), int(ch),
                                       z[jj, ch])
        if not added:
            return row, worst
    return None


def _lp_rows(S: State, model: LinearModel, cuts: dict, sl, ca, c, integrality, bounds, fixed,
             tol_eff):
    """Seed the lazy rows from the LP relaxation with EVERY witness row: the rows it
    holds at their bound are the ones the MILP's solution will likely press on (one LP
    instead of several MILP rounds that discover them one peak at a time)."""
    from scipy.optimize import LinearConstraint

    every = {}
    for k in range(len(S.parts)):
        z = model.base[k]
        for j in range(z.shape[0]):
            for ch in range(z.shape[1]):
                if S.metric == "modulus":
                    units = (1.0, -1.0)
                else:               # four directions, the first along the center's error
                    u0 = np.conj(z[j, ch]) / max(abs(z[j, ch]), 1e-300)
                    units = tuple(u0 * 1j ** q for q in range(4))
                for u in units:
                    every[(k, int(model.fidx[k][j]), ch, round(float(np.angle(u)), 3))] = \
                        (k, int(model.fidx[k][j]), ch, u)
    keys = list(every)
    A, b = _cut_rows(S, model, [every[q] for q in keys], sl, ca, tol_eff, keep_all=True)
    cons = list(fixed) + [LinearConstraint(A, -np.inf, b)]
    x = _solve(c, np.zeros_like(integrality), bounds, cons, max(0.05, S.left()), 0.0)
    if x is None:
        return
    tight = np.flatnonzero(A @ x >= b - 1e-7 * (1 + np.abs(b)))
    for i in tight:
        cuts.setdefault(keys[i], every[keys[i]])
        S.cut_pool.setdefault(keys[i], every[keys[i]])


def changes(S: State, model: LinearModel, cap: float, K: int):
    """Every change of one slot (``K = 1``) or of two slots (``K = 2``) of the center with
    cost <= ``cap``: ``(slots (nr, K), candidates (nr, K), costs (nr,))``."""
    x = model.center
    sl, ca = model._sl, model._ca
    dc = S.cost[sl, ca] - S.cost[sl, x[sl]]
    base = S.row_cost(x)
    if K == 1:
        m = np.flatnonzero(base + dc <= cap)
        return sl[m][:, None], ca[m][:, None], base + dc[m]
    a, b = np.triu_indices(len(sl), 1)
    m = (sl[a] != sl[b]) & (base + dc[a] + dc[b] <= cap)
    a, b = a[m], b[m]
    return np.stack([sl[a], sl[b]], 1), np.stack([ca[a], ca[b]], 1), base + dc[a] + dc[b]


def rows_of(center, slots, cands) -> np.ndarray:
    """The center with ``slots[r]`` set to ``cands[r]``, one row per change ``r``."""
    rows = np.repeat(np.asarray(center)[None], len(slots), axis=0)
    for j in range(slots.shape[1]):
        rows[np.arange(len(slots)), slots[:, j]] = cands[:, j]
    return rows


def _enumerate(S: State, model: LinearModel, cap: float, K: int, nogoods):
    """:func:`propose` for a trust region of one or two slots, by enumeration (the model
    of a single change is exact on the witness grid; no MILP needed).  ``False`` when
    there are too many pairs to enumerate (the MILP does it then)."""
    best = None
    bad = {tuple(int(i) for i in r) for r in nogoods}
    for k in range(1, K + 1):
        s, c, costs = changes(S, model, cap, k)
        if len(s) > ENUMERATE_MAX:
            return False
        if not len(s):
            continue
        pred = model.changes_max(s, c)
        ok = np.flatnonzero(pred <= S.tol * (1.0 - S.cfg.margin) * (1 + 1e-9))
        for j in ok[np.lexsort((pred[ok], costs[ok]))]:
            row = rows_of(model.center, s[j:j + 1], c[j:j + 1])[0]
            if tuple(int(i) for i in row) not in bad:
                if best is None or (costs[j], pred[j]) < (S.row_cost(best[0]), best[1]):
                    best = (row, float(pred[j]))
                break
    return best


def add_cut(S: State, cuts: dict, k: int, f: int, ch: int, z) -> int:
    """Add the row ``Re(u z) <= tol' den`` with ``u`` along ``z``; 1 when it is new."""
    u = np.sign(z.real) if S.metric == "modulus" else np.conj(z) / max(abs(z), 1e-300)
    key = (k, f, ch, round(float(np.angle(u)), 3))
    if key in cuts:
        return 0
    cuts[key] = (k, f, ch, u)
    S.cut_pool[key] = (k, f, ch, u)
    S.learned[k].add(f)
    return 1


def _cut_rows(S: State, model: LinearModel, cuts, sl, ca, tol_eff, keep_all: bool = False):
    """Rows ``Re(u dz)/d`` and right-hand sides ``tol' - Re(u z0)/d`` of the cuts
    ``(part, grid index, channel, u)``; negligible coefficients dropped."""
    nv = len(sl)
    A = np.zeros((len(cuts), nv))
    b = np.zeros(len(cuts))
    ks = np.array([q[0] for q in cuts])
    for k in np.unique(ks):
        m = np.flatnonzero(ks == k)
        f = np.array([cuts[i][1] for i in m])
        ch = np.array([cuts[i][2] for i in m])
        u = np.array([cuts[i][3] for i in m])
        j = np.minimum(np.searchsorted(model.fidx[k], f), len(model.fidx[k]) - 1)
        here = model.fidx[k][j] == f                 # (the pool's rows are witnesses)
        m, j, ch, u = m[here], j[here], ch[here], u[here]
        den = model.den[k][j, ch]
        d = model.delta[k][sl, ca][:, j, ch]                           # (nv, ncuts)
        A[m] = (np.real(u[None, :] * d) / den[None, :]).T
        b[m] = -np.real(u * model.base[k][j, ch]) / den
    A[np.abs(A) < 1e-4 * S.tol] = 0.0
    if not keep_all:      # a row whose frequency is not a witness here stays 0: dropped
        live = np.abs(A).any(axis=1) | (b < 0)
        A, b = A[live], b[live]
    return A, b + tol_eff


def _solve(c, integrality, bounds, constraints, time_limit: float, gap: float,
           presolve: bool = True):
    """Solution vector of the MILP (HiGHS through ``scipy.optimize.milp``), or None
    (infeasible, or no solution within the time limit)."""
    from scipy.optimize import milp

    res = milp(c, integrality=integrality, bounds=bounds, constraints=constraints,
               options={"time_limit": time_limit, "mip_rel_gap": gap, "presolve": presolve})
    return res.x
