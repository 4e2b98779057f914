"""The user's path (issue 26), through the command line: one rule for every output path, every
option applies or is refused, the closing list of the files written, messages in the user's
words, output that belongs to the engine, aliases, figures."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).resolve().parent / "data"
TWO = str(DATA / "select_two_delays.yaml")
LAG = str(DATA / "lag_delay.yaml")


# --- 1. outputs: one rule, checked before the work; options apply or are refused -------------
def test_every_output_flag_creates_its_parent_directories(tmp_path, cli, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = cli([TWO, "--max-order", "2", "--no-progress",
                          "--json", "a/b/sel.json", "--export", "c/d/sys.npz",
                          "--lock", "e/f/x.lock.json", "--plots", "g/h", "--report", "i/j"])
    assert code == 0, err
    for f in ("a/b/sel.json", "c/d/sys.npz", "e/f/x.lock.json", "g/h/gains.png",
              "i/j/report.md", "i/j/report.html", "i/j/gains.png"):
        assert (tmp_path / f).is_file(), f
    # the closing line names every output (a directory's files counted)
    last = err.strip().splitlines()[-1]
    assert last.startswith("written: ")
    for piece in ("a/b/sel.json (selection JSON)", "c/d/sys.npz (exported system",
                  "e/f/x.lock.json (lock file)", "g/h/ (", "i/j/ ("):
        assert piece in last, last
    n_figures = len(list((tmp_path / "g/h").iterdir()))
    assert f"g/h/ ({n_figures} files: figures)" in last


def test_verbose_lists_each_file_and_quiet_none(tmp_path, cli, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, _, err = cli([TWO, "--max-order", "2", "--no-progress", "-v", "--plots", "p",
                        "--json", "s.json"])
    assert code == 0
    listed = [ln.split()[1] for ln in err.splitlines() if ln.startswith("written: ")]
    on_disk = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*") if p.is_file())
    assert sorted(listed) == on_disk
    code, out, err = cli([TWO, "--max-order", "2", "-q", "--json", "t.json"])
    assert code == 0 and err == "" and (tmp_path / "t.json").is_file()


def test_bad_output_paths_are_refused_before_the_work(tmp_path, cli):
    (tmp_path / "file").write_text("x")
    for flag, path, piece in (("--json", tmp_path / "file" / "s.json", "is not a directory"),
                              ("--export", tmp_path / "file" / "x" / "s.npz",
                               "is not a directory"),
                              ("--report", "/proc/selector-test", "cannot create the directory"
                                                                  " of the report in /proc")):
        code, out, err = cli([TWO, flag, str(path)])
        assert code == 2 and out == "", (flag, err)
        assert err.count("\n") == 1 and piece in err, err
        assert "Traceback" not in err
    assert not any(p.name == "x" for p in tmp_path.rglob("*"))


def test_batch_options_on_one_engine_are_refused(tmp_path, cli):
    for extra, flag in ((["--csv", str(tmp_path / "v.csv")], "--csv"),
                        (["--jobs", "2"], "--jobs"), (["--backend", "threading"], "--backend"),
                        (["--cache", str(tmp_path / "c")], "--cache")):
        code, out, err = cli([TWO, *extra])
        assert code == 2 and err.startswith(f"select-approximants: error: {flag} applies to a "
                                            "batch study"), err
    assert list(tmp_path.iterdir()) == []


def test_batch_outputs_follow_the_same_rule(tmp_path, cli, monkeypatch):
    monkeypatch.chdir(tmp_path)
    other = tmp_path / "slower.yaml"
    other.write_text(Path(TWO).read_text().replace("t2: 0.02", "t2: 0.024"))
    code, _, err = cli([TWO, str(other), "--max-order", "2",
                        "--jobs", "1", "--no-progress", "--json", "o/b.json", "--csv",
                        "o/v/b.csv", "--export", "o/x/robust.mat", "--lock", "l/r.lock.json"])
    assert code == 0, err
    for f in ("o/b.json", "o/v/b.csv", "o/x/robust.mat", "l/r.lock.json"):
        assert (tmp_path / f).is_file(), f
    last = err.strip().splitlines()[-1]
    assert last.startswith("written: ") and "o/v/b.csv (batch CSV)" in last


def test_plots_and_report_draw_the_figures_once(tmp_path, cli, monkeypatch):
    import selector.output.plots as plots
    calls = []
    real = plots.plot_gains

    def counted(*a, **k):
        calls.append(1)
        return real(*a, **k)

    monkeypatch.setattr(plots, "plot_gains", counted)
    code, _, err = cli([TWO, "--max-order", "2", "--no-progress", "--plots",
                        str(tmp_path / "p"), "--report", str(tmp_path / "r")])
    assert code == 0, err
    assert len(calls) == 1
    assert (tmp_path / "r" / "gains.png").read_bytes() == (tmp_path / "p" / "gains.png").read_bytes()
    assert "gains.png" in (tmp_path / "r" / "report.md").read_text()
