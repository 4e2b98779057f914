"""Where the work of both batch stages runs: joblib workers or a Dask cluster.

:class:`JoblibPool` (``loky`` processes or threads) and :class:`DaskPool` (the workers of a
``distributed.Client``) have one protocol: a context manager with ``n_jobs`` and ``map(fn,
items) -> list`` in item order.  Stage 1 (:mod:`.runner`) runs the variants' own searches on
them (``JoblibPool.imap`` for its progress bar; on Dask it collects futures as they finish, to
tell lost workers from slow variants); stage 2 (:mod:`.stage2`) scores the robust search's rows
on threads and verifies its answer on every variant on either.  :func:`dask_client` opens (or
finds) the client.  ``distributed`` is imported only by a Dask run.
"""

from __future__ import annotations

import logging
import os
from contextlib import contextmanager

from joblib import Parallel, delayed

from ..errors import ClusterError, InputError, SelectorError

__all__ = ["JoblibPool", "DaskPool", "dask_client"]


class JoblibPool:
    """``n_jobs`` joblib workers of ``backend`` (threads by default; ``-1``: every core), one
    pool for every ``map`` inside the ``with`` block; ``n_jobs`` 1 runs inline.

    Examples
    --------
    >>> with JoblibPool(2) as pool:
    ...     pool.map(lambda x: x * x, [1, 2, 3])
    [1, 4, 9]
    """

    def __init__(self, n_jobs: int, backend: str = "threading"):
        self.n_jobs = (os.cpu_count() or 1) if n_jobs == -1 else max(1, int(n_jobs))
        self.backend = backend
        self._parallel = None

    def __enter__(self) -> "JoblibPool":
        if self.n_jobs > 1:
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
        return self._parallel(delayed(fn)(x) for x in items)

    def imap(self, fn, items):
        """``fn(x)`` for each item, yielded in item order as the workers finish them."""
        yield from Parallel(n_jobs=self.n_jobs, backend=self.backend,
                            return_as="generator")(delayed(fn)(x) for x in items)


class DaskPool:
    """The workers of a Dask ``client``: ``map(fn, items)`` as tasks (``pure=False``),
    gathered in item order; :meth:`scatter` sends data to the workers once (released on exit).
    A lost scheduler or worker is a one-line :class:`~selector.errors.ClusterError`.

    Examples
    --------
    >>> with DaskPool(client) as pool:                                   # doctest: +SKIP
    ...     pool.map(abs, pool.scatter([-1, 2]))
    [1, 2]
    """

    def __init__(self, client, what: str = "a task", finished: tuple = ()):
        self.client, self.what, self.finished = client, what, tuple(finished)
        self._scattered = []

    @property
    def n_jobs(self) -> int:
        return max(1, len(self.client.scheduler_info().get("workers", {})))

    def __enter__(self) -> "DaskPool":
        return self

    def __exit__(self, *exc):
        if self._scattered:
            try:
                self.client.cancel(self._scattered)
            except Exception:                  # the cluster is gone: nothing to release
                pass
            self._scattered = []

    def scatter(self, items) -> list:
        """Futures of ``items`` on the workers (each sent once, not with every task)."""
        futures = self.client.scatter(list(items), hash=False)
        self._scattered += futures
        return futures

    def map(self, fn, items, **kwargs) -> list:
        try:
            return self.client.gather(self.client.map(fn, list(items), pure=False, **kwargs))
        except SelectorError:
            raise
        except Exception as exc:               # lost workers or scheduler: one line
            raise ClusterError(f"{self.what} on the Dask cluster failed ({type(exc).__name__}: "
                               f"{' '.join(str(exc).split())[:200]})",
                               finished=self.finished, pending=()) from None


@contextmanager
def dask_client(scheduler: str | None):
    """A ``distributed.Client`` on ``scheduler`` (or the current default client), closed
    afterwards when opened here; its lost-connection tracebacks are silenced (the
    :class:`~selector.errors.ClusterError` says it in one line)."""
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
            raise InputError(f"cannot connect to the Dask scheduler at {scheduler}: "
                             f"{' '.join(str(exc).split())[:200]}") from None
    else:
        try:
            client = get_client()
        except ValueError:
            raise InputError("the dask backend needs a scheduler address (or a running "
                             "distributed.Client)") from None
    logs = [logging.getLogger(n) for n in ("distributed", "distributed.client")]
    levels = [log.level for log in logs]
    if own:
        for log in logs:
            log.setLevel(logging.CRITICAL)
    try:
        yield client
    finally:
        if own:
            try:
                client.close(timeout=5)
            except Exception:              # the scheduler is gone: nothing left to close
                pass
            for log, level in zip(logs, levels):
                log.setLevel(level)
