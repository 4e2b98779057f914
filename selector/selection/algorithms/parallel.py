"""Where the blocks of the exact scans of one engine are scored: inline, on loky processes of
this machine, or on the workers of a Dask cluster.

A level of the exact scans (:mod:`.level_scan`, :mod:`.tree_scan`) is split into independent
*blocks* -- row ranges of the level's enumeration, or subtrees of the tree below a fixed depth
-- in an order that depends only on the problem, never on the number of workers.  The scan's
state (the evaluator, for the tree also its node bound) goes to each worker once: loky workers
read it from one file into a cache keyed by a token (:class:`_Ref`), a Dask cluster gets it
scattered to every worker; a block task carries only its rows (or subtree roots), the bound of
the level's incumbent and the deadline.  :class:`BlockPool` runs the tasks through the one
protocol of :mod:`selector.executor` (``stream``: tasks made lazily, a task whose worker was
lost run again), so a level is proven when every one of its blocks is scored, whoever scored
it.  The pool is opened at the first level with more than :data:`POOL_ROWS` rows: small
problems never start a worker; while local workers start (a second or so: spawn, import, the
state read), this process scores the level's first blocks itself, as the serial path does.

Why the answer does not depend on the workers: see :mod:`.blocks`.
"""

from __future__ import annotations

import copyreg
import os
import pickle
import shutil
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Any

from ...errors import ClusterError, InputError
from ...executor import MAX_JOBS, DaskPool, JoblibPool, Lost, dask_client

__all__ = ["Workers", "BlockPool", "SERIAL", "POOL_ROWS", "beside"]

#: Rows a level must have before the workers are started (below: inline, no start-up cost).
POOL_ROWS = 1 << 17

#: Backends of :class:`Workers`.
BACKENDS = ("loky", "threading", "dask")


@dataclass(frozen=True)
class Workers:
    """Where the blocks of an exact scan run.

    Attributes
    ----------
    jobs : int
        Local workers (``-1``: every core; 1: inline, no worker).  Ignored by ``dask``.
    backend : {"loky", "threading", "dask"}
        ``loky`` processes (default), threads (tests), or the workers of a Dask cluster.
    scheduler : str, optional
        The Dask scheduler's address (``dask``; None: ``client`` or the current client).
    client : distributed.Client, optional
        An open client (e.g. of a ``LocalCluster``), used instead of ``scheduler``.
    pool_rows : int
        Rows a level must have before the workers are started (:data:`POOL_ROWS`; 0: at the
        first level, tests).

    Examples
    --------
    >>> Workers(2).n_jobs, Workers(1).parallel
    (2, False)
    """

    jobs: int = 1
    backend: str = "loky"
    scheduler: str | None = None
    client: Any = field(default=None, compare=False, repr=False)
    pool_rows: int = POOL_ROWS

    def __post_init__(self):
        if self.backend not in BACKENDS:
            raise InputError(f"backend must be one of {', '.join(BACKENDS)}, got "
                             f"{self.backend!r}")
        j = self.jobs
        if not (isinstance(j, int) and not isinstance(j, bool) and (1 <= j <= MAX_JOBS or
                                                                    j == -1)):
            raise InputError(f"jobs must be 1..{MAX_JOBS} (or -1: every core), got {j!r}")

    @property
    def n_jobs(self) -> int:
        """Local workers (every core for ``-1``)."""
        return (os.cpu_count() or 1) if self.jobs == -1 else self.jobs

    @property
    def parallel(self) -> bool:
        """Whether blocks leave this process's thread (a cluster, or more than one job)."""
        return self.backend == "dask" or self.n_jobs > 1


#: Inline: every block in this process, in order.
SERIAL = Workers()

#: Scan states loaded by this (worker) process, by token: read once, reused by every block.
_LOADED: dict[str, Any] = {}


@dataclass(frozen=True)
class _Ref:
    """A scan state on a loky worker: its token and the file it is read from (once)."""

    token: str
    path: str

    def load(self):
        state = _LOADED.get(self.token)
        if state is None:
            with open(self.path, "rb") as fh:
                state = pickle.load(fh)
            _LOADED.clear()                      # one scan at a time per worker
            _LOADED[self.token] = state
        return state


def _mapping(d: dict):
    return MappingProxyType(d)


def _proxy(mp):
    return _mapping, (dict(mp),)


def _dump(obj, fh) -> None:
    """Pickle ``obj`` to ``fh``, the read-only mappings of an engine included."""
    p = pickle.Pickler(fh, protocol=pickle.HIGHEST_PROTOCOL)
    p.dispatch_table = {**copyreg.dispatch_table, MappingProxyType: _proxy}
    p.dump(obj)


def _call(ref, *args):
    """One block on a worker: the scan state (from the cache, the file, or scattered) scores
    it (``state.block(*args)``)."""
    state = ref.load() if isinstance(ref, _Ref) else ref
    return state.block(*args)


def _load(ref) -> None:
    """A worker's first task: read the scan state into its cache (it starts with it)."""
    ref.load()


class BlockPool:
    """Blocks of one scan, scored by ``state.block(*args)`` where the :class:`Workers` say
    (module docstring); a context manager.  ``state`` is sent to the workers once, when the
    first level large enough (``rows >= workers.pool_rows``) asks for them.

    Parameters
    ----------
    workers : Workers
    state : object
        Picklable, with ``block(*args)``; the inline path uses it as it is.
    """

    def __init__(self, workers: Workers, state):
        self.workers, self.state = workers, state
        self._pool = self._ref = self._dir = self._client_cm = None

    def __enter__(self) -> "BlockPool":
        return self

    def __exit__(self, *exc):
        try:
            if self._pool is not None:
                self._pool.__exit__(*exc)
        finally:
            if self._client_cm is not None:
                self._client_cm.__exit__(*exc)
            if self._dir is not None:
                shutil.rmtree(self._dir, ignore_errors=True)
            self._pool = self._ref = self._dir = self._client_cm = None

    def _open(self):
        w = self.workers
        if hasattr(self.state, "prepare"):
            self.state.prepare()
        if w.backend == "dask":
            if w.client is not None:
                client = w.client
            else:
                self._client_cm = dask_client(w.scheduler)
                client = self._client_cm.__enter__()
            self._pool = DaskPool(client, what="an exact-scan block").__enter__()
            self._ref = client.scatter(self.state, broadcast=True, hash=False)
            self._pool._scattered.append(self._ref)
        else:
            self._pool = JoblibPool(w.n_jobs, backend=w.backend).__enter__()
            if w.backend == "threading":
                self._ref = self.state
            else:
                self._dir = tempfile.mkdtemp(prefix="selector-scan-")
                path = os.path.join(self._dir, "state.pickle")
                with open(path, "wb") as fh:
                    _dump(self.state, fh)
                self._ref = _Ref(os.urandom(16).hex(), path)

    @property
    def n_jobs(self) -> int:
        """Workers the blocks are spread over (1 inline)."""
        if self._pool is not None:
            return self._pool.n_jobs
        return 1 if not self.workers.parallel else self.workers.n_jobs

    def stream(self, args, rows: int):
        """``(i, state.block(*args[i]))`` as the blocks finish (``args`` read lazily); inline,
        in order, when the workers are serial or the level has fewer than :data:`POOL_ROWS`
        ``rows``.  A lost cluster is a one-line :class:`~selector.errors.ClusterError`."""
        if not self.workers.parallel or (self._pool is None and rows < self.workers.pool_rows):
            for i, a in enumerate(args):
                yield i, self.state.block(*a)
            return
        args, first = iter(args), 0
        if self._pool is None:
            self._open()
            if isinstance(self._ref, _Ref):
                # local processes take a second or so to start and read the state: score the
                # first blocks here meanwhile (the screen learns its witnesses on them too)
                ready = [self._pool.submit(_load, self._ref) for _ in range(self._pool.n_jobs)]
                while not any(f.done() for f in ready):
                    a = next(args, None)
                    if a is None:
                        return
                    yield first, self.state.block(*a)
                    first += 1
        ref = self._ref
        try:
            for i, out in self._pool.stream(_call, ((ref, *a) for a in args)):
                yield first + i, out
        except Lost as exc:
            raise ClusterError(str(exc)) from None


@contextmanager
def beside(workers: Workers):
    """Where a search runs beside the blocks of a scan (``auto``'s upper bound): yields
    ``(pool, scan_workers)`` -- ``pool.submit(fn, *args)`` on one more local process or as a
    task of the same Dask cluster (the client opened once, shared) -- or None when the scan has
    the only core (then the two take turns).  The scan keeps every worker: the search beside
    it shares a core while it runs (it returns when its steps stop improving), and the scan has
    them all afterwards (measured: with one job fewer, a 180 s run on 2 cores left one idle
    after the upper bound's first seconds)."""
    if workers.backend == "dask":
        if workers.client is not None:
            yield DaskPool(workers.client), workers
            return
        with dask_client(workers.scheduler) as client:
            yield DaskPool(client), replace(workers, client=client)
        return
    if workers.n_jobs < 2:
        yield None
        return
    with JoblibPool(1, backend="loky" if workers.backend == "loky" else "threading") as pool:
        yield pool, workers
