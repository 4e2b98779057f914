"""Command-line conventions (issue 15): fractions and percentages, '-' for stdin/stdout,
--version, -q/-v, warnings on stderr, --progress, one table formatter with units, the engine
as a positional argument of every command, --families in both spellings."""

import argparse
import io
import json
from pathlib import Path

import numpy as np
import pytest

import selector
from selector.cli import main
from selector.commands import common
from selector.commands.common import fraction, fraction_pair, progress_of
from selector.files import MAX_INPUT_BYTES, read_text
from selector.progress import Progress, as_progress

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
ONE = str(DATA / "select_one_delay.yaml")
TWO = str(DATA / "select_two_delays.yaml")
GG = str(ROOT / "engines" / "gas_generator.yaml")
# TWO with a budget of one combination: the search stops at once, which the result says in a
# warning (and the preliminary choice finds nothing up to order 2: a second warning)
WARNS = [TWO, "--budget", "1", "--tolerance", "1%", "--max-order", "2"]


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith("select-approximants: error:") and "Traceback" not in lines[0]
    return lines[0]


def _stdin(monkeypatch, data: bytes) -> None:
    monkeypatch.setattr("sys.stdin", io.TextIOWrapper(io.BytesIO(data), encoding="utf-8"))


# --- fractions ----------------------------------------------------------------------------------
@pytest.mark.parametrize("text, value", [("0.05", 0.05), ("5%", 0.05), ("12.5 %", 0.125),
                                         ("0", 0.0), ("100%", 1.0), ("0.5%", 0.005)])
def test_fraction_reads_fractions_and_percentages(text, value):
    assert fraction(text) == pytest.approx(value, rel=1e-15)


@pytest.mark.parametrize("text, hint", [("5", "did you mean 5%?"), ("1", "did you mean 1%?"),
                                        ("abc", "5%"), ("nan", "finite"), ("inf%", "finite")])
def test_fraction_refuses_bare_numbers_from_1_and_non_numbers(text, hint):
    with pytest.raises(argparse.ArgumentTypeError, match=hint.replace("?", r"\?")):
        fraction(text)


def test_fraction_pair():
    assert fraction_pair("5%,0.2") == pytest.approx((0.05, 0.2))
    for bad in ("0.05", "1,2", "0.1,0.2,0.3"):
        with pytest.raises(argparse.ArgumentTypeError):
            fraction_pair(bad)


@pytest.mark.parametrize("argv, flag, hint", [
    ([ONE, "--tolerance", "5"], "--tolerance", "5%"), ([ONE, "--floor", "2"], "--floor", "2%"),
    ([ONE, "--amp-tol", "5"], "--amp-tol", "5%"), ([ONE, "--step-tol", "3"], "--step-tol", "3%"),
    ([ONE, "--modes-tol", "5,0.2"], "--modes-tol", "5%"),
    (["table", "--tau", "0.01", "--fmax", "50", "--amp-tol", "5"], "--amp-tol", "5%")])
def test_bare_number_from_1_is_a_one_line_error_suggesting_percent(argv, flag, hint, capsys):
    # issue 15 item 1: --tolerance 5 used to be read as 500 % (exit 0, "0 added states")
    assert main([*argv, "--no-progress"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert flag in line and f"did you mean {hint}?" in line, line


def test_percent_and_fraction_give_the_same_selection(tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    assert main([TWO, "--no-progress", "--max-order", "2", "--tolerance", "10%", "--json",
                 str(a)]) == 0
    assert main([TWO, "--no-progress", "--max-order", "2", "--tolerance", "0.1", "--json",
                 str(b)]) == 0
    da, db = json.loads(a.read_text()), json.loads(b.read_text())
    assert da["tolerance"] == db["tolerance"] == 0.1
    assert da["selection"] == db["selection"]


def test_modes_tolerance_in_percent_is_the_fraction(tmp_path):
    js = tmp_path / "m.json"
    assert main([GG, "--no-progress", "--modes-tol", "5%,20%", "--json", str(js)]) in (0, 1)
    modes = json.loads(js.read_text())["criteria"]["modes"]
    assert modes["df"] == pytest.approx(0.05) and modes["dd"] == pytest.approx(0.2)


def test_usage_errors_are_one_line(capsys):
    assert main([ONE, "--no-such-flag"]) == 2
    assert "--no-such-flag" in _one_line(capsys.readouterr().err)


# --- '-': stdin and stdout ----------------------------------------------------------------------
def test_json_to_stdout_and_the_report_to_stderr(capsys, tmp_path):
    assert main([TWO, "--no-progress", "--max-order", "2", "--json", "-"]) == 0
    cap = capsys.readouterr()
    d = json.loads(cap.out)                     # stdout is the JSON and nothing else
    assert set(d["selection"]) == {"t1", "t2"}
    assert "minimal selection" in cap.err and not (tmp_path / "-").exists()
    assert not Path("-").exists()
    # the same selection as a JSON file
    f = tmp_path / "s.json"
    assert main([TWO, "--no-progress", "--max-order", "2", "--json", str(f)]) == 0
    assert json.loads(f.read_text())["selection"] == d["selection"]


def test_json_to_stdout_keeps_warnings_off_stdout(capsys):
    assert main([*WARNS, "--no-progress", "--json", "-"]) == 1
    cap = capsys.readouterr()
    assert json.loads(cap.out)["feasible"] is False
    assert "warning: search stopped at the budget" in cap.err


def test_only_the_json_may_go_to_stdout(capsys):
    assert main([ONE, "--no-progress", "--lock", "-"]) == 2
    assert "standard output" in _one_line(capsys.readouterr().err)


def test_batch_json_to_stdout_and_the_report_to_stderr(capsys):
    assert main([TWO, TWO, "--no-progress", "--max-order", "2", "--json", "-"]) == 0
    cap = capsys.readouterr()
    doc = json.loads(cap.out)                       # stdout is the JSON, nothing else
    assert len(doc["variants"]) == 2 and doc["robust"]["selection"]
    assert "robust" in cap.err


def test_engine_from_stdin_is_the_file(monkeypatch, capsys):
    assert main([TWO, "--no-progress", "--max-order", "2", "--json", "-"]) == 0
    from_file = json.loads(capsys.readouterr().out)
    _stdin(monkeypatch, Path(TWO).read_bytes())
    assert main(["-", "--no-progress", "--max-order", "2", "--json", "-"]) == 0
    from_stdin = json.loads(capsys.readouterr().out)
    assert from_stdin["selection"] == from_file["selection"]
    assert from_stdin["max_error"] == from_file["max_error"]


def test_show_and_table_read_the_engine_from_stdin(monkeypatch, capsys):
    _stdin(monkeypatch, Path(ONE).read_bytes())
    assert main(["show", "-"]) == 0
    assert "one-delay" in capsys.readouterr().out
    _stdin(monkeypatch, Path(ONE).read_bytes())
    assert main(["table", "-", "--max-order", "2"]) == 0
    assert "delay tau:" in capsys.readouterr().out


def test_stdin_keeps_the_read_limits(monkeypatch, capsys):
    _stdin(monkeypatch, b"x" * 101)
    with pytest.raises(ValueError, match="larger than"):
        read_text("-", limit=100)
    _stdin(monkeypatch, b"name: \xff\n")
    assert main(["show", "-"]) == 2
    assert "UTF-8" in _one_line(capsys.readouterr().err)
    assert MAX_INPUT_BYTES == 64 * 2 ** 20


def test_bad_yaml_on_stdin_is_one_line(monkeypatch, capsys):
    _stdin(monkeypatch, b"- a\n- b\n")
    assert main(["-", "--no-progress"]) == 2
    assert "mapping" in _one_line(capsys.readouterr().err)


# --- --version, -q, -v, warnings ----------------------------------------------------------------
@pytest.mark.parametrize("argv", [["--version"], ["show", "--version"], [ONE, "--version"],
                                  ["table", "--version"], ["batch", "--version"]])
def test_version(argv, capsys):
    assert main(argv) == 0
    assert capsys.readouterr().out.strip() == f"select-approximants {selector.__version__}"


def test_warnings_go_to_stderr_never_into_the_report(capsys):
    assert main([*WARNS, "--no-progress"]) == 1
    cap = capsys.readouterr()
    assert "warning" not in cap.out
    assert cap.err.count("warning: ") == 2 and "stopped at the budget of 1" in cap.err


def test_quiet_prints_the_headline_and_no_warnings(capsys):
    assert main([*WARNS, "--no-progress"]) == 1
    full = capsys.readouterr().out.splitlines()
    assert main([*WARNS, "-q"]) == 1
    cap = capsys.readouterr()
    assert cap.err == ""
    lines = cap.out.splitlines()
    assert len(lines) == 1 and lines[0].startswith("INFEASIBLE") and lines[0] in full


def test_quiet_still_prints_errors(capsys):
    assert main([ONE, "-q", "--tolerance", "5"]) == 2
    _one_line(capsys.readouterr().err)


def test_text_output_does_not_depend_on_timing(capsys):
    # issue 15 item 3: the fit note and the wall time made the text differ from run to run
    outs = []
    for _ in range(2):
        assert main([TWO, "--no-progress", "--max-order", "3"]) == 0
        cap = capsys.readouterr()
        outs.append(cap.out)
        assert "progress" not in cap.err and "time:" not in cap.err
    assert outs[0] == outs[1]
    assert "evaluated" in outs[0] and " s\n" not in outs[0] and "took" not in outs[0]


def test_no_fit_note_when_nothing_was_fitted():
    from selector.model import load_engine
    from selector.selection import select
    from selector.spec import ScoringSpec
    eng = load_engine(TWO)
    sel = select(eng, ScoringSpec.for_engine(eng, max_order=2), comparisons=None)
    assert not any("band-optimal" in w or "took" in w for w in sel.warnings)


def test_verbose_times_each_phase_on_stderr(capsys):
    assert main([TWO, "--no-progress", "--max-order", "2", "-v"]) == 0
    cap = capsys.readouterr()
    assert "time: search:" in cap.err and "time:" not in cap.out
    assert " combinations in " in cap.out            # the search's wall time in the report


def test_quiet_and_verbose_exclude_each_other(capsys):
    assert main([ONE, "-q", "-v"]) == 2
    _one_line(capsys.readouterr().err)


# --- progress -----------------------------------------------------------------------------------
class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_progress_modes():
    for mode, stream, shows in (("never", _Tty(), False), ("auto", io.StringIO(), False),
                                ("always", io.StringIO(), True)):
        p = Progress(mode, stream=stream, interval=0, delay=0)
        with p.task("search", total=4, unit="levels") as t:
            for _ in range(4):
                t.update()
        text = stream.getvalue()
        if shows:                                   # one status line per step, then done
            lines = text.splitlines()
            assert [ln.split(", ETA")[0] for ln in lines] == \
                [f"progress: search: {k}/4 levels, {25 * k} %" for k in (1, 2, 3, 4)] \
                + ["progress: search: 4/4 levels, 100 %, done"]
        else:
            assert text == ""
        assert [name for name, _ in p.timings] == ["search"] and p.timings[0][1] >= 0


@pytest.mark.parametrize("mode", ["auto", "always"])
def test_progress_bar_in_a_terminal(mode):
    stream = _Tty()
    p = Progress(mode, stream=stream, delay=0)
    with p.task("variants", total=3, unit="variants") as t:
        t.update(3)
    text = stream.getvalue()                        # a tqdm bar, cleared at the end
    assert "variants:" in text and "/3 [" in text and text.endswith("\r")


def test_progress_lines_are_periodic():
    # a long interval: the first line waits for it (no line for a quick phase)
    stream = io.StringIO()
    p = Progress("always", stream=stream, interval=3600, delay=3600)
    with p.task("search") as t:
        t.update(10)
    assert stream.getvalue() == ""


def test_as_progress():
    assert as_progress(None).mode == as_progress(False).mode == "never"
    assert as_progress(True).mode == "auto"
    p = Progress("always")
    assert as_progress(p) is p
    with pytest.raises(ValueError):
        Progress("sometimes")


def _parsed(argv, module="select"):
    import importlib
    p = argparse.ArgumentParser()
    importlib.import_module(f"selector.commands.{module}").add_arguments(p)
    common.add_verbosity_arguments(p)
    return p.parse_args(argv)


@pytest.mark.parametrize("module, argv, mode", [
    ("select", [ONE], "auto"), ("select", [ONE, "--no-progress"], "never"),
    ("select", [ONE, "--progress", "always"], "always"), ("select", [ONE, "-q"], "never"),
    ("batch", [ONE, ONE, "--progress", "never"], "never"),
    ("table", ["--tau", "0.01", "--progress", "always"], "always")])
def test_progress_flags(module, argv, mode):
    assert progress_of(_parsed(argv, module)).mode == mode


@pytest.fixture
def eager(monkeypatch):
    """The CLI's Progress with no delay and no interval: every step shows."""
    monkeypatch.setattr(common, "Progress", lambda mode: Progress(mode, interval=0, delay=0))


def test_progress_always_reports_search_and_roots_on_stderr(eager, capsys):
    assert main([TWO, "--max-order", "2", "--progress", "always", "--spectrum",
                 "--json", "-"]) == 0
    cap = capsys.readouterr()
    json.loads(cap.out)                                  # stdout: the JSON only
    assert "progress: search (level " in cap.err
    assert "progress: exact roots: 4/4 steps, 100 %, done" in cap.err


def test_quiet_and_progress_always_contradict(capsys):
    """``-q`` prints no progress: asking for it ``always`` too is refused in one line (it was
    silently dropped)."""
    assert main([TWO, "-q", "--progress", "always"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--progress always" in err[0] and "-q" in err[0]


def test_every_search_step_shows_its_share_of_the_runs_time_limit(eager, capsys):
    """auto's steps (the probe, the tree scan, the upper bound) each run on a share of the
    time: the progress line names the user's limit beside the share (a fresh-clone review saw
    "3 s of the 5.16995 s time limit left" for --time-limit 25)."""
    assert main([TWO, "--max-order", "2", "--time-limit", "30", "--progress", "always"]) == 0
    lines = [ln for ln in capsys.readouterr().err.splitlines() if "time limit" in ln]
    assert lines and all("share of the 30 s time limit" in ln for ln in lines), lines


def test_progress_never_prints_nothing(eager, capsys):
    assert main([TWO, "--max-order", "2", "--progress", "never"]) == 0
    assert "progress" not in capsys.readouterr().err


def test_progress_reports_band_fits(eager, capsys):
    assert main(["table", "--tau", "0.002", "--fmax", "50", "--max-order", "2",
                 "--families", "B", "--progress", "always"]) == 0
    assert "progress: band fits: 1/1 delays" in capsys.readouterr().err


def test_progress_of_the_library_band_fits_and_search():
    from selector.model import load_engine
    from selector.selection import select
    from selector.spec import ScoringSpec
    eng = load_engine(ONE)
    stream = io.StringIO()
    p = Progress("always", stream=stream, interval=0, delay=0)
    select(eng, ScoringSpec.for_engine(eng, max_order=2, families="P,+B"), "levels",
           comparisons=None, progress=p)
    text = stream.getvalue()
    assert "progress: band fits: 1/1 delays" in text and "progress: search (level " in text
    assert {name for name, _ in p.timings} >= {"band fits", "search"}


def test_progress_of_batch_variants(eager, capsys, tmp_path):
    assert main([ONE, ONE, "--jobs", "1", "--progress", "always"]) in (0, 1)
    assert "progress: variants: 2/2 variants" in capsys.readouterr().err


# --- tables -------------------------------------------------------------------------------------
def test_selection_tables_name_their_units(capsys):
    assert main([TWO, "--no-progress", "--max-order", "2"]) == 0
    out = capsys.readouterr().out
    for head in ("tau (s)", "added states", "max error (%)", "at (Hz)", "sum (ms)"):
        assert head in out
    # the channel row: its error in percent, as the JSON has it as a fraction
    assert main([TWO, "--no-progress", "--max-order", "2", "--json", "-"]) == 0
    d = json.loads(capsys.readouterr().out)
    ch, v = next(iter(d["gain_error"].items()))
    row = next(line.split() for line in out.splitlines() if line.split()[:1] == [ch])
    assert float(row[1]) == pytest.approx(100 * v["max"], abs=0.005)


def test_spectrum_error_columns_have_units(capsys):
    assert main([GG, "--no-progress", "--spectrum"]) in (0, 1)
    out = capsys.readouterr().out
    assert out.count("f err (%)") == 2 and out.count("decr. err (%)") == 2
    assert "f (Hz)" in out and "Re s (1/s)" in out and "Im s (rad/s)" in out
    assert "warning" not in out


def test_one_table_formatter():
    from selector.output.report import text_table
    lines = text_table(["delay", "tau (s)"], [["a", "0.5"], ["", ""], ["bb", "12"]],
                       align="lr")
    assert lines[0].split() == ["delay", "tau", "(s)"] and set(lines[1].strip()) == {"-", " "}
    assert lines[3] == "" and lines[2].endswith("0.5") and lines[4].endswith("12")


# --- engine positional, families ----------------------------------------------------------------
def test_table_takes_the_engine_as_a_positional_argument(capsys):
    assert main(["table", GG, "--fmax", "50", "--max-order", "3"]) == 0
    positional = capsys.readouterr().out
    assert main(["table", "--engine", GG, "--fmax", "50", "--max-order", "3"]) == 0
    assert capsys.readouterr().out == positional and "delay tau22:" in positional
    assert main(["table", GG, "--engine", GG, "--fmax", "50"]) == 2
    assert "once" in _one_line(capsys.readouterr().err)


@pytest.mark.parametrize("spelling", [["P,T0"], ["P T0"], ["P", "T0"], ["P;", "T0"]])
def test_families_both_spellings_in_select(spelling, tmp_path):
    js = tmp_path / "s.json"
    assert main([TWO, "--no-progress", "--max-order", "2", "--families", *spelling,
                 "--json", str(js)]) == 0
    d = json.loads(js.read_text())
    # only none, T0 and P candidates: every chosen name is one of theirs
    names = {v["approximant"] for v in d["selection"].values()}
    assert names <= {"none", "T0,1", "T0,2", "P1,1", "P2,2", "P0,1", "P0,2", "P1,2"}, names


def test_families_both_spellings_in_table(capsys):
    outs = []
    for spelling in (["P,Pin"], ["P", "Pin"], ["P Pin"]):
        assert main(["table", "--tau", "0.0019", "--fmax", "50", "--max-order", "2",
                     "--families", *spelling]) == 0
        outs.append(capsys.readouterr().out)
    assert outs[0] == outs[1] == outs[2]
    assert np.all(["R(P1,1)" not in o.split("RHP audit")[0] for o in outs])


def test_families_before_the_engine_file(capsys):
    # 'P T0 engine.yaml' cannot tell the families from the engine: one line saying so, and
    # '--' ends the families
    assert main(["--families", "P", "T0", ONE, "--no-progress"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "--families" in line and ONE in line and "--" in line
    assert main(["--no-progress", "--families", "P", "T0", "--", ONE]) == 0
    assert main(["table", "--tau", "0.002", "--fmax", "50", "--families", "P", ONE]) == 2
    assert "engine file" in _one_line(capsys.readouterr().err)


def test_progress_of_the_lock_check_search():
    # --check searches for a cheaper set: that search reports like the selection's own
    from selector.lock import check_lock, read_lock
    from selector.model import load_engine
    stream = io.StringIO()
    p = Progress("always", stream=stream, interval=0, delay=0)
    res = check_lock(load_engine(ROOT / "engines" / "gas_generator.yaml"),
                     read_lock(ROOT / "results" / "gas_generator.lock.json"), progress=p)
    assert res.ok and "progress: search (level " in stream.getvalue()


def test_engine_from_stdin_records_the_digest_of_what_was_read(monkeypatch, capsys):
    import hashlib
    data = Path(TWO).read_bytes()
    _stdin(monkeypatch, data)
    assert main(["-", "--no-progress", "--max-order", "2", "--json", "-"]) == 0
    doc = json.loads(capsys.readouterr().out)
    (entry,) = [i for i in doc["provenance"]["inputs"] if i["role"] == "engine"]
    assert entry["sha256"] == hashlib.sha256(data).hexdigest()


class _DiesWithASignal:
    """An object whose finalizer is where the signal's handler runs (as matplotlib's weakref
    callbacks once were, when a SIGTERM was ignored and the run exited 0)."""

    def __init__(self, signum):
        self.signum = signum

    def __del__(self):
        import signal
        signal.raise_signal(self.signum)
        sum(range(100))                      # bytecode: the handler runs here, in __del__


@pytest.mark.parametrize("signame", ["SIGTERM", "SIGINT"])
def test_an_interrupt_that_lands_in_a_finalizer_is_not_lost(signame, capsys, request):
    import signal
    import sys
    import time
    from selector.cli import Terminated, _sigterm_as_interrupt
    hook = sys.unraisablehook
    raised = Terminated if signame == "SIGTERM" else KeyboardInterrupt
    # Python's own Ctrl-C handler (a test worker process may ignore SIGINT)
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    request.addfinalizer(lambda: signal.signal(signal.SIGINT, old))
    with pytest.raises(raised):
        with _sigterm_as_interrupt():
            _DiesWithASignal(getattr(signal, signame))     # finalized at once
            for _ in range(1000):                          # delivered again: lands here
                time.sleep(1e-3)
    assert "Exception ignored" not in capsys.readouterr().err
    assert sys.unraisablehook is hook


def test_an_interrupt_that_lands_in_the_redelivery_hook_itself_is_not_lost(capsys, monkeypatch):
    """The interrupt sent again can land while the hook that sends it still runs (its thread
    slow to start on a busy machine: a fresh clone's run lost a SIGTERM so); it is caught there
    and sent again."""
    import signal
    import threading
    import time
    from selector.cli import Terminated, _sigterm_as_interrupt
    start, calls = threading.Thread.start, []

    def landing(self):                     # the first start: as if the signal landed in it
        calls.append(1)
        if len(calls) == 1:
            raise Terminated()
        return start(self)

    with pytest.raises(Terminated):
        with _sigterm_as_interrupt():
            monkeypatch.setattr(threading.Thread, "start", landing)
            _DiesWithASignal(signal.SIGTERM)               # the hook runs here, at once
            monkeypatch.setattr(threading.Thread, "start", start)
            for _ in range(1000):
                time.sleep(1e-3)
    assert len(calls) == 2
    assert "Exception ignored" not in capsys.readouterr().err


#: A command whose cleanup receives a second SIGINT (a terminal's Ctrl-C goes to the whole
#: process group, `timeout` signals twice), and which leaves a thread running a long task.
_TWICE = """
import os, signal, sys, threading, time
from selector import cli

def run(argv):
    threading.Thread(target=time.sleep, args=(60,)).start()     # a pool's thread, busy
    try:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(5)
    finally:
        os.kill(os.getpid(), signal.SIGINT)           # the second: during the cleanup
        time.sleep(0.2)
        print("cleanup finished", flush=True)

cli._run = run
sys.argv = ["select-approximants"]
sys.exit(cli.main())
"""


def test_a_second_interrupt_cuts_neither_the_cleanup_nor_the_exit():
    """A second SIGINT cut the cleanup that ends the workers (which keep SIGINT blocked) and
    killed the process by SIGINT, or printed a traceback from loky's thread join at exit; and
    the interrupted process waited at exit for a thread still running its task (10 s with
    --backend threading).  Now: the cleanup finishes, the process ends at once, 130."""
    import subprocess
    import sys
    import time
    t = time.monotonic()
    run = subprocess.run([sys.executable, "-c", _TWICE], capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 130, (run.returncode, run.stderr)
    assert run.stdout == "cleanup finished\n", run.stdout
    assert run.stderr.strip() == "select-approximants: interrupted", run.stderr
    assert time.monotonic() - t < 20                    # not the thread's 60 s


def test_an_error_a_library_raises_cleaning_up_after_an_interrupt_is_the_interrupt(capsys,
                                                                                monkeypatch):
    """An interrupt landing in a thread's start made joblib's cleanup raise "cannot join
    thread before it is started": the run said "internal error" (exit 4); it was interrupted."""
    import os
    import signal
    import time
    from selector import cli

    def run(argv):
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(5)
        except KeyboardInterrupt:
            raise RuntimeError("cannot join thread before it is started") from None

    monkeypatch.setattr(cli, "_run", run)
    assert main(["x"]) == 130
    assert capsys.readouterr().err.strip() == "select-approximants: interrupted"
    # a bug with no interrupt is still one
    monkeypatch.setattr(cli, "_run", lambda argv: 1 / 0)
    assert main(["x"]) == 4


#: A command whose cleanup hangs (a minute).
_HANGS = """
import os, signal, sys, time
from selector import cli

cli.GRACE_S = 0.3
def run(argv):
    try:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(5)
    finally:
        print("cleaning up", flush=True)
        time.sleep(60)

cli._run = run
sys.argv = ["select-approximants"]
sys.exit(cli.main())
"""


def test_an_interrupt_after_the_grace_ends_a_hanging_cleanup_at_once():
    """Another interrupt is ignored only briefly after the first (GRACE_S): one after that
    ends a cleanup that hangs, at once, saying so (it made the process deaf to everything but
    SIGKILL)."""
    import signal
    import subprocess
    import sys
    import time
    p = subprocess.Popen([sys.executable, "-c", _HANGS], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "cleaning up"
        time.sleep(0.5)                                 # past the grace
        t = time.monotonic()
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=20)
        assert time.monotonic() - t < 10
    finally:
        p.kill()
        p.wait()
    assert p.returncode == 130, (p.returncode, err)
    assert err.strip() == ("select-approximants: interrupted again: ended at once (temporary "
                           "files or worker processes may remain)"), err


def test_a_quiet_run_scores_no_comparison_nothing_shows(cli, monkeypatch, tmp_path):
    """``-q`` prints the headline only: the comparison choices are scored only when something
    shows them (the text report, the JSON, the report, the figures, the step responses)."""
    import selector.selection.api as api
    calls = []
    real = api.compare
    monkeypatch.setattr(api, "compare", lambda *a, **k: calls.append(1) or real(*a, **k))
    code, out, _ = cli([GG, "-q"])
    assert code == 0 and out.startswith("minimal selection: 6 added states") and calls == []
    out_json = tmp_path / "sel.json"
    assert cli([GG, "-q", "--json", str(out_json)])[0] == 0 and calls == [1]
    labels = [c["label"] for c in json.loads(out_json.read_text())["comparisons"]]
    assert labels[:2] == ["all none", "all P1,1"]
    assert cli([GG, "--no-progress"])[0] == 0 and calls == [1, 1]
