"""Engine-file parser: matrices term by term, grammar, and every user-error class (issue 3)."""

from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings, strategies as st

from selector.errors import ModelError, SelectorError
from selector.model import Link, load_engine
from selector.model import parse_engine

DATA = Path(__file__).parent / "data"


def model(**changes):
    """A valid 2-variable model as a dict; ``changes`` replace top-level keys."""
    doc = {
        "name": "toy",
        "parameters": {"T": 0.02, "k": 0.5},
        "delays": {"tau": 0.01},
        "variables": ["x", "y"],
        "inputs": ["u"],
        "equations": {"e1": "T*der(x) + x = k*y(t - tau) + u", "e2": "y = -2*x"},
        "channels": {"W": {"output": "y", "input": "u"}},
    }
    doc.update(changes)
    return {k: v for k, v in doc.items() if v is not None}


def parse(doc, file="toy.yaml"):
    return parse_engine(yaml.safe_dump(doc, sort_keys=False), file=file)


def eqs(**e):
    return {"equations": e}


# --- matrices ------------------------------------------------------------------------------
def test_two_variable_model_term_by_term():
    # tests/data/two_var.yaml:  T x1' + x1 = k (x2(t - tau) + u);  x2 = -a x1 + 0.3 x1(t - 0.004)
    # all terms to the left:  [T 0; 0 0] x' + [1 0; a 1] x + C y + [-k; 0] u = 0,  E = -F
    T, k, a = 0.02, 0.5, 2.0
    eng = load_engine(DATA / "two_var.yaml")
    assert eng.variables == ("x1", "x2") and eng.inputs == ("u",)
    assert eng.equations == ("first", "second")
    assert eng.links == (Link("x2", "tau"), Link("x1", "d_0.004"))
    assert dict(eng.delays) == {"tau": 0.01, "d_0.004": 0.004}
    np.testing.assert_array_equal(eng.D, [[T, 0], [0, 0]])
    np.testing.assert_array_equal(eng.B, [[1, 0], [a, 1]])
    np.testing.assert_array_equal(eng.C, [[-k, 0], [0, -0.3]])
    np.testing.assert_array_equal(eng.E, [[k], [0]])
    assert eng.channels["W"].output == "x2" and eng.channels["W"].input == "u"
    assert eng.defaults["fmax"] == 50 and eng.source.endswith("two_var.yaml")
    assert eng.differential_rows.tolist() == [True, False]


def test_rows_follow_equation_order_not_variable_order():
    eng = parse(model(equations={"e2": "y = -2*x", "e1": "T*der(x) + x = k*y(t - tau) + u"}))
    assert eng.equations == ("e2", "e1")
    np.testing.assert_array_equal(eng.B, [[2, 1], [1, 0]])
    np.testing.assert_array_equal(eng.D, [[0, 0], [0.02, 0]])


def test_distribution_parameters_and_shared_links():
    doc = model(
        parameters={"k": 3.0, "h": "k**2 / 2 - sqrt(4)", "th": 0.003},   # h = 2.5
        delays={"tau": 0.01},
        equations={
            "e1": "der(x) = h * (x(t - tau) - 2*(y(t) - y(t - th))) + cos(0)*u",
            "e2": "-(y - 0.5*x(t - tau)) / (2*pi) = 0",
        })
    eng = parse(doc)
    # one link per (variable, delay), ordered by first appearance; parameter delay named 'th'
    assert eng.links == (Link("x", "tau"), Link("y", "th"))
    assert eng.delays["th"] == 0.003
    np.testing.assert_allclose(eng.D, [[1, 0], [0, 0]])
    # e1 - rhs: der(x) - h x(t-tau) + 2h y - 2h y(t-th) - u;  e2: (-y + 0.5 x(t-tau)) / 2pi
    np.testing.assert_allclose(eng.B, [[0, 5.0], [0, -1 / (2 * np.pi)]])
    np.testing.assert_allclose(eng.C, [[-2.5, -5.0], [0.5 / (2 * np.pi), 0]])
    np.testing.assert_allclose(eng.E, [[1.0], [0.0]])


def test_delay_expression_and_gas_paths():
    doc = model(parameters={"a": 0.004}, delays={"tau": "2*a + 0.002", "tau2": "tau/2"},
                gas_paths={"gg": ["tau", "tau2"]},
                equations={"e1": "der(x) = -x + y(t - tau) + x(t - tau2) + u", "e2": "y = -2*x"})
    eng = parse(doc)
    assert dict(eng.delays) == pytest.approx({"tau": 0.01, "tau2": 0.005})
    assert eng.gas_paths["gg"] == ("tau", "tau2")


# --- error classes ---------------------------------------------------------------------------
def check_error(doc_or_text, *fragments, file="toy.yaml"):
    with pytest.raises(ModelError) as info:
        if isinstance(doc_or_text, str):
            parse_engine(doc_or_text, file=file)
        else:
            parse(doc_or_text, file=file)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(file)
    for frag in fragments:
        assert frag in msg, msg
    return info.value


def test_yaml_syntax_error():
    err = check_error("name: toy\nvariables: [x, y\nequations: {}\n", "YAML syntax error", "line")
    assert err.exit_code == 2


def test_yaml_duplicate_key():
    text = ("name: toy\nvariables: [x]\nequations:\n  e1: 'der(x) = -x'\n  e1: 'x = 0'\n")
    check_error(text, "duplicate key 'e1'")


@pytest.mark.parametrize("eq, term", [
    ("der(x) = -x + z", "'z'"),                       # unknown variable
    ("der(x) = -kk*x", "'kk'"),                       # unknown parameter
    ("der(x) = -x + y(t - tau9)", "tau9"),            # unknown delay name
    ("der(x) = -x + foo(y)", "foo(y)"),               # unknown function
])
def test_unknown_name(eq, term):
    check_error(model(**eqs(e1=eq, e2="y = -2*x")), "unknown", "equation 'e1'", term)


@pytest.mark.parametrize("eq, what", [
    ("der(x) = -x*y", "x*y"), ("der(x) = -x/y", "x/y"), ("der(x) = x**2", "x**2"),
    ("der(x) = -exp(x)", "exp(x)"), ("der(x) = -der(x)*x", "der(x)*x"),
])
def test_nonlinear_term(eq, what):
    check_error(model(**eqs(e1=eq, e2="y = -2*x")), "nonlinear", f"{what}':")


@pytest.mark.parametrize("eq, term", [
    ("der(x) = -x + 1", "'1'"), ("der(x) + k = -x", "'k'"), ("y = -2*x + pi", "'pi'"),
])
def test_constant_term(eq, term):
    e = {"e1": "der(x) = -x", "e2": "y = -2*x"}
    e["e2" if eq.startswith("y") else "e1"] = eq
    check_error(model(equations=e), "constant term", term)


def test_non_square_system():
    check_error(model(equations={"e1": "der(x) = -x + y + u"}), "non-square", "1 equations for 2")
    check_error(model(variables=["x", "y", "z"]), "non-square")


@pytest.mark.parametrize("changes, frag", [
    ({"variables": ["x", "x"]}, "duplicate name 'x'"),
    ({"inputs": ["x"]}, "duplicate name 'x' (already a variable)"),
    ({"parameters": {"u": 1.0}, "inputs": ["u"]}, "duplicate name 'u'"),
    ({"delays": {"k": 0.01}}, "duplicate name 'k' (already a parameter)"),
    ({"variables": ["x", "t"]}, "reserved"),
    ({"variables": ["x", "lambda"]}, "not a valid identifier"),
])
def test_duplicate_or_bad_names(changes, frag):
    check_error(model(**changes), frag)


@pytest.mark.parametrize("delays, eq, frag", [
    ({"tau": 0}, None, "must be > 0"),
    ({"tau": -0.01}, None, "must be > 0"),
    ({"tau": ".inf"}, None, "not finite"),
    ({"tau": "1e308*10"}, None, "not finite"),
    ({"tau": 0.01}, "der(x) = -x + y(t - 0)", "must be > 0"),
    ({"tau": 0.01}, "der(x) = -x + y(t - -0.002)", "must be > 0"),
    ({"tau": 0.01}, "der(x) = -x + y(t + tau)", "advance"),
])
def test_bad_delay(delays, eq, frag):
    if delays["tau"] == ".inf":
        text = yaml.safe_dump(model(delays={"tau": 1.0}), sort_keys=False).replace(
            "tau: 1.0", "tau: .inf")
        check_error(text, "delay 'tau'", frag)
        return
    doc = model(delays=delays)
    if eq:
        doc["equations"] = {"e1": eq + " + 0*y(t - tau)", "e2": "y = -2*x"}
    check_error(doc, frag)


@pytest.mark.parametrize("eq, frag", [
    ("der(x) = -x + u(t - tau) + y(t - tau)", "input 'u' is delayed"),
    ("der(x) = -x + der(u) + y(t - tau)", "input 'u' is differentiated"),
])
def test_input_delayed_or_differentiated(eq, frag):
    check_error(model(**eqs(e1=eq, e2="y = -2*x")), frag, "equation 'e1'")


@pytest.mark.parametrize("channel, frag", [
    ({"output": "p9", "input": "u"}, "channel output 'p9' is not a variable"),
    ({"output": "y", "input": "y"}, "channel input 'y' is not an input"),
    ({"output": "y"}, "no input: a channel is"),
    ({"output": "y", "input": "u", "gain": 2}, "term 'gain': unknown key: a channel is"),
    ("y", "a channel is {output: VARIABLE, input: INPUT}"),
    ({}, "no input: a channel is"),
    ({"output": "y", "input": "w"}, "input 'w' enters no equation"),
])
def test_channel_naming_missing_variable(channel, frag):
    check_error(model(channels={"W": channel}, inputs=["u", "w"]), frag, "channels.W")


@pytest.mark.parametrize("equations, frag", [
    # proportional equations: det M(s) = 0 for every s
    ({"e1": "der(x) + x = y(t - tau) + u", "e2": "2*der(x) + 2*x - 2*y(t - tau) = 0"},
     "dependent equations: e1, e2"),
    # y appears nowhere
    ({"e1": "der(x) = -x + u + x(t - tau)", "e2": "x = 0"}, "variable 'y' appears in no equation"),
    # every term cancels
    ({"e1": "der(x) = -x + y + u + x(t - tau)", "e2": "y - y + 0*x = 0"}, "no variable term"),
])
def test_structurally_singular(equations, frag):
    check_error(model(delays={"tau": 0.01}, equations=equations), frag)


def test_other_defects():
    check_error(model(delays={"tau": 0.01, "unused": 0.02}), "delay 'unused' is used by no")
    check_error(model(**eqs(e1="der(x) == -x + y(t - tau) + u", e2="y = -2*x")), "one '='")
    check_error(model(**eqs(e1="der(x) = -x + y(t - tau) + u + 'a'", e2="y = -2*x")),
                "unsupported literal")
    check_error(model(**eqs(e1="der(x) = -x + y(t - tau) + u", e2=3)), "must be a string")
    check_error(model(**eqs(e1="der(x) = -x + y(t - tau) + u + log(-1)*x", e2="y = -2*x")),
                "undefined")
    check_error(model(**eqs(e1="der(x) = -x + y(t - tau) + u/0", e2="y = -2*x")),
                "division by zero")
    check_error(model(name=None), "missing or empty 'name'")
    check_error(model(equation={"a": "x = 0"}), "unknown key 'equation'")
    check_error("- just\n- a list\n", "must be a YAML mapping")
    check_error(model(selection={"fmax": -5}), "selection.fmax': must be a positive number")
    check_error(model(parameters={"T": "k", "k": 1.0}), "unknown name 'k'")
    check_error(model(parameters={"T": "9" * 5000}), "parameters.T")        # int digit limit
    check_error(model(parameters={"T": "(" * 400 + "1" + ")" * 400}), "parameters.T")


@pytest.mark.parametrize("changes, where, char", [
    ({"name": "lag\x1b]0;HACKED\x07\nsecond"}, "field 'name'", "(\\x1b)"),
    ({"description": "clears \x1b[2J the screen"}, "field 'description'", "(\\x1b)"),
    ({"equations": {"e1": "T*der(x) + x = k*y(t - tau) + u", "e\x072": "y = -2*x"}},
     "field 'equations'", "(\\x07)"),
    ({"channels": {"W\x1b]0;T\x07": {"output": "y", "input": "u"}}}, "field 'channels'",
     "(\\x1b)"),
    ({"gas_paths": {"du\u2028ct": ["tau"]}}, "field 'gas_paths'", "(\\u2028)"),
])
def test_names_a_report_shows_hold_no_control_characters(changes, where, char):
    """A review saw an engine's name retitle the terminal (ESC ] 0 ; ... BEL) and break a
    report's line: such names are refused, escaped in the message."""
    err = check_error(model(**changes), where, "holds a control character", char)
    assert "\x1b" not in str(err) and "\x07" not in str(err)


def test_a_description_may_hold_newlines_and_a_name_must_be_text():
    for text in ("line one\nline two\ttab", " ", "CRLF text\r\nline two"):
        assert parse(model(description=text), file="toy.yaml").description == text.strip()
    check_error(model(name=123), "field 'name'", "must be non-empty text, got 123")


def test_missing_file():
    with pytest.raises(ModelError, match="cannot read engine file"):
        load_engine("/nonexistent/engine.yaml")


# --- garbage never escapes as anything but SelectorError -----------------------------------
TOKENS = ["x", "y", "u", "t", "tau", "k", "der", "(", ")", "+", "-", "*", "/", "**", "=", "==",
          "0", "1.5", "1e400", "pi", "sqrt", "exp", "log", ",", " ", "x(t - tau)", "[", "'",
          "lambda", ":", "1j", "True", ";", "\\", "\x00", "9" * 400, "(" * 120]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.sampled_from(TOKENS), max_size=12), st.lists(st.sampled_from(TOKENS), max_size=8))
def test_garbage_equations_raise_only_selector_errors(a, b):
    doc = model(equations={"e1": "".join(a), "e2": "".join(b)})
    try:
        parse(doc)
    except SelectorError as exc:
        assert "\n" not in str(exc)


YAML_BITS = ["name: toy\n", "variables: [x, y]\n", "inputs: [u]\n", "equations:\n",
             "  e1: der(x) = -x\n", "  e2: y = x\n", "delays: {tau: 0.01}\n", "parameters: 3\n",
             "channels: {W: {output: y, input: u}}\n", "channels: [1, 2]\n", "- a\n", "{", "}",
             ": :", "&a [*a]\n", "!!python/object:os.system\n", "\t", "selection: {fmax: x}\n",
             "gas_paths: {g: [tau]}\n", "variables: 7\n", "equations: [a, b]\n", "\"\n"]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(st.lists(st.sampled_from(YAML_BITS), max_size=10).map("".join), st.text()))
def test_garbage_files_raise_only_selector_errors(text):
    try:
        parse_engine(text, file="g.yaml")
    except SelectorError as exc:
        assert "\n" not in str(exc)


def test_a_huge_name_in_a_model_error_stays_one_short_line():
    # a name quoted from a file (here 5,000 characters) must not make a 5,000-character line
    from selector.errors import MESSAGE_LIMIT, ModelError
    e = ModelError(f"channel output '{'x' * 5000}' is not a variable", file="m.npz",
                   equation="channels.c", term="x" * 5000)
    assert "\n" not in str(e) and len(str(e)) < MESSAGE_LIMIT + 200
