"""Exact characteristic roots (selector.roots) against closed forms and published values.

Oracles: the Lambert-W roots of scalar delay equations, ``s + e^{-s} = 0`` (QPmR paper, example
1), the delay margin of ``x' = -2x - 5x(t - tau)``, the Hayes stability boundary, the double root
at 0 of ``x' = x - x(t - 1)`` (all ../shared/REFERENCES.md), and the chugging stability limit
``tau* = arccos(-alpha/beta)/sqrt(beta^2 - alpha^2)`` (../shared/DOMAIN.md section 4).
"""

from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.special import lambertw

from selector.errors import InputError
from selector.model import Engine
from selector.analysis import roots as R
from selector.analysis.roots import characteristic as CH
from selector.analysis.roots import collocation_eigenvalues, count_in_box, exact_roots, neutral_check


def scalar(a, b, tau, d=1.0):
    """``d x' = a x + b x(t - tau)`` as an Engine: D = d, B = -a, C = -b."""
    return Engine(name="scalar", variables=("x",), inputs=(), equations=("e",), D=[[d]],
                  B=[[-a]], C=[[-b]], E=np.zeros((1, 0)), links=[("x", "tau")],
                  delays={"tau": tau})


def engine(D, B, C, links, delays):
    n = len(B)
    names = tuple(f"x{i}" for i in range(n))
    return Engine(name="t", variables=names, inputs=(), equations=names, D=D, B=B, C=C,
                  E=np.zeros((n, 0)), links=links, delays=delays)


def lambert_roots(a, b, tau, box):
    """All roots ``a + W_k(b tau e^{-a tau}) / tau`` of the scalar equation inside ``box``."""
    k = np.arange(-60, 61)
    s = a + lambertw(b * tau * np.exp(-a * tau), k) / tau
    s0, s1, w = box
    s = s[(s.imag >= -1e-12) & (s.imag <= w) & (s.real >= s0) & (s.real <= s1)]
    s = np.where(np.abs(s.imag) < 1e-12, s.real + 0j, s)
    return np.unique(np.round(s, 10))


@pytest.mark.parametrize("a, b, tau", [(0.0, -1.0, 1.0), (0.5, -2.0, 0.3), (-1.0, 2.0, 0.5),
                                       (-1.0, -3.0, 0.7), (1.0, -2.0, 0.2), (0.3, 0.5, 1.2),
                                       (-2.0, 1.0, 2.0)])
def test_lambert_w_roots(a, b, tau):
    rs = exact_roots(scalar(a, b, tau), fmax=4.0)
    expected = lambert_roots(a, b, tau, rs.box)
    assert rs.count_matches
    assert rs.certified_count == sum(2 if z.imag > 0 else 1 for z in expected)
    assert len(rs.roots) == len(expected)
    for z in expected:
        assert np.min(np.abs(rs.roots - z)) < 1e-9 * max(1, abs(z))
    assert np.all(rs.residuals < 1e-13)
    assert rs.stable == bool(np.all(expected.real < 0))


def test_s_plus_exp_minus_s_reference_values():
    # QPmR paper, example 1 (REFERENCES.md): s + e^{-s} = 0
    ref = [-0.3181315052 + 1.337235701j, -2.0623 + 7.5886j, -2.6532 + 13.9492j,
           -3.0202 + 20.2725j, -3.2878 + 26.5805j]
    rs = exact_roots(scalar(0.0, -1.0, 1.0), fmax=4.5)
    got = rs.roots[:5]
    assert np.allclose(got[0], ref[0], atol=1e-9)
    assert np.allclose(got[1:], ref[1:], atol=1e-4)
    assert rs.stable and rs.stability_certified


def test_delay_margin():
    # x' = -2x - 5x(t - tau) is stable only for tau < 0.4325761984; root 4.5825757i there
    tau = 0.4325761984
    rs = exact_roots(scalar(-2.0, -5.0, tau), fmax=2.0)
    top = rs.roots[np.argmax(rs.roots.real)]
    assert abs(top - 4.5825757j) < 1e-7
    assert np.isclose(top.imag, np.sqrt(21.0), atol=1e-8)   # omega = sqrt(b^2 - a^2)
    assert not rs.stable
    assert exact_roots(scalar(-2.0, -5.0, 0.99 * tau), fmax=2.0).stable
    assert not exact_roots(scalar(-2.0, -5.0, 1.01 * tau), fmax=2.0).stable


def hayes_boundary(a):
    """b on the Hayes boundary (tau = 1): b = -sqrt(xi^2 + a^2), xi in (0, pi), xi = a tan xi."""
    xi = np.pi / 2 if a == 0 else brentq(lambda x: x * np.cos(x) - a * np.sin(x), 1e-9, np.pi - 1e-9)
    return -np.hypot(xi, a)


@pytest.mark.parametrize("a", [0.0, 0.5, -1.0, -3.0])
def test_hayes_boundary(a):
    b = hayes_boundary(a)
    assert exact_roots(scalar(a, b * 0.995, 1.0), fmax=1.0).stable
    assert not exact_roots(scalar(a, b * 1.005, 1.0), fmax=1.0).stable
    on = exact_roots(scalar(a, b, 1.0), fmax=1.0)
    assert np.min(np.abs(on.roots.real)) < 1e-9                   # a root on the axis
    # the other two conditions: a < 1 and a + b < 0
    assert not exact_roots(scalar(a, -a + 0.05, 1.0), fmax=1.0).stable


def test_double_root_at_zero():
    # x' = x - x(t - 1): double root at 0, found only to ~sqrt(eps): reported once, mult 2
    rs = exact_roots(scalar(1.0, -1.0, 1.0), fmax=4.0)
    zero = np.flatnonzero(np.abs(rs.roots) < 1e-6)
    assert zero.size == 1
    assert rs.multiplicities[zero[0]] == 2
    assert rs.count_matches
    assert count_in_box(scalar(1.0, -1.0, 1.0), (-1e-3, 1e-3, -1e-3, 1e-3)) == 2
    assert not rs.stable
    others = np.delete(rs.roots, zero)
    expected = lambert_roots(1.0, -1.0, 1.0, rs.box)
    expected = expected[np.abs(expected) > 1e-6]
    assert len(others) == len(expected)
    assert all(np.min(np.abs(others - z)) < 1e-9 * abs(z) for z in expected)


def test_only_root_double_and_spurious_collocation_eigenvalues():
    # x1' = -x2(t - 1), x2' = 0: det M = s^2, the only root is 0 (double); the collocation of
    # the generator has many other (spurious) eigenvalues, none may be reported
    e = engine(np.eye(2), np.zeros((2, 2)), [[1.0], [0.0]], [("x1", "d")], {"d": 1.0})
    lam = collocation_eigenvalues(e, 20)
    spurious = lam[(np.abs(lam) > 1.0) & (np.abs(lam.imag) < 40) & (lam.real > -60)]
    assert spurious.size >= 4
    rs = exact_roots(e, fmax=5.0)
    assert len(rs.roots) == 1 and abs(rs.roots[0]) < 1e-6
    assert rs.multiplicities[0] == 2
    assert rs.certified_count == 2 and rs.count_matches


@pytest.mark.parametrize("a", [0.5, 3.0])
def test_chugging_limit(a):
    # theta s + 1 + a e^{-s tau} = 0 (DOMAIN.md section 4): alpha = 1/theta, beta = a/theta
    theta = 2e-3
    alpha, beta = 1 / theta, a / theta
    e = lambda tau: scalar(-1.0, -a, tau, d=theta)
    if a <= 1:
        for tau in (1e-3, 1e-2, 0.1):
            assert exact_roots(e(tau), fmax=200.0).stable
        return
    tau_star = np.arccos(-alpha / beta) / np.sqrt(beta ** 2 - alpha ** 2)
    fmax = 1.1 * np.sqrt(beta ** 2 - alpha ** 2) / (2 * np.pi)
    assert exact_roots(e(0.97 * tau_star), fmax=fmax).stable
    assert not exact_roots(e(1.03 * tau_star), fmax=fmax).stable
    on = exact_roots(e(tau_star), fmax=fmax)
    top = on.roots[np.argmax(on.roots.real)]
    assert abs(top.real) < 1e-6 * abs(top)
    assert np.isclose(top.imag, np.sqrt(beta ** 2 - alpha ** 2), rtol=1e-9)


def neutral_engine(h):
    # x' = -x + y, 0 = -y + h y(t - 1) + x:  det M = (s + 1)(1 - h e^{-s}) - 1
    return engine([[1, 0], [0, 0]], [[1, -1], [-1, 1]], [[0.0], [-h]], [("x1", "d")], {"d": 1.0})


@pytest.mark.parametrize("h", [0.5, 1.5])
def test_neutral_ddae(h):
    info = neutral_check(neutral_engine(h))
    assert info.neutral and info.index_one
    assert np.isclose(info.radius, h) and np.isclose(info.radius_bound, h)
    assert info.strongly_stable == (h < 1)
    rs = exact_roots(neutral_engine(h), fmax=4.0)
    assert rs.count_matches
    # the root chain: 1 - h e^{-s} ~ 0 for |s| large -> Re s -> ln h
    far = rs.roots[rs.roots.imag > 12]
    assert far.size >= 2 and np.all(np.abs(far.real - np.log(h)) < 0.02)
    s = rs.roots
    assert np.all(np.abs((s + 1) * (1 - h * np.exp(-s)) - 1) < 1e-11 * (1 + np.abs(s)))
    # f(0) = -h < 0 < f(3): a real root in (0, 3) (brentq), so unstable either way
    f = lambda x: (x + 1) * (1 - h * np.exp(-x)) - 1
    r = brentq(f, 0.0, 3.0)
    assert np.min(np.abs(rs.roots - r)) < 1e-10
    assert not rs.stable


def test_nilpotent_difference_operator_is_not_neutral():
    # 0 = -y + x(t - 1) (transport), x' = -x + 0.5 y(t - 0.5): delayed y in an algebraic row,
    # but the difference operator y(t) = ... has no y(t - tau) term
    e = engine([[1, 0], [0, 0]], [[1, 0], [0, 1]], [[0.0, -0.5], [-1.0, 0.0]],
               [("x0", "a"), ("x1", "b")], {"a": 1.0, "b": 0.5})
    info = neutral_check(e)
    assert not info.neutral and info.strongly_stable
    rs = exact_roots(e, fmax=3.0)
    # det M = s + 1 - 0.5 e^{-1.5 s}: scalar equation with a = -1, b = 0.5, tau = 1.5
    expected = lambert_roots(-1.0, 0.5, 1.5, rs.box)
    assert rs.count_matches and len(rs.roots) == len(expected)
    assert rs.sigma_max_proven


def random_engine(n, L, seed, algebraic=0):
    rng = np.random.default_rng(seed)
    d = rng.uniform(0.005, 0.05, n)
    d[:algebraic] = 0.0
    B = np.eye(n) + 0.3 * rng.standard_normal((n, n)) / np.sqrt(n)
    C = np.zeros((n, L))
    for l in range(L):
        C[rng.choice(n, 3, replace=False), l] = 0.5 * rng.standard_normal(3)
    names = tuple(f"x{i}" for i in range(n))
    links = [(names[i], f"t{l}") for l, i in enumerate(rng.choice(n, L, replace=False))]
    delays = {f"t{l}": float(rng.uniform(0.002, 0.03)) for l in range(L)}
    return Engine(name="random", variables=names, inputs=(), equations=names, D=np.diag(d), B=B,
                  C=C, E=np.zeros((n, 0)), links=links, delays=delays)


@pytest.mark.parametrize("n", [20, 53])          # 2 and 4 blocks of the back-substitution
def test_low_rank_evaluator_matches_dense(n):
    e = random_engine(n, 4, 3, algebraic=3)
    s = np.array([1 + 2j, -300 + 100j, 50 + 370j, -900 - 5j, 0.1j])
    fast = CH.LowRank(e)
    assert fast.ok
    ph1, t1, tp1 = fast(s, second=True)
    ph2, t2 = CH.phase_and_t(e, s, False)
    M, M1, M2 = R.characteristic_derivatives(e, s)
    X1, X2 = np.linalg.solve(M, M1), np.linalg.solve(M, M2)
    tp2 = np.trace(X2, axis1=1, axis2=2) - np.einsum("pij,pji->p", X1, X1)
    dphi = np.angle(np.exp(1j * (np.diff(ph1) - np.diff(ph2))))
    assert np.all(np.abs(dphi) < 1e-9)
    assert np.allclose(t1, t2, rtol=1e-9)
    assert np.allclose(tp1, tp2, rtol=1e-8)


def test_random_system_count_certified():
    e = random_engine(20, 4, 5, algebraic=2)
    rs = exact_roots(e, fmax=40.0)
    assert rs.count_matches and rs.certified_count == rs.expected_count()
    assert np.all(rs.residuals < 1e-12)
    # every root is a root: det M changes sign of... check directly the smallest singular value
    sv = np.linalg.svd(e.characteristic_matrix(rs.roots), compute_uv=False)
    assert np.all(sv[:, -1] < 1e-9 * sv[:, 0])


def test_bad_band_is_an_input_error():
    with pytest.raises(InputError):
        exact_roots(scalar(0.0, -1.0, 1.0), fmax=0.0)
    with pytest.raises(InputError):
        exact_roots(scalar(0.0, -1.0, 1.0), fmax=5.0, band=-1)


@pytest.mark.parametrize("a, b, tau", [(0.0, -1.0, 1.0), (-1.0, -3.0, 0.7)])
def test_subdivision_search_recovers_roots_a_coarse_collocation_misses(a, b, tau):
    # degree 2 (doubled once to 4) gives 5 eigenvalues, at most 3 with Im >= 0, for 5-7 roots:
    # the count disagrees, and the subdivided box search has to find the rest
    rs = exact_roots(scalar(a, b, tau), fmax=6.0, nodes=2)
    expected = lambert_roots(a, b, tau, rs.box)
    assert len(expected) > 3
    assert rs.count_matches and len(rs.roots) == len(expected)
    for z in expected:
        assert np.min(np.abs(rs.roots - z)) < 1e-9 * max(1, abs(z))


# --- robust Newton, trustworthy range, box edges, exact stability ------------------------------
STAGED = Path(__file__).resolve().parents[1] / "engines" / "staged_combustion.yaml"


def test_newton_at_the_issue_root_converges_to_the_simple_root():
    # the issue: from -304.84 the multiplicity estimate -t^2/t' rounds to 3 near a simple root and
    # the modified Newton cycles; a plain (proven-multiplicity-only) Newton reaches -313.8104
    if not STAGED.exists():
        pytest.skip("engines/staged_combustion.yaml does not exist")
    from selector.model import load_engine
    e = load_engine(STAGED)
    r, ok, res = R.newton_refine(e, [-304.8422672281948, -310.0])
    assert ok.all() and np.allclose(r, -313.8104, atol=1e-4)
    # independently: M(r) is singular (smallest singular value ~ 0 against the largest)
    sv = np.linalg.svd(e.characteristic_matrix(r.real), compute_uv=False)
    assert np.all(sv[:, -1] < 1e-12 * sv[:, 0])
    # the premise (so the test is not empty): the first plain step lands at -326.8, where the
    # estimate -t^2/t' rounds to 3 although the only root near is simple
    t0, _ = CH.t_terms(e, np.array([-304.8422672281948 + 0j]))
    s1 = -304.8422672281948 - 1 / t0
    t, tp = CH.t_terms(e, s1)
    assert abs(s1[0] + 326.78) < 0.01 and round(float((-t * t / tp)[0].real)) == 3


def test_newton_takes_a_proven_multiplicity():
    # x' = x - x(t - 1): det M = s - 1 + e^{-s} = s^2/2 - ...: double root at 0
    e = scalar(1.0, -1.0, 1.0)
    r, ok, _ = R.newton_refine(e, [0.4 + 0.3j, -0.5])
    assert ok.all() and np.all(np.abs(r) < 1e-7)


def test_no_overflow_far_left():
    # |Re s| tau = 1e4: e^{-s tau} would overflow; the scaled evaluation does not
    e = scalar(-1.0, -0.5, 5.0)
    with np.errstate(over="raise"):
        be = R.backward_error(e, np.array([-2000.0 + 3j, -1.0 + 0j]))
        phase, t = CH.phase_and_t(e, np.array([-2000.0 + 3j]), False)
    assert np.all(np.isfinite(be)) and np.isfinite(phase).all() and np.isfinite(t).all()
    # t = d log det M / ds is unchanged by the scaling: M'/M = (1 - 2.5 E)/(s + 1 + 0.5 E),
    # E = e^{-5 s}; divided through by E (e^{5 s} underflows to 0 here, nothing overflows)
    s = -2000.0 + 3j
    expected = (np.exp(5 * s) - 2.5) / ((s + 1) * np.exp(5 * s) + 0.5)
    assert np.isclose(t[0], expected, rtol=1e-12)


def test_long_delay_limits_the_box_and_says_so():
    # x' = -x - 0.5 x(t - 5): default left edge -20 fmax = -20 would need |Re s| tau = 100
    a, b, tau = -1.0, -0.5, 5.0
    rs = exact_roots(scalar(a, b, tau), fmax=1.0)
    assert np.isclose(rs.box[0], -R.driver.SIGMA_TAU_MAX / tau)
    assert any("left edge Re s = -8 1/s instead of -20" in w for w in rs.warnings)
    expected = lambert_roots(a, b, tau, rs.box)
    assert rs.count_matches and len(rs.roots) == len(expected)
    for z in expected:
        assert np.min(np.abs(rs.roots - z)) < 1e-9 * max(1, abs(z))
    assert np.all(rs.residuals < 1e-12) and rs.stable


def test_band_too_dense_for_the_collocation_is_a_one_line_error():
    from selector.errors import NumericalError
    with pytest.raises(NumericalError) as exc:
        exact_roots(scalar(-1.0, -0.5, 20.0), fmax=50.0)
    msg = str(exc.value)
    assert "\n" not in msg and "delay 'tau' (20 s)" in msg and "narrow the band" in msg


@pytest.mark.parametrize("band", [1e6, 1e308])
def test_a_huge_band_factor_is_a_one_line_error_not_an_overflow(band):
    # 1e308 * fmax overflows to inf: the message must still be formatted (it was int(inf))
    from selector.errors import NumericalError
    with pytest.raises(NumericalError) as exc:
        exact_roots(scalar(-1.0, -0.5, 0.01), fmax=50.0, band=band)
    assert "\n" not in str(exc.value) and "narrow the band" in str(exc.value)


def test_box_edge_moved_off_a_root_is_reported():
    a, b, tau = -0.5, -1.0, 1.0
    roots = lambert_roots(a, b, tau, (-40.0, 10.0, 30.0))
    z = roots[np.argsort(roots.real)][0]                    # put the left edge on a root
    rs = exact_roots(scalar(a, b, tau), fmax=4.0, sigma_min=z.real)
    moved = [w for w in rs.warnings if "left edge moved" in w]
    assert len(moved) == 1 and f"{z.real:.6g}" in moved[0]
    assert rs.box[0] < z.real and rs.count_matches
    assert np.min(np.abs(rs.roots - z)) < 1e-9 * abs(z)
    clean = exact_roots(scalar(a, b, tau), fmax=4.0)
    assert not any("moved" in w for w in clean.warnings)


@pytest.mark.parametrize("a, b, tau", [(0.0, -1.0, 1.0), (0.5, -2.0, 0.3), (-1.0, 2.0, 0.5),
                                       (1.0, -2.0, 0.2), (0.3, 0.5, 1.2), (0.5, -0.2, 1.0)])
def test_exact_stability_against_lambert_w(a, b, tau):
    k = np.arange(-40, 41)
    s = a + lambertw(b * tau * np.exp(-a * tau), k) / tau
    rhp = s[s.real >= 0]
    st = R.exact_stability(scalar(a, b, tau))
    assert st.certified and st.stable == (rhp.size == 0)
    assert st.rhp_count == rhp.size
    if rhp.size:
        top = rhp[np.argmax(rhp.real)]
        assert np.min(np.abs(st.rhp_roots - (top.conjugate() if top.imag < 0 else top))) < 1e-9
        assert st.warning.startswith(f"exact model is UNSTABLE ({rhp.size} root(s) with Re s >= 0")
        assert "formal measure" in st.warning
    else:
        assert st.warning is None


@pytest.mark.parametrize("a", [0.0, -1.0])
def test_exact_stability_hayes(a):
    b = hayes_boundary(a)
    assert R.exact_stability(scalar(a, b * 0.99, 1.0)).stable is True
    st = R.exact_stability(scalar(a, b * 1.01, 1.0))
    assert st.stable is False and st.rhp_count == 2 and st.warning


def test_exact_stability_of_the_bundled_engines():
    root = Path(__file__).resolve().parents[1] / "engines"
    from selector.model import load_engine
    for path in sorted(root.glob("*.yaml")):
        e = load_engine(path)
        st = R.exact_stability(e)
        rs = exact_roots(e, 50.0)
        assert st.certified and st.stable == rs.stable and st.warning is None
