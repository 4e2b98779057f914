"""The user's path (issue 26), through the command line: one rule for every output path, every
option applies or is refused, the closing list of the files written, messages in the user's
words, output that belongs to the engine, aliases, figures."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).resolve().parent / "data"
TWO = str(DATA / "select_two_delays.yaml")
LAG = str(DATA / "lag_delay.yaml")


# --- 1. outputs: one rule, checked before the work; options apply or are refused -------------
@pytest.mark.slow
def test_every_output_flag_creates_its_parent_directories(tmp_path, cli, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = cli([TWO, "--max-order", "2", "--no-progress",
                          "--json", "a/b/sel.json", "--export", "c/d/sys.npz",
                          "--lock", "e/f/x.lock.json", "--plots", "g/h", "--report", "i/j"])
    assert code == 0, err
    for f in ("a/b/sel.json", "c/d/sys.npz", "e/f/x.lock.json", "g/h/gains.png",
              "i/j/report.md", "i/j/report.html", "i/j/gains.png"):
        assert (tmp_path / f).is_file(), f
    # the closing line names every output (a directory's files counted)
    last = err.strip().splitlines()[-1]
    assert last.startswith("written: ")
    for piece in ("a/b/sel.json (selection JSON)", "c/d/sys.npz (exported system",
                  "e/f/x.lock.json (lock file)", "g/h/ (", "i/j/ ("):
        assert piece in last, last
    n_figures = len(list((tmp_path / "g/h").iterdir()))
    assert f"g/h/ ({n_figures} files: figures)" in last


def test_verbose_lists_each_file_and_quiet_none(tmp_path, cli, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, _, err = cli([TWO, "--max-order", "2", "--no-progress", "-v", "--plots", "p",
                        "--json", "s.json"])
    assert code == 0
    listed = [ln.split()[1] for ln in err.splitlines() if ln.startswith("written: ")]
    on_disk = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*") if p.is_file())
    assert sorted(listed) == on_disk
    code, out, err = cli([TWO, "--max-order", "2", "-q", "--json", "t.json"])
    assert code == 0 and err == "" and (tmp_path / "t.json").is_file()


def test_bad_output_paths_are_refused_before_the_work(tmp_path, cli):
    (tmp_path / "file").write_text("x")
    for flag, path, piece in (("--json", tmp_path / "file" / "s.json", "is not a directory"),
                              ("--export", tmp_path / "file" / "x" / "s.npz",
                               "is not a directory"),
                              ("--report", "/proc/selector-test", "cannot create the directory"
                                                                  " of the report in /proc")):
        code, out, err = cli([TWO, flag, str(path)])
        assert code == 2 and out == "", (flag, err)
        assert err.count("\n") == 1 and piece in err, err
        assert "Traceback" not in err
    assert not any(p.name == "x" for p in tmp_path.rglob("*"))


def test_batch_options_on_one_engine_are_refused(tmp_path, cli):
    # (--jobs, --backend and --scheduler apply to one engine too: its exact scan's workers)
    for extra, flag in ((["--csv", str(tmp_path / "v.csv")], "--csv"),
                        (["--cache", str(tmp_path / "c")], "--cache")):
        code, out, err = cli([TWO, *extra])
        assert code == 2 and err.startswith(f"select-approximants: error: {flag} applies to a "
                                            "batch study"), err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_batch_outputs_follow_the_same_rule(tmp_path, cli, monkeypatch):
    monkeypatch.chdir(tmp_path)
    other = tmp_path / "slower.yaml"
    other.write_text(Path(TWO).read_text().replace("t2: 0.02", "t2: 0.024"))
    code, _, err = cli([TWO, str(other), "--max-order", "2",
                        "--jobs", "1", "--no-progress", "--json", "o/b.json", "--csv",
                        "o/v/b.csv", "--export", "o/x/robust.mat", "--lock", "l/r.lock.json",
                        "--plots", "p/q", "--report", "r/s"])
    assert code == 0, err
    for f in ("o/b.json", "o/v/b.csv", "o/x/robust.mat", "l/r.lock.json", "p/q/robust/gains.png",
              "r/s/report.html"):
        assert (tmp_path / f).is_file(), f
    last = err.strip().splitlines()[-1]
    assert last.startswith("written: ") and "o/v/b.csv (batch CSV)" in last
    # the report's figures are the robust set's, drawn once for both outputs
    assert (tmp_path / "r/s/gains.png").read_bytes() == \
        (tmp_path / "p/q/robust/gains.png").read_bytes()


def test_plots_and_report_draw_the_figures_once(tmp_path, cli, monkeypatch):
    import selector.output.plots as plots
    calls = []
    real = plots.plot_gains

    def counted(*a, **k):
        calls.append(1)
        return real(*a, **k)

    monkeypatch.setattr(plots, "plot_gains", counted)
    code, _, err = cli([TWO, "--max-order", "2", "--no-progress", "--plots",
                        str(tmp_path / "p"), "--report", str(tmp_path / "r")])
    assert code == 0, err
    assert len(calls) == 1
    assert (tmp_path / "r" / "gains.png").read_bytes() == (tmp_path / "p" / "gains.png").read_bytes()
    assert "gains.png" in (tmp_path / "r" / "report.md").read_text()


# --- 4. messages in the user's words --------------------------------------------------------
ENGINE = """\
name: one-lag
parameters: {theta: 0.01}
delays: {tau_c: 0.003}
variables: [x]
inputs: [u]
equations:
  lag: "theta * der(x) + x = 0.5 * x(t - tau_c) + u"
channels:
  W: {output: x, input: u}
selection: {fmax: 50, tolerance: 0.05}
"""


def _engine(tmp_path, old=None, new=None, text=ENGINE) -> str:
    if old is not None:
        assert old in text
        text = text.replace(old, new)
    f = tmp_path / "e.yaml"
    f.write_text(text)
    return str(f)


@pytest.mark.parametrize("old, new, where", [
    ("tolerance: 0.05", "tolerance: 5", "field 'selection.tolerance'"),
    ("tau_c: 0.003", "tau_c: -0.003", "field 'delays.tau_c'"),
    ("inputs: [u]", "inputs: [u]\ninput: [v]", "field 'input'"),
    ("W: {output: x, input: u}", "W: {output: x, input: q}", "field 'channels.W'"),
    ("0.5 * x(t - tau_c)", "x * x(t - tau_c)", "equation 'lag'"),
])
def test_yaml_keys_are_fields_and_equations_are_equations(tmp_path, cli, old, new, where):
    code, out, err = cli(["show", _engine(tmp_path, old, new)])
    assert code == 2 and err.count("\n") == 1
    assert err.startswith(f"select-approximants: error: {tmp_path / 'e.yaml'}: {where}"), err
    other = "equation '" if where.startswith("field") else "field '"
    assert other not in err


def test_unknown_key_suggests_the_near_one(tmp_path, cli):
    code, _, err = cli(["show", _engine(tmp_path, "inputs: [u]", "inputs: [u]\ninput: [v]")])
    assert code == 2 and "did you mean 'inputs'?" in err


def test_a_delay_in_an_expression_states_the_grammar(tmp_path, cli):
    code, _, err = cli(["show", _engine(tmp_path, "x(t - tau_c)", "x(t - 2 * tau_c)")])
    assert code == 2 and err.count("\n") == 1
    assert "equation 'lag': term 'x(t - 2 * tau_c)'" in err
    assert "d is a delay name (delays:), or a constant expression of numbers and parameters" in err
    assert "unknown name" not in err
    # an undeclared name inside the delay: the same grammar
    code, _, err = cli(["show", _engine(tmp_path, "x(t - tau_c)", "x(t - 2 * tau_q)")])
    assert code == 2 and "unknown name 'tau_q' in a delay: in x(t - d), d is a delay name" in err
    # a constant expression of parameters is an anonymous delay: 0.3 theta = 3 ms, the same model
    e = _engine(tmp_path, text=ENGINE.replace("delays: {tau_c: 0.003}\n", "").replace(
        "x(t - tau_c)", "x(t - 0.3 * theta)"))
    code, out, err = cli(["show", e])
    assert code == 0, err
    assert "d_0.003" in out


def _max_error_of(out: str) -> float:
    import re
    m = re.search(r"max error ([\d.e+-]+) %", out)
    return float(m.group(1))


def test_percent_fractions_in_files_as_on_the_command_line(tmp_path, cli):
    code, out_pct, err = cli([_engine(tmp_path, "tolerance: 0.05", "tolerance: 2%"),
                              "--no-progress"])
    assert code in (0, 1), err
    code2, out_flag, _ = cli([_engine(tmp_path), "--tolerance", "0.02", "--no-progress"])
    assert "tolerance 2.00 %" in out_pct and out_pct.splitlines()[1:] == out_flag.splitlines()[1:]
    assert code == code2
    # a sweep file's settings too
    sweep = tmp_path / "s.yaml"
    sweep.write_text("engine: e.yaml\ndelays:\n  tau_c: [nominal, 0.0033]\n"
                     "settings: {fmax: 50, tolerance: 2%, floor: 1%}\n")
    code, out, err = cli(["--sweep", str(sweep), "--jobs", "1", "--no-progress", "--json",
                          str(tmp_path / "b.json")])
    assert code in (0, 1), err
    d = json.loads((tmp_path / "b.json").read_text())
    assert d["settings"]["tolerance"] == pytest.approx(0.02)
    assert d["settings"]["floor"] == pytest.approx(0.01)


def test_small_percentages_keep_their_digits(tmp_path, cli):
    code, out, _ = cli([_engine(tmp_path), "--tolerance", "1e-9", "--no-progress",
                        "--max-order", "2"])
    assert code == 1
    head = out.splitlines()
    assert any("tolerance 1e-07 %" in line for line in head), out
    assert "0.00 %" not in out.split("comparisons")[0]


# --- 5. output that belongs to the engine, said once ------------------------------------------
def test_table_of_an_engine_reports_only_its_delays(tmp_path, cli):
    code, out, _ = cli(["table", TWO, "--fmax", "50", "--max-order", "3"])
    assert code == 0
    assert "tau22" not in out and "tau26" not in out and "breaks its own phase rule" not in out
    # the paper's engine has those delays: its table shows the paper's rule breaks on them
    paper = str(Path(__file__).resolve().parents[1] / "engines" / "staged_combustion.yaml")
    code, out, _ = cli(["table", paper, "--max-order", "4", "--json", str(tmp_path / "t.json")])
    assert code == 0 and "tau26 = 0.032 s: P4,4 has max |dphi|" in out
    doc = json.loads((tmp_path / "t.json").read_text())
    assert {b["delay"] for b in doc["paper_rule_breaks"]} == {"tau22", "tau26"}


def test_a_sweep_warns_once_for_what_its_variants_share(tmp_path, cli):
    (tmp_path / "e.yaml").write_text(Path(TWO).read_text())
    sweep = tmp_path / "s.yaml"
    sweep.write_text("engine: e.yaml\ndelays:\n  t2: [nominal, 0.0205, 0.021]\n"
                     "settings: {max_order: 2}\n")
    code, _, err = cli(["--sweep", str(sweep), "--jobs", "1", "--no-progress"])
    assert code == 0, err
    warnings = [ln for ln in err.splitlines() if ln.startswith("warning: ")]
    negligible = [ln for ln in warnings if "negligible response" in ln]
    # each variant alone gives this warning (select on the engine file: once)
    _, _, alone = cli([str(tmp_path / "e.yaml"), "--max-order", "2", "--no-progress"])
    assert "negligible response" in alone
    assert len(negligible) == 1, warnings
    assert negligible[0].startswith("warning: 3 variants (")
    assert "they differ between the variants" in negligible[0]


# --- 6. MATLAB and Python habits: pade(T, n), --outputs ---------------------------------------
def test_pade_spellings_are_accepted_and_shown(tmp_path, cli):
    from selector.approximants import approximant
    # DOMAIN.md Table 2: P3,3 = (-z^3 + 12 z^2 - 60 z + 120)/(z^3 + 12 z^2 + 60 z + 120)
    for spelling in ("pade(tau, 3)", "pade(0.011, 3)", "pade:3", "P 3,3", "Pade(3)"):
        a = approximant(spelling)
        assert a.name == "P3,3"
        assert np.allclose(a.num, [1, -1 / 2, 1 / 10, -1 / 120], rtol=1e-14)
        assert np.allclose(a.den, [1, 1 / 2, 1 / 10, 1 / 120], rtol=1e-14)
    refs = []
    for spelling in ("pade:2", "P 2,2", "pade(T, 2)"):
        out = tmp_path / "s.json"
        code, _, err = cli([TWO, "--max-order", "2", "--no-progress", "--reference", spelling,
                            "--json", str(out)])
        assert code in (0, 1), err
        refs.append(json.loads(out.read_text())["reference"])
    assert refs == ["pade:2"] * 3
    code, _, err = cli([TWO, "--reference", "P1,2"])
    assert code == 2 and "--reference: must be 'exact' or 'pade:N' (PN,N)" in err
    code, out, _ = cli(["table", "--tau", "0.011", "--fmax", "50", "--max-order", "3"])
    rows = [ln.split() for ln in out.splitlines()]
    assert ["P", "P2,2", "=", "pade:2", "2"] in [r[:5] for r in rows]
    assert ["P", "P1,2", "2"] in [r[:3] for r in rows]           # not a pade(T, n)
    assert "pade(tau, n) of MATLAB and ControlSystems.jl" in out


def test_export_outputs_all_gives_every_variable(tmp_path, cli):
    from selector.model import load_engine
    eng = load_engine(TWO)
    # at s = 0 every approximant and every delay is 1: M(0) = B + C S, the static solution
    S = np.zeros((len(eng.links), eng.n_variables))
    for l, link in enumerate(eng.links):
        S[l, eng.variables.index(link.variable)] = 1.0
    static = np.linalg.solve(eng.B + eng.C @ S, eng.E)
    for outputs, names in (("all", list(eng.variables)), ("channels", ["y", "x"]),
                           ("x", ["x"]), ("y,x", ["y", "x"])):
        f = tmp_path / f"{outputs}.npz"
        code, _, err = cli([TWO, "--max-order", "2", "-q", "--export", str(f),
                            "--outputs", outputs])
        assert code == 0, err
        z = np.load(f)
        assert [str(n) for n in z["output_names"]] == names
        dc = z["D"] - z["C"] @ np.linalg.solve(z["A"], z["B"])
        want = static[[eng.variables.index(n) for n in names]]
        assert np.allclose(dc, want, rtol=1e-10, atol=1e-12)
    for bad, piece in (("q", "no variable 'q'"), ("all,x", "expected all, channels or")):
        code, out, err = cli([TWO, "--export", str(tmp_path / "b.npz"), "--outputs", bad])
        assert code == 2 and piece in err and out == ""
    code, _, err = cli([TWO, "--outputs", "all"])
    assert code == 2 and "--export" in err


# --- 3. figures that stay readable ------------------------------------------------------------
def _capture(monkeypatch, name):
    """Keep the figures a drawing function of selector.output.plots makes during a CLI run."""
    import selector.output.plots as plots
    kept, real = [], getattr(plots, name)

    def keep(*a, **k):
        fig = real(*a, **k)             # what each axis shows (the figure is cleared when saved)
        kept.append([dict(ylim=ax.get_ylim(), ylabel=ax.get_ylabel(), visible=ax.get_visible(),
                          lines=[np.asarray(ln.get_ydata(), float) for ln in ax.get_lines()])
                     for ax in fig.axes])
        return fig

    monkeypatch.setattr(plots, name, keep)
    return kept


def _fd(rows):
    """(f, delta) of the complex points (Im > 0) of spectrum rows, from re and im."""
    z = np.array([complex(r["re"], r["im"]) for r in rows])
    z = z[z.imag > 0]
    f = z.imag / (2 * np.pi)
    return f, -z.real / f


def test_delta_f_axis_holds_the_modes_and_clips_the_outliers():
    from selector.output.plots import _spectrum_figure
    exact = [{"re": -d * f, "im": 2 * np.pi * f, "matched": True}
             for f, d in ((8.0, 5.0), (14.0, 0.9), (45.0, 2.7))]
    physical = [dict(r, re=r["re"] * 1.01, **{"class": "physical"}) for r in exact]
    outlier = {"re": -1280.0 * 20.0, "im": 2 * np.pi * 20.0, "class": "parasitic"}
    near = {"re": -7.0 * 30.0, "im": 2 * np.pi * 30.0, "class": "parasitic"}
    fig = _spectrum_figure({"exact": exact, "approximated": [*physical, outlier, near],
                            "fmax_hz": 50.0})
    ax = fig.axes[0]
    lo, hi = ax.get_ylim()
    _, d_phys = _fd(physical)
    assert lo <= d_phys.min() and d_phys.max() <= hi and 7.0 <= hi
    assert hi < 10 * 5.0                                # 1280 would squash every mode
    texts = [t.get_text() for t in ax.texts]
    assert "δ 1280" in texts                            # drawn at the edge with its value
    assert "1 point(s) beyond the δ axis" in ax.get_title()


@pytest.mark.slow
def test_figures_of_a_run_are_readable(tmp_path, cli, monkeypatch):
    spectra = _capture(monkeypatch, "_spectrum_figure")
    steps = _capture(monkeypatch, "_step_figure")
    code, _, err = cli([TWO, "--max-order", "2", "--no-progress", "--spectrum", "--step",
                        "--plots", str(tmp_path / "p"), "--report", str(tmp_path / "r"),
                        "--json", str(tmp_path / "s.json")])
    assert code == 0, err
    assert len(spectra) == 1 and len(steps) == 1           # drawn once for both outputs
    d = json.loads((tmp_path / "s.json").read_text())
    sp = d["spectrum"]
    fmax = d["fmax_hz"]
    lo, hi = spectra[0][0]["ylim"]
    fe, de = _fd(sp["exact"])
    d_max = de[fe <= fmax].max()
    fp, dp = _fd([r for r in sp["approximated"] if r["class"] == "physical"])
    assert np.all((dp[fp <= fmax] >= lo) & (dp[fp <= fmax] <= hi))
    fa, da = _fd(sp["approximated"])
    far = (fa <= fmax) & (da > 10 * d_max)
    assert not np.any((da[far] >= lo) & (da[far] <= hi))
    # the step figure: an error panel under each channel's responses, in percent of the range
    err_axes = [a for a in steps[0] if a["visible"] and a["ylabel"] == "error (% of range)"]
    assert len(err_axes) == len(d["time_domain"]["channels"])
    ch = d["time_domain"]["channels"][0] if isinstance(d["time_domain"]["channels"], list) \
        else next(iter(d["time_domain"]["channels"].values()))
    # the selected set is drawn last (before the zero line); its error on the plotted points
    # is at most its error on the full integration grid
    selected = err_axes[0]["lines"][-2]
    assert 0 < np.nanmax(np.abs(selected)) <= 100 * ch["errors"]["selected"]["max"] * (1 + 1e-9)


# --- 2. progress that tells the time left ----------------------------------------------------
def test_progress_lines_have_totals_eta_and_the_time_limit(tmp_path, cli, monkeypatch):
    import itertools
    import re
    from selector.commands import common
    from selector.model import load_engine
    from selector.progress import Progress
    monkeypatch.setattr(common, "Progress", lambda mode: Progress(mode, interval=0, delay=0))
    code, _, err = cli([TWO, "--max-order", "2", "--algorithm", "levels", "--progress",
                        "always", "-v", "--time-limit", "30", "--plots", str(tmp_path / "p"),
                        "--report", str(tmp_path / "r"), "--spectrum"])
    assert code == 0, err
    # the level scan's levels: each line's total is the number of combinations of that cost
    from selector.approximants import candidates
    eng = load_engine(TWO)
    orders = [a.order for a in candidates(2)]          # the distinct candidates of each delay
    links = {d: sum(1 for ln in eng.links if ln.delay == d) for d in ("t1", "t2")}
    assert links == {"t1": 1, "t2": 2}
    size = {}
    for o1, o2 in itertools.product(orders, orders):   # cost = order x links
        c = o1 * links["t1"] + o2 * links["t2"]
        size[c] = size.get(c, 0) + 1
    lines = re.findall(r"^progress: search \(level (\d+)\): (\d+)/(\d+) combinations, (\d+) %"
                       r"(?:, ETA \d+ s)?, (\d+) s (?:of the 30 s time limit left|left of its "
                       r"[\d.]+ s share of the 30 s time limit)", err, re.M)
    assert lines, err
    for level, n, total, _, left in lines:
        assert int(total) == size[int(level)] and int(n) <= int(total) and int(left) <= 30
    assert "progress: figures: " in err and "progress: report: 2/2 files" in err
    timed = dict(re.findall(r"^time: (.+?): ([\d.]+) s$", err, re.M))
    assert {"search", "exact roots", "spectrum", "curves", "figures", "report"} <= set(timed)


# --- models from MATLAB and Julia (the LFT form of setDelayModel / DelayLtiSystem) ------------
def _two_delays_lft() -> dict:
    """tests/data/select_two_delays.yaml written by hand in the LFT form:
    x' = -20 x - 15 w1 - 5 w2 + 20 u,  y' = -20 y + 20 w3,
    w1 = x(t - t1), w2 = y(t - t2), w3 = x(t - t2);  outputs y (W) and x (V)."""
    return dict(A=np.diag([-20.0, -20.0]), B1=np.array([[20.0], [0.0]]),
                B2=np.array([[-15.0, -5.0, 0.0], [0.0, 0.0, 20.0]]),
                C1=np.array([[0.0, 1.0], [1.0, 0.0]]),
                C2=np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 0.0]]),
                D11=np.zeros((2, 1)), D12=np.zeros((2, 3)), D21=np.zeros((3, 1)),
                D22=np.zeros((3, 3)), tau=np.array([0.01, 0.02, 0.02]))


def _lft_gain(m: dict, s: complex, E=None) -> np.ndarray:
    """The LFT's exact transfer matrix at ``s``: P11 + P12 Δ (I - P22 Δ)^-1 P21, with
    P = [C1; C2] (sE - A)^-1 [B1 B2] + [D11 D12; D21 D22] and Δ = diag(e^{-s tau})."""
    A = m["lft_A"] if "lft_A" in m else m["A"]        # our export also holds the approximated A
    E = np.eye(len(A)) if E is None else E
    X = np.linalg.solve(s * E - A, np.hstack([m["B1"], m["B2"]]))
    k = m["B1"].shape[1]
    P = np.vstack([m["C1"], m["C2"]]) @ X + np.block([[m["D11"], m["D12"]],
                                                      [m["D21"], m["D22"]]])
    p = m["C1"].shape[0]
    P11, P12, P21, P22 = P[:p, :k], P[:p, k:], P[p:, :k], P[p:, k:]
    delta = np.diag(np.exp(-s * np.asarray(m["tau"], float).ravel()))
    return P11 + P12 @ delta @ np.linalg.solve(np.eye(len(delta)) - P22 @ delta, P21)


@pytest.mark.parametrize("suffix", [".npz", ".mat"])
def test_an_lft_model_is_an_engine_with_the_same_gains_and_selection(tmp_path, cli, suffix):
    from selector.analysis.frequency import gain
    from selector.model import load_engine
    m = _two_delays_lft()
    names = dict(delay_names=["t1", "t2", "t2"], state_names=["x", "y"], input_names=["u"],
                 output_names=["y", "x"])
    f = tmp_path / f"two{suffix}"
    if suffix == ".npz":
        np.savez(f, **m, **{k: np.array(v) for k, v in names.items()})
    else:                                          # what MATLAB's save writes: cell arrays
        from scipy.io import savemat
        cells = {k: np.array([[x] for x in v], dtype=object) for k, v in names.items()}
        savemat(f, {**m, **cells})
    lft, ref = load_engine(f), load_engine(TWO)
    assert dict(lft.delays) == dict(ref.delays)
    assert sorted(l.delay for l in lft.links) == ["t1", "t2", "t2"]
    hz = np.array([0.05, 1.0, 7.3, 18.0, 33.0, 50.0])
    for ch_lft, ch_ref, row in (("y/u", "W", 0), ("x/u", "V", 1)):
        g_lft, g_ref = gain(lft, ch_lft, hz), gain(ref, ch_ref, hz)
        closed = np.array([_lft_gain(m, 2j * np.pi * x)[row, 0] for x in hz])
        assert np.max(np.abs(g_lft - closed) / np.abs(closed)) < 1e-12
        assert np.max(np.abs(g_ref - closed) / np.abs(closed)) < 1e-12
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    for engine, out in ((str(f), a), (TWO, b)):
        code, _, err = cli([engine, "--max-order", "2", "--fmax", "50", "--no-progress",
                            "--json", str(out)])
        assert code == 0, err
    sa, sb = (json.loads(x.read_text()) for x in (a, b))
    assert {k: v["approximant"] for k, v in sa["selection"].items()} == \
        {k: v["approximant"] for k, v in sb["selection"].items()}
    assert sa["added_states"] == sb["added_states"]
    assert sa["max_error"] == pytest.approx(sb["max_error"], rel=1e-9)


def test_export_form_lft_keeps_the_exact_delays_and_reads_back(tmp_path, cli):
    from selector.model import load_engine
    out = tmp_path / "x" / "two.npz"
    code, _, err = cli([TWO, "--max-order", "2", "--no-progress", "--export", str(out),
                        "--export-form", "lft"])
    assert code == 0, err
    assert "two.npz (exported system, form ss and the exact LFT)" in err
    z = dict(np.load(out))
    assert str(z["form"]) == "lft" and str(z["approximated_form"]) == "ss"
    assert [str(x) for x in z["delay_names"]] == ["t1", "t2", "t2"]
    # the exact block is the DDAE: its transfer is the hand-written LFT's
    hand = _two_delays_lft()
    for hz in (0.5, 12.0, 50.0):
        s = 2j * np.pi * hz
        ours = _lft_gain(z, s, E=z["lft_E"])
        assert np.allclose(ours, _lft_gain(hand, s), rtol=1e-12, atol=0)
    # the approximated system beside it is what --export writes without the LFT
    plain = tmp_path / "plain.npz"
    cli([TWO, "--max-order", "2", "-q", "--export", str(plain)])
    p = np.load(plain)
    for key in ("A", "B", "C", "D"):
        assert np.array_equal(z[key], p[key])
    # the file is an engine file again: the same selection
    code, out_lft, _ = cli([str(out), "--max-order", "2", "--no-progress", "-q"])
    code2, out_ref, _ = cli([TWO, "--max-order", "2", "--no-progress", "-q"])
    assert code == code2 == 0 and out_lft == out_ref
    assert load_engine(out).name == load_engine(TWO).name


def test_lft_defects_name_the_field(tmp_path, cli):
    m = _two_delays_lft()
    for change, field in ((dict(tau=np.array([0.01, -0.02, 0.02])), "field 'tau'"),
                          (dict(B2=np.zeros((2, 2))), "field 'B2'"),
                          (dict(C1=np.zeros((2, 3))), "field 'C1'")):
        f = tmp_path / "bad.npz"
        np.savez(f, **{**m, **change})
        code, out, err = cli(["show", str(f)])
        assert code == 2 and err.count("\n") == 1 and field in err, err
    code, _, err = cli([TWO, "--export-form", "lft"])
    assert code == 2 and "--export" in err


def test_qualifying_options_without_their_option_are_refused(cli):
    for extra, piece in ((["--plot-format", "svg"], "--plot-format applies to --plots"),
                         (["--band", "2"], "--band widens the band of --spectrum"),
                         (["--modes-max-decrement", "2"], "qualifies --modes-tol")):
        code, out, err = cli([TWO, *extra])
        assert code == 2 and out == "" and piece in err and err.count("\n") == 1
    code, _, err = cli([TWO, "--max-order", "2", "--band", "2", "--spectrum", "-q"])
    assert code == 0, err


def test_accuracy_marks_say_each_delays_approximant(tmp_path, monkeypatch):
    import matplotlib.colors as mcolors
    from selector.approximants import approximant
    from selector.output import plots
    kept = {}
    real = plots._save

    def keep(fig, path, formats):
        kept["lines"] = [(ln.get_label(), mcolors.to_hex(ln.get_color()))
                         for ln in fig.axes[0].get_lines()]
        return real(fig, path, formats)

    monkeypatch.setattr(plots, "_save", keep)
    plots.plot_accuracy([approximant("P1,1"), approximant("P2,2")], None, tmp_path / "a.png",
                        taus={"ta": 0.002, "tb": 0.011}, fmax=50.0,
                        chosen={"ta": "P1,1", "tb": "none"})
    colour = dict(kept["lines"])
    x_a = 2 * np.pi * 50 * 0.002
    assert colour[f"(ωτ)max ta = {x_a:.3g} (P1,1)"] == colour["P1,1"]
    assert f"(ωτ)max tb = {2 * np.pi * 50 * 0.011:.3g} (none)" in colour
