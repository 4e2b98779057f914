"""The active-set robust search (issue 12): a few variants searched, the answer verified on all.

Its answer with a few variants active is checked against the search with every variant active
(:func:`selector.selection.robust_active.select_robust`: one round over all), its verification
numbers against :meth:`WorstCase.refine` of the full problem (:func:`refined`, written here)
and against each variant's own single-engine :class:`Problem`, and its "checked up to" claims
by brute force over every combination of a small problem.
"""

from __future__ import annotations

import itertools
import textwrap
from pathlib import Path

import numpy as np
import pytest

from selector.batch import BatchSettings, CachedSolve, run_batch
from selector.batch.stage2 import Verification
from selector.batch.sweep import read_sweep
from selector.selection import Limits, Problem
from selector.selection.robust import RobustFrame, RobustProblem, VariantCheck
from selector.selection.robust_active import score_variant, select_robust, select_robust_active

ROOT = Path(__file__).resolve().parents[1]
STAGED = ROOT / "engines" / "staged_combustion.yaml"
GAS = ROOT / "engines" / "gas_generator.yaml"

SERIES = (Path(__file__).parent / "data" / "two_delays_series.yaml").read_text()


class Study:
    """Stage 1 of a sweep, the variants' problems (from the same cache) and both searches."""

    def __init__(self, sweep: Path, cache: Path, jobs: int = 1, **scoring):
        sw = read_sweep(sweep)
        self.st = BatchSettings(scoring, compare=False).merged(sw.settings)
        self.batch = run_batch(sw.variants, self.st, jobs=jobs, cache=cache)
        self.solve = CachedSolve(cache)
        self.res = self.batch.variants
        self.names = [r.name for r in self.res]
        self.own = [r.selection for r in self.res]
        self.problems = [self.st.problem(r.engine(), solve=self.solve) for r in self.res]
        self.full = select_robust(self.problems, self.names, self.own, limits=self.st.limits)

    def frame(self):
        return RobustFrame.of([P.slots for P in self.problems], [P.spec for P in self.problems],
                              self.own, self.names)

    def active(self, limits=None, **kw):
        built = []

        def build(v):
            built.append(v)
            return self.problems[v]

        # every variant scored from its engine and the cached solve (as on a worker)
        with Verification(self.res, self.st, self.solve) as verify:
            out = select_robust_active(self.frame(), self.names, build, verify,
                                       limits=limits or self.st.limits, **kw)
        return out, sorted(set(built))


def refined(R: RobustProblem, picked) -> list[VariantCheck]:
    """A set's refined per-channel maxima on every variant, unscaled, in variant order, from
    :meth:`WorstCase.refine` of the full problem with one candidate per slot."""
    W = R.evaluator.with_candidates([[a] for a in picked])
    per, at = W.refine(np.zeros(len(R.slot_labels), int))
    out = [None] * len(R.problems)
    for j, v in enumerate(R.order):
        a, b = W.off[j], W.off[j + 1]
        out[v] = VariantCheck(tuple(R.problems[v].channels), per[a:b] / W.scale[j], at[a:b])
    return out


def proven(r) -> bool:
    """Minimal in added states: feasible, every cheaper combination checked."""
    return r.feasible and (r.searched_up_to is None or r.searched_up_to >= r.added_states - 1)


def assert_same_answer(a, b):
    assert a.feasible == b.feasible and a.added_states == b.added_states
    assert a.searched_from == b.searched_from and proven(a) == proven(b)
    assert len(a.gaps) == len(b.gaps)
    # the result's own statement agrees with the levels it checked
    for r in (a, b):
        assert r.proven == proven(r)
        assert r.to_dict()["proven"] == r.proven and r.to_dict()["lower_bound"] == r.lower_bound


# --- sweeps ------------------------------------------------------------------------------------
def write(path: Path, text: str) -> Path:
    path.write_text(textwrap.dedent(text))
    return path


@pytest.fixture(scope="module")
def staged(tmp_path_factory):
    """24 random variants of the staged-combustion engine (the benchmark's Monte Carlo)."""
    d = tmp_path_factory.mktemp("staged")
    sw = write(d / "mc.yaml", f"""\
        engine: {STAGED}
        combine: random
        samples: 24
        seed: 1
        delays:
          tau22: {{percent: 10}}
          tau26: {{percent: 10}}
          tau22r: {{percent: 10}}
        settings: {{fmax: 50, tolerance: 0.04}}
        """)
    return Study(sw, d / "c", jobs=2)


@pytest.fixture(scope="module")
def series(tmp_path_factory):
    """Two variants that swap which delay is long: each one's own answer fails the other."""
    d = tmp_path_factory.mktemp("series")
    (d / "s.yaml").write_text(SERIES)
    sw = write(d / "sw.yaml", """\
        engine: s.yaml
        combine: zip
        settings: {metric: complex, families: P, max_order: 3}
        delays:
          ta: [0.008, 0.001, 0.004]
          tb: [0.001, 0.008, 0.004]
        """)
    return Study(sw, d / "c")


# --- (a) the same minimal cost as the full search -----------------------------------------------
def test_gas_generator_sweep_same_cost_as_full_search(tmp_path):
    (tmp_path / "gg.yaml").write_text(GAS.read_text())
    sw = write(tmp_path / "sw.yaml", """\
        engine: gg.yaml
        parameters:
          k22: {percent: 20, num: 3}
        delays:
          tau22: {percent: 10, num: 2}
          tau22r: {percent: 10, num: 2}
        settings: {fmax: 50, tolerance: 0.05}
        """)
    s = Study(sw, tmp_path / "c")
    assert len(s.res) == 12 and proven(s.full)
    for k in (1, 2, 4):
        got, built = s.active(active=k, grow=1)
        assert_same_answer(got, s.full)
        assert all(g.feasible for g in got.gaps)
    # run_batch's stage 2 is the active-set search: the same cost
    assert_same_answer(s.batch.robust, s.full)


def test_staged_monte_carlo_same_cost_as_full_search(staged):
    s = staged
    assert proven(s.full)
    for k, grow in ((4, 4), (1, 1), (2, 3)):
        got, built = s.active(active=k, grow=grow)
        assert_same_answer(got, s.full)
        assert len(built) < len(s.res)                # the point: not every variant searched
        assert got.searched_variants == len(built) and got.rounds >= 1
        assert got.max_error <= 0.04 and all(g.feasible for g in got.gaps)
    assert_same_answer(s.batch.robust, s.full)


def test_second_round_when_the_first_answer_fails_elsewhere(series):
    """One active variant (the first demanding one): its cheapest robust-frame answer is cheap
    on its short delay and fails on the variant where that delay is long; the second round
    (from the failed answer's proven level) finds the full search's answer."""
    s = series
    frame = s.frame()
    first = frame.order[0]
    # the answer of the first active set alone, checked by the full problem: it fails somewhere
    A = sorted({first, 0})
    one = select_robust_active(frame.restrict(A), [s.names[v] for v in A],
                               lambda i: s.problems[A[i]], active=len(A))
    Rall = RobustProblem(s.problems, s.names, s.own)
    picked = [next(a for a in c if a.name == one.names[lab])
              for lab, c in zip(Rall.slot_labels, Rall.slot_candidates)]
    errs = [chk.max_error for chk in refined(Rall, picked)]
    assert one.feasible and max(errs) > 0.05                 # a second round is needed
    got, built = s.active(active=1, grow=1)
    assert_same_answer(got, s.full)
    assert proven(got) and len(built) > len({first, 0})
    assert got.rounds >= 2 and got.searched_variants == len(built)
    assert s.full.searched_variants == len(s.res) and s.full.rounds == 1


# --- (b) the verification numbers ------------------------------------------------------------------
def test_verification_equals_worst_case_refine_and_single_runs(staged):
    s = staged
    got, _ = s.active()
    R = RobustProblem(s.problems, s.names, s.own)
    picked = [next(a for a in c if a.name == got.names[lab])
              for lab, c in zip(R.slot_labels, R.slot_candidates)]
    # WorstCase.refine of the full problem, split per variant (the full search's numbers)
    ref = refined(R, picked)
    for g, chk in zip(got.gaps, ref):
        want = dict(zip(chk.channels, zip(chk.per_channel, chk.at_hz)))
        assert set(g.gain_error) == set(want)
        for c, (m, f) in g.gain_error.items():
            assert abs(m - want[c][0]) <= 1e-12 and f == pytest.approx(want[c][1], rel=1e-12)
    # the other kernel path: the problem's own evaluator reused
    sel = dict(zip(R.slot_labels, picked))
    for P, chk in zip(s.problems[:5], ref[:5]):
        again = score_variant(P.engine, P.spec, sel, evaluator=P.evaluator)
        np.testing.assert_allclose(again.per_channel, chk.per_channel, rtol=0, atol=1e-12)
    # a second method: each variant's single-engine Problem scores the robust set by name
    for r, g in zip(s.res[:6], got.gaps[:6]):
        eng = r.engine()
        _, per, _ = Problem(eng, s.st.spec(eng)).score(got.names)
        assert g.max_error == pytest.approx(float(per.max()), rel=1e-12)


def test_parallel_verification_loky_and_dask_equal_serial(series, tmp_path):
    s = series
    R = RobustProblem(s.problems, s.names, s.own)
    picked = [c[min(3, len(c) - 1)] for c in R.slot_candidates]
    sel = dict(zip(R.slot_labels, picked))
    want = refined(R, picked)
    res = s.res
    with Verification(res, s.st, s.solve, jobs=2, backend="loky") as verify:
        verify.chunks = [[x] for c in verify.chunks for x in c]      # one task per variant
        got = verify(sel)
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(processes=False, n_workers=1, threads_per_worker=2,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        with Verification(res, s.st, s.solve, client=client) as verify:
            on_dask = verify(sel)
    for a, b, w in zip(got, on_dask, want):
        assert a.channels == b.channels == w.channels
        np.testing.assert_allclose(a.per_channel, w.per_channel, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(a.per_channel, b.per_channel)
        np.testing.assert_array_equal(a.at_hz, b.at_hz)


# --- (c) claims only as strong as the search ----------------------------------------------------------
def _brute_force_checked(s, up_to: int) -> bool:
    """Every combination of at most ``up_to`` added states fails on some variant, scored by the
    full problem (grid maxima; the few within tolerance there refined)."""
    R = RobustProblem(s.problems, s.names, s.own)
    rows = np.array(list(itertools.product(*(range(len(c)) for c in R.slot_candidates))))
    cost = np.array([R.cost(r) for r in rows])
    rows = rows[cost <= up_to]
    m, _, _ = R.evaluator.max_errors(rows)
    return all(float(R.evaluator.refine(r)[0].max()) > R.tolerance
               for r in rows[m <= R.tolerance])


def test_checked_levels_are_true_and_proven_only_when_proven(series):
    s = series
    got, _ = s.active(active=1, grow=1)
    assert proven(got) and _brute_force_checked(s, got.added_states - 1)
    assert got.proven and got.lower_bound == got.added_states and got.gap == 0
    assert not _brute_force_checked(s, got.added_states)       # the answer's level has one
    # a budget that ends in the first round: not feasible on all, not proven, said so
    # budgets that end in the first round, and (55, 75) in the second
    for budget in (1, 8, 55, 75):
        cut, _ = s.active(limits=Limits(budget=budget), active=1, grow=1)
        assert not proven(cut) and cut.evaluated <= budget
        assert not cut.proven and _brute_force_checked(s, cut.lower_bound - 1)
        if not cut.feasible:
            assert any(f"budget of {budget} combinations" in w for w in cut.warnings)
        if budget > 50:
            assert any("2 rounds of the active-set search" in w for w in cut.warnings)
            assert cut.max_error > 0.05 or not all(g.feasible for g in cut.gaps)
        up = cut.searched_up_to
        assert up is not None and up < s.full.added_states
        assert _brute_force_checked(s, up if not cut.feasible else min(up, cut.added_states - 1))


def test_hopeless_variant_no_robust_set(tmp_path):
    """A variant with no feasible set at all (proven by its own search): no robust set, the
    worst variant's own best shown, scored on every variant -- as the full search says."""
    (tmp_path / "s.yaml").write_text(SERIES)
    sw = write(tmp_path / "sw.yaml", """\
        engine: s.yaml
        combine: zip
        settings: {metric: complex, families: P, max_order: 1}
        delays:
          ta: [0.001, 0.012]
          tb: [0.001, 0.002]
        """)
    s = Study(sw, tmp_path / "c")
    assert not s.own[1].feasible and s.own[1].searched_up_to is None
    got, _ = s.active(active=1)
    assert not got.feasible and not s.full.feasible
    assert any("no robust set exists" in w for w in got.warnings)
    assert got.names == s.full.names
    assert got.max_error == pytest.approx(s.full.max_error, rel=1e-12)


# --- stage 1: the base engine file parsed once per process ----------------------------------------
def test_variants_parse_the_base_file_once_and_equal_a_fresh_parse(tmp_path):
    """Delay-only variants share one parse of the base text (the same Engine object before
    their delays change); parameter variants start from the same document; an edited text is
    another key.  Every variant equals the one built by parsing its file afresh."""
    from selector.batch import sweep as sweep_module
    from selector.model import load_engine

    (tmp_path / "gg.yaml").write_text(GAS.read_text())
    sw = read_sweep(write(tmp_path / "sw.yaml", """\
        engine: gg.yaml
        combine: zip
        parameters:
          k22: [nominal, 30.0, nominal]
        delays:
          tau22: {percent: [0, 5, -5]}
        """))
    delays_only = read_sweep(write(tmp_path / "d.yaml", """\
        engine: gg.yaml
        delays:
          tau22: {percent: [-5, 5]}
        """))
    sweep_module._base_engine.cache_clear()
    engines = [v.engine() for v in delays_only.variants]
    assert sweep_module._base_engine.cache_info().misses == 1
    assert sweep_module._base_engine.cache_info().hits == len(engines) - 1
    fresh = load_engine(tmp_path / "gg.yaml")
    for v, e in zip(delays_only.variants, engines):
        want = fresh.with_delays(**v.delays)
        for m in "DBCE":
            assert np.array_equal(getattr(e, m), getattr(want, m))
        assert dict(e.delays) == dict(want.delays) and e.source == str(tmp_path / "gg.yaml")
    # a parameter override: the document copied, not changed for the next variant
    hot = sw.variants[1].engine()
    nominal = sw.variants[2].engine()
    assert not all(np.array_equal(getattr(hot, m), getattr(nominal, m)) for m in "DBCE")
    for m in "DBCE":
        assert np.array_equal(getattr(nominal, m), getattr(fresh, m))
    # an edited file: another text, another parse
    (tmp_path / "gg.yaml").write_text(GAS.read_text().replace("k22: 40.0", "k22: 20.0"))
    edited = read_sweep(tmp_path / "d.yaml").variants[0].engine()
    assert not all(np.array_equal(getattr(edited, m), getattr(engines[0], m)) for m in "DBCE")


def test_run_batch_threading_and_loky_verification_equal_serial(tmp_path):
    """Stage 2 verified on threads (stage 1's problems reused) and on loky processes (engines
    and cached solves) gives the serial run's JSON."""
    (tmp_path / "s.yaml").write_text(SERIES)
    sw = read_sweep(write(tmp_path / "sw.yaml", """\
        engine: s.yaml
        combine: zip
        settings: {metric: complex, families: "P,+B", max_order: 2}
        delays:
          ta: [0.008, 0.001, 0.004, 0.006, 0.002, 0.007]
          tb: [0.001, 0.008, 0.004, 0.002, 0.006, 0.003]
        """))
    st = BatchSettings(compare=False).merged(sw.settings)

    def strip(d):
        if isinstance(d, dict):
            return {k: strip(v) for k, v in d.items() if k not in ("elapsed_s", "jobs", "backend")}
        return [strip(v) for v in d] if isinstance(d, list) else d

    serial = run_batch(sw.variants, st, jobs=1)
    assert serial.robust.searched_variants < len(sw.variants)     # some variants only verified
    # B fits on the band shared by ALL variants: the full search's cost and first level
    res = serial.variants
    full = select_robust([st.problem(r.engine()) for r in res], [r.name for r in res],
                         [r.selection for r in res])
    assert_same_answer(serial.robust, full)
    ref = strip(serial.to_dict())
    for backend in ("threading", "loky"):
        got = run_batch(sw.variants, st, jobs=2, backend=backend, cache=tmp_path / backend)
        assert strip(got.to_dict()) == ref


def test_shared_band_from_a_variant_not_searched(tmp_path):
    """The widest band of ``ta`` belongs to a variant outside the first active set: the robust
    B candidates are still fitted on it (the frame of all variants), the bounds ('covered')
    are those the candidates' keys give, and the answer costs what the full search's does."""
    (tmp_path / "s.yaml").write_text(SERIES)
    sw = write(tmp_path / "sw.yaml", """\
        engine: s.yaml
        combine: zip
        settings: {metric: complex, families: "P,+B", max_order: 3, tolerance: 0.03}
        delays:
          ta: [0.004, 0.005, 0.007]
          tb: [0.001, 0.008, 0.0005]
        """)
    s = Study(sw, tmp_path / "c")
    frame = s.frame()
    searched = sorted(set(frame.order[:1]) | {0})
    assert 2 not in searched                                 # the widest ta is not searched
    R = RobustProblem(s.problems, s.names, s.own)
    # the frame's candidates are the full problem's, fitted on 2 pi fmax max(ta)
    for mine, full in zip(frame.candidates, R.slot_candidates):
        assert [a.key for a in mine] == [a.key for a in full]
    band = round(2 * np.pi * 50 * 0.007, 3)
    assert any(a.name.endswith(f"@{band:g}") for a in frame.candidates[0])
    # covered by the candidates' keys (the robust ones among each variant's own)
    by_keys = [all({a.key for a in frame.candidates[c]} <= {a.key for a in own}
                   for c, own in zip(frame.cols[v], P.slot_candidates))
               for v, P in enumerate(s.problems)]
    assert list(frame.covered) == by_keys and not all(by_keys)
    got, built = s.active(active=1, grow=1)
    assert_same_answer(got, s.full)


def test_variants_with_other_candidates_are_refused(tmp_path):
    """Engine files whose selection blocks offer other candidates: one line, by both searches."""
    from selector.batch.sweep import variants_from_files
    from selector.errors import InputError
    (tmp_path / "a.yaml").write_text(SERIES)
    (tmp_path / "b.yaml").write_text(SERIES.replace("tolerance: 0.05}",
                                                    "tolerance: 0.05, max_order: 2}"))
    vs = variants_from_files([tmp_path / "a.yaml", tmp_path / "b.yaml"])
    st = BatchSettings(compare=False)
    with pytest.raises(InputError, match="variant 'b' has other candidates than 'a'"):
        run_batch(vs, st, jobs=1)
    problems = [st.problem(v.engine()) for v in vs]
    with pytest.raises(InputError, match="other candidates"):
        RobustProblem(problems, ["a", "b"])
