"""Facts of ``engines/multi_chamber.yaml`` (one turbopump, two preburners, four chambers).

Each check is derived independently of the file's header comments:

* the static gain from the matrices by hand: at ``s = 0`` every delay factor is 1, so
  ``W(0) = [(B + C S)^-1 E]_{o,k}`` with ``S`` built here from the links;
* element sub-relations read off the equations (a pure delay, a delay with two mixing lags, a
  flow junction, the inlet duct at ``s -> 0``) against the solved responses;
* stability by the argument principle on a right half-disc with dense ``slogdet`` (written here),
  and the documented modes as roots of ``det M`` by a Newton iteration written here;
* the delays' effect on the turbopump-preburner mode by Newton continuation from the delay-free
  generalized eigenvalue, the antiphase shape of the preburner mode from the null vector of
  ``M(s)``, and the preburner injector drop that keeps that mode stable (a variant file).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from selector.analysis.frequency import gain, gains, gains_dropped, response
from selector.model import Engine, load_engine, parse_engine
from selector.analysis.roots import exact_roots

FILE = Path(__file__).resolve().parent.parent / "engines" / "multi_chamber.yaml"
FMAX = 50.0


@pytest.fixture(scope="module")
def mc() -> Engine:
    return load_engine(FILE)


def _selection_matrix(engine: Engine) -> np.ndarray:
    S = np.zeros((engine.n_links, engine.n_variables))
    for l, link in enumerate(engine.links):
        S[l, engine.variables.index(link.variable)] = 1.0
    return S


def _newton(engine: Engine, s: complex, iters: int = 60) -> complex:
    """Newton on det M through tr(M^-1 M'), M' = D - C diag(tau e^{-s tau}) S."""
    tau, S = engine.link_tau, _selection_matrix(engine)
    for _ in range(iters):
        M = engine.characteristic_matrix(np.array([s]))[0]
        dM = engine.D - (engine.C * (tau * np.exp(-s * tau))) @ S
        try:
            ds = -1.0 / np.trace(np.linalg.solve(M, dM))
        except np.linalg.LinAlgError:
            break
        s += ds
        if abs(ds) < 1e-12 * max(1.0, abs(s)):
            break
    return s


def _rhp_count(engine: Engine, R: float = 2 * np.pi * 2000, n0: int = 4000) -> int:
    """Zeros of det M in the right half-disc of radius R (imaginary axis down, arc back)."""
    t = np.linspace(0.0, 2.0, n0 + 1)
    for _ in range(12):
        s = np.where(t < 1, 1j * R * (1 - 2 * t), R * np.exp(1j * np.pi * (t - 1.5)))
        sign, _ = np.linalg.slogdet(engine.characteristic_matrix(s))
        step = np.angle(sign[1:] / sign[:-1])
        bad = np.abs(step) > 0.5
        if not bad.any():
            return int(round(step.sum() / (2 * np.pi)))
        t = np.sort(np.r_[t, 0.5 * (t[:-1] + t[1:])[bad]])
    raise AssertionError("argument principle: phase steps did not settle")


def _mode(f_hz: float, delta: float) -> complex:
    return complex(-delta * f_hz, 2 * np.pi * f_hz)


# --- structure ---------------------------------------------------------------------------------
def test_structure(mc):
    assert len(mc.delays) == 13 and mc.n_links == 15
    assert set(l.delay for l in mc.links) == set(mc.delays)          # every delay is used
    paths = [d for p in mc.gas_paths.values() for d in p]
    assert sorted(paths) == sorted(mc.delays)                          # each delay in one path
    want = {"W_D1": ("pK1", "p1o"), "W_DG1": ("pK1", "p1f"), "W_D3": ("pK3", "p1o"),
            "W_DG4": ("pK4", "p1f")}
    assert {n: (c.output, c.input) for n, c in mc.channels.items()} == want
    assert mc.defaults["fmax"] == 50 and mc.defaults["tolerance"] == 0.05


def test_chambers_are_not_copies(mc):
    conv = [mc.delays[f"tauK{i}"] for i in range(1, 5)]
    res = [mc.delays[f"tauK{i}r"] for i in range(1, 5)]
    assert len(set(conv)) == 4 and len(set(res)) == 4
    assert max(conv) / min(conv) < 1.3 and max(res) / min(res) < 1.3   # one design, scatter
    # the fuel-line inertances differ: der(Gf_i) coefficients of the four line equations
    T = [mc.D[mc.equations.index(f"line_f{i}"), mc.variables.index(f"Gf{i}")] for i in range(1, 5)]
    assert len(set(np.round(T, 12))) == 4


def test_ten_percent_rule_fails_for_every_gas_path(mc):
    for path in mc.gas_paths.values():
        assert sum(mc.delays[d] for d in path) > 0.1 / FMAX


# --- gains -------------------------------------------------------------------------------------
def test_static_gain_by_hand(mc):
    X0 = np.linalg.solve(mc.B + mc.C @ _selection_matrix(mc), mc.E)
    for ch in mc.channels.values():
        expected = X0[mc.variables.index(ch.output), mc.inputs.index(ch.input)]
        assert gain(mc, ch, np.array([0.0]))[0] == pytest.approx(expected, rel=1e-10, abs=1e-14)
        assert expected > 0          # more inlet pressure, more chamber pressure


def test_element_sub_relations(mc):
    f = np.array([0.0, 0.7, 7.0, 23.0, 49.0])
    jw = 2j * np.pi * f
    X = response(mc, f)
    x = lambda name: X[:, mc.variables.index(name), :]
    # chamber_1_exit_temperature: a pure delay tau'_K1 = 1.9 ms
    assert x("RTK1e") == pytest.approx(np.exp(-jw * 0.0019)[:, None] * x("RTK11"), rel=1e-9)
    # duct: transport 30 ms, then two mixing lags of 25 ms
    lagged = np.exp(-jw * 0.030) / (1 + jw * 0.025) ** 2
    assert x("RT26e") == pytest.approx(lagged[:, None] * x("RTT"), rel=1e-9)
    # the oxidizer pump feeds both preburners equally
    assert x("Gpo") == pytest.approx(0.5 * (x("GoA") + x("GoB")), rel=1e-9)
    # steady state of the inlet duct (T s G = p1o - p_in - r G, Tc s p_in = G - G_pump, r = 0.5):
    # the duct carries the pump flow and p_in = p1o - 0.5 G
    assert x("G1o")[0] == pytest.approx(x("Gpo")[0], rel=1e-9)
    assert x("pino")[0] == pytest.approx(np.array([1.0, 0.0]) - 0.5 * x("G1o")[0], abs=1e-12)


def test_no_deep_notches(mc):
    f = np.linspace(0.01, FMAX, 2000)
    for w in gains(mc, f).values():
        assert np.abs(w).min() > 0.15 * np.abs(w).max()


def test_delays_matter(mc):
    """Dropping every delay moves |W| by tens of percent near the 15 Hz resonance, and P1,1 for
    every delay is not within 10 % either (grid maxima are lower bounds: safe)."""
    f = np.linspace(0.05, FMAX, 1000)
    exact, dropped = gains(mc, f), gains_dropped(mc, f)
    p11 = gains(mc, f, {d: "P1,1" for d in mc.delays})
    for name, w in exact.items():
        assert np.max(np.abs(np.abs(dropped[name]) - np.abs(w)) / np.abs(w)) > 0.4
        assert np.max(np.abs(np.abs(p11[name]) - np.abs(w)) / np.abs(w)) > 0.1


def test_chamber_delays_act_on_their_own_chamber(mc):
    """tau_K4 (chamber 4's fuel lag) matters for W_DG4, hardly for W_D1 (other chamber)."""
    f = np.linspace(0.05, FMAX, 1000)
    exact, dropped = gains(mc, f), gains(mc, f, {"tauK4": "none"})
    err = lambda ch: np.max(np.abs(np.abs(dropped[ch]) - np.abs(exact[ch])) / np.abs(exact[ch]))
    assert err("W_DG4") > 0.15 and err("W_D1") < 0.05


# --- stability and modes -----------------------------------------------------------------------
@pytest.mark.slow
def test_exact_model_is_stable(mc):
    assert _rhp_count(mc) == 0
    rs = exact_roots(mc, 60.0)
    assert rs.stable and rs.stability_certified


DOCUMENTED = [(15.27, 1.48), (34.16, 1.49), (36.80, 1.45), (37.42, 0.63), (7.93, 8.37),
              (42.20, 5.60), (2.75, 95.8), (4.11, 206.0)]


@pytest.mark.parametrize("f_hz, delta", DOCUMENTED)
def test_documented_modes_are_roots(mc, f_hz, delta):
    s = _newton(mc, _mode(f_hz, delta))
    assert s.imag / (2 * np.pi) == pytest.approx(f_hz, abs=0.01)
    assert -s.real / (s.imag / (2 * np.pi)) == pytest.approx(delta, rel=0.01)


def test_documented_modes_are_all_in_band_modes(mc):
    """exact_roots' oscillatory roots up to 60 Hz are the documented ones (and no more)."""
    rs = exact_roots(mc, 60.0)
    osc = rs.roots[(rs.roots.imag > 1e-6) & (rs.roots.imag <= 2 * np.pi * 60)]
    assert len(osc) == len(DOCUMENTED)
    for f_hz, delta in DOCUMENTED:
        assert np.min(np.abs(osc - _mode(f_hz, delta))) < 0.01 * abs(_mode(f_hz, delta))


def test_delays_shift_turbopump_mode(mc):
    """The delay-free 11.6 Hz mode (decrement ~13) becomes the lightly damped 15.3 Hz mode as
    every delay grows from 0 to its value (Newton continuation)."""
    w = scipy.linalg.eig(-(mc.B + mc.C @ _selection_matrix(mc)), mc.D, right=False)
    w = w[np.isfinite(w)]
    s = w[np.argmin(np.abs(w - _mode(11.55, 12.9)))]
    assert abs(s - _mode(11.55, 12.9)) < 0.01 * abs(s)
    for lam in np.linspace(0, 1, 81)[1:]:
        s = _newton(mc.with_delays(**{d: lam * v for d, v in mc.delays.items()}), s)
    assert abs(s - _mode(15.27, 1.48)) < 0.01 * abs(s)


def test_preburner_mode_is_antiphase(mc):
    s = _newton(mc, _mode(37.42, 0.63))
    v = np.linalg.svd(mc.characteristic_matrix(np.array([s]))[0])[2][-1].conj()
    x = lambda name: v[mc.variables.index(name)]
    assert abs(x("pA") / x("pB")) == pytest.approx(1.0, abs=0.1)
    assert abs(np.angle(-x("pA") / x("pB"))) < 0.2                  # opposite phase
    assert abs(x("n")) < 0.05 * abs(x("pA")) and abs(x("p26")) < 0.05 * abs(x("pA"))


def test_smaller_injector_drops_destabilize_the_antiphase_mode():
    text = FILE.read_text()
    assert "  ppob: 54.0" in text and "  pkfb: 54.0" in text
    variant = parse_engine(text.replace("  ppob: 54.0", "  ppob: 46.0")
                               .replace("  pkfb: 54.0", "  pkfb: 51.0"))
    s = _newton(variant, _mode(38.0, 0.1))
    assert s.imag / (2 * np.pi) == pytest.approx(38.1, abs=0.3)
    assert s.real > 0
