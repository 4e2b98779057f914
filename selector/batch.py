"""Batch studies: one selection per engine variant, and the robust set for all of them (issue 7).

:func:`run_batch` evaluates a list of :class:`~selector.sweep.Variant` (engine files, or a sweep
file read by :func:`selector.sweep.read_sweep`) in two stages:

1. every variant's own minimal selection (:func:`selector.search.search`), in parallel with
   joblib -- ``loky`` processes, threads, or a Dask distributed cluster through joblib's
   ``dask`` backend;
2. the **robust selection**: the combination with the fewest added states whose gain error is
   within tolerance on every variant at once (:func:`robust_search`).

Why the robust answer is minimal
--------------------------------
Delays are matched by name across variants (per-link choices by ``delay[variable]``); one robust
combination picks one candidate per name.  Its cost is ``sum_d order_d x max_v links_v(d)`` --
the added states of every variant when the variants share their structure, an upper bound of
each variant's added states otherwise.  Combinations are enumerated level by level in increasing
cost exactly like the single-engine search (:class:`selector.search._Levels`); a combination's
error is the max over variants of its error there, every variant scored by its own evaluator;
the first level with a combination within tolerance everywhere is the answer (ties: the smaller
max error).  Levels below ``max_v L_v`` -- ``L_v`` the cost of variant ``v``'s own optimum (or one past the
last level its search checked, when it stopped at the budget) -- are skipped: any cheaper
combination costs less than ``L_v`` in ``v`` too, and stage 1 proved that none of those meets
the tolerance in ``v``.  Screening on witness frequencies stops at the first
variant where a combination fails (a partial maximum is a lower bound), variants ordered most
demanding first.

Band-optimal candidates (``--families +B``)
-------------------------------------------
A variant's own ``Bm,n`` are fitted on its band ``2 pi fmax tau_v``, which differs between
variants when the delay varies.  The robust set is ONE set of functions of ``z = s tau`` (a name
per delay, valid in every variant, lockable), so its ``B`` candidates are fitted per delay on
the *shared* band ``max_v 2 pi fmax_v tau_v`` (times the ``B@`` fractions): that band covers
every variant's own, whereas a fit on a narrower band degrades fast beyond it.  (The other
choice -- a robust ``Bm,n`` meaning "refit on each variant's band" -- would give each variant a
different function under one name and no single model to ship.)  When a delay is the same in
every variant the shared band is its band and the robust candidates are the variants' own.
A variant's stage-1 bound (above) only holds if the robust candidates are among its own: for a
variant whose band is narrower than the shared one for some delay it is not used (and its
"no feasible set" verdict does not end the search), so such levels are searched.

Stage 2 runs in the parent, serially, on purpose: its screening asks one variant after the
other and stops at the first that rejects a row (most rows die at the first variant), so the
variants of a level block are not independent work; and shipping the evaluators (the reference
solves, megabytes per variant) to joblib workers for each block would cost more than scoring it
(on ``engines/sweeps/staged_throttle.yaml``: stage 2 is 0.8 s of a 17 s batch of 27 variants).

The exact-reference solves ``M(jw)^-1 [E | C]`` of a variant are computed once and cached with
:class:`joblib.Memory` (:class:`CachedSolve`, keyed by the engine matrices and the grid): stage 2
reads what stage 1 computed, and a ``cache`` directory keeps them for later runs.  On a remote
Dask cluster the workers' cache directory is theirs; the client recomputes what it cannot read.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import sys
import tempfile
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from .errors import InputError, NumericalError, SelectorError
from .model import Engine
from .selection import Selection, json_number
from .sweep import Variant, engine_from_state, engine_state

__all__ = ["Settings", "CachedSolve", "VariantResult", "RobustChoice", "RobustGap",
           "RobustSelection", "BatchResult", "run_batch", "robust_search", "select_variant",
           "BACKENDS"]

BACKENDS = ("loky", "threading", "dask")


# --- settings ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Settings:
    """Scoring settings shared by every variant (``None``: each engine file's ``selection:``)."""

    fmax: float | None = None
    tolerance: float | None = None
    metric: str | None = None
    floor: float | None = None
    reference: str | None = None
    max_order: int | None = None
    families: object = None
    per_link: bool = False
    budget: int | None = None
    compare: bool = True

    def merged(self, other: Mapping) -> "Settings":
        """These settings, the ``None`` ones taken from ``other`` (a sweep file's ``settings:``)."""
        from dataclasses import replace

        upd = {k: v for k, v in other.items()
               if hasattr(self, k) and (getattr(self, k) is None or k == "per_link")}
        if self.per_link:
            upd.pop("per_link", None)
        return replace(self, **upd)

    def to_dict(self) -> dict:
        fam = self.families
        return {"fmax_hz": self.fmax, "tolerance": self.tolerance, "metric": self.metric,
                "floor": self.floor, "reference": self.reference, "max_order": self.max_order,
                "families": list(fam) if isinstance(fam, (list, tuple)) else fam,
                "per_link": self.per_link, "budget": self.budget}

    def problem(self, engine: Engine, solve=None, f_hz=None):
        from .search import Problem

        return Problem(engine, self.fmax, tolerance=self.tolerance, metric=self.metric,
                       floor=self.floor, reference=self.reference, max_order=self.max_order,
                       families=self.families, per_link=bool(self.per_link), f_hz=f_hz,
                       solve=solve)


# --- the cached reference solve ---------------------------------------------------------------
def _solve_arrays(D, B, C, E, link_variable, tau, f_hz, check, source):
    """``[X_ref | P_ref]`` from the bare matrices (what :class:`joblib.Memory` hashes)."""
    from .evaluate import reference_solve

    n, k = D.shape[0], E.shape[1]
    names = [f"x{i}" for i in range(n)]
    eng = Engine(name=source, variables=names, inputs=[f"u{i}" for i in range(k)],
                 equations=names, D=D, B=B, C=C, E=E,
                 links=[(names[j], f"d{l}") for l, j in enumerate(link_variable)],
                 delays={f"d{l}": t for l, t in enumerate(tau)}, source=source)
    return reference_solve(eng, f_hz, check=check)


class CachedSolve:
    """Drop-in ``solve=`` for :class:`selector.evaluate.LowRankEvaluator`: the exact-reference
    solve through :class:`joblib.Memory` under ``location``, keyed by the engine's ``D B C E``,
    link structure, delays and the frequency grid (numbers only, so the key is stable across
    processes and runs; the engine's name is not part of it).

    Picklable (it carries only the directory), so worker processes share the cache.
    """

    def __init__(self, location: str):
        self.location = str(location)
        self._fn = None

    def __getstate__(self):
        return {"location": self.location}

    def __setstate__(self, state):
        self.location, self._fn = state["location"], None

    def __call__(self, engine: Engine, f_hz, check: bool = True) -> np.ndarray:
        if self._fn is None:
            from joblib import Memory

            self._fn = Memory(self.location, verbose=0).cache(_solve_arrays, ignore=["source"])
        return self._fn(np.asarray(engine.D), np.asarray(engine.B), np.asarray(engine.C),
                        np.asarray(engine.E), engine.link_variable_index, engine.link_tau,
                        np.asarray(f_hz, float).ravel(), bool(check),
                        engine.source or engine.name)


# --- stage 1: one variant ---------------------------------------------------------------------
@dataclass(frozen=True)
class VariantResult:
    """A variant's own minimal selection (and its engine, to score the robust set on)."""

    name: str
    values: Mapping[str, float]
    selection: Selection
    state: dict = field(repr=False, compare=False)

    def engine(self) -> Engine:
        return engine_from_state(self.state)


@dataclass(frozen=True)
class _Failure:
    name: str
    kind: str
    message: str


def select_variant(variant: Variant, settings: Settings, solve=None):
    """Stage 1 for one variant: build its engine and run the single-engine search.

    Returns a :class:`VariantResult`, or a failure record that :func:`run_batch` raises as a
    one-line error naming the variant (worker processes cannot print for us).
    """
    from .search import DEFAULT_BUDGET, search

    try:
        eng = variant.engine()
        P = settings.problem(eng, solve=solve)
        sel = search(eng, problem=P, compare=settings.compare, progress=False,
                     budget=DEFAULT_BUDGET if settings.budget is None else int(settings.budget))
        return VariantResult(variant.name, dict(variant.values), sel, engine_state(eng))
    except SelectorError as exc:
        return _Failure(variant.name, type(exc).__name__, str(exc))


def _raise(f: _Failure):
    cls = NumericalError if f.kind == "NumericalError" else InputError
    raise cls(f"variant '{f.name}': {f.message}")


# --- stage 2: the robust search ---------------------------------------------------------------
class _Worst:
    """The max over variants of their errors, with the interface the search's level scoring
    (:func:`selector.search._score_level`, ``_by_true_error``) expects of an evaluator.

    Combination rows index the union of slot labels; ``cols[v]`` picks variant ``v``'s slots.
    Errors are scaled by ``tol / tol_v`` so that one tolerance applies (1 when all agree).
    """

    def __init__(self, evaluators, cols, scale, tol):
        self.evs, self.cols, self.scale, self.tol = list(evaluators), list(cols), list(scale), tol
        self.nch = [len(ev.channels) for ev in self.evs]
        self.off = np.concatenate([[0], np.cumsum(self.nch)])
        # rows each variant screened out recently: the best killers go first
        self.kills = np.arange(len(self.evs), 0, -1, dtype=float) * 1e-9

    def max_errors(self, rows, idx=slice(None)):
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
            m, p, a = ev.max_errors(rows[sel][:, self.cols[v]], iv)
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
        return [per[self.off[v]:self.off[v + 1]] / self.scale[v] for v in range(len(self.evs))]


@dataclass(frozen=True)
class RobustChoice:
    delay: str
    approximant: str
    order: int
    links: int                # max over variants
    added_states: int


@dataclass(frozen=True)
class RobustGap:
    """The robust set on one variant, against the variant's own optimum."""

    name: str
    added_states: int         # of the robust set in this variant
    own_added_states: int
    max_error: float
    own_max_error: float
    feasible: bool
    gain_error: Mapping[str, tuple[float, float]]     # channel -> (max, at_hz)

    @property
    def extra_states(self) -> int:
        return self.added_states - self.own_added_states

    def to_dict(self) -> dict:
        return {"added_states": self.added_states, "own_added_states": self.own_added_states,
                "extra_states": self.extra_states, "max_error": json_number(self.max_error),
                "own_max_error": json_number(self.own_max_error), "feasible": self.feasible,
                "gain_error": {k: {"max": json_number(m), "at_hz": f}
                               for k, (m, f) in self.gain_error.items()}}


@dataclass(frozen=True)
class RobustSelection:
    """The fewest-state combination meeting the tolerance on every variant at once.

    Attributes
    ----------
    choices : tuple of RobustChoice
        One per delay name (``delay[variable]`` with ``per_link``) over all variants.
    added_states : int
        ``sum order x max_v links``; every variant's own count when they share structure.
    feasible : bool
    max_error : float
        Max over variants and channels (the best found when infeasible).
    worst_variant : str
    gaps : tuple of RobustGap
        Per variant: the robust set's states and error against the variant's own optimum.
    evaluated : int
        Combinations scored; levels below ``searched_from`` were skipped on proof.
    searched_up_to : int or None
        Every combination up to this cost fails on some variant (scored here, or proved by the
        variants' own searches); None: every level was decided.
    """

    choices: tuple[RobustChoice, ...]
    added_states: int
    feasible: bool
    max_error: float
    worst_variant: str
    gaps: tuple[RobustGap, ...]
    evaluated: int = 0
    searched_from: int = 0
    searched_up_to: int | None = None
    elapsed_s: float = 0.0
    warnings: tuple[str, ...] = ()

    @property
    def names(self) -> dict[str, str]:
        return {c.delay: c.approximant for c in self.choices}

    def to_dict(self) -> dict:
        return {"selection": {c.delay: {"approximant": c.approximant, "order": c.order,
                                        "links": c.links, "added_states": c.added_states}
                              for c in self.choices},
                "added_states": self.added_states, "feasible": self.feasible,
                "max_error": json_number(self.max_error), "worst_variant": self.worst_variant,
                "evaluated": self.evaluated, "searched_from": self.searched_from,
                "searched_up_to": self.searched_up_to, "elapsed_s": self.elapsed_s,
                "warnings": list(self.warnings)}


def _union_slots(problems):
    """Slot labels over all variants (first appearance order) and each variant's columns."""
    labels: list[str] = []
    for P in problems:
        for s in P.slots:
            if s.label not in labels:
                labels.append(s.label)
    cols = [np.array([labels.index(s.label) for s in P.slots], int) for P in problems]
    return labels, cols


def _same(a, b) -> bool:
    return len(a) == len(b) and all(x.key == y.key for x, y in zip(a, b))


def _robust_candidates(problems, labels, cols) -> list[tuple]:
    """Candidates of each union slot: the common ones, then ``Bm,n`` fitted on the SHARED band
    ``max_v 2 pi fmax_v tau_v`` of that delay (``--families +B``; see :func:`robust_search`)."""
    from .search import band_candidates

    P0 = problems[0]
    if not P0.band_fractions:
        return [P0.candidates] * len(labels)
    band = np.zeros(len(labels))
    for P, c in zip(problems, cols):
        band[c] = np.maximum(band[c], [2 * np.pi * P.fmax * s.tau for s in P.slots])
    keys = {a.key for a in P0.candidates}
    return [P0.candidates + band_candidates(x, P0.max_order, P0.band_fractions, keys)
            for x in band]


def robust_search(problems: Sequence, names: Sequence[str], own: Sequence[Selection] | None = None,
                  *, budget: int | None = None, progress: bool = False) -> RobustSelection:
    """The robust selection over the variants' scoring problems (see the module docstring).

    Parameters
    ----------
    problems : sequence of :class:`selector.search.Problem`
        One per variant, built with the same candidate settings.  Their evaluators are reused
        (reference solves); with ``B`` candidates only the Δ tables are rebuilt for the
        shared-band fits (module docstring).
    names : sequence of str
        Variant names.
    own : sequence of Selection, optional
        The variants' own selections (stage 1): they give the lower bound of the first level
        and the per-variant gaps.  Without them every level is searched.
    budget : int, optional
        Give up (and say so) before scoring more combinations than this.
    """
    from .search import DEFAULT_BUDGET, _by_true_error, _Levels, _LevelScan, _Screen

    t0 = time.perf_counter()
    budget = DEFAULT_BUDGET if budget is None else int(budget)
    if not problems:
        raise InputError("no variants to select for")
    P0 = problems[0]
    for P, n in zip(problems, names):
        if ([a.name for a in P.candidates] != [a.name for a in P0.candidates]
                or P.band_fractions != P0.band_fractions or P.max_order != P0.max_order):
            raise InputError(f"variant '{n}' has other candidates than '{names[0]}' "
                             "(max_order/families differ between the engine files)")
    labels, cols = _union_slots(problems)
    links = np.zeros(len(labels), int)
    for P, c in zip(problems, cols):
        links[c] = np.maximum(links[c], [len(s.links) for s in P.slots])
    cands = _robust_candidates(problems, labels, cols)
    costs = [np.array([a.order for a in c], int) * k for c, k in zip(cands, links)]
    # each variant scored on the robust candidates: no new reference solve, only Δ tables
    evaluators = [P.evaluator if all(_same(cands[i], sc) for i, sc in zip(c, P.slot_candidates))
                  else P.evaluator.with_candidates([cands[i] for i in c])
                  for P, c in zip(problems, cols)]
    # stage 1 proved its levels only for variants whose candidates include the robust ones
    covered = [all({a.key for a in cands[i]} <= {a.key for a in sc}
                   for i, sc in zip(c, P.slot_candidates)) for P, c in zip(problems, cols)]
    tol = P0.tolerance
    warnings: list[str] = []
    if any(P.tolerance != tol for P in problems):
        warnings.append("the variants have different tolerances: errors are compared as "
                        f"fractions of each variant's own, shown scaled to {tol:g}")

    # most demanding variants first: screening stops at the first failure
    start = 0
    order = list(range(len(problems)))
    if own is not None:
        key = lambda v: (own[v].feasible, -own[v].added_states if own[v].feasible else 0,
                         -own[v].max_error)
        order.sort(key=key)
        # a variant's own search proved every cheaper level infeasible there: its optimum, or
        # one past the last level it checked when it stopped at the budget
        bounds = [s.added_states if s.feasible else s.searched_up_to + 1
                  for s, ok in zip(own, covered)
                  if ok and (s.feasible or s.searched_up_to is not None)]
        start = max(bounds, default=0)
    scale = [tol / problems[v].tolerance for v in order]
    W = _Worst([evaluators[v] for v in order], [cols[v] for v in order], scale, tol)
    lv = _Levels(costs)

    hopeless = [] if own is None else [v for v, s in enumerate(own) if covered[v]
                                       and not s.feasible and s.searched_up_to is None]
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(desc="robust combinations", unit="comb", delay=2.0, file=sys.stderr,
                   leave=False)
    def own_best(v):
        """Variant v's own (best found) set on the union slots ('none' elsewhere), scored.

        Its ``B`` fits (on v's own band) need not be robust candidates: scored by object."""
        from .approximants import approximant

        picked = [approximant("none")] * len(labels)
        for c, ch in zip(cols[v], own[v].choices):
            picked[c] = next((a for a in cands[c] if a.name == ch.approximant), None) \
                or approximant(ch.approximant)
        one = _Worst([evaluators[u].with_candidates([[picked[i]] for i in cols[u]])
                      for u in order], W.cols, scale, tol)
        per, at = one.refine(np.zeros(len(labels), int))
        return (float(per.max()), picked, per, at)

    def objects(row):
        return [c[i] for c, i in zip(cands, row)]

    # every combination up to this cost fails somewhere (stage 1 proved the levels below start)
    evaluated, winner, best_found, searched_up_to = 0, None, None, start - 1
    try:
        if hopeless:
            warnings.append(f"variant(s) {', '.join(names[v] for v in hopeless)} have no "
                            "feasible set at all: no robust set exists; shown: the worst "
                            "variant's best set")
            best_found = own_best(hopeless[0])
            searched_up_to = None
        else:
            scan = _LevelScan(W, lv, tol, _Screen(max(len(P.f_hz) for P in problems)), bar,
                              budget, start)
            for level, feasible, best in scan:
                for row, per, at in _by_true_error(W, feasible):
                    if per.max() <= tol:
                        winner = (objects(row), per, at)
                    break                      # refined values increase: first one decides
                if winner is not None:
                    break
                if best.row is not None:
                    per, at = W.refine(best.row)
                    if best_found is None or per.max() < best_found[0]:
                        best_found = (float(per.max()), objects(best.row), per, at)
            evaluated, searched_up_to = scan.evaluated, scan.searched_up_to
            if scan.budget_hit:
                warnings.append(f"robust search stopped at the budget of {budget} "
                                "combinations: every combination with at most "
                                f"{searched_up_to} added states fails on some variant, "
                                "larger ones were not checked")
    finally:
        if bar is not None:
            bar.close()
    if winner is None and best_found is None:
        if own is None:
            raise InputError("robust search: the budget does not cover a single level; raise "
                             "--budget")
        warnings.append("shown: the own best set of the variant with the largest error")
        best_found = own_best(max(range(len(own)), key=lambda v: own[v].max_error))
    picked, per, at = winner if winner is not None else best_found[1:]
    choices = tuple(RobustChoice(lab, a.name, a.order, int(k), a.order * int(k))
                    for lab, a, k in zip(labels, picked, links))
    parts = W.split(per)
    at_parts = np.split(at, W.off[1:-1])
    gaps = [None] * len(problems)
    for j, v in enumerate(order):
        P = problems[v]
        states = int(sum(picked[c].order * len(s.links) for c, s in zip(cols[v], P.slots)))
        own_sel = own[v] if own is not None else None
        gaps[v] = RobustGap(names[v], states,
                            own_sel.added_states if own_sel else -1,
                            float(parts[j].max()), own_sel.max_error if own_sel else math.nan,
                            bool(parts[j].max() <= P.tolerance),
                            {c: (float(m), float(f))
                             for c, m, f in zip(P.channels, parts[j], at_parts[j])})
    worst = max(range(len(problems)), key=lambda v: gaps[v].max_error / problems[v].tolerance)
    if winner is not None:
        for a in {a.name: a for a in picked}.values():
            if getattr(a, "rhp_poles", 0):
                warnings.append(f"{a.name} has {a.rhp_poles} right-half-plane pole(s): the "
                                "approximated system cannot be integrated in time as is")
    return RobustSelection(
        choices=choices, added_states=int(sum(c.added_states for c in choices)),
        feasible=winner is not None, max_error=float(max(g.max_error for g in gaps)),
        worst_variant=names[worst], gaps=tuple(gaps), evaluated=evaluated, searched_from=start,
        searched_up_to=searched_up_to, elapsed_s=time.perf_counter() - t0,
        warnings=tuple(warnings))


# --- running ----------------------------------------------------------------------------------
@contextmanager
def _parallel(backend: str, scheduler: str | None):
    """joblib backend context; for ``dask`` a ``distributed.Client`` on ``scheduler`` (or the
    current default client), closed afterwards when we opened it."""
    import joblib

    if backend not in BACKENDS:
        raise InputError(f"--backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if backend != "dask":
        if scheduler:
            raise InputError("--scheduler needs --backend dask")
        with joblib.parallel_config(backend=backend):
            yield
        return
    try:
        from distributed import Client, get_client
    except ImportError:
        raise InputError("--backend dask needs dask.distributed (pip install 'selector[dask]')") \
            from None
    client, own = None, False
    if scheduler:
        try:
            client, own = Client(scheduler, timeout="10s"), True
        except Exception as exc:           # refused, timed out, bad address: one line
            raise InputError(f"--scheduler {scheduler}: cannot connect to the Dask scheduler: "
                             f"{exc}") from None
    else:
        try:
            client = get_client()
        except ValueError:
            raise InputError("--backend dask needs --scheduler ADDRESS (or a running "
                             "distributed.Client)") from None
    try:
        with client.as_current(), joblib.parallel_config(backend="dask"):
            yield
    finally:
        if own:
            client.close()


@dataclass(frozen=True)
class BatchResult:
    """One selection per variant and the robust selection; JSON, CSV and the stdout table."""

    variants: tuple[VariantResult, ...]
    robust: RobustSelection
    settings: Settings
    sweep: str | None = None
    elapsed_s: float = 0.0
    jobs: int = 1
    backend: str = "loky"

    def to_dict(self) -> dict:
        gaps = {g.name: g for g in self.robust.gaps}
        return {"sweep": self.sweep, "settings": self.settings.to_dict(),
                "variants": [{"name": v.name, "values": dict(v.values), **v.selection.to_dict(),
                              "robust": gaps[v.name].to_dict()} for v in self.variants],
                "robust": self.robust.to_dict(), "elapsed_s": self.elapsed_s,
                "jobs": self.jobs, "backend": self.backend}

    def to_json(self, path=None) -> str:
        text = json.dumps(self.to_dict(), indent=2)
        if path is not None:
            with open(path, "w") as fh:
                fh.write(text + "\n")
        return text

    def to_csv(self, path=None) -> str:
        """One row per variant: varied values, own selection, the robust set's cost and error."""
        keys = list(dict.fromkeys(k for v in self.variants for k in v.values))
        delays = [c.delay for c in self.robust.choices]
        gaps = {g.name: g for g in self.robust.gaps}
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["variant", *keys, *(f"own:{d}" for d in delays), "own_added_states",
                    "own_max_error", "own_feasible", "robust_added_states", "extra_states",
                    "robust_max_error", "robust_feasible"])
        for v in self.variants:
            s, g = v.selection, gaps[v.name]
            names = s.names
            w.writerow([v.name, *(v.values.get(k, "") for k in keys),
                        *(names.get(d, "") for d in delays), s.added_states,
                        repr(float(s.max_error)), s.feasible, g.added_states, g.extra_states,
                        repr(float(g.max_error)), g.feasible])
        text = buf.getvalue()
        if path is not None:
            with open(path, "w", newline="") as fh:
                fh.write(text)
        return text

    def format(self) -> str:
        from .report import _table, pct

        r = self.robust
        gaps = {g.name: g for g in r.gaps}
        tol = self.variants[0].selection.tolerance
        s0 = self.variants[0].selection
        out = [f"{len(self.variants)} variant(s)" + (f" of {self.sweep}" if self.sweep else "")
               + f"; band (0, {s0.fmax_hz:g}] Hz, tolerance {pct(tol)}, metric {s0.metric}", ""]
        rows = []
        for v in self.variants:
            s, g = v.selection, gaps[v.name]
            rows.append([v.name, ", ".join(f"{k}={a}" for k, a in s.names.items()),
                         str(s.added_states), pct(s.max_error) + ("" if s.feasible else " (!)"),
                         pct(g.max_error), f"+{g.extra_states}"])
        out += _table(["variant", "own minimal set", "states", "max error", "robust error",
                       "extra states"], rows)
        out.append("")
        head = "robust selection" if r.feasible else "robust selection INFEASIBLE; best found"
        out.append(f"{head}: {r.added_states} added states, max error {pct(r.max_error)} "
                   f"(worst variant {r.worst_variant})")
        out += _table(["delay", "approximant", "order", "links", "states"],
                      [[c.delay, c.approximant, str(c.order), str(c.links), str(c.added_states)]
                       for c in r.choices])
        notes = list(r.warnings) + [f"{v.name}: {w}" for v in self.variants
                                    for w in v.selection.warnings]
        if notes:
            out += [""] + [f"warning: {n}" for n in notes]
        return "\n".join(out)


def run_batch(variants: Sequence[Variant], settings: Settings | None = None, *,
              jobs: int | None = None, backend: str = "loky", scheduler: str | None = None,
              cache: str | os.PathLike | None = None, progress: bool = False,
              sweep: str | None = None) -> BatchResult:
    """Every variant's own selection (in parallel) and the robust selection.

    Parameters
    ----------
    variants : sequence of Variant
        :func:`selector.sweep.read_sweep` ``.variants`` or
        :func:`selector.sweep.variants_from_files`.
    settings : Settings
    jobs : int, optional
        Parallel workers (joblib ``n_jobs``); default all cores.
    backend : {"loky", "threading", "dask"}
        ``dask``: joblib's dask backend on the cluster of ``scheduler`` (an address such as
        ``tcp://host:8786``), or on the current ``distributed.Client`` when not given.
    cache : path, optional
        :class:`joblib.Memory` directory of the exact-reference solves (kept); default a
        temporary directory for this run.
    progress : bool
        tqdm bars on stderr.

    Raises
    ------
    SelectorError
        A variant's model or settings are bad (the message names the variant).
    """
    from joblib import Parallel, delayed

    settings = settings or Settings()
    if not variants:
        raise InputError("no variants: give engine files or --sweep")
    jobs = -1 if jobs is None else int(jobs)
    if jobs == 0 or jobs < -1:
        raise InputError(f"--jobs must be >= 1 (or -1: all cores), got {jobs}")
    t0 = time.perf_counter()
    tmp = None
    if cache is None:
        tmp = tempfile.TemporaryDirectory(prefix="selector-cache-")
        cache = tmp.name
    solve = CachedSolve(os.fspath(cache))
    try:
        with _parallel(backend, scheduler):
            tasks = (delayed(select_variant)(v, settings, solve) for v in variants)
            gen = Parallel(n_jobs=jobs, return_as="generator")(tasks)
            if progress:
                from tqdm import tqdm
                gen = tqdm(gen, total=len(variants), desc="variants", unit="variant",
                           file=sys.stderr, leave=False)
            results = list(gen)
        for r in results:
            if isinstance(r, _Failure):
                _raise(r)
        problems = [settings.problem(r.engine(), solve=solve) for r in results]
        robust = robust_search(problems, [r.name for r in results],
                               [r.selection for r in results], budget=settings.budget,
                               progress=progress)
    finally:
        if tmp is not None:
            tmp.cleanup()
    return BatchResult(tuple(results), robust, settings, sweep=sweep,
                       elapsed_s=time.perf_counter() - t0,
                       jobs=jobs if jobs > 0 else (os.cpu_count() or 1), backend=backend)
