"""Right-half-plane audit of the approximants and the paper's preliminary choice, checked
against the paper's claims.

The paper (§3) states: for ``n <= 5`` the Pade, Taylor, Paynter approximants and the chains
(20)-(22) have no poles in the right half-plane, and only ``T0,n``, ``Pi0,n``, ``Rn(T0,1)``,
``Rn(T0,2)`` have no zeros there either.  Here the counts are computed from the roots.  They
disagree with the paper: ``T0,5`` (the Taylor polynomial of ``e^z`` is not Hurwitz from degree
5 on) and ``T5,5`` (the same polynomial in ``z/2``) have a pair of RHP poles;
:func:`paper_claim_mismatches` lists every disagreement.

The paper's preliminary choice (§4) for its five delays at ``fmax = 50 Hz`` and
``dphi ~ 10-15 deg`` is ``P1,1`` (or ``T0,2``), ``P3,3`` (or ``P2,2``), ``P4,4``, ``T0,1``,
``T0,1``.  :func:`paper_preliminary_breaks` computes the max phase error of each on its band
``[0, 2 pi fmax tau]``: ``P4,4`` for ``tau26 = 0.032 s`` (``(omega tau)max = 10.05``) reaches
91.9 deg, and the alternative ``P2,2`` for ``tau22 = 0.011 s`` 18.3 deg, both beyond the rule.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .accuracy import max_errors
from .core import Approximant
from .names import candidates, families, parse

#: Families the paper says have no RHP zeros (for n <= 5).
NO_RHP_ZEROS = ("none", "T0", "Pi0", "R(T0,1)", "R(T0,2)")


@dataclass(frozen=True)
class AuditRow:
    """Computed RHP counts of one approximant; ``margin`` is ``max Re(pole)`` in ``z = s tau``."""

    name: str
    family: str
    order: int
    rhp_poles: int
    rhp_zeros: int
    margin: float


@dataclass(frozen=True)
class Mismatch:
    """A paper claim the computation contradicts."""

    name: str
    claim: str
    found: str

    def __str__(self):
        return f"{self.name}: paper says {self.claim}; computed {self.found}"


def audit_row(a: Approximant) -> AuditRow:
    """Computed right-half-plane pole and zero counts of ``a`` (at ``tau = 1``) as an AuditRow."""
    poles = a.poles(1.0)
    margin = float(np.max(poles.real)) if poles.size else -np.inf
    return AuditRow(a.name, a.family, a.order, a.rhp_poles, a.rhp_zeros, margin)


def _index(a: Approximant) -> int:
    """The ``n`` of the paper's statement: chain length for chains, else the order."""
    if a.family.startswith("R("):
        return parse(a.name)[1][0]
    return a.order


def paper_claim_mismatches(max_n: int = 5) -> tuple[Mismatch, ...]:
    """Where the computed RHP counts contradict the paper's §3 claim for ``n <= max_n``."""
    out = []
    for a in candidates(2 * max_n, families):
        if a.family == "none" or _index(a) > max_n:
            continue
        if a.rhp_poles:
            out.append(Mismatch(a.name, "no RHP poles", f"{a.rhp_poles} RHP poles "
                                f"(max Re z = {audit_row(a).margin:.4g})"))
        no_zeros = a.family in NO_RHP_ZEROS
        if no_zeros and a.rhp_zeros:
            out.append(Mismatch(a.name, "no RHP zeros", f"{a.rhp_zeros} RHP zeros"))
        if not no_zeros and not a.rhp_zeros:
            out.append(Mismatch(a.name, "RHP zeros (only T0,n, Pi0,n, R(T0,1), R(T0,2) have none)",
                                "no RHP zeros"))
    return tuple(out)


#: The paper's §4 case: fmax (Hz), the phase rule (deg) and, per delay (paper's symbol, tau in
#: s), the preliminary choice and the alternatives it names.
PAPER_FMAX = 50.0
PAPER_PHASE_RULE_DEG = (10.0, 15.0)
PAPER_PRELIMINARY = (
    ("tau'22", 0.0049, ("P1,1", "T0,2")),
    ("tau22", 0.011, ("P3,3", "P2,2")),
    ("tau26", 0.032, ("P4,4",)),
    ("tau'kc", 0.0019, ("T0,1",)),
    ("tau_kc", 0.0023, ("T0,1",)),
)


@dataclass(frozen=True)
class RuleBreak:
    """A preliminary choice of the paper whose computed max phase error breaks its own rule."""

    delay: str
    tau: float
    name: str
    x_max: float
    phase_deg: float
    amplitude: float
    rule_deg: float

    def __str__(self):
        return (f"{self.delay} = {self.tau:g} s: {self.name} has max |dphi| = "
                f"{self.phase_deg:.1f} deg on [0, (omega tau)max = {self.x_max:.3g}] (paper's "
                f"rule {PAPER_PHASE_RULE_DEG[0]:g}-{self.rule_deg:g} deg; max |dA| = "
                f"{self.amplitude:.3g})")


def paper_preliminary_breaks(fmax: float = PAPER_FMAX,
                             rule_deg: float = PAPER_PHASE_RULE_DEG[1]) -> tuple[RuleBreak, ...]:
    """The paper's preliminary choices (and alternatives) whose max ``|dphi|`` exceeds ``rule_deg``.

    The maxima are those of :func:`selector.approximants.accuracy.max_errors` on
    ``[0, 2 pi fmax tau]``.

    Examples
    --------
    >>> [(b.delay, b.name, round(b.phase_deg, 1)) for b in paper_preliminary_breaks()]
    [('tau22', 'P2,2', 18.3), ('tau26', 'P4,4', 91.9)]
    """
    out = []
    for delay, tau, names in PAPER_PRELIMINARY:
        x_max = 2 * np.pi * fmax * tau
        for acc in max_errors(names, x_max):
            if acc.max_phase > rule_deg:
                out.append(RuleBreak(delay, tau, acc.name, x_max, acc.max_phase, acc.max_amp,
                                     rule_deg))
    return tuple(out)
