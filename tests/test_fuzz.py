"""Fuzzing the command line: mutated engine, sweep, lock and matrix files through
``selector.cli.main``.

Each case starts from a valid file, applies one or two random mutations (a value replaced by
a nasty one -- wrong types, nested structures, huge or non-finite numbers, fullwidth names,
overflowing expressions --, a key removed or added) and sometimes a raw edit of the text (YAML
anchors and tags, cut-off documents, non-UTF-8 bytes), then runs the command in a forked child
with a memory limit (1 GiB more than the parent) and a time limit (40 s).  A case fails on any
traceback: an exception escaping ``main``, exit code 4 (internal error), a "Traceback" on
stderr, an error that is not one line, a child killed for time or memory.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings, strategies as st

import selector.commands.batch  # noqa: F401 -- loaded before the children fork
import selector.commands.select  # noqa: F401
import selector.commands.show  # noqa: F401 -- (also)

ENGINE = {
    "name": "fuzz",
    "parameters": {"T": 0.01, "k": "2 * T"},
    "delays": {"tau": 0.002, "tau2": "T / 2"},
    "gas_paths": {"g": ["tau", "tau2"]},
    "variables": ["z", "y", "w"],
    "inputs": ["u"],
    "equations": {"lag": "T * der(z) + z = u", "out": "y = z(t - tau)",
                  "mix": "w = 0.5 * y(t - tau2) + k * z"},
    "channels": {"W": {"output": "w", "input": "u"}},
    "selection": {"fmax": 50, "tolerance": 0.05, "max_order": 2},
}
SWEEP = {
    "engine": "engine.yaml",
    "combine": "product",
    "together": [["T", "tau"]],
    "settings": {"fmax": 50, "max_order": 2},
    "parameters": {"T": [0.01, 0.02]},
    "delays": {"tau": {"start": 0.001, "stop": 0.003, "num": 2},
               "tau2": {"percent": 10, "num": 2}},
}

SPECIAL = [None, True, False, 0, -1, 1, 2, 3, 10 ** 6, 10 ** 9, 10 ** 30, 10 ** 400, 0.0, -0.0,
           0.5, 2.9, 1e-300, 1e300, 1e308, float("inf"), float("-inf"), float("nan"), "", " ",
           "z", "tau", "u", "T", "P1,1", "B2,3@0.6", "+B", "exact", "pade:3", "random", "zip",
           "1e308 * 10 * z", "z(t - tau)", "der(z)", "Ｇ220", "ｚ", "\x00", "a" * 300,
           "1" * 5000, "[", "{", "false", "0.002", "50", "x = 0"]
KEYS = ["name", "parameters", "delays", "gas_paths", "variables", "inputs", "equations",
        "channels", "selection", "output", "input", "fmax", "tolerance", "floor", "metric",
        "max_order", "families", "per_link", "reference", "engine", "combine", "together",
        "include_base", "samples", "seed", "settings", "start", "stop", "num", "percent",
        "uniform", "normal", "budget", "selection", "added_states", "max_error", "gain_error",
        "approximants", "max", "at_hz", "format", "source", "tau", "T", "zzz"]
SNIPPETS = ["&a [*a]", "*a", "!!python/object:os.system ", "- ", ": :", "\t", "{", "]",
            "<<: *b", "? [a, b]\n: 1\n", "\n  ", "%YAML 1.1\n---\n", "---\n", "\"", "'",
            "[" * 2000, "1" * 5000]

ATOMS = st.one_of(st.sampled_from(SPECIAL), st.integers(-5, 20), st.floats(-20, 20),
                  st.text(max_size=8))
NESTED = st.recursive(ATOMS, lambda inner: st.lists(inner, max_size=3)
                      | st.dictionaries(st.one_of(st.sampled_from(KEYS), st.text(max_size=5)),
                                        inner, max_size=3), max_leaves=8)
VALUES = st.one_of(ATOMS, ATOMS, ATOMS, NESTED)        # mostly a scalar: the file stays close


def _paths(doc, prefix=()):
    """Every path into a document of dicts and lists (the root excluded)."""
    items = doc.items() if isinstance(doc, dict) else enumerate(doc) \
        if isinstance(doc, list) else ()
    for k, v in items:
        yield prefix + (k,)
        yield from _paths(v, prefix + (k,))


def _mutate(data, doc):
    """One to three random edits of a copy of ``doc``."""
    doc = json.loads(json.dumps(doc))
    for _ in range(data.draw(st.integers(1, 2), label="edits")):
        paths = list(_paths(doc))
        if not paths:
            break
        path = data.draw(st.sampled_from(paths), label="path")
        parent = doc
        for k in path[:-1]:
            parent = parent[k]
        op = data.draw(st.sampled_from(["replace", "replace", "replace", "delete", "add",
                                        "wrap"]), label="op")
        if op == "replace":
            parent[path[-1]] = data.draw(VALUES, label="value")
        elif op == "delete":
            del parent[path[-1]]
        elif op == "wrap":
            parent[path[-1]] = [parent[path[-1]]]
        elif isinstance(parent, dict):
            parent[data.draw(st.sampled_from(KEYS), label="key")] = data.draw(VALUES,
                                                                                label="value")
    return doc


def _raw(data, text: str) -> bytes:
    """Sometimes a raw edit of the serialized text: a snippet inserted, a cut, a bad byte."""
    raw = text.encode("utf-8")
    op = data.draw(st.sampled_from(["none"] * 9 + ["snippet", "cut", "byte"]), label="raw")
    at = data.draw(st.integers(0, len(raw)), label="at")
    if op == "snippet":
        raw = raw[:at] + data.draw(st.sampled_from(SNIPPETS)).encode() + raw[at:]
    elif op == "cut":
        raw = raw[:at]
    elif op == "byte":
        raw = raw[:at] + bytes([data.draw(st.sampled_from([0x00, 0x80, 0xff, 0xc3]))]) + raw[at:]
    return raw


def _dump_yaml(doc) -> str:
    return yaml.safe_dump(doc, allow_unicode=True, sort_keys=False)


def check_case(bounded, cli, argv):
    """Run ``argv`` in a bounded child and fail on any sign of a traceback."""
    kind, value = bounded(cli, argv, seconds=40, memory=1 << 30)
    assert kind == "ok", (kind, value, argv)
    code, out, err = value
    assert code in (0, 1, 2, 3), (code, err[-3000:])
    assert "Traceback" not in err, err[-3000:]
    if code >= 2:
        errors = [ln for ln in err.splitlines() if ln.startswith("select-approximants")]
        assert len(errors) == 1 and errors[0].startswith("select-approximants: error: "), err
        assert len(errors[0]) < 2000, errors[0][:300]        # truncated, never expanded


# max_examples from the hypothesis profile (tests/conftest.py): 30 per property in `make test`,
# 300 in `make test-all`; no database, so every run draws new cases
FUZZ = settings(deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])


@pytest.fixture
def base(tmp_path, cli):
    """A directory with the valid engine and its lock file (one per test, shared by its
    examples)."""
    (tmp_path / "engine.yaml").write_text(_dump_yaml(ENGINE))
    code, _, err = cli([str(tmp_path / "engine.yaml"), "--no-progress", "--lock",
                        str(tmp_path / "base.lock.json")])
    assert code == 0, err
    return tmp_path


@FUZZ
@given(st.data())
def test_fuzz_engine_files(base, bounded, cli, data):
    text = _raw(data, _dump_yaml(_mutate(data, ENGINE)))
    f = base / "mutated.yaml"
    f.write_bytes(text)
    command = data.draw(st.sampled_from(["show", "select", "json", "lock"]), label="command")
    argv = ["show", str(f)] if command == "show" else \
        [str(f), "--no-progress", "--time-limit", "5"]
    if command in ("json", "lock"):
        argv += [f"--{command}", str(base / f"out.{command}")]
    check_case(bounded, cli, argv)


@FUZZ
@given(st.data())
def test_fuzz_sweep_files(base, bounded, cli, data):
    text = _raw(data, _dump_yaml(_mutate(data, SWEEP)))
    f = base / "sweep.yaml"
    f.write_bytes(text)
    check_case(bounded, cli, ["--sweep", str(f), "--no-progress", "--jobs", "1",
                              "--time-limit", "5"])


@FUZZ
@given(st.data())
def test_fuzz_lock_files(base, bounded, cli, data):
    lock = json.loads((base / "base.lock.json").read_text())
    text = _raw(data, json.dumps(_mutate(data, lock)))
    f = base / "mutated.lock.json"
    f.write_bytes(text)
    check_case(bounded, cli, [str(base / "engine.yaml"), "--no-progress", "--check", str(f),
                              "--time-limit", "5"])


MATRIX_VALUES = [np.array([]), np.zeros((2, 2)), np.zeros((3, 3)), np.ones((3, 3, 3)),
                 np.array(5.0), np.array([[1 + 1j]]), np.array([np.nan]), np.array([[1e300]]),
                 np.array([True]), np.array(["z", "y", "w"]), np.array(["z", "z", "w"]),
                 np.array(["", "y", "w"]), np.array([b"tau"]), np.array(["tau"]),
                 np.array(["1.5"]), np.array([-1.0]), np.array([0.002, 0.001]),
                 np.array("{\"fmax\": 50}"), np.array("[" * 5000), np.array("{\"fmax\": -1}"),
                 np.array(["Ｇ220", "y", "w"]), np.array([2 ** 62], dtype=np.int64),
                 np.array(["a,b"]), np.array(["tau,tau9"])]


@FUZZ
@given(st.data())
def test_fuzz_matrix_files(base, bounded, cli, data):
    from selector.model import load_engine, save_matrices
    save_matrices(load_engine(base / "engine.yaml"), base / "m.npz")
    with np.load(base / "m.npz") as z:
        arrays = {k: z[k] for k in z.files}
    for _ in range(data.draw(st.integers(1, 3), label="edits")):
        key = data.draw(st.sampled_from(sorted(arrays) + ["zzz"]), label="key")
        if data.draw(st.booleans(), label="delete") and key in arrays:
            del arrays[key]
        else:
            arrays[key] = data.draw(st.sampled_from(MATRIX_VALUES), label="value")
    np.savez(base / "mutated.npz", **arrays)
    check_case(bounded, cli, ["show", str(base / "mutated.npz")])
    check_case(bounded, cli, [str(base / "mutated.npz"), "--no-progress", "--time-limit", "5"])


def test_fuzz_base_files_are_valid(base, cli):
    """The starting points pass: what the fuzz finds is due to its mutations."""
    code, _, err = cli(["--sweep", _sweep_file(base), "--no-progress", "--jobs", "1"])
    assert code in (0, 1), err
    code, out, err = cli([str(base / "engine.yaml"), "--no-progress", "--check",
                              str(base / "base.lock.json")])
    assert code == 0 and "OK" in out, (out, err)


def _sweep_file(base: Path) -> str:
    (base / "base_sweep.yaml").write_text(_dump_yaml(SWEEP))
    return str(base / "base_sweep.yaml")


# --- issue 23: special outputs, inflated arrays, SIGTERM at random times ----------------------
FUZZ_FEW = settings(max_examples=12, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow,
                                           HealthCheck.function_scoped_fixture])


def _inflate(path: Path, key: str, shape=(65536, 65536)) -> None:
    """Rewrite member ``key`` of an ``.npz`` so that its header declares ``shape`` (32 GiB of
    float64) over a few bytes of data: only a reader that trusts the data before the header
    would allocate it."""
    import zipfile
    with zipfile.ZipFile(path) as z:
        members = {k: z.read(k) for k in z.namelist()}
    members.pop(f"{key}.npy", None)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for k, v in members.items():
            z.writestr(k, v)
        with z.open(f"{key}.npy", "w") as fh:
            np.lib.format.write_array_header_1_0(
                fh, {"descr": "<f8", "fortran_order": False, "shape": shape})
            fh.write(bytes(64))


@FUZZ_FEW
@given(st.data())
def test_fuzz_inflated_matrix_arrays(base, bounded, cli, data):
    from selector.model import load_engine, save_matrices
    save_matrices(load_engine(base / "engine.yaml"), base / "m.npz")
    key = data.draw(st.sampled_from(["D", "B", "C", "E", "variables", "taus", "name", "zzz"]),
                    label="key")
    shape = data.draw(st.sampled_from([(65536, 65536), (1 << 31,), (3, 1 << 30), (0, 1 << 40)]),
                      label="shape")
    _inflate(base / "m.npz", key, shape)
    check_case(bounded, cli, ["show", str(base / "m.npz")])


@FUZZ_FEW
@given(st.data())
def test_fuzz_fifo_outputs(base, bounded, cli, data):
    import os
    option = data.draw(st.sampled_from(["--json", "--lock", "--export", "--plots", "--report"]),
                       label="option")
    import tempfile
    run = Path(tempfile.mkdtemp(dir=base))
    if option in ("--plots", "--report"):
        target = run / "out"
        target.mkdir()
        name = data.draw(st.sampled_from(["gains.png", "report.md", "report.html", "x.svg",
                                          "pareto.png", "notes.txt"]), label="name")
        os.mkfifo(target / name)
    else:
        target = run / ("out.npz" if option == "--export" else "out.json")
        os.mkfifo(target)
    kind, value = bounded(cli, [str(base / "engine.yaml"), "--no-progress", "--time-limit", "5",
                                option, str(target)], seconds=30)
    assert kind == "ok", (kind, value)                  # a FIFO used to block the run
    code, out, err = value
    assert code == 2 and "FIFO" in err and out == "", (code, err)
    assert len([ln for ln in err.splitlines() if ln.strip()]) == 1, err


@pytest.mark.slow
@settings(max_examples=4, deadline=None, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(after=st.floats(0.2, 4.0))
def test_fuzz_sigterm_at_random_times(tmp_path_factory, after):
    import os
    import signal
    import subprocess
    import sys
    import time
    tmp = tmp_path_factory.mktemp("term")
    rep = tmp / "rep"
    temp = tmp / "tmp"
    temp.mkdir()
    root = Path(__file__).resolve().parents[1]
    p = subprocess.Popen([sys.executable, "-m", "selector.cli",
                          str(root / "engines" / "staged_combustion.yaml"), "--spectrum",
                          "--step", "--report", str(rep), "--plots", str(rep), "--no-progress",
                          "-q", "--json", str(tmp / "sel.json")], cwd=root,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                         env=dict(os.environ, TMPDIR=str(temp)))
    time.sleep(after)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    assert p.returncode in (0, 1, 143), (p.returncode, err)
    assert "Traceback" not in err
    if p.returncode == 143:
        assert err.strip().splitlines()[-1] == \
            "select-approximants: terminated (SIGTERM): temporary files removed", err
    files = [x.name for x in rep.iterdir()] if rep.exists() else []
    assert not [x for x in files if x.endswith(".tmp")], files
    assert not [x.name for x in tmp.iterdir() if x.name.endswith(".tmp")]
    assert not list(temp.iterdir()), list(temp.iterdir())
