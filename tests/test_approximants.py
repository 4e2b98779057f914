"""Coefficients, names and evaluation of the approximant families (issue 2).

Oracles: the paper's Tables 1-2, python-control's tests and ``control.pade`` itself,
ControlSystems.jl / MATLAB / nengolib values quoted in REFERENCES.md, closed forms.
"""

import cmath
import math
from fractions import Fraction

import control
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from selector.approximants import approximant, candidates, evaluate, families, rational
from selector.approximants.names import family_members
from selector.errors import InputError, SelectorError

PI = math.pi


def asc(name):
    a = approximant(name)
    return a.num, a.den


# --- paper Table 1: Paynter Pi0,n --------------------------------------------------------------
@pytest.mark.parametrize("n, den", [
    (1, [1, 1]),
    (2, [1, 1, 4 / PI**2]),
    (3, [1, 1, 4 / PI**2, 1 / PI**2]),
    (4, [1, 1, 40 / (9 * PI**2), 1 / PI**2, 16 / (9 * PI**4)]),
])
def test_paper_table1_paynter_pi0n(n, den):
    num, d = asc(f"Pi0,{n}")
    np.testing.assert_array_equal(num, [1.0])
    np.testing.assert_allclose(d, den, rtol=4e-16, atol=0)


# --- paper Table 2, monic forms (descending in the paper; here ascending / leading coeff) ------
TABLE2 = {
    "P1,1": ([1, -0.5], [1, 0.5]),
    "P2,2": ([12, -6, 1], [12, 6, 1]),
    "P3,3": ([120, -60, 12, -1], [120, 60, 12, 1]),
    "P4,4": ([1680, -840, 180, -20, 1], [1680, 840, 180, 20, 1]),
    "Pi1,1": ([1, -0.5], [1, 0.5]),
    "Pi2,2": ([PI**2, -0.5 * PI**2, 1], [PI**2, 0.5 * PI**2, 1]),
    "Pi3,3": ([8 * PI**2, -4 * PI**2, 8, -1], [8 * PI**2, 4 * PI**2, 8, 1]),
    "Pi4,4": ([9 * PI**4, -4.5 * PI**4, 10 * PI**2, -1.125 * PI**2, 1],
              [9 * PI**4, 4.5 * PI**4, 10 * PI**2, 1.125 * PI**2, 1]),
}


@pytest.mark.parametrize("name", sorted(TABLE2))
def test_paper_table2_monic(name):
    num, den = asc(name)
    tnum, tden = (np.array(v, float) for v in TABLE2[name])
    lead = den[-1] / tden[-1]             # the paper's forms are scaled copies of den[0] == 1
    np.testing.assert_allclose(den / lead, tden, rtol=1e-15)
    np.testing.assert_allclose(num / lead, tnum, rtol=1e-15)


# --- python-control delay_test.py table (T = 1, descending) ------------------------------------
CONTROL_TABLE = [
    (1, 1, [1, 2], [-1, 2]), (1, 0, [1, 1], [1]), (2, 2, [1, 6, 12], [1, -6, 12]),
    (2, 1, [1, 4, 6], [-2, 6]), (3, 3, [1, 12, 60, 120], [-1, 12, -60, 120]),
    (3, 2, [1, 9, 36, 60], [3, -24, 60]), (4, 4, [1, 20, 180, 840, 1680], [1, -20, 180, -840, 1680]),
    (4, 3, [1, 16, 120, 480, 840], [-4, 60, -360, 840]),
    (5, 5, [1, 30, 420, 3360, 15120, 30240], [-1, 30, -420, 3360, -15120, 30240]),
    (5, 4, [1, 25, 300, 2100, 8400, 15120], [5, -120, 1260, -6720, 15120]),
]


@pytest.mark.parametrize("n, m, den, num", CONTROL_TABLE)
def test_python_control_table(n, m, den, num):
    a = approximant(f"P{m},{n}")
    lead = a.den[-1]
    np.testing.assert_allclose(a.den[::-1] / lead, den, rtol=1e-15)
    np.testing.assert_allclose(a.num[::-1] / lead, num, rtol=1e-15)


@pytest.mark.parametrize("tau", [1e-3, 0.011, 0.8, 3.0])
def test_control_pade_peer_all_orders(tau):
    """control.pade(T, n, m) and Pm,n(s T) are the same function for 0 <= m <= n <= 10."""
    w = np.array([0.1, 1.0, 3.0]) / tau
    for n in range(1, 11):
        for m in range(n + 1):
            cnum, cden = control.pade(tau, n, m)
            a = approximant(f"P{m},{n}")
            # coefficient of s^k: c_k tau^k, made monic like control's denominator
            t = tau ** np.arange(n + 1)
            lead = a.den[-1] * t[-1]
            np.testing.assert_allclose((a.den * t)[::-1] / lead, cden, rtol=1e-12)
            np.testing.assert_allclose((a.num * t[: m + 1])[::-1] / lead, cnum, rtol=1e-12,
                                       atol=1e-300)
            ref = np.polyval(cnum, 1j * w) / np.polyval(cden, 1j * w)
            np.testing.assert_allclose(a.response(w * tau), ref, rtol=1e-10)


def test_controlsystems_jl_pade_accuracy():
    """ControlSystems.jl: |pade(0.8, n)(i) - e^{-0.8 i}| below the published bounds."""
    bounds = [0.05, 1e-3, 1e-5, 1e-7, 1e-11, 1e-14]
    for n, bound in enumerate(bounds, start=1):
        err = abs(approximant(f"P{n},{n}")(0.8j) - cmath.exp(-0.8j))
        assert err < bound, (n, err)


def test_controlsystems_jl_pade_2_5():
    a = approximant("P2,5")
    t = 1.5 ** np.arange(6)
    np.testing.assert_allclose((a.num * t[:3])[::-1],
                               [0.05357142857142857, -0.42857142857142855, 1.0], rtol=1e-14)
    np.testing.assert_allclose((a.den * t)[::-1],
                               [0.0030133928571428573, 0.03013392857142857, 0.1607142857142857,
                                0.5357142857142857, 1.0714285714285714, 1.0], rtol=1e-14)


def test_matlab_pade_doc_example():
    a = approximant("P2,2")
    t = 1.8 ** np.arange(3)
    lead = a.den[2] * t[2]
    np.testing.assert_allclose((a.num * t)[::-1] / lead, [1, -3.3333, 3.7037], atol=5e-5)
    np.testing.assert_allclose((a.den * t)[::-1] / lead, [1, 3.3333, 3.7037], atol=5e-5)


@pytest.mark.parametrize("q, err", [(5, 0.066858), (6, 0.007035), (7, 0.000476)])
def test_nengolib_pade_error(q, err):
    a = approximant(f"P{q - 1},{q}")
    got = abs(a(2j * PI) - cmath.exp(-2j * PI))
    assert got == pytest.approx(err, abs=5e-7)      # quoted to 6 decimals


# --- exactness to order 20 -----------------------------------------------------------------------
def test_pade_coefficients_exact_order_20():
    """Ratio recursion den_{k+1}/den_k = (n-k)/((m+n-k)(k+1)) evaluated in exact integers."""
    for m, n in [(20, 20), (7, 20), (0, 20), (19, 20)]:
        num, den = asc(f"P{m},{n}")
        d, b = [Fraction(1)], [Fraction(1)]
        for k in range(n):
            d.append(d[-1] * Fraction(n - k, (m + n - k) * (k + 1)))
        for k in range(m):
            b.append(-b[-1] * Fraction(m - k, (m + n - k) * (k + 1)))
        assert list(den) == [float(v) for v in d]      # correctly rounded: bitwise equal
        assert list(num) == [float(v) for v in b]


def test_taylor_and_chain_coefficients_exact():
    assert list(asc("T0,20")[1]) == [1 / math.factorial(k) if k < 2 else
                                     float(Fraction(1, math.factorial(k))) for k in range(21)]
    num, den = asc("T20,20")
    assert list(den) == [float(Fraction(1, 2**k * math.factorial(k))) for k in range(21)]
    assert list(num) == [float(Fraction((-1) ** k, 2**k * math.factorial(k))) for k in range(21)]
    # (1 + z/k)^k by the binomial theorem
    k = 17
    assert list(asc(f"R{k}(T0,1)")[1]) == [float(Fraction(math.comb(k, j), k**j)) for j in range(k + 1)]
    # (1 - z/2k)^k / (1 + z/2k)^k
    num, den = asc(f"R{k}(P1,1)")
    assert list(den) == [float(Fraction(math.comb(k, j), (2 * k) ** j)) for j in range(k + 1)]
    assert list(num) == [float(Fraction((-1) ** j * math.comb(k, j), (2 * k) ** j)) for j in range(k + 1)]


def test_paynter_high_order_against_float_products():
    """Pi0,n from eq. (12) multiplied out in float by numpy agrees to a few ulp (n <= 20)."""
    for n in (5, 10, 19, 20):
        kc, ks = (n // 2, n // 2 - 1) if n % 2 == 0 else ((n - 1) // 2, (n - 1) // 2)
        ch = np.array([1.0])
        for i in range(1, kc + 1):
            ch = np.polymul(ch, [4 / ((2 * i - 1) ** 2 * PI**2), 0, 1])   # descending
        sh = np.array([1.0, 0.0])
        for i in range(1, ks + 1):
            sh = np.polymul(sh, [1 / (i * i * PI**2), 0, 1])
        ref = np.polyadd(ch, sh)[::-1]
        np.testing.assert_allclose(approximant(f"Pi0,{n}").den, ref, rtol=1e-14)
        half = ref / 2.0 ** np.arange(n + 1)
        np.testing.assert_allclose(approximant(f"Pi{n},{n}").den, half, rtol=1e-14)


# --- all-pass, chains --------------------------------------------------------------------------
def test_allpass_families_unit_modulus():
    x = np.linspace(0, 60, 601)
    for n in range(1, 21):
        for name in (f"P{n},{n}", f"T{n},{n}", f"Pi{n},{n}", f"R{n}(P1,1)"):
            a = approximant(name)
            assert a.is_allpass, name
            np.testing.assert_allclose(np.abs(a.response(x)), 1.0, rtol=0, atol=2e-14)
    for name in ("T0,3", "P2,3", "Pi0,4", "R3(T0,1)", "R2(T0,2)"):
        assert not approximant(name).is_allpass


@pytest.mark.parametrize("elem, power, coef", [("T0,1", 1, 0.5), ("P1,1", 2, 1 / 12),
                                               ("T0,2", 2, 1 / 6)])
def test_chain_limit_rate(elem, power, coef):
    """Rk(.) -> e^{-z}; log-error k^power |R_k e^z - 1| -> coef |z|^(power+1) (series of log F)."""
    z = 0.3j
    errs = []
    for k in (5, 10, 20):
        a = approximant(f"R{k}({elem})")
        errs.append(abs(a(z) * cmath.exp(z) - 1))
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] * 20**power == pytest.approx(coef * abs(z) ** (power + 1), rel=0.02)


# --- names, aliases, candidates ------------------------------------------------------------------
def test_aliases_share_keys():
    groups = [("P1,1", "T1,1", "Pi1,1", "R1(P1,1)"), ("T0,1", "P0,1", "Pi0,1", "R1(T0,1)"),
              ("T0,2", "R1(T0,2)", "P0,2"), ("T0,7", "P0,7")]
    for g in groups:
        assert len({approximant(n).key for n in g}) == 1, g
    distinct = ["P2,2", "T2,2", "Pi2,2", "R2(P1,1)", "T0,2", "Pi0,2", "R2(T0,1)", "P1,2"]
    assert len({approximant(n).key for n in distinct}) == len(distinct)


def test_candidates_distinct_and_canonical():
    c = candidates(6)
    names = [a.name for a in c]
    assert names[0] == "none"
    assert len({a.key for a in c}) == len(c)
    assert [a.order for a in c] == sorted(a.order for a in c)
    assert "P1,1" in names and "T1,1" not in names and "Pi1,1" not in names
    assert "T0,1" in names and "P0,1" not in names and "Pi0,1" not in names
    assert "R1(T0,2)" not in names and "P0,3" not in names
    assert set(approximant("P1,1").aliases) == {"T1,1", "Pi1,1", "R1(P1,1)"}
    # count: none + T0 6 + P (n=1..6: n m-values each, m=0 duplicate of T0) 21 + Tn 5 + Pi0 5
    #        + Pin 5 + R(T0,1) 5 + R(T0,2) 2 + R(P1,1) 5
    assert len(c) == 1 + 6 + 21 + 5 + 5 + 5 + 5 + 2 + 5
    only = candidates(4, families=["Pi0", "R(P1,1)"])
    assert [a.name for a in only] == ["Pi0,1", "R1(P1,1)", "Pi0,2", "R2(P1,1)", "Pi0,3",
                                      "R3(P1,1)", "Pi0,4", "R4(P1,1)"]
    assert tuple(families) == families()
    # a second method: every member of every family built by name, the first of each function kept
    # (candidates skips building the aliases it has met; its objects are the cached ones)
    first = {}
    for fam in families:
        for name in family_members(fam, 6):
            first.setdefault(approximant(name).key, approximant(name))
    assert sorted(first.values(), key=lambda a: a.order) == list(c)
    assert all(a is approximant(a.name) for a in c)


@pytest.mark.parametrize("bad", ["P3,2", "Q1,1", "T1,2", "Pi1,3", "R0(T0,1)", "R2(P2,2)", "P1,",
                                 "", "P0,0", "B1,2"])
def test_bad_names_one_line_error(bad):
    with pytest.raises(InputError) as exc:
        approximant(bad)
    msg = str(exc.value)
    # one line, naming the spelling given, and saying what is valid (a band for a Bm,n)
    assert "\n" not in msg and f"'{bad}'" in msg
    assert ("needs a band" in msg) if bad.startswith("B") else ("valid spellings" in msg)
    assert isinstance(exc.value, SelectorError)


def test_spelling_is_lenient():
    assert approximant(" p2, 2 ") is approximant("P2,2")
    assert approximant("pi0,3").name == "Pi0,3"
    assert approximant("Π2,2").name == "Pi2,2"
    assert approximant("r3(p1,1)").name == "R3(P1,1)"
    assert approximant("R3(T0,2)").order == 6


def test_bad_family_filter():
    with pytest.raises(InputError, match="valid families"):
        candidates(3, families=["Padé"])


def test_rational_constructor_validates():
    a = rational("fit", [1, -0.5], [1, 0.5])
    assert a.key == approximant("P1,1").key and a.family == "custom"
    with pytest.raises(InputError, match="den\\[0\\]"):
        rational("bad", [1], [2, 1])
    with pytest.raises(InputError, match="improper"):
        rational("bad", [1, 1, 1], [1, 1])
    with pytest.raises(InputError, match="sections"):
        rational("bad", [1], [1, 1], sections=[([1.0], [1.0, 2.0])])


# --- evaluation --------------------------------------------------------------------------------
def _exact_value(num, den, x: Fraction):
    """Exact num(jx)/den(jx) of float coefficients, as a Python complex."""
    def ev(c):
        re = im = Fraction(0)
        for k, ck in enumerate(c):
            term = Fraction(ck) * x**k
            r = k % 4
            if r == 0: re += term
            elif r == 1: im += term
            elif r == 2: re -= term
            else: im -= term
        return re, im
    a, b = ev(num)
    c, d = ev(den)
    q = c * c + d * d
    return complex(float((a * c + b * d) / q), float((b * c - a * d) / q))


@pytest.mark.parametrize("name", ["P10,10", "Pi10,10", "R10(T0,2)", "P20,20", "Pi20,20",
                                  "T0,20", "P3,17", "R20(P1,1)"])
def test_evaluation_accurate_high_order(name):
    a = approximant(name)
    xs = [Fraction(k, 4) for k in range(0, 121, 7)]
    ref = np.array([_exact_value(a.num, a.den, x) for x in xs])
    got = a.response(np.array([float(x) for x in xs]))
    np.testing.assert_allclose(got, ref, rtol=1e-12)
    np.testing.assert_allclose(evaluate([a, "none"], [float(x) for x in xs])[0], ref, rtol=1e-12)


def test_evaluate_matrix_shape():
    aps = candidates(3)
    x = np.linspace(0, 5, 7)
    F = evaluate(aps, x)
    assert F.shape == (len(aps), 7)
    for i, a in enumerate(aps):
        np.testing.assert_allclose(F[i], np.polyval(a.num[::-1], 1j * x) / np.polyval(a.den[::-1], 1j * x),
                                   rtol=1e-13)


ALL = [a.name for a in candidates(12)]


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(ALL), st.floats(-30, 30), st.floats(-30, 30))
def test_unit_dc_gain_and_conjugate_symmetry(name, re, im):
    a = approximant(name)
    assert a(0.0) == pytest.approx(1.0, abs=1e-15)
    z = complex(re, im)
    assert a(np.conj(z)) == pytest.approx(np.conj(a(z)), rel=1e-12, abs=1e-300)


@settings(max_examples=40, deadline=None)
@given(st.sampled_from(ALL), st.floats(1e-4, 10.0))
def test_poles_scale_with_tau(name, tau):
    a = approximant(name)
    np.testing.assert_allclose(a.poles(tau) * tau, a.poles(1.0), rtol=1e-14)
    if a.order:
        assert np.all(np.abs(np.polyval(a.den[::-1], a.poles(1.0))) <
                      1e-9 * np.polyval(np.abs(a.den[::-1]), np.abs(a.poles(1.0))))


def test_library_approximants_unpickle_as_the_cached_object_others_by_value():
    """A batch's results hold one object per library function (they travel by name); fitted
    and custom functions travel by value and keep their coefficients."""
    import pickle
    from selector.approximants.core import Approximant
    for name in ("P2,2", "T0,3", "Pi2,2", "R3(P1,1)", "none"):
        a = approximant(name)
        assert pickle.loads(pickle.dumps(a)) is a
        assert len(pickle.dumps(a)) < 100                 # a name, not the coefficients
    fitted = approximant("B1,2@3")
    back = pickle.loads(pickle.dumps(fitted))
    assert back == fitted and np.array_equal(back.num, fitted.num) and \
        np.array_equal(back.den, fitted.den)
    # a custom function spelled like a library one is not replaced by it
    own = Approximant(name="P2,2", family="custom", order=1, m=0, num=[1.0], den=[1.0, 0.5])
    back = pickle.loads(pickle.dumps(own))
    assert back is not approximant("P2,2") and back.den.tolist() == [1.0, 0.5]
