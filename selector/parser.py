"""Reading and writing engine models: the YAML engine file and the matrix (``.npz``/``.mat``) file.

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

The matrix file
---------------
A ``.npz`` (numpy, no pickles) or ``.mat`` (MATLAB, via :func:`scipy.io.savemat`) file with

==================  =========================  ===============================================
key                 shape / type               meaning
==================  =========================  ===============================================
``D``, ``B``        (N, N) float               coefficients of ``x'`` and ``x``
``C``               (N, L) float               column ``l`` multiplies ``x_j(l)(t - tau_l)``
``E``               (N, K) float               input matrix, ``M(s) X = E U``
``variables``       N strings                  unknowns (state order)
``inputs``          K strings                  inputs
``link_variables``  L strings                  delayed variable of each link
``link_delays``     L strings                  delay name of each link
``delay_names``     M strings                  named delays ...
``taus``            M float                    ... and their values in seconds
``equations``       N strings, optional        equation names (default ``eq1 ... eqN``)
``channel_names``,  strings, optional          channel ``name: output / input``
``channel_outputs``,
``channel_inputs``
``gas_path_names``  strings, optional          gas paths and their delays, comma-separated
``gas_path_delays``
``name``            string, optional           model name (default: file stem)
``description``     string, optional
``selection``       JSON string, optional      the ``selection:`` defaults
==================  =========================  ===============================================

Strings may be given as char matrices or cell arrays in ``.mat`` files.  Models exported from
other tools need only ``D B C E``, the names and the link/delay arrays.
"""

from __future__ import annotations

import ast
import json
import keyword
import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .errors import ModelError
from .model import Channel, Engine, Link

__all__ = ["load_yaml", "parse_engine", "load_matrices", "save_matrices", "check_regular",
           "check_channels"]

RESERVED = frozenset({"t", "der", "pi", "sqrt", "exp", "log", "sin", "cos"})
FUNCTIONS = {"sqrt": math.sqrt, "exp": math.exp, "log": math.log, "sin": math.sin, "cos": math.cos}
TOP_KEYS = ("name", "description", "parameters", "delays", "gas_paths", "variables", "inputs",
            "equations", "channels", "selection")


# --- YAML ------------------------------------------------------------------------------------
class _UniqueKeyLoader(yaml.SafeLoader):
    """Safe loader that refuses duplicate mapping keys (PyYAML silently keeps the last one)."""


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
            raise ModelError(f"duplicate key '{key}' (line {key_node.start_mark.line + 1})",
                             file=getattr(loader, "_selector_file", None))
        seen[key] = True
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def load_yaml(path: str | Path) -> Engine:
    """Read an engine file (see the module docstring for the format).

    Raises
    ------
    ModelError
        One-line message naming the file, the equation (or YAML key) and the term.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ModelError(f"cannot read engine file: {exc}", file=str(path)) from None
    return parse_engine(text, file=str(path))


def parse_engine(text: str, file: str = "<string>") -> Engine:
    """Build an :class:`~selector.model.Engine` from the text of an engine file."""
    loader = None
    try:
        loader = _UniqueKeyLoader(text)
        loader._selector_file = file
        doc = loader.get_single_data()
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise ModelError(f"YAML syntax error{where}: {problem}", file=file) from None
    except RecursionError:
        raise ModelError("YAML nesting too deep", file=file) from None
    finally:
        if loader is not None:
            loader.dispose()
    return _Builder(doc, file).build()


# --- constants and linear forms --------------------------------------------------------------
class _Lin:
    """A linear form ``const + sum coef[key] * key``; key ``('x'|'der'|'u', name)`` or
    ``('link', variable, delay)``.  Insertion order = order of first appearance."""

    __slots__ = ("coef", "const")

    def __init__(self, coef=None, const=0.0):
        self.coef = coef if coef is not None else {}
        self.const = const

    @property
    def is_const(self):
        return not self.coef

    def scaled(self, k):
        return _Lin({key: k * c for key, c in self.coef.items()}, k * self.const)

    def plus(self, other, sign=1.0):
        coef = dict(self.coef)
        for key, c in other.coef.items():
            coef[key] = coef.get(key, 0.0) + sign * c
        return _Lin(coef, self.const + sign * other.const)


class _Builder:
    """Validates the YAML document and turns it into matrices; every error is a ModelError."""

    def __init__(self, doc, file):
        self.doc = doc
        self.file = file
        self.names: dict[str, str] = {}          # name -> kind ('parameter', 'delay', ...)
        self.params: dict[str, float] = {}
        self.delays: dict[str, float] = {}
        self.variables: list[str] = []
        self.inputs: list[str] = []
        self.equation = None                      # current equation name (for messages)
        self.source = ""                          # current expression text

    # ----- helpers -----
    def error(self, msg, *, equation=None, term=None):
        raise ModelError(msg, file=self.file, equation=equation or self.equation, term=term)

    def segment(self, node):
        try:
            seg = ast.get_source_segment(self.source, node)
        except Exception:                          # malformed positions: fall back to ast
            seg = None
        if seg is None:
            try:
                seg = ast.unparse(node)
            except Exception:
                seg = "?"
        return " ".join(seg.split())

    def declare(self, name, kind, where):
        if not isinstance(name, str):
            self.error(f"{kind} name {name!r} is not a string", equation=where)
        if not name.isidentifier() or keyword.iskeyword(name):
            self.error(f"{kind} name '{name}' is not a valid identifier", equation=where)
        if name in RESERVED:
            self.error(f"{kind} name '{name}' is reserved ({', '.join(sorted(RESERVED))})",
                       equation=where)
        if name in self.names:
            self.error(f"duplicate name '{name}' (already a {self.names[name]})", equation=where)
        self.names[name] = kind

    def mapping(self, key, required=False):
        value = self.doc.get(key)
        if value is None:
            if required:
                self.error(f"missing required key '{key}'", equation=key)
            return {}
        if not isinstance(value, dict):
            self.error(f"'{key}' must be a mapping", equation=key)
        return value

    def name_list(self, key, required=False):
        value = self.doc.get(key)
        if value is None:
            if required:
                self.error(f"missing required key '{key}'", equation=key)
            return []
        if isinstance(value, str):
            value = value.replace(",", " ").split()
        if not isinstance(value, list):
            self.error(f"'{key}' must be a list of names", equation=key)
        return value

    def number_or_expr(self, value, what, where, allowed):
        """A parameter/delay value: a number or a constant expression."""
        if isinstance(value, bool) or not isinstance(value, (int, float, str)):
            self.error(f"{what} must be a number or an expression string, not {value!r}",
                       equation=where)
        if isinstance(value, str):
            self.equation = where
            node = self.parse(value, where)
            form = self.linear(node, allowed=allowed)
            if not form.is_const:
                self.error(f"{what} must be constant", equation=where, term=value.strip())
            value = form.const
        try:
            value = float(value)
        except OverflowError:
            value = math.inf
        if not math.isfinite(value):
            self.error(f"{what} is not finite", equation=where, term=str(value))
        return value

    def parse(self, text, where):
        self.source = text = text.strip()
        try:
            return ast.parse(text, mode="eval").body
        except SyntaxError as exc:
            self.error(f"syntax error: {exc.msg}", equation=where, term=text.strip())
        except (ValueError, RecursionError, MemoryError, OverflowError) as exc:
            self.error(f"cannot parse expression: {type(exc).__name__}", equation=where,
                       term=text.strip()[:60])

    # ----- the document -----
    def build(self) -> Engine:
        doc = self.doc
        if not isinstance(doc, dict):
            self.error("an engine file must be a YAML mapping (name:, variables:, equations: ...)")
        for key in doc:
            if key not in TOP_KEYS:
                self.error(f"unknown key '{key}' (expected one of: {', '.join(TOP_KEYS)})",
                           equation=str(key))
        name = doc.get("name")
        if not isinstance(name, str) or not name.strip():
            self.error("missing or empty 'name'", equation="name")
        description = doc.get("description") or ""
        if not isinstance(description, str):
            self.error("'description' must be text", equation="description")

        for pname, value in self.mapping("parameters").items():
            self.declare(pname, "parameter", f"parameters.{pname}")
            # only earlier parameters are visible: the name is bound after evaluation
            self.params[pname] = self.number_or_expr(value, f"parameter '{pname}'",
                                                     f"parameters.{pname}", allowed="constants")
        for dname, value in self.mapping("delays").items():
            self.declare(dname, "delay", f"delays.{dname}")
            tau = self.number_or_expr(value, f"delay '{dname}'", f"delays.{dname}",
                                      allowed="constants+delays")
            if tau <= 0:
                self.error(f"delay '{dname}' = {tau:g} s must be > 0", equation=f"delays.{dname}")
            self.delays[dname] = tau
        for v in self.name_list("variables", required=True):
            self.declare(v, "variable", "variables")
            self.variables.append(v)
        for u in self.name_list("inputs"):
            self.declare(u, "input", "inputs")
            self.inputs.append(u)
        if not self.variables:
            self.error("no variables", equation="variables")

        equations = self.mapping("equations", required=True)
        forms, eq_names = [], []
        for ename, text in equations.items():
            if not isinstance(ename, str) or not ename.strip():
                self.error(f"equation name {ename!r} must be a non-empty string", equation="equations")
            self.equation = ename
            if isinstance(text, bool) or not isinstance(text, str):
                self.error(f"equation must be a string 'lhs = rhs', not {text!r}")
            forms.append(self.equation_form(text))
            eq_names.append(ename)
        self.equation = None
        n = len(self.variables)
        if len(forms) != n:
            self.error(f"non-square system: {len(forms)} equations for {n} variables",
                       equation="equations")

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
                self.error(f"delay '{d}' is used by no equation", equation=f"delays.{d}")
        delays = dict(self.delays)
        channels = self.channels()
        gas_paths = self.gas_paths()
        defaults = self.defaults()
        engine = Engine(name=name.strip(), variables=tuple(self.variables),
                        inputs=tuple(self.inputs), equations=tuple(eq_names), D=D, B=B, C=C, E=E,
                        links=tuple(Link(*l) for l in links), delays=delays, channels=channels,
                        gas_paths=gas_paths, defaults=defaults, description=description.strip(),
                        source=self.file)
        check_channels(engine, file=self.file)
        check_regular(engine, file=self.file)
        return engine

    def channels(self):
        out = {}
        for cname, spec in self.mapping("channels").items():
            where = f"channels.{cname}"
            if not isinstance(spec, dict) or set(spec) != {"output", "input"}:
                self.error("a channel is {output: VARIABLE, input: INPUT}", equation=where)
            o, u = spec["output"], spec["input"]
            if o not in self.variables:
                self.error(f"channel output '{o}' is not a variable", equation=where, term=str(o))
            if u not in self.inputs:
                self.error(f"channel input '{u}' is not an input", equation=where, term=str(u))
            out[str(cname)] = Channel(str(cname), o, u)
        return out

    def gas_paths(self):
        out = {}
        for gname, ds in self.mapping("gas_paths").items():
            where = f"gas_paths.{gname}"
            if isinstance(ds, str):
                ds = ds.replace(",", " ").split()
            if not isinstance(ds, list) or not ds:
                self.error("a gas path is a non-empty list of delay names", equation=where)
            for d in ds:
                if d not in self.delays:
                    self.error(f"unknown delay '{d}'", equation=where, term=str(d))
            out[str(gname)] = tuple(ds)
        return out

    def defaults(self):
        sel = self.mapping("selection")
        for key in ("fmax", "tolerance"):
            if key in sel:
                v = sel[key]
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not (
                        math.isfinite(v) and v > 0):
                    self.error(f"'{key}' must be a positive number, not {v!r}",
                               equation=f"selection.{key}")
        return {str(k): v for k, v in sel.items()}

    # ----- equations -----
    def equation_form(self, text: str) -> _Lin:
        sides = text.split("=")
        if len(sides) != 2 or any(s.endswith(("<", ">", "!")) for s in sides[:1]):
            self.error("an equation is 'lhs = rhs' with exactly one '='", term=text.strip())
        lhs_text, rhs_text = sides
        lhs = self.linear(self.parse(lhs_text, self.equation))
        lhs_source = lhs_text
        rhs_node = self.parse(rhs_text, self.equation)
        rhs = self.linear(rhs_node)
        form = lhs.plus(rhs, -1.0)
        scale = max([1.0] + [abs(c) for c in form.coef.values()])
        if abs(form.const) > 1e-12 * scale:
            # name the offending constant term of either side
            term = self.constant_term(lhs_source) or self.constant_term(rhs_text) or text.strip()
            self.error(f"constant term ({form.const:.6g}): a deviation model has none", term=term)
        form.const = 0.0
        if not any(k[0] != "u" for k in form.coef):
            self.error("equation has no variable term", term=text.strip())
        return form

    def constant_term(self, text):
        node = self.parse(text, self.equation)
        for term in _additive_terms(node):
            if self.linear(term).is_const and self.linear(term).const != 0:
                return self.segment(term)
        return None

    def linear(self, node, allowed="all") -> _Lin:
        """Linear form of an expression node.  ``allowed``: 'constants' (parameters),
        'constants+delays' (delay values), or 'all' (an equation side)."""
        try:
            return self._linear(node, allowed)
        except RecursionError:
            self.error("expression nested too deeply", term=self.source.strip()[:60])

    def _const(self, value, node):
        if not math.isfinite(value):
            self.error("constant is not finite", term=self.segment(node))
        return _Lin(const=value)

    def _linear(self, node, allowed) -> _Lin:
        lin = self._linear
        if isinstance(node, ast.Constant):
            v = node.value
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                self.error(f"unsupported literal {v!r}", term=self.segment(node))
            try:
                return self._const(float(v), node)
            except OverflowError:
                self.error("number too large", term=self.segment(node)[:40])
        if isinstance(node, ast.Name):
            return self.name_form(node, allowed)
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.UAdd, ast.USub)):
            f = lin(node.operand, allowed)
            return f if isinstance(node.op, ast.UAdd) else f.scaled(-1.0)
        if isinstance(node, ast.BinOp):
            a, b = lin(node.left, allowed), lin(node.right, allowed)
            op = node.op
            if isinstance(op, (ast.Add, ast.Sub)):
                return a.plus(b, 1.0 if isinstance(op, ast.Add) else -1.0)
            if isinstance(op, ast.Mult):
                if a.is_const:
                    return b.scaled(a.const)
                if b.is_const:
                    return a.scaled(b.const)
                self.error("nonlinear term: product of two variables", term=self.segment(node))
            if isinstance(op, ast.Div):
                if not b.is_const:
                    self.error("nonlinear term: division by a variable", term=self.segment(node))
                if b.const == 0:
                    self.error("division by zero", term=self.segment(node))
                return a.scaled(1.0 / b.const)
            if isinstance(op, ast.Pow):
                if not (a.is_const and b.is_const):
                    self.error("nonlinear term: power of a variable", term=self.segment(node))
                try:
                    v = math.pow(a.const, b.const)
                except (OverflowError, ValueError, ZeroDivisionError) as exc:
                    self.error(f"invalid power ({exc})", term=self.segment(node))
                return self._const(v, node)
            self.error(f"unsupported operator '{type(op).__name__}'", term=self.segment(node))
        if isinstance(node, ast.Call):
            return self.call_form(node, allowed)
        self.error(f"unsupported syntax ({type(node).__name__})", term=self.segment(node))

    def name_form(self, node: ast.Name, allowed) -> _Lin:
        name = node.id
        if name == "pi":
            return _Lin(const=math.pi)
        if name in self.params:
            return _Lin(const=self.params[name])
        if name in self.delays and allowed == "constants+delays":
            return _Lin(const=self.delays[name])
        if allowed != "all":
            kind = self.names.get(name)
            why = f" (a {kind})" if kind else ""
            self.error(f"unknown name '{name}' in a constant{why}", term=name)
        if name in self.variables:
            return _Lin({("x", name): 1.0})
        if name in self.inputs:
            return _Lin({("u", name): 1.0})
        if name in self.delays:
            self.error(f"delay '{name}' used as a value; write x(t - {name})", term=name)
        if name == "t":
            self.error("time 't' may only appear as x(t - d)", term=name)
        if name in FUNCTIONS or name == "der":
            self.error(f"function '{name}' used without arguments", term=name)
        self.error(f"unknown name '{name}'", term=name)

    def call_form(self, node: ast.Call, allowed) -> _Lin:
        term = self.segment(node)
        if not isinstance(node.func, ast.Name):
            self.error("unsupported call", term=term)
        fname = node.func.id
        if node.keywords or len(node.args) != 1 or isinstance(node.args[0], ast.Starred):
            self.error(f"'{fname}(...)' takes exactly one argument", term=term)
        arg = node.args[0]
        if fname in FUNCTIONS:
            a = self._linear(arg, allowed)
            if not a.is_const:
                self.error(f"nonlinear term: {fname}() of a variable", term=term)
            try:
                v = FUNCTIONS[fname](a.const)
            except (ValueError, OverflowError) as exc:
                self.error(f"{fname}({a.const:g}) is undefined ({exc})", term=term)
            return self._const(v, node)
        if allowed != "all":
            self.error(f"'{fname}(...)' is not allowed in a constant", term=term)
        if fname == "der":
            if not isinstance(arg, ast.Name):
                self.error("der() takes a variable name (delayed derivatives are not supported)",
                           term=term)
            if arg.id in self.inputs:
                self.error(f"input '{arg.id}' is differentiated; inputs enter undelayed and "
                           "underived", term=term)
            if arg.id not in self.variables:
                self.error(f"unknown variable '{arg.id}' in der()", term=term)
            return _Lin({("der", arg.id): 1.0})
        if fname in self.inputs:
            self.error(f"input '{fname}' is delayed; inputs enter undelayed", term=term)
        if fname not in self.variables:
            self.error(f"unknown function or variable '{fname}'", term=term)
        # x(t - d)
        if isinstance(arg, ast.Name) and arg.id == "t":
            return _Lin({("x", fname): 1.0})
        if not (isinstance(arg, ast.BinOp) and isinstance(arg.left, ast.Name)
                and arg.left.id == "t" and isinstance(arg.op, (ast.Sub, ast.Add))):
            self.error(f"a delayed value is {fname}(t - d)", term=term)
        if isinstance(arg.op, ast.Add):
            self.error("time advance x(t + d) is not a delay", term=term)
        d = arg.right
        if isinstance(d, ast.Name) and d.id in self.delays:
            return _Lin({("link", fname, d.id): 1.0})
        value = self._linear(d, "constants").const
        if isinstance(d, ast.Name):                 # a parameter: the delay takes its name
            dname = d.id
        else:
            dname = f"d_{value:.12g}"
        if not (math.isfinite(value) and value > 0):
            self.error(f"delay {value:g} s must be > 0", term=term)
        if dname in self.delays and self.delays[dname] != value:
            self.error(f"anonymous delay name '{dname}' clashes with a named delay", term=term)
        if dname not in self.delays and dname in self.names and self.names[dname] != "parameter":
            self.error(f"delay name '{dname}' clashes with a {self.names[dname]}", term=term)
        self.delays[dname] = value
        return _Lin({("link", fname, dname): 1.0})


def _additive_terms(node):
    """Top-level summands of an expression (signs dropped)."""
    if isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Add, ast.Sub)):
        return _additive_terms(node.left) + _additive_terms(node.right)
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.UAdd, ast.USub)):
        return _additive_terms(node.operand)
    return [node]


# --- checks of the assembled model -----------------------------------------------------------
def check_channels(engine: Engine, file: str | None = None) -> None:
    """Raise ModelError for a channel whose input enters no equation (its gain is 0)."""
    for name, ch in engine.channels.items():
        k = engine.inputs.index(ch.input)
        if not np.any(engine.E[:, k]):
            raise ModelError(f"input '{ch.input}' enters no equation, so the gain is identically "
                             "zero", file=file or engine.source or None,
                             equation=f"channels.{name}", term=ch.input)


# --- regularity --------------------------------------------------------------------------------
def check_regular(engine: Engine, file: str | None = None, rtol: float = 1e-11) -> None:
    """Raise ModelError when ``det(sD + B + C diag(e^{-s tau}) S) == 0`` identically.

    Generic-rank test: the characteristic matrix (rows and columns equilibrated) is evaluated at
    a few pseudo-random complex ``s`` spread over 0.1-1000 rad/s; a regular system is singular
    only at its isolated characteristic roots, so rank deficiency at *all* of them means the
    determinant vanishes identically.  The dependent equations are named from the left null
    vector.
    """
    file = file or engine.source or None
    M0 = np.abs(engine.D) + np.abs(engine.B) + np.abs(engine.C) @ engine.S
    for j in np.flatnonzero(~M0.any(axis=0)):
        raise ModelError(f"variable '{engine.variables[j]}' appears in no equation "
                         "(structurally singular system)", file=file, term=engine.variables[j])
    for i in np.flatnonzero(~M0.any(axis=1)):
        raise ModelError("equation has no variable term (structurally singular system)",
                         file=file, equation=engine.equations[i])
    rng = np.random.default_rng(20170101)
    mags = np.array([0.1, 3.0, 60.0, 1000.0]) * rng.uniform(0.7, 1.4, 4)
    s = mags * np.exp(1j * rng.uniform(0.2, 1.4, 4))
    M = engine.characteristic_matrix(s)
    M = M / np.abs(M).max(axis=2, keepdims=True)
    M = M / np.abs(M).max(axis=1, keepdims=True)
    U, sv, _ = np.linalg.svd(M)
    ratio = sv[:, -1] / sv[:, 0]
    if np.all(ratio < rtol):
        u = np.abs(U[0, :, -1])
        rows = [engine.equations[i] for i in np.flatnonzero(u > 0.05 * u.max())]
        raise ModelError("structurally singular system: det(sD + B + C e^{-s tau}) = 0 for all "
                         f"s; dependent equations: {', '.join(rows)}", file=file)


# --- matrix files ------------------------------------------------------------------------------
_STRING_KEYS = ("variables", "inputs", "equations", "link_variables", "link_delays",
                "delay_names", "channel_names", "channel_outputs", "channel_inputs",
                "gas_path_names", "gas_path_delays")


def save_matrices(engine: Engine, path: str | Path) -> Path:
    """Write ``engine`` as a ``.npz`` or ``.mat`` matrix model (format: module docstring)."""
    path = Path(path)
    chans = list(engine.channels.values())
    data: dict[str, Any] = {
        "D": engine.D, "B": engine.B, "C": engine.C, "E": engine.E,
        "variables": list(engine.variables), "inputs": list(engine.inputs),
        "equations": list(engine.equations),
        "link_variables": [l.variable for l in engine.links],
        "link_delays": [l.delay for l in engine.links],
        "delay_names": list(engine.delays), "taus": np.array(list(engine.delays.values()), float),
        "channel_names": [c.name for c in chans], "channel_outputs": [c.output for c in chans],
        "channel_inputs": [c.input for c in chans],
        "gas_path_names": list(engine.gas_paths),
        "gas_path_delays": [",".join(v) for v in engine.gas_paths.values()],
        "name": engine.name, "description": engine.description,
        "selection": json.dumps(dict(engine.defaults)),
    }
    suffix = path.suffix.lower()
    if suffix == ".npz":
        arrays = {k: (np.array(v, dtype=str) if k in _STRING_KEYS or isinstance(v, str) else v)
                  for k, v in data.items()}
        with open(path, "wb") as fh:               # np.savez would append .npz to other names
            np.savez(fh, **arrays)
    elif suffix == ".mat":
        from scipy.io import savemat
        cells = {}
        for k, v in data.items():
            if k in _STRING_KEYS:
                cell = np.empty((len(v), 1), dtype=object)
                for i, s in enumerate(v):
                    cell[i, 0] = s
                cells[k] = cell
            else:
                cells[k] = v
        savemat(str(path), cells, do_compression=True)
    else:
        raise ModelError(f"unknown matrix file type '{path.suffix}' (use .npz or .mat)",
                         file=str(path))
    return path


def _strings(value) -> list[str]:
    """Strings from a numpy str array, a MATLAB char matrix or a cell array."""
    a = np.asarray(value)
    if a.dtype == object:
        return [s for item in a.ravel() for s in _strings(item)] if a.size else []
    if a.dtype.kind in "US":                      # loadmat gives one string per char-matrix row
        return [(x.decode() if isinstance(x, bytes) else str(x)).strip() for x in a.ravel()]
    if a.size == 0:
        return []
    raise TypeError(f"not strings: {a.dtype}")


def load_matrices(path: str | Path) -> Engine:
    """Read a matrix model (``.npz`` or ``.mat``; format in the module docstring)."""
    path = Path(path)
    file = str(path)
    try:
        if path.suffix.lower() == ".npz":
            with np.load(path, allow_pickle=False) as z:
                raw = {k: z[k] for k in z.files}
        elif path.suffix.lower() == ".mat":
            from scipy.io import loadmat
            raw = {k: v for k, v in loadmat(str(path)).items() if not k.startswith("__")}
        else:
            raise ModelError(f"unknown matrix file type '{path.suffix}'", file=file)
    except ModelError:
        raise
    except Exception as exc:                       # corrupt archive, bad MATLAB header ...
        raise ModelError(f"cannot read matrix file: {type(exc).__name__}: {exc}", file=file) \
            from None

    def strings(key, default=None):
        if key not in raw:
            if default is None:
                raise ModelError(f"missing array '{key}'", file=file, equation=key)
            return default
        try:
            return _strings(raw[key])
        except TypeError as exc:
            raise ModelError(f"'{key}' must hold strings ({exc})", file=file, equation=key) \
                from None

    def matrix(key, shape):
        if key not in raw:
            if 0 in shape:
                return np.zeros(shape)
            raise ModelError(f"missing array '{key}'", file=file, equation=key)
        try:
            a = np.asarray(raw[key], dtype=float)
        except (TypeError, ValueError):
            raise ModelError(f"'{key}' is not a real matrix", file=file, equation=key) from None
        if a.size == 0 and 0 in shape:
            a = np.zeros(shape)
        if a.shape != shape:
            raise ModelError(f"'{key}' has shape {a.shape}, expected {shape}", file=file,
                             equation=key)
        if not np.all(np.isfinite(a)):
            raise ModelError(f"'{key}' has non-finite entries", file=file, equation=key)
        return a

    def text(key, default=""):
        vals = strings(key, [default])
        return " ".join(vals) if vals else default

    variables, inputs = strings("variables"), strings("inputs", [])
    n, k = len(variables), len(inputs)
    lvars, ldelays = strings("link_variables", []), strings("link_delays", [])
    if len(lvars) != len(ldelays):
        raise ModelError("link_variables and link_delays differ in length", file=file)
    dnames = strings("delay_names", [])
    taus = np.atleast_1d(np.asarray(raw.get("taus", np.zeros(0)), dtype=float)).ravel()
    if len(taus) != len(dnames):
        raise ModelError("delay_names and taus differ in length", file=file, equation="taus")
    equations = strings("equations", [f"eq{i + 1}" for i in range(n)])
    all_names = variables + inputs
    for group, names in (("variables/inputs", all_names), ("equations", equations),
                         ("delay_names", dnames)):
        dup = {x for x in names if names.count(x) > 1}
        if dup:
            raise ModelError(f"duplicate name(s) {', '.join(sorted(dup))}", file=file,
                             equation=group)
        if any(not x for x in names):
            raise ModelError("empty name", file=file, equation=group)
    if len(equations) != n:
        raise ModelError(f"{len(equations)} equation names for {n} variables", file=file,
                         equation="equations")
    for d, tau in zip(dnames, taus):
        if not (math.isfinite(tau) and tau > 0):
            raise ModelError(f"delay '{d}' = {tau:g} s must be finite and > 0", file=file,
                             equation="taus", term=d)
    links = list(zip(lvars, ldelays))
    if len(set(links)) != len(links):
        raise ModelError("duplicate delay link", file=file, equation="link_variables")
    for v, d in links:
        if v not in variables:
            raise ModelError(f"link variable '{v}' is not a variable", file=file,
                             equation="link_variables", term=v)
        if d not in dnames:
            raise ModelError(f"link delay '{d}' is not in delay_names", file=file,
                             equation="link_delays", term=d)
    D, B = matrix("D", (n, n)), matrix("B", (n, n))
    C, E = matrix("C", (n, len(links))), matrix("E", (n, k))
    cn, co, ci = (strings(x, []) for x in ("channel_names", "channel_outputs", "channel_inputs"))
    if not len(cn) == len(co) == len(ci):
        raise ModelError("channel_names/outputs/inputs differ in length", file=file,
                         equation="channels")
    channels = {}
    for c, o, u in zip(cn, co, ci):
        if o not in variables:
            raise ModelError(f"channel output '{o}' is not a variable", file=file,
                             equation=f"channels.{c}", term=o)
        if u not in inputs:
            raise ModelError(f"channel input '{u}' is not an input", file=file,
                             equation=f"channels.{c}", term=u)
        channels[c] = Channel(c, o, u)
    gn, gd = strings("gas_path_names", []), strings("gas_path_delays", [])
    if len(gn) != len(gd):
        raise ModelError("gas_path_names and gas_path_delays differ in length", file=file)
    gas_paths = {}
    for g, ds in zip(gn, gd):
        ds = tuple(x for x in ds.replace(",", " ").split())
        for d in ds:
            if d not in dnames:
                raise ModelError(f"unknown delay '{d}'", file=file, equation=f"gas_paths.{g}",
                                 term=d)
        gas_paths[g] = ds
    try:
        defaults = json.loads(text("selection", "{}") or "{}")
    except json.JSONDecodeError as exc:
        raise ModelError(f"'selection' is not JSON: {exc.msg}", file=file,
                         equation="selection") from None
    if not isinstance(defaults, dict):
        raise ModelError("'selection' must be a JSON object", file=file, equation="selection")
    engine = Engine(name=text("name", path.stem) or path.stem, variables=tuple(variables),
                    inputs=tuple(inputs), equations=tuple(equations), D=D, B=B, C=C, E=E,
                    links=tuple(Link(*l) for l in links), delays=dict(zip(dnames, taus)),
                    channels=channels, gas_paths=gas_paths, defaults=defaults,
                    description=text("description", ""), source=file)
    check_channels(engine, file=file)
    check_regular(engine, file=file)
    return engine
