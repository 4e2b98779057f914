"""Figures of issue 6: every file written, non-empty, a valid PNG (or SVG); plotted data checked
against closed forms of the chugging chamber (DOMAIN.md §4)."""

from __future__ import annotations

from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest
from scipy.special import lambertw

from selector.output import plots
from selector.errors import InputError
from selector.model import load_engine
from keyword_select import search
from selector.analysis.exhibits import Exhibits, exhibits, gain_curves
from selector.spec import relative_error

DATA = Path(__file__).parent / "data"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

# chugging.yaml: theta phi' + phi = mu(t - tau), mu = -a phi + v
THETA, A, TAU = 0.002, 0.8, 0.003


def assert_png(path: Path, min_px: int = 300):
    path = Path(path)
    assert path.is_file() and path.stat().st_size > 1000, path
    assert path.read_bytes()[:8] == PNG_SIGNATURE, path
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[0] >= min_px and img.shape[1] >= min_px
    # not a blank canvas
    assert np.ptp(img[..., :3]) > 0.5


@pytest.fixture(scope="module")
def chugging():
    eng = load_engine(DATA / "chugging.yaml")
    return eng, search(eng, 100.0)


@pytest.fixture(scope="module")
def two_var():
    eng = load_engine(DATA / "two_var.yaml")
    return eng, search(eng, 50.0)


def _padé22(z):
    # ascending closed form of P2,2 (DOMAIN.md §2, REFERENCES.md Padé table [1,-6,12]/[1,6,12])
    return (12 - 6 * z + z * z) / (12 + 6 * z + z * z)


def test_curves_match_closed_form(chugging):
    eng, sel = chugging
    assert sel.names == {"tau": "P2,2"}              # precondition for the P2,2 oracle below
    f = np.linspace(0.5, 100, 200)
    s = 2j * np.pi * f
    gc = gain_curves(eng, sel, f)
    assert gc.notes == () and np.array_equal(gc.f_hz, f)
    by = {c.kind: c for c in gc.curves}
    assert list(by) == ["exact", "all none", "all P1,1", "all T0,1", "preliminary", "selected"]
    closed = {
        "exact": np.exp(-s * TAU),
        "all none": np.ones_like(s),
        "all P1,1": (1 - s * TAU / 2) / (1 + s * TAU / 2),
        "all T0,1": 1 / (1 + s * TAU),
        "selected": _padé22(s * TAU),
    }
    for kind, F in closed.items():
        W = F / (THETA * s + 1 + A * F)
        np.testing.assert_allclose(by[kind].gains["W"], W, rtol=1e-10, err_msg=kind)
    # the legend names the approximants of the selected set
    assert "tau=P2,2" in by["selected"].label


def pointwise_error(Wa, We, metric="modulus", floor=0.0):
    """The spec's metric with the plots' denominator (peak of this curve)."""
    mag = np.abs(We)
    return relative_error(Wa, We, np.maximum(mag, floor * mag.max()), metric)


def test_pointwise_error_definitions():
    We = np.array([2.0, -1.0j, 4.0])
    Wa = np.array([2.2, 1.0j, 4.0 * np.exp(0.1j)])
    np.testing.assert_allclose(pointwise_error(Wa, We), [0.1, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(pointwise_error(Wa, We, "complex"),
                               [0.1, 2.0, abs(np.exp(0.1j) - 1)], rtol=1e-12)
    # floor: denominator max(|We|, floor * max|We|) = max(|We|, 2)
    np.testing.assert_allclose(pointwise_error(Wa, We, floor=0.5), [0.1, 0.0, 0.0],
                               atol=1e-15)
    np.testing.assert_allclose(pointwise_error(np.array([1.5j]), np.array([1.0]),
                                               floor=0.0), [0.5])


def test_plotted_error_agrees_with_search(two_var):
    """The error curve of the selected set peaks at the selection's (refined) max error."""
    eng, sel = two_var
    f = np.linspace(sel.fmax_hz / 4000, sel.fmax_hz, 4000)
    curves = gain_curves(eng, sel, f).curves
    exact, chosen = curves[0], curves[-1]
    for ch, err in sel.gain_error.items():
        e = pointwise_error(chosen.gains[ch], exact.gains[ch], sel.metric, sel.floor)
        np.testing.assert_allclose(chosen.errors[ch], e, rtol=1e-12)
        assert e.max() <= err.max * (1 + 1e-6) + 1e-12
        assert e.max() >= 0.97 * err.max
        assert abs(f[np.argmax(e)] - err.at_hz) <= 0.02 * sel.fmax_hz


def test_write_plots_png(two_var, tmp_path):
    eng, sel = two_var
    files = plots.write_plots(exhibits(eng, sel, with_spectrum=False), tmp_path)
    names = {p.name for p in files}
    assert {"gains.png", "gain_errors.png", "pareto.png", "accuracy.png"} <= names
    for p in files:
        assert_png(p)


def test_svg_on_request(chugging, tmp_path):
    eng, sel = chugging
    files = plots.plot_pareto(sel, tmp_path / "pareto", formats=("png", "svg"))
    assert [p.suffix for p in files] == [".png", ".svg"]
    assert_png(files[0])
    text = files[1].read_text()
    assert text.lstrip().startswith("<?xml") and "<svg" in text and "added states" in text
    with pytest.raises(InputError):
        plots.plot_pareto(sel, tmp_path / "x.pdf")


def _chugging_spectrum(fmax=400.0):
    """Issue-5 JSON of the chugging chamber, built independently of selector.analysis.spectrum:
    exact roots s_k = -alpha + W_k(-beta tau e^{alpha tau})/tau (DOMAIN.md §4) and the
    eigenvalues of the P2,2 model, roots of (theta s + 1) den(s tau) + a num(s tau)."""
    alpha, beta = 1 / THETA, A / THETA
    ks = np.arange(-6, 7)
    roots = -alpha + lambertw(-beta * TAU * np.exp(alpha * TAU), ks) / TAU
    roots = roots[(roots.imag >= 0) & (roots.imag <= 2 * np.pi * 1.2 * fmax)]
    num = np.array([12.0, -6.0, 1.0]) * TAU ** np.arange(3)       # ascending in s
    den = np.array([12.0, 6.0, 1.0]) * TAU ** np.arange(3)
    poly = np.polynomial.polynomial
    char = poly.polyadd(poly.polymul([1.0, THETA], den), A * num)
    eig = poly.polyroots(char)
    eig = eig[eig.imag >= 0]
    near = np.array([np.min(np.abs(roots - e)) if len(roots) else np.inf for e in eig])
    row = lambda z: {"re": float(z.real), "im": float(z.imag), "f_hz": float(z.imag / 2 / np.pi),
                     "decrement": float(-z.real / (z.imag / 2 / np.pi)) if z.imag > 0 else None}
    return {"exact": [dict(row(z), multiplicity=1) for z in roots],
            "approximated": [dict(row(z), **{"class": "physical" if d < 0.1 * abs(z) else
                                             "parasitic", "error": float(d)})
                             for z, d in zip(eig, near)],
            "stable_exact": bool(np.all(roots.real < 0)), "fmax_hz": fmax}


def test_spectrum_points_and_plot(tmp_path):
    d = _chugging_spectrum()
    assert d["exact"], "the closed form has roots in the band"
    # lambda = -delta f + j 2 pi f: the decrement read back is the one of the closed form
    f, delta = plots._f_delta(d["exact"])
    z = np.array([r["re"] + 1j * r["im"] for r in d["exact"] if r["im"] > 0])
    np.testing.assert_allclose(-delta * f + 2j * np.pi * f, z, rtol=1e-12)
    # accepted wrapped in the selection JSON, as a string, or as an object with to_json
    class Report:
        def to_json(self):
            import json
            return json.dumps({"spectrum": d})
    assert plots.spectrum_points(Report())["exact"] == d["exact"]
    assert {r["class"] for r in d["approximated"]} == {"physical", "parasitic"}
    files = plots.plot_spectrum(d, tmp_path / "spectrum.png")
    assert_png(files[0])
    with pytest.raises(InputError):
        plots.spectrum_points({"nothing": []})


def test_write_plots_with_spectrum(chugging, tmp_path):
    eng, sel = chugging
    ex = exhibits(eng, sel, with_spectrum=False)
    ex = Exhibits(ex.engine, ex.selection, ex.curves, _chugging_spectrum())
    files = plots.write_plots(ex, tmp_path)
    assert "spectrum.png" in {p.name for p in files}
    for p in files:
        assert_png(p)


def test_accuracy_plots_per_family(tmp_path):
    files = plots.write_accuracy_plots(tmp_path, families=("none", "P", "T0", "R(T0,1)"),
                                       max_order=3,
                                       taus={"tau22": 0.011, "tau26": 0.032}, fmax=50.0)
    assert [p.name for p in files] == ["accuracy_P.png", "accuracy_T0.png",
                                       "accuracy_R_T0_1.png"]
    for p in files:
        assert_png(p)
    assert plots.accuracy_members("P", 3) == ["P1,1", "P2,2", "P3,3"]
    with pytest.raises(InputError):
        plots.plot_accuracy(["P1,1"], None, tmp_path / "a.png", taus={"t": 0.01})  # no fmax


def test_per_link_selection_draws_every_comparison_curve():
    """A per-link selection (labels ``delay[variable]``): the comparison sets are drawn too,
    each equal to the full solve of its own map with delay-name keys (the same sets)."""
    from selector.analysis.frequency import gains
    from selector.selection import select
    from selector.spec import ScoringSpec

    eng = load_engine(Path(__file__).parents[1] / "engines" / "staged_combustion.yaml")
    sel = select(eng, ScoringSpec.for_engine(eng, fmax=50.0, per_link=True))
    f = np.linspace(1.0, 50.0, 60)
    gc = gain_curves(eng, sel, f)
    assert gc.notes == ()
    by = {c.kind: c for c in gc.curves}
    assert {"all none", "all P1,1", "all T0,1", "preliminary", "selected"} <= set(by)
    W = gains(eng, f, {d: "P1,1" for d in eng.delays if eng.links_of(d)})
    for ch, w in W.items():
        np.testing.assert_allclose(by["all P1,1"].gains[ch], w, rtol=1e-12)
