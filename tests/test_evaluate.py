"""The low-rank evaluator against full solves, closed forms, and the continuous maximum."""

from pathlib import Path

import numpy as np
import pytest

from selector.analysis import frequency
from selector.approximants import approximant, candidates
from selector.errors import InputError
from selector.selection.evaluate import LowRankEvaluator, band_grid, naive_gains, slots_of
from selector.model import load_engine
from selector.spec import reference_approximant

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
ENGINES = sorted((ROOT / "engines").glob("*.yaml"))
SMALL = [DATA / "select_two_delays.yaml", DATA / "select_loop.yaml", DATA / "select_one_delay.yaml"]


def _stack(g, names):
    return np.stack([g[n] for n in names], axis=-1)


@pytest.mark.parametrize("path", ENGINES + SMALL, ids=lambda p: p.stem)
@pytest.mark.parametrize("per_link", [False, True])
def test_low_rank_equals_full_solve(path, per_link):
    """W = X_o - P_o Δ (I + GΔ)^-1 Y equals selector.analysis.frequency's full solve to 1e-10."""
    eng = load_engine(path)
    f = band_grid(50.0, 120, 60)
    slots = slots_of(eng, per_link)
    cands = candidates(6)
    ev = LowRankEvaluator(eng, f, slots, [cands] * len(slots))
    rng = np.random.default_rng(1)
    rows = rng.integers(0, len(cands), (6, len(slots)))
    rows[0] = 0                                                 # all 'none' (delays dropped)
    W = ev.gains(rows)
    for row, w in zip(rows, W):
        sel = {s.key: cands[i].name for s, i in zip(slots, row)}
        ref = _stack(frequency.gains(eng, f, sel), ev.channels)
        assert np.max(np.abs(w - ref) / np.abs(ref)) < 1e-10
    # the reference (exact) gains are the exact model's
    exact = _stack(frequency.gains(eng, f), ev.channels)
    assert np.max(np.abs(ev.We - exact) / np.abs(exact)) < 1e-10


def test_naive_equals_frequency_module():
    eng = load_engine(DATA / "select_two_delays.yaml")
    f = band_grid(50.0, 50, 20)
    sel = {"t1": "P2,2", "t2": "T0,1"}
    ref = _stack(frequency.gains(eng, f, sel), ("W", "V"))
    assert np.allclose(naive_gains(eng, f, sel), ref, rtol=1e-12, atol=0)


def test_pade_reference_is_all_pade():
    """--reference pade:N scores against every link replaced by PN,N."""
    eng = load_engine(DATA / "select_two_delays.yaml")
    f = band_grid(50.0, 80, 40)
    slots = slots_of(eng)
    ev = LowRankEvaluator(eng, f, slots, [candidates(2)] * 2, reference=reference_approximant("pade:4"))
    ref = _stack(frequency.gains(eng, f, {"t1": "P4,4", "t2": "P4,4"}), ev.channels)
    assert np.max(np.abs(ev.We - ref) / np.abs(ref)) < 1e-10
    with pytest.raises(InputError):
        reference_approximant("pade:x")


def _loop_error(a_name, f, metric="modulus"):
    """Closed form for select_loop.yaml: W_F / W_e = (jw + a + b e^{-jwτ}) / (jw + a + b F)."""
    a, b, tau = 5.0, 60.0, 0.02
    w = 2 * np.pi * f
    F = approximant(a_name).response(w * tau)
    de = 1j * w + a + b * np.exp(-1j * w * tau)
    da = 1j * w + a + b * F
    ratio = de / da                                     # W_a / W_e
    return np.abs(np.abs(ratio) - 1) if metric == "modulus" else np.abs(ratio - 1)


@pytest.mark.parametrize("name", ["none", "T0,1", "P1,1", "P2,2", "Pi0,3"])
@pytest.mark.parametrize("metric", ["modulus", "complex"])
def test_metrics_and_refined_max_against_closed_form(name, metric):
    """Pointwise errors equal the closed form; the refined max is the continuous curve's max
    (dense closed-form grid of 2e5 points) to well within 1 % of a 5 % tolerance."""
    eng = load_engine(DATA / "select_loop.yaml")
    f = band_grid(50.0)
    slots = slots_of(eng)
    ev = LowRankEvaluator(eng, f, slots, [[approximant(name)]], metric=metric)
    e = ev.errors(np.zeros((1, 1), int))[0, :, 0]
    assert np.allclose(e, _loop_error(name, f, metric), rtol=1e-9, atol=1e-13)
    dense = np.linspace(1e-4, 50.0, 200_001)
    true = _loop_error(name, dense, metric)
    per, at = ev.refine([0])
    assert abs(per[0] - true.max()) <= 0.01 * 0.05 * 0.1      # 0.1 % of the 1 %-of-tolerance goal
    assert per[0] >= e.max()                                   # refinement never lowers the max
    assert abs(at[0] - dense[true.argmax()]) < 0.05


def test_floor_denominator():
    """--floor F divides by max(|We|, F max|We|): closed form for the pure delay (|We| = 1)."""
    eng = load_engine(DATA / "select_one_delay.yaml")
    f = band_grid(50.0, 50, 20)
    ev = LowRankEvaluator(eng, f, slots_of(eng), [[approximant("none")]], metric="complex",
                          floor=0.5)
    # |We| = 1 everywhere, so the floor (0.5) never binds: error = |1 - e^{-jx}| = 2 sin(x/2)
    x = 2 * np.pi * f * 0.002
    assert np.allclose(ev.errors([[0]])[0, :, 0], 2 * np.sin(x / 2), rtol=1e-12)
    with pytest.raises(InputError):
        LowRankEvaluator(eng, f, slots_of(eng), [[approximant("none")]], floor=1.5)
    with pytest.raises(InputError):
        LowRankEvaluator(eng, f, slots_of(eng), [[approximant("none")]], metric="phase")


def test_band_grid():
    f = band_grid(50.0)
    assert f[0] > 0 and f[-1] == 50.0 and np.all(np.diff(f) > 0)
    assert f[0] <= 50.0 * 1e-3 * 1.0001                          # log part reaches fmax/1000
    assert np.max(np.diff(f)) <= 50.0 / 500 * 1.0001             # linear part spacing
    with pytest.raises(InputError):
        band_grid(-1.0)


@pytest.mark.parametrize("path", ENGINES, ids=lambda p: p.stem)
def test_with_candidates_reuses_the_solve_and_equals_the_full_solve(path):
    """Swapping candidate lists keeps the reference solve; gains still equal the naive solve."""
    eng = load_engine(path)
    f = band_grid(50.0)[::25]
    slots = slots_of(eng)
    calls = []

    def counting(engine, f_hz, check=True):
        calls.append(len(f_hz))
        from selector.selection.evaluate import reference_solve
        return reference_solve(engine, f_hz, check=check)

    ev = LowRankEvaluator(eng, f, slots, [[approximant("none")]] * len(slots), solve=counting)
    picked = [approximant(n) for n in ("P2,2", "T0,1", "Pi1,1", "P1,2", "P3,3", "T0,2")]
    sel = {s.key: picked[i % len(picked)] for i, s in enumerate(slots)}
    ev2 = ev.with_candidates([[sel[s.key]] for s in slots])
    W = ev2.gains(np.zeros(len(slots), int))[0]
    assert len(calls) == 1                                   # no second reference solve
    np.testing.assert_allclose(W, naive_gains(eng, f, sel), rtol=1e-10, atol=1e-12)
    # the original keeps its own candidates ('none': F = 1)
    np.testing.assert_allclose(ev.gains(np.zeros(len(slots), int))[0],
                               naive_gains(eng, f, {s.key: "none" for s in slots}),
                               rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("path, per_link", [("engines/staged_combustion.yaml", False),
                                            ("engines/staged_combustion.yaml", True),
                                            ("engines/gas_generator.yaml", False)])
def test_screening_through_the_dropped_reference_equals_the_exact_one(path, per_link):
    """The sparse update of the delays-dropped model gives the same errors on a frequency subset
    as the rank-L update of the exact reference (two algebraically equal Woodbury forms)."""
    from selector.selection import Problem
    from selector.spec import ScoringSpec

    eng = load_engine(ROOT / path)
    P = Problem(eng, ScoringSpec.for_engine(eng, per_link=per_link))
    ev = P.evaluator
    rng = np.random.default_rng(3)
    rows = np.stack([rng.integers(0, len(c), 300) for c in P.slot_candidates], axis=1)
    rows[:40] = 0                                   # all delays dropped: the reference itself
    rows[40:80, 1:] = 0                             # one delay approximated
    idx = np.array([3, 57, 301, len(ev.f_hz) - 1])
    m, per, arg = ev.max_errors(rows, idx)
    ms, pers, args = ev.screen_max_errors(rows, idx)
    np.testing.assert_allclose(pers, per, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(args[per.max(axis=1) > 1e-6], arg[per.max(axis=1) > 1e-6])


@pytest.mark.parametrize("path", [ROOT / "engines/staged_combustion.yaml",
                                  ROOT / "engines/multi_chamber.yaml",
                                  DATA / "select_loop.yaml"], ids=lambda p: p.stem)
@pytest.mark.parametrize("per_link", [False, True])
def test_slot_errors_equal_full_solves_with_one_delay_approximated(path, per_link):
    """slot_errors: slot i by candidate c, every other delay exact -- against the full N x N
    solve of selector.analysis.frequency with only that delay (or link) approximated."""
    eng = load_engine(path)
    f = band_grid(50.0, 80, 40)
    slots = slots_of(eng, per_link)
    cands = candidates(4)
    ev = LowRankEvaluator(eng, f, slots, [cands] * len(slots))
    E = ev.slot_errors()
    assert E.shape == (len(slots), len(cands))
    exact = _stack(frequency.gains(eng, f), ev.channels)
    rng = np.random.default_rng(3)
    for i in rng.choice(len(slots), min(3, len(slots)), replace=False):
        for c in rng.choice(len(cands), 4, replace=False):
            W = _stack(frequency.gains(eng, f, {slots[i].key: cands[c].name}), ev.channels)
            e = np.abs(np.abs(W) - np.abs(exact)) / np.abs(exact)
            assert E[i, c] == pytest.approx(e.max(), rel=1e-8, abs=1e-12)


def test_remembered_refinement_points_are_the_fresh_solve_bit_for_bit(monkeypatch):
    """The refinements' memo of solved points: a point met again is not solved again, and
    every number (the solve's rows, a refined maximum and where) is the fresh one's exactly."""
    from selector.selection import evaluate

    eng = load_engine(ROOT / "engines" / "staged_combustion.yaml")
    f = np.array([3.0, 7.5, 12.25, 7.5, 40.0])
    need = np.array([0, 3, 5])
    memo = {}
    first = evaluate.reference_solve(eng, f[:3], check=False, rows=need, memo=memo)
    solved = []
    real = evaluate.frequency_solve
    monkeypatch.setattr(evaluate, "frequency_solve",
                        lambda e, s, *a, **k: solved.append(len(s)) or real(e, s, *a, **k))
    both = evaluate.reference_solve(eng, f, check=False, rows=need, memo=memo)
    assert solved == [1]                                     # only 40 Hz was new
    fresh = evaluate.reference_solve(eng, f, check=False, rows=need)
    assert np.array_equal(both, fresh) and np.array_equal(both[:3], first)
    monkeypatch.undo()

    slots = slots_of(eng)
    cands = [[approximant(n) for n in ("none", "P1,1", "P2,2")] for _ in slots]
    ev = LowRankEvaluator(eng, band_grid(50.0), slots, cands)
    rows = [np.zeros(len(slots), int), np.ones(len(slots), int), np.full(len(slots), 2)]
    warm = [ev.refine(r) for r in rows]          # the later rows reuse the earlier points
    assert ev._refined_points
    for r, (per, at) in zip(rows, warm):
        cold = LowRankEvaluator(eng, band_grid(50.0), slots, cands).refine(r)
        assert np.array_equal(per, cold[0]) and np.array_equal(at, cold[1])


def test_refinements_zoomed_together_are_each_ones_own_bit_for_bit():
    """``refine_many`` (several rows, their points solved together) gives each row exactly what
    its own ``refine`` on a fresh evaluator gives; so does ``Problem.score_many``."""
    from selector.selection import Problem
    from selector.spec import ScoringSpec

    eng = load_engine(ROOT / "engines" / "staged_combustion.yaml")
    slots = slots_of(eng)
    cands = [[approximant(n) for n in ("none", "P1,1", "Pi2,2", "T0,1")] for _ in slots]
    rng = np.random.default_rng(7)
    rows = np.vstack([np.zeros(len(slots), int), rng.integers(0, 4, (5, len(slots)))])
    together = LowRankEvaluator(eng, band_grid(50.0), slots, cands).refine_many(rows)
    assert len(together) == len(rows)
    for r, (per, at) in zip(rows, together):
        own = LowRankEvaluator(eng, band_grid(50.0), slots, cands).refine(r)
        assert np.array_equal(per, own[0]) and np.array_equal(at, own[1])
    problem = Problem(eng, ScoringSpec.for_engine(eng, fmax=50.0))
    picks = [{d: a for d in eng.delays} for a in ("none", "P1,1", "T0,1")] + \
        [{**{d: "P1,1" for d in eng.delays}, "tau22": "Pi3,3", "tau26": "P2,2"}]
    for sel, (choices, per, at) in zip(picks, problem.score_many(picks)):
        own = Problem(eng, ScoringSpec.for_engine(eng, fmax=50.0)).score(sel)
        assert [c.approximant for c in choices] == [c.approximant for c in own[0]]
        assert np.array_equal(per, own[1]) and np.array_equal(at, own[2])


def test_a_row_refined_before_is_remembered_not_zoomed_again(monkeypatch):
    """A set refined once (by any copy of the evaluator offering it, under other indices) is
    not zoomed again, and its remembered maxima are its own refinement's, bit for bit; a
    caller changing what it got back changes nothing remembered."""
    eng = load_engine(ROOT / "engines" / "staged_combustion.yaml")
    slots = slots_of(eng)
    names = ("none", "P1,1", "Pi2,2", "T0,1")
    cands = [[approximant(n) for n in names] for _ in slots]
    rng = np.random.default_rng(11)
    rows = rng.integers(0, 4, (4, len(slots)))
    ev = LowRankEvaluator(eng, band_grid(50.0), slots, cands)
    zoomed = []
    zoom = LowRankEvaluator._zoom
    monkeypatch.setattr(LowRankEvaluator, "_zoom",
                        lambda self, r, *a: zoomed.append(np.array(r)) or zoom(self, r, *a))
    first = ev.refine_many(rows[:2])
    first[0][0][:] = -1.0                                   # the caller's copy, not the memory
    # the same sets in another copy, their candidates in another order (other indices)
    other = ev.with_candidates([list(reversed(c)) for c in cands])
    again = other.refine_many(np.vstack([3 - rows[1], 3 - rows[2]]))
    assert len(zoomed) == 2 and np.array_equal(zoomed[1], (3 - rows[2])[None])
    monkeypatch.undo()
    for r, (per, at) in zip(rows[1:3], again):
        own = LowRankEvaluator(eng, band_grid(50.0), slots, cands).refine(r)
        assert np.array_equal(per, own[0]) and np.array_equal(at, own[1])
    per, at = ev.refine(rows[0])
    own = LowRankEvaluator(eng, band_grid(50.0), slots, cands).refine(rows[0])
    assert np.array_equal(per, own[0]) and np.array_equal(at, own[1])
    # the memory is bounded, also by calls mixing remembered and new rows
    import selector.selection.evaluate as evaluate
    monkeypatch.setattr(evaluate, "_ROWS_HELD", 2)
    small = LowRankEvaluator(eng, band_grid(50.0), slots, cands)
    small.refine_many(rows[:1])
    for r in rng.integers(0, 4, (6, len(slots))):
        small.refine_many(np.vstack([rows[0], r]))
    assert len(small._refined_rows) <= 2
