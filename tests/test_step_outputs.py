"""Step responses of a selection as the user sees them (issue 16): ``select --step`` text, the
JSON ``time_domain`` block, ``step.png``, the report section and ``selector.step_responses``.

Oracles, all written here: the echo series of the chugging loop ``W(s)/s = sum_k (-a)^(k-1)
e^(-s k tau) / (s (theta s + 1)^k)``, i.e. ``phi(t) = sum_k (-a)^(k-1) P(k, (t - k tau)/theta)``
with ``P`` the regularized lower incomplete gamma function (the Erlang distribution); the
numerical inverse Laplace transform (de Hoog, mpmath) of ``W(s)/s`` with ``M(s)`` built here from
the engine matrices, on every bundled engine; python-control's ``step_response`` on the system
file ``--export`` writes, made explicit here by an SVD reduction of the descriptor; the
definition of the time-domain error recomputed from the JSON arrays.
"""

from __future__ import annotations

import contextlib
import doctest
import io
import json
import re
from dataclasses import replace
from pathlib import Path

import control
import matplotlib.image as mpimg
import mpmath
import numpy as np
import pytest
from scipy.special import gammainc

import selector
from selector.analysis.timedomain import TimeDomain
from selector.cli import main
from selector.errors import InputError
from selector.model import load_engine
from selector.output import plots, step_text
from selector.selection import select
from selector.analysis import exhibits as exhibits_module
from selector.analysis.exhibits import STEP_LABELS, exhibits, step_responses
from selector.spec import ScoringSpec

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(__file__).parent / "data"
ENGINES = sorted((ROOT / "engines").glob("*.yaml"))
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
THETA, A, TAU = 0.002, 0.8, 0.003            # tests/data/chugging.yaml


def echo_series(t, theta, a, tau):
    """``phi(t)`` of ``theta phi' + phi = mu(t - tau), mu = -a phi + v`` after a unit step of
    ``v``: the k-th echo is ``(-a)^(k-1)`` times the Erlang-k distribution function of
    ``(t - k tau)/theta`` (inverse of ``1/(s (theta s + 1)^k)``)."""
    t = np.asarray(t, dtype=float)
    out = np.zeros_like(t)
    for k in range(1, int(t.max() / tau) + 2):
        arg = np.maximum(t - k * tau, 0.0) / theta
        out += (-a) ** (k - 1) * gammainc(k, arg) * (t > k * tau)
    return out


def explicit(E, A, B, C, D):
    """``E x' = A x + B u`` (index one) as ``x1' = Ar x1 + Br u, y = Cr x1 + Dr u``: SVD of E,
    the algebraic coordinates eliminated."""
    U, s, Vt = np.linalg.svd(E)
    r = int(np.sum(s > s[0] * 1e-12)) if s.size else 0
    At, Bt, V = U.T @ A @ Vt.T, U.T @ B, Vt.T
    A11, A12, A21, A22 = At[:r, :r], At[:r, r:], At[r:, :r], At[r:, r:]
    B1, B2 = Bt[:r], Bt[r:]
    K, L = np.linalg.solve(A22, A21), np.linalg.solve(A22, B2)     # z2 = -K z1 - L u
    Sinv = np.diag(1.0 / s[:r])
    Ar, Br = Sinv @ (A11 - A12 @ K), Sinv @ (B1 - A12 @ L)
    Cr, Dr = C @ (V[:, :r] - V[:, r:] @ K), D - C @ V[:, r:] @ L
    return Ar, Br, Cr, Dr


def run_cli(argv, capsys):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.fixture(scope="module")
def chugging():
    eng = load_engine(DATA / "chugging.yaml")
    return eng, select(eng, ScoringSpec.for_engine(eng, fmax=100.0))


@pytest.fixture(scope="module")
def staged():
    eng = load_engine(ROOT / "engines/staged_combustion.yaml")
    sel = select(eng, ScoringSpec.for_engine(eng))
    return eng, sel, step_responses(eng, sel)


@pytest.fixture(scope="module")
def unstable(chugging):
    # a = 3 > 1 with tau = 3 ms > theta arccos(-1/3)/sqrt(8): the chamber chugs (DOMAIN.md §4)
    eng = chugging[0]
    B = eng.B.copy()
    B[1, 0] = 3.0
    eng = replace(eng, B=B, name="chugging-a3")
    return eng, step_responses(eng, {"tau": "P2,2"}, t_end=0.2)


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    """``select --step`` on the chugging chamber with every output, run once."""
    d = tmp_path_factory.mktemp("cli")
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main([str(DATA / "chugging.yaml"), "--no-progress", "--step", "--json",
                   str(d / "s.json"), "--plots", str(d / "plots"), "--report", str(d / "report"),
                   "--export", str(d / "sys.npz")])
    return rc, buf.getvalue(), d, json.loads((d / "s.json").read_text())


# --- the exact response against independent references ------------------------------------------
def test_exact_equals_the_echo_series(chugging):
    eng, sel = chugging
    td = step_responses(eng, sel, n_points=None)
    ch = td.channels["W"]
    ref = echo_series(ch.t, THETA, A, TAU)
    err = np.abs(ch.exact - ref).max() / np.ptp(ref)
    assert err <= 1e-4 and err <= 3 * td.accuracy.estimate["W"]   # the stated accuracy holds
    # mu = -a phi + v: the second channel is tied to the first by the algebraic row
    assert np.abs(td.channels["W_mu"].exact[1:] - (1 - A * ref[1:])).max() <= 1e-4 * A * np.ptp(ref)


# mpmath's inverse Laplace transform: 5 s (gas generator) to 15 s per engine, in `make test-all`
# and CI (the echo series checks the exact response in `make test`)
@pytest.mark.slow
@pytest.mark.parametrize("path", ENGINES, ids=lambda p: p.stem)
def test_exact_agrees_with_inverse_laplace_on_every_engine(path):
    eng = load_engine(path)
    selection = {d: "P2,2" for d in eng.delays if eng.links_of(d)}
    td = step_responses(eng, selection)          # the default end time and accuracy target
    D, B, C, S, E, tau = eng.D, eng.B, eng.C, eng.S, eng.E, eng.link_tau
    for c, (name, st) in enumerate(td.channels.items()):
        o = eng.variables.index(st.output)
        k = eng.inputs.index(st.input)

        def F(s):                                # W(s)/s, M(s) = sD + B + C e^{-s tau} S
            s = complex(s)
            M = s * D + B + (C * np.exp(-s * tau)) @ S
            return mpmath.mpc(np.linalg.solve(M, E[:, k])[o] / s)

        rng = np.ptp(st.exact)
        n = st.t.size
        for j, i in enumerate((n // 10, n // 3, (4 * n) // 5)):
            # de Hoog with 2*100+1 terms at a fixed tolerance (the default degree, tied to the
            # working precision, does not converge late in these kinked responses): the
            # reference's own error is checked against 130 terms once per engine
            ref = float(mpmath.invertlaplace(F, st.t[i], method="dehoog", degree=100,
                                             tol=1e-12))
            if j == 2 and c == 0:
                ref2 = float(mpmath.invertlaplace(F, st.t[i], method="dehoog", degree=130,
                                                  tol=1e-12))
                assert abs(ref - ref2) <= 1e-8 * rng
            # the stated accuracy of the exact response (step halving), within a factor 2
            assert abs(st.exact[i] - ref) <= 2 * st.accuracy * rng + 1e-8 * rng, \
                (eng.name, name, st.t[i], abs(st.exact[i] - ref) / rng, st.accuracy)


# --- the approximated responses against python-control on the exported system ------------------
def test_selected_response_equals_control_on_the_exported_system(cli_run):
    rc, _, d, js = cli_run
    assert rc == 0
    z = np.load(d / "sys.npz")
    if "E" in z.files:                           # descriptor: made explicit here
        Ar, Br, Cr, Dr = explicit(*(z[k] for k in ("E", "A", "B", "C", "D")))
    else:
        Ar, Br, Cr, Dr = (z[k] for k in ("A", "B", "C", "D"))
    ss = control.ss(Ar, Br, Cr, Dr)
    outputs = [str(x) for x in z["output_names"]]
    inputs = [str(x) for x in z["input_names"]]
    for name, ch in js["time_domain"]["channels"].items():
        t = np.array(ch["t"])
        assert np.allclose(np.diff(t), t[1] - t[0], rtol=1e-9)
        r = control.step_response(ss, timepts=t, input_indices=inputs.index(ch["input"]),
                                  squeeze=False)
        y = np.asarray(r.outputs)[outputs.index(ch["output"]), 0]
        got = np.array(ch["selected"])
        assert np.abs(got - y).max() <= 1e-9 * np.ptp(y), name


def test_comparison_responses_equal_control(staged):
    eng, sel, td = staged
    kinds = {exhibits_module.curve_kind(c.label): dict(c.selection) for c in sel.comparisons}
    assert set(kinds) == {"all none", "all P1,1", "all T0,1", "preliminary"}
    from selector.analysis.system import assemble
    for label in ("all P1,1", "all T0,1", "preliminary", "selected"):
        sys = assemble(eng, sel.selection_map if label == "selected" else kinds[label])
        ss = control.ss(*explicit(sys.E, sys.A, sys.B, sys.C, sys.D))
        for name, st in td.channels.items():
            t = st.t
            k = list(sys.input_names).index(st.input)
            r = control.step_response(ss, timepts=t, input_indices=k, squeeze=False)
            y = np.asarray(r.outputs)[list(sys.output_names).index(st.output), 0]
            assert np.abs(st.approximations[label] - y).max() <= 1e-8 * np.ptp(y), (label, name)


# --- text, JSON, figure, report ------------------------------------------------------------------
def test_json_block_and_error_definition(cli_run):
    _, _, _, js = cli_run
    block = js["time_domain"]
    assert block["end_time_s"] == pytest.approx(0.05)     # no in-band root: 5/fmax = 0.05 s
    # 5/|Re s| = 5/200.2 of the nearest root is below max(5 tau, 5/fmax) = 0.05 s: clamped
    assert "clamped to [0.05, " in block["end_time_basis"]
    assert block["accuracy"]["converged"] is True
    for name, ch in block["channels"].items():
        t, exact = np.array(ch["t"]), np.array(ch["exact"])
        assert set(ch["comparisons"]) == {"all none", "all P1,1", "all T0,1", "preliminary"}
        # h = 5e-5 s on [0, 0.05]: the arrays are the whole grid, the definition recomputed
        assert t.size == 1001
        for label, y in [("selected", ch["selected"]), *ch["comparisons"].items()]:
            d = np.abs(np.array(y) - exact)
            e = ch["errors"][label]
            assert e["max"] == pytest.approx(d.max() / np.ptp(exact), rel=1e-12)
            assert e["at_s"] == t[int(np.argmax(d))]
        assert 0 < ch["accuracy"] <= 1e-4
        assert ch["diverged"] is False


def test_text_summary(cli_run):
    rc, out, _, js = cli_run
    text = out[out.index("step responses of"):]
    block = js["time_domain"]
    words = " ".join(text.split())                 # the sentences are wrapped
    assert "[0, 0.05] s" in words and "method of steps" in words and "step halving" in words
    assert "The exact model is STABLE (certified: " in words
    header = next(ln for ln in text.splitlines() if "W_mu" in ln)
    assert header.split() == ["set", *block["channels"]]   # one column per channel
    rows = {"selected": "selected", "preliminary": "preliminary choice",
            "all none": "delays dropped (all none)", "all P1,1": "all P1,1",
            "all T0,1": "all T0,1"}
    lines = text.splitlines()
    for label, shown in rows.items():
        line = next(ln for ln in lines if ln.strip().startswith(shown + "  "))
        cells = [f"{100 * ch['errors'][label]['max']:.3g} % at "
                 f"{ch['errors'][label]['at_s']:.4g} s" for ch in block["channels"].values()]
        assert re.sub(r"\s{2,}", "|", line.strip()).split("|") == [shown, *cells]
    assert "exact: estimated error" in text


def test_figure_and_report_files(cli_run):
    _, _, d, _ = cli_run
    for png in (d / "plots" / "step.png", d / "report" / "step.png"):
        assert png.read_bytes()[:8] == PNG_SIGNATURE
        img = mpimg.imread(png)
        assert img.shape[0] > 300 and np.ptp(img[..., :3]) > 0.5
    md = (d / "report" / "report.md").read_text(encoding="utf-8")
    assert "## Step responses" in md and "](step.png)" in md
    assert "- [Step responses](#step-responses)" in md
    page = (d / "report" / "report.html").read_text(encoding="utf-8")
    assert 'id="step-responses"' in page and page.count("data:image/png;base64,") >= 5


def test_figure_draws_the_arrays_one_axis_per_channel(staged):
    eng, sel, td = staged
    ex = exhibits(eng, sel, with_spectrum=False, step=td)
    fig = plots._step_figure(td, labels=plots.step_labels(ex))
    shown = [ax for ax in fig.axes if ax.get_visible()]
    axes = [ax for ax in shown if ax.get_title()]         # under each, its error panel
    assert len(shown) == 2 * len(axes)
    assert [ax.get_title().split(" =")[0] for ax in axes] == list(td.channels)
    for ax, st in zip(axes, td.channels.values()):
        lines = {ln.get_label(): ln for ln in ax.get_lines()}
        np.testing.assert_array_equal(lines["exact (delays kept)"].get_ydata(), st.exact)
        sel_line = next(ln for lab, ln in lines.items() if lab.startswith("selected: "))
        np.testing.assert_array_equal(sel_line.get_ydata(), st.approximations["selected"])
        assert len(lines) == 1 + len(st.approximations)      # exact, 4 comparisons, selected
        lo, hi = ax.get_ylim()
        assert lo < st.exact.min() and hi > st.exact.max()
        assert ax.get_xlim() == (0.0, st.t[-1])       # the grid's end: T rounded up to a step
        assert 0 <= st.t[-1] - td.end_time.t_end < td.accuracy.h
    fig.clear()


def test_unstable_model_said_plainly(unstable, tmp_path):
    eng, td = unstable
    assert td.diverged and td.diverged_at < 0.2
    st = td.channels["W"]
    # the run stops a few (first-run) steps after the crossing, far before T
    assert td.diverged_at <= st.t[-1] < 1.1 * td.diverged_at
    # it did leave: the echo series there is far beyond the static gain 1/(1 + a) = 0.25
    assert abs(echo_series([td.diverged_at], THETA, 3.0, TAU)[0]) > 10 * 0.25
    ref = echo_series(st.t, THETA, 3.0, TAU)
    assert np.abs(st.exact - ref).max() <= 1e-3 * np.ptp(ref)
    text = " ".join(step_text.format_step_responses(td).split())
    assert f"leaves the plot range at t = {td.diverged_at:.4g} s" in text
    assert "UNSTABLE" in text
    block = json.loads(json.dumps(td.to_dict()))
    assert block["diverged"] is True and block["diverged_at_s"] == pytest.approx(td.diverged_at)
    fig = plots._step_figure(td)
    texts = [t.get_text() for ax in fig.axes for t in ax.texts]
    assert any(f"t = {td.diverged_at:.4g} s" in t for t in texts)
    fig.clear()
    assert plots.plot_step(td, tmp_path / "step.png")[0].read_bytes()[:8] == PNG_SIGNATURE


# --- the Python API and the command line's checks ------------------------------------------------
def test_api_export_and_inputs(chugging):
    eng, sel = chugging
    td = selector.step_responses(eng, sel)
    assert isinstance(td, TimeDomain) and selector.step_responses is step_responses
    assert list(td.channels["W"].approximations) == list(STEP_LABELS)
    # a selection map: the three fixed comparison sets, no preliminary choice
    td2 = selector.step_responses(eng, {"tau": "P2,2"}, t_end=0.02)
    assert set(td2.channels["W"].approximations) == {"all none", "all P1,1", "all T0,1",
                                                      "selected"}
    assert td2.end_time.basis == "given" and td2.channels["W"].t[-1] == pytest.approx(0.02)
    with pytest.raises(InputError):
        selector.step_responses(eng, ["tau"])
    # a set the engine cannot take is named, the others are drawn
    td3 = selector.step_responses(eng, {"tau": "P2,2"}, t_end=0.01,
                                  comparisons={"odd": {"nope": "P1,1"}})
    assert set(td3.channels["W"].approximations) == {"selected"}
    assert any("'odd' not simulated" in n for n in td3.notes)


def test_t_end_flag(tmp_path, capsys):
    eng = DATA / "chugging.yaml"
    rc, _, _ = run_cli([eng, "--no-progress", "--step", "--t-end", "0.02", "--json",
                        tmp_path / "s.json"], capsys)
    block = json.loads((tmp_path / "s.json").read_text())["time_domain"]
    assert rc == 0 and block["end_time_s"] == 0.02 and block["end_time_basis"] == "given"
    assert block["channels"]["W"]["t"][-1] == pytest.approx(0.02)
    for argv, flag in (([eng, "--t-end", "0.02"], "--t-end"),
                       ([eng, "--step", "--t-end", "0"], "--t-end"),
                       ([eng, "--step", "--t-end", "nan"], "--t-end"),
                       ([eng, "--step", "--check", tmp_path / "x.lock.json"], "--step"),
                       ([eng, eng, "--t-end", "0.02"], "--t-end")):   # a batch without --step
        rc, out, err = run_cli(argv, capsys)
        assert rc == 2 and flag in err and "Traceback" not in err and out == ""


def test_doctests_of_the_step_outputs():
    from selector.output import document
    for mod in (exhibits_module, step_text, document):
        res = doctest.testmod(mod, optionflags=doctest.ELLIPSIS)
        assert res.failed == 0 and res.attempted > 0, mod.__name__


def test_time_domain_block_matches_the_schema(cli_run):
    jsonschema = pytest.importorskip("jsonschema", reason="the test extra installs jsonschema")
    schema = json.loads((ROOT / "docs" / "selection.schema.json").read_text())
    _, _, _, js = cli_run
    errors = [f"{'/'.join(map(str, e.absolute_path))}: {e.message[:200]}"
              for e in jsonschema.Draft202012Validator(schema).iter_errors(js)]
    assert errors == []
    bad = json.loads(json.dumps(js))
    bad["time_domain"]["channels"]["W"]["errors"]["selected"]["where"] = 1.0
    assert list(jsonschema.Draft202012Validator(schema).iter_errors(bad))
