"""Nasty command-line inputs end in one line on stderr and exit code 2, never a traceback.

Each case names what the one line must mention (the file, option or term at fault).
"""

from pathlib import Path

import numpy as np
import pytest

from selector.cli import main

DATA = Path(__file__).resolve().parent / "data"
ENGINE = str(DATA / "select_one_delay.yaml")       # one delay, one channel: a fast search

NO_CHANNELS = """\
name: no-channels
delays: {tau: 0.002}
variables: [x, y]
inputs: [u]
equations:
  source: "x = u"
  delay: "y = x(t - tau)"
selection: {fmax: 50, tolerance: 0.05}
"""


def _one_line_error(capsys, argv, *mentions):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "Traceback" not in err[0] and err[0].startswith("select-approximants: error:")
    for m in mentions:
        assert m in err[0], (m, err[0])


@pytest.fixture
def files(tmp_path):
    (tmp_path / "empty.yaml").write_text("")
    (tmp_path / "list.yaml").write_text("- a\n- b\n")
    (tmp_path / "nochan.yaml").write_text(NO_CHANNELS)
    (tmp_path / "badchan.yaml").write_text(
        NO_CHANNELS + "channels:\n  W: {output: z, input: u}\n")
    np.savez(tmp_path / "bad.npz", D=np.eye(2))
    (tmp_path / "adir").mkdir()
    (tmp_path / "afile").write_text("x")
    return tmp_path


@pytest.mark.parametrize("argv, mentions", [
    (["empty.yaml"], ["empty.yaml", "mapping"]),
    (["list.yaml"], ["list.yaml", "mapping"]),
    (["nochan.yaml"], ["nochan.yaml", "channels"]),
    (["badchan.yaml"], ["badchan.yaml", "'z'"]),
    (["bad.npz"], ["bad.npz", "variables"]),
    (["show", "adir"], ["adir"]),
    (["show", "list.yaml"], ["list.yaml"]),
    (["table", "--tau", "-1", "--fmax", "50"], ["tau=-1"]),
    (["table", "--tau", "0.01", "--fmax", "nan"], ["--fmax"]),
    (["table", "--engine", "empty.yaml", "--fmax", "50"], ["empty.yaml"]),
])
def test_bad_files_and_table_input(files, capsys, monkeypatch, argv, mentions):
    monkeypatch.chdir(files)
    _one_line_error(capsys, argv, *mentions)


@pytest.mark.parametrize("option, mentions", [
    (["--families", "XYZ"], ["XYZ"]),
    (["--reference", "pade:x"], ["--reference"]),
    (["--fmax", "0"], ["fmax"]),
    (["--fmax", "-5"], ["fmax"]),
    (["--fmax", "nan"], ["fmax"]),
    (["--tolerance", "-1"], ["tolerance"]),
    (["--max-order", "-3"], ["--max-order"]),
    (["--floor", "nan"], ["--floor"]),
])
def test_bad_scoring_options(capsys, option, mentions):
    _one_line_error(capsys, [ENGINE, "--no-progress", *option], *mentions)


# --- fixed by the review: these escaped as a traceback or passed silently --------------------
@pytest.mark.parametrize("band", ["nan", "0", "-1"])
def test_bad_band_is_rejected_before_the_search(capsys, band):
    # nan used to reach the collocation grid size (ValueError: negative dimensions)
    _one_line_error(capsys, [ENGINE, "--no-progress", "--spectrum", "--band", band], "--band")
    assert capsys.readouterr().out == ""


@pytest.mark.parametrize("option", [["--amp-tol", "nan"], ["--phase-tol", "-1"]])
def test_bad_preliminary_tolerances_in_select(capsys, option):
    # used to end in exit 0 with only a warning (or no check at all for nan)
    _one_line_error(capsys, [ENGINE, "--no-progress", *option], option[0])


def test_nan_amp_tol_in_table(capsys):
    # used to print a table in which nothing is ever within tolerance, exit 0; now refused by
    # the fraction parser of the flag
    _one_line_error(capsys, ["table", "--tau", "0.01", "--fmax", "50", "--amp-tol", "nan"],
                    "--amp-tol", "nan")


def test_bad_band_in_library_speaks_its_own_vocabulary():
    from selector.errors import InputError
    from selector.model import load_engine
    from selector.analysis.roots import exact_roots

    with pytest.raises(InputError, match="band factor") as exc:
        exact_roots(load_engine(ENGINE), 50.0, band=float("nan"))
    assert "--" not in str(exc.value)


def test_table_plots_onto_a_file(files, capsys):
    # FileExistsError from mkdir used to escape as a traceback
    _one_line_error(capsys, ["table", "--tau", "0.01", "--fmax", "50", "--max-order", "1",
                             "--plots", str(files / "afile")], str(files / "afile"))


def test_select_report_onto_a_file(files, capsys):
    _one_line_error(capsys, [ENGINE, "--no-progress", "--report", str(files / "afile")],
                    str(files / "afile"))


def test_table_json_into_a_directory(files, capsys):
    _one_line_error(capsys, ["table", "--tau", "0.01", "--fmax", "50", "--max-order", "1",
                             "--json", str(files / "adir")], str(files / "adir"))
