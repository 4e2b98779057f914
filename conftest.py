"""Settings of every test process (tests/ and the doctests), and the namespace of the Examples
in selector's docstrings (``pytest --doctest-modules selector``).

Every Example runs from the repository root (the bundled ``engines/`` and ``results/`` files
by their relative paths) with these names defined, as python-control's doctests have ``ct``
and ``np``:

=============  ==================================================================================
``np``         numpy
``ct``         python-control (:mod:`control`)
``engine``     the bundled gas generator, ``load_engine("engines/gas_generator.yaml")``: two
               delays, two channels
``spec``       its scoring settings, ``ScoringSpec.for_engine(engine)`` (0-50 Hz, 5 %)
``sel``        its minimal selection, ``select(engine, spec)``
``res``        a batch study of three variants of the gas generator (``tau22`` -10 %, 0, +10 %;
               :func:`selector.batch.run_batch`, serial), with its robust selection
``problems``   the :class:`~selector.selection.Problem` of each of ``res``'s variants, with
``names``      their names and
``own``        their own selections
``solve``      the reference solve of ``res``'s cache (:class:`selector.batch.CachedSolve`)
``tmp``        a fresh temporary directory (:class:`pathlib.Path`) for files an Example writes
=============  ==================================================================================

The costly ones (``sel``, ``res``, ``problems`` ...) are built once per test session, and
only when an Example uses them.
"""

from __future__ import annotations

import atexit
import functools
import os
import re
import shutil
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent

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

SWEEP = """\
engine: {engine}
delays:
  tau22: [0.0099, 0.011, 0.0121]
settings: {{fmax: 50, tolerance: 0.05}}
"""


@functools.cache
def _engine():
    from selector.model import load_engine
    return load_engine("engines/gas_generator.yaml")        # from ROOT, as the Examples read it


@functools.cache
def _spec():
    from selector.spec import ScoringSpec
    return ScoringSpec.for_engine(_engine())


@functools.cache
def _selection():
    from selector.selection import select
    return select(_engine(), _spec())


@functools.cache
def _study(directory: Path):
    from selector.batch import BatchSettings, CachedSolve, read_sweep, run_batch
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / "gas_generator_tau22.yaml"
    path.write_text(SWEEP.format(engine=ROOT / "engines" / "gas_generator.yaml"))
    sweep = read_sweep(path)
    settings = BatchSettings({}, compare=False).merged(sweep.settings)
    res = run_batch(sweep.variants, settings, jobs=1, cache=directory / "cache")
    solve = CachedSolve(directory / "cache")
    problems = [settings.problem(v.engine(), solve=solve) for v in res.variants]
    return res, problems


@functools.cache
def _solve(directory: Path):
    from selector.batch import CachedSolve
    _study(directory)
    return CachedSolve(directory / "cache")


def _eager():
    import numpy
    import control
    return {"np": numpy, "ct": control}


#: name -> builder (``study`` is the session's batch directory)
_LAZY = {
    "engine": lambda study: _engine(),
    "spec": lambda study: _spec(),
    "sel": lambda study: _selection(),
    "res": lambda study: _study(study)[0],
    "problems": lambda study: _study(study)[1],
    "names": lambda study: [v.name for v in _study(study)[0].variants],
    "own": lambda study: [v.selection for v in _study(study)[0].variants],
    "solve": lambda study: _solve(study),
}


@pytest.fixture(scope="session")
def _doctest_study(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("doctest-study")


@pytest.fixture(autouse=True)
def _doctest_context(request, doctest_namespace):
    """For an Example (a doctest item): run it from the repository root, with ``tmp`` and the
    names of the module docstring above that its source uses -- unless its module defines the
    name itself (``selector.linalg.solve`` stays that function)."""
    from _pytest.doctest import DoctestItem

    if not isinstance(request.node, DoctestItem):
        return
    request.getfixturevalue("monkeypatch").chdir(ROOT)
    doctest_namespace.update(_eager())
    doctest_namespace["tmp"] = request.getfixturevalue("tmp_path")
    test = request.node.dtest
    source = "\n".join(ex.source for ex in test.examples)
    for name, build in _LAZY.items():
        # the namespace is one dict for the session: a name an earlier Example needed goes
        if name not in test.globs and re.search(rf"(?<![\w.]){name}\b", source):
            doctest_namespace[name] = build(request.getfixturevalue("_doctest_study"))
        else:
            doctest_namespace.pop(name, None)
