"""The CLI dispatcher (selector.cli): commands, usage, one-line errors."""

from pathlib import Path

from selector.cli import main

ROOT = Path(__file__).resolve().parents[1]
ENGINE = ROOT / "engines" / "open_cycle.yaml"


def test_usage_lists_every_command(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for name in ("select", "table", "show", "batch"):
        assert f"  {name} " in out


def test_no_arguments_is_a_usage_error(capsys):
    assert main([]) == 2
    out, err = capsys.readouterr()           # a usage error's usage goes to stderr (a review)
    assert out == "" and err.startswith("usage: select-approximants")


def test_unwritable_output_is_one_line_error(tmp_path, capsys):
    (tmp_path / "afile").write_text("x")
    target = tmp_path / "afile" / "sel.json"          # a file where a directory is wanted
    assert main([str(ENGINE), "--no-progress", "--json", str(target)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(target) in err[0] and "Traceback" not in err[0]


def test_missing_engine_file_is_one_line_error(tmp_path, capsys):
    assert main([str(tmp_path / "nope.yaml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nope.yaml" in err[0]
