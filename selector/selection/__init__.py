"""Selection: the problem, the search algorithms and their result (paper §4, automated).

One direction of flow: an :class:`~selector.model.Engine` and a
:class:`~selector.spec.ScoringSpec` make a :class:`Problem` (slots, candidates, costs, the
low-rank evaluator); an algorithm of :mod:`.algorithms` searches it; :func:`select` returns the
:class:`Selection`.  The robust problem over many variants (:mod:`.robust`) has the same
protocol and the same algorithms.

Examples
--------
>>> from selector.model import load_engine
>>> from selector.selection import select
>>> sel = select(load_engine("engines/staged_combustion.yaml"))         # doctest: +SKIP
>>> sel.names                                                           # doctest: +SKIP
{'tau22r': 'P1,1', 'tau22': 'Pi3,3', 'tau26': 'T0,1', 'taukcr': 'none', 'taukc': 'P1,1'}
"""

from .algorithms import DEFAULT_TIME_LIMIT, Limits, LevelScan
from .api import select
from .comparisons import Comparisons, gas_path_rules, preliminary_map
from .problem import Problem
from .result import (ChannelError, Choice, Comparison, GasPathRule, ParetoPoint, RobustChoice,
                     RobustGap, RobustSelection, Selection, json_number)
from .robust import RobustProblem
from .robust_active import select_robust

__all__ = ["select", "select_robust", "Problem", "RobustProblem", "Selection", "RobustSelection",
           "Choice", "ChannelError", "ParetoPoint", "Comparison", "GasPathRule", "RobustChoice",
           "RobustGap", "Comparisons", "Limits", "LevelScan", "DEFAULT_TIME_LIMIT", "json_number",
           "gas_path_rules", "preliminary_map"]
