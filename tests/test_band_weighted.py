"""Engine-sensitivity-weighted band-optimal fits ``Bw`` (issue 8, last goal).

Independent numbers: the uniform fit (w = 1 is the same problem), the weighted error of the
uniform fit computed here with numpy from its coefficients, the state counts documented in
``engines/staged_combustion.yaml`` (7 added states at 5 % without band-optimal candidates,
best 6-state set 5.3 %), and the naive full-matrix solve of :func:`naive_max_error`.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from selector.approximants.band import WEIGHT_POINTS, clear_caches, fit_band, fit_weighted
from selector.errors import InputError
from selector.selection.evaluate import band_grid, naive_gains, naive_max_error
from selector.lock import check_lock, read_lock, write_lock
from selector.model import load_engine
from keyword_select import search
from selector.selection import Problem
from selector.selection.candidates import sensitivity_weights
from selector.spec import Families, ScoringSpec

ROOT = Path(__file__).resolve().parents[1]
STAGED = ROOT / "engines" / "staged_combustion.yaml"


def _weighted_max(num, den, band, x_nodes, w_nodes):
    """max_x w(x) |F(jx) - e^{-jx}| (m < n) on a fine grid, straight numpy."""
    x = np.linspace(0.0, band, 20001)
    F = np.polyval(np.asarray(num)[::-1], 1j * x) / np.polyval(np.asarray(den)[::-1], 1j * x)
    w = np.interp(x, x_nodes, w_nodes)
    return float(np.max(w * np.abs(F - np.exp(-1j * x))))


@pytest.mark.parametrize("m, n, band", [(2, 2, 4.0), (1, 2, 3.0), (0, 2, 2.0)])
def test_unit_weight_is_the_uniform_fit(m, n, band):
    u, w = fit_band(m, n, band), fit_weighted(m, n, band, np.ones(WEIGHT_POINTS))
    assert w.error == pytest.approx(u.error, rel=1e-8)
    np.testing.assert_allclose(w.den, u.den, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(w.num, u.num, rtol=1e-7, atol=1e-9)
    assert w.name.startswith(f"Bw{m},{n}@") and "#" in w.name


def test_weights_reduce_the_weighted_error():
    band = 6.0
    x = np.linspace(0.0, band, WEIGHT_POINTS)
    wts = np.exp(-((x - 2.0) / 0.8) ** 2) + 0.05          # sensitive around x = 2
    u, w = fit_band(2, 3, band), fit_weighted(2, 3, band, wts)
    wn = wts / wts.max()
    eu = _weighted_max(u.num, u.den, band, x, wn)
    ew = _weighted_max(w.num, w.den, band, x, wn)
    assert ew < 0.5 * eu                    # far better where it matters
    assert ew == pytest.approx(w.error, rel=2e-3)
    assert w.num[0] == 1 and w.den[0] == 1  # F(0) = 1
    assert np.all(np.roots(np.asarray(w.den)[::-1]).real < 0)
    # deterministic: the same weights (up to rounding noise and scale) give the same fit
    clear_caches()
    again = fit_weighted(2, 3, band, 3.0 * wts * (1 + 1e-9))
    assert again.name == w.name
    np.testing.assert_array_equal(again.den, w.den)


def test_bad_weights():
    with pytest.raises(InputError, match="weights"):
        fit_weighted(1, 2, 3.0, np.ones(5))
    with pytest.raises(InputError, match="weights"):
        fit_weighted(1, 2, 3.0, np.r_[0.0, np.ones(WEIGHT_POINTS - 1)])


def test_spelling():
    assert Families.parse("+Bw") == Families(None, (), True)
    assert Families.parse("Bw") == Families(("none",), (), True)
    assert Families.parse("P,+B,+Bw") == Families(("P",), (1.0,), True)
    assert Families.parse("P,+B") == Families(("P",), (1.0,), False)
    for text in ("+Bw", "Bw", "P,+B,+Bw", "+B@0.5/1", "R(T0,1),P"):
        f = Families.parse(text)
        assert Families.parse(f.spelling()) == f


def test_sensitivity_is_the_first_order_gain_change():
    """w(x)|Δ| predicts the relative gain change of a small constant Δ on one delay."""
    eng = load_engine(STAGED)
    P = Problem(eng, ScoringSpec.for_engine(eng, fmax=50.0, max_order=1, families="P"))
    i = [s.label for s in P.slots].index("tau22r")           # a delay with two links
    x_max = 2 * np.pi * 50.0 * P.slots[i].tau
    w = sensitivity_weights(P.evaluator, i, x_max)
    f = np.linspace(0.0, 50.0, WEIGHT_POINTS)[1:]
    eps = 1e-6

    class Shift:          # F = e^{-jx} (1 + eps): |Δ| = eps, exact otherwise
        def response(self, x):
            return np.exp(-1j * np.asarray(x)) * (1 + eps)

    We = naive_gains(eng, f)
    Wd = naive_gains(eng, f, {"tau22r": Shift()})
    rel = np.max(np.abs(Wd - We) / np.abs(We), axis=1) / eps
    # w is sampled at x = 2 pi f tau on the same nodes (interpolated from the scoring grid)
    np.testing.assert_allclose(w[1:], rel, rtol=2e-2)


@pytest.mark.slow
def test_staged_combustion_needs_fewer_states_with_Bw(tmp_path):
    eng = load_engine(STAGED)
    base = search(eng, 50.0, tolerance=0.05, compare=False)
    # the minimum (documented in the yaml) is proven independently of the search by the
    # oracle of test_minimality_oracle.py, and so is the 6 below
    assert base.feasible and base.added_states == 7
    sel = search(eng, 50.0, tolerance=0.05, max_order=2, families="+Bw", compare=False)
    assert sel.feasible and sel.added_states == 6
    assert any(c.approximant.startswith("Bw") for c in sel.choices)
    # the winner's error, recomputed by the naive full solve with the chosen objects
    P = Problem(eng, ScoringSpec.for_engine(eng, fmax=50.0, tolerance=0.05, max_order=2,
                                            families="+Bw"))
    objs = {}
    for s, c, cands in zip(P.slots, sel.choices, P.slot_candidates):
        objs[s.key] = next(a for a in cands if a.name == c.approximant)
    err = naive_max_error(eng, band_grid(50.0), objs)
    assert err == pytest.approx(sel.max_error, abs=2e-3) and err <= 0.05
    # the lock round-trips: its coefficients rebuild the very functions (bitwise), and a fresh
    # process with no cache checks it from the engine file and the lock alone
    path = tmp_path / "staged.lock"
    write_lock(sel, path)
    lock = read_lock(path)
    for c in sel.choices:
        if c.function.family in ("B", "Bw"):
            back = lock.functions[c.delay]
            assert (back.name, back.family, back.key) == (c.approximant, c.function.family,
                                                          c.function.key)
            np.testing.assert_array_equal(back.num, c.function.num)
            np.testing.assert_array_equal(back.den, c.function.den)
    assert any(f.family == "Bw" for f in lock.functions.values())
    chk = check_lock(eng, lock)
    assert chk.ok, chk.messages
    env = dict(os.environ, SELECTOR_CACHE_DIR="off")
    run = subprocess.run([sys.executable, "-m", "selector.cli", str(STAGED), "--check", str(path),
                          "--no-progress"], cwd=ROOT, env=env, capture_output=True, text=True,
                         timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "OK" in run.stdout
    # reports, plots and gains resolve the weighted names fitted by this search
    from selector.approximants import approximant
    from selector.output.document import write_report
    from selector.analysis.exhibits import exhibits
    from selector.analysis.frequency import gains

    for c in sel.choices:       # the choices carry their functions; a Bw name alone does not
        assert c.function.name == c.approximant
        if c.approximant.startswith("Bw"):
            with pytest.raises(InputError, match="defined by its coefficients"):
                approximant(c.approximant)
    W = gains(eng, [10.0], sel.selection_map)
    assert all(np.isfinite(w).all() for w in W.values())
    md, html, *_ = write_report(exhibits(eng, sel), tmp_path / "report")
    assert "Bw" in Path(md).read_text(encoding="utf-8")


def test_unknown_weighted_name_is_one_line_error():
    from selector.approximants import approximant
    from selector.errors import InputError

    with pytest.raises(InputError, match="engine-weighted"):
        approximant("Bw2,2@3.456#000000")


# the sensitivity of a 13-delay engine's chamber delay (band 0.6283) at which the order-5 fit
# ends on the damping floor: its raised start for order 6 sits on the floor up to rounding
FLOOR_CASE = [1.0, 0.946, 0.826, 0.727, 0.616, 0.505, 0.401, 0.31, 0.231, 0.216, 0.245, 0.277,
              0.301, 0.311, 0.306, 0.287, 0.26, 0.228, 0.198, 0.18, 0.182, 0.2, 0.221, 0.24,
              0.253, 0.262, 0.267, 0.27, 0.271, 0.271, 0.27, 0.269, 0.267, 0.264, 0.262, 0.259,
              0.256, 0.254, 0.251, 0.248, 0.245, 0.242, 0.239, 0.236, 0.233, 0.23, 0.228, 0.225,
              0.222, 0.219, 0.217, 0.215, 0.212, 0.21, 0.208, 0.207, 0.205, 0.203, 0.202, 0.201,
              0.2, 0.199, 0.199, 0.199, 0.199]


def test_raising_the_order_keeps_a_start_on_the_damping_floor():
    from selector.approximants.band import MIN_DAMPING
    low = fit_weighted(0, 5, 0.6283, FLOOR_CASE)
    poles = np.roots(np.asarray(low.den)[::-1])
    assert np.min(-poles.real / np.abs(poles)) == pytest.approx(MIN_DAMPING, rel=1e-6)
    high = fit_weighted(0, 6, 0.6283, FLOOR_CASE)
    # never markedly worse than one order lower (it starts from that fit times a fast pole),
    # checked here with numpy on a dense grid of its own
    nodes = np.linspace(0.0, 0.6283, WEIGHT_POINTS)
    assert _weighted_max(high.num, high.den, 0.6283, nodes, FLOOR_CASE) <= \
        _weighted_max(low.num, low.den, 0.6283, nodes, FLOOR_CASE) * (1 + 1e-3)
