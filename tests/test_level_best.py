"""A level's best row when it has no winner (its Pareto point): the level scan's branch and
bound (:func:`selector.selection.algorithms.blocks._level_best`) against a brute force over
every row of the level, and against the same search after every block's held rows were
tightened first (what the blocks scored on workers send: the answer must not depend on where
a block ran)."""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest

from selector.model import load_engine
from selector.selection import Problem
from selector.selection.algorithms import LevelScan, level_scan
from selector.selection.algorithms import blocks
from selector.selection.algorithms.level_scan import _Levels
from selector.spec import ScoringSpec

ROOT = Path(__file__).resolve().parents[1]


def _brute_force(problem, level):
    """The level's smallest grid max and its first row in the level's order, every row scored."""
    rows = np.concatenate(list(_Levels(problem.costs).blocks(level)))
    m = problem.evaluator.max_errors(rows)[0]
    j = int(np.flatnonzero(m == m.min())[0])
    return rows[j], float(m[j])


@pytest.mark.parametrize("engine, settings, held, chunk, top", [
    pytest.param("staged_combustion.yaml", dict(fmax=50, tolerance=0.05, max_order=3), None,
                 None, 5, marks=pytest.mark.slow),
    # blocks of 64 rows holding 4: blocks kept whole fail the check and are tightened
    ("staged_combustion.yaml", dict(fmax=50, tolerance=0.05, max_order=3), 4, 64, 4),
    ("gas_generator.yaml", dict(tolerance=0.01), 4, 32, 5),
])
def test_a_levels_best_is_the_brute_force_one_and_does_not_depend_on_tightening(
        engine, settings, held, chunk, top, monkeypatch):
    eng = load_engine(ROOT / "engines" / engine)
    problem = Problem(eng, ScoringSpec.for_engine(eng, **settings))
    if held is not None:
        monkeypatch.setattr(blocks, "_HELD", held)
        enumerate_ = _Levels.blocks
        monkeypatch.setattr(_Levels, "blocks", lambda self, total, i=0, c=chunk:
                            enumerate_(self, total, i, c))
        monkeypatch.setattr(level_scan, "_coalesced",
                            functools.partial(blocks._coalesced, chunk=chunk))
    seen, tightened = [], []
    smallest = blocks._smallest

    def counted(*args, **kw):
        tightened.append(1)
        return smallest(*args, **kw)

    def level_best(ev, merged, stages, deadline=None):
        assert merged.pending, "every block scored inline leaves its held rows pending"
        monkeypatch.setattr(blocks, "_smallest", counted)
        got = blocks._level_best(ev, merged, stages, deadline)
        monkeypatch.setattr(blocks, "_smallest", smallest)
        first = blocks._level_best(ev, blocks._tightened(ev, merged), stages, deadline)
        seen.append((merged.n, got, first, len(merged.pending)))
        return got

    monkeypatch.setattr(level_scan, "_level_best", level_best)
    out = LevelScan(stop_at=top).run(problem)
    assert len(seen) >= 3
    levels = [lv for lv in _Levels(problem.costs).levels if lv <= top]
    sizes = {_Levels(problem.costs).size(lv): lv for lv in levels}
    for n, got, first, n_blocks in seen:
        # the same as after tightening, bit for bit
        assert np.array_equal(got.row, first.row) and got.grid_max == first.grid_max
        assert got.exact == first.exact
        row, best = _brute_force(problem, sizes[n])
        if got.exact:
            assert got.grid_max == best and np.array_equal(got.row, row)
        else:
            assert got.grid_max >= best
    assert all(p.proven for p in out.pareto) == all(g.exact for _, g, _, _ in seen)
    if held is not None:
        assert any(b > 1 for *_, b in seen), "one block a level: nothing kept whole to check"
        assert tightened, "no block failed the check: the case tests nothing new"
