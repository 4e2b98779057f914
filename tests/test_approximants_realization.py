"""State-space realizations and ODE text of the approximants (issue 2)."""

from fractions import Fraction

import control
import numpy as np
import pytest

from selector.approximants import approximant, candidates
from selector.approximants.realization import companion, frequency_response
from selector.errors import InputError

TAU = 1e-3


def _exact_response(a, x):
    """num(jx)/den(jx) of the float coefficients in exact rational arithmetic."""
    def ev(c, xf):
        re = im = Fraction(0)
        for k, ck in enumerate(c):
            t = Fraction(float(ck)) * xf**k
            re, im = (re + t, im) if k % 4 == 0 else (re, im + t) if k % 4 == 1 else \
                     (re - t, im) if k % 4 == 2 else (re, im - t)
        return re, im
    out = []
    for xv in x:
        xf = Fraction(float(xv))
        a_, b_ = ev(a.num, xf)
        c_, d_ = ev(a.den, xf)
        q = c_ * c_ + d_ * d_
        out.append(complex(float((a_ * c_ + b_ * d_) / q), float((b_ * c_ - a_ * d_) / q)))
    return np.array(out)


@pytest.mark.parametrize("name", ["P10,10", "Pi10,10", "R10(T0,2)"])
def test_high_order_frequency_response(name):
    """The issue's requirement: 1e-9 relative on omega*tau in [0, 30] at tau = 1 ms."""
    a = approximant(name)
    A, B, C, D = a.state_space(TAU)
    assert A.shape == (a.order, a.order)
    x = np.linspace(0, 30, 121)
    H = frequency_response(A, B, C, D, 1j * x / TAU)
    ref = _exact_response(a, x)
    assert np.max(np.abs(H - ref) / np.abs(ref)) < 1e-9
    assert np.max(np.abs(A)) * TAU < 300          # entries O(1/tau)


def test_pade_eigenvalues_against_control_pade():
    """Eigenvalues of the cascade vs roots of python-control's [10/10] denominator."""
    a = approximant("P10,10")
    ev = np.linalg.eigvals(a.state_space(TAU)[0])
    # roots in z = s*tau of control's tau = 1 polynomial (well scaled), then / tau
    ref = np.roots(control.pade(1.0, 10, 10)[1]) / TAU
    d = np.abs(ev[:, None] - ref[None, :]).min(axis=1) / np.abs(ev)
    assert d.max() < 1e-8


def test_paynter_eigenvalues_against_numpy_roots():
    a = approximant("Pi10,10")
    ev = np.linalg.eigvals(a.state_space(TAU)[0])
    ref = np.roots(a.den[::-1]) / TAU
    d = np.abs(ev[:, None] - ref[None, :]).min(axis=1) / np.abs(ev)
    assert d.max() < 1e-8


def test_chain_eigenvalues_spectral_scaling():
    """R10(T0,2): poles are 10-fold, s tau = 10(-1 +- j) (roots of 1 + w/10 + w^2/200)."""
    a = approximant("R10(T0,2)")
    pole = 10 * (-1 + 1j) / TAU
    np.testing.assert_allclose(np.sort_complex(a.poles(TAU)),
                               np.sort_complex(np.r_[[pole] * 10, [np.conj(pole)] * 10]), rtol=1e-15)
    A, B, C, D = a.state_space(TAU, spectral=True)
    ev = np.linalg.eigvals(A)
    d = np.minimum(np.abs(ev - pole), np.abs(ev - np.conj(pole))) / abs(pole)
    assert d.max() < 1e-8
    # the similarity is exact: same response as the balanced form
    x = np.linspace(0, 30, 61)
    H = frequency_response(A, B, C, D, 1j * x / TAU)
    assert np.max(np.abs(H - _exact_response(a, x)) / np.abs(H)) < 1e-9
    # balanced form: the Jordan block scatters eigenvalues by ~eps**(1/10), but stays near
    ev0 = np.linalg.eigvals(a.state_space(TAU)[0])
    assert (np.minimum(np.abs(ev0 - pole), np.abs(ev0 - np.conj(pole))) / abs(pole)).max() < 0.1


def test_all_candidates_realize_their_function():
    x = np.array([0.0, 0.3, 1.0, 4.0, 17.0])
    for a in candidates(12):
        A, B, C, D = a.state_space(0.02)
        assert A.shape == (a.order, a.order) and B.shape == (a.order, 1) and C.shape == (1, a.order)
        H = frequency_response(A, B, C, D, 1j * x / 0.02)
        np.testing.assert_allclose(H, _exact_response(a, x), rtol=1e-11, err_msg=a.name)
        # D is F at infinity: num_n/den_n when m == n, else 0
        assert D[0, 0] == pytest.approx(a.num[-1] / a.den[-1] if a.m == a.order else 0.0, abs=1e-14)


def test_python_control_agrees_with_realization():
    a = approximant("Pi3,3")
    A, B, C, D = a.state_space(0.011)
    sys = control.ss(A, B, C, D)
    w = np.array([1.0, 50.0, 300.0])
    np.testing.assert_allclose(sys(1j * w), _exact_response(a, w * 0.011), rtol=1e-12)


def test_companion_form_is_worse_at_high_order():
    """What the cascade is for: tf2ss on P20,20 at tau = 1 ms loses digits."""
    a = approximant("P20,20")
    x = np.linspace(0.5, 30, 40)
    ref = _exact_response(a, x)
    Hc = frequency_response(*companion(a, TAU), 1j * x / TAU)
    H = frequency_response(*a.state_space(TAU), 1j * x / TAU)
    err_c = np.max(np.abs(Hc - ref) / np.abs(ref))
    err = np.max(np.abs(H - ref) / np.abs(ref))
    assert err < 1e-12 and err_c > 100 * err


def test_bad_tau():
    with pytest.raises(InputError):
        approximant("P2,2").state_space(0.0)


def test_ode_text_forms():
    a = approximant("P1,1")
    assert a.ode_text() == "y + 0.5*tau*dy/dt = x - 0.5*tau*dx/dt"
    assert approximant("T0,2").ode_text(x="u", y="v", tau="t1") == \
        "v + t1*dv/dt + 0.5*t1^2*d^2v/dt^2 = u"
    assert approximant("P1,2").ode_text(form="11") == (
        "z_y + 0.666666666667*tau*dz_y/dt + 0.166666666667*tau^2*d^2z_y/dt^2 = x\n"
        "y = z_y - 0.333333333333*tau*dz_y/dt")
    casc = approximant("R3(T0,1)").ode_text(form="cascade", tau=0.03)
    assert casc.splitlines() == ["y_1 + 0.333333333333*0.03*dy_1/dt = x",
                                 "y_2 + 0.333333333333*0.03*dy_2/dt = y_1",
                                 "y + 0.333333333333*0.03*dy/dt = y_2"]
    assert approximant("none").ode_text() == "y = x"
    with pytest.raises(InputError):
        a.ode_text(form="12")
