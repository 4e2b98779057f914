"""Exact and approximated gains against closed forms and python-control's Padé (peer)."""

from pathlib import Path

import control
import numpy as np
import pytest

from selector.errors import InputError, NumericalError
from selector.analysis.frequency import (gain, gains, gains_dropped, link_factors, resolve_links,
                                response, solve)
from selector.model import Link, load_engine

DATA = Path(__file__).parent / "data"
THETA, A, TAU = 0.002, 0.8, 0.003          # tests/data/chugging.yaml
F = np.linspace(0.0, 400.0, 801)


@pytest.fixture(scope="module")
def chug():
    return load_engine(DATA / "chugging.yaml")


def chugging_w(s, delay):
    """DOMAIN.md §4: theta phi' + phi = mu(t - tau), mu = -a phi + v  ->  W = phi/v."""
    return delay / (THETA * s + 1 + A * delay)


def test_exact_gain_of_chugging_model_closed_form(chug):
    s = 2j * np.pi * F
    w = gain(chug, "W", F)
    np.testing.assert_allclose(w, chugging_w(s, np.exp(-s * TAU)), rtol=1e-13, atol=0)
    # the second channel, mu / v = 1 - a W, from the same solve
    np.testing.assert_allclose(gains(chug, F)["W_mu"], 1 - A * w, rtol=1e-12, atol=1e-15)
    assert gain(chug, "W", 0.0).shape == () and gain(chug, "W", F.reshape(3, -1)).shape == (3, 267)
    assert gain(chug, "W", 0.0) == pytest.approx(1 / (1 + A))


def test_dropped_and_none_gains(chug):
    s = 2j * np.pi * F
    expected = chugging_w(s, 1.0)
    np.testing.assert_allclose(gains_dropped(chug, F)["W"], expected, rtol=1e-13)
    np.testing.assert_allclose(gain(chug, "W", F, {"tau": "none"}), expected, rtol=1e-13)


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_pade_substitution_against_python_control(chug, n):
    num, den = control.pade(TAU, n)                  # peer library, descending powers of s
    s = 2j * np.pi * F
    pade = np.polyval(num, s) / np.polyval(den, s)
    w = gain(chug, "W", F, {"tau": f"P{n},{n}"})
    np.testing.assert_allclose(w, chugging_w(s, pade), rtol=1e-10)


def test_first_order_lag_closed_form(chug):
    s = 2j * np.pi * F
    lag = 1 / (1 + s * TAU)                          # T0,1 = 1/(1 + z), paper eq. 13
    np.testing.assert_allclose(gain(chug, "W", F, {"tau": "T0,1"}), chugging_w(s, lag),
                               rtol=1e-12)


def test_resolve_links_and_overrides():
    eng = load_engine(DATA / "coupled_derivative.yaml")
    assert resolve_links(eng, None) == (None, None)
    got = resolve_links(eng, {"tau": "P2,2", Link("G", "taur"): "T0,1"})
    assert [a.name for a in got] == ["P2,2", "T0,1"]
    got = resolve_links(eng, {"taur": "P1,1", ("G", "taur"): "none"})   # link wins over delay
    assert got[0] is None and got[1].order == 0
    s = 2j * np.pi * np.array([1.0, 50.0])
    fac = link_factors(eng, s, {"taur": "P1,1"})
    z = s * 0.002
    np.testing.assert_allclose(fac[1], (1 - z / 2) / (1 + z / 2), rtol=1e-14)
    np.testing.assert_allclose(fac[0], np.exp(-s * 0.005), rtol=1e-14)
    # the per-link label delay[variable] names the link, as the selection's labels do
    assert resolve_links(eng, {"taur[G]": "T0,1", "taur": "P1,1"}) == \
        resolve_links(eng, {Link("G", "taur"): "T0,1", "taur": "P1,1"})
    with pytest.raises(InputError, match="no delay 'taur\\[X\\]'"):
        resolve_links(eng, {"taur[X]": "P1,1"})
    with pytest.raises(InputError, match="no delay 'tau9'"):
        resolve_links(eng, {"tau9": "P1,1"})
    with pytest.raises(InputError, match="no delay link"):
        resolve_links(eng, {("p", "tau"): "P1,1"})
    with pytest.raises(InputError):
        resolve_links(eng, {"tau": "Q7,7"})
    with pytest.raises(InputError, match="no channel 'W_X'"):
        gain(eng, "W_X", [1.0])


def test_response_matches_direct_solve():
    eng = load_engine(DATA / "coupled_derivative.yaml")
    f = np.array([0.3, 7.0, 40.0])
    X = response(eng, f)
    s = 2j * np.pi * f
    for i, si in enumerate(s):
        M = si * eng.D + eng.B + eng.C @ np.diag(np.exp(-si * eng.link_tau)) @ eng.S
        np.testing.assert_allclose(X[i], np.linalg.solve(M, eng.E), rtol=1e-12)


def test_root_on_the_axis_is_reported_with_its_frequency(chug):
    # a = 2 > 1: s + alpha + beta e^{-s tau} has a root j*w at tau* = arccos(-alpha/beta)/w,
    # w = sqrt(beta^2 - alpha^2) (DOMAIN.md §4), alpha = 1/theta, beta = a/theta
    alpha, beta = 1 / THETA, 2.0 / THETA
    w = np.sqrt(beta**2 - alpha**2)
    tau_star = np.arccos(-alpha / beta) / w
    from dataclasses import replace
    B = chug.B.copy()
    assert B[1, 0] == A                                      # injector row: mu + a phi = v
    B[1, 0] = 2.0
    eng = replace(chug, B=B).with_delays(tau=tau_star)
    f0 = w / (2 * np.pi)
    with pytest.raises(NumericalError, match=f"f = {f0:.6g} Hz") as info:
        gain(eng, "W", np.array([1.0, f0, 500.0]))
    assert info.value.exit_code == 3 and "\n" not in str(info.value)
    gain(eng, "W", np.array([1.0, 0.9 * f0, 500.0]))           # off the root: fine


def test_exactly_singular_matrix_is_reported(chug):
    s = np.array([1j, 2j])
    # F = -1/a makes theta*0 + 1 + a F = 0 at s = 0 -> exactly singular
    with pytest.raises(NumericalError, match="f = 0 Hz"):
        solve(chug, np.array([0.0, 1j]), np.array([[-1 / A, 1.0]]))
    with pytest.raises(NumericalError, match="non-finite"):
        solve(chug, s, np.array([[np.inf, 1.0]]))
