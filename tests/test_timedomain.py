"""Step responses in the time domain (selector.timedomain) against independent references.

Oracles: the method of steps done by hand for the chugging chamber ``theta phi' + phi = mu(t -
tau)``, ``mu = -a phi + v`` (../shared/DOMAIN.md section 4; piecewise polynomial-exponential,
exact up to rounding); the staircase ``z(t) = z(t - tau) + u`` (``z = ceil(t/tau)``); the
numerical inverse Laplace transform (de Hoog, mpmath) of ``W(s)/s`` with ``M(s)`` built here from
the engine matrices; the static gain ``W(0)`` from the frequency-domain code; the matrix
exponential of the approximated ODE; ``control.step_response`` on the exported StateSpace.
"""

import json
import math
from dataclasses import replace
from types import SimpleNamespace

import control
import mpmath
import numpy as np
import pytest
import scipy.linalg
from numpy.polynomial import polynomial as P

from selector.errors import InputError, NumericalError
from selector.analysis.frequency import gain
from selector.model import Channel, Engine, load_engine
from selector.analysis.system import assemble
from selector.analysis import timedomain as td

STAGED_SELECTION = {"tau22r": "P1,1", "tau22": "Pi3,3", "tau26": "T0,1", "taukcr": "none",
                    "taukc": "P1,1"}


@pytest.fixture(scope="module")
def chugging():
    return load_engine("tests/data/chugging.yaml")


@pytest.fixture(scope="module")
def staged():
    return load_engine("engines/staged_combustion.yaml")


@pytest.fixture(scope="module")
def gas_generator():
    return load_engine("engines/gas_generator.yaml")


def chugging_closed_form(t, theta, a, tau):
    """``phi(t)`` after a unit step of ``v``: method of steps in ``sigma = (t - k tau)/theta``.

    On ``[k tau, (k+1) tau]``: ``phi = d_k + e^{-sigma} P_k(sigma)``.  ``phi = 0`` on ``[0, tau]``
    (the delayed injector flow is still zero); then ``dphi/dsigma + phi = 1 - a phi_{k-1}``
    gives ``d_k = 1 - a d_{k-1}``, ``P_k = int(-a P_{k-1}) + const`` (continuity at ``k tau``).
    """
    t = np.asarray(t, dtype=float)
    x = tau / theta
    d, p = 0.0, np.zeros(1)
    pieces = [(d, p)]
    for _ in range(int(t.max() // tau) + 1):
        end = d + math.exp(-x) * P.polyval(x, p)
        d_new = 1.0 - a * d
        p = P.polyadd(P.polyint(-a * p), [end - d_new])
        d = d_new
        pieces.append((d, p))
    k = np.minimum((t // tau).astype(int), len(pieces) - 1)
    sig = (t - k * tau) / theta
    return np.array([pieces[kk][0] + math.exp(-s) * P.polyval(s, pieces[kk][1])
                     for kk, s in zip(k, sig)])


def chugging_with(engine, a):
    B = engine.B.copy()
    B[1, 0] = a                     # injector: mu + a phi = v
    return replace(engine, B=B, name=f"chugging-a{a:g}".replace(".", "_"))


# --------------------------------------------------------------------------------------------
# the exact integrator
# --------------------------------------------------------------------------------------------
def test_chugging_closed_form_and_honest_estimate(chugging):
    theta, a, tau = 0.002, 0.8, 0.003
    ex = td.exact_step_response(chugging, ["W", "W_mu"], t_end=0.03, tol=1e-6)
    phi = chugging_closed_form(ex.t, theta, a, tau)
    assert ex.accuracy.converged and ex.accuracy.aligned
    rng = np.ptp(phi)
    err = np.abs(ex.responses["W"] - phi).max() / rng
    assert err <= 1e-6
    # Richardson is asymptotically exact for a second-order scheme: within a factor 2
    assert 0.5 < err / ex.accuracy.estimate["W"] < 2.0
    # the injector flow jumps at t = 0 (algebraic): mu(0+) = v = 1, then mu = 1 - a phi
    mu = ex.responses["W_mu"]
    assert mu[0] == pytest.approx(1.0, abs=1e-15)
    assert np.abs(mu - (1 - a * phi)).max() <= 1e-6 * np.ptp(1 - a * phi)
    # phi is flat until the delayed flow arrives, then has a kink at t = tau
    assert np.all(ex.responses["W"][ex.t <= tau + 1e-12] == 0.0)


def test_second_order_convergence_on_closed_form(chugging):
    errors = []
    for h in (1e-4, 5e-5, 2.5e-5):
        tr = td.integrate(chugging, h, 0.03, outputs=["phi"])
        errors.append(np.abs(tr.y[:, 0, 0] - chugging_closed_form(tr.t, 0.002, 0.8, 0.003)).max())
    order = np.log2(np.array(errors[:-1]) / errors[1:])
    assert np.all(np.abs(order - 2.0) < 0.05), order


def test_second_order_with_interpolated_history(staged):
    # h = 0.97e-4 / 2^k puts no delay on the grid: every link reads the history by cubic
    # interpolation; the aligned run (h = 2.5e-5 divides every delay) is the reference
    runs = [td.integrate(staged, 0.97e-4 / 2 ** k, 0.1, outputs=["pK"]) for k in range(3)]
    assert not any(r.aligned for r in runs)
    d = [np.abs(f.y[::2][:c.y.shape[0]] - c.y).max() for c, f in zip(runs, runs[1:])]
    assert math.log2(d[0] / d[1]) == pytest.approx(2.0, abs=0.1)
    ref = td.integrate(staged, 1.25e-5, 0.1, outputs=["pK"])
    assert ref.aligned
    fine = runs[-1]
    yref = np.stack([np.interp(fine.t, ref.t, ref.y[:, 0, k]) for k in range(2)], axis=1)
    assert np.abs(fine.y[:, 0] - yref).max() < 1e-4 * np.ptp(ref.y)


def test_jumps_propagate_through_a_neutral_loop():
    # z(t) = z(t - tau) + u: the staircase z = ceil(t / tau) (left limits at the grid points)
    eng = Engine(name="stairs", variables=("z",), inputs=("u",), equations=("e",), D=[[0.0]],
                 B=[[1.0]], C=[[-1.0]], E=[[1.0]], links=[("z", "tau")], delays={"tau": 0.01})
    tr = td.integrate(eng, 1e-3, 0.05)
    assert tr.y[0, 0, 0] == 1.0
    assert np.allclose(tr.y[1:, 0, 0], np.ceil(np.round(tr.t[1:] / 0.01, 9)), rtol=0, atol=1e-12)


def test_inverse_laplace_transform(gas_generator, staged):
    for eng in (gas_generator, staged):
        D, B, C, S, E, tau = eng.D, eng.B, eng.C, eng.S, eng.E, eng.link_tau
        ex = td.exact_step_response(eng, None, t_end=0.06, tol=1e-7)
        for name, ch in eng.channels.items():
            o, k = eng.variables.index(ch.output), eng.inputs.index(ch.input)

            def F(s):                                  # W(s)/s, M(s) = sD + B + C e^{-s tau} S
                s = complex(s)
                M = s * D + B + (C * np.exp(-s * tau)) @ S
                return mpmath.mpc(np.linalg.solve(M, E[:, k])[o] / s)

            y = ex.responses[name]
            for t in (0.02, 0.05):
                with mpmath.workdps(30):               # de Hoog: ~1e-7 at 30 digits here
                    ref = float(mpmath.invertlaplace(F, t, method="dehoog"))
                i = int(round(t / ex.accuracy.h))
                assert ex.t[i] == pytest.approx(t, abs=1e-12)
                assert abs(y[i] - ref) <= 1e-6 * np.ptp(y), (eng.name, name, t)


def test_settles_to_the_static_gain(gas_generator):
    # slowest root -36.4 1/s: e^{-36.4 * 0.6} ~ 3e-10 of the transient is left at T = 0.6 s
    ex = td.exact_step_response(gas_generator, None, t_end=0.6, tol=1e-6)
    for name in gas_generator.channels:
        w0 = gain(gas_generator, name, [0.0])[0].real       # frequency-domain M(0)^-1 E
        assert ex.responses[name][-1] == pytest.approx(w0, rel=1e-7)


def test_work_cap_is_reported(staged):
    ex = td.exact_step_response(staged, ["W_D"], t_end=0.1, tol=1e-12, max_steps=5000)
    assert not ex.accuracy.converged
    assert "work cap" in ex.accuracy.message
    assert ex.accuracy.steps <= 5000
    assert ex.accuracy.estimate["W_D"] > 1e-12


def test_unstable_chamber_diverges(chugging):
    # a = 3 > 1 and tau = 3 ms > tau* = theta arccos(-1/3)/sqrt(8) = 1.35 ms: unstable
    eng = chugging_with(chugging, 3.0)
    res = td.simulate_steps(eng, {"selected": {"tau": "P2,2"}}, ["W"], t_end=0.2)
    assert res.diverged and res.channels["W"].diverged
    ch = res.channels["W"]
    assert ch.t[-1] < 0.05                              # stopped well before T
    ref = chugging_closed_form(ch.t, 0.002, 3.0, 0.003)
    assert np.abs(ch.exact - ref).max() < 1e-3 * np.ptp(ref)
    # left the plot range: 10 x max(|W(0)| = 1/4, peak up to T/10)
    early = np.abs(ref[ch.t <= 0.02]).max()         # plot_range_time: T/10 = 0.02 > 2 tau
    assert np.abs(ch.exact).max() > 10 * max(0.25, early)
    assert any("diverges" in n for n in res.notes)


def test_stable_run_does_not_stop(staged):
    ex = td.exact_step_response(staged, ["W_D"], t_end=0.3)
    assert not ex.diverged and ex.t[-1] >= 0.3 - 1e-12


# --------------------------------------------------------------------------------------------
# approximations, errors, end time, results
# --------------------------------------------------------------------------------------------
def expm_step(ode, t, k):
    """``y(t)`` of ``x' = A x + B u`` after a unit step of input ``k``: ``exp([[A, b], [0, 0]] t)``
    (the last column is the integral of ``e^{A t} b``)."""
    A, B, C, D = ode
    n = A.shape[0]
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n], aug[:n, n] = A, B[:, k]
    return np.array([C @ scipy.linalg.expm(aug * ti)[:n, n] + D[:, k] for ti in t])


def test_approximations_agree_with_control_and_expm(staged):
    res = td.simulate_steps(staged, td.comparison_selections(staged, STAGED_SELECTION),
                            t_end=0.2, n_points=201)
    assert set(res.channels["W_D"].approximations) == {"selected", "all none", "all P1,1",
                                                        "all T0,1"}
    for label, sel in td.comparison_selections(staged, STAGED_SELECTION).items():
        sys = assemble(staged, sel, ["pK"])
        ss = sys.to_control()
        ode = sys.to_ode()
        for name, ch in staged.channels.items():
            st = res.channels[name]
            k = staged.inputs.index(ch.input)
            ref = control.step_response(ss, timepts=np.linspace(0, st.t[-1], 2001),
                                        input_indices=k, squeeze=False)
            y_ctrl = np.interp(st.t, ref.time, np.asarray(ref.outputs)[0, 0])
            got = st.approximations[label]
            scale = np.ptp(got)
            assert np.abs(got[::25] - expm_step(ode, st.t[::25], k)[:, 0]).max() < 1e-9 * scale
            assert np.abs(got - y_ctrl).max() < 1e-3 * scale       # linear interpolation only


def test_time_error_definition_and_ordering(staged):
    res = td.simulate_steps(staged, td.comparison_selections(staged, STAGED_SELECTION),
                            t_end=0.2, n_points=None)
    for name, st in res.channels.items():
        rng = st.exact.max() - st.exact.min()
        for label, y in st.approximations.items():
            d = np.abs(y - st.exact)
            e = st.errors[label]
            assert e.max == pytest.approx(d.max() / rng, rel=1e-12)
            assert e.at_s == st.t[int(np.argmax(d))]
        # the selected set (3.3 % in gain) beats dropping every delay (84 % in gain)
        assert st.errors["selected"].max < st.errors["all none"].max


def test_time_error_edge_cases():
    t = np.linspace(0.0, 1.0, 5)
    assert td.time_error(t, np.zeros(5), np.zeros(5)) == td.TimeError(0.0, 0.0)
    e = td.time_error(t, np.zeros(5), np.array([0, 0, 0.5, 0, 0]))   # constant exact: absolute
    assert (e.max, e.at_s) == (0.5, 0.5)
    assert td.time_error(t, t, np.r_[t[:4], np.inf]).max == math.inf


def test_default_end_time_rule(staged):
    et = td.default_end_time(staged, 50.0)
    s = et.root
    M = s * staged.D + staged.B + (staged.C * np.exp(-s * staged.link_tau)) @ staged.S
    sv = np.linalg.svd(M, compute_uv=False)
    assert sv[-1] / sv[0] < 1e-10                        # a root of det M(s) = 0
    assert et.t_end == pytest.approx(5.0 / abs(s.real))
    fake = lambda *r: SimpleNamespace(roots=np.array(r, dtype=complex))
    # lo = max(5 tau_max, 5/fmax) = max(0.16, 0.1); hi = 100/fmax = 2
    assert td.default_end_time(staged, 50.0, fake()).t_end == pytest.approx(0.16)
    assert td.default_end_time(staged, 50.0, fake(-0.1 + 0j)).t_end == pytest.approx(2.0)
    assert td.default_end_time(staged, 50.0, fake(-1000 + 0j)).t_end == pytest.approx(0.16)
    # out of band roots are ignored while an in-band one exists
    assert td.default_end_time(staged, 50.0, fake(-0.5 + 2000j, -20 + 0j)).t_end == \
        pytest.approx(0.25)


def test_to_dict_block(chugging):
    res = td.simulate_steps(chugging, td.comparison_selections(chugging, {"tau": "P2,2"}),
                            n_points=101)
    block = json.loads(json.dumps(res.to_dict()))
    assert block["end_time_s"] == pytest.approx(0.05)      # no in-band root: lower bound 5/fmax
    ch = block["channels"]["W"]
    assert len(ch["t"]) == len(ch["exact"]) == len(ch["selected"]) <= 101
    assert ch["t"][0] == 0.0 and ch["t"][-1] == pytest.approx(0.05)
    assert set(ch["comparisons"]) == {"all none", "all P1,1", "all T0,1"}
    assert set(ch["errors"]) == {"selected", "all none", "all P1,1", "all T0,1"}
    assert {"max", "at_s"} == set(ch["errors"]["selected"])
    assert block["accuracy"]["converged"] is True
    assert ch["diverged"] is False


def test_descriptor_without_ode_is_noted():
    # z = z(t - tau) + u: dropping the delay leaves 0 = u, no ODE; P1,1 is fine
    eng = Engine(name="stairs", variables=("z",), inputs=("u",), equations=("e",), D=[[0.0]],
                 B=[[1.0]], C=[[-1.0]], E=[[1.0]], links=[("z", "tau")], delays={"tau": 0.01},
                 channels={"Z": Channel("Z", "z", "u")})
    res = td.simulate_steps(eng, {"none": {"tau": "none"}, "pade": {"tau": "P1,1"}},
                            t_end=0.05, diverge_factor=1e9)
    assert set(res.channels["Z"].approximations) == {"pade"}
    assert any("'none' not simulated" in n for n in res.notes)


def test_bad_input(chugging):
    with pytest.raises(InputError):
        td.integrate(chugging, 1e-4, 0.0)
    with pytest.raises(InputError):
        td.integrate(chugging, 0.004, 0.01)               # step longer than the delay
    with pytest.raises(InputError):
        td.exact_step_response(chugging, ["nope"], t_end=0.01)
    with pytest.raises(InputError):
        td.exact_step_response(chugging, ["W"], t_end=0.01, tol=0.0)
    # index 2: x' = y, 0 = x - u determines y only through a derivative
    eng = Engine(name="idx2", variables=("x", "y"), inputs=("u",), equations=("a", "b"),
                 D=[[1.0, 0.0], [0.0, 0.0]], B=[[0.0, -1.0], [1.0, 0.0]], C=np.zeros((2, 0)),
                 E=[[0.0], [1.0]], links=[], delays={})
    with pytest.raises(NumericalError):
        td.integrate(eng, 1e-3, 0.01)


def test_commensurate_step():
    assert td.commensurate_step([0.0049, 0.011, 0.032, 0.0019, 0.0023]) == pytest.approx(1e-4)
    assert td.commensurate_step([0.0012, 0.0005]) == pytest.approx(1e-4)
    assert td.commensurate_step([0.003]) == pytest.approx(0.003)
    assert td.commensurate_step([math.pi / 1000]) is None
    assert td.commensurate_step([math.sqrt(2) / 100]) is None


def test_jump_through_an_off_grid_delay_is_flagged(chugging):
    # mu(0+) = v jumps and is read as mu(t - tau): tau must lie on the grid
    assert td.grid_links(chugging).tolist() == [True]
    ex = td.exact_step_response(chugging, ["W"], t_end=0.02, h=0.93e-4, tol=1e-3)
    assert not ex.accuracy.aligned and ex.accuracy.off_grid == ("tau",)
    assert not ex.accuracy.converged and "jump" in ex.accuracy.message
    # the default step puts it on the grid
    assert td.exact_step_response(chugging, ["W"], t_end=0.02).accuracy.aligned


def chain(last_row_differential, t2):
    """z = z(t - t1) + u (jumps), T x' + x = z (kinks), T v' + v = x (v'' jumps), and either
    T w' + w = v(t - t2) or the algebraic w = v(t - t2); T = 5 ms."""
    T = 0.005
    return Engine(name="chain", variables=("z", "x", "v", "w"), inputs=("u",),
                  equations=("a", "b", "c", "d"),
                  D=np.diag([0.0, T, T, T if last_row_differential else 0.0]),
                  B=[[1, 0, 0, 0], [-1, 1, 0, 0], [0, -1, 1, 0], [0, 0, 0, 1]],
                  C=[[-1.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, -1.0]],
                  E=[[1.0], [0.0], [0.0], [0.0]], links=[("z", "t1"), ("v", "t2")],
                  delays={"t1": 0.01, "t2": t2}, channels={"W": Channel("W", "w", "u")})


def test_discontinuity_analysis_and_consistent_start(staged, gas_generator):
    # staged: the inputs drive the inlet ducts; what the delays read is C^2 at least
    assert not td.grid_links(staged).any()
    # gas generator: the supply pressures drive the feed lines, whose flows the delays read
    assert td.discontinuity_orders(gas_generator)[:2].tolist() == [1, 1]
    assert td.grid_links(gas_generator).all()
    smooth, algebraic = chain(True, 0.02), chain(False, 0.02)
    assert td.discontinuity_orders(smooth).tolist() == [0, 1, 2, 3]
    assert td.discontinuity_orders(algebraic).tolist() == [0, 1, 2, 2]
    assert td.grid_links(smooth).tolist() == [True, False]
    assert td.grid_links(algebraic).tolist() == [True, True]   # v'' jumps into an algebraic row
    tr = td.integrate(algebraic, 1e-3, 0.001)
    assert tr.y[0, :, 0].tolist() == [1.0, 0.0, 0.0, 0.0]  # x(0+): only z jumps


def test_grid_keeps_the_critical_delays():
    # t2 has no usable common divisor with t1: the grid keeps the jump-carrying t1 on it; t2
    # carries a C^1 signal into a differential equation: interpolated, still clean second order
    irrational = 0.02 * math.sqrt(2)
    ex = td.exact_step_response(chain(True, irrational), None, t_end=0.1, tol=1e-6)
    assert ex.accuracy.off_grid == ("t2",) and ex.accuracy.converged
    m = 0.01 / ex.accuracy.h
    assert abs(m - round(m)) < 1e-9
    assert ex.accuracy.observed_order == pytest.approx(2.0, abs=0.5)   # O(h^3) erratic terms
    # the same signal into an algebraic equation: t2 should be on the grid too, which no step
    # within the cap achieves: reported, not converged
    ex = td.exact_step_response(chain(False, irrational), None, t_end=0.1, tol=1e-6)
    assert not ex.accuracy.converged and "t2" in ex.accuracy.message
