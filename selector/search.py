"""Compatibility: ``selector.search.search``, the keyword form of :func:`selector.selection.select`.

New code: ``select(engine, ScoringSpec.for_engine(engine, tolerance=...), algorithm)``.
"""

from __future__ import annotations

from .model import Engine
from .selection import Comparisons, Limits, Selection, select
from .selection.algorithms import make
from .spec import ScoringSpec

__all__ = ["search"]


def search(engine: Engine, fmax: float | None = None, *, tolerance: float | None = None,
           metric: str | None = None, floor: float | None = None, reference: str | None = None,
           max_order: int | None = None, families=None, per_link: bool = False,
           exhaustive: bool = False, accept=None, budget: int | None = None,
           time_limit: float | None = None, algorithm: str = "auto", progress: bool = False,
           compare: bool = True, phase_tol: float = 15.0, amp_tol: float = 0.05) -> Selection:
    """The combination with the fewest added states whose gain error is within tolerance.

    The scoring settings (``None``: the engine file's ``selection:`` defaults) make a
    :class:`~selector.spec.ScoringSpec`; the rest are the options of
    :func:`selector.selection.select`.

    Examples
    --------
    >>> from selector.model import load_engine
    >>> from selector.search import search
    >>> sel = search(load_engine("engines/staged_combustion.yaml"), 50.0,
    ...              tolerance=0.05)
    >>> sel.added_states
    7
    """
    spec = ScoringSpec.for_engine(engine, fmax=fmax, tolerance=tolerance, metric=metric,
                                  floor=floor, reference=reference, max_order=max_order,
                                  families=families, per_link=per_link or None)
    algo = make("levels", exhaustive=True) if exhaustive else make(algorithm)
    return select(engine, spec, algo, limits=Limits(time_limit=time_limit, budget=budget),
                  comparisons=Comparisons(phase_tol, amp_tol) if compare else None,
                  progress=progress, accept=accept)
