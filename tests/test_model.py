"""Engine object, load_engine dispatch, and the matrix-file round trip YAML -> npz/mat."""

from pathlib import Path

import numpy as np
import pytest
from scipy.io import savemat

from selector.errors import ModelError
from selector.analysis.frequency import gains
from selector.model import Link, load_engine
from selector.model import save_matrices

DATA = Path(__file__).parent / "data"
F = np.linspace(0.0, 200.0, 101)


@pytest.mark.parametrize("suffix", [".npz", ".mat"])
@pytest.mark.parametrize("file", ["two_var.yaml", "chugging.yaml", "coupled_derivative.yaml"])
def test_round_trip_gives_same_engine_and_gains(tmp_path, file, suffix):
    eng = load_engine(DATA / file)
    path = save_matrices(eng, tmp_path / f"model{suffix}")
    back = load_engine(path)
    assert back.source == str(path)
    for k in ("name", "variables", "inputs", "equations", "links", "description"):
        assert getattr(back, k) == getattr(eng, k), k
    for k in ("delays", "channels", "gas_paths", "defaults"):
        assert dict(getattr(back, k)) == dict(getattr(eng, k)), k
    for k in "DBCE":
        np.testing.assert_array_equal(getattr(back, k), getattr(eng, k))
    sel = {d: "P2,2" for d in eng.delays}
    for s in (None, sel):
        g0, g1 = gains(eng, F, s), gains(back, F, s)
        assert g0.keys() == g1.keys()
        for name in g0:
            np.testing.assert_array_equal(g1[name], g0[name])


def test_minimal_mat_file_from_another_tool(tmp_path):
    # what a MATLAB export could look like: char matrices, only the required arrays
    path = tmp_path / "ext.mat"
    savemat(path, {"D": [[0.002, 0], [0, 0]], "B": [[1, 0], [0.8, 1]], "C": [[-1], [0]],
                   "E": [[0], [1]], "variables": np.array(["phi", "mu "]), "inputs": "v",
                   "link_variables": "mu", "link_delays": "tau", "delay_names": "tau",
                   "taus": 0.003})
    eng = load_engine(path)
    assert eng.variables == ("phi", "mu") and eng.links == (Link("mu", "tau"),)
    assert eng.equations == ("eq1", "eq2") and eng.name == "ext"
    ref = load_engine(DATA / "chugging.yaml")
    np.testing.assert_array_equal(eng.characteristic_matrix(3j), ref.characteristic_matrix(3j))


@pytest.mark.parametrize("change, frag", [
    ({"taus": np.array([-1.0])}, "must be finite and > 0"),
    ({"B": np.zeros((3, 3))}, "'B' has shape"),
    ({"link_delays": np.array(["tau9"])}, "link delay 'tau9'"),
    ({"channel_outputs": np.array(["zz", "mu"])}, "channel output 'zz'"),
    ({"variables": np.array(["phi", "phi"])}, "duplicate name"),
    ({"C": np.array([[np.nan], [0.0]])}, "non-finite"),
    ({"B": np.array([[1.0, 0.0], [2.0, 0.0]]), "C": np.zeros((2, 1)), "D": np.zeros((2, 2))},
     "structurally singular|appears in no equation"),
])
def test_bad_matrix_files(tmp_path, change, frag):
    eng = load_engine(DATA / "chugging.yaml")
    path = save_matrices(eng, tmp_path / "m.npz")
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    arrays.update(change)
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(ModelError, match=frag) as info:
        load_engine(tmp_path / "bad.npz")
    assert "\n" not in str(info.value) and "bad.npz" in str(info.value)


def test_unreadable_matrix_file(tmp_path):
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ModelError, match="cannot read matrix file"):
        load_engine(tmp_path / "junk.npz")
    with pytest.raises(ModelError, match="missing array 'variables'"):
        np.savez(tmp_path / "empty.npz", D=np.zeros((1, 1)))
        load_engine(tmp_path / "empty.npz")


def test_engine_structure():
    eng = load_engine(DATA / "coupled_derivative.yaml")
    assert eng.link_variable_index.tolist() == [2, 2]
    np.testing.assert_array_equal(eng.link_tau, [0.005, 0.002])
    assert eng.links_of("taur") == (1,)
    np.testing.assert_array_equal(eng.S, [[0, 0, 1], [0, 0, 1]])
    faster = eng.with_delays(tau=0.001)
    assert faster.delays["tau"] == 0.001 and eng.delays["tau"] == 0.005


# --- the `show` command -----------------------------------------------------------------------
def test_show_command(capsys, tmp_path):
    from selector.cli import main
    path = DATA / "chugging.yaml"
    assert main(["show", str(path), "--fmax", "50", "--save-model", str(tmp_path / "m.npz")]) == 0
    out = capsys.readouterr().out
    rows = [line.split() for line in out.splitlines()]
    # tau = 3 ms > 0.1/50 Hz = 2 ms: the 10 % rule fails; static gain 1/(1 + a) = 1/1.8
    assert ["chamber", "tau", "3", "fails", "(=", "0.15/fmax):", "keep", "these", "delays"] \
        in rows
    assert ["W", "phi", "/", "v", "0.555556", "same"] in rows           # delays dropped: same
    assert "0.002*der(phi) + phi - mu(t - tau) = 0" in out
    assert "0.8*phi + mu = v" in out
    assert ["tau", "3", "1", "chamber", "0.942"] in rows                # 2 pi 50 0.003
    assert (tmp_path / "m.npz").exists()
    assert main(["show", str(path), "--fmax", "20"]) == 0
    assert "holds" in capsys.readouterr().out                          # 3 ms < 5 ms


def test_cli_reports_bad_model_in_one_line(capsys, tmp_path):
    from selector.cli import main
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nvariables: [a]\nequations: {e: 'der(a) = a*a'}\n")
    assert main(["show", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "bad.yaml: equation 'e': term 'a*a'" in err


@pytest.mark.parametrize("tau", [-1.0, 0.0, float("nan"), float("inf"), "soon", None])
def test_an_engine_refuses_a_delay_that_is_not_a_positive_number(tau):
    """``with_delays`` (the Python API) took -1 and NaN, and select() then failed with numpy's
    LinAlgError (a review): every engine checks its delays as an engine file's are."""
    from selector.errors import ModelError
    eng = load_engine(DATA.parents[1] / "engines" / "gas_generator.yaml")
    with pytest.raises(ModelError, match=r"field 'delays.tau22': delay 'tau22' = .* s must be "
                                         "a finite number > 0"):
        eng.with_delays(tau22=tau)
    assert eng.with_delays(tau22=0.02).delays["tau22"] == 0.02
