"""Pictures of a selection: the paper's Figs. 2-9 from any engine (issue 6).

One concept, the figures: one module so that one style, one canvas and one saving path serve
every figure; each figure draws what :mod:`selector.analysis.exhibits` computed.

Headless (matplotlib's Agg canvas through :class:`matplotlib.figure.Figure`, no pyplot state;
matplotlib is imported by the functions that draw, so importing this module does not load it),
one style for every figure (:data:`STYLE`), labelled axes with units, legends that use the
approximant names.

=========================  =====================================================  ===========
function                   what                                                   paper
=========================  =====================================================  ===========
:func:`plot_gains`         ``|W(jw)|`` and ``arg W`` per channel: exact, delays    Fig. 7
                           dropped, all ``P1,1``, all ``T0,1``, preliminary,
                           selected
:func:`plot_gain_errors`   pointwise gain error of the same curves, tolerance
:func:`plot_spectrum`      ``delta - f`` plane, ``lambda = -delta f + j 2 pi f``   Figs. 8-9
:func:`plot_pareto`        added states vs max gain error, selected point
:func:`plot_accuracy`      ``dA(wt)``, ``dphi(wt)`` with ``(wt)max`` of delays      Figs. 2-6
:func:`plot_step`          step responses per channel: exact delayed model,
                           selected set, comparison sets
=========================  =====================================================  ===========

:func:`write_plots` writes the selection's figures into a directory, :func:`write_accuracy_plots`
one accuracy figure per approximant family.
"""

from __future__ import annotations

import json
import math
import textwrap
from pathlib import Path
from typing import TYPE_CHECKING, Iterable, Mapping, Sequence

import numpy as np

from ..approximants import approximant, families as FAMILY_NAMES
from ..approximants.accuracy import error_curves
from ..approximants.names import family_members
from ..errors import InputError, show_value
from ..files import atomic_output
from ..progress import as_progress
from ..analysis.exhibits import Exhibits, curve_kind
from .step_text import error_text, scheme_name

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["STYLE", "check_formats", "plot_gains", "plot_gain_errors", "plot_spectrum",
           "plot_pareto", "plot_accuracy", "write_plots", "write_accuracy_plots",
           "spectrum_points", "accuracy_members", "plot_step"]

#: rcParams of every figure of the tool.
STYLE = {
    "font.size": 9.5,
    "axes.titlesize": 10.5,
    "axes.labelsize": 9.5,
    "legend.fontsize": 8.5,
    "xtick.labelsize": 8.5,
    "ytick.labelsize": 8.5,
    "axes.grid": True,
    "grid.alpha": 0.35,
    "grid.linewidth": 0.6,
    "lines.linewidth": 1.4,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "savefig.dpi": 120,
    "figure.dpi": 120,
    "svg.fonttype": "none",
}

# One look per curve kind, the same in every figure.
_LOOK = {
    "exact": dict(color="black", lw=2.2, ls="-", zorder=5),
    "all none": dict(color="0.55", lw=1.3, ls="--", zorder=2),
    "all P1,1": dict(color="tab:orange", lw=1.3, ls="-.", zorder=3),
    "all T0,1": dict(color="tab:green", lw=1.3, ls=":", zorder=3),
    "preliminary": dict(color="tab:purple", lw=1.3, ls=(0, (5, 1.5, 1, 1.5)), zorder=4),
    "selected": dict(color="tab:blue", lw=1.6, ls=(0, (4, 2)), zorder=6),
}

_FORMATS = ("png", "svg")


def _figure(width: float, height: float) -> Figure:
    # matplotlib loads only when something is drawn (a bare Figure: no pyplot, no GUI backend)
    import matplotlib
    from matplotlib.figure import Figure
    with matplotlib.rc_context(STYLE):
        fig = Figure(figsize=(width, height), layout="constrained")
    return fig


def check_formats(formats: Sequence[str] | str) -> tuple[str, ...]:
    """Figure formats, validated before anything is drawn or written: lower case, each once,
    at least one, every one of :data:`_FORMATS` (``"png,svg"`` may be given as one string).

    Examples
    --------
    >>> check_formats("PNG,svg,png")
    ('png', 'svg')
    """
    if isinstance(formats, str):
        formats = formats.split(",")
    if not isinstance(formats, (list, tuple)) or not all(isinstance(f, str) for f in formats):
        raise InputError(f"plot formats must be names ({', '.join(_FORMATS)}), got "
                         f"{show_value(formats)}")
    out = tuple(dict.fromkeys(f.strip().lower() for f in formats if f.strip()))
    if not out:
        raise InputError(f"no plot format given (one or more of {', '.join(_FORMATS)})")
    for fmt in out:
        if fmt not in _FORMATS:
            raise InputError(f"plot format must be one of {', '.join(_FORMATS)}, got "
                             f"{show_value(fmt)}")
    return out


def _save(fig: Figure, path, formats: Sequence[str] | None = None) -> list[Path]:
    """Save ``fig`` as ``path`` (its suffix, or each of ``formats`` replacing it).

    Every format is checked before the first file is written; each file is written atomically
    and a symbolic link in its place is replaced, not written through
    (:func:`selector.files.atomic_output`), so a figure never lands outside its directory.
    """
    import matplotlib
    path = Path(path)
    formats = check_formats((path.suffix.lstrip(".") or "png",) if formats is None else formats)
    out = []
    for fmt in formats:
        p = path.with_suffix("." + fmt)
        p.parent.mkdir(parents=True, exist_ok=True)
        with matplotlib.rc_context(STYLE), atomic_output(p, "wb", follow_symlinks=False) as fh:
            fig.savefig(fh, format=fmt)
        out.append(p)
    return out


def _log_axis(ax, data=None):
    """Log y with plain numbers (``0.5``, ``20``) instead of ``5x10^-1``; linear when the range
    is narrow (a log axis would show no major tick)."""
    from matplotlib import ticker
    subs = (1.0,)
    if data is not None:
        d = np.asarray(data, float)
        d = d[np.isfinite(d) & (d > 0)]
        if d.size and d.max() / d.min() < 8:
            return
        if d.size and d.max() / d.min() < 1e3:
            subs = (1.0, 2.0, 5.0)
    ax.set_yscale("log")
    ax.yaxis.set_major_locator(ticker.LogLocator(base=10, subs=subs))
    ax.yaxis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_formatter(ticker.NullFormatter())


def _channel_axes(fig: Figure, n: int, rows: int):
    axes = fig.subplots(rows, n, squeeze=False, sharex=True)
    return axes


def _legend_below(fig: Figure, axes, ncol: int = 1):
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=ncol, frameon=False)


def _fig_height(rows: int, n_legend: int) -> float:
    return 2.6 * rows + 0.22 * n_legend + 0.5


def plot_gains(ex: Exhibits, path="gains.png", *, formats=None) -> list[Path]:
    """Gain modulus and phase versus frequency, one column per channel (paper Fig. 7).

    Curves: exact delayed model, all delays dropped, all ``P1,1``, all ``T0,1``, the preliminary
    per-delay choice and the selected set (legend with the approximant names).

    Parameters
    ----------
    ex : Exhibits
        :func:`selector.analysis.exhibits.exhibits` of the selection.
    path : path
        Output file; its suffix is the format unless ``formats`` is given.

    Returns
    -------
    list of Path
    """
    engine, selection = ex.engine, ex.selection
    f, cs = ex.curves.f_hz, ex.curves.curves
    chans = list(engine.channels)
    fig = _figure(max(4.2 * len(chans), 6.0), _fig_height(2, len(cs)))
    axes = _channel_axes(fig, len(chans), 2)
    for j, ch in enumerate(chans):
        am, ap = axes[0, j], axes[1, j]
        for c in cs:
            W = c.gains[ch]
            am.plot(f, np.abs(W), label=c.label, **_LOOK[c.kind])
            ap.plot(f, np.degrees(np.unwrap(np.angle(W))), label=c.label, **_LOOK[c.kind])
        o, k = engine.channels[ch].output, engine.channels[ch].input
        am.set_title(f"{ch} = {o} / {k}")
        _log_axis(am, np.concatenate([np.abs(c.gains[ch]) for c in cs]))
        am.set_ylabel("|W| (normalized, –)")
        ap.set_ylabel("arg W (deg)")
        ap.set_xlabel("frequency f (Hz)")
        ap.set_xlim(0, f.max())
    fig.suptitle(f"{selection.engine}: gains on (0, {selection.fmax_hz:g}] Hz")
    _legend_below(fig, axes)
    try:
        return _save(fig, path, formats)
    finally:
        fig.clear()


def plot_gain_errors(ex: Exhibits, path="gain_errors.png", *, formats=None) -> list[Path]:
    """Pointwise gain error of the curves of :func:`plot_gains`, with the tolerance line.

    The error is the selection's metric against its reference (the exact model, or all
    ``PN,N`` for ``reference = pade:N``), in percent on a log axis.
    """
    engine, selection = ex.engine, ex.selection
    f, cs = ex.curves.f_hz, ex.curves.curves
    exact_ref = ex.curves.reference == "exact"
    chans = list(engine.channels)
    shown = [c for c in cs if c.kind != "exact" or not exact_ref]
    fig = _figure(max(4.2 * len(chans), 6.0), _fig_height(1, len(shown) + 1) + 0.6)
    axes = _channel_axes(fig, len(chans), 1)
    lo = 1e-3                                                 # percent: below this is noise
    for j, ch in enumerate(chans):
        ax = axes[0, j]
        for c in shown:
            e = 100 * c.errors[ch]
            ax.plot(f, np.clip(e, lo, None), label=c.label, **_LOOK[c.kind])
        ax.axhline(100 * selection.tolerance, color="tab:red", lw=1.2, ls="-", zorder=7,
                   label=f"tolerance {100 * selection.tolerance:g} %")
        _log_axis(ax)
        ax.set_ylim(bottom=lo)
        ax.set_xlim(0, f.max())
        ax.set_title(ch)
        ax.set_xlabel("frequency f (Hz)")
        what = "||Wa| − |We|| / |We|" if selection.metric == "modulus" else "|Wa − We| / |We|"
        ax.set_ylabel(f"gain error {what} (%)")
    reftxt = "exact model" if exact_ref else f"reference {selection.reference}"
    fig.suptitle(f"{selection.engine}: gain error against the {reftxt}")
    _legend_below(fig, axes)
    try:
        return _save(fig, path, formats)
    finally:
        fig.clear()


# --- the delta-f plane --------------------------------------------------------------------------
def spectrum_points(report) -> dict:
    """Normalize a spectrum report to the JSON of issue 5.

    Accepts a :class:`selector.analysis.spectrum.SpectrumReport` (through its ``to_json``/``to_dict``), the
    dict it gives (optionally wrapped in ``{"spectrum": ...}``) or a JSON string.  Returns
    ``{"exact": [...], "approximated": [...], ...}`` with ``re, im, f_hz, decrement`` (and
    ``class``) per eigenvalue.
    """
    d = report
    for attr in ("to_dict", "to_json"):
        if not isinstance(d, (dict, str)) and hasattr(d, attr):
            d = getattr(d, attr)()
    if isinstance(d, str):
        d = json.loads(d)
    if not isinstance(d, dict):
        raise InputError(f"not a spectrum report: {type(report).__name__}")
    if "spectrum" in d and isinstance(d["spectrum"], dict):
        d = d["spectrum"]
    d = dict(d)
    # the report object knows its band and warnings, which its JSON block leaves out
    for attr, key in (("fmax", "fmax_hz"), ("band", "band"), ("warnings", "warnings")):
        if key not in d and not isinstance(report, (dict, str)) and hasattr(report, attr):
            d[key] = getattr(report, attr)
    if "exact" not in d and "approximated" not in d:
        raise InputError("spectrum report has neither 'exact' nor 'approximated' eigenvalues")
    return d


def _f_delta(rows) -> tuple[np.ndarray, np.ndarray]:
    """``(f, delta)`` of the complex eigenvalues (Im > 0); real ones have no decrement."""
    re = np.array([r["re"] for r in rows], float)
    im = np.array([r["im"] for r in rows], float)
    keep = im > 0
    f = im[keep] / (2 * np.pi)
    return f, -re[keep] / f


def _points(rows) -> np.ndarray:
    return np.array([complex(float(r["re"]), float(r["im"])) for r in rows], dtype=complex)


def _fd(z) -> tuple[np.ndarray, np.ndarray]:
    """``(f, delta)`` of the complex values (Im > 0) of ``z``."""
    z = np.asarray(z, dtype=complex)
    z = z[z.imag > 0]
    f = z.imag / (2 * np.pi)
    return f, -z.real / f


#: Markers of the compared schemes in the delta-f plane (paper Figs. 8-9), by curve kind.
_SCHEME_LOOK = {
    "all none": dict(marker="P", ms=6, color="0.45", ls="none"),
    "all P1,1": dict(marker="d", ms=5, color="tab:orange", mfc="none", ls="none", mew=1.2),
    "all T0,1": dict(marker="s", ms=5, color="tab:green", mfc="none", ls="none", mew=1.2),
    "preliminary": dict(marker="v", ms=5, color="tab:purple", mfc="none", ls="none", mew=1.2),
}


def plot_spectrum(spectrum_report, path="spectrum.png", *, fmax: float | None = None,
                  formats=None, title: str | None = None,
                  schemes: Sequence[tuple[str, str, object]] = ()) -> list[Path]:
    """The ``delta - f`` plane (paper Figs. 8-9): exact roots, matched and missed, the selected
    set's physical and parasitic eigenvalues, and the compared schemes' eigenvalues.

    An eigenvalue ``lambda = -delta f + j 2 pi f`` is drawn at ``(f, delta)``; ``delta > 0`` is
    stable (shaded).  Only ``0 < f <= band fmax`` is shown, as in the paper; real eigenvalues
    (no decrement) are counted in the title.  Exact roots without a matching eigenvalue
    (``exact[*].matched`` false) are ringed in red and named.  ``schemes`` are
    ``(kind, label, eigenvalues)`` of compared approximant sets (kind ``"all none"`` = delays
    dropped, ``"all P1,1"``, ``"all T0,1"``, ``"preliminary"``), drawn as in the paper's Fig. 9.
    The legend lists only what is drawn; the decrement axis is sized to the exact roots and the
    selected set's physical eigenvalues (:func:`delta_limits`), and every point beyond it
    (parasitic eigenvalues, the compared sets) is drawn at its edge with its decrement written
    and counted in the title.

    Examples
    --------
    >>> d = {"exact": [{"re": -19.47, "im": 97.82, "matched": False}], "approximated": [],
    ...      "fmax_hz": 50.0}
    >>> plot_spectrum(d, "/tmp/spectrum.png")[0].name
    'spectrum.png'
    """
    fig = _spectrum_figure(spectrum_report, fmax=fmax, title=title, schemes=schemes)
    try:
        return _save(fig, path, formats)
    finally:
        fig.clear()


def delta_limits(decisive, others, reach: float = 3.0) -> tuple[float, float]:
    """The decrement range of the δ–f plane: the exact roots and the selected set's physical
    eigenvalues (``decisive``, arrays of δ) decide it; other points (parasitic eigenvalues,
    the compared sets) widen it only while they stay within ``reach`` times the decisive span,
    so one parasitic eigenvalue at δ ~ 1000 cannot squash every mode onto the zero line (it is
    drawn at the edge, :func:`_draw_clipped`).  Always includes δ = 0 and δ = 1.

    Examples
    --------
    >>> lo, hi = delta_limits([np.array([0.9, 5.0])], [np.array([1280.0, 7.0])])
    >>> bool(7.0 < hi < 10 * 5.0), bool(lo < 0)
    (True, True)
    """
    dec = np.concatenate([np.asarray(d, float).ravel() for d in decisive] + [np.zeros(1)])
    dec = dec[np.isfinite(dec)]
    lo, hi = min(dec.min(), 0.0), max(dec.max(), 1.0)
    span = hi - lo
    rest = np.concatenate([np.asarray(d, float).ravel() for d in others] + [np.zeros(0)])
    rest = rest[np.isfinite(rest)]
    # within reach of the decisive span, and never beyond 10 x the largest decisive decrement
    top = min(hi + reach * span, 10 * max(dec.max(), 0.1))
    near = rest[(rest <= top) & (rest >= lo - reach * span)]
    if near.size:
        lo, hi = min(lo, near.min()), max(hi, near.max())
    pad = 0.08 * (hi - lo)
    return lo - pad, hi + pad


def _short_number(x: float) -> str:
    """A decrement as written beside a clipped point: 3 significant digits, no exponent below
    a million (``2020``, ``-351``, ``12.5``).

    Examples
    --------
    >>> _short_number(2021.7), _short_number(-350.6), _short_number(12.54), _short_number(3e7)
    ('2020', '-351', '12.5', '3e+07')
    """
    if abs(x) >= 1e6:
        return f"{x:.3g}"
    if abs(x) >= 1000:
        return f"{float(f'{x:.3g}'):.0f}"
    return f"{x:.3g}"


def _draw_clipped(ax, points, ymin: float, ymax: float, labelled: int = 8) -> int:
    """Points beyond the δ axis, drawn at its edge (an arrow marker in their own colour) with
    their decrement written beside (the first ``labelled`` in frequency order); returns how
    many."""
    if not points:
        return 0
    edge_hi, edge_lo = ymax - 0.03 * (ymax - ymin), ymin + 0.03 * (ymax - ymin)
    for i, (f_, d_, kw) in enumerate(sorted(points, key=lambda p: p[0])):
        up = d_ > ymax
        color = kw.get("color", kw.get("mec", "0.3"))
        ax.plot([f_], [edge_hi if up else edge_lo], marker="^" if up else "v", ms=7,
                color=color, mfc=color, ls="none", zorder=8, clip_on=False)
        if i < labelled:
            ax.annotate(f"δ {_short_number(d_)}", (f_, edge_hi if up else edge_lo),
                        xytext=(5, -11 if up else 4), textcoords="offset points", fontsize=7,
                        color=color, ha="left")
    ax.plot([], [], marker="^", ms=7, color="0.35", ls="none",
            label="beyond the δ axis: drawn at its edge, δ written")
    return len(points)


def _spectrum_figure(spectrum_report, *, fmax=None, title=None, schemes=()) -> Figure:
    """The figure of :func:`plot_spectrum` (not saved)."""
    d = spectrum_points(spectrum_report)
    fmax = float(fmax or d.get("fmax_hz") or d.get("fmax") or 0) or None
    band = float(d.get("band", 1.0) or 1.0)
    exact = d.get("exact") or []
    approx = d.get("approximated") or []
    ze = _points(exact)
    ok = np.array([r.get("matched", True) is not False for r in exact], dtype=bool)
    groups = {"physical": [], "parasitic": [], "other": []}
    for r in approx:
        groups[r.get("class") if r.get("class") in groups else "other"].append(r)
    zp, zq, zo = (_points(groups[k]) for k in ("physical", "parasitic", "other"))
    ftop = band * fmax if fmax else max([1.0, *(np.r_[ze, zp, zq, zo].imag / (2 * np.pi))])
    inband = lambda z: z[(z.imag > 0) & (z.imag / (2 * np.pi) <= ftop * (1 + 1e-9))]  # noqa: E731
    drawn_schemes = [(kind, label, inband(np.asarray(z, dtype=complex)))
                     for kind, label, z in schemes]
    ymin, ymax = delta_limits([_fd(inband(z))[1] for z in (ze, zp)],
                              [_fd(inband(z))[1] for z in (zq, zo)]
                              + [_fd(z)[1] for _, _, z in drawn_schemes])
    fig = _figure(9.4, 6.0)
    ax = fig.subplots()
    ax.axhspan(0, ymax, color="tab:green", alpha=0.08, lw=0, label="stable (δ > 0)")
    if ymin < 0:
        ax.axhspan(ymin, 0, color="tab:red", alpha=0.08, lw=0, label="unstable (δ < 0)")
    ax.axhline(0, color="0.3", lw=0.8)
    drew = False
    clipped: list[tuple[float, float, dict]] = []      # (f, delta, look) beyond the axis

    def plot(z, label, **kw):
        nonlocal drew
        f_, d_ = _fd(z)
        inside = (d_ >= ymin) & (d_ <= ymax)
        if f_.size:
            drew = True
        if inside.any():
            ax.plot(f_[inside], d_[inside], label=label, **kw)
        if (~inside).any():
            if not inside.any():                    # keep its legend entry
                ax.plot([], [], label=label, **kw)
            clipped.extend((a, b, kw) for a, b in zip(f_[~inside], d_[~inside]))
        return f_, d_

    plot(inband(ze[ok]), "exact roots (delays kept)", marker="o", ms=9, mfc="none", mec="black",
         mew=1.4, ls="none", zorder=6)
    fm, dm = plot(inband(ze[~ok]), "exact roots MISSED by the selected set", marker="o", ms=13,
                  mfc="none", mec="tab:red", mew=2.2, ls="none", zorder=6)
    for f_, d_ in zip(fm, dm):
        ax.annotate(f"missed: {f_:.3g} Hz, δ {d_:.3g}", (f_, d_), xytext=(6, 6),
                    textcoords="offset points", color="tab:red", fontsize=8)
    plot(inband(zp), "selected set: physical eigenvalues (matched)", marker="x", ms=7,
         color="tab:blue", mew=1.6, ls="none", zorder=7)
    plot(inband(zq), "selected set: parasitic eigenvalues", marker="^", ms=6,
         color="tab:orange", alpha=0.85, ls="none", zorder=7)
    plot(inband(zo), "eigenvalues (unclassified)", marker="s", ms=5, color="tab:purple",
         ls="none", zorder=7)
    for kind, label, z in drawn_schemes:           # beneath the selected set (zorder)
        plot(z, label, zorder=3,
             **_SCHEME_LOOK.get(kind, dict(marker=".", ls="none", color="0.3")))
    hidden = _draw_clipped(ax, clipped, ymin, ymax)
    if not drew:
        ax.text(0.5, 0.5, f"no complex root or eigenvalue with 0 < f <= {ftop:g} Hz",
                transform=ax.transAxes, ha="center", va="center")
    ax.set_xlim(0, ftop * 1.02)
    ax.set_ylim(ymin, ymax)
    ax.set_xlabel("eigenfrequency f (Hz)")
    ax.set_ylabel("decrement δ (–),  λ = −δ f + j 2π f")
    n_real = sum(1 for r in [*exact, *approx] if float(r["im"]) == 0)
    t = title or "δ–f plane: exact roots and eigenvalues of the selected set"
    notes = []
    if n_real:
        notes.append(f"{n_real} real root(s)/eigenvalue(s) not shown (no decrement)")
    if hidden:
        notes.append(f"{hidden} point(s) beyond the δ axis drawn at its edge")
    if notes:
        t += "\n(" + "; ".join(notes) + ")"
    ax.set_title(t)
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncol=2,
               frameon=False)
    return fig


# --- the Pareto front ---------------------------------------------------------------------------
def plot_pareto(selection, path="pareto.png", *, formats=None) -> list[Path]:
    """Added states versus max gain error: the Pareto front, the comparisons, the selected point."""
    fig = _figure(9.6, 4.6)
    ax = fig.subplots()
    pts = [(p.added_states, p.max_error) for p in selection.pareto if math.isfinite(p.max_error)]
    if pts:
        x, y = np.array(pts).T
        ax.step(x, 100 * y, where="post", color="tab:blue", lw=1.2, alpha=0.6)
        ax.plot(x, 100 * y, "o", color="tab:blue", ms=5,
                label="Pareto front (fewest states per error level)")
    marks = {"all none": "s", "all P1,1": "D", "all T0,1": "v", "preliminary": "P"}
    for c in selection.comparisons:
        kind = curve_kind(c.label)
        if kind in marks and math.isfinite(c.max_error):
            ax.plot(c.added_states, 100 * c.max_error, marks[kind], ms=7, mfc="none", mew=1.4,
                    color=_LOOK[kind]["color"], label=f"{c.label}")
    if math.isfinite(selection.max_error):
        tag = "selected" if selection.feasible else "best found (infeasible)"
        ax.plot(selection.added_states, 100 * selection.max_error, "*", ms=16, color="tab:red",
                mec="black", mew=0.6, zorder=8,
                label=f"{tag}: {selection.added_states} states, {100 * selection.max_error:.3g} %")
    ax.axhline(100 * selection.tolerance, color="tab:red", lw=1.0, ls="--",
               label=f"tolerance {100 * selection.tolerance:g} %")
    ys = [100 * v for v in [*(p[1] for p in pts), *(c.max_error for c in selection.comparisons),
                            selection.max_error, selection.tolerance] if math.isfinite(v)]
    _log_axis(ax, ys)
    ax.set_xlabel("added states (sum of order × links)")
    ax.set_ylabel("max gain error over channels (%)")
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.set_title(f"{selection.engine}: cost versus accuracy on (0, {selection.fmax_hz:g}] Hz")
    fig.legend(*ax.get_legend_handles_labels(), loc="outside right upper", frameon=False)
    try:
        return _save(fig, path, formats)
    finally:
        fig.clear()


# --- accuracy of the approximants ---------------------------------------------------------------
def accuracy_members(family: str, max_order: int) -> list[str]:
    """Members drawn per family by :func:`write_accuracy_plots`: orders 1..max_order, and for
    Pade the diagonal ``Pn,n`` (the paper's Figs. 2-6)."""
    if family == "P":
        return [f"P{n},{n}" for n in range(1, max_order + 1)]
    return family_members(family, max_order)


def _marks(taus: Mapping[str, float] | None, fmax: float | None, marks) -> dict[str, float]:
    out = dict(marks or {})
    if taus:
        if not fmax:
            raise InputError("(omega tau)max marks need fmax (Hz)")
        out.update({name: 2 * np.pi * fmax * float(t) for name, t in taus.items()})
    return out


def plot_accuracy(approximants: Iterable, x_max: float | None = None, path="accuracy.png", *,
                  taus: Mapping[str, float] | None = None, fmax: float | None = None,
                  marks: Mapping[str, float] | None = None, title: str | None = None,
                  formats=None, chosen: Mapping[str, str] | None = None) -> list[Path]:
    """Amplitude and phase errors ``dA(wt)``, ``dphi(wt)`` of approximants (paper Figs. 2-6).

    Parameters
    ----------
    approximants : iterable of str or Approximant
    x_max : float, optional
        Right end of the ``wt`` axis; default 1.15 times the largest mark (at least 2 pi).
    taus : mapping delay -> tau (s), optional, with ``fmax`` (Hz)
        Mark ``(wt)max = 2 pi fmax tau`` of each delay (paper §4 step 1).
    marks : mapping label -> wt, optional
        Further marks.
    chosen : mapping delay -> approximant name, optional
        The approximant each delay of ``taus`` uses: its mark takes that curve's colour and
        says the name (the error to read is that curve's at the mark); ``none``: grey, dotted.
    """
    aps = [approximant(a) if isinstance(a, str) else a for a in approximants]
    m = _marks(taus, fmax, marks)
    if x_max is None:
        x_max = max([2 * np.pi, *(1.15 * v for v in m.values())])
    x = np.linspace(0.0, float(x_max), 1200)
    curves = error_curves(aps, x)
    fig = _figure(8.0, 6.4 + 0.22 * math.ceil((len(aps) + len(m)) / 3))
    aa, ap = fig.subplots(2, 1, sharex=True)
    import matplotlib                          # loaded by _figure already
    colors = matplotlib.colormaps["viridis"](np.linspace(0.0, 0.85, max(len(aps), 1)))
    for c, col in zip(curves, colors):
        aa.plot(c.x, 100 * c.amplitude, color=col, label=c.name)
        ap.plot(c.x, c.phase_deg, color=col, label=c.name)
    mark_cols = matplotlib.colormaps["tab10"](np.arange(len(m)) % 10)
    curve_col = {c.name: col for c, col in zip(curves, colors)}
    chosen = dict(chosen or {})
    for (name, v), col in zip(sorted(m.items(), key=lambda kv: kv[1]), mark_cols):
        label, ls = f"(ωτ)max {name} = {v:.3g}", "--"
        if name in chosen:
            use = chosen[name]
            col = curve_col.get(use, "0.55")
            ls = ":" if use not in curve_col else "--"
            label += f" ({use})"
        for ax in (aa, ap):
            ax.axvline(v, color=col, lw=1.0, ls=ls, label=label if ax is aa else None)
    # the interesting range: errors of tens of % / degrees; beyond that curves only diverge
    for ax, lim in ((aa, 100.0), (ap, 90.0)):
        data = np.concatenate([ln.get_ydata() for ln in ax.get_lines()
                               if len(ln.get_ydata()) > 2] or [np.zeros(1)])
        lo, hi = max(data.min(), -lim), min(data.max(), lim)
        pad = 0.05 * max(hi - lo, 1.0)
        ax.set_ylim(lo - pad, hi + pad)
        ax.axhline(0, color="0.3", lw=0.7)
    aa.set_ylabel("amplitude error ΔA = |F(jωτ)| − 1 (%)")
    ap.set_ylabel("phase error Δφ = arg F(jωτ) + ωτ (deg)")
    ap.set_xlabel("ωτ (rad)")
    ap.set_xlim(0, x_max)
    fig.suptitle(title or "accuracy of the approximants of e^(−jωτ)")
    h, lab = aa.get_legend_handles_labels()
    fig.legend(h, lab, loc="outside lower center", ncol=min(3, max(len(h), 1)), frameon=False)
    try:
        return _save(fig, path, formats)
    finally:
        fig.clear()


def write_accuracy_plots(directory, families: Iterable[str] | None = None,
                         max_order: int = 4, *, taus: Mapping[str, float] | None = None,
                         fmax: float | None = None, x_max: float | None = None,
                         formats: Sequence[str] = ("png",)) -> list[Path]:
    """One accuracy figure per family, orders 1..``max_order`` (``table --plots DIR``).

    ``families``: closed-form family names (:attr:`selector.spec.Families.closed`; None: all).
    Files ``accuracy_<family>.<fmt>`` (``R(T0,1)`` is spelled ``R_T0_1``).
    """
    out = []
    for fam in (FAMILY_NAMES if families is None else families):
        if fam == "none":
            continue
        members = accuracy_members(fam, max_order)
        if not members:
            continue
        slug = fam.replace("(", "_").replace(")", "").replace(",", "_")
        out += plot_accuracy(members, x_max, Path(directory) / f"accuracy_{slug}.png",
                             taus=taus, fmax=fmax, formats=formats,
                             title=f"family {fam}: ΔA and Δφ up to order {max_order}")
    return out


# --- step responses -------------------------------------------------------------------------------
def _step_limits(exact: np.ndarray, selected: np.ndarray | None) -> tuple[float, float]:
    """The y range of a step axis: the exact response and the selected set's, padded; the
    comparison sets may leave it (a diverging one would flatten everything else)."""
    d = [exact] + ([selected] if selected is not None else [])
    d = np.concatenate([v[np.isfinite(v)] for v in d] + [np.zeros(1)])
    lo, hi = float(d.min()), float(d.max())
    pad = 0.08 * (hi - lo) if hi > lo else max(abs(hi), 1.0) * 0.1
    return lo - pad, hi + pad


def plot_step(step, path="step.png", *, labels: Mapping[str, str] | None = None,
              formats=None, title: str | None = None) -> list[Path]:
    """Step responses, one axis per channel: the exact delayed model, the selected set and the
    comparison sets (delays dropped, all ``P1,1``, all ``T0,1``, preliminary); under each, the
    error panel: every set's ``(y - y_exact)`` in percent of the exact response's range.

    The y axis is sized to the exact and the selected responses; a comparison set that leaves
    it is cut at the frame.  For an unstable exact model the responses end where the exact one
    left the plot range; the axes say so and mark the time.

    Parameters
    ----------
    step : TimeDomain
        :func:`selector.analysis.exhibits.step_responses` (or
        :func:`selector.analysis.timedomain.simulate_steps` with the same labels).
    path : path
        Output file; its suffix is the format unless ``formats`` is given.
    labels : mapping label -> legend text, optional
        Default the set names of :mod:`selector.output.step_text`.
    formats : sequence of str, optional
    title : str, optional

    Returns
    -------
    list of Path

    Examples
    --------
    >>> from selector.analysis.exhibits import step_responses
    >>> td = step_responses(engine, sel)          # the gas generator's selection, compared
    >>> [p.name for p in plot_step(td, tmp / "step.png", formats=["png", "svg"])]
    ['step.png', 'step.svg']
    """
    fig = _step_figure(step, labels=labels, title=title)
    try:
        return _save(fig, path, formats)
    finally:
        fig.clear()


def _step_figure(step, *, labels=None, title=None) -> Figure:
    """The figure of :func:`plot_step` (not saved)."""
    chans = list(step.channels.values())
    if not chans:
        raise InputError(f"no step responses to draw for '{step.engine}'")
    labels = dict(labels or {})
    order = list(dict.fromkeys(k for c in chans for k in c.approximations))
    order = [k for k in order if k != "selected"] + (["selected"] if "selected" in order else [])
    ncol = 2 if len(chans) == 4 else min(len(chans), 3)
    nrow = math.ceil(len(chans) / ncol)
    width = max(4.4 * ncol, 6.0)
    # long legend texts (every delay's approximant) wrapped to the figure's width
    wrap = max(int(width * 13), 60)
    n_lines = sum(len(textwrap.wrap(labels.get(k, k), wrap)) for k in ["exact", *order])
    fig = _figure(width, _fig_height(nrow, n_lines) + 0.3 + 1.3 * nrow)
    grid = fig.subplots(2 * nrow, ncol, squeeze=False,
                        gridspec_kw={"height_ratios": [3, 1.4] * nrow})
    axes, err_axes = grid[0::2], grid[1::2]
    for ax in [*axes.flat[len(chans):], *err_axes.flat[len(chans):]]:
        ax.set_visible(False)
    for ax, ea, c in zip(axes.flat, err_axes.flat, chans):
        _step_error_panel(ea, c, order, labels)
        ax.plot(c.t, c.exact, label=labels.get("exact", "exact (delays kept)"), **_LOOK["exact"])
        for k in order:
            look = _LOOK.get(curve_kind(k), dict(color="0.3", lw=1.0))
            ax.plot(c.t, c.approximations[k], label=labels.get(k, scheme_name(k)), **look)
        ax.set_ylim(*_step_limits(c.exact, c.approximations.get("selected")))
        ax.set_xlim(0, c.t[-1])
        sub = ""
        if "selected" in c.errors:
            sub = f"\nselected: error {error_text(c.errors['selected'])}"
        ax.set_title(f"{c.channel} = {c.output} / step of {c.input}{sub}")
        ax.set_ylabel(f"{c.output} (normalized, –)")
        if c.diverged:
            at = step.diverged_at if step.diverged_at is not None else c.t[-1]
            ax.axvline(at, color="tab:red", lw=1.0, ls="--")
            ax.text(0.02, 0.97, f"exact model unstable: leaves the plot\nrange at "
                    f"t = {at:.4g} s", transform=ax.transAxes, va="top", ha="left",
                    color="tab:red", fontsize=8)
    T = step.end_time.t_end
    span = f"[0, {T:.4g}] s" if not step.diverged else \
        f"[0, {chans[0].t[-1]:.4g}] s (of T = {T:.4g} s: the exact model diverges)"
    fig.suptitle(title or f"{step.engine}: step responses on {span}, exact delayed model and "
                 "approximated sets")
    handles, texts = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, [textwrap.fill(t, wrap) for t in texts], loc="outside lower center",
               ncol=1, frameon=False)
    return fig


def _step_error_panel(ax, c, order, labels) -> None:
    """The error panel under a channel's step responses: ``(y_approx - y_exact) / range of
    y_exact`` in percent per set, so the sets that overlap the exact curve above can be told
    apart.  The axis is sized to the selected set's error (at least 1 %, and up to 5 times
    it for the others); a set beyond it is cut at the frame, its maximum written in the
    legend text of the error."""
    span = np.ptp(c.exact[np.isfinite(c.exact)]) if np.isfinite(c.exact).any() else 0.0
    span = span if span > 0 else 1.0
    errs = {k: 100 * (np.asarray(c.approximations[k]) - c.exact) / span for k in order}
    sel = errs.get("selected")
    base = float(np.nanmax(np.abs(sel))) if sel is not None and np.isfinite(sel).any() else 1.0
    top = max(base, 1e-3)
    others = [float(np.nanmax(np.abs(e))) for k, e in errs.items() if k != "selected"
              and np.isfinite(e).any()]
    top = max([top] + [m for m in others if m <= 5 * max(base, 1.0)])
    for k in order:
        look = _LOOK.get(curve_kind(k), dict(color="0.3", lw=1.0))
        ax.plot(c.t, errs[k], **look)
    ax.axhline(0, color="black", lw=1.0)
    ax.set_ylim(-1.1 * top, 1.1 * top)
    ax.set_xlim(0, c.t[-1])
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("error (% of range)")
    cut = [scheme_name(k) if k not in labels else labels[k].split(":")[0].split(" (")[0]
           for k, e in errs.items() if np.isfinite(e).any() and np.nanmax(np.abs(e)) > 1.1 * top]
    if cut:
        ax.text(0.99, 0.04, "cut at the frame: " + ", ".join(cut), transform=ax.transAxes,
                ha="right", va="bottom", fontsize=7, color="0.3")


def step_labels(ex: Exhibits) -> dict[str, str]:
    """Legend texts of the step responses: those of the gain curves of the same sets (with the
    approximant names and added states)."""
    return {c.kind: c.label for c in ex.curves.curves}


# --- everything for one selection ---------------------------------------------------------------
def write_plots(ex: Exhibits, directory, formats: Sequence[str] = ("png",), *,
                progress=None) -> list[Path]:
    """Write the figures of a selection into ``directory``; returns the files written.

    ``gains``, ``gain_errors``, ``pareto``, ``accuracy`` (the selected approximants with each
    delay's ``(wt)max``), when the exhibits hold a spectrum report ``spectrum``, and when they
    hold step responses ``step``.  ``progress`` (:class:`~selector.progress.Progress`): the
    phase ``figures``, one step per figure.
    """
    selection = ex.selection
    formats = check_formats(formats)
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    chosen = list(dict.fromkeys(c.function if c.function is not None else c.approximant
                                for c in selection.choices if c.approximant != "none"))
    names = {getattr(a, "name", a) for a in chosen}
    for extra in ("P1,1", "T0,1"):
        if extra not in names:
            chosen.append(extra)
    taus = {c.delay: c.tau for c in selection.choices}
    uses = {c.delay: c.approximant for c in selection.choices}
    drawings = [lambda: plot_gains(ex, path=d / "gains.png", formats=formats),
                lambda: plot_gain_errors(ex, path=d / "gain_errors.png", formats=formats)]
    if selection.pareto:
        drawings.append(lambda: plot_pareto(selection, d / "pareto.png", formats=formats))
    drawings.append(lambda: plot_accuracy(
        chosen, None, d / "accuracy.png", taus=taus, fmax=selection.fmax_hz, formats=formats,
        chosen=uses, title="accuracy of the selected approximants (and P1,1, T0,1)"))
    if ex.spectrum is not None:
        drawings.append(lambda: plot_spectrum(
            ex.spectrum, d / "spectrum.png", fmax=selection.fmax_hz, formats=formats,
            schemes=[(c.kind, c.label, c.eigenvalues) for c in ex.schemes],
            title=f"{selection.engine}: δ–f plane, exact roots and eigenvalues of the selected "
                  "and the compared sets"))
    if ex.step is not None and ex.step.channels:
        drawings.append(lambda: plot_step(ex.step, d / "step.png", labels=step_labels(ex),
                                          formats=formats))
    out: list[Path] = []
    with as_progress(progress).task("figures", total=len(drawings), unit="figures") as bar:
        for draw in drawings:
            out += draw()
            bar.update()
    return out
