"""Batch studies: one selection per engine variant, and the robust set for all of them (issue 7).

:func:`run_batch` evaluates a list of :class:`~selector.batch.sweep.Variant` (engine files, or a
sweep file read by :func:`selector.batch.sweep.read_sweep`) in two stages:

1. every variant's own minimal selection (:func:`selector.selection.select`), in parallel with
   joblib -- ``loky`` processes, threads, or a Dask distributed cluster through joblib's
   ``dask`` backend;
2. the **robust selection**: the combination with the fewest added states whose gain error is
   within tolerance on every variant at once (:mod:`selector.selection.robust`).

Stage 2 runs in the parent, serially, on purpose: its screening asks one variant after the
other and stops at the first that rejects a row (most rows die at the first variant), so the
variants of a level block are not independent work; and shipping the evaluators (the reference
solves, megabytes per variant) to joblib workers for each block would cost more than scoring it
(on ``engines/sweeps/staged_throttle.yaml``: stage 2 is 0.8 s of a 17 s batch of 27 variants).

The exact-reference solves ``M(jw)^-1 [E | C]`` of a variant are computed once and cached with
:class:`joblib.Memory` (:class:`CachedSolve`, keyed by the engine matrices and the grid): stage 2
reads what stage 1 computed, and a ``cache`` directory keeps them for later runs.  On a remote
Dask cluster the workers' cache directory is theirs; the client recomputes what it cannot read.
"""

from __future__ import annotations

import csv
import io
import json
import os
import sys
import tempfile
import time
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from typing import Mapping, Sequence

import joblib
import numpy as np
from joblib import Memory, Parallel, delayed

from ..errors import InputError, NumericalError, SelectorError
from ..model import Engine
from ..selection import Comparisons, Limits, Problem, RobustProblem, Selection, select, \
    select_robust
from ..selection.evaluate import reference_solve
from ..selection.result import RobustSelection
from ..spec import SETTINGS, ScoringSpec, check_settings
from .sweep import Variant, engine_from_state, engine_state

__all__ = ["BatchSettings", "CachedSolve", "VariantResult", "BatchResult", "run_batch",
           "select_variant", "BACKENDS"]

BACKENDS = ("loky", "threading", "dask")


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
    """

    scoring: Mapping = field(default_factory=dict)
    limits: Limits = Limits()
    compare: bool = True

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
            self._fn = Memory(self.location, verbose=0).cache(_solve_arrays, ignore=["source"])
        return self._fn(np.asarray(engine.D), np.asarray(engine.B), np.asarray(engine.C),
                        np.asarray(engine.E), engine.link_variable_index, engine.link_tau,
                        np.asarray(f_hz, float).ravel(), bool(check),
                        engine.source or engine.name)


# --- stage 1: one variant ---------------------------------------------------------------------
@dataclass(frozen=True)
class VariantResult:
    """A variant's own minimal selection (and its engine, to score the robust set on)."""

    name: str
    values: Mapping[str, float]
    selection: Selection
    state: dict = field(repr=False, compare=False)

    def engine(self) -> Engine:
        return engine_from_state(self.state)


@dataclass(frozen=True)
class _Failure:
    name: str
    kind: str
    message: str


def select_variant(variant: Variant, settings: BatchSettings, solve=None):
    """Stage 1 for one variant: build its engine and run the single-engine search.

    Returns a :class:`VariantResult`, or a failure record that :func:`run_batch` raises as a
    one-line error naming the variant (worker processes cannot print for us).
    """
    try:
        eng = variant.engine()
        sel = select(settings.problem(eng, solve=solve), limits=settings.limits,
                     comparisons=Comparisons() if settings.compare else None)
        return VariantResult(variant.name, dict(variant.values), sel, engine_state(eng))
    except SelectorError as exc:
        return _Failure(variant.name, type(exc).__name__, str(exc))


def _raise(f: _Failure):
    cls = NumericalError if f.kind == "NumericalError" else InputError
    raise cls(f"variant '{f.name}': {f.message}")


# --- running ----------------------------------------------------------------------------------
@contextmanager
def _parallel(backend: str, scheduler: str | None):
    """joblib backend context; for ``dask`` a ``distributed.Client`` on ``scheduler`` (or the
    current default client), closed afterwards when we opened it."""
    if backend not in BACKENDS:
        raise InputError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if backend != "dask":
        if scheduler:
            raise InputError("a scheduler address needs the dask backend")
        with joblib.parallel_config(backend=backend):
            yield
        return
    try:
        from distributed import Client, get_client      # optional dependency: lazy
    except ImportError:
        raise InputError("the dask backend needs dask.distributed (pip install 'selector[dask]')") \
            from None
    client, own = None, False
    if scheduler:
        try:
            client, own = Client(scheduler, timeout="10s"), True
        except Exception as exc:           # refused, timed out, bad address: one line
            raise InputError(f"cannot connect to the Dask scheduler at {scheduler}: {exc}") \
                from None
    else:
        try:
            client = get_client()
        except ValueError:
            raise InputError("the dask backend needs a scheduler address (or a running "
                             "distributed.Client)") from None
    try:
        with client.as_current(), joblib.parallel_config(backend="dask"):
            yield
    finally:
        if own:
            client.close()


@dataclass(frozen=True)
class BatchResult:
    """One selection per variant and the robust selection; JSON, CSV and the stdout table."""

    variants: tuple[VariantResult, ...]
    robust: RobustSelection
    settings: BatchSettings
    sweep: str | None = None
    elapsed_s: float = 0.0
    jobs: int = 1
    backend: str = "loky"

    def to_dict(self) -> dict:
        gaps = {g.name: g for g in self.robust.gaps}
        return {"sweep": self.sweep, "settings": self.settings.to_dict(),
                "variants": [{"name": v.name, "values": dict(v.values), **v.selection.to_dict(),
                              "robust": gaps[v.name].to_dict()} for v in self.variants],
                "robust": self.robust.to_dict(), "elapsed_s": self.elapsed_s,
                "jobs": self.jobs, "backend": self.backend}

    def to_json(self, path=None) -> str:
        text = json.dumps(self.to_dict(), indent=2)
        if path is not None:
            with open(path, "w") as fh:
                fh.write(text + "\n")
        return text

    def to_csv(self, path=None) -> str:
        """One row per variant: varied values, own selection, the robust set's cost and error."""
        keys = list(dict.fromkeys(k for v in self.variants for k in v.values))
        delays = [c.delay for c in self.robust.choices]
        gaps = {g.name: g for g in self.robust.gaps}
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["variant", *keys, *(f"own:{d}" for d in delays), "own_added_states",
                    "own_max_error", "own_feasible", "robust_added_states", "extra_states",
                    "robust_max_error", "robust_feasible"])
        for v in self.variants:
            s, g = v.selection, gaps[v.name]
            names = s.names
            w.writerow([v.name, *(v.values.get(k, "") for k in keys),
                        *(names.get(d, "") for d in delays), s.added_states,
                        repr(float(s.max_error)), s.feasible, g.added_states, g.extra_states,
                        repr(float(g.max_error)), g.feasible])
        text = buf.getvalue()
        if path is not None:
            with open(path, "w", newline="") as fh:
                fh.write(text)
        return text


def run_batch(variants: Sequence[Variant], settings: BatchSettings | None = None, *,
              jobs: int | None = None, backend: str = "loky", scheduler: str | None = None,
              cache: str | os.PathLike | None = None, progress: bool = False,
              sweep: str | None = None) -> BatchResult:
    """Every variant's own selection (in parallel) and the robust selection.

    Parameters
    ----------
    variants : sequence of Variant
        :func:`selector.batch.sweep.read_sweep` ``.variants`` or
        :func:`selector.batch.sweep.variants_from_files`.
    settings : BatchSettings
    jobs : int, optional
        Parallel workers (joblib ``n_jobs``); default all cores.
    backend : {"loky", "threading", "dask"}
        ``dask``: joblib's dask backend on the cluster of ``scheduler`` (an address such as
        ``tcp://host:8786``), or on the current ``distributed.Client`` when not given.
    cache : path, optional
        :class:`joblib.Memory` directory of the exact-reference solves (kept); default a
        temporary directory for this run.
    progress : bool
        tqdm bars on stderr.

    Raises
    ------
    SelectorError
        A variant's model or settings are bad (the message names the variant).
    """
    settings = settings or BatchSettings()
    if not variants:
        raise InputError("no variants: give engine files or a sweep")
    jobs = -1 if jobs is None else int(jobs)
    if jobs == 0 or jobs < -1:
        raise InputError(f"jobs must be >= 1 (or -1: all cores), got {jobs}")
    t0 = time.perf_counter()
    tmp = None
    if cache is None:
        tmp = tempfile.TemporaryDirectory(prefix="selector-cache-")
        cache = tmp.name
    solve = CachedSolve(os.fspath(cache))
    try:
        with _parallel(backend, scheduler):
            tasks = (delayed(select_variant)(v, settings, solve) for v in variants)
            gen = Parallel(n_jobs=jobs, return_as="generator")(tasks)
            if progress:
                from tqdm import tqdm        # lazy: only when a bar is wanted
                gen = tqdm(gen, total=len(variants), desc="variants", unit="variant",
                           file=sys.stderr, leave=False)
            results = list(gen)
        for r in results:
            if isinstance(r, _Failure):
                _raise(r)
        problems = [settings.problem(r.engine(), solve=solve) for r in results]
        robust = select_robust(RobustProblem(problems, [r.name for r in results],
                                             [r.selection for r in results]),
                               limits=settings.limits, progress=progress)
    finally:
        if tmp is not None:
            tmp.cleanup()
    return BatchResult(tuple(results), robust, settings, sweep=sweep,
                       elapsed_s=time.perf_counter() - t0,
                       jobs=jobs if jobs > 0 else (os.cpu_count() or 1), backend=backend)
