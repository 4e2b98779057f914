"""``milp``: the upper-bound search as an algorithm of the protocol (:mod:`.milp_search`).

It returns the cheapest exactly verified set it finds within the time limit and proves nothing
about minimality: its lower bound is 0 ("nothing proven"); :mod:`.auto` pairs it with the exact
tree scan for that.
"""

from __future__ import annotations

import numpy as np

from ...progress import as_progress
from ..result import ParetoPoint
from .base import Limits, Outcome
from .milp_search import MilpSettings, milp_search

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
    >>> sel = select(engine, spec, Milp())                              # doctest: +SKIP
    >>> sel.proven                                                      # doctest: +SKIP
    False
    """

    name = "milp"

    def __init__(self, seed: int = 0, settings: MilpSettings | None = None):
        self.seed, self.settings = int(seed), settings

    def run(self, problem, limits: Limits = Limits(), *, progress: bool = False) -> Outcome:
        t = DEFAULT_MILP_TIME if limits.time_limit is None else limits.time_limit
        with as_progress(progress).task("search (upper bound)", unit="bounds", limit=t) as bar:
            out = milp_search(problem, time_limit=t, seed=self.seed, settings=self.settings,
                              progress=lambda bound: bar.update())
        if out.row is None:
            return Outcome(row=None, per_channel=np.zeros(0), at_hz=np.zeros(0), feasible=False,
                           lower_bound=0, lower_bound_reason="nothing proven",
                           evaluated=out.evaluated, searched_up_to=-1,
                           stopped_by=out.stopped_by)
        pareto = (ParetoPoint(int(out.cost), float(out.max_error), problem.labels(out.row),
                              proven=False),)
        return Outcome(row=out.row, per_channel=out.per_channel, at_hz=out.at_hz, feasible=True,
                       lower_bound=0, lower_bound_reason="nothing proven (an upper-bound search)",
                       pareto=pareto, evaluated=out.evaluated, searched_up_to=-1,
                       stopped_by=out.stopped_by)
