"""The default command ``select-approximants ENGINE --fmax 50 ...``."""

import json
from pathlib import Path

import numpy as np
import pytest

from selector.cli import main

DATA = Path(__file__).resolve().parent / "data"
ONE = str(DATA / "select_one_delay.yaml")
TWO = str(DATA / "select_two_delays.yaml")
X_MAX = 2 * np.pi * 50 * 0.002
E_NONE = 2 * np.sin(X_MAX / 2)          # complex-metric error of dropping the pure delay


def test_feasible_table_and_json(tmp_path, capsys):
    out = tmp_path / "s.json"
    code = main([TWO, "--fmax", "50", "--max-order", "3", "--json", str(out)])
    text = capsys.readouterr().out
    assert code == 0
    for piece in ("minimal selection", "approximant", "max error", "Pareto front",
                  "comparisons:", "all none", "all P1,1", "all T0,1", "preliminary",
                  "10 % rule", "evaluated"):
        assert piece in text
    d = json.loads(out.read_text())
    for key in ("engine", "fmax_hz", "tolerance", "metric", "reference", "selection",
                "added_states", "base_states", "feasible", "gain_error", "pareto", "evaluated",
                "elapsed_s"):
        assert key in d
    assert d["feasible"] is True and d["fmax_hz"] == 50.0 and d["reference"] == "exact"
    assert set(d["selection"]) == {"t1", "t2"}
    assert d["added_states"] == sum(v["added_states"] for v in d["selection"].values())
    assert d["selection"]["t2"]["links"] == 2
    assert set(d["gain_error"]) == {"W", "V"}
    assert max(v["max"] for v in d["gain_error"].values()) <= d["tolerance"]
    assert d["base_states"] == 2


def test_hand_threshold_from_cli(tmp_path, capsys):
    out = tmp_path / "s.json"
    assert main([ONE, "--metric", "complex", "--tolerance", str(E_NONE * 1.0001),
                 "--json", str(out)]) == 0
    assert json.loads(out.read_text())["selection"]["tau"]["approximant"] == "none"
    assert main([ONE, "--metric", "complex", "--tolerance", str(E_NONE * 0.999),
                 "--json", str(out)]) == 0
    assert json.loads(out.read_text())["selection"]["tau"]["approximant"] == "P1,1"


def test_infeasible_exit_1(capsys):
    code = main([TWO, "--tolerance", "1e-9", "--max-order", "2"])
    text = capsys.readouterr().out
    assert code == 1 and "INFEASIBLE" in text and "best found" in text


def test_per_link_cli(tmp_path, capsys):
    out = tmp_path / "s.json"
    assert main([TWO, "--per-link", "--max-order", "2", "--tolerance", "0.01",
                 "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert set(d["selection"]) == {"t1[x]", "t2[y]", "t2[x]"} and d["per_link"] is True


def test_exhaustive_agrees_cli(tmp_path, capsys):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    assert main([TWO, "--max-order", "2", "--tolerance", "0.01", "--json", str(a)]) == 0
    assert main([TWO, "--max-order", "2", "--tolerance", "0.01", "--exhaustive",
                 "--json", str(b)]) == 0
    da, db = json.loads(a.read_text()), json.loads(b.read_text())
    assert da["selection"] == db["selection"] and da["evaluated"] <= db["evaluated"]


@pytest.mark.parametrize("argv", [
    ["--reference", "taylor:3"],
    ["--tolerance", "-0.1"],
    ["--families", "X9"],
    ["--floor", "2"],
    ["--fmax", "0"],
])
def test_bad_input_one_line_exit_2(argv, capsys):
    code = main([TWO, *argv])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("select-approximants: error:") and err.count("\n") == 1


def test_missing_file_exit_2(capsys):
    assert main([str(DATA / "no_such_engine.yaml")]) == 2


def test_export_npz(tmp_path, capsys):
    out = tmp_path / "sys.npz"
    assert main([TWO, "--max-order", "2", "--export", str(out)]) == 0
    with np.load(out, allow_pickle=False) as z:
        assert {"A", "B", "C", "D", "form"} <= set(z.files) and str(z["form"]) == "ss"
