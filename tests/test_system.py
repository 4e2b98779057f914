"""Assembled descriptor system vs the rational-substitution gains of selector.analysis.frequency."""

from pathlib import Path

import numpy as np
import pytest

from selector.errors import InputError, NumericalError
from selector.analysis.frequency import response
from selector.model import Link, load_engine
from selector.model import parse_engine
from selector.analysis.system import assemble, load_system

DATA = Path(__file__).parent / "data"
F = np.geomspace(0.05, 300.0, 120)
S = 2j * np.pi * F

CASES = [
    ("two_var.yaml", {"tau": "P2,2", "d_0.004": "T0,1"}),
    ("two_var.yaml", {"tau": "Pi0,4", "d_0.004": "R3(P1,1)"}),
    ("two_var.yaml", {"tau": "none", "d_0.004": "P5,5"}),
    ("chugging.yaml", {"tau": "T2,2"}),
    ("chugging.yaml", {"tau": "R2(T0,2)"}),
    ("coupled_derivative.yaml", {"tau": "P3,3", "taur": "P1,1"}),
    ("coupled_derivative.yaml", {"tau": "T0,3", Link("G", "taur"): "none"}),
]


def rel_err(a, b):
    return np.max(np.abs(a - b)) / np.max(np.abs(b))


@pytest.mark.parametrize("file, sel", CASES)
def test_state_space_equals_rational_substitution(file, sel):
    eng = load_engine(DATA / file)
    sys = assemble(eng, sel, outputs="all")
    expected = response(eng, F, sel)                      # (nf, N, K), no realization involved
    assert sys.output_names == eng.variables
    assert rel_err(sys.frequency_response(S), expected) < 1e-9
    ode = sys.to_ode()
    assert rel_err(ode.frequency_response(S), expected) < 1e-9
    # python-control as a peer evaluator of the exported model
    cs = sys.to_control()
    got = np.stack([cs(si) for si in S[::10]])
    assert rel_err(got.reshape(expected[::10].shape), expected[::10]) < 1e-9
    # states: engine variables, then one block per link
    orders = {"P2,2": 2, "T0,1": 1, "Pi0,4": 4, "R3(P1,1)": 3, "none": 0, "P5,5": 5, "T2,2": 2,
              "R2(T0,2)": 4, "P3,3": 3, "P1,1": 1, "T0,3": 3}
    assert sys.order == sum(orders[v] for v in sel.values())
    assert sys.state_names[:eng.n_variables] == eng.variables


def test_state_names_and_default_outputs():
    eng = load_engine(DATA / "two_var.yaml")
    sys = assemble(eng, {"tau": "P2,2", "d_0.004": "T0,1"})
    assert sys.state_names == ("x1", "x2", "tau:x2:z1", "tau:x2:z2", "d_0.004:x1:z1")
    assert sys.output_names == ("x2",) and sys.input_names == ("u",)      # the channel output
    assert sys.selection == {"x2(t - tau)": "P2,2", "x1(t - d_0.004)": "T0,1"}
    ode = sys.to_ode()
    assert ode.state_names == ("x1", "tau:x2:z1", "tau:x2:z2", "d_0.004:x1:z1")   # x2 eliminated
    A, B, C, D = ode
    assert A.shape == (4, 4) and B.shape == (4, 1) and C.shape == (1, 4) and D.shape == (1, 1)


def test_chugging_none_closed_form():
    # F = 1: theta phi' + phi = -a phi + v -> one pole at -(1 + a)/theta, gain 1/(1 + a)
    eng = load_engine(DATA / "chugging.yaml")
    ode = assemble(eng, {"tau": "none"}).to_ode()
    np.testing.assert_allclose(ode.eigenvalues(), [-(1 + 0.8) / 0.002], rtol=1e-12)
    np.testing.assert_allclose(ode.frequency_response(0.0)[0, 0, 0], 1 / 1.8, rtol=1e-12)


def test_coupled_derivatives_use_combined_states():
    eng = load_engine(DATA / "coupled_derivative.yaml")
    ode = assemble(eng, {"tau": "P2,2", "taur": "P1,1"}).to_ode()
    assert ode.state_names[0] == "xi1" and len(ode.state_names) == 1 + 2 + 1


def test_missing_approximant_and_bad_output():
    eng = load_engine(DATA / "two_var.yaml")
    with pytest.raises(InputError, match="d_0.004"):
        assemble(eng, {"tau": "P2,2"})
    with pytest.raises(InputError, match="no variable 'zz'"):
        assemble(eng, {"tau": "P2,2", "d_0.004": "none"}, outputs=["zz"])


def test_higher_index_is_reported():
    # x1 = u fixes x1, so x2 = x1' + x1 - x1(t - tau) needs u': index 2, no explicit ODE
    text = """
name: index2
delays: {tau: 0.01}
variables: [x1, x2]
inputs: [u]
equations:
  e1: "der(x1) = -x1 + x2 + x1(t - tau)"
  e2: "x1 = u"
"""
    eng = parse_engine(text, file="index2.yaml")
    sys = assemble(eng, {"tau": "P1,1"})
    with pytest.raises(NumericalError, match="algebraic"):
        sys.to_ode()
    sys.frequency_response(S)                    # the descriptor form still works


@pytest.mark.parametrize("suffix", [".npz", ".mat"])
def test_save_and_load(tmp_path, suffix):
    eng = load_engine(DATA / "coupled_derivative.yaml")
    sys = assemble(eng, {"tau": "P2,2", "taur": "T0,1"})
    path = sys.save(tmp_path / f"sys{suffix}")
    back = load_system(path)
    for k in "EABCD":
        np.testing.assert_array_equal(getattr(back, k), getattr(sys, k))
    assert back.state_names == sys.state_names and back.output_names == sys.output_names
    assert back.selection == sys.selection and back.engine == sys.engine
    assert back.n_variables == 3
