"""Golden camber curves: the committed suspensions still measure the same in MuJoCo, a 1 mm move of
one hardpoint is caught with a readable diff, and today's synthesis reproduces the golden design."""

from pathlib import Path

import mujoco
import numpy as np
import pytest
from conftest import read_csv_with_defaults

from natsynth import validate
from natsynth.cli import main

GOLD = Path(__file__).resolve().parent / "golden"
EX = Path(__file__).resolve().parent.parent / "examples"


@pytest.mark.parametrize("name", ["five_link_original", "five_link_synthesised"])
def test_golden_files_pass(name, capsys):
    rep = validate.regress(GOLD / f"{name}.xml", GOLD / f"{name}.csv")
    assert rep.ok, rep.text()
    assert main(["regress", str(GOLD / f"{name}.xml"), str(GOLD / f"{name}.csv")]) == 0
    assert "PASS" in capsys.readouterr().out


def _moved_hardpoint(tmp_path, site="1", delta=(0.001, 0.0, 0.0)) -> Path:
    """The golden model with one chassis hardpoint moved (the rod keeps its length)."""
    spec = mujoco.MjSpec.from_file(str(GOLD / "five_link_synthesised.xml"))
    s = next(x for x in spec.sites if x.name == site)
    s.pos = np.asarray(s.pos) + np.asarray(delta)
    # the tendon equality holds the length written at qpos0 + polycoef[0]: keep the design length
    m_old = mujoco.MjModel.from_xml_path(str(GOLD / "five_link_synthesised.xml"))
    d_old = mujoco.MjData(m_old)
    mujoco.mj_forward(m_old, d_old)
    m_new = spec.compile()
    d_new = mujoco.MjData(m_new)
    mujoco.mj_forward(m_new, d_new)
    for eq in spec.equalities:
        if eq.type == mujoco.mjtEq.mjEQ_TENDON:
            t_old = mujoco.mj_name2id(m_old, mujoco.mjtObj.mjOBJ_TENDON, eq.name1)
            eq.data[0] = d_old.ten_length[t_old] - d_new.ten_length[t_old]
    out = tmp_path / "moved.xml"
    out.write_text(spec.to_xml())
    return out


def test_one_hardpoint_moved_by_1mm_fails_readably(tmp_path, capsys):
    moved = _moved_hardpoint(tmp_path)
    rep = validate.regress(moved, GOLD / "five_link_synthesised.csv")
    assert not rep.ok
    text = rep.text()
    assert "camber_deg" in text and "FAIL" in text
    assert main(["regress", str(moved), str(GOLD / "five_link_synthesised.csv")]) == 1
    out = capsys.readouterr().out
    assert "FAIL" in out and "camber_deg" in out and "lateral_mm" in out


def test_todays_synthesis_matches_the_golden_curves(tmp_path):
    """synthesize → export → MuJoCo again: the camber curve has not moved (to 1e-6 deg)."""
    out = tmp_path / "run"
    assert main(["run", str(EX / "five_link_motion.toml"), "--out", str(out)]) == 0
    # every CSV of a wheel run (curves and goldens) reads with pandas' / genfromtxt's defaults
    csvs = sorted(out.glob("*.csv"))
    assert {"golden_original.csv", "golden_synthesised.csv", "curves_mujoco.csv"} <= {c.name for c in csvs}
    for c in csvs:
        assert len(read_csv_with_defaults(c)) >= 2, c.name
    meas = validate.sweep(str(out / "model.xml"), values=np.linspace(-0.1, 0.1, 201), warn=False)
    validate.assert_matches_golden(meas, GOLD / "five_link_synthesised.csv",
                                   {"camber_deg": 1e-6, "lateral_mm": 1e-5, "toe_deg": 1e-6})
