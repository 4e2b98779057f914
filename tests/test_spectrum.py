"""Spectrum of the approximated system (selector.analysis.spectrum): classification, matched
and missed roots, verdicts, the modes criterion, JSON.

Oracles: Lambert-W roots of a scalar delay equation (../shared/REFERENCES.md) and the
characteristic polynomial ``(s - a) den(s) - b num(s)`` built from python-control's
``control.pade`` (a peer implementation); for the bundled engines, roots found by a Newton on
``det M`` written in this file (its own ``M(s)``, grid and ring starts) and the documented
matching rule written here.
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
from selector.selection.api import failure_line
from selector.analysis.modes import modes_check, modes_match, modes_verdict
from selector.analysis.spectrum import (MatchTolerance, analyze_spectrum,
                                        finite_eigenvalues, mode_errors, track_parasitic)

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
        # the eigenvalue nearest to the Lambert-W root, and its errors computed here
        i = int(np.argmin(np.abs(rep.eigenvalues - ROOT0)))
        lam = rep.eigenvalues[i]
        e_f = abs(lam.imag - ROOT0.imag) / abs(ROOT0)
        d_a, d_e = -lam.real / (lam.imag / 2 / np.pi), -ROOT0.real / (ROOT0.imag / 2 / np.pi)
        e_d = abs(d_a - d_e) / max(d_e, 0.25)
        assert np.isclose(rep.f_error[i], e_f, rtol=1e-9, atol=1e-15)
        assert np.isclose(rep.decrement_error[i], e_d, rtol=1e-9, atol=1e-15)
        physical = e_f <= 0.2 and e_d <= 0.5
        assert (rep.classes[i] == "physical") == physical
        assert (rep.nearest[k] == i) == physical
        if n == 1:
            # P1,1 puts the rightmost mode at decrement 3.0 instead of 1.84 (+64 %): not a match
            assert not physical and rep.nearest[k] == -1
            continue
        assert np.isclose(rep.error[i], abs(lam - ROOT0), rtol=1e-6, atol=1e-13)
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


def test_json_block_schema_and_matched_roots(scalar_roots):
    rep = analyze_spectrum(scalar(A, B, TAU), {"d": "P3,3"}, 2.0, roots=scalar_roots)
    d = json.loads(rep.to_json())
    assert set(d) == {"exact", "certified_count", "count_matches", "approximated",
                      "stable_exact", "stable_approximated", "exact_verdict",
                      "approximated_verdict", "neutral", "matched",
                      "in_band_roots", "headline", "tolerance", "box", "warnings"}
    assert all(set(r) == {"re", "im", "f_hz", "decrement", "multiplicity", "matched",
                          "eigenvalue", "f_error", "decrement_error"} for r in d["exact"])
    assert all(set(r) == {"re", "im", "f_hz", "decrement", "class", "error", "root", "f_error",
                          "decrement_error", "tracking"} for r in d["approximated"])
    r0 = d["exact"][0]
    assert np.isclose(r0["re"], ROOT0.real) and np.isclose(r0["im"], ROOT0.imag)
    assert np.isclose(r0["f_hz"], ROOT0.imag / (2 * np.pi))
    assert np.isclose(r0["decrement"], -ROOT0.real / (ROOT0.imag / (2 * np.pi)))
    # P3,3: s - a - b F(s) = 0 from control.pade; its eigenvalue nearest ROOT0 is the match
    num, den = control.pade(TAU, 3)
    eig = np.roots(np.polysub(np.polymul([1.0, -A], den), B * np.asarray(num)))
    near = eig[np.argmin(np.abs(eig - ROOT0))]
    assert r0["matched"] is True
    assert np.isclose(r0["eigenvalue"]["re"], near.real) and np.isclose(r0["eigenvalue"]["im"],
                                                                          abs(near.imag))
    assert np.isclose(r0["f_error"], abs(abs(near.imag) - ROOT0.imag) / abs(ROOT0), rtol=1e-6)
    # in-band roots of x' = a x + b x(t - tau), Lambert W branches, 0 <= Im <= 2 pi 2 Hz
    lw = A + lambertw(B * TAU * np.exp(-A * TAU), np.arange(-8, 9)) / TAU
    n_band = int(np.sum((lw.imag >= 0) & (lw.imag <= 4 * np.pi) & (lw.real >= -40.0)))
    assert d["in_band_roots"] == n_band == len(d["exact"])
    assert d["matched"] == sum(r["matched"] for r in d["exact"])
    assert d["headline"].startswith(f"{d['matched']} of {n_band} in-band exact roots matched")
    missed = [r for r in d["exact"] if not r["matched"]]
    for r in missed:
        assert f"{r['f_hz']:.4g} Hz" in d["headline"] and r["eigenvalue"] is None
    assert d["certified_count"] == scalar_roots.certified_count and d["count_matches"]
    assert d["stable_exact"] is True and d["neutral"] is False
    assert {r["class"] for r in d["approximated"]} <= {"physical", "parasitic"}
    text = format_spectrum(rep)
    assert "Exact roots" in text and "Verdicts" in text and "certified count" in text
    assert text.splitlines()[2] == rep.headline
    assert text.count("MISSED") == len(missed)


def test_mode_errors_closed_forms():
    fmax = 50.0
    # the 64.5 Hz root: decrement 0.098, approximated 0.48 (five times too large)
    f = 64.5
    r = -0.098 * f + 2j * np.pi * f
    lam = -0.48 * f + 2j * np.pi * f
    e_f, e_d, dist = mode_errors(lam, r, fmax)
    assert e_f == 0.0 and np.isclose(e_d, (0.48 - 0.098) / 0.25) and dist > 1
    # a real root: relative distance |lambda - r| / |r|
    e_f, e_d, dist = mode_errors(-304.8422672281948, -313.8103516, fmax)
    assert np.isclose(e_f, (313.8103516 - 304.8422672281948) / 313.8103516) and np.isnan(e_d)
    assert np.isclose(dist, e_f / 0.2)
    # a real eigenvalue never matches an oscillatory root (no decrement)
    assert mode_errors(-50.0, -19.47 + 97.82j, fmax)[1] == np.inf
    # near 0 the scale is floored at 0.01 * 2 pi fmax
    e_f, _, _ = mode_errors(1e-3, 0.0, fmax)
    assert np.isclose(e_f, 1e-3 / (0.01 * 2 * np.pi * fmax))
    with pytest.raises(ValueError):
        MatchTolerance(frequency=0.0)


def test_modes_verdict_scalar(scalar_roots):
    e = scalar(A, B, TAU)
    good = analyze_spectrum(e, {"d": "P8,8"}, 1.0)
    v = modes_verdict(good, 0.01, 0.01)
    assert v and v.ok and modes_match(good, 0.01, 0.01) and not v.failing
    assert "modes criterion met" in v.message
    # P1,1: the rightmost mode (decrement 1.84, Lambert W) is not matched at all -> named
    bad = analyze_spectrum(e, {"d": "P1,1"}, 1.0)
    v = modes_verdict(bad, 0.001, 0.001)
    assert not v and not modes_match(bad, 0.001, 0.001)
    f0 = ROOT0.imag / (2 * np.pi)
    assert any(abs(c.f_hz - f0) < 1e-9 for c in v.failing)
    assert f"{f0:.4g} Hz" in v.message and "missed" in v.message
    # P3,3 matches it; the errors in the verdict are those computed here from control.pade
    mid = analyze_spectrum(e, {"d": "P3,3"}, 1.0, tracking=False)
    num, den = control.pade(TAU, 3)
    eig = np.roots(np.polysub(np.polymul([1.0, -A], den), B * np.asarray(num)))
    lam = eig[np.argmin(np.abs(eig - ROOT0))]
    lam = lam.conjugate() if lam.imag < 0 else lam
    fa = lam.imag / (2 * np.pi)
    e_f = (fa - f0) / f0
    e_d = -lam.real / fa + ROOT0.real / f0
    v = modes_verdict(mid, abs(e_f) * 1.01, abs(e_d) * 1.01)
    c = [c for c in v.checked if abs(c.f_hz - f0) < 1e-9][0]
    assert np.isclose(c.f_error, e_f, rtol=1e-6) and np.isclose(c.decrement_error, e_d, rtol=1e-6)
    assert v.ok
    v = modes_verdict(mid, abs(e_f) * 1.01, abs(e_d) * 0.99)
    assert not v and f"> {abs(e_d) * 0.99:g}" in v.message
    # the cap: a decrement above it is not checked
    assert modes_verdict(bad, 0.001, 0.001, max_decrement=0.5).checked == ()
    assert modes_verdict(bad, 0.001, 0.001, max_decrement=0.5).ok


def test_criterion_failure_names_the_criterion(scalar_roots):
    e = scalar(A, B, TAU)
    v = modes_verdict(analyze_spectrum(e, {"d": "P1,1"}, 1.0, tracking=False), 0.01, 0.01)
    text = failure_line(0.0219, 0.05, {"modes": v.to_dict()})
    assert text.startswith("gain criterion met (max gain error 2.19 % <= 5.00 %)")
    assert "modes criterion fails" in text
    text = failure_line(0.0524, 0.05, {})
    assert text == "gain criterion fails: max gain error 5.24 % > tolerance 5.00 % (by 0.24 points)"


def test_modes_check_is_the_report_verdict(scalar_roots):
    e = scalar(A, B, TAU)
    accept = modes_check(e, 1.0, 0.05, 0.2, roots=exact_roots(e, 1.0))
    for sel in ({"d": "P1,1"}, {"d": "P3,3"}, {"d": "T0,2"}):
        assert accept(sel).ok == modes_verdict(analyze_spectrum(e, sel, 1.0), 0.05, 0.2).ok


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
        if r.imag <= rs.box[2] and r.real >= rs.box[0]:
            assert np.min(np.abs(rs.roots - r)) < 1e-8
    # every physical eigenvalue in the band is the chosen match of its root
    for i in phys[rep.in_band[phys]]:
        k = int(np.argmin(np.abs(rs.roots - rep.matched_root[i])))
        assert rep.nearest[k] == i


def test_staged_combustion_high_order_matches_every_mode(staged):
    """P6,6 everywhere resolves every exact root it can: |s| tau_max <= 8 (its phase error there
    is < 1.5 deg): those are matched to within 2 % of their modulus."""
    e, rs = staged
    rep = analyze_spectrum(e, {d: "P6,6" for d in e.delays}, 50.0, roots=rs)
    resolvable = rs.in_band & (np.abs(rs.roots) * max(e.delays.values()) <= 8.0)
    assert resolvable.sum() >= 6                   # the oscillatory modes and the slow real ones
    assert np.all(rep.nearest[resolvable] >= 0)
    i = rep.nearest[resolvable]
    rel = np.abs(rep.eigenvalues[i] - rs.roots[resolvable]) / np.abs(rs.roots[resolvable])
    assert np.all(rel < 0.02)
    assert rep.stable_approximated == rep.stable_exact


# --- an independent Newton on the exact model ----------------------------------------------------
def _exact_M(e, s):
    """``M(s), M'(s)`` of the engine, written here: s D + B + C diag(e^{-s tau}) S."""
    s = np.asarray(s, dtype=complex)
    tau = np.array([e.delays[l.delay] for l in e.links])
    j = np.array([e.variables.index(l.variable) for l in e.links])
    ph = np.exp(-s[:, None] * tau)                                     # (P, L)
    Cd = np.zeros((s.size, e.n_variables, e.n_variables), dtype=complex)
    Cd1 = np.zeros_like(Cd)
    for l in range(tau.size):
        Cd[:, :, j[l]] += e.C[:, l][None, :] * ph[:, l, None]
        Cd1[:, :, j[l]] -= e.C[:, l][None, :] * (tau[l] * ph[:, l])[:, None]
    return s[:, None, None] * e.D + e.B + Cd, e.D + Cd1


def _trace_solve(M, M1):
    """``tr(M^-1 M')`` per point; NaN where M is exactly singular."""
    try:
        return np.trace(np.linalg.solve(M, M1), axis1=1, axis2=2)
    except np.linalg.LinAlgError:
        out = np.full(M.shape[0], np.nan + 0j)
        for i in range(M.shape[0]):
            try:
                out[i] = np.trace(np.linalg.solve(M[i], M1[i]))
            except np.linalg.LinAlgError:
                pass
        return out


def _newton(e, s0, iters=80):
    """Plain Newton on det M with step halving on |det M|; returns the converged roots."""
    s = np.asarray(s0, dtype=complex).ravel().copy()
    active = np.ones(s.size, bool)
    for _ in range(iters):
        idx = np.flatnonzero(active)
        if not idx.size:
            break
        z = s[idx]
        M, M1 = _exact_M(e, z)
        logdet = np.linalg.slogdet(M)[1]
        with np.errstate(all="ignore"):
            step = 1 / _trace_solve(M, M1)
        step = np.where(np.isfinite(step), step, 0)
        cap = 0.3 * np.maximum(1, np.abs(z))
        step = np.where(np.abs(step) > cap, step / np.maximum(np.abs(step), 1e-300) * cap, step)
        alpha = np.ones(z.size)
        for _k in range(10):
            worse = np.linalg.slogdet(_exact_M(e, z - alpha * step)[0])[1] > logdet
            worse &= np.abs(step) > 1e-9 * np.maximum(1, np.abs(z))
            if not worse.any():
                break
            alpha[worse] /= 2
        s[idx] = z - alpha * step
        active[idx[np.abs(step) < 1e-13 * np.maximum(1, np.abs(z))]] = False
    M, M1 = _exact_M(e, s)
    sv = np.linalg.svd(M, compute_uv=False)
    with np.errstate(all="ignore"):
        last = np.abs(1 / _trace_solve(M, M1))
    last = np.where(np.isnan(last), 0.0, last)
    ok = (sv[:, -1] < 1e-11 * sv[:, 0]) & (last < 1e-8 * np.maximum(1, np.abs(s)))
    z = s[ok]
    z = np.where(z.imag < 0, z.conj(), z)
    z = np.where(np.abs(z.imag) < 1e-8 * np.maximum(1, np.abs(z)), z.real + 0j, z)
    out = []
    for r in z:
        if not out or np.min(np.abs(np.array(out) - r)) > 1e-6 * max(1, abs(r)):
            out.append(r)
    return np.array(out, dtype=complex)


def _own_classes(lam, roots, fmax, tf=0.2, td=0.5, floor=0.25):
    """The documented rule, written here: distances in (f, decrement), nearest pairs first."""
    def dec(z):
        return -z.real / (z.imag / 2 / np.pi) if z.imag > 0 else np.inf
    pairs = []
    for i, l in enumerate(lam):
        for k, r in enumerate(roots):
            rho = max(abs(r), 0.01 * 2 * np.pi * fmax)
            if r.imag == 0:
                d = abs(l - r) / rho / tf
            else:
                ed = abs(dec(l) - dec(r)) / max(abs(dec(r)), floor) if l.imag > 0 else np.inf
                d = max(abs(l.imag - r.imag) / rho / tf, ed / td)
            if d <= 1:
                pairs.append((d, i, k))
    phys, taken = {}, set()
    for d, i, k in sorted(pairs):
        if i not in phys and k not in taken:
            phys[i] = k
            taken.add(k)
    return phys


ENGINES = {
    "staged_combustion": [
        {"tau22r": "P1,1", "tau22": "Pi3,3", "tau26": "T0,1", "taukcr": "none", "taukc": "P1,1"},
        {"tau22r": "T0,1", "tau22": "P2,2", "tau26": "P2,2", "taukcr": "none", "taukc": "none"},
        "P1,1", "T0,1"],
    "gas_generator": [{"tau22": "Pi2,2", "tau22r": "P2,2"}, "P1,1", "T0,1"],
    "open_cycle": ["none", "P1,1", "T0,1"],
}


@pytest.mark.parametrize("name", sorted(ENGINES))
def test_classes_agree_with_an_independent_newton(name):
    """Every eigenvalue's class is the one the documented rule gives with roots found by a
    Newton written here, started from a grid over the box and around every eigenvalue."""
    path = ROOT / "engines" / f"{name}.yaml"
    if not path.exists():
        pytest.skip(f"{path} does not exist")
    e = load_engine(path)
    fmax = 50.0
    rs = exact_roots(e, fmax)
    s0, _, w = rs.box
    gx, gy = np.meshgrid(np.linspace(s0, 0, 26) + 0.37, np.linspace(0, w, 11) + 0.21)
    grid_roots = _newton(e, (gx + 1j * gy).ravel())
    in_box = grid_roots[(grid_roots.real >= s0) & (grid_roots.imag <= w)
                        & (grid_roots.real <= 0)]
    # the library's box roots are those the independent Newton finds (nothing missing, no extra)
    assert in_box.size == rs.roots.size
    assert all(np.min(np.abs(rs.roots - r)) < 1e-7 * max(1, abs(r)) for r in in_box)
    for sel in ENGINES[name]:
        sel = {d: sel for d in e.delays} if isinstance(sel, str) else sel
        rep = analyze_spectrum(e, sel, fmax, roots=rs, tracking=False)
        lam = rep.eigenvalues
        ring = (lam[:, None] * (1 + 0.15 * np.exp(2j * np.pi * np.arange(8) / 8))).ravel()
        near = _newton(e, np.r_[lam, ring])
        roots = list(in_box)
        for r in near:
            if np.min(np.abs(np.array(roots) - r)) > 1e-6 * max(1, abs(r)):
                roots.append(r)
        phys = _own_classes(lam, np.array(roots), fmax)
        expected = ["physical" if i in phys else "parasitic" for i in range(lam.size)]
        assert list(rep.classes) == expected, (name, sel)
        band = in_box[in_box.imag <= 2 * np.pi * fmax * (1 + 1e-12)]
        missed = {k for k, r in enumerate(roots) if r in band and k not in phys.values()}
        got = rep.missed
        assert len(got) == len(missed)
        # the missed-root warning appears exactly when roots are missed
        assert any("(missed)" in w for w in rep.warnings) == bool(missed)
        assert all(np.min(np.abs(got - roots[k])) < 1e-7 * max(1, abs(roots[k])) for k in missed)
        if name == "staged_combustion" and sel["tau22"] == "Pi3,3":
            # the cases: -304.84 is the image of -313.81 (2.9 %), -749.30 of -827.96
            # (9.5 %); 8.36 Hz (decrement 7.46), 40.53 Hz (5.38) and the real -204.35 are missed
            for a, r in ((-304.84, -313.81), (-749.30, -827.96)):
                i = int(np.argmin(np.abs(lam - a)))
                assert rep.classes[i] == "physical" and abs(rep.matched_root[i] - r) < 0.01
            f_missed = sorted(round(z.imag / 2 / np.pi, 2) for z in got)
            assert f_missed == [0.0, 8.36, 40.53]
            assert "missed: real -204.4 1/s, 8.36 Hz decrement 7.46, 40.53 Hz decrement 5.38" \
                in rep.headline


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
    assert {"exact", "approximated", "matched", "in_band_roots", "headline"} <= set(sp)
    assert sp["headline"] in text
    assert all("matched" in r for r in sp["exact"])
    # the exact roots written are roots of det M of the file's model
    e = load_engine(path)
    z = np.array([r["re"] + 1j * r["im"] for r in sp["exact"]])
    assert z.size and np.all(backward_error(e, z) < 1e-12)
    assert main([str(path), "--fmax", "50", "--modes-tol", "0.05"]) == 2
    assert main([str(path), "--fmax", "50", "--modes-tol", "0.05,0.2",
                 "--modes-max-decrement", "0"]) == 2
