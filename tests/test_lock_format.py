"""Lock format 2 (issue 15): self-contained locks (every function's coefficients), re-scoring
without refitting, provenance, the previous format still read, robust locks over variants."""

import datetime as dt
import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

import selector
from selector.batch import BatchSettings, run_batch, variants_from_files
from selector.cli import main
from selector.errors import InputError
from selector.lock import LOCK_FORMAT, check_lock, check_variants, read_lock, write_lock
from selector.model import load_engine

ROOT = Path(__file__).resolve().parents[1]
GG = ROOT / "engines" / "gas_generator.yaml"
ONE = ROOT / "tests" / "data" / "select_one_delay.yaml"


def _gains(engine, f_hz, functions=None):
    """W(jw) = [M(jw)^-1 E]_{o,k}, M = jw D + B + C diag(F) S, written here from the matrices
    (F = e^{-jw tau}, or num/den of the given functions, ascending in z = s tau)."""
    w = 2 * np.pi * np.asarray(f_hz)
    out = {}
    jl = np.asarray(engine.link_variable_index)
    for name, ch in engine.channels.items():
        o, k = engine.variables.index(ch.output), engine.inputs.index(ch.input)
        W = np.empty(len(w), complex)
        for i, wi in enumerate(w):
            s = 1j * wi
            f = []
            for link, tau in zip(engine.links, engine.link_tau):
                a = (functions or {}).get(link.delay)
                z = s * tau
                f.append(np.exp(-z) if a is None else np.polyval(np.asarray(a.num)[::-1], z)
                         / np.polyval(np.asarray(a.den)[::-1], z))
            S = np.zeros((len(engine.links), engine.n_variables))
            S[np.arange(len(engine.links)), jl] = 1.0
            M = s * engine.D + engine.B + engine.C @ np.diag(f) @ S
            W[i] = np.linalg.solve(M, engine.E[:, k])[o]
        out[name] = W
    return out


def _modulus_error(engine, functions, fmax, n=4001):
    f = np.linspace(fmax / n, fmax, n)
    We, Wa = _gains(engine, f), _gains(engine, f, functions)
    return max(float(np.max(np.abs(np.abs(Wa[c]) - np.abs(We[c])) / np.abs(We[c]))) for c in We)


@pytest.fixture(scope="module")
def gg_bw_lock(tmp_path_factory):
    """The issue's case: gas generator locked with +Bw."""
    d = tmp_path_factory.mktemp("gg")
    lock = d / "gg.lock.json"
    assert main([str(GG), "--families", "+Bw", "--lock", str(lock), "--no-progress"]) == 0
    changed = d / "gg_t22.yaml"
    text = GG.read_text()
    assert "t22: 0.011 " in text
    changed.write_text(text.replace("t22: 0.011 ", "t22: 0.0115 "))
    return lock, changed


def test_bw_lock_stores_every_function(gg_bw_lock):
    lock, _ = gg_bw_lock
    d = json.loads(lock.read_text())
    assert d["format"] == LOCK_FORMAT and d["kind"] == "selection"
    for label, e in d["selection"].items():
        assert e["added_states"] == e["order"] * e["links"]
        assert len(e["den"]) == e["order"] + 1 and e["den"][0] == 1.0
    assert any(e["family"] == "Bw" for e in d["selection"].values())
    back = read_lock(lock)
    for label, e in d["selection"].items():        # rebuilt bitwise from the file
        np.testing.assert_array_equal(back.functions[label].num, e["num"])
        np.testing.assert_array_equal(back.functions[label].den, e["den"])


@pytest.mark.slow
def test_bw_lock_rescored_without_refit_after_model_change(gg_bw_lock, capsys, monkeypatch):
    """t22 0.011 -> 0.0115: the locked set still meets the tolerance, so the gate passes (exit
    0) with the drift as a note, and the re-scored error is that of the recorded coefficients on
    the changed model."""
    lock, changed = gg_bw_lock
    capsys.readouterr()
    assert main([str(changed), "--check", str(lock), "--no-progress"]) == 0
    out, err = capsys.readouterr()
    assert "OK: the locked selection" in out
    assert "note:" in err and "is not the one the lock was written from" in err  # another file
    assert "gain errors since the lock was written (recorded -> now)" in err
    # nothing is fitted when re-scoring: every fitter raises
    import selector.selection.candidates as cand

    def no_fit(*a, **k):
        raise AssertionError("refit during the re-scoring of a lock")
    monkeypatch.setattr(cand, "band_optimal", no_fit, raising=False)
    monkeypatch.setattr(cand, "band_optimal_weighted", no_fit, raising=False)
    monkeypatch.setattr(cand, "band_candidates", no_fit)
    monkeypatch.setattr(cand, "weighted_candidates", no_fit)
    import selector.selection.problem as prob
    monkeypatch.setattr(prob, "band_candidates", no_fit)
    monkeypatch.setattr(prob, "weighted_candidates", no_fit)
    L = read_lock(lock)
    eng = load_engine(changed)
    res = check_lock(eng, L, cheaper=False)
    assert res.ok and "gain errors since the lock was written" in str(res)
    ref = _modulus_error(eng, L.functions, 50.0)
    assert ref <= res.max_error <= ref * (1 + 2e-3)
    # on the unchanged model the recorded errors reproduce
    ok = check_lock(load_engine(GG), L, cheaper=False)
    assert ok.ok, ok.messages
    assert _modulus_error(load_engine(GG), L.functions, 50.0) == pytest.approx(L.max_error,
                                                                              rel=2e-3)


def test_changed_coefficients_are_what_is_checked(gg_bw_lock, tmp_path, capsys):
    """The coefficients define a fitted function: edited ones are re-scored, and fail."""
    lock, _ = gg_bw_lock
    d = json.loads(lock.read_text())
    label = next(k for k, e in d["selection"].items() if e["family"] == "Bw")
    d["selection"][label]["num"][1] *= 1.05
    edited = tmp_path / "edited.lock.json"
    edited.write_text(json.dumps(d))
    capsys.readouterr()
    assert main([str(GG), "--check", str(edited), "--no-progress"]) == 1
    out = capsys.readouterr().out                  # the engine file is the one locked
    assert "the scoring changed: the engine file is byte-identical" in out


@pytest.mark.parametrize("field, change, fragment", [
    ("num", lambda e: e["num"].__setitem__(1, e["num"][1] * 1.01), "num: differs"),
    ("order", lambda e: e.update(order=e["order"] + 1), "order"),
    ("links", lambda e: e.update(added_states=e["added_states"] + 1), "added_states"),
    ("family", lambda e: e.update(family="T0"), "family"),
    ("key", lambda e: e.update(extra=1), "extra: unknown key"),
])
def test_closed_form_entries_checked_against_their_name(tmp_path, cli, field, change, fragment):
    lock = tmp_path / "gg.lock.json"
    code, _, _ = cli([str(GG), "--lock", str(lock), "--no-progress"])
    assert code == 0
    d = json.loads(lock.read_text())
    change(d["selection"]["tau22r"])
    lock.write_text(json.dumps(d))
    code, out, err = cli([str(GG), "--check", str(lock), "--no-progress"])
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "selection.tau22r" in err and fragment in err


def test_lock_records_provenance(tmp_path):
    before = dt.datetime.now(dt.timezone.utc).replace(microsecond=0)
    lock = tmp_path / "one.lock.json"
    assert main([str(ONE), "--metric", "complex", "--tolerance", "0.65", "--lock", str(lock),
                 "--no-progress"]) == 0
    after = dt.datetime.now(dt.timezone.utc)
    p = json.loads(lock.read_text())["provenance"]
    assert p["tool"] == "selector" and p["version"] == selector.__version__
    t = dt.datetime.strptime(p["created_utc"], "%Y-%m-%dT%H:%M:%SZ").replace(
        tzinfo=dt.timezone.utc)
    assert before <= t <= after
    assert p["inputs"] == [{"role": "engine", "path": str(ONE),
                            "sha256": hashlib.sha256(ONE.read_bytes()).hexdigest()}]
    assert read_lock(lock).provenance.digest() == p["inputs"][0]["sha256"]


def test_changed_engine_file_is_noted(tmp_path, capsys):
    eng = tmp_path / "one.yaml"
    eng.write_text(ONE.read_text())
    lock = tmp_path / "one.lock.json"
    args = ["--metric", "complex", "--tolerance", "0.65", "--no-progress"]
    assert main([str(eng), *args, "--lock", str(lock)]) == 0
    was = hashlib.sha256(eng.read_bytes()).hexdigest()
    eng.write_text(ONE.read_text() + "# a comment: same model\n")
    now = hashlib.sha256(eng.read_bytes()).hexdigest()
    capsys.readouterr()
    assert main([str(eng), "--check", str(lock), "--no-progress"]) == 0     # same model: OK
    out, err = capsys.readouterr()
    assert "OK" in out and "note:" in err and "changed since the lock was written" in err
    assert was[:12] in err and now[:12] in err


V1 = ROOT / "tests" / "data" / "gas_generator.v1.lock.json"    # results/ before issue 15


def test_previous_format_is_read(capsys):
    """Format-1 locks (results/*.lock.json before issue 15) are read (names, no provenance)
    and checked."""
    old = V1
    assert json.loads(old.read_text())["format"] == "selector-lock/1"
    L = read_lock(old)
    assert L.format == "selector-lock/1" and L.provenance is None
    res = check_lock(load_engine(GG), L)
    assert res.ok, res.messages
    assert any("format selector-lock/1" in m for m in res.notes)


def test_unknown_lock_version_is_one_line(tmp_path, cli):
    d = json.loads(V1.read_text())
    d["format"] = "selector-lock/9"
    p = tmp_path / "future.lock.json"
    p.write_text(json.dumps(d))
    code, out, err = cli([str(GG), "--check", str(p), "--no-progress"])
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "selector-lock/9" in err and "write the lock again" in err


# --- robust locks -----------------------------------------------------------------------------
def _one(tmp_path, name, tau):
    p = tmp_path / f"{name}.yaml"
    text = ONE.read_text()
    assert "tau: 0.002 " in text
    p.write_text(text.replace("tau: 0.002 ", f"tau: {tau} "))
    return str(p)


def _p11_error(tau, fmax=50.0):
    """Complex-metric error of P1,1 = e^{-2j atan(x/2)} on a pure delay, at its maximum x_max."""
    x = 2 * np.pi * fmax * tau
    return 2 * abs(np.sin((x - 2 * np.arctan(x / 2)) / 2))


ROBUST = BatchSettings({"metric": "complex", "tolerance": 0.3, "max_order": 2,
                        "families": "P"})


@pytest.fixture
def robust_lock(tmp_path):
    """Two variants (tau 2 and 2.5 ms) whose 'none' errors 0.618 / 0.765 exceed 0.3: P1,1."""
    files = [_one(tmp_path, "a", 0.002), _one(tmp_path, "b", 0.0025)]
    res = run_batch(variants_from_files(files), ROBUST, jobs=1, backend="threading")
    assert res.robust.feasible and res.robust.names == {"tau": "P1,1"}
    lock = tmp_path / "robust.lock.json"
    write_lock(res.robust, lock, variants=[v.selection for v in res.variants])
    return files, lock


def test_robust_lock_round_trip(robust_lock):
    files, lock = robust_lock
    d = json.loads(lock.read_text())
    assert d["kind"] == "robust" and [v["name"] for v in d["variants"]] == ["a", "b"]
    for v, tau in zip(d["variants"], (0.002, 0.0025)):
        assert v["max_error"] == pytest.approx(_p11_error(tau), rel=1e-6)
    assert d["max_error"] == pytest.approx(_p11_error(0.0025), rel=1e-6)
    assert d["selection"]["tau"]["num"] == [1.0, -0.5] and d["selection"]["tau"]["tau_s"] is None
    L = read_lock(lock)
    assert L.robust and [v.name for v in L.variants] == ["a", "b"]
    res = check_variants([load_engine(f) for f in files], L, names=["a", "b"])
    assert res.ok, res.messages
    with pytest.raises(InputError, match="robust set over 2 variants"):
        check_lock(load_engine(files[0]), L)


def test_robust_check_at_another_tolerance_reports_the_true_error(robust_lock):
    # the locked P1,1 checked at 0.4 instead of 0.3: the worst error is still P1,1's at 2.5 ms
    # (the closed form), not scaled by the ratio of the two tolerances
    files, lock = robust_lock
    res = check_variants([load_engine(f) for f in files], read_lock(lock),
                         overrides={"tolerance": 0.4}, cheaper=False)
    assert res.ok and res.max_error == pytest.approx(_p11_error(0.0025), rel=1e-6)


def test_robust_lock_fails_on_a_changed_variant(robust_lock, tmp_path):
    files, lock = robust_lock
    L = read_lock(lock)
    longer = _one(tmp_path, "b_long", 0.006)      # P1,1 there: above 0.3
    assert _p11_error(0.006) > 0.3
    res = check_variants([load_engine(files[0]), load_engine(longer)], L)
    assert not res.ok
    text = str(res)
    assert "variant 'b'" in text and "no longer meets the tolerance" in text
    # both delays shorter: 'none' meets 0.3 on both (2 sin(x/2) at 0.5 ms = 0.157)
    short = [load_engine(_one(tmp_path, n, 0.0005)) for n in ("a_s", "b_s")]
    res = check_variants(short, L)
    assert not res.ok and "fewer states" in str(res) and "tau=none" in str(res)
    # a variant missing
    res = check_variants([load_engine(files[0])], L)
    assert not res.ok and "2 variants, 1 given" in str(res)


def test_robust_lock_through_the_single_engine_check_is_one_line(robust_lock, cli):
    files, lock = robust_lock
    code, out, err = cli([files[0], "--check", str(lock), "--no-progress"])
    assert code == 2 and "robust set" in err and len(err.strip().splitlines()) == 1


# --- the JSON Schema (docs/selection.schema.json) against real outputs ----------------------------
SCHEMA = ROOT / "docs" / "selection.schema.json"


@pytest.fixture(scope="module")
def validator():
    jsonschema = pytest.importorskip("jsonschema", reason="the test extra installs jsonschema")
    schema = json.loads(SCHEMA.read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def _errors(validator, doc):
    return [f"{'/'.join(map(str, e.absolute_path))}: {e.message[:200]}"
            for e in validator.iter_errors(doc)]


@pytest.fixture(scope="module")
def staged_json(tmp_path_factory):
    p = tmp_path_factory.mktemp("json") / "staged.json"
    assert main([str(ROOT / "engines" / "staged_combustion.yaml"), "--spectrum", "--json",
                 str(p), "--no-progress"]) == 0
    return json.loads(p.read_text())


def test_real_outputs_match_the_schema(validator, staged_json, gg_bw_lock, robust_lock,
                                       tmp_path):
    d = staged_json
    assert d["format"] == "selector-selection/1" and "spectrum" in d
    assert _errors(validator, d) == []
    assert _errors(validator, json.loads(gg_bw_lock[0].read_text())) == []
    assert _errors(validator, json.loads(robust_lock[1].read_text())) == []
    # an infeasible result with a criterion: nulls and the criteria block
    p = tmp_path / "one.json"
    assert main([str(ONE), "--metric", "complex", "--tolerance", "0.01", "--max-order", "1",
                 "--json", str(p), "--no-progress"]) == 1
    one = json.loads(p.read_text())
    assert one["feasible"] is False and one["gap"] is None
    assert _errors(validator, one) == []


@pytest.mark.parametrize("change", [
    lambda d: d.pop("format"),
    lambda d: d.update(format="selector-selection/0"),
    lambda d: d.update(zzz=1),                                      # unknown top-level key
    lambda d: d["selection"]["tau22"].pop("approximant"),
    lambda d: d["selection"]["tau22"].update(order=-1),
    lambda d: d.update(tolerance="5%"),
    lambda d: d["provenance"].update(created_utc="yesterday"),
    lambda d: d["gain_error"]["W_D"].update(at_hz="high"),
    lambda d: d["pareto"][0].update(selection={}),                  # the old key: 'names' now
    lambda d: d.update(stopped_by="tired"),
])
def test_the_schema_rejects_what_it_should(validator, staged_json, change):
    d = json.loads(json.dumps(staged_json))
    change(d)
    assert _errors(validator, d)


def test_lock_without_coefficients_fails_the_schema(validator, gg_bw_lock):
    d = json.loads(gg_bw_lock[0].read_text())
    d["selection"]["tau22r"]["num"] = None
    assert _errors(validator, d)


def test_every_schema_field_is_documented():
    """docs/json.md names every property the schema defines."""
    doc = (ROOT / "docs" / "json.md").read_text()
    schema = json.loads(SCHEMA.read_text())
    names = set()

    def walk(node):
        if isinstance(node, dict):
            names.update(node.get("properties", {}))
            for v in node.values():
                walk(v)
        elif isinstance(node, list):
            for v in node:
                walk(v)
    walk(schema)
    missing = sorted(n for n in names if f"`{n}`" not in doc and f"`{n}[]`" not in doc)
    assert not missing, missing


def test_check_asks_the_locked_criteria(tmp_path, cli):
    """A lock with the modes criterion: the check asks it of the locked set too (a tolerance
    of 1e-4 on frequency and decrement no approximated mode meets)."""
    lock = tmp_path / "ggm.lock.json"
    code, _, _ = cli([str(GG), "--modes-tol", "0.05,0.05", "--lock", str(lock), "--no-progress"])
    assert code == 0
    assert json.loads(lock.read_text())["modes"]["frequency"] == 0.05
    code, out, _ = cli([str(GG), "--check", str(lock), "--no-progress"])
    assert code == 0 and "OK" in out
    code, out, _ = cli([str(GG), "--check", str(lock), "--modes-tol", "0.0001,0.0001",
                        "--no-progress"])
    assert code == 1 and "fails the further criteria" in out and "modes" in out


def test_source_date_epoch_fixes_the_recorded_time(tmp_path, monkeypatch):
    """Reproducible results: SOURCE_DATE_EPOCH (here 2001-09-09T01:46:40Z) is the recorded time."""
    from selector.provenance import Provenance
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1000000000")
    assert Provenance.of().created_utc == "2001-09-09T01:46:40Z"
    lock = tmp_path / "one.lock.json"
    assert main([str(ONE), "--metric", "complex", "--tolerance", "0.65", "--lock", str(lock),
                 "--no-progress"]) == 0
    assert json.loads(lock.read_text())["provenance"]["created_utc"] == "2001-09-09T01:46:40Z"
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "not a number")       # ignored: the time now
    year = int(Provenance.of().created_utc[:4])
    assert year >= 2024


def test_robust_lock_keeps_band_optimal_coefficients(tmp_path):
    """A robust B fit (on the shared band of the variants) goes into the lock with its
    coefficients; the check rebuilds it from them and passes."""
    files = [_one(tmp_path, "a", 0.002), _one(tmp_path, "b", 0.0025)]
    res = run_batch(variants_from_files(files),
                    BatchSettings({"metric": "complex", "tolerance": 0.02, "max_order": 3,
                                   "families": "+B"}), jobs=1, backend="threading")
    (label, name), = res.robust.names.items()
    assert res.robust.feasible and name.startswith("B1,1@")
    # the shared band is the longer delay's: 2 pi 50 0.0025 = 0.785
    assert float(name.partition("@")[2]) == pytest.approx(2 * np.pi * 50 * 0.0025, abs=1e-3)
    lock = tmp_path / "robust_b.lock.json"
    write_lock(res.robust, lock, variants=[v.selection for v in res.variants])
    entry = json.loads(lock.read_text())["selection"][label]
    assert entry["family"] == "B" and len(entry["num"]) == 2
    fn = res.robust.choices[0].function
    np.testing.assert_array_equal(entry["num"], fn.num)
    L = read_lock(lock)
    np.testing.assert_array_equal(L.functions[label].den, fn.den)
    assert check_variants([load_engine(f) for f in files], L).ok


def _bw(d):
    return next(k for k, e in d["selection"].items() if e["family"] == "Bw")


BAD_V2 = [
    (lambda d: d.update(kind="other"), "kind"),
    (lambda d: d.pop("provenance"), "lacks key 'provenance'"),
    (lambda d: d["provenance"]["inputs"][0].update(sha256="xyz"), "provenance.inputs[0].sha256"),
    (lambda d: d["provenance"].update(created_utc="today"), "provenance.created_utc"),
    (lambda d: d["selection"][_bw(d)].update(num=None), "coefficients num and den"),
    (lambda d: d["selection"][_bw(d)].update(den=[1.0, "x"]), ".den[1]"),
    (lambda d: d["selection"][_bw(d)].update(
        approximant=d["selection"][_bw(d)]["approximant"].replace("Bw2,2", "Bw3,3")),
     "approximant"),
    (lambda d: d.update(selection={}), "records no delay"),
    (lambda d: d.update(max_error=d["max_error"] / 2), "max_error"),
    (lambda d: d.update(variants=[]), "variants: unknown key"),
]


@pytest.mark.parametrize("change, fragment", BAD_V2)
def test_corrupt_format_2_locks_are_one_line(gg_bw_lock, tmp_path, cli, change, fragment):
    d = json.loads(gg_bw_lock[0].read_text())
    change(d)
    p = tmp_path / "bad.lock.json"
    p.write_text(json.dumps(d))
    code, out, err = cli([str(GG), "--check", str(p), "--no-progress"])
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert str(p) in err and fragment in err, err


@pytest.mark.slow
def test_batch_json_matches_the_schema(validator, tmp_path):
    """The batch JSON of a sweep (format selector-batch/1): every variant's selection fields,
    the robust block with its proof, the provenance, the spectrum on the nominal engine and
    on every variant (a fresh-clone review found that block's schema the selection's); a
    partial result's shape too."""
    p = tmp_path / "batch.json"
    assert main(["--sweep", str(ROOT / "engines" / "sweeps" / "staged_throttle.yaml"),
                 "--jobs", "1", "--no-progress", "--spectrum", "--json", str(p)]) == 0
    d = json.loads(p.read_text())
    assert d["format"] == "selector-batch/1" and d["robust"]["proven"] in (True, False)
    assert len(d["spectrum"]["variants"]) == len(d["variants"])
    assert _errors(validator, d) == []
    bad = json.loads(json.dumps(d))
    bad["spectrum"]["variants"][0]["stable_exact"] = "yes"
    assert _errors(validator, bad)
    bad = json.loads(json.dumps(d))
    bad["robust"]["rounds"] = "one"
    assert _errors(validator, bad)
    bad = json.loads(json.dumps(d))
    bad["variants"][0]["zzz"] = 1                               # unknown key in a variant
    assert _errors(validator, bad)
    # a partial result (a lost cluster): no robust set, the variants not run
    part = json.loads(json.dumps(d))
    for v in part["variants"]:
        v.pop("robust")
    part.update(robust=None, partial=True, not_run=["x"])
    assert _errors(validator, part) == []
