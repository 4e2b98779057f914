"""Batch studies and the robust selection (issue 7).

Known answers come from python-control's Padé approximants (``control.pade``, a peer library)
on a dense grid: for the model ``T z' + z = u, y = z(t - tau)`` the complex-metric error of the
channel ``y/u`` is exactly ``|F(j w tau) - e^{-j w tau}|`` (the lag cancels in the relative
error), so the order each variant needs follows from the Padé errors alone.
"""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import control
import numpy as np
import pytest

from selector.batch import BatchSettings, CachedSolve, run_batch
from selector.executor import JoblibPool
from selector.selection.robust import WorstCase
from selector.selection.robust_active import select_robust
from selector.selection import Limits
from selector.cli import main
from selector.errors import InputError
from selector.batch.sweep import read_sweep, variants_from_files

FMAX, TOL, MAX_ORDER = 50.0, 0.05, 5
F_DENSE = np.linspace(FMAX / 40000, FMAX, 40000)

LAG = (Path(__file__).parent / "data" / "lag_delay.yaml").read_text()

SERIES = (Path(__file__).parent / "data" / "two_delays_series.yaml").read_text()


# --- independent reference: control.pade --------------------------------------------------------
def pade_factors(tau: float, f_hz=F_DENSE) -> dict[str, np.ndarray]:
    """``{name: F(j w tau)}`` for 'none' and every Padé P(m, n), m <= n <= MAX_ORDER."""
    s = 2j * np.pi * f_hz
    out = {"none": np.ones_like(s)}
    for n in range(1, MAX_ORDER + 1):
        for m in range(n + 1):
            num, den = control.pade(tau, n, numdeg=m)
            out[f"P{m},{n}"] = np.polyval(num, s) / np.polyval(den, s)
    return out


def order_of(name: str) -> int:
    return 0 if name == "none" else int(name.split(",")[1])


def needed(taus) -> tuple[int, float]:
    """Fewest states for which one Padé approximant meets TOL on every tau, and its error."""
    errs = {}
    for tau in taus:
        ex = np.exp(-2j * np.pi * F_DENSE * tau)
        for k, F in pade_factors(tau).items():
            errs[k] = max(errs.get(k, 0.0), float(np.abs(F - ex).max()))
    for n in range(MAX_ORDER + 1):
        ok = [e for k, e in errs.items() if order_of(k) == n and e <= TOL]
        if ok:
            return n, min(ok)
    raise AssertionError("no order suffices")


@pytest.fixture
def lag_sweep(tmp_path):
    (tmp_path / "lag.yaml").write_text(LAG)
    (tmp_path / "sweep.yaml").write_text(textwrap.dedent("""\
        engine: lag.yaml
        settings: {metric: complex, families: P, max_order: 5}
        delays:
          tau: [0.001, 0.004, 0.015]
        """))
    return tmp_path / "sweep.yaml"


def Settings(budget=None, compare=True, **scoring):
    """BatchSettings from keywords, as the command line gives them."""
    return BatchSettings(scoring, Limits(budget=budget) if budget else Limits(), compare)


SETTINGS = Settings(metric="complex", families="P", max_order=MAX_ORDER)


def _strip(obj):
    """JSON without wall times and run facts (they differ between equal runs)."""
    if isinstance(obj, dict):
        return {k: _strip(v) for k, v in obj.items()
                if k not in ("elapsed_s", "jobs", "backend")}
    if isinstance(obj, list):
        return [_strip(v) for v in obj]
    return obj


# --- the known robust answer ----------------------------------------------------------------------
def test_growing_delay_robust_order_from_pade_errors(lag_sweep, tmp_path):
    sw = read_sweep(lag_sweep)
    taus = [v.delays["tau"] for v in sw.variants]
    assert taus == [0.001, 0.004, 0.015]
    res = run_batch(sw.variants, Settings().merged(sw.settings), jobs=1)
    for v, tau in zip(res.variants, taus):
        n, err = needed([tau])
        assert v.selection.feasible and v.selection.added_states == n
        assert v.selection.max_error == pytest.approx(err, rel=2e-3)
    n_rob, err_rob = needed(taus)
    assert [needed([t])[0] for t in taus] == [1, 2, 4]       # the last variant needs more
    r = res.robust
    assert r.feasible and r.added_states == n_rob == 4
    assert r.max_error == pytest.approx(err_rob, rel=2e-3)
    assert r.worst_variant == "tau=0.015"
    assert [g.extra_states for g in r.gaps] == [n_rob - needed([t])[0] for t in taus]
    # the robust set is a Padé approximant whose own error, by control.pade, is the minimum
    name = r.names["tau"]
    ex = np.exp(-2j * np.pi * F_DENSE * taus[-1])
    assert np.abs(pade_factors(taus[-1])[name] - ex).max() == pytest.approx(err_rob, rel=2e-3)
    # minimality: no candidate of order 3 meets the tolerance at tau = 0.015
    assert min(np.abs(F - ex).max() for k, F in pade_factors(taus[-1]).items()
               if order_of(k) == 3) > TOL


def test_two_delays_robust_needs_more_than_any_variant(tmp_path):
    """Variants swap which delay is long: each variant's own optimum is cheap on the short
    one, the robust set must be good on both.  Checked by brute force over every Padé pair."""
    (tmp_path / "s.yaml").write_text(SERIES)
    (tmp_path / "sweep.yaml").write_text(textwrap.dedent("""\
        engine: s.yaml
        combine: zip
        settings: {metric: complex, families: P, max_order: 3}
        delays:
          ta: [0.008, 0.001]
          tb: [0.001, 0.008]
        """))
    sw = read_sweep(tmp_path / "sweep.yaml")
    res = run_batch(sw.variants, Settings().merged(sw.settings), jobs=1)

    f = F_DENSE
    fac = [(pade_factors(v.delays["ta"]), pade_factors(v.delays["tb"]),
            np.exp(-2j * np.pi * f * (v.delays["ta"] + v.delays["tb"]))) for v in sw.variants]
    names = [k for k in fac[0][0] if order_of(k) <= 3]
    best = {}                                  # cost -> min over pairs of max over variants
    own = [dict() for _ in fac]
    for a, b in itertools.product(names, names):
        errs = [float(np.abs(Fa[a] * Fb[b] - ex).max()) for Fa, Fb, ex in fac]
        cost = order_of(a) + order_of(b)
        if max(errs) <= TOL:
            best[cost] = min(best.get(cost, np.inf), max(errs))
        for i, e in enumerate(errs):
            if e <= TOL:
                own[i][cost] = min(own[i].get(cost, np.inf), e)
    cost = min(best)
    own_cost = [min(o) for o in own]
    assert cost > max(own_cost)                # the point of the test
    assert [v.selection.added_states for v in res.variants] == own_cost
    assert res.robust.feasible and res.robust.added_states == cost
    assert res.robust.max_error == pytest.approx(best[cost], rel=2e-3)
    assert [g.extra_states for g in res.robust.gaps] == [cost - c for c in own_cost]


def test_infeasible_variant_makes_robust_infeasible(tmp_path):
    (tmp_path / "lag.yaml").write_text(LAG)
    (tmp_path / "sweep.yaml").write_text(textwrap.dedent("""\
        engine: lag.yaml
        settings: {metric: complex, families: P, max_order: 2}
        delays:
          tau: [0.001, 0.015]
        """))
    sw = read_sweep(tmp_path / "sweep.yaml")
    res = run_batch(sw.variants, Settings().merged(sw.settings), jobs=1)
    assert needed([0.015])[0] > 2               # control.pade: order 2 is not enough
    assert not res.variants[1].selection.feasible
    assert not res.robust.feasible and res.robust.max_error > TOL
    assert any("no robust set" in w for w in res.robust.warnings)
    code = main(["--sweep", str(tmp_path / "sweep.yaml"), "--jobs", "1", "--no-progress"])
    assert code == 1


# --- identical results serial / parallel / dask ---------------------------------------------------
@pytest.mark.slow                    # three batch runs, one on a Dask cluster: 3-4 s
def test_serial_parallel_dask_identical(lag_sweep, tmp_path):
    sw = read_sweep(lag_sweep)
    st = Settings().merged(sw.settings)
    serial = run_batch(sw.variants, st, jobs=1)
    parallel = run_batch(sw.variants, st, jobs=2, cache=tmp_path / "cache")
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(processes=False, n_workers=1, threads_per_worker=2,
                                  dashboard_address=None) as cluster:
        on_dask = run_batch(sw.variants, st, jobs=2, backend="dask",
                            scheduler=cluster.scheduler_address)
    ref = _strip(serial.to_dict())
    assert _strip(parallel.to_dict()) == ref
    assert _strip(on_dask.to_dict()) == ref
    assert serial.to_csv() == parallel.to_csv() == on_dask.to_csv()
    assert any((tmp_path / "cache").rglob("output.pkl"))      # the reference solves were kept
    # results from workers are small where the client holds them (a cluster's study holds
    # tens of thousands): measured as the memory one takes when it arrives, against the
    # objects it unpacks to; and the library's approximants arrive as the cached objects
    import gc
    import pickle
    import tracemalloc
    from selector.approximants import approximant
    assert all(c.function is approximant(c.approximant) for v in on_dask.variants
               for c in v.selection.choices)
    wire = [pickle.dumps(v) for v in on_dask.variants]
    unpacked = [pickle.dumps((v.selection, v.state)) for v in on_dask.variants]

    def held(blobs):
        gc.collect()
        tracemalloc.start()
        try:
            kept = [pickle.loads(b) for b in blobs]
            return tracemalloc.get_traced_memory()[0] / len(kept)
        finally:
            tracemalloc.stop()
    assert held(wire) < 0.5 * held(unpacked) and held(wire) < 8000


def test_cached_solve_equals_direct_and_is_reused(tmp_path):
    from selector.selection.evaluate import band_grid, reference_solve
    from selector.model import load_engine

    eng = load_engine(Path(__file__).parent / "data" / "chugging.yaml")
    f = band_grid(100.0)
    cs = CachedSolve(tmp_path)
    a = cs(eng, f)
    np.testing.assert_array_equal(a, reference_solve(eng, f))
    # a second instance (another process would do the same) reads it back: one cache entry
    b = CachedSolve(tmp_path)(eng, f)
    np.testing.assert_array_equal(a, b)
    assert len(list(tmp_path.rglob("output.pkl"))) == 1
    # another delay is another key
    CachedSolve(tmp_path)(eng.with_delays(tau=0.004), f)
    assert len(list(tmp_path.rglob("output.pkl"))) == 2


# --- sweep files -----------------------------------------------------------------------------------
def test_sweep_forms_product_zip_percent_random(tmp_path):
    (tmp_path / "lag.yaml").write_text(LAG)
    def w(text):
        (tmp_path / "sw.yaml").write_text(textwrap.dedent(text))
        return read_sweep(tmp_path / "sw.yaml")

    sw = w("""\
        engine: lag.yaml
        include_base: true
        parameters:
          T: {start: 0.01, stop: 0.03, num: 3}
        delays:
          tau: {percent: 10, num: 3}
        """)
    assert len(sw.variants) == 1 + 9 and sw.variants[0].name == "base"
    assert sw.variants[1].name == "T=0.01,tau-10%"
    taus = sorted({v.delays["tau"] for v in sw.variants[1:]})
    np.testing.assert_allclose(taus, [0.0018, 0.002, 0.0022])
    eng = sw.variants[-1].engine()
    assert eng.delays["tau"] == pytest.approx(0.0022)
    assert eng.D[0, 0] == pytest.approx(0.03)           # T * der(z): the parameter re-evaluated
    # a parameter that a delay is defined by moves that delay
    sw = w("""\
        engine: lag.yaml
        combine: zip
        parameters: {t0: [0.001, 0.003]}
        delays: {tau: {percent: [0, 50]}}
        """)
    assert [v.engine().delays["tau"] for v in sw.variants] == pytest.approx([0.002, 0.003])
    sw = w("""\
        engine: lag.yaml
        parameters: {t0: [0.001, 0.003]}
        """)
    assert [v.engine().delays["tau"] for v in sw.variants] == pytest.approx([0.001, 0.003])
    text = """\
        engine: lag.yaml
        combine: random
        samples: 50
        seed: 7
        parameters: {T: {uniform: [0.01, 0.02]}}
        delays: {tau: {percent: 10}}
        """
    a, b = w(text), w(text)
    assert [v.values for v in a.variants] == [v.values for v in b.variants]     # seeded
    tau = np.array([v.delays["tau"] for v in a.variants])
    T = np.array([v.parameters["T"] for v in a.variants])
    assert np.all((tau >= 0.0018) & (tau <= 0.0022)) and np.all((T >= 0.01) & (T <= 0.02))
    assert len(set(tau)) == 50 and a.variants[0].name == "sample01"


BAD = [
    ("engine: nope.yaml\ndelays: {tau: [0.001]}\n",
     "key 'engine': no such file 'nope.yaml' (a path relative to the sweep file)"),
    ("engine: .\ndelays: {tau: [0.001]}\n", "key 'engine': '.' is a directory, not an engine"),
    ("engine: lag.yaml\ndelays: {tau: [0.001, x]}\n", "key 'delays.tau[1]'"),
    ("engine: lag.yaml\ndelays: {taux: [0.001]}\n", "key 'delays.taux': no such delay"),
    ("engine: lag.yaml\nparameters: {Q: [1.0]}\n", "key 'parameters.Q': no such parameter"),
    ("engine: lag.yaml\ndelays: {tau: [-0.001]}\n", "delays must be > 0"),
    ("engine: lag.yaml\ndelays: {tau: {start: 0.001, stop: 0.002}}\n", "needs 'num'"),
    ("engine: lag.yaml\ncombine: zip\ndelays: {tau: [0.001, 0.002]}\nparameters: {T: [1.0]}\n",
     "zip needs lists of one length"),
    ("engine: lag.yaml\ncombine: random\ndelays: {tau: [0.001]}\n", "key 'samples'"),
    ("engine: lag.yaml\ndelays: {tau: {uniform: [0.001, 0.002]}}\n", "needs 'combine: random'"),
    ("engine: lag.yaml\nsettings: {fmx: 50}\ndelays: {tau: [0.001]}\n", "settings.fmx: is not a setting"),
    ("engine: lag.yaml\nvary: {}\n", "key 'vary': unknown key"),
    ("engine: lag.yaml\nsettings: {step: {tolerance: 0.1}}\ndelays: {tau: [0.001]}\n",
     "key 'settings.step': the further criteria"),
    ("engine: lag.yaml\n", "nothing to vary"),
    ("engine: lag.yaml\ndelays: [tau\n", "YAML syntax error"),
]


@pytest.mark.parametrize("text, what", BAD)
def test_bad_sweep_file_one_line_error(tmp_path, text, what):
    (tmp_path / "lag.yaml").write_text(LAG)
    (tmp_path / "sw.yaml").write_text(text)
    with pytest.raises(InputError) as exc:
        read_sweep(tmp_path / "sw.yaml")
    msg = str(exc.value)
    assert "\n" not in msg and str(tmp_path / "sw.yaml") in msg and what in msg


def test_bad_sweep_cli_exit_2_no_traceback(tmp_path):
    (tmp_path / "lag.yaml").write_text(LAG)
    (tmp_path / "sw.yaml").write_text("engine: lag.yaml\ndelays: {tau: {percent: -200, num: 3}}\n")
    p = subprocess.run([sys.executable, "-m", "selector.cli", "--sweep", str(tmp_path / "sw.yaml"),
                        "--fmax", "50"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert "Traceback" not in p.stderr and p.stdout == ""
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "sw.yaml" in lines[0] and "delays.tau.percent" in lines[0]


def test_variant_with_broken_model_names_the_variant(tmp_path):
    # k = 0 disconnects the input: the reference gain is zero, which no error can be relative to
    text = LAG.replace("T * der(z) + z = u", "T * der(z) + z = k * u").replace(
        "{T: 0.01, t0: 0.002}", "{T: 0.01, t0: 0.002, k: 1.0}")
    (tmp_path / "lag.yaml").write_text(text)
    (tmp_path / "sw.yaml").write_text("engine: lag.yaml\nparameters: {k: [1.0, 0.0]}\n")
    sw = read_sweep(tmp_path / "sw.yaml")
    with pytest.raises(InputError) as exc:          # a model defect: exit 2
        run_batch(sw.variants, SETTINGS, jobs=1)
    assert "variant 'k=0'" in str(exc.value) and "\n" not in str(exc.value)
    assert "zero" in str(exc.value)


# --- CLI --------------------------------------------------------------------------------------------
def test_cli_several_engines_json_csv(tmp_path, capsys):
    (tmp_path / "lag.yaml").write_text(LAG)
    (tmp_path / "lag_long.yaml").write_text(LAG.replace("t0: 0.002", "t0: 0.015"))
    js, cs = tmp_path / "out.json", tmp_path / "out.csv"
    code = main([str(tmp_path / "lag.yaml"), str(tmp_path / "lag_long.yaml"), "--fmax", "50",
                 "--metric", "complex", "--families", "P", "--max-order", "5", "--jobs", "1",
                 "--no-progress", "--json", str(js), "--csv", str(cs)])
    out = capsys.readouterr().out
    assert code == 0 and "robust selection: 4 added states" in out
    doc = json.loads(js.read_text())
    assert [v["name"] for v in doc["variants"]] == ["lag", "lag_long"]
    assert doc["variants"][0]["selection"]["tau"]["approximant"].startswith("P")
    assert {"selection", "added_states", "feasible", "max_error"} <= set(doc["robust"])
    assert doc["robust"]["added_states"] == needed([0.002, 0.015])[0] == 4
    assert doc["robust"]["selection"]["tau"]["approximant"] == \
        doc["variants"][1]["selection"]["tau"]["approximant"]
    rows = cs.read_text().splitlines()
    assert len(rows) == 3 and rows[0].startswith("variant,")
    assert rows[2].split(",")[0] == "lag_long"


def test_cli_refuses_single_engine_options_and_mixed_inputs(tmp_path, capsys):
    (tmp_path / "lag.yaml").write_text(LAG)
    e = str(tmp_path / "lag.yaml")
    assert main([e, e, "--exhaustive", "--no-progress"]) == 2
    (tmp_path / "sw.yaml").write_text("engine: lag.yaml\ndelays: {tau: [0.001]}\n")
    assert main([e, "--sweep", str(tmp_path / "sw.yaml"), "--no-progress"]) == 2
    assert main(["--sweep", str(tmp_path / "sw.yaml"), "--backend", "dask",
                 "--scheduler", "bogus://nowhere", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "--exhaustive does not apply to a batch" in err and "not both" in err and "Dask scheduler" in err


@pytest.mark.parametrize("budget, proven", [(1, 0), (3, 2)])
def test_budget_stops_are_reported_not_silent(lag_sweep, budget, proven):
    """Level sizes with 'none' + P(m, n): 1, 2, 3, 4 ... combinations at 0, 1, 2, 3 states."""
    sw = read_sweep(lag_sweep)
    res = run_batch(sw.variants, Settings(budget=budget).merged(sw.settings), jobs=1)
    r = res.robust
    assert not r.feasible and r.searched_up_to == proven
    assert any("budget" in w for w in r.warnings)
    assert r.max_error > TOL and r.choices[0].approximant in pade_factors(0.001)


# --- band-optimal candidates in the robust search ----------------------------------------------------
def _series_files(tmp_path, tas):
    files = []
    for ta in tas:
        p = tmp_path / f"series_{ta}.yaml"
        p.write_text(SERIES.replace("ta: 0.008", f"ta: {ta}"))
        files.append(p)
    return variants_from_files(files)


def _b_fits(x, max_order):
    """Every Hurwitz B(m, n) fit, m in {0, n-1, n}, on the band x (by name, via the parser)."""
    from selector.approximants import approximant
    from selector.errors import NumericalError

    out = []
    for n in range(1, max_order + 1):
        for m in sorted({0, n - 1, n}):
            try:
                a = approximant(f"B{m},{n}@{x}")
            except NumericalError:
                continue
            if not a.rhp_poles:
                out.append(a)
    return out


@pytest.mark.parametrize("tol", [0.2, 0.05])
def test_robust_with_b_equals_brute_force_on_shared_band(tmp_path, tol):
    """ta varies (bands 1.885 and 2.827): the robust B candidates are fitted on the widest band
    of each delay; brute force over 'none' + Padé + those fits, scored by the naive full solve
    on every variant, gives the same minimal cost, and the chosen set passes there."""
    from selector.approximants import approximant
    from selector.selection.evaluate import band_grid, naive_max_error

    tas, tb, order = (0.006, 0.009), 0.001, 2
    vs = _series_files(tmp_path, tas)
    st = Settings(metric="complex", families="P,+B", max_order=order, tolerance=tol,
                  compare=False)
    res = run_batch(vs, st, jobs=1)
    r = res.robust
    pade = [approximant("none")] + [approximant(f"P{m},{n}") for n in range(1, order + 1)
                                    for m in range(n + 1)]
    pool = {"ta": pade + _b_fits(2 * np.pi * FMAX * max(tas), order),
            "tb": pade + _b_fits(2 * np.pi * FMAX * tb, order)}
    engines = [v.engine() for v in res.variants]
    grid = band_grid(FMAX)
    brute = {}
    for a, b in itertools.product(pool["ta"], pool["tb"]):
        err = max(naive_max_error(e, grid, {"ta": a, "tb": b}, metric="complex") for e in engines)
        brute[(a.name, b.name)] = (a.order + b.order, err)
    cost = min(c for c, e in brute.values() if e <= tol)
    assert r.feasible and r.added_states == cost
    c, e = brute[(r.names["ta"], r.names["tb"])]
    assert c == cost and e <= tol
    assert e * (1 - 1e-9) <= r.max_error <= e * 1.01             # refined >= grid maximum
    best = min(e for c, e in brute.values() if c == cost)
    assert r.max_error == pytest.approx(best, rel=1e-2)
    # a B fitted on the shared (widest) band is offered and chosen; the narrow-band variant's
    # own optimum uses the fit on its own band, a different function
    assert r.names["ta"].startswith("B") and r.names["ta"].endswith("@2.827")
    assert res.variants[0].selection.names["ta"].endswith("@1.885")


def test_robust_budget_stop_shows_own_set_with_own_band_b(tmp_path):
    """Stage 2 stopped before its first level: the shown set is a variant's own optimum, whose
    B fit (on that variant's band) is not a robust candidate -- scored, not crashed."""
    vs = _series_files(tmp_path, (0.006, 0.009))
    st = Settings(metric="complex", families="P,+B", max_order=2, tolerance=0.05,
                  compare=False, budget=1)
    r = run_batch(vs, st, jobs=1).robust
    assert not r.feasible and any("budget" in w for w in r.warnings)
    assert r.max_error > 0 and all(g.max_error > 0 for g in r.gaps)


# --- sweeps relative to the engine file (issue 15 item 4) -----------------------------------------
ROOT = Path(__file__).resolve().parents[1]
STAGED = ROOT / "engines" / "staged_combustion.yaml"


def _staged_mc(tmp_path, samples: int, seed: int):
    """A random sweep of the staged engine (+-12 % on tau22 and tau26, tolerance 4 %)."""
    (tmp_path / "sw.yaml").write_text(textwrap.dedent(f"""\
        engine: {STAGED}
        combine: random
        samples: {samples}
        seed: {seed}
        delays:
          tau22: {{percent: 12}}
          tau26: {{percent: 12}}
        settings: {{fmax: 50, tolerance: 0.04}}
        """))
    return read_sweep(tmp_path / "sw.yaml")
THROTTLE = ("pKb", "p26b", "p22b", "ppob", "ppfb", "pkfb")


def test_relative_forms_refer_to_the_engine_file(tmp_path):
    """of_nominal is a percentage of the file's value; 'nominal' in a list is the value."""
    (tmp_path / "lag.yaml").write_text(LAG)
    (tmp_path / "sw.yaml").write_text(textwrap.dedent("""\
        engine: lag.yaml
        combine: zip
        parameters:
          T: {of_nominal: [100, 85, 70]}
          t0: [nominal, 0.003, nominal]
        """))
    sw = read_sweep(tmp_path / "sw.yaml")
    assert [v.name for v in sw.variants] == ["T=100%,t0=nominal", "T=85%,t0=0.003",
                                             "T=70%,t0=nominal"]
    assert [v.values["T"] for v in sw.variants] == pytest.approx([0.01, 0.0085, 0.007])
    assert [v.engine().delays["tau"] for v in sw.variants] == pytest.approx([0.002, 0.003, 0.002])
    assert sw.nominal == "T=100%,t0=nominal"
    (tmp_path / "sw.yaml").write_text("engine: lag.yaml\nparameters: {T: {of_nominal: [0, 50]}}\n")
    with pytest.raises(InputError, match=r"parameters\.T\.of_nominal.*> 0"):
        read_sweep(tmp_path / "sw.yaml")


def test_bundled_sweep_nominal_point_is_the_engine_file():
    """The throttle sweep's 100 % point has the engine file's matrices and delays, bit for bit
    (the old absolute sweep set ppob 50 / pkfb 50 against the engine's 46 / 51)."""
    from selector.model import load_engine
    sw = read_sweep(ROOT / "engines" / "sweeps" / "staged_throttle.yaml")
    assert len(sw.variants) == 27 and sw.nominal is not None
    ref = load_engine(STAGED)
    nom = next(v for v in sw.variants if v.name == sw.nominal).engine()
    for m in "DBCE":
        assert np.array_equal(getattr(nom, m), getattr(ref, m))
    assert dict(nom.delays) == dict(ref.delays)
    # the other throttle levels are the percentages of the file's values
    import yaml
    params = yaml.safe_load(STAGED.read_text())["parameters"]
    low = next(v for v in sw.variants if v.name.startswith("pKb=70%"))
    for p in THROTTLE:
        assert low.values[p] == pytest.approx(0.7 * params[p], rel=1e-15)


def test_nominal_variant_error_equals_the_single_run(tmp_path):
    """The nominal variant's own selection and the robust set's error on it are those of a
    single run on the engine file (to 1e-12)."""
    from selector.model import load_engine
    from selector.selection import Problem, select
    from selector.spec import ScoringSpec
    (tmp_path / "sw.yaml").write_text(textwrap.dedent(f"""\
        engine: {STAGED}
        together: [[{', '.join(THROTTLE)}]]
        parameters:
        """) + "".join(f"  {p}: {{of_nominal: [100, 80]}}\n" for p in THROTTLE)
        + "settings: {fmax: 50, tolerance: 0.05}\n")
    sw = read_sweep(tmp_path / "sw.yaml")
    res = run_batch(sw.variants, BatchSettings().merged(sw.settings), jobs=1)
    own = {v.name: v.selection for v in res.variants}[sw.nominal]
    eng = load_engine(STAGED)
    spec = ScoringSpec.for_engine(eng, {"fmax": 50, "tolerance": 0.05})
    single = select(eng, spec)
    assert own.names == single.names
    assert abs(own.max_error - single.max_error) <= 1e-12
    _, per, _ = Problem(eng, spec).score(res.robust.names)
    gap = {g.name: g for g in res.robust.gaps}[sw.nominal]
    assert abs(gap.max_error - float(per.max())) <= 1e-12


# --- unrelated engines (issue 15 item 8) -----------------------------------------------------------
def test_unrelated_engines_sharing_a_delay_name_are_refused(tmp_path, capsys):
    """'tau' of the lag model and of another model are different delays: refused, said plainly,
    before any search (library and CLI, exit 2, one line)."""
    (tmp_path / "lag.yaml").write_text(LAG)
    (tmp_path / "other.yaml").write_text(SERIES.replace("ta", "tau").replace("tauu", "tau"))
    with pytest.raises(InputError) as exc:
        variants_from_files([tmp_path / "lag.yaml", tmp_path / "other.yaml"])
    msg = str(exc.value)
    assert "other.yaml' is not a variant of" in msg and "variables differ" in msg
    assert "only in the second: w" in msg
    code = main([str(tmp_path / "lag.yaml"), str(tmp_path / "other.yaml"), "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "not a variant of" in err[0]


def test_related_engine_files_are_batched(tmp_path):
    """Variants of one model (other numbers, same structure) are accepted, and one with another
    link structure (the same names, the delay on another variable) is not."""
    from selector.selection.robust import structure_difference
    from selector.model import load_engine
    (tmp_path / "a.yaml").write_text(SERIES)
    (tmp_path / "b.yaml").write_text(SERIES.replace("ta: 0.008", "ta: 0.006")
                                     .replace("T: 0.01", "T: 0.02"))
    (tmp_path / "c.yaml").write_text(SERIES.replace('"y = w(t - tb)"', '"y = z(t - tb)"'))
    vs = variants_from_files([tmp_path / "a.yaml", tmp_path / "b.yaml"])
    assert [v.name for v in vs] == ["a", "b"]
    a, c = load_engine(tmp_path / "a.yaml"), load_engine(tmp_path / "c.yaml")
    assert "delay links differ" in structure_difference(a, c)
    with pytest.raises(InputError, match="delay links differ"):
        variants_from_files([tmp_path / "a.yaml", tmp_path / "c.yaml"])


# --- the robust search scored in parallel (issue 12) -----------------------------------------------
@pytest.mark.slow
def test_parallel_robust_scoring_identical_to_serial(tmp_path, monkeypatch):
    """Stage 2 on 1, 2 and 3 threads (the problems of stage 1 reused, or rebuilt as after a
    loky stage 1) gives the same robust set, errors and per-variant gaps; a second method written here scores
    the robust set on every variant with its own single-engine Problem."""
    from selector.selection import Problem
    sw = _staged_mc(tmp_path, samples=5, seed=11)
    st = BatchSettings(compare=False).merged(sw.settings)
    first = run_batch(sw.variants, st, jobs=1, stage2_jobs=1, cache=tmp_path / "c")
    solve = CachedSolve(tmp_path / "c")
    names, own = [r.name for r in first.variants], [r.selection for r in first.variants]
    # the full search (every variant active) serially: the reference
    serial = select_robust([st.problem(r.engine(), solve=solve) for r in first.variants],
                           names, own, limits=st.limits)
    ref = _strip(serial.to_dict())
    gaps = _strip([g.to_dict() for g in serial.gaps])
    # run_batch's active-set search: the same set cost (and here the same set and errors)
    assert (first.robust.added_states, first.robust.feasible) == \
        (serial.added_states, serial.feasible)
    monkeypatch.setattr(WorstCase, "MIN_ROWS", 4)          # slice even small blocks
    for k in (2, 3):               # problems rebuilt (as after a loky stage 1), k threads
        with JoblibPool(k) as pool:
            again = select_robust([st.problem(r.engine(), solve=solve) for r in first.variants],
                                  names, own, limits=st.limits, pool=pool)
        assert _strip(again.to_dict()) == ref
        assert _strip([g.to_dict() for g in again.gaps]) == gaps
    runs = [first]
    robust = runs[0].robust
    for v, g in zip(sw.variants, robust.gaps):
        eng = v.engine()
        _, per, _ = Problem(eng, st.spec(eng)).score(robust.names)
        assert g.max_error == pytest.approx(float(per.max()), rel=1e-12)
        assert g.feasible == (float(per.max()) <= 0.04)


def test_joblib_pool_maps_in_order():
    with JoblibPool(3) as pool:
        assert pool.map(lambda x: x ** 2, range(10)) == [x ** 2 for x in range(10)]
    with JoblibPool(1) as pool:
        assert pool.map(str, [1, 2]) == ["1", "2"]
    assert list(JoblibPool(2).imap(abs, [-3, 1, -2])) == [(0, 3), (1, 1), (2, 2)]


def test_dask_imap_keeps_only_a_window_of_tasks_on_the_scheduler():
    """A large study is not submitted at once: the scheduler holds at most the window of
    tasks in flight (plus the finished one being fetched), and every result arrives once."""
    from distributed import Client
    from selector.executor import DaskPool
    with Client(processes=False, n_workers=1, threads_per_worker=1,
                dashboard_address=":0") as client:
        scheduler = client.cluster.scheduler
        pool = DaskPool(client)
        window = DaskPool.WINDOW_PER_WORKER * pool.n_jobs
        items = list(range(-5 * window, 0))
        held, got = [], {}
        for i, r in pool.imap(abs, items):
            held.append(len(scheduler.tasks))
            got[i] = r
        assert got == {i: abs(x) for i, x in enumerate(items)}
        assert max(held) <= window + 1 < len(items)


def test_together_names_in_messages_are_truncated(tmp_path):
    """Found by the sweep-file fuzzer: a 5,000-character name in 'together' was written out
    whole in the one-line error."""
    (tmp_path / "lag.yaml").write_text(LAG)
    long = "1" * 5000
    for together in (f"[['{long}']]", "[[T, T]]", "[[T], [T]]"):
        (tmp_path / "sw.yaml").write_text(
            f"engine: lag.yaml\ntogether: {together}\nparameters: {{T: [0.01, 0.02]}}\n")
        with pytest.raises(InputError) as e:
            read_sweep(tmp_path / "sw.yaml")
        msg = str(e.value)
        assert "key 'together'" in msg and len(msg) < 600 and "\n" not in msg, msg[:300]
