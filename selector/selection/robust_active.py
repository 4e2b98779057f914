"""The robust search: search a few variants, verify the answer on all (issue 12).

A search that scores every combination on every variant needs every variant's evaluator
(megabytes per variant, built in one process).  But the answer is usually decided by a few
variants -- the most demanding ones.  :func:`select_robust_active` searches those (the *active
set* ``A``) and checks the answer on every other variant exactly (scenario generation, as in
robust optimization); :func:`select_robust` is the same search with every variant active (one
round over all of them):

1. ``A`` = the :data:`ACTIVE` most demanding variants by their own selections (infeasible
   first, then most added states, then the largest error: :attr:`.robust.RobustFrame.order`)
   and the first variant (a sweep's base or nominal engine, usually).
2. The robust search (:class:`~.algorithms.Auto` on the :class:`.robust.RobustProblem` of the
   variants of ``A``) in the frame of ALL the variants (:class:`.robust.RobustFrame`): the same
   union slots, links (costs) and candidates -- the ``B`` fits on the band shared by all
   variants, not by the active ones -- and the same first level ``max_v L_v`` over every
   covered variant's own bound (the argument of :mod:`.robust` holds for each variant, active
   or not).
3. The answer is scored on EVERY variant (``verify``: :func:`score_variant` on each, in
   parallel where the caller says so): the refined per-channel maxima :meth:`.robust.WorstCase.
   refine` gives for that variant (one candidate per slot: the same reference solve and grid,
   so the same numbers), the errors scaled as there.
4. If it fails on some variants, the :data:`GROW` worst (error over tolerance) join ``A`` and
   the search starts again at the level of its proven lower bound: a combination feasible on
   all variants is feasible on every subset, so a level proven infeasible on ``A`` (a
   relaxation: fewer constraints) is infeasible on all of them.  The cheaper levels are then
   "excluded by the variants' own searches and the exact search of levels ... on k of the N
   variants".

It ends when the answer passes on every variant (it is feasible, and minimal exactly when the
last subset search proved it minimal: a lower bound on a subset is one on all), when a subset
search finds no feasible combination (none exists on all either; proven as far as that search
went), or when the time limit or budget (:class:`~.algorithms.Limits`, shared by the rounds) is
used up (said in a warning, as the full search does).  Each round adds at least one variant,
so it ends.  Why the cost is the full search's whenever both are proven: the subset search's
minimal cost ``c_A`` is at most the full one ``c*`` (a relaxation), and the verified answer is
feasible on all, so ``c_A >= c*``; among sets of that cost it may pick another one (ties).  The
:class:`~.result.RobustSelection` is the full search's kind: the per-variant ``gaps`` (from the
verification), ``evaluated`` (summed over the rounds), ``searched_from`` (the frame's start),
``searched_up_to``, and ``searched_variants`` (the last search's) and ``rounds``.  The
process holds the evaluators of the searched variants only; the verification needs a variant's
engine, settings and reference solve, one at a time.

This module sits on the selection floor: it knows nothing of processes or clusters; the caller
(:mod:`selector.batch.stage2`) passes ``build`` (a variant's :class:`~.problem.Problem`) and
``verify`` (a set -> its :class:`.robust.VariantCheck` on every variant, e.g. on Dask workers:
:class:`selector.batch.stage2.Verification`); without ``verify`` every variant's problem scores
the set here.
"""

from __future__ import annotations

import math
import time
import weakref
from typing import Callable, Mapping, Sequence

import numpy as np

from ..analysis.agreement import stability_agreement
from ..errors import InputError, NumericalError
from ..model import Engine
from ..spec import ScoringSpec
from .algorithms import Auto, Limits
from .algorithms.base import level_range, stop_warning
from .candidates import rhp_warnings
from .evaluate import LowRankEvaluator, band_grid, slots_of
from .result import RobustChoice, RobustGap, RobustSelection
from .robust import RobustFrame, RobustProblem, VariantCheck, check_related

__all__ = ["ACTIVE", "GROW", "score_variant", "robust_selection", "select_robust_active",
           "select_robust"]

#: Variants in the first active set (the most demanding by their own selections), besides
#: the first variant.  Measured on 200 random variants of the staged engine (``bench_batch``):
#: 1 to 16 all passed the verification in the first round (4.4-5.4 s, verification on 2
#: workers); a failed round costs a verification of every variant, a few more variants
#: searched up front cost little.
ACTIVE = 4

#: Failing variants added to the active set per round (the worst first).
GROW = 4


def score_variant(engine: Engine, spec: ScoringSpec, selection: Mapping, *, solve=None,
                  evaluator: LowRankEvaluator | None = None) -> VariantCheck:
    """A set's refined per-channel error on one variant: the numbers its
    :class:`~.problem.Problem` evaluator's ``refine`` gives, from an evaluator with one
    candidate per slot (no other Δ tables, no fits).

    Parameters
    ----------
    engine : Engine
    spec : ScoringSpec
        The variant's (grid ``band_grid(fmax)``, metric, floor, reference, ``per_link``).
    selection : mapping
        ``{slot label: Approximant}`` (the robust set's objects, fitted ones included).
    solve : callable, optional
        The reference solve (:class:`selector.batch.runner.CachedSolve`).
    evaluator : LowRankEvaluator, optional
        The variant's problem evaluator when at hand: its reference solve is reused.

    Examples
    --------
    >>> from selector.approximants import approximant
    >>> check = score_variant(engine, spec, {"tau22": approximant("P2,2"),
    ...                                      "tau22r": approximant("P2,2")})
    >>> check.channels, round(check.max_error, 4), check.agrees
    (('W_GO', 'W_GF'), 0.0816, None)
    """
    slots = slots_of(engine, spec.per_link) if evaluator is None else evaluator.slots
    try:
        one = [[selection[s.label]] for s in slots]
    except KeyError as exc:
        raise InputError(f"no approximant given for delay {exc}") from None
    if evaluator is not None:
        ev = evaluator.with_candidates(one)
    else:
        ev = LowRankEvaluator(engine, band_grid(spec.fmax), slots, one,
                              reference=spec.reference_approximant, metric=spec.metric,
                              floor=spec.floor, solve=solve)
    per, at = ev.refine(np.zeros(len(slots), int))
    agreement = None
    if spec.stability and float(np.max(per)) <= spec.tolerance:    # asked of passing sets only
        verdict = _agreement(engine, spec.fmax)({s.key: selection[s.label] for s in slots})
        agreement = verdict.to_dict()
    return VariantCheck(tuple(ev.channels), per, at, agreement)


_AGREEMENT: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _agreement(engine: Engine, fmax: float):
    """The stability-agreement criterion of one variant, built once per engine object (its exact
    verdict is computed once, however many rounds verify a set there)."""
    per = _AGREEMENT.setdefault(engine, {})
    if fmax not in per:
        per[fmax] = stability_agreement(engine, fmax)
    return per[fmax]


def robust_selection(frame: RobustFrame, names: Sequence[str], picked, checks, *,
                     feasible: bool, evaluated: int, searched_up_to, warnings, t0: float,
                     searched_variants: int | None = None, rounds: int = 1,
                     lower_bound: int = 0, lower_bound_reason: str = "nothing proven"
                     ) -> RobustSelection:
    """The :class:`RobustSelection` of a set (``picked``: one approximant per union slot of
    ``frame``) from its :class:`.robust.VariantCheck` on every variant of the frame;
    ``lower_bound`` (with what proved it) is the search's
    (:attr:`~.algorithms.base.Outcome.lower_bound`).

    Examples
    --------
    >>> import time
    >>> from selector.approximants import approximant
    >>> F = RobustFrame.of([P.slots for P in problems], [P.spec for P in problems], own)
    >>> picked = [approximant("P2,2") for _ in F.labels]
    >>> checks = [score_variant(P.engine, P.spec, dict(zip(F.labels, picked)),
    ...                         evaluator=P.evaluator) for P in problems]
    >>> r = robust_selection(F, names, picked, checks, feasible=True, evaluated=10,
    ...                      searched_up_to=5, warnings=[], t0=time.perf_counter())
    >>> r.added_states, round(r.max_error, 4), r.proven
    (6, 0.0971, False)
    """
    warnings = list(warnings)
    own = frame.own
    choices = tuple(RobustChoice(lab, a.name, a.order, int(k), a.order * int(k), a)
                    for lab, a, k in zip(frame.labels, picked, frame.links))
    gaps = []
    for v, chk in enumerate(checks):
        states = int(sum(picked[c].order * int(k)
                         for c, k in zip(frame.cols[v], frame.slot_links[v])))
        own_sel = own[v] if own is not None else None
        err = chk.max_error
        gaps.append(RobustGap(names[v], states, own_sel.added_states if own_sel else -1,
                              err, own_sel.max_error if own_sel else math.nan,
                              bool(err <= frame.tolerances[v]),
                              {c: (float(m), float(f))
                               for c, m, f in zip(chk.channels, chk.per_channel, chk.at_hz)}))
    worst = max(range(len(gaps)), key=lambda v: gaps[v].max_error / frame.tolerances[v])
    if feasible:
        warnings += rhp_warnings(picked)
    return RobustSelection(
        choices=choices, added_states=int(sum(c.added_states for c in choices)),
        feasible=bool(feasible), max_error=float(max(g.max_error for g in gaps)),
        worst_variant=names[worst], gaps=tuple(gaps), evaluated=int(evaluated),
        searched_from=frame.start, searched_up_to=searched_up_to,
        elapsed_s=time.perf_counter() - t0, warnings=tuple(warnings),
        searched_variants=searched_variants, rounds=int(rounds),
        lower_bound=int(lower_bound), lower_bound_reason=lower_bound_reason)


#: What a robust result shows when its search scored no combination (:func:`worst_own`).
SHOWN_OWN = "shown: the own best set of the variant with the largest error"


def hopeless_warning(names: Sequence[str], hopeless: Sequence[int]) -> str:
    """The warning of a robust search that some variant makes hopeless
    (:attr:`.robust.RobustFrame.hopeless`)."""
    return (f"variant(s) {', '.join(names[v] for v in hopeless)} have no feasible set at all: "
            "no robust set exists; shown: the worst variant's best set")


def worst_own(own) -> int:
    """The variant whose own best set is shown when the search scored no combination: the
    one with the largest error (an InputError without own selections: nothing to show)."""
    if own is None:
        raise InputError("robust search: the budget does not cover a single level")
    return max(range(len(own)), key=lambda v: own[v].max_error)


def round_warnings(out, rounds: int, limits: Limits) -> list[str]:
    """A robust search round's warnings (:class:`~.algorithms.base.Outcome`): a stop is the
    robust search's, stated against the user's ``limits`` (after several rounds, for all of
    them together)."""
    got = []
    for w in out.warnings:
        if not w.startswith("search stopped"):
            got.append(w)
        elif rounds == 1:
            got.append("robust " + w)
        else:
            got.append("robust " + stop_warning(out.stopped_by, limits, out.searched_up_to,
                                                by=f"{rounds} rounds of the active-set search "
                                                   "together"))
    return got


def _excluded(start: int, level: int, k: int, n: int) -> str:
    """What proved the levels below ``level`` (honest about the subset)."""
    own = "the variants' own searches"
    if level <= start:
        return own
    subset = f"the exact search of {level_range(start, level - 1)} on {k} of the {n} variants"
    return f"{own} and {subset}" if start > 0 else subset


def select_robust_active(frame: RobustFrame, names: Sequence[str],
                         build: Callable[[int], object],
                         verify: Callable[[Mapping], Sequence[VariantCheck]] | None = None, *,
                         limits: Limits = Limits(), progress=False, active: int = ACTIVE,
                         grow: int = GROW, pool=None, criterion=None) -> RobustSelection:
    """The robust selection by the active-set search (module docstring).

    Parameters
    ----------
    frame : RobustFrame
        Of ALL the variants (:meth:`.robust.RobustFrame.of`, with their own selections).
    names : sequence of str
    build : callable
        ``build(v)`` -> variant ``v``'s :class:`~.problem.Problem` (asked for the active ones).
    verify : callable, optional
        ``verify({label: Approximant})`` -> the set's :class:`.robust.VariantCheck` on every
        variant, in order (:class:`selector.batch.stage2.Verification`: in parallel); default
        :func:`score_variant` of every variant's problem (``build``), in this process.
    limits : Limits
        For the whole search (every round).
    progress : Progress or bool
    active, grow : int
        First active set's size (besides the first variant), variants added per round.
    pool : optional
        Scores the subset search's rows in parallel slices (:class:`.robust.WorstCase`).
    criterion : callable, optional
        A criterion of the set as a whole (:class:`.robust.RobustProblem`), asked of the rows
        the search accepts.

    Returns
    -------
    RobustSelection

    Examples
    --------
    >>> F = RobustFrame.of([P.slots for P in problems], [P.spec for P in problems], own)
    >>> r = select_robust_active(F, names, problems.__getitem__, active=1)
    >>> r.added_states, r.searched_variants, r.proven
    (6, 2, True)
    >>> r.added_states == select_robust(problems, names, own).added_states
    True
    """
    if active < 1 or grow < 1:
        raise InputError(f"active and grow must be >= 1, got {active} and {grow}")
    t0 = time.perf_counter()
    n = len(names)
    own = frame.own
    warnings = list(frame.warnings)
    labels = frame.labels
    if verify is None:
        def verify(selection):
            return [score_variant(P.engine, P.spec, selection, evaluator=P.evaluator)
                    for P in map(build, range(n))]

    def checked(picked):
        checks = list(verify(dict(zip(labels, picked))))
        if len(checks) != n:
            raise NumericalError(f"robust search: the verification scored {len(checks)} of "
                                 f"{n} variants")
        return checks

    def finish(picked, checks, feasible, evaluated, searched_up_to):
        return robust_selection(frame, names, picked, checks, feasible=feasible,
                                evaluated=evaluated, searched_up_to=searched_up_to,
                                warnings=warnings, t0=t0, rounds=rounds,
                                searched_variants=searched, lower_bound=bound[0],
                                lower_bound_reason=bound[1])

    rounds = searched = 0                        # searches run, variants of the last one
    bound = (0, "nothing proven")                # the last search's lower bound (on all)
    if frame.hopeless:
        warnings.append(hopeless_warning(names, frame.hopeless))
        picked = frame.own_picked(frame.hopeless[0])
        return finish(picked, checked(picked), False, 0, None)

    A = sorted(set(frame.order[:active]) | {0})
    level, evaluated = frame.start, 0
    last = None                                  # (picked, checks) of the last failed answer
    searched_up_to = frame.start - 1
    while True:
        spent = time.perf_counter() - t0
        left_time = None if limits.time_limit is None else limits.time_limit - spent
        left_budget = None if limits.budget is None else limits.budget - evaluated
        if rounds and ((left_time is not None and left_time <= 0) or
                       (left_budget is not None and left_budget < 1)):
            kind = "time" if left_time is not None and left_time <= 0 else "budget"
            warnings.append("robust " + stop_warning(kind, limits, level - 1,
                                                     by=f"{rounds} rounds of the active-set "
                                                        "search together"))
            picked, checks = last
            return finish(picked, checks, False, evaluated, level - 1)
        round_limits = limits if not rounds else Limits(time_limit=left_time,
                                                        budget=left_budget)
        rounds, searched = rounds + 1, len(A)
        R = RobustProblem([build(v) for v in A], [names[v] for v in A],
                          None if own is None else [own[v] for v in A],
                          pool=pool, frame=frame.restrict(A), criterion=criterion)
        out = Auto(start=level, excluded_by=_excluded(frame.start, level, len(A), n)).run(
            R, round_limits, progress=progress)
        evaluated += out.evaluated
        searched_up_to = out.searched_up_to
        # proven on a subset of the variants, so on all of them (module docstring)
        bound = (int(out.lower_bound), out.lower_bound_reason)
        if out.row is None or not out.feasible:
            warnings += round_warnings(out, rounds, limits)
            if out.row is not None:
                picked = R.picked(out.row)
            elif last is not None:               # the last round's answer (failed on some)
                return finish(*last, False, evaluated, searched_up_to)
            else:
                v = worst_own(own)
                warnings.append(SHOWN_OWN)
                picked = frame.own_picked(v)
            return finish(picked, checked(picked), False, evaluated, searched_up_to)
        picked = R.picked(out.row)
        checks = checked(picked)
        ratio = np.array([c.max_error / t for c, t in zip(checks, frame.tolerances)])
        failing = [int(v) for v in np.argsort(-ratio, kind="stable")
                   if checks[v].max_error > frame.tolerances[v]]
        failing += [v for v in range(n) if checks[v].agrees is False and v not in failing]
        if not failing:
            warnings += round_warnings(out, rounds, limits)
            return finish(picked, checks, True, evaluated, searched_up_to)
        new = [v for v in failing if v not in A][:grow]
        if not new:                              # an active variant failed its own check
            raise NumericalError(f"robust search: a set passed the search but not the "
                                 f"verification on variant '{names[int(failing[0])]}'")
        A = sorted(set(A) | set(new))
        level = max(level, int(out.lower_bound))
        last = (picked, checks)


def select_robust(problems: Sequence, names: Sequence[str],
                  own: Sequence | None = None, *, limits: Limits = Limits(),
                  progress=False, pool=None) -> RobustSelection:
    """The robust selection of variants' problems by :func:`select_robust_active` with every
    variant active: one search over all of them, its answer checked by every problem.

    Parameters
    ----------
    problems : sequence of Problem
        One per variant, built with the same candidate settings.
    names : sequence of str
    own : sequence of Selection, optional
        The variants' own selections (the order of screening, the first level).
    limits : Limits
    progress : Progress or bool
    pool : optional
        Scores rows in parallel slices (:class:`.robust.WorstCase`).

    Returns
    -------
    RobustSelection

    Examples
    --------
    >>> r = select_robust(problems, names, own)           # three gas-generator variants
    >>> r.feasible, r.added_states, r.proven
    (True, 6, True)
    """
    problems, names = list(problems), list(names)
    if not problems:
        raise InputError("no variants to select for")
    check_related([P.engine for P in problems], names)
    frame = RobustFrame.of([P.slots for P in problems], [P.spec for P in problems], own, names)
    return select_robust_active(frame, names, problems.__getitem__, limits=limits,
                                progress=progress, active=len(problems), pool=pool)
