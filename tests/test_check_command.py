"""``natsynth check``: an existing design verified as given (issue 22 item 2). Expected flags and
limit positions from the closed-form four-bar (tests/fourbar_closed_form.py), not from natsynth."""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from natsynth.cli import main

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from fourbar_closed_form import classify  # noqa: E402

EX = HERE.parent / "examples"
CHECK = (EX / "fourbar_path_check.toml").read_text()
DESIGN = json.loads((HERE / "data" / "example1_real_designs.json").read_text())["designs"][0]


def _closed_form():
    import test_classifier_example1 as t

    return classify(t._configs(DESIGN), *t.DRIVES["A-1"])


def test_check_holds_every_design_variable_and_finds_the_branch_defect(tmp_path, capsys):
    # the spec with its design variables free: check holds them all and says which
    spec = tmp_path / "free.toml"
    spec.write_text(CHECK.replace(", fixed = true", ""))
    rc = main(["check", str(spec), "--out", str(tmp_path / "o"), "--steps", "31"])
    out = capsys.readouterr().out
    assert rc == 1
    first = out.splitlines()[0]
    assert first.startswith("natsynth check: the design as given (6 design variables held, 6 of them free")
    res = json.loads((tmp_path / "o" / "result.json").read_text())
    assert res["design"] == pytest.approx(DESIGN, rel=0, abs=0)      # held: not one bit moved
    v = json.loads((tmp_path / "o" / "validation.json").read_text())
    exp = _closed_form()
    assert v["branches_solver"]["defects"] == exp["defects"] == ["branch"]
    # the closed form's limit positions: |r1 - B| = L12 +- L2B
    lim = sorted(d["drive_deg"] for d in v["branches_solver"]["limit_positions"])
    assert np.allclose(lim, sorted(exp["ref_limits_deg"]), atol=1e-6)
    assert np.allclose(sorted(v["branches_mujoco"]["limit_positions_deg"]), sorted(exp["ref_limits_deg"]), atol=1e-6)
    assert "branch defect; P4→P5 passes limit position(s) at 72.2107" in out


def test_check_names_each_precision_point_its_starts_do_not_assemble(tmp_path, capsys):
    # the paper's "very bad" single start for every precision point (Table 2): from it Gauss-Newton
    # with the design held stops at a stationary point with P4 and P5 unassembled
    spec = tmp_path / "bad.toml"
    text = re.sub(r'(\[points\.1\][^\n]*\n)initial = \{[^\n]*\}', r'\1initial = [3.0, 10.0]', CHECK)
    text = re.sub(r'(\[points\.2\][^\n]*\n)initial = \{[^\n]*\}', r'\1initial = [8.0, 12.0]', text)
    spec.write_text(text)
    rc = main(["check", str(spec), "--out", str(tmp_path / "o")])
    out = capsys.readouterr().out
    assert rc == 1
    line = next(ln for ln in out.splitlines() if "does not assemble at precision point(s)" in ln)
    assert re.search(r"precision point\(s\) 4 \(coupler_23 off by [0-9.e-]+ of the size\), 5 \(", line), line
    assert "RESULT: FAIL (the held design does not assemble)" in out
    assert (tmp_path / "o" / "result.failed.json").is_file() and not (tmp_path / "o" / "result.json").exists()


def test_check_takes_no_method(tmp_path, capsys):
    # nothing is solved for: a --method is a usage error (one line, exit 2), not silently ignored
    rc = main(["check", str(EX / "fourbar_path_check.toml"), "--out", str(tmp_path / "o"), "--method", "gn"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "--method" in err
