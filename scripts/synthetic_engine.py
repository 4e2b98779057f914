"""Print a synthetic engine file with K delays (the family of ``tests/synthetic.py``).

``python scripts/synthetic_engine.py K [--seed S] [--fmax F] [--tolerance T] [--no-check]``;
exit 2 on bad arguments (one line on stderr), 3 when no accepted draw exists.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT))

# one BLAS thread, as selector.cli (set before numpy loads)
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from synthetic import K_MAX, K_MIN, synthetic_yaml  # noqa: E402

from selector.errors import InputError, NumericalError  # noqa: E402


def main(argv=None) -> int:
    """Parse ``argv``, print the engine file on stdout; the exit code."""
    ap = argparse.ArgumentParser(prog="scripts/synthetic_engine.py",
                                 description="print a synthetic engine file with K delays")
    ap.add_argument("k", type=int, help=f"number of delays ({K_MIN}..{K_MAX})")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--fmax", type=float, default=50.0)
    ap.add_argument("--tolerance", type=float, default=0.05)
    ap.add_argument("--no-check", action="store_true",
                    help="skip the acceptance test (stability, notches) of the prefixes")
    args = ap.parse_args(argv)
    try:
        sys.stdout.write(synthetic_yaml(args.k, args.seed, fmax=args.fmax,
                                        tolerance=args.tolerance, check=not args.no_check))
    except (InputError, NumericalError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
