"""Test-session settings and helpers shared by every test module."""

import contextlib
import io
import os
import pickle
import resource
import signal

import pytest
from hypothesis import HealthCheck, settings

# The environment of the test processes (BLAS threads, matplotlib backend, a temporary cache of
# band-optimal fits) is set by the repository's conftest.py, which the doctests share.


# --- hypothesis profiles ------------------------------------------------------------------------
# ``ci`` (the default, `make test`): 30 examples per property; ``nightly`` (`make test-all`,
# HYPOTHESIS_PROFILE=nightly): ten times as many.  They set the count of the properties that
# leave it open (the fuzz tests: each example a bounded child process); cheap properties (the
# parser, the approximants) and costly ones (band fits, synthetic engines) keep their own.
settings.register_profile("ci", max_examples=30, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("nightly", max_examples=300, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


# --- answers several test modules compare with ---------------------------------------------------
_LEVEL_SCANS: dict = {}


@pytest.fixture(scope="session")
def level_scan():
    """``level_scan(engine, label, **settings)``: the level scan's (proven minimal) answer on
    ``engine`` under ``ScoringSpec.for_engine(engine, **settings)``, computed once per test
    process for each ``(label, settings)`` -- the MILP, tree-scan and auto tests compare their
    answers with the same minima."""
    from selector.selection import LevelScan, select
    from selector.spec import ScoringSpec

    def run(engine, label: str, **kw):
        key = (label, tuple(sorted(kw.items())))
        if key not in _LEVEL_SCANS:
            spec = ScoringSpec.for_engine(engine, **kw)
            _LEVEL_SCANS[key] = select(engine, spec, LevelScan(), comparisons=None)
        return _LEVEL_SCANS[key]
    return run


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
