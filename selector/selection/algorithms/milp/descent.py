"""Exact neighbourhoods of the upper-bound search (:mod:`.search`): descent, large
neighbourhoods, kicks, functions of the search's :class:`~.state.State`.

When the MILP step finds nothing cheaper (the linear model's interactions hide it), these
steps score candidates of the incumbent EXACTLY, ranked by the linear model:

* *pair descent*: every pair of slot changes that lowers the cost (the 1-slot changes are the
  trust region ``K = 1`` of the MILP step, exact on the witness grid);
* *large neighbourhood*: ``lns_slots`` slots freed, their cheaper combinations scored with the
  other slots fixed;
* *kick* (iterated local search): a few random slots made more accurate, a new center for the
  MILP step.

Screening is staged: the 8 witness frequencies nearest the tolerance, every witness, then the
full grid (a partial maximum is a lower bound of the maximum); only a row that passes the
full grid is verified (refined) by the search.
"""

from __future__ import annotations

import itertools

import numpy as np

from .linear import LinearModel
from .solve import changes, rows_of
from .state import State

__all__ = ["pairs", "lns", "kick", "subsets"]


def screen_ranked(S: State, rows, pred, model: LinearModel, budget: int, how: str) -> bool:
    """Screen ``rows`` exactly in order of (cost, predicted error), at most ``budget`` of
    them; the first one verified feasible becomes the incumbent.  True on improvement."""
    if not len(rows):
        return False
    costs = S.cost[np.arange(S.n)[None, :], rows].sum(axis=1)
    order = np.lexsort((pred, costs))[:budget]
    rows, costs = rows[order], costs[order]
    stages = [[f[np.argsort(-np.abs(b).max(axis=1) / d.max(axis=1))[:8]]
               for f, b, d in zip(model.fidx, model.base, model.den)],
              list(model.fidx)]
    for a in range(0, len(rows), 256):
        if S.left() <= 0:
            return False
        blk = rows[a:a + 256]
        g = S.exact.screen(blk, stages)
        for j in np.lexsort((g, costs[a:a + 256])):
            if not np.isfinite(g[j]):      # screened out; a costlier row may pass
                continue
            if S.verify(blk[j], how).ok:
                return True
    return False


def pairs(S: State, model: LinearModel) -> bool:
    """Exact 2-slot descent around the incumbent: every pair of slot changes that lowers the
    cost, ranked by the model, screened exactly (at most ``pair_rows`` rows)."""
    s, c, _ = changes(S, model, S.bound() - 1, 2)
    pred = model.changes_max(s, c)
    ok = pred <= S.tol * 1.5
    return screen_ranked(S, rows_of(model.center, s[ok], c[ok]), pred[ok], model,
                         S.cfg.pair_rows, "pair descent")


def lns(S: State, model: LinearModel, tried: set) -> bool:
    """Large neighbourhood: free ``lns_slots`` slots, screen their cheaper combinations
    exactly with the other slots fixed (model-ranked, at most ``lns_rows`` per subset).

    Subsets not tried since the last improvement, the ones holding the most states first
    (only they can get cheaper), ties in a seeded random order; ``lns_subsets`` per call."""
    x = model.center
    room = S.bound() - 1 - S.row_cost(x)            # cost change needed: <= room
    here = S.cost[np.arange(S.n), x]
    free = [q for q in subsets(S.n, S.cfg.lns_slots, S.rng)
            if q not in tried and here[list(q)].sum() > 0]
    free.sort(key=lambda q: -here[list(q)].sum())          # stable: seeded order in ties
    for q in free[:S.cfg.lns_subsets]:
        if S.left() <= 0:
            return False
        tried.add(q)
        q = list(q)
        grids = np.meshgrid(*[np.flatnonzero(model.avail[i]) for i in q], indexing="ij")
        combo = np.stack([g.ravel() for g in grids], axis=1)
        dc = S.cost[q, combo].sum(axis=1) - here[q].sum()
        combo = combo[dc <= room]
        if not len(combo):
            continue
        pred = model.changes_max(np.broadcast_to(np.array(q), combo.shape), combo)
        ok = pred <= S.tol * 1.5
        rows = np.repeat(x[None], int(ok.sum()), axis=0)
        rows[:, q] = combo[ok]
        if screen_ranked(S, rows, pred[ok], model, S.cfg.lns_rows,
                         f"large neighbourhood {tuple(q)}"):
            return True
    return False


def kick(S: State, model: LinearModel) -> np.ndarray:
    """The center with ``kick_slots`` random slots (seeded) moved to the candidate of at
    most two more states per link with the smallest predicted error."""
    x = model.center.copy()
    room = 2 * np.where(S.cost > 0, S.cost, 1 << 30).min(axis=1)   # 2 x links
    for i in S.rng.choice(S.n, size=min(S.cfg.kick_slots, S.n), replace=False):
        c = np.flatnonzero(model.avail[i] & (S.cost[i] <= S.cost[i, x[i]] + room[i]))
        c = c[c != x[i]]
        if len(c):
            pred = model.changes_max(np.full((len(c), 1), i), c[:, None])
            x[i] = c[int(np.argmin(pred))]
    return x


def subsets(n: int, k: int, rng) -> list[tuple[int, ...]]:
    """All ``k``-subsets of ``range(n)`` in a seeded random order (k clipped to n).

    Examples
    --------
    >>> sorted(subsets(4, 3, np.random.default_rng(0)))
    [(0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)]
    """
    subs = list(itertools.combinations(range(n), min(k, n)))
    return [subs[i] for i in rng.permutation(len(subs))]
