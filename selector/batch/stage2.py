"""Stage 2 of a batch study: the robust set (:func:`robust_stage`, the active-set search of
:mod:`selector.selection.robust_active`), its verification on every variant
(:class:`Verification`: joblib workers or Dask tasks) and the pools that score the search's rows
(:class:`ScoringPool` threads, :class:`ProcessScoring` loky processes for the full search).
:mod:`selector.batch.runner` explains the stages and measured times.
"""

from __future__ import annotations

import functools

import os

import numpy as np

from ..errors import ClusterError, SelectorError
from ..selection.evaluate import slots_of
from ..selection.result import RobustSelection
from ..selection.robust import RobustFrame, RobustProblem, VariantCheck, check_related
from ..selection.robust_active import score_variant, select_robust_active
from .sweep import engine_from_state

__all__ = ["ScoringPool", "ProcessScoring", "Verification", "robust_stage"]


# --- stage 2 in parallel ---------------------------------------------------------------------
class ScoringPool:
    """Workers for stage 2 (module docstring): ``map(fn, items)`` on ``n_jobs`` joblib workers
    of ``backend`` (threads by default), one pool for the whole robust search (a context
    manager); ``n_jobs`` 1 runs inline.

    Examples
    --------
    >>> with ScoringPool(2) as pool:
    ...     pool.map(lambda x: x * x, [1, 2, 3])
    [1, 4, 9]
    """

    def __init__(self, n_jobs: int, backend: str = "threading"):
        self.n_jobs, self.backend = max(1, int(n_jobs)), backend
        self._parallel = None

    def __enter__(self) -> "ScoringPool":
        if self.n_jobs > 1:
            from joblib import Parallel                # lazy: only a parallel pool loads joblib
            self._parallel = Parallel(n_jobs=self.n_jobs, backend=self.backend)
            self._parallel.__enter__()
        return self

    def __exit__(self, *exc):
        if self._parallel is not None:
            self._parallel.__exit__(*exc)
            self._parallel = None

    def map(self, fn, items) -> list:
        items = list(items)
        if self._parallel is None or len(items) < 2:
            return [fn(x) for x in items]
        from joblib import delayed
        return self._parallel(delayed(fn)(x) for x in items)


#: The robust problem's worst case, in a stage-2 worker process (:func:`_init_stage2`).
_WORKER_CASE = None


def _init_stage2(states, settings, solve, names, own):
    """A stage-2 worker process builds the robust problem once, from what stage 1 left (the
    engines, the cached reference solves, the variants' own selections): the same evaluators
    as the parent's, bit for bit, so rows need no evaluator shipped with them."""
    global _WORKER_CASE
    problems = [settings.problem(engine_from_state(s), solve=solve) for s in states]
    _WORKER_CASE = RobustProblem(problems, names, own).evaluator


def _score_in_worker(rows, idx, screen, order):
    return _WORKER_CASE._score_blocks(rows, idx, screen, order)


class ProcessScoring(ScoringPool):
    """Stage 2 on ``n_jobs`` loky worker processes: each builds the robust problem once
    (:func:`_init_stage2`; started on entry, so they build while this process does), then
    scores the slices of rows it is sent
    (:meth:`score_slices`, used by :class:`~selector.selection.robust.WorstCase`); ``map`` (the
    problems, the refinement) runs on threads here.  For the loky backend, where threads would
    hold each other up on the interpreter lock.

    Examples
    --------
    ``res``: a batch study of three variants of the gas generator (``tau22`` +-10 %);
    ``problems``, ``names``, ``own``: its variants' problems, names and own selections.

    >>> from selector.selection.robust import RobustProblem, select_robust
    >>> with ProcessScoring(2, res.variants, res.settings, solve) as pool:
    ...     robust = select_robust(RobustProblem(problems, names, own, pool=pool))
    >>> robust.added_states, robust.proven
    (6, True)
    """

    #: Rows per slice below which a block is scored here (a round trip costs more).
    min_rows = 512

    def __init__(self, n_jobs: int, results, settings, solve):
        super().__init__(n_jobs)
        self._init = ([r.state for r in results], settings, solve, [r.name for r in results],
                      [r.selection for r in results])
        self._executor = None

    def __enter__(self) -> "ProcessScoring":
        super().__enter__()
        self._start()                   # the workers build while this process builds
        return self

    def _start(self):
        from joblib.externals.loky import ProcessPoolExecutor
        self._executor = ProcessPoolExecutor(max_workers=self.n_jobs, initializer=_init_stage2,
                                             initargs=self._init)
        # one trivial task per worker, so that every worker starts (and builds) now
        for _ in range(self.n_jobs):
            self._executor.submit(int)

    def __exit__(self, *exc):
        if self._executor is not None:
            self._executor.shutdown(wait=True)
            self._executor = None
        super().__exit__(*exc)

    @property
    def local(self) -> ScoringPool:
        """The thread pool alone (for worst cases with other candidates than the workers')."""
        return ScoringPool(1)

    def score_slices(self, slices, idx, screen, order) -> list:
        if self._executor is None:
            self._start()
        from joblib.externals.loky.process_executor import BrokenProcessPool
        try:
            futures = [self._executor.submit(_score_in_worker, r, idx, screen,
                                             np.asarray(order)) for r in slices]
            return [f.result() for f in futures]
        except BrokenProcessPool:
            raise ClusterError("a worker process of the robust search died (killed, or out of "
                               "memory); with one job or the threading backend it runs in this process") \
                from None


# --- stage 2: the robust set verified on every variant ---------------------------------------
def _check_chunk(items, settings, solve, selection) -> list[VariantCheck]:
    """A set's :class:`VariantCheck` on a chunk of variants ``(engine state, problem or
    None)``: from the problem's evaluator when this process has it, else from the engine and
    the cached reference solve (a worker process or a Dask worker)."""
    out = []
    for state, problem in items:
        if problem is not None:
            out.append(score_variant(problem.engine, problem.spec, selection,
                                     evaluator=problem.evaluator))
        else:
            eng = engine_from_state(state)
            out.append(score_variant(eng, settings.spec(eng), selection, solve=solve))
    return out


class Verification:
    """``verify(selection)`` of the active-set robust search
    (:func:`selector.selection.robust_active.select_robust_active`): the set scored on every
    variant, in chunks -- on joblib workers (``loky`` processes or threads, the stage-1
    backend and jobs) or as Dask tasks on the cluster's workers (the engine states are
    scattered there once; each task returns only the per-channel maxima and where).  A context
    manager (the workers are kept for every round).

    Examples
    --------
    ``res``: a batch study of three variants of the gas generator (``tau22`` +-10 %).

    >>> from selector.approximants import approximant
    >>> with Verification(res.variants, res.settings, solve, jobs=2,
    ...                   backend="threading") as verify:
    ...     checks = verify({"tau22": approximant("P2,2"), "tau22r": approximant("P2,2")})
    >>> [round(c.max_error, 4) for c in checks]
    [0.0667, 0.0816, 0.0971]
    """

    #: Chunks per worker (balances uneven variants, few round trips).
    CHUNKS_PER_WORKER = 4

    def __init__(self, results, settings, solve, jobs: int = 1,
                 backend: str = "loky", client=None):
        self.results, self.settings, self.solve = list(results), settings, solve
        self.jobs = max(1, (os.cpu_count() or 1) if jobs == -1 else int(jobs))
        self.backend, self.client = backend, client
        self._scattered = None
        items = [(r.state, r.problem) for r in self.results]
        workers = self.jobs
        if client is not None:
            workers = max(1, len(client.scheduler_info().get("workers", {})))
        k = max(1, min(len(items), workers * self.CHUNKS_PER_WORKER))
        bounds = np.linspace(0, len(items), k + 1).astype(int)
        self.chunks = [items[a:b] for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
        # no pool on a cluster, or for one chunk
        self._pool = ScoringPool(self.jobs if client is None and len(self.chunks) > 1 else 1,
                                 backend)

    def __enter__(self) -> "Verification":
        if self.client is not None:
            # engines (not problems: None on a cluster) travel once, not every round
            self._scattered = self.client.scatter(
                [[(st, None) for st, _ in c] for c in self.chunks], hash=False)
        self._pool.__enter__()
        return self

    def __exit__(self, *exc):
        self._pool.__exit__(*exc)
        if self._scattered is not None:
            try:
                self.client.cancel(self._scattered)
            except Exception:                  # the cluster is gone: nothing to release
                pass
            self._scattered = None

    def __call__(self, selection) -> list[VariantCheck]:
        if self._scattered is not None:
            parts = self._on_dask(selection)
        else:
            parts = self._pool.map(functools.partial(_check_chunk, settings=self.settings,
                                                     solve=self.solve, selection=selection),
                                   self.chunks)
        return [chk for part in parts for chk in part]

    def _on_dask(self, selection) -> list:
        try:
            futures = self.client.map(_check_chunk, self._scattered, settings=self.settings,
                                      solve=self.solve, selection=selection, pure=False)
            return self.client.gather(futures)
        except SelectorError:
            raise
        except Exception as exc:               # lost workers or scheduler: one line
            raise ClusterError(f"the robust set's verification on the Dask cluster failed "
                               f"({type(exc).__name__}: {' '.join(str(exc).split())[:200]})",
                               finished=tuple(r for r in self.results), pending=()) from None


def robust_stage(results, settings, solve, jobs: int = 1, backend: str = "loky",
                 client=None, n2: int = 1, progress=False) -> RobustSelection:
    """Stage 2 of :func:`run_batch`: the robust set by the active-set search -- its frame over
    every variant (slots and settings only), the active variants' problems built here (or stage
    1's, kept), the answer verified on every variant by :class:`Verification` (``jobs`` workers
    of ``backend``, or the Dask ``client``'s); ``n2`` threads score the search's rows.

    Examples
    --------
    ``res``: a batch study of three variants of the gas generator (``tau22`` +-10 %).

    >>> r = robust_stage(res.variants, res.settings, solve, jobs=1)
    >>> type(r).__name__, r.added_states, r.proven, r.searched_variants
    ('RobustSelection', 6, True, 3)
    """
    names = [r.name for r in results]
    slots, specs, first = [], [], None
    for r in results:                 # one engine at a time: states are small, problems not
        eng = r.problem.engine if r.problem is not None else r.engine()
        if first is None:
            first = eng
        else:
            check_related([first, eng], [names[0], r.name])
        spec = r.problem.spec if r.problem is not None else settings.spec(eng)
        slots.append(slots_of(eng, spec.per_link))
        specs.append(spec)
    frame = RobustFrame.of(slots, specs, [r.selection for r in results], names)
    built: dict[int, object] = {}

    def build(v: int):
        if v not in built:
            r = results[v]
            built[v] = r.problem if r.problem is not None else \
                settings.problem(r.engine(), solve=solve)
        return built[v]

    with ScoringPool(n2) as pool, \
            Verification(results, settings, solve, jobs, backend, client) as verify:
        return select_robust_active(frame, names, build, verify, limits=settings.limits,
                                    progress=progress, pool=pool)
