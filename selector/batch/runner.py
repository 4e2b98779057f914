"""Batch studies: one selection per engine variant, and the robust set for all of them (issue 7).

:func:`run_batch` evaluates a list of :class:`~selector.batch.sweep.Variant` (engine files, or a
sweep file read by :func:`selector.batch.sweep.read_sweep`) in two stages:

1. every variant's own minimal selection (:func:`selector.selection.select`), in parallel with
   joblib (``loky`` processes, threads) or on a Dask distributed cluster (futures of
   ``distributed.Client``, collected as they finish);
2. the **robust selection**: the combination with the fewest added states whose gain error is
   within tolerance on every variant at once (:mod:`selector.selection.robust`).

Stage 2 is the **active-set search** (:mod:`selector.selection.robust_active`): the robust
search runs on a few variants -- the most demanding by their own selections, in the frame of all
of them (the same slots, shared-band candidates and first level) -- and its answer is verified
exactly on EVERY variant (:class:`Verification`: chunks of variants on the stage-1 joblib
workers, or Dask tasks on the cluster's workers, each scoring the set from the engine states and
the cached reference solves and sending back the per-channel maxima); the variants it fails on
join the search, which starts again from its proven level.  The answer's cost is the search's
with every variant active (:func:`~selector.selection.robust_active.select_robust`) and so is
its proof; the client holds the evaluators of the active variants only (a few MB each), not of
all.  ``stage2_jobs`` threads score the subset search's rows (:class:`selector.executor.JoblibPool`;
serial by default: the threads were measured slower on 2 cores, the many small array
operations hold the interpreter lock; so were loky processes, each holding a copy of the
problem).  Measured (``benchmarks/bench_batch.py --mc 200``, 200 random variants of the staged
engine, a shared 2-core machine at load 2.9): stage 2 took 14.6 s with every variant active
(6.1 s of it building every variant's problem), 4.3 s as the active-set search verified
serially and 2.4 s verified on 2 loky workers (6.0x), the same set; the whole
batch is then stage 1 (0.7-0.9 s of CPU per variant).  With a backend that ran stage 1 here
(``threading``, or one job) stage 2 reuses the problems it built.

The exact-reference solves ``M(jw)^-1 [E | C]`` of a variant are computed once and cached with
:class:`joblib.Memory` (:class:`CachedSolve`, keyed by the engine matrices and the grid): stage 2
reads what stage 1 computed, and a ``cache`` directory keeps them for later runs.  On a remote
Dask cluster the workers' cache directory is theirs; the client recomputes what it cannot read.

Faults of a distributed run end in a one-line :class:`~selector.errors.ClusterError` that keeps
the finished variants (``finished``) and names the others: the scheduler lost (its futures are
cancelled: at once), no worker for :data:`LOST_AFTER` seconds, no variant finished for ten
search time limits plus ten minutes, a variant that killed the workers running it, or a loky
worker process that died.
"""

from __future__ import annotations

import csv
import functools
import io
import os
import pickle
import tempfile
import time
from contextlib import ExitStack
from dataclasses import dataclass, field, replace
from typing import Mapping, Sequence

import numpy as np

from ..errors import ClusterError, InputError, NumericalError, SelectorError, listed, \
    show_value
from ..files import json_text, write_text
from ..provenance import Provenance
from ..model import Engine
from ..model.checks import check_delay_band
from ..progress import as_progress
from ..selection import Comparisons, Limits, Problem, Selection, select
from ..selection.evaluate import reference_solve
from ..selection.result import RobustSelection
from ..spec import SETTINGS, ScoringSpec, check_settings
from ..executor import MAX_JOBS, DaskPool, JoblibPool, Lost, dask_client
from .stage2 import robust_stage
from .sweep import Variant, batch_provenance, engine_from_state, engine_state

__all__ = ["BatchSettings", "CachedSolve", "VariantResult", "BatchResult", "run_batch",
           "select_variant", "BACKENDS"]

BACKENDS = ("loky", "threading", "dask")

#: ``format`` of the batch JSON (:meth:`BatchResult.to_json`; docs/selection.schema.json).
BATCH_FORMAT = "selector-batch/1"



# --- settings ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class BatchSettings:
    """What every variant is scored and searched with.

    Attributes
    ----------
    scoring : mapping
        Given scoring settings (:func:`selector.spec.check_settings`); each variant's spec lays
        them over its engine file's ``selection:`` block.
    limits : Limits
        Per search (each variant's own, and the robust one).
    compare : bool
        Score the comparison choices of each variant.
    comparisons : Comparisons
        Their settings (the preliminary choice's phase and amplitude tolerances).
    """

    scoring: Mapping = field(default_factory=dict)
    limits: Limits = Limits()
    compare: bool = True
    comparisons: Comparisons = Comparisons()

    def __post_init__(self):
        object.__setattr__(self, "scoring", check_settings(self.scoring))

    def merged(self, other: Mapping, *, file: str | None = None) -> "BatchSettings":
        """These settings, completed by ``other`` (a sweep file's ``settings:``) where not given."""
        fill = check_settings(other, file=file, block="settings")
        return replace(self, scoring={**fill, **self.scoring})

    def spec(self, engine: Engine) -> ScoringSpec:
        return ScoringSpec.for_engine(engine, self.scoring)

    def problem(self, engine: Engine, solve=None) -> Problem:
        return Problem(engine, self.spec(engine), solve=solve)

    def to_dict(self) -> dict:
        out = {("fmax_hz" if k == "fmax" else k): self.scoring.get(k) for k in SETTINGS}
        if out["families"] is not None:
            out["families"] = list(out["families"])
        out["per_link"] = bool(out["per_link"])
        return {**out, "budget": self.limits.budget}


# --- the cached reference solve ---------------------------------------------------------------
def _solve_arrays(D, B, C, E, link_variable, tau, f_hz, check, source):
    """``[X_ref | P_ref]`` from the bare matrices (what :class:`joblib.Memory` hashes)."""
    n, k = D.shape[0], E.shape[1]
    names = [f"x{i}" for i in range(n)]
    eng = Engine(name=source, variables=names, inputs=[f"u{i}" for i in range(k)],
                 equations=names, D=D, B=B, C=C, E=E,
                 links=[(names[j], f"d{l}") for l, j in enumerate(link_variable)],
                 delays={f"d{l}": t for l, t in enumerate(tau)}, source=source)
    return reference_solve(eng, f_hz, check=check)


class CachedSolve:
    """Drop-in ``solve=`` for :class:`selector.selection.evaluate.LowRankEvaluator`: the exact-reference
    solve through :class:`joblib.Memory` under ``location``, keyed by the engine's ``D B C E``,
    link structure, delays and the frequency grid (numbers only, so the key is stable across
    processes and runs; the engine's name is not part of it).

    Picklable (it carries only the directory), so worker processes share the cache.
    """

    def __init__(self, location: str):
        self.location = str(location)
        self._fn = None

    def __getstate__(self):
        return {"location": self.location}

    def __setstate__(self, state):
        self.location, self._fn = state["location"], None

    def __call__(self, engine: Engine, f_hz, check: bool = True) -> np.ndarray:
        if self._fn is None:
            from joblib import Memory          # lazy: a single selection never loads joblib
            self._fn = Memory(self.location, verbose=0).cache(_solve_arrays, ignore=["source"])
        return self._fn(np.asarray(engine.D), np.asarray(engine.B), np.asarray(engine.C),
                        np.asarray(engine.E), engine.link_variable_index, engine.link_tau,
                        np.asarray(f_hz, float).ravel(), bool(check),
                        engine.source or engine.name)


# --- stage 1: one variant ---------------------------------------------------------------------
@dataclass(frozen=True)
class VariantResult:
    """A variant's own minimal selection (and its engine, to score the robust set on).

    Kept packed -- the selection and the engine state pickled (:attr:`selection` and
    :meth:`engine` unpack them on each use) -- because a cluster's study holds tens of thousands
    of these in the client: a quarter of their size as objects.  ``problem`` is the variant's
    :class:`Problem` when stage 1 ran in this process (reused by stage 2), else None (a process
    cannot send it back cheaply).
    """

    name: str
    values: Mapping[str, float]
    packed_selection: bytes = field(repr=False)
    packed: bytes = field(repr=False, compare=False)
    problem: object = field(default=None, repr=False, compare=False)

    @classmethod
    def of(cls, name: str, values: Mapping[str, float], selection: Selection, engine: Engine,
           problem=None) -> "VariantResult":
        """Pack ``selection`` and ``engine``'s state."""
        return cls(name, dict(values), _pack(selection), _pack(engine_state(engine)), problem)

    @property
    def selection(self) -> Selection:
        """The variant's own :class:`Selection` (unpacked: a new object each time)."""
        return pickle.loads(self.packed_selection)

    @property
    def state(self) -> dict:
        """The engine's state (:func:`~.sweep.engine_state`)."""
        return pickle.loads(self.packed)

    def engine(self) -> Engine:
        return engine_from_state(self.state)


def _pack(obj) -> bytes:
    return pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)


@dataclass(frozen=True)
class _Failure:
    name: str
    kind: str
    message: str


def select_variant(variant: Variant, settings: BatchSettings, solve=None, keep: bool = False):
    """Stage 1 for one variant: build its engine and run the single-engine search.

    Returns a :class:`VariantResult` (with its problem when ``keep``: in-process runs), or a
    failure record that :func:`run_batch` raises as a one-line error naming the variant (worker
    processes cannot print for us).
    """
    try:
        eng = variant.engine()
        spec = settings.spec(eng)
        check_delay_band(eng, spec.fmax, fmax_given=settings.scoring.get("fmax") is not None)
        problem = Problem(eng, spec, solve=solve)
        sel = select(problem, limits=settings.limits,
                     comparisons=settings.comparisons if settings.compare else None)
        return VariantResult.of(variant.name, variant.values, sel, eng,
                                problem if keep else None)
    except SelectorError as exc:
        return _Failure(variant.name, type(exc).__name__, str(exc))


def _raise(f: _Failure):
    cls = NumericalError if f.kind == "NumericalError" else InputError
    raise cls(f"variant '{f.name}': {f.message}")


def _stage2_jobs(jobs: int, backend: str) -> int:
    """Workers of stage 2 (``-1``: all cores of this machine)."""
    if jobs == 0 or jobs < -1 or jobs > MAX_JOBS:
        raise InputError(f"stage-2 jobs must be 1..{MAX_JOBS} (or -1: all cores), got {jobs}")
    return (os.cpu_count() or 1) if jobs == -1 else jobs


# --- running ----------------------------------------------------------------------------------
#: Seconds a distributed run waits without a scheduler connection or without any worker before
#: it gives up (a restarting worker or a short network outage is shorter than this).
LOST_AFTER = 30.0


def _stall_timeout(settings: BatchSettings) -> float:
    """Longest a variant may run: its search stops by ``time_limit``; building the engine,
    fits, comparisons and the refinement are small next to ten times that (no limit: none)."""
    t = settings.limits.time_limit
    return float("inf") if t is None else 10.0 * t + 600.0


def _lost(what: str, variants, results) -> ClusterError:
    """The error of a run that lost its workers: what happened, what finished, what did not."""
    finished = [r for r in results if r is not None]
    pending = [v.name for v, r in zip(variants, results) if r is None]
    done = [r.name for r in finished]
    return ClusterError(f"{what}: {len(done)} of {len(variants)} variants finished "
                        f"({listed(done, 6)}); not run: {listed(pending, 6)}",
                        finished=tuple(r for r in finished if isinstance(r, VariantResult)),
                        pending=tuple(pending))


def _bar(progress, total: int):
    return as_progress(progress).task("variants", total=total, unit="variants")


def _stage1(variants, finished, progress) -> list:
    """Stage 1's results in variant order from ``finished`` (``(index, result)`` as the
    executor's ``imap`` yields them); workers that went away (:class:`~selector.executor.Lost`) end it
    in a :class:`ClusterError` that keeps the finished variants."""
    results: list = [None] * len(variants)
    bar = _bar(progress, len(variants))
    try:
        for i, r in finished:
            results[i] = r
            if bar is not None:
                bar.update()
    except Lost as exc:
        raise _lost(str(exc), variants, results) from None
    finally:
        if bar is not None:
            bar.close()
    return results


@dataclass(frozen=True)
class BatchResult:
    """One selection per variant and the robust selection; JSON, CSV and the stdout table.

    A *partial* result (:meth:`partial`: the variants a lost cluster finished) has no robust
    selection (``robust`` None) and names the variants not run (``not_run``).
    """

    variants: tuple[VariantResult, ...]
    robust: RobustSelection | None
    settings: BatchSettings
    sweep: str | None = None
    elapsed_s: float = 0.0
    jobs: int = 1
    backend: str = "loky"
    not_run: tuple[str, ...] = ()
    #: the input files and their digests when the batch started (:func:`.sweep.batch_provenance`)
    provenance: Provenance | None = field(default=None, compare=False)

    @classmethod
    def partial(cls, error: ClusterError, settings: BatchSettings, **kw) -> "BatchResult":
        """The finished variants of a run that ended in ``error``."""
        return cls(tuple(error.finished), None, settings, not_run=tuple(error.pending), **kw)

    def to_dict(self) -> dict:
        gaps = {} if self.robust is None else {g.name: g for g in self.robust.gaps}
        out = {"format": BATCH_FORMAT, "sweep": self.sweep, "settings": self.settings.to_dict(),
               "variants": [{"name": v.name, "values": dict(v.values), **v.selection.to_dict(),
                             **({"robust": gaps[v.name].to_dict()} if gaps else {})}
                            for v in self.variants],
               "robust": None if self.robust is None else self.robust.to_dict(),
               "elapsed_s": self.elapsed_s, "jobs": self.jobs, "backend": self.backend}
        if self.robust is None:
            out.update(partial=True, not_run=list(self.not_run))
        return out

    def to_json(self, path=None, extra: Mapping | None = None) -> str:
        """JSON of :meth:`to_dict` with its :attr:`provenance` (the sweep file alone when
        none was recorded) and ``extra`` top-level blocks, e.g. ``spectrum``."""
        prov = self.provenance or Provenance.of(sweep=self.sweep)
        text = json_text({**self.to_dict(), "provenance": prov.to_dict(), **(extra or {})})
        if path is not None:
            write_text(path, text + "\n")
        return text

    def to_csv(self, path=None) -> str:
        """One row per variant: varied values, own selection, the robust set's cost and error
        (empty in a partial result)."""
        keys = list(dict.fromkeys(k for v in self.variants for k in v.values))
        if self.robust is None:
            delays = list(dict.fromkeys(d for v in self.variants for d in v.selection.names))
            gaps = {}
        else:
            delays = [c.delay for c in self.robust.choices]
            gaps = {g.name: g for g in self.robust.gaps}
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["variant", *keys, *(f"own:{d}" for d in delays), "own_added_states",
                    "own_max_error", "own_feasible", "robust_added_states", "extra_states",
                    "robust_max_error", "robust_feasible"])
        for v in self.variants:
            s, g = v.selection, gaps.get(v.name)
            names = s.names
            robust = ["", "", "", ""] if g is None else \
                [g.added_states, g.extra_states, repr(float(g.max_error)), g.feasible]
            w.writerow([v.name, *(v.values.get(k, "") for k in keys),
                        *(names.get(d, "") for d in delays), s.added_states,
                        repr(float(s.max_error)), s.feasible, *robust])
        text = buf.getvalue()
        if path is not None:
            write_text(path, text)
        return text


def run_batch(variants: Sequence[Variant], settings: BatchSettings | None = None, *,
              jobs: int | None = None, backend: str = "loky", scheduler: str | None = None,
              cache: str | os.PathLike | None = None, progress=False,
              sweep: str | None = None, lost_after: float = LOST_AFTER,
              stage2_jobs: int | None = None, criterion=None) -> BatchResult:
    """Every variant's own selection (in parallel) and the robust selection.

    Parameters
    ----------
    variants : sequence of Variant
        :func:`selector.batch.sweep.read_sweep` ``.variants`` or
        :func:`selector.batch.sweep.variants_from_files`.
    settings : BatchSettings
    jobs : int, optional
        Parallel workers (joblib ``n_jobs``); default all cores.  A Dask run uses the
        cluster's workers.
    backend : {"loky", "threading", "dask"}
        ``dask``: futures on the Dask cluster of ``scheduler`` (an address such as
        ``tcp://host:8786``), or on the current ``distributed.Client`` when not given.
    cache : path, optional
        :class:`joblib.Memory` directory of the exact-reference solves (kept); default a
        temporary directory for this run.
    progress : Progress or bool
        Reports the variants and the robust search (:class:`selector.progress.Progress`;
        ``True``: bars on stderr in a terminal).
    lost_after : float
        Seconds a Dask run waits without a scheduler connection or any worker
        (:data:`LOST_AFTER`).
    stage2_jobs : int, optional
        Threads scoring the rows of the robust (subset) search (module docstring); ``-1`` all
        cores.  Default 1 (serial: measured faster on 2 cores).  The answer is the same.  The
        verification on every variant runs on ``jobs`` workers of ``backend`` (or the Dask
        cluster).
    criterion : callable, optional
        A criterion of the robust set as a whole, ``criterion({slot label: Approximant})``
        (:class:`~selector.selection.robust.RobustProblem`; the stability map's ``--map-tol``).

    Raises
    ------
    SelectorError
        A variant's model or settings are bad (the message names the variant).
    ClusterError
        The Dask scheduler or every worker was lost (or a loky worker process died); the
        error's ``finished`` holds the variants done before.
    """
    settings = settings or BatchSettings()
    if backend not in BACKENDS:
        raise InputError(f"backend must be one of {', '.join(BACKENDS)}, got "
                         f"{show_value(backend)}")
    if scheduler and backend != "dask":
        raise InputError("a scheduler address needs the dask backend")
    if not variants:
        raise InputError("no variants: give engine files or a sweep")
    jobs = -1 if jobs is None else int(jobs)
    if jobs == 0 or jobs < -1 or jobs > MAX_JOBS:
        raise InputError(f"jobs must be 1..{MAX_JOBS} (or -1: all cores), got {jobs}")
    t0 = time.perf_counter()
    provenance = batch_provenance(variants, sweep)   # the digests of the files as read
    tmp = None
    if cache is None:
        tmp = tempfile.TemporaryDirectory(prefix="selector-cache-")
        cache = tmp.name
    solve = CachedSolve(os.fspath(cache))
    try:
        with ExitStack() as stack:
            client = None
            task = functools.partial(select_variant, settings=settings, solve=solve)
            if backend == "dask":
                client = stack.enter_context(dask_client(scheduler))
                finished = DaskPool(client).imap(
                    task, variants, names=[f"variant '{v.name}'" for v in variants],
                    what="variant", lost_after=lost_after, stall_after=_stall_timeout(settings))
            else:
                # in this process (threads, one job): keep the problems for stage 2
                keep = backend == "threading" or jobs == 1
                finished = JoblibPool(jobs, backend).imap(functools.partial(task, keep=keep),
                                                          variants)
            results = _stage1(variants, finished, progress)
            for r in results:
                if isinstance(r, _Failure):
                    _raise(r)
            n2 = 1 if stage2_jobs is None else _stage2_jobs(int(stage2_jobs), backend)
            robust = robust_stage(results, settings, solve, jobs, backend, client, n2, progress,
                                  criterion=criterion)
        # the problems hold megabytes per variant: not kept in the result
        results = [replace(r, problem=None) for r in results]
    finally:
        if tmp is not None:
            tmp.cleanup()
    return BatchResult(tuple(results), robust, settings, sweep=sweep, provenance=provenance,
                       elapsed_s=time.perf_counter() - t0,
                       jobs=jobs if jobs > 0 else (os.cpu_count() or 1), backend=backend)
