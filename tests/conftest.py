"""Test-session settings shared by every test module."""

import atexit
import os
import shutil
import tempfile

# Same as the CLI (selector.cli._single_threaded_blas): the suite solves many small systems in
# batches, and BLAS threads on 2 cores shared by two xdist workers only add contention.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

os.environ.setdefault("MPLBACKEND", "Agg")

# The persistent cache of band-optimal fits (selector.approximants.band.store) goes to a
# temporary folder of this test process: the suite never reads or writes the user's cache, and
# every session starts cold.  Subprocesses started by tests inherit it.
_CACHE = tempfile.mkdtemp(prefix="selector-test-cache-")
os.environ["SELECTOR_CACHE_DIR"] = _CACHE
atexit.register(shutil.rmtree, _CACHE, ignore_errors=True)
