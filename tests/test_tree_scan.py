"""The exact search with pruning (selector.selection.algorithms.tree_scan).

Two independent checks: (1) the bound never cuts a combination that is feasible at the witness
frequencies -- every cut is justified, tested against every combination of a level scored
exactly; (2) on every bundled engine and several settings the answer equals the level scan's.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from selector.model import load_engine
from selector.selection import Problem, select
from selector.selection.algorithms import TreeScan
from selector.selection.algorithms.level_scan import _Levels
from selector.selection.algorithms.tree_scan import _Bounder, _descend
from selector.spec import ScoringSpec
from synthetic import synthetic_engine

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("k, seed, tol, metric", [(5, 0, 0.05, "modulus"), (6, 0, 0.02, "modulus"),
                                                  (4, 1, 0.1, "complex"), (6, 3, 0.2, "modulus")])
def test_no_cut_removes_a_combination_feasible_at_the_witnesses(k, seed, tol, metric):
    eng = synthetic_engine(k, seed, check=False)
    P = Problem(eng, ScoringSpec.for_engine(eng, tolerance=tol, metric=metric, max_order=3))
    b = _Bounder(P)
    assert b.usable
    ts = TreeScan()
    order = ts._order(P, b)
    lvp = _Levels([P.costs[i] for i in order])
    lv = _Levels(P.costs)
    back = np.argsort(order)
    cut_any = False
    root = np.zeros((1, 0), int), np.zeros(1, int), 0
    for level in lv.levels[1:6]:
        leaves = _descend(lvp, b, order, level, *root, None)[0]
        kept = {tuple(r) for r in np.concatenate(leaves)[:, back]} if leaves else set()
        # split into subtrees at a front of 4 nodes, each descended on its own: the same rows
        head, front, spent, m, _, _ = _descend(lvp, b, order, level, *root, None, split=4)
        for j in range(len(front)):
            head += _descend(lvp, b, order, level, front[j:j + 1], spent[j:j + 1], m, None)[0]
        split = [tuple(r) for r in np.concatenate(head)[:, back]] if head else []
        assert len(split) == len(set(split)) and set(split) == kept
        rows = np.concatenate(list(lv.blocks(level)))
        # exact errors at the witness frequencies, by the evaluator's own rank-L update
        e = P.evaluator.errors(rows, b.phi).max(axis=(1, 2))
        must = {tuple(r) for r in rows[e <= tol]}
        assert must <= kept, f"level {level}: a cut removed a feasible combination"
        cut_any |= len(kept) < len(rows)
    assert cut_any, "the bound never cut anything here: the test would prove nothing"


# the slow case (level and tree scan each several seconds) runs in `make test-all` and CI
CASES = [("engines/staged_combustion.yaml", dict(tolerance=0.05)),
         pytest.param("engines/staged_combustion.yaml", dict(tolerance=0.02),
                      marks=pytest.mark.slow),
         ("engines/staged_combustion.yaml", dict(tolerance=0.05, metric="complex")),
         ("engines/staged_combustion.yaml", dict(tolerance=0.05, per_link=True)),
         ("engines/gas_generator.yaml", dict(tolerance=0.02)),
         ("engines/open_cycle.yaml", dict(tolerance=0.01))]


@pytest.mark.parametrize("path, settings", CASES)
def test_tree_scan_equals_the_level_scan(level_scan, path, settings):
    eng = load_engine(ROOT / path)
    spec = ScoringSpec.for_engine(eng, **settings)
    a = level_scan(eng, Path(path).stem, **settings)
    b = select(eng, spec, TreeScan(), comparisons=None)
    assert (a.feasible, a.added_states, a.names) == (b.feasible, b.added_states, b.names)
    assert b.max_error == pytest.approx(a.max_error, rel=1e-12)
    assert b.lower_bound == a.lower_bound and b.proven == a.proven
    assert b.evaluated <= a.evaluated


@pytest.mark.parametrize("path, settings", CASES[:2] + [
    pytest.param(*CASES[2], marks=pytest.mark.slow), CASES[3],      # (~4 s: make test-slow)
    pytest.param("engines/multi_chamber.yaml", dict(tolerance=0.2), marks=pytest.mark.slow)])
def test_auto_beyond_its_probe_proves_the_same_minimum(level_scan, path, settings):
    """With a probe too small to finish, auto runs the upper-bound search and the tree scan:
    the answer has the level scan's cost, and it is proven minimal."""
    from selector.selection.algorithms import Auto, Limits

    eng = load_engine(ROOT / path)
    spec = ScoringSpec.for_engine(eng, **settings)
    sel = select(eng, spec, Auto(probe_rows=50), limits=Limits(time_limit=120), comparisons=None)
    if path.endswith("multi_chamber.yaml"):
        # levels 0-7 infeasible: the level scan proves it in ~1 minute; the oracle of
        # test_minimality_oracle.py refutes every row of levels 0-5 and a sample of 6-7
        cost = 8
    else:
        cost = level_scan(eng, Path(path).stem, **settings).added_states
    assert sel.feasible and sel.proven and sel.added_states == cost == sel.lower_bound
    assert sel.max_error <= spec.tolerance
