"""The design-review report of a selection: ``report.md`` and a self-contained ``report.html``.

:func:`write_report` writes into a directory the figures of
:func:`selector.output.plots.write_plots` (PNG), ``report.md`` (it
references the PNGs beside it) and ``report.html`` (the same content with the images embedded
as base64, so the single file can be attached to a design review).

The report holds the model summary (variables, delays, channels, gas paths), the run's settings,
the chosen approximant of every delay with its ODE replacement equations (paper eqs. 10-11),
the gain error per channel, the comparisons (all ``none``, all ``P1,1``, all ``T0,1``,
preliminary), the Pareto front, the 10 % rule per gas path, the spectrum tables when a spectrum
report is available, the step responses when computed (exact delayed model against the
approximated sets, :func:`selector.analysis.exhibits.step_responses`), and the figures; a table
of contents after the headline.

Both files are rendered from one list of blocks (:mod:`.markup`: heading, paragraph, table,
code, image, contents), so they always say the same thing. File paths are shown relative to the
report directory when the file and the report both lie under the working directory, else by
their name only: a report handed on does not carry the author's directory layout.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from ..approximants import approximant
from ..files import write_bytes, write_text
from ..model import Link
from ..progress import as_progress
from ..provenance import Provenance
from ..analysis.exhibits import Exhibits
from .format import added, num, pct_short
from .markup import CONTENTS, code, heading, image, paragraph, render_html, render_markdown, table
from .plots import spectrum_points, write_plots
from .step_text import step_summary, step_table

__all__ = ["write_report", "report_blocks", "section_blocks", "display_path"]


def _pct(x) -> str:
    """:func:`.format.pct_short`; the document writes an error it has none of as ``inf``."""
    return pct_short(x, missing="inf")

_FIGURES = (
    ("gains", "Gain modulus and phase per channel (cf. paper Fig. 7)"),
    ("gain_errors", "Pointwise gain error with the tolerance"),
    ("spectrum", "δ–f plane: exact roots and eigenvalues of the selected set (cf. paper Figs. 8–9)"),
    ("pareto", "Pareto front: added states versus max gain error"),
    ("accuracy", "Accuracy ΔA(ωτ), Δφ(ωτ) of the selected approximants with (ωτ)max of each delay "
                 "(cf. paper Figs. 2–6)"),
    ("map", "Stability map: the plane shaded by the exact spectral abscissa, the exact boundary "
            "and the approximated ones; the crossing frequency along each boundary"),
)


def _delayed_name(link) -> str:
    return f"{link.variable}_{link.delay}"


def _ode_blocks(engine, selection) -> list:
    """The replacement ODE of every delay link (paper eqs. 10-11)."""
    out = [paragraph("Each delay link y = x(t − τ) is replaced by the ODE of its approximant "
              "F(pτ) = B(pτ)/A(pτ), paper eq. (10): A(pτ) y = B(pτ) x, i.e. "
              "a0 y + a1 τ y' + … + an τ^n y^(n) = b0 x + b1 τ x' + … + bm τ^m x^(m); eq. (11) "
              "writes the same with the intermediate variable z: A(pτ) z = x, y = B(pτ) z. "
              + (f"A name like `{_delayed_name(engine.links[0])}` stands for the delayed value "
                 f"{engine.links[0].variable}(t − {engine.links[0].delay}). "
                 if engine.links else "") +
              "High orders are realized as the cascade of first/second-order sections (last "
              "form), which is the well-conditioned one.")]
    for c in selection.choices:
        a = c.function if c.function is not None else approximant(c.approximant)
        if isinstance(c.key, Link):
            links = [c.key]
        else:
            links = [engine.links[i] for i in engine.links_of(c.delay)]
        title = (f"{c.delay} = {1e3 * c.tau:.4g} ms: {a.name} (order {a.order}, "
                 f"{len(links)} link(s), {added(c.added_states)})")
        out.append(heading(3, title))
        lines = []
        for link in links:
            x, y = link.variable, _delayed_name(link)
            lines.append(f"# {y} = {x}(t - {link.delay}),  {link.delay} = {c.tau:.6g} s")
            if a.order == 0:
                lines.append(f"{y} = {x}        (delay dropped, no state)")
                continue
            lines.append("eq. (10):")
            lines.append("  " + a.ode_text(x=x, y=y, tau=link.delay, form="10", digits=6))
            lines.append("eq. (11):")
            lines += ["  " + s for s in
                      a.ode_text(x=x, y=y, tau=link.delay, form="11", digits=6).splitlines()]
            if len(a.sections) > 1:
                lines.append("cascade of sections:")
                lines += ["  " + s for s in
                          a.ode_text(x=x, y=y, tau=link.delay, form="cascade",
                                     digits=6).splitlines()]
        out.append(code("\n".join(lines)))
    return out


def _model_blocks(engine, selection) -> list:
    n_diff = int(np.count_nonzero(engine.differential_rows))
    out = [heading(2, "Model"),
           paragraph(f"{engine.name}" + (f" — {' '.join(engine.description.split())}"
                                  if engine.description else "")),
           paragraph(f"{engine.n_variables} variables ({n_diff} differential, "
              f"{engine.n_variables - n_diff} algebraic equations), {len(engine.inputs)} "
              f"input(s), {len(engine.delays)} delay(s) in {engine.n_links} delay link(s); "
              f"the delay-free model has {selection.base_states} states (rank of D)."),
           table(["variable", "equation", "kind"],
                  [[v, e, "differential" if d else "algebraic"]
                   for v, e, d in zip(engine.variables, engine.equations,
                                      engine.differential_rows)]),
           paragraph("Inputs: " + (", ".join(engine.inputs) or "none") + "."),
           heading(3, "Delays"),
           table(["delay", "τ (ms)", "delayed variables (links)", "(ωτ)max = 2π fmax τ (rad)"],
                  [[d, num(1e3 * t), ", ".join(engine.links[i].variable
                                              for i in engine.links_of(d)) or "unused",
                    num(2 * math.pi * selection.fmax_hz * t, 3)]
                   for d, t in engine.delays.items()]),
           heading(3, "Channels"),
           table(["channel", "gain W = output / input"],
                  [[n, f"{c.output} / {c.input}"] for n, c in engine.channels.items()])]
    if engine.gas_paths:
        out += [heading(3, "Gas paths"),
                table(["gas path", "delays"],
                       [[p, ", ".join(ds)] for p, ds in engine.gas_paths.items()])]
    return out


def _is_path(v) -> bool:
    """A setting value naming a file or directory (existing, or in an existing directory)."""
    if not isinstance(v, (str, os.PathLike)) or not os.fspath(v) or os.fspath(v) == "-":
        return False
    v = os.fspath(v)
    return os.path.exists(v) or ("/" in v and os.path.isdir(os.path.dirname(v) or "."))


def _settings_blocks(selection, settings: Mapping | None, directory=None) -> list:
    def show(v):
        return display_path(v, directory) if directory is not None and _is_path(v) else str(v)

    rows = [["engine file", show(selection.source) if selection.source else "-"],
            ["band", f"(0, {selection.fmax_hz:g}] Hz"],
            ["tolerance (max gain error, every channel)", _pct(selection.tolerance)],
            ["metric", selection.metric],
            ["reference", selection.reference],
            ["floor", f"{selection.floor:g}"],
            ["choice per", "link" if selection.per_link else "delay"],
            ["highest candidate order", str(selection.max_order)],
            ["candidate families", ", ".join(selection.families) if selection.families
             else "all"],
            ["search", ("exhaustive" if selection.exhaustive else "level by level")
             + (f", every combination up to {added(selection.searched_up_to)} checked"
                if selection.searched_up_to is not None else ", all levels checked")],
            ["combinations scored", str(selection.evaluated)]]
    for k, v in (settings or {}).items():
        if v is not None and v is not False:
            rows.append([str(k), ", ".join(show(x) for x in v) if isinstance(v, (list, tuple))
                         else show(v)])
    return [heading(2, "Run settings"), table(["setting", "value"], rows)]


def _spectrum_blocks(spectrum) -> list:
    d = spectrum_points(spectrum)
    out = [heading(2, "Spectrum")]
    if d.get("headline"):
        out.append(paragraph(f"{d['headline']}."))
    verdict = []
    for key, what in (("stable_exact", "exact model"), ("stable_approximated",
                                                        "approximated system (parasitic excluded)")):
        if key in d:
            verdict.append(f"{what}: " + {True: "stable", False: "UNSTABLE"}.get(d[key],
                                                                            "NOT DECIDED"))
    if "certified_count" in d:
        verdict.append(f"certified root count {d['certified_count']}"
                       + (" (matches)" if d.get("count_matches") else " (does NOT match)"))
    if d.get("neutral"):
        verdict.append("neutral-type system: infinite root chains")
    if verdict:
        out.append(paragraph("; ".join(verdict) + "."))

    def fd(r):
        im, re = float(r["im"]), float(r["re"])
        f = im / (2 * math.pi)
        return (num(f), num(-re / f) if im > 0 else "real", f"{re:.5g} {'+' if im >= 0 else '-'} "
                f"{abs(im):.5g}j")

    def rel(x):
        return "-" if x is None else f"{100 * float(x):.3g} %"

    ex = d.get("exact") or []
    if ex:
        has_match = any("matched" in r for r in ex)
        head = ["f (Hz)", "δ", "λ (1/s)", "multiplicity"]
        if has_match:
            head += ["matched", "eigenvalue f (Hz)", "eigenvalue δ", "f error", "δ error"]
        rows = []
        for r in ex:
            row = [*fd(r), r.get("multiplicity", 1)]
            if has_match:
                e = r.get("eigenvalue")
                row += (["yes", *fd(e)[:2], rel(r.get("f_error")), rel(r.get("decrement_error"))]
                        if r.get("matched") and e else ["**MISSED**", "-", "-", "-", "-"])
            rows.append(row)
        out += [heading(3, "Exact characteristic roots (delays kept)"), table(head, rows)]
    ap = d.get("approximated") or []
    if ap:
        def compared(r):
            z = r.get("root")
            if not z:
                return "-"
            f, dlt, _ = fd(z)
            what = "match" if r.get("class") == "physical" else "nearest"
            return f"{what}: " + (f"{f} Hz, δ {dlt}" if dlt != "real" else f"real {num(z['re'])}")
        out += [heading(3, "Eigenvalues of the selected approximated system"),
                table(["f (Hz)", "δ", "λ (1/s)", "class", "root compared with", "f error",
                        "δ error"],
                       [[*fd(r), r.get("class", "-"), compared(r), rel(r.get("f_error")),
                         rel(r.get("decrement_error"))] for r in ap])]
        tol = d.get("tolerance")
        if tol:
            out.append(paragraph(
                "Class: an eigenvalue is physical when it matches an exact root: frequency error "
                "|Im λ − Im r|/|r| (relative distance |λ − r|/|r| for a real root) within "
                f"{100 * tol['frequency']:g} % and decrement error |δa − δe|/max(δe, "
                f"{tol['decrement_floor']:g}) within {100 * tol['decrement']:g} %, nearest pairs "
                "first; the others are parasitic."))
    for w in d.get("warnings") or []:
        out.append(paragraph(f"Warning: {w}"))
    return out


_STEP_CAPTION = ("Step responses per channel: exact delayed model, selected set and the "
                 "comparison sets")


def _step_blocks(step, figures: Mapping[str, str]) -> list:
    """The step-response section: how they were made, the error table, the figure."""
    header, rows = step_table(step)
    out = [heading(2, "Step responses"),
           paragraph(f"Response of every channel to a unit step of its input, from rest, on "
              f"[0, {step.end_time.t_end:.4g}] s: the exact delayed model against the selected "
              "set and the comparison sets (simulated by python-control on the assembled "
              "system).")]
    out += [paragraph(s) for s in step_summary(step)]
    out.append(table(header, rows))
    if step.notes:
        out.append(("list", [f"Note: {n}" for n in step.notes]))
    if "step" in figures:
        out.append(image(figures["step"], _STEP_CAPTION))
    return out


def _provenance_text(provenance: Provenance, directory) -> str:
    """One line: tool, version, time of writing, each input with its SHA-256 digest."""
    def where(path):
        return display_path(path, directory) if directory is not None and _is_path(path) \
            else str(path)
    inputs = "; ".join(f"{i.role} file `{where(i.path)}` (SHA-256 `{i.sha256 or 'n/a'}`)"
                       for i in provenance.inputs)
    return (f"Written by {provenance.tool} {provenance.version} on {provenance.created_utc}"
            + (f" from {inputs}" if inputs else "") + ".")


def report_blocks(engine, selection, spectrum=None, settings: Mapping | None = None,
                  figures: Sequence[str] = (), notes: Sequence[str] = (), step=None,
                  directory=None, provenance: Provenance | None = None) -> list:
    """The report as blocks; ``figures`` are the figure file names present beside it;
    ``step``: the step responses (:class:`~selector.analysis.timedomain.TimeDomain`);
    ``directory``: the report's, to show the file settings relative to it
    (:func:`display_path`); ``provenance``: who wrote it, when, from which input (a line
    under the title)."""
    s = selection
    head = [heading(1, f"Approximant selection: {s.engine}")]
    if provenance is not None:
        head.append(paragraph(_provenance_text(provenance, directory)))
    if s.algorithm == "robust":     # a batch's robust set shown on its nominal engine
        head.append(paragraph(f"Robust selection over the variants below, on this engine: "
                       f"{added(s.added_states)} (delay-free model {s.base_states} states "
                       f"→ {s.base_states + s.added_states}); max gain error {_pct(s.max_error)} "
                       f"on (0, {s.fmax_hz:g}] Hz, tolerance {_pct(s.tolerance)}."))
    elif s.feasible:
        head.append(paragraph(f"Minimal selection: {added(s.added_states)} (delay-free model "
                       f"{s.base_states} states → {s.base_states + s.added_states}); max gain "
                       f"error {_pct(s.max_error)} on (0, {s.fmax_hz:g}] Hz, tolerance "
                       f"{_pct(s.tolerance)}."))
    else:
        head.append(paragraph(f"INFEASIBLE: no combination meets the tolerance {_pct(s.tolerance)}"
                       + (f" with at most {added(s.searched_up_to)}"
                          if s.searched_up_to is not None else "")
                       + f". Best found: {added(s.added_states)}, max gain error "
                         f"{_pct(s.max_error)}."))
    if spectrum is not None:
        headline = spectrum_points(spectrum).get("headline")
        if headline:
            head.append(paragraph(f"Spectrum: {headline}."))
    sel = [heading(2, "Selected approximants"),
           table(["delay", "τ (ms)", "approximant", "order", "links", "added states"],
                  [[c.delay, num(1e3 * c.tau), c.approximant, c.order, c.links, c.added_states]
                   for c in s.choices]),
           paragraph(f"Total: {added(s.added_states)}."),
           heading(3, "Gain error per channel"),
           table(["channel", "max error", "at (Hz)"],
                  [[k, _pct(v.max), num(v.at_hz)] for k, v in s.gain_error.items()])]
    if s.comparisons:
        sel += [heading(3, "Comparisons"),
                table(["choice", "added states", "max error", "meets tolerance", "selection"],
                       [[c.label, c.added_states, _pct(c.max_error),
                         "yes" if c.feasible else "no",
                         ", ".join(f"{k}={v}" for k, v in c.selection.items())]
                        for c in s.comparisons])]
    if s.pareto:
        sel += [heading(3, "Pareto front"),
                paragraph("Fewest added states for each error level"
                   + ("." if s.exhaustive else " (over the levels searched).")),
                table(["added states", "max error", "selection"],
                       [[p.added_states, _pct(p.max_error),
                         ", ".join(f"{k}={v}" for k, v in p.selection.items())]
                        for p in s.pareto])]
    if s.gas_paths:
        lim = s.gas_paths[0].limit_s
        sel += [heading(3, "10 % rule of thumb (τ + τ' < 0.1/fmax)"),
                paragraph(f"0.1/fmax = {1e3 * lim:.4g} ms. The rule is not reliable for "
                   "staged-combustion engines (paper §4); the selection above does not use it."),
                table(["gas path", "delays", "sum (ms)", "rule"],
                       [[g.path, " + ".join(g.delays), num(1e3 * g.total_s),
                         "passes (may drop)" if g.passes else "fails"] for g in s.gas_paths])]
    odes = [heading(2, "ODE replacement of the delays")] + _ode_blocks(engine, s)
    figs = []
    present = {Path(f).stem: Path(f).name for f in figures}
    if any(stem in present for stem, _ in _FIGURES):
        figs.append(heading(2, "Figures"))
        for stem, caption in _FIGURES:
            if stem in present:
                figs.append(image(present[stem], caption))
    spec = _spectrum_blocks(spectrum) if spectrum is not None else []
    steps = _step_blocks(step, present) if step is not None else []
    warn = [*s.warnings, *notes]
    tail = [heading(2, "Warnings and notes"), ("list", list(warn))] if warn else []
    return (head + [CONTENTS] + sel + steps + odes + spec + figs + _model_blocks(engine, s)
            + _settings_blocks(s, settings, directory) + tail)


def display_path(path, directory) -> str:
    """A file path as the report shows it: relative to the report ``directory`` when both lie
    under the working directory, else the file name only.

    Examples
    --------
    >>> import os
    >>> display_path(os.path.abspath("engines/x.yaml"), "results/x")
    '../../engines/x.yaml'
    >>> display_path("/somewhere/else/x.yaml", "results/x")
    'x.yaml'
    """
    cwd = Path.cwd().resolve()
    p = Path(os.path.abspath(os.fspath(path)))
    d = Path(os.path.abspath(os.fspath(directory)))
    if p.is_relative_to(cwd) and d.is_relative_to(cwd):
        return Path(os.path.relpath(p, d)).as_posix()
    return p.name or str(path)


# an absolute path that starts at a top directory of this machine: /tmp/x, /home/u/y ...
_ABSOLUTE = re.compile(r"(?<![\w.~/-])/[\w.+-]+(?:/[\w.+-]+)+/?")


def _strip_paths(text: str, directory) -> str:
    """``text`` with every absolute path (one whose first directory exists) as
    :func:`display_path` shows it."""
    def repl(m):
        top = m.group(0).split("/")[1]
        return display_path(m.group(0), directory) if os.path.isdir("/" + top) else m.group(0)
    return _ABSOLUTE.sub(repl, text)


def _relative_blocks(blocks, directory) -> list:
    """Every text of ``blocks`` with absolute paths shortened (:func:`_strip_paths`)."""
    def fix(x):
        if isinstance(x, str):
            return _strip_paths(x, directory)
        if isinstance(x, list):
            return [fix(v) for v in x]
        return x
    return [tuple(fix(v) if i > 0 and b[0] != "img" else v for i, v in enumerate(b))
            for b in blocks]


def section_blocks(sections) -> list:
    """Extra sections ``(heading, paragraph, header, rows)`` as blocks (a batch study's variants
    table)."""
    out = []
    for title, text, header, rows in sections:
        out += [heading(2, title)] + ([paragraph(text)] if text else []) + [table(header, rows)]
    return out


def write_report(ex: Exhibits, directory, *, settings: Mapping | None = None,
                 plots: bool = True, provenance: Provenance | None = None,
                 sections=(), figures: Sequence[Path] | None = None,
                 progress=None) -> list[Path]:
    """Write ``report.md``, ``report.html`` and the PNG figures into ``directory``.

    Parameters
    ----------
    ex : Exhibits
        :func:`selector.analysis.exhibits.exhibits` of the selection (with its spectrum report,
        if any: the spectrum tables and the δ–f figure).
    directory : path
        Created if needed.
    settings : mapping, optional
        Further run settings to list (e.g. the command-line flags).
    plots : bool
        Write the figures (:func:`selector.output.plots.write_plots`).
    provenance : Provenance, optional
        Tool version, date and input digests shown under the title; default those of now and
        the selection's engine file (:meth:`selector.provenance.Provenance.of`).
    sections : sequence of (heading, paragraph, header, rows)
        Further sections placed after the headline (a batch study's variants table).
    figures : sequence of Path, optional
        The figures of these exhibits already drawn (:func:`~selector.output.plots.write_plots`
        into another directory, ``--plots``): their PNG files are copied, not drawn again.
    progress : Progress, optional
        The phases ``figures`` (when drawn here) and ``report``.

    Returns
    -------
    list of Path
        ``report.md``, ``report.html`` and the figures in ``directory``.
    """
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    drawn = [Path(f) for f in figures or () if Path(f).suffix.lower() == ".png"]
    if not plots:
        figures = []
    elif drawn:                             # drawn once: the same files, copied
        figures = []
        for f in drawn:
            target = d / f.name
            if os.path.realpath(f) != os.path.realpath(target):
                write_bytes(target, f.read_bytes(), follow_symlinks=False)
            figures.append(target)
    else:
        figures = write_plots(ex, d, progress=progress)
    with as_progress(progress).task("report", total=2, unit="files") as bar:
        return _write_pages(ex, d, settings, figures, provenance, sections, bar)


def _write_pages(ex, d: Path, settings, figures, provenance, sections, bar) -> list[Path]:
    """``report.md`` and ``report.html`` of :func:`write_report` (``bar``: one step each)."""
    if provenance is None:
        provenance = Provenance.of(engine=ex.selection.source or None)
    blocks = _relative_blocks(report_blocks(ex.engine, ex.selection, ex.spectrum, settings,
                                            [p.name for p in figures], ex.notes, ex.step, d,
                                            provenance), d)
    if sections:                # after the headline and the contents, before the first section
        at = next((i for i, b in enumerate(blocks) if b[0] == "h" and b[1] == 2), len(blocks))
        blocks[at:at] = _relative_blocks(section_blocks(sections), d)
    md, page = d / "report.md", d / "report.html"
    # inside the report directory a symbolic link named report.md is replaced, not followed
    write_text(md, render_markdown(blocks), follow_symlinks=False)
    bar.update()
    write_text(page, render_html(blocks, d, title=f"Approximant selection: {ex.selection.engine}"),
               follow_symlinks=False)
    bar.update()
    return [md, page, *figures]
