"""Right-half-plane audit of the approximants, checked against the paper's claims.

The paper (§3) states: for ``n <= 5`` the Pade, Taylor, Paynter approximants and the chains
(20)-(22) have no poles in the right half-plane, and only ``T0,n``, ``Pi0,n``, ``Rn(T0,1)``,
``Rn(T0,2)`` have no zeros there either.  Here the counts are computed from the roots.  They
disagree with the paper: ``T0,5`` (the Taylor polynomial of ``e^z`` is not Hurwitz from degree
5 on) and ``T5,5`` (the same polynomial in ``z/2``) have a pair of RHP poles;
:func:`paper_claim_mismatches` lists every disagreement.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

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
