"""The YAML engine file: reading, validation, and the model it describes.

The engine file
---------------
A YAML mapping with the keys (``name``, ``variables`` and ``equations`` required)::

    name: gas-generator
    description: free text
    parameters:                 # named constants: a number, or an expression of earlier ones
      kRTV: 160.0
      dRT: "-1.2 * kRTV / 100"
    delays:                     # named delays in seconds (> 0): number or expression
      tau22: 0.011
    gas_paths:                  # delays of one gas path (for the 10 % rule)
      gas_generator: [tau22]
    variables: [p22, G220, Gm]  # unknowns, in state order
    inputs: [p1o]               # exogenous signals, undelayed
    equations:                  # exactly one per variable, keyed by a name
      gg_pressure: "der(p22) = kRTV * (G220(t - tau22) - Gm)"
      ...
    channels:
      W_D: {output: p22, input: p1o}
    selection: {fmax: 50, tolerance: 0.05}

Equation grammar (parsed with :mod:`ast`, never evaluated): ``lhs = rhs`` or ``expr = 0``, built
from numbers, parameter names, ``pi``, ``+ - * / **``, parentheses and ``sqrt exp log sin cos``
of constants.  Variable factors are ``x`` (value), ``der(x)`` (derivative) and ``x(t - d)``
(delayed value; ``d`` is a delay name, a parameter, or a positive constant).  ``x(t)`` is ``x``.
Every term must be a constant times one variable factor or one input; products of a constant and
a sum are distributed (``k * (a + b(t - tau))`` is fine, ``x * y`` is not).

A delay given by a parameter ``p`` becomes a delay named ``p``; an anonymous numeric delay
``x(t - 0.002)`` gets the name ``d_0.002`` (the value in ``%.12g`` format), so equal numbers are
one delay.  A *link* is one (variable, delay) pair; links are numbered by first appearance in
file order of the equations (left-hand side before right-hand side, left to right).

All terms are moved to the left-hand side, ``D x' + B x + sum_l C[:, l] x_j(l)(t - tau_l) + F u
= 0``, and stored with ``E = -F`` so that ``M(s) X = E U`` (paper eqs. 4-6).  Row ``i`` of every
matrix is the ``i``-th equation in file order.
"""

from __future__ import annotations

import difflib
import keyword
import math
import unicodedata
from pathlib import Path

import numpy as np
import yaml

from ..errors import ModelError, SettingError, control_character, show_value
from ..files import read_text
from ..spec import check_settings
from .checks import check_channels, check_coefficients, check_regular
from .engine import Channel, Engine, Link
from .equations import RESERVED, EquationCompiler

__all__ = ["load_yaml", "parse_engine", "parameter_values", "load_document", "TOP_KEYS",
           "MAX_DOCUMENT_VALUES"]

TOP_KEYS = ("name", "description", "parameters", "delays", "gas_paths", "variables", "inputs",
            "equations", "channels", "selection")


# --- YAML ------------------------------------------------------------------------------------
#: Most values the aliases of a YAML document may add when expanded (the expanded count less
#: the values written in the file: a document without aliases is never refused by it, however
#: large; the 64 MiB input limit bounds those).  An alias bomb (a 500-byte file of nested
#: anchors standing for 3.5e9 strings) is refused before any of it is built or walked.
MAX_DOCUMENT_VALUES = 1_000_000

#: Cap of the memoized expanded sizes (exact below it; an alias bomb's sizes grow
#: exponentially with the nesting).
_SIZE_CAP = 1 << 62


class _UniqueKeyLoader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
    """Safe loader (libyaml's C parser where PyYAML has it: 7x faster on a 3,000-variable
    engine) that refuses duplicate mapping keys (PyYAML silently keeps the last one)."""


class _DuplicateKey(yaml.YAMLError):
    def __init__(self, key, mark):
        self.problem, self.problem_mark = f"duplicate key {show_value(key)}", mark
        super().__init__(self.problem)


def _construct_mapping(loader, node, deep=False):
    loader.flatten_mapping(node)
    seen = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            hash(key)
        except TypeError:
            raise yaml.constructor.ConstructorError(
                None, None, "unhashable mapping key", key_node.start_mark) from None
        if key in seen:
            raise _DuplicateKey(key, key_node.start_mark)
        seen[key] = True
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def _children(node) -> list:
    """The nodes a YAML node holds (a mapping's keys and values alike)."""
    if isinstance(node, yaml.SequenceNode):
        return node.value
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    return []


def _alias_values(root) -> int:
    r"""Number of values the aliases of the node graph add when expanded: the expanded count
    less the distinct nodes (the values written in the file), counted without expanding (each
    node once, memoized; iterative, so deep nesting cannot exhaust the stack).  Raises
    ValueError for a recursive alias (``&a [*a]``).

    Examples
    --------
    >>> import yaml
    >>> _alias_values(yaml.compose("a: &x [1, 2]\nb: *x\n"))
    3
    >>> _alias_values(yaml.compose("a: [1, 2]\nb: [1, 2]\n"))
    0
    """
    limit = _SIZE_CAP
    size: dict[int, int] = {}
    active: set[int] = set()
    stack = [(root, False)]
    while stack:
        node, done = stack.pop()
        key = id(node)
        if done:
            active.discard(key)
            size[key] = min(limit + 1, 1 + sum(size[id(k)] for k in _children(node)))
            continue
        if key in size:
            continue
        if key in active:
            raise ValueError("a recursive alias (an anchor used inside itself)")
        active.add(key)
        stack.append((node, True))
        for k in _children(node):
            if id(k) in active:
                raise ValueError("a recursive alias (an anchor used inside itself)")
            if id(k) not in size:
                stack.append((k, False))
    return max(0, size[id(root)] - len(size))


def load_document(text: str, file: str, error=None):
    """The YAML document of an input file (engine, sweep), safely.

    Safe loader; duplicate keys refused; aliases may add at most
    :data:`MAX_DOCUMENT_VALUES` values when expanded and may not be recursive; any defect (syntax, a
    5,000-digit integer, nesting too deep) is one line.

    Parameters
    ----------
    text, file : str
        The document and its file name (for messages).
    error : callable, optional
        ``error(message) -> Exception`` to raise; default a :class:`ModelError` naming ``file``.

    Examples
    --------
    >>> load_document("a: &x [1, 2]\\nb: *x\\n", "doc.yaml")
    {'a': [1, 2], 'b': [1, 2]}
    """
    fail = error or (lambda msg: ModelError(msg, file=file))
    loader = None
    try:
        loader = _UniqueKeyLoader(text)
        node = loader.get_single_node()
        if node is None:
            return None
        if _alias_values(node) > MAX_DOCUMENT_VALUES:
            raise fail(f"YAML aliases expand to more than {MAX_DOCUMENT_VALUES:,} values "
                       "(nested anchors, an alias bomb?)")
        return loader.construct_document(node)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        kind = "YAML error" if isinstance(exc, _DuplicateKey) else "YAML syntax error"
        raise fail(f"{kind}{where}: {' '.join(str(problem).split())}") from None
    except RecursionError:
        raise fail("YAML nesting too deep") from None
    except (ValueError, TypeError, OverflowError) as exc:
        # PyYAML's int() of a 5,000-digit number, a bad date, a recursive alias ...
        raise fail(f"cannot read the YAML document: {' '.join(str(exc).split())[:200]}") \
            from None
    finally:
        if loader is not None:
            loader.dispose()


def load_yaml(path: str | Path) -> Engine:
    """Read an engine file (see the module docstring for the format).

    Raises
    ------
    ModelError
        One-line message naming the file, the equation or the field (a YAML key) and the term.
    """
    path = Path(path)
    try:
        text = read_text(path)
    except OSError as exc:
        raise ModelError(f"cannot read engine file: {exc.strerror or exc}", file=str(path)) \
            from None
    except ValueError as exc:
        raise ModelError(f"cannot read engine file: {exc}", file=str(path)) from None
    return parse_engine(text, file=str(path))


def _document(text: str, file: str):
    """The YAML document of an engine file (:func:`load_document`); errors are ModelErrors."""
    return load_document(text, file)


def parse_engine(text: str, file: str = "<string>") -> Engine:
    """Build an :class:`~selector.model.Engine` from the text of an engine file.

    Examples
    --------
    >>> eng = parse_engine(open("engines/gas_generator.yaml").read())
    >>> eng.name, eng.variables[:3], eng.n_links
    ('gas-generator', ('G220', 'G222', 'p22'), 3)
    >>> parse_engine("name: x\\nvariables: [a]\\nequations: {e: 'der(a) = b'}\\n")
    Traceback (most recent call last):
    ...
    selector.errors.ModelError: ...'b'...
    """
    return _Builder(_document(text, file), file).build()


def parameter_values(text: str, file: str = "<string>") -> dict[str, float]:
    """The evaluated ``parameters:`` of an engine file (expression entries included), after
    the whole file has been checked."""
    b = _Builder(_document(text, file), file)
    b.build()
    return dict(b.params)


def _key(key) -> str:
    """A YAML key (or name) for a message's location: as written when short text, else
    truncated (:func:`~selector.errors.show_value`)."""
    return key if isinstance(key, str) and len(key) <= 40 else show_value(key)


class _Builder(EquationCompiler):
    """Validates the YAML document and turns it into matrices; every error is a ModelError."""

    def __init__(self, doc, file):
        super().__init__(file)
        self.doc = doc

    def declare(self, name, kind, where) -> str:
        """Declare a name; returns it in NFKC form, the form :mod:`ast` gives the same name in
        an equation (``Ｇ220`` is ``G220`` there)."""
        if not isinstance(name, str):
            self.error(f"{kind} name {show_value(name)} is not a string", field=where)
        name = unicodedata.normalize("NFKC", name)
        if not name.isidentifier() or keyword.iskeyword(name):
            self.error(f"{kind} name {show_value(name)} is not a valid identifier",
                       field=where)
        if name in RESERVED:
            self.error(f"{kind} name '{name}' is reserved ({', '.join(sorted(RESERVED))})",
                       field=where)
        if name in self.names:
            self.error(f"duplicate name {show_value(name)} (already a {self.names[name]})",
                       field=where)
        self.names[name] = kind
        return name

    def label(self, value, what, where) -> str:
        """A name the reports show (the engine's, an equation's, a channel's, a gas path's):
        non-empty text without control characters (a report cannot retitle the terminal nor
        break its lines)."""
        if not isinstance(value, str) or not value.strip():
            self.error(f"{what} must be non-empty text, got {show_value(value)}", field=where)
        bad = control_character(value)
        if bad:
            self.error(f"{what} {show_value(value)} holds a control character ({bad})",
                       field=where)
        return value

    def reference(self, value, what, where) -> str:
        """A name used outside an equation (channel, gas path), in the declared NFKC form."""
        if not isinstance(value, str):
            self.error(f"{what} must be a name, got {show_value(value)}", field=where)
        return unicodedata.normalize("NFKC", value.strip())

    def mapping(self, key, required=False):
        value = self.doc.get(key)
        if value is None:
            if required:
                self.error(f"missing required key '{key}'", field=key)
            return {}
        if not isinstance(value, dict):
            self.error(f"'{key}' must be a mapping", field=key)
        return value

    def name_list(self, key, required=False):
        value = self.doc.get(key)
        if value is None:
            if required:
                self.error(f"missing required key '{key}'", field=key)
            return []
        if isinstance(value, str):
            value = value.replace(",", " ").split()
        if not isinstance(value, list):
            self.error(f"'{key}' must be a list of names", field=key)
        return value

    def number_or_expr(self, value, what, where, allowed):
        """A parameter/delay value: a number or a constant expression."""
        if isinstance(value, bool) or not isinstance(value, (int, float, str)):
            self.error(f"{what} must be a number or an expression string, not "
                       f"{show_value(value)}", field=where)
        if isinstance(value, str):
            self.field, self.equation = where, None
            node = self.parse(value)
            form = self.linear(node, allowed=allowed)
            if not form.is_const:
                self.error(f"{what} must be constant", field=where, term=value.strip())
            value = form.const
            self.field = None
        try:
            value = float(value)
        except OverflowError:
            value = math.inf
        if not math.isfinite(value):
            self.error(f"{what} is not finite", field=where, term=str(value))
        return value
    # ----- the document -----
    def build(self) -> Engine:
        doc = self.doc
        if not isinstance(doc, dict):
            self.error("an engine file must be a YAML mapping (name:, variables:, equations: ...)")
        for key in doc:
            if key not in TOP_KEYS:
                near = difflib.get_close_matches(str(key), TOP_KEYS, n=1)
                self.error(f"unknown key {show_value(key)} ("
                           + (f"did you mean '{near[0]}'? " if near else "")
                           + f"expected one of: {', '.join(TOP_KEYS)})", field=_key(key))
        if doc.get("name") is None:
            self.error("missing or empty 'name'", field="name")
        name = self.label(doc["name"], "the engine's name", "name")
        description = doc.get("description") or ""
        if not isinstance(description, str):
            self.error("'description' must be text", field="description")
        bad = control_character(description, "\n\t\r")     # free text: its lines kept
        if bad:
            self.error(f"the description holds a control character ({bad})",
                       field="description")

        for pname, value in self.mapping("parameters").items():
            pname = self.declare(pname, "parameter", f"parameters.{_key(pname)}")
            # only earlier parameters are visible: the name is bound after evaluation
            self.params[pname] = self.number_or_expr(value, f"parameter '{pname}'",
                                                     f"parameters.{pname}", allowed="constants")
        for dname, value in self.mapping("delays").items():
            dname = self.declare(dname, "delay", f"delays.{_key(dname)}")
            tau = self.number_or_expr(value, f"delay '{dname}'", f"delays.{dname}",
                                      allowed="constants+delays")
            if tau <= 0:
                self.error(f"delay '{dname}' = {tau:g} s must be > 0", field=f"delays.{dname}")
            self.delays[dname] = tau
        for v in self.name_list("variables", required=True):
            self.variables.append(self.declare(v, "variable", "variables"))
        for u in self.name_list("inputs"):
            self.inputs.append(self.declare(u, "input", "inputs"))
        if not self.variables:
            self.error("no variables", field="variables")

        equations = self.mapping("equations", required=True)
        forms, eq_names = [], []
        for ename, text in equations.items():
            self.label(ename, "an equation's name", "equations")
            self.field, self.equation = None, ename
            if isinstance(text, bool) or not isinstance(text, str):
                self.error(f"equation must be a string 'lhs = rhs', not {show_value(text)}")
            forms.append(self.equation_form(text))
            eq_names.append(ename)
        self.equation = None
        n = len(self.variables)
        if len(forms) != n:
            self.error(f"non-square system: {len(forms)} equations for {n} variables",
                       field="equations")

        # matrices; links numbered by first appearance
        links: dict[tuple[str, str], int] = {}
        for form in forms:
            for key in form.coef:
                if key[0] == "link" and (key[1], key[2]) not in links:
                    links[(key[1], key[2])] = len(links)
        vi = {v: i for i, v in enumerate(self.variables)}
        ui = {u: i for i, u in enumerate(self.inputs)}
        D, B = np.zeros((n, n)), np.zeros((n, n))
        C = np.zeros((n, len(links)))
        E = np.zeros((n, len(self.inputs)))
        for i, form in enumerate(forms):
            for key, c in form.coef.items():
                if key[0] == "der":
                    D[i, vi[key[1]]] += c
                elif key[0] == "x":
                    B[i, vi[key[1]]] += c
                elif key[0] == "u":
                    E[i, ui[key[1]]] -= c            # moved to the right-hand side
                else:
                    C[i, links[(key[1], key[2])]] += c

        used = {d for (_, d) in links}
        for d in self.delays:
            if d not in used:
                self.error(f"delay '{d}' is used by no equation", field=f"delays.{d}")
        delays = dict(self.delays)
        channels = self.channels()
        gas_paths = self.gas_paths()
        defaults = self.defaults()
        engine = Engine(name=name.strip(), variables=tuple(self.variables),
                        inputs=tuple(self.inputs), equations=tuple(eq_names), D=D, B=B, C=C, E=E,
                        links=tuple(Link(*l) for l in links), delays=delays, channels=channels,
                        gas_paths=gas_paths, defaults=defaults, description=description.strip(),
                        source=self.file)
        check_coefficients(engine, file=self.file)
        check_channels(engine, file=self.file)
        check_regular(engine, file=self.file)
        return engine

    def channels(self):
        out = {}
        for cname, spec in self.mapping("channels").items():
            where = f"channels.{_key(cname)}"
            self.label(str(cname), "a channel's name", "channels")
            if not isinstance(spec, dict) or set(spec) != {"output", "input"}:
                keys = set(spec) if isinstance(spec, dict) else set()
                extra = sorted(map(str, keys - {"output", "input"}))
                missing = sorted({"output", "input"} - keys) if isinstance(spec, dict) else []
                why = ("unknown key: " if extra else
                       f"no {missing[0]}: " if missing else "")
                self.error(f"{why}a channel is {{output: VARIABLE, input: INPUT}}", field=where,
                           term=extra[0] if extra else None)
            o = self.reference(spec["output"], "a channel output", where)
            u = self.reference(spec["input"], "a channel input", where)
            if o not in self.variables:
                self.error(f"channel output {show_value(o)} is not a variable", field=where,
                           term=_key(o))
            if u not in self.inputs:
                self.error(f"channel input {show_value(u)} is not an input", field=where,
                           term=_key(u))
            out[str(cname)] = Channel(str(cname), o, u)
        return out

    def gas_paths(self):
        out = {}
        for gname, ds in self.mapping("gas_paths").items():
            where = f"gas_paths.{_key(gname)}"
            self.label(str(gname), "a gas path's name", "gas_paths")
            if isinstance(ds, str):
                ds = ds.replace(",", " ").split()
            if not isinstance(ds, list) or not ds:
                self.error("a gas path is a non-empty list of delay names", field=where)
            ds = [self.reference(d, "a gas path's delay", where) for d in ds]
            for d in ds:
                if d not in self.delays:
                    self.error(f"unknown delay {show_value(d)}", field=where,
                               term=_key(d))
            out[str(gname)] = tuple(ds)
        return out

    def defaults(self):
        """The ``selection:`` block: scoring defaults, validated like every other source."""
        try:
            return check_settings(self.mapping("selection"))
        except SettingError as exc:
            self.error(exc.problem, field=f"selection.{exc.field}")
