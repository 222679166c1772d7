"""Synthesis in characteristic units (synth.solvers.scaling): the same mechanism at any size and in any
unit is the same nondimensional problem — same design, iterations and verdicts with gn, lm, trf —
and every field of every kind is scaled to its own length power."""

from __future__ import annotations

import copy
from pathlib import Path

import natsynth.synth.solvers.scaling as scaling
import numpy as np
import pytest
from natsynth.synth.core.constraints import KINDS
from natsynth.synth.core.model import Model
from natsynth.synth.core.problem import Problem
from natsynth.synth.spec.load import model_from_dict, read_toml
from natsynth.synth.spec.units import to_si
from natsynth.synth.synthesis import synthesize

EX = Path(__file__).resolve().parent.parent / "examples"
#: the two four-bars of the acceptance line: exact (the paper's wiper) and least squares
SPECS = ("wiper_linkage1.toml", "fourbar_function_ls.toml")


def _sized(doc: dict, factor: float, units: str = "m") -> dict:
    """``doc`` with every length written ×``factor`` (by hand, independently of synth.spec.units: the
    four-bar specs hold lengths only in coordinates and link-length design variables)."""
    d = copy.deepcopy(doc)
    d["mechanism"]["units"] = units
    for body in d["points"].values():
        for k in ("fixed", "initial"):
            if k in body:
                v = body[k]
                body[k] = ({p: [factor * x for x in c] for p, c in v.items()} if isinstance(v, dict)
                           else [factor * x for x in v])
    for v in d["design"].values():
        for k in ("value", "lower", "upper"):
            if isinstance(v, dict) and k in v:
                v[k] *= factor
    return d


def _variants(spec: str) -> dict[str, tuple[Model, float]]:
    """The same mechanism three ways: in m, ×1000 in m, and in mm; with the factor from each
    variant's numbers to the first's."""
    doc = read_toml(EX / spec)
    return {"m": (model_from_dict(_sized(doc, 1.0)), 1.0),
            "m x1000": (model_from_dict(_sized(doc, 1000.0)), 1000.0),
            "mm": (model_from_dict(_sized(doc, 1000.0, "mm")), 1.0)}


def _verdict(r) -> tuple:
    return (r.iterations, r.status, r.stop_reason, r.outcome, r.solved, r.accepted, r.rank.rank,
            [t["met"] for t in r.assessment.targets])


@pytest.mark.parametrize("spec", SPECS)
@pytest.mark.parametrize("method", ["gn", "lm", "trf"])
def test_same_mechanism_at_any_scale_and_unit(spec, method):
    res = {k: (synthesize(m, method=method), f) for k, (m, f) in _variants(spec).items()}
    ref, _ = res["m"]
    assert ref.accepted, (spec, method, ref.outcome)
    for name, (r, f) in res.items():
        assert _verdict(r) == _verdict(ref), name
        for k, v in ref.design.items():
            assert r.design[k] / f == pytest.approx(v, rel=1e-9, abs=0), (name, k)
        # the answer is in the model's own units: coordinates, objective, residual report
        assert r.coordinates["1"]["B"][0] / f == pytest.approx(ref.coordinates["1"]["B"][0], rel=1e-12)
        assert r.cost_history[-1] == pytest.approx(r.objective_final, rel=1e-12)
        for c, cr in zip(r.constraints, ref.constraints):
            assert c["label"] == cr["label"]
        for t, tr in zip(r.assessment.targets, ref.assessment.targets):
            assert t["unit"] == tr["unit"]
            k = {"deg": 0, "1": 0, "length": 1}.get(t["unit"])
            k = int(t["unit"].partition("^")[2]) if k is None else k
            assert t["off"] / f**k == pytest.approx(tr["off"], rel=1e-7, abs=1e-9), (name, t["unit"])


def test_x1000_fourbar_with_trf_solves_right():
    """The least-squares four-bar ×1000 in metres: as written, trf wanders to a wrong design (a =
    357 instead of 415.7) and a rank-deficient Jacobian (20 < 23); in characteristic units it
    finds the same design as the 1 m four-bar, full rank."""
    doc = read_toml(EX / "fourbar_function_ls.toml")
    big = model_from_dict(_sized(doc, 1000.0))
    r = synthesize(big, method="trf")
    small = synthesize(model_from_dict(_sized(doc, 1.0)), method="gn")
    assert r.rank.rank == r.rank.n_unknowns == 23
    assert r.accepted and not r.rank.undetermined_design
    for k, v in small.design.items():  # the same least-squares minimum as gn finds at 1 m
        assert r.design[k] == pytest.approx(1000.0 * v, rel=1e-6)
    assert r.design["a"] == pytest.approx(415.739, abs=1e-3)


def test_without_scaling_the_sizes_disagree(monkeypatch):
    """What the scaling is for: switched off, the ×1000 four-bar takes another path (and gn does
    not converge in its 200 iterations) — the tests above then fail."""
    monkeypatch.setattr(scaling, "ENABLED", False)
    doc = read_toml(EX / "wiper_linkage1.toml")
    r1 = synthesize(model_from_dict(_sized(doc, 1.0)), method="gn")
    r2 = synthesize(model_from_dict(_sized(doc, 1000.0)), method="gn")
    assert r1.solved and not r2.solved and r1.iterations != r2.iterations


def test_characteristic_length():
    m = model_from_dict(_sized(read_toml(EX / "fourbar_function_ls.toml"), 1000.0))
    pts = np.array([[0, 0], [1000, 0]] + [c for e in ("1", "2") for c in m.entities[e].initial.values()])
    assert scaling.characteristic_length(m) == pytest.approx(np.linalg.norm(pts.max(0) - pts.min(0)))
    one = Model(2, ["1"])
    one.point("A", fixed=[3.0, 4.0])
    one.meta["spec_units"] = "m"
    assert scaling.characteristic_length(one) == 1.0  # a single point: nothing to scale by
    assert scaling.scaled(one) is None


# -- every field of every kind ------------------------------------------------------------------
def test_unitless_spec_is_scaled_too(monkeypatch):
    """A spec without a unit is scaled like one with (synth.solvers.scaling.UNITLESS, see its docstring);
    the switch turns it off."""
    m = model_from_dict(read_toml(EX / "wiper_linkage1.toml"))
    assert scaling.scaled(m) is not None
    monkeypatch.setattr(scaling, "UNITLESS", False)
    assert scaling.scaled(m) is None


def test_field_table_covers_every_kind():
    """A new kind must say the length power of each of its fields (its ``field_powers``; the
    module-level table synth.spec.units.FIELD_POWERS it replaces is gone): defining a kind that
    does not is a TypeError (tests/test_kind_names.py), so every registered kind has them."""
    for name, cls in KINDS.items():
        assert set(cls.field_powers) == set(cls.fields), name


def _every_kind_3d() -> Model:
    m = Model(3, ["1", "2"])
    m.design_variable("L", 0.8, lower=0.1, upper=5.0)
    m.design_variable("H", 0.3, fixed=True)            # held: scaled like any length
    m.design_variable("c1", 0.35)                      # lincomb coefficient on a unit vector: length
    m.design_variable("k", 0.6)                        # lincomb coefficient on a segment: none
    m.design_variable("th", 0.9, lower=0.1, upper=3.0)  # an angle: never scaled
    m.design_variable("D", 0.25)                       # dot of two segments: length²
    m.design_variable("V", 0.02)                       # linedet value
    m.point("A", fixed=[0.0, 0.0, 0.0])
    m.point("B", fixed=[1.2, "H", 0.1])
    m.point("C", fixed=[0.2, 1.1, 0.4])
    m.point("P", initial={"1": [0.5, 0.6, 0.2], "2": [0.4, 0.7, 0.3]})
    m.point("Q", initial={"1": [1.0, 0.9, 0.5], "2": [1.1, 0.8, 0.6]})
    m.point("R", prescribed={"1": [0.3, 0.2, 0.9], "2": [0.35, 0.25, 0.8]})
    m.vector("u", initial=[0.6, 0.9, 0.1])  # not unit yet: its unit row is not zero
    m.vector("w", fixed=[0.0, 0.0, 1.0])
    m.add("distance", points=["A", "P"], length="L", tolerance=0.01)
    m.add("distance", points=["P", "Q"], length=0.7)
    m.add("angle", a=["A", "P"], b="u", la="L", angle="th")
    m.add("angle", a="u", b="w", angle_deg=80.0, tolerance=0.5)
    m.add("dot", a=["A", "P"], b=["B", "Q"], value="D")
    m.add("dot", a=["A", "P"], b="w", value=0.3)
    m.add("dot", a="u", b="w", value=0.15)
    m.add("triple", a=["A", "P"], b=["A", "Q"], c="w", value=0.05)
    m.add("collinear", a=["P", "Q"], b="u")
    m.add("unit", vector="u")
    m.add("coordinate", point="Q", axis="z", value={"1": 0.5, "2": 0.6})
    m.add("coordinate", point="u", axis="x", value=0.6)
    m.add("position", point="P", target=[0.5, 0.6, 0.2], at=["1"], tolerance=0.001)
    m.add("lincomb", point="Q", origin="P", basis=["u", "w"], coefficients=["c1", 0.2])
    m.add("lincomb", point="Q", origin="C", basis=[["A", "P"]], coefficients=["k"])
    m.add("lincomb", point="u", basis=[["A", "B"]], coefficients=[0.5])  # a vector: coefficient 1/length
    m.add("point_on_line", point="Q", origin="B", direction="u")
    m.add("point_on_line", point="Q", origin="B", direction=["A", "C"])
    m.add("point_on_plane", point="P", origin="C", normal="w")
    m.add("point_on_plane", point="P", origin="C", normal=["A", "B"])
    m.add("linedet", lines=[["A", "P"], ["B", "Q"], ["C", "P"], ["A", "w"], ["B", "u"], ["R", "Q"]],
          value="V")
    m.add("linedet", lines=[["A", "P"], ["B", "Q"], ["C", "P"], ["A", "w"], ["B", "u"], ["R", "Q"]],
          min=0.001)
    m.add("anchor", design="L")
    m.add("anchor", design="L", reference=0.75)
    m.add("anchor", point="P", reference=[0.5, 0.5, 0.5])
    m.add("anchor", point="u")
    m.vector("r", fixed=[1.0, 0.0, 0.0])
    m.add("point_on_circle", point="Q", centre="A", axis="w", radius="L", offset=0.2)
    m.add("joint_angle", point="P", centre="A", axis="w", reference="r", radius=0.4,
          angle_deg={"1": 30.0, "2": 50.0})
    m.add("joint_slide", point="Q", origin="B", axis="w", value={"1": 0.3, "2": 0.4})
    m.add("collinear", a=["P", "Q"], b="u", rows=["x", "z"])
    m.add("distance", points=["A", "C"], length=1.2)  # constants only: a target check
    m.meta.update(units="m", spec_units="m")
    m.meta["drive"] = {"kind": "coordinate", "point": "Q", "axis": "z", "range": [0.1, 0.9]}
    m.meta["analysis"] = {"sweep_step": 0.01, "lateral_tolerance": 0.002}
    return m


def _every_kind_2d() -> Model:
    m = Model(2, ["1", "2", "3"])
    m.design_variable("a", 0.4, lower=0.05)
    m.design_variable("xi", 0.3)
    m.design_variable("G", 0.1)
    m.point("A", fixed=[0.0, 0.0])
    m.point("B", fixed=[1.0, 0.1])
    m.point("P", initial={"1": [0.3, 0.3], "2": [0.1, 0.4], "3": [-0.1, 0.38]})
    m.point("Q", initial={"1": [1.2, 0.8], "2": [1.1, 0.9], "3": [0.95, 0.92]})
    m.point("S", initial=[0.6, 0.9])
    m.add("angle2d", point="P", origin="A", length="a", angle_deg={"1": 40.0, "2": 60.0, "3": 80.0},
          tolerance=0.5)
    m.add("local2d", point="S", origin="P", axis="Q", xi="xi", eta=0.2)
    m.add("cross2d", points=["A", "P", "Q"], value="G")
    m.add("cross2d", points=["B", "P", "Q"], value={"1": 0.1, "2": 0.2, "3": 0.3})
    m.add("distance", points=["P@1", "P@3"], length=0.3)  # tied across precision points
    m.add("point_on_line", point="S", origin="A", direction=["A", "B"])
    m.add("position", point="S", target={"1": [0.6, 0.9], "2": [0.6, 0.8], "3": [0.5, 0.9]},
          components=["x", "y"])
    m.vector("v", fixed=[0.6, 0.8])
    m.add("joint_slide", point="S", origin="A", axis="v", value={"1": 0.5, "2": 0.6, "3": 0.7})
    m.meta.update(units="m", spec_units="m")
    return m


@pytest.mark.parametrize("build", [_every_kind_3d, _every_kind_2d])
def test_every_row_divided_by_its_length_power(build):
    """The scaled model's rows are the model's rows ÷ L^k, k from each kind's own row_powers():
    a field scaled to the wrong power (or not at all) breaks its row."""
    m = build()
    sc = scaling.scaled(m)
    assert sc is not None
    L = sc.length
    po, ps = Problem.from_model(m), Problem.from_model(sc.model)
    f = sc.x_factor(ps)
    assert np.allclose(ps.x0 * f, po.x0, rtol=1e-10, atol=0)
    # away from the start, where some rows hold by construction and would check nothing
    xo = po.x0 + 0.1 * np.sin(np.arange(po.nx) + 1.0)
    zo, zs = po.z(xo), ps.z(xo / f)
    assert [i.label for i in po.instances + po.checks] == [i.label for i in ps.instances + ps.checks]
    for io, is_ in zip(po.instances + po.checks, ps.instances + ps.checks):
        eo = io.kind.compute_error([zo[ix] for ix in io.index])
        es = is_.kind.compute_error([zs[ix] for ix in is_.index])
        k = io.kind.row_powers().astype(float)
        assert np.array_equal(k, is_.kind.row_powers())
        if io.kind.name == "anchor" and "design" in io.fields:
            # a minimum-change row of a design variable has that variable's power (the kind, which
            # does not know it, declares 0; soft rows are never judged against size**k)
            k = k + sc.design_power[io.fields["design"]]
        assert np.abs(eo).max() > 0, io.label  # a row that vanishes would check nothing
        np.testing.assert_allclose(es * L**k, eo, rtol=1e-9, atol=1e-12 * np.abs(eo).max(),
                                   err_msg=io.label)


def test_scaled_fields():
    m = _every_kind_3d()
    sc = scaling.scaled(m)
    L, s = sc.length, 1.0 / sc.length
    d = sc.model.design
    assert sc.design_power == {"L": 1, "H": 1, "c1": 1, "k": 0, "th": 0, "D": 2, "V": 7}
    assert (d["L"].value, d["L"].lower, d["L"].upper) == pytest.approx((0.8 * s, 0.1 * s, 5.0 * s), rel=1e-10)
    assert d["H"].fixed and d["H"].value == pytest.approx(0.3 * s)
    assert (d["th"].value, d["th"].lower, d["th"].upper) == (0.9, 0.1, 3.0)  # angles untouched
    assert d["k"].value == 0.6 and d["D"].value == pytest.approx(0.25 * s**2)
    c = {i: decl for i, decl in enumerate(sc.model.constraints)}
    assert c[0].tolerance == pytest.approx(0.01 * s) and c[3].tolerance == 0.5  # degrees stay
    assert c[3].fields["angle_deg"] == 80.0
    assert c[5].fields["value"] == pytest.approx(0.3 * s) and c[6].fields["value"] == 0.15
    assert c[7].fields["value"] == pytest.approx(0.05 * s**2)
    assert c[10].fields["value"] == pytest.approx({"1": 0.5 * s, "2": 0.6 * s})
    assert c[11].fields["value"] == 0.6                  # a vector's coordinate: no length
    assert c[12].tolerance == pytest.approx(0.001 * s)
    assert c[13].fields["coefficients"] == ["c1", pytest.approx(0.2 * s)]
    assert c[15].fields["coefficients"] == [pytest.approx(0.5 * L)]
    assert c[21].fields["min"] == pytest.approx(0.001 * s**7)
    assert c[23].fields["reference"] == pytest.approx(0.75 * s)
    assert c[24].fields["reference"] == pytest.approx([0.5 * s] * 3)
    assert sc.model.meta["drive"]["range"] == pytest.approx([0.1 * s, 0.9 * s])
    assert sc.model.meta["analysis"]["sweep_step"] == pytest.approx(0.01 * s)
    assert m.design["L"].value == 0.8 and m.constraints[0].tolerance == 0.01  # the model is unchanged
    two = scaling.scaled(_every_kind_2d())
    s2 = 1.0 / two.length
    assert two.design_power == {"a": 1, "xi": 0, "G": 2}
    # local2d ξ, η are in units of the axis length (dimensionless); the angle2d tolerance is degrees
    assert two.model.design["xi"].value == 0.3 and two.model.constraints[1].fields["eta"] == 0.2
    assert two.model.constraints[0].tolerance == 0.5
    assert two.model.constraints[3].fields["value"] == pytest.approx({"1": 0.1 * s2**2, "2": 0.2 * s2**2,
                                                                      "3": 0.3 * s2**2})


def test_mm_spec_with_lincomb_and_anchor_loads():
    """The mm → m converter shares the table: lincomb and anchor, once refused in mm, convert."""
    doc = {"mechanism": {"dim": 3, "precision_points": ["1"], "units": "mm"},
           "points": {"O": {"fixed": [0, 0, 0]}, "P": {"initial": [100, 200, 0]}},
           "vectors": {"e": {"fixed": [1, 0, 0]}, "f": {"fixed": [0, 1, 0]}},
           "design": {"c": {"value": 100, "lower": 10}},
           "constraint": [{"kind": "lincomb", "point": "P", "origin": "O", "basis": ["e", "f"],
                           "coefficients": ["c", 200]},
                          {"kind": "anchor", "design": "c", "reference": 150}]}
    si = to_si(doc)
    assert si["design"]["c"] == {"value": pytest.approx(0.1), "lower": pytest.approx(0.01)}
    assert si["constraint"][0]["coefficients"] == ["c", pytest.approx(0.2)]
    assert si["constraint"][1]["reference"] == pytest.approx(0.15)
    r = synthesize(model_from_dict(doc))
    assert r.solved and r.design["c"] == pytest.approx(0.15, abs=1e-9)  # the anchor, in m


@pytest.mark.parametrize("spec", ["five_link.toml", "wiper_linkage1.toml", "rssr_function.toml"])
def test_summary_prints_one_objective(spec, capsys):
    """The solve runs in characteristic units; its stop message used to carry that model's ΦᵀΦ
    (1.18e-27) beside the objective line's ΦᵀΦ of the model as written (7.4e-28): two values for
    one solution. The summary now has one ΦᵀΦ value, the plain sum of squares of the weighted
    residuals of the model as written."""
    import re

    from natsynth.cli_synthesize import main

    assert main(["synthesize", str(EX / spec)]) == 0
    out = capsys.readouterr().out
    values = re.findall(r"ΦᵀΦ\s*[:=]\s*([-+0-9.e]+)", out)
    assert len(values) == 1, out
    assert "ΦᵀΦ ≤ cost_tol" in out  # the stop reason still says why it stopped
