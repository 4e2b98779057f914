"""Equations of an engine file to linear forms (paper eq. 4), by :mod:`ast`, never by eval.

An equation ``lhs = rhs`` is compiled term by term into a :class:`LinearForm` over the variable
factors ``x`` (value), ``der(x)`` (derivative), ``x(t - d)`` (delayed value, a *link*) and the
inputs; numbers, parameter names, ``pi``, ``+ - * / **`` and ``sqrt exp log sin cos`` of
constants fold into the coefficients.  The grammar is described in :mod:`selector.model.yaml_file`.
"""

from __future__ import annotations

import ast
import math

from ..errors import ModelError, show_value

__all__ = ["LinearForm", "EquationCompiler", "RESERVED", "FUNCTIONS", "DELAY_GRAMMAR"]

#: What ``d`` in ``x(t - d)`` may be, for the messages.
DELAY_GRAMMAR = ("in x(t - d), d is a delay name (delays:), or a constant expression of numbers "
                 "and parameters (an anonymous delay)")

RESERVED = frozenset({"t", "der", "pi", "sqrt", "exp", "log", "sin", "cos"})
FUNCTIONS = {"sqrt": math.sqrt, "exp": math.exp, "log": math.log, "sin": math.sin, "cos": math.cos}


class LinearForm:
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
        return LinearForm({key: k * c for key, c in self.coef.items()}, k * self.const)

    def plus(self, other, sign=1.0):
        coef = dict(self.coef)
        for key, c in other.coef.items():
            coef[key] = coef.get(key, 0.0) + sign * c
        return LinearForm(coef, self.const + sign * other.const)


class EquationCompiler:
    """Compiles expressions of one engine file against its symbol tables; errors are ModelErrors.

    The tables (``names``, ``params``, ``delays``, ``variables``, ``inputs``) are filled by the
    document reader (:mod:`selector.model.yaml_file`) as it declares them; anonymous delays
    ``x(t - 0.002)`` are added to ``delays`` as they are met.
    """

    def __init__(self, file):
        self.file = file
        self.names: dict[str, str] = {}          # name -> kind ('parameter', 'delay', ...)
        self.params: dict[str, float] = {}
        self.delays: dict[str, float] = {}
        self.variables: list[str] = []
        self.inputs: list[str] = []
        self.equation = None                      # current equation name (for messages)
        self.field = None                         # or current field (a key: delays.tau)
        self.source = ""                          # current expression text

    # ----- helpers -----
    def error(self, msg, *, equation=None, field=None, term=None):
        """A ModelError at ``field`` or ``equation`` (default: the current one)."""
        if field is None and equation is None:
            field, equation = self.field, self.equation
        raise ModelError(msg, file=self.file, equation=equation, field=field, term=term)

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

    def parse(self, text):
        """The expression node of ``text`` (errors at the current equation or field)."""
        self.source = text = text.strip()
        try:
            return ast.parse(text, mode="eval").body
        except SyntaxError as exc:
            self.error(f"syntax error: {exc.msg}", term=text.strip())
        except (ValueError, RecursionError, MemoryError, OverflowError) as exc:
            self.error(f"cannot parse expression: {type(exc).__name__}", term=text.strip()[:60])

    # ----- equations -----
    def equation_form(self, text: str) -> LinearForm:
        sides = text.split("=")
        if len(sides) != 2 or any(s.endswith(("<", ">", "!")) for s in sides[:1]):
            self.error("an equation is 'lhs = rhs' with exactly one '='", term=text.strip())
        lhs_text, rhs_text = sides
        lhs = self.linear(self.parse(lhs_text))
        lhs_source = lhs_text
        rhs_node = self.parse(rhs_text)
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
        node = self.parse(text)
        for term in _additive_terms(node):
            if self.linear(term).is_const and self.linear(term).const != 0:
                return self.segment(term)
        return None

    def linear(self, node, allowed="all") -> LinearForm:
        """Linear form of an expression node.  ``allowed``: 'constants' (parameters),
        'constants+delays' (delay values), or 'all' (an equation side)."""
        try:
            return self._linear(node, allowed)
        except RecursionError:
            self.error("expression nested too deeply", term=self.source.strip()[:60])

    def _const(self, value, node):
        if not math.isfinite(value):
            self.error("constant is not finite", term=self.segment(node))
        return LinearForm(const=value)

    def _linear(self, node, allowed) -> LinearForm:
        lin = self._linear
        if isinstance(node, ast.Constant):
            v = node.value
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                self.error(f"unsupported literal {show_value(v)}", term=self.segment(node)[:60])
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
            return self._finite(self._binop(node, allowed), node)
        if isinstance(node, ast.Call):
            return self.call_form(node, allowed)
        self.error(f"unsupported syntax ({type(node).__name__})", term=self.segment(node))

    def _finite(self, form: LinearForm, node) -> LinearForm:
        """Finite constants can overflow when combined (``1e308 * 10 * x``): every coefficient
        of every sub-expression must stay a finite number."""
        if not (math.isfinite(form.const) and all(map(math.isfinite, form.coef.values()))):
            self.error("overflow: the value is not finite",
                       term=self.segment(node)[:60])
        return form

    def _binop(self, node: ast.BinOp, allowed) -> LinearForm:
        lin = self._linear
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

    def name_form(self, node: ast.Name, allowed) -> LinearForm:
        name = node.id
        if name == "pi":
            return LinearForm(const=math.pi)
        if name in self.params:
            return LinearForm(const=self.params[name])
        if name in self.delays and allowed == "constants+delays":
            return LinearForm(const=self.delays[name])
        if allowed == "delay argument":
            kind = self.names.get(name)
            self.error((f"'{name}' (a {kind}) cannot be part of a delay" if kind else
                        f"unknown name '{name}' in a delay") + f": {DELAY_GRAMMAR}", term=name)
        if allowed != "all":
            kind = self.names.get(name)
            why = f" (a {kind})" if kind else ""
            self.error(f"unknown name '{name}' in a constant{why}", term=name)
        if name in self.variables:
            return LinearForm({("x", name): 1.0})
        if name in self.inputs:
            return LinearForm({("u", name): 1.0})
        if name in self.delays:
            self.error(f"delay '{name}' used as a value; write x(t - {name})", term=name)
        if name == "t":
            self.error("time 't' may only appear as x(t - d)", term=name)
        if name in FUNCTIONS or name == "der":
            self.error(f"function '{name}' used without arguments", term=name)
        self.error(f"unknown name '{name}'", term=name)

    def call_form(self, node: ast.Call, allowed) -> LinearForm:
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
            return LinearForm({("der", arg.id): 1.0})
        if fname in self.inputs:
            self.error(f"input '{fname}' is delayed; inputs enter undelayed", term=term)
        if fname not in self.variables:
            self.error(f"unknown function or variable '{fname}'", term=term)
        # x(t - d)
        if isinstance(arg, ast.Name) and arg.id == "t":
            return LinearForm({("x", fname): 1.0})
        if not (isinstance(arg, ast.BinOp) and isinstance(arg.left, ast.Name)
                and arg.left.id == "t" and isinstance(arg.op, (ast.Sub, ast.Add))):
            self.error(f"a delayed value is {fname}(t - d)", term=term)
        if isinstance(arg.op, ast.Add):
            self.error("time advance x(t + d) is not a delay", term=term)
        d = arg.right
        if isinstance(d, ast.Name) and d.id in self.delays:
            return LinearForm({("link", fname, d.id): 1.0})
        for n in ast.walk(d):                       # 2 * tau: a delay inside an expression
            if isinstance(n, ast.Name) and n.id in self.delays:
                self.error(f"the delay '{self.segment(d)}' uses the delay '{n.id}' in an "
                           f"expression: {DELAY_GRAMMAR} (declare it: delays: {{{n.id}_2: "
                           f"'{self.segment(d)}'}} and write {fname}(t - {n.id}_2))", term=term)
        value = self._linear(d, "delay argument").const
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
        return LinearForm({("link", fname, dname): 1.0})


def _additive_terms(node):
    """Top-level summands of an expression (signs dropped)."""
    if isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Add, ast.Sub)):
        return _additive_terms(node.left) + _additive_terms(node.right)
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.UAdd, ast.USub)):
        return _additive_terms(node.operand)
    return [node]
