"""Cheap approximant sets for many delays: sequential MILP on a linearized error, verified exactly.

The level scan proves minimality but scores every combination of every level below the
answer, out of reach beyond ~10 delays.  :func:`run` is an *upper-bound* search: the
cheapest set it finds within a wall-time limit, every set it returns or records verified
EXACTLY (:mod:`.exact`: the evaluator on its full grid, then the refined maximum of the
continuous curve, then the problem's ``accept``).  It proves nothing about minimality (a
heuristic); the lower bound is the exact scans'.

The parts, one module each: the state of a run and its settings (:mod:`.state`), exact
scoring (:mod:`.exact`), the linear model of the error around a center (:mod:`.linear`), the
MILP step (:mod:`.solve`), the exact neighbourhoods (:mod:`.descent`); this module holds the
loop, functions of the :class:`~.state.State`.

The loop
--------
1. Start: the cheapest feasible set among the *uniform* sets (one family, numerator and
   denominator order on every slot) and the *error-budget* sets (on every delay the cheapest
   candidate whose error alone, the other delays exact, is within a share of the tolerance:
   :func:`budget_rows`), else the one closest to feasible (the MILP then looks for
   any set).
2. Around the center, the linear model at the witness frequencies (a coarse subgrid, the
   center's error peaks, every frequency where an earlier proposal failed); propose (the MILP
   step) within a trust region of ``K`` changed slots (first ``start_k``), verify exactly.
   The first descent offers a few candidates per slot and cost (the most accurate alone);
   when it is stuck, the descent goes on with all of them.
   Feasible: the new incumbent and center, ``K`` doubled (at least 3).  Failing at
   frequencies the model did not have: add them, re-solve.
   Failing where the model had them (the interactions): no-good cut, ``K`` halved.  Nothing
   cheaper within a small ``K``: once more with every slot free.
3. Stuck: *repair* rounds centered on the cheaper failed proposals closest to feasible (the
   model around one is exact for its own single changes), then the exact neighbourhoods of
   :mod:`.descent` (pair descent, large neighbourhoods, kicks).
4. Stop when none of them improves (``stopped_by="none"``) or at the time limit (``"time"``).

Deterministic for a given ``seed`` as long as the time limit does not cut a step (HiGHS is
deterministic; the random choices come from ``numpy.random.default_rng(seed)``).  A robust
problem (several variants, :func:`.exact.parts_of`) has the union of the parts' rows in
the model and the worst over parts in the exact verdict.
"""

from __future__ import annotations

import numpy as np

from ...evaluate import local_maxima
from .descent import kick, lns, pairs
from .exact import peaks_above
from .linear import LinearModel
from .solve import add_cut, propose
from .state import State

__all__ = ["run", "start_row", "uniform_rows", "budget_rows", "witness", "milp_round"]


def witness(S: State, row) -> list[np.ndarray]:
    """A coarse subgrid, the local maxima of the row's error curves and learned failures."""
    curves = S.exact.grid(row)
    S.exact.evaluated -= 1
    out = []
    for k, (p, e) in enumerate(zip(S.parts, curves)):
        nf = len(p.evaluator.f_hz)
        coarse = np.unique(np.linspace(0, nf - 1, min(nf, S.cfg.n_coarse)).astype(int))
        peaks = [j for c in range(e.shape[1]) for j in local_maxima(
            np.where(np.isfinite(e[:, c]), e[:, c], 1e300), -np.inf, 4).tolist()]
        out.append(np.unique(np.concatenate([coarse, peaks,
                                             np.array(sorted(S.learned[k]), int)])))
    return out


def milp_round(S: State, center, K: int):
    """Propose and verify around ``center`` until an improvement, a stall or exhaustion.

    Trust region: at most ``K`` slots changed; a proposal that fails where the model
    already had the frequency (the model's error, i.e. the interactions of the changed
    slots) halves it, down to one slot (exact on the witness grid).  Returns
    ``(status, K)``: ``"improved"`` (with the step's size), ``"stalled"`` (``max_fail``
    model failures), ``"exhausted"`` (nothing cheaper in the model within ``K``) or
    ``"time"``.
    """
    model = LinearModel(S, center, witness(S, center))
    tol_eff = S.tol * (1.0 - S.cfg.margin)
    # rows that bound earlier proposals (their frequencies are witnesses: learned), and
    # the center's own peaks near the tolerance
    cuts = {key: q for key, q in S.cut_pool.items()}
    for k in range(len(S.parts)):
        e0 = np.abs(model.base[k]) / model.den[k]
        for jj, ch in peaks_above(e0, 0.3 * tol_eff, 3):
            add_cut(S, cuts, k, int(model.fidx[k][jj]), int(ch), model.base[k][jj, ch])
    fails = 0
    while True:
        if S.left() <= 0:
            return "time", K
        got = propose(S, model, cuts, S.bound() - 1, K, S.nogoods)
        if got is None:
            return ("time" if S.left() <= 0 else "exhausted"), K
        row, _ = got
        changed = int(np.count_nonzero(row != model.center))
        v = S.verify(row, f"milp (K={K})")
        if v.ok:
            return "improved", changed
        S.pool[tuple(int(i) for i in row)] = v.grid_max
        for k, idx in v.failures:
            S.learned[k].update(int(i) for i in idx)
            model.add(k, idx)
        # does the model (now with the failing frequencies) see the failure?
        if model.predicted_max(row)[0] > tol_eff * (1 + 1e-7):
            continue                    # yes: the lazy rows will exclude it
        S.nogoods.append(row)
        K = max(1, min(K, changed) // 2)
        fails += 1
        if fails >= S.cfg.max_fail:
            return "stalled", K


def uniform_rows(S: State) -> np.ndarray:
    """One row per candidate kind (family, numerator and denominator order) offered on
    every slot, in the first slot's order."""
    def key(a):
        fam = getattr(a, "family", None)
        return (fam, getattr(a, "m", None), a.order) if fam is not None else a.name

    first = [{} for _ in range(S.n)]
    for i, cands in enumerate(S.P.slot_candidates):
        for c, a in enumerate(cands):
            first[i].setdefault(key(a), c)
    common = [k for k in first[0] if all(k in f for f in first)]
    return np.array([[f[k] for f in first] for k in common], int).reshape(-1, S.n)


def budget_rows(S: State) -> np.ndarray:
    """Error-budget sets: on every slot the cheapest candidate whose error alone (the
    other delays exact, :meth:`~selector.selection.evaluate.LowRankEvaluator.slot_errors`)
    is within ``s tol``, for shares ``s`` from ``1/n`` (errors that add up stay within
    the tolerance) to 1 (errors that never add up); ties go to the smaller error."""
    E = S.alone_errors()
    rows = []
    for share in np.geomspace(1.0 / S.n, 1.0, S.cfg.budget_shares):
        ok = E <= share * S.tol
        if not ok.any(axis=1).all():
            continue                    # some delay has no candidate that good alone
        key = np.where(ok, S.cost + 0.5 * E / (share * S.tol), np.inf)
        rows.append(np.argmin(key, axis=1))
    return np.unique(np.array(rows, int).reshape(-1, S.n), axis=0)


def start_row(S: State, start=None):
    """The given start, else the cheapest feasible set (verified) among the uniform ones
    and the error-budget ones, else the one with the smallest grid error (an infeasible
    center)."""
    if start is not None:
        row = np.asarray(start, int)
        S.verify(row, "start (given)")
        return row
    uniform = uniform_rows(S)
    budget = budget_rows(S) if S.cfg.budget_shares else np.zeros((0, S.n), int)
    rows = np.concatenate([uniform, budget])
    how = ["start (uniform)"] * len(uniform) + ["start (error budget)"] * len(budget)
    # screened on a coarse subgrid first (most uniform sets fail there: cheap at 40 delays)
    coarse = [np.unique(np.linspace(0, len(p.evaluator.f_hz) - 1, 32).astype(int))
              for p in S.parts]
    m = S.exact.screen(rows, [coarse])
    costs = np.array([S.row_cost(r) for r in rows])
    for j in np.lexsort((m, costs)):
        if m[j] <= S.tol and S.verify(rows[j], how[j]).ok:
            return rows[j]
    if np.isfinite(m).any():
        return rows[int(np.argmin(m))]
    return rows[int(np.argmin(S.exact.max_errors(rows)))]


def run(S: State, start=None) -> str:
    """The loop of the module docstring; returns ``stopped_by``."""
    center = start_row(S, start)
    K, seen = min(S.n, S.cfg.start_k), {tuple(center)}
    while S.left() > 0:
        # descend: MILP rounds from the incumbent, the trust region adapting
        status, k = milp_round(S, center, K)
        if status == "improved":
            center, K = S.best[0], min(S.n, max(3, 2 * k))
            seen.add(tuple(center))
            continue
        if status == "time":
            break
        if K < S.n:
            # nothing within a small trust region: once more with all slots free (the
            # no-goods of the failed proposals stay)
            status, k = milp_round(S, center, S.n)
            if status == "improved":
                center, K = S.best[0], min(S.n, max(3, 2 * k))
                continue
        if S.pruned:
            # stuck on the pruned offer: the same descent with every candidate
            S.pruned = False
            center = center if S.best is None else S.best[0]
            K = min(S.n, S.cfg.start_k)
            continue
        if S.best is None and not S.pool:
            return "time" if S.left() <= 0 else "none"
        if escape(S, seen):
            center, K = S.best[0], S.n
            continue
        return "time" if S.left() <= 0 else "none"
    return "time"


def escape(S: State, seen: set) -> bool:
    """Everything that may improve on a stuck incumbent, cheapest first: repair rounds
    around failed proposals, exact pair descent, large neighbourhoods, kicks.  True when
    the incumbent improved."""
    U = S.bound()
    # 1. re-center on the cheaper failed proposals closest to feasible: the model around
    #    one is exact for its own single changes (a repair step)
    for _ in range(S.cfg.max_repairs):
        pool = sorted((g, r) for r, g in S.pool.items()
                      if r not in seen and S.row_cost(r) < U)
        if not pool or S.left() <= 0:
            break
        seen.add(pool[0][1])
        if milp_round(S, np.array(pool[0][1]), min(S.n, S.cfg.repair_k))[0] == "improved":
            return True
    if S.best is None:
        return False
    # 2. exact neighbourhoods of the incumbent
    model = LinearModel(S, S.best[0], witness(S, S.best[0]))
    if pairs(S, model) or lns(S, model, set()):
        return True
    # 3. kicks (iterated local search): a few random slots made more accurate, then the
    #    MILP from there for a set cheaper than the incumbent
    for _ in range(S.cfg.max_kicks):
        if S.left() <= 0:
            return False
        center = kick(S, model)
        seen.add(tuple(center))
        if milp_round(S, center, S.n)[0] == "improved":
            return True
    return False
