"""``auto``: the exact scan where it can finish; otherwise an upper-bound search beside it.

1. *Probe*: the exact level scan (:class:`.level_scan.LevelScan`) up to a number of scored
   combinations and a share of the time limit.  A small problem ends here, with exactly the
   level scan's answer.
2. *Upper bound*: the upper-bound search (:class:`.milp.Milp`) finds a cheap feasible set, every
   answer verified exactly.
3. *Lower bound*: the exact tree scan (:class:`.tree_scan.TreeScan`) proves the levels above
   the probe's, up to one below the upper bound's cost.  If it finds a feasible set there, that
   is the answer, proven minimal; if it exhausts them, the upper bound is proven minimal (in
   added states: the set's error is the upper-bound search's, not necessarily the smallest
   among the sets of that cost); if the time runs out first, the answer is the upper bound,
   with the lower bound and the gap.
4. *Relaxation*: when the probe did not decide, the LP relaxation of the first-order gains
   (:mod:`selector.selection.relaxation`: one small LP or a few, 0.3-3 s at 13-40 delays, at
   most about a tenth of the time the probe leaves) gives a lower bound of its own, proven
   without enumeration; the reported lower bound is the larger of it and the exhausted
   levels', with that one's reason, and an LP it certifies infeasible proves that no
   combination meets the tolerance (the search ends there).  A relaxation bound above
   the answer's cost would contradict its proof: it is an internal error, never reported.

The time limit is shared: the probe gets at most a quarter (many delays make even the first
levels slow to score), the upper-bound search at most two thirds of what the probe leaves (it
returns as soon as none of its steps improves, and each level the tree scan adds costs several
times the one before, so the gap narrows more from the upper side), the tree scan the rest.

With two workers or more (:class:`~.parallel.Workers`: local jobs, or a Dask cluster) steps
2 and 3 run *at the same time*: the upper-bound search on a worker of its own (one more
process, or a task of the cluster) for at most the time the probe leaves (it returns when its
steps stop improving), the tree scan's blocks on all the workers;
when the upper bound arrives, the tree scan stops below its cost (a level it was scanning at
or above it is abandoned, not reported).  The proof is the same; when the tree scan reaches
the upper bound's level first, the answer is that level's winner (the smallest refined error
among its sets, proven minimal) and the upper-bound search is stopped.
"""

from __future__ import annotations

import time

import numpy as np

from ...errors import InputError
from ...executor import RETRIES, worker_lost
from .base import Limits, Outcome, level_range, stop_warning
from .level_scan import LevelScan
from .milp import Milp
from .parallel import SERIAL, Workers, beside
from .tree_scan import TreeScan

__all__ = ["Auto"]

#: Combinations the probe may score before the upper-bound search starts.
PROBE_ROWS = 400_000

#: Share of the time limit the probe may take.
PROBE_SHARE = 0.25

#: Share of the time left after the probe that the upper-bound search may take.
UPPER_SHARE = 2.0 / 3.0

#: Share of the time left after the probe that the relaxation bound may take.
RELAX_SHARE = 0.1


class Auto:
    """The default search (module docstring).

    Parameters
    ----------
    start : int
        Levels below it are known to be infeasible (a robust problem's variants proved them).
    probe_rows : int
        Combinations the exact probe may score.
    upper : algorithm, optional
        The upper-bound search (default :class:`.milp.Milp`).
    excluded_by : str, optional
        What proved the levels below ``start``.
    workers : Workers, optional
        Where the exact scans' blocks run, and with two or more, the upper-bound search beside
        them (module docstring); default inline, the three steps in turn.
    incumbent : mapping, optional
        Delay label -> approximant name of a feasible set known already (a resumed proof,
        :mod:`selector.selection.resume`): scored again here, it is the upper bound when it
        still passes (no upper-bound search then); one naming other delays or candidates, or
        costing less than ``start``, is refused (:class:`~selector.errors.InputError`).

    Examples
    --------
    >>> from selector.selection import select
    >>> sel = select(engine, spec, Auto())          # the gas generator, (0, 50] Hz, 5 %
    >>> sel.proven, sel.lower_bound, sel.gap
    (True, 6, 0)
    """

    name = "auto"

    def __init__(self, start: int = 0, probe_rows: int = PROBE_ROWS, upper=None,
                 excluded_by: str | None = None, workers: Workers = SERIAL, incumbent=None):
        self.start, self.probe_rows, self.excluded_by = int(start), int(probe_rows), excluded_by
        self.upper = Milp() if upper is None else upper
        self.workers, self.incumbent = workers, incumbent

    def _below(self, start: int) -> str | None:
        """What proved the levels below the tree scan's ``start``: the probe (an exact scan
        from ``self.start``), itself after ``excluded_by`` below ``self.start``."""
        if self.excluded_by is None or start <= self.start:
            return self.excluded_by
        return f"{self.excluded_by} and the exact scan of {level_range(self.start, start - 1)}"

    def run(self, problem, limits: Limits = Limits(), *, progress: bool = False) -> Outcome:
        t0 = time.perf_counter()

        def left():
            return None if limits.time_limit is None else \
                max(limits.time_limit - (time.perf_counter() - t0), 1e-3)

        # each step's share of the time, the run's limit named beside it (the progress bar)
        run = limits.run_limit if limits.run_limit is not None else limits.time_limit

        def share(time_limit, budget=None):
            return Limits(time_limit=time_limit, budget=budget, run_limit=run)

        probe_budget = self.probe_rows if limits.budget is None else \
            min(self.probe_rows, limits.budget)
        probe_time = None if limits.time_limit is None else PROBE_SHARE * limits.time_limit
        known = self._known(problem)
        ceiling = None if known is None else problem.cost(known.row) - 1
        if ceiling is not None and ceiling < self.start:       # proven minimal already
            return self._proven(known, self.start,
                                f"levels below {self.start} excluded by {self.excluded_by}"
                                if self.excluded_by else f"{level_range(0, self.start - 1)} exhausted",
                                ())
        probe = LevelScan(start=self.start, stop_at=ceiling, excluded_by=self.excluded_by,
                          workers=self.workers).run(
            problem, share(probe_time, probe_budget), progress=progress)
        if known is not None and probe.stopped_by == "none" and not probe.feasible:
            return self._proven(known, ceiling + 1, probe.lower_bound_reason, probe.pareto)
        if probe.stopped_by in ("none", "workers") or (probe.stopped_by == "budget" and
                                                       limits.budget is not None and
                                                       probe_budget == limits.budget):
            return probe            # decided, the user's own budget, or the workers lost
        start = probe.searched_up_to + 1
        rest = left()
        from ..relaxation import relaxation_bound    # only past the probe (a fast start, issue 22)
        relax = relaxation_bound(problem, time_limit=None if rest is None else RELAX_SHARE * rest)
        if relax is not None and relax.infeasible:   # proven: nothing meets the tolerance
            return Outcome(row=probe.row, per_channel=probe.per_channel, at_hz=probe.at_hz,
                           feasible=False, lower_bound=relax.lower_bound,
                           lower_bound_reason=relax.reason, pareto=probe.pareto,
                           evaluated=probe.evaluated, searched_up_to=None)
        budget = None if limits.budget is None else max(limits.budget - probe.evaluated, 1)
        if known is not None:                        # the upper bound is known: prove it
            ub = known
            lb = TreeScan(start=start, stop_at=ceiling, excluded_by=self._below(start),
                          stop_note=False, workers=self.workers).run(
                problem, share(left(), budget), progress=progress)
        else:
            with beside(self.workers) as side:
                if side is None:
                    ub, lb = self._in_turn(problem, share, left, start, budget, progress)
                else:
                    ub, lb = self._together(problem, side, share, left, start, budget,
                                            progress)
        evaluated = probe.evaluated + (ub.evaluated if ub is not None else 0) + lb.evaluated
        pareto = _merge(probe.pareto, lb.pareto, ub.pareto if ub is not None else ())
        # the tree scan's stop is stated against the user's limit, not its own share of it
        warnings = tuple(lb.warnings) + (tuple(ub.warnings) if ub is not None else ())
        if lb.stopped_by not in ("none", "workers"):    # (a lost scan said it already)
            warnings = (stop_warning(lb.stopped_by, limits, lb.searched_up_to,
                                     by="probe, upper-bound search and tree scan together"),) \
                + warnings
        if lb.feasible:                              # cheaper than the upper bound: minimal
            _consistent(relax, problem.cost(lb.row))
            return Outcome(row=lb.row, per_channel=lb.per_channel, at_hz=lb.at_hz, feasible=True,
                           lower_bound=lb.lower_bound, lower_bound_reason=lb.lower_bound_reason,
                           pareto=pareto, evaluated=evaluated, searched_up_to=lb.searched_up_to,
                           stopped_by="none", warnings=())
        lower = max(lb.lower_bound, probe.lower_bound)
        if ub is None:                               # stopped beside a winner: not needed
            ub = Outcome(row=None, per_channel=np.zeros(0), at_hz=np.zeros(0), feasible=False,
                         lower_bound=0, lower_bound_reason="")
        reason = lb.lower_bound_reason if lb.lower_bound >= probe.lower_bound \
            else probe.lower_bound_reason
        if relax is not None and relax.lower_bound > lower:
            if ub.feasible:
                _consistent(relax, problem.cost(ub.row))
            lower, reason = relax.lower_bound, relax.reason
        if ub.feasible:
            proven = lower >= problem.cost(ub.row)
            return Outcome(row=ub.row, per_channel=ub.per_channel, at_hz=ub.at_hz, feasible=True,
                           lower_bound=min(lower, problem.cost(ub.row)), lower_bound_reason=reason,
                           pareto=pareto, evaluated=evaluated,
                           searched_up_to=lb.searched_up_to,
                           stopped_by="none" if proven else lb.stopped_by,
                           warnings=() if proven else warnings)
        best = min((o for o in (probe, ub, lb) if o.row is not None),
                   key=lambda o: float(o.per_channel.max()), default=probe)
        return Outcome(row=best.row, per_channel=best.per_channel, at_hz=best.at_hz,
                       feasible=False, lower_bound=lower, lower_bound_reason=reason,
                       pareto=pareto, evaluated=evaluated, searched_up_to=lb.searched_up_to,
                       stopped_by=lb.stopped_by, warnings=warnings)

    def _proven(self, known, lower, reason, pareto) -> Outcome:
        """The known upper bound, every level below it proven infeasible (``reason``)."""
        return Outcome(row=known.row, per_channel=known.per_channel, at_hz=known.at_hz,
                       feasible=True, lower_bound=int(lower), lower_bound_reason=reason,
                       pareto=tuple(pareto), evaluated=known.evaluated,
                       searched_up_to=lower - 1)

    def _known(self, problem):
        """The ``incumbent`` as the upper bound's outcome, when it is still feasible here.

        A recorded proof holds for this problem's engine and settings, so its set names this
        problem's slots and candidates, and costs at least the recorded bound (``start``):
        anything else is a record that contradicts itself, refused in one line
        (:class:`~selector.errors.InputError`)."""
        if self.incumbent is None:
            return None
        where = f"{self.excluded_by}: " if self.excluded_by else ""
        labels = [slot.label for slot in problem.slots]
        unknown = sorted(set(self.incumbent) - set(labels))
        if unknown:
            raise InputError(f"{where}field 'proof.incumbent' names {unknown[0]!r}, not a delay "
                             f"of this engine ({', '.join(labels)})")
        row = []
        for label, cands in zip(labels, problem.slot_candidates):
            name = self.incumbent.get(label)
            at = next((i for i, a in enumerate(cands) if a.name == name or
                       name in getattr(a, "aliases", ())), None)
            if at is None:
                raise InputError(f"{where}field 'proof.incumbent' gives {label!r} "
                                 + ("no approximant" if name is None else
                                    f"{name!r}, not a candidate of this search"))
            row.append(at)
        row = np.array(row)
        if problem.cost(row) < self.start:
            raise InputError(f"{where}field 'proof.lower_bound' is {self.start}, above the "
                             f"{problem.cost(row)} added states of the set in field "
                             "'proof.incumbent': the record contradicts itself")
        per, at = problem.evaluator.refine(row)
        if not (per.max() <= problem.tolerance and problem.accept(row)):
            return None
        return Outcome(row=row, per_channel=per, at_hz=at, feasible=True, lower_bound=0,
                       lower_bound_reason="", evaluated=1)

    def _in_turn(self, problem, share, left, start, budget, progress):
        """Steps 2 and 3 in turn (one worker): the upper bound, then the tree scan below it
        (``share(time_limit, budget)``: a step's :class:`Limits`)."""
        rest = left()
        ub_time = None if rest is None else UPPER_SHARE * rest
        ub = self.upper.run(problem, share(ub_time), progress=progress)
        stop_at = problem.cost(ub.row) - 1 if ub.feasible else None
        proved = stop_at is not None and stop_at < start   # the probe already proves it minimal
        lb = TreeScan(start=start, stop_at=stop_at, excluded_by=self._below(start),
                      stop_note=False, workers=self.workers).run(
            problem, share(left(), None if proved else budget),
            progress=False if proved else progress)
        return ub, lb

    def _together(self, problem, side, share, left, start, budget, progress):
        """Steps 2 and 3 at the same time: the upper bound on a worker of its own, the tree
        scan's blocks on every worker, stopped below the upper bound's cost when it arrives."""
        pool, scan_workers = side
        # a cluster gets the problem scattered (not inside the task's graph); a process, pickled
        where = pool.scatter([problem])[0] if hasattr(pool, "scatter") else problem
        rest = left()
        deadline = None if rest is None else time.time() + rest
        task = {"future": pool.submit(_upper, self.upper, where, deadline), "tries": 0}
        retries = 0 if hasattr(pool, "scatter") else RETRIES   # a cluster reschedules itself
        got: dict = {}

        def again() -> bool:
            """The upper-bound search submitted again when its local worker was lost (killed,
            out of memory), at most :data:`~selector.executor.RETRIES` times, while time is
            left (waits for the search to finish)."""
            if not (_lost(task["future"]) and task["tries"] < retries and
                    (deadline is None or time.time() < deadline)):
                return False
            task["tries"] += 1
            task["future"] = pool.submit(_upper, self.upper, where, deadline)
            return True

        def ceiling():
            if "ub" not in got and task["future"].done() and not again():
                got["ub"] = _result(task["future"])
            ub = got.get("ub")
            return problem.cost(ub.row) - 1 if ub is not None and ub.feasible else None

        lb = TreeScan(start=start, excluded_by=self._below(start), stop_note=False,
                      workers=scan_workers, ceiling=ceiling).run(
            problem, share(left(), budget), progress=progress)
        if (lb.feasible or lb.stopped_by == "workers") and "ub" not in got:
            if lb.stopped_by == "workers" and task["future"].done():
                return _result(task["future"]), lb
            pool.stop()                 # proven (no upper bound needed), or the workers lost
            return None, lb
        while "ub" not in got:
            if not again():
                got["ub"] = _result(task["future"])
        return got["ub"], lb


def _lost(future) -> bool:
    """Whether the finished ``future`` was lost with its worker (not a result, not a bug)."""
    try:
        exc = future.exception()
    except KeyboardInterrupt:                   # Ctrl-C or SIGTERM while it waits: not a loss
        raise
    except BaseException as cancelled:          # a cancelled future raises it
        exc = cancelled
    return exc is not None and worker_lost(exc)


def _result(future) -> Outcome:
    """The upper-bound search's outcome from its worker; when that worker was lost, an outcome
    with nothing found that says so (the scan beside it goes on and reports its own levels)."""
    try:
        return future.result()
    except Exception as exc:
        if not worker_lost(exc):
            raise
        return Outcome(row=None, per_channel=np.zeros(0), at_hz=np.zeros(0), feasible=False,
                       lower_bound=0, lower_bound_reason="",
                       warnings=(f"the upper-bound search was lost with its worker "
                                 f"({type(exc).__name__}): no upper bound from it",))


def _consistent(relax, cost: int):
    """A relaxation bound above a verified set's cost contradicts its proof: an internal error
    (exit 4), never a reported bound."""
    if relax is not None and relax.lower_bound > cost:
        raise RuntimeError(f"internal error: the {relax.reason} proves {relax.lower_bound} "
                           f"added states, above the verified set's {cost}")


def _upper(upper, problem, deadline):
    """The upper-bound search on a worker (no progress bar there), until the wall-clock
    ``deadline`` (``time.time()``; its start-up on the worker counts)."""
    left = None if deadline is None else max(deadline - time.time(), 1e-3)
    return upper.run(problem, Limits(time_limit=left))


def _merge(*fronts):
    """One Pareto front from several: fewest states per error level, proven points first."""
    pts = sorted((p for f in fronts for p in f), key=lambda p: (p.added_states, p.max_error,
                                                                not p.proven))
    out = []
    for p in pts:
        if not out or p.max_error < out[-1].max_error:
            if out and out[-1].added_states == p.added_states:
                continue
            out.append(p)
    return tuple(out)
