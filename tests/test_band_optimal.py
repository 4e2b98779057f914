"""Band-optimal approximants Bm,n (issue 8).

Oracles are independent of the fit: python-control's ``control.pade`` (peer library), the
paper's Tables 1-2 for Paynter (closed forms quoted in ../shared/DOMAIN.md §2), errors recomputed
here with ``np.unwrap`` on a dense grid from ``Approximant.response`` (not from
``band_errors``), and the Chebyshev alternation theorem for the all-pass minimax.
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from selector.approximants import approximant
from selector.approximants.band import (MIN_DAMPING, band_errors, band_label, band_optimal,
                                        clear_caches, compare_band, fit_band, fit_counts,
                                        round_band)
from selector.approximants.band.starts import pade as start_pade, paynter as start_paynter
from selector.errors import InputError

PI2 = np.pi ** 2


def dense(band):
    return np.linspace(0.0, band, 40001)


def peer_errors(F, x):
    """(max unwrapped phase error rad, max |F - e^{-jx}|) of sampled F(jx), F(0) = 1."""
    return (float(np.max(np.abs(np.unwrap(np.angle(F)) + x))),
            float(np.max(np.abs(F - np.exp(-1j * x)))))


def desc_errors(num_desc, den_desc, band):
    x = dense(band)
    return peer_errors(np.polyval(num_desc, 1j * x) / np.polyval(den_desc, 1j * x), x)


def pade_errors(m, n, band):
    num, den = control.pade(1.0, n, m)     # peer: T, den degree, num degree; descending
    return desc_errors(num, den, band)


# Paynter, paper Table 2 (monic, descending) and Table 1 (ascending)
PAYNTER_ALLPASS = {
    2: ([1, -0.5 * PI2, PI2], [1, 0.5 * PI2, PI2]),
    4: ([1, -1.125 * PI2, 10 * PI2, -4.5 * PI2 ** 2, 9 * PI2 ** 2],
        [1, 1.125 * PI2, 10 * PI2, 4.5 * PI2 ** 2, 9 * PI2 ** 2]),
}
PAYNTER_LOWPASS_ASC = {3: [1, 1, 4 / PI2, 1 / PI2], 4: [1, 1, 40 / (9 * PI2), 1 / PI2,
                                                       16 / (9 * PI2 ** 2)]}


def b_errors(m, n, band):
    """Errors of the Approximant object (selector.approximants evaluation), dense grid."""
    a = band_optimal(m, n, band)
    x = dense(band)
    return peer_errors(a.response(x), x)


# --- the Padé / Paynter starts are the published functions ----------------------------------

@pytest.mark.parametrize("m,n", [(0, 1), (1, 1), (1, 2), (2, 2), (3, 4), (5, 6), (6, 6)])
def test_pade_start_matches_control_pade(m, n):
    num, den = start_pade(m, n)
    pnum, pden = control.pade(1.0, n, m)
    scale = pden[-1]                         # make the peer's constant term 1
    np.testing.assert_allclose(num[::-1], np.asarray(pnum) / scale, rtol=1e-12)
    np.testing.assert_allclose(den[::-1], np.asarray(pden) / scale, rtol=1e-12)


def test_paynter_starts_match_paper_tables():
    for n, (tn, td) in PAYNTER_ALLPASS.items():
        num, den = start_paynter(n, n)
        np.testing.assert_allclose(num[::-1] * td[-1], tn, rtol=1e-12)
        np.testing.assert_allclose(den[::-1] * td[-1], td, rtol=1e-12)
    for n, d in PAYNTER_LOWPASS_ASC.items():
        num, den = start_paynter(0, n)
        np.testing.assert_allclose(den, d, rtol=1e-12)
        assert list(num) == [1.0]


# --- accuracy on a wide band: beats Padé and Paynter by a margin --------------------------------

@pytest.mark.parametrize("n,band,factor", [(2, 6.0, 0.5), (4, 10.0, 0.2)])
def test_allpass_beats_pade_and_paynter_on_wide_band(n, band, factor):
    b_phase, _ = b_errors(n, n, band)
    p_phase, _ = pade_errors(n, n, band)
    pi_phase, _ = desc_errors(*PAYNTER_ALLPASS[n], band)
    assert b_phase < factor * p_phase
    assert b_phase < 0.5 * pi_phase


@pytest.mark.parametrize("m,n,band,factor", [(3, 4, 10.0, 0.5), (5, 6, 12.0, 0.1),
                                             (0, 3, 4.0, 0.8)])
def test_lowpass_beats_pade_on_wide_band(m, n, band, factor):
    _, b_abs = b_errors(m, n, band)
    _, p_abs = pade_errors(m, n, band)
    assert b_abs < factor * p_abs
    if m == 0:
        x = dense(band)
        d = PAYNTER_LOWPASS_ASC[n]
        _, pi_abs = peer_errors(1 / np.polyval(d[::-1], 1j * x), x)
        assert b_abs < factor * pi_abs


@pytest.mark.parametrize("n", [1, 2, 3, 4])
@pytest.mark.parametrize("band", [3.0, 8.0])
def test_allpass_beats_best_of_pade_paynter_wherever_pade_is_inaccurate(n, band):
    p_phase, _ = pade_errors(n, n, band)
    if p_phase < math.radians(0.01):
        pytest.skip("band inside Padé's accurate range")
    pi = start_paynter(n, n)
    pi_phase, _ = desc_errors(pi[0][::-1], pi[1][::-1], band)
    b_phase, _ = b_errors(n, n, band)
    assert b_phase < min(p_phase, pi_phase) * (1 - 1e-3)


@pytest.mark.parametrize("n,band", [(2, 0.5), (3, 1.0)])
def test_narrow_band_never_worse_than_pade(n, band):
    p_phase, _ = pade_errors(n, n, band)
    b_phase, _ = b_errors(n, n, band)
    assert b_phase <= p_phase * (1 + 1e-6) + 1e-14


@pytest.mark.parametrize("n,band", [(2, 6.0), (3, 6.0), (4, 10.0)])
def test_allpass_fit_equioscillates(n, band):
    """Chebyshev alternation: the minimax phase error reaches its maximum with alternating
    sign at n + 1 points of (0, band] (n free coefficients)."""
    x = np.linspace(0.0, band, 200001)
    e = np.unwrap(np.angle(band_optimal(n, n, band).response(x))) + x
    a = np.abs(e)
    inner = np.where((a[1:-1] >= a[:-2]) & (a[1:-1] >= a[2:]))[0] + 1
    ext = e[np.r_[inner, len(x) - 1]]
    ext = ext[np.abs(ext) >= (1 - 2e-3) * a.max()]
    signs = np.sign(ext)
    alternations = 1 + np.count_nonzero(signs[1:] != signs[:-1])
    assert alternations >= n + 1


def test_reported_error_matches_independent_evaluation():
    for m, n, band in [(2, 2, 6.0), (3, 4, 10.0)]:
        fit = fit_band(m, n, band)
        phase, absolute = b_errors(m, n, band)
        reported = phase if m == n else absolute
        assert fit.error == pytest.approx(reported, rel=1e-4)
        assert fit.error <= fit.start_error


# --- structure: stable, F(0) = 1, all-pass, reproducible ---------------------------------------

FITTED = [(2, 2, 6.0), (4, 4, 10.0), (3, 4, 10.0), (5, 6, 12.0), (0, 3, 4.0), (1, 1, 12.0),
          (2, 2, 12.0), (6, 6, 12.0)]


@pytest.mark.parametrize("m,n,band", FITTED)
def test_fitted_denominator_is_hurwitz_and_static_gain_is_one(m, n, band):
    a = band_optimal(m, n, band)
    poles = control.tf(a.num[::-1], a.den[::-1]).poles()     # peer root finder on the tf
    assert len(poles) == n
    assert np.all(poles.real < 0)
    # damping floor: unless a start already had less (Paynter of high order), >= MIN_DAMPING
    assert np.min(-poles.real / np.abs(poles)) >= MIN_DAMPING * (1 - 1e-9)
    assert a(0.0) == 1.0 and a.num[0] == 1.0 and a.den[0] == 1.0
    assert a.rhp_poles == 0
    A, B, C, D = a.state_space(0.01)
    assert np.max(np.linalg.eigvals(A).real) < 0


@pytest.mark.parametrize("n,band", [(2, 6.0), (4, 10.0), (6, 12.0)])
def test_allpass_has_unit_modulus(n, band):
    a = band_optimal(n, n, band)
    x = np.linspace(0.0, 5 * band, 5001)
    np.testing.assert_allclose(np.abs(a.response(x)), 1.0, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(a.num, a.den * (-1.0) ** np.arange(n + 1))
    assert a.is_allpass


def test_fit_is_reproducible(monkeypatch):
    first = fit_band(3, 4, 10.0)
    clear_caches()
    monkeypatch.setenv("SELECTOR_CACHE_DIR", "off")     # a refit, not a read-back
    second = fit_band(3, 4, 10.0)
    assert second is not first and fit_counts().fitted >= 1
    np.testing.assert_array_equal(first.num, second.num)
    np.testing.assert_array_equal(first.den, second.den)
    assert first.error == second.error


def test_fits_are_cached_and_named_with_the_band():
    band = 2 * np.pi * 50 * 0.011          # the paper's tau22 at fmax = 50 Hz
    assert round_band(band) == 3.456 and band_label(band) == "3.456"
    assert band_label(10.05) == "10.05" and band_label(12.0) == "12"
    a = approximant("B2,2", band=band)
    assert a.name == "B2,2@3.456" and a.family == "B" and a.order == 2
    assert approximant("B2,2@3.456") is a   # same rounded band: no refit, same object
    assert fit_band(2, 2, 3.4561) is fit_band(2, 2, band)


@pytest.mark.parametrize("args", [(3, 2, 5.0), (-1, 2, 5.0), (0, 11, 5.0), (1, 2, 0.0),
                                  (1, 2, -3.0), (1, 2, float("nan")), (1, 2, "wide")])
def test_bad_input_is_a_one_line_input_error(args):
    with pytest.raises(InputError) as exc:
        fit_band(*args)
    assert "\n" not in str(exc.value) and "B" in str(exc.value)


# --- comparison rows for `select-approximants table ... --families B` ------------------------

def test_compare_band_rows():
    rows = compare_band(2, 6.0)
    names = [r.name for r in rows]
    assert names == ["P0,2", "Pi0,2", "B0,2@6", "P1,2", "B1,2@6", "P2,2", "Pi2,2", "B2,2@6"]
    by = {r.name: r for r in rows}
    p_phase, p_abs = pade_errors(2, 2, 6.0)
    assert by["P2,2"].phase_deg == pytest.approx(math.degrees(p_phase), rel=1e-6)
    assert by["P2,2"].amplitude < 1e-12 and by["B2,2@6"].amplitude < 1e-12
    assert by["P2,2"].rhp_zeros == 2 and by["B2,2@6"].rhp_poles == 0
    assert by["B2,2@6"].phase_deg < 0.5 * by["P2,2"].phase_deg
    _, p12_abs = pade_errors(1, 2, 6.0)
    assert by["P1,2"].absolute == pytest.approx(p12_abs, rel=1e-6)
    assert by["B1,2@6"].absolute <= by["P1,2"].absolute


def test_band_errors_closed_form_first_order():
    # P1,1: arg F = -2 atan(x/2), |F| = 1;  T0,1: |F| = 1/sqrt(1+x^2), arg F = -atan x
    e = band_errors([1, -0.5], [1, 0.5], 3.0)
    assert e.phase == pytest.approx(3.0 - 2 * math.atan(1.5), rel=1e-12)
    assert e.amplitude < 1e-15
    e = band_errors([1], [1, 1], 2.0)
    assert e.amplitude == pytest.approx(1 - 1 / math.sqrt(5), rel=1e-12)
    assert e.phase == pytest.approx(2.0 - math.atan(2.0), rel=1e-12)


def test_lowpass_error_does_not_grow_with_order_where_taylor_start_is_unstable():
    # P0,n = T0,n has right-half-plane poles for n >= 5 (DOMAIN.md §2), so it cannot start
    # the fit; the stable B0,n must still improve with n and beat the (unstable) Padé error.
    errs = [fit_band(0, n, 1.0).error for n in range(1, 7)]
    assert all(b <= a * (1 + 1e-9) for a, b in zip(errs, errs[1:]))
    for n in (5, 6):
        pnum, pden = control.pade(1.0, n, 0)
        assert np.max(np.roots(pden).real) > 0          # the peer's P0,n is unstable
        _, p_abs = desc_errors(pnum, pden, 1.0)
        _, b_abs = b_errors(0, n, 1.0)
        assert b_abs < p_abs


# --- properties over random bands: never worse than the closed forms, stable, damped ---------

def _poles_ok(a, starts_damping):
    poles = control.tf(a.num[::-1], a.den[::-1]).poles()
    zeta = np.min(-poles.real / np.abs(poles))
    return len(poles) == a.order and zeta >= min(MIN_DAMPING, 0.5 * starts_damping) * (1 - 1e-9)


@settings(max_examples=12, deadline=None, derandomize=True)
@given(n=st.integers(1, 4), band=st.floats(0.3, 12.0))
def test_allpass_property(n, band):
    band = round_band(band)
    p_phase, _ = pade_errors(n, n, band)                          # peer: control.pade
    pi = start_paynter(n, n)
    pi_phase, _ = desc_errors(pi[0][::-1], pi[1][::-1], band)
    b_phase, _ = b_errors(n, n, band)
    best = min(p_phase, pi_phase)
    assert b_phase <= best * (1 + 1e-6) + 1e-13
    if p_phase > math.radians(0.01):                              # outside Padé's good range
        assert b_phase < best * (1 - 1e-3)
    pd = np.roots(pi[1][::-1])
    assert _poles_ok(band_optimal(n, n, band), np.min(-pd.real / np.abs(pd)))


@settings(max_examples=12, deadline=None, derandomize=True)
@given(n=st.integers(2, 4), band=st.floats(0.3, 12.0), low=st.booleans())
def test_lowpass_property(n, band, low):
    band = round_band(band)
    m = 0 if low else n - 1
    _, p_abs = pade_errors(m, n, band)
    refs = [p_abs]
    if m == 0:
        d = PAYNTER_LOWPASS_ASC.get(n)
        d = d if d is not None else start_paynter(0, n)[1]
        x = dense(band)
        refs.append(peer_errors(1 / np.polyval(np.asarray(d)[::-1], 1j * x), x)[1])
    _, b_abs = b_errors(m, n, band)
    assert b_abs <= min(refs) * (1 + 1e-6) + 1e-13
    if p_abs > 1e-4:
        assert b_abs < min(refs) * (1 - 1e-3)
    dens = [np.asarray(control.pade(1.0, n, m)[1])] + \
        ([np.asarray(start_paynter(0, n)[1])[::-1]] if m == 0 else [])
    zetas = [np.min(-r.real / np.abs(r)) for r in map(np.roots, dens)]
    assert _poles_ok(band_optimal(m, n, band), min(zetas))
