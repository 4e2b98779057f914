"""Where parallel work runs: joblib workers or a Dask cluster (for the exact scans of one
engine, :mod:`selector.selection.algorithms.parallel`, and both stages of a batch study).

One concept: a pool of workers behind one protocol, which outlives the loss of its workers
(a task whose worker died runs again; a pool that can no longer run is :class:`Lost`).

:class:`JoblibPool` (``loky`` processes or threads) and :class:`DaskPool` (the workers of a
``distributed.Client``) have one protocol: a context manager with ``n_jobs`` and ``map(fn,
items) -> list`` in item order, ``imap(fn, items)`` yielding ``(index, result)`` as the
work finishes, and ``stream(fn, args)``: the same with the tasks made lazily (a window in
flight, so a task carries what the finished ones taught) and a task whose worker was lost
run again elsewhere.  Stage 1 of a batch (:mod:`selector.batch.runner`) runs the variants' own
searches through ``imap`` (its progress bar, and on Dask the futures collected as they finish,
to tell lost workers from slow variants); stage 2 (:mod:`selector.batch.stage2`) scores the
robust search's rows on threads and verifies its answer on every variant on either.  Workers
that went away end ``imap`` in :class:`Lost` (the caller says what finished).
:func:`dask_client` opens (or finds) the client; ``distributed`` is imported only by a Dask
run.  This module is on the lowest floor (it imports only :mod:`selector.errors`), so that
every stage above may run its work here.
"""

from __future__ import annotations

import ctypes
import functools
import itertools
import logging
import math
import os
import signal
import sys
import threading
import time
from concurrent.futures import FIRST_COMPLETED, CancelledError, Future, wait
from contextlib import contextmanager

from .errors import ClusterError, InputError, SelectorError

__all__ = ["JoblibPool", "DaskPool", "Lost", "dask_client", "worker_lost", "MAX_JOBS"]

#: Most local workers a run may ask for.
MAX_JOBS = 1024

#: Seconds between two looks at the finished futures of a Dask ``imap``.
POLL_S = 0.02

#: Times a task of ``stream`` is run again after the worker that ran it was lost.
RETRIES = 3

#: Seconds an idle loky worker of ``stream`` waits for work before it exits.
IDLE_S = 300

#: Seconds between two looks at the worker processes of a loky ``stream`` while no task
#: finishes, and how long one may have been dead, unnoticed by loky, before the pool is taken
#: for hung (:func:`_hung`).
LOOK_S, HUNG_S = 1.0, 3.0


class Lost(Exception):
    """The workers of an ``imap`` went away (a process killed, the cluster lost or stalled);
    the message says how, in one line."""


#: Exceptions a future raises when its worker went away (loky, concurrent.futures, Dask).
_LOST_NAMES = frozenset({"BrokenProcessPool", "TerminatedWorkerError", "KilledWorker",
                         "CancelledError", "FutureCancelledError", "CommClosedError"})


#: Freed blocks of up to this size stay in a worker's heap for the next task (glibc malloc's
#: ``M_MMAP_THRESHOLD``; twice as much may stay free at the heap's top, ``M_TRIM_THRESHOLD``).
#: Left to its defaults, a fresh worker process maps every large numpy temporary anew and
#: hands it back when freed: measured on a level-scan block, 9,000 page faults and a third more
#: CPU in a loky worker than in the long-running process that had scored the same block.
REUSE_BYTES = 64 << 20

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_TUNED: list = []


def reuse_freed_memory() -> bool:
    """Keep this process's freed memory for reuse (:data:`REUSE_BYTES`), once; where the C
    library is glibc (elsewhere nothing is changed).  Called by every task on a worker process
    of :class:`JoblibPool` and :class:`DaskPool`.  Returns whether the thresholds are set.

    Examples
    --------
    >>> reuse_freed_memory() in (True, False)
    True
    """
    if not _TUNED:
        ok = False
        if sys.platform.startswith("linux"):
            try:
                mallopt = ctypes.CDLL(None).mallopt         # absent from a non-glibc libc
                ok = bool(mallopt(_M_MMAP_THRESHOLD, REUSE_BYTES)) and \
                    bool(mallopt(_M_TRIM_THRESHOLD, 2 * REUSE_BYTES))
            except (OSError, AttributeError):
                ok = False
        _TUNED.append(ok)
    return _TUNED[0]


def _in_worker(fn, *args):
    """``fn(*args)`` on a worker process, its freed memory kept for reuse first."""
    reuse_freed_memory()
    return fn(*args)


#: Seconds between two looks of a local worker process at the process that started it.
PARENT_LOOK_S = 0.5
_WATCHED: list = []


def _watch_parent(parent: int) -> None:
    """On a local worker process: end it once ``parent``, the selecting process that started
    it, is gone; once per process (nothing on the selecting process itself).

    A selecting process that dies uncleanly (SIGKILL, a crash, a CI job's hard kill) cannot end
    its workers: a busy loky worker ran its task to the end (an upper-bound search to its
    deadline, an unlimited one for ever) and an idle one waited :data:`IDLE_S` for work.  Its
    parent gone, a process is given another (init or a subreaper): a thread of the worker looks
    every :data:`PARENT_LOOK_S`.  ``prctl(PR_SET_PDEATHSIG)`` would not do: it follows the
    thread that forked the worker, and loky forks from its manager thread too.
    """
    if _WATCHED or os.getpid() == parent:
        return
    _WATCHED.append(parent)

    def look():
        while os.getppid() == parent:
            time.sleep(PARENT_LOOK_S)
        os._exit(1)                        # its results have nobody to go to
    threading.Thread(target=look, name="selector-parent-watch", daemon=True).start()


def _on_local_worker(parent: int, fn, *args):
    """``fn(*args)`` on a worker process of :class:`JoblibPool`: watching ``parent``
    (:func:`_watch_parent`), its freed memory kept for reuse (:func:`_in_worker`)."""
    _watch_parent(parent)
    return _in_worker(fn, *args)


def _dask_task(fn, *args) -> tuple:
    """``client.submit``'s positional arguments for ``fn(*args)`` on a Dask worker process."""
    return (_in_worker, fn, *args)


def _connected(client) -> bool:
    """Whether the Dask ``client`` still reaches its scheduler."""
    try:
        return client.status == "running" and isinstance(client.scheduler_info(), dict)
    except Exception:
        return False


def _key(fn) -> str:
    """A task's key named after ``fn`` (not after the wrapper :func:`_in_worker`)."""
    return f"{getattr(fn, '__name__', 'task')}-{os.urandom(16).hex()}"


def worker_lost(exc: BaseException) -> bool:
    """Whether ``exc``, raised by a future's ``result()``, says its worker or cluster went away
    (not that the task itself failed).

    Examples
    --------
    >>> from concurrent.futures.process import BrokenProcessPool
    >>> worker_lost(BrokenProcessPool("gone")), worker_lost(ValueError("a bug"))
    (True, False)
    """
    return isinstance(exc, Lost) or type(exc).__name__ in _LOST_NAMES


def _top_up(flight: dict, source, window: int, made: int, submit) -> int:
    """Submit tasks from the lazy ``source`` (``submit(*args) -> future``) until ``window``
    are in flight, ``flight[future] = (index, args, tries)``; returns how many were made."""
    for a in itertools.islice(source, max(0, window - len(flight))):
        flight[submit(*a)] = (made, a, 0)
        made += 1
    return made


def _dead_workers(executor) -> bool:
    """Whether a worker process of the loky ``executor`` has died (not an idle worker's own
    exit, code 0); the look reaps it."""
    procs = getattr(executor, "_processes", None) or {}
    return any(p.exitcode not in (None, 0) for p in list(procs.values()))


def _kill_workers(executor) -> None:
    """SIGKILL every live worker process of the loky ``executor`` (its ``_processes``)."""
    for p in list((getattr(executor, "_processes", None) or {}).values()):
        if p.exitcode is None:
            try:
                os.kill(p.pid, getattr(signal, "SIGKILL", signal.SIGTERM))
            except OSError:                # already gone
                pass


def _unhang(executor) -> None:
    """End a loky pool whose manager waits forever for a result: a worker killed while it
    wrote one leaves half a message in the result pipe (loky's manager then blocks in its
    read, notices no death and fails no future) and may hold the pipe's lock (the other
    workers block on it).  Every worker process is killed and this process's end of the pipe
    closed, so that the read ends (the manager thread exits, and with it the wait for it at
    interpreter exit); the caller runs the tasks again on a fresh pool."""
    _kill_workers(executor)
    queue = getattr(executor, "_result_queue", None)
    try:
        queue._writer.close()
    except Exception:                      # no such pipe (another loky): nothing to close
        pass


#: Per thread: inside loky's start of a pool's workers (:func:`_workers_keep_sigint_blocked`).
_STARTING = threading.local()


def _workers_keep_sigint_blocked() -> None:
    """Worker processes loky starts from now on keep SIGINT blocked, from their first
    instruction; once per process.

    Ctrl-C signals the terminal's whole process group: a worker still starting (its ``site``,
    numpy) died of it printing a ``KeyboardInterrupt`` traceback (about one run in two when
    interrupted as the workers start).  The interrupt is the selecting process's to handle: it
    ends its workers (``shutdown(kill_workers=True)``, joblib's abort).  A child inherits the
    signal mask of the thread that forks it: the thread blocks SIGINT for loky's ``fork_exec``
    (not before it: starting the resource trackers unblocks it), as loky starts its own
    resource tracker.  When the workers are started by a pool (``_adjust_process_count``, of
    loky's executors and joblib's alike, from the thread asking for them or loky's manager
    thread) SIGINT stays blocked until the pool has registered them all: an interrupt arriving
    meanwhile is delivered then, once the pool's shutdown knows every worker to end.  Where
    loky starts its workers otherwise, nothing changes.
    """
    try:
        from joblib.externals.loky.backend import fork_exec as module
        from joblib.externals.loky.process_executor import ProcessPoolExecutor as Pool
    except ImportError:                    # another joblib: its workers as they were
        return
    spawn = getattr(module, "fork_exec", None)
    adjust = getattr(Pool, "_adjust_process_count", None)
    if spawn is None or adjust is None or not hasattr(signal, "pthread_sigmask") \
            or getattr(spawn, "keeps_sigint_blocked", False):
        return

    def unblocking(before):
        if signal.SIGINT not in before:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})

    @functools.wraps(spawn)
    def fork_exec(*args, **kwargs):
        before = signal.pthread_sigmask(signal.SIG_BLOCK, ())          # only looks
        try:
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
            return spawn(*args, **kwargs)
        finally:
            if not getattr(_STARTING, "inside", False):     # else: once all are registered
                unblocking(before)

    @functools.wraps(adjust)
    def _adjust_process_count(self, *args, **kwargs):
        before = signal.pthread_sigmask(signal.SIG_BLOCK, ())
        _STARTING.inside = True
        try:
            return adjust(self, *args, **kwargs)
        finally:
            _STARTING.inside = False
            unblocking(before)
    fork_exec.keeps_sigint_blocked = True
    module.fork_exec, Pool._adjust_process_count = fork_exec, _adjust_process_count


#: Warnings of the resource trackers (loky's, multiprocessing's) that remove the semaphores and
#: folders of a run ended at once (interrupted: its workers killed, its process ended by
#: ``os._exit``, :mod:`selector.cli`): the cleanup is theirs, the lines on stderr only noise.
_QUIET_TRACKERS = ("ignore::UserWarning:joblib.externals.loky.backend.resource_tracker",
                   "ignore::UserWarning:multiprocessing.resource_tracker")


def _quiet_resource_trackers() -> None:
    """Resource trackers started from now on do not warn of what they clean up (an interrupted
    run printed 2-4 lines after its one); once per process.  A tracker gets this process's
    warning options on its command line (``-W``, from ``sys.warnoptions``): adding them there
    changes no filter of this process."""
    for option in _QUIET_TRACKERS:
        if option not in sys.warnoptions:
            sys.warnoptions.append(option)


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
        if backend != "threading":
            _workers_keep_sigint_blocked()
            _quiet_resource_trackers()
        self._parallel = None
        self._executor, self._kill = None, {}

    def __enter__(self) -> "JoblibPool":
        return self

    def __exit__(self, *exc):
        if self._parallel is not None:
            self._parallel.__exit__(*exc)
            self._parallel = None
        if exc and exc[0] is not None:   # interrupted (Ctrl-C, SIGTERM) or failed
            executor = self._executor
            self.stop()                    # the workers go now, running tasks too
            if executor is not None and self._kill:
                # loky's manager thread kills them; one interrupted as it started the workers
                # never started, and the workers keep SIGINT blocked
                _kill_workers(executor)
        elif self._executor is not None:
            self._executor.shutdown(wait=True, **self._kill)
            self._executor = None

    def _fresh(self):
        """The executor of ``stream``, this pool's own (joblib's ``Parallel`` keeps the shared
        one): loky processes (a new pool after a worker died: the old one is broken) or
        threads."""
        if self.backend == "threading":
            from concurrent.futures import ThreadPoolExecutor
            if self._executor is None:
                self._executor, self._kill = ThreadPoolExecutor(self.n_jobs), {}
            return self._executor
        from joblib.externals.loky import ProcessPoolExecutor
        if self._executor is not None:
            self._executor.shutdown(wait=False, kill_workers=True)
        # the workers watch this process from their start (an idle one too), not from a task
        self._executor = ProcessPoolExecutor(max_workers=self.n_jobs, timeout=IDLE_S,
                                             initializer=_watch_parent, initargs=(os.getpid(),))
        self._kill = {"kill_workers": True}
        return self._executor

    def _task(self, fn):
        """``fn`` as the workers run it: on processes, with their freed memory kept and the
        selecting process watched (:func:`_on_local_worker`)."""
        if self.backend == "threading":
            return fn
        return functools.partial(_on_local_worker, os.getpid(), fn)

    def submit(self, fn, *args):
        """``fn(*args)`` on a worker of this pool (a process even when ``n_jobs`` is 1): a
        future (``done()``, ``result()``), e.g. a search beside the tasks of ``stream``; after
        the worker of an earlier one died, on a fresh pool (the old one is broken)."""
        if self._executor is None:
            self._fresh()
        try:
            return self._executor.submit(self._task(fn), *args)
        except Exception as exc:
            if not worker_lost(exc):
                raise
        return self._fresh().submit(self._task(fn), *args)

    def stop(self) -> None:
        """End the workers now, tasks running on them too (their results are not wanted)."""
        if self._executor is not None:
            self._executor.shutdown(wait=False, **self._kill)
            self._executor = None

    def stream(self, fn, args, *, window: int | None = None, retries: int = RETRIES):
        """``(i, fn(*args[i]))`` as the workers finish; ``args`` (an iterable of tuples) is
        read lazily, at most ``window`` tasks in flight (default two per worker).  A task whose
        worker process died is run again (on a fresh pool), at most ``retries`` times, then
        :class:`Lost`.  ``n_jobs`` 1 runs every task inline, in order.

        Examples
        --------
        >>> with JoblibPool(1) as pool:
        ...     list(pool.stream(pow, [(2, 3), (3, 2)]))
        [(0, 8), (1, 9)]
        """
        if self.n_jobs == 1:
            for i, a in enumerate(args):
                yield i, fn(*a)
            return
        from concurrent.futures.process import BrokenProcessPool
        from joblib.externals.loky.process_executor import TerminatedWorkerError
        lost_errors = (TerminatedWorkerError, BrokenProcessPool)
        window = 2 * self.n_jobs if window is None else max(1, int(window))
        executor = self._executor if self._executor is not None else self._fresh()
        fn = self._task(fn)

        def submit(*a):
            """``fn(*a)`` on the pool; a pool that broke since the last look (while the caller
            used a result) gives a future failed with the loss, run again like the others."""
            try:
                return executor.submit(fn, *a)
            except lost_errors as exc:
                failed = Future()
                failed.set_exception(exc)
                return failed

        source, made = iter(args), 0
        flight: dict = {}                          # future -> (index, args, tries)
        dead_since = None                          # a worker seen dead, no task finished since
        try:
            while True:
                made = _top_up(flight, source, window, made, submit)
                if not flight:
                    return
                done, _ = wait(list(flight), timeout=LOOK_S, return_when=FIRST_COMPLETED)
                again = []
                if not done and self.backend != "threading":
                    now = time.monotonic()
                    if not _dead_workers(executor):
                        dead_since = None
                    elif dead_since is None:
                        dead_since = now
                    elif now - dead_since > HUNG_S:      # loky waits for a result forever
                        _unhang(executor)
                        dead_since = None
                        for i, a, tries in flight.values():
                            if tries >= retries:
                                raise Lost(f"a worker process died {tries + 1} times running "
                                           "the same task (killed, or out of memory)")
                        again = [(i, a, tries + 1) for i, a, tries in flight.values()]
                        flight = {}
                else:
                    dead_since = None
                for f in done:
                    i, a, tries = flight.pop(f)
                    try:
                        result = f.result()
                    except lost_errors:
                        if tries >= retries:
                            raise Lost(f"a worker process died {tries + 1} times running the "
                                       "same task (killed, or out of memory)") from None
                        again.append((i, a, tries + 1))
                        continue
                    yield i, result
                if again:                          # the pool is broken: every task in flight
                    for f, (i, a, tries) in flight.items():     # is lost with it
                        f.cancel()
                        again.append((i, a, tries + 1))
                    flight = {}
                    executor = self._fresh()
                    for i, a, tries in sorted(again, key=lambda t: t[0]):
                        flight[submit(*a)] = (i, a, tries)
        finally:
            for f in flight:
                f.cancel()

    def map(self, fn, items) -> list:
        items = list(items)
        if self.n_jobs == 1 or len(items) < 2:
            return [fn(x) for x in items]
        from joblib import Parallel, delayed       # lazy: only a parallel map loads joblib
        if self._parallel is None:                 # one pool for every map of the block
            self._parallel = Parallel(n_jobs=self.n_jobs, backend=self.backend)
            self._parallel.__enter__()
        task = self._task(fn)
        return self._parallel(delayed(task)(x) for x in items)

    def imap(self, fn, items):
        """``(i, fn(items[i]))``, in item order as the workers finish them; :class:`Lost` when
        a worker process dies."""
        from joblib import Parallel, delayed
        from joblib.externals.loky.process_executor import TerminatedWorkerError
        run = Parallel(n_jobs=self.n_jobs, backend=self.backend, return_as="generator")
        task = self._task(fn)
        try:
            yield from enumerate(run(delayed(task)(x) for x in items))
        except TerminatedWorkerError:
            raise Lost("a worker process died (killed, or out of memory)") from None


class DaskPool:
    """The workers of a Dask ``client``: ``map(fn, items)`` as tasks (``pure=False``),
    gathered in item order; :meth:`scatter` sends data to the workers once (released on exit).
    A lost scheduler or worker is a one-line :class:`~selector.errors.ClusterError`.

    Examples
    --------
    An in-process cluster (a real one: ``Client("tcp://host:8786")``):

    >>> from distributed import Client
    >>> client = Client(processes=False, n_workers=1, dashboard_address=":0")
    >>> with DaskPool(client) as pool:
    ...     pool.map(abs, pool.scatter([-1, 2]))
    [1, 2]
    >>> client.close()
    """

    #: Tasks in flight per worker in :meth:`imap` (enough to keep every worker busy).
    WINDOW_PER_WORKER = 8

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

    def imap(self, fn, items, *, names=None, what: str = "task", lost_after: float = 30.0,
             stall_after: float = math.inf):
        """``(i, fn(items[i]))`` as the tasks finish, collected by one
        ``distributed.as_completed`` (a wait over the pending futures at each poll costs
        O(pending) each time).  :class:`Lost` when the scheduler is lost (the futures are
        cancelled: at once), no worker is there for ``lost_after`` seconds, no task finished
        for ``stall_after`` seconds (``what``: the tasks' name in that message), or a task
        killed the workers that ran it (``names[i]`` says which); the pending tasks are
        cancelled then.  At most :attr:`WINDOW_PER_WORKER` tasks per worker are in flight
        (the next one submitted as one finishes, a finished one released once fetched): the
        scheduler and the client hold a window of a large study, not all of it.

        Examples
        --------
        >>> from distributed import Client
        >>> client = Client(processes=False, n_workers=1, dashboard_address=":0")
        >>> with DaskPool(client) as pool:
        ...     dict(pool.imap(abs, [-1, 2]))
        {0: 1, 1: 2}
        >>> client.close()
        """
        from distributed import as_completed

        client = self.client
        address = getattr(getattr(client, "scheduler", None), "address", None)
        address = f"the Dask scheduler at {address}" if address else "the Dask scheduler"
        gone = f"lost the connection to {address} (stopped or unreachable)"
        items = list(items)
        names = names or [f"task {i}" for i in range(len(items))]
        # a window of tasks in flight, the next submitted as one finishes: the scheduler (and
        # the client, which holds the futures) keep O(workers) tasks, not the whole study,
        # and a finished task's result is released on the cluster once it is fetched
        window = max(2, self.WINDOW_PER_WORKER * self.n_jobs)
        index: dict = {}
        pending: set = set()
        tracker = as_completed([], raise_errors=False)
        submitted = 0

        def submit(n):
            nonlocal submitted
            for i in range(submitted, min(len(items), submitted + n)):
                f = client.submit(*_dask_task(fn, items[i]), pure=False, key=_key(fn))
                index[f.key] = i
                pending.add(f)
                tracker.add(f)
            submitted = min(len(items), submitted + n)

        submit(window)
        seen_workers = last_done = time.monotonic()
        checked = -math.inf
        try:
            while pending:
                done = tracker.next_batch(block=False)
                if not done:
                    time.sleep(POLL_S)
                for f in done:
                    if f.status == "finished":
                        try:
                            result = f.result(timeout=lost_after)
                        except (OSError, CancelledError, TimeoutError):
                            # the result lives on the cluster, which went away while fetched
                            raise Lost(f"lost the connection to {address}") from None
                        pending.discard(f)
                        last_done = time.monotonic()
                        i = index.pop(f.key)
                        f.release()
                        submit(1)
                        yield i, result
                    elif f.status == "error":
                        exc = f.exception()
                        if type(exc).__name__ == "KilledWorker":
                            raise Lost(f"{names[index[f.key]]} killed the Dask workers that "
                                       "ran it (out of memory?)")
                        raise exc
                    elif f.status == "cancelled":
                        raise Lost(gone)
                now = time.monotonic()
                if client.status != "running":
                    raise Lost(gone)
                if now - checked < 1.0:
                    continue                # ask the scheduler about its workers once a second
                checked = now
                if any(f.status == "cancelled" for f in pending):
                    raise Lost(gone)
                try:
                    workers = len(client.scheduler_info()["workers"])
                except Exception:           # the scheduler went away between the two checks
                    raise Lost(f"lost the connection to {address}") from None
                if workers:
                    seen_workers = now
                    if self.WINDOW_PER_WORKER * workers > window:   # workers joined
                        submit(self.WINDOW_PER_WORKER * workers - window)
                        window = self.WINDOW_PER_WORKER * workers
                elif now - seen_workers > lost_after:
                    raise Lost(f"{address} has had no workers for {lost_after:g} s (all lost)")
                if now - last_done > stall_after:
                    raise Lost(f"no {what} finished for {stall_after:g} s on {address}")
        finally:
            if pending:
                try:
                    client.cancel(list(pending))
                except Exception:
                    pass

    def submit(self, fn, *args):
        """``fn(*args)`` as one task on the cluster: a future (``done()``, ``result()``)."""
        future = self.client.submit(*_dask_task(fn, *args), pure=False, key=_key(fn))
        self._submitted = getattr(self, "_submitted", []) + [future]
        return future

    def stop(self) -> None:
        """Cancel the tasks of ``submit`` (their results are not wanted)."""
        try:
            self.client.cancel(getattr(self, "_submitted", []))
        except Exception:                  # the cluster is gone: nothing to cancel
            pass
        self._submitted = []

    def stream(self, fn, args, *, window: int | None = None, retries: int = RETRIES,
               lost_after: float = 30.0):
        """``(i, fn(*args[i]))`` as the tasks finish, ``args`` read lazily (at most ``window``
        tasks in flight, default two per worker).  A task whose worker left is rerun by the
        scheduler; one that killed its workers (``KilledWorker``) is submitted again at most
        ``retries`` times; :class:`Lost` when the scheduler is lost or no worker is there for
        ``lost_after`` seconds."""
        from distributed import wait as dask_wait

        client = self.client
        window = 2 * self.n_jobs if window is None else max(1, int(window))
        source, made = iter(args), 0
        flight: dict = {}                          # future -> (index, args, tries)
        seen_workers = time.monotonic()

        def submit(*a):
            return client.submit(*_dask_task(fn, *a), pure=False, key=_key(fn))

        def again(i, a, tries, why):           # a lost task, submitted again up to `retries`
            if tries >= retries:
                raise Lost(why)
            flight[submit(*a)] = (i, a, tries + 1)

        try:
            while True:
                made = _top_up(flight, source, window, made, submit)
                if not flight:
                    return
                try:
                    done = dask_wait(list(flight), timeout=1.0,
                                     return_when="FIRST_COMPLETED").done
                except TimeoutError:
                    done = set()
                except Exception:                  # the scheduler went away
                    raise Lost("lost the connection to the Dask scheduler") from None
                if not done:
                    if client.status != "running":
                        raise Lost("lost the connection to the Dask scheduler")
                    try:
                        workers = len(client.scheduler_info()["workers"])
                    except Exception:
                        raise Lost("lost the connection to the Dask scheduler") from None
                    now = time.monotonic()
                    if workers:
                        seen_workers = now
                    elif now - seen_workers > lost_after:
                        raise Lost(f"the Dask cluster has had no workers for {lost_after:g} s")
                    continue
                for f in done:
                    i, a, tries = flight.pop(f)
                    if f.status in ("finished", "cancelled"):
                        try:
                            if f.status == "cancelled":
                                raise CancelledError()
                            result = f.result(timeout=lost_after)
                        except (OSError, CancelledError, TimeoutError):
                            # the scheduler gone, or only the worker that held this result
                            # (it died between finishing the task and sending the result):
                            # then the task runs again, like one that killed its worker
                            if not _connected(client):
                                raise Lost("lost the connection to the Dask scheduler") from None
                            again(i, a, tries, f"a task's result was lost with its Dask worker "
                                               f"{tries + 1} times")
                            continue
                        yield i, result
                        continue
                    exc = f.exception()
                    if type(exc).__name__ != "KilledWorker":
                        raise exc
                    again(i, a, tries, f"a task killed the Dask workers that ran it {tries + 1} "
                                       "times (out of memory?)")
        finally:
            if flight:
                try:
                    client.cancel(list(flight))
                except Exception:
                    pass

    def map(self, fn, items, **kwargs) -> list:
        try:
            return self.client.gather(self.client.map(functools.partial(_in_worker, fn),
                                                      list(items), pure=False, **kwargs))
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
