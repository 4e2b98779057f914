"""``make results``: regenerate ``results/`` for engine files (default every ``engines/*.yaml``).

Per engine ``NAME``, through the ordinary CLI (``select-approximants ENGINE ...``):

    RESULTS/NAME/selection.txt      the stdout table (with the step responses, --step)
    RESULTS/NAME/selection.json     --json (with the 'time_domain' block)
    RESULTS/NAME/report.md, .html   --report (with the PNG figures beside them, step.png
                                    included: exact delayed model against the selected and
                                    the comparison sets)
    RESULTS/NAME.lock.json          --lock (only written when the selection is feasible)
    RESULTS/NAME/accuracy/          table --engine ENGINE --plots (paper Figs. 2-6)

and per sweep file given with ``--sweep`` (default every ``engines/sweeps/*.yaml`` when no engine
is named), the batch study with its robust selection: ``RESULTS/sweeps/SWEEP.txt``, ``.json``,
``.csv``.

The band and tolerance are the engine file's ``selection:`` defaults unless ``--fmax`` is given.
Exit code 1 of ``select`` (infeasible) is a result, not a failure; >= 2 stops.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import sys
from pathlib import Path


def _run(argv: list[str], log: Path | None = None) -> int:
    from selector.cli import main

    buf = io.StringIO()
    # the log is what a terminal shows: the report and, in order, its warnings and notes
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
        rc = main(argv)
    if log is not None:
        log.write_text(buf.getvalue())
    return rc


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("engines", nargs="*", help="engine files (default engines/*.yaml)")
    p.add_argument("--out", default="results", help="results directory (default results)")
    p.add_argument("--fmax", type=float, help="band top, Hz (default: each file's)")
    p.add_argument("--sweep", action="append", default=None, metavar="FILE",
                   help="sweep file for a batch study (repeatable)")
    args = p.parse_args(argv)
    engines = [Path(e) for e in args.engines] or sorted(Path("engines").glob("*.yaml"))
    out = Path(args.out)
    for eng in engines:
        d = out / eng.stem
        d.mkdir(parents=True, exist_ok=True)
        lock = out / f"{eng.stem}.lock.json"
        lock.unlink(missing_ok=True)          # an infeasible run must not leave a stale lock
        band = ["--fmax", str(args.fmax)] if args.fmax else []
        print(f"== {eng} -> {d}", flush=True)
        rc = _run([str(eng), *band, "--no-progress", "--step", "--json",
                   str(d / "selection.json"), "--lock", str(lock), "--report", str(d)],
                  d / "selection.txt")
        if rc not in (0, 1):
            print(f"make_results: select failed on {eng} (exit {rc})", file=sys.stderr)
            return rc
        status = "feasible" if rc == 0 else "INFEASIBLE (no lock file)"
        (d / "accuracy").mkdir(exist_ok=True)
        rc = _run(["table", "--engine", str(eng), *band, "--max-order", "4",
                   "--plots", str(d / "accuracy")], d / "accuracy" / "table.txt")
        if rc != 0:
            print(f"make_results: table failed on {eng} (exit {rc})", file=sys.stderr)
            return rc
        print(f"   selection {status}; see {d / 'report.md'}", flush=True)
    if args.sweep is not None:
        sweeps = [Path(s) for s in args.sweep]
    else:
        sweeps = [] if args.engines else sorted(Path("engines/sweeps").glob("*.yaml"))
    for sweep in sweeps:
        d = out / "sweeps"
        d.mkdir(parents=True, exist_ok=True)
        print(f"== {sweep} -> {d / sweep.stem}.*", flush=True)
        rc = _run(["--sweep", str(sweep), "--no-progress", "--json", str(d / f"{sweep.stem}.json"),
                   "--csv", str(d / f"{sweep.stem}.csv")], d / f"{sweep.stem}.txt")
        if rc not in (0, 1):
            print(f"make_results: batch failed on {sweep} (exit {rc})", file=sys.stderr)
            return rc
        print(f"   robust selection {'feasible' if rc == 0 else 'INFEASIBLE'}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
