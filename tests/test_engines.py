"""Physics properties of the example engines in ``engines/`` (issue 3).

Every check is independent of the numbers written in the files' comments:

* stability by the argument principle: the winding number of ``det M(s)`` along the boundary
  of a large right half-disc (dense sampling, refined until no phase step exceeds 0.5 rad),
  validated on the chugging equation whose roots are known in closed form (Lambert W,
  ../shared/DOMAIN.md section 4), cross-checked against :func:`selector.roots.exact_roots`;
* the turbopump-GG mode is followed by Newton continuation from the delay-free eigenvalue
  (generalized eigenvalues of ``(-(B + C S), D)``) as every delay grows from 0 to its value;
* gains from :func:`selector.analysis.frequency.gain` (exact ``M(jw)^-1 E``, or with a selection map)
  and :func:`selector.analysis.frequency.gains_dropped`: the delays' effect, the absence of gain notches,
  and approximation errors scored directly, not through the selector's evaluator;
* the 10 % rule ``tau + tau' < 0.1/fmax`` from the files' ``gas_paths``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
from scipy.special import lambertw

from selector.analysis.frequency import gain, gains_dropped
from selector.model import Engine, load_engine
from selector.analysis.roots import exact_roots

ENGINES = Path(__file__).resolve().parent.parent / "engines"
NAMES = ["gas_generator", "staged_combustion", "open_cycle"]
PAPER_DELAYS = {"tau22r": 0.0049, "tau22": 0.011, "tau26": 0.032, "taukcr": 0.0019,
                "taukc": 0.0023}


@pytest.fixture(scope="module", params=NAMES)
def engine(request) -> Engine:
    return load_engine(ENGINES / f"{request.param}.yaml")


def _load(name: str) -> Engine:
    return load_engine(ENGINES / f"{name}.yaml")


# --- independent tools -------------------------------------------------------------------------
def _log_det_phase(engine: Engine, s: np.ndarray) -> np.ndarray:
    sign, _ = np.linalg.slogdet(engine.characteristic_matrix(s))
    return np.angle(sign)


def _contour(t: np.ndarray, R: float) -> np.ndarray:
    """Right half-disc boundary, t in [0, 2): imaginary axis from +jR to -jR, then the arc."""
    return np.where(t < 1, 1j * R * (1 - 2 * t), R * np.exp(1j * np.pi * (t - 1.5)))


def rhp_zero_count(engine: Engine, R: float = 2 * np.pi * 2000, n0: int = 20000) -> int:
    """Zeros of det M in {Re s > 0, |s| < R} by the argument principle."""
    t = np.linspace(0.0, 2.0, n0 + 1)
    for _ in range(12):
        phase = _log_det_phase(engine, _contour(t, R))
        step = np.angle(np.exp(1j * np.diff(phase)))
        bad = np.abs(step) > 0.5
        if not bad.any():
            # down the imaginary axis, back along the arc: counterclockwise around the half-disc
            return int(round(step.sum() / (2 * np.pi)))
        t = np.sort(np.r_[t, 0.5 * (t[:-1] + t[1:])[bad]])
    raise AssertionError("argument principle: phase steps did not settle")


def _newton(engine: Engine, s: complex, iters: int = 50) -> complex:
    """Newton on det M through t(s) = tr(M^-1 M'), M' = D - C diag(tau e^{-s tau}) S."""
    tau = engine.link_tau
    for _ in range(iters):
        M = engine.characteristic_matrix(np.array([s]))[0]
        dM = engine.D - (engine.C * (tau * np.exp(-s * tau))) @ engine.S
        try:
            ds = -1.0 / np.trace(np.linalg.solve(M, dM))
        except np.linalg.LinAlgError:      # landed exactly on the root
            break
        s += ds
        if abs(ds) < 1e-12 * max(1.0, abs(s)):
            break
    return s


def delay_free_modes(engine: Engine, f_lo: float, f_hi: float) -> np.ndarray:
    w = scipy.linalg.eig(-(engine.B + engine.C @ engine.S), engine.D, right=False)
    w = w[np.isfinite(w)]
    f = w.imag / (2 * np.pi)
    return w[(f >= f_lo) & (f <= f_hi)]


def continue_root(engine: Engine, s0: complex, steps: int = 40) -> complex:
    """Follow a delay-free root while every delay grows linearly from 0 to its value."""
    s = s0
    for lam in np.linspace(0, 1, steps + 1)[1:]:
        s = _newton(engine.with_delays(**{d: lam * v for d, v in engine.delays.items()}), s)
    return s


def decrement(s: complex) -> float:
    f = s.imag / (2 * np.pi)
    return -s.real / f


# --- the argument-principle check itself can fail -----------------------------------------------
@pytest.mark.parametrize("tau", [0.003, 0.006, 0.02])
def test_rhp_count_matches_lambert_w(tau):
    """theta phi' + phi + a phi(t - tau) = 0: roots s_k = -alpha + W_k(-beta tau e^{alpha tau})/tau."""
    theta, a = 0.002, 1.5
    eng = Engine(name="chug", variables=("phi",), inputs=("u",), equations=("chamber",),
                 D=[[theta]], B=[[1.0]], C=[[a]], E=[[1.0]], links=[("phi", "tau")],
                 delays={"tau": tau})
    alpha, beta = 1 / theta, a / theta
    k = np.arange(-200, 201)
    roots = -alpha + lambertw(-beta * tau * np.exp(alpha * tau), k) / tau
    R = 2 * np.pi * 2000
    expected = int(np.sum((roots.real > 0) & (np.abs(roots) < R)))
    # stable iff tau < arccos(-alpha/beta)/sqrt(beta^2 - alpha^2) = 4.1 ms here
    tau_c = np.arccos(-alpha / beta) / np.sqrt(beta**2 - alpha**2)
    assert (expected > 0) == (tau > tau_c)
    assert rhp_zero_count(eng, R) == expected


# --- every example ----------------------------------------------------------------------------
def test_examples_load(engine):
    n = engine.n_variables
    assert len(engine.equations) == n and engine.inputs
    assert engine.channels and all(c.output in engine.variables and c.input in engine.inputs
                                   for c in engine.channels.values())
    assert set(d for path in engine.gas_paths.values() for d in path) == set(engine.delays)
    assert all(v > 0 for v in engine.delays.values())


def test_exact_model_is_stable(engine):
    assert rhp_zero_count(engine) == 0
    rs = exact_roots(engine, 50.0)
    assert rs.stable and np.all(rs.roots.real < 0)
    # every root found in the band is a root of the exact det M (Newton does not move it)
    for s in rs.roots[rs.in_band]:
        assert abs(_newton(engine, s) - s) < 1e-6 * abs(s)


def test_gas_generator_is_the_papers():
    e = _load("gas_generator")
    assert e.delays == {"tau22": 0.011, "tau22r": 0.0049}
    # eqs. (1)-(2) delay the oxidizer flow by tau22 and the fuel flow by tau'22, eq. (3) the
    # work capacity by tau'22
    assert set(e.links) == {("G220", "tau22"), ("G222", "tau22r"), ("RT221", "tau22r")}
    assert e.gas_paths["gas_generator"] == ("tau22", "tau22r")


# --- staged combustion --------------------------------------------------------------------------
@pytest.fixture(scope="module")
def staged() -> Engine:
    return _load("staged_combustion")


def test_staged_structure(staged):
    assert 20 <= staged.n_variables <= 40
    assert dict(staged.delays) == PAPER_DELAYS
    ch = staged.channels
    assert (ch["W_D"].output, ch["W_D"].input) == ("pK", "p1o")
    assert (ch["W_DG"].output, ch["W_DG"].input) == ("pK", "p1f")
    assert staged.defaults["fmax"] == 50 and staged.defaults["tolerance"] == 0.05


def test_staged_ten_percent_rule_fails_for_gas_generator(staged):
    fmax = staged.defaults["fmax"]
    total = sum(staged.delays[d] for d in staged.gas_paths["gas_generator"])
    assert total == pytest.approx(0.0049 + 0.011)
    assert total > 0.1 / fmax


def test_staged_turbopump_mode_shifted_by_delays(staged):
    """A 5-20 Hz mode moves markedly up in frequency and loses most of its damping (paper: 8 -> 14
    Hz, decrement 5 -> 0.9), while the inlet (feed) modes barely move (paper: feed modes
    unaffected).  Every delay-free oscillatory mode of the band is followed by Newton continuation."""
    exact = exact_roots(staged, 50.0).roots
    shifts = []
    for s0 in delay_free_modes(staged, 1.0, 50.0):
        s1 = continue_root(staged, s0)
        # the continued root is one of the exact roots found independently
        assert np.min(np.abs(exact - s1)) < 1e-6 * abs(s1)
        shifts.append((s0, s1))
    rel = [abs(s1.imag - s0.imag) / s0.imag for s0, s1 in shifts]
    k = int(np.argmax(rel))
    s0, s1 = shifts[k]
    f0, f1 = s0.imag / (2 * np.pi), s1.imag / (2 * np.pi)
    assert 5 <= f0 <= 20 and 5 <= f1 <= 20
    assert f1 > 1.4 * f0                               # delays raise the frequency by > 40 %
    assert decrement(s0) > 3 * decrement(s1) > 0       # and remove most of the damping
    assert decrement(s1) < 2                           # lightly damped with the delays
    others = [r for i, r in enumerate(rel) if i != k]
    assert others and max(others) < 0.02               # the feed modes are insensitive


def test_staged_delays_change_gain_in_band(staged):
    """Dropping every delay changes |W| by tens of percent around the turbopump-GG resonance."""
    f = np.linspace(5.0, 20.0, 301)
    dropped = gains_dropped(staged, f)
    for name in ("W_D", "W_DG"):
        exact = np.abs(gain(staged, name, f))
        assert np.max(np.abs(np.abs(dropped[name]) - exact) / exact) > 0.3


def test_staged_gains_have_no_deep_notches(staged):
    """min |W| >= 10 % of max |W| on (0, fmax]: the pointwise relative modulus error is meaningful
    (a near-zero |W_e| would make any approximation look arbitrarily bad there)."""
    f = np.linspace(0.01, staged.defaults["fmax"], 5000)
    for name in staged.channels:
        m = np.abs(gain(staged, name, f))
        assert m.min() > 0.1 * m.max()


def _max_modulus_error(engine: Engine, selection: dict, f: np.ndarray) -> float:
    """max over channels and f of | |W_a| - |W_e| | / |W_e|, from M(jw)^-1 E directly."""
    return max(float(np.max(np.abs(np.abs(gain(engine, ch, f, selection)) - np.abs(w)) / np.abs(w)))
               for ch, w in ((ch, gain(engine, ch, f)) for ch in engine.channels))


def test_staged_first_order_everywhere_is_not_enough(staged):
    """P1,1 (or T0,1) for every delay errs by tens of percent (paper: 30 % and 45 %); a grid
    maximum is a lower bound of the true one, so these assertions are safe."""
    f = np.linspace(0.05, staged.defaults["fmax"], 2000)
    for name in ("P1,1", "T0,1"):
        err = _max_modulus_error(staged, {d: name for d in staged.delays}, f)
        assert 0.2 < err < 1.5


def test_staged_documented_selection_is_within_tolerance(staged):
    """The 7-state set the file's header reports (the selector's answer) meets the 5 % tolerance
    when scored directly by M(jw)^-1 E on a fine grid, independent of the selector's evaluator;
    the same set with the remaining chamber delay dropped does not."""
    chosen = {"tau22r": "P1,1", "tau22": "Pi3,3", "tau26": "T0,1", "taukcr": "none",
              "taukc": "P1,1"}
    f = np.linspace(0.05, staged.defaults["fmax"], 4000)
    assert _max_modulus_error(staged, chosen, f) < staged.defaults["tolerance"]
    assert _max_modulus_error(staged, {**chosen, "taukc": "none"}, f) > 0.1


# --- open cycle ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def open_cycle() -> Engine:
    return _load("open_cycle")


def test_open_cycle_ten_percent_rule_holds(open_cycle):
    fmax = open_cycle.defaults["fmax"]
    assert open_cycle.gas_paths
    for path in open_cycle.gas_paths.values():
        assert sum(open_cycle.delays[d] for d in path) < 0.1 / fmax


def test_open_cycle_dropping_delays_is_nearly_harmless(open_cycle):
    f = np.linspace(0.05, open_cycle.defaults["fmax"], 1000)
    dropped = gains_dropped(open_cycle, f)
    for name in open_cycle.channels:
        exact = np.abs(gain(open_cycle, name, f))
        err = np.abs(np.abs(dropped[name]) - exact) / exact
        assert err.max() < 0.05
