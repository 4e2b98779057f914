"""Error curves, their true maxima, the preliminary choice, the RHP audit and `table`."""

import json
import math

import numpy as np
import pytest

from selector.approximants import approximant, candidates, unwrapped_phase
from selector.approximants.accuracy import error_curves, max_errors, preliminary_choice
from selector.approximants.audit import paper_claim_mismatches
from selector.cli import main
from selector.errors import InputError


def _closed_form_errors(name, x):
    """|dA|, |dphi| (deg) from np.polyval + np.unwrap on a very dense grid (independent path)."""
    a = approximant(name)
    F = np.polyval(a.num[::-1], 1j * x) / np.polyval(a.den[::-1], 1j * x)
    return np.abs(np.abs(F) - 1), np.abs(np.degrees(np.unwrap(np.angle(F)) + x))


def test_none_and_first_order_closed_forms():
    xm = 2.7
    none, t01, p11 = max_errors(["none", "T0,1", "P1,1"], xm)
    assert none.max_phase == pytest.approx(math.degrees(xm), rel=1e-14) and none.max_amp == 0
    # T0,1 = 1/(1+jx): |F| = 1/sqrt(1+x^2), phase -atan x: both errors grow monotonically
    assert t01.max_amp == pytest.approx(1 - 1 / math.sqrt(1 + xm**2), rel=1e-13)
    assert t01.max_phase == pytest.approx(math.degrees(xm - math.atan(xm)), rel=1e-13)
    # P1,1: phase -2 atan(x/2)
    assert p11.max_amp < 1e-15
    assert p11.max_phase == pytest.approx(math.degrees(xm - 2 * math.atan(xm / 2)), rel=1e-13)
    assert p11.x_phase == pytest.approx(xm)


@pytest.mark.parametrize("name, xm", [("Pi2,2", 3.4557519189487724), ("T0,4", 3.4557519189487724),
                                      ("P2,4", 6.0), ("Pi0,3", 5.0), ("R2(T0,2)", 8.0),
                                      ("P6,6", 14.0)])
def test_maxima_are_true_maxima(name, xm):
    """Refined maxima >= the maxima of a 10^6-point grid and within 1e-9 of them."""
    x = np.linspace(0, xm, 1_000_001)
    dA, dphi = _closed_form_errors(name, x)
    (r,) = max_errors([name], xm)
    assert r.max_amp >= dA.max() - 1e-15 and r.max_amp == pytest.approx(dA.max(), rel=1e-9, abs=1e-15)
    assert r.max_phase >= dphi.max() - 1e-12 and r.max_phase == pytest.approx(dphi.max(), rel=1e-9)


def test_interior_phase_maximum_of_paynter():
    """Pi2,2's phase error on [0, 3.456] peaks inside (the paper's Fig. 3 shape)."""
    (r,) = max_errors(["Pi2,2"], 3.4557519189487724)
    assert 0 < r.x_phase < 3.45
    # at the peak d(dphi)/dx = 0: 1 = d/dx [2 atan2(pi^2 x / 2, pi^2 - x^2)]
    x = r.x_phase
    h = 1e-6
    f = lambda t: t - 2 * math.atan2(math.pi**2 * t / 2, math.pi**2 - t * t)
    assert abs((f(x + h) - f(x - h)) / (2 * h)) < 1e-5


def test_unwrapped_phase_matches_numpy_unwrap_high_order():
    x = np.linspace(0, 40, 200_001)
    names = ["P20,20", "T0,9", "Pi15,15", "R20(P1,1)", "P3,12"]
    ph = unwrapped_phase(names, x)
    for name, p in zip(names, ph):
        a = approximant(name)
        F = np.polyval(a.num[::-1], 1j * x) / np.polyval(a.den[::-1], 1j * x)
        np.testing.assert_allclose(p, np.unwrap(np.angle(F)), atol=1e-8, err_msg=name)


def test_error_curves_signed():
    (c,) = error_curves("T0,1", [0.0, 1.0])
    assert c.amplitude[1] == pytest.approx(1 / math.sqrt(2) - 1)
    assert c.phase_deg[1] == pytest.approx(math.degrees(1 - math.pi / 4))
    with pytest.raises(InputError):
        error_curves("T0,1", [-1.0])


def test_preliminary_choice_against_independent_errors():
    """tau = 0.011 s, fmax = 50 Hz: the choice is what dense closed-form errors say."""
    tau, fmax, at, pt = 0.011, 50.0, 0.05, 15.0
    c = preliminary_choice(tau, fmax, at, pt, max_order=4)
    xm = 2 * math.pi * fmax * tau
    assert c.x_max == pytest.approx(xm)
    x = np.linspace(0, xm, 200_001)
    ok = {}
    for a in candidates(4):
        dA, dphi = _closed_form_errors(a.name, x)
        ok[a.name] = (a.order, max(dA.max() / at, dphi.max() / pt))
    feasible = sorted((v, n) for n, v in ok.items() if v[1] <= 1)
    assert list(c.feasible) == [n for _, n in feasible]
    assert c.best == feasible[0][1] == "Pi2,2"
    assert c.per_family["P"] == ("P3,3",)


def test_rhp_poles_rejected_unless_allowed():
    c = preliminary_choice(0.005, 50, 0.5, 2.0, candidates=["T5,5", "T6,6", "P3,3"])
    assert "T5,5" in c.rejected and "T5,5" not in c.feasible
    c2 = preliminary_choice(0.005, 50, 0.5, 2.0, candidates=["T5,5", "P3,3"], allow_rhp_poles=True)
    assert "T5,5" in c2.feasible


def test_no_candidate_meets_tolerance():
    c = preliminary_choice(0.1, 50, 1e-6, 1e-6, max_order=2)
    assert c.best is None and c.feasible == ()


def test_paper_claim_audit():
    """Taylor partial sums of e^z are Hurwitz only up to degree 4: T0,5 and T5,5 break
    the paper's 'no RHP poles for n <= 5'; every other claim holds."""
    taylor = lambda n: [1 / math.factorial(k) for k in range(n, -1, -1)]   # descending
    assert np.sum(np.roots(taylor(4)).real > 0) == 0
    assert np.sum(np.roots(taylor(5)).real > 0) == 2      # the denominator of T0,5
    found = {(m.name, m.claim) for m in paper_claim_mismatches()}
    assert found == {("T0,5", "no RHP poles"), ("T5,5", "no RHP poles")}
    assert approximant("T0,4").rhp_poles == 0 and approximant("T0,5").rhp_poles == 2


def test_rhp_zero_counts():
    assert approximant("P3,3").rhp_zeros == 3 and approximant("P1,4").rhp_zeros == 1
    assert approximant("R4(T0,2)").rhp_zeros == 0 and approximant("Pi0,5").rhp_zeros == 0


def test_table_command(tmp_path, capsys):
    out = tmp_path / "t.json"
    rc = main(["table", "--tau", "0.011", "--fmax", "50", "--phase-tol", "15", "--amp-tol",
               "0.05", "--max-order", "4", "--json", str(out)])
    assert rc == 0
    text = capsys.readouterr().out
    line = next(l for l in text.splitlines() if "Pi2,2" in l and "CHOICE" in l)
    assert "0/2" in line
    assert "T0,5: paper says no RHP poles" in text
    doc = json.loads(out.read_text())
    assert doc["delays"][0]["choice"] == "Pi2,2"
    rows = {r["name"]: r for r in doc["delays"][0]["rows"]}
    assert rows["none"]["max_phase_deg"] == pytest.approx(math.degrees(2 * math.pi * 50 * 0.011))


def test_table_several_taus_and_families(capsys):
    rc = main(["table", "--tau", "0.0019", "0.032", "--fmax", "50", "--families", "P", "Pin",
               "--max-order", "3"])
    assert rc == 0
    text = capsys.readouterr().out
    assert text.count("delay tau=") == 2 and "R(P1,1)" not in text.split("RHP audit")[0]


@pytest.mark.parametrize("argv", [["table", "--fmax", "50"],
                                  ["table", "--tau", "0.01"],
                                  ["table", "--tau", "-1", "--fmax", "50"],
                                  ["table", "--tau", "0.01", "--fmax", "50", "--families", "Q"]])
def test_table_bad_input(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("select-approximants: error:") and "\n" not in err
