"""Issue 23: large models in bounded memory and time, and the remaining file, signal and message
faults -- one test per row of the issue's table, through the command line, on files built here.

The numerical checks compare the streamed kernels with independent ones: the dense batched
solve of the whole stack (``linalg.solve`` on ``characteristic_matrix``, the pre-issue path),
and the low-rank QZ evaluator of ``arg det M`` / ``t`` (:class:`LowRank`) for the sparse one.
"""

from __future__ import annotations

import importlib.util
import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from selector import linalg
from selector.analysis.roots.characteristic import LowRank, SparseLU
from selector.model import load_engine, save_matrices
from selector.model.matrices import MAX_ARRAY_BYTES

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
ONE = DATA / "select_one_delay.yaml"
PROG = "select-approximants"

_spec = importlib.util.spec_from_file_location("bench_large", ROOT / "benchmarks" / "bench_large.py")
bench_large = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench_large)


def one_error_line(code, err, expected, *mentions):
    assert code == expected, (code, err)
    assert "Traceback" not in err
    lines = [ln for ln in err.strip().splitlines() if ln.startswith(PROG)]
    assert len(lines) == 1, err
    for m in mentions:
        assert m in lines[0], (m, lines[0])
    return lines[0]


def run(args, env=None, timeout=120):
    """The command line in a child process: (code, stdout, stderr, wall seconds)."""
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "selector.cli", *map(str, args)], cwd=ROOT,
                       capture_output=True, text=True, timeout=timeout,
                       env=dict(os.environ, **(env or {})))
    return p.returncode, p.stdout, p.stderr, time.perf_counter() - t0


@pytest.fixture(scope="module")
def feed150():
    return bench_large.feed_line_engine(150, 20)


# --- memory proportional to the work: the streamed kernels equal the dense ones ----------------
def _grid(eng, n=40):
    s = 2j * np.pi * np.linspace(0.0, 50.0, n)
    return s, np.exp(-s[:, None] * eng.link_tau)


def test_streamed_sparse_solve_equals_the_dense_stack_to_1e12(feed150):
    eng = feed150
    s, f = _grid(eng)
    R = np.concatenate([eng.E, eng.C], axis=1)
    # the pre-issue path: the whole (points, N, N) stack, one batched dense solve
    M = linalg.characteristic_matrix(s, eng.D, eng.B, eng.C, eng.S, f)
    X0, rc0 = linalg.solve(M, np.broadcast_to(R, (s.size,) + R.shape))
    assert linalg.sparse_pattern(eng.D, eng.B, eng.C, eng.S) is not None     # sparse path taken
    X1, rc1 = linalg.solve_characteristic(s, eng.D, eng.B, eng.C, eng.S, f, R)
    with linalg.memory_budget(0.5, sparse=False):              # dense, a few points a block
        assert len(list(linalg.blocks(s.size, 16.0 * eng.n_variables ** 2 * 8))) > 5
        X2, rc2 = linalg.solve_characteristic(s, eng.D, eng.B, eng.C, eng.S, f, R)
    scale = np.abs(X0).max(axis=(1, 2), keepdims=True)
    assert np.abs(X1 - X0).max() / scale.max() < 1e-12
    assert np.all(np.abs(X1 - X0) <= 1e-12 * scale)
    assert np.array_equal(X2, X0) and np.array_equal(rc2, rc0)  # same LU, blocked
    # the condition estimate (Higham) is within a small factor of the exact one
    assert np.all((rc1 > rc0 / 3) & (rc1 < 3 * rc0))
    rows = [3, 7, 149]
    X3, _ = linalg.solve_characteristic(s, eng.D, eng.B, eng.C, eng.S, f, R, rows=rows)
    assert np.array_equal(X3, X1[:, rows])


def test_sparse_det_terms_equal_the_low_rank_evaluator(feed150):
    rng = np.random.default_rng(5)
    s = rng.uniform(-40, 10, 25) + 1j * rng.uniform(0, 500, 25)
    a = SparseLU(feed150)(s, second=True, logabs=True)
    b = LowRank(feed150)(s, second=True, logabs=True)
    for x, y in zip(a[1:3], b[1:3]):                               # t and t'
        assert np.abs(x - y).max() <= 1e-10 * np.abs(y).max()
    dphase = np.angle(np.exp(1j * (a[0] - b[0])))                  # arg det up to a constant
    assert np.ptp(dphase) < 1e-9
    assert np.ptp(a[3] - b[3]) < 1e-9                              # log|det| up to a constant


def test_the_reference_solve_of_500_variables_fits_a_small_address_space(bounded):
    """The issue's 500-variable engine needed a (747, 500, 500) stack (2.78 GiB) before the
    search; streamed, the whole grid's solve runs in 300 MB more than the interpreter's."""
    from selector.selection.evaluate import band_grid, reference_solve

    def case():
        eng = bench_large.feed_line_engine(500, 30)
        f = band_grid(50.0)
        rows = np.unique(np.r_[eng.link_variable_index, [eng.variables.index(c.output)
                                                         for c in eng.channels.values()]])
        XP = reference_solve(eng, f, rows=rows)
        return XP.shape, bool(np.isfinite(XP).all())
    kind, value = bounded(case, seconds=120, memory=300 << 20)
    assert kind == "ok", (kind, value)
    assert value == ((747, 36, 31), True)


# --- the table of the issue, through the command line ----------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("n, delays", [(500, 30), (150, 30)])
def test_large_engines_within_the_time_limit_and_1_gb(tmp_path, n, delays):
    eng = bench_large.feed_line_engine(n, delays)
    path = save_matrices(eng, tmp_path / f"feed_{n}.npz")
    code0, _, err0, setup = run([ONE, "--time-limit", "1", "--no-progress"])
    assert code0 == 0, err0
    limit = 10.0
    cmd = [sys.executable, "-m", "selector.cli", path, "--time-limit", f"{limit:g}", "-v",
           "--no-progress"]
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    err = p.stderr.read().decode()
    assert os.waitstatus_to_exitcode(status) in (0, 1), err
    assert wall <= 1.5 * limit + setup, (wall, setup, err)
    assert usage.ru_maxrss * 1024 < 1 << 30, usage.ru_maxrss
    for phase in ("problem", "search", "stability verdict", "comparisons"):
        assert f"time: {phase}" in err, err


@pytest.mark.slow
def test_exhaustive_search_shares_the_time_limit():
    code0, _, err0, setup = run([ONE, "--time-limit", "1", "--no-progress"])
    code, out, err, wall = run([ROOT / "engines" / "multi_chamber.yaml", "--exhaustive",
                                "--time-limit", "5", "--no-progress", "-v"])
    assert code in (0, 1), err
    assert wall <= 1.5 * 5 + setup, (wall, setup)       # was 17.2 s
    assert "search stopped at the time limit of 5 s" in err


def _inflated_npz(path: Path, n: int = 4096):
    """A valid engine file whose D.npy declares (n, n) zeros: ~130 KB compressed, 128 MiB
    inflated (n = 4096)."""
    save_matrices(load_engine(ONE), path)
    with zipfile.ZipFile(path) as z:
        members = {k: z.read(k) for k in z.namelist() if k != "D.npy"}
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as z:
        for k, v in members.items():
            z.writestr(k, v)
        with z.open("D.npy", "w", force_zip64=True) as fh:
            np.lib.format.write_array_header_1_0(
                fh, {"descr": "<f8", "fortran_order": False, "shape": (n, n)})
            row = bytes(8 * n)
            for _ in range(n):
                fh.write(row)
    return path


def test_an_inflating_npz_member_is_refused_from_its_header(tmp_path, bounded, cli):
    f = _inflated_npz(tmp_path / "bomb.npz")
    assert f.stat().st_size < 2 << 20
    kind, value = bounded(cli, ["show", str(f)], seconds=20, memory=64 << 20)
    assert kind == "ok", (kind, value)
    code, _, err = value
    one_error_line(code, err, 2, "bomb.npz", "'D' has shape (4096, 4096), expected (")


def test_an_inflating_mat_variable_is_refused_from_its_header(tmp_path, bounded, cli):
    from scipy.io import savemat
    f = tmp_path / "bomb.mat"
    eng = load_engine(ONE)
    save_matrices(eng, f)
    from scipy.io import loadmat
    data = {k: v for k, v in loadmat(str(f)).items() if not k.startswith("__")}
    data["name"] = np.zeros((3000, 3000))       # a 'name' of 72 MB (compressed to kilobytes)
    savemat(str(f), data, do_compression=True)
    assert f.stat().st_size < 2 << 20
    kind, value = bounded(cli, ["show", str(f)], seconds=20, memory=64 << 20)
    assert kind == "ok", (kind, value)
    code, _, err = value
    one_error_line(code, err, 2, "bomb.mat", "'name' declares shape (3000, 3000)",
                   f"{MAX_ARRAY_BYTES >> 20} MiB")


@pytest.mark.parametrize("where", ["json", "plots", "report"])
def test_a_fifo_output_is_refused_before_the_work(tmp_path, bounded, cli, where):
    if where == "json":
        target = tmp_path / "out.json"
        args = ["--json", target]
    else:
        d = tmp_path / where
        d.mkdir()
        target = d / ("gains.png" if where == "plots" else "report.html")
        args = [f"--{where}", d]
    os.mkfifo(target)
    kind, value = bounded(cli, [str(ONE), "--no-progress", *map(str, args)], seconds=20)
    assert kind == "ok", (kind, value)            # it used to block on the FIFO until killed
    code, out, err = value
    one_error_line(code, err, 2, "FIFO", target.name)
    assert out == ""                               # refused before the work


def test_a_character_device_in_the_report_directory_is_refused(tmp_path, cli):
    d = tmp_path / "report"
    d.mkdir()
    dev = d / "report.html"
    try:
        os.mknod(dev, 0o666 | 0o020000, os.makedev(1, 7))          # /dev/full's numbers
    except (PermissionError, OSError) as exc:
        pytest.skip(f"cannot create a device node here: {exc}")
    code, out, err = cli([str(ONE), "--no-progress", "--report", str(d)])
    one_error_line(code, err, 2, "report.html", "character device")
    assert out == "" and os.path.exists(dev) and not (d / "gains.png").exists()


def _terminate(args, after: float, tmp: Path):
    """Start the command line, SIGTERM it ``after`` seconds later: (code, stderr)."""
    env = dict(os.environ, TMPDIR=str(tmp))
    p = subprocess.Popen([sys.executable, "-m", "selector.cli", *map(str, args)], cwd=ROOT,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env, text=True)
    time.sleep(after)
    assert p.poll() is None, "the run ended before the signal"
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    return p.returncode, err


@pytest.mark.slow
@pytest.mark.parametrize("after", [2.5, 3.5])   # the command returns at ~4.7 s here
def test_sigterm_during_a_report_leaves_no_temporary_file(tmp_path, after):
    rep, tmp = tmp_path / "rep", tmp_path / "tmp"
    tmp.mkdir()
    code, err = _terminate([ROOT / "engines" / "staged_combustion.yaml", "--spectrum", "--step",
                            "--report", rep, "--plots", rep, "--no-progress", "-q"], after, tmp)
    one_error_line(code, err, 143, "terminated (SIGTERM)")
    left = [p.name for p in rep.iterdir()] if rep.exists() else []
    assert not [n for n in left if n.endswith(".tmp")], left
    assert not list(tmp.iterdir())


@pytest.mark.slow
def test_sigterm_during_a_sweep_removes_the_cache_and_stops_the_workers(tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    code, err = _terminate(["--sweep", ROOT / "engines" / "sweeps" / "staged_throttle.yaml",
                            "--jobs", "2", "--no-progress"], 6.0, tmp)
    one_error_line(code, err, 143, "terminated (SIGTERM)")
    assert "leaked" not in err and "semlock" not in err, err
    assert not list(tmp.iterdir()), list(tmp.iterdir())      # no selector-cache-* left


@pytest.mark.slow
def test_a_large_file_without_aliases_is_not_called_an_alias_bomb(tmp_path, cli):
    f = tmp_path / "big.yaml"
    names = ", ".join(f"v{i}" for i in range(1_100_000))       # 1.1 million values, no alias
    f.write_text(f"name: big\nvariables: [{names}]\n")
    code, _, err = cli(["show", str(f)])
    line = one_error_line(code, err, 2, "big.yaml")
    assert "alias" not in line


def test_aliases_are_counted_not_nodes(monkeypatch):
    from selector.errors import ModelError
    from selector.model import yaml_file
    monkeypatch.setattr(yaml_file, "MAX_DOCUMENT_VALUES", 1000)
    # 3,000 values written out, no alias: not refused by the alias check
    doc = yaml_file.load_document("a: [" + ",".join(["1"] * 3000) + "]\n", "d.yaml")
    assert len(doc["a"]) == 3000
    # an anchor of 600 values used twice: the aliases add 2 x 601 = 1,202 values > 1,000
    text = "a: &x [" + ",".join(["1"] * 600) + "]\nb: *x\nc: *x\n"
    with pytest.raises(ModelError, match="aliases expand to more than 1,000 values"):
        yaml_file.load_document(text, "d.yaml")
    # used once: 601 added values, allowed
    assert yaml_file.load_document("a: &x [" + ",".join(["1"] * 600) + "]\nb: *x\n",
                                   "d.yaml")["b"] == [1] * 600


ZERO = """\
name: zero
delays: {tau: 0.005}
variables: [x, y]
inputs: [u]
equations:
  ex: "0.01 * der(x) + x = 0.5 * x(t - tau) + u"
  ey: "0.02 * der(y) + y = 0.1 * x(t - tau)"
  ez: "0.03 * der(z) + z = 0"
channels:
  W: {output: x, input: u}
  Z: {output: z, input: u}
selection: {fmax: 50, tolerance: 0.05}
"""


@pytest.mark.parametrize("floor", [[], ["--floor", "0.1"]])
def test_an_identically_zero_channel_is_bad_input_naming_it(tmp_path, cli, floor):
    f = tmp_path / "zero.yaml"
    f.write_text(ZERO.replace("variables: [x, y]", "variables: [x, y, z]"))
    code, _, err = cli([str(f), "--no-progress", *floor])
    line = one_error_line(code, err, 2, "channel 'Z'", "identically zero",
                          "does not reach its output")
    assert "--floor" not in line and "floor" not in line


def test_t_end_below_the_smallest_step_is_refused_naming_the_flag(cli):
    code, _, err = cli([str(DATA / "chugging.yaml"), "--no-progress", "--step",
                        "--t-end", "1e-300"])
    line = one_error_line(code, err, 2, "--t-end 1e-300 s is too short", "smallest step")
    assert "longer than a delay" not in line


def test_t_end_beyond_the_work_cap_is_refused_before_the_search(cli):
    """--t-end 1e9 ran the whole search, then failed naming "max_steps" (a review).  The
    integrator's steps are at most a quarter of the shortest delay: 200,000 of them end at
    50,000 x tau_min."""
    from selector.model import load_engine
    tau_min = float(load_engine(DATA / "chugging.yaml").link_tau.min())
    code, out, err = cli([str(DATA / "chugging.yaml"), "--no-progress", "--step",
                          "--t-end", "1e9"])
    one_error_line(code, err, 2, "--t-end 1e+09 s is too long",
                   f"give --t-end <= {50_000 * tau_min:.3g} s")
    assert out == ""                                  # refused before any selection


def test_a_default_end_time_beyond_the_work_cap_is_refused_before_the_search(tmp_path, cli):
    """Delays of 1 us and 0.1 s: the responses need 5 x 0.1 s (or 5/fmax = 1 s), the work cap
    reaches 200,000 x 1 us / 4 = 0.05 s; --step without --t-end failed after the search (a
    review)."""
    f = tmp_path / "wide.yaml"
    f.write_text("name: wide\ndelays: {a: 1.0e-6, b: 0.1}\nvariables: [x, y]\ninputs: [u]\n"
                 "equations:\n  e1: \"der(x) = -x + 0.3*y(t - a) + u\"\n"
                 "  e2: \"der(y) = -y + 0.3*x(t - b)\"\nchannels:\n  W: {output: y, input: u}\n"
                 "selection: {fmax: 5}\n")
    code, out, err = cli([str(f), "--no-progress", "--step"])
    one_error_line(code, err, 2, "--step: this engine's step responses need an end time of at "
                   "least 1 s", "beyond the 0.05 s the integrator's work cap reaches")
    assert out == ""


def test_control_characters_are_escaped_in_messages(tmp_path, cli):
    f = tmp_path / "esc.yaml"
    text = (DATA / "select_one_delay.yaml").read_text()
    f.write_text("name: esc\nvariables: [x]\nequations:\n  \"e\\e]0;owned\\a\": \"x = y\"\n")
    code, _, err = cli([str(f), "--no-progress"])
    assert "\x1b" not in err and "\x07" not in err, repr(err)
    line = one_error_line(code, err, 2)
    assert "\\x1b]0;owned\\x07" in line or "\\x1b" in line, line
    g = tmp_path / "two\nlines.yaml"
    g.write_text(text.replace("name:", "name: x\nnot_a_key: 1\nname_:", 1))
    code, _, err = cli([str(g), "--no-progress"])
    line = one_error_line(code, err, 2, "two\\nlines.yaml")
    assert len(err.strip().splitlines()) == 1, err
