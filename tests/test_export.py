"""``--export FILE.npz|.mat`` (issue 15): an explicit ``ss`` where the descriptor is regular, a
``dss`` otherwise; loaded the way a user would (numpy, scipy.io, python-control) and compared
with gains computed without the export code."""

import json
from pathlib import Path

import control
import numpy as np
import pytest
from scipy.io import loadmat

from selector.analysis.system import assemble
from selector.cli import main
from selector.analysis.frequency import gains
from selector.model import load_engine, parse_engine
from selector.output.export import export_system

ROOT = Path(__file__).resolve().parents[1]
GG = ROOT / "engines" / "gas_generator.yaml"
F_HZ = np.array([0.3, 4.0, 17.0, 36.2, 50.0])


def _load(path):
    """The exported fields as plain Python: strings, lists of names, float arrays."""
    if path.suffix == ".npz":
        with np.load(path, allow_pickle=False) as z:
            raw = {k: z[k] for k in z.files}
        text = lambda v: str(v)
        names = lambda v: [str(x) for x in v]
    else:
        raw = loadmat(str(path))
        text = lambda v: str(v[0]) if v.size else ""
        names = lambda v: [str(x[0]) for x in v.ravel()]
        for k in ("state_names", "input_names", "output_names"):       # column cell arrays
            assert raw[k].dtype == object and raw[k].shape[1] == 1
    out = {k: text(raw[k]) for k in ("format", "form", "engine", "selection", "reason",
                                     "provenance")}
    out.update({k: names(raw[k]) for k in ("state_names", "input_names", "output_names")})
    out.update({k: np.asarray(raw[k], float) for k in "EABCD" if k in raw})
    return out


@pytest.fixture(scope="module")
def gg_selection(tmp_path_factory):
    d = tmp_path_factory.mktemp("export")
    js = d / "sel.json"
    paths = [d / "sys.npz", d / "sys.mat"]
    for p in paths:
        assert main([str(GG), "--no-progress", "--json", str(js), "--export", str(p)]) == 0
    names = {k: v["approximant"] for k, v in json.loads(js.read_text())["selection"].items()}
    return names, paths


@pytest.mark.parametrize("suffix", [".npz", ".mat"])
def test_exported_ss_has_the_selections_gains(gg_selection, suffix):
    names, paths = gg_selection
    path = next(p for p in paths if p.suffix == suffix)
    z = _load(path)
    assert z["format"] == "selector-system/1" and z["form"] == "ss" and "E" not in z
    eng = load_engine(GG)
    n = z["A"].shape[0]
    assert n == len(z["state_names"]) and z["B"].shape == (n, len(eng.inputs))
    assert z["input_names"] == list(eng.inputs)
    # the user's one-liner
    sys = control.ss(z["A"], z["B"], z["C"], z["D"], states=z["state_names"],
                     inputs=z["input_names"], outputs=z["output_names"])
    W = gains(eng, F_HZ, names)          # the rational substitution in M(s), no state space
    for ch_name, ch in eng.channels.items():
        o, k = z["output_names"].index(ch.output), z["input_names"].index(ch.input)
        got = np.array([sys(2j * np.pi * f)[o, k] for f in F_HZ])
        np.testing.assert_allclose(got, W[ch_name], rtol=1e-8)
    assert json.loads(z["provenance"])["inputs"][0]["path"] == str(GG)
    sel = json.loads(z["selection"])
    assert set(sel.values()) == set(names.values())


def test_state_count_is_the_models_plus_the_approximants(gg_selection):
    """States: the differential variables (rank D) plus order x links of the chosen set."""
    names, paths = gg_selection
    z = _load(paths[0])
    eng = load_engine(GG)
    from selector.approximants import approximant
    added = sum(approximant(a).order * len(eng.links_of(d)) for d, a in names.items())
    assert z["A"].shape == (np.linalg.matrix_rank(eng.D) + added,) * 2
    link_states = [s for s in z["state_names"] if ":z" in s]
    assert len(link_states) == added


INDEX2 = """
name: index2
delays: {tau: 0.01}
variables: [x1, x2]
inputs: [u]
equations:
  e1: "der(x1) = -x1 + x2 + x1(t - tau)"
  e2: "x1 = u"
"""


@pytest.mark.parametrize("suffix", [".npz", ".mat"])
def test_higher_index_is_exported_as_dss(tmp_path, suffix):
    """x1 = u, x2 = x1' + x1 - F(s tau) x1: no explicit state space (x2 needs u'); the dss
    form's C (sE - A)^-1 B + D must be [1, s + 1 - F(s tau)] with F = P1,1."""
    eng = parse_engine(INDEX2, file="index2.yaml")
    ex = export_system(assemble(eng, {"tau": "P1,1"}), tmp_path / f"x{suffix}")
    assert ex.form == "dss" and "algebraic" in ex.reason
    z = _load(ex.path)
    assert z["form"] == "dss" and "algebraic" in z["reason"]
    E, A, B, C, D = (z[k] for k in "EABCD")
    assert np.linalg.matrix_rank(E) < E.shape[0]
    tau = 0.01
    for f in F_HZ:
        s = 2j * np.pi * f
        G = C @ np.linalg.solve(s * E - A, B) + D
        F = (1 - s * tau / 2) / (1 + s * tau / 2)
        expect = {"x1": 1.0, "x2": s + 1 - F}
        for o, name in enumerate(z["output_names"]):
            assert G[o, 0] == pytest.approx(expect[name], rel=1e-10)


def test_show_save_model_and_the_old_flag(tmp_path, cli):
    path = ROOT / "tests" / "data" / "chugging.yaml"
    code, out, err = cli(["show", str(path), "--save-model", str(tmp_path / "m.npz")])
    assert code == 0 and "deprecated" not in err
    assert f"written: {tmp_path / 'm.npz'} (model matrices D, B, C, E)" in err
    back = load_engine(tmp_path / "m.npz")
    eng = load_engine(path)
    for k in "DBCE":
        np.testing.assert_array_equal(getattr(back, k), getattr(eng, k))
    code, out, err = cli(["show", str(path), "--export", str(tmp_path / "old.npz")])
    assert code == 0 and (tmp_path / "old.npz").exists()
    assert "deprecated" in err and "--save-model" in err
    (tmp_path / "afile").write_text("x")                   # a file where a directory is wanted
    code, out, err = cli(["show", str(path), "--save-model", str(tmp_path / "afile" / "m.npz")])
    assert code == 2 and not out                           # checked before the summary
    # a missing directory is created, as for every output
    code, out, err = cli(["show", str(path), "--save-model", str(tmp_path / "new" / "m.npz")])
    assert code == 0 and (tmp_path / "new" / "m.npz").is_file()


def test_cli_exports_dss_with_a_note(tmp_path, cli):
    """The command line on the index-2 model: form 'dss', a note on stderr; the channel
    x1/u = 1 (x1 = u) at every frequency."""
    eng = tmp_path / "index2.yaml"
    eng.write_text(INDEX2 + "channels:\n  W: {output: x1, input: u}\nselection: {fmax: 50}\n")
    out = tmp_path / "x.mat"
    code, _, err = cli([str(eng), "--export", str(out), "--no-progress"])
    assert code == 0 and "note:" in err and "dss" in err
    z = _load(out)
    assert z["form"] == "dss" and z["output_names"] == ["x1"]
    for f in F_HZ:
        s = 2j * np.pi * f
        G = z["C"] @ np.linalg.solve(s * z["E"] - z["A"], z["B"]) + z["D"]
        assert G[0, 0] == pytest.approx(1.0, abs=1e-12)
