"""Resumable proofs (--resume FILE, selector.selection.resume): a search cut short and resumed
gives the answer of one run to the end; a proof is refused on another engine file or other
settings, in one line naming the file and the field."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
STAGED = str(ROOT / "engines" / "staged_combustion.yaml")
MULTI = str(ROOT / "engines" / "multi_chamber.yaml")

#: What the answer is: every field but the run's own (time, counts, how the bound was proven).
ANSWER = ("selection", "added_states", "feasible", "max_error", "gain_error", "lower_bound",
          "proven", "gap", "criteria")


def _json(cli, tmp_path, name, *argv):
    path = tmp_path / f"{name}.json"
    code, out, err = cli([*argv, "--json", str(path), "-q", "--jobs", "1"])
    assert code in (0, 1), err
    return json.loads(path.read_text()), str(path)


@pytest.mark.parametrize("algorithm", ["levels", "tree"])
def test_a_scan_cut_short_and_resumed_gives_the_answer_of_one_run(cli, tmp_path, algorithm):
    settings = [STAGED, "--fmax", "50", "--tolerance", "5%", "--algorithm", algorithm]
    whole, _ = _json(cli, tmp_path, "whole", *settings)
    assert whole["proven"] and whole["added_states"] == 7
    cut, path = _json(cli, tmp_path, "cut", *settings, "--budget", "3000")
    assert cut["stopped_by"] == "budget" and 0 < cut["proof"]["lower_bound"] < 7
    assert cut["proof"]["incumbent"] is None
    resumed, _ = _json(cli, tmp_path, "resumed", *settings, "--resume", path)
    assert {k: resumed[k] for k in ANSWER} == {k: whole[k] for k in ANSWER}
    start = cut["proof"]["lower_bound"]
    assert resumed["lower_bound_reason"].endswith(
        f"levels below {start} excluded by the run recorded in {path}")
    # the resumed run scored only the levels above the recorded bound: fewer combinations
    assert resumed["evaluated"] < whole["evaluated"]


def test_a_proof_of_another_engine_or_other_settings_is_refused(cli, tmp_path):
    _, path = _json(cli, tmp_path, "cut", STAGED, "--fmax", "50", "--tolerance", "5%",
                    "--budget", "3000", "--algorithm", "levels")
    other = tmp_path / "other.yaml"
    shutil.copy(STAGED, other)
    other.write_text(other.read_text() + "\n# one more line: other bytes\n")
    code, out, err = cli([str(other), "--fmax", "50", "--tolerance", "5%", "--resume", path,
                          "-q"])
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert path in err and "proof.engine_sha256" in err and "Traceback" not in err
    code, out, err = cli([STAGED, "--fmax", "50", "--tolerance", "4%", "--resume", path, "-q"])
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert path in err and "proof.settings_sha256" in err
    code, out, err = cli([STAGED, "--fmax", "50", "--tolerance", "5%", "--resume",
                          str(tmp_path / "missing.json"), "-q"])
    assert code == 2 and "missing.json" in err and "Traceback" not in err


@pytest.mark.slow
def test_auto_cut_short_and_resumed_on_the_13_delay_engine_keeps_its_incumbent(cli, tmp_path):
    settings = [MULTI, "--fmax", "50", "--tolerance", "5%"]
    first, path = _json(cli, tmp_path, "first", *settings, "--time-limit", "8")
    assert first["feasible"] and first["proof"]["incumbent"] == {
        k: v["approximant"] for k, v in first["selection"].items()}
    second, _ = _json(cli, tmp_path, "second", *settings, "--time-limit", "8", "--resume",
                      path)
    # the incumbent stays the answer unless a cheaper set is found; the bound only grows
    assert second["feasible"] and second["added_states"] <= first["added_states"]
    assert second["lower_bound"] >= first["lower_bound"]
    assert "excluded by the run recorded in" in second["lower_bound_reason"]


def test_a_proof_given_to_a_batch_is_refused_not_ignored(cli, tmp_path):
    _, path = _json(cli, tmp_path, "cut", STAGED, "--fmax", "50", "--tolerance", "5%",
                    "--budget", "3000", "--algorithm", "levels")
    twin = tmp_path / "twin.yaml"
    shutil.copy(STAGED, twin)
    # two variants of one model: a batch, whose robust search has no proof to continue
    code, out, err = cli([STAGED, str(twin), "--fmax", "50", "--resume", path, "-q",
                          "--jobs", "1"])
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "--resume" in err and "batch" in err and "Traceback" not in err


@pytest.mark.parametrize("text", ['{"engine": "x"}', "[1, 2]", '{"proof": "x"}'])
def test_a_json_without_a_proof_is_refused_in_the_library_s_words(tmp_path, text):
    from selector.errors import InputError
    from selector.selection.resume import read_proof
    path = tmp_path / "no_proof.json"
    path.write_text(text)
    with pytest.raises(InputError) as info:
        read_proof(str(path), "0" * 64, spec=None)
    message = str(info.value)
    assert str(path) in message and "field 'proof'" in message
    assert "--" not in message            # a library message names no command-line flag


def test_a_proof_file_that_cannot_be_read_is_named_as_the_proof_to_resume_from(tmp_path):
    """A missing file or a folder: the one line says it was the proof to resume from (it said
    only "x.json: No such file or directory"), in the library's words."""
    from selector.errors import InputError
    from selector.selection.resume import read_proof
    for path in (tmp_path / "none.json", tmp_path):
        with pytest.raises(InputError) as info:
            read_proof(str(path), "0" * 64, spec=None)
        message = str(info.value)
        assert message.startswith("the proof to resume from cannot be read: ") and \
            str(path) in message and "--" not in message and "\n" not in message


def _edited(path: str, tmp_path, name: str, **proof) -> str:
    doc = json.loads(Path(path).read_text())
    doc["proof"].update(proof)
    out = tmp_path / f"{name}.json"
    out.write_text(json.dumps(doc))
    return str(out)


def test_a_proof_that_contradicts_itself_is_refused_naming_the_field(cli, tmp_path):
    """The staged engine's whole run proves 7 states minimal (levels 0-6 exhausted); a record
    edited to claim more, or naming sets this search has not, is refused -- not taken as the
    answer (a lower bound above the set's own cost printed "proven minimal") nor dropped."""
    settings = [STAGED, "--fmax", "50", "--tolerance", "5%"]
    whole, path = _json(cli, tmp_path, "whole", *settings)
    assert whole["proven"] and whole["added_states"] == 7
    inc = whole["proof"]["incumbent"]
    none = {k: "none" for k in inc}                       # 0 added states
    cases = [({"lower_bound": 8}, "proof.lower_bound"),    # above its set's 7 states
             ({"lower_bound": 1, "incumbent": none}, "proof.lower_bound"),
             ({"incumbent": {**inc, "tau22": "XYZ"}}, "proof.incumbent"),
             ({"incumbent": {k: v for k, v in inc.items() if k != "tau22"}},
              "proof.incumbent"),
             ({"incumbent": {**inc, "not_a_delay": "P1,1"}}, "proof.incumbent")]
    for i, (proof, field) in enumerate(cases):
        edited = _edited(path, tmp_path, f"edited{i}", **proof)
        code, out, err = cli([*settings, "--resume", edited, "-q", "--jobs", "1"])
        assert code == 2 and len(err.strip().splitlines()) == 1, (proof, err)
        assert edited in err and field in err and "Traceback" not in err, (proof, err)
    # the record as written is accepted: the bound equal to its set's cost proves it minimal
    resumed, _ = _json(cli, tmp_path, "resumed", *settings, "--resume", path)
    assert {k: resumed[k] for k in ANSWER} == {k: whole[k] for k in ANSWER}
