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
    assert re.search(r"^natsynth check: \S+ — checks$", out, re.M) and "natsynth run:" not in out  # its own name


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


def _tutorial_spec() -> str:
    page = (HERE.parent / "docs" / "tutorial.md").read_text()
    return re.search(r"```toml\n(.*?)```", page, re.S).group(1)


@pytest.mark.parametrize("tolerance, rc, verdict", [(0.003, 1, "FAIL"), (0.005, 0, "PASS")])
def test_check_of_a_built_design_measures_each_target_in_its_unit(tmp_path, capsys, tolerance, rc, verdict):
    # the tutorial's function generator built with round lengths 300 / 1000 / 800 mm: it assembles
    # at every precision point but misses the asked rocker angles by a few thousandths of a degree;
    # check fits the targets with the joints exact and MuJoCo measures each miss (the closed form:
    # Freudenstein's equation at crank 40, 80, 120 deg gives 88.2321, 95.8885, 110.3640 deg)
    text = _tutorial_spec()
    for k, v in (("crank", 300.0), ("coupler", 1000.0), ("rocker", 800.0)):
        text = re.sub(rf"^{k} = \{{[^}}]*\}}", f"{k} = {{ value = {v} }}", text, flags=re.M)
    text = text.replace('angle_deg = { "1" = 88.23, "2" = 95.89, "3" = 110.36 }',
                        f'angle_deg = {{ "1" = 88.23, "2" = 95.89, "3" = 110.36 }}\ntolerance = {tolerance}')
    spec = tmp_path / "built.toml"
    spec.write_text(text)
    assert main(["check", str(spec), "--out", str(tmp_path / "o"), "--steps", "37"]) == rc
    out = capsys.readouterr().out
    assert f"RESULT: {verdict}" in out
    v = json.loads((tmp_path / "o" / "validation.json").read_text())
    miss = {c["name"][:2]: c["value"] for c in v["checks"] if "output:angle" in c["name"]}
    want = {"P1": 88.2321 - 88.23, "P2": 95.89 - 95.8885, "P3": 110.3640 - 110.36}
    for p, m in want.items():
        assert miss[p] == pytest.approx(abs(m), abs=1e-4)      # the closed form to its 4 printed decimals
