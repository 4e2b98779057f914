"""``select-approximants show ENGINE [--fmax F]``: summary of an engine model.

Prints variables, equations (in the normalized form ``D x' + B x + C y = E u`` the tool uses),
delay links, delays, channels with their static gain, and, when ``fmax`` is known (flag or the
file's ``selection:`` block), the rule of thumb ``tau + tau' < 0.1/fmax`` per gas path
(Oppenheim & Rubin 1993; paper §4: not reliable for staged-combustion engines).
"""

from __future__ import annotations

import argparse

import numpy as np

from ..analysis.frequency import static_gains
from ..errors import InputError
from ..files import check_output_path, refuse_overwriting
from ..model import load_engine, save_matrices
from ..output.report import format_engine
from .common import Console

DESCRIPTION = "print an engine model's variables, equations, delay links, delays and channels"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("engine", help="engine file (.yaml, or matrices .npz/.mat; '-': YAML from "
                   "stdin)")
    p.add_argument("--fmax", type=float,
                   help="band top, Hz, for the 10%% rule and w*tau (default: the file's)")
    p.add_argument("--save-model", metavar="FILE.npz|.mat",
                   help="also write the engine model's own matrices D, B, C, E of "
                        "D x' + B x + C y = E u (selector.model.matrices; readable as an engine "
                        "file); not the approximated state space, see select --export")
    p.add_argument("--export", metavar="FILE.npz|.mat", dest="old_export",
                   help=argparse.SUPPRESS)     # deprecated spelling of --save-model


def run(args) -> int:
    engine = load_engine(args.engine)
    fmax, src = args.fmax, ""
    if fmax is None and "fmax" in engine.defaults:
        fmax, src = float(engine.defaults["fmax"]), ", from the file"
    if fmax is not None and not (np.isfinite(fmax) and fmax > 0):
        raise InputError(f"--fmax must be a positive number of Hz, got {fmax:g}")
    console = Console(args)
    target = args.save_model
    if args.old_export:
        if target:
            raise InputError("show: give --save-model only (--export is its old name)")
        console.warn(["show --export is deprecated, it is now --save-model (the model's D, B, "
                      "C, E; the approximated state space is select --export)"], kind="note")
        target = args.old_export
    if target:
        check_output_path(target, "model matrices")
        refuse_overwriting([("--save-model", target)], [("the engine file", args.engine)])
    console.report(format_engine(engine, fmax, src, static_gains(engine)))
    if target:
        console.wrote("model matrices D, B, C, E", save_matrices(engine, target))
    console.files_written()
    return 0
