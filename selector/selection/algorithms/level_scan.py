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
"""

from __future__ import annotations

import heapq
import time
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ...errors import InputError
from ...progress import as_progress
from ..result import ParetoPoint
from .base import Limits, Outcome, stop_warning

__all__ = ["LevelScan"]

#: Combinations handled per numpy block.
_CHUNK = 16384

#: Witness frequencies kept for screening.
_N_WITNESS = 12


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


# --- one level -----------------------------------------------------------------------------------
@dataclass
class _Scored:
    row: np.ndarray
    grid_max: float          # max over the full grid (lower bound of the true max)
    exact: bool = True       # for a level's best: it is the smallest grid max of the level

#: Rows a level keeps to look for its best among the rows it discarded (the Pareto point);
#: beyond it the smallest bounds are kept and the point is marked not proven.
_BEST_CAP = 200_000


class _Screen:
    """Witness frequencies: grid points where recent combinations failed (screening first)."""

    def __init__(self, nf: int):
        self.hits = np.zeros(nf)
        self.hits[np.linspace(0, nf - 1, 6).astype(int)] = 0.5
        self.sub = np.unique(np.concatenate([np.arange(0, nf, 6), [nf - 1]]))

    def witness(self, k: int = _N_WITNESS) -> np.ndarray:
        return np.sort(np.argsort(self.hits)[::-1][:k])

    def stages(self):
        """Frequency subsets to screen on, cheapest first."""
        return (self.witness(1), self.witness(3), self.witness(), self.sub)

    def record(self, idx: np.ndarray):
        np.add.at(self.hits, idx, 1.0)
        self.hits *= 0.999


#: Rows scored on the full grid between two looks at the deadline (``--exhaustive``: a block
#: of 16,384 rows took 20 s on the 13-delay engine, 1,024 rows 5 s, past a 5 s limit).
_FULL_PIECE = 256


def _score_level(ev, blocks, tol: float, screen: _Screen | None, bar, deadline=None,
                 rows_left=None):
    """Score every combination of a level.

    Returns ``(feasible, best, n, stop)``: grid-feasible combinations (grid max <= tol),
    the combination with the smallest grid max, the number scored, and why the level was cut
    short (``"time"``: the wall-clock ``deadline`` passed; ``"budget"``: the next block would
    score more than ``rows_left``; ``"none"``: complete).  A level cut short proves nothing.  Screening discards a row
    only when some grid value exceeds ``tol``; the level's best is then found among the
    discarded rows by branch and bound on the same lower bounds (for the Pareto front).
    """
    feasible: list[_Scored] = []
    best = _Scored(None, np.inf)
    pending_rows, pending_lb = [], []
    n, held, exact = 0, 0, True

    def full(rows):
        nonlocal best
        m, per, arg = ev.max_errors(rows)
        ok = m <= tol
        if screen is not None and (~ok).any():
            screen.record(arg[~ok, per[~ok].argmax(axis=1)])
        for r, v in zip(rows[ok], m[ok]):
            feasible.append(_Scored(r, float(v)))
        j = int(np.argmin(m))
        if m[j] < best.grid_max:
            best = _Scored(rows[j], float(m[j]))
        return m

    for rows in blocks:
        if deadline is not None and time.perf_counter() > deadline:
            return feasible, best, n, "time"
        if rows_left is not None and n + len(rows) > rows_left:
            return feasible, best, n, "budget"
        if screen is None:              # every row on the full grid: the deadline per piece
            for a in range(0, len(rows), _FULL_PIECE):
                if deadline is not None and time.perf_counter() > deadline:
                    return feasible, best, n, "time"
                piece = rows[a:a + _FULL_PIECE]
                full(piece)
                n += len(piece)
                if bar is not None:
                    bar.update(len(piece))
            continue
        n += len(rows)
        if bar is not None:
            bar.update(len(rows))
        lb = np.zeros(len(rows))
        alive = np.arange(len(rows))
        for idx in screen.stages():
            if not len(alive):
                break
            m, per, arg = ev.screen_max_errors(rows[alive], idx)
            lb[alive] = m
            dead = m > tol
            if dead.any():
                screen.record(idx[arg[dead, per[dead].argmax(axis=1)]])
            alive = alive[~dead]
        if len(alive):
            full(rows[alive])
        dead = np.ones(len(rows), bool)
        dead[alive] = False
        keep = dead & (lb < best.grid_max)
        if keep.any():
            pending_rows.append(rows[keep])
            pending_lb.append(lb[keep])
            held += int(keep.sum())
            if held > 2 * _BEST_CAP:               # keep the smallest bounds only (memory)
                pending_rows, pending_lb = _smallest(pending_rows, pending_lb, _BEST_CAP)
                held, exact = _BEST_CAP, False
    if not pending_rows:
        return feasible, best, n, "none"
    # The level's best among the discarded rows: tighten lower bounds stage by stage, in
    # increasing bound order, dropping rows whose bound reaches the best full maximum so far.
    # (The proof of the level is complete here: the time limit only shortens this search.)
    rows, lb = _smallest(pending_rows, pending_lb, _BEST_CAP)
    rows, lb = rows[0], lb[0]
    exact &= held <= _BEST_CAP
    if not np.isfinite(best.grid_max):
        full(rows[:1])
        rows, lb = rows[1:], lb[1:]
    for idx in screen.stages()[1:] + (None,):
        keep = lb < best.grid_max
        rows, lb = rows[keep], lb[keep]
        order = np.argsort(lb)
        rows, lb = rows[order], lb[order]
        step = 32 if idx is None else 512
        for a in range(0, len(rows), step):
            if lb[a] >= best.grid_max:
                break
            if deadline is not None and time.perf_counter() > deadline:
                best.exact = False
                return feasible, best, n, "none"
            sl = slice(a, min(len(rows), a + step))
            m = full(rows[sl]) if idx is None else ev.screen_max_errors(rows[sl], idx)[0]
            lb[sl] = np.maximum(lb[sl], m)
    best.exact = exact
    return feasible, best, n, "none"


def _smallest(rows_list, lb_list, cap: int):
    """The ``cap`` rows with the smallest bounds, sorted, as one-element lists."""
    rows, lb = np.concatenate(rows_list), np.concatenate(lb_list)
    if len(lb) > cap:
        keep = np.argpartition(lb, cap - 1)[:cap]
        rows, lb = rows[keep], lb[keep]
    order = np.argsort(lb, kind="stable")
    return [rows[order]], [lb[order]]



def _by_true_error(ev, scored: Sequence[_Scored]):
    """Yield ``(row, per_channel, at_hz)`` in increasing refined max error.

    Lazy branch and bound: the grid max is a lower bound of the refined one, so a row is
    refined only when its grid max is below the smallest refined value not yet yielded.
    """
    heap = [(s.grid_max, k) for k, s in enumerate(scored)]
    heapq.heapify(heap)
    done: list = []                                   # (refined max, k, per, at)
    while heap or done:
        if heap and (not done or heap[0][0] < done[0][0]):
            _, k = heapq.heappop(heap)
            per, at = ev.refine(scored[k].row)
            heapq.heappush(done, (float(per.max()), k, per, at))
            continue
        v, k, per, at = heapq.heappop(done)
        yield scored[k].row, per, at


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
        return f"levels 0-{lower - 1} exhausted"
    if lower - 1 < start:
        return f"levels below {lower} excluded by {excluded_by}"
    return f"levels {start}-{lower - 1} exhausted; levels below {start} excluded by {excluded_by}"


def _first_accepted(ev, feasible, tol: float, accept, deadline):
    """The grid-feasible row of a level with the smallest refined error that is within the
    tolerance and that ``accept`` takes: ``(row, per, at)`` or None, and whether the level
    was decided (False: the ``deadline`` passed while the criteria were being asked)."""
    for row, per, at in _by_true_error(ev, feasible):
        if per.max() > tol:
            break                              # refined values increase: none left feasible
        if deadline is not None and time.perf_counter() > deadline:
            return None, False
        if accept(row):
            return (row, per, at), True
    return None, True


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
                 excluded_by: str | None = None):
        self.exhaustive, self.start = bool(exhaustive), int(start)
        self.stop_at, self.excluded_by = stop_at, excluded_by

    def run(self, problem, limits: Limits = Limits(), *, progress: bool = False) -> Outcome:
        ev, tol = problem.evaluator, problem.tolerance
        lv = _Levels(problem.costs)
        budget = limits.budget
        if self.exhaustive and budget is not None and lv.total() > budget:
            raise InputError(f"an exhaustive search would score {lv.total()} combinations, more "
                             f"than the budget of {budget}; lower the maximum order or narrow "
                             "the candidate families")
        deadline = None if limits.time_limit is None else time.perf_counter() + limits.time_limit
        screen = None if self.exhaustive else _Screen(len(ev.f_hz))
        bar = as_progress(progress).task("search", unit="combinations", limit=limits.time_limit,
                                       of=limits.run_limit)
        winner = None                    # (row, per, at)
        pareto: list[ParetoPoint] = []
        best_found = None                # (refined max, row, per, at)
        evaluated, searched_up_to, stopped_by = 0, self.start - 1, "none"
        try:
            for level in lv.levels:
                if level < self.start:
                    continue
                if self.stop_at is not None and level > self.stop_at:
                    break
                left = None if budget is None else budget - evaluated
                bar.stage(f"level {level}", lv.size(level))     # the level's combinations
                feasible, best, n, cut = _score_level(ev, lv.blocks(level), tol, screen, bar,
                                                      deadline, left)
                evaluated += n
                if cut != "none":
                    stopped_by = cut
                    break
                rep = None
                if winner is None:
                    winner, done = _first_accepted(ev, feasible, tol, problem.accept, deadline)
                    if not done:                       # the criteria ran out of time
                        stopped_by = "time"
                        break
                    rep = winner
                searched_up_to = level
                if rep is None and best.row is not None:
                    per, at = ev.refine(best.row)
                    rep = (best.row, per, at)
                if rep is not None:
                    err = float(rep[1].max())
                    if not pareto or err < pareto[-1].max_error:
                        pareto.append(ParetoPoint(level, err, problem.labels(rep[0]),
                                                  proven=rep is winner or best.exact))
                    if best_found is None or err < best_found[0]:
                        best_found = (err, *rep)
                if winner is not None and not self.exhaustive:
                    break
            else:
                searched_up_to = None              # every level was decided
        finally:
            bar.close()
        warnings = [stop_warning(stopped_by, limits, searched_up_to)] \
            if stopped_by != "none" else []
        return _scan_outcome(self, problem, winner, best_found, lv.levels, searched_up_to,
                             stopped_by, pareto, evaluated, warnings)
