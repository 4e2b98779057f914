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


def _loaded_after(code: str) -> dict:
    probe = (f"import sys, json\n{code}\n"
             f"print(json.dumps({{m: m in sys.modules for m in {HEAVY!r}}}))")
    out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True,
                         text=True, check=True, timeout=120)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_select_command_import_loads_no_plotting_optimizer_or_batch_library():
    loaded = _loaded_after("import selector.commands.select")
    assert loaded == {m: False for m in HEAVY}


def test_a_selection_without_figures_loads_no_plotting_library(tmp_path):
    code = ("import contextlib, io\n"
            "from selector.cli import main\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            "    assert main(['engines/gas_generator.yaml', '--fmax', '50',"
            " '--no-progress']) == 0\n")
    assert _loaded_after(code)["matplotlib"] is False


def test_drawing_loads_matplotlib(tmp_path):
    # the other side of the lazy import: a figure still draws (and so loads matplotlib)
    out = tmp_path / "acc.png"
    code = ("from selector.output.plots import plot_accuracy\n"
            f"assert plot_accuracy(['P1,1'], path={str(out)!r})[0].stat().st_size > 0\n")
    assert _loaded_after(code)["matplotlib"] is True
