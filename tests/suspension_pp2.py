"""Five-link suspension of Jiménez et al. 1997 §4.3 at the equilibrium precision point, built in
code: chassis points 1-5 (Table 7), knuckle points 6-10 and wheel axis 11-12 (Table 8, PP2). Rod
lengths come from this geometry and the knuckle is made rigid by all its pair distances, so the
pose is exactly assembled and no synthesis is needed. Shared by the export and validate tests."""

from __future__ import annotations

import numpy as np

CHASSIS = {"1": [-0.064, 0.413, 0.327], "2": [-0.303, 0.432, 0.295], "3": [-0.093, 0.366, -0.004],
           "4": [-0.236, 0.388, -0.109], "5": [0.2115, 0.3845, -0.1]}
KNUCKLE = {"6": [-0.064, 0.636, 0.345], "7": [-0.117, 0.636, 0.338], "8": [-0.188, 0.647, -0.023],
           "9": [-0.005, 0.737, -0.13], "10": [0.0025, 0.737, -0.134], "11": [0.0, 0.768, 0.0],
           "12": [0.0, 0.686, 0.0]}
RODS = [("1", "6"), ("2", "7"), ("3", "8"), ("4", "9"), ("5", "10")]


def build(travel: float = 0.1):
    """(model, design, pose) with the wheel-centre height driven over ±``travel`` m."""
    from natsynth.synth import Model  # deferred: validate's tests must import synth only inside a test

    m = Model(3, ["0"], name="five_link_pp2")
    for n, c in CHASSIS.items():
        m.point(n, fixed=c)
    for n, c in KNUCKLE.items():
        m.point(n, initial=c)
    pose = {**CHASSIS, **KNUCKLE}
    design = {}
    for a, b in RODS:
        design[f"L{a}_{b}"] = float(np.linalg.norm(np.subtract(pose[a], pose[b])))
        m.design_variable(f"L{a}_{b}", design[f"L{a}_{b}"], fixed=True)
        m.add("distance", label=f"rod_{a}_{b}", points=[a, b], length=f"L{a}_{b}")
    names = list(KNUCKLE)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            m.add("distance", label=f"knuckle_{a}_{b}", points=[a, b],
                  length=float(np.linalg.norm(np.subtract(pose[a], pose[b]))))
    m.meta = {"body": [{"name": f"rod_{a}_{b}", "points": [a, b]} for a, b in RODS]
              + [{"name": "knuckle", "points": names}],
              "drive": {"kind": "coordinate", "point": "11", "axis": "z", "range": [-travel, travel]},
              "wheel": {"centre": "11", "axis_point": "12", "side": "left", "radius": 0.3},
              "output": [{"name": "toe_arm", "kind": "angle", "segment": ["12", "11"]}]}
    return m, design, pose
