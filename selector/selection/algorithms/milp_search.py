"""Cheap approximant sets for many delays: sequential MILP on a linearized error, verified exactly.

The level scan proves minimality but scores every combination of every level below the
answer, out of reach beyond ~10 delays.  :func:`milp_search` is an *upper-bound* search: the
cheapest set it finds within a wall-time limit, every set it returns or records verified
EXACTLY (:mod:`.milp_exact`: the evaluator on its full grid, then the refined maximum of the
continuous curve, then the problem's ``accept``).  It proves nothing about minimality (a
heuristic); the lower bound is the exact scans'.

The parts, one module each: exact scoring (:mod:`.milp_exact`), the linear model of the error
around a center (:mod:`.milp_linear`), the MILP step (:mod:`.milp_solve`), the exact
neighbourhoods (:mod:`.milp_descent`); this module holds the settings, the state of a run and
the loop.

The loop
--------
1. Start: the cheapest feasible set among the *uniform* sets (one family, numerator and
   denominator order on every slot) and the *error-budget* sets (on every delay the cheapest
   candidate whose error alone, the other delays exact, is within a share of the tolerance:
   :meth:`_Search.budget_rows`), else the one closest to feasible (the MILP then looks for
   any set).
2. Around the center, the linear model at the witness frequencies (a coarse subgrid, the
   center's error peaks, every frequency where an earlier proposal failed); propose (the MILP
   step) within a trust region of ``K`` changed slots (first ``start_k``), verify exactly.
   The first descent offers a few candidates per slot and cost (the most accurate alone);
   when it is stuck, the descent goes on with all of them.
   Feasible: the new incumbent and center, ``K`` doubled (at least 3).  Failing at frequencies the model did not have: add them, re-solve.
   Failing where the model had them (the interactions): no-good cut, ``K`` halved.  Nothing
   cheaper within a small ``K``: once more with every slot free.
3. Stuck: *repair* rounds centered on the cheaper failed proposals closest to feasible (the
   model around one is exact for its own single changes), then the exact neighbourhoods of
   :mod:`.milp_descent` (pair descent, large neighbourhoods, kicks).
4. Stop when none of them improves (``stopped_by="none"``) or at the time limit (``"time"``).

Deterministic for a given ``seed`` as long as the time limit does not cut a step (HiGHS is
deterministic; the random choices come from ``numpy.random.default_rng(seed)``).  A robust
problem (several variants, :func:`.milp_exact.parts_of`) has the union of the parts' rows in
the model and the worst over parts in the exact verdict.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .milp_descent import Descent
from ..evaluate import local_maxima
from .milp_exact import Exact, Verdict, parts_of, peaks_above
from .milp_linear import LinearModel
from .milp_solve import Proposals

__all__ = ["milp_search", "MilpSettings", "MilpOutcome", "Bound"]

#: The wall clock of the time limit (a module attribute so that studies can swap it).
_clock = time.perf_counter


# --- results -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Bound:
    """One improvement of the upper bound: at ``elapsed_s``, a verified set of ``cost`` states
    with true max error ``max_error``, found by ``how``."""

    elapsed_s: float
    cost: int
    max_error: float
    how: str


@dataclass(frozen=True)
class MilpOutcome:
    """Result of :func:`milp_search`.

    Attributes
    ----------
    row : ndarray of int or None
        Candidate indices of the best verified set (None: no feasible set found).
    per_channel, at_hz : ndarray or None
        Its refined max errors per channel (scaled, concatenated over parts) and where (Hz).
    cost : int or None
        Its added states.
    max_error : float
        ``per_channel.max()`` (inf without a set).
    evaluated : int
        Combinations scored by the evaluator (single changes, proposals, screened rows).
    milps : int
        MILPs solved.
    elapsed_s : float
    history : tuple of Bound
        The upper bound over time, first the start.
    stopped_by : str
        ``"none"`` (no strategy improved any more) or ``"time"``.
    """

    row: np.ndarray | None
    per_channel: np.ndarray | None
    at_hz: np.ndarray | None
    cost: int | None
    max_error: float
    evaluated: int
    milps: int
    elapsed_s: float
    history: tuple[Bound, ...] = field(default=())
    stopped_by: str = "none"

    @property
    def feasible(self) -> bool:
        return self.row is not None


@dataclass(frozen=True)
class MilpSettings:
    """Tuning of :func:`milp_search` (the defaults are what the benchmarks measured best).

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
        Error-budget starts tried beside the uniform sets (:meth:`_Search.budget_rows`; 0:
        uniform starts only).
    offer_per_cost, offer_tol : int, float
        The first descent offers on every slot, of each cost, the ``offer_per_cost``
        candidates with the smallest error alone among those within ``offer_tol`` tol alone
        (:meth:`_Search.offer`: a fraction of the candidates, so the linear model costs a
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


class _Search(Proposals, Descent):
    """State of one :func:`milp_search` run (incumbent, history, counters, caches)."""

    def __init__(self, problem, time_limit: float, seed: int, progress, cfg: "MilpSettings"):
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

    # -- witness frequencies --
    def witness(self, row) -> list[np.ndarray]:
        """A coarse subgrid, the local maxima of the row's error curves and learned failures."""
        curves = self.exact.grid(row)
        self.exact.evaluated -= 1
        out = []
        for k, (p, e) in enumerate(zip(self.parts, curves)):
            nf = len(p.evaluator.f_hz)
            coarse = np.unique(np.linspace(0, nf - 1, min(nf, self.cfg.n_coarse)).astype(int))
            peaks = [j for c in range(e.shape[1]) for j in local_maxima(
                np.where(np.isfinite(e[:, c]), e[:, c], 1e300), -np.inf, 4).tolist()]
            out.append(np.unique(np.concatenate([coarse, peaks,
                                                 np.array(sorted(self.learned[k]), int)])))
        return out

    # -- the MILP --
    def milp_round(self, center, K: int):
        """Propose and verify around ``center`` until an improvement, a stall or exhaustion.

        Trust region: at most ``K`` slots changed; a proposal that fails where the model
        already had the frequency (the model's error, i.e. the interactions of the changed
        slots) halves it, down to one slot (exact on the witness grid).  Returns
        ``(status, K)``: ``"improved"`` (with the step's size), ``"stalled"`` (``max_fail``
        model failures), ``"exhausted"`` (nothing cheaper in the model within ``K``) or
        ``"time"``.
        """
        model = LinearModel(self, center, self.witness(center))
        tol_eff = self.tol * (1.0 - self.cfg.margin)
        # rows that bound earlier proposals (their frequencies are witnesses: learned), and
        # the center's own peaks near the tolerance
        cuts = {key: q for key, q in self.cut_pool.items()}
        for k in range(len(self.parts)):
            e0 = np.abs(model.base[k]) / model.den[k]
            for jj, ch in peaks_above(e0, 0.3 * tol_eff, 3):
                self._add_cut(cuts, k, int(model.fidx[k][jj]), int(ch), model.base[k][jj, ch])
        fails = 0
        while True:
            if self.left() <= 0:
                return "time", K
            got = self.propose(model, cuts, self.bound() - 1, K, self.nogoods)
            if got is None:
                return ("time" if self.left() <= 0 else "exhausted"), K
            row, _ = got
            changed = int(np.count_nonzero(row != model.center))
            v = self.verify(row, f"milp (K={K})")
            if v.ok:
                return "improved", changed
            self.pool[tuple(int(i) for i in row)] = v.grid_max
            for k, idx in v.failures:
                self.learned[k].update(int(i) for i in idx)
                model.add(k, idx)
            # does the model (now with the failing frequencies) see the failure?
            if model.predicted_max(row)[0] > tol_eff * (1 + 1e-7):
                continue                    # yes: the lazy rows will exclude it
            self.nogoods.append(row)
            K = max(1, min(K, changed) // 2)
            fails += 1
            if fails >= self.cfg.max_fail:
                return "stalled", K

    # -- start --
    def uniform_rows(self) -> np.ndarray:
        """One row per candidate kind (family, numerator and denominator order) offered on
        every slot, in the first slot's order."""
        def key(a):
            fam = getattr(a, "family", None)
            return (fam, getattr(a, "m", None), a.order) if fam is not None else a.name

        first = [{} for _ in range(self.n)]
        for i, cands in enumerate(self.P.slot_candidates):
            for c, a in enumerate(cands):
                first[i].setdefault(key(a), c)
        common = [k for k in first[0] if all(k in f for f in first)]
        return np.array([[f[k] for f in first] for k in common], int).reshape(-1, self.n)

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
        offer is stuck (:meth:`run`), or when ``offer_per_cost`` is 0."""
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

    def budget_rows(self) -> np.ndarray:
        """Error-budget sets: on every slot the cheapest candidate whose error alone (the
        other delays exact, :meth:`~selector.selection.evaluate.LowRankEvaluator.slot_errors`)
        is within ``s tol``, for shares ``s`` from ``1/n`` (errors that add up stay within
        the tolerance) to 1 (errors that never add up); ties go to the smaller error."""
        E = self.alone_errors()
        rows = []
        for share in np.geomspace(1.0 / self.n, 1.0, self.cfg.budget_shares):
            ok = E <= share * self.tol
            if not ok.any(axis=1).all():
                continue                    # some delay has no candidate that good alone
            key = np.where(ok, self.cost + 0.5 * E / (share * self.tol), np.inf)
            rows.append(np.argmin(key, axis=1))
        return np.unique(np.array(rows, int).reshape(-1, self.n), axis=0)

    def start_row(self, start=None):
        """The given start, else the cheapest feasible set (verified) among the uniform ones
        and the error-budget ones, else the one with the smallest grid error (an infeasible
        center)."""
        if start is not None:
            row = np.asarray(start, int)
            self.verify(row, "start (given)")
            return row
        uniform = self.uniform_rows()
        budget = self.budget_rows() if self.cfg.budget_shares else np.zeros((0, self.n), int)
        rows = np.concatenate([uniform, budget])
        how = ["start (uniform)"] * len(uniform) + ["start (error budget)"] * len(budget)
        # screened on a coarse subgrid first (most uniform sets fail there: cheap at 40 delays)
        coarse = [np.unique(np.linspace(0, len(p.evaluator.f_hz) - 1, 32).astype(int))
                  for p in self.parts]
        m = self.exact.screen(rows, [coarse])
        costs = np.array([self.row_cost(r) for r in rows])
        for j in np.lexsort((m, costs)):
            if m[j] <= self.tol and self.verify(rows[j], how[j]).ok:
                return rows[j]
        if np.isfinite(m).any():
            return rows[int(np.argmin(m))]
        return rows[int(np.argmin(self.exact.max_errors(rows)))]

    # -- exact neighbourhoods --
    def run(self, start=None) -> str:
        """The loop of the module docstring; returns ``stopped_by``."""
        center = self.start_row(start)
        K, seen = min(self.n, self.cfg.start_k), {tuple(center)}
        while self.left() > 0:
            # descend: MILP rounds from the incumbent, the trust region adapting
            status, k = self.milp_round(center, K)
            if status == "improved":
                center, K = self.best[0], min(self.n, max(3, 2 * k))
                seen.add(tuple(center))
                continue
            if status == "time":
                break
            if K < self.n:
                # nothing within a small trust region: once more with all slots free (the
                # no-goods of the failed proposals stay)
                status, k = self.milp_round(center, self.n)
                if status == "improved":
                    center, K = self.best[0], min(self.n, max(3, 2 * k))
                    continue
            if self.pruned:
                # stuck on the pruned offer: the same descent with every candidate
                self.pruned = False
                center = center if self.best is None else self.best[0]
                K = min(self.n, self.cfg.start_k)
                continue
            if self.best is None and not self.pool:
                return "time" if self.left() <= 0 else "none"
            if self.escape(seen):
                center, K = self.best[0], self.n
                continue
            return "time" if self.left() <= 0 else "none"
        return "time"

    def escape(self, seen: set) -> bool:
        """Everything that may improve on a stuck incumbent, cheapest first: repair rounds
        around failed proposals, exact pair descent, large neighbourhoods, kicks.  True when
        the incumbent improved."""
        U = self.bound()
        # 1. re-center on the cheaper failed proposals closest to feasible: the model around
        #    one is exact for its own single changes (a repair step)
        for _ in range(self.cfg.max_repairs):
            pool = sorted((g, r) for r, g in self.pool.items()
                          if r not in seen and self.row_cost(r) < U)
            if not pool or self.left() <= 0:
                break
            seen.add(pool[0][1])
            if self.milp_round(np.array(pool[0][1]), min(self.n, self.cfg.repair_k))[0] == "improved":
                return True
        if self.best is None:
            return False
        # 2. exact neighbourhoods of the incumbent
        model = LinearModel(self, self.best[0], self.witness(self.best[0]))
        if self.pairs(model) or self.lns(model, set()):
            return True
        # 3. kicks (iterated local search): a few random slots made more accurate, then the
        #    MILP from there for a set cheaper than the incumbent
        for _ in range(self.cfg.max_kicks):
            if self.left() <= 0:
                return False
            center = self.kick(model)
            seen.add(tuple(center))
            if self.milp_round(center, self.n)[0] == "improved":
                return True
        return False

def milp_search(problem, *, time_limit: float = 60.0, start=None, seed: int = 0,
                progress: Callable[[Bound], None] | None = None,
                settings: MilpSettings | None = None) -> MilpOutcome:
    """Cheapest exactly verified approximant set found within ``time_limit`` seconds.

    Parameters
    ----------
    problem
        Has ``slot_candidates``, ``costs``, ``tolerance``, ``evaluator`` (see
        :func:`.milp_exact.parts_of`), optionally ``accept(row) -> bool`` (called on exactly
        verified sets only); :class:`selector.selection.Problem` qualifies.
    time_limit : float
        Wall-time limit (s).
    start : array_like of int, optional
        A start row (default: the cheapest feasible uniform set).
    seed : int
        Seeds the random choices (large-neighbourhood order in ties, kicks).
    progress : callable, optional
        Called with each new :class:`Bound`.
    settings : MilpSettings, optional
        Tuning of the search (defaults: :class:`MilpSettings`).

    Returns
    -------
    MilpOutcome

    Examples
    --------
    >>> from selector.model import load_engine
    >>> from selector.selection import Problem
    >>> from selector.spec import ScoringSpec
    >>> eng = load_engine("engines/gas_generator.yaml")
    >>> P = Problem(eng, ScoringSpec.for_engine(eng, tolerance=0.05))
    >>> out = milp_search(P, time_limit=5)
    >>> out.cost, out.max_error <= 0.05
    (6, True)
    """
    S = _Search(problem, time_limit, seed, progress, settings or MilpSettings())
    stopped = S.run(start)
    elapsed = _clock() - S.t0
    if S.best is None:
        return MilpOutcome(None, None, None, None, np.inf, S.exact.evaluated, S.milps, elapsed,
                           tuple(S.history), stopped)
    row, per, at, cost = S.best
    return MilpOutcome(row, per, at, cost, float(per.max()), S.exact.evaluated, S.milps,
                       elapsed, tuple(S.history), stopped)
