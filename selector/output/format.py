"""How the output layer writes numbers and names: one place for the formats of the text
reports, the design-review document, the batch tables and the lock messages.

Examples
--------
>>> pct(0.0331), pct_cell(float("inf")), pct_short(0.04567), pct_short(float("nan"))
('3.31 %', 'inf', '4.57 %', '-')
>>> num(0.0123456), set_text({"tau22": "P2,2", "tau26": "none"}), set_text({}, empty="-")
('0.01235', 'tau22=P2,2, tau26=none', '-')
>>> added(1), added(7)
('1 added state', '7 added states')
"""

from __future__ import annotations

import math
from typing import Mapping

from ..spec import percent_text

__all__ = ["pct", "pct_cell", "pct_short", "num", "set_text", "added"]


def pct(x: float) -> str:
    """An error as a percentage (:func:`selector.spec.percent_text`, the one writing of a
    percentage: ``inf`` when unbounded, three significant digits below 0.1 % so that a
    tolerance of 1e-9 is not "0.00 %", exponent form beyond 10,000 %)."""
    return percent_text(x)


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


def added(n: int) -> str:
    """A count of added states: ``1 added state``, ``7 added states``."""
    return f"{n} added state{'' if n == 1 else 's'}"
