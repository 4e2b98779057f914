"""Engine variants: the sweep file and the variant recipes of a batch study (issue 7).

One concept, the variants of a study: the sweep file's grammar and the :class:`Variant`
recipes it yields (its whole grammar in one place, with its checks).

The sweep file
--------------
A YAML mapping (paths relative to the sweep file)::

    name: throttle and delay tolerances       # optional, for the report
    engine: ../staged_combustion.yaml         # the base engine (.yaml, or .npz/.mat)
    combine: product                          # product (default) | zip | random
    together: [[pKb, p22b]]                   # product only: these lists advance together
    include_base: true                        # also run the unchanged base engine (default false)
    samples: 20                               # random only: number of variants
    seed: 1                                   # random only: generator seed (default 0)
    settings: {fmax: 50, tolerance: 0.05}     # optional scoring settings; CLI flags win
    parameters:                               # YAML engines only: entries of 'parameters:'
      pKb: {of_nominal: [100, 85, 70]}        #   percent of the engine file's value
      p22b: [nominal, 30.0, 34.0]             #   a list of values; 'nominal': the file's own
      ppob: {start: 36.0, stop: 40.0, num: 3} #   a range, end points included (numpy.linspace)
      Treg: {percent: 20, num: 3}             #   base value +-20 % in num steps
    delays:                                   # named delays (s)
      tau22: {percent: [-10, 0, 10]}          #   explicit % offsets of the base value
      tau26: [0.030, 0.034]

``combine``:

``product``
    Full factorial: every combination of every list (the number of variants is the product of
    the lengths).  Names in one ``together`` group are one axis of the product: their lists
    (of one length) advance together -- a throttle line of several steady-state pressures; the
    variant name shows the group's first member.
``zip``
    The i-th values of all lists form variant i (all lists must have one length).
``random``
    ``samples`` variants, every quantity drawn independently with ``numpy.random.default_rng
    (seed)``: a list -> one of its values, ``{start, stop}`` -> uniform on the interval,
    ``{percent: p}`` -> base x (1 + U(-p, p)/100), ``{percent: [..]}`` -> one of the offsets,
    ``{uniform: [lo, hi]}`` or ``{normal: [mean, std]}`` (random only).

Relative forms (``of_nominal``, ``nominal``, ``percent``) refer to the engine file, so its
edits carry over to the sweep: ``of_nominal: 100``, ``nominal`` and a 0 % offset are the file's
value exactly, so a variant at the nominal value of everything it varies is the engine file
(``Sweep.nominal`` names it).  The full reference: ``docs/sweep-file.md``.

A parameter override replaces the entry of the file's ``parameters:`` block and the model is
re-evaluated, so every later expression using it (other parameters, delays, coefficients)
follows -- ``t22r`` moves both the delay ``tau22r`` and the coefficient ``t22r / kappa22`` of the
gas-generator equation.  A ``delays:`` entry changes only the delay (``Engine.with_delays``),
after the parameters.  Variants are named by what changed (``p22b=30,tau22-10%``), random ones
``sample01`` ...

Every defect is an :class:`~selector.errors.InputError` whose one line names the sweep file, the
key and the value.
"""

from __future__ import annotations

import copy
import functools
import itertools
import math
import os
import unicodedata
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Mapping

import numpy as np
import yaml

from ..errors import InputError, listed, show_value
from ..files import read_text
from ..model import Engine, load_engine, parse_engine
from ..model.yaml_file import load_document, parameter_values
from ..provenance import Provenance
from ..selection.robust import check_related
from ..spec import check_settings

__all__ = ["Variant", "Sweep", "read_sweep", "variants_from_files", "batch_provenance",
           "engine_state",
           "engine_from_state", "MAX_VARIANTS"]

TOP_KEYS = ("name", "engine", "combine", "together", "include_base", "samples", "seed",
            "settings", "parameters", "delays", "map")
COMBINE = ("product", "zip", "random")
#: ``{of_nominal: [100, 85, 70]}``: percent of the engine file's value.
OF_NOMINAL = "of_nominal"
#: ``[nominal, 40.0]``: the engine file's own value in a list.
NOMINAL = "nominal"

#: A sweep larger than this is refused (a typo in a range should not start a week-long run).
MAX_VARIANTS = 100_000


# --- engines that travel to worker processes ---------------------------------------------------
def engine_state(engine: Engine) -> dict:
    """The fields of an :class:`Engine` as plain picklable values (``Engine(**state)`` rebuilds
    it); the Engine itself holds read-only mapping proxies, which do not pickle."""
    return dict(name=engine.name, variables=engine.variables, inputs=engine.inputs,
                equations=engine.equations, D=np.array(engine.D), B=np.array(engine.B),
                C=np.array(engine.C), E=np.array(engine.E),
                links=tuple(tuple(l) for l in engine.links), delays=dict(engine.delays),
                channels=dict(engine.channels), gas_paths=dict(engine.gas_paths),
                defaults=dict(engine.defaults), description=engine.description,
                source=engine.source)


def engine_from_state(state: Mapping) -> Engine:
    return Engine(**state)


@dataclass(frozen=True)
class Variant:
    """The recipe of one engine variant, small and picklable (built where it is evaluated).

    Attributes
    ----------
    name : str
    values : mapping str -> float
        What was varied (parameters and delays), for tables.
    text, file : str
        The base engine file's YAML text and path (when ``parameters`` are overridden).
    state : dict, optional
        Or the base engine itself (:func:`engine_state`): matrix files, engines given directly.
    parameters, delays : mapping str -> float
        Overrides of the ``parameters:`` entries, then of delays (s).
    """

    name: str
    values: Mapping[str, float] = field(default_factory=dict)
    text: str | None = None
    file: str = ""
    state: dict | None = None
    parameters: Mapping[str, float] = field(default_factory=dict)
    delays: Mapping[str, float] = field(default_factory=dict)

    def engine(self) -> Engine:
        """Build the variant's engine (raises the parser's ``ModelError`` for a bad model)."""
        if self.state is not None:
            eng = engine_from_state(self.state)
        elif not self.parameters:
            eng = _base_engine(self.text, self.file)
        else:
            doc = copy.deepcopy(_base_document(self.text))
            doc["parameters"] = {**(doc.get("parameters") or {}),
                                 **{k: float(v) for k, v in self.parameters.items()}}
            eng = parse_engine(yaml.safe_dump(doc, sort_keys=False),
                               file=f"{self.file} [{self.name}]")
            eng = _with_source(eng, self.file)
        if self.delays:
            eng = eng.with_delays(**{k: float(v) for k, v in self.delays.items()})
        return eng


def _with_source(engine: Engine, source: str) -> Engine:
    return replace(engine, source=source)


# Every variant of a sweep carries the same base text: each process parses it once (keyed by the
# text itself, so an edited file is another key).  Engines are immutable; the document is
# copied before a variant changes it.
@functools.lru_cache(maxsize=4)
def _base_document(text: str):
    return yaml.safe_load(text)


@functools.lru_cache(maxsize=4)
def _base_engine(text: str, file: str) -> Engine:
    """The base engine as a variant without parameter overrides builds it (the text's document
    written back and parsed, as with overrides)."""
    eng = parse_engine(yaml.safe_dump(_base_document(text), sort_keys=False), file=file)
    return _with_source(eng, file)


def batch_provenance(variants, sweep: str | None = None) -> Provenance:
    """The inputs of a batch study, digests read now: the sweep file and its engine file, or
    the engine file of every variant (role ``variant:<name>``).

    Examples
    --------
    >>> batch_provenance(variants_from_files(["engines/gas_generator.yaml"])).inputs[0].role
    'variant:gas_generator'
    """
    files = [getattr(v, "file", "") or None for v in variants]     # None: built in memory
    if sweep is not None:
        return Provenance.of(engine=files[0] if files else None, sweep=sweep)
    return Provenance.of(variants={v.name: f for v, f in zip(variants, files) if f})


def variants_from_files(paths) -> list[Variant]:
    """One variant per engine file, named by its path stem (made unique).

    Raises
    ------
    InputError
        The files are not variants of one model
        (:func:`selector.selection.robust.check_related`), checked before any work.
    """
    out, seen, engines = [], {}, []
    for p in paths:
        eng = load_engine(p)
        engines.append(eng)
        stem = Path(p).stem
        seen[stem] = seen.get(stem, 0) + 1
        name = stem if seen[stem] == 1 else f"{stem}#{seen[stem]}"
        out.append(Variant(name=name, state=engine_state(eng), file=str(p)))
    check_related(engines, [str(p) for p in paths])
    return out


# --- the sweep file ----------------------------------------------------------------------------
@dataclass(frozen=True)
class Sweep:
    """A parsed sweep file: its variants, scoring settings and search budget.

    ``nominal`` names the first variant at every varied quantity's nominal value, bit for bit
    (the engine file itself), None when no variant is.
    """

    file: str
    name: str
    engine_file: str
    combine: str
    settings: Mapping[str, object]
    variants: tuple[Variant, ...]
    budget: int | None = None
    nominal: str | None = None
    #: the ``map:`` block's axes as written (``{"x": "NAME:FROM:TO[:N]", "y": ...}``), parsed
    #: by :func:`selector.batch.stability_map.sweep_plane`; empty without one
    map: Mapping[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class _Axis:
    """One varied quantity: grid values (product/zip) or a sampler (random)."""

    kind: str                       # "parameters" | "delays"
    name: str
    values: np.ndarray | None       # grid, or None when only a distribution is given
    labels: tuple[str, ...] | None  # how each grid value appears in variant names
    draw: object                    # callable(rng, n) -> ndarray


def _short(key: str) -> str:
    return key if len(key) <= 60 else key[:57] + "..."


def _fmt(v: float) -> str:
    return f"{v:.4g}"


class _Reader:
    def __init__(self, path: Path):
        self.path = path
        self.file = str(path)

    def error(self, key: str, msg: str, value=None):
        got = "" if value is None else f", got {show_value(value)}"
        raise InputError(f"{self.file}: key '{_short(key)}': {msg}{got}")

    def number(self, key, value, *, positive=False, integer=False, most=None):
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        if ok:
            try:
                ok = math.isfinite(value) and (not integer or float(value).is_integer())
            except OverflowError:                   # an integer beyond float range
                ok = False
            ok = ok and (not positive or value > 0)
        if not ok:
            what = "a positive " if positive else "a "
            self.error(key, what + ("integer" if integer else "finite number"), value)
        if most is not None and value > most:
            self.error(key, f"at most {most:,} (the limit on the number of variants)", value)
        return int(value) if integer else float(value)

    def name(self, key, value) -> str:
        """A parameter or delay name, in the NFKC form the engine file's names are kept in."""
        if not isinstance(value, str):
            self.error(key, "must be a name", value)
        return unicodedata.normalize("NFKC", value)

    def numbers(self, key, value):
        if not isinstance(value, list) or not value:
            self.error(key, "must be a non-empty list of numbers", value)
        if len(value) > MAX_VARIANTS:
            self.error(key, f"more than {MAX_VARIANTS:,} values (the limit on the number of "
                            "variants)", value)
        return np.array([self.number(f"{key}[{i}]", v) for i, v in enumerate(value)])

    def _count(self, key, spec, combine, missing: str):
        """``num`` of a range or +-% grid; None for random draws (their count is the sweep's)."""
        if "num" in spec:
            # checked before numpy allocates it: num: 1000000000 would be 7.45 GiB
            return self.number(f"{key}.num", spec["num"], positive=True, integer=True,
                               most=MAX_VARIANTS)
        if combine != "random":
            self.error(key, missing, spec)
        return None

    def axis(self, kind: str, name: str, spec, base: float | None, combine: str) -> _Axis:
        key = f"{kind}.{name}"
        label = lambda v: f"{name}={_fmt(v)}"
        if isinstance(spec, list):
            # 'nominal' in a list: the engine file's own value (so it cannot drift from it)
            is_nom = [isinstance(v, str) and v.strip().lower() == NOMINAL for v in spec]
            if any(is_nom) and base is None:
                self.error(key, "'nominal' needs a numeric value in the engine file", spec)
            vals = self.numbers(key, [base if n else v for v, n in zip(spec, is_nom)])
            labels = tuple(f"{name}=nominal" if n else label(v) for v, n in zip(vals, is_nom))
            return _Axis(kind, name, vals, labels, lambda rng, n, v=vals: rng.choice(v, n))
        if isinstance(spec, (int, float)) and not isinstance(spec, bool):
            vals = np.array([self.number(key, spec)])
            return _Axis(kind, name, vals, (label(vals[0]),), lambda rng, n, v=vals: np.repeat(v, n))
        if not isinstance(spec, dict) or not spec:
            self.error(key, "must be a list, {of_nominal: [..]}, {start, stop, num}, "
                            "{percent: ...}, {uniform: [lo, hi]} or {normal: [mean, std]}", spec)
        keys = set(spec)
        if keys <= {"start", "stop", "num"} and {"start", "stop"} <= keys:
            a = self.number(f"{key}.start", spec["start"])
            b = self.number(f"{key}.stop", spec["stop"])
            num = self._count(key, spec, combine,
                              "a range needs 'num' (number of values, end points included)")
            vals = None if num is None else np.linspace(a, b, num)
            return _Axis(kind, name, vals, None if vals is None else tuple(map(label, vals)),
                         lambda rng, n: rng.uniform(min(a, b), max(a, b), n))
        if keys <= {"percent", "num"} and "percent" in keys:
            if base is None:
                self.error(key, "a +-% variation needs a numeric base value; the engine file "
                                "gives none", spec)
            p = spec["percent"]
            if isinstance(p, list):
                if "num" in spec:
                    self.error(f"{key}.num", "not allowed with a list of percent offsets",
                               spec["num"])
                offs = self.numbers(f"{key}.percent", p)
                draw = lambda rng, n, o=offs: base * (1 + rng.choice(o, n) / 100)
            else:
                p = self.number(f"{key}.percent", p, positive=True)
                num = self._count(key, spec, combine,
                                  "a +-p % grid needs 'num' (values from -p to +p)")
                offs = None if num is None else (np.linspace(-p, p, num) if num > 1
                                                 else np.zeros(1))
                draw = lambda rng, n, p=p: base * (1 + rng.uniform(-p, p, n) / 100)
            if offs is not None and np.any(offs <= -100):
                self.error(f"{key}.percent", "offsets must be > -100 %", p)
            vals = None if offs is None else base * (1 + offs / 100)
            labels = None if offs is None else tuple(f"{name}{o:+.4g}%" for o in offs)
            return _Axis(kind, name, vals, labels, draw)
        if keys == {OF_NOMINAL}:
            # percent of the engine file's value: 100 is the engine itself, exactly
            if base is None:
                self.error(key, f"'{OF_NOMINAL}' needs a numeric value in the engine file", spec)
            raw = spec[OF_NOMINAL]
            pcts = self.numbers(f"{key}.{OF_NOMINAL}", raw if isinstance(raw, list) else [raw])
            if np.any(pcts <= 0):
                self.error(f"{key}.{OF_NOMINAL}", "percentages of the nominal value must be > 0",
                           raw)
            vals = np.array([base if p == 100 else base * (p / 100) for p in pcts])
            return _Axis(kind, name, vals, tuple(f"{name}={p:.4g}%" for p in pcts),
                         lambda rng, n, v=vals: rng.choice(v, n))
        if keys == {"uniform"} or keys == {"normal"}:
            (dist, arg), = spec.items()
            if combine != "random":
                self.error(key, f"'{dist}' needs 'combine: random'", spec)
            lo_hi = self.numbers(f"{key}.{dist}", arg)
            if len(lo_hi) != 2 or (dist == "normal" and not lo_hi[1] > 0):
                self.error(f"{key}.{dist}", "needs [low, high]" if dist == "uniform"
                           else "needs [mean, std] with std > 0", arg)
            a, b = lo_hi
            draw = ((lambda rng, n: rng.uniform(min(a, b), max(a, b), n)) if dist == "uniform"
                    else (lambda rng, n: rng.normal(a, b, n)))
            return _Axis(kind, name, None, None, draw)
        self.error(key, "unknown form; use a list (numbers or 'nominal'), {of_nominal: [..]}, "
                        "{start, stop, num}, {percent: p, num: n}, {percent: [..]}, "
                        "{uniform: [lo, hi]} or {normal: [mean, std]}", spec)


def _base_parameters(text: str, file: str) -> dict[str, float]:
    """Evaluated ``parameters:`` of a YAML engine (numbers, also for expression entries)."""
    return parameter_values(text, file)


def _groups(r: _Reader, together, axes: list[_Axis], combine: str) -> list[list[int]]:
    """Axis indices grouped by ``together`` (each other axis alone), in file order."""
    if together is None:
        return [[i] for i in range(len(axes))]
    if combine != "product":
        r.error("together", "only with 'combine: product' (zip advances everything together)",
                together)
    if not isinstance(together, list) or not all(isinstance(g, list) and g for g in together):
        r.error("together", "must be a list of lists of names, e.g. [[pKb, p22b]]", together)
    together = [[r.name("together", n) for n in g] for g in together]
    index = {a.name: i for i, a in enumerate(axes)}
    group_of: dict[int, int] = {}
    for k, g in enumerate(together):
        for name in g:
            if name not in index:
                r.error("together",
                        f"'{_short(name)}' is not varied under parameters: or delays:", g)
            if index[name] in group_of:
                r.error("together", f"'{_short(name)}' is in two groups", together)
            group_of[index[name]] = k
        lens = {n: len(axes[index[n]].values) for n in g}
        if len(set(lens.values())) > 1:
            r.error("together", "a group needs lists of one length, got "
                    + listed((f"{_short(n)}: {v}" for n, v in lens.items()), 6), g)
    out: list[list[int]] = []
    seen: dict[int, list[int]] = {}
    for i in range(len(axes)):
        if i in group_of:
            if group_of[i] not in seen:
                seen[group_of[i]] = []
                out.append(seen[group_of[i]])
            seen[group_of[i]].append(i)
        else:
            out.append([i])
    return out


def read_sweep(path: str | Path) -> Sweep:
    """Parse a sweep file (format: module docstring) into its variants.

    Raises
    ------
    InputError
        One line naming the file, the key and the value; a defect of the base engine file is
        the parser's ``ModelError``.
    """
    path = Path(path)
    r = _Reader(path)
    try:
        text = read_text(path)
    except OSError as exc:
        raise InputError(f"{path}: cannot read sweep file: {exc.strerror or exc}") from None
    except ValueError as exc:
        raise InputError(f"{path}: cannot read sweep file: {exc}") from None
    doc = load_document(text, str(path), error=lambda msg: InputError(f"{path}: {msg}"))
    if not isinstance(doc, dict):
        raise InputError(f"{path}: a sweep file must be a YAML mapping (engine:, parameters:, "
                         "delays: ...)")
    for k in doc:
        if k not in TOP_KEYS:
            r.error(show_value(k).strip("'"), f"unknown key (expected one of: "
                                              f"{', '.join(TOP_KEYS)})")
    name = doc.get("name", path.stem)
    if not isinstance(name, str):
        r.error("name", "must be text", name)
    eng_rel = doc.get("engine")
    if not isinstance(eng_rel, str) or not eng_rel.strip() or "\0" in eng_rel:
        r.error("engine", "the base engine file is required (path relative to the sweep file)",
                eng_rel)
    eng_path = Path(os.path.normpath(eng_rel if Path(eng_rel).is_absolute()
                                     else path.parent / eng_rel))
    try:
        found = eng_path.is_file()
    except OSError as exc:                      # a name too long for the file system ...
        r.error("engine", f"cannot use the path ({exc.strerror})", eng_rel)
    if not found:
        where = show_value(eng_rel)              # as written (beside the sweep file), once
        beside = "" if Path(eng_rel).is_absolute() else " (a path relative to the sweep file)"
        r.error("engine", f"{where} is a directory, not an engine file" if eng_path.is_dir()
                else f"{where} is not a regular file" if eng_path.exists()
                else f"no such file {where}{beside}")
    base = load_engine(eng_path)              # ModelError names the engine file itself
    combine = doc.get("combine", "product")
    if combine not in COMBINE:
        r.error("combine", f"must be one of {', '.join(COMBINE)}", combine)
    include_base = doc.get("include_base", False)
    if not isinstance(include_base, bool):
        r.error("include_base", "must be true or false", include_base)
    for k in ("samples", "seed"):
        if k in doc and combine != "random":
            r.error(k, "only with 'combine: random'", doc[k])
    samples = seed = None
    if combine == "random":
        if "samples" not in doc:
            r.error("samples", "'combine: random' needs the number of samples")
        samples = r.number("samples", doc["samples"], positive=True, integer=True,
                           most=MAX_VARIANTS)
        seed = r.number("seed", doc.get("seed", 0), integer=True)
        if seed < 0:
            r.error("seed", "must be >= 0", seed)
    settings = doc.get("settings") or {}
    if not isinstance(settings, dict):
        r.error("settings", "must be a mapping", settings)
    settings = dict(settings)
    budget = settings.pop("budget", None)
    if budget is not None:
        budget = r.number("settings.budget", budget, positive=True, integer=True)
    for k in ("modes", "step"):
        if settings.get(k) is not None:
            r.error(f"settings.{k}", "the further criteria (modes, step) are not applied to a "
                                     "robust set over variants; leave them out of a sweep",
                    settings[k])
    settings = check_settings(settings, file=r.file, block="settings")
    plane = doc.get("map")
    if plane is not None:
        if not isinstance(plane, dict) or set(plane) != {"x", "y"} or not all(
                isinstance(v, str) for v in plane.values()):
            r.error("map", "must be a mapping {x: NAME:FROM:TO[:N], y: NAME:FROM:TO[:N]}", plane)

    is_yaml = eng_path.suffix.lower() not in (".npz", ".mat")
    eng_text = read_text(eng_path) if is_yaml else None      # load_engine read it already
    base_params = _base_parameters(eng_text, str(eng_path)) if is_yaml else {}
    axes: list[_Axis] = []
    base_of: dict[int, float | None] = {}       # axis -> the engine file's own value
    for kind in ("parameters", "delays"):
        block = doc.get(kind) or {}
        if not isinstance(block, dict):
            r.error(kind, "must be a mapping of names to values", block)
        for qname, spec in block.items():
            qname = r.name(f"{kind}.{show_value(qname)}", qname)
            if kind == "parameters":
                if not is_yaml:
                    r.error(f"parameters.{qname}", "a matrix engine file has no parameters; "
                                                   "vary 'delays:' instead")
                if qname not in base_params:
                    r.error(f"parameters.{qname}", f"no such parameter in {eng_path} "
                            f"(parameters: {', '.join(base_params) or 'none'})")
                bval = base_params[qname]
            else:
                if qname not in base.delays:
                    r.error(f"delays.{qname}", f"no such delay in {eng_path} "
                            f"(delays: {', '.join(base.delays) or 'none'})")
                bval = base.delays[qname]
            ax = r.axis(kind, qname, spec, bval, combine)
            base_of[len(axes)] = bval
            if kind == "delays" and ax.values is not None and np.any(ax.values <= 0):
                r.error(f"delays.{qname}", "delays must be > 0 s", spec)
            axes.append(ax)
    if not axes and not include_base:
        r.error("parameters", "nothing to vary: give 'parameters:' or 'delays:' (or "
                              "'include_base: true')")

    # rows of (axis index -> value index / value)
    rows: list[tuple[dict, str]] = []         # (values by axis, name)
    groups = _groups(r, doc.get("together"), axes, combine)
    if axes and combine == "product":
        n = math.prod(len(axes[g[0]].values) for g in groups)
        if n > MAX_VARIANTS:
            r.error("parameters", f"the full factorial has {n} variants, more than "
                                  f"{MAX_VARIANTS}; use 'combine: zip' or 'random'")
        for pick in itertools.product(*(range(len(axes[g[0]].values)) for g in groups)):
            vals = {i: axes[i].values[j] for g, j in zip(groups, pick) for i in g}
            rows.append((dict(sorted(vals.items())),
                         ",".join(axes[g[0]].labels[j] for g, j in zip(groups, pick))))
    elif axes and combine == "zip":
        lens = {a.name: len(a.values) for a in axes}
        if len(set(lens.values())) > 1:
            r.error("combine", "zip needs lists of one length, got "
                    + ", ".join(f"{k}: {v}" for k, v in lens.items()), "zip")
        for j in range(next(iter(lens.values()))):
            rows.append(({i: a.values[j] for i, a in enumerate(axes)},
                         ",".join(a.labels[j] for a in axes)))
    elif axes:
        rng = np.random.default_rng(seed)
        draws = [np.asarray(a.draw(rng, samples), float) for a in axes]
        width = len(str(samples))
        for i, a in enumerate(axes):
            if a.kind == "delays" and np.any(draws[i] <= 0):
                r.error(f"delays.{a.name}", "a random draw is <= 0 s; narrow the distribution",
                        float(draws[i].min()))
        for j in range(samples):
            rows.append(({i: draws[i][j] for i in range(len(axes))}, f"sample{j + 1:0{width}d}"))

    state = None if is_yaml else engine_state(base)
    common = dict(text=eng_text, file=str(eng_path), state=state)
    variants = [Variant(name="base", **common)] if include_base else []
    seen: dict[str, int] = {"base": 1} if include_base else {}
    nominal = "base" if include_base else None
    for vals, vname in rows:
        seen[vname] = seen.get(vname, 0) + 1
        if seen[vname] > 1:
            vname = f"{vname}#{seen[vname]}"
        params = {axes[i].name: float(v) for i, v in vals.items() if axes[i].kind == "parameters"}
        delays = {axes[i].name: float(v) for i, v in vals.items() if axes[i].kind == "delays"}
        values = {axes[i].name: float(v) for i, v in vals.items()}
        # every value the engine file's own (bit for bit): this variant IS the engine
        if nominal is None and all(float(v) == base_of[i] for i, v in vals.items()):
            nominal = vname
        variants.append(Variant(name=vname, values=values, parameters=params, delays=delays,
                                **common))
    return Sweep(file=str(path), name=name, engine_file=str(eng_path), combine=combine,
                 settings=dict(settings), variants=tuple(variants), budget=budget,
                 nominal=nominal, map=dict(plane or {}))
