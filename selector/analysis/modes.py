"""The modes criterion: the exact modes that decide stability, matched by the approximated model.

A second acceptance criterion beside the gain tolerance (``ScoringSpec.modes``): every exact root
in the band with ``Im s > 0`` and a decrement ``delta = -Re s / f`` up to ``max_decrement`` must
have a matching eigenvalue within ``df`` (relative, in f) and ``dd`` (absolute, in decrement),
and the stability verdicts must agree.  Built on :mod:`.spectrum` (classified eigenvalues).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

from ..files import json_number
from ..model import Engine
from ..spec import MODES_MAX_DECREMENT
from .roots import RootSet, exact_roots
from .spectrum import MatchTolerance, SpectrumReport, _mode, analyze_spectrum, describe_root, \
    verdict_word


@dataclass(frozen=True)
class ModeCheck:
    """One exact mode under the ``--modes-tol`` criterion.

    ``f_error = (f_a - f_e) / f_e`` (signed, relative), ``decrement_error = delta_a - delta_e``
    (signed, absolute); NaN and ``eigenvalue = None`` when the mode is missed.
    """

    root: complex
    f_hz: float
    decrement: float
    eigenvalue: complex | None
    f_error: float
    decrement_error: float
    ok: bool

    def describe(self, df: float, dd: float) -> str:
        """``"15.57 Hz decrement 1.25 -> 15.79 Hz decrement 1.15 (f +1.43 %, decrement -0.103)"``,
        with the bound a failing error exceeds."""
        head = describe_root(self.root)
        if self.eigenvalue is None:
            return f"{head}: no eigenvalue matches it (missed)"
        parts = [f"f {100 * self.f_error:+.2f} %" + (f" > {100 * df:g} %"
                                                       if abs(self.f_error) > df else ""),
                 f"decrement {self.decrement_error:+.3g}" + (f" > {dd:g}"
                                                      if abs(self.decrement_error) > dd else "")]
        return f"{head} -> {describe_root(self.eigenvalue)} ({', '.join(parts)})"


@dataclass(frozen=True)
class ModesVerdict:
    """The ``--modes-tol DF,DD`` verdict on one approximated spectrum; truthy when it passes.

    Attributes
    ----------
    ok : bool
    df, dd, max_decrement : float
    checked : tuple of ModeCheck
        The exact modes the criterion applies to (in the band, ``Im > 0``,
        ``decrement <= max_decrement``).
    failing : tuple of ModeCheck
    conditions : tuple of str
        Failed global conditions (root count not certified, stability verdicts differ).
    message : str
        One line naming what failed and by how much, or what passed.
    """

    ok: bool
    df: float
    dd: float
    max_decrement: float
    checked: tuple[ModeCheck, ...]
    failing: tuple[ModeCheck, ...]
    conditions: tuple[str, ...]
    message: str

    def __bool__(self) -> bool:
        return self.ok

    def to_dict(self) -> dict:
        """JSON form: ``ok, message, df, dd, max_decrement, checked, failing, conditions``."""
        def row(c: ModeCheck) -> dict:
            return {"f_hz": float(c.f_hz), "decrement": float(c.decrement),
                    "eigenvalue": None if c.eigenvalue is None else _mode(c.eigenvalue),
                    "f_error": json_number(c.f_error),
                    "decrement_error": json_number(c.decrement_error), "ok": c.ok}
        return {"ok": self.ok, "message": self.message, "df": self.df, "dd": self.dd,
                "max_decrement": self.max_decrement, "checked": [row(c) for c in self.checked],
                "failing": [row(c) for c in self.failing], "conditions": list(self.conditions)}


def modes_verdict(report: SpectrumReport, df: float, dd: float,
                  max_decrement: float = MODES_MAX_DECREMENT) -> ModesVerdict:
    """The ``--modes-tol DF,DD`` criterion on the modes that decide stability.

    Every exact root in the band with ``Im > 0`` and decrement ``<= max_decrement`` must have a
    matching eigenvalue (:func:`classify_exact`) with ``|f_a - f_e| <= df f_e`` and
    ``|delta_a - delta_e| <= dd``; the exact and approximated stability verdicts must agree; and
    the exact root count must be certified (an uncertified count could hide a root).  Real roots
    (aperiodic modes) and heavily damped modes are not checked, beyond the stability verdicts.

    Examples
    --------
    >>> from selector.model import Engine
    >>> e = Engine(name="x", variables=("x",), inputs=(), equations=("e",), D=[[1.0]],
    ...            B=[[0.5]], C=[[1.0]], E=np.zeros((1, 0)), links=[("x", "d")], delays={"d": 1.0})
    >>> v = modes_verdict(analyze_spectrum(e, {"d": "P1,1"}, 1.0, tracking=False), 0.01, 0.01)
    >>> bool(v), v.message.split(":")[0]
    (False, 'modes criterion fails')
    """
    ex = report.exact
    dec = ex.decrement
    pick = np.flatnonzero(ex.in_band & (ex.roots.imag > 0) & (dec <= max_decrement))
    checks = []
    for k in pick:
        z = ex.roots[k]
        fe, de = z.imag / (2 * np.pi), float(dec[k])
        i = int(report.nearest[k])
        if i < 0:
            checks.append(ModeCheck(complex(z), fe, de, None, np.nan, np.nan, False))
            continue
        lam = complex(report.eigenvalues[i])
        fa = lam.imag / (2 * np.pi)
        da = -lam.real / fa if fa > 0 else np.inf
        e_f, e_d = (fa - fe) / fe, da - de
        checks.append(ModeCheck(complex(z), fe, de, lam, e_f, e_d,
                                bool(abs(e_f) <= df and abs(e_d) <= dd)))
    failing = tuple(c for c in checks if not c.ok)
    conditions = []
    if not ex.count_matches:
        conditions.append("the exact root count is not certified (a root may be hidden)")
    if report.stable_exact is None or report.stable_approximated is None:
        conditions.append(f"a stability verdict is not decided (exact "
                          f"{verdict_word(report.stable_exact)}, approximated "
                          f"{verdict_word(report.stable_approximated)})")
    elif report.stable_exact != report.stable_approximated:
        conditions.append(f"stability verdicts differ (exact "
                          f"{verdict_word(report.stable_exact)}, approximated "
                          f"{verdict_word(report.stable_approximated)})")
    ok = not failing and not conditions
    what = (f"{len(checks)} exact mode(s) with decrement <= {max_decrement:g} in "
            f"0..{report.band * report.fmax:g} Hz")
    if ok:
        worst = max(checks, key=lambda c: max(abs(c.f_error) / max(df, 1e-300),
                                              abs(c.decrement_error) / max(dd, 1e-300)),
                    default=None)
        msg = (f"modes criterion met: {what} within {100 * df:g} % in f and {dd:g} in decrement"
               + (f" (closest to the bounds: {worst.describe(df, dd)})" if worst else ""))
    else:
        msg = "modes criterion fails: " + "; ".join(
            [c.describe(df, dd) for c in failing] + conditions) + f" ({what} checked)"
    return ModesVerdict(ok, float(df), float(dd), float(max_decrement), tuple(checks), failing,
                        tuple(conditions), msg)


def modes_check(engine: Engine, fmax: float, df: float, dd: float, *,
                max_decrement: float = MODES_MAX_DECREMENT, band: float = 1.0,
                roots: RootSet | None = None,
                tolerance: MatchTolerance = MatchTolerance()) -> Callable[[Mapping], ModesVerdict]:
    """The criterion as ``accept(selection_map) -> ModesVerdict`` for the search (cheap).

    The exact roots are computed once; each call is one eigenvalue problem of the approximated
    system and the exact test, without the tracking procedure.

    Examples
    --------
    >>> from selector.model import Engine
    >>> e = Engine(name="x", variables=("x",), inputs=(), equations=("e",), D=[[1.0]],
    ...            B=[[0.5]], C=[[1.0]], E=np.zeros((1, 0)), links=[("x", "d")], delays={"d": 1.0})
    >>> accept = modes_check(e, 1.0, 0.01, 0.01)
    >>> bool(accept({"d": "P1,1"})), bool(accept({"d": "P6,6"}))
    (False, True)
    """
    rs = roots if roots is not None else exact_roots(engine, fmax, band=band)

    def accept(selection_map: Mapping) -> ModesVerdict:
        rep = analyze_spectrum(engine, selection_map, fmax, band=band, roots=rs,
                               tolerance=tolerance, tracking=False)
        return modes_verdict(rep, df, dd, max_decrement)

    return accept


def modes_match(report: SpectrumReport, df: float, dd: float,
                max_decrement: float = MODES_MAX_DECREMENT) -> bool:
    """``bool(modes_verdict(report, df, dd, max_decrement))``."""
    return bool(modes_verdict(report, df, dd, max_decrement))
