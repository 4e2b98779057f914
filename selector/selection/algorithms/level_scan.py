"""The exact search: combinations enumerated level by level in increasing added states.

Why the answer is minimal
-------------------------
Combinations are enumerated *level by level* in increasing total cost (the cost of a
combination is exactly its added states, so the order sum is a valid -- and tight -- lower
bound), every combination of a level is scored, and the search stops after the first level
with a feasible one.  Inside a level, a combination is discarded only on proof: its error at
some grid frequency already exceeds the tolerance (a value of the curve is a lower bound of its
maximum), so screening on a few "witness" frequencies first and the full grid afterwards loses
nothing.  Survivors' maxima are refined (:meth:`LowRankEvaluator.refine`) before they are
declared feasible; among a level's feasible combinations the one with the smallest refined
error that the problem's second criterion accepts wins.

What is *not* used to eliminate candidates: per-delay dominance of link-factor errors
``|F(jωτ) - e^{-jωτ}|``.  The engine error is not monotone in them -- the errors of two links
enter ``W`` with complex weights and can cancel, and the modulus metric ignores phase -- so a
candidate with a larger factor error can give a smaller engine error.  Identical functions
(``P1,1 = T1,1 = Pi1,1 = R1(P1,1)`` ...) are merged by the approximant library, which is safe.
``exhaustive=True`` scores every combination on the full grid, without screening or early stop;
it must (and does, see the tests) agree.

Every level the scan completes is proven infeasible (or holds the answer); a level cut short by
the time limit proves nothing.  The same scan serves one engine and the robust problem over
many variants (its evaluator is the worst case over the variants' evaluators).

The blocks of a level, wherever they are scored, and why the answer does not depend on where:
:mod:`.blocks`.
"""

from __future__ import annotations

import time
from typing import NamedTuple, Sequence

import numpy as np

from ...errors import ClusterError, InputError
from ...progress import as_progress
from ..result import ParetoPoint
from .base import Limits, Outcome, level_range, stop_warning
from .blocks import (_CHUNK, _coalesced, _first_accepted, _level_best, _RowsState,
                     _run_level)
from .parallel import SERIAL, BlockPool, Workers

__all__ = ["LevelScan"]


# --- enumeration by cost ------------------------------------------------------------------------
class _Levels:
    """Combinations grouped by exact total cost, enumerated in blocks (no Python loop per row)."""

    def __init__(self, costs: Sequence[np.ndarray]):
        self.costs = [np.asarray(c, int) for c in costs]
        n = len(self.costs)
        # group candidates of each slot by cost: {cost: candidate indices}
        self.groups = [{int(v): np.flatnonzero(c == v) for v in np.unique(c)} for c in self.costs]
        # count[i][r]: combinations of slots i.. with total cost r (Python ints: no overflow)
        self.count: list[dict[int, int]] = [dict() for _ in range(n + 1)]
        self.count[n] = {0: 1}
        for i in range(n - 1, -1, -1):
            acc: dict[int, int] = {}
            for v, idx in self.groups[i].items():
                for r, k in self.count[i + 1].items():
                    acc[v + r] = acc.get(v + r, 0) + len(idx) * k
            self.count[i] = acc
        self._memo: dict[tuple[int, int], np.ndarray] = {}

    @property
    def levels(self) -> list[int]:
        return sorted(self.count[0])

    def size(self, total: int) -> int:
        return self.count[0].get(total, 0)

    def total(self) -> int:
        return sum(self.count[0].values())

    def _all(self, i: int, total: int) -> np.ndarray:
        n = len(self.costs)
        if i == n:
            return np.zeros((1, 0), int)
        key = (i, total)
        if key in self._memo:
            return self._memo[key]
        parts = []
        for v, idx in self.groups[i].items():
            r = total - v
            if self.count[i + 1].get(r, 0):
                sub = self._all(i + 1, r)
                parts.append(np.column_stack([np.repeat(idx, len(sub)),
                                              np.tile(sub, (len(idx), 1))]))
        out = np.concatenate(parts) if parts else np.zeros((0, n - i), int)
        if out.size < 1 << 18:
            self._memo[key] = out
        return out

    def blocks(self, total: int, i: int = 0, chunk: int = _CHUNK):
        """Yield arrays of candidate-index rows (slots i..) with exact cost ``total``."""
        k = self.count[i].get(total, 0)
        if not k:
            return
        if k <= chunk or i == len(self.costs) - 1:
            yield self._all(i, total)
            return
        for v, idx in self.groups[i].items():
            r = total - v
            if self.count[i + 1].get(r, 0):
                for c in idx:
                    for sub in self.blocks(r, i + 1, chunk):
                        yield np.column_stack([np.full(len(sub), c), sub])


def _scan_outcome(scan, problem, winner, best_found, levels, searched_up_to, stopped_by: str,
                  pareto, evaluated: int, warnings) -> Outcome:
    """The :class:`Outcome` of an exact scan (level or tree, ``scan`` with ``start`` and
    ``excluded_by``): the winner (every level below it scanned or excluded: minimal), else the
    best set found with the levels proven, else nothing.  ``levels`` are the levels there
    are; ``searched_up_to`` None when every level was decided."""
    if winner is not None:
        row, per, at = winner
        lower = problem.cost(row)
    elif best_found is not None:
        row, per, at = best_found[1:]
        lower = max(levels) + 1 if searched_up_to is None else searched_up_to + 1
    elif searched_up_to is None:
        # every level from ``start`` on was decided without a row scored (all excluded, or no
        # level left): no combination is feasible; show the cheapest one, scored
        row = np.zeros(len(problem.costs), int)
        per, at = problem.evaluator.refine(row)
        lower = max(levels) + 1 if len(levels) else 0
    else:
        row, per, at = None, np.zeros(0), np.zeros(0)
        lower = max(searched_up_to + 1, 0)
    reason = _reason(scan.start, lower, searched_up_to is None and winner is None,
                     scan.excluded_by)
    return Outcome(row=row, per_channel=per, at_hz=at, feasible=winner is not None,
                   lower_bound=int(lower), lower_bound_reason=reason, pareto=tuple(pareto),
                   evaluated=evaluated, searched_up_to=searched_up_to,
                   stopped_by=stopped_by, warnings=tuple(warnings))


def _reason(start: int, lower: int, all_levels: bool, excluded_by: str | None = None) -> str:
    """How a level scan proved its lower bound.  The levels below ``start`` were proven by
    ``excluded_by`` (e.g. the variants' own searches), or else by an earlier exact scan."""
    if all_levels:
        return "every level exhausted"
    if lower <= 0:
        return "nothing cheaper exists"
    if excluded_by is None or start <= 0:
        return f"{level_range(0, lower - 1)} exhausted"
    if lower - 1 < start:
        return f"levels below {lower} excluded by {excluded_by}"
    return f"{level_range(start, lower - 1)} exhausted; levels below {start} excluded by {excluded_by}"


class LevelScan:
    """The exact level-by-level search (module docstring).

    Parameters
    ----------
    exhaustive : bool
        Score every combination on the full grid (no screening, no early stop) and give the
        whole Pareto front.  Same answer, slower.
    start : int
        Levels below it are known to be infeasible (e.g. from the variants' own searches in a
        robust selection) and are skipped.
    stop_at : int, optional
        Scan no level above it (e.g. the cost of a set already known to be feasible).
    excluded_by : str, optional
        What proved the levels below ``start`` (said in the result; default: an earlier scan).
    workers : Workers, optional
        Where the blocks of a level are scored (:mod:`.parallel`; default inline).  The answer
        is the same, bit for bit, wherever they are.

    Examples
    --------
    >>> from selector.selection import select
    >>> from selector.selection.algorithms import LevelScan
    >>> sel = select(engine, spec, LevelScan(exhaustive=True))   # the gas generator, 5 %
    >>> sel.added_states, sel.proven, sel.names
    (6, True, {'tau22': 'Pi2,2', 'tau22r': 'P2,2'})
    """

    name = "levels"

    def __init__(self, exhaustive: bool = False, start: int = 0, stop_at: int | None = None,
                 excluded_by: str | None = None, workers: Workers = SERIAL):
        self.exhaustive, self.start = bool(exhaustive), int(start)
        self.stop_at, self.excluded_by = stop_at, excluded_by
        self.workers = workers

    def run(self, problem, limits: Limits = Limits(), *, progress: bool = False) -> Outcome:
        ev, tol = problem.evaluator, problem.tolerance
        lv = _Levels(problem.costs)
        budget = limits.budget
        if self.exhaustive and budget is not None and lv.total() > budget:
            raise InputError(f"an exhaustive search would score {lv.total()} combinations, more "
                             f"than the budget of {budget}; lower the maximum order or narrow "
                             "the candidate families")
        deadline = None if limits.time_limit is None else time.perf_counter() + limits.time_limit
        bar = as_progress(progress).task("search", unit="combinations", limit=limits.time_limit,
                                       of=limits.run_limit)
        winner = None                    # (row, per, at)
        points: list[_Point] = []        # the levels decided, in order
        evaluated, searched_up_to, stopped_by, lost = 0, self.start - 1, "none", ""
        state = _RowsState(ev, tol, self.exhaustive)
        pool = BlockPool(self.workers, state)
        width = len(problem.costs)
        try:
            with pool:
                for level in lv.levels:
                    if level < self.start:
                        continue
                    if self.stop_at is not None and level > self.stop_at:
                        break
                    left = None if budget is None else budget - evaluated
                    bar.stage(f"level {level}", lv.size(level))     # the level's combinations
                    blocks = _coalesced(lv.blocks(level))
                    cache: dict = {}
                    try:
                        feasible, merged, cut = _run_level(
                            pool, ev, blocks, tol, problem.accept, deadline, left, bar,
                            width=width, rows=lv.size(level), exhaustive=self.exhaustive,
                            cache=cache, screen=state.screen)
                    except ClusterError as exc:        # the levels done stay proven
                        stopped_by, lost = "workers", str(exc)
                        break
                    evaluated += merged.n
                    if cut != "none":
                        stopped_by = cut
                        break
                    point, done = self._level(problem, level, feasible, merged,
                                              state.screen, cache, deadline, winner)
                    if not done:
                        stopped_by = "time"
                        break
                    if point is not None:
                        points.append(point)
                        if point.winner:
                            winner = (point.row, *point.refined)
                    searched_up_to = level
                    if winner is not None and not self.exhaustive:
                        break
                else:
                    searched_up_to = None              # every level was decided
        finally:
            bar.close()
        warnings = [stop_warning(stopped_by, limits, searched_up_to, lost=lost)] \
            if stopped_by != "none" else []
        pareto, best_found = _front(problem, points)
        return _scan_outcome(self, problem, winner, best_found, lv.levels, searched_up_to,
                             stopped_by, pareto, evaluated, warnings)

    @staticmethod
    def _level(problem, level, feasible, merged, screen, cache, deadline, winner):
        """A scored level's :class:`_Point` (its first winner when ``winner`` is None and it
        has one, else its best row; None when it has neither) and whether the level was
        decided (False: the deadline passed while the criteria were asked)."""
        ev = problem.evaluator
        if winner is None:
            found, done = _first_accepted(ev, feasible, problem.tolerance, problem.accept,
                                          deadline, cache)
            if not done:                       # the criteria ran out of time
                return None, False
            if found is not None:
                return _Point(level, found[0], True, found[1:], True), True
        best = _level_best(ev, merged, None if screen is None else screen.stages(), deadline)
        if best.row is None:
            return None, True
        # refined already when the criteria asked about it, else later (:func:`_front`)
        return _Point(level, best.row, best.exact, cache.get(np.asarray(best.row).tobytes()),
                      False), True


class _Point(NamedTuple):
    """A decided level's row for the Pareto front: its first winner, or its best row."""

    level: int
    row: np.ndarray
    exact: bool                  # proven the level's best (a winner: True)
    refined: tuple | None        # (per channel, at_hz); None: not refined yet
    winner: bool


def _front(problem, points):
    """The Pareto front and the best set found (``(refined max, row, per, at)`` or None) of
    the levels' points in level order, the rows not refined yet refined together
    (:meth:`~selector.selection.evaluate.LowRankEvaluator.refine_many`: the same numbers as
    one by one)."""
    todo = [k for k, p in enumerate(points) if p.refined is None]
    for k, got in zip(todo, problem.evaluator.refine_many([points[k].row for k in todo])):
        points[k] = points[k]._replace(refined=got)
    pareto, best_found = [], None
    for p in points:
        err = float(p.refined[0].max())
        if not pareto or err < pareto[-1].max_error:
            pareto.append(ParetoPoint(p.level, err, problem.labels(p.row), proven=p.exact))
        if best_found is None or err < best_found[0]:
            best_found = (err, p.row, *p.refined)
    return pareto, best_found
