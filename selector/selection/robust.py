"""The robust selection: one approximant set that meets the tolerance on every engine variant.

Why the robust answer is minimal
--------------------------------
Delays are matched by name across variants (per-link choices by ``delay[variable]``); one robust
combination picks one candidate per name.  Its cost is ``sum_d order_d x max_v links_v(d)`` --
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
variant whose band is narrower than the shared one for some delay it is not used (and its
"no feasible set" verdict does not end the search), so such levels are searched.
"""

from __future__ import annotations

import math
import time
from typing import Sequence

import numpy as np

from ..approximants import approximant
from ..errors import InputError
from .algorithms import Auto, Limits
from .candidates import band_candidates
from .result import RobustChoice, RobustGap, RobustSelection, Selection

__all__ = ["WorstCase", "RobustProblem", "select_robust"]


class WorstCase:
    """The max over variants of their errors, with the evaluator protocol the algorithms use.

    Combination rows index the union of slot labels; ``cols[v]`` picks variant ``v``'s slots.
    Errors are scaled by ``tol / tol_v`` so that one tolerance applies (1 when all agree).
    """

    def __init__(self, evaluators, cols, scale, tol):
        self.evs, self.cols, self.scale, self.tol = list(evaluators), list(cols), list(scale), tol
        self.nch = [len(ev.channels) for ev in self.evs]
        self.off = np.concatenate([[0], np.cumsum(self.nch)])
        self.f_hz = max((ev.f_hz for ev in self.evs), key=len)
        # rows each variant screened out recently: the best killers go first
        self.kills = np.arange(len(self.evs), 0, -1, dtype=float) * 1e-9

    def screen_max_errors(self, rows, idx):
        """:meth:`max_errors` on a frequency subset, each variant screened its cheapest way."""
        return self.max_errors(rows, idx, screen=True)

    def max_errors(self, rows, idx=slice(None), screen: bool = False):
        rows = np.atleast_2d(rows)
        nc = len(rows)
        per = np.zeros((nc, self.off[-1]))
        arg = np.zeros((nc, self.off[-1]), int)
        subset = not isinstance(idx, slice)
        alive = np.ones(nc, bool)
        for v in (np.argsort(-self.kills, kind="stable") if subset else range(len(self.evs))):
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
                self.kills *= 0.99
                self.kills[v] += np.count_nonzero(~ok)
                alive[sel] = ok
        return per.max(axis=1), per, arg

    def refine(self, row):
        row = np.asarray(row, int)
        per, at = [], []
        for v, ev in enumerate(self.evs):
            p, a = ev.refine(row[self.cols[v]])
            per.append(p * self.scale[v])
            at.append(a)
        return np.concatenate(per), np.concatenate(at)

    def split(self, per):
        """Per-variant parts of a concatenated per-channel vector, unscaled."""
        return [per[self.off[v]:self.off[v + 1]] / self.scale[v] for v in range(len(self.evs))]

    def with_candidates(self, candidates) -> "WorstCase":
        """The same worst case with other candidate lists (union slots)."""
        return WorstCase([ev.with_candidates([candidates[i] for i in c])
                          for ev, c in zip(self.evs, self.cols)], self.cols, self.scale, self.tol)


def _same(a, b) -> bool:
    return len(a) == len(b) and all(x.key == y.key for x, y in zip(a, b))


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

    Examples
    --------
    >>> R = RobustProblem([P1, P2], ["nominal", "hot"])                 # doctest: +SKIP
    >>> select_robust(R).added_states                                   # doctest: +SKIP
    7
    """

    def __init__(self, problems: Sequence, names: Sequence[str],
                 own: Sequence[Selection] | None = None):
        if not problems:
            raise InputError("no variants to select for")
        P0 = problems[0]
        for P, n in zip(problems, names):
            if ([a.name for a in P.common] != [a.name for a in P0.common]
                    or P.spec.families != P0.spec.families or P.spec.max_order != P0.spec.max_order):
                raise InputError(f"variant '{n}' has other candidates than '{names[0]}' "
                                 "(max_order/families differ between the engine files)")
        self.problems, self.names, self.own = list(problems), list(names), own
        labels: list[str] = []
        for P in problems:
            for s in P.slots:
                if s.label not in labels:
                    labels.append(s.label)
        self.slot_labels = labels
        self.cols = [np.array([labels.index(s.label) for s in P.slots], int) for P in problems]
        self.links = np.zeros(len(labels), int)
        for P, c in zip(problems, self.cols):
            self.links[c] = np.maximum(self.links[c], [len(s.links) for s in P.slots])
        self.slot_candidates = tuple(self._candidates())
        self.costs = tuple(np.array([a.order for a in c], int) * k
                           for c, k in zip(self.slot_candidates, self.links))
        cands = self.slot_candidates
        # each variant scored on the robust candidates: no new reference solve, only Δ tables
        evaluators = [P.evaluator if all(_same(cands[i], sc) for i, sc in zip(c, P.slot_candidates))
                      else P.evaluator.with_candidates([cands[i] for i in c])
                      for P, c in zip(problems, self.cols)]
        # a variant's own search proved its levels only if its candidates include the robust ones
        self.covered = [all({a.key for a in cands[i]} <= {a.key for a in sc}
                            for i, sc in zip(c, P.slot_candidates))
                        for P, c in zip(problems, self.cols)]
        self.tolerance = P0.tolerance
        self.warnings: list[str] = []
        if any(P.tolerance != self.tolerance for P in problems):
            self.warnings.append("the variants have different tolerances: errors are compared as "
                                 f"fractions of each variant's own, shown scaled to "
                                 f"{self.tolerance:g}")
        self.order = list(range(len(problems)))
        self.start = 0
        if own is not None:
            key = lambda v: (own[v].feasible, -own[v].added_states if own[v].feasible else 0,
                             -own[v].max_error)
            self.order.sort(key=key)
            bounds = [s.added_states if s.feasible else s.searched_up_to + 1
                      for s, ok in zip(own, self.covered)
                      if ok and (s.feasible or s.searched_up_to is not None)]
            self.start = max(bounds, default=0)
        scale = [self.tolerance / problems[v].tolerance for v in self.order]
        self.evaluator = WorstCase([evaluators[v] for v in self.order],
                                   [self.cols[v] for v in self.order], scale, self.tolerance)

    def _candidates(self) -> list[tuple]:
        """Candidates of each union slot: the common ones, then ``Bm,n`` fitted on the SHARED
        band ``max_v 2 pi fmax_v tau_v`` of that delay (module docstring)."""
        P0 = self.problems[0]
        fractions = P0.spec.families.band_fractions
        if not fractions:
            return [P0.common] * len(self.slot_labels)
        band = np.zeros(len(self.slot_labels))
        for P, c in zip(self.problems, self.cols):
            band[c] = np.maximum(band[c], [2 * np.pi * P.spec.fmax * s.tau for s in P.slots])
        keys = {a.key for a in P0.common}
        return [P0.common + band_candidates(x, P0.spec.max_order, fractions, keys) for x in band]

    @property
    def hopeless(self) -> list[int]:
        """Variants whose own search proved that no set at all meets the tolerance there."""
        if self.own is None:
            return []
        return [v for v, s in enumerate(self.own)
                if self.covered[v] and not s.feasible and s.searched_up_to is None]

    # -- the problem protocol --
    def cost(self, row) -> int:
        return int(sum(c[i] for c, i in zip(self.costs, row)))

    def picked(self, row) -> list:
        return [c[i] for c, i in zip(self.slot_candidates, row)]

    def labels(self, row) -> dict[str, str]:
        return {lab: a.name for lab, a in zip(self.slot_labels, self.picked(row))}

    def accept(self, row) -> bool:
        return True

    # -- scoring one variant's own best set --
    def own_best(self, v):
        """Variant ``v``'s own (best found) set on the union slots (``none`` elsewhere), scored
        on every variant.  Its ``B`` fits (on v's own band) need not be robust candidates:
        scored by object."""
        picked = [approximant("none")] * len(self.slot_labels)
        for c, ch in zip(self.cols[v], self.own[v].choices):
            picked[c] = ch.function if ch.function is not None else next(
                (a for a in self.slot_candidates[c] if a.name == ch.approximant), None) \
                or approximant(ch.approximant)
        one = self.evaluator.with_candidates([[a] for a in picked])
        per, at = one.refine(np.zeros(len(self.slot_labels), int))
        return picked, per, at


def select_robust(problem: RobustProblem, algorithm=None, *, limits: Limits = Limits(),
                  progress: bool = False) -> RobustSelection:
    """The robust selection of a :class:`RobustProblem` (module docstring).

    Parameters
    ----------
    problem : RobustProblem
    algorithm : algorithm object, optional
        Default :class:`~selector.selection.algorithms.Auto` from the variants' own bound
        (:attr:`RobustProblem.start`).
    limits : Limits
    progress : bool

    Returns
    -------
    RobustSelection
    """
    t0 = time.perf_counter()
    R = problem
    warnings = list(R.warnings)
    names, own = R.names, R.own
    evaluated, searched_up_to, winner = 0, R.start - 1, None
    best = None                                    # (picked, per, at)
    if R.hopeless:
        warnings.append(f"variant(s) {', '.join(names[v] for v in R.hopeless)} have no "
                        "feasible set at all: no robust set exists; shown: the worst "
                        "variant's best set")
        best = R.own_best(R.hopeless[0])
        searched_up_to = None
    else:
        algo = algorithm if algorithm is not None else \
            Auto(start=R.start, excluded_by="the variants' own searches")
        out = algo.run(R, limits, progress=progress)
        evaluated, searched_up_to = out.evaluated, out.searched_up_to
        warnings += [("robust " + w) if w.startswith("search stopped") else w
                     for w in out.warnings]
        if out.row is not None:
            best = (R.picked(out.row), out.per_channel, out.at_hz)
            winner = best if out.feasible else None
    if best is None:
        if own is None:
            raise InputError("robust search: the budget does not cover a single level")
        warnings.append("shown: the own best set of the variant with the largest error")
        best = R.own_best(max(range(len(own)), key=lambda v: own[v].max_error))
    picked, per, at = best
    choices = tuple(RobustChoice(lab, a.name, a.order, int(k), a.order * int(k), a)
                    for lab, a, k in zip(R.slot_labels, picked, R.links))
    W = R.evaluator
    parts = W.split(per)
    at_parts = np.split(at, W.off[1:-1])
    gaps = [None] * len(R.problems)
    for j, v in enumerate(R.order):
        P = R.problems[v]
        states = int(sum(picked[c].order * len(s.links) for c, s in zip(R.cols[v], P.slots)))
        own_sel = own[v] if own is not None else None
        gaps[v] = RobustGap(names[v], states,
                            own_sel.added_states if own_sel else -1,
                            float(parts[j].max()), own_sel.max_error if own_sel else math.nan,
                            bool(parts[j].max() <= P.tolerance),
                            {c: (float(m), float(f))
                             for c, m, f in zip(P.channels, parts[j], at_parts[j])})
    worst = max(range(len(R.problems)), key=lambda v: gaps[v].max_error / R.problems[v].tolerance)
    if winner is not None:
        for a in {a.name: a for a in picked}.values():
            if getattr(a, "rhp_poles", 0):
                warnings.append(f"{a.name} has {a.rhp_poles} right-half-plane pole(s): the "
                                "approximated system cannot be integrated in time as is")
    return RobustSelection(
        choices=choices, added_states=int(sum(c.added_states for c in choices)),
        feasible=winner is not None, max_error=float(max(g.max_error for g in gaps)),
        worst_variant=names[worst], gaps=tuple(gaps), evaluated=evaluated,
        searched_from=R.start, searched_up_to=searched_up_to,
        elapsed_s=time.perf_counter() - t0, warnings=tuple(warnings))
