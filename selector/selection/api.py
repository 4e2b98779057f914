"""``select(engine, spec, algorithm) -> Selection``: the minimal-order approximant set (paper §4).

For every delay (or link) one candidate approximant; a combination costs ``sum(order x links)``
added states; the answer is the cheapest combination whose gain error is within the tolerance
on every channel over ``(0, fmax]`` (ties: the smaller error), found by a search algorithm
(:mod:`selector.selection.algorithms`) on the :class:`~selector.selection.problem.Problem`.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from .. import clock
from ..errors import InputError, SettingError
from ..model import Engine
from ..progress import as_progress
from ..spec import ScoringSpec, percent_text
from .algorithms import Limits, make
from .candidates import rhp_warnings
from .comparisons import Comparisons, compare, gas_path_rules
from .ground import ground_warnings
from .problem import Problem
from .result import Selection

__all__ = ["select", "set_warnings", "AFTER_SHARE", "SEARCH_MIN_SHARE", "AFTER_MIN_SHARE"]

#: Share of ``--time-limit`` kept for the phases after the search (the exact model's
#: stability verdict, the comparisons): the search gets the limit less the time the problem
#: took to build and less this share.
AFTER_SHARE = 0.15

#: The search gets at least this share of the limit, however long building the problem took.
SEARCH_MIN_SHARE = 0.1

#: Least share of the limit the stability verdict and the comparisons each get when the
#: phases before them used up the limit (a search overruns by up to one scoring step).
AFTER_MIN_SHARE = {"stability verdict": 0.1, "comparisons": 0.05}


def failure_line(max_error: float, tolerance: float, verdicts: dict) -> str:
    """One line naming the criteria an infeasible selection's best set fails, and by how much.

    Examples
    --------
    >>> failure_line(0.0524, 0.05, {})
    'gain criterion fails: max gain error 5.24 % > tolerance 5.00 % (by 0.24 points)'
    """
    pct = percent_text
    if max_error <= tolerance:
        parts = [f"gain criterion met (max gain error {pct(max_error)} <= {pct(tolerance)})"]
    else:
        by = f" (by {100 * (max_error - tolerance):.2f} points)" if math.isfinite(max_error) \
            else ""
        parts = [f"gain criterion fails: max gain error {pct(max_error)} > tolerance "
                 f"{pct(tolerance)}{by}"]
    parts += [v["message"] for v in verdicts.values() if not v.get("ok")]
    return "; ".join(parts)


def set_warnings(problem: Problem, picked, gain_error) -> list[str]:
    """What a selection says of its set beside the errors: the exact model's stability warning,
    the ground warnings of the gain error (a channel whose gain is near zero) and the
    approximants with right-half-plane poles.

    Parameters
    ----------
    problem : Problem
    picked : sequence of approximants
        One per slot.
    gain_error : mapping
        :meth:`Problem.gain_error` of the set.

    Examples
    --------
    >>> from selector.selection import Problem
    >>> P = Problem(engine, spec)                  # the gas generator, (0, 50] Hz, 5 %
    >>> row = [0, 0]                               # both delays dropped ("none")
    >>> per, at = P.evaluator.refine(row)
    >>> per.round(3)                               # far beyond the tolerance
    array([0.785, 0.671])
    >>> set_warnings(P, P.picked(row), P.gain_error(per, at))   # but nothing to warn about
    []
    """
    out = []
    stability = problem.exact_stability        # NOT DECIDED when cut at the time limit
    if stability.warning:
        out.append(stability.warning)
    ev = problem.evaluator
    out += ground_warnings(ev.f_hz, {c: ev.We[:, i] for i, c in enumerate(ev.channels)},
                           gain_error, floor=problem.spec.floor)
    return out + rhp_warnings(picked)


def select(target: Engine | Problem, spec: ScoringSpec | None = None, algorithm="auto", *,
           limits: Limits = Limits(), comparisons: Comparisons | None = Comparisons(),
           progress=False, accept=None, criteria=()) -> Selection:
    """The combination with the fewest added states whose gain error is within tolerance.

    Parameters
    ----------
    target : Engine or Problem
        The engine (its problem is built from ``spec``), or a problem built already.
    spec : ScoringSpec, optional
        What is scored; default the engine file's ``selection:`` settings
        (:meth:`ScoringSpec.for_engine`).  Not with a Problem (it has its own).
    algorithm : str or algorithm object
        ``"auto"``, ``"levels"`` or an object of :mod:`selector.selection.algorithms`.
    limits : Limits
        Wall-time limit and combination budget.
    comparisons : Comparisons or None
        Also score the paper's comparison choices (all-``none``, all-``P1,1``, all-``T0,1``,
        the per-delay preliminary choice); None: skip them.
    progress : Progress or bool
        Reports the band fits and the search (:class:`selector.progress.Progress`; ``True``:
        a bar on stderr in a terminal) and records their wall times.
    accept : callable, optional
        A second acceptance criterion ``accept(selection_map) -> bool`` (e.g. the spectrum's
        modes check), asked of gain-feasible combinations in order of increasing error; when it
        rejects all of a level the search goes on to the next.  Replaces the spec's criteria.
    criteria : sequence of (str, callable), optional
        Further named criteria asked after the spec's (:class:`~.problem.Problem`).

    Returns
    -------
    Selection
        ``feasible=False`` (with the best combination found) when none passes.

    Notes
    -----
    ``limits.time_limit`` bounds the whole selection: building the problem (grid solve, band
    fits), the search, the exact stability verdict and the comparisons share it.  A problem
    not built within the limit raises :class:`~selector.errors.SettingError` (of
    ``time_limit``); the exact verdict the stability agreement needs before the search takes
    at most :data:`~.problem.VERDICT_SHARE` of the time left (NOT DECIDED when cut).  The
    search gets what building the problem left, less :data:`AFTER_SHARE` of the limit (at
    least :data:`SEARCH_MIN_SHARE` of it); the verdict and the comparisons run until the limit
    (at least their :data:`AFTER_MIN_SHARE` of it each) and are cut there, with a warning
    naming the phase and what it leaves unproven.  A dense eigenvalue computation that cannot
    end in the time left is not started (:func:`selector.linalg.check_eig_time`).  The whole
    selection thus ends within about ``1.15 x`` the limit, plus the overrun of the search's
    last step.

    Examples
    --------
    >>> from selector.model import load_engine
    >>> from selector.spec import ScoringSpec
    >>> eng = load_engine("engines/staged_combustion.yaml")
    >>> sel = select(eng, ScoringSpec.for_engine(eng, tolerance=0.05))
    >>> sel.added_states, round(sel.max_error, 4)
    (7, 0.0331)
    """
    t0 = time.perf_counter()
    progress = as_progress(progress)        # one recorder: the fits' and the search's timings
    if isinstance(target, Problem):
        if spec is not None or accept is not None or criteria:
            raise InputError("select(): a Problem carries its own spec and criteria")
        problem = target
    else:
        phase = "problem (grid solve, band fits)"
        try:
            with progress.task(phase), clock.within(limits.time_limit, phase):
                problem = Problem(target, spec if spec is not None
                                  else ScoringSpec.for_engine(target), accept=accept,
                                  progress=progress, criteria=tuple(criteria))
        except clock.TimeUp:
            raise SettingError("time_limit", f"{limits.time_limit:g} s ran out while the problem "
                               f"was built (the exact grid solve of {target.n_variables} "
                               "variables, the band fits, the exact references its criteria "
                               "need): nothing was scored; give a longer time limit") from None
    engine = problem.engine
    algo = make(algorithm)
    limit = limits.time_limit
    end = None if limit is None else t0 + limit
    if limit is not None:
        built = time.perf_counter() - t0
        search = max(SEARCH_MIN_SHARE * limit, limit - built - AFTER_SHARE * limit)
        limits = Limits(time_limit=search, budget=limits.budget, run_limit=limit)
    outcome = algo.run(problem, limits, progress=progress)
    if outcome.row is None:
        # the algorithm found no set to show (an upper-bound search that found nothing feasible
        # in its time): the cheapest combination, scored, is the best found
        row = np.zeros(len(problem.slots), int)
        per, at = problem.evaluator.refine(row)
        outcome = dataclasses.replace(outcome, row=row, per_channel=per, at_hz=at,
                                      feasible=False)
    # no note on the fits' time: the text report must not depend on timing; the time per
    # phase is in ``progress.timings`` (the CLI's -v)
    warnings = list(outcome.warnings)
    row, per, at = outcome.row, outcome.per_channel, outcome.at_hz
    spec = problem.spec
    gain_error = problem.gain_error(per, at)
    def left(phase):
        if end is None:
            return None
        return max(end - time.perf_counter(), AFTER_MIN_SHARE[phase] * limit)
    with progress.task("stability verdict"), \
            clock.within(left("stability verdict"), "stability verdict"):
        warnings += set_warnings(problem, problem.picked(row), gain_error)
    verdicts = problem.verdicts(row)    # the further criteria on the set shown
    failure = "" if outcome.feasible else failure_line(float(per.max()), spec.tolerance,
                                                       verdicts)
    compared = ()
    if comparisons is not None:
        with progress.task("comparisons"), clock.within(left("comparisons"), "comparisons"):
            compared = compare(problem, comparisons, warnings)
    return Selection(
        engine=engine.name, source=str(engine.source), spec=spec, choices=problem.choices(row),
        feasible=outcome.feasible, max_error=float(per.max()),
        gain_error=gain_error, base_states=int(np.linalg.matrix_rank(engine.D)),
        pareto=outcome.pareto, evaluated=outcome.evaluated, elapsed_s=time.perf_counter() - t0,
        exhaustive=bool(getattr(algo, "exhaustive", False)),
        searched_up_to=outcome.searched_up_to, comparisons=compared,
        gas_paths=gas_path_rules(engine, spec.fmax), warnings=tuple(warnings),
        algorithm=algo.name, lower_bound=outcome.lower_bound,
        lower_bound_reason=outcome.lower_bound_reason, stopped_by=outcome.stopped_by,
        failure=failure, criteria=verdicts)
