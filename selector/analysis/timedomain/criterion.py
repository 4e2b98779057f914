"""The step-response criterion (``ScoringSpec.step``): every channel's step response within a
tolerance of the exact delayed model's on ``[0, T]``, asked by the search beside the gains.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

from ...errors import NumericalError
from ...model import Engine
from ..system import assemble
from .step_response import TimeError, _channels, _num, approximate_step_response, default_end_time, \
    exact_step_response, time_error

__all__ = ["StepVerdict", "step_check"]


@dataclass(frozen=True)
class StepVerdict:
    """The step criterion on one approximated set; truthy when it passes.

    Attributes
    ----------
    ok : bool
    tolerance : float
        Largest time-domain error allowed (fraction of the exact response's range).
    errors : mapping channel -> TimeError
    t_end : float
    message : str
        One line: the worst channel, its error and where, against the tolerance.
    """

    ok: bool
    tolerance: float
    errors: Mapping[str, TimeError]
    t_end: float
    message: str

    def __bool__(self) -> bool:
        return self.ok

    def to_dict(self) -> dict:
        return {"ok": self.ok, "message": self.message, "tolerance": self.tolerance,
                "t_end_s": self.t_end,
                "errors": {k: {"max": _num(e.max), "at_s": _num(e.at_s)}
                           for k, e in self.errors.items()}}


def step_check(engine: Engine, fmax: float, tolerance: float, *, t_end: float | None = None,
               roots=None, channels=None, tol: float = 1e-4):
    """The criterion as ``accept(selection_map) -> StepVerdict``: every channel's step response
    within ``tolerance`` of the exact one on ``[0, T]`` (:func:`time_error`).

    The exact responses are integrated once (:func:`exact_step_response`, ``T`` from
    :func:`default_end_time` unless given); each call simulates one approximated system on the
    same grid.

    Examples
    --------
    >>> from selector.model import load_engine
    >>> eng = load_engine("tests/data/chugging.yaml")
    >>> accept = step_check(eng, 100.0, 0.1)     # the jump at t = tau costs every finite order
    >>> bool(accept({"tau": "P4,4"})), bool(accept({"tau": "none"}))
    (True, False)
    """
    chans = _channels(engine, channels)
    end = default_end_time(engine, fmax, roots).t_end if t_end is None else float(t_end)
    exact = exact_step_response(engine, chans, end, tol=tol)
    outs = list(dict.fromkeys(c.output for c in chans))

    def accept(selection_map) -> StepVerdict:
        try:
            y = approximate_step_response(assemble(engine, selection_map, outs), exact.t, chans)
        except NumericalError as exc:            # no explicit ODE: the set cannot be simulated
            return StepVerdict(False, tolerance, {}, end,
                               f"step criterion fails: {exc}")
        errs = {c.name: time_error(exact.t, exact.responses[c.name], y[c.name]) for c in chans}
        name, worst = max(errs.items(), key=lambda kv: kv[1].max)
        ok = bool(worst.max <= tolerance)
        verb = "met" if ok else "fails"
        rel = "<=" if ok else ">"
        return StepVerdict(ok, tolerance, errs, end,
                           f"step criterion {verb}: largest time-domain error {100 * worst.max:.2f} "
                           f"% of the range ({name} at {worst.at_s:.4g} s) {rel} "
                           f"{100 * tolerance:.2f} % on [0, {end:.4g}] s")

    return accept
