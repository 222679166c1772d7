"""Least-squares function generation: five pairs, three link lengths. The crank drive takes its
radius from the design, so the least-squares design assembles, exports and sweeps; the structural
error per pair is the same in the solver's analysis and in MuJoCo (1e-6 deg) and is plotted."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
from natsynth.mjcf_export import export_mjcf
from natsynth.synth.analysis.kinematics import Analysis, Drive
from natsynth.synth.synthesis import load_spec, synthesize

from natsynth.plots_function import structural_error

EX = Path(__file__).resolve().parent.parent / "examples"


def test_least_squares_fourbar_sweeps_and_agrees(tmp_path):
    model = load_spec(EX / "fourbar_function_ls.toml")
    res = synthesize(model)
    assert res.accepted
    drive = Drive.from_meta(model.meta["drive"])
    assert drive.radius(model, res.design) == res.design["a"]
    inputs = model.constraints[3].fields["angle_deg"]
    targets = model.constraints[4].fields["angle_deg"]
    an = Analysis(model, res.design, res.coordinates["1"], drive)
    q = an.q0
    solver_out, mj_out = [], []
    xml = export_mjcf(model, res.design, res.coordinates["1"])
    m = mujoco.MjModel.from_xml_string(xml)
    from natsynth.validate import sweep

    p = tmp_path / "m.xml"
    p.write_text(xml)
    meas = sweep(p, values=np.radians([inputs[k] for k in model.precision_points]))
    assert meas.ok
    for i, pp in enumerate(model.precision_points):
        q, ok = an.solve(math.radians(inputs[pp]), q)
        assert ok  # the design's crank radius, not the pose's: the drive is consistent
        c = an.coordinates(q)
        solver_out.append(math.degrees(math.atan2(c["2"][1] - c["B"][1], c["2"][0] - c["B"][0])))
        d = meas.path(meas.sites[list(meas.sites).index("2")])[i] - meas.path("B")[i]
        mj_out.append(math.degrees(math.atan2(d[1], d[0])))
    assert m.nq > 0
    err = np.subtract(mj_out, [targets[k] for k in model.precision_points])
    assert np.max(np.abs(np.subtract(solver_out, mj_out))) < 1e-6
    assert 0.05 < np.max(np.abs(err)) < 1.0  # a real compromise: no four-bar meets five pairs
    png = tmp_path / "err.png"
    structural_error(png, "structural error", np.array(list(inputs.values())), np.array(list(targets.values())),
                     np.array(mj_out), np.array(solver_out), tolerance_deg=1.0)
    assert png.stat().st_size > 1000


@pytest.mark.slow  # a whole run: kept out of the default suite's 150 s budget
def test_run_in_mm_and_in_m_writes_the_same_mm_columns(tmp_path):
    """The same four-bar written in mm and in m: `natsynth run` writes its curves in mm (SI inside,
    mm where people read them) with the unit in every column name, and the two files agree."""
    from natsynth.validate.curves import read_curves

    from natsynth.cli import main

    out = {}
    for name in ("fourbar_function_ls", "fourbar_function_mm"):
        d = tmp_path / name
        assert main(["run", str(EX / f"{name}.toml"), "--out", str(d)]) == 0
        out[name] = read_curves(d / "curves_mujoco.csv")
    m, mm = out["fourbar_function_ls"], out["fourbar_function_mm"]
    cols = list(m.columns)
    assert cols == list(mm.columns) and "B.x_mm" in cols and not any(c.endswith("_m") for c in cols)
    assert m.columns["B.x_mm"][0] == 1000.0  # the fixed pivot B at 1 m
    for c in cols:
        np.testing.assert_allclose(mm.columns[c], m.columns[c], rtol=1e-9, atol=1e-9)
