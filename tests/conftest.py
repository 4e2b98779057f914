"""Test-session settings shared by every test module."""

import os

# Same as the CLI (selector.cli._single_threaded_blas): the suite solves many small systems in
# batches, and BLAS threads on 2 cores shared by two xdist workers only add contention.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

os.environ.setdefault("MPLBACKEND", "Agg")
