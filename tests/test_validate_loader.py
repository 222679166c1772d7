"""validate has one MJCF loader (issue 24).

Every path (sweep, regression, circuit trace, keyframes, metrics) parses an MJCF only through
``validate.model.load_mjcf`` / ``load_mjcf_text`` (size cap on the open file, quasi-static
options, metadata read once).
"""

from __future__ import annotations

import ast
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
from fourbar_mjcf import four_bar_mjcf
from natsynth.validate import circuit, keyframes, model, quasistatic, sweep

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
