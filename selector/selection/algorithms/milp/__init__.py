"""``milp``: the upper-bound search (sequential MILP, every proposal verified exactly).

One concept in a package: the state of a run (:mod:`.state`: :class:`State`,
:class:`MilpSettings`), the loop over it (:mod:`.search`), the MILP step (:mod:`.solve`), the
linear model of the error around a center (:mod:`.linear`), exact scoring (:mod:`.exact`) and
the exact neighbourhoods (:mod:`.descent`).  :class:`Milp` is the algorithm of the protocol:
it returns the cheapest exactly verified set the loop found within the time limit and proves
nothing about minimality (its lower bound is 0, "nothing proven"); :mod:`..auto` pairs it
with the exact tree scan for that.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ....progress import as_progress
from ...result import ParetoPoint
from ..base import Limits, Outcome

if TYPE_CHECKING:
    from .state import MilpSettings

__all__ = ["Milp", "DEFAULT_MILP_TIME"]

#: Time limit of the upper-bound search when the limits give none, seconds.
DEFAULT_MILP_TIME = 60.0


class Milp:
    """Sequential MILP on the linearized gain error, every proposal verified exactly.

    Parameters
    ----------
    seed : int
        Seeds its random choices (ties in the large-neighbourhood order, kicks).
    settings : MilpSettings, optional
        Tuning (defaults: what the scaling benchmark measured best).

    Examples
    --------
    >>> from selector.selection import select
    >>> sel = select(engine, spec, Milp())          # the gas generator, (0, 50] Hz, 5 %
    >>> sel.feasible, sel.added_states, sel.proven   # the level scan's minimum, unproven
    (True, 6, False)
    """

    name = "milp"

    def __init__(self, seed: int = 0, settings: MilpSettings | None = None):
        self.seed, self.settings = int(seed), settings

    def run(self, problem, limits: Limits = Limits(), *, progress: bool = False) -> Outcome:
        # the search's modules load when it runs: auto makes a Milp it may never run (a fast
        # start, issue 22)
        from .search import run
        from .state import State
        t = DEFAULT_MILP_TIME if limits.time_limit is None else limits.time_limit
        with as_progress(progress).task("search (upper bound)", unit="bounds", limit=t,
                                          of=limits.run_limit) as bar:
            S = State(problem, t, self.seed, lambda bound: bar.update(), self.settings)
            stopped = run(S)
        evaluated = S.exact.evaluated
        if S.best is None:
            return Outcome(row=None, per_channel=np.zeros(0), at_hz=np.zeros(0), feasible=False,
                           lower_bound=0, lower_bound_reason="nothing proven",
                           evaluated=evaluated, searched_up_to=-1, stopped_by=stopped)
        row, per, at, cost = S.best
        pareto = (ParetoPoint(int(cost), float(per.max()), problem.labels(row), proven=False),)
        return Outcome(row=row, per_channel=per, at_hz=at, feasible=True, lower_bound=0,
                       lower_bound_reason="nothing proven (an upper-bound search)",
                       pareto=pareto, evaluated=evaluated, searched_up_to=-1,
                       stopped_by=stopped)
