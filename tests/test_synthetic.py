"""The synthetic engine family of ``tests/synthetic.py`` (and ``scripts/synthetic_engine.py``).

Independent references: the static gain ``[(B + C S)^-1 E]_{o,k}`` from the matrices by hand;
element sub-relations read off the generated equations (a pure delay; a delay with two mixing
lags whose time constants are read from the file's parameters); stability from
:func:`selector.analysis.roots.exact_roots` (collocation + Newton + count, not the acceptance test's
box count alone); nesting as sets of names and, for a later delay of a device, the exact
identity ``M_k(s) = M_{k+1}(s)`` with the new delay set to 0; link and variable counts from the
unit sequence by the rules of the module docstring; the notch depth of ``|1 + a e^{-j w tau}|``
in closed form.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings, strategies as st

import synthetic
from selector.errors import InputError
from selector.linalg import characteristic_matrix
from selector.analysis.frequency import gain, gains, response
from selector.model import Engine, load_engine, parse_engine
from selector.analysis.roots import exact_roots
from synthetic import (K_MAX, K_MIN, condensed, draws, is_accepted, notch_depth,
                       synthetic_engine, synthetic_yaml, units)

FMAX = 50.0
JUNCTIONS = {"pump_o_flow", "kick_flow", "turbine_torque", "turbine_exit_temperature",
             "manifold_pressure", "pump_f_flow"}
RANGES = {("P", "conversion"): (0.006, 0.014), ("K", "conversion"): (0.0008, 0.004),
          ("D", "transport"): (0.010, 0.035), ("P", "residence"): (0.85 * 0.004, 1.2 * 0.008),
          ("K", "residence"): (0.85 * 0.0013, 1.2 * 0.0026)}


def _S(engine: Engine) -> np.ndarray:
    S = np.zeros((engine.n_links, engine.n_variables))
    for l, link in enumerate(engine.links):
        S[l, engine.variables.index(link.variable)] = 1.0
    return S


def _expected_counts(k: int) -> tuple[int, int]:
    """(links, variables) by the rules: P conversion 1 link, P residence 2 (fuel flow and RT),
    K conversion / K residence / D transport 1 each; skeleton 16 variables, P and K 6, D 2."""
    seq = units(k)
    links = sum(2 if (u.device[0], u.role) == ("P", "residence") else 1 for u in seq)
    devices = [name for u in seq for name in u.creates]
    variables = 16 + sum({"P": 6, "K": 6, "D": 2}[d[0]] for d in devices)
    return links, variables


# --- structure, over the whole range (no acceptance test: fast) -------------------------------
@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(k=st.integers(K_MIN, K_MAX), seed=st.integers(0, 2**32 - 1))
def test_structure_properties(k, seed):
    e = synthetic_engine(k, seed, check=False)
    assert len(e.delays) == k
    assert {l.delay for l in e.links} == set(e.delays)                 # every delay is used
    assert (e.n_links, e.n_variables) == _expected_counts(k)
    for u in units(k):                                                  # delays in their ranges
        lo, hi = RANGES[u.device[0], u.role]
        assert lo <= e.delays[u.delay] <= hi
    assert sorted(d for p in e.gas_paths.values() for d in p) == sorted(e.delays)
    assert {"W_D1", "W_DG1"} <= set(e.channels) and len(e.channels) == (2 if k < 6 else 3)
    W = gains(e, np.array([0.0, 1.0, 17.0, FMAX]))
    assert all(np.all(np.isfinite(w)) and np.all(np.abs(w) > 0) for w in W.values())


def test_deterministic():
    assert synthetic_yaml(9, 4, check=False) == synthetic_yaml(9, 4, check=False)
    assert synthetic_yaml(9, 4, check=False) != synthetic_yaml(9, 5, check=False)
    assert synthetic_yaml(5, 0) == synthetic_yaml(5, 0)


def test_invalid_arguments():
    for k in (1, 41, 2.5):
        with pytest.raises(InputError):
            synthetic_yaml(k, check=False)
    with pytest.raises(InputError):
        synthetic_yaml(3, -1, check=False)
    with pytest.raises(InputError):
        synthetic_yaml(3, fmax=0.0, check=False)


# --- nesting ---------------------------------------------------------------------------------
def _assert_nested(a: Engine, b: Engine):
    assert set(a.variables) <= set(b.variables) and set(a.equations) <= set(b.equations)
    assert set(a.links) <= set(b.links) and set(a.channels) <= set(b.channels)
    assert len(b.delays) == len(a.delays) + 1
    assert all(b.delays[d] == v for d, v in a.delays.items())
    new = (set(b.delays) - set(a.delays)).pop()
    if a.variables == b.variables:
        # a later delay of a device already present: engine k = engine k+1 with it set to 0
        s = np.array([0.0, 3j, 40j - 5, 300j + 20])
        tau = np.where([l.delay == new for l in b.links], 0.0, b.link_tau)   # (not an engine's)
        assert np.allclose(a.characteristic_matrix(s),
                           characteristic_matrix(s, b.D, b.B, b.C, b.S,
                                                 np.exp(-s[:, None] * tau)), rtol=0, atol=1e-12)
    else:
        # a new device: the old equations away from the junctions keep their coefficients
        ia = [b.variables.index(v) for v in a.variables]
        for i, eq in enumerate(a.equations):
            if eq in JUNCTIONS:
                continue
            j = b.equations.index(eq)
            for X, Y in ((a.B, b.B), (a.D, b.D)):
                assert np.array_equal(X[i], Y[j, ia])
                assert not np.delete(Y[j], ia).any()
            for l, link in enumerate(a.links):
                assert a.C[i, l] == b.C[j, b.links.index(link)]


@pytest.mark.parametrize("seed", [0, 7])
def test_nested_unchecked(seed):
    prev = synthetic_engine(K_MIN, seed, check=False)
    for k in range(K_MIN + 1, 25):
        cur = synthetic_engine(k, seed, check=False)
        _assert_nested(prev, cur)
        prev = cur


def test_nested_checked():
    prev = synthetic_engine(K_MIN, 0)
    for k in range(K_MIN + 1, 10):
        cur = synthetic_engine(k, 0)
        _assert_nested(prev, cur)
        prev = cur


# --- the acceptance chain: re-draw and skip, with a stand-in acceptance test ------------------
def test_redraw_keeps_prefix(monkeypatch):
    """Reject the first draw of tauK1: the chain re-draws that unit only."""
    first = synthetic_engine(4, 3, check=False).delays["tauK1"]
    monkeypatch.setattr(synthetic, "_CHAINS", {})
    monkeypatch.setattr(synthetic, "is_accepted",
                        lambda e, fmax: e.delays.get("tauK1", -1.0) != first)
    d = draws(6, 3)
    assert [x.attempt for x in d] == [0, 0, 0, 1, 0, 0]
    e5, e6 = synthetic_engine(5, 3), synthetic_engine(6, 3)
    assert e5.delays["tauK1"] != first
    assert synthetic_engine(3, 3).delays == synthetic_engine(3, 3, check=False).delays
    _assert_nested(e5, e6)


def test_unacceptable_unit_is_skipped(monkeypatch):
    """Reject every engine with tauK1r: that unit is skipped, the next one takes its place."""
    monkeypatch.setattr(synthetic, "_CHAINS", {})
    monkeypatch.setattr(synthetic, "is_accepted", lambda e, fmax: "tauK1r" not in e.delays)
    d = draws(7, 1)
    assert [x.unit.delay for x in d] == ["tauP1", "tauP1r", "tauD1", "tauK1", "tauK2",
                                         "tauK2r", "tauD2"]
    e = synthetic_engine(7, 1)
    assert "tauK1r" not in e.delays and "W_DG2" in e.channels
    i = e.equations.index("K1_exit_temperature")
    assert e.B[i, e.variables.index("RTK1a")] != 0                     # undelayed RTe = RT


# --- gains -----------------------------------------------------------------------------------
@pytest.mark.parametrize("k, seed", [(2, 0), (13, 3), (40, 11)])
def test_static_gain_by_hand(k, seed):
    e = synthetic_engine(k, seed, check=False)
    X0 = np.linalg.solve(e.B + e.C @ _S(e), e.E)
    for ch in e.channels.values():
        expected = X0[e.variables.index(ch.output), e.inputs.index(ch.input)]
        assert gain(e, ch, np.array([0.0]))[0] == pytest.approx(expected, rel=1e-9, abs=1e-14)


def test_element_sub_relations():
    text = synthetic_yaml(12, 2, check=False)
    e = parse_engine(text)
    p = yaml.safe_load(text)["parameters"]
    f = np.array([0.3, 5.0, 31.0, 50.0])
    jw = 2j * np.pi * f
    X = response(e, f)
    x = lambda name: X[:, e.variables.index(name), :]
    assert x("RTK2e") == pytest.approx(np.exp(-jw * e.delays["tauK2r"])[:, None] * x("RTK2a"),
                                       rel=1e-9)
    lagged = np.exp(-jw * e.delays["tauD2"]) / ((1 + jw * p["Tm1_D2"]) * (1 + jw * p["Tm2_D2"]))
    assert x("RTD2e") == pytest.approx(lagged[:, None] * x("RTT"), rel=1e-9)
    # K3 is fed by duct D2 (the second chamber of that duct), K1 by D1
    assert "RTD2e" in yaml.safe_load(text)["equations"]["K3_gas_injector"]
    assert "RTD1e" in yaml.safe_load(text)["equations"]["K1_gas_injector"]


def test_delays_matter():
    """Dropping every delay costs tens of percent; a chamber residence delay alone is cheap; a
    preburner conversion delay needs more than first order (grid maxima: lower bounds)."""
    e = synthetic_engine(13, 0)
    f = np.linspace(0.1, FMAX, 400)
    W = gains(e, f)
    err = lambda sel: max(np.max(np.abs(np.abs(w) - np.abs(W[c])) / np.abs(W[c]))
                          for c, w in gains(e, f, sel).items())
    assert err({d: "none" for d in e.delays}) > 0.3
    assert err({"tauK1r": "none"}) < 0.03
    assert err({"tauP1": "P1,1"}) > 0.1


def test_notch_depth_closed_form():
    """|1 + a e^{-j w tau}| dips to 1 - a between maxima 1 + a (at w tau = pi)."""
    a, tau = 0.9, 0.01
    w = 1 + a * np.exp(-2j * np.pi * np.linspace(0, 100, 2001) * tau)     # w tau = pi at 50 Hz
    assert notch_depth(w) == pytest.approx((1 - a) / (1 + a), rel=1e-9)
    assert notch_depth(np.exp(-np.linspace(0, 3, 50))) == 1.0


# --- stability and the acceptance test -------------------------------------------------------
@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(k=st.integers(K_MIN, 8), seed=st.integers(0, 40))
def test_checked_engines_are_stable(k, seed):
    e = synthetic_engine(k, seed)
    rs = exact_roots(e, FMAX)
    assert rs.stable and rs.stability_certified and rs.count_matches
    assert np.all(rs.roots.real < -0.1 * FMAX)


def test_condensed_has_the_same_roots_and_gains():
    e = synthetic_engine(13, 5, check=False)
    r = condensed(e)
    assert r.n_variables < 0.7 * e.n_variables and r.links == e.links
    s = np.array([0.0, 2j, 100j - 30, 500j + 7, -200.0])
    sign_e, log_e = np.linalg.slogdet(e.characteristic_matrix(s))
    sign_r, log_r = np.linalg.slogdet(r.characteristic_matrix(s))
    ratio = sign_e / sign_r * np.exp(log_e - log_r)        # det B_aa: the same at every s
    assert np.allclose(ratio, ratio[0], rtol=1e-9)
    f = np.array([0.5, 12.0, 44.0])
    for name, w in gains(e, f).items():
        assert gains(r, f)[name] == pytest.approx(w, rel=1e-9)


def test_acceptance_rejects_an_unstable_engine():
    """engines/multi_chamber.yaml with small preburner injector drops has a 38 Hz root with
    Re s > 0 (tests/test_multi_chamber.py finds it by Newton)."""
    from pathlib import Path

    text = (Path(__file__).resolve().parent.parent / "engines" / "multi_chamber.yaml").read_text()
    unstable = parse_engine(text.replace("  ppob: 54.0", "  ppob: 46.0")
                                .replace("  pkfb: 54.0", "  pkfb: 51.0"))
    assert not is_accepted(unstable, FMAX)
    assert is_accepted(parse_engine(text), FMAX)


# --- command line ----------------------------------------------------------------------------
def _script():
    path = Path(__file__).resolve().parents[1] / "scripts" / "synthetic_engine.py"
    spec = importlib.util.spec_from_file_location("synthetic_engine", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_cli_prints_the_engine_file(capsys, tmp_path):
    script = _script()
    assert script.main(["5", "--seed", "3", "--no-check"]) == 0
    out = capsys.readouterr().out
    assert out == synthetic_yaml(5, 3, check=False)
    path = tmp_path / "s.yaml"
    path.write_text(out)
    assert load_engine(path).delays == synthetic_engine(5, 3, check=False).delays
    assert script.main(["1", "--no-check"]) == 2
    assert "k must be an integer" in capsys.readouterr().err
