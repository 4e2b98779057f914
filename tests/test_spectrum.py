"""Spectrum of the approximated system (selector.spectrum): classification, verdicts, JSON.

Oracles: Lambert-W roots of a scalar delay equation (../shared/REFERENCES.md) and the
characteristic polynomial ``(s - a) den(s) - b num(s)`` built from python-control's
``control.pade`` (a peer implementation), the exact roots of ``engines/staged_combustion.yaml``
(checked independently against ``det M`` through their backward error).
"""

import json
from pathlib import Path

import control
import numpy as np
import pytest
from scipy.special import lambertw

from selector.errors import InputError
from selector.model import Engine, load_engine
from selector.analysis.roots import backward_error, exact_roots
from selector.output.report import format_spectrum
from selector.analysis.spectrum import (analyze_spectrum, finite_eigenvalues,
                               modes_match, track_parasitic)

ROOT = Path(__file__).resolve().parents[1]
STAGED = ROOT / "engines" / "staged_combustion.yaml"


def scalar(a, b, tau):
    return Engine(name="scalar", variables=("x",), inputs=(), equations=("e",), D=[[1]],
                  B=[[-a]], C=[[-b]], E=np.zeros((1, 0)), links=[("x", "d")], delays={"d": tau})


A, B, TAU = -0.5, -1.0, 1.0
# rightmost root of x' = -0.5 x - x(t - 1): principal branch of Lambert W
ROOT0 = A + lambertw(B * TAU * np.exp(-A * TAU), 0) / TAU


@pytest.fixture(scope="module")
def scalar_roots():
    return exact_roots(scalar(A, B, TAU), 2.0)


def test_eigenvalues_equal_pade_characteristic_polynomial():
    # peer: control.pade(T, n) num/den (descending); eigenvalues solve (s - a) den - b num = 0
    for n in (1, 3, 5):
        from selector.analysis.system import assemble
        sys = assemble(scalar(A, B, TAU), {"d": f"P{n},{n}"})
        lam = np.sort_complex(finite_eigenvalues(sys.E, sys.A))
        num, den = control.pade(TAU, n)
        poly = np.polysub(np.polymul([1.0, -A], den), B * np.asarray(num))
        expected = np.sort_complex(np.roots(poly))
        assert lam.size == n + 1
        assert all(np.min(np.abs(lam - z)) < 1e-8 * max(1, abs(z)) for z in expected)


def test_convergence_with_pade_order(scalar_roots):
    errs = []
    for n in range(1, 7):
        rep = analyze_spectrum(scalar(A, B, TAU), {"d": f"P{n},{n}"}, 2.0, roots=scalar_roots)
        k = int(np.argmin(np.abs(scalar_roots.roots - ROOT0)))
        i = rep.nearest[k]
        assert i >= 0 and rep.classes[i] == "physical"
        assert np.isclose(rep.error[i], abs(rep.eigenvalues[i] - ROOT0), rtol=1e-6, atol=1e-13)
        errs.append(rep.error[i])
    assert all(e2 < 0.2 * e1 for e1, e2 in zip(errs, errs[1:]))      # fast convergence
    assert errs[-1] < 1e-8


def test_tracking_marks_born_eigenvalues():
    for n in (2, 4):
        lam, born, order = track_parasitic(scalar(A, B, TAU), {"d": f"P{n},{n}"})
        assert order == ["d"]
        assert lam.size == n + 1
        assert sum(b is not None for b in born) == n
        # the real delay-free eigenvalue a + b becomes (one member of) the rightmost pair
        cont = lam[[b is None for b in born]][0]
        cont = cont.conjugate() if cont.imag < 0 else cont
        assert abs(cont - ROOT0) == pytest.approx(np.min(np.abs(lam - ROOT0)), abs=1e-12)


def test_parasitic_rhp_warning_and_exclusion(scalar_roots):
    # T0,6 = 1/(1 + z + ... + z^6/6!) has RHP poles: a parasitic eigenvalue lands in the RHP
    e = scalar(A, B, TAU)
    rep = analyze_spectrum(e, {"d": "T0,6"}, 2.0, roots=scalar_roots)
    rhp = rep.eigenvalues[rep.eigenvalues.real > 0]
    assert rhp.size >= 1
    assert all(rep.classes[int(np.argmin(np.abs(rep.eigenvalues - z)))] == "parasitic" for z in rhp)
    assert rep.parasitic_rhp.size == rhp.size
    assert any("right half-plane" in w for w in rep.warnings)
    assert rep.stable_exact and rep.stable_approximated
    # the full ODE spectrum is unstable: only excluding the parasitic one gives the verdict
    assert np.any(rep.eigenvalues.real > 0)


def test_json_block_is_exactly_the_issue_schema(scalar_roots):
    rep = analyze_spectrum(scalar(A, B, TAU), {"d": "P3,3"}, 2.0, roots=scalar_roots)
    d = json.loads(rep.to_json())
    assert set(d) == {"exact", "certified_count", "count_matches", "approximated",
                      "stable_exact", "stable_approximated", "neutral"}
    assert all(set(r) == {"re", "im", "f_hz", "decrement", "multiplicity"} for r in d["exact"])
    assert all(set(r) == {"re", "im", "f_hz", "decrement", "class", "error"}
               for r in d["approximated"])
    r0 = d["exact"][0]
    assert np.isclose(r0["re"], ROOT0.real) and np.isclose(r0["im"], ROOT0.imag)
    assert np.isclose(r0["f_hz"], ROOT0.imag / (2 * np.pi))
    assert np.isclose(r0["decrement"], -ROOT0.real / (ROOT0.imag / (2 * np.pi)))
    assert d["certified_count"] == scalar_roots.certified_count and d["count_matches"]
    assert d["stable_exact"] is True and d["neutral"] is False
    assert {r["class"] for r in d["approximated"]} <= {"physical", "parasitic"}
    text = format_spectrum(rep)
    assert "Exact roots" in text and "Verdicts" in text and "certified count" in text


def test_modes_match(scalar_roots):
    e = scalar(A, B, TAU)
    good = analyze_spectrum(e, {"d": "P8,8"}, 1.0)
    assert modes_match(good, 0.01, 0.01)
    bad = analyze_spectrum(e, {"d": "P1,1"}, 1.0)
    assert not modes_match(bad, 0.001, 0.001)


def test_unknown_delay_is_an_input_error():
    with pytest.raises(InputError):
        analyze_spectrum(scalar(A, B, TAU), {"nope": "P1,1"}, 2.0)


@pytest.fixture(scope="module")
def staged():
    if not STAGED.exists():
        pytest.skip("engines/staged_combustion.yaml does not exist")
    e = load_engine(STAGED)
    return e, exact_roots(e, 50.0)


def test_staged_combustion_classification(staged):
    e, rs = staged
    assert rs.count_matches and rs.stable and rs.stability_certified
    # the paper's choice (section 4): chamber delays dropped, T0,1 / P2,2 / P2,2 for the others
    names = sorted(e.delays, key=e.delays.get)          # tKr, tK, t22r, t22, t26 by value
    sel = {names[0]: "none", names[1]: "none", names[2]: "T0,1", names[3]: "P2,2",
           names[4]: "P2,2"}
    rep = analyze_spectrum(e, sel, 50.0, roots=rs)
    phys = np.flatnonzero(np.array(rep.classes) == "physical")
    assert phys.size >= 3
    for i in phys:
        r = rep.matched_root[i]
        assert backward_error(e, np.array([r]))[0] < 1e-12           # a true root of det M
        if rep.in_band[i] and r.real >= rs.box[0]:
            assert np.min(np.abs(rs.roots - (r.conjugate() if r.imag < 0 else r))) < 1e-8
    # every physical eigenvalue in the band is the chosen match of its root
    for i in phys[rep.in_band[phys]]:
        k = int(np.argmin(np.abs(rs.roots - rep.matched_root[i])))
        assert rep.nearest[k] == i


def test_staged_combustion_high_order_matches_every_mode(staged):
    """P6,6 everywhere resolves every exact root it can: |s| tau_max <= 8 (its phase error there
    is < 1.5 deg), and every eigenvalue it calls physical sits on an exact root."""
    e, rs = staged
    rep = analyze_spectrum(e, {d: "P6,6" for d in e.delays}, 50.0, roots=rs)
    resolvable = rs.in_band & (np.abs(rs.roots) * max(e.delays.values()) <= 8.0)
    assert resolvable.sum() >= 6                   # the oscillatory modes and the slow real ones
    assert np.all(rep.nearest[resolvable] >= 0)
    phys = np.array([c == "physical" for c in rep.classes])
    in_band = np.abs(rep.eigenvalues.imag) <= 2 * np.pi * 50.0
    # every physical eigenvalue is a root of the exact det M to within 2 % of its modulus
    rel = np.abs(rep.eigenvalues - rep.matched_root) / np.abs(rep.eigenvalues)
    assert np.all(rel[phys & in_band] < 0.02)
    assert rep.stable_approximated == rep.stable_exact


def test_cli_spectrum_tables_and_json(tmp_path, capsys):
    from selector.cli import main
    path = ROOT / "engines" / "gas_generator.yaml"
    if not path.exists():
        pytest.skip("engines/gas_generator.yaml does not exist")
    out = tmp_path / "sel.json"
    main([str(path), "--fmax", "50", "--spectrum", "--no-progress", "--json", str(out)])
    text = capsys.readouterr().out
    assert "Exact roots" in text and "Approximated eigenvalues" in text and "Verdicts" in text
    sp = json.loads(out.read_text())["spectrum"]
    assert set(sp) == {"exact", "certified_count", "count_matches", "approximated",
                       "stable_exact", "stable_approximated", "neutral"}
    # the exact roots written are roots of det M of the file's model
    e = load_engine(path)
    z = np.array([r["re"] + 1j * r["im"] for r in sp["exact"]])
    assert z.size and np.all(backward_error(e, z) < 1e-12)
    assert main([str(path), "--fmax", "50", "--modes-tol", "0.05"]) == 2
