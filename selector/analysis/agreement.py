"""The stability-agreement criterion: the approximated model reaches the exact model's verdict.

A default acceptance criterion of every selection and lock check (``ScoringSpec.stability``),
asked after the gain tolerance.  With the exact verdict of
:func:`selector.analysis.roots.exact_stability`:

* exact **STABLE**: every eigenvalue of the approximated system, parasitic ones included, has
  ``Re < 0`` (an approximant pole in the right half-plane that makes an unstable parasitic mode
  breaks the agreement as surely as a physical one);
* exact **UNSTABLE**: in the band, the physical eigenvalues
  (:func:`~selector.analysis.spectrum.classify_exact`) with ``Re >= 0`` are as many as the exact
  roots with ``Re >= 0`` (conjugates and multiplicities counted), so the approximated model is
  UNSTABLE whenever an unstable exact root is in the band; parasitic ones may be anywhere.  An
  instability wholly above the band is not asked of the approximated model (the band is what the
  user chose to model); the verdict says so and suggests widening ``fmax``;
* exact **NOT DECIDED**: the agreement cannot be checked; the verdict passes, says so and why.

An eigenvalue within :data:`~selector.analysis.roots.certify.AXIS_RTOL` of the imaginary axis
gives no verdict of the approximated system, so no agreement.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

from ..model import Engine
from .roots import RootSet, Stability, exact_roots, exact_stability
from .roots.certify import on_axis
from .spectrum import analyze_spectrum, approximated_eigenvalues, approximated_stability, \
    describe_roots, verdict_word

__all__ = ["AgreementVerdict", "stability_agreement"]


@dataclass(frozen=True)
class AgreementVerdict:
    """The stability-agreement verdict on one approximated set; truthy when it passes.

    Attributes
    ----------
    ok : bool
        The set keeps the exact verdict (or the agreement could not be checked).
    checked : bool
        The exact verdict is decided, so the agreement was checked.
    exact, approximated : str
        The verdicts (``STABLE``, ``UNSTABLE``, ``NOT DECIDED``); for an UNSTABLE exact model the
        approximated one counts physical eigenvalues only.
    message : str
        One line: how it was checked, or why not.
    """

    ok: bool
    checked: bool
    exact: str
    approximated: str
    message: str

    def __bool__(self) -> bool:
        return self.ok

    def to_dict(self) -> dict:
        """JSON form: ``ok, checked, exact, approximated, message``."""
        return {"ok": self.ok, "checked": self.checked, "exact": self.exact.lower(),
                "approximated": self.approximated.lower(), "message": self.message}


def _count(z: np.ndarray) -> int:
    """Roots counted with their conjugates (``Im > 0`` twice)."""
    z = np.asarray(z, dtype=complex)
    return int(np.sum(np.where(z.imag > 0, 2, 1))) if z.size else 0


def stability_agreement(engine: Engine, fmax: float, *, band: float = 1.0,
                        stability: Stability | None = None,
                        roots: RootSet | None = None) -> Callable[[Mapping], AgreementVerdict]:
    """The criterion as ``accept(selection_map) -> AgreementVerdict`` (module docstring).

    The exact verdict is computed once (or given); the exact roots of the band only when the
    exact model is UNSTABLE (the physical eigenvalues are then told from the parasitic ones).

    Examples
    --------
    >>> from selector.model import Engine
    >>> e = Engine(name="x", variables=("x",), inputs=(), equations=("e",), D=[[1.0]],
    ...            B=[[0.0]], C=[[1.0]], E=np.zeros((1, 0)), links=[("x", "d")],
    ...            delays={"d": 1.0})                                   # s + e^{-s}: stable
    >>> accept = stability_agreement(e, 1.0)
    >>> bool(accept({"d": "P2,2"})), bool(accept({"d": "T0,1"}))
    (True, True)
    >>> u = Engine(name="u", variables=("x",), inputs=(), equations=("e",), D=[[1.0]],
    ...            B=[[-0.5]], C=[[0.2]], E=np.zeros((1, 0)), links=[("x", "d")],
    ...            delays={"d": 1.0})                     # a real root at s = 0.36: unstable
    >>> v = stability_agreement(u, 1.0)({"d": "none"})
    >>> bool(v), v.exact, v.approximated
    (True, 'UNSTABLE', 'UNSTABLE')
    """
    st = stability if stability is not None else exact_stability(engine)
    cache: dict = {"roots": roots}

    if st.stable is None:
        why = "; ".join(st.notes) or "no certificate"
        verdict = AgreementVerdict(True, False, verdict_word(None), verdict_word(None),
                                   f"stability agreement not checked: the exact model's "
                                   f"stability is NOT DECIDED ({why})")
        return lambda selection_map: verdict

    def accept_stable(selection_map: Mapping) -> AgreementVerdict:
        lam = approximated_eigenvalues(engine, selection_map)
        v = approximated_stability(lam)
        if v:
            return AgreementVerdict(True, True, "STABLE", "STABLE",
                                    f"stability agreement met: exact model STABLE ({st.how}); "
                                    f"all {lam.size} eigenvalues of the approximated system "
                                    "have Re s < 0")
        # Re s >= 0 or on the axis (not decided): the rightmost first, one of each pair
        bad = lam[((lam.real >= 0) | on_axis(lam)) & (lam.imag >= 0)]
        bad = bad[np.argsort(-bad.real)]
        return AgreementVerdict(False, True, "STABLE", verdict_word(v),
                                f"stability agreement fails: the exact model is STABLE, the "
                                f"approximated system has {_count(bad)} eigenvalue(s) with "
                                f"Re s >= 0 (parasitic ones included: {describe_roots(bad, 3)})")

    def accept_unstable(selection_map: Mapping) -> AgreementVerdict:
        if cache["roots"] is None:
            cache["roots"] = exact_roots(engine, fmax, band=band)
        rs = cache["roots"]
        if not rs.count_matches:
            return AgreementVerdict(True, False, "UNSTABLE", verdict_word(None),
                                    "stability agreement not checked: the exact root count of "
                                    "the band is not certified")
        rep = analyze_spectrum(engine, selection_map, fmax, band=band, roots=rs, tracking=False)
        ex = rs.roots[rs.in_band & (rs.roots.real >= 0)]
        k_exact = int(np.sum(rs.multiplicities[rs.in_band & (rs.roots.real >= 0)]
                             * np.where(ex.imag > 0, 2, 1)))
        phys = np.array(rep.classes, dtype=object) == "physical"
        rhp = phys & (rep.eigenvalues.real >= 0)
        k_appr = _count(rep.eigenvalues[rhp & rep.in_band])
        k_all = _count(rep.eigenvalues[rhp])
        ok = k_appr == k_exact
        what = (f"{k_exact} exact root(s) with Re s >= 0 in the band and {k_appr} physical "
                f"eigenvalue(s) there ({k_all} at any frequency): the approximated model is "
                f"{rep.approximated_verdict}")
        if ok and k_exact == 0:
            top = rs.band * rs.fmax
            what += (f"; the exact instability lies above the band (0..{top:g} Hz), which the "
                     "approximated model is not asked to reproduce: widen fmax to include it")
        return AgreementVerdict(bool(ok), True, "UNSTABLE", rep.approximated_verdict,
                                ("stability agreement met: " if ok else
                                 "stability agreement fails: ") + f"the exact model is UNSTABLE "
                                f"({st.how}); {what}")

    return accept_stable if st.stable else accept_unstable
