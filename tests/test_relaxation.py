"""The LP relaxation's lower bound (selector.selection.relaxation) against brute force.

Every bound is checked against an independent minimum: all combinations enumerated and scored
on the full grid by the evaluator (``max_errors``), the cheapest with every grid error within
the tolerance.  The relaxation uses only necessary conditions at grid frequencies, so its bound
may never exceed that minimum (nor, a fortiori, the minimum of the refined errors).  The
remainder bound is checked on its own against gains from the full ``N x N`` solve
(``naive_gains``), a second method.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from selector.model import load_engine
from selector.selection.evaluate import naive_gains
from selector.selection.problem import Problem
from selector.selection.relaxation import NAME, RelaxationBound, _expansion, _layout, \
    relaxation_bound
from selector.spec import ScoringSpec
from synthetic import synthetic_engine


def _problem(engine, tol, metric, **kw):
    spec = ScoringSpec.for_engine(engine, fmax=50.0, tolerance=tol, metric=metric,
                                  stability=False, **kw)
    return Problem(engine, spec)


def _brute_minimum(problem) -> float:
    """The fewest added states of a combination within the tolerance at every grid frequency
    (inf: none), by scoring every combination."""
    rows = np.array(list(itertools.product(*(range(len(c)) for c in problem.slot_candidates))))
    mx, _, _ = problem.evaluator.max_errors(rows)
    cost = sum(np.asarray(c)[rows[:, i]] for i, c in enumerate(problem.costs))
    ok = mx <= problem.tolerance
    return float(cost[ok].min()) if ok.any() else np.inf


_ENGINES = {}


def _engine(name):
    if name not in _ENGINES:
        _ENGINES[name] = (synthetic_engine(int(name[1:]), 0, check=False) if name[1:].isdigit()
                          else load_engine(f"engines/{name}.yaml"))
    return _ENGINES[name]


# (engine, max order or None, families or None, tolerance, metric), each with a finite brute-force
# minimum (some combination meets the tolerance) and at most a few thousand combinations
FAST = [("s2", None, None, 0.01, "complex"), ("s2", None, None, 0.01, "modulus"),
        ("s3", 4, "P", 0.05, "modulus")]
# the same and more (several tolerances down to 0.5 %, both metrics; a minimum may be inf)
SLOW = [(n, o, f, tol, m)
        for n, o, f in [("gas_generator", None, None), ("s2", None, None), ("s3", 4, "P"),
                        ("s4", 3, "P"), ("s5", 2, "P"), ("staged_combustion", 2, "P"),
                        ("staged_combustion", 1, None)]
        for tol, m in [(0.05, "modulus"), (0.05, "complex"), (0.02, "complex"),
                       (0.01, "modulus"), (0.005, "modulus"), (0.005, "complex")]]


def _check(name, order, fam, tol, metric):
    kw = {k: v for k, v in (("max_order", order), ("families", fam)) if v is not None}
    p = _problem(_engine(name), tol, metric, **kw)
    got = relaxation_bound(p)
    assert isinstance(got, RelaxationBound)
    brute = _brute_minimum(p)
    if got.infeasible:
        assert brute == np.inf, (name, tol, metric, got)
    else:
        assert got.lower_bound <= brute, (name, tol, metric, got, brute)
        assert got.lower_bound == int(np.ceil(got.optimum - 1e-9 * max(1, abs(got.optimum))))
    return got, brute


@pytest.mark.parametrize("name,order,fam,tol,metric", FAST)
def test_bound_never_exceeds_brute_force(name, order, fam, tol, metric):
    _, brute = _check(name, order, fam, tol, metric)
    assert np.isfinite(brute)                # the case means something


@pytest.mark.slow
@pytest.mark.parametrize("name,order,fam,tol,metric", SLOW)
def test_bound_never_exceeds_brute_force_more(name, order, fam, tol, metric):
    _check(name, order, fam, tol, metric)


def test_bound_is_not_trivial():
    """Somewhere the relaxation proves more than 'nothing cheaper than 0': on the gas
    generator at 1 % (complex metric) the brute-force minimum is 10 states and the bound 3
    (the LP optimum 2.49, from the remainder-bounded disks of a few hundred frequencies)."""
    got, brute = _check("gas_generator", None, None, 0.01, "complex")
    assert np.isfinite(brute)
    assert brute > 0 and got.lower_bound >= 2
    assert got.frequencies > 0 and got.rows > 0 and got.reason.startswith(NAME)
    assert f"{got.frequencies} of {got.grid} frequencies" in got.reason


@pytest.mark.parametrize("metric", ["modulus", "complex"])
@pytest.mark.parametrize("point", ["exact", "centre", "cheapest"])
def test_remainder_bound_holds_against_the_full_solve(metric, point):
    """|W - W1| <= r(combination) at every frequency the relaxation uses, W from the full
    N x N solve: the claim of the module docstring on random combinations."""
    p = _problem(_engine("staged_combustion"), 0.05, metric)
    ev = p.evaluator
    membership, valid, cheapest = _layout(p, ev)
    e = _expansion(ev, membership, valid, p.tolerance, point, cheapest)
    assert e is not None and len(e.fi) > 20
    rng = np.random.default_rng(1)
    f = ev.f_hz[e.fi]
    for _ in range(4):
        row = [int(rng.integers(len(c))) for c in p.slot_candidates]
        W = naive_gains(p.engine, f, p.selection_map(row))
        d = e.d[np.arange(len(p.slots)), row]                    # (ns, nf')
        W1 = e.off - np.einsum("if,ifh->fh", d, e.a)
        if metric == "complex":
            W1 = W1 + ev.We[e.fi]
        r = np.einsum("if,ifh->fh", np.abs(d), e.b)
        assert np.all(np.abs(W - W1) <= r + 1e-12 * np.abs(W)), (row, point)
        # the gain to recover: |W| <= |X| + sum_i |delta_i| (|a_i| + b_i)
        X = e.off + (ev.We[e.fi] if metric == "complex" else 0)
        reach = np.einsum("if,ifh->fh", np.abs(d), np.abs(e.a)) + r
        assert np.all(np.abs(W) <= np.abs(X) + reach + 1e-12 * np.abs(W)), (row, point)
        # and the remainder is not vacuous: the first order is close where r is small
        small = r < 1e-3 * np.abs(W)
        assert small.any()


def test_approximated_reference_is_not_handled():
    p = _problem(_engine("gas_generator"), 0.05, "modulus", reference="pade:4")
    assert relaxation_bound(p) is None


def test_infeasible_only_when_brute_force_agrees():
    """A tolerance no combination meets (max order 1, 0.01 %): the LP is certified infeasible,
    brute force finds nothing either; the bound is then above every combination's cost."""
    p = _problem(_engine("gas_generator"), 1e-4, "complex", max_order=1)
    got = relaxation_bound(p)
    assert _brute_minimum(p) == np.inf
    assert got.infeasible and got.optimum == np.inf
    assert got.lower_bound > sum(max(c) for c in p.costs)
    assert "infeasible" in got.reason


def test_time_limit_is_respected():
    """Cut short, the bound is the last LP's (here none solved: the trivial 0)."""
    p = _problem(_engine("s2"), 0.01, "complex")
    full = relaxation_bound(p)
    got = relaxation_bound(p, time_limit=1e-3)
    assert got.elapsed < 0.5 * full.elapsed + 0.2 and got.rounds <= 1
    assert 0 <= got.lower_bound <= full.lower_bound


def test_a_limit_spent_before_any_expansion_gives_the_trivial_bound():
    """No time at all (a busy machine reaches it with 1 ms): not "does not apply" (None) but
    the bound of no information, the cheapest combination's cost (here 0: every delay can be
    dropped)."""
    p = _problem(_engine("s2"), 0.01, "complex")
    got = relaxation_bound(p, time_limit=0.0)
    assert got is not None and got.lower_bound == 0 and got.rounds == 0
    assert not got.converged and not got.infeasible


def test_auto_reports_the_relaxation_bound_when_it_is_larger():
    """auto cut short (a probe of one row, a budget of three): the exhausted levels prove little,
    the relaxation proves 3 (gas generator, 1 %, complex metric); auto reports it, with its
    reason, and it stays at or below the answer's cost (the brute-force minimum is 10)."""
    from selector.selection.algorithms import Auto, Limits
    p = _problem(_engine("gas_generator"), 0.01, "complex")
    relax = relaxation_bound(p)
    out = Auto(probe_rows=1).run(p, Limits(budget=3))
    assert out.lower_bound >= relax.lower_bound == 3
    assert out.lower_bound_reason.startswith(NAME)
    assert out.feasible and out.lower_bound <= p.cost(out.row)


def test_auto_reports_a_certified_infeasibility():
    """Nothing meets 0.01 % with first-order candidates (brute force agrees): auto beyond its
    probe stops at the relaxation's certificate, infeasible, every level decided."""
    from selector.selection.algorithms import Auto, Limits
    p = _problem(_engine("gas_generator"), 1e-4, "complex", max_order=1)
    relax = relaxation_bound(p)
    assert relax.infeasible and _brute_minimum(p) == np.inf
    out = Auto(probe_rows=1).run(p, Limits(budget=3))
    assert not out.feasible and out.searched_up_to is None and out.stopped_by == "none"
    assert out.lower_bound > sum(max(c) for c in p.costs)
    assert out.lower_bound_reason == relax.reason and "infeasible" in out.lower_bound_reason


def _rows_and_feasible(name, tol, metric):
    """The LP rows the relaxation generates (two rounds of cuts from the cheapest point and
    from the feasible combinations), and every combination within the tolerance on the grid."""
    from selector.selection.relaxation import _expansions, _Relaxation
    p = _problem(_engine(name), tol, metric)
    ev = p.evaluator
    membership, valid, cheapest = _layout(p, ev)
    lp = _Relaxation(p, _expansions(ev, membership, valid, p.tolerance, cheapest, lambda: None))
    lp.add_cuts(lp.lam_of_row(cheapest))
    rows = np.array(list(itertools.product(*(range(len(c)) for c in p.slot_candidates))))
    mx, _, _ = ev.max_errors(rows)
    feasible = rows[mx <= p.tolerance]
    for row in feasible[:: max(1, len(feasible) // 20)]:
        lp.add_cuts(lp.lam_of_row(row))          # rows at points the LP should not cut
    return p, lp, feasible


@pytest.fixture(scope="module")
def s2_rows():
    return _rows_and_feasible("s2", 0.01, "modulus")


def test_every_row_holds_at_every_feasible_combination(s2_rows):
    """The rows are necessary conditions: every combination within the tolerance on the grid
    (brute force) satisfies all of them, whatever point they were generated at."""
    p, lp, feasible = s2_rows
    assert len(lp.A) > 0 and len(feasible) > 0
    A, b = np.array(lp.A), np.array(lp.b)
    lam = np.array([lp.lam_of_row(r) for r in feasible])
    assert np.all(lam @ A.T <= b[None, :] + 1e-9 * np.abs(b)[None, :])


def test_certificate_is_the_solvers_optimum(s2_rows):
    """With the solver's duals, B(mu) is the LP optimum (to the solver's tolerance) and stays at
    or below the cheapest feasible combination's cost."""
    p, lp, feasible = s2_rows
    res = lp.solve(None)
    assert res.status == 0
    got = lp.certified(np.maximum(-res.ineqlin.marginals, 0.0))
    assert abs(got - res.fun) <= 1e-6 * max(1.0, abs(res.fun))
    assert got <= min(p.cost(r) for r in feasible)


@settings(max_examples=25, deadline=None)
@given(st.floats(0.0, 3.0), st.floats(0.0, 10.0), st.integers(0, 2**31))
def test_weak_duality_certificate_never_exceeds_a_feasible_cost(s2_rows, scale, noise, seed):
    """B(mu) <= the cost of every feasible combination for any mu >= 0, not only the solver's
    duals: multipliers around the optimal ones (scaled, perturbed), where B is largest."""
    p, lp, feasible = s2_rows
    res = lp.solve(None)
    rng = np.random.default_rng(seed)
    mu = scale * np.maximum(-res.ineqlin.marginals, 0.0) \
        + noise * rng.random(len(lp.A)) * (rng.random(len(lp.A)) < 0.1)
    cheapest = min(p.cost(r) for r in feasible)
    assert lp.certified(mu) <= cheapest + 1e-9 * max(1.0, cheapest)
