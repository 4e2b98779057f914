"""The keyword form of :func:`selector.selection.select` that the tests use (not part of the
library): scoring settings as keywords (``None``: the engine file's ``selection:`` defaults)
make the :class:`~selector.spec.ScoringSpec`; the rest are :func:`select`'s options."""

from __future__ import annotations

from selector.model import Engine
from selector.selection import Comparisons, Limits, Selection, select
from selector.selection.algorithms import make
from selector.spec import ScoringSpec


def search(engine: Engine, fmax: float | None = None, *, tolerance: float | None = None,
           metric: str | None = None, floor: float | None = None, reference: str | None = None,
           max_order: int | None = None, families=None, per_link: bool = False,
           exhaustive: bool = False, accept=None, budget: int | None = None,
           time_limit: float | None = None, algorithm: str = "auto", progress: bool = False,
           compare: bool = True, phase_tol: float = 15.0, amp_tol: float = 0.05) -> Selection:
    """``select(engine, ScoringSpec.for_engine(engine, ...), algorithm, ...)``;
    ``exhaustive`` is the level scan without its cuts."""
    spec = ScoringSpec.for_engine(engine, fmax=fmax, tolerance=tolerance, metric=metric,
                                  floor=floor, reference=reference, max_order=max_order,
                                  families=families, per_link=per_link or None)
    algo = make("levels", exhaustive=True) if exhaustive else make(algorithm)
    return select(engine, spec, algo, limits=Limits(time_limit=time_limit, budget=budget),
                  comparisons=Comparisons(phase_tol, amp_tol) if compare else None,
                  progress=progress, accept=accept)
