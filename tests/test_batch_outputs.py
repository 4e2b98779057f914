"""A batch study's outputs (issue 15 item 8): the robust set gets a single run's figures,
report, export and spectrum; options that do not apply are errors.

Known answers are closed forms of the lag model ``T z' + z = u, y = z(t - tau)``: its only
characteristic root is ``-1/T`` (the delay is outside the loop), and with the complex metric the
error of an approximant ``F`` is ``|F(j w tau) - exp(-j w tau)|`` (the lag cancels), which
python-control's Padé approximants (``control.pade``) give independently.
"""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import control
import numpy as np
import pytest

from selector.cli import main

LAG = (Path(__file__).parent / "data" / "lag_delay.yaml").read_text()

FMAX, TOL = 50.0, 0.05
ROOT = Path(__file__).resolve().parents[1]
F_DENSE = np.linspace(FMAX / 20000, FMAX, 20000)


@pytest.fixture
def sweep(tmp_path):
    """Three related variants: T at 100 / 150 % of the file's value, tau -> 3 ms, 6 ms."""
    (tmp_path / "lag.yaml").write_text(LAG)
    (tmp_path / "sw.yaml").write_text(textwrap.dedent("""\
        engine: lag.yaml
        combine: zip
        parameters:
          T: {of_nominal: [100, 150, 100]}
        delays:
          tau: [nominal, 0.003, 0.006]
        settings: {metric: complex, families: P, max_order: 5}
        """))
    return tmp_path / "sw.yaml"


def pade_error(name: str, tau: float) -> float:
    """``max |F(j w tau) - e^{-j w tau}|`` of ``Pm,n`` on the dense grid (control.pade)."""
    m, n = (int(x) for x in name[1:].split(","))
    num, den = control.pade(tau, n, numdeg=m)
    s = 2j * np.pi * F_DENSE
    return float(np.abs(np.polyval(num, s) / np.polyval(den, s) - np.exp(-s * tau)).max())


@pytest.mark.slow
def test_batch_plots_report_export_spectrum(sweep, tmp_path, capsys):
    plots, report, npz, js = (tmp_path / "plots", tmp_path / "report", tmp_path / "robust.npz",
                              tmp_path / "out.json")
    code = main(["--sweep", str(sweep), "--jobs", "1", "--no-progress", "--spectrum",
                 "--plots", str(plots), "--report", str(report), "--export", str(npz),
                 "--json", str(js)])
    out = capsys.readouterr().out
    assert code == 0
    doc = json.loads(js.read_text())
    robust = doc["robust"]["selection"]["tau"]["approximant"]
    assert robust.startswith("P")
    names = [v["name"] for v in doc["variants"]]
    assert names == ["T=100%,tau=nominal", "T=150%,tau=0.003", "T=100%,tau=0.006"]
    # the robust set's error on each variant: the closed form from control.pade
    for v, tau in zip(doc["variants"], (0.002, 0.003, 0.006)):
        assert v["robust"]["max_error"] == pytest.approx(pade_error(robust, tau), rel=1e-3)

    # --export: the robust set on the nominal engine (tau 2 ms, T 10 ms), the same file as
    # select --export (explicit ss here); its frequency response by python-control against the
    # exact e^{-s tau} / (1 + s T)
    z = np.load(npz)
    assert str(z["form"]) == "ss"
    sysd = control.ss(z["A"], z["B"], z["C"], z["D"])
    s = 2j * np.pi * F_DENSE[::50]
    yi, ui = list(z["output_names"]).index("y"), list(z["input_names"]).index("u")
    W = np.array([np.atleast_2d(sysd(x))[yi, ui] for x in s])
    exact = np.exp(-s * 0.002) / (1 + s * 0.01)
    err = np.abs(W - exact) / np.abs(exact)
    assert err.max() == pytest.approx(pade_error(robust, 0.002), rel=2e-2)

    # --plots: the robust set's figures and each variant's own
    assert {p.name for p in (plots / "robust").iterdir()} >= {"gains.png", "gain_errors.png",
                                                             "accuracy.png", "spectrum.png"}
    assert sorted(p.name for p in (plots / "variants").iterdir()) == sorted(names)
    for n in names:
        assert (plots / "variants" / n / "gains.png").stat().st_size > 1000

    # --report: the variants table (worst error, binding channel, pass/fail) and the figures
    md = (report / "report.md").read_text()
    assert "## Variants" in md and "![" in md
    assert "Robust selection over the variants below" in md and "Minimal selection" not in md
    rows = [line for line in md.splitlines() if line.startswith("| T=")]
    assert len(rows) == 3
    for row, v in zip(rows, doc["variants"]):
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert cells[0] == v["name"] and cells[3] == "W" and cells[5] == "passes"
        assert float(cells[2].rstrip(" %")) == pytest.approx(100 * v["robust"]["max_error"],
                                                            rel=1e-2)
    assert "data:image/png;base64," in (report / "report.html").read_text()

    # --spectrum: the nominal engine's root -1/T, and a summary over the variants
    spec = doc["spectrum"]
    (root,) = spec["nominal"]["exact"]
    assert root["re"] == pytest.approx(-1 / 0.01, rel=1e-9) and root["matched"]
    assert [r["name"] for r in spec["variants"]] == names
    assert all(r["matched"] == r["in_band"] == 1 and r["agrees"] for r in spec["variants"])
    assert "spectrum over the variants (worst case)" in out
    assert "fewest in-band exact roots matched: 1 of 1" in out


@pytest.mark.parametrize("extra, flag", [
    (["--exhaustive"], "--exhaustive"),
    (["--algorithm", "levels"], "--algorithm"),
    (["--modes-tol", "0.1,0.1"], "--modes-tol"),
    (["--step-tol", "0.1"], "--step-tol"),
    (["--band", "2"], "--band"),
    (["--plot-format", "svg"], "--plot-format"),
])
def test_options_that_do_not_apply_are_errors(sweep, capsys, extra, flag):
    """Exit 2, one line naming the flag, before any variant runs (no stdout)."""
    code = main(["--sweep", str(sweep), "--jobs", "1", "--no-progress", *extra])
    cap = capsys.readouterr()
    err = cap.err.strip().splitlines()
    assert code == 2 and cap.out == "" and len(err) == 1 and flag in err[0]


def test_output_paths_checked_before_the_work(sweep, tmp_path, capsys):
    (tmp_path / "afile").write_text("x")              # a file where a directory is wanted
    for extra, what in ((["--export", str(tmp_path / "x.csv")], ".npz or .mat"),
                        (["--plots", str(tmp_path / "plots"), "--plot-format", "jpg"], "jpg"),
                        (["--json", str(tmp_path / "afile" / "x.json")], "x.json")):
        code = main(["--sweep", str(sweep), "--jobs", "1", "--no-progress", *extra])
        cap = capsys.readouterr()
        assert code == 2 and cap.out == "" and what in cap.err


def test_batch_command_takes_the_same_outputs(sweep, tmp_path, capsys):
    """``select-approximants batch`` offers the output flags too (not only the default
    command); the lag engines given as files: the first is the nominal engine."""
    (tmp_path / "lag.yaml").write_text(LAG)
    (tmp_path / "lag_long.yaml").write_text(LAG.replace("t0: 0.002", "t0: 0.006"))
    npz, js = tmp_path / "r.npz", tmp_path / "r.json"
    code = main(["batch", str(tmp_path / "lag.yaml"), str(tmp_path / "lag_long.yaml"),
                 "--metric", "complex", "--families", "P", "--jobs", "1", "--no-progress",
                 "--export", str(npz), "--json", str(js)])
    assert code == 0
    robust = json.loads(js.read_text())["robust"]
    # the delay-free lag has one state; the robust approximant adds its order
    assert np.load(npz)["A"].shape[0] == 1 + robust["added_states"] > 1
    assert main(["batch", str(tmp_path / "lag.yaml"), str(tmp_path / "lag_long.yaml"),
                 "--exhaustive"]) == 2


def test_robust_lock_written_and_checked_over_the_variants(sweep, tmp_path, capsys):
    """--lock writes the robust set's lock; --check re-scores it on every variant (exit 0);
    after the sweep widens to a delay the locked set cannot meet, exit 1 naming the variant."""
    lock = tmp_path / "robust.lock.json"
    assert main(["--sweep", str(sweep), "--jobs", "1", "--no-progress", "--lock", str(lock)]) == 0
    data = json.loads(lock.read_text())
    assert data["kind"] == "robust" and len(data["variants"]) == 3
    robust = data["selection"]["tau"]["approximant"]
    capsys.readouterr()
    assert main(["--sweep", str(sweep), "--jobs", "1", "--no-progress", "--check", str(lock)]) == 0
    out = capsys.readouterr().out
    assert "OK" in out and "no robust set with fewer states" in out
    assert "not searched" not in out            # the batch searched them (it said both)
    # the engine file is re-tuned: its delay grows to 12 ms, so the variant 'tau=nominal' moves
    # with it; the locked approximant's closed-form error there exceeds the tolerance
    # (control.pade), so the check must fail, on that variant
    assert pade_error(robust, 0.012) > TOL
    eng = tmp_path / "lag.yaml"
    eng.write_text(eng.read_text().replace("t0: 0.002", "t0: 0.012"))
    code = main(["--sweep", str(sweep), "--jobs", "1", "--no-progress", "--check", str(lock)])
    out = capsys.readouterr().out
    assert code == 1 and "T=100%,tau=nominal" in out and "no longer meets" in out
    assert "T=150%,tau=0.003" not in out


def test_phase_and_amplitude_tolerances_reach_the_variants(sweep, tmp_path):
    """--phase-tol / --amp-tol (ignored by a batch before) set each variant's preliminary
    choice: its label carries them."""
    js = tmp_path / "o.json"
    assert main(["--sweep", str(sweep), "--jobs", "1", "--no-progress", "--phase-tol", "5",
                 "--amp-tol", "0.01", "--json", str(js)]) == 0
    for v in json.loads(js.read_text())["variants"]:
        labels = [c["label"] for c in v["comparisons"]]
        assert "preliminary (5 deg, 0.01)" in labels


@pytest.mark.slow                    # a batch, its robust set and step responses: 7 s
def test_batch_step_responses_of_the_robust_set_on_the_nominal_engine(sweep, tmp_path, capsys):
    # --step in a batch: the robust set on the nominal engine (T = 0.01, tau = 0.002).  Exact:
    # y(t) = 1 - exp(-(t - tau)/T) after the delay, 0 before; selected: control.pade's Pm,n
    # over the lag, simulated by python-control -- both independent of the tool.
    js, plots = tmp_path / "out.json", tmp_path / "plots"
    code = main(["--sweep", str(sweep), "--jobs", "1", "--no-progress", "--step",
                 "--t-end", "0.05", "--plots", str(plots), "--json", str(js)])
    out = capsys.readouterr().out
    assert code == 0 and "step" in out.lower()
    doc = json.loads(js.read_text())
    robust = doc["robust"]["selection"]["tau"]["approximant"]
    ch = doc["time_domain"]["channels"]["W"]
    t, exact, selected = (np.asarray(ch[k], dtype=float) for k in ("t", "exact", "selected"))
    assert doc["time_domain"]["end_time_s"] == pytest.approx(0.05)
    closed = np.where(t > 0.002, 1 - np.exp(-(t - 0.002) / 0.01), 0.0)
    assert np.abs(exact - closed).max() < 1e-3
    m, n = (int(x) for x in robust[1:].split(","))
    num, den = control.pade(0.002, n, numdeg=m)
    sys = control.tf(num, den) * control.tf([1.0], [0.01, 1.0])
    _, y = control.step_response(sys, T=t)
    assert np.abs(selected - y).max() < 1e-6
    assert (plots / "robust" / "step.png").is_file()


def test_batch_t_end_needs_step(sweep, capsys):
    assert main(["--sweep", str(sweep), "--t-end", "0.05"]) == 2
    err = capsys.readouterr().err
    assert "--t-end" in err and "--step" in err and "\n" not in err.strip()


def test_robust_set_on_the_nominal_engine_warns_as_a_single_run(tmp_path):
    """The robust set shown on the nominal engine says what select() says of the same set
    there: open_cycle's W_DG error binds where |W_DG| is 0.24 % of its peak (a ground
    warning); two variants that differ by 1 % in taug keep the nominal's own set."""
    from selector.batch import BatchSettings, run_batch
    from selector.batch.outputs import robust_on
    from selector.batch.sweep import read_sweep
    from selector.model import load_engine
    from selector.selection import select

    engine = ROOT / "engines" / "open_cycle.yaml"
    (tmp_path / "sw.yaml").write_text(textwrap.dedent(f"""\
        engine: {engine}
        delays:
          taug: {{of_nominal: [100, 101]}}
        """))
    sw = read_sweep(tmp_path / "sw.yaml")
    settings = BatchSettings(compare=False).merged(sw.settings)
    res = run_batch(sw.variants, settings, jobs=1)
    nominal = load_engine(engine)
    own = select(nominal, settings.spec(nominal), comparisons=None)
    assert res.robust.names == own.names          # precondition: the same set
    sel = robust_on(nominal, res.robust, settings.spec(nominal), comparisons=None)
    ground = [w for w in own.warnings if "of its peak" in w]
    assert ground and all(w in sel.warnings for w in ground)


def test_batch_json_and_robust_lock_record_the_sweep_and_engine_digests(sweep, tmp_path):
    """Provenance of a batch: the sweep file and its engine file, with their SHA-256 (hashlib
    on the bytes here), in the batch JSON and in the robust lock."""
    import hashlib

    js, lock = tmp_path / "b.json", tmp_path / "b.lock.json"
    assert main(["--sweep", str(sweep), "--jobs", "1", "--no-progress", "--json", str(js),
                 "--lock", str(lock)]) == 0
    want = {("sweep", hashlib.sha256(sweep.read_bytes()).hexdigest()),
            ("engine", hashlib.sha256((tmp_path / "lag.yaml").read_bytes()).hexdigest())}
    for doc in (json.loads(js.read_text()), json.loads(lock.read_text())):
        got = {(i["role"], i["sha256"]) for i in doc["provenance"]["inputs"]}
        assert got == want
