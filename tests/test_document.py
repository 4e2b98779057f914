"""report.md / report.html (issue 6) and the `make results` smoke test."""

from __future__ import annotations

import base64
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from selector.output.document import write_report
from selector.model import load_engine
from selector.search import search
from selector.selection.exhibits import exhibits

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(__file__).parent / "data"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    eng = load_engine(DATA / "two_var.yaml")
    sel = search(eng, 50.0)
    d = tmp_path_factory.mktemp("report")
    md, page = write_report(exhibits(eng, sel, with_spectrum=False), d,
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
    for name in ("report.md", "report.html", "selection.json", "gains.png"):
        assert (d / name).stat().st_size > 0, name
    assert (out / "two_var.lock.json").stat().st_size > 0
    assert "tau" in (d / "report.md").read_text(encoding="utf-8")
