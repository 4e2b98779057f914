"""Stage 2 of a batch study: the robust set (:func:`robust_stage`, the active-set search of
:mod:`selector.selection.robust_active`) and its verification on every variant
(:class:`Verification`: on joblib workers or as Dask tasks, :mod:`selector.executor`); threads of a
:class:`~selector.executor.JoblibPool` score the search's rows.  :mod:`selector.batch.runner` explains
the stages and measured times.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
import pickle

import numpy as np

from ..selection.evaluate import slots_of
from ..selection.result import RobustSelection
from ..selection.robust import RobustFrame, VariantCheck, check_related
from ..selection.robust_active import score_variant, select_robust_active
from ..executor import DaskPool, JoblibPool
from .sweep import engine_from_state

__all__ = ["Verification", "robust_stage"]


# --- stage 2: the robust set verified on every variant ---------------------------------------
def _check_chunk(items, settings, solve, selection) -> list[VariantCheck]:
    """A set's :class:`VariantCheck` on a chunk of variants ``(pickled engine state, problem or
    None)``: from the problem's evaluator when this process has it, else from the engine and
    the cached reference solve (a worker process or a Dask worker)."""
    out = []
    for packed, problem in items:
        if problem is not None:
            out.append(score_variant(problem.engine, problem.spec, selection,
                                     evaluator=problem.evaluator))
        else:
            eng = engine_from_state(pickle.loads(packed))
            out.append(score_variant(eng, settings.spec(eng), selection, solve=solve))
    return out


class Verification:
    """``verify(selection)`` of the active-set robust search
    (:func:`selector.selection.robust_active.select_robust_active`): the set scored on every
    variant, in chunks -- on joblib workers (``loky`` processes or threads, the stage-1
    backend and jobs: a :class:`~selector.executor.JoblibPool`) or as Dask tasks on the cluster's
    workers (a :class:`~selector.executor.DaskPool`; the engine states are scattered there once; each
    task returns only the per-channel maxima and where).  A context manager (the workers are
    kept for every round).

    Examples
    --------
    >>> from selector.approximants import approximant
    >>> with Verification(res.variants, res.settings, solve, jobs=2,
    ...                   backend="threading") as verify:
    ...     checks = verify({"tau22": approximant("P2,2"), "tau22r": approximant("P2,2")})
    >>> [round(c.max_error, 4) for c in checks]           # three gas-generator variants
    [0.0667, 0.0816, 0.0971]
    """

    #: Chunks per worker (balances uneven variants, few round trips).
    CHUNKS_PER_WORKER = 4

    def __init__(self, results, settings, solve, jobs: int = 1,
                 backend: str = "loky", client=None):
        self.results, self.settings, self.solve = list(results), settings, solve
        # the engines stay pickled until a worker scores them (a study's worth of states is
        # not unpacked here at once)
        items = [(r.packed, r.problem) for r in self.results]
        self._pool = JoblibPool(jobs, backend) if client is None else \
            DaskPool(client, "the robust set's verification", finished=tuple(self.results))
        k = max(1, min(len(items), self._pool.n_jobs * self.CHUNKS_PER_WORKER))
        bounds = np.linspace(0, len(items), k + 1).astype(int)
        self.chunks = [items[a:b] for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
        if client is None and len(self.chunks) < 2:       # one chunk: inline
            self._pool = JoblibPool(1)
        self._scattered = None

    def __enter__(self) -> "Verification":
        self._pool.__enter__()
        if isinstance(self._pool, DaskPool):
            # engines (not problems: None on a cluster) travel once, not every round
            self._scattered = self._pool.scatter([[(st, None) for st, _ in c]
                                                  for c in self.chunks])
        return self

    def __exit__(self, *exc):
        self._pool.__exit__(*exc)
        self._scattered = None

    def __call__(self, selection) -> list[VariantCheck]:
        check = functools.partial(_check_chunk, settings=self.settings, solve=self.solve,
                                  selection=selection)
        parts = self._pool.map(check, self._scattered if self._scattered is not None
                               else self.chunks)
        return [chk for part in parts for chk in part]


class _Selections(Sequence):
    """The variants' own selections, unpacked as the frame asks for each (a study's results
    stay packed: :class:`~.runner.VariantResult`)."""

    def __init__(self, results):
        self._results = results

    def __len__(self) -> int:
        return len(self._results)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [r.selection for r in self._results[i]]
        return self._results[i].selection


def robust_stage(results, settings, solve, jobs: int = 1, backend: str = "loky",
                 client=None, n2: int = 1, progress=False, criterion=None) -> RobustSelection:
    """Stage 2 of :func:`run_batch`: the robust set by the active-set search -- its frame over
    every variant (slots and settings only), the active variants' problems built here (or stage
    1's, kept), the answer verified on every variant by :class:`Verification` (``jobs`` workers
    of ``backend``, or the Dask ``client``'s); ``n2`` threads score the search's rows;
    ``criterion``: a criterion of the set as a whole (:class:`~selector.selection.robust.
    RobustProblem`).

    Examples
    --------
    >>> r = robust_stage(res.variants, res.settings, solve, jobs=1)
    >>> type(r).__name__, r.added_states, r.proven, r.searched_variants
    ('RobustSelection', 6, True, 3)
    """
    names = [r.name for r in results]
    slots, specs, first = [], [], None
    same: dict = {}                   # equal settings held once (a study's variants share them)
    for r in results:                 # one engine at a time: states are small, problems not
        eng = r.problem.engine if r.problem is not None else r.engine()
        if first is None:
            first = eng
        else:
            check_related([first, eng], [names[0], r.name])
        spec = r.problem.spec if r.problem is not None else settings.spec(eng)
        spec = same.setdefault(spec, spec)
        slots.append(slots_of(eng, spec.per_link))
        specs.append(spec)
    frame = RobustFrame.of(slots, specs, _Selections(results), names)
    built: dict[int, object] = {}

    def build(v: int):
        if v not in built:
            r = results[v]
            built[v] = r.problem if r.problem is not None else \
                settings.problem(r.engine(), solve=solve)
        return built[v]

    with JoblibPool(n2) as pool, \
            Verification(results, settings, solve, jobs, backend, client) as verify:
        return select_robust_active(frame, names, build, verify, limits=settings.limits,
                                    progress=progress, pool=pool, criterion=criterion)
