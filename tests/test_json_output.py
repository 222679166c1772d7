"""``natsynth <command> --json`` (issue 27 item 5): one parseable JSON object on stdout for every
command, with the exit status, the report and the JSON files the command wrote; an error is still
one line on stderr and the object says it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from natsynth.cli import main

ROOT = Path(__file__).resolve().parent.parent
EX = ROOT / "examples"
GOLD = ROOT / "tests" / "golden"


def _json(capsys, argv: list[str]) -> tuple[int, dict, str]:
    rc = main([*argv, "--json"])
    cap = capsys.readouterr()
    return rc, json.loads(cap.out), cap.err


def _common(doc: dict, command: str, rc: int) -> None:
    assert doc["command"] == command and doc["exit"] == rc and doc["ok"] == (rc == 0)
    assert isinstance(doc["report"], str)


def test_synthesize_and_its_result_file(tmp_path, capsys):
    rc, doc, _ = _json(capsys, ["synthesize", str(EX / "fourbar_path.toml"), "-o", str(tmp_path / "r.json")])
    _common(doc, "synthesize", rc)
    assert rc == 0 and doc["files"]["r.json"]["outcome"] == "solved" and "status: SOLVED" in doc["report"]


def test_export_validate_regress_examples(tmp_path, capsys):
    rc, doc, _ = _json(capsys, ["export", str(EX / "fourbar_guidance.toml"), "-o", str(tmp_path / "m.xml")])
    _common(doc, "export", rc)
    assert rc == 0 and (tmp_path / "m.xml").is_file() and doc["files"] == {}
    rc, doc, _ = _json(capsys, ["validate", str(tmp_path / "m.xml"), "--range", "0.3", "0.7", "--points", "5",
                                "-o", str(tmp_path / "v.json")])
    _common(doc, "validate", rc)
    assert rc == 0 and "v.json" in doc["files"]
    name = "five_link_synthesised"
    rc, doc, _ = _json(capsys, ["regress", str(GOLD / f"{name}.xml"), str(GOLD / f"{name}.csv")])
    _common(doc, "regress", rc)
    assert rc == 0
    rc, doc, _ = _json(capsys, ["examples"])
    _common(doc, "examples", rc)
    assert "fourbar_path.toml" in doc["report"]


def test_analyze(tmp_path, capsys):
    rc, doc, _ = _json(capsys, ["analyze", str(EX / "suspensions" / "double_wishbone.toml"), "--travel", "-50", "50",
                                "--steps", "5", "--out", str(tmp_path / "a")])
    _common(doc, "analyze", rc)
    assert rc == 0 and doc["files"]["agreement.json"]["agree"] is True


def test_an_error_is_one_line_on_stderr_and_in_the_object(tmp_path, capsys):
    rc, doc, err = _json(capsys, ["run", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "o")])
    assert rc == 2 and doc["exit"] == 2 and doc["ok"] is False
    assert err.strip() == doc["error"] and len(err.strip().splitlines()) == 1 and "file not found" in err
    assert "files" not in doc


@pytest.mark.slow
@pytest.mark.parametrize("argv, files", [
    (["run", str(EX / "fourbar_guidance.toml")], {"result.json", "validation.json"}),
    (["check", str(EX / "fourbar_path_check.toml"), "--steps", "31"], {"result.json", "validation.json"}),
    (["tune", str(EX / "suspensions" / "double_wishbone_bump_steer.toml"), "--steps", "9"], {"tune.json"}),
    (["explore", str(EX / "fourbar_path.toml"), "--method", "multistart", "--starts", "8", "--workers", "1"], set()),
    (["sensitivity", str(EX / "five_link_motion.toml")], set()),
])
def test_the_commands_with_an_output_set(tmp_path, capsys, argv, files):
    rc, doc, _ = _json(capsys, [*argv, "--out", str(tmp_path / "o")])
    _common(doc, argv[0], rc)
    assert rc in (0, 1) and files <= set(doc["files"]), sorted(doc["files"])


@pytest.mark.slow
def test_montecarlo_and_homotopy(tmp_path, capsys):
    rc, doc, _ = _json(capsys, ["montecarlo", str(EX / "five_link.toml"), "--tolerance", "1=1", "--samples", "4",
                                "--workers", "1", "--out", str(tmp_path / "m")])
    _common(doc, "montecarlo", rc)
    assert rc in (0, 1) and "files" in doc and "montecarlo" in doc["report"]
    pytest.importorskip("bertini")
    from test_homotopy import _spec_text

    spec = tmp_path / "dyad.toml"
    spec.write_text(_spec_text())
    rc, doc, _ = _json(capsys, ["homotopy", str(spec), "--out", str(tmp_path / "h"), "--start-system",
                                "linear_product", "--seed", "7", "--workers", "1"])
    _common(doc, "homotopy", rc)
    assert rc == 0 and doc["files"]["homotopy.json"]["finite"] == 4
