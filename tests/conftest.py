"""Test-session settings and helpers shared by every test module."""

import atexit
import contextlib
import io
import os
import pickle
import resource
import shutil
import signal
import tempfile

import pytest

# Same as the CLI (selector.cli._single_threaded_blas): the suite solves many small systems in
# batches, and BLAS threads on 2 cores shared by two xdist workers only add contention.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

os.environ.setdefault("MPLBACKEND", "Agg")

# The persistent cache of band-optimal fits (selector.approximants.band.store) goes to a
# temporary folder of this test process: the suite never reads or writes the user's cache, and
# every session starts cold.  Subprocesses started by tests inherit it.
_CACHE = tempfile.mkdtemp(prefix="selector-test-cache-")
os.environ["SELECTOR_CACHE_DIR"] = _CACHE
atexit.register(shutil.rmtree, _CACHE, ignore_errors=True)


# --- running a case in a bounded child ---------------------------------------------------------
def _vm_size() -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    return 0


def run_bounded(fn, *args, seconds: int = 30, memory: int = 1 << 30):
    """``fn(*args)`` in a forked child whose address space may grow by ``memory`` bytes and
    which is killed after ``seconds``.  Returns ``("ok", value)``, ``("raised", "Type: text")``
    or ``("killed", signal number)`` (SIGALRM: too slow; SIGKILL/SIGSEGV: memory)."""
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:                                      # the child: never returns
        os.close(r)
        try:
            limit = _vm_size() + memory
            resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
            signal.signal(signal.SIGALRM, signal.SIG_DFL)
            signal.alarm(seconds)
            payload = pickle.dumps(("ok", fn(*args)))
        except BaseException as exc:                  # noqa: BLE001 -- reported to the parent
            payload = pickle.dumps(("raised", f"{type(exc).__name__}: {exc}"[:2000]))
        with os.fdopen(w, "wb") as fh:
            fh.write(payload)
        os._exit(0)
    os.close(w)
    with os.fdopen(r, "rb") as fh:
        data = fh.read()
    _, status = os.waitpid(pid, 0)
    if os.WIFSIGNALED(status):
        return ("killed", os.WTERMSIG(status))
    return pickle.loads(data)


def run_cli(argv) -> tuple[int, str, str]:
    """``selector.cli.main(argv)`` with its stdout and stderr captured: (code, out, err)."""
    from selector.cli import main
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(argv))
    return code, out.getvalue(), err.getvalue()


@pytest.fixture
def bounded():
    """:func:`run_bounded`: a case in a forked child with memory and time limits."""
    return run_bounded


@pytest.fixture
def cli():
    """:func:`run_cli`: the command line in-process, output captured."""
    return run_cli
