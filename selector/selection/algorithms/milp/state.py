"""The state of one run of the upper-bound search (:mod:`.search`) and its settings.

:class:`State` holds what a run knows -- the problem's candidate and cost tables, the exact
scorer (:class:`~.exact.Exact`) and its verdicts, the incumbent and its history
(:class:`Bound`), the witness frequencies learned from failed proposals, the pools of failed
proposals, model rows and no-good cuts, and the clock -- with the bookkeeping every step shares
(:meth:`State.verify` makes a verified set the incumbent).  The steps are functions of a
``State``: the loop (:mod:`.search`), the MILP step (:mod:`.solve`), the exact neighbourhoods
(:mod:`.descent`); the linear model around a center is :class:`~.linear.LinearModel`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .exact import Exact, Verdict, parts_of

__all__ = ["State", "MilpSettings", "Bound"]


#: The wall clock of the time limit (a module attribute so that studies can swap it).
_clock = time.perf_counter


@dataclass(frozen=True)
class Bound:
    """One improvement of the upper bound: at ``elapsed_s``, a verified set of ``cost`` states
    with true max error ``max_error``, found by ``how``."""

    elapsed_s: float
    cost: int
    max_error: float
    how: str


@dataclass(frozen=True)
class MilpSettings:
    """Tuning of the upper-bound search (:mod:`.search`; the defaults are what the benchmarks
    measured best).

    Attributes
    ----------
    margin : float
        The model's tolerance is ``tol (1 - margin)``.
    n_coarse : int
        Points of the coarse witness subgrid (plus the center's peaks and learned failures).
    merge : float
        MILP columns: a candidate is left out when a kept one of no larger cost changes every
        witness value by less than ``merge * tol``.
    gap : float
        Relative MIP gap of HiGHS (a proposal need not be the model's optimum).
    milp_time : float
        Time cap of one MILP solve (s).
    milp_share : float
        Also cap one MILP solve at this share of the search's time limit: with many slots
        HiGHS finds good solutions of the model long before it proves the gap, and a
        solution verified early (the MILP's incumbent at its cap) moves the center sooner.
    max_fail : int
        Model failures (proposals failing where the model had the frequency) at one center
        before it is given up.
    max_repairs : int
        Repair rounds (re-centered on failed proposals) per stuck incumbent.
    repair_k : int
        Trust region of a repair round (slots changed).
    pair_rows, lns_rows : int
        Rows screened exactly per pair descent / per freed subset.
    lns_slots, lns_subsets : int
        Slots freed by a large-neighbourhood step; subsets tried per stuck incumbent.
    max_kicks, kick_slots : int
        Kicks per stuck incumbent (0: stop when stuck); slots a kick changes.
    lp_rows : bool
        Seed the MILP's lazy rows with those the LP relaxation over every witness row holds
        at their bound.
    presolve : bool
        HiGHS presolve of the MILPs.
    probe : int
        Witness frequencies on which near-duplicate candidates (the ``merge`` rule) are found
        before the others are scored for one candidate of each group (0: score all).
    budget_shares : int
        Error-budget starts tried beside the uniform sets (:func:`.search.budget_rows`; 0:
        uniform starts only).
    offer_per_cost, offer_tol : int, float
        The first descent offers on every slot, of each cost, the ``offer_per_cost``
        candidates with the smallest error alone among those within ``offer_tol`` tol alone
        (:meth:`State.offer`: a fraction of the candidates, so the linear model costs a
        fraction); when it is stuck, the descent goes on with every candidate (0: every
        candidate from the start).
    start_k : int
        First trust region (slots changed); it doubles with each step that improves.  A
        small one first: the linear model is blind to the interactions of changed slots, and
        wide proposals from a good start fail the exact check more often than they improve.
    """

    margin: float = 0.0
    n_coarse: int = 60
    merge: float = 0.02
    gap: float = 0.1
    milp_time: float = 20.0
    milp_share: float = 0.1
    max_fail: int = 5
    max_repairs: int = 8
    repair_k: int = 4
    pair_rows: int = 4000
    lns_rows: int = 4000
    lns_slots: int = 3
    lns_subsets: int = 40
    max_kicks: int = 4
    kick_slots: int = 3
    lp_rows: bool = True
    probe: int = 16
    presolve: bool = True
    budget_shares: int = 12
    start_k: int = 3
    offer_per_cost: int = 2
    offer_tol: float = 1.5


class State:
    """What one run of the upper-bound search knows (module docstring).

    Parameters
    ----------
    problem
        Has ``slot_candidates``, ``costs``, ``tolerance``, ``evaluator`` (see
        :func:`.exact.parts_of`), optionally ``accept(row) -> bool`` (called on exactly
        verified sets only); :class:`selector.selection.Problem` qualifies.
    time_limit : float
        Wall-time limit of the run (s), from now.
    seed : int
        Seeds the random choices (large-neighbourhood order in ties, kicks).
    progress : callable, optional
        Called with each new :class:`Bound`.
    cfg : MilpSettings, optional
        Tuning (defaults: :class:`MilpSettings`).

    Attributes
    ----------
    best : tuple or None
        The incumbent ``(row, per-channel refined errors, where (Hz), cost)``.
    history : list of Bound
        The upper bound over time, first the start.
    milps : int
        MILPs solved.
    """

    def __init__(self, problem, time_limit: float, seed: int = 0, progress=None,
                 cfg: MilpSettings | None = None):
        cfg = MilpSettings() if cfg is None else cfg
        self.t0 = _clock()
        self.deadline = self.t0 + float(time_limit)
        #: time cap of one MILP solve
        self.solve_cap = min(cfg.milp_time, cfg.milp_share * float(time_limit))
        self.P = problem
        self.parts = parts_of(problem)
        self.tol = float(problem.tolerance)
        self.metric = self.parts[0].evaluator.metric
        self.rng = np.random.default_rng(seed)
        self.progress = progress
        self.cfg = cfg
        cands = problem.slot_candidates
        n, cmax = len(cands), max(len(c) for c in cands)
        self.valid = np.zeros((n, cmax), bool)
        self.cost = np.zeros((n, cmax), int)
        for i, (c, k) in enumerate(zip(cands, problem.costs)):
            self.valid[i, :len(c)] = True
            self.cost[i, :len(c)] = np.asarray(k, int)
        self.cost[~self.valid] = 1 << 30
        self.n = n
        self._alone = self._pruned_offer = None
        self.pruned = bool(cfg.offer_per_cost)           # the pruned offer first (offer())
        self.accept = getattr(problem, "accept", None)
        self.exact = Exact(self.parts, self.tol)
        self.verdicts: dict[tuple, Verdict] = {}
        self.learned = [set() for _ in self.parts]       # grid indices where proposals failed
        self.best = None                                  # (row, per, at, cost)
        self.history: list[Bound] = []
        self.milps = 0
        self.pool: dict[tuple, float] = {}               # failed proposals: grid max
        self.cut_pool: dict[tuple, tuple] = {}           # every model row used so far
        self.nogoods: list[np.ndarray] = []               # proposals the model cannot see fail

    # -- bookkeeping --
    def left(self) -> float:
        return self.deadline - _clock()

    def row_cost(self, row) -> int:
        return int(self.cost[np.arange(self.n), np.asarray(row)].sum())

    def bound(self) -> float:
        return np.inf if self.best is None else self.best[3]

    def verify(self, row, how: str) -> Verdict:
        """Exact verdict on one row: full grid, then refined maxima, then ``accept``; a
        feasible row cheaper than the incumbent (or as cheap, with a smaller error) becomes
        the incumbent, recorded as found by ``how``."""
        key = tuple(int(v) for v in row)
        if key in self.verdicts:
            return self.verdicts[key]
        curves = self.exact.grid(row)
        gmax, fails = self.exact.failures(curves)
        if gmax > self.tol:
            v = Verdict(False, gmax, fails)
        else:
            per, at = self.exact.refine(row)
            ok = bool(per.max() <= self.tol)
            if ok and self.accept is not None:
                ok = bool(self.accept(np.asarray(row, int)))
            v = Verdict(ok, gmax, fails, per, at)
        self.verdicts[key] = v
        c = self.row_cost(row)
        if v.ok and (self.best is None or c < self.best[3] or (
                c == self.best[3] and v.per.max() < self.best[1].max())):
            self.best = (np.array(row, int), v.per, v.at, c)
            self.history.append(Bound(_clock() - self.t0, c, float(v.per.max()), how))
            if self.progress is not None:
                self.progress(self.history[-1])
        return v

    def alone_errors(self) -> np.ndarray:
        """Error of each slot's candidates alone, the other delays exact (worst over parts,
        scaled; inf for padding), (n_slots, cmax): computed once."""
        if self._alone is None:
            E = np.zeros(self.valid.shape)
            for p in self.parts:
                e = p.evaluator.slot_errors() * p.scale
                E[p.cols, :e.shape[1]] = np.maximum(E[p.cols, :e.shape[1]], e)
            E[~self.valid] = np.inf
            self._alone = E
        return self._alone

    def offer(self) -> np.ndarray:
        """Candidates the linear model and the MILP consider, (n_slots, cmax) bool: on every
        slot, of each cost the ``offer_per_cost`` with the smallest error alone among those
        within ``offer_tol`` tol alone (a heuristic: errors of several delays may cancel; the
        upper-bound search proves nothing anyway); every valid one once the descent on that
        offer is stuck (:func:`.search.run`), or when ``offer_per_cost`` is 0."""
        if not self.pruned:
            return self.valid
        if self._pruned_offer is None:
            E = self.alone_errors()
            ok = E <= self.cfg.offer_tol * self.tol
            # per slot by (cost, error alone), the ones within offer_tol first in each cost
            order = np.lexsort((np.where(ok, E, np.inf), self.cost))
            cost = np.take_along_axis(self.cost, order, axis=1)
            pos = np.broadcast_to(np.arange(cost.shape[1]), cost.shape)
            first = np.ones(cost.shape, bool)
            first[:, 1:] = cost[:, 1:] != cost[:, :-1]
            rank = pos - np.maximum.accumulate(np.where(first, pos, 0), axis=1)  # within a cost
            out = np.zeros(self.valid.shape, bool)
            np.put_along_axis(out, order, np.take_along_axis(ok, order, axis=1)
                              & (rank < self.cfg.offer_per_cost), axis=1)
            self._pruned_offer = out
        return self._pruned_offer
