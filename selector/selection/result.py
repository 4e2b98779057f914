"""The result of a selection (paper §4, automated): chosen approximants, errors, Pareto front.

Small frozen dataclasses; :meth:`Selection.to_dict` / :meth:`Selection.to_json` give the
selection JSON, format :data:`SELECTION_FORMAT` (``docs/json.md``, JSON Schema
``docs/selection.schema.json``).  Keys of ``selection`` are delay names, or ``delay[variable]``
for per-link choices; :func:`selection_record` is the one shape of that ``selection`` object
everywhere (``--json``, lock files, the robust block of a batch).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Mapping

from ..approximants import approximant
from ..errors import SelectorError
from ..files import json_number, json_text, write_text
from ..spec import ScoringSpec

if TYPE_CHECKING:
    from ..provenance import Provenance

__all__ = ["SELECTION_FORMAT", "FITTED_FAMILIES", "selection_record", "ChannelError", "Choice",
           "ParetoPoint", "Comparison", "GasPathRule", "Selection", "RobustChoice", "RobustGap",
           "RobustSelection"]

#: Format tag of the selection JSON (``docs/json.md``); bumped when a field changes meaning or
#: goes away (new fields do not bump it).
SELECTION_FORMAT = "selector-selection/1"


@dataclass(frozen=True)
class ChannelError:
    """Max error of one channel over ``(0, fmax]`` and where it is reached."""

    max: float
    at_hz: float


@dataclass(frozen=True)
class Choice:
    """The approximant chosen for one delay (or one link with ``per_link``).

    ``function`` is the approximant object itself (a fitted ``Bm,n``/``Bwm,n`` included), so a
    selection map built from choices needs no lookup by name.
    """

    delay: str            # label: delay name, or "delay[variable]"
    key: object           # selection-map key: delay name or Link
    approximant: str
    order: int
    links: int
    tau: float
    function: object = field(default=None, compare=False, repr=False)

    @property
    def added_states(self) -> int:
        return self.order * self.links


@dataclass(frozen=True)
class ParetoPoint:
    """Fewest added states for an error level: no cheaper combination has a smaller error.

    ``proven``: the point's level (and every cheaper one) was scanned exhaustively; otherwise it
    is the best set an upper-bound search found at that cost (no cheaper one with a smaller
    error is known, none is excluded).
    """

    added_states: int
    max_error: float
    selection: Mapping[str, str]
    proven: bool = True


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


class _Bounded:
    """``proven`` and ``gap`` of a result with ``feasible``, ``added_states``, ``lower_bound``."""

    @property
    def proven(self) -> bool:
        """Feasible and proven to have the fewest added states."""
        return self.feasible and self.lower_bound >= self.added_states

    @property
    def gap(self) -> int | None:
        """Added states over the lower bound (None when infeasible)."""
        return self.added_states - self.lower_bound if self.feasible else None


@dataclass(frozen=True)
class Selection(_Bounded):
    """The chosen approximant set of an engine and how it scored.

    Attributes
    ----------
    engine, source : str
        Engine name and file.
    spec : ScoringSpec
        What it was scored by (``fmax_hz``, ``tolerance``, ``metric``, ``reference``,
        ``floor``, ``per_link``, ``max_order``, ``families`` read through to it).
    choices : tuple of Choice
        One per delay (per link with ``per_link``); the best found when not ``feasible``.
    feasible : bool
        Every channel's max error <= tolerance (and the second criterion, if any, accepts).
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
    algorithm : str
        The search algorithm that ran (``levels``, ``milp``, ``auto``).
    lower_bound : int
        Proven: no feasible set has fewer added states (within the candidate families, up to
        the maximum order, on the refined grid).
    lower_bound_reason : str
        How it was proven (``"levels 0-6 exhausted"``).
    stopped_by : {"none", "time", "budget", "workers"}
        Why the search ended (``workers``: its workers were lost; the levels done stay proven).
    failure : str
        For an infeasible selection: which criterion its best set fails (gain or modes), and
        by how much.
    criteria : mapping
        The further acceptance criteria's verdicts on the set, by name (``modes``, ``step``;
        JSON-ready; empty without criteria).
    proven : bool
        The set is minimal: feasible and ``added_states == lower_bound``.
    gap : int or None
        ``added_states - lower_bound`` of a feasible set.
    """

    engine: str
    source: str
    spec: ScoringSpec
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
    comparisons: tuple[Comparison, ...] = ()
    gas_paths: tuple[GasPathRule, ...] = ()
    warnings: tuple[str, ...] = field(default_factory=tuple)
    algorithm: str = "levels"
    lower_bound: int = 0
    lower_bound_reason: str = ""
    stopped_by: str = "none"
    failure: str = ""
    criteria: Mapping = field(default_factory=dict)

    # the scoring settings, read through to the spec
    fmax_hz = property(lambda self: self.spec.fmax)
    tolerance = property(lambda self: self.spec.tolerance)
    metric = property(lambda self: self.spec.metric)
    reference = property(lambda self: self.spec.reference)
    floor = property(lambda self: self.spec.floor)
    per_link = property(lambda self: self.spec.per_link)
    max_order = property(lambda self: self.spec.max_order)
    families = property(lambda self: self.spec.families.spelling())

    @property
    def added_states(self) -> int:
        return sum(c.added_states for c in self.choices)

    @property
    def selection_map(self) -> dict:
        """``{delay name or Link: approximant}`` for :mod:`selector.analysis` (objects where
        known, else names)."""
        return {c.key: (c.function if c.function is not None else c.approximant)
                for c in self.choices}

    @property
    def names(self) -> dict[str, str]:
        """``{label: approximant name}``."""
        return {c.delay: c.approximant for c in self.choices}

    def to_dict(self, provenance: Provenance | None = None) -> dict:
        """The selection as a JSON-ready dict (``docs/json.md``); unbounded errors are ``None``.

        ``provenance`` (tool version, date, input digests) is included when given;
        :meth:`to_json` always gives it.
        """
        head = {"format": SELECTION_FORMAT}
        tail = {}
        if provenance is not None:
            from .resume import proof_record        # only for a JSON (a fast start, issue 22)
            head["provenance"] = provenance.to_dict()
            sha = next((i.sha256 for i in provenance.inputs if i.role == "engine"), None)
            tail["proof"] = proof_record(self, sha)
        return {
            **head,
            "engine": self.engine,
            "source": self.source,
            **self.spec.to_dict(),
            "selection": selection_record(self.choices),
            "added_states": self.added_states,
            "base_states": self.base_states,
            "feasible": self.feasible,
            "max_error": json_number(self.max_error),
            "gain_error": errors_record(self.gain_error),
            "pareto": [{"added_states": p.added_states, "max_error": json_number(p.max_error),
                        "names": dict(p.selection), "proven": p.proven}
                       for p in self.pareto],
            "comparisons": [{"label": c.label, "names": dict(c.selection),
                             "added_states": c.added_states, "max_error": json_number(c.max_error),
                             "feasible": c.feasible, "gain_error": errors_record(c.gain_error)}
                            for c in self.comparisons],
            "gas_paths": [{"path": g.path, "delays": list(g.delays), "total_s": g.total_s,
                           "limit_s": g.limit_s, "passes_10_percent_rule": g.passes}
                          for g in self.gas_paths],
            "exhaustive": self.exhaustive,
            "searched_up_to": self.searched_up_to,
            "algorithm": self.algorithm,
            "lower_bound": self.lower_bound,
            "lower_bound_reason": self.lower_bound_reason,
            "proven": self.proven,
            "gap": self.gap,
            "stopped_by": self.stopped_by,
            "failure": self.failure or None,
            "criteria": dict(self.criteria) or None,
            "evaluated": self.evaluated,
            "elapsed_s": self.elapsed_s,
            "warnings": list(self.warnings),
            **tail,
        }

    def to_json(self, path: str | Path | None = None, extra: Mapping | None = None,
                provenance: Provenance | None = None) -> str:
        """JSON text of :meth:`to_dict` with its provenance; also written to ``path`` when given.

        Parameters
        ----------
        path : str or Path, optional
            File to write.
        extra : mapping, optional
            More top-level blocks merged in before the one write, e.g.
            ``{"spectrum": SpectrumReport.to_dict()}`` (issue 5).
        provenance : Provenance, optional
            Default: this tool's version, now, and the digest of the engine file ``source``.

        Examples
        --------
        >>> import json
        >>> json.loads(sel.to_json())["format"]
        'selector-selection/1'
        """
        from ..provenance import Provenance       # only for a JSON (a fast start, issue 22)
        prov = provenance if provenance is not None else Provenance.of(engine=self.source or None)
        text = json_text({**self.to_dict(prov), **(extra or {})})
        if path is not None:
            write_text(path, text + "\n")
        return text


#: Families whose functions are fitted, not closed forms: only their coefficients define them.
FITTED_FAMILIES = ("B", "Bw")


def selection_record(choices) -> dict:
    """The ``selection`` object of every JSON the tool writes: label -> the chosen function.

    One entry per :class:`Choice` (or :class:`RobustChoice`)::

        {"approximant": "P2,2", "family": "P", "order": 2, "links": 1, "added_states": 2,
         "tau_s": 0.011, "num": [1.0, -0.5, 0.0833], "den": [1.0, 0.5, 0.0833]}

    ``num``/``den``: ascending coefficients in ``z = s tau`` (``F(z) = num(z)/den(z)``), given
    for every choice whose function is known (always for a fitted ``B``/``Bw``, which its
    name alone does not define); ``tau_s`` is None for a robust choice (the delay may differ
    between the variants).  The batch helper's robust block and the lock file use this too.

    Examples
    --------
    >>> from selector.approximants import approximant
    >>> c = Choice("tau", "tau", "P1,1", 1, 1, 0.002, approximant("P1,1"))
    >>> selection_record([c])["tau"]["num"]
    [1.0, -0.5]
    """
    out = {}
    for c in choices:
        fn = getattr(c, "function", None)
        if fn is None:
            fn = _named(c.approximant)
        tau = getattr(c, "tau", None)
        out[c.delay] = {
            "approximant": c.approximant,
            "family": getattr(fn, "family", None),
            "order": c.order, "links": c.links, "added_states": c.added_states,
            "tau_s": None if tau is None else float(tau),
            "num": None if fn is None else [float(v) for v in fn.num],
            "den": None if fn is None else [float(v) for v in fn.den],
        }
    return out


def _named(name: str):
    """The function of a closed-form (or ``B``) name; None for one only coefficients define."""
    try:
        return approximant(name)
    except SelectorError:
        return None


def errors_record(errors: Mapping[str, ChannelError]) -> dict:
    """``{channel: {"max", "at_hz"}}``: the per-channel errors in JSON and locks."""
    return {k: {"max": json_number(v.max), "at_hz": v.at_hz} for k, v in errors.items()}


# --- the robust selection over engine variants ------------------------------------------
@dataclass(frozen=True)
class RobustChoice:
    """The robust set's approximant for one delay name; ``function`` the object (fitted ones
    included, their coefficients go to the lock)."""

    delay: str
    approximant: str
    order: int
    links: int                # max over variants
    added_states: int
    function: object = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class RobustGap:
    """The robust set on one variant, against the variant's own optimum."""

    name: str
    added_states: int         # of the robust set in this variant
    own_added_states: int
    max_error: float
    own_max_error: float
    feasible: bool
    gain_error: Mapping[str, tuple[float, float]]     # channel -> (max, at_hz)

    @property
    def extra_states(self) -> int:
        return self.added_states - self.own_added_states

    def to_dict(self) -> dict:
        return {"added_states": self.added_states, "own_added_states": self.own_added_states,
                "extra_states": self.extra_states, "max_error": json_number(self.max_error),
                "own_max_error": json_number(self.own_max_error), "feasible": self.feasible,
                "gain_error": {k: {"max": json_number(m), "at_hz": f}
                               for k, (m, f) in self.gain_error.items()}}


@dataclass(frozen=True)
class RobustSelection(_Bounded):
    """The fewest-state combination meeting the tolerance on every variant at once.

    Attributes
    ----------
    choices : tuple of RobustChoice
        One per delay name (``delay[variable]`` with ``per_link``) over all variants.
    added_states : int
        ``sum order x max_v links``; every variant's own count when they share structure.
    feasible : bool
    max_error : float
        Max over variants and channels (the best found when infeasible).
    worst_variant : str
    gaps : tuple of RobustGap
        Per variant: the robust set's states and error against the variant's own optimum.
    evaluated : int
        Combinations scored; levels below ``searched_from`` were skipped on proof.
    searched_up_to : int or None
        Every level up to this cost was searched (scored here, or excluded by the variants'
        own searches): below the answer's cost every combination fails on some variant
        (:attr:`lower_bound` says what is proven); None: every level was decided.
    searched_variants : int or None
        Variants the search scored combinations on, the others only verified (the active-set
        search, :mod:`selector.selection.robust_active`); None: all of them.
    rounds : int
        Searches run (the active-set search: one per growth of its variants).
    lower_bound : int
        No robust combination with fewer added states exists (proven as
        ``lower_bound_reason`` says; on a subset of the variants it holds on all).
    lower_bound_reason : str
    """

    choices: tuple[RobustChoice, ...]
    added_states: int
    feasible: bool
    max_error: float
    worst_variant: str
    gaps: tuple[RobustGap, ...]
    evaluated: int = 0
    searched_from: int = 0
    searched_up_to: int | None = None
    elapsed_s: float = 0.0
    warnings: tuple[str, ...] = ()
    searched_variants: int | None = None
    rounds: int = 1
    lower_bound: int = 0
    lower_bound_reason: str = "nothing proven"

    @property
    def names(self) -> dict[str, str]:
        return {c.delay: c.approximant for c in self.choices}

    @property
    def selection_map(self) -> dict:
        """``{label: approximant}`` (objects where known, else names), for any variant."""
        return {c.delay: (c.function if c.function is not None else c.approximant)
                for c in self.choices}

    def to_dict(self) -> dict:
        return {"selection": selection_record(self.choices),
                "added_states": self.added_states, "feasible": self.feasible,
                "max_error": json_number(self.max_error), "worst_variant": self.worst_variant,
                "evaluated": self.evaluated, "searched_from": self.searched_from,
                "searched_up_to": self.searched_up_to, "lower_bound": self.lower_bound,
                "lower_bound_reason": self.lower_bound_reason, "proven": self.proven,
                "gap": self.gap, "searched_variants":
                self.searched_variants, "rounds": self.rounds, "elapsed_s": self.elapsed_s,
                "warnings": list(self.warnings)}
