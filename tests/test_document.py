"""report.md / report.html (issues 6, 15, 16) and the `make results` smoke test."""

from __future__ import annotations

import base64
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from selector.output.document import display_path, write_report
from selector.output.markup import slug
from selector.model import load_engine
from keyword_select import search
from selector.analysis.exhibits import exhibits, step_responses

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(__file__).parent / "data"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    eng = load_engine(DATA / "two_var.yaml")
    sel = search(eng, 50.0)
    d = tmp_path_factory.mktemp("report")
    md, page, *_ = write_report(exhibits(eng, sel, with_spectrum=False), d,
                            settings={"command": "test"})
    return eng, sel, d, md.read_text(encoding="utf-8"), page.read_text(encoding="utf-8")


def test_report_names_every_delay_and_channel(report):
    eng, sel, _, md, page = report
    for text in (md, page):
        for delay in eng.delays:
            assert delay in text
        for ch, c in eng.channels.items():
            assert ch in text and f"{c.output} / {c.input}" in text
        for c in sel.choices:
            assert c.approximant in text
        assert "(0, 50] Hz" in text and "5 %" in text           # settings: band, tolerance


def test_report_ode_equations(report):
    eng, sel, _, md, _ = report
    assert sel.names["tau"] == "P2,2"                          # precondition of the oracle
    # paper eq. (10) for P2,2 (coefficients 1, 1/2, 1/12 from REFERENCES.md [1,6,12]/12):
    assert ("x2_tau + 0.5*tau*dx2_tau/dt + 0.0833333*tau^2*d^2x2_tau/dt^2 = "
            "x2 - 0.5*tau*dx2/dt + 0.0833333*tau^2*d^2x2/dt^2") in md
    assert "eq. (11):" in md and "z_x2_tau" in md


def test_markdown_references_pngs_beside_it(report):
    _, _, d, md, _ = report
    refs = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    assert {"gains.png", "gain_errors.png", "pareto.png", "accuracy.png"} <= set(refs)
    for r in refs:
        assert (d / r).read_bytes()[:8] == PNG_SIGNATURE


def test_html_is_self_contained(report):
    _, _, _, md, page = report
    srcs = re.findall(r'src="([^"]+)"', page)
    assert len(srcs) == len(re.findall(r"!\[", md)) >= 4
    for s in srcs:
        assert s.startswith("data:image/png;base64,")
        assert base64.b64decode(s.split(",", 1)[1])[:8] == PNG_SIGNATURE
    assert "<link" not in page and "http" not in page


def _outside_pre(page: str) -> str:
    """The HTML without its ``<pre>`` blocks (code shown as written)."""
    return re.sub(r"<pre>.*?</pre>", "", page, flags=re.S)


def test_html_renders_inline_code(report):
    eng, _, _, md, page = report
    name = f"{eng.links[0].variable}_{eng.links[0].delay}"       # "A name like `x2_tau` ..."
    assert f"`{name}`" in md
    assert f"<code>{name}</code>" in page
    assert "`" not in _outside_pre(page)


@pytest.fixture(scope="module")
def step_report(tmp_path_factory):
    """A report with step responses, written from absolute paths with paths in the settings."""
    eng = load_engine(DATA / "chugging.yaml")
    assert Path(eng.source).is_absolute()                    # precondition of the path test
    sel = search(eng, 100.0)
    d = tmp_path_factory.mktemp("step-report")
    out = d / "deep" / "report"
    ex = exhibits(eng, sel, with_spectrum=False, step=step_responses(eng, sel))
    md, page, *_ = write_report(ex, out, settings={"option engine": str(DATA / "chugging.yaml"),
                                               "option json": str(d / "s.json"),
                                               "option report": str(out)})
    return eng, ex, d, out, md.read_text(encoding="utf-8"), page.read_text(encoding="utf-8")


def test_no_absolute_paths(step_report):
    _, _, d, _, md, page = step_report
    for text in (md, page):
        for leak in (str(d), str(ROOT), str(DATA), "/tmp/", "/work/"):
            assert leak not in text, leak
    # outside the working directory (the test's tmp dir): the file names only
    assert "| engine file | chugging.yaml |" in md
    assert "| option json | s.json |" in md


def test_paths_relative_to_the_report(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "engines").mkdir()
    eng_file = tmp_path / "engines" / "two_var.yaml"
    shutil.copy(DATA / "two_var.yaml", eng_file)
    eng = load_engine(eng_file)
    sel = search(eng, 50.0)
    out = tmp_path / "results" / "two_var"
    md, page, *_ = write_report(exhibits(eng, sel, with_spectrum=False), out,
                            settings={"option json": str(tmp_path / "results" / "s.json")})
    md = md.read_text(encoding="utf-8")
    assert "| engine file | ../../engines/two_var.yaml |" in md
    assert "| option json | ../s.json |" in md
    assert (out / "../../engines/two_var.yaml").resolve() == eng_file.resolve()
    assert str(tmp_path) not in md and str(tmp_path) not in page.read_text(encoding="utf-8")
    assert display_path("/elsewhere/x/y.yaml", out) == "y.yaml"


def test_header_records_version_date_and_input_digest(step_report):
    import hashlib
    import selector
    _, _, _, _, md, page = step_report
    digest = hashlib.sha256((DATA / "chugging.yaml").read_bytes()).hexdigest()
    line = next(ln for ln in md.splitlines() if ln.startswith("Written by selector"))
    assert f"selector {selector.__version__} on " in line
    assert re.search(r" on \d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ from ", line)
    assert f"engine file `chugging.yaml` (SHA-256 `{digest}`)" in line
    assert f"<code>{digest}</code>" in page
    assert md.index("Written by") < md.index("**Contents**")


def test_table_of_contents(step_report):
    _, _, _, _, md, page = step_report
    # markdown: GitHub's anchors (lower case, punctuation dropped, blanks to hyphens)
    assert "- [Selected approximants](#selected-approximants)" in md
    assert "  - [Gain error per channel](#gain-error-per-channel)" in md
    assert "- [Step responses](#step-responses)" in md
    assert slug("10 % rule of thumb (τ + τ' < 0.1/fmax)") == "10--rule-of-thumb-τ--τ--01fmax"
    headings = re.findall(r"^(#{2,3}) (.+)$", md, flags=re.M)
    links = re.findall(r"^ *- \[(.+)\]\(#([^)]+)\)$", md, flags=re.M)
    assert [t for _, t in headings] == [t for t, _ in links]  # every section, in order
    assert len({a for _, a in links}) == len(links)
    # html: one link per section, each to an id that exists, in the contents block
    nav = re.search(r'<nav class="contents">(.*?)</nav>', page, flags=re.S).group(1)
    hrefs = re.findall(r'href="#([^"]+)"', nav)
    ids = re.findall(r'<h[23] id="([^"]+)"', page)
    assert hrefs == ids and len(hrefs) == len(links)
    assert page.index("<nav") < page.index("<h2")            # before the first section


def test_contents_with_per_link_labels(tmp_path):
    """Per-link choices put ``delay[variable]`` in headings: the link text escapes the
    brackets, the anchor drops them (GitHub), and the step responses take the per-link set."""
    eng = load_engine(DATA / "two_var.yaml")
    sel = search(eng, 50.0, per_link=True)
    assert any("[" in c.delay for c in sel.choices)          # precondition
    td = step_responses(eng, sel, t_end=0.05)
    assert "selected" in td.channels["W"].approximations and not td.notes
    md, page, *_ = write_report(exhibits(eng, sel, with_spectrum=False, step=td), tmp_path)
    md, page = md.read_text(encoding="utf-8"), page.read_text(encoding="utf-8")
    c = next(c for c in sel.choices if "[" in c.delay)
    d, var = c.delay[:-1].split("[")
    line = next(ln for ln in md.splitlines() if ln.lstrip().startswith(f"- [{d}\\[{var}\\]"))
    anchor = re.search(r"\]\(#([^)]+)\)$", line).group(1)
    assert anchor.startswith(f"{d}{var}".lower()) and f'id="{anchor}"' in page


def test_extra_sections_after_the_contents(tmp_path):
    eng = load_engine(DATA / "two_var.yaml")
    sel = search(eng, 50.0)
    md, *_ = write_report(exhibits(eng, sel, with_spectrum=False), tmp_path, plots=False,
                         sections=[("Variants", "Two `made-up` rows.", ["variant", "states"],
                                    [["a", "1"], ["b", "2"]])])
    md = md.read_text(encoding="utf-8")
    assert md.index("**Contents**") < md.index("## Variants") < md.index("## Selected")
    assert "- [Variants](#variants)" in md and "| a | 1 |" in md


def test_step_section(step_report):
    eng, ex, _, out, md, page = step_report
    td = ex.step
    sec = md[md.index("## Step responses"):]
    sec = sec[:sec.index("\n## ", 3)]
    assert f"[0, {td.end_time.t_end:.4g}] s" in sec and "step halving" in sec
    for label, shown in (("selected", "selected"), ("all none", "delays dropped (all none)"),
                         ("all P1,1", "all P1,1"), ("preliminary", "preliminary choice")):
        cells = [f"{100 * c.errors[label].max:.3g} % at {c.errors[label].at_s:.4g} s"
                 for c in td.channels.values()]
        assert f"| {shown} | " + " | ".join(cells) + " |" in sec
    assert "](step.png)" in sec and (out / "step.png").read_bytes()[:8] == PNG_SIGNATURE
    step_img = re.search(r'<img src="data:image/png;base64,([^"]+)" alt="Step responses', page)
    assert base64.b64decode(step_img.group(1)) == (out / "step.png").read_bytes()


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("make") is None, reason="make not installed")
def test_make_results_one_engine(tmp_path):
    """`make results` restricted to one engine, into a temporary directory."""
    env = dict(os.environ, MPLBACKEND="Agg")
    out = tmp_path / "results"
    r = subprocess.run(["make", "-s", "-C", str(ROOT), "results",
                        f"ENGINES={DATA / 'two_var.yaml'}", f"RESULTS={out}",
                        "SWEEPS=",
                        f"PY={sys.executable}", "STAMP="],
                       env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    d = out / "two_var"
    for name in ("report.md", "report.html", "selection.json", "gains.png", "step.png"):
        assert (d / name).stat().st_size > 0, name
    assert (out / "two_var.lock.json").stat().st_size > 0
    md = (d / "report.md").read_text(encoding="utf-8")
    assert "tau" in md and "## Step responses" in md
    assert '"time_domain"' in (d / "selection.json").read_text(encoding="utf-8")
