"""Trustworthy verdicts (issue 21): the lock check as a gate for model changes, the stability
agreement criterion, three-valued stability verdicts, and no internal error on valid input.

Every case is run through the command line (:func:`conftest.run_cli`) on an engine file of its
own (tests/data); the expected verdicts come from closed forms stated beside each test.
"""

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from conftest import run_cli

DATA = Path(__file__).parent / "data"


def _copy(tmp_path, name, edit=None):
    text = (DATA / name).read_text()
    if edit:
        for old, new in edit.items():
            assert old in text
            text = text.replace(old, new)
    out = tmp_path / name
    out.write_text(text)
    return out


# --- 1. the gate survives a harmless model change --------------------------------------------
def test_check_passes_after_a_model_change_that_keeps_the_set(tmp_path):
    eng = _copy(tmp_path, "four_delay.yaml")
    lock = tmp_path / "four.lock.json"
    rc, out, _ = run_cli([str(eng), "--lock", str(lock), "-q"])
    assert rc == 0 and "proven minimal" in out
    recorded = json.loads(lock.read_text())
    # the residence time halves: the set still meets the tolerance, its errors move
    eng.write_text(eng.read_text().replace("tau_r: 0.004", "tau_r: 0.002"))
    rc, out, err = run_cli([str(eng), "--check", str(lock)])
    assert rc == 0, out + err
    assert "OK: the locked selection" in out and "no selection with fewer states does" in out
    assert "engine file" in err and "changed since the lock was written" in err
    drift = next(ln for ln in err.splitlines() if "gain errors since the lock" in ln)
    for ch, rec in recorded["gain_error"].items():      # recorded -> now, per channel
        assert f"{ch} {100 * rec['max']:.2f} % -> " in drift
    assert "stability agreement met" in err


def test_check_passes_after_the_model_is_renamed(tmp_path):
    """The engine's name is a display name: renaming the model failed the gate (exit 1, "the
    lock is for engine ..."), though nothing of it changed; now a note says so."""
    eng = _copy(tmp_path, "four_delay.yaml")
    lock = tmp_path / "four.lock.json"
    assert run_cli([str(eng), "--lock", str(lock), "-q"])[0] == 0
    old = next(ln for ln in eng.read_text().splitlines() if ln.startswith("name:"))
    eng.write_text(eng.read_text().replace(old, "name: four-delay-v2"))
    rc, out, err = run_cli([str(eng), "--check", str(lock)])
    assert rc == 0 and "OK: the locked selection" in out, out + err
    assert f"written for engine '{old.split(':', 1)[1].strip()}'; the model is named " \
        "'four-delay-v2' now (a name is not checked)" in err


def test_check_fails_when_the_scoring_changed_on_a_byte_identical_engine(tmp_path):
    eng = _copy(tmp_path, "four_delay.yaml")
    lock = tmp_path / "four.lock.json"
    assert run_cli([str(eng), "--lock", str(lock), "-q"])[0] == 0
    doc = json.loads(lock.read_text())
    for rec in doc["gain_error"].values():              # as if the tool scored differently
        rec["max"] *= 0.5
    doc["max_error"] *= 0.5
    lock.write_text(json.dumps(doc))
    rc, out, _ = run_cli([str(eng), "--check", str(lock)])
    assert rc == 1
    assert "the scoring changed: the engine file is byte-identical" in out


# --- 2. a lock whose approximant makes the model unstable fails --------------------------------
def _mirror_lock(tmp_path):
    """mirror_delay.yaml locked, then P1,1 replaced by its mirror (1 + z/2)/(1 - z/2): the same
    errors on the modulus metric (|F| and |F - 1| unchanged), a pole at s = +2/tau = +1000."""
    eng = _copy(tmp_path, "mirror_delay.yaml")
    lock = tmp_path / "mirror.lock.json"
    rc, out, _ = run_cli([str(eng), "--lock", str(lock), "-q"])
    assert rc == 0 and "1 added state " in out
    doc = json.loads(lock.read_text())
    entry = doc["selection"]["tau"]
    assert entry["approximant"] == "P1,1" and entry["num"] == [1.0, -0.5]
    entry.update(approximant="B1,1@1", family="B", num=[1.0, 0.5], den=[1.0, -0.5])
    lock.write_text(json.dumps(doc))
    return eng, lock


def test_check_fails_on_a_locked_right_half_plane_pole(tmp_path):
    eng, lock = _mirror_lock(tmp_path)
    rc, out, err = run_cli([str(eng), "--check", str(lock)])
    assert rc == 1
    assert out.count("\n") >= 0 and "breaks the stability agreement" in out
    assert "real 1000 1/s" in out                        # the pole at +2/tau
    assert "right-half-plane pole" in err
    # the gain criterion alone (the flag) passes it: the agreement is what failed
    rc, out, _ = run_cli([str(eng), "--check", str(lock), "--no-stability-agreement"])
    assert rc == 0 and "OK" in out


def test_check_with_spectrum_and_json(tmp_path):
    eng, lock = _mirror_lock(tmp_path)
    js = tmp_path / "check.json"
    rc, out, _ = run_cli([str(eng), "--check", str(lock), "--spectrum", "--json", str(js)])
    assert rc == 1
    assert "Verdicts" in out and "parasitic eigenvalue(s) in the right half-plane" in out
    doc = json.loads(js.read_text())
    import jsonschema
    schema = json.loads((Path(__file__).parents[1] / "docs" / "selection.schema.json").read_text())
    jsonschema.Draft202012Validator(schema).validate(doc)
    assert doc["format"] == "selector-check/1" and doc["ok"] is False
    assert doc["stability_agreement"]["ok"] is False
    assert doc["stability_agreement"]["exact"] == "stable"
    sp = doc["spectrum"]
    assert sp["exact_verdict"]["verdict"] == "stable" and sp["stable_exact"] is True
    par = [e for e in sp["approximated"] if e["class"] == "parasitic"]
    assert any(abs(e["re"] - 1000.0) < 1e-6 * 1000 for e in par)
    for flag in ("--plots", "--report"):
        rc, _, err = run_cli([str(eng), "--check", str(lock), flag, str(tmp_path / "x")])
        assert rc == 2 and flag in err


# --- 3. a selection that would flip the verdict is not feasible --------------------------------
def test_neutral_unstable_model_keeps_its_instability(tmp_path):
    """g(t) - 1.5 g(t - tau) = ...: root chains at Re s = ln(1.5)/tau (difference operator)."""
    eng = _copy(tmp_path, "neutral_unstable.yaml")
    js = tmp_path / "n.json"
    rc, out, err = run_cli([str(eng), "--spectrum", "--json", str(js)])
    assert rc == 0
    doc = json.loads(js.read_text())
    sp = doc["spectrum"]
    assert sp["exact_verdict"]["verdict"] == "unstable"
    theta, tau = 0.002, 0.01           # (theta s + 1)(1 - 1.5 e^{-s tau}) + 0.8 = 0
    roots = [complex(r["re"], r["im"]) for r in sp["exact_verdict"]["rhp_roots"]]
    assert roots
    for z in roots:                    # Re s -> ln(1.5)/tau from below along the chain
        assert 0 < z.real < math.log(1.5) / tau
        res = (theta * z + 1) * (1 - 1.5 * np.exp(-z * tau)) + 0.8
        assert abs(res) < 1e-9 * abs(theta * z + 1)
    assert sp["approximated_verdict"] == "unstable"     # the selected set keeps it
    assert doc["criteria"]["stability"]["ok"] is True
    inband = [r for r in sp["exact"] if r["re"] >= 0]
    assert inband and all(r["matched"] for r in inband)   # the unstable pair, reproduced
    assert "approximated system: UNSTABLE" in out and "not certified" not in out
    # dropping the delay (0 states) would read STABLE: the agreement must reject it
    from selector.analysis.agreement import stability_agreement
    from selector.model import load_engine
    e = load_engine(eng)
    v = stability_agreement(e, 150.0)({"tau": "none"})
    assert not v and v.approximated == "STABLE"


def test_infeasible_when_no_set_keeps_the_verdict(tmp_path):
    eng = _copy(tmp_path, "neutral_unstable.yaml")
    rc, out, _ = run_cli([str(eng), "--max-order", "1"])
    assert rc == 1
    assert "INFEASIBLE" in out and "stability" in out and "stability agreement fails" in out


# --- 4. provably stable models are STABLE ------------------------------------------------------
@pytest.mark.parametrize("edit", [None, pytest.param(
    {"theta: 0.002": "theta: 1.0e-6", "tau: 1.0e4": "tau: 0.5", "fmax: 1.0e-5": "fmax: 1"},
    marks=pytest.mark.slow)])                       # the second model: 3-4 s
def test_delay_independent_stability_is_certified(tmp_path, edit):
    """|theta s + 1| >= 1 > 0.8 on Re s >= 0: no root there, whatever the delay."""
    eng = _copy(tmp_path, "lag_long_delay.yaml", edit)
    js = tmp_path / "l.json"
    rc, out, err = run_cli([str(eng), "--spectrum", "--step", "--json", str(js)])
    assert rc == 0
    assert "exact system:        STABLE (certified: delay-independent" in out
    assert "UNSTABLE" not in out + err and "NOT certified" not in out
    doc = json.loads(js.read_text())
    assert doc["spectrum"]["stable_exact"] is True
    assert doc["spectrum"]["exact_verdict"]["verdict"] == "stable"
    assert doc["time_domain"]["stable"] is True
    assert "The exact model is STABLE (certified" in " ".join(out.split())


def test_a_model_without_roots_is_not_called_unstable(tmp_path):
    eng = _copy(tmp_path, "no_roots.yaml")
    js = tmp_path / "r.json"
    rc, out, err = run_cli([str(eng), "--spectrum", "--json", str(js)])
    assert rc == 0 and "UNSTABLE" not in out + err
    assert json.loads(js.read_text())["spectrum"]["exact_verdict"]["verdict"] == "stable"


def test_marginal_root_is_not_decided():
    """x' = 0 x + 0 x(t - 1): s = 0 is a root on the axis: neither STABLE nor UNSTABLE."""
    from selector.analysis.roots import exact_stability
    from selector.model import Engine
    e = Engine(name="m", variables=("x",), inputs=(), equations=("e",), D=[[1.0]], B=[[0.0]],
               C=[[0.0]], E=np.zeros((1, 0)), links=[("x", "d")], delays={"d": 1.0})
    st = exact_stability(e)
    assert st.stable is None and st.verdict == "NOT DECIDED" and "imaginary axis" in st.notes[0]
    assert st.warning.startswith("exact model: stability NOT DECIDED")


# --- 5. no internal error when a scan decides every level without scoring a row ---------------
def test_scans_that_score_nothing_return_a_proven_infeasibility():
    from selector.model import load_engine
    from selector.selection import Problem
    from selector.selection.algorithms import LevelScan, Limits, TreeScan
    from selector.spec import ScoringSpec
    eng = load_engine(DATA / "lag_delay.yaml")
    P = Problem(eng, ScoringSpec.for_engine(eng))
    top = sum(int(c.max()) for c in P.costs)
    for algo in (LevelScan(start=top + 1), TreeScan(start=top + 1)):
        o = algo.run(P, Limits())
        assert not o.feasible and o.lower_bound == top + 1
        assert o.row is not None and o.per_channel.size == len(P.channels)


@pytest.mark.slow
@pytest.mark.parametrize("algorithm", ["auto", "levels", "tree", "milp"])
def test_long_conversion_delay_every_algorithm(tmp_path, algorithm):
    """A 0.2 s delay (2 pi fmax tau = 63 rad): no candidate of order <= 6 follows it."""
    eng = _copy(tmp_path, "four_delay.yaml", {"tau_g: 0.006": "tau_g: 0.2"})
    rc, out, err = run_cli([str(eng), "--algorithm", algorithm, "--time-limit", "8"])
    assert rc == 1, err
    assert "INFEASIBLE" in out and "internal error" not in err


# --- the time limit covers the verdict a criterion needs first -------------------------------
def test_an_exact_verdict_that_cannot_end_in_its_share_of_the_limit_is_cut_not_overrun(
        monkeypatch):
    """A 3,000-variable model's small-gain test (two dense QZ, LAPACK: not stoppable halfway)
    ran a minute past a 30 s limit (a review).  A QZ that cannot end in the time left is not
    started: with every QZ estimated at 1 s per n^3, the gas generator's verdict is NOT DECIDED
    under a limit (the agreement not checked, saying why) and STABLE without one."""
    from selector import clock, linalg
    from selector.model import load_engine
    from selector.selection import select
    from selector.selection.algorithms import Limits
    from selector.spec import ScoringSpec
    eng = load_engine(Path(__file__).parents[1] / "engines" / "gas_generator.yaml")
    spec = ScoringSpec.for_engine(eng)
    monkeypatch.setattr(linalg, "QZ_TIMED_N", 1)
    monkeypatch.setattr(linalg, "_QZ_RATE", [1.0])
    cut = select(eng, spec, limits=Limits(time_limit=30.0), comparisons=None)
    assert any("stability NOT DECIDED (its verdict was cut at the time limit" in w
               for w in cut.warnings), cut.warnings
    assert "not checked" in cut.criteria["stability"]["message"]
    free = select(eng, spec, comparisons=None)                     # no deadline: not estimated
    assert free.criteria["stability"]["exact"] == "stable"
    assert (free.added_states, free.max_error) == (cut.added_states, cut.max_error)
    # the estimate itself: n^3 times the rate, against the time left
    monkeypatch.setattr(linalg, "_QZ_RATE", [1e-9])
    with clock.within(1.0, "a phase"):
        linalg.check_eig_time(500)                                # 0.125 s: started
        with pytest.raises(clock.TimeUp, match="a phase"):
            linalg.check_eig_time(2000)                           # 8 s: not


def test_a_problem_that_cannot_be_built_within_the_limit_is_refused_naming_it(tmp_path):
    rc, out, err = run_cli([str(DATA / "four_delay.yaml"), "--time-limit", "1e-9"])
    lines = err.strip().splitlines()
    assert rc == 2 and out == "" and len(lines) == 1, err
    assert "--time-limit: 1e-09 s ran out while the problem was built" in lines[0]


def test_only_the_verdict_asked_before_the_search_takes_half_the_time_left(monkeypatch):
    """The stability agreement needs the exact verdict before the search: that one takes at
    most half the time left; asked afterwards (the report's verdict) it has the whole deadline.
    The gas generator's verdict runs one QZ of order 7, estimated here at 7 s, in 10 s left."""
    from selector import clock, linalg
    from selector.model import load_engine
    from selector.selection.problem import VERDICT_SHARE, Problem
    from selector.spec import ScoringSpec
    eng = load_engine(Path(__file__).parents[1] / "engines" / "gas_generator.yaml")
    spec = ScoringSpec.for_engine(eng, stability=False)
    monkeypatch.setattr(linalg, "QZ_TIMED_N", 1)
    monkeypatch.setattr(linalg, "_QZ_RATE", [7.0 / 7 ** 3])
    with clock.within(10.0, "stability verdict"):
        assert Problem(eng, spec).exact_stability.verdict == "STABLE"
        cut = Problem(eng, spec)._verdict(VERDICT_SHARE)
    assert VERDICT_SHARE == 0.5 and cut.verdict == "NOT DECIDED"
    assert "cut at the time limit" in cut.notes[0]
