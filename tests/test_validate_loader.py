"""validate has one MJCF loader and one settler (issue 24).

Every path (sweep, regression, circuit trace, keyframes, metrics) parses an MJCF only through
``validate.model.load_mjcf`` / ``load_mjcf_text`` (size cap on the open file, quasi-static
options, metadata read once), and every settle, a sweep station's or a circuit trace's, is judged
by the one test of ``validate.settle``: the last step moved nothing AND every equality holds.
"""

from __future__ import annotations

import ast
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
from fourbar_mjcf import OPTION, four_bar_mjcf
from natsynth.validate import circuit, keyframes, model, quasistatic, sweep
from natsynth.validate.quasistatic import JointHold
from natsynth.validate.settle import SettleOptions, _Settler

VALIDATE = Path(__file__).resolve().parent.parent / "validate"
#: MuJoCo's ways of reading an MJCF (a file or text) into a model or a spec
PARSERS = {"from_xml_path", "from_xml_string", "from_binary_path", "from_file", "from_string", "from_zip"}
LOADERS = {"load_mjcf", "load_mjcf_text"}


def _parser_calls() -> list[tuple[str, str, int]]:
    """(module, enclosing function, line) of every call of a MuJoCo parser under validate/."""
    out = []
    for f in sorted(VALIDATE.rglob("*.py")):
        tree = ast.parse(f.read_text(encoding="utf-8"))
        for fn in ast.walk(tree):
            if not isinstance(fn, ast.FunctionDef):
                continue
            for node in ast.walk(fn):
                if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                        and node.func.attr in PARSERS):
                    out.append((f.name, fn.name, node.lineno))
    return out


def test_every_mjcf_parse_in_validate_is_in_the_one_loader():
    calls = _parser_calls()
    assert calls, "the scan found no parser call at all: it is broken"
    assert {(mod, fn) for mod, fn, _ in calls} <= {("model.py", f) for f in LOADERS}, calls


def _fourbar_file(tmp_path: Path) -> str:
    a, b, c, g = 0.1, 0.35, 0.3, 0.4
    p1 = np.array([a, 0.0])
    d = np.array([g, 0.0]) - p1
    along = (b * b - c * c + d @ d) / (2 * np.linalg.norm(d))
    p2 = p1 + along * d / np.linalg.norm(d) + math.sqrt(b * b - along * along) * np.array([0.0, 1.0])
    p = tmp_path / "fourbar.xml"
    p.write_text(four_bar_mjcf(p1, p2, g, 0.0))
    return str(p)


def test_sweep_circuit_and_keyframes_all_load_through_load_mjcf(tmp_path, monkeypatch):
    calls: list[str] = []
    real, real_text = model.load_mjcf, model.load_mjcf_text

    def counting(source, **kw):
        calls.append("file" if isinstance(source, (str, Path)) else type(source).__name__)
        return real(source, **kw)

    def counting_text(xml, **kw):
        calls.append("text")
        return real_text(xml, **kw)

    monkeypatch.setattr(model, "load_mjcf", counting)
    monkeypatch.setattr(model, "load_mjcf_text", counting_text)
    # the modules bound the names at import: patch where they are used too
    monkeypatch.setattr(quasistatic, "load_mjcf", counting)
    monkeypatch.setattr(keyframes, "load_mjcf_text", counting_text)
    path = _fourbar_file(tmp_path)
    sweep(path, values=[0.0, 0.1], warn=False)
    assert calls == ["file"]
    trace = circuit.trace_circuit(path, ["1", "2"])
    assert calls == ["file", "file"] and trace.closed
    xml = Path(path).read_text()
    keyframes.fit_keyframes(xml, {"k": {"1": (0.1, 0.0, 0.0)}})
    assert calls == ["file", "file", "text"]


def test_the_circuit_trace_gets_the_size_cap_and_the_quasi_static_options(tmp_path):
    path = Path(_fourbar_file(tmp_path))
    slow = path.read_text().replace('timestep="0.01"', 'timestep="0.002"').replace(
        'integrator="discrete"', 'integrator="RK4"')
    path.write_text(slow)
    m = circuit.with_hold_equalities(path)
    assert m.opt.timestep == model.QuasiStatic().timestep
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_DISCRETE
    big = tmp_path / "big.xml"
    with big.open("wb") as f:
        f.truncate(model.MAX_MODEL_BYTES + 1)
    with pytest.raises(model.ModelError, match="larger than|at most|bytes"):
        circuit.trace_circuit(str(big), ["1"])


def test_every_mj_step_in_validate_is_the_one_settler():
    """A second settle loop would bring a second convergence test with it."""
    steps = []
    for f in sorted(VALIDATE.rglob("*.py")):
        for fn in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            if isinstance(fn, ast.FunctionDef):
                steps += [(f.name, fn.name) for node in ast.walk(fn)
                          if isinstance(node, ast.Attribute) and node.attr == "mj_step"]
    assert steps and set(steps) == {("settle.py", "settle")}, steps


def _fighting_equalities_xml() -> str:
    """A slide ``drive`` held by its equality, and a second slide ``j2`` held by two joint
    equalities at 0 and at 1 mm: they fight, ``j2`` comes to rest between them (velocity zero) with
    both violated by 0.5 mm while the drive holds exactly."""
    return f"""<mujoco><compiler angle="radian"/>{OPTION}
<worldbody><body name="slider"><joint name="drive" type="slide" axis="1 0 0"/>
  <geom type="sphere" size="0.01" mass="1"/><site name="s"/></body>
  <body name="other"><joint name="j2" type="slide" axis="0 1 0"/><geom type="sphere" size="0.01" mass="1"/></body>
</worldbody>
<equality><joint name="drive" joint1="drive"/><joint name="pin0" joint1="j2"/>
  <joint name="pin1" joint1="j2" polycoef="0.001 0 0 0 0"/></equality></mujoco>"""


def test_the_settler_refuses_a_state_at_rest_whose_equalities_do_not_hold():
    m = model.load_mjcf_text(_fighting_equalities_xml()).model
    drv = model.resolve_drive(m, None)
    st = _Settler(m, drv, SettleOptions(max_steps=200))
    n, settled = st.settle(0.0)
    mujoco.mj_fwdPosition(m, st.d)
    assert n == 200 and not settled
    assert float(np.abs(st.qvel).max()) * m.opt.timestep < 1e-10      # it does not move any more ...
    assert float(np.abs(st.d.efc_pos[:st.ne]).max()) > 1e-4             # ... but nothing holds


def test_the_circuit_trace_settles_by_the_same_test(tmp_path):
    p = tmp_path / "fight.xml"
    p.write_text(_fighting_equalities_xml())
    qs = JointHold(circuit.with_hold_equalities(p))
    ok, viol = qs.go(0.0)
    assert abs(qs.value) < 1e-12 and float(np.abs(qs.d.qvel).max()) < 1e-8   # held, at rest ...
    assert viol > 1e-4 and not ok                                            # ... and not settled
