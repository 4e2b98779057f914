"""Hardening (the review of "never a traceback"): every example of the issue, and its class, ends
in a one-line error with the exit code of its kind, or in a sane answer.

Exit codes: 0 ok, 1 infeasible / lock check failed, 2 bad input, 3 numerical trouble, 4 internal
error.  Cases that used to allocate gigabytes or run for minutes run in a forked child with a
memory and a time limit (``bounded`` fixture, tests/conftest.py), so a regression fails the test
instead of the machine.
"""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from selector.errors import ClusterError, InputError, ModelError
from selector.files import atomic_output, check_output_dir, check_output_path, write_text
from selector.model import load_engine, save_matrices
from selector.model.checks import BAND_LIMIT, check_delay_band, check_regular

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
ONE = DATA / "select_one_delay.yaml"
TWO = DATA / "select_two_delays.yaml"
GG = ROOT / "engines" / "gas_generator.yaml"
GG_LOCK = ROOT / "tests" / "data" / "gas_generator.v1.lock.json"   # format 1, as results/ had it
PROG = "select-approximants: error:"


def one_line(code, out, err, expected_code=2, *mentions):
    """The run ended with ``expected_code`` and exactly one error line that names ``mentions``."""
    assert code == expected_code, (code, err)
    assert "Traceback" not in err
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, lines
    assert lines[0].startswith(PROG) or lines[0].startswith("select-approximants"), lines[0]
    for m in mentions:
        assert m in lines[0], (m, lines[0])
    return lines[0]


def engine_text(path=ONE, **replace) -> str:
    text = Path(path).read_text()
    for old, new in replace.items():
        assert old in text, old
        text = text.replace(old, new)
    return text


@pytest.fixture
def write(tmp_path):
    def _write(name, text):
        p = tmp_path / name
        p.write_bytes(text) if isinstance(text, bytes) else p.write_text(text)
        return str(p)
    return _write


# --- unvalidated structure outside the equations ----------------------------------------------
@pytest.mark.parametrize("paths", ["{duct: [[tau]]}", "{duct: [{a: tau}]}", "{duct: [7]}",
                                   "{duct: [tau, [tau]]}"])
@pytest.mark.parametrize("command", ["show", "select"])
def test_nested_gas_paths(write, cli, paths, command):
    # gas_paths: {g: [[tau]]} used to end in 'TypeError: unhashable type'
    f = write("g.yaml", engine_text(**{"gas_paths:\n  duct: [tau]": f"gas_paths: {paths}"}))
    argv = ["show", f] if command == "show" else [f, "--no-progress"]
    one_line(*cli(argv), 2, f, "gas_paths.duct")


@pytest.mark.parametrize("entry, field", [
    ("floor: abc", "floor"), ("max_order: .inf", "max_order"), ("max_order: abc", "max_order"),
    ("max_order: [1]", "max_order"), ("families: 5", "families"), ("families: true", "families"),
    ("per_link: 'false'", "per_link"), ("metric: 2", "metric"), ("bogus: 1", "bogus")])
def test_selection_block_is_checked_at_load_time(write, cli, entry, field):
    """Each used to pass the loader and fail deep inside the search; `show` accepted them."""
    f = write("s.yaml", engine_text(**{"tolerance: 0.05}": f"tolerance: 0.05, {entry}}}"}))
    with pytest.raises(ModelError, match=f"selection.{field}"):
        load_engine(f)
    for argv in (["show", f], [f, "--no-progress"]):
        one_line(*cli(argv), 2, f, f"selection.{field}")


def test_matrix_file_selection_block_is_checked(tmp_path):
    eng = load_engine(ONE)
    p = save_matrices(eng, tmp_path / "m.npz")
    with np.load(p) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["selection"] = np.array(json.dumps({"fmax": 50, "max_order": 2.9}))
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(ModelError, match="selection.max_order"):
        load_engine(tmp_path / "bad.npz")
    arrays["selection"] = np.array("[" * 100000 + "]" * 100000)
    np.savez(tmp_path / "deep.npz", **arrays)
    with pytest.raises(ModelError, match="selection"):
        load_engine(tmp_path / "deep.npz")
    arrays.pop("selection")
    arrays["D"] = np.array([[0.0, 0.0], [0.0, 0.0]], dtype=complex) + 1j
    np.savez(tmp_path / "complex.npz", **arrays)
    with pytest.raises(ModelError, match="'D' is not a real matrix"):
        load_engine(tmp_path / "complex.npz")         # used to drop the imaginary part


# --- constants that overflow when combined -----------------------------------------------------
@pytest.mark.parametrize("equation, term", [
    ('"y = 1e308 * 10 * x(t - tau)"', "1e308 * 10"),       # inf reached the SVD before
    ('"y = x(t - tau) / (1e308 * 10)"', "1e308 * 10"),     # silently a zero coefficient
    ('"y = 1e200 * 1e200 * x(t - tau) - 1e200 * 1e200 * x(t - tau)"', "1e200 * 1e200"),
])
def test_overflowing_constants(write, cli, equation, term):
    f = write("o.yaml", engine_text(**{'"y = x(t - tau)"': equation}))
    line = one_line(*cli(["show", f]), 2, f, "equation 'delay'", "not finite")
    assert term in line


def test_coefficients_beyond_the_limit(write, tmp_path):
    f = write("big.yaml", engine_text(**{'"y = x(t - tau)"': '"y = 1e150 * x(t - tau)"'}))
    with pytest.raises(ModelError, match=r"equation 'delay': term 'x\(t - tau\)'.*out of range"):
        load_engine(f)
    eng = load_engine(ONE)
    p = save_matrices(eng, tmp_path / "m.npz")
    with np.load(p) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["B"] = arrays["B"] * 1e300
    np.savez(tmp_path / "big.npz", **arrays)
    with pytest.raises(ModelError, match="out of range"):
        load_engine(tmp_path / "big.npz")


# --- YAML alias bombs --------------------------------------------------------------------------
def _bomb(levels=9, width=9) -> str:
    """Nested anchors: ``a{levels}`` stands for ``width ** (levels + 1)`` strings (3.5e9)."""
    lines = [f"  a0: &a0 [{','.join(['x'] * width)}]"]
    lines += [f"  a{i}: &a{i} [{','.join([f'*a{i - 1}'] * width)}]" for i in range(1, levels + 1)]
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("where", ["parameters: {k: *a9}", "variables: *a9",
                                   "gas_paths: {g: *a9}", "equations: {e: *a9}",
                                   "channels: {W: *a9}"])
def test_alias_bomb_engine(write, cli, bounded, where):
    """A 525-byte file whose aliases stand for 3.5e9 strings: 54 s and a MemoryError before
    (the value was expanded by a {value!r}); now refused before it is built or walked."""
    text = "name: bomb\nanchors:\n" + _bomb() + where + "\n"
    assert len(text) < 700
    f = write("bomb.yaml", text)
    kind, value = bounded(cli, ["show", f], seconds=20, memory=512 << 20)
    assert kind == "ok", (kind, value)
    one_line(*value, 2, f, "alias")


def test_alias_bomb_sweep_and_recursive_alias(write, cli, bounded, tmp_path):
    write("one.yaml", ONE.read_text())
    f = write("sw.yaml", "engine: one.yaml\nx-anchors:\n" + _bomb() + "delays: {tau: *a9}\n")
    kind, value = bounded(cli, ["--sweep", f, "--no-progress"], seconds=20, memory=512 << 20)
    assert kind == "ok", (kind, value)
    one_line(*value, 2, f, "alias")
    f = write("rec.yaml", "name: r\nvariables: &v [x, *v]\n")
    one_line(*cli(["show", f]), 2, f, "recursive alias")


@pytest.mark.parametrize("text, fragment", [
    ("name: x\nparameters: {k: " + "9" * 5000 + "}\n", "cannot read the YAML document"),
    ("name: x\nvariables: " + "[" * 100000 + "]" * 100000 + "\n", "YAML"),
    (b"name: x\n\xff\xfe\n", "not UTF-8 text (byte 0xff"),
    ("name: x\nname: y\n", "duplicate key 'name'"),
])
def test_unreadable_engine_documents(write, cli, text, fragment):
    f = write("bad.yaml", text)
    one_line(*cli(["show", f]), 2, f, fragment)


# --- names: NFKC, as ast sees them -------------------------------------------------------------
def test_fullwidth_names_are_the_names_ast_sees(write):
    """`variables: [Ｇ220]` used consistently was rejected as "unknown variable 'G220'"."""
    text = engine_text(**{"variables: [x, y]": "variables: [Ｇ220, y]",
                          '"x = u"': '"Ｇ220 = u"', '"y = x(t - tau)"': '"y = Ｇ220(t - tau)"',
                          "output: y": "output: y", "duct: [tau]": "duct: [ｔａｕ]"})
    eng = load_engine(write("fw.yaml", text))
    assert eng.variables == ("G220", "y") and eng.gas_paths["duct"] == ("tau",)
    # the same model written in ASCII is the same model
    ascii_eng = load_engine(write("ascii.yaml", text.replace("Ｇ220", "G220")
                                  .replace("ｔａｕ", "tau")))
    np.testing.assert_array_equal(eng.characteristic_matrix(2j), ascii_eng.characteristic_matrix(2j))
    with pytest.raises(ModelError, match="duplicate name 'G220'"):
        load_engine(write("dup.yaml", text.replace("[Ｇ220, y]", "[Ｇ220, G220, y]")))


def test_fullwidth_names_in_a_sweep(write):
    from selector.batch.sweep import read_sweep
    write("lag.yaml", engine_text(GG))
    sw = read_sweep(write("sw.yaml", "engine: lag.yaml\nparameters: {ｋＲＴＶ: [150.0, 170.0]}\n"
                                     "delays: {ｔａｕ２２: [0.01]}\n"))
    assert [v.parameters for v in sw.variants] == [{"kRTV": 150.0}, {"kRTV": 170.0}]
    assert sw.variants[0].delays == {"tau22": 0.01}


# --- regularity: a check whose cost grows gently ---------------------------------------------
def chain_model(n: int, *, short: bool = False) -> str:
    """A chain of ``n`` first-order lags ``0.01 x_i' + x_i = x_{i-1}`` with a delay every 500
    links and an algebraic mixing row every 700.  ``short``: the last three equations involve
    only the two variables ``x_{n-3}``, ``x_{n-2}`` (and ``x_{n-1}`` appears with ``x_{n-4}`` in
    equation ``n-4`` only): structurally singular, though every variable appears."""
    lines = [f"name: chain{n}", "delays: {tau: 0.003, tau2: 0.01}",
             "variables: [" + ", ".join(f"x{i}" for i in range(n)) + "]", "inputs: [u]",
             "equations:", '  e0: "0.01 * der(x0) + x0 = u"']
    for i in range(1, n):
        if i % 500 == 1:
            lines.append(f'  e{i}: "0.01 * der(x{i}) + x{i} = x{i - 1}(t - tau)"')
        elif i % 700 == 3:
            lines.append(f'  e{i}: "x{i} = 0.5 * x{i - 1} + 0.5 * x{i - 2}(t - tau2)"')
        else:
            lines.append(f'  e{i}: "0.01 * der(x{i}) + x{i} = x{i - 1}"')
    if short:
        a, b, c, d = (f"x{n - k}" for k in (4, 3, 2, 1))
        lines[-4:] = [f'  e{n - 4}: "0.01 * der({a}) + {a} + {d} = x{n - 5}"',
                      f'  e{n - 3}: "{b} = 2 * {c}"',
                      f'  e{n - 2}: "der({c}) + {c} = {b}"',
                      f'  e{n - 1}: "{c} = 3 * {b}"']
    lines += ["channels:", f"  W: {{output: x{n - 2}, input: u}}", "selection: {fmax: 50}"]
    return "\n".join(lines) + "\n"


def _load_chain(path):
    eng = load_engine(path)
    return eng.n_variables, eng.n_links


def test_three_thousand_variable_chain_loads_in_bounded_time_and_memory(write, bounded):
    """`show` on this model took 273 s and 3 GB (four dense complex SVDs of 3000 x 3000);
    the sparse check needs neither (limits: 90 s on a loaded 2-core machine, 700 MB)."""
    f = write("chain.yaml", chain_model(3000))
    kind, value = bounded(_load_chain, f, seconds=90, memory=700 << 20)
    assert kind == "ok", (kind, value)
    assert value == (3000, 11)       # tau at i = 1, 501 .. 2501 (6), tau2 at i = 3, 703 .. 2803 (5)


def _delayed_chain(n: int) -> str:
    """``n`` first-order stages, each fed by the one before it delayed: ``n - 1`` delay links."""
    eqs = ['  e0: "der(x0) = -x0 + u"'] + [f'  e{i}: "der(x{i}) = -x{i} + 0.5*x{i - 1}(t - tau)"'
                                          for i in range(1, n)]
    return "\n".join(["name: delayed-chain", "delays: {tau: 0.001}",
                      f"variables: [{', '.join(f'x{i}' for i in range(n))}]", "inputs: [u]",
                      "equations:", *eqs, "channels:", f"  W: {{output: x{n - 1}, input: u}}",
                      "selection: {fmax: 50}"]) + "\n"


def test_a_model_whose_tables_cannot_be_held_is_refused_before_they_are_made(write, cli,
                                                                            monkeypatch):
    """3,000 stages with 2,999 delay links ended in exit 4, MemoryError (100 GiB) (a review):
    the evaluator's tables are quadratic in the links and kept whole.  Here 299 links need
    16 B x 747 frequencies x (300 rows x 300 columns + 299 x (299 + 2 x 1 channel)) = 2.0 GiB,
    more than a 1 GiB machine has."""
    import selector.linalg
    monkeypatch.setattr(selector.linalg, "physical_memory", lambda: 1 << 30)
    f = write("chain.yaml", _delayed_chain(300))
    line = one_line(*cli([f, "--no-progress"]), 2, "scoring 299 delay links needs 2 GiB",
                    "747 frequencies x 300 rows x 300 columns", "than the 1 GiB of memory")
    assert line.startswith("select-approximants: error: ")
    from selector.selection.evaluate import _check_tables_fit
    monkeypatch.setattr(selector.linalg, "physical_memory", lambda: 3 << 30)
    _check_tables_fit(load_engine(f), 747, 300)              # 2 GiB fit in 3


def test_defects_of_a_large_model_are_named(write):
    with pytest.raises(ModelError, match=r"the 3 equations e2997, e2998, e2999 involve only the "
                                         r"2 variable\(s\) x2997, x2998"):
        load_engine(write("short.yaml", chain_model(3000, short=True)))


def _dense_singular(eng, rtol=1e-11) -> bool:
    """The old criterion, by dense SVD (an independent method): singular at all test points."""
    rng = np.random.default_rng(5)
    for s in rng.uniform(0.1, 100, 3) * np.exp(1j * rng.uniform(0.2, 1.4, 3)):
        sv = np.linalg.svd(eng.characteristic_matrix(s), compute_uv=False)
        if sv[-1] > rtol * sv[0]:
            return False
    return True


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(2, 5), st.data())
def test_regularity_agrees_with_dense_svd(n, data):
    """Random small models, some made singular on purpose (a row a combination of others):
    the sparse check raises exactly when the dense SVD finds M(s) singular."""
    coef = st.sampled_from([0.0, 0.0, 1.0, -2.0, 0.5, 3.0])
    D = np.array(data.draw(st.lists(coef, min_size=n * n, max_size=n * n))).reshape(n, n)
    B = np.array(data.draw(st.lists(coef, min_size=n * n, max_size=n * n))).reshape(n, n)
    C = np.array(data.draw(st.lists(coef, min_size=n, max_size=n))).reshape(n, 1)
    if data.draw(st.booleans()):
        w = np.array(data.draw(st.lists(coef, min_size=n - 1, max_size=n - 1)))
        D[-1], B[-1], C[-1] = w @ D[:-1], w @ B[:-1], w @ C[:-1]
    names = [f"x{i}" for i in range(n)]
    from selector.model import Engine
    eng = Engine(name="r", variables=names, inputs=["u"], equations=[f"e{i}" for i in range(n)],
                 D=D, B=B, C=C, E=np.ones((n, 1)), links=[("x0", "tau")], delays={"tau": 0.01})
    try:
        check_regular(eng)
        regular = True
    except ModelError as exc:
        assert "\n" not in str(exc)
        regular = False
    assert regular == (not _dense_singular(eng))


# --- delays the band cannot resolve ------------------------------------------------------------
def test_delay_band_limit(write, cli):
    eng = load_engine(ONE)
    fmax = 50.0
    ok = BAND_LIMIT * 0.999 / (2 * np.pi * fmax)
    check_delay_band(eng.with_delays(tau=ok), fmax)
    with pytest.raises(ModelError, match="delays.tau"):
        check_delay_band(eng.with_delays(tau=ok * 1.01 / 0.999), fmax)
    # a delay of 1e300 s was searched for 83 s without a word
    f = write("long.yaml", engine_text(**{"tau: 0.002 ": "tau: 1e300 "}))
    one_line(*cli([f, "--no-progress"]), 2, f, "delay 'tau'", "2 pi fmax tau")
    # a band given on the command line is the band's fault (it blamed the delay: a review),
    # naming the highest band this engine allows, BAND_LIMIT / (2 pi tau_max)
    g = write("gg.yaml", (ROOT / "engines" / "gas_generator.yaml").read_text())
    highest = BAND_LIMIT / (2 * np.pi * max(load_engine(g).delays.values()))
    for argv in ([g], ["map", g, "--x", "tau22:80%:120%:3", "--y", "tau22r:80%:120%:3"], [g, g]):
        line = one_line(*cli([*argv, "--fmax", f"{1.01 * highest:.6g}", "--no-progress"]), 2,
                        "fmax: ", f"at most {highest:.4g} Hz for this engine")
        assert "field 'delays" not in line and ("--fmax: " in line or len(argv) == 2)


# --- lock files ----------------------------------------------------------------------------------
def _lock_variant(tmp_path, change=None, text=None) -> str:
    d = json.loads(GG_LOCK.read_text())
    if change:
        change(d)
    p = tmp_path / "l.json"
    if text is not None:
        p.write_bytes(text) if isinstance(text, bytes) else p.write_text(text)
    else:
        p.write_text(json.dumps(d))
    return str(p)


def _set(**kv):
    return lambda d: d.update(kv)


def _approx(d):
    d["approximants"] = {"tau22": {"name": "Pi2,2", "family": "B", "num": [1], "den": [1, 1]}}


BAD_LOCKS = [
    (None, b'{"format": "\xff\xfe"}', "not UTF-8"),
    (None, "[" * 100000 + "]" * 100000, "nested too deeply"),
    (_set(added_states=0), None, None),         # placeholder replaced below (digits)
    (_set(per_link="false"), None, "per_link"),
    (_set(max_order=2.9), None, "max_order"),
    (_set(families={"P": 1}), None, "families"),
    (_set(selection={"bogus": 1}), None, "selection.bogus"),
    (_set(zzz=1), None, "zzz: unknown key"),
    (_set(tolerance=float("nan")), None, "NaN"),
    (_set(max_error=0.02), None, "max_error"),                 # not the recorded maximum
    (_set(max_error=0.5), None, "max_error"),                  # above the tolerance
    (_set(added_states=-1), None, "added_states"),
    (_set(engine=["x"]), None, "engine"),
    (_set(gain_error={}), None, "gain_error"),
    (_set(gain_error={"W_GO": {"max": 0.035, "at_hz": 1e9}}), None, "at_hz"),
    (_set(selection={"tau22": "XYZ", "tau22r": "P2,2"}), None, "selection.tau22"),
    (_approx, None, "approximants.tau22"),
    (lambda d: d.update(approximants={"nope": {}}), None, "approximants.nope"),
    (lambda d: d.update(selection={"tau22": "B1,2@0.6", "tau22r": "P2,2"},
                        approximants={"tau22": {"name": "B1,2@0.6", "family": "B",
                                                "num": [1.0] * 99, "den": [1.0, 1.0]}}),
     None, "approximants.tau22.num"),
    (lambda d: d.pop("gain_error"), None, "lacks key 'gain_error'"),
]
BAD_LOCKS[2] = (None, GG_LOCK.read_text().replace('"added_states": 6',
                                                  '"added_states": ' + "9" * 5000), "digits")


@pytest.mark.parametrize("change, text, fragment", BAD_LOCKS)
def test_corrupt_lock_files(tmp_path, cli, change, text, fragment):
    lock = _lock_variant(tmp_path, change, text)
    one_line(*cli([str(GG), "--no-progress", "--check", lock]), 2, lock, fragment)


def test_zeroed_recorded_errors_fail_the_check(tmp_path, cli):
    """Recorded errors were never compared: zeroing them passed the gate.  On the engine file
    the lock was written from (same SHA-256) they must reproduce: 'the scoring changed'."""
    lock = tmp_path / "gg.lock.json"
    assert cli([str(GG), "--no-progress", "--lock", str(lock)])[0] == 0
    d = json.loads(lock.read_text())
    d["max_error"] = 0.0
    for v in d["gain_error"].values():
        v["max"] = 0.0
    lock.write_text(json.dumps(d))
    code, out, err = cli([str(GG), "--no-progress", "--check", str(lock)])
    assert code == 1 and "the scoring changed" in out and "W_GO 0.00 % -> " in out
    # a lock without provenance (format 1) cannot tell: the drift is a note
    def zero(d):
        d["max_error"] = 0.0
        for v in d["gain_error"].values():
            v["max"] = 0.0
    code, out, err = cli([str(GG), "--no-progress", "--check", _lock_variant(tmp_path, zero)])
    assert code == 0 and "gain errors since the lock was written" in err
    # the untouched lock still passes: its errors reproduce
    code, out, _ = cli([str(GG), "--no-progress", "--check", str(GG_LOCK)])
    assert code == 0 and "OK" in out


def test_channels_of_the_lock_must_be_the_models(tmp_path, cli):
    def rename(d):
        d["gain_error"]["W_other"] = d["gain_error"].pop("W_GF")
    code, out, _ = cli([str(GG), "--no-progress", "--check", _lock_variant(tmp_path, rename)])
    assert code == 1 and "records the channels" in out


# --- sweep sizes, checked before allocating ----------------------------------------------------
def _read_sweep(path):
    from selector.batch.sweep import read_sweep
    try:
        read_sweep(path)
    except InputError as exc:
        return str(exc)
    return None


@pytest.mark.parametrize("spec, key", [
    ("delays: {tau: {start: 0.001, stop: 0.003, num: 1000000000}}", "delays.tau.num"),
    ("delays: {tau: {percent: 10, num: 1000000000}}", "delays.tau.num"),
    ("combine: random\nsamples: 1000000000\ndelays: {tau: {percent: 10}}", "samples"),
    ("delays: {tau: {start: 0.001, stop: 0.003, num: " + "9" * 400 + "}}", "delays.tau.num"),
])
def test_sweep_sizes_are_checked_before_allocating(write, bounded, spec, key):
    """num: 1000000000 allocated 7.45 GiB in np.linspace before the variant limit was checked;
    under a 300 MB limit the child would die."""
    write("one.yaml", ONE.read_text())
    f = write("sw.yaml", "engine: one.yaml\n" + spec + "\n")
    kind, msg = bounded(_read_sweep, f, seconds=30, memory=300 << 20)
    assert kind == "ok" and msg is not None, (kind, msg)
    assert f in msg and f"key '{key}'" in msg and "\n" not in msg


# --- output faults ---------------------------------------------------------------------------
def _is_char_device(path) -> bool:
    return stat.S_ISCHR(os.stat(path).st_mode)


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
@pytest.mark.parametrize("option", ["--json", "--lock"])
def test_output_to_a_full_device(cli, option):
    # a device other than the null device is refused before the work (issue 23: it used to be
    # written through), and never replaced by a rename
    assert _is_char_device("/dev/full")
    one_line(*cli([str(ONE), "--no-progress", option, "/dev/full"]), 2, "/dev/full",
             "character device")
    assert _is_char_device("/dev/full")


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_batch_csv_to_a_full_device(write, cli):
    write("one.yaml", ONE.read_text())
    f = write("sw.yaml", "engine: one.yaml\ndelays: {tau: [0.001, 0.002]}\n")
    one_line(*cli(["--sweep", f, "--no-progress", "--jobs", "1", "--csv", "/dev/full"]), 2,
             "/dev/full")
    assert _is_char_device("/dev/full")


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
@pytest.mark.parametrize("command", [["show", str(GG)], [str(ONE), "--no-progress"]])
def test_stdout_to_a_full_device(command):
    with open("/dev/full", "w") as full:
        p = subprocess.run([sys.executable, "-m", "selector.cli", *command], stdout=full,
                           stderr=subprocess.PIPE, text=True, timeout=120, cwd=ROOT)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert p.stderr.strip().splitlines() == [f"{PROG} cannot write to standard output: No "
                                             "space left on device"]


def test_stdout_closed_early_is_quiet():
    p = subprocess.Popen([sys.executable, "-m", "selector.cli", "show",
                          str(ROOT / "engines" / "staged_combustion.yaml")],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT)
    p.stdout.close()                               # like `| head -0`
    err = p.stderr.read().decode()
    assert p.wait(timeout=120) == 141 and err == ""


def test_output_paths_are_checked_before_the_search(tmp_path, cli):
    (tmp_path / "afile").write_text("x")
    for option, path in (("--json", tmp_path / "afile" / "s.json"), ("--lock", tmp_path),
                         ("--plots", tmp_path / "afile"), ("--report", tmp_path / "afile" / "r"),
                         ("--export", tmp_path / "s.txt")):
        code, out, err = cli([str(TWO), "--no-progress", option, str(path)])
        one_line(code, out, err, 2, str(path))
        assert out == "", option                   # nothing was searched


@pytest.mark.parametrize("formats, fragment", [("png,../evil", "'../evil'"), ("", "no plot format"),
                                               (",", "no plot format"), ("jpg", "'jpg'")])
def test_plot_formats_are_checked_before_anything_is_written(tmp_path, cli, formats, fragment):
    d = tmp_path / "plots"
    code, out, err = cli([str(ONE), "--no-progress", "--plots", str(d), "--plot-format", formats])
    one_line(code, out, err, 2, fragment)
    assert not d.exists() and out == ""            # png,../evil used to write gains.png first


def test_a_symlink_in_the_plots_directory_is_replaced_not_followed(tmp_path, cli):
    victim = tmp_path / "victim.png"
    victim.write_text("keep")
    d = tmp_path / "plots"
    d.mkdir()
    (d / "gains.png").symlink_to(victim)
    (d / "report.md").symlink_to(victim)
    code, _, err = cli([str(ONE), "--no-progress", "--report", str(d)])   # figures + report.md
    assert code == 0, err
    assert victim.read_text() == "keep"
    for name in ("gains.png", "report.md"):
        assert not (d / name).is_symlink() and (d / name).stat().st_size > 100


def test_atomic_writes(tmp_path):
    target = tmp_path / "out.json"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_output(target) as fh:
            fh.write("half")
            raise RuntimeError("the writer failed midway")
    assert target.read_text() == "old" and os.listdir(tmp_path) == ["out.json"]
    # a path the user names through a link: the file behind it is updated, the link kept
    real = tmp_path / "run-7.json"
    real.write_text("old")
    link = tmp_path / "latest.json"
    link.symlink_to(real)
    write_text(link, "new")
    assert link.is_symlink() and real.read_text() == "new"
    # inside an output directory the link itself is replaced, also a link to a device
    write_text(link, "newer", follow_symlinks=False)
    assert not link.is_symlink() and real.read_text() == "new"
    dev = tmp_path / "gains.png"
    dev.symlink_to("/dev/null")
    write_text(dev, "figure", follow_symlinks=False)
    assert not dev.is_symlink() and dev.read_text() == "figure"
    # permissions follow the file replaced
    real.chmod(0o640)
    write_text(real, "x")
    assert stat.S_IMODE(real.stat().st_mode) == 0o640
    write_text("/dev/null", "nothing")              # not replaceable: written directly
    assert _is_char_device("/dev/null")


def test_output_checks():
    # a missing parent is created when written; a file on the way or /proc cannot be one
    assert check_output_path("/nonexistent-dir/x.json", "selection JSON") == \
        Path("/nonexistent-dir/x.json")
    assert not Path("/nonexistent-dir").exists()
    with pytest.raises(InputError, match="is not a directory"):
        check_output_path(f"{__file__}/x.json", "selection JSON")
    with pytest.raises(InputError, match="cannot create the directory of the figures in /proc"):
        check_output_dir("/proc/selector-figures", "figures")
    with pytest.raises(InputError, match="is a directory"):
        check_output_path("/tmp", "lock file")
    with pytest.raises(InputError, match="not a directory"):
        check_output_dir(__file__, "figures")
    assert check_output_path("/dev/null", "JSON") == Path("/dev/null")


def test_an_output_may_not_overwrite_an_input_or_another_output(write, cli, tmp_path):
    """A review found ``--json engine.yaml`` replacing the engine file, ``--check L --json L``
    the lock checked, and ``--json F --lock F`` one output the other (exit 0 each time)."""
    engine = write("g.yaml", ONE.read_text())
    text = Path(engine).read_text()
    (tmp_path / "link.yaml").symlink_to(engine)
    os.link(engine, tmp_path / "hard.yaml")
    for argv, fragment in (
            ([engine, "--json", engine], f"--json {engine} is the engine file"),
            ([engine, "--json", str(tmp_path / "link.yaml")], "is the engine file"),
            ([engine, engine, "--csv", engine], "is the engine file"),         # a batch
            ([engine, "--json", str(tmp_path / "a.json"), "--lock", str(tmp_path / "a.json")],
             "--json and --lock name the same file")):
        one_line(*cli([*argv, "--no-progress"]), 2, fragment)
        assert Path(engine).read_text() == text and not (tmp_path / "a.json").exists()
    lock = str(tmp_path / "g.lock.json")
    assert cli([engine, "--lock", lock, "-q"])[0] == 0
    locked = Path(lock).read_text()
    one_line(*cli([engine, "--check", lock, "--json", lock]), 2, "is the lock checked")
    assert Path(lock).read_text() == locked
    sweep = write("sw.yaml", "engine: g.yaml\ndelays: {tau: [0.001]}\n")
    one_line(*cli(["--sweep", sweep, "--json", sweep]), 2, "is the sweep file")
    one_line(*cli(["--sweep", sweep, "--lock", engine]), 2, "is the sweep's engine file")
    assert Path(engine).read_text() == text
    gg = write("gg.yaml", (ROOT / "engines" / "gas_generator.yaml").read_text())
    one_line(*cli(["map", gg, "--x", "tau22:80%:120%:3", "--y", "tau22r:80%:120%:3", "--json",
                   gg, "--no-progress"]), 2, "is the engine file")
    # a proof may be continued in place (replaced only when the run has ended), not replaced
    # by another output
    proof = str(tmp_path / "proof.json")
    assert cli([engine, "--json", proof, "-q"])[0] == 0
    one_line(*cli([engine, "--resume", proof, "--lock", proof]), 2,
             f"--lock {proof} is the proof resumed")
    assert cli([engine, "--resume", proof, "--json", proof, "-q"])[0] == 0
    assert json.loads(Path(proof).read_text())["format"] == "selector-selection/1"
    # a hard link is no danger (the output is renamed over its own path), nor the null device
    assert cli([engine, "--json", str(tmp_path / "hard.yaml"), "-q"])[0] == 0
    assert Path(engine).read_text() == text
    assert cli([engine, "--json", "/dev/null", "--lock", "/dev/null", "-q"])[0] == 0
    npz = str(tmp_path / "m.npz")
    assert cli(["show", engine, "--save-model", npz])[0] == 0
    one_line(*cli(["show", npz, "--save-model", npz]), 2, "--save-model", "is the engine file")


def test_the_report_escapes_control_characters_of_a_path_and_a_matrix_file_refuses_them(
        write, cli, tmp_path):
    """A file name's ESC ... BEL reached the terminal raw in the report's engine line and in
    the closing 'written:' line (a review); a matrix file's names are checked as a YAML's."""
    name = str(tmp_path / "p\x1b]0;PT\x07\nline.yaml")
    Path(name).write_text(ONE.read_text())
    out_json = str(tmp_path / "o\x1bx.json")
    code, out, err = cli([name, "--json", out_json, "--no-progress"])
    assert code == 0 and "\x1b" not in out + err
    assert "p\\x1b]0;PT\\x07\\nline.yaml)" in out.splitlines()[0]       # one line
    assert "\\nline.yaml" in cli(["show", name])[1].splitlines()[0]
    assert "o\\x1bx.json" in err and Path(out_json).exists()
    eng = load_engine(ONE)
    bad = tmp_path / "bad.npz"
    save_matrices(eng, bad)
    with np.load(bad, allow_pickle=False) as z:
        arrays = dict(z)
    arrays["channel_names"] = np.array(["W\x1b]0;T\x07"])
    np.savez(bad, **arrays)
    one_line(*cli([str(bad), "--no-progress"]), 2, "field 'channel_names'",
             "holds a control character (\\x1b)")


# --- exit codes ----------------------------------------------------------------------------------
def test_internal_errors_exit_4_with_one_line_and_the_traceback_under_debug(monkeypatch, cli):
    import selector.commands.show as show

    def broken(args):
        return {}["a bug"]
    monkeypatch.setattr(show, "run", broken)
    code, _, err = cli(["show", str(ONE)])
    line = one_line(code, "", err, 4, "internal error (KeyError", "please report", "--debug")
    assert line.startswith("select-approximants: internal error")
    code, _, err = cli(["--debug", "show", str(ONE)])
    assert code == 4 and "Traceback" in err and "internal error" in err.strip().splitlines()[-1]


def test_usage_errors_return_2_instead_of_raising(cli):
    code, _, err = cli(["show"])                 # argparse: missing argument
    assert code == 2 and "usage:" in err
    code, out, _ = cli(["show", "--help"])
    assert code == 0 and "usage:" in out


def test_too_many_jobs(write, cli):
    write("one.yaml", ONE.read_text())
    f = write("sw.yaml", "engine: one.yaml\ndelays: {tau: [0.001]}\n")
    one_line(*cli(["--sweep", f, "--no-progress", "--jobs", "99999999999"]), 2, "jobs")


# --- distributed faults --------------------------------------------------------------------------
class _Killer:
    """A variant whose engine kills the worker process building it (out of memory, kill -9)."""

    name, values = "killer", {}

    def engine(self):
        import signal
        os.kill(os.getpid(), signal.SIGKILL)


@pytest.mark.slow                    # worker processes started: CI's test-slow
def test_a_loky_worker_that_dies(tmp_path, sweep_variants):
    from selector.batch import BatchSettings, run_batch
    variants = list(sweep_variants[:2]) + [_Killer()]
    with pytest.raises(ClusterError, match="a worker process died") as info:
        run_batch(variants, BatchSettings(), jobs=2, backend="loky")
    assert "killer" in info.value.pending and "\n" not in str(info.value)



SLOW_SWEEP = textwrap.dedent("""\
    engine: one.yaml
    settings: {metric: complex, tolerance: 0.01}
    delays:
      tau: {start: 0.001, stop: 0.003, num: 400}
    """)


def _free_port() -> int:
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_for_results(cache: Path, n: int, timeout: float = 90.0):
    """Until ``n`` variants have run on the cluster (their reference solves are cached), and a
    second more for the client to collect the results of those done."""
    import time
    t0 = time.monotonic()
    while len(list(cache.rglob("output.pkl"))) < n:
        assert time.monotonic() - t0 < timeout, "the cluster did not start working"
        time.sleep(0.2)
    time.sleep(1.0)


def _run_in_thread(fn):
    import threading
    box = {}

    def target():
        try:
            box["value"] = fn()
        except BaseException as exc:                # noqa: BLE001 -- examined by the test
            box["error"] = exc
    t = threading.Thread(target=target, daemon=True)
    t.start()
    return t, box


@pytest.fixture
def sweep_variants(tmp_path):
    from selector.batch.sweep import read_sweep
    (tmp_path / "one.yaml").write_text(ONE.read_text())
    (tmp_path / "sw.yaml").write_text(SLOW_SWEEP)
    return read_sweep(tmp_path / "sw.yaml").variants


@pytest.mark.slow
def test_every_worker_killed(tmp_path, sweep_variants):
    """All workers killed used to leave the CLI waiting forever with no output."""
    distributed = pytest.importorskip("distributed")
    from selector.batch import BatchSettings, run_batch
    import signal
    import time
    cache = tmp_path / "cache"
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        t, box = _run_in_thread(lambda: run_batch(
            sweep_variants, BatchSettings(), backend="dask", cache=cache,
            scheduler=cluster.scheduler_address, lost_after=2.0))
        _wait_for_results(cache, 8)
        for nanny in list(cluster.workers.values()):
            # no restart: the worker is gone for good (set on the nanny's own event loop)
            cluster.loop.add_callback(nanny.close_gracefully)
            while nanny.status.name != "closing_gracefully":
                time.sleep(0.05)
            os.kill(nanny.pid, signal.SIGKILL)
        t.join(timeout=120)
        assert not t.is_alive(), "the run still waits for workers"
    exc = box.get("error")
    assert isinstance(exc, ClusterError), box
    # which fault the client sees first depends on timing: both are one line naming the rest
    assert ("no workers for 2 s" in str(exc) or "lost the connection" in str(exc)) \
        and "\n" not in str(exc), str(exc)
    assert 2 <= len(exc.finished) < len(sweep_variants), str(exc)
    assert len(exc.finished) + len(exc.pending) == len(sweep_variants)
    done = {r.name for r in exc.finished}
    assert done.isdisjoint(exc.pending)
    assert all(r.selection.feasible for r in exc.finished)


@pytest.mark.slow
def test_scheduler_killed(tmp_path, sweep_variants, cli):
    """A killed scheduler ended in a 64-line FutureCancelledError traceback."""
    pytest.importorskip("distributed")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    py = sys.executable
    quiet = dict(stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    sched = subprocess.Popen([py, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                              "--port", str(port), "--dashboard-address", ":0"], **quiet)
    work = subprocess.Popen([py, "-m", "distributed.cli.dask_worker", address, "--no-nanny",
                             "--nthreads", "1"], **quiet)
    try:
        cache = tmp_path / "cache"
        out_json, out_csv = tmp_path / "part.json", tmp_path / "part.csv"
        t, box = _run_in_thread(lambda: cli(
            ["--sweep", str(tmp_path / "sw.yaml"), "--no-progress", "--backend", "dask",
             "--scheduler", address, "--cache", str(cache), "--json", str(out_json),
             "--csv", str(out_csv)]))
        _wait_for_results(cache, 8)
        sched.kill()
        t.join(timeout=120)
        assert not t.is_alive(), "the run hangs"
    finally:
        for p in (sched, work):
            p.kill()
            p.wait()
    code, out, err = box["value"]
    line = one_line(code, out, err, 2, "lost the connection to the Dask scheduler", address,
                    "variants finished", str(out_json))
    doc = json.loads(out_json.read_text())
    assert doc["partial"] is True and doc["robust"] is None
    assert len(doc["variants"]) >= 2 and len(doc["variants"]) + len(doc["not_run"]) == 400
    rows = out_csv.read_text().splitlines()
    assert len(rows) == len(doc["variants"]) + 1 and rows[0].startswith("variant,")
    assert f"{len(doc['variants'])} of 400 variants finished" in line
