"""The minimal search: closed-form thresholds, exhaustive agreement, brute force, edge cases."""

import functools
import itertools
from pathlib import Path

import numpy as np
import pytest

from selector.approximants import approximant, candidates
from selector.errors import InputError
from selector.selection.evaluate import naive_gains
from selector.model import Link, load_engine
from keyword_select import search
from selector.selection import Problem
from selector.spec import ScoringSpec

DATA = Path(__file__).resolve().parent / "data"
ONE = load_engine(DATA / "select_one_delay.yaml")
LOOP = load_engine(DATA / "select_loop.yaml")
TWO = load_engine(DATA / "select_two_delays.yaml")

X_MAX = 2 * np.pi * 50 * 0.002                      # one-delay model: x = omega*tau at fmax
E_NONE = 2 * np.sin(X_MAX / 2)                      # |1 - e^{-jx}|, increasing on [0, pi]
E_P11 = 2 * np.sin((X_MAX - 2 * np.arctan(X_MAX / 2)) / 2)   # |e^{-2j atan(x/2)} - e^{-jx}|
_x = np.linspace(0, X_MAX, 100_001)
E_T01 = np.max(np.abs(1 / (1 + 1j * _x) - np.exp(-1j * _x)))


def _one(tol, **kw):
    return search(ONE, 50, tolerance=tol, metric="complex", max_order=3, compare=False, **kw)


def test_one_delay_thresholds_by_hand():
    """Pure delay, complex metric: 'none' passes iff tol >= 2 sin(x/2); next P1,1 (closed form
    error far below T0,1's, so the tie at one state goes to P1,1); below P1,1's, order 2."""
    assert E_P11 < E_T01 < E_NONE
    s = _one(E_NONE * (1 + 1e-6))
    assert s.feasible and s.names == {"tau": "none"} and s.added_states == 0
    assert s.max_error == pytest.approx(E_NONE, rel=1e-9)
    assert s.gain_error["W"].at_hz == pytest.approx(50.0)
    s = _one(E_NONE * (1 - 1e-4))
    assert s.names == {"tau": "P1,1"} and s.added_states == 1
    assert s.max_error == pytest.approx(E_P11, rel=1e-9)
    s = _one(E_P11 * (1 + 1e-6))
    assert s.names == {"tau": "P1,1"}
    s = _one(E_P11 * (1 - 1e-4))
    assert s.added_states == 2 and s.max_error <= E_P11 * (1 - 1e-4)


def test_one_delay_modulus_metric_needs_nothing():
    """|W| = |e^{-jx}| = 1: under the modulus metric dropping the delay is exact."""
    s = search(ONE, 50, tolerance=1e-9, compare=False)
    assert s.feasible and s.added_states == 0 and s.max_error < 1e-12


def _loop_none_error():
    """Closed form max over (0, 50] of ||W_none| - |W_e|| / |W_e| for select_loop.yaml."""
    f = np.linspace(1e-4, 50, 400_001)
    w = 2 * np.pi * f
    de = 1j * w + 5 + 60 * np.exp(-1j * w * 0.02)
    return np.max(np.abs(np.abs(de / (1j * w + 65)) - 1))


def test_loop_threshold_modulus():
    e = _loop_none_error()
    s = search(LOOP, tolerance=e * (1 + 2e-3), compare=False)
    assert s.names == {"tau": "none"} and s.max_error == pytest.approx(e, rel=1e-4)
    s = search(LOOP, tolerance=e * (1 - 2e-3), compare=False)
    assert s.added_states >= 1 and s.max_error <= e * (1 - 2e-3)


@functools.cache
def _brute_force(metric):
    """Independent brute force: naive full solves on a dense linear grid, best error per cost."""
    cands = [a.name for a in candidates(3)]
    f = np.linspace(0.01, 50, 2501)
    We = naive_gains(TWO, f)
    best = {}
    for c1, c2 in itertools.product(cands, cands):
        Wa = naive_gains(TWO, f, {"t1": c1, "t2": c2})
        e = (np.abs(np.abs(Wa) - np.abs(We)) if metric == "modulus" else np.abs(Wa - We)) / np.abs(We)
        cost = approximant(c1).order + 2 * approximant(c2).order
        best[cost] = min(best.get(cost, np.inf), e.max())
    return best


@pytest.mark.parametrize("tol", [0.3, 0.05, 0.01, 0.002, 4e-4])
@pytest.mark.parametrize("metric", ["modulus", "complex"])
def test_search_equals_exhaustive_and_brute_force(tol, metric):
    fast = search(TWO, tolerance=tol, metric=metric, max_order=3, compare=False)
    full = search(TWO, tolerance=tol, metric=metric, max_order=3, compare=False, exhaustive=True)
    assert (fast.names, fast.added_states, fast.feasible) == \
        (full.names, full.added_states, full.feasible)
    assert fast.max_error == pytest.approx(full.max_error, rel=1e-12)
    assert fast.evaluated <= full.evaluated
    # Pareto fronts agree on the levels both searched
    assert [(p.added_states, p.selection) for p in fast.pareto] == \
        [(p.added_states, p.selection) for p in full.pareto][:len(fast.pareto)]
    best = _brute_force(metric)
    ok = [c for c in sorted(best) if best[c] <= tol]
    near = [c for c in best if abs(best[c] - tol) < 0.01 * tol]
    assert not near, "tolerance too close to a level's error for an unambiguous test"
    assert fast.feasible == bool(ok)
    if ok:
        assert fast.added_states == ok[0]
        assert fast.max_error == pytest.approx(best[ok[0]], rel=0.01)


def test_infeasible_tolerance():
    s = search(TWO, tolerance=1e-7, max_order=2, compare=False)
    assert not s.feasible and s.searched_up_to is None           # every combination checked
    errs = [p.max_error for p in s.pareto]
    assert all(a > b for a, b in zip(errs, errs[1:]))              # a front: strictly better
    assert s.max_error == pytest.approx(errs[-1]) and s.max_error > 1e-7
    full = search(TWO, tolerance=1e-7, max_order=2, compare=False, exhaustive=True)
    assert full.names == s.names


def test_budget_stops_and_says_so():
    s = search(TWO, tolerance=1e-7, max_order=3, compare=False, budget=30)
    assert not s.feasible and s.searched_up_to is not None and s.evaluated <= 30
    assert any("budget" in w for w in s.warnings)
    with pytest.raises(InputError):
        search(TWO, tolerance=0.05, max_order=3, exhaustive=True, budget=30)


def test_per_link():
    """Per-link choices: keys are Links, never more states than per delay, agree with exhaustive."""
    tol = 0.01
    per_delay = search(TWO, tolerance=tol, max_order=2, compare=False)
    per_link = search(TWO, tolerance=tol, max_order=2, compare=False, per_link=True)
    full = search(TWO, tolerance=tol, max_order=2, compare=False, per_link=True, exhaustive=True)
    assert set(per_link.selection_map) == set(TWO.links)
    assert all(isinstance(k, Link) for k in per_link.selection_map)
    assert per_link.added_states <= per_delay.added_states
    assert (per_link.names, per_link.added_states) == (full.names, full.added_states)
    # the reported error is that of the per-link map in the full solve
    f = np.linspace(0.01, 50, 3001)
    Wa, We = naive_gains(TWO, f, per_link.selection_map), naive_gains(TWO, f)
    e = np.max(np.abs(np.abs(Wa) - np.abs(We)) / np.abs(We))
    assert per_link.max_error == pytest.approx(e, rel=0.01)


def test_accept_hook_called_in_order_and_can_reject():
    """The hook is asked of the sets within the tolerance only, each once, cheapest level
    first and by increasing error within a level; every set it rejects is passed over, and
    the first it takes is the answer: so it was asked of every set within the tolerance of the
    levels below the answer's, and of those of the answer's level with a smaller error."""
    calls = []

    def accept(m):           # the map holds the approximant objects themselves
        calls.append({k: a.name for k, a in m.items()})
        return "P1,1" not in calls[-1].values()

    free = search(TWO, tolerance=0.05, max_order=3, compare=False)
    s = search(TWO, tolerance=0.05, max_order=3, compare=False, accept=accept)
    assert calls and all(set(c) == {"t1", "t2"} for c in calls)
    assert "P1,1" not in s.names.values() and s.added_states > free.added_states
    assert calls[-1] == s.names and all("P1,1" in c.values() for c in calls[:-1])
    keys = [tuple(sorted(c.items())) for c in calls]
    assert len(set(keys)) == len(keys)                        # never asked twice
    P = Problem(TWO, ScoringSpec.for_engine(TWO, tolerance=0.05, max_order=3))
    cost = [P.cost([next(i for i, a in enumerate(cands) if a.name == c[sl.label])
                    for sl, cands in zip(P.slots, P.slot_candidates)]) for c in calls]
    errs = [float(P.score(c)[1].max()) for c in calls]
    assert all(e <= 0.05 for e in errs) and cost[-1] == s.added_states
    assert cost == sorted(cost)
    for k in set(cost):                                        # within a level: by error
        e = [x for x, c in zip(errs, cost) if c == k]
        assert all(b >= a * (1 - 1e-9) for a, b in zip(e, e[1:]))
    # every set of the levels up to the answer's within the tolerance (by the problem's own
    # refined score) and below the answer's error on its level: asked, no other
    due = set()
    for row in itertools.product(*(range(len(c)) for c in P.slot_candidates)):
        k = P.cost(row)
        if k > s.added_states:
            continue
        e = float(P.score(P.selection_map(row))[1].max())
        if e <= 0.05 and (k < s.added_states or e < s.max_error * (1 - 1e-9)):
            due.add(tuple(sorted(P.labels(row).items())))
    assert set(keys[:-1]) == due


def test_bad_settings():
    with pytest.raises(InputError):
        search(TWO, tolerance=0.0, compare=False)
    with pytest.raises(InputError):
        search(TWO, tolerance=-1, compare=False)
    with pytest.raises(InputError):
        search(TWO, fmax=-5, compare=False)
    with pytest.raises(InputError):
        search(TWO, families="nonsense", compare=False)


@pytest.mark.parametrize("tolerance, shown", [("150%", "got '150%'"), (2.0, "got 2.0 (200 %)"),
                                               (-0.1, "got -0.1 (-10 %)"), ("abc", "got 'abc'"),
                                               (10 ** 400, "0000")])   # no OverflowError
def test_a_bad_fraction_is_shown_as_written_and_as_a_percentage(tolerance, shown):
    """``--tolerance 200%`` said "got 2.0" (the fraction it reads as): the value is shown as
    written, and a number as a percentage too."""
    from selector.spec import ScoringSpec
    with pytest.raises(InputError) as info:
        ScoringSpec(fmax=50.0, tolerance=tolerance)
    assert str(info.value).endswith(shown), str(info.value)


def test_comparisons_and_gas_paths():
    s = search(TWO, tolerance=0.05, max_order=3)
    labels = [c.label for c in s.comparisons]
    assert labels[:3] == ["all none", "all P1,1", "all T0,1"]
    f = np.linspace(0.01, 50, 4001)
    We = naive_gains(TWO, f)
    for c in s.comparisons:
        Wa = naive_gains(TWO, f, c.selection)
        e = np.max(np.abs(np.abs(Wa) - np.abs(We)) / np.abs(We))
        assert c.max_error == pytest.approx(e, rel=0.01)
    # 10 % rule: t1 = 0.01 s and t2 = 0.02 s both exceed 0.1/50 = 0.002 s
    assert [(g.path, g.passes) for g in s.gas_paths] == [("first", False), ("second", False)]
    one = search(ONE, 50, tolerance=0.05)
    assert [(g.path, g.passes) for g in one.gas_paths] == [("duct", False)]   # 0.002 is not < 0.002


def test_a_bound_proven_by_one_level_names_that_level_not_a_range():
    from selector.selection.algorithms.level_scan import _reason
    assert _reason(0, 1, False) == "level 0 exhausted"
    assert _reason(0, 7, False) == "levels 0-6 exhausted"
    assert _reason(7, 8, False, "the probe") == \
        "level 7 exhausted; levels below 7 excluded by the probe"
