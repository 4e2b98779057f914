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
>>> sel = select(load_engine("engines/staged_combustion.yaml"))
>>> sel.names
{'tau22r': 'P1,1', 'tau22': 'Pi3,3', 'tau26': 'T0,1', 'taukcr': 'none', 'taukc': 'P1,1'}
"""

from .algorithms import DEFAULT_TIME_LIMIT, Limits, LevelScan
from .api import select
from .comparisons import Comparisons, gas_path_rules, preliminary_map
from .problem import Problem
from .result import (ChannelError, Choice, Comparison, GasPathRule, ParetoPoint, RobustChoice,
                     RobustGap, RobustSelection, Selection, json_number)

__all__ = ["select", "select_robust", "Problem", "RobustProblem", "Selection", "RobustSelection",
           "Choice", "ChannelError", "ParetoPoint", "Comparison", "GasPathRule", "RobustChoice",
           "RobustGap", "Comparisons", "Limits", "LevelScan", "DEFAULT_TIME_LIMIT", "json_number",
           "gas_path_rules", "preliminary_map"]

#: Loaded on first use (PEP 562): the robust search serves batches and robust locks, not one
#: engine's selection (a fast start, issue 22).
_LAZY = {"RobustProblem": "robust", "select_robust": "robust_active"}


def __getattr__(name):
    if name in _LAZY:
        import importlib
        return getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
