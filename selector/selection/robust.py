"""The robust selection: one approximant set that meets the tolerance on every engine variant.

One concept: the robust problem (the variants' frame, their worst case, their relatedness).

Why the robust answer is minimal
--------------------------------
The variants must be *related* -- variants of one model: the same variables, inputs, equations,
delay names, delay links and channels (:func:`structure_difference`); engines that merely share
delay names are refused (:func:`check_related`), never merged.  Delays are matched by name
across variants (per-link choices by ``delay[variable]``); one robust combination picks one
candidate per name.  Its cost is ``sum_d order_d x max_v links_v(d)`` --
the added states of every variant when the variants share their structure, an upper bound of
each variant's added states otherwise.  A combination's error is the max over variants of its
error there, every variant scored by its own evaluator (:class:`WorstCase`), so the
:class:`RobustProblem` has the protocol of a single engine's
:class:`~selector.selection.problem.Problem` and the same algorithms search it.  Levels below
``max_v L_v`` -- ``L_v`` the cost of variant ``v``'s own optimum (or one past the last level its
search checked, when it stopped early) -- are skipped: any cheaper combination costs less than
``L_v`` in ``v`` too, and the variant's own search proved that none of those meets the
tolerance in ``v``.  Screening on witness frequencies stops at the first variant where a
combination fails (a partial maximum is a lower bound), variants ordered most demanding first.

Band-optimal candidates (``B`` families)
----------------------------------------
A variant's own ``Bm,n`` are fitted on its band ``2 pi fmax tau_v``, which differs between
variants when the delay varies.  The robust set is ONE set of functions of ``z = s tau`` (a name
per delay, valid in every variant, lockable), so its ``B`` candidates are fitted per delay on
the *shared* band ``max_v 2 pi fmax_v tau_v`` (times the ``B@`` fractions): that band covers
every variant's own, whereas a fit on a narrower band degrades fast beyond it.  (The other
choice -- a robust ``Bm,n`` meaning "refit on each variant's band" -- would give each variant a
different function under one name and no single model to ship.)  When a delay is the same in
every variant the shared band is its band and the robust candidates are the variants' own.
A variant's own bound (above) only holds if the robust candidates are among its own: for a
variant whose band rounds (:func:`~selector.approximants.band.round_band`, the band a fit is
made on) to another than the shared one for some delay it is not used (and its "no feasible
set" verdict does not end the search), so such levels are searched.

The frame and the search over a few variants
---------------------------------------------
All of the above -- union slots, their links (costs), the shared-band candidates, which
variants' own searches bound the search, the first level -- depends on the variants' slots and
settings only, not on their evaluators: :class:`RobustFrame` is computed once over ALL the
variants.  A :class:`RobustProblem` over some of them in that frame searches the same
combinations with fewer constraints (a relaxation): what it proves infeasible is infeasible on
all.  The one robust search, the active-set search of :mod:`.robust_active`, searches a few
variants so and verifies its answer on every one; with every variant active
(:func:`.robust_active.select_robust`) it is one search over all of them.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from ..approximants import approximant
from ..approximants.band import round_band
from ..errors import InputError
from .candidates import band_candidates, common_candidates
from .result import Selection

__all__ = ["WorstCase", "RobustFrame", "RobustProblem", "VariantCheck", "structure_difference",
           "check_related"]


class WorstCase:
    """The max over variants of their errors, with the evaluator protocol the algorithms use.

    Combination rows index the union of slot labels; ``cols[v]`` picks variant ``v``'s slots.
    Errors are scaled by ``tol / tol_v`` so that one tolerance applies (1 when all agree).

    Parallel scoring
    ----------------
    With ``pool`` (an object with ``n_jobs`` and ``map(fn, items) -> list``, e.g.
    :class:`selector.executor.JoblibPool` on threads) a block of rows is split into
    ``pool.n_jobs`` slices scored concurrently, each through every variant. A row's scores do
    not depend on the rows beside it (screening stops a row at the first variant that rejects
    it, the variant order fixed for the whole call), so the answer is the same as serially, bit
    for bit, and no work is repeated.
    """

    #: Blocks with fewer rows than this per slice are scored inline (thread hand-off costs more).
    MIN_ROWS = 64

    def __init__(self, evaluators, cols, scale, tol, pool=None):
        self.evs, self.cols, self.scale, self.tol = list(evaluators), list(cols), list(scale), tol
        self.pool = pool
        self.nch = [len(ev.channels) for ev in self.evs]
        self.off = np.concatenate([[0], np.cumsum(self.nch)])
        self.f_hz = max((ev.f_hz for ev in self.evs), key=len)
        # rows each variant screened out recently: the best killers go first
        self.kills = np.arange(len(self.evs), 0, -1, dtype=float) * 1e-9

    def screen_max_errors(self, rows, idx):
        """:meth:`max_errors` on a frequency subset, each variant screened its cheapest way."""
        return self.max_errors(rows, idx, screen=True)

    def _score(self, rows, idx, screen: bool, order):
        """Scores of a slice of rows over the variants in ``order``: ``(per, arg, kills)``
        (zeros where a row was not scored: it died at an earlier variant)."""
        nc = len(rows)
        per = np.zeros((nc, self.off[-1]))
        arg = np.zeros((nc, self.off[-1]), int)
        kills = np.zeros(len(self.evs))
        subset = not isinstance(idx, slice)
        alive = np.ones(nc, bool)
        for v in order:
            ev = self.evs[v]
            sel = np.flatnonzero(alive)
            if not len(sel):
                break
            iv = np.minimum(idx, len(ev.f_hz) - 1) if subset else idx
            fn = ev.screen_max_errors if screen and subset else ev.max_errors
            m, p, a = fn(rows[sel][:, self.cols[v]], iv)
            per[sel, self.off[v]:self.off[v + 1]] = p * self.scale[v]
            arg[sel, self.off[v]:self.off[v + 1]] = a
            if subset:                 # a partial max is already a lower bound: stop there
                ok = m * self.scale[v] <= self.tol
                kills[v] = np.count_nonzero(~ok)
                alive[sel] = ok
        return per, arg, kills

    def max_errors(self, rows, idx=slice(None), screen: bool = False):
        rows = np.atleast_2d(rows)
        subset = not isinstance(idx, slice)
        order = np.argsort(-self.kills, kind="stable") if subset else range(len(self.evs))
        k = 1 if self.pool is None else min(int(self.pool.n_jobs), len(rows) // self.MIN_ROWS)
        if k <= 1:
            per, arg, kills = self._score(rows, idx, screen, order)
        else:
            parts = self.pool.map(lambda r: self._score(r, idx, screen, order),
                                  np.array_split(rows, k))
            per = np.concatenate([p[0] for p in parts])
            arg = np.concatenate([p[1] for p in parts])
            kills = np.sum([p[2] for p in parts], axis=0)
        if subset:                     # the recent killers first in the next call
            self.kills = self.kills * 0.99 ** len(self.evs) + kills
        return per.max(axis=1), per, arg

    def refine(self, row):
        return self.refine_many(np.asarray(row, int)[None])[0]

    def refine_many(self, rows):
        """:meth:`refine` of several rows, each variant refining them together."""
        rows = np.asarray(rows, int)
        if not rows.size:
            return []
        rows = np.atleast_2d(rows)

        def one(v):
            return [(p * self.scale[v], a)
                    for p, a in self.evs[v].refine_many(rows[:, self.cols[v]])]

        done = [one(v) for v in range(len(self.evs))] if self.pool is None or len(self.evs) < 2 \
            else self.pool.map(one, range(len(self.evs)))
        return [(np.concatenate([d[k][0] for d in done]), np.concatenate([d[k][1] for d in done]))
                for k in range(len(rows))]

    def with_candidates(self, candidates) -> "WorstCase":
        """The same worst case with other candidate lists (union slots)."""
        return WorstCase([ev.with_candidates([candidates[i] for i in c])
                          for ev, c in zip(self.evs, self.cols)], self.cols, self.scale, self.tol,
                         pool=self.pool)


def structure_difference(a, b) -> str | None:
    """How engine ``b`` differs in structure from ``a``, or None when they are *related*.

    Two engines are related -- variants of one model, which a robust set can serve -- when they
    have the same variables, inputs and equations (names, in order), the same delay names and
    the same delay links (which variable each delay acts on) and the same channels; their numbers
    (coefficients, delay values) may differ.  Delays of unrelated engines that merely share a
    name are different physical delays: one approximant per name would mean nothing.

    Examples
    --------
    >>> structure_difference(engine, engine.with_delays(tau22=0.012)) is None
    True
    >>> from selector.model import load_engine
    >>> structure_difference(engine, load_engine("engines/staged_combustion.yaml"))
    ... # doctest: +ELLIPSIS
    'their variables differ (only in the first: G26; only in the second: G1o, ...)'
    """
    def listed(x) -> str:
        x = list(x)
        return ", ".join(map(str, x[:6])) + (f" ... ({len(x)} in all)" if len(x) > 6 else "")

    for what, get in (("variables", lambda e: tuple(e.variables)),
                      ("inputs", lambda e: tuple(e.inputs)),
                      ("equations", lambda e: tuple(e.equations)),
                      ("delays", lambda e: tuple(e.delays)),
                      ("delay links", lambda e: tuple(f"{l.delay}[{l.variable}]" for l in e.links)),
                      ("channels", lambda e: tuple(e.channels))):
        x, y = get(a), get(b)
        if x != y:
            only_a = [v for v in x if v not in y]
            only_b = [v for v in y if v not in x]
            detail = "; ".join(p for p in (
                f"only in the first: {listed(only_a)}" if only_a else "",
                f"only in the second: {listed(only_b)}" if only_b else "") if p) \
                or "the same names in another order"
            return f"their {what} differ ({detail})"
    return None


def check_related(engines, names) -> None:
    """Refuse engines that are not variants of one model (:func:`structure_difference`).

    Raises
    ------
    InputError
        One line naming the first unrelated engine, the reference one and what differs.
    """
    engines, names = list(engines), list(names)
    for e, n in zip(engines[1:], names[1:]):
        why = structure_difference(engines[0], e)
        if why is not None:
            raise InputError(f"'{n}' is not a variant of '{names[0]}': {why}; a robust set is "
                             "for variants of one model (same variables, equations, delays and "
                             "links); run unrelated engines separately")


def _same(a, b) -> bool:
    return len(a) == len(b) and all(x.key == y.key for x, y in zip(a, b))


def _demand(s: Selection):
    """Sort key of a variant's own selection: most demanding first (infeasible, then most
    added states, then the largest error)."""
    return (s.feasible, -s.added_states if s.feasible else 0, -s.max_error)


@dataclass(frozen=True, eq=False)
class RobustFrame:
    """What a robust search over a set of variants is, from their slots and settings alone (no
    evaluator, no reference solve): the union slots, their links and robust candidates, the
    common tolerance, which variants' own searches bound the search, and the first level.

    Built once over ALL the variants (:meth:`of`): the active-set search
    (:mod:`.robust_active`) searches subsets of the variants in this same frame, so that its
    combinations, costs and bounds are those of the search over all of them.

    Attributes
    ----------
    labels : tuple of str
        Union slot labels (first appearance).
    links : ndarray of int
        Per union slot: most links over the variants.
    candidates : tuple of tuple of Approximant
        Per union slot: the common candidates, then ``Bm,n`` on the shared band (module
        docstring).
    tolerance : float
        The first variant's; errors are compared as fractions of each variant's own.
    cols, slot_links : tuple of ndarray of int
        Per variant: the union slot of each of its slots, and that slot's links.
    tolerances : tuple of float
    covered : tuple of bool
        Per variant: the robust candidates are among its own (its own search bounds the robust
        one): true when it has no ``B`` candidates or every band of its slots rounds (the fits'
        :func:`~selector.approximants.band.round_band`) to the shared band's -- the same fits.
    own : tuple of Selection or None
    start : int
        ``max_v L_v`` over the covered variants (module docstring); 0 without ``own``.
    """

    labels: tuple
    links: np.ndarray
    candidates: tuple
    tolerance: float
    cols: tuple
    slot_links: tuple
    tolerances: tuple
    covered: tuple
    own: Sequence | None                  # the own selections (a lazy sequence from a batch)
    start: int

    @classmethod
    def of(cls, slots: Sequence, specs: Sequence, own: Sequence[Selection] | None = None,
           names: Sequence[str] | None = None) -> "RobustFrame":
        """The frame of variants given by their slots (:func:`~.evaluate.slots_of`) and
        :class:`~selector.spec.ScoringSpec` (and own selections, in the same order).

        Examples
        --------
        >>> F = RobustFrame.of([P.slots for P in problems], [P.spec for P in problems],
        ...                    own)
        >>> F.start, F.labels
        (6, ('tau22', 'tau22r'))
        """
        if not specs:
            raise InputError("no variants to select for")
        s0 = specs[0]
        names = list(names) if names is not None else [f"#{v + 1}" for v in range(len(specs))]
        for sp, n in zip(specs, names):
            if sp.families != s0.families or sp.max_order != s0.max_order:
                raise InputError(f"variant '{n}' has other candidates than '{names[0]}' "
                                 "(max_order/families differ between the engine files)")
        index: dict[str, int] = {}
        for ss in slots:
            for sl in ss:
                index.setdefault(sl.label, len(index))
        cols = tuple(np.array([index[sl.label] for sl in ss], int) for ss in slots)
        slot_links = tuple(np.array([len(sl.links) for sl in ss], int) for ss in slots)
        links = np.zeros(len(index), int)
        for c, k in zip(cols, slot_links):
            links[c] = np.maximum(links[c], k)
        common = common_candidates(s0)
        fractions = s0.families.band_fractions
        if not fractions:
            candidates = (common,) * len(index)
            covered = (True,) * len(specs)
        else:
            # the shared band of each union slot: max over variants of 2 pi fmax tau
            # (the expression Problem fits its own candidates on, so equal bands fit alike)
            bands = [np.array([2 * np.pi * sp.fmax * sl.tau for sl in ss]) for ss, sp in
                     zip(slots, specs)]
            band = np.zeros(len(index))
            for c, x in zip(cols, bands):
                band[c] = np.maximum(band[c], x)
            keys = {a.key for a in common}
            candidates = tuple(common + band_candidates(x, s0.max_order, fractions, keys)
                               for x in band)
            rounded = {float(x): [round_band(float(f) * float(x)) for f in fractions]
                       for x in band}
            covered = tuple(all(len(candidates[ci]) == len(common) or
                                [round_band(float(f) * float(xi)) for f in fractions]
                                == rounded[float(band[ci])] for ci, xi in zip(c, x))
                            for c, x in zip(cols, bands))
        start = 0
        if own is not None:
            bounds = [s.added_states if s.feasible else s.searched_up_to + 1
                      for s, ok in zip(own, covered)
                      if ok and (s.feasible or s.searched_up_to is not None)]
            start = max(bounds, default=0)
        return cls(labels=tuple(index), links=links, candidates=candidates,
                   tolerance=float(s0.tolerance), cols=cols, slot_links=slot_links,
                   tolerances=tuple(float(sp.tolerance) for sp in specs), covered=covered,
                   own=None if own is None else own if isinstance(own, Sequence) else tuple(own),
                   start=int(start))

    def restrict(self, variants: Sequence[int]) -> "RobustFrame":
        """The same search (slots, candidates, tolerance, start) over some of the variants."""
        v = list(variants)
        return replace(self, cols=tuple(self.cols[i] for i in v),
                       slot_links=tuple(self.slot_links[i] for i in v),
                       tolerances=tuple(self.tolerances[i] for i in v),
                       covered=tuple(self.covered[i] for i in v),
                       own=None if self.own is None else tuple(self.own[i] for i in v))

    @property
    def order(self) -> list[int]:
        """The variants, most demanding first by their own selections (else as given)."""
        order = list(range(len(self.cols)))
        if self.own is not None:
            order.sort(key=lambda v: _demand(self.own[v]))
        return order

    @property
    def hopeless(self) -> list[int]:
        """Variants whose own search proved that no set at all meets the tolerance there."""
        if self.own is None:
            return []
        return [v for v, s in enumerate(self.own)
                if self.covered[v] and not s.feasible and s.searched_up_to is None]

    @property
    def warnings(self) -> list[str]:
        if all(t == self.tolerance for t in self.tolerances):
            return []
        return ["the variants have different tolerances: errors are compared as fractions of "
                f"each variant's own, shown scaled to {self.tolerance:g}"]

    def own_picked(self, v: int) -> list:
        """Variant ``v``'s own (best found) set on the union slots (``none`` elsewhere).  Its
        ``B`` fits (on v's own band) need not be robust candidates: kept as objects."""
        picked = [approximant("none")] * len(self.labels)
        for c, ch in zip(self.cols[v], self.own[v].choices):
            picked[c] = ch.function if ch.function is not None else next(
                (a for a in self.candidates[c] if a.name == ch.approximant), None) \
                or approximant(ch.approximant)
        return picked


class RobustProblem:
    """One combination for many variants' problems (module docstring); the protocol of
    :class:`~selector.selection.problem.Problem`.

    Parameters
    ----------
    problems : sequence of Problem
        One per variant, built with the same candidate settings.  Their evaluators are reused
        (reference solves); with ``B`` candidates only the Δ tables are rebuilt for the
        shared-band fits (module docstring).
    names : sequence of str
        Variant names.
    own : sequence of Selection, optional
        The variants' own selections: they order the variants (most demanding first, for
        screening) and give the first level to search (:attr:`start`).
    pool : optional
        Score blocks of rows in parallel slices (:class:`WorstCase`); the answer is the same.
    frame : RobustFrame, optional
        The search these problems are part of (:meth:`RobustFrame.restrict` of the frame over
        more variants: the active-set search); default the frame of these problems.
    criterion : callable, optional
        A criterion of the set as a whole, ``criterion({slot label: Approximant}) -> verdict``
        (truthy when it passes), asked by :meth:`accept` after the variants' stability
        agreement: the stability map's (:class:`selector.batch.stability_map.MapCriterion`).

    Examples
    --------
    >>> R = RobustProblem(problems, names)                # three gas-generator variants
    >>> R.slot_labels, R.cost(np.zeros(len(R.slot_labels), int))
    (['tau22', 'tau22r'], 0)
    """

    def __init__(self, problems: Sequence, names: Sequence[str],
                 own: Sequence[Selection] | None = None, *, pool=None,
                 frame: RobustFrame | None = None, criterion=None):
        if not problems:
            raise InputError("no variants to select for")
        check_related([P.engine for P in problems], names)
        if frame is None:          # (checks that the variants have the same candidates)
            frame = RobustFrame.of([P.slots for P in problems], [P.spec for P in problems], own,
                                   names)
        self.frame = frame
        self.problems, self.names, self.own = list(problems), list(names), own
        self.slot_labels = list(frame.labels)
        self.cols = list(frame.cols)
        self.links = frame.links
        self.slot_candidates = frame.candidates
        self.costs = tuple(np.array([a.order for a in c], int) * k
                           for c, k in zip(self.slot_candidates, self.links))
        cands = self.slot_candidates
        # each variant scored on the robust candidates: no new reference solve, only Δ tables
        def scored(v):
            P, c = problems[v], self.cols[v]
            if all(_same(cands[i], sc) for i, sc in zip(c, P.slot_candidates)):
                return P.evaluator
            return P.evaluator.with_candidates([cands[i] for i in c])

        evaluators = [scored(v) for v in range(len(problems))] if pool is None \
            else pool.map(scored, range(len(problems)))
        self.covered = list(frame.covered)
        self.tolerance = frame.tolerance
        self.warnings: list[str] = frame.warnings
        self.order = frame.order
        self._accepted: dict = {}
        self.criterion = criterion
        self.start = frame.start
        scale = [self.tolerance / problems[v].tolerance for v in self.order]
        self.evaluator = WorstCase([evaluators[v] for v in self.order],
                                   [self.cols[v] for v in self.order], scale, self.tolerance,
                                   pool=pool)

    @property
    def hopeless(self) -> list[int]:
        """Variants whose own search proved that no set at all meets the tolerance there."""
        return self.frame.hopeless

    # -- the problem protocol --
    def cost(self, row) -> int:
        return int(sum(c[i] for c, i in zip(self.costs, row)))

    def picked(self, row) -> list:
        return [c[i] for c, i in zip(self.slot_candidates, row)]

    def labels(self, row) -> dict[str, str]:
        return {lab: a.name for lab, a in zip(self.slot_labels, self.picked(row))}

    def accept(self, row) -> bool:
        """The stability agreement (:mod:`selector.analysis.agreement`) on every variant of
        this problem, where its spec asks for it, then the set's :attr:`criterion` (if any);
        asked once per row.  The variants' other criteria (modes, step) are not asked of a
        robust set."""
        key = tuple(int(i) for i in row)
        if key not in self._accepted:
            picked = self.picked(row)
            ok = True
            for P, c in zip(self.problems, self.cols):
                check = P.criterion_named("stability")
                if check is not None and not check({s.key: picked[i]
                                                    for s, i in zip(P.slots, c)}):
                    ok = False
                    break
            if ok and self.criterion is not None:
                ok = bool(self.criterion(dict(zip(self.slot_labels, picked))))
            self._accepted[key] = ok
        return self._accepted[key]


@dataclass(frozen=True, eq=False)
class VariantCheck:
    """A set's refined error on one variant: per channel (unscaled: in the variant's own
    tolerance's terms) the maximum and where (Hz)."""

    channels: tuple
    per_channel: np.ndarray
    at_hz: np.ndarray
    agreement: dict | None = None     # the stability agreement's verdict (JSON form), if asked

    @property
    def agrees(self) -> bool | None:
        """The set keeps this variant's stability verdict (None: not asked)."""
        return None if self.agreement is None else bool(self.agreement["ok"])

    @property
    def max_error(self) -> float:
        return float(np.max(self.per_channel))
