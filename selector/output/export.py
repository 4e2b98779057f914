"""The approximated system as a file for MATLAB and python-control (``--export``, issue 15).

:func:`export_system` writes the system of a selection (:func:`selector.analysis.system.assemble`)
to ``.npz`` or ``.mat`` in one of two forms, named by the field ``form``:

``"ss"``
    An explicit state space ``x' = A x + B u, y = C x + D u`` (fields ``A B C D``), whenever
    the descriptor is regular: its algebraic equations determine the algebraic variables (index
    one, :meth:`~selector.analysis.system.DescriptorSystem.to_ode`), the usual case.
``"dss"``
    The descriptor form ``E x' = A x + B u, y = C x + D u`` (fields ``E A B C D``) otherwise
    (higher index, or an algebraic loop through ``none`` links); ``reason`` says why.

Both carry ``state_names``, ``input_names``, ``output_names`` (a column cell array of strings
in ``.mat``, a string array in ``.npz``), ``engine``, ``selection`` (JSON: link ->
approximant), ``format`` (:data:`EXPORT_FORMAT`) and ``provenance`` (JSON,
:class:`selector.provenance.Provenance`).  Loading (``docs/export.md``)::

    % MATLAB
    load x.mat; sys = ss(A, B, C, D, 'StateName', state_names, 'InputName', input_names, ...
                         'OutputName', output_names);                   % form 'ss'
    load x.mat; sys = dss(A, B, C, D, E, 'StateName', state_names, ...);   % form 'dss'

    # python-control
    z = np.load("x.npz"); sys = control.ss(z["A"], z["B"], z["C"], z["D"],
        states=list(z["state_names"]), inputs=list(z["input_names"]),
        outputs=list(z["output_names"]))

``export_system(..., lft=engine_lft(engine, outputs))`` (``--export-form lft``) adds the exact
delay model in the LFT form of MATLAB's ``setDelayModel`` and ControlSystems.jl's
``DelayLtiSystem`` (fields ``lft_A lft_E B1 B2 C1 C2 D11 D12 D21 D22 tau delay_names
lft_state_names``, :mod:`selector.model.lft`); ``form`` is then ``"lft"`` and
``approximated_form`` is ``ss`` or ``dss``.  Such a file is also an engine file (its exact
model).

This is a different file from the engine's own matrices (``show --save-model``,
:func:`selector.model.save_matrices`: ``D, B, C, E`` of the model equations).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

from ..analysis.system import DescriptorSystem, ExplicitSystem, write_arrays
from ..errors import InputError, NumericalError
from ..provenance import Provenance

__all__ = ["EXPORT_FORMAT", "EXPORT_SUFFIXES", "Export", "export_form", "export_system"]

EXPORT_FORMAT = "selector-system/1"
EXPORT_SUFFIXES = (".npz", ".mat")


@dataclass(frozen=True)
class Export:
    """What :func:`export_system` wrote: the file, the form (``ss`` or ``dss``), the system,
    and for ``dss`` why no explicit form exists."""

    path: Path
    form: str
    system: ExplicitSystem | DescriptorSystem
    reason: str = ""
    lft: bool = False           # the exact delay model (LFT form) written beside it

    @property
    def n_states(self) -> int:
        return len(self.system.state_names)


def export_form(system: DescriptorSystem) -> tuple[str, ExplicitSystem | DescriptorSystem, str]:
    """``("ss", explicit system, "")`` when the descriptor is regular, else ``("dss", the
    descriptor, reason)``.

    Examples
    --------
    >>> from selector.analysis.system import assemble
    >>> form, system, why = export_form(assemble(engine, sel.selection_map))   # gas generator
    >>> form, type(system).__name__, why
    ('ss', 'ExplicitSystem', '')
    """
    try:
        return "ss", system.to_ode(), ""
    except NumericalError as exc:
        return "dss", system, str(exc)


def export_system(system: DescriptorSystem, path: str | Path, *,
                  provenance: Provenance | None = None, lft: Mapping | None = None) -> Export:
    """Write ``system`` to ``path`` (``.npz`` or ``.mat``) as ``ss`` or ``dss`` (module
    docstring).

    Parameters
    ----------
    system : DescriptorSystem
        :func:`selector.analysis.system.assemble` of an engine and a selection.
    path : str or Path
    provenance : Provenance, optional
        Default: this tool, now, no inputs.
    lft : mapping, optional
        The exact delay model in the LFT form (:func:`selector.model.lft.engine_lft`), written
        beside the approximated system: ``form`` is then ``"lft"`` and ``approximated_form``
        says ``ss`` or ``dss``.

    Examples
    --------
    >>> from selector.analysis.system import assemble
    >>> ex = export_system(assemble(engine, sel.selection_map), tmp / "x.mat")   # gas generator
    >>> ex.form, ex.n_states
    ('ss', 10)
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in EXPORT_SUFFIXES:
        raise InputError(f"{path}: the exported system must be a .npz or .mat file")
    form, sys, reason = export_form(system)
    prov = provenance if provenance is not None else Provenance.of()
    data = {"format": EXPORT_FORMAT, "form": form, "A": sys.A, "B": sys.B, "C": sys.C,
            "D": sys.D, "engine": system.engine, "selection": json.dumps(system.selection),
            "reason": reason, "provenance": json.dumps(prov.to_dict())}
    if form == "dss":
        data["E"] = sys.E
    names = {"state_names": sys.state_names, "input_names": sys.input_names,
             "output_names": sys.output_names}
    if lft is not None:
        data["approximated_form"], data["form"] = form, "lft"
        for key, value in lft.items():
            if key in _LFT_NAMES:
                names[key] = value
            else:
                data[key] = value
    write_arrays(path, data, names)
    return Export(path, form, sys, reason, lft=lft is not None)


#: The name lists of the LFT block (string arrays / cell arrays).
_LFT_NAMES = ("delay_names", "lft_state_names", "channel_names", "channel_outputs",
              "channel_inputs")
