"""mjcf_export needs only synth's core, and an export runs no Newton solve (issue 24).

The exporter reads the model, the problem and its layout, the constraint kinds and the errors; it
evaluates the design's equations once at the pose it is given and refuses one that does not
assemble. Polishing a pose is kinematic analysis, done by the app (``natsynth.export_pose``).
"""

from __future__ import annotations

import importlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from natsynth.mjcf_export import ExportError, export_mjcf
from suspension_pp2 import build as suspension

from natsynth.errorpath import describe
from natsynth.export_pose import assembled_pose

ROOT = Path(__file__).parent.parent

#: what the exporter must not load: the solvers, the synthesis front and everything only a
#: synthesis or an analysis needs
FORBIDDEN = tuple(f"natsynth.synth.{m}" for m in (
    "solvers", "spec", "analysis", "strategies", "suspension", "synthesis", "homotopy"))

FOURBAR = """
import sys
from natsynth.mjcf_export import export_mjcf
from natsynth.synth.core.model import Model

m = Model(2, ["1"], name="fourbar")
pose = {"A": [0.0, 0.0], "1": [1.0, 2.0], "2": [4.0, 3.0], "B": [5.0, 0.0]}
for p in "AB":
    m.point(p, fixed=pose[p])
for p in "12":
    m.point(p, initial=pose[p])
for a, b in (("A", "1"), ("1", "2"), ("2", "B")):
    m.add("distance", points=[a, b], length=sum((x - y) ** 2 for x, y in zip(pose[a], pose[b])) ** 0.5)
m.meta = {"body": [{"name": "crank", "points": ["A", "1"]}, {"name": "coupler", "points": ["1", "2"]},
                   {"name": "rocker", "points": ["2", "B"]}],
          "drive": {"kind": "crank", "pivot": "A", "point": "1"}}
assert "natsynth:pose_residual" in export_mjcf(m, {}, pose)
"""


def _loaded(code: str) -> list[str]:
    p = subprocess.run([sys.executable, "-c", f"{code}\nimport json, sys; print(json.dumps(sorted(sys.modules)))"],
                       cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout.splitlines()[-1])


def test_importing_the_exporter_loads_no_solver():
    mods = _loaded("import natsynth.mjcf_export")
    assert "natsynth.synth.core.model" in mods  # it did import synth's core (the list below is not empty by accident)
    assert [m for m in mods if m.startswith(FORBIDDEN)] == []


def test_an_export_loads_no_solver():
    mods = _loaded(FOURBAR)
    assert "natsynth.synth.core.problem" in mods  # the pose was checked on the compiled problem
    assert [m for m in mods if m.startswith(FORBIDDEN)] == []


@pytest.fixture(scope="module")
def fourbar_path():
    from natsynth.synth.spec.load import solver_options
    from natsynth.synth.synthesis import load_spec, synthesize

    model = load_spec(ROOT / "examples" / "fourbar_path.toml")
    res = synthesize(model, **solver_options(model))
    assert res.solved, res.message
    pose, correction = assembled_pose(model, res.design, res.coordinates["1"])
    return model, res.design, pose, correction


def _no_solves(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every Newton step and solve entry point of synth (and numpy's solvers) raises."""
    def boom(*a, **k):
        raise AssertionError("the exporter solved something")

    for module, names in (("natsynth.synth.solvers.common", ("normal_step", "lu_solve")),
                          ("natsynth.synth.solvers.front", ("solve",)),
                          ("natsynth.synth.synthesis", ("synthesize",)),
                          ("natsynth.synth.analysis.assembly", ("assemble", "sweep_travel", "design_from_pose")),
                          ("natsynth.synth.analysis.kinematics", ("lu_solve", "_newton_step")),
                          ("numpy.linalg", ("solve", "lstsq", "pinv")),
                          ("scipy.sparse.linalg", ("spsolve", "splu", "lsqr"))):
        mod = importlib.import_module(module)
        for name in names:
            monkeypatch.setattr(mod, name, boom)
    an = importlib.import_module("natsynth.synth.analysis.kinematics").Analysis
    for name in ("solve", "_solve", "sweep"):
        monkeypatch.setattr(an, name, boom)


@pytest.mark.parametrize("which", ["fourbar_path", "suspension"])
def test_an_assembled_pose_exports_the_same_file_with_every_solver_disabled(which, request, monkeypatch):
    if which == "suspension":
        model, design, pose = suspension(travel=0.05)
        correction = None
    else:
        model, design, pose, correction = request.getfixturevalue("fourbar_path")
    want = export_mjcf(model, design, pose, pose_correction=correction)
    _no_solves(monkeypatch)
    assert export_mjcf(model, design, pose, pose_correction=correction) == want


def test_a_pose_off_by_1e_3_is_refused_in_one_line(fourbar_path):
    model, design, pose, _ = fourbar_path
    off = {**pose, "2": list(np.add(pose["2"], [1e-3, 0.0]))}
    with pytest.raises(ExportError) as e:
        export_mjcf(model, design, off)
    reason = e.value.reason
    assert "\n" not in str(e.value)
    assert "does not assemble" in reason and "constraint '" in reason and "tolerance" in reason
    assert "assemble the pose" in reason
    line, code = describe(e.value)
    assert code == 2 and "\n" not in line and "check_pose" not in line  # the CLI line has no Python keyword
    # the same pose polished first (what natsynth's export and run do) is written
    polished, correction = assembled_pose(model, design, off)
    assert 1e-4 < correction < 1e-2
    assert "natsynth:pose_correction" in export_mjcf(model, design, polished, pose_correction=correction)
