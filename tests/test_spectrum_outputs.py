"""What the analyst sees of the spectrum: the delta-f figure (missed roots marked, compared sets,
legend only for what is drawn), the report's headline and root table, the ``--modes-tol``
criterion on the staged-combustion engine, and the ``table`` command's check of the paper's
preliminary choice against its own phase rule.

Oracles: closed forms (Pade P2,2 and P4,4 of DOMAIN.md Table 2 for the phase errors; spectrum
points written by hand); the staged engine's exact roots are checked against an independent
Newton in ``tests/test_spectrum.py``.
"""

import json
from pathlib import Path

import numpy as np
import pytest

from selector.output import plots
from selector.output.document import report_blocks
from selector.output.markup import render_markdown

ROOT = Path(__file__).resolve().parents[1]
STAGED = ROOT / "engines" / "staged_combustion.yaml"


def _row(z, **kw):
    f = z.imag / (2 * np.pi)
    return dict({"re": z.real, "im": z.imag, "f_hz": f,
                 "decrement": -z.real / f if f > 0 else None}, **kw)


def _labels(fig):
    return [t.get_text() for t in fig.legends[0].texts]


def test_spectrum_figure_marks_missed_roots_and_draws_only_what_exists():
    matched, missed = -19.47 + 97.82j, -62.39 + 52.53j
    d = {"exact": [_row(matched, matched=True), _row(missed, matched=False)],
         "approximated": [_row(-18.12 + 99.22j, **{"class": "physical"})], "fmax_hz": 50.0}
    fig = plots._spectrum_figure(d)
    labels = _labels(fig)
    assert "exact roots MISSED by the selected set" in labels
    assert not any("parasitic" in x for x in labels)              # there are none
    notes = [t.get_text() for t in fig.axes[0].texts]
    assert any(x.startswith("missed: 8.36 Hz") for x in notes)
    # the missed ring sits at (f, delta) of the root
    ring = [ln for ln in fig.axes[0].lines if ln.get_label().startswith("exact roots MISSED")][0]
    assert np.allclose(ring.get_xdata(), [missed.imag / (2 * np.pi)])
    assert np.allclose(ring.get_ydata(), [-missed.real / (missed.imag / (2 * np.pi))])
    # compared sets: drawn and named; an empty one (nothing in the band) gets no legend entry
    fig = plots._spectrum_figure(d, schemes=[
        ("all none", "delays dropped (0 states)", np.array([-140.0 + 65.6j, -23.8 + 0j])),
        ("all T0,1", "all T0,1 (6 states)", np.array([-5.0 + 900.0j]))])
    labels = _labels(fig)
    assert "delays dropped (0 states)" in labels and "all T0,1 (6 states)" not in labels
    nothing = plots._spectrum_figure({"exact": [_row(matched, matched=True)], "approximated": [],
                                      "fmax_hz": 50.0})
    assert not any("MISSED" in x or "eigenvalues" in x for x in _labels(nothing))


@pytest.fixture(scope="module")
def staged_selection():
    if not STAGED.exists():
        pytest.skip("engines/staged_combustion.yaml does not exist")
    from selector.model import load_engine
    from selector.selection import select
    from selector.spec import ScoringSpec
    e = load_engine(STAGED)
    return e, select(e, ScoringSpec.for_engine(e))


def test_report_headline_and_root_table_name_the_missed_roots(staged_selection, tmp_path):
    from selector.analysis.spectrum import analyze_spectrum
    e, sel = staged_selection
    rep = analyze_spectrum(e, sel.selection_map, sel.fmax_hz, tracking=False)
    md = render_markdown(report_blocks(e, sel, rep))
    head = md.split("## Selected approximants")[0]
    assert f"Spectrum: {rep.headline}." in head
    missed = rep.missed
    assert missed.size >= 1
    for z in missed:
        f = z.imag / (2 * np.pi)
        assert (f"{f:.4g} Hz" if f > 0 else f"real {z.real:.4g} 1/s") in head
    table = md.split("### Exact characteristic roots")[1].split("###")[0]
    assert table.count("**MISSED**") == missed.size
    # the figure of the written report carries the compared sets
    from selector.analysis.exhibits import exhibits
    ex = exhibits(e, sel, rep)
    kinds = [s.kind for s in ex.schemes]
    assert {"all none", "all P1,1", "all T0,1", "preliminary"} <= set(kinds)


def test_modes_tol_on_the_staged_engine(staged_selection, tmp_path, capsys):
    from selector.cli import main
    from selector.analysis.roots import exact_roots
    from selector.analysis.modes import modes_verdict
    from selector.analysis.spectrum import analyze_spectrum
    out = tmp_path / "sel.json"
    rc = main([str(STAGED), "--modes-tol", "0.05,0.2", "--no-progress", "--json", str(out)])
    text = capsys.readouterr().out
    assert rc == 0 and "modes criterion met" in text
    modes = json.loads(out.read_text())["criteria"]["modes"]
    assert modes["ok"] and modes["max_decrement"] == 3.0 and not modes["failing"]
    # the checked modes are the exact roots with decrement <= 3 in the band
    e, sel = staged_selection
    rs = exact_roots(e, 50.0)
    band = rs.in_band & (rs.roots.imag > 0) & (rs.decrement <= 3.0)
    assert len(modes["checked"]) == int(band.sum()) >= 3
    # with every mode of the band in (cap 10), the two heavily damped delay-born modes fail and
    # the message names them with their frequency and decrement
    v = modes_verdict(analyze_spectrum(e, sel.selection_map, 50.0, roots=rs, tracking=False),
                      0.05, 0.2, max_decrement=10.0)
    assert not v
    for z in rs.roots[rs.in_band & (rs.roots.imag > 0) & (rs.decrement > 3.0)]:
        f = z.imag / (2 * np.pi)
        assert f"{f:.4g} Hz decrement {-z.real / f:.3g}" in v.message


def _max_phase_deg(num, den, x_max):
    """max |arg F(jx) + x| on [0, x_max], F = num/den ascending in z; fine grid, unwrapped."""
    x = np.linspace(0, x_max, 200001)
    z = 1j * x
    F = np.polynomial.polynomial.polyval(z, num) / np.polynomial.polynomial.polyval(z, den)
    return np.degrees(np.max(np.abs(np.unwrap(np.angle(F)) + x)))


def test_table_flags_the_papers_preliminary_choice(capsys, tmp_path):
    from selector.approximants.audit import paper_preliminary_breaks
    from selector.cli import main
    # DOMAIN.md Table 2: P2,2 = (z^2 - 6z + 12)/(z^2 + 6z + 12), P4,4 with 1680, 840, 180, 20
    p22 = ([12, -6, 1], [12, 6, 1])
    p44 = ([1680, -840, 180, -20, 1], [1680, 840, 180, 20, 1])
    x22, x26 = 2 * np.pi * 50 * 0.011, 2 * np.pi * 50 * 0.032
    ph22, ph44 = _max_phase_deg(*p22, x22), _max_phase_deg(*p44, x26)
    assert 15 < ph22 < 20 and 90 < ph44 < 95
    breaks = {(b.delay, b.name): b for b in paper_preliminary_breaks()}
    assert set(breaks) == {("tau22", "P2,2"), ("tau26", "P4,4")}
    assert np.isclose(breaks["tau22", "P2,2"].phase_deg, ph22, atol=0.01)
    assert np.isclose(breaks["tau26", "P4,4"].phase_deg, ph44, atol=0.01)
    out = tmp_path / "t.json"
    assert main(["table", "--tau", "0.01", "--fmax", "50", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert f"P4,4 has max |dphi| = {ph44:.1f} deg" in text
    doc = json.loads(out.read_text())
    assert {(b["delay"], b["name"]) for b in doc["paper_rule_breaks"]} == set(breaks)
