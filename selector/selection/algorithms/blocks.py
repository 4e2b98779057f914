"""The blocks of the exact scans: **the** kernel that scores one block of a level's rows, the
merge of a level's blocks, and the refinement that picks a level's winner.

One concept: a level as the ordered merge of independent blocks.  Used by the level scan
(:mod:`.level_scan`: rows of the enumeration) and the tree scan (:mod:`.tree_scan`: also
subtrees), inline or on workers (:mod:`.parallel`).

Blocks
------
A level is enumerated in a fixed order and cut into *blocks* (consecutive rows, joined to at
least ``_CHUNK``); each block is scored by the one kernel :func:`_score_block`, inline or on a
worker (:mod:`.parallel`), and the level is the merge of its blocks *in their order*, whoever
scored them and whenever they finished.  Why the answer is the same, bit for bit, with 1, 2 or
N workers:

* a block's grid-feasible rows do not depend on the screening (a row is discarded only when
  some grid value exceeds the tolerance; each row's values are computed row by row, whatever
  the batch), so the level's feasible rows, in the level's order, are the serial scan's;
* the winner is the feasible row with the smallest refined error that the second criterion
  accepts, ties going to the first in the level's order (:func:`_first_accepted`); a block
  finished early may bound the blocks made after it by the refined error of a row it found
  *and that was accepted*: a row above that bound cannot win, and every row that could (its
  grid max is at most its refined error, at most the bound) is kept, so the winner is the same;
* the level's best row when it has no winner (its Pareto point) is the smallest grid max,
  first in the level's order on ties, found by one branch and bound over the rows the blocks
  held (:func:`_level_best`); it is marked proven only when no row left out could be better.

The screening's witness frequencies (where rows failed) only change the speed; they travel
with the blocks so that every worker screens on what all have learned.  A level is proven when
every one of its blocks was scored; a block lost with its worker is scored again elsewhere.
"""

from __future__ import annotations

import dataclasses
import heapq
import time
from dataclasses import dataclass
from typing import Sequence

import numpy as np

#: Combinations handled per numpy block.
_CHUNK = 16384

#: Witness frequencies kept for screening.
_N_WITNESS = 12


# --- one block, one level ----------------------------------------------------------------------
@dataclass
class _Scored:
    row: np.ndarray
    grid_max: float          # max over the full grid (lower bound of the true max)
    exact: bool = True       # for a level's best: it is the smallest grid max of the level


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


#: Rows a level holds to look for its best among the rows it discarded (the Pareto point);
#: beyond it the smallest bounds are kept and the point is marked not proven.
_BEST_CAP = 200_000

#: Rows scored on the full grid between two looks at the deadline (``--exhaustive``: a block
#: of 16,384 rows took 20 s on the 13-delay engine, 1,024 rows 5 s, past a 5 s limit).
_FULL_PIECE = 256


@dataclass(frozen=True, eq=False)
class _Block:
    """What one block (or several, merged) of a level gave.

    ``ok_rows``/``ok_max``: the grid-feasible rows, in block order, with their grid maxima;
    ``top_row``/``top_max``/``top_pos``: of the rows scored on the full grid, the one with the
    smallest grid max (first in block order on ties); ``held``/``held_lb``/``held_pos``: the
    rows the screening discarded whose lower bound is at most the level's best known when the
    block was made (the level's best is looked for among them, :func:`_level_best`);
    ``trim``: a lower bound of the grid max of every discarded row not held (a block holds
    the :data:`_HELD` of the smallest bounds, tightened on the cheap witnesses);
    ``pending``: the rows a block scored inline holds before that tightening, ``(rows, lb,
    positions, stages)`` per block, looked at only when the level's best is looked for, and
    mostly untightened (:func:`_level_best`: a level with a winner never needs them);
    ``hits``: the screen's record of where rows failed, after the block (passed on to the
    blocks made later, so that every worker screens on the witnesses all have learned);
    ``n`` rows scored, ``nodes`` tree nodes bounded, ``stop`` ``"time"``: cut short (proves
    nothing).  Positions count the rows of the level before the block (after :meth:`merge`).
    """

    ok_rows: np.ndarray
    ok_max: np.ndarray
    top_row: np.ndarray | None = None
    top_max: float = np.inf
    top_pos: int = 0
    held: np.ndarray | None = None
    held_lb: np.ndarray | None = None
    held_pos: np.ndarray | None = None
    n: int = 0
    hits: np.ndarray | None = None
    trim: float = np.inf
    nodes: int = 0
    stop: str = "none"
    pending: tuple = ()

    @staticmethod
    def empty(width: int, **kw) -> "_Block":
        return _Block(np.zeros((0, width), int), np.zeros(0), **kw)

    @staticmethod
    def merge(blocks: "Sequence[_Block]", width: int) -> "_Block":
        """The blocks as one, in their order (positions offset by the rows before)."""
        top, off = (None, np.inf, 0), 0
        held, held_lb, held_pos, trim, pending = [], [], [], np.inf, []
        for b in blocks:
            if b.top_row is not None and (top[0] is None or
                                          (b.top_max, b.top_pos + off) < (top[1], top[2])):
                top = (b.top_row, b.top_max, b.top_pos + off)
            if b.held is not None and len(b.held):
                held.append(b.held)
                held_lb.append(b.held_lb)
                held_pos.append(b.held_pos + off)
            pending += [(r, lb, pos + off, stages) for r, lb, pos, stages in b.pending]
            off += b.n
            trim = min(trim, b.trim)
        ok = [b.ok_rows for b in blocks if len(b.ok_rows)]
        return _Block(np.concatenate(ok) if ok else np.zeros((0, width), int),
                      np.concatenate([b.ok_max for b in blocks if len(b.ok_rows)])
                      if ok else np.zeros(0), *top,
                      np.concatenate(held) if held else np.zeros((0, width), int),
                      np.concatenate(held_lb) if held else np.zeros(0),
                      np.concatenate(held_pos) if held else np.zeros(0, int), n=off,
                      nodes=sum(b.nodes for b in blocks),
                      stop=next((b.stop for b in blocks if b.stop != "none"), "none"),
                      trim=trim, pending=tuple(pending))


def _score_block(ev, rows: np.ndarray, tol: float, screen: "_Screen | None", deadline=None,
                 bound: float = np.inf, best_bound: float = np.inf, lazy: bool = False) -> _Block:
    """Score one block of a level's rows: **the** kernel of both exact scans.

    A row is discarded only on proof: some grid value above ``min(tol, bound)`` (``bound``:
    the refined error of an accepted row of the level already found, so nothing above it can
    win), on the frequency subsets of ``screen`` in turn, which learns where rows fail (its
    witnesses are the worker's own: they change the speed, never the answer; None: every row
    on the full grid, the exhaustive scan).  Survivors are scored on the full grid; those within are the block's
    grid-feasible rows.  Discarded rows whose bound is at most ``best_bound`` (the level's
    smallest grid max known) are held for the level's best (:class:`_Block`); ``lazy``: their
    tightening is left ``pending`` (the same numbers, computed only if the level has no winner).
    ``deadline`` (wall-clock, ``time.time()``): a block cut short says ``stop="time"``.
    """
    width, n = rows.shape[1], len(rows)
    cut = min(tol, bound)
    if deadline is not None and time.time() > deadline:
        return _Block.empty(width, stop="time")

    def full(pos):
        m, per, arg = ev.max_errors(rows[pos])
        bad = m > tol
        if screen is not None and bad.any():
            screen.record(arg[bad, per[bad].argmax(axis=1)])
        return m

    def result(pos, m, held=None):
        ok = m <= cut
        j = int(np.argmin(m)) if len(m) else -1           # first in block order on ties
        top = (rows[pos[j]], float(m[j]), int(pos[j])) if j >= 0 else (None, np.inf, 0)
        hp, hl, trim = (np.zeros(0, int), np.zeros(0), np.inf) if held is None else held
        return _Block(rows[pos[ok]], m[ok], *top, _compact(rows[hp]), hl, hp, n, trim=trim)

    if screen is None:              # every row on the full grid: the deadline per piece
        parts = []
        for a in range(0, n, _FULL_PIECE):
            if deadline is not None and time.time() > deadline:
                return _Block.empty(width, stop="time")
            parts.append(full(np.arange(a, min(n, a + _FULL_PIECE))))
        return result(np.arange(n), np.concatenate(parts) if parts else np.zeros(0))
    lb = np.zeros(n)
    alive = np.arange(n)
    for idx in screen.stages():
        if not len(alive):
            break
        m, per, arg = ev.screen_max_errors(rows[alive], idx)
        lb[alive] = m
        dead = m > cut
        if dead.any():
            screen.record(idx[arg[dead, per[dead].argmax(axis=1)]])
        alive = alive[~dead]
    m = full(alive) if len(alive) else np.zeros(0)
    gone = np.ones(n, bool)
    gone[alive] = False
    keep = np.flatnonzero(gone & (lb <= min(best_bound, m.min() if len(m) else np.inf)))
    if lazy and len(keep):
        return dataclasses.replace(result(alive, m), pending=(
            (_compact(rows[keep]), lb[keep], keep, screen.stages()[1:3]),))
    return result(alive, m, _smallest(ev, rows, keep, lb[keep], screen.stages()[1:3]))


#: Discarded rows a block holds for the level's best (those of the smallest bounds).
_HELD = 2048


def _smallest(ev, rows, pos, lb, stages, k: int | None = None):
    """The ``k`` (default :data:`_HELD`) rows of ``pos`` with the smallest bounds ``lb`` (first
    in block order on ties), those bounds first tightened on the cheap frequency subsets
    ``stages`` (the ``k`` smallest each time): ``(pos, lb, trim)``, ``trim`` the smallest bound
    of the rows left out (a lower bound of their grid maxima; inf when none is)."""
    k = _HELD if k is None else k
    for idx in stages:
        if not len(pos):
            break
        order = np.lexsort((pos, lb))
        pos, lb = pos[order], lb[order].copy()
        lb[:k] = np.maximum(lb[:k], ev.screen_max_errors(rows[pos[:k]], idx)[0])
    order = np.lexsort((pos, lb))
    pos, lb = pos[order], lb[order]
    trim = float(lb[k]) if len(pos) > k else np.inf
    return pos[:k], lb[:k], trim


def _tightened(ev, merged: _Block) -> _Block:
    """``merged`` with the held rows of its ``pending`` blocks tightened as those blocks would
    have (:func:`_smallest`, on their own rows and stages: the same numbers)."""
    if not merged.pending:
        return merged
    parts = [_Block.empty(0, held=merged.held, held_lb=merged.held_lb, held_pos=merged.held_pos,
                          n=0, trim=merged.trim)]
    for rows, lb, pos, stages in merged.pending:
        i, lb, trim = _smallest(ev, rows, np.arange(len(rows)), lb, stages)
        parts.append(_Block.empty(0, held=rows[i], held_lb=lb, held_pos=pos[i], trim=trim))
    out = _Block.merge(parts, merged.ok_rows.shape[1])          # (positions are the level's)
    return dataclasses.replace(merged, held=out.held, held_lb=out.held_lb,
                               held_pos=out.held_pos, trim=out.trim, pending=())


def _level_best(ev, merged: _Block, stages, deadline=None) -> _Scored:
    """A level's row with the smallest grid max (first in the level's order on ties), for
    the Pareto front of a level without a winner: the best of the rows scored on the full
    grid, then branch and bound over the held rows (tightening their bounds stage by stage in
    increasing order, dropping those above the best so far).  ``exact`` False when a row not
    held (by its block, or beyond :data:`_BEST_CAP`) could be better, or the ``deadline``
    passed.

    The rows of ``pending`` blocks go in untightened, all of them.  That gives the same answer
    as after :func:`_tightened` when the best found lies below the ``_HELD + 1``-th smallest
    untightened bound of every block it kept whole: tightening only raises bounds, so that
    block's trim lies above the best too, and the rows it would have held include every row
    as good.  A block for which that fails is tightened (held as before) and the search runs
    again, until none fails.  A level without a winner is mostly rows far above its best,
    dropped before any is looked at again: cheaper than tightening ``2 x _HELD`` rows of every
    block (13 delays at 20 %, level 6: 1.3 million rows, 406 of them below the best).
    """
    pending = merged.pending
    held = [] if merged.held is None else [(merged.held, merged.held_lb, merged.held_pos)]
    if pending and sum(len(p[1]) for p in held) + \
            sum(min(len(lb), _HELD) for _, lb, _, _ in pending) <= _BEST_CAP:
        parts = {i: (r, lb, pos) for i, (r, lb, pos, _) in enumerate(pending)}
        whole = {i: float(np.partition(lb, _HELD)[_HELD])       # blocks kept whole: their
                 for i, (_, lb, _, _) in enumerate(pending) if len(lb) > _HELD}   # bound
        trims = [merged.trim]
        while True:
            top = _first_top(ev, merged, held + list(parts.values()))
            kept = [(r[k], lb[k], pos[k]) for r, lb, pos in held + list(parts.values())
                    for k in [np.flatnonzero(lb <= top[1])]]         # none above is better
            rows, lb, pos = (np.concatenate([p[i] for p in kept]) for i in range(3))
            (row, err, _), done = _branch_and_bound(ev, top, rows, lb, pos, stages, deadline)
            over = [i for i, bound in whole.items() if err >= bound]
            if not done or not over:
                return _Scored(row, err, done and err < min(trims))
            for i in over:                     # held as :func:`_tightened` holds them
                r, lb, pos, st = pending[i]
                k, lbk, trim = _smallest(ev, r, np.arange(len(r)), lb, st)
                parts[i] = (r[k], lbk, pos[k])
                trims.append(trim)
                del whole[i]
    merged = _tightened(ev, merged)
    rows, lb, pos = merged.held, merged.held_lb, merged.held_pos
    trimmed = np.inf                     # the smallest bound of a row not kept
    if rows is not None and len(rows) > _BEST_CAP:
        k = np.lexsort((pos, lb))
        trimmed = float(lb[k[_BEST_CAP]])
        rows, lb, pos = rows[k[:_BEST_CAP]], lb[k[:_BEST_CAP]], pos[k[:_BEST_CAP]]
    top = _first_top(ev, merged, [] if rows is None else [(rows, lb, pos)])
    (row, err, _), done = _branch_and_bound(ev, top, rows, lb, pos, stages, deadline)
    return _Scored(row, err, done and err < min(trimmed, merged.trim))


def _first_top(ev, merged: _Block, parts):
    """``(row, grid max, position)`` to start a level's branch and bound from: the blocks'
    best on the full grid, else the row of ``parts`` (``(rows, lb, pos)`` each) of the
    smallest bound (first in the level's order), scored (an upper bound of the level's best)."""
    if merged.top_row is not None or not any(len(p[1]) for p in parts):
        return merged.top_row, merged.top_max, merged.top_pos
    lb = min(float(p[1].min()) for p in parts if len(p[1]))
    row, pos = min(((p[0][j], int(p[2][j])) for p in parts
                    for j in np.flatnonzero(p[1] == lb)[:1]), key=lambda t: t[1])
    return row, float(ev.max_errors(row[None])[0][0]), pos


#: Rows of the smallest bounds scored on the full grid before each stage of a level's branch
#: and bound (a low best so far prunes the stage): one per full grid's worth of the stage's
#: work, at most this.
_FIRST = 8


def _branch_and_bound(ev, top, rows, lb, pos, stages, deadline):
    """The smallest grid max, first in the level's order on ties, of ``top`` (``(row, grid
    max, position)``) and the rows ``rows`` (bounds ``lb``, level positions ``pos``), their
    bounds tightened on ``stages[1:]`` in turn, in increasing order, each stage's best row
    scored first: ``((row, grid max, position), done)``, ``done`` False when the ``deadline``
    passed first."""
    top_row, top, top_pos = top
    if rows is None or not len(rows):
        return (top_row, top, top_pos), True
    lb = np.array(lb, float)
    for idx in tuple(stages[1:]) + (None,):
        keep = lb <= top
        rows, lb, pos = rows[keep], lb[keep], pos[keep]
        order = np.lexsort((pos, lb))
        rows, lb, pos = rows[order], lb[order], pos[order]
        first = 0 if idx is None else min(_FIRST, len(rows) * len(idx) // len(ev.f_hz))
        if first:                              # the best first: a low top prunes the stage
            m = ev.max_errors(rows[:first])[0]
            j = int(np.lexsort((pos[:first], m))[0])
            if (m[j], pos[j]) < (top, top_pos):
                top_row, top, top_pos = rows[j], float(m[j]), int(pos[j])
        step = 32 if idx is None else 512
        for a in range(0, len(rows), step):
            if lb[a] > top:
                break
            if deadline is not None and time.perf_counter() > deadline:
                return (top_row, top, top_pos), False
            sl = slice(a, min(len(rows), a + step))
            m = ev.max_errors(rows[sl])[0] if idx is None else \
                ev.screen_max_errors(rows[sl], idx)[0]
            lb[sl] = np.maximum(lb[sl], m)
            if idx is None:                    # the piece's smallest (error, position) first
                j = int(np.lexsort((pos[sl], m))[0])
                if (m[j], pos[sl][j]) < (top, top_pos):
                    top_row, top, top_pos = rows[sl][j], float(m[j]), int(pos[sl][j])
    return (top_row, top, top_pos), True


class _RowsState:
    """What a worker needs to score the blocks of a level scan: the evaluator, the
    tolerance, whether the scan is exhaustive; its screen is its own (made on first use,
    never sent)."""

    def __init__(self, ev, tol: float, exhaustive: bool = False):
        self.ev, self.tol, self.exhaustive = ev, float(tol), bool(exhaustive)
        self._screen = None
        self.lazy = True           # inline: held rows tightened only when needed (_tightened)

    def __getstate__(self):
        # a worker tightens its blocks' held rows itself: that work is spread over the workers
        return {**self.__dict__, "_screen": None, "lazy": False}

    def prepare(self) -> None:
        """Compute once, before the state is sent, what every worker would compute itself:
        the delays-dropped reference of the screening."""
        if hasattr(self.ev, "_dropped_reference"):
            self.ev._dropped_reference()

    @property
    def screen(self) -> "_Screen | None":
        if self.exhaustive:
            return None
        if self._screen is None:
            self._screen = _Screen(len(self.ev.f_hz))
        return self._screen

    def learned(self, hits) -> "_Screen | None":
        """The screen, with the witnesses learned so far (``hits``, None: its own)."""
        screen = self.screen
        if screen is not None and hits is not None and hits is not screen.hits:
            screen.hits = np.array(hits, float)
        return screen

    def block(self, payload, bound: float, best_bound: float, hits, deadline):
        """One block: ``payload`` is its rows."""
        screen = self.learned(hits)
        out = _score_block(self.ev, np.asarray(payload, int), self.tol, screen, deadline,
                           bound=bound, best_bound=best_bound, lazy=self.lazy)
        return out if screen is None else dataclasses.replace(out, hits=screen.hits.copy())


def _wall(deadline):
    """A ``perf_counter`` deadline as wall-clock time (workers compare ``time.time()``)."""
    return None if deadline is None else time.time() + (deadline - time.perf_counter())


def _run_level(pool, ev, payloads, tol: float, accept, deadline, rows_left, bar, *,
               width: int, rows: int, exhaustive: bool = False, cache=None, abandon=None,
               screen: "_Screen | None" = None):
    """Score every block of a level on ``pool`` (a :class:`~.parallel.BlockPool`).

    ``payloads`` yields ``(n_rows, payload)`` in the level's order (``n_rows`` None where it
    is not known before, a subtree); ``rows``: the level's rows (or an estimate), which says
    whether the workers start; ``screen``: the driver's, whose witnesses go with every block
    and learn from every block done (speed only, never the answer).  Returns ``(feasible, merged,
    stop)``: the grid-feasible rows as :class:`_Scored` in the level's order, the blocks
    merged (:class:`_Block`), and why the level was cut short (``"time"``, ``"budget"``,
    ``"ceiling"``: ``abandon()`` said the level is no longer wanted; ``"none"``: every block
    scored).  A block's accepted row (refined, asked ``accept``) bounds the blocks made after
    it; the smallest grid max of the blocks done bounds the rows held for the level's best
    (module docstring)."""
    state = {"bound": np.inf, "best": np.inf, "stop": "none", "sent": 0}
    wall = _wall(deadline)

    def made():
        for n_rows, payload in payloads:
            if abandon is not None and abandon():
                state["stop"] = "ceiling"
                return
            if deadline is not None and time.perf_counter() > deadline:
                state["stop"] = "time"
                return
            if rows_left is not None and n_rows is not None and \
                    state["sent"] + n_rows > rows_left:
                state["stop"] = "budget"
                return
            state["sent"] += n_rows or 0
            yield payload, state["bound"], state["best"], \
                None if screen is None else screen.hits.copy(), wall

    done: dict[int, _Block] = {}
    for i, blk in pool.stream(made(), rows):
        done[i] = blk
        if bar is not None:
            bar.update(blk.n)
        if blk.stop != "none":
            state["stop"] = blk.stop
            break
        if abandon is not None and abandon():
            state["stop"] = "ceiling"
            break
        state["best"] = min(state["best"], blk.top_max)
        if screen is not None and blk.hits is not None:
            screen.hits = blk.hits
        if not exhaustive and len(blk.ok_rows):
            found, ok = _first_accepted(ev, [_Scored(r, v) for r, v in
                                             zip(blk.ok_rows, blk.ok_max)], tol, accept,
                                        deadline, cache)
            if not ok:
                state["stop"] = "time"
                break
            if found is not None:
                state["bound"] = min(state["bound"], float(found[1].max()))
    merged = _Block.merge([done[i] for i in sorted(done)], width)
    stop = state["stop"]
    if stop == "none" and rows_left is not None and merged.n > rows_left:
        stop = "budget"
    feasible = [_Scored(r, float(v)) for r, v in zip(merged.ok_rows, merged.ok_max)]
    return feasible, merged, stop


def _refined(ev, row, cache):
    """``ev.refine(row)``, once per row when a ``cache`` (a dict) is given."""
    if cache is None:
        return ev.refine(row)
    key = np.asarray(row).tobytes()
    if key not in cache:
        cache[key] = ev.refine(row)
    return cache[key]


def _by_true_error(ev, scored: Sequence[_Scored], cache=None):
    """Yield ``(row, per_channel, at_hz)`` in increasing refined max error (ties: in the order
    of ``scored``).

    Lazy branch and bound: the grid max is a lower bound of the refined one, so a row is
    refined only when its grid max is at most the smallest refined value not yet yielded.
    """
    heap = [(s.grid_max, k) for k, s in enumerate(scored)]
    heapq.heapify(heap)
    done: list = []                                   # (refined max, k, per, at)
    while heap or done:
        if heap and (not done or heap[0][0] <= done[0][0]):
            _, k = heapq.heappop(heap)
            per, at = _refined(ev, scored[k].row, cache)
            heapq.heappush(done, (float(per.max()), k, per, at))
            continue
        v, k, per, at = heapq.heappop(done)
        yield scored[k].row, per, at


def _first_accepted(ev, feasible, tol: float, accept, deadline, cache=None):
    """The grid-feasible row of a level with the smallest refined error that is within the
    tolerance and that ``accept`` takes (ties: the first in the level's order):
    ``(row, per, at)`` or None, and whether the level was decided (False: the ``deadline``
    passed while the criteria were being asked).  ``cache`` (a dict) keeps the refinements
    and the verdicts of ``accept`` between calls on the same level."""
    verdicts = None if cache is None else cache.setdefault("accept", {})
    for row, per, at in _by_true_error(ev, feasible, cache):
        if per.max() > tol:
            break                              # refined values increase: none left feasible
        if deadline is not None and time.perf_counter() > deadline:
            return None, False
        if verdicts is None:
            taken = accept(row)
        else:
            key = np.asarray(row).tobytes()
            if key not in verdicts:
                verdicts[key] = bool(accept(row))
            taken = verdicts[key]
        if taken:
            return (row, per, at), True
    return None, True


def _coalesced(blocks, chunk: int = _CHUNK):
    """``(n_rows, rows)`` of consecutive blocks joined until each has ``chunk`` rows or more
    (the enumeration yields many small ones; a task must outweigh its dispatch)."""
    buf, n = [], 0
    for rows in blocks:
        buf.append(rows)
        n += len(rows)
        if n >= chunk:
            yield n, _compact(np.concatenate(buf))
            buf, n = [], 0
    if buf:
        yield n, _compact(np.concatenate(buf))


def _compact(rows: np.ndarray) -> np.ndarray:
    """Rows of candidate indices in the smallest integer type (what a block task carries)."""
    top = int(rows.max()) if rows.size else 0
    return rows.astype(np.int8 if top < 128 else np.int16 if top < 32768 else np.int32)
