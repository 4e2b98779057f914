""""Proven minimal", checked by an oracle of the tests' own (``tests/oracle.py``).

The selector's headline minima -- gas generator 6 states, staged engine 7, staged with ``+Bw``
(max order 2) 6, multi-chamber at 20 % 8 -- are re-derived here without the selector's search or
evaluator: every combination below the claimed cost is solved in full (``numpy.linalg.solve``
of ``M(jw) = jw D + B + C diag(F) S`` per combination and frequency, the approximants from their
own formulas) and shown to exceed the tolerance at a point of the scoring grid, and the claimed
set itself is shown to meet the tolerance on that grid and on a 20x denser one.

First the oracle's own parts are checked against things it does not compute: the paper's
tables of coefficients, ``scipy.interpolate.pade``, the closed-form gain of a one-equation
engine, and a second way to count rows.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from numpy.polynomial import polynomial as npoly
from scipy.interpolate import pade

from oracle import (Factor, Oracle, closed_form_factors, count_below, pade_coefficients,
                    paynter_polynomial, rows_below, sample_level, scoring_grid)
from selector.approximants import candidates
from selector.model import load_engine
from selector.model.engine import Channel, Engine
from selector.selection import Problem, select
from selector.selection.evaluate import band_grid
from selector.spec import ScoringSpec

ROOT = Path(__file__).resolve().parents[1]
PI2 = math.pi ** 2


def _engine(name):
    return load_engine(ROOT / "engines" / f"{name}.yaml")


def _cost(oracle, rows):
    return np.sum([c[np.asarray(rows)[:, i]] for i, c in enumerate(oracle.costs)], axis=0)


def _monic(c):
    c = np.asarray(c, float)
    return c / c[-1]


# --- the oracle's parts ------------------------------------------------------------------------
def test_grid_is_the_selectors_to_the_last_bit():
    """A failure witness is a point of the selector's own scoring grid."""
    for fmax in (50.0, 7.3, 1e-3, 2000.0):
        assert np.array_equal(scoring_grid(fmax), band_grid(fmax))
    assert len(scoring_grid(50.0)) == 747            # 500 + 250, fmax shared, none merged else


def test_factors_reproduce_the_papers_tables():
    """shared/DOMAIN.md section 2: paper Tables 1 and 2 (monic forms), and the aliases."""
    f = {n: fac for fac in closed_form_factors(6) for n in fac.names}
    np.testing.assert_allclose(_monic(f["P2,2"].num), [12, -6, 1])
    np.testing.assert_allclose(_monic(f["P2,2"].den), [12, 6, 1])
    np.testing.assert_allclose(-_monic(f["P3,3"].num), [120, -60, 12, -1])
    np.testing.assert_allclose(_monic(f["P3,3"].den), [120, 60, 12, 1])
    np.testing.assert_allclose(_monic(f["P4,4"].den), [1680, 840, 180, 20, 1])
    np.testing.assert_allclose(_monic(f["Pi2,2"].num), [PI2, -0.5 * PI2, 1])
    np.testing.assert_allclose(-_monic(f["Pi3,3"].num), [8 * PI2, -4 * PI2, 8, -1])
    np.testing.assert_allclose(_monic(f["Pi4,4"].den), [9 * PI2 ** 2, 4.5 * PI2 ** 2, 10 * PI2,
                                                        1.125 * PI2, 1])
    np.testing.assert_allclose(f["Pi0,2"].den, [1, 1, 4 / PI2])
    np.testing.assert_allclose(f["Pi0,3"].den, [1, 1, 4 / PI2, 1 / PI2])
    np.testing.assert_allclose(f["Pi0,4"].den, [1, 1, 40 / (9 * PI2), 1 / PI2,
                                                16 / (9 * PI2 ** 2)])
    assert set(f["P1,1"].names) == {"P1,1", "T1,1", "Pi1,1", "R1(P1,1)"}
    assert f["T0,1"] is f["Pi0,1"] is f["R1(T0,1)"] is f["P0,1"]
    np.testing.assert_allclose(f["R3(T0,2)"].den, npoly.polypow([1, 1 / 3, 1 / 18], 3))
    assert f["R3(T0,2)"].order == 6 and f["R2(P1,1)"].order == 2


@pytest.mark.parametrize("m, n", [(m, n) for n in range(1, 7) for m in range(n + 1)])
def test_factorial_pade_formula_equals_scipy(m, n):
    """The factorial formula against scipy's Pade from the Taylor series of e^{-z}."""
    taylor = [(-1) ** k / math.factorial(k) for k in range(m + n + 1)]
    p, q = pade(taylor, n, m)                  # numerator degree m, denominator n (descending)
    num, den = pade_coefficients(m, n)
    scale = q.coeffs[-1]
    np.testing.assert_allclose(num, p.coeffs[::-1] / scale, rtol=1e-9, atol=1e-13)
    np.testing.assert_allclose(den, q.coeffs[::-1] / scale, rtol=1e-9, atol=1e-13)


def test_every_factor_approximates_the_delay_at_low_frequency():
    """F(0) = 1 and F'(0) = -1 (like e^{-z}); Pade's error is of order m + n + 1."""
    x = 1e-2
    for fac in closed_form_factors(6):
        if fac.name == "none":
            continue
        assert fac.num[0] == 1 and fac.den[0] == 1
        d1 = (fac.num[1] if len(fac.num) > 1 else 0.0) - fac.den[1]    # F'(0)
        assert d1 == pytest.approx(-1.0, abs=1e-12), fac.name
    for m, n in [(1, 1), (2, 3), (3, 3)]:
        fac = Factor("P", n, *map(tuple, pade_coefficients(m, n)))
        err = abs(fac.at(x) - np.exp(-1j * x))
        exact = (math.factorial(m) * math.factorial(n) / (math.factorial(m + n)
                 * math.factorial(m + n + 1))) * x ** (m + n + 1)
        assert err == pytest.approx(exact, rel=0.05)


def test_paynter_polynomial_degrees():
    for n in range(1, 7):
        p = paynter_polynomial(n)
        assert len(p) == n + 1 and p[-1] > 0 and p[0] == 1 and p[1] == 1


def test_factors_are_exactly_the_selectors_candidates():
    """The oracle offers the same functions the selector does (checked by value, not name):
    one to one, same order, same names and aliases."""
    mine = closed_form_factors(6)
    x = np.linspace(0.0, 12.0, 301)
    theirs = candidates(6)
    assert len(mine) == len(theirs) == 55
    for a in theirs:
        same = [f for f in mine if np.allclose(f.at(x), a.response(x), rtol=1e-10, atol=1e-13)]
        assert len(same) == 1, a.name
        assert same[0].order == a.order and set(same[0].names) == {a.name, *a.aliases}


def _one_equation_engine(a=30.0, b=20.0, tau=0.01):
    """``x' + a x + b x(t - tau) = u``: ``W(jw) = 1 / (jw + a + b F(jw tau))``."""
    return Engine("one", ("x",), ("u",), ("x",), D=[[1.0]], B=[[a]], C=[[b]], E=[[1.0]],
                  links=[("x", "d")], delays={"d": tau},
                  channels={"W": Channel("W", "x", "u")})


def test_gains_and_metric_against_the_closed_form():
    a, b, tau = 30.0, 20.0, 0.01
    o = Oracle(_one_equation_engine(a, b, tau), 50.0, 0.05)
    w = 2 * np.pi * o.f_hz
    We = 1 / (1j * w + a + b * np.exp(-1j * w * tau))
    np.testing.assert_allclose(o.We[:, 0], We, rtol=1e-12)
    for name in ("none", "P1,1", "T0,3"):
        row = o.index({"d": name})
        fac = o.factors[0][row[0]]
        Wa = 1 / (1j * w + a + b * fac.at(w * tau))
        e = np.abs(np.abs(Wa) - np.abs(We)) / np.abs(We)
        got = o.errors(row[None], np.arange(len(w)))[0, :, 0]
        np.testing.assert_allclose(got, e, rtol=1e-8, atol=1e-12)
        assert o.max_error(row)[0] == pytest.approx(e.max(), rel=1e-10)
    oc = Oracle(_one_equation_engine(a, b, tau), 50.0, 0.05, metric="complex", floor=0.5)
    row = oc.index({"d": "none"})
    Wa = 1 / (1j * w + a + b)
    d = np.maximum(np.abs(We), 0.5 * np.abs(We).max())
    np.testing.assert_allclose(oc.errors(row[None], np.arange(len(w)))[0, :, 0],
                               np.abs(Wa - We) / d, rtol=1e-9)


def test_refutation_finds_a_witness_exactly_when_a_row_fails():
    """On the one-equation engine: the refuted rows are those whose closed-form error exceeds
    the tolerance somewhere on the grid, each at a grid point where it does."""
    a, b, tau, tol = 30.0, 20.0, 0.01, 0.002
    o = Oracle(_one_equation_engine(a, b, tau), 50.0, tol)
    w = 2 * np.pi * o.f_hz
    We = 1 / (1j * w + a + b * np.exp(-1j * w * tau))
    rows = np.arange(len(o.factors[0]))[:, None]
    r = o.refute(rows, n_witnesses=2)
    for c, fac in enumerate(o.factors[0]):
        e = np.abs(np.abs(1 / (1j * w + a + b * fac.at(w * tau))) - np.abs(We)) / np.abs(We)
        assert (r.witness[c] >= 0) == (e.max() > tol), fac.name
        if r.witness[c] >= 0:
            assert e[r.witness[c]] > tol
    assert 0 < len(r.passing) < len(rows)


def test_enumeration_counts_twice():
    """Rows below a bound: built slot by slot, counted by a generating function, distinct."""
    costs = [np.array([0, 1, 2, 2, 3]), np.array([0, 2, 4]), np.array([0, 1, 1])]
    for bound in range(0, 12):
        rows = rows_below(costs, bound)
        assert len(rows) == count_below(costs, bound)
        assert len({tuple(r) for r in rows}) == len(rows)
        assert np.all(np.sum([c[rows[:, i]] for i, c in enumerate(costs)], axis=0) < bound)
    brute = sum(1 for i in range(5) for j in range(3) for k in range(3)
                if costs[0][i] + costs[1][j] + costs[2][k] < 5)
    assert count_below(costs, 5) == brute
    rng = np.random.default_rng(0)
    s = sample_level(costs, 4, 3000, rng)
    assert np.all(np.sum([c[s[:, i]] for i, c in enumerate(costs)], axis=0) == 4)
    # uniform among the rows of level 4
    level = [tuple(r) for r in rows_below(costs, 5)
             if sum(c[r[i]] for i, c in enumerate(costs)) == 4]
    counts = np.array([sum(1 for r in map(tuple, s) if r == t) for t in level])
    assert counts.min() > 0.6 * 3000 / len(level) and counts.max() < 1.4 * 3000 / len(level)


# --- the headline minima -----------------------------------------------------------------------
def _prove(eng, spec, sel, oracle, *, level_too=True, rows=None):
    """The oracle's proof that ``sel`` (the selector's answer) is minimal.

    Every row below its cost (or the given ``rows``) fails at a grid point; its own set meets
    the tolerance on the grid and on a 20x denser grid, at the error the selector reports; with
    ``level_too``, every other set of its cost passes the grid with a larger error than the
    selector's (so its pick among them is the best).  Returns the refutation and the rows."""
    K = sel.added_states
    assert sel.feasible and sel.proven and sel.lower_bound == K
    if rows is None:
        rows = rows_below(oracle.costs, K + 1 if level_too else K)
    cost = _cost(oracle, rows)
    r = oracle.refute(rows)
    below = cost < K
    cheaper = rows[below & (r.witness < 0)]
    assert not len(cheaper), f"a cheaper set passes: {cheaper[:3]}"
    assert np.all(r.error_at_witness[below] > spec.tolerance)
    # a few refuted rows again, on the whole grid: their maximum is at least the witness's
    rng = np.random.default_rng(7)
    for i in rng.choice(np.flatnonzero(below), size=min(20, int(below.sum())), replace=False):
        assert oracle.max_error(rows[i])[0] >= r.error_at_witness[i] * (1 - 1e-12)
    row = oracle.index(sel.names)
    grid_max, _ = oracle.max_error(row)
    f = np.union1d(oracle.f_hz, np.linspace(spec.fmax / 15000, spec.fmax, 15000))
    dense = Oracle(eng, spec.fmax, spec.tolerance, metric=spec.metric, floor=spec.floor,
                   f_hz=f, factors=oracle.factors)
    dense_max, _ = dense.max_error(row)
    assert grid_max <= dense_max <= spec.tolerance
    assert sel.max_error == pytest.approx(dense_max, rel=2e-3)
    if level_too:
        level = np.flatnonzero((cost == K) & (r.witness < 0))
        mine = np.flatnonzero(np.all(rows == row, axis=1))
        assert len(mine) == 1 and mine[0] in level
        others = [oracle.max_error(rows[i])[0] for i in level if i != mine[0]]
        assert all(e > sel.max_error for e in others)
    return r, rows


def test_gas_generator_six_states_is_minimal():
    eng = _engine("gas_generator")
    spec = ScoringSpec.for_engine(eng)
    sel = select(eng, spec, comparisons=None)
    o = Oracle(eng, spec.fmax, spec.tolerance)
    assert sel.added_states == 6                     # the claim (README, results/)
    r, rows = _prove(eng, spec, sel, o)
    assert len(rows) == 214 and np.sum(_cost(o, rows) < 6) == 106


@pytest.mark.slow
def test_staged_engine_seven_states_is_minimal():
    """All 50,758 rows of levels 0-7 (the level scan's count, README): the 17,746 below 7
    states fail, and of level 7 the selector's set has the smallest error."""
    eng = _engine("staged_combustion")
    spec = ScoringSpec.for_engine(eng)
    sel = select(eng, spec, comparisons=None)
    o = Oracle(eng, spec.fmax, spec.tolerance)
    assert sel.added_states == 7                     # the claim (the engine file, README)
    assert count_below(o.costs, 8) == 50758
    r, rows = _prove(eng, spec, sel, o)
    assert len(rows) == 50758 and np.sum(_cost(o, rows) < 7) == 17746


@pytest.mark.slow
def test_staged_engine_with_weighted_fits_six_states_is_minimal():
    """``+Bw``, max order 2: the closed forms from the oracle's formulas, the selector's
    engine-weighted fits evaluated here from their coefficients (the fits themselves are the
    selector's: what is checked is that no set of the offered candidates below 6 states
    passes)."""
    eng = _engine("staged_combustion")
    spec = ScoringSpec.for_engine(eng, max_order=2, families="+Bw")
    sel = select(eng, spec, comparisons=None)
    P = Problem(eng, spec)
    closed = closed_form_factors(2)
    x = np.linspace(0.0, 12.0, 301)
    per_slot = []
    for s, cands in zip(P.slots, P.slot_candidates):
        fits = [a for a in cands if a.family == "Bw"]
        assert fits and len(cands) == len(closed) + len(fits)
        for a in cands:
            if a.family != "Bw":               # the closed forms are the oracle's own
                assert sum(np.allclose(f.at(x), a.response(x), rtol=1e-10, atol=1e-13)
                           for f in closed) == 1
        per_slot.append(closed + tuple(Factor(a.name, a.order, tuple(a.num), tuple(a.den))
                                       for a in fits))
    o = Oracle(eng, spec.fmax, spec.tolerance, factors=per_slot)
    assert [n for n, _ in o.slots] == [s.label for s in P.slots]
    assert sel.added_states == 6 and any(n.startswith("Bw") for n in sel.names.values())
    r, rows = _prove(eng, spec, sel, o)
    assert np.sum(_cost(o, rows) < 6) == count_below(o.costs, 6) == 16610


#: An 8-state set of the multi-chamber engine at 20 % (the upper-bound search's answer, README
#: "Scale"; 13.59 %): the oracle checks that it passes, whoever found it.
MULTI_8 = {"tauAr": "P1,1", "tauA": "P2,2", "tauBr": "P1,1", "tauB": "Pi2,2"}


@pytest.mark.slow
def test_multi_chamber_eight_states_at_20_percent_partial():
    """PARTIAL, by design: the 9,012,848 rows below 8 states are too many for full 54 x 54
    solves in a test (about 0.1 ms each on this machine: 15 minutes or more).  Checked: an
    8-state set passes (on the grid and a denser one, at the error the selector computes for
    it); EVERY row of levels 0-5 (235,656) fails; 1,500 rows drawn uniformly from each of
    levels 6 and 7 fail."""
    eng = _engine("multi_chamber")
    spec = ScoringSpec.for_engine(eng, tolerance=0.2)
    o = Oracle(eng, spec.fmax, spec.tolerance)
    names = {d: MULTI_8.get(d, "none") for d, _ in o.slots}
    assert int(_cost(o, o.index(names)[None])[0]) == 8
    error = float(Problem(eng, spec).score(names)[1].max())     # the selector's refined error
    assert count_below(o.costs, 8) == 9012848
    rows = rows_below(o.costs, 6)
    assert len(rows) == 235656
    rng = np.random.default_rng(2026)
    rows = np.concatenate([rows, sample_level(o.costs, 6, 1500, rng),
                           sample_level(o.costs, 7, 1500, rng)])
    _prove(eng, spec, _Claimed(names, error, 8), o, level_too=False, rows=rows)


class _Claimed:
    """A set whose minimality is the claim under test: its names, error and cost, with the
    claim as its lower bound."""

    def __init__(self, names, max_error, cost):
        self.names, self.max_error, self.feasible = dict(names), float(max_error), True
        self.added_states = self.lower_bound = cost
        self.proven = True


def test_oracle_rejects_a_claim_one_state_too_high():
    """The oracle can fail: claiming 7 states minimal on the gas generator (the minimum is 6),
    the refutation of every row below 7 leaves 6-state sets passing, the selector's among
    them, and the proof fails on them."""
    eng = _engine("gas_generator")
    spec = ScoringSpec.for_engine(eng)
    sel = select(eng, spec, comparisons=None)
    o = Oracle(eng, spec.fmax, spec.tolerance)
    rows = rows_below(o.costs, 7)
    r = o.refute(rows)
    assert len(r.passing) > 0 and set(_cost(o, rows[r.passing])) == {6}
    assert any(np.array_equal(rows[i], o.index(sel.names)) for i in r.passing)
    with pytest.raises(AssertionError, match="a cheaper set passes"):
        _prove(eng, spec, _Claimed(sel.names, sel.max_error, 7), o, level_too=False)
