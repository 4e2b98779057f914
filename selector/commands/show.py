"""``select-approximants show ENGINE [--fmax F]``: summary of an engine model.

Prints variables, equations (in the normalized form ``D x' + B x + C y = E u`` the tool uses),
delay links, delays, channels with their static gain, and, when ``fmax`` is known (flag or the
file's ``selection:`` block), the rule of thumb ``tau + tau' < 0.1/fmax`` per gas path
(Oppenheim & Rubin 1993; paper §4: not reliable for staged-combustion engines).
"""

from __future__ import annotations

import argparse

import numpy as np

DESCRIPTION = "print an engine model's variables, equations, delay links, delays and channels"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("engine", help="engine file (.yaml, or matrices .npz/.mat)")
    p.add_argument("--fmax", type=float,
                   help="band top, Hz, for the 10%% rule and w*tau (default: the file's)")
    p.add_argument("--export", metavar="FILE.npz|.mat",
                   help="also write the model's matrices D, B, C, E (see selector.parser)")


def _coef(c: float) -> str:
    return f"{c:.6g}"


def _sum(terms: list[tuple[float, str]]) -> str:
    """``[(2, 'x'), (-1, 'y')]`` -> ``2*x - y``."""
    out = []
    for c, name in terms:
        sign = "-" if c < 0 else "+"
        mag = abs(c)
        body = name if mag == 1 else f"{_coef(mag)}*{name}"
        out.append((sign, body))
    if not out:
        return "0"
    text = ("-" if out[0][0] == "-" else "") + out[0][1]
    return text + "".join(f" {s} {b}" for s, b in out[1:])


def equation_text(engine, i: int) -> str:
    """Row ``i`` as ``D x' + B x + C y = E u`` with the variable names."""
    lhs = [(engine.D[i, j], f"der({v})") for j, v in enumerate(engine.variables) if engine.D[i, j]]
    lhs += [(engine.B[i, j], v) for j, v in enumerate(engine.variables) if engine.B[i, j]]
    lhs += [(engine.C[i, l], f"{link.variable}(t - {link.delay})")
            for l, link in enumerate(engine.links) if engine.C[i, l]]
    rhs = [(engine.E[i, k], u) for k, u in enumerate(engine.inputs) if engine.E[i, k]]
    return f"{_sum(lhs)} = {_sum(rhs)}"


def summary(engine, fmax: float | None = None, fmax_source: str = "") -> str:
    """The text printed by ``show``."""
    from ..errors import NumericalError
    from ..frequency import gains, gains_dropped

    lines = [f"engine: {engine.name}" + (f"  ({engine.source})" if engine.source else "")]
    if engine.description:
        lines.append(f"  {engine.description}")
    diff = engine.differential_rows
    lines.append(f"variables ({engine.n_variables}): {', '.join(engine.variables)}")
    lines.append(f"inputs ({len(engine.inputs)}): {', '.join(engine.inputs) or '-'}")
    lines.append(f"equations ({len(engine.equations)}: {int(diff.sum())} differential, "
                 f"{int((~diff).sum())} algebraic), normalized as D x' + B x + C y = E u:")
    width = max(len(e) for e in engine.equations)
    for i, name in enumerate(engine.equations):
        kind = "d" if diff[i] else "a"
        lines.append(f"  {name:<{width}} [{kind}]  {equation_text(engine, i)}")

    lines.append(f"delay links ({engine.n_links}):")
    for l, link in enumerate(engine.links):
        rows = [engine.equations[i] for i in np.flatnonzero(engine.C[:, l])]
        lines.append(f"  {l + 1:2d}  {link.variable}(t - {link.delay})   in: {', '.join(rows)}")

    path_of = {d: g for g, ds in engine.gas_paths.items() for d in ds}
    head = f"delays ({len(engine.delays)}):"
    if fmax:
        head += f"   (w*tau)max = 2 pi fmax tau at fmax = {fmax:g} Hz{fmax_source}"
    lines.append(head)
    for d, tau in sorted(engine.delays.items(), key=lambda kv: kv[1]):
        extra = f"   (w*tau)max = {2 * np.pi * fmax * tau:.3g}" if fmax else ""
        lines.append(f"  {d:<10} {tau * 1e3:8.4g} ms   links: {len(engine.links_of(d))}"
                     f"   gas path: {path_of.get(d, '-')}{extra}")

    lines.append(f"channels ({len(engine.channels)}):")
    try:
        w0 = gains(engine, 0.0)
        w0d = gains_dropped(engine, 0.0)
    except NumericalError:
        w0 = w0d = None
    for name, ch in engine.channels.items():
        static = (f"   W(0) = {w0[name].real:.6g}" + ("" if np.isclose(w0[name], w0d[name])
                  else f" (delays dropped: {w0d[name].real:.6g})")) if w0 else \
            "   W(0): M(0) singular"
        lines.append(f"  {name:<8} {ch.output} / {ch.input}{static}")

    if engine.gas_paths:
        lines.append("gas paths" + (f", rule of thumb tau + tau' < 0.1/fmax = {0.1 / fmax * 1e3:.4g}"
                                    f" ms (fmax = {fmax:g} Hz{fmax_source}):" if fmax else
                                    " (give --fmax for the 10 % rule):"))
        for g, ds in engine.gas_paths.items():
            total = sum(engine.delays[d] for d in ds)
            text = f"  {g:<14} {' + '.join(ds)} = {total * 1e3:.4g} ms"
            if fmax:
                ok = total < 0.1 / fmax
                text += ("   holds: the rule says these delays may be dropped" if ok
                         else f"   fails (= {total * fmax:.3g}/fmax): keep these delays")
            lines.append(text)
        if fmax:
            lines.append("  (the rule ignores the engine's sensitivity; paper §4: unreliable for "
                         "staged-combustion engines, check the gains with 'select')")
    return "\n".join(lines)


def run(args) -> int:
    from ..errors import InputError
    from ..model import load_engine

    engine = load_engine(args.engine)
    fmax, src = args.fmax, ""
    if fmax is None and "fmax" in engine.defaults:
        fmax, src = float(engine.defaults["fmax"]), ", from the file"
    if fmax is not None and not (np.isfinite(fmax) and fmax > 0):
        raise InputError(f"--fmax must be a positive number of Hz, got {fmax:g}")
    print(summary(engine, fmax, src))
    if args.export:
        from ..parser import save_matrices
        path = save_matrices(engine, args.export)
        print(f"matrices written to {path}")
    return 0
