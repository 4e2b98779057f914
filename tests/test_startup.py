"""A fast start (issue 22): the heavy optional libraries load only where they are used.

Each check runs in a fresh interpreter (this test process has imported everything already).
"""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: Loaded only to draw (matplotlib), to optimize (scipy.optimize: the MILP, the spectrum's
#: label matching, a root bound) or to run a batch (joblib).
HEAVY = ("matplotlib", "scipy.optimize", "joblib")

#: The tool's own modules a plain selection does not run (its time domain, figures, export,
#: band-optimal fits, robust search, LP relaxation past the probe, MILP search, --resume,
#: JSON provenance), the conic solver of the fits, and uuid (the workers' random names come
#: from os.urandom): loaded only where used (issue 22).
UNUSED = ("selector.analysis.timedomain", "selector.analysis.exhibits", "selector.analysis.modes",
          "selector.output.plots", "selector.output.step_text", "selector.output.export",
          "selector.approximants.band", "selector.selection.robust",
          "selector.selection.robust_active", "selector.selection.relaxation",
          "selector.selection.algorithms.milp.search", "selector.selection.resume",
          "selector.provenance", "clarabel", "uuid")


def _loaded_after(code: str, modules=HEAVY) -> dict:
    probe = (f"import sys, json\n{code}\n"
             f"print(json.dumps({{m: m in sys.modules for m in {tuple(modules)!r}}}))")
    out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True,
                         text=True, check=True, timeout=120)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_select_command_import_loads_no_plotting_optimizer_or_batch_library():
    loaded = _loaded_after("import selector.commands.select", HEAVY + UNUSED)
    assert loaded == {m: False for m in HEAVY + UNUSED}


def test_a_selection_without_figures_loads_no_plotting_library(tmp_path):
    loaded = _loaded_after(_SELECTION, HEAVY + UNUSED)
    assert loaded["matplotlib"] is False
    # nor the modules of what it does not run
    assert [m for m in UNUSED if loaded[m]] == []


_SELECTION = ("import contextlib, io\n"
              "from selector.cli import main\n"
              "with contextlib.redirect_stdout(io.StringIO()):\n"
              "    assert main(['engines/staged_combustion.yaml', '--fmax', '50',"
              " '--no-progress']) == 0\n")


def test_what_a_plain_selection_does_not_run_loads_with_its_option(tmp_path):
    # the other side of the lazy imports: the options still load (and run) their modules
    code = _SELECTION.replace("'--no-progress'", f"'--no-progress', '--json', "
                              f"{str(tmp_path / 'sel.json')!r}, '--step', '--export', "
                              f"{str(tmp_path / 'sys.npz')!r}")
    loaded = _loaded_after(code, ("selector.analysis.timedomain", "selector.output.step_text",
                                  "selector.output.export", "selector.provenance",
                                  "selector.selection.resume"))
    assert all(loaded.values()), loaded
    assert (tmp_path / "sel.json").stat().st_size > 0 and (tmp_path / "sys.npz").exists()


def test_drawing_loads_matplotlib(tmp_path):
    # the other side of the lazy import: a figure still draws (and so loads matplotlib)
    out = tmp_path / "acc.png"
    code = ("from selector.output.plots import plot_accuracy\n"
            f"assert plot_accuracy(['P1,1'], path={str(out)!r})[0].stat().st_size > 0\n")
    assert _loaded_after(code)["matplotlib"] is True


def test_the_command_loads_with_the_collector_paused_then_running_again():
    # no collection while the command's modules load (selector.cli._load); the collector on
    # again for the run, their objects frozen out of its passes
    code = ("import gc\n"
            "from selector.cli import _load\n"
            "passes = []\n"
            "gc.callbacks.append(lambda phase, info: passes.append(phase))\n"
            "_load('selector.commands.select')\n"
            "print(len(passes), gc.isenabled(), gc.get_freeze_count() > 10000)")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         check=True, timeout=120)
    assert out.stdout.split() == ["0", "True", "True"]
