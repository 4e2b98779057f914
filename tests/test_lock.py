"""Lock files: ``--lock`` writes, ``--check`` passes and fails (and the project's CI gate)."""

import json
from pathlib import Path

import numpy as np
import pytest

from selector.cli import main

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
ONE = DATA / "select_one_delay.yaml"
TWO = DATA / "select_two_delays.yaml"
X_MAX = 2 * np.pi * 50 * 0.002
E_NONE = 2 * np.sin(X_MAX / 2)          # complex-metric error of dropping the pure delay


def _with_tau(tmp_path, tau):
    text = ONE.read_text().replace("tau: 0.002 ", f"tau: {tau} ")
    assert f"tau: {tau}" in text
    p = tmp_path / "one.yaml"
    p.write_text(text)
    return str(p)


def test_lock_then_check_passes(tmp_path, capsys):
    lock = tmp_path / "two.lock.json"
    assert main([str(TWO), "--max-order", "3", "--lock", str(lock)]) == 0
    d = json.loads(lock.read_text())
    assert d["format"] == "selector-lock/2" and set(d["selection"]) == {"t1", "t2"}
    capsys.readouterr()
    assert main([str(TWO), "--check", str(lock)]) == 0
    assert "OK" in capsys.readouterr().out


def test_check_fails_when_model_change_breaks_tolerance(tmp_path, capsys):
    """Lock 'none' for the pure delay at tau = 2 ms (error 2 sin(x/2) = 0.618 < 0.65), then the
    delay grows to 2.5 ms: 2 sin(pi 50 0.0025) = 0.765 > 0.65 -- the check must say so."""
    lock = tmp_path / "one.lock.json"
    tol = "0.65"
    assert E_NONE < 0.65 < 2 * np.sin(np.pi * 50 * 0.0025)
    assert main([_with_tau(tmp_path, 0.002), "--metric", "complex", "--tolerance", tol,
                 "--lock", str(lock)]) == 0
    assert json.loads(lock.read_text())["selection"]["tau"]["approximant"] == "none"
    capsys.readouterr()
    assert main([_with_tau(tmp_path, 0.0025), "--check", str(lock)]) == 1
    out = capsys.readouterr().out
    assert "no longer meets the tolerance" in out and "W" in out and "tau" in out
    assert "76.5" in out                                       # 2 sin(pi 50 0.0025) = 76.54 %


def test_check_fails_when_cheaper_selection_passes(tmp_path, capsys):
    """Lock P1,1 at a tolerance just below E_NONE, then the delay shrinks: 'none' passes."""
    lock = tmp_path / "one.lock.json"
    tol = str(E_NONE * 0.999)
    assert main([_with_tau(tmp_path, 0.002), "--metric", "complex", "--tolerance", tol,
                 "--lock", str(lock)]) == 0
    assert json.loads(lock.read_text())["selection"]["tau"]["approximant"] == "P1,1"
    capsys.readouterr()
    assert main([_with_tau(tmp_path, 0.0015), "--check", str(lock)]) == 1
    out = capsys.readouterr().out
    assert "fewer states" in out and "tau=none" in out


def test_check_fails_when_delays_change(tmp_path, capsys):
    lock = tmp_path / "two.lock.json"
    assert main([str(TWO), "--max-order", "2", "--lock", str(lock)]) == 0
    capsys.readouterr()
    assert main([str(ONE), "--check", str(lock)]) == 1
    out = capsys.readouterr().out
    assert "no longer has" in out and "does not cover" in out


def test_bad_lock_file_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    assert main([str(TWO), "--check", str(bad)]) == 2
    bad.write_text(json.dumps({"format": "other"}))
    assert main([str(TWO), "--check", str(bad)]) == 2


ENGINES = sorted((ROOT / "engines").glob("*.yaml"))
# the 13-delay engine's lock is not proven minimal: its search for a cheaper set runs to a time
# limit (short here; it can only fail by finding a cheaper set, which a slow machine won't)
CHECK_LIMIT = {"multi_chamber": ["--time-limit", "5"]}


# multi_chamber (its cheaper-set search runs to its time limit) in `make test-all` and CI
@pytest.mark.parametrize("engine", [pytest.param(p, id=p.stem, marks=pytest.mark.slow
                                                 if p.stem == "multi_chamber" else [])
                                    for p in ENGINES])
def test_project_engines_match_committed_locks(engine, capsys):
    """The CI gate: every example engine still selects what results/<stem>.lock.json says."""
    lock = ROOT / "results" / f"{engine.stem}.lock.json"
    assert lock.exists(), f"missing {lock}: run select-approximants {engine} --lock {lock}"
    code = main([str(engine), "--check", str(lock), "--no-progress",
                 *CHECK_LIMIT.get(engine.stem, [])])
    out = capsys.readouterr().out
    assert code == 0, out
    if engine.stem in CHECK_LIMIT:
        # a lock that is not proven minimal must not be called minimal by the check
        assert "no selection with fewer states was found (none with at most" in out
        assert "the search stopped at its time limit" in out
        assert "no selection with fewer states does" not in out
    else:
        assert "and no selection with fewer states does" in out
