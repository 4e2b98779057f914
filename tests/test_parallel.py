"""The exact scans of one engine on many workers (selector.selection.algorithms.parallel).

The answer must not depend on where the blocks ran: the serial scan (every block inline, in
order) is the reference, and every field of the outcome that a user sees is compared bit for
bit with the same scan on 2 loky workers, on a Dask cluster, and with a worker killed while it
scored a block.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np
import pytest

from selector.errors import ClusterError
from selector.executor import JoblibPool
from selector.model import load_engine
from selector.selection import Problem
from selector.selection.algorithms import LevelScan, Limits, TreeScan
from selector.selection.algorithms.blocks import _RowsState
from selector.selection.algorithms.level_scan import _Levels
from selector.selection.algorithms import tree_scan
from selector.selection.algorithms.parallel import BlockPool, Workers
from selector.spec import ScoringSpec

ROOT = Path(__file__).resolve().parents[1]


def _problem(name: str, **settings) -> Problem:
    eng = load_engine(ROOT / "engines" / name)
    return Problem(eng, ScoringSpec.for_engine(eng, **settings))


def _same(a, b) -> None:
    """Every field of two outcomes that the result shows, bit for bit."""
    assert (a.row is None) == (b.row is None)
    if a.row is not None:
        assert np.array_equal(a.row, b.row)
    assert np.array_equal(a.per_channel, b.per_channel)
    assert np.array_equal(a.at_hz, b.at_hz)
    for f in ("feasible", "lower_bound", "lower_bound_reason", "evaluated", "searched_up_to",
              "stopped_by", "warnings"):
        assert getattr(a, f) == getattr(b, f), f
    assert [(p.added_states, p.max_error, dict(p.selection), p.proven) for p in a.pareto] == \
        [(p.added_states, p.max_error, dict(p.selection), p.proven) for p in b.pareto]


@pytest.fixture(scope="module")
def staged():
    return _problem("staged_combustion.yaml", fmax=50, tolerance=0.05)


@pytest.mark.parametrize("scan, split", [(LevelScan, None), (TreeScan, None),
                                         pytest.param(TreeScan, 16, marks=pytest.mark.slow)])
def test_two_loky_workers_give_the_serial_answer_bit_for_bit(staged, scan, split, monkeypatch):
    if split is not None:
        # levels split into subtrees at a front of 16 nodes (the staged engine's fronts stay
        # below the default 512): the subtree blocks run on the workers too
        monkeypatch.setattr(tree_scan, "_SPLIT", split)
        b = tree_scan._Bounder(staged)
        order = TreeScan._order(staged, b)
        lvp = _Levels([staged.costs[i] for i in order])
        front = tree_scan._descend(lvp, b, order, 7, np.zeros((1, 0), int), np.zeros(1, int),
                                   0, None, split=split)[1]
        assert len(front) >= split, "no subtree block: the case would test nothing new"
    serial = scan().run(staged)
    assert serial.feasible and serial.lower_bound == staged.cost(serial.row) == 7
    # pool_rows=0: the workers score every level, even the first ones
    two = scan(workers=Workers(2, pool_rows=0)).run(staged)
    _same(serial, two)


def _die_once(marker: str, x: int) -> int:
    """Kill the worker process the first time (the marker file says it happened)."""
    if x == 3 and not os.path.exists(marker):
        open(marker, "w").close()
        os._exit(1)
    return x * x


@pytest.mark.slow                    # worker processes started (1-5 s): CI's test-slow
def test_a_task_whose_worker_died_is_run_again(tmp_path):
    marker = str(tmp_path / "died")
    with JoblibPool(2, backend="loky") as pool:
        out = dict(pool.stream(_die_once, [(marker, i) for i in range(8)]))
    assert os.path.exists(marker), "no worker died: the test proved nothing"
    assert out == {i: i * i for i in range(8)}


#: A loky worker killed while it writes its result: half a message in the result pipe (here
#: written on purpose), which loky's manager waits for the rest of forever.
_HALF_WRITTEN = """
import gc, os, struct, sys
from selector.executor import JoblibPool

def die_writing(marker, x):
    if x == 3 and not os.path.exists(marker):
        open(marker, "w").close()
        queue = next(o for o in gc.get_objects() if type(o).__name__ == "SimpleQueue")
        os.write(queue._writer.fileno(), struct.pack("!i", 1 << 20) + b"half a result")
        os._exit(1)
    return x * x

with JoblibPool(2, backend="loky") as pool:
    print(sorted(pool.stream(die_writing, [(sys.argv[1], i) for i in range(8)])))
"""


@pytest.mark.slow                    # a worker killed, the pool's hang check waits: 5-10 s
def test_a_worker_killed_while_it_writes_its_result_hangs_nothing(tmp_path):
    """The run goes on with every result, and the process exits (a stuck loky manager thread
    hung both the scan and the interpreter's exit, which waits for it)."""
    import subprocess
    import sys
    marker = tmp_path / "died"
    try:
        run = subprocess.run([sys.executable, "-c", _HALF_WRITTEN, str(marker)],
                             capture_output=True, text=True, timeout=60, cwd=ROOT)
    except subprocess.TimeoutExpired:
        pytest.fail("the pool hung after its worker died writing a result")
    assert marker.exists(), "no worker died: the test proved nothing"
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == str([(i, i * i) for i in range(8)])


def _die_later(marker: str, x: int) -> int:
    """Kill the worker process half a second into task 3 (once): the pool breaks while the
    caller is busy with an earlier result."""
    if x == 3 and not os.path.exists(marker):
        open(marker, "w").close()
        time.sleep(0.5)
        os._exit(1)
    return x * x


@pytest.mark.slow                    # a worker killed, the pool's hang check waits: 5-10 s
def test_a_pool_that_broke_while_the_caller_used_a_result_is_replaced(tmp_path):
    """The next task's submission found the pool broken: it raised TerminatedWorkerError out
    of the scan (an internal error, exit 4) instead of running the tasks again."""
    marker = str(tmp_path / "died")
    out = {}
    with JoblibPool(2, backend="loky") as pool:
        for i, r in pool.stream(_die_later, [(marker, i) for i in range(8)], window=2):
            out[i] = r
            time.sleep(1.0)                  # the caller's work on a result
    assert os.path.exists(marker), "no worker died: the test proved nothing"
    assert out == {i: i * i for i in range(8)}


class _Dying(_RowsState):
    """A level scan's state whose worker dies scoring the third block it is given (once; never
    the driver, which scores the first blocks itself while the workers start)."""

    def __init__(self, ev, tol, marker):
        super().__init__(ev, tol)
        self.marker, self.seen, self.driver = marker, 0, os.getpid()

    def block(self, *args):
        if os.getpid() == self.driver:
            return super().block(*args)
        self.seen += 1
        if self.seen == 3 and not os.path.exists(self.marker):
            open(self.marker, "w").close()
            os._exit(1)
        return super().block(*args)


@pytest.mark.slow                    # worker processes started (1-5 s): CI's test-slow
def test_blocks_of_a_lost_worker_are_rescored_and_the_proof_holds(staged, tmp_path):
    serial = LevelScan().run(staged)
    marker = str(tmp_path / "died")
    scan = LevelScan(workers=Workers(2, pool_rows=0))
    state = _Dying(staged.evaluator, staged.tolerance, marker)
    original = BlockPool.__init__

    def with_dying_state(self, workers, _state):
        original(self, workers, state)

    BlockPool.__init__ = with_dying_state
    try:
        lost = scan.run(staged)
    finally:
        BlockPool.__init__ = original
    assert os.path.exists(marker), "no worker died: the test proved nothing"
    _same(serial, lost)


@pytest.mark.slow                    # the exhaustive check of the proven levels: ~2 minutes
def test_a_time_limit_keeps_the_completed_levels_proven():
    P = _problem("multi_chamber.yaml", fmax=50, tolerance=0.05)
    out = LevelScan(workers=Workers(2, pool_rows=0)).run(P, Limits(time_limit=2))
    assert out.stopped_by == "time" and not out.feasible
    top = out.searched_up_to
    assert top is not None and top >= 0 and out.lower_bound == top + 1
    assert out.lower_bound_reason == f"levels 0-{top} exhausted"
    assert f"every combination with at most {top} added states was checked" in out.warnings[0]
    # the levels it calls proven (up to 4: 31,595 rows): no combination there meets the
    # tolerance, by the exhaustive scan (every row on the full grid, no screening), serial
    check = LevelScan(exhaustive=True, stop_at=min(top, 4)).run(P)
    assert not check.feasible and check.searched_up_to == min(top, 4)


@pytest.mark.slow
def test_a_dask_cluster_gives_the_serial_answer_even_when_a_worker_dies(staged, tmp_path):
    distributed = pytest.importorskip("distributed")
    serial = TreeScan().run(staged)
    serial_levels = LevelScan().run(staged)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cluster, \
            distributed.Client(cluster) as client:
        dask = Workers(backend="dask", client=client, pool_rows=0)
        _same(serial, TreeScan(workers=dask).run(staged))
        marker = str(tmp_path / "died")
        state = _Dying(staged.evaluator, staged.tolerance, marker)
        original = BlockPool.__init__

        def with_dying_state(self, workers, _state):
            original(self, workers, state)

        BlockPool.__init__ = with_dying_state
        try:
            lost = LevelScan(workers=dask).run(staged)
        finally:
            BlockPool.__init__ = original
        assert os.path.exists(marker), "no worker died: the test proved nothing"
        _same(serial_levels, lost)


@pytest.mark.slow
def test_the_json_of_one_engine_is_the_same_with_1_and_2_jobs(cli, tmp_path):
    """The command line on the 13-delay engine: its level 5 (204,061 rows) is scored by the
    workers; every field of the JSON but the run's time and date is the same."""
    docs = []
    for jobs in ("1", "2"):
        path = tmp_path / f"jobs{jobs}.json"
        code, out, err = cli([str(ROOT / "engines" / "multi_chamber.yaml"), "--fmax", "50",
                              "--tolerance", "51%", "--algorithm", "levels", "--jobs", jobs,
                              "--time-limit", "600", "-q", "--json", str(path)])
        assert code == 0, err
        docs.append(json.loads(path.read_text()))
    for d in docs:
        assert d["added_states"] == 5 and d["proven"]
        d.pop("elapsed_s")
        d["provenance"].pop("created_utc")
    assert docs[0] == docs[1]


def test_parallel_flags_that_do_not_apply_are_refused_in_one_line(cli):
    staged = str(ROOT / "engines" / "staged_combustion.yaml")
    lock = str(ROOT / "results" / "staged_combustion.lock.json")
    for argv, flag in (([staged, "--check", lock, "--jobs", "2"], "--jobs"),
                       ([staged, "--scheduler", "tcp://127.0.0.1:1"], "--scheduler"),
                       ([staged, "--backend", "dask", "--jobs", "2"], "--jobs"),
                       # the upper-bound search alone has no exact scan to spread
                       ([staged, "--algorithm", "milp", "--jobs", "2"], "--jobs"),
                       ([staged, "--algorithm", "milp", "--backend", "threading"],
                        "--backend")):
        code, out, err = cli([*argv, "-q"])
        assert code == 2 and flag in err and len(err.strip().splitlines()) == 1, err


def test_a_dask_run_is_refused_at_once_when_it_has_no_cluster(cli):
    """The staged engine never starts a worker (no level reaches the workers' rows): without
    its cluster connected first, a bad --scheduler passed silently (exit 0)."""
    pytest.importorskip("distributed")
    staged = str(ROOT / "engines" / "staged_combustion.yaml")
    for argv, said in ((["--scheduler", "not-an-address"], "not-an-address"),
                       ([], "--scheduler")):
        code, out, err = cli([staged, "--backend", "dask", *argv, "-q"])
        assert code == 2 and len(err.strip().splitlines()) == 1, err
        assert said in err and "Traceback" not in err and out == "", err


class _DyingUpper:
    """The upper-bound search, whose worker process dies the first time it starts (the marker
    file says it happened); when run again it leaves a second file and searches."""

    name = "milp"

    def __init__(self, marker: str):
        from selector.selection.algorithms import Milp
        self.marker, self.upper, self.driver = marker, Milp(), os.getpid()

    def run(self, problem, limits=Limits(), *, progress=False):
        if os.getpid() != self.driver and not os.path.exists(self.marker):
            open(self.marker, "w").close()
            os._exit(1)
        open(self.marker + ".again", "w").close()
        return self.upper.run(problem, limits, progress=progress)


@pytest.mark.slow
def test_auto_runs_its_upper_bound_again_when_its_worker_died(tmp_path):
    """One killed process must not cost the answer: the 13-delay engine's tree scan cannot
    reach a feasible level in 10 s, so without the upper bound (lost with its worker, and not
    run again) the run ended infeasible."""
    from selector.selection.algorithms import Auto
    P = _problem("multi_chamber.yaml", fmax=50, tolerance=0.05)
    marker = str(tmp_path / "died")
    out = Auto(upper=_DyingUpper(marker), workers=Workers(2)).run(P, Limits(time_limit=10))
    assert os.path.exists(marker), "the worker did not die: the test proved nothing"
    assert os.path.exists(marker + ".again"), "the upper-bound search was not run again"
    assert out.feasible and P.cost(out.row) > out.lower_bound, out.warnings
    assert not any("lost" in w for w in out.warnings), out.warnings


def _losing_after(levels: int, monkeypatch) -> None:
    """Every scan's pool loses its cluster at its level number ``levels`` (0-based count of
    the levels it streams): what ``BlockPool.stream`` raises when the scheduler is gone."""
    original, calls = BlockPool.stream, {"n": 0}

    def stream(self, args, rows):
        calls["n"] += 1
        if calls["n"] > levels:
            raise ClusterError("lost the connection to tcp://10.0.0.1:8786")
        yield from original(self, args, rows)

    monkeypatch.setattr(BlockPool, "stream", stream)


@pytest.mark.parametrize("scan", [LevelScan, TreeScan])
def test_a_lost_cluster_ends_the_scan_with_its_completed_levels_proven(staged, scan,
                                                                       monkeypatch):
    whole = scan().run(staged)
    assert whole.feasible and whole.lower_bound == 7
    _losing_after(4, monkeypatch)                     # levels 0-3 scored, then the loss
    out = scan().run(staged)
    assert out.stopped_by == "workers" and not out.feasible
    assert out.searched_up_to == 3 and out.lower_bound == 4
    assert out.lower_bound_reason == "levels 0-3 exhausted"
    assert out.warnings == ("search stopped when it lost its workers (lost the connection to "
                            "tcp://10.0.0.1:8786): every combination with at most 3 added "
                            "states was checked, larger ones were not",)
    # what it calls proven is: the full scan's minimum is above it, and the best set it shows
    # is the full scan's best of those levels (its Pareto points up to 3 states)
    assert whole.lower_bound > out.searched_up_to
    assert [(p.added_states, p.max_error) for p in out.pareto] == \
        [(p.added_states, p.max_error) for p in whole.pareto if p.added_states <= 3]


def test_a_lost_cluster_fails_the_command_keeps_the_proof_and_resumes(cli, tmp_path,
                                                                    monkeypatch):
    engine = str(ROOT / "engines" / "staged_combustion.yaml")
    settings = [engine, "--fmax", "50", "--tolerance", "5%", "--algorithm", "levels", "-q"]
    whole_json = tmp_path / "whole.json"
    assert cli([*settings, "--json", str(whole_json)])[0] == 0
    whole = json.loads(whole_json.read_text())
    lost_json = tmp_path / "lost.json"
    with monkeypatch.context() as m:
        _losing_after(4, m)
        code, out, err = cli([*settings, "--json", str(lost_json)])
    assert code == 2
    last = err.strip().splitlines()[-1]
    assert "the search lost its workers; the levels it completed are proven (lower bound 4)" \
        in last and "--resume" in last
    lost = json.loads(lost_json.read_text())
    assert lost["stopped_by"] == "workers" and lost["proof"]["lower_bound"] == 4
    assert not lost["feasible"]
    resumed_json = tmp_path / "resumed.json"
    assert cli([*settings, "--json", str(resumed_json), "--resume", str(lost_json)])[0] == 0
    resumed = json.loads(resumed_json.read_text())
    for key in ("selection", "added_states", "max_error", "lower_bound", "proven"):
        assert resumed[key] == whole[key], key


def _tuned():
    from selector import executor
    return list(executor._TUNED), os.getpid()


@pytest.mark.slow                    # worker processes started (1-5 s): CI's test-slow
def test_tasks_on_worker_processes_keep_their_freed_memory_for_reuse():
    """Every task on a loky worker first sets glibc malloc's thresholds (a fresh process
    otherwise maps and page-faults every large temporary anew: a third more CPU per block)."""
    from selector.executor import reuse_freed_memory
    expected = [reuse_freed_memory()]           # True where the C library is glibc
    with JoblibPool(2, backend="loky") as pool:
        out = dict(pool.stream(_tuned, [() for _ in range(4)]))
        beside = pool.submit(_tuned).result()
    assert {pid for _, pid in out.values()} != {os.getpid()}
    assert all(tuned == expected for tuned, _ in out.values()) and beside[0] == expected


#: Where SIGINT is blocked: in loky workers of each way a pool runs them, and in this process.
_SIGINT_MASKS = """
import json, os, signal, sys, time
from selector.executor import JoblibPool

def blocked(*_):
    time.sleep(0.3)                          # every worker gets a task
    return signal.SIGINT in signal.pthread_sigmask(signal.SIG_BLOCK, []), os.getpid()

def fresh():                                 # joblib's shared executor: its workers anew
    from joblib.externals.loky import get_reusable_executor
    get_reusable_executor().shutdown(wait=True, kill_workers=True)

out = {}
with JoblibPool(2, backend="loky") as pool:
    out["stream"] = [r for _, r in pool.stream(blocked, [() for _ in range(4)])]
    out["submit"] = [pool.submit(blocked).result()]
with JoblibPool(2, backend="loky") as pool:
    out["map"] = pool.map(blocked, range(4))
fresh()
out["imap"] = [r for _, r in JoblibPool(2, backend="loky").imap(blocked, range(4))]
out["here"] = [blocked()]
print(json.dumps(out))
"""


@pytest.mark.slow                    # worker processes started (1-5 s): CI's test-slow
def test_loky_workers_keep_sigint_blocked_from_their_start_and_this_process_does_not():
    """Ctrl-C signals the whole process group: a worker still starting died of it printing a
    KeyboardInterrupt traceback (a fresh-clone review: about one interrupted run in two).
    Every loky worker starts with SIGINT blocked (the selecting process ends them), whichever
    way the pool runs its tasks; the selecting process itself keeps SIGINT deliverable."""
    import subprocess
    import sys
    run = subprocess.run([sys.executable, "-c", _SIGINT_MASKS], capture_output=True, text=True,
                         timeout=120, check=True)
    out = json.loads(run.stdout)
    here = out.pop("here")[0]
    assert here[0] is False
    for way, results in out.items():
        assert results and all(pid != here[1] for _, pid in results), way
        assert all(blocked for blocked, _ in results), way
        if way != "submit":                  # both workers ran tasks: both were checked
            assert len({pid for _, pid in results}) == 2, (way, results)


#: An interrupt that arrives while loky starts a pool's workers (held back until they are
#: registered), then whether any of them is still alive.
_INTERRUPTED_START = """
import json, os, signal, time
from joblib.externals.loky.process_executor import ProcessPoolExecutor as Pool
start = Pool._adjust_process_count

def adjust(self, *args):
    start(self, *args)
    os.kill(os.getpid(), signal.SIGINT)       # blocked now: delivered once they are registered

Pool._adjust_process_count = adjust
from selector.executor import JoblibPool
pids = []
try:
    with JoblibPool(2, backend="loky") as pool:
        ex = pool._fresh()
        pool.submit(os.getpid)
except KeyboardInterrupt:
    pids = [p.pid for p in ex._processes.values()]
time.sleep(1.0)

def alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except FileNotFoundError:
        return False
print(json.dumps({"pids": pids, "alive": [p for p in pids if alive(p)]}))
"""


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="reads /proc")
def test_an_interrupt_as_loky_starts_the_workers_leaves_none_of_them_running():
    """The interrupt waits until the workers are registered, and the pool's exit kills them
    even though loky's manager thread (which kills them on shutdown) never started; they keep
    SIGINT blocked, so nothing else would end them (a review found one left running)."""
    import subprocess
    import sys
    run = subprocess.run([sys.executable, "-c", _INTERRUPTED_START], capture_output=True,
                         text=True, timeout=120, check=True)
    out = json.loads(run.stdout)
    assert len(out["pids"]) == 2 and out["alive"] == [], out


#: A selecting process with loky workers of both kinds (joblib's shared ones, a pool's own),
#: one of them busy for two minutes: it prints their pids, then waits to be killed.
_ORPHANED = """
import os, time
from selector.executor import JoblibPool

def pid(*_):
    time.sleep(0.2)                          # every worker gets a task
    return os.getpid()

pool = JoblibPool(2, backend="loky")
pids = set(pool.map(pid, range(4)))
pids |= {p for _, p in pool.stream(pid, [() for _ in range(4)])}
busy = pool.submit(time.sleep, 120)
print(" ".join(map(str, sorted(pids))), flush=True)
time.sleep(120)
"""


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except FileNotFoundError:
        return False


@pytest.mark.slow                    # worker processes started (1-5 s): CI's test-slow
@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="reads /proc")
def test_workers_end_soon_after_the_selecting_process_is_killed():
    """A selecting process killed with SIGKILL (a CI job's hard kill) cannot end its workers:
    they ran on, a busy one to the end of its task, an idle one for minutes.  Each worker
    watches the process that started it and ends within a second of its death."""
    import subprocess
    import sys
    proc = subprocess.Popen([sys.executable, "-c", _ORPHANED], stdout=subprocess.PIPE,
                            text=True)
    try:
        pids = [int(p) for p in proc.stdout.readline().split()]
        assert len(pids) >= 3 and all(_alive(p) for p in pids), pids
    finally:
        proc.kill()
        proc.wait()
    deadline = time.monotonic() + 10.0
    while any(_alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert [p for p in pids if _alive(p)] == [], pids


#: A process with loky workers that ends as an interrupted command does: ``os._exit``, no
#: shutdown (the resource tracker then removes the pool's semaphores itself).
_ENDED_AT_ONCE = """
import os
from selector.executor import JoblibPool
pool = JoblibPool(2, backend="loky")
list(pool.stream(os.getpid, [() for _ in range(4)]))
os._exit(130)
"""


@pytest.mark.slow                    # worker processes started (1-5 s): CI's test-slow
def test_a_run_ended_at_once_leaves_no_warning_of_the_resource_tracker():
    """An interrupted run with workers printed loky's resource-tracker warning of the "leaked
    semlock objects" it cleans up (2-4 lines after the command's one; a review): the trackers
    are started without it.  The subprocess's stderr is read to its end, so the tracker (which
    holds it) has finished its cleanup and said all it would."""
    import subprocess
    import sys
    run = subprocess.run([sys.executable, "-c", _ENDED_AT_ONCE], capture_output=True,
                         text=True, timeout=120)
    assert run.returncode == 130 and run.stderr == "", run.stderr


class _Waiting:
    """A future whose wait is interrupted (Ctrl-C or SIGTERM arrive while auto looks at it)."""

    def __init__(self, exc):
        self.exc = exc

    def exception(self):
        raise self.exc


def test_an_interrupt_while_auto_looks_at_its_upper_bound_task_is_not_taken_for_a_loss():
    from selector.selection.algorithms.auto import _lost
    with pytest.raises(KeyboardInterrupt):
        _lost(_Waiting(KeyboardInterrupt()))
    assert _lost(_Waiting(ValueError("a bug"))) is False   # the task's own failure: not a loss


class _Future:
    def __init__(self, value, lost=False):
        self.value, self.lost = value, lost
        self.status = "finished"

    def result(self, timeout=None):
        from concurrent.futures import CancelledError
        if self.lost:                   # its worker died before it sent the result
            raise CancelledError()
        return self.value


class _Client:
    """A Dask client whose worker dies once, holding task 3's finished result; with
    ``scheduler_too`` the scheduler goes with it."""

    def __init__(self, scheduler_too=False):
        self.scheduler_too, self.lost_once, self.status = scheduler_too, False, "running"

    def scheduler_info(self):
        if self.status != "running":
            raise OSError("no scheduler")
        return {"workers": {"a": {}, "b": {}}}

    def submit(self, fn, *args, pure=False, key=None):
        lost = args[-1] == 3 and not self.lost_once
        self.lost_once |= lost
        if lost and self.scheduler_too:
            self.status = "closed"
        return _Future(fn(*args), lost)

    def cancel(self, futures):
        pass


def _square(x):
    return x * x


def test_a_result_lost_with_its_dask_worker_is_computed_again_not_a_lost_cluster(monkeypatch):
    import distributed

    from selector.executor import DaskPool, Lost
    monkeypatch.setattr(distributed, "wait",
                        lambda fs, timeout=None, return_when=None: type("D", (), {"done": fs})())
    got = dict(DaskPool(_Client()).stream(_square, [(i,) for i in range(6)]))
    assert got == {i: i * i for i in range(6)}
    with pytest.raises(Lost, match="scheduler"):           # no scheduler behind it: lost
        dict(DaskPool(_Client(scheduler_too=True)).stream(_square, [(i,) for i in range(6)]))
