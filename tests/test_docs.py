"""The documentation runs: the files, commands and Python of docs/tutorial.md, docs/engine-file.md
and README.md, with their quoted output, and a few of the printed numbers checked against
independent closed forms.

Conventions of the documents (what this test reads):

* a ```yaml block whose first line is ``# file: NAME`` is saved as ``NAME`` in the working
  directory (other ```yaml blocks must at least be valid YAML);
* a ```console block holds commands after ``$ ``; ``select-approximants ...`` runs in-process
  (:func:`selector.cli.main`), ``sed -i 's/OLD/NEW/' FILE`` is applied literally, nothing else is
  allowed; a trailing ``# exit N`` is the expected exit code (default 0);
* a ```text block right after a console or python block quotes its output: every line of it,
  blanks collapsed (and a trailing ``...`` cut, a line of ``...`` skipped), must be part of a
  line of the output; a ```text block after prose is an example, not checked;
* a ```python block runs from the repository's root, its printed output quoted like a command's.

The commands of a document run in order in one temporary directory (README: with ``engines``
linked to the repository's engines).  ```sh blocks are shown, never run (slow examples).
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import re
import shlex
from pathlib import Path

import numpy as np
import pytest
import yaml

from selector.cli import main

ROOT = Path(__file__).resolve().parents[1]
DOCS = {"tutorial": ROOT / "docs" / "tutorial.md", "engine-file": ROOT / "docs" / "engine-file.md",
        "readme": ROOT / "README.md"}
TUTORIAL_ENGINE = ROOT / "engines" / "tutorial" / "pressure_fed.yaml"

_FENCE = re.compile(r"^```(\w*)[^\n]*\n(.*?)^```", re.MULTILINE | re.DOTALL)


def blocks(path: Path) -> list[tuple[str, str]]:
    """The fenced blocks of a Markdown file: (language, text)."""
    return [(m.group(1), m.group(2)) for m in _FENCE.finditer(path.read_text(encoding="utf-8"))]


def _norm(line: str) -> str:
    return " ".join(line.split())


def _run_command(line: str, workdir: Path) -> tuple[int, str]:
    argv = shlex.split(line, comments=True)
    if argv[0] == "select-approximants":
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(argv[1:])
        return code, out.getvalue() + err.getvalue()
    if argv[0] == "sed" and len(argv) == 4 and argv[1] == "-i":
        _, old, new, _ = argv[2].split("/")
        target = workdir / argv[3]
        text = target.read_text(encoding="utf-8")
        assert old in text, f"{line}: '{old}' is not in {argv[3]}"
        target.write_text(text.replace(old, new, 1), encoding="utf-8")
        return 0, ""
    raise AssertionError(f"the documents may run select-approximants and sed -i only: {line}")


def run_document(path: Path, workdir: Path) -> list[tuple[str, int, str]]:
    """Run a document's blocks in order (module docstring); returns (command, exit, output)."""
    ran: list[tuple[str, int, str]] = []
    last_output = None
    cwd = os.getcwd()
    os.chdir(workdir)
    try:
        for lang, text in blocks(path):
            if lang == "yaml":
                first, _, body = text.partition("\n")
                m = re.fullmatch(r"#\s*file:\s*(\S+)\s*", first)
                if m:
                    (workdir / m.group(1)).write_text(body, encoding="utf-8")
                else:
                    yaml.safe_load(text)
                last_output = None
            elif lang == "console":
                outputs = []
                for line in text.splitlines():
                    if not line.startswith("$ "):
                        continue
                    command = line[2:]
                    m = re.search(r"#\s*exit\s+(\d+)\s*$", command)
                    expected = int(m.group(1)) if m else 0
                    code, output = _run_command(command, workdir)
                    assert code == expected, f"{path.name}: `{command}` exited {code}, " \
                        f"expected {expected}:\n{output[-2000:]}"
                    ran.append((command, code, output))
                    outputs.append(output)
                last_output = "\n".join(outputs)
            elif lang == "python":
                out = io.StringIO()
                # beside the files the document's commands wrote when the engines are linked in
                # (the README), else in the repository (the tutorial reads its committed files)
                os.chdir(workdir if (workdir / "engines").exists() else ROOT)
                try:
                    with contextlib.redirect_stdout(out):
                        exec(compile(text, f"{path.name}:python", "exec"), {"__name__": "__doc__"})
                finally:
                    os.chdir(workdir)
                ran.append(("python", 0, out.getvalue()))
                last_output = out.getvalue()
            elif lang == "text" and last_output is not None:
                have = [_norm(l) for l in last_output.splitlines()]
                for want in text.splitlines():
                    w = _norm(want)
                    if not w or w == "...":
                        continue
                    w = w.removesuffix("...").rstrip()      # "evaluated 11 combinations ..."
                    assert any(w in h for h in have), \
                        f"{path.name}: quoted output line not printed: {want!r}\n" \
                        f"printed:\n{last_output[-3000:]}"
                last_output = None
            else:
                last_output = None
    finally:
        os.chdir(cwd)
    return ran


@pytest.fixture(scope="module")
def tutorial(tmp_path_factory):
    return run_document(DOCS["tutorial"], tmp_path_factory.mktemp("tutorial"))


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    return run_document(DOCS["engine-file"], tmp_path_factory.mktemp("engine_file"))


def _output(ran, command: str) -> str:
    outs = [o for c, _, o in ran if c.split("#")[0].strip() == command]
    assert outs, f"no command `{command}` in the document"
    return outs[0]


# --- the tutorial --------------------------------------------------------------------------------
@pytest.mark.slow
def test_tutorial_runs(tutorial):
    assert len(tutorial) >= 10


def test_tutorial_engine_is_the_committed_one():
    files = [t.partition("\n")[2] for lang, t in blocks(DOCS["tutorial"])
             if lang == "yaml" and t.startswith("# file: pressure_fed.yaml")]
    assert files == [TUTORIAL_ENGINE.read_text(encoding="utf-8")]


def _tutorial_numbers():
    doc = yaml.safe_load(TUTORIAL_ENGINE.read_text(encoding="utf-8"))
    return doc, doc["parameters"], doc["delays"], float(doc["selection"]["fmax"])


@pytest.mark.slow
def test_tutorial_show_bands_and_static_gains(tutorial):
    """(omega tau)max = 2 pi fmax tau per delay, and the static gains W(0) from the steady
    state of the equations transcribed here (at s = 0 every delay is 1)."""
    out = _output(tutorial, "select-approximants show pressure_fed.yaml")
    _, p, delays, fmax = _tutorial_numbers()
    for name, tau in delays.items():
        x = 2 * math.pi * fmax * tau
        assert re.search(rf"^\s*{name}\s.*\s{x:.3g}$", out, re.MULTILINE), name        # last column
    dl, di, df = p["ptob"] - p["pmob"], p["pmob"] - p["pcb"], p["ptfb"] - p["pcb"]
    gO, gF = p["km"] / (1 + p["km"]), 1 / (1 + p["km"])
    # unknowns Go, pmo, Goi, Gf, pc, RT, Gn; right-hand side per unit tank pressure
    A = np.array([[2, p["pmob"] / dl, 0, 0, 0, 0, 0],
                  [1, 0, -1, 0, 0, 0, 0],
                  [0, -p["pmob"] / di, 2, 0, p["pcb"] / di, 0, 0],
                  [0, 0, 0, 2, p["pcb"] / df, 0, 0],
                  [0, 0, gO, gF, 0, 0, -1],
                  [0, 0, -p["chi"], p["chi"], 0, 1, 0],
                  [0, 0, 0, 0, -1, 0.5, 1]], float)
    W_PO = np.linalg.solve(A, [p["ptob"] / dl, 0, 0, 0, 0, 0, 0])[4]
    W_PF = np.linalg.solve(A, [0, 0, 0, p["ptfb"] / df, 0, 0, 0])[4]
    lines = [_norm(l) for l in out.splitlines()]
    assert f"W_PO pc / pto {W_PO:.6g} same" in lines
    assert f"W_PF pc / ptf {W_PF:.6g} same" in lines


def _tutorial_M(s, p, delays):
    """M(s) of the tutorial engine, transcribed here from its equations (unknowns Go, pmo, Goi,
    Gf, pc, RT, Gn), for a second computation of its roots."""
    dl, di, df = p["ptob"] - p["pmob"], p["pmob"] - p["pcb"], p["ptfb"] - p["pcb"]
    gO, gF = p["km"] / (1 + p["km"]), 1 / (1 + p["km"])
    eo, ef, er = (np.exp(-s * delays[d]) if d in delays else 1.0
                  for d in ("tau_o", "tau_f", "tau_r"))
    return np.array([[p["Tlo"] * s + 2, p["pmob"] / dl, 0, 0, 0, 0, 0],
                     [-1, p["Tmo"] * s, 1, 0, 0, 0, 0],
                     [0, -p["pmob"] / di, 2, 0, p["pcb"] / di, 0, 0],
                     [0, 0, 0, p["Tlf"] * s + 2, p["pcb"] / df, 0, 0],
                     [0, 0, -gO * eo, -gF * ef, p["theta"] * s, 0, 1],
                     [0, 0, -p["chi"] * eo, p["chi"] * ef, 0, 1, 0],
                     [0, 0, 0, 0, -1, 0.5 * er, 1]], complex)


def _mode(s):
    """(f Hz, decrement) of lambda = -delta f + j 2 pi f."""
    f = s.imag / (2 * math.pi)
    return f, -s.real / f


@pytest.mark.slow
def test_tutorial_spectrum_numbers(tutorial):
    """The chugging root quoted (152.615 Hz, decrement 1.404) is a root of det M(s) found here
    by the secant method on the transcribed M(s); the text's delay-free mode (43.8 Hz) is an
    eigenvalue of the transcribed delay-free pencil; with tau_o = 0.1 ms the root moves to a
    decrement of 7.7 (as the text says)."""
    from scipy.linalg import eigvals
    from scipy.optimize import newton
    out = _output(tutorial, "select-approximants pressure_fed.yaml --spectrum")
    assert re.search(r"^\s*3\s+152\.615\s+1\.404\s", out, re.MULTILINE)
    _, p, delays, _ = _tutorial_numbers()
    det = lambda s: np.linalg.det(_tutorial_M(s, p, delays))          # noqa: E731
    root = newton(det, complex(-200, 2 * math.pi * 150), tol=1e-10, maxiter=200)
    f, d = _mode(root)
    assert f == pytest.approx(152.615, abs=5e-4) and d == pytest.approx(1.404, abs=5e-4)
    text = DOCS["tutorial"].read_text(encoding="utf-8")
    # delay-free: M(s) = s E + A, eigenvalues of the pencil (-A, E), finite ones
    E = (_tutorial_M(1.0, p, {}) - _tutorial_M(0.0, p, {})).real
    lam = eigvals(-_tutorial_M(0.0, p, {}).real, E)
    lam = lam[np.isfinite(lam)]
    assert np.sum(np.isfinite(lam)) == 4 and "delay-free model (4 states)" in text
    f0 = max(_mode(z)[0] for z in lam if z.imag > 0)
    assert f"{f0:.1f} Hz mode" in text
    for tau_o in np.geomspace(delays["tau_o"], 1e-4, 40)[1:]:      # continuation in tau_o
        fast = dict(delays, tau_o=tau_o)
        root = newton(lambda s: np.linalg.det(_tutorial_M(s, p, fast)), root, tol=1e-10,
                      maxiter=200)
    assert f"its decrement is {_mode(root)[1]:.1f} instead of 1.4" in text
    root = newton(det, complex(-200, 2 * math.pi * 150), tol=1e-10, maxiter=200)
    for Tmo in np.geomspace(p["Tmo"], 1e-4, 40)[1:]:                 # continuation in Tmo
        q = dict(p, Tmo=Tmo)
        root = newton(lambda s: np.linalg.det(_tutorial_M(s, q, delays)), root, tol=1e-10,
                      maxiter=200)
    f, d = _mode(root)
    assert f"it moves to {f:.0f} Hz, decrement {d:.1f}" in text


@pytest.mark.slow
def test_tutorial_exact_gain():
    """The exact gain W_PO(j 2 pi 50 Hz) the tool computes equals the solve of the transcribed
    M(s) (a check of the engine file as read)."""
    from selector.analysis.frequency import gain
    from selector.model import load_engine
    _, p, delays, _ = _tutorial_numbers()
    s = 2j * math.pi * 50.0
    rhs = np.zeros(7)
    rhs[0] = p["ptob"] / (p["ptob"] - p["pmob"])
    W = np.linalg.solve(_tutorial_M(s, p, delays), rhs)[4]
    assert gain(load_engine(TUTORIAL_ENGINE), "W_PO", [50.0])[0] == pytest.approx(W, rel=1e-12)


@pytest.mark.slow
def test_tutorial_table_pade_phase_error(tutorial):
    """P1,1's phase error on [0, x] is x - 2 atan(x/2) (closed form), in degrees."""
    out = _output(tutorial, "select-approximants table pressure_fed.yaml")
    _, _, delays, fmax = _tutorial_numbers()
    sections = out.split("\n\n")
    for name, tau in delays.items():
        x = 2 * math.pi * fmax * tau
        err = math.degrees(x - 2 * math.atan(x / 2))
        head = [i for i, s in enumerate(sections) if s.startswith(f"delay {name}:")][0]
        rows = "\n".join(sections[head:head + 4])
        m = re.search(r"^\s*P\s+P1,1(?: = pade:1)?\s+1\s+\S+\s+(\S+)", rows, re.MULTILINE)
        assert m and float(m.group(1)) == pytest.approx(err, abs=0.051), name


@pytest.mark.slow
def test_tutorial_selection_counts_states(tutorial):
    """The total printed equals the sum of order x links over the rows printed."""
    out = _output(tutorial, "select-approximants pressure_fed.yaml")
    rows = re.findall(r"^  (tau_\w+)\s+\S+\s+\S+\s+(\d+)\s+(\d+)\s+(\d+)$", out, re.MULTILINE)
    assert len(rows) == 3
    assert all(int(o) * int(l) == int(s) for _, o, l, s in rows)
    total = sum(int(s) for *_, s in rows)
    assert f"total: {total} added states" in out and f"minimal selection: {total} added" in out


# --- the engine-file reference -------------------------------------------------------------------
def test_reference_runs(reference):
    assert len(reference) >= 4


def _lag():
    doc = yaml.safe_load([t for lang, t in blocks(DOCS["engine-file"])
                          if lang == "yaml" and t.startswith("# file: lag.yaml")][0])
    return doc["parameters"]["theta"], doc["parameters"]["kinj"], doc["delays"]["tau"], \
        float(doc["selection"]["fmax"])


def test_reference_example_closed_form(reference):
    """W(s) = e^{-s tau} / (theta s + 1 + k e^{-s tau}): the static gain, the band, and the
    Pareto front's errors of none, P1,1 and P2,2 (dense-grid maxima of the closed forms)."""
    theta, k, tau, fmax = _lag()
    show = _output(reference, "select-approximants show lag.yaml")
    lines = [_norm(l) for l in show.splitlines()]
    assert f"W p / pt {1 / (1 + k):.6g} same" in lines
    assert any(l.startswith("tau ") and l.endswith(f" {2 * math.pi * fmax * tau:.3g}")
               for l in lines)
    out = _output(reference, "select-approximants lag.yaml")
    f = np.linspace(fmax / 200000, fmax, 200000)
    s = 2j * np.pi * f
    z = s * tau
    exact = np.exp(-z) / (theta * s + 1 + k * np.exp(-z))
    for name, F in (("none", np.ones_like(z)), ("P1,1", (1 - z / 2) / (1 + z / 2)),
                    ("P2,2", (1 - z / 2 + z**2 / 12) / (1 + z / 2 + z**2 / 12))):
        approx = F / (theta * s + 1 + k * F)
        err = 100 * np.max(np.abs(np.abs(approx) - np.abs(exact)) / np.abs(exact))
        m = re.search(rf"^\s*\d+\s+([\d.]+)\s+tau={re.escape(name)}$", out, re.MULTILINE)
        assert m and float(m.group(1)) == pytest.approx(err, abs=0.006), name


def test_reference_error_table(tmp_path):
    """Each row of the Errors table: the minimal example with that line changed gives that
    message (after 'select-approximants: error: '), exit 2."""
    text = DOCS["engine-file"].read_text(encoding="utf-8")
    section = text.split("## Errors", 1)[1]
    rows = re.findall(r"^\| `([^`]+)` \| `([^`]+)` \|$", section, re.MULTILINE)
    assert len(rows) >= 8
    lag = [t for lang, t in blocks(DOCS["engine-file"])
           if lang == "yaml" and t.startswith("# file: lag.yaml")][0].partition("\n")[2]
    for written, message in rows:
        key = written.split(":", 1)[0]
        lines = lag.splitlines()
        hit = [i for i, l in enumerate(lines) if l.strip().startswith(key + ":")]
        assert hit, written
        i = hit[0]
        indent = lines[i][:len(lines[i]) - len(lines[i].lstrip())]
        lines[i] = indent + written
        (tmp_path / "lag.yaml").write_text("\n".join(lines) + "\n", encoding="utf-8")
        err = io.StringIO()
        cwd = os.getcwd()
        os.chdir(tmp_path)
        try:
            with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
                code = main(["show", "lag.yaml"])
        finally:
            os.chdir(cwd)
        assert code == 2, written
        assert err.getvalue().strip() == f"select-approximants: error: {message}", written


# --- README --------------------------------------------------------------------------------------
@pytest.mark.slow
def test_readme_runs(tmp_path):
    (tmp_path / "engines").symlink_to(ROOT / "engines")
    ran = run_document(DOCS["readme"], tmp_path)
    # the table's band and P1,1's phase error there, from the closed forms
    out = _output(ran, "select-approximants table --tau 0.011 --fmax 50")
    x = 2 * math.pi * 50 * 0.011
    assert f"(omega*tau)max = {x:.3f}" in out
    m = re.search(r"^\s*P\s+P1,1(?: = pade:1)?\s+1\s+\S+\s+(\S+)", out, re.MULTILINE)
    assert m and float(m.group(1)) == pytest.approx(math.degrees(x - 2 * math.atan(x / 2)),
                                                    abs=0.051)


# --- every document: console blocks run, the slow sh blocks are accepted as written ------------
def _documents() -> list[Path]:
    return sorted([ROOT / "README.md", *(ROOT / "docs").glob("*.md")])


def test_every_document_with_commands_is_run():
    """A document with a console block is run by a test: those of DOCS by theirs, the others
    by :func:`test_other_documents_run`."""
    with_commands = {p for p in _documents() if "```console" in p.read_text(encoding="utf-8")}
    assert with_commands >= set(DOCS.values())
    assert with_commands - set(DOCS.values()) == set(OTHER_DOCS)


#: Documents with console blocks beyond the tutorial, the engine-file reference and the README.
OTHER_DOCS = [ROOT / "docs" / "export.md"]


@pytest.mark.parametrize("path", OTHER_DOCS, ids=lambda p: p.name)
def test_other_documents_run(path, tmp_path):
    (tmp_path / "engines").symlink_to(ROOT / "engines")
    ran = run_document(path, tmp_path)
    assert ran and all(code == 0 for _, code, _ in ran)


class _Work(BaseException):         # not an Exception: main() would call it internal
    """Raised where a command's work would start: every option and path was accepted."""


def _sh_commands(path: Path) -> list[str]:
    out = []
    for lang, text in blocks(path):
        if lang == "sh":
            out += [c for c in text.replace("\\\n", " ").splitlines()
                    if c.startswith("select-approximants ")]
    return out


@pytest.mark.parametrize("path", [p for p in _documents() if _sh_commands(p)],
                         ids=lambda p: p.name)
def test_sh_blocks_are_accepted_as_written(path, tmp_path, monkeypatch):
    """The ```sh blocks are too slow to run; in a fresh directory (only ``engines`` linked in)
    each command must get through its argument, input and output checks: it stops where the
    search would start (exit 2 before it would be a usage error, a missing directory ...)."""
    import selector.commands.batch as batch
    import selector.commands.select as select_cmd

    def work(*args, **kwargs):
        raise _Work

    monkeypatch.setattr(select_cmd, "select", work)
    monkeypatch.setattr(batch, "run_batch", work)
    monkeypatch.setattr(batch, "check_variants", work)
    (tmp_path / "engines").symlink_to(ROOT / "engines")
    monkeypatch.chdir(tmp_path)
    for command in _sh_commands(path):
        argv = shlex.split(command, comments=True)[1:]
        check = argv[argv.index("--check") + 1] if "--check" in argv else None
        if check is not None and not (tmp_path / check).exists():
            (tmp_path / check).write_text("{}")     # written by the command before it
            monkeypatch.setattr(batch, "read_lock", lambda p: None)
        err = io.StringIO()
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
            with pytest.raises(_Work):
                code = main(argv)
                pytest.fail(f"{path.name}: `{command}` exited {code} before its work:\n"
                            f"{err.getvalue()[-1500:]}")


def test_readme_is_self_contained():
    """No link or path outside the repository (the README travels with the code)."""
    text = DOCS["readme"].read_text(encoding="utf-8")
    assert "../" not in text
    for target in re.findall(r"\]\(([^)#]+)", text):
        if not re.match(r"https?://", target):
            assert (ROOT / target).exists(), target


def test_reference_lists_every_key_and_setting():
    """Every top-level key of an engine file, every scoring setting and every reserved name
    is in the reference (a key added to the code must be documented)."""
    from selector.model.equations import RESERVED
    from selector.model.yaml_file import TOP_KEYS
    from selector.spec import SETTINGS
    text = DOCS["engine-file"].read_text(encoding="utf-8")
    keys = text.split("## Top-level keys", 1)[1].split("\n## ", 1)[0]
    assert set(re.findall(r"^\| `(\w+)` \|", keys, re.MULTILINE)) == set(TOP_KEYS)
    settings = text.split("## `selection`", 1)[1].split("\n## ", 1)[0]
    assert set(re.findall(r"^\| `(\w+)` \|", settings, re.MULTILINE)) == set(SETTINGS)
    names = text.split("## Names", 1)[1].split("\n## ", 1)[0]
    assert all(f"`{r}`" in names for r in RESERVED)


# --- the Examples of the docstrings ----------------------------------------------------------------
def test_every_docstring_example_runs_and_shows_something():
    """`pytest --doctest-modules selector` runs every Example (the root conftest.py gives them
    a namespace): none is skipped but those that need a Dask cluster (the Dask executor's, run
    by the batch tests on a LocalCluster), and each shows an output or an exception it
    expects."""
    import doctest
    import importlib
    import pkgutil

    import selector

    finder = doctest.DocTestFinder()
    skipped, silent, n = [], [], 0
    for info in pkgutil.walk_packages(selector.__path__, "selector."):
        for test in finder.find(importlib.import_module(info.name)):
            if not test.examples:
                continue
            n += 1
            if any(ex.options.get(doctest.SKIP) for ex in test.examples):
                skipped.append(test.name)
            if not any(ex.want.strip() or ex.exc_msg for ex in test.examples):
                silent.append(test.name)
    assert n >= 150 and skipped == [] and silent == [], (n, skipped, silent)


def test_every_long_module_says_which_one_concept_it_holds():
    """Issue 22: no module over 500 lines unless it holds one concept, said in its docstring."""
    import ast
    long = []
    for path in sorted((ROOT / "selector").rglob("*.py")):
        text = path.read_text(encoding="utf-8")
        if text.count("\n") <= 500:
            continue
        doc = ast.get_docstring(ast.parse(text)) or ""
        if "One concept" not in doc:
            long.append(f"{path.relative_to(ROOT)} ({text.count(chr(10))} lines)")
    assert not long, "long modules that do not say their one concept: " + ", ".join(long)
