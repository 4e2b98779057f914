"""Reading lock files: :func:`read_lock` validates every field of a lock (format 2, or the
previous format 1) and rebuilds every approximant from its recorded coefficients."""

from __future__ import annotations

import json
import math
import re
import unicodedata
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from ..approximants import MAX_ORDER, approximant, rational
from ..errors import InputError, SelectorError, show_value
from ..files import read_text
from ..provenance import InputFile, Provenance
from ..selection.result import FITTED_FAMILIES
from ..spec import RECORD_KEYS, ScoringSpec, spec_from_record

__all__ = ["LOCK_FORMAT", "READ_FORMATS", "Lock", "LockVariant", "read_lock", "MAX_LOCK_BYTES",
           "MAX_LOCK_VARIANTS"]

LOCK_FORMAT = "selector-lock/2"
#: Lock formats :func:`read_lock` reads (the previous one: no provenance, names as selection).
READ_FORMATS = ("selector-lock/1", LOCK_FORMAT)

_FITTED = FITTED_FAMILIES


@dataclass(frozen=True)
class LockVariant:
    """One variant of a robust lock: its engine, settings, and the robust set's errors there."""

    name: str
    engine: str
    source: str
    spec: ScoringSpec
    added_states: int
    max_error: float
    gain_error: Mapping[str, tuple[float, float]]


@dataclass(frozen=True)
class Lock:
    """A locked selection.

    Attributes
    ----------
    engine : str
        The engine's name (of the first variant for a robust lock).
    selection : mapping label -> approximant name
        Labels are ``delay`` or ``delay[variable]``.
    added_states : int
    spec : ScoringSpec
        The settings (of the first variant for a robust lock).
    max_error : float or None
    functions : mapping label -> Approximant
        The approximants of the selection, rebuilt from their recorded coefficients (format
        1: the fitted ones; the closed forms from their names).
    path : str
    gain_error : mapping channel -> (max, at_hz)
        The recorded per-channel maxima (compared by :func:`check_lock`).
    provenance : Provenance or None
        None in a format-1 lock.
    variants : tuple of LockVariant
        A robust lock's variants (empty: the lock of one engine).
    format : str
    """

    engine: str
    selection: Mapping[str, str]
    added_states: int
    spec: ScoringSpec
    max_error: float | None = None
    functions: Mapping = field(default_factory=dict)
    path: str = ""
    gain_error: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    provenance: Provenance | None = None
    variants: tuple[LockVariant, ...] = ()
    format: str = LOCK_FORMAT

    @property
    def robust(self) -> bool:
        return bool(self.variants)


_SINGLE_KEYS = ("format", "kind", "provenance", "engine", "source", "selection", "added_states",
                "max_error", "gain_error", *RECORD_KEYS)
_ROBUST_KEYS = ("format", "kind", "provenance", "selection", "added_states", "max_error",
                "variants")
_VARIANT_KEYS = ("name", "engine", "source", "added_states", "max_error", "gain_error",
                 *RECORD_KEYS)
_ENTRY_KEYS = ("approximant", "family", "order", "links", "added_states", "tau_s", "num", "den")

#: The keys of a format-1 lock file; any other key is an error.
LOCK_KEYS_1 = ("format", "engine", "source", "selection", "added_states", "max_error",
               "gain_error", *RECORD_KEYS, "approximants")
_REQUIRED_1 = ("format", "engine", "selection", "added_states", "max_error", "gain_error",
               "fmax_hz")

#: Largest lock file read (a lock of 100 delays is ~30 kB).
MAX_LOCK_BYTES = 4 * 2 ** 20

#: Most variants in a robust lock.
MAX_LOCK_VARIANTS = 10_000

#: Recorded coefficients of a closed-form approximant must equal its own to this relative
#: difference (they are written by repr, so a lock from this tool matches exactly).
_COEFF_RTOL = 1e-9

_NO_VALUE = object()
_FITTED_NAME = re.compile(r"(Bw?)(\d+),(\d+)@.+")


class _Reader:
    """Validation of a lock file's JSON, every field; errors name the file and the field."""

    def __init__(self, where: str):
        self.where = where

    def fail(self, field: str, problem: str, value=_NO_VALUE):
        got = "" if value is _NO_VALUE else f", got {show_value(value)}"
        raise InputError(f"{self.where}: {field}: {problem}{got}")

    def number(self, field, value, *, low=0.0, high=math.inf) -> float:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        try:
            ok = ok and math.isfinite(value) and low <= value <= high
        except OverflowError:
            ok = False
        if not ok:
            self.fail(field, f"must be a number in [{low:g}, {high:g}]", value)
        return float(value)

    def integer(self, field, value, *, high: int, low: int = 0) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            self.fail(field, f"must be a whole number {low}..{high}", value)
        return value

    def text(self, field, value, *, limit: int = 200) -> str:
        if not isinstance(value, str) or not value.strip() or len(value) > limit:
            self.fail(field, f"must be non-empty text of at most {limit} characters", value)
        return value

    def mapping(self, field, value) -> dict:
        if not isinstance(value, dict):
            self.fail(field, "must be a JSON object", value)
        return value

    def keys(self, field, value: dict, allowed, required=()) -> None:
        for key in value:
            if key not in allowed:
                name = show_value(key).strip("'")
                self.fail(f"{field}.{name}" if field else name,
                          "unknown key (expected: " + ", ".join(allowed) + ")")
        for key in required:
            if key not in value:
                raise InputError(f"{self.where}: {field + ': ' if field else ''}lock file "
                                 f"lacks key '{key}'")

    def label(self, value) -> str:
        return unicodedata.normalize("NFKC", self.text("selection (a delay)", value))

    def coefficients(self, field, value) -> list:
        if not isinstance(value, list) or not 1 <= len(value) <= MAX_ORDER + 1:
            self.fail(field, f"must be a list of 1..{MAX_ORDER + 1} coefficients", value)
        return [self.number(f"{field}[{k}]", v, low=-1e100, high=1e100)
                for k, v in enumerate(value)]

    def fitted(self, field, name, family, num, den):
        """A fitted approximant rebuilt from its coefficients, its name checked against them."""
        if family not in _FITTED:
            self.fail(f"{field}.family", f"must be one of {', '.join(_FITTED)}", family)
        num = self.coefficients(f"{field}.num", num)
        den = self.coefficients(f"{field}.den", den)
        try:
            a = rational(name, num, den, family=family)
        except SelectorError as exc:
            self.fail(field, f"bad coefficients ({exc})")
        m = _FITTED_NAME.fullmatch(name)
        if not (m and m.group(1) == family and int(m.group(3)) == a.order
                and a.m <= int(m.group(2)) <= a.order):
            self.fail(f"{field}.approximant" if "approximants" not in field else f"{field}.name",
                      f"is not a {family}m,n@band name of the order of its coefficients "
                      f"({a.order})", name)
        return a

    # -- format 2 --
    def entry(self, label: str, value):
        """One entry of ``selection``: (name, function, links or None)."""
        field = f"selection.{show_value(label).strip(chr(39))}"
        r = self.mapping(field, value)
        self.keys(field, r, _ENTRY_KEYS, ("approximant",))
        name = self.text(f"{field}.approximant", r["approximant"], limit=100)
        family, num, den = r.get("family"), r.get("num"), r.get("den")
        if family in _FITTED or _FITTED_NAME.fullmatch(name):
            if num is None or den is None:
                self.fail(field, "a fitted approximant needs its coefficients num and den")
            a = self.fitted(field, name, family, num, den)
        else:
            try:
                a = approximant(name)
            except SelectorError:
                self.fail(f"{field}.approximant", "unknown approximant", name)
            if family is not None and family != a.family:
                self.fail(f"{field}.family", f"differs from {name}'s family {a.family}", family)
            for part in ("num", "den"):
                if r.get(part) is None:
                    continue
                c = np.array(self.coefficients(f"{field}.{part}", r[part]))
                own = np.asarray(getattr(a, part), float)
                if c.shape != own.shape or not np.allclose(c, own, rtol=_COEFF_RTOL, atol=0):
                    self.fail(f"{field}.{part}", f"differs from the coefficients of {name}")
        order = r.get("order")
        if order is not None and self.integer(f"{field}.order", order, high=MAX_ORDER) != a.order:
            self.fail(f"{field}.order", f"is not the order of {name} ({a.order})", order)
        links = r.get("links")
        if links is not None:
            links = self.integer(f"{field}.links", links, high=10 ** 6, low=1)
        if r.get("added_states") is not None:
            added = self.integer(f"{field}.added_states", r["added_states"], high=10 ** 7)
            if links is not None and added != a.order * links:
                self.fail(f"{field}.added_states", f"is not order x links "
                          f"({a.order} x {links})", added)
        if r.get("tau_s") is not None:
            self.number(f"{field}.tau_s", r["tau_s"], high=1e12)
        return name, a, links

    def selection2(self, value) -> tuple[dict, dict]:
        sel = self.mapping("selection", value)
        if not sel:
            self.fail("selection", "records no delay")
        names, functions = {}, {}
        for label, entry in sel.items():
            lab = self.label(label)
            names[lab], functions[lab], _ = self.entry(label, entry)
        return names, functions

    def provenance(self, value) -> Provenance:
        r = self.mapping("provenance", value)
        self.keys("provenance", r, ("tool", "version", "created_utc", "inputs"),
                  ("tool", "version", "created_utc", "inputs"))
        self.text("provenance.tool", r["tool"], limit=100)
        version = self.text("provenance.version", r["version"], limit=100)
        created = self.text("provenance.created_utc", r["created_utc"], limit=100)
        if not re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", created):
            self.fail("provenance.created_utc", "must be a UTC time YYYY-MM-DDThh:mm:ssZ", created)
        inputs = r["inputs"]
        if not isinstance(inputs, list) or len(inputs) > MAX_LOCK_VARIANTS:
            self.fail("provenance.inputs", "must be a list of input files", inputs)
        out = []
        for k, i in enumerate(inputs):
            f = f"provenance.inputs[{k}]"
            i = self.mapping(f, i)
            self.keys(f, i, ("role", "path", "sha256"), ("role", "path", "sha256"))
            digest = i["sha256"]
            if digest is not None and not (isinstance(digest, str)
                                           and re.fullmatch(r"[0-9a-f]{64}", digest)):
                self.fail(f"{f}.sha256", "must be 64 hex digits or null", digest)
            out.append(InputFile(self.text(f"{f}.role", i["role"], limit=300),
                                 self.text(f"{f}.path", i["path"], limit=4096), digest))
        return Provenance(version, created, tuple(out), r["tool"])

    # -- format 1 --
    def selection1(self, value) -> dict[str, str]:
        sel = self.mapping("selection", value)
        out = {}
        for label, name in sel.items():
            out[self.label(label)] = self.text(f"selection.{label}", name, limit=100)
        return out

    def functions1(self, value, selection: Mapping[str, str]) -> dict:
        """The fitted approximants (``approximants`` block): one per fitted selection entry."""
        rec = self.mapping("approximants", {} if value is None else value)
        out = {}
        for label, r in rec.items():
            field = f"approximants.{show_value(label).strip(chr(39))}"
            if label not in selection:
                self.fail(field, "is not a delay of the lock's selection")
            r = self.mapping(field, r)
            if set(r) != {"name", "num", "den", "family"}:
                self.fail(field, "expected exactly name, family, num, den", sorted(map(str, r)))
            if r["name"] != selection[label]:
                self.fail(f"{field}.name", f"differs from the selection's "
                          f"{show_value(selection[label])}", r["name"])
            out[label] = self.fitted(field, r["name"], r["family"], r["num"], r["den"])
        for label, name in selection.items():
            if label in out:
                continue
            try:
                out[label] = approximant(name)   # closed forms resolve from their names
            except SelectorError:
                self.fail(f"selection.{label}", "unknown approximant (a fitted one needs its "
                          "coefficients under 'approximants')", name)
        return out

    def gain_error(self, value, fmax: float, where: str = "gain_error"
                   ) -> dict[str, tuple[float, float]]:
        rec = self.mapping(where, value)
        if not rec:
            self.fail(where, "records no channel")
        out = {}
        for ch, r in rec.items():
            field = f"{where}.{show_value(ch).strip(chr(39))}"
            r = self.mapping(field, r)
            if set(r) != {"max", "at_hz"}:
                self.fail(field, "expected exactly max, at_hz", sorted(map(str, r)))
            out[ch] = (self.number(f"{field}.max", r["max"]),
                       self.number(f"{field}.at_hz", r["at_hz"], high=fmax))
        return out

    def errors(self, data, spec, field=""):
        """``added_states``, ``max_error``, ``gain_error`` of a record, checked together."""
        pre = f"{field}." if field else ""
        added = self.integer(f"{pre}added_states", data["added_states"], high=10 ** 7)
        max_error = self.number(f"{pre}max_error", data["max_error"], high=spec.tolerance)
        gain_error = self.gain_error(data["gain_error"], spec.fmax, f"{pre}gain_error")
        recorded = max(e for e, _ in gain_error.values())
        if abs(recorded - max_error) > 1e-12 * max(1.0, max_error):
            self.fail(f"{pre}max_error", f"is not the largest recorded gain error "
                      f"({recorded!r})", max_error)
        return added, max_error, gain_error


def _load_json(path: Path):
    """The JSON document of a lock file; every defect is one line."""
    try:
        text = read_text(path, limit=MAX_LOCK_BYTES)
    except OSError as exc:
        raise InputError(f"{path}: cannot read lock file: {exc.strerror or exc}") from None
    except ValueError as exc:
        raise InputError(f"{path}: cannot read lock file: {exc}") from None
    try:
        return json.loads(text, parse_constant=_no_constant)
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: not a lock file (JSON error line {exc.lineno}: {exc.msg})") \
            from None
    except RecursionError:
        raise InputError(f"{path}: not a lock file (JSON nested too deeply)") from None
    except ValueError as exc:                   # a 5,000-digit integer, NaN/Infinity
        why = "a number of thousands of digits" if "digits" in str(exc) else \
            " ".join(str(exc).split())[:120]
        raise InputError(f"{path}: not a lock file ({why})") from None


def _no_constant(name):
    raise ValueError(f"{name} is not a JSON number")


def read_lock(path: str | Path) -> Lock:
    """Read a lock file (format 2, or the previous format 1), validating every field; a
    malformed one is an :class:`~selector.errors.InputError` naming the file and the field.

    Examples
    --------
    >>> lock = read_lock("results/staged_combustion.lock.json")
    >>> lock.added_states, lock.engine
    (7, 'staged-combustion')
    """
    path = Path(path)
    where = str(path)
    data = _load_json(path)
    fmt = data.get("format") if isinstance(data, dict) else None
    if isinstance(fmt, str) and fmt.startswith("selector-lock/") and fmt not in READ_FORMATS:
        raise InputError(f"{path}: lock format {show_value(fmt)} is not one this version reads "
                         f"({', '.join(READ_FORMATS)}): write the lock again with this version")
    if fmt not in READ_FORMATS:
        raise InputError(f"{path}: not a lock file (expected \"format\": \"{LOCK_FORMAT}\")")
    r = _Reader(where)
    if fmt == "selector-lock/1":
        return _read_format_1(data, r, where)
    kind = data.get("kind")
    if kind not in ("selection", "robust"):
        r.fail("kind", "must be \"selection\" or \"robust\"", kind)
    if kind == "robust":
        return _read_robust(data, r, where)
    r.keys("", data, _SINGLE_KEYS, ("format", "kind", "provenance", "engine", "selection",
                                    "added_states", "max_error", "gain_error", "fmax_hz"))
    spec = spec_from_record({k: data[k] for k in RECORD_KEYS if k in data}, file=where)
    engine = r.text("engine", data["engine"])
    if data.get("source") is not None:
        r.text("source", data["source"], limit=4096)
    selection, functions = r.selection2(data["selection"])
    added, max_error, gain_error = r.errors(data, spec)
    return Lock(engine=engine, selection=selection, added_states=added, spec=spec,
                max_error=max_error, functions=functions, path=where, gain_error=gain_error,
                provenance=r.provenance(data["provenance"]), format=fmt)


def _read_robust(data: dict, r: _Reader, where: str) -> Lock:
    r.keys("", data, _ROBUST_KEYS, _ROBUST_KEYS)
    selection, functions = r.selection2(data["selection"])
    added = r.integer("added_states", data["added_states"], high=10 ** 7)
    max_error = r.number("max_error", data["max_error"], high=1e100)
    rows = data["variants"]
    if not isinstance(rows, list) or not 1 <= len(rows) <= MAX_LOCK_VARIANTS:
        r.fail("variants", f"must be a list of 1..{MAX_LOCK_VARIANTS} variants", rows)
    variants = []
    for k, row in enumerate(rows):
        f = f"variants[{k}]"
        row = r.mapping(f, row)
        r.keys(f, row, _VARIANT_KEYS, ("name", "engine", "added_states", "max_error",
                                       "gain_error", "fmax_hz"))
        spec = spec_from_record({k: row[k] for k in RECORD_KEYS if k in row},
                                file=f"{where}: {f}")
        v_added, v_max, v_gain = r.errors(row, spec, f)
        if row.get("source") is not None:
            r.text(f"{f}.source", row["source"], limit=4096)
        variants.append(LockVariant(r.text(f"{f}.name", row["name"], limit=300),
                                    r.text(f"{f}.engine", row["engine"]), row.get("source") or "",
                                    spec, v_added, v_max, v_gain))
    names = [v.name for v in variants]
    if len(set(names)) != len(names):
        r.fail("variants", "variant names repeat")
    worst = max(v.max_error for v in variants)
    if abs(worst - max_error) > 1e-12 * max(1.0, max_error):
        r.fail("max_error", f"is not the largest variant error ({worst!r})", max_error)
    return Lock(engine=variants[0].engine, selection=selection, added_states=added,
                spec=variants[0].spec, max_error=max_error, functions=functions, path=where,
                gain_error=variants[0].gain_error, provenance=r.provenance(data["provenance"]),
                variants=tuple(variants), format=data["format"])


def _read_format_1(data: dict, r: _Reader, where: str) -> Lock:
    """The previous lock format: ``selection`` maps labels to names; ``approximants`` holds
    the coefficients of fitted ones; no provenance."""
    r.keys("", data, LOCK_KEYS_1, _REQUIRED_1)
    settings = {k: data[k] for k in RECORD_KEYS if k in data}
    spec = spec_from_record(settings, file=where)
    engine = r.text("engine", data["engine"])
    if data.get("source") is not None:
        r.text("source", data["source"], limit=4096)
    selection = r.selection1(data["selection"])
    functions = r.functions1(data.get("approximants"), selection)
    added, max_error, gain_error = r.errors(data, spec)
    return Lock(engine=engine, selection=selection, added_states=added, spec=spec,
                max_error=max_error, functions=functions, path=where, gain_error=gain_error,
                format=data["format"])
