"""Band-optimal ``B`` candidates in the search, the lock files and the table (issue 8).

Oracles: closed forms of the Padé errors of a pure delay (``P1,1``: phase error
``x - 2 atan(x/2)``), the Chebyshev equioscillation of the one-parameter all-pass ``B1,1``
(solved here with ``scipy.optimize.brentq``), python-control's ``control.pade`` for the Padé rows
of the table, and the exhaustive search for the screened one.
"""

from __future__ import annotations

import json
from pathlib import Path

import control
import numpy as np
import pytest
from scipy.optimize import brentq

from selector.approximants import approximant, parse
from selector.approximants.band import clear_caches, fit_counts
from selector.cli import main
from selector.errors import InputError
from selector.lock import check_lock, read_lock
from selector.model import load_engine
from keyword_select import search
from selector.selection import Problem
from selector.spec import Families, ScoringSpec

DATA = Path(__file__).resolve().parent / "data"
ONE_PATH = DATA / "select_one_delay.yaml"
ONE = load_engine(ONE_PATH)          # y = u(t - 0.002): W = e^{-jx}, x = 2 pi f tau
TWO = load_engine(DATA / "select_two_delays.yaml")

X1 = 2 * np.pi * 50 * 0.002          # band of the one-delay model at fmax = 50 Hz
# complex metric on a pure delay: error = max_x |F(jx) - e^{-jx}| (|W_e| = 1)
E_P11 = 2 * np.sin((X1 - 2 * np.arctan(X1 / 2)) / 2)     # phase error grows with x
_x = np.linspace(0.0, X1, 200_001)
E_T01 = float(np.max(np.abs(1 / (1 + 1j * _x) - np.exp(-1j * _x))))


def _b11_minimax(X):
    """Minimax all-pass (1 - cz)/(1 + cz) on [0, X]: phase error d(x) = x - 2 atan(cx) has its
    interior minimum at x* = sqrt(2c - 1)/c; optimal c equioscillates, d(X) = -d(x*).  Returns
    (c, max |F - e^{-jx}| = 2 sin(d(X)/2))."""
    d = lambda c, x: x - 2 * np.arctan(c * x)
    xs = lambda c: np.sqrt(2 * c - 1) / c
    c = brentq(lambda c: d(c, X) + d(c, xs(c)), 0.5 + 1e-12, 5.0, xtol=1e-14)
    return c, 2 * np.sin(d(c, X) / 2)


def _band_label(x):
    return f"{float(f'{x:.4g}'):g}"


def split_families(value):
    f = Families.parse(value)
    return f.closed, f.band_fractions


def test_families_spelling():
    assert split_families("+B") == (None, (1.0,))
    assert split_families("B") == (("none",), (1.0,))
    assert split_families("P,+B") == (("P",), (1.0,)) == split_families(["P", "b"])
    assert split_families("R(T0,1),P") == (("R(T0,1)", "P"), ())
    assert split_families("+B@0.5/0.75/1") == (None, (0.5, 0.75, 1.0))
    with pytest.raises(InputError, match="band fractions"):
        split_families("B@1.5")
    # naming no family is not the default said another way (it was taken for it: a review)
    for empty in ("", ",,,", [" "], []):
        with pytest.raises(InputError, match="no family named in"):
            split_families(empty)
    P = Problem(TWO, ScoringSpec.for_engine(TWO, max_order=2, families="B"))
    for s, cands in zip(P.slots, P.slot_candidates):
        assert {a.family for a in cands} == {"none", "B"}
    P = Problem(TWO, ScoringSpec.for_engine(TWO, max_order=2, families="P,+B"))
    assert {a.family for c in P.slot_candidates for a in c} == {"none", "P", "B"}


def test_b_candidates_fitted_per_delay_band_and_cached():
    """Each slot's B candidates are fitted on that delay's own band 2 pi fmax tau (per link:
    the link's delay's), m in {0, n-1, n}; a second problem does not refit."""
    for per_link in (False, True):
        P = Problem(TWO, ScoringSpec.for_engine(TWO, fmax=50, max_order=3, families="+B",
                                                per_link=per_link))
        for s, cands in zip(P.slots, P.slot_candidates):
            label = _band_label(2 * np.pi * 50 * s.tau)
            names = {a.name for a in cands if a.family == "B"}
            assert names == {f"B{m},{n}@{label}" for n in (1, 2, 3) for m in {0, n - 1, n}}
            assert all(a.rhp_poles == 0 for a in cands if a.family == "B")
            # the common closed-form candidates come first, identical in every slot
            assert cands[:len(P.common)] == P.common
    made = fit_counts()
    Problem(TWO, ScoringSpec.for_engine(TWO, fmax=50, max_order=3, families="+B"))
    assert fit_counts() == made                       # neither refitted nor read from disk


@pytest.mark.parametrize("tol", [0.12, 0.1, 0.05])
def test_plus_b_search_equals_exhaustive(tol):
    kw = dict(tolerance=tol, metric="complex", max_order=4, compare=False, families="+B")
    fast = search(TWO, **kw)
    full = search(TWO, exhaustive=True, **kw)
    assert fast.feasible == full.feasible
    assert fast.added_states == full.added_states
    assert fast.max_error == pytest.approx(full.max_error, rel=1e-12)
    assert fast.names == full.names
    # here B wins: a B is chosen, and without B the search needs more states or fails
    # (t2 = 0.02 s: band 6.28, where Padé/Paynter of order <= 4 are far from e^{-jx})
    assert fast.feasible and any(v.startswith("B") for v in fast.names.values())
    plain = search(TWO, tolerance=tol, metric="complex", max_order=4, compare=False)
    assert not plain.feasible or plain.added_states > fast.added_states


def test_b_lowers_the_order_of_a_pure_delay():
    """Complex metric on y = u(t - tau): order 1 costs E_P11 (P1,1) or E_T01 (T0,1) with Padé,
    and the equioscillating B1,1 error with B.  Between them, Padé needs order 2, B order 1."""
    c, e_b11 = _b11_minimax(X1)
    assert e_b11 < min(E_P11, E_T01) / 3
    b = approximant(f"B1,1@{X1}")
    assert b.num[1] == pytest.approx(-c, rel=2e-3) and b.den[1] == pytest.approx(c, rel=2e-3)
    tol = np.sqrt(e_b11 * min(E_P11, E_T01))
    p = search(ONE, 50, tolerance=tol, metric="complex", max_order=3, compare=False, families="P")
    assert p.feasible and p.added_states == 2
    s = search(ONE, 50, tolerance=tol, metric="complex", max_order=3, compare=False,
               families="P,+B")
    assert s.feasible and s.added_states == 1
    assert s.names == {"tau": f"B1,1@{_band_label(X1)}"}
    assert s.max_error == pytest.approx(e_b11, rel=2e-3)
    # at a tolerance just below the minimax error no order-1 B passes either
    s = search(ONE, 50, tolerance=e_b11 * 0.99, metric="complex", max_order=3, compare=False,
               families="P,+B")
    assert s.added_states == 2


def test_lock_round_trip_with_b(tmp_path, capsys):
    _, e_b11 = _b11_minimax(X1)
    tol = np.sqrt(e_b11 * E_P11)
    lock = tmp_path / "one.lock.json"
    args = [str(ONE_PATH), "--fmax", "50", "--metric", "complex", "--tolerance", str(float(tol)),
            "--max-order", "3", "--families", "P,+B", "--no-progress"]
    assert main(args + ["--lock", str(lock)]) == 0
    d = json.loads(lock.read_text())
    name = f"B1,1@{_band_label(X1)}"
    assert d["selection"]["tau"]["approximant"] == name and d["families"] == ["P", "+B"]
    before = approximant(name)
    clear_caches()                    # as a fresh process: the name alone gives the same function
    after = approximant(name)
    assert after is not before and after.name == name == parse(name)[2]
    np.testing.assert_array_equal(after.num, before.num)
    np.testing.assert_array_equal(after.den, before.den)
    capsys.readouterr()
    assert main([str(ONE_PATH), "--check", str(lock), "--no-progress"]) == 0
    assert "OK" in capsys.readouterr().out
    # the same lock on a longer delay: the locked B (fitted for the old band) fails
    moved = tmp_path / "one_long.yaml"
    moved.write_text(ONE_PATH.read_text().replace("tau: 0.002 ", "tau: 0.004 "))
    res = check_lock(load_engine(moved), read_lock(lock))
    assert not res.ok and "no longer meets" in str(res)


def test_b_names_parse_to_the_object_name():
    assert parse("b2,2 @ 10.0512")[2] == "B2,2@10.05" == approximant("B2,2@10.0512").name
    with pytest.raises(InputError):
        parse("B1,1@0")
    with pytest.raises(InputError):
        parse("B1,1@abc")


def _pade_objective(m, n, band):
    """Padé error from python-control on a dense grid: phase (deg) for m = n, else |F - e|."""
    num, den = control.pade(1.0, n, m)
    x = np.linspace(0.0, band, 40001)
    F = np.polyval(num, 1j * x) / np.polyval(den, 1j * x)
    if m == n:
        return float(np.degrees(np.max(np.abs(np.unwrap(np.angle(F)) + x))))
    return float(np.max(np.abs(F - np.exp(-1j * x))))


def test_table_compares_b_with_pade_and_paynter(tmp_path, capsys):
    """Wide band x_max = 2 pi 50 0.02 = 6.28: every B row beats (<=) Padé and Paynter of the
    same degrees; the preliminary choice counts B."""
    out = tmp_path / "t.json"
    assert main(["table", "--tau", "0.02", "--fmax", "50", "--max-order", "3",
                 "--families", "+B", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "band-optimal against Pade/Paynter" in text and "B2,2@6.283" in text
    d = json.loads(out.read_text())["delays"][0]
    rows = d["band_comparison"]
    obj = lambda r: r["phase_deg"] if r["m"] == r["n"] else r["absolute"]
    pairs = {(r["m"], r["n"]) for r in rows}
    assert pairs == {(m, n) for n in (1, 2, 3) for m in {0, n - 1, n}}
    for m, n in pairs:
        same = [r for r in rows if (r["m"], r["n"]) == (m, n)]
        b = [r for r in same if r["family"] == "B"]
        assert len(b) == 1 and b[0]["name"] == f"B{m},{n}@6.283"
        pade = next(r for r in same if r["family"] == "P")
        assert obj(pade) == pytest.approx(_pade_objective(m, n, 6.283), rel=1e-3, abs=1e-9)
        for r in same:
            assert obj(b[0]) <= obj(r) * (1 + 1e-9)
        # clearly better where the order can follow the band at all (B0,n, B1,2 and order 1
        # saturate on it: F ~ 0 with error ~1, or a phase error >= 180 deg, like Padé)
        if (m, n) in ((2, 2), (2, 3), (3, 3)):
            assert obj(b[0]) < 0.7 * min(obj(r) for r in same if r["family"] != "B")
    # the B fits are candidates of the preliminary choice: at order 3, B3,3 has the smallest
    # phase error and zero amplitude error of the all-pass forms
    assert any(r["family"] == "B" for r in d["rows"])
    assert d["choice"] is not None and d["choice"].startswith("B")


def test_table_b_alone_and_json_without_b(tmp_path, capsys):
    out = tmp_path / "t.json"
    assert main(["table", "--tau", "0.011", "--fmax", "50", "--max-order", "2",
                 "--families", "B", "--json", str(out)]) == 0
    d = json.loads(out.read_text())["delays"][0]
    assert {r["family"] for r in d["rows"]} == {"none", "B"}
    # the comparison still shows Padé and Paynter next to B
    assert {r["family"] for r in d["band_comparison"]} == {"P", "Pi", "B"}
    assert main(["table", "--tau", "0.011", "--fmax", "50", "--max-order", "2",
                 "--json", str(out)]) == 0
    assert "band_comparison" not in json.loads(out.read_text())["delays"][0]
