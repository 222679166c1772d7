"""The circuit-defect line of a run names precision points as P<name> and never says a point is off
its own circuit: the trace starts at the reference's configuration, so missing it there is the
trace's fault, said as such (issue 22: "P1 not on the circuit of P1")."""

from natsynth.checks.circuit import _defect_text


def _sb(reached: dict[str, bool], reference: str = "1") -> dict:
    return {"defects": ["circuit"], "between": [], "reference": reference, "sequence": list(reached),
            "precision_points": [{"precision_point": p, "reached": r} for p, r in reached.items()]}


def test_points_off_the_reference_circuit_are_named_as_precision_points():
    text = _defect_text(_sb({"1": True, "2": True, "3": False, "4": False}), "m")
    assert "not on the circuit of P1: P3, P4" in text and "trace fault" not in text


def test_the_reference_missing_from_its_own_trace_is_a_trace_fault():
    text = _defect_text(_sb({"1": False, "2": False, "3": True}), "m")
    assert "not on the circuit of P1" not in text
    assert "does not pass P1 itself" in text and "trace fault" in text and "P1, P2" in text


def test_limit_positions_are_given_in_the_drive_unit():
    crank = {**_sb({"1": True, "2": True}), "defects": ["branch"],
             "between": [{"from": "1", "to": "2", "limit_positions_deg": [72.21073]}]}
    slider = {**crank, "between": [{"from": "1", "to": "2", "limit_positions": [0.25]}]}
    assert "P1→P2 passes limit position(s) at 72.2107 deg" in _defect_text(crank, "m")
    assert "P1→P2 passes limit position(s) at 0.2500 mm" in _defect_text(slider, "mm")
