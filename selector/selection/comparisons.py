"""The choices the paper compares a selection with, and its 10 % rule of thumb (paper §4).

* all delays dropped, all ``P1,1``, all ``T0,1`` (paper: 30 % and 45 % on its engine);
* the per-delay *preliminary* choice from the phase-error charts (paper §4 step 1): the
  lowest-order approximant whose amplitude and phase errors on ``[0, 2 pi fmax tau]`` are within
  tolerance, ignoring how much the delay matters to the engine;
* the rule ``tau + tau' < 0.1/fmax`` per gas path (Oppenheim & Rubin 1993).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import clock
from ..approximants import candidates as closed_form
from ..approximants.accuracy import preliminary_choice
from ..errors import InputError
from ..model import Engine
from ..spec import Families
from .candidates import band_candidates
from .result import Comparison, GasPathRule

__all__ = ["Comparisons", "compare", "preliminary_map", "gas_path_rules"]


@dataclass(frozen=True)
class Comparisons:
    """Settings of the comparison choices: the preliminary choice's tolerances.

    Attributes
    ----------
    phase_tol : float
        Phase tolerance, degrees (the paper's charts: 10-15).
    amp_tol : float
        Amplitude tolerance ``max | |F(jx)| - 1 |``.
    """

    phase_tol: float = 15.0
    amp_tol: float = 0.05

    def __post_init__(self):
        for name in ("phase_tol", "amp_tol"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and v >= 0 and np.isfinite(v)):
                raise InputError(f"{name} must be a number >= 0, got {v!r}")


def gas_path_rules(engine: Engine, fmax: float) -> tuple[GasPathRule, ...]:
    """The 10 % rule ``τ + τ' < 0.1/fmax`` for each gas path of the engine."""
    return tuple(GasPathRule(name, tuple(ds), float(sum(engine.delays[d] for d in ds)), 0.1 / fmax)
                 for name, ds in engine.gas_paths.items())


def preliminary_map(engine: Engine, fmax: float, phase_tol: float = 15.0, amp_tol: float = 0.05,
                    max_order: int = 6, families=None) -> dict[str, str]:
    """Per-delay phase-chart choice (paper §4 step 1) for every delay of the engine.

    The lowest-order approximant whose amplitude and phase errors on ``[0, 2π fmax τ]`` are
    within tolerance (:func:`selector.approximants.accuracy.preliminary_choice`).  With ``B`` in
    ``families`` the delay's band-optimal candidates compete (engine-weighted ``Bw`` fits need
    the engine's sensitivity: they are not part of the per-delay chart).

    Raises
    ------
    InputError
        Naming the delay, when no candidate up to ``max_order`` is accurate enough.

    Examples
    --------
    >>> from selector.model import load_engine
    >>> preliminary_map(load_engine("engines/gas_generator.yaml"), 50.0)
    {'tau22': 'Pi2,2', 'tau22r': 'P1,1'}
    """
    fam = Families.parse(families)
    common = closed_form(max_order, fam.closed)
    out = {}
    for name, tau in engine.delays.items():
        if engine.links_of(name):
            extra = band_candidates(2 * np.pi * fmax * tau, max_order, fam.band_fractions,
                                    {a.key for a in common}) if fam.band_fractions else ()
            pool = list(common) + list(extra)
            # The choice is the best of the lowest feasible order and every candidate is
            # scored on its own: scoring order by order and stopping at the first order with a
            # feasible one gives the same choice at a fraction of the cost.
            for n in sorted({a.order for a in pool}):
                pc = preliminary_choice(tau, fmax, amp_tol, phase_tol, max_order=max_order,
                                        candidates=[a for a in pool if a.order == n])
                if pc.best is not None:
                    break
            if pc.best is None:
                raise InputError(f"delay '{name}' (tau = {tau:g} s): no approximant up to order "
                                 f"{max_order} is within {phase_tol:g} deg and {amp_tol:g}")
            out[name] = pc.best
    return out


def compare(problem, options: Comparisons, warnings: list) -> tuple[Comparison, ...]:
    """The comparison choices scored like the winner (the problem's grid and refinement)."""
    engine, spec = problem.engine, problem.spec
    delays = sorted({s.delay for s in problem.slots}, key=list(engine.delays).index)
    fixed = [("all none", {d: "none" for d in delays}),
             ("all P1,1", {d: "P1,1" for d in delays}),
             ("all T0,1", {d: "T0,1" for d in delays})]
    try:
        fixed.append((f"preliminary ({options.phase_tol:g} deg, {options.amp_tol:g})",
                      preliminary_map(engine, spec.fmax, options.phase_tol, options.amp_tol,
                                      spec.max_order, spec.families)))
    except InputError as exc:     # a delay with no approximant within tolerance
        warnings.append(f"no preliminary choice: {exc}")
    out = []
    try:
        clock.check()
        for (label, _), (choices, per, at) in zip(fixed, problem.score_many([s for _, s in fixed])):
            out.append(Comparison(label, {c.delay: c.approximant for c in choices},
                                  sum(c.added_states for c in choices), float(per.max()),
                                  problem.gain_error(per, at),
                                  bool(per.max() <= problem.tolerance)))
    except clock.TimeUp:
        warnings.append(f"comparisons cut at the time limit: {len(out)} of {len(fixed)} scored "
                        f"({', '.join(label for label, _ in fixed[len(out):])} not scored; they "
                        "bear on nothing the answer proves)")
    return tuple(out)
