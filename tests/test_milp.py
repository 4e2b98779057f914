"""The upper-bound search (the package selector.selection.algorithms.milp).

Independent checks:

* on every engine where the exact level scan finishes, the MILP's answer has the level scan's
  cost (the minimum), and ``auto`` with a tiny probe never claims a lower bound above it,
  while a budget of combinations that covers the levels up to ``k`` (counted by
  ``tests/oracle.py``'s generating function) gets it a lower bound of at least ``k + 1``;
* every answer is re-scored here without the search's evaluator: the gains of the exact and of
  the approximated model by :func:`selector.analysis.frequency.gains` (a full solve of
  ``M(jω) X = E`` per frequency) on a dense grid of its own;
* the linear model's coefficients are finite differences of the exact gains (recomputed by
  ``frequency.gains``), its prediction is exact for single changes, and its error on two
  changes is the mixed second difference, small against the changes themselves;
* the no-good path: a proposal the model cannot see fail is cut off and never proposed again.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from selector.analysis.frequency import gains
from selector.model import load_engine
from selector.selection import Problem, select
from selector.selection.algorithms import Auto, Limits, Milp
from selector.selection.algorithms.milp.state import MilpSettings, State
from selector.selection.algorithms.milp.linear import LinearModel
from selector.selection.algorithms.milp.search import (budget_rows, run, start_row,
                                                       uniform_rows, witness)
from selector.selection.algorithms.milp.solve import propose
from selector.spec import ScoringSpec
from synthetic import synthetic_engine

from oracle import count_below

ROOT = Path(__file__).resolve().parents[1]

# the slow cases (level scan and MILP each several seconds) run in `make test-all` and CI
SLOW = pytest.mark.slow
CASES = [("staged_combustion", dict(tolerance=0.1)),
         ("staged_combustion", dict(tolerance=0.05)),
         pytest.param("staged_combustion", dict(tolerance=0.02), marks=SLOW),
         pytest.param("staged_combustion", dict(tolerance=0.05, metric="complex"), marks=SLOW),
         ("staged_combustion", dict(tolerance=0.05, per_link=True)),
         ("gas_generator", dict(tolerance=0.05)),
         ("gas_generator", dict(tolerance=0.02)),
         ("open_cycle", dict(tolerance=0.05)),
         ("open_cycle", dict(tolerance=0.01)),
         ("synthetic-2", dict(tolerance=0.05)),
         ("synthetic-3", dict(tolerance=0.05)),
         ("synthetic-4", dict(tolerance=0.02)),
         ("synthetic-5", dict(tolerance=0.05))]


def _engine(name):
    if name.startswith("synthetic-"):
        return synthetic_engine(int(name.split("-")[1]), 0, check=False)
    return load_engine(ROOT / "engines" / f"{name}.yaml")


def _id(case):
    name, kw = case.values if hasattr(case, "values") else case
    return name + "-" + "-".join(f"{k}={v}" for k, v in kw.items())


def independent_error(engine, spec, selection_map) -> float:
    """Max relative gain error of a selection on a dense grid of its own, by full solves
    (``frequency.gains``), not by the search's low-rank evaluator: ``||W| - |W_e|| / d``
    (modulus) or ``|W - W_e| / d`` (complex), ``d = max(|W_e|, floor * max|W_e|)``."""
    f = np.unique(np.concatenate([np.geomspace(spec.fmax * 1e-3, spec.fmax, 600),
                                  np.linspace(spec.fmax / 2000, spec.fmax, 2000)]))
    We, Wa = gains(engine, f), gains(engine, f, selection_map)
    worst = 0.0
    for ch in We:
        mag = np.abs(We[ch])
        d = np.maximum(mag, spec.floor * mag.max())
        if spec.metric == "modulus":
            e = np.abs(np.abs(Wa[ch]) - mag) / d
        else:
            e = np.abs(Wa[ch] - We[ch]) / d
        worst = max(worst, float(e.max()))
    return worst


def _check_verified(eng, spec, sel):
    """The answer meets the tolerance by an independent evaluation, and its reported (refined)
    maximum is the true maximum: the dense grid finds no more, and nearly as much."""
    e = independent_error(eng, spec, sel.selection_map)
    assert e <= spec.tolerance * (1 + 1e-9)
    assert e <= sel.max_error * (1 + 1e-6)
    assert e >= 0.98 * sel.max_error


@pytest.mark.parametrize("name, kw", CASES, ids=[_id(c) for c in CASES])
def test_milp_answer_equals_the_level_scan(level_scan, name, kw):
    eng = _engine(name)
    ref = level_scan(eng, name, **kw)
    assert ref.feasible and ref.proven
    spec = ScoringSpec.for_engine(eng, **kw)
    sel = select(eng, spec, Milp(), limits=Limits(time_limit=120), comparisons=None)
    assert sel.feasible and sel.added_states == ref.added_states
    # the MILP proves nothing (but that no set costs fewer than 0 states)
    assert sel.lower_bound == 0 and sel.proven == (ref.added_states == 0)
    _check_verified(eng, spec, sel)


@pytest.mark.parametrize("name, kw, below", [
    pytest.param("staged_combustion", dict(tolerance=0.02), 3, marks=pytest.mark.slow),
    ("open_cycle", dict(tolerance=0.01), 1),
    ("open_cycle", dict(tolerance=0.01), 3),
    ("synthetic-5", dict(tolerance=0.05), 3),
    ("synthetic-4", dict(tolerance=0.02), 1)])
def test_auto_lower_bound_never_exceeds_the_minimum(level_scan, name, kw, below):
    """Auto beyond its probe, limited by a budget of combinations instead of seconds (the
    same run on any machine): the budget covers the probe and every row of levels 0..k,
    ``k = minimum - below``, so the exact scans decide at least those levels.  The lower bound
    is then at least ``k + 1`` and at most the level scan's minimum; with ``k`` one below the
    minimum the answer is the minimum, proven; an answer said proven is the minimum."""
    eng = _engine(name)
    ref = level_scan(eng, name, **kw)
    spec = ScoringSpec.for_engine(eng, **kw)
    k = ref.added_states - below
    probe = 50
    budget = count_below(Problem(eng, spec).costs, k + 1) + probe
    sel = select(eng, spec, Auto(probe_rows=probe), limits=Limits(budget=budget),
                 comparisons=None)
    assert k + 1 <= sel.lower_bound <= ref.added_states
    assert sel.feasible and sel.added_states >= ref.added_states
    _check_verified(eng, spec, sel)
    if below == 1:
        assert sel.proven
    if sel.proven:
        assert sel.added_states == sel.lower_bound == ref.added_states


@pytest.mark.slow
@pytest.mark.parametrize("tol", [0.05, 0.02])
def test_multi_chamber_upper_bound_is_verified(tol):
    """Beyond the level scan's reach (13 delays): whatever the MILP returns within a short time
    meets the tolerance by an independent evaluation, at the error it reports."""
    eng = _engine("multi_chamber")
    spec = ScoringSpec.for_engine(eng, tolerance=tol)
    sel = select(eng, spec, Milp(), limits=Limits(time_limit=6), comparisons=None)
    assert sel.feasible and sel.added_states > 0
    _check_verified(eng, spec, sel)


def _search(name, settings=None, **kw):
    eng = _engine(name)
    spec = ScoringSpec.for_engine(eng, **kw)
    P = Problem(eng, spec)
    return eng, spec, P, State(P, 120.0, 0, None, settings or MilpSettings())


@pytest.mark.parametrize("metric", ["modulus", "complex"])
def test_linear_model_is_the_finite_differences_of_the_exact_gains(metric):
    eng, spec, P, S = _search("staged_combustion", tolerance=0.05, metric=metric)
    uniform = uniform_rows(S)
    center = uniform[len(uniform) // 2]                 # a mid-order uniform set
    model = LinearModel(S, center, witness(S, center))
    f = P.f_hz[model.fidx[0]]
    chans = list(P.evaluator.channels)

    def z(row):
        """|W| - |W_e| (modulus) or W - W_e (complex) by full solves, (nf, nch)."""
        We, Wa = gains(eng, f), gains(eng, f, P.selection_map(row))
        if metric == "modulus":
            return np.stack([np.abs(Wa[c]) - np.abs(We[c]) for c in chans], axis=1)
        return np.stack([Wa[c] - We[c] for c in chans], axis=1)

    z0 = z(center)
    scale = np.abs(z0).max()
    np.testing.assert_allclose(model.base[0], z0, rtol=0, atol=1e-8 * scale)
    rng = np.random.default_rng(1)
    sl, ca = np.nonzero(model.avail)
    moved = np.flatnonzero(ca != center[sl])
    singles = []
    for j in rng.choice(moved, size=6, replace=False):
        row = center.copy()
        row[sl[j]] = ca[j]
        zi = z(row)
        singles.append((sl[j], ca[j], zi))
        # the coefficient: a finite difference of the exact gains
        np.testing.assert_allclose(model.delta[0][sl[j], ca[j]], zi - z0, rtol=0,
                                   atol=1e-8 * scale)
        # the prediction of one change is exact
        np.testing.assert_allclose(model.predict_z(row, 0)[0], zi, rtol=0, atol=1e-8 * scale)
    # two changes: the model's error is the mixed second difference, z_ij - z_i - z_j + z_0
    pairs = 0
    for (i, a, zi), (j, b, zj) in zip(singles[:-1], singles[1:]):
        if i == j:
            continue
        row = center.copy()
        row[i], row[j] = a, b
        zij = z(row)
        np.testing.assert_allclose(zij - model.predict_z(row, 0)[0], zij - zi - zj + z0,
                                   rtol=0, atol=1e-8 * scale)
        pairs += 1
    assert pairs >= 2


def test_linear_model_is_first_order_for_close_candidates():
    """Changes between nearly exact candidates (high Padé orders): the interaction of two
    changes is second order, far below either change (a sanity check of the expansion)."""
    eng, spec, P, S = _search("staged_combustion", MilpSettings(probe=0), tolerance=0.05,
                              families="P", max_order=6)      # probe=0: every candidate on offer
    names = [[a.name for a in c] for c in P.slot_candidates]
    center = np.array([n.index("P5,5") for n in names])
    model = LinearModel(S, center, witness(S, center))
    checked = 0
    for i in range(S.n):
        for j in range(i + 1, S.n):
            a, b = names[i].index("P6,6"), names[j].index("P6,6")
            row = center.copy()
            row[i], row[j] = a, b
            e_pred = model.predict_z(row, 0)[0]
            We = gains(eng, P.f_hz[model.fidx[0]])
            Wa = gains(eng, P.f_hz[model.fidx[0]], P.selection_map(row))
            e_true = np.stack([np.abs(Wa[c]) - np.abs(We[c]) for c in P.evaluator.channels], 1)
            change = np.abs(model.delta[0][i, a]).max() + np.abs(model.delta[0][j, b]).max()
            assert change > 0
            assert np.abs(e_true - e_pred).max() <= 0.05 * change
            checked += 1
    assert checked >= 6


def test_no_good_cut_excludes_a_proposal():
    """A proposal cut by a no-good is never proposed again; the next one is no cheaper."""
    eng, spec, P, S = _search("staged_combustion", MilpSettings(gap=0.0), tolerance=0.02)
    center = start_row(S)
    model = LinearModel(S, center, witness(S, center))
    first, _ = propose(S, model, {}, np.inf, S.n, [])
    second, _ = propose(S, model, {}, np.inf, S.n, [first])
    assert not np.array_equal(first, second)
    assert S.row_cost(second) >= S.row_cost(first)      # first was the model's optimum
    third, _ = propose(S, model, {}, np.inf, S.n, [first, second])
    assert {tuple(third)}.isdisjoint({tuple(first), tuple(second)})


@pytest.mark.slow
def test_no_good_path_in_a_run():
    """With the model's tolerance loosened to 1.5 tol, proposals fail where the model had the
    frequency: each is cut by a no-good (and is infeasible by an independent evaluation), and
    the answer is still verified exactly."""
    eng, spec, P, S = _search("staged_combustion", MilpSettings(margin=-0.5), tolerance=0.02)
    run(S)
    assert S.nogoods, "no proposal was cut: the no-good path was not exercised"
    for row in S.nogoods[:3]:
        assert independent_error(eng, spec, P.selection_map(row)) > spec.tolerance
    row, per, at, cost = S.best
    e = independent_error(eng, spec, P.selection_map(row))
    assert e <= spec.tolerance * (1 + 1e-9) and e >= 0.98 * per.max()


def test_milp_history_is_verified_and_decreasing():
    """Every improvement of the upper bound is cheaper (or as cheap with a smaller error), and
    the outcome is the last one."""
    eng = _engine("synthetic-5")
    P = Problem(eng, ScoringSpec.for_engine(eng, tolerance=0.02))
    S = State(P, 60.0)
    run(S)
    h = S.history
    row, per, at, cost = S.best
    assert h and cost == h[-1].cost and float(per.max()) == pytest.approx(h[-1].max_error)
    assert all((b.cost, b.max_error) < (a.cost, a.max_error) for a, b in zip(h, h[1:]))
    assert all(b.max_error <= P.tolerance for b in h)


def test_auto_stop_warning_names_the_users_time_limit():
    # the tree scan runs on what the probe and the upper bound left of the limit: the warning
    # must quote the limit the user gave (it quoted the inner share, e.g. 0.605066 s for 3 s)
    eng = synthetic_engine(8, 0, check=False)
    spec = ScoringSpec.for_engine(eng, tolerance=0.05)
    sel = select(eng, spec, Auto(probe_rows=50), limits=Limits(time_limit=1.5), comparisons=None)
    stops = [w for w in sel.warnings if w.startswith("search stopped at")]
    assert not sel.proven and len(stops) == 1
    assert stops[0].startswith("search stopped at the time limit of 1.5 s")


@pytest.mark.slow
def test_error_budget_start_is_cheaper_than_every_uniform_set_and_verified():
    """Multi-chamber at 2 %: the error-budget start (per delay the cheapest candidate within a
    share of the tolerance alone) beats the cheapest uniform set that meets the tolerance, and
    it meets the tolerance by an independent evaluation."""
    eng, spec, P, S = _search("multi_chamber", tolerance=0.02)
    uniform = uniform_rows(S)
    m = S.exact.max_errors(uniform)
    cheapest_uniform = min(S.row_cost(r) for r, e in zip(uniform, m) if e <= 0.02)
    budget = budget_rows(S)
    assert len(budget) >= 3
    row = start_row(S)
    assert S.history[0].how == "start (error budget)"
    assert S.row_cost(row) < cheapest_uniform
    e = independent_error(eng, spec, P.selection_map(row))
    assert e <= 0.02 * (1 + 1e-9)
