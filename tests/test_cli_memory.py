"""``--memory MB``: the streamed solves' block budget from the command line (issue 23)."""

import json
from pathlib import Path

from conftest import run_cli

ENGINE = str(Path(__file__).parent / "data" / "four_delay.yaml")


def test_memory_flag_changes_the_blocks_not_the_answer(tmp_path, monkeypatch):
    import selector.linalg as linalg
    seen = []
    real = linalg.budget

    def spy():
        b = real()
        seen.append(b.bytes)
        return b
    monkeypatch.setattr(linalg, "budget", spy)
    out = {}
    for mb in (None, 1):
        js = tmp_path / f"{mb}.json"
        argv = [ENGINE, "-q", "--json", str(js)] + ([] if mb is None else ["--memory", str(mb)])
        assert run_cli(argv)[0] == 0
        out[mb] = json.loads(js.read_text())
    assert 1 << 20 in seen and 256 << 20 in seen          # the budget was in force, then not
    assert linalg.budget().bytes == 256 << 20             # restored after the run
    a, b = out[None], out[1]
    assert a["selection"] == b["selection"] and a["added_states"] == b["added_states"]
    assert abs(a["max_error"] - b["max_error"]) <= 1e-12 * a["max_error"]


def test_memory_flag_must_be_positive():
    code, _, err = run_cli([ENGINE, "--memory", "-5"])
    assert code == 2 and "--memory must be a positive number of MB" in err
