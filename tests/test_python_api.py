"""The Python API builds the same model as the spec file."""

from pathlib import Path

import numpy as np
import pytest
from natsynth.synth import Model, SpecError, load_spec
from natsynth.synth.core.problem import Problem
from natsynth.synth.synthesis import synthesize

EX = Path(__file__).resolve().parent.parent / "examples"


def fourbar_in_code() -> Model:
    m = Model(dim=2, precision_points=["1", "2", "3", "4", "5"], name="fourbar_path")
    m.point("A", fixed=[0.0, 0.0])
    m.point("B", fixed=[10.0, 0.0])
    m.point("1", initial=[3.0, 10.0])
    m.point("2", initial=[8.0, 12.0])
    m.point("3", prescribed={"1": [4.0, 8.0], "2": [4.5, 10.0], "3": [5.0, 11.5],
                             "4": [5.5, 11.0], "5": [6.0, 10.0]})
    for name, v in {"L1A": 10.44, "L12": 5.39, "L2B": 12.17, "L13": 2.24, "L23": 5.66, "W": -12.0}.items():
        m.design_variable(name, v)
    m.add("distance", points=["A", "1"], length="L1A")
    m.add("distance", points=["1", "2"], length="L12")
    m.add("distance", points=["2", "B"], length="L2B")
    m.add("distance", points=["1", "3"], length="L13")
    m.add("distance", points=["2", "3"], length="L23")
    m.add("cross2d", points=["1", "2", "3"], value="W")
    return m


def test_code_and_spec_give_the_same_problem_and_design():
    code, spec = fourbar_in_code(), load_spec(EX / "fourbar_path.toml")
    pc, ps = Problem.from_model(code), Problem.from_model(spec)
    assert (pc.m, pc.nx) == (ps.m, ps.nx)
    np.testing.assert_allclose(pc.residual(pc.x0), ps.residual(ps.x0))
    rc = synthesize(code, step_fraction=0.1, line_search_points=10)
    rs = synthesize(spec, step_fraction=0.1, line_search_points=10)
    for k in rs.design:
        assert rc.design[k] == pytest.approx(rs.design[k], rel=1e-12)


def test_code_errors_name_the_field():
    m = fourbar_in_code()
    with pytest.raises(SpecError, match=r"constraint\[6\]\.points\[1\]: unknown point or vector 'Q'"):
        m.add("distance", points=["A", "Q"], length="L1A")
        Problem.from_model(m)
