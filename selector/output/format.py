"""How the output layer writes numbers and names: one place for the formats of the text
reports, the design-review document, the batch tables and the lock messages.

Examples
--------
>>> pct(0.0331), pct_cell(float("inf")), pct_short(0.04567), pct_short(float("nan"))
('3.31 %', 'inf', '4.57 %', '-')
>>> num(0.0123456), set_text({"tau22": "P2,2", "tau26": "none"}), set_text({}, empty="-")
('0.01235', 'tau22=P2,2, tau26=none', '-')
"""

from __future__ import annotations

import math
from typing import Mapping

__all__ = ["pct", "pct_cell", "pct_short", "num", "set_text"]


def pct(x: float) -> str:
    """An error as a percentage (``inf`` when unbounded: a pole on the axis); beyond 10,000 %
    in exponent form, since such a number says only "meaningless here"."""
    if not math.isfinite(x):
        return "inf"
    return f"{100 * x:.2f} %" if abs(x) < 100 else f"{100 * x:.3g} %"


def pct_cell(x: float) -> str:
    """An error in a table column headed ``(%)``: :func:`pct` without the sign."""
    return pct(x).removesuffix(" %")


def pct_short(x: float | None, missing: str = "-") -> str:
    """An error as a percentage to three significant digits (the document's and the batch's
    tables); ``inf`` when unbounded, ``missing`` for NaN or None (nothing scored)."""
    if x is None or math.isnan(x):
        return missing
    return "inf" if not math.isfinite(x) else f"{100 * x:.3g} %"


def num(x: float, digits: int = 4) -> str:
    """A number to ``digits`` significant digits (times, frequencies, parameters)."""
    return f"{x:.{digits}g}"


def set_text(selection: Mapping, empty: str = "") -> str:
    """An approximant set as ``delay=name, ...`` (``empty`` for no delay)."""
    return ", ".join(f"{k}={v}" for k, v in selection.items()) or empty
