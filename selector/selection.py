"""The result of a selection (paper §4, automated): chosen approximants, errors, Pareto front.

Small frozen dataclasses; :meth:`Selection.to_dict` / :meth:`Selection.to_json` give the JSON of
issue 4 (plus a few more keys).  Keys of ``selection`` are delay names, or ``delay[variable]``
for per-link choices (``--per-link``).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

from .model import Link


@dataclass(frozen=True)
class ChannelError:
    """Max error of one channel over ``(0, fmax]`` and where it is reached."""

    max: float
    at_hz: float


@dataclass(frozen=True)
class Choice:
    """The approximant chosen for one delay (or one link with ``--per-link``)."""

    delay: str            # label: delay name, or "delay[variable]"
    key: object           # selection-map key: delay name or Link
    approximant: str
    order: int
    links: int
    tau: float

    @property
    def added_states(self) -> int:
        return self.order * self.links


@dataclass(frozen=True)
class ParetoPoint:
    """Fewest added states for an error level: no cheaper combination has a smaller error."""

    added_states: int
    max_error: float
    selection: Mapping[str, str]


@dataclass(frozen=True)
class Comparison:
    """A fixed combination scored like the winner (all-``none``, all-``P1,1`` ...)."""

    label: str
    selection: Mapping[str, str]
    added_states: int
    max_error: float
    gain_error: Mapping[str, ChannelError]
    feasible: bool


@dataclass(frozen=True)
class GasPathRule:
    """The 10 % rule of thumb for one gas path: ``τ + τ' < 0.1/fmax`` (Oppenheim & Rubin)."""

    path: str
    delays: tuple[str, ...]
    total_s: float
    limit_s: float

    @property
    def passes(self) -> bool:
        return self.total_s < self.limit_s


@dataclass(frozen=True)
class Selection:
    """The chosen approximant set of an engine and how it scored.

    Attributes
    ----------
    engine, source : str
        Engine name and file.
    fmax_hz, tolerance, metric, reference, floor :
        The scoring settings (``reference`` is ``"exact"`` or ``"pade:N"``).
    choices : tuple of Choice
        One per delay (per link with ``per_link``); the best found when not ``feasible``.
    feasible : bool
        Every channel's max error <= tolerance.
    max_error : float
        Max over channels of ``gain_error``.
    gain_error : mapping channel -> ChannelError
    added_states, base_states : int
        States added by the approximants, and states of the delay-free model (rank of D).
    pareto : tuple of ParetoPoint
        Fewest states per error level, over the levels searched (all with ``exhaustive``).
    evaluated : int
        Combinations scored; ``elapsed_s`` wall time of the search.
    searched_up_to : int or None
        Every combination with at most this many added states was checked (None: all).
    comparisons : tuple of Comparison
    gas_paths : tuple of GasPathRule
    warnings : tuple of str
    """

    engine: str
    source: str
    fmax_hz: float
    tolerance: float
    metric: str
    reference: str
    floor: float
    per_link: bool
    choices: tuple[Choice, ...]
    feasible: bool
    max_error: float
    gain_error: Mapping[str, ChannelError]
    base_states: int
    pareto: tuple[ParetoPoint, ...] = ()
    evaluated: int = 0
    elapsed_s: float = 0.0
    exhaustive: bool = False
    searched_up_to: int | None = None
    max_order: int = 6
    families: tuple[str, ...] | None = None
    comparisons: tuple[Comparison, ...] = ()
    gas_paths: tuple[GasPathRule, ...] = ()
    warnings: tuple[str, ...] = field(default_factory=tuple)

    @property
    def added_states(self) -> int:
        return sum(c.added_states for c in self.choices)

    @property
    def selection_map(self) -> dict:
        """``{delay name or Link: approximant name}`` for :mod:`selector.frequency` / ``system``."""
        return {c.key: c.approximant for c in self.choices}

    @property
    def names(self) -> dict[str, str]:
        """``{label: approximant name}``."""
        return {c.delay: c.approximant for c in self.choices}

    def to_dict(self) -> dict:
        """The selection as JSON-ready dict (issue 4); unbounded errors are ``None``."""
        return {
            "engine": self.engine,
            "source": self.source,
            "fmax_hz": self.fmax_hz,
            "tolerance": self.tolerance,
            "metric": self.metric,
            "reference": self.reference,
            "floor": self.floor,
            "per_link": self.per_link,
            "max_order": self.max_order,
            "families": list(self.families) if self.families else None,
            "selection": {c.delay: {"approximant": c.approximant, "order": c.order,
                                    "links": c.links, "added_states": c.added_states,
                                    "tau_s": c.tau} for c in self.choices},
            "added_states": self.added_states,
            "base_states": self.base_states,
            "feasible": self.feasible,
            "max_error": json_number(self.max_error),
            "gain_error": _errors_dict(self.gain_error),
            "pareto": [{"added_states": p.added_states, "max_error": json_number(p.max_error),
                        "selection": dict(p.selection)} for p in self.pareto],
            "comparisons": [{"label": c.label, "selection": dict(c.selection),
                             "added_states": c.added_states, "max_error": json_number(c.max_error),
                             "feasible": c.feasible, "gain_error": _errors_dict(c.gain_error)}
                            for c in self.comparisons],
            "gas_paths": [{"path": g.path, "delays": list(g.delays), "total_s": g.total_s,
                           "limit_s": g.limit_s, "passes_10_percent_rule": g.passes}
                          for g in self.gas_paths],
            "exhaustive": self.exhaustive,
            "searched_up_to": self.searched_up_to,
            "evaluated": self.evaluated,
            "elapsed_s": self.elapsed_s,
            "warnings": list(self.warnings),
        }

    def to_json(self, path: str | Path | None = None, extra: Mapping | None = None) -> str:
        """JSON text of :meth:`to_dict`; also written to ``path`` when given.

        Parameters
        ----------
        path : str or Path, optional
            File to write.
        extra : mapping, optional
            More top-level blocks merged in before the one write, e.g.
            ``{"spectrum": SpectrumReport.to_dict()}`` (issue 5).
        """
        text = json.dumps({**self.to_dict(), **(extra or {})}, indent=2)
        if path is not None:
            Path(path).write_text(text + "\n")
        return text


def json_number(x: float):
    """JSON has no inf/nan: an unbounded value (pole on the axis) is written as null."""
    return float(x) if math.isfinite(x) else None


def _errors_dict(errors: Mapping[str, ChannelError]) -> dict:
    return {k: {"max": json_number(v.max), "at_hz": v.at_hz} for k, v in errors.items()}


def key_label(key) -> str:
    """The label of a selection-map key: ``delay`` or ``delay[variable]`` for a :class:`Link`."""
    return f"{key.delay}[{key.variable}]" if isinstance(key, Link) else str(key)
