"""What every search algorithm takes and returns: :class:`Limits` and :class:`Outcome`.

An algorithm is an object with a ``name`` and ``run(problem, limits, *, progress=False) ->
Outcome`` (pymoo's ``minimize(problem, algorithm, termination)``); ``problem`` follows the
protocol of :class:`selector.selection.problem.Problem` (single engine) and
:class:`selector.selection.robust.RobustProblem` (many variants).  The outcome is raw -- rows of
candidate indices, refined errors, bounds -- and :func:`selector.selection.select` turns it into
a :class:`~selector.selection.result.Selection`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ...errors import InputError
from ..result import ParetoPoint

__all__ = ["Algorithm", "Limits", "Outcome", "STOPPED_BY", "DEFAULT_TIME_LIMIT", "stop_warning",
           "level_range"]

#: Default wall-time limit of a search from the command line, seconds.
DEFAULT_TIME_LIMIT = 60.0

#: Why a search ended: ran its course, wall-time limit, combination budget.
STOPPED_BY = ("none", "time", "budget")


@dataclass(frozen=True)
class Limits:
    """How long a search may run.

    Attributes
    ----------
    time_limit : float or None
        Wall-time limit, seconds (None: none).
    budget : int or None
        Most combinations scored by an exact scan (None: no cap).
    run_limit : float or None
        The limit of the whole run ``time_limit`` is the search's share of (None: the same);
        :func:`stop_warning` names both.
    """

    time_limit: float | None = None
    budget: int | None = None
    run_limit: float | None = None

    def __post_init__(self):
        t, b = self.time_limit, self.budget
        if t is not None and not (isinstance(t, (int, float)) and t > 0 and t < float("inf")):
            raise InputError(f"time_limit must be a positive number of seconds, got {t!r}")
        if b is not None and not (isinstance(b, int) and not isinstance(b, bool) and b >= 1):
            raise InputError(f"budget must be a whole number >= 1, got {b!r}")


@dataclass(frozen=True, eq=False)
class Outcome:
    """The raw result of a search algorithm.

    Attributes
    ----------
    row : ndarray of int or None
        The answer (feasible) or the best combination found (not feasible); None when nothing
        was scored.
    per_channel, at_hz : ndarray
        Refined maxima of the row's error per channel (of the problem's evaluator), and where.
    feasible : bool
        ``row`` meets the tolerance (and the problem's second criterion).
    lower_bound : int
        Proven: no feasible combination costs fewer added states.
    lower_bound_reason : str
        How ``lower_bound`` was proven (e.g. ``"levels 0-6 exhausted"``, or ``auto``'s
        ``"LP relaxation of the first-order gains (41 of 747 frequencies)"``).
    pareto : tuple of ParetoPoint
        Fewest added states per error level, from the levels or sets examined.
    evaluated : int
        Combinations scored.
    searched_up_to : int or None
        Every combination of at most this cost was decided (None: every level).
    stopped_by : {"none", "time", "budget", "workers"}
        ``workers``: the scan lost its workers (a cluster's scheduler or every worker gone, or
        a worker killed repeatedly); the levels completed before stay proven.
    warnings : tuple of str
    """

    row: np.ndarray | None
    per_channel: np.ndarray
    at_hz: np.ndarray
    feasible: bool
    lower_bound: int
    lower_bound_reason: str
    pareto: tuple[ParetoPoint, ...] = ()
    evaluated: int = 0
    searched_up_to: int | None = None
    stopped_by: str = "none"
    warnings: tuple[str, ...] = ()


def level_range(first: int, last: int) -> str:
    """``"levels 0-6"``, or ``"level 7"`` when the range is one level (in the bounds' reasons).

    Examples
    --------
    >>> level_range(0, 6), level_range(7, 7)
    ('levels 0-6', 'level 7')
    """
    return f"level {first}" if first == last else f"levels {first}-{last}"


def stop_warning(stopped_by: str, limits: Limits, searched_up_to: int, by: str = "",
                 lost: str = "") -> str:
    """The one line of a search cut short by its limit: which limit, and up to which cost every
    combination was checked (``by``: who shared the limit, e.g. auto's three stages; ``lost``:
    for ``stopped_by="workers"``, how the workers were lost).

    Examples
    --------
    >>> stop_warning("time", Limits(time_limit=3), 5)
    'search stopped at the time limit of 3 s: every combination with at most 5 added states was checked, larger ones were not'
    >>> stop_warning("time", Limits(time_limit=6.21, run_limit=10), 2)[:73]
    'search stopped at the time limit of 10 s (its share 6.2 s; the rest: buil'
    >>> stop_warning("workers", Limits(), 4, lost="the scheduler went away")
    'search stopped when it lost its workers (the scheduler went away): every combination with at most 4 added states was checked, larger ones were not'
    """
    plural = "" if searched_up_to == 1 else "s"     # (output.format.added is a layer above)
    done = (f"every combination with at most {searched_up_to} added state{plural} was checked, "
            "larger ones were not" if searched_up_to >= 0 else "no combination was checked")
    by = f" ({by})" if by else ""
    if stopped_by == "workers":
        return f"search stopped when it lost its workers{f' ({lost})' if lost else ''}{by}: {done}"
    what = f"the budget of {limits.budget} combinations" if stopped_by == "budget" \
        else f"the time limit of {limits.time_limit:g} s"
    if stopped_by != "budget" and limits.run_limit is not None \
            and limits.run_limit != limits.time_limit:
        what = (f"the time limit of {limits.run_limit:g} s (its share {limits.time_limit:.2g} s; "
                "the rest: building the problem, then the stability verdict and the "
                "comparisons)")
    return f"search stopped at {what}{by}: {done}"


class Algorithm(Protocol):
    """A search algorithm on a selection problem."""

    name: str

    def run(self, problem, limits: Limits, *, progress: bool = False) -> Outcome:
        ...
