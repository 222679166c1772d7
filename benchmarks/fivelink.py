"""Five-link rear suspension models for the benchmarks (Jiménez et al. 1997, §4.3, Tables 7-10).

Two builders on :class:`synth.Model`:

* :func:`paper_model` — the paper's formulation: three precision points, 19 equations each
  (5 rods, 2 spindle distances, 3 spindle dot products, 3 linear combinations × 3 rows) = 57
  equations in 64 unknowns, started from Tables 8-10 (with the two sign corrections of Table 8
  recorded in the transcription: PP1 x6 and PP1 z8 are negative).
* :func:`scaled_model` — the same formulation with ``N`` precision points along the wheel travel
  −0.1..0.1 m: wheel axis 11-12 prescribed at camber 0 with the lateral target curve of the paper
  (−10 mm at ±0.1 m travel, a parabola through the three paper values), knuckle start poses from a
  kinematic analysis sweep of the original (equilibrium) suspension.

Numbers are the paper's (metres); none are read from outside the repository.
"""

from __future__ import annotations

from operator import itemgetter

import numpy as np
from natsynth.synth import Analysis, Drive, Model

CHASSIS = {  # Table 7
    "1": [-0.064, 0.413, 0.327],
    "2": [-0.303, 0.432, 0.295],
    "3": [-0.093, 0.366, -0.004],
    "4": [-0.236, 0.388, -0.109],
    "5": [0.2115, 0.3845, -0.1],
}
KNUCKLE = ("6", "7", "8", "9", "10")
RODS = (("1", "6"), ("2", "7"), ("3", "8"), ("4", "9"), ("5", "10"))
TABLE8 = {  # points 6-10 start, 11-12 imposed; PP1 x6 and z8 sign-corrected
    "1": {"6": [-0.0396, 0.3285, 0.1213], "7": [-0.0854, 0.347, 0.1417],
          "8": [-0.1891, 0.6435, -0.0501], "9": [-0.0024, 0.7334, -0.1507],
          "10": [0.0034, 0.7346, -0.1568], "11": [0.0, 0.758, -0.1], "12": [0.0, 0.676, -0.1]},
    "2": {"6": [-0.064, 0.636, 0.345], "7": [-0.117, 0.636, 0.338],
          "8": [-0.188, 0.647, -0.023], "9": [-0.005, 0.737, -0.13],
          "10": [0.0025, 0.737, -0.134], "11": [0.0, 0.768, 0.0], "12": [0.0, 0.686, 0.0]},
    "3": {"6": [-0.071, 0.2441, 0.1805], "7": [-0.1239, 0.2515, 0.1792],
          "8": [-0.1912, 0.6105, 0.1336], "9": [-0.0061, 0.7069, 0.0361],
          "10": [0.0014, 0.7109, 0.0358], "11": [0.0, 0.758, 0.1], "12": [0.0, 0.676, 0.1]},
}
TABLE9 = {"L1_6": 0.2237, "L2_7": 0.2794, "L3_8": 0.2972, "L4_9": 0.4191, "L5_10": 0.4112,
          "L6_11": 0.3749, "L9_11": 0.1337, "D6_12": 0.0105, "D6_9": -0.0404, "D9_12": 0.0027}
TABLE10 = {"7": [1.8764, -1.8065, 1.6815], "8": [6.6349, -4.9269, 2.4192],
           "10": [0.7663, 0.2476, -0.0989]}
#: the original suspension's wheel axis at equilibrium (≈0.70° camber, paper Fig. 14)
ORIGINAL_12 = [0.0, 0.686, -0.001]
AXIS_LENGTH = 0.082


def _add_equations(m: Model) -> None:
    """The paper's 19 equations per precision point (names as in Table 9/10)."""
    for (a, b), L in zip(RODS, ("L1_6", "L2_7", "L3_8", "L4_9", "L5_10")):
        m.add("distance", label=f"rod_{a}_{b}", points=[a, b], length=L)
    m.add("distance", label="spindle_11_6", points=["11", "6"], length="L6_11")
    m.add("distance", label="spindle_11_9", points=["11", "9"], length="L9_11")
    m.add("dot", label="dot_6_12", a=["11", "6"], b=["11", "12"], value="D6_12")
    m.add("dot", label="dot_6_9", a=["11", "6"], b=["11", "9"], value="D6_9")
    m.add("dot", label="dot_9_12", a=["11", "9"], b=["11", "12"], value="D9_12")
    for p in ("7", "8", "10"):
        m.add("lincomb", label=f"knuckle_{p}", point=p, origin="11",
              basis=[["11", "9"], ["11", "12"], ["11", "6"]],
              coefficients=[f"c{p}_{j}" for j in (1, 2, 3)])


def _design(m: Model, values: dict[str, float], fixed: bool = False) -> None:
    for k, v in values.items():
        m.design_variable(k, v, fixed=fixed)


def paper_design() -> dict[str, float]:
    d = dict(TABLE9)
    for p, cs in TABLE10.items():
        for j, c in enumerate(cs, 1):
            d[f"c{p}_{j}"] = c
    return d


def paper_model() -> Model:
    """The paper's 57-equation, 64-unknown synthesis from Tables 8-10."""
    pps = ["1", "2", "3"]
    m = Model(3, pps, name="five_link_paper")
    for k, v in CHASSIS.items():
        m.point(k, fixed=v)
    for k in KNUCKLE:
        m.point(k, initial={p: TABLE8[p][k] for p in pps})
    for k in ("11", "12"):
        m.point(k, prescribed={p: TABLE8[p][k] for p in pps})
    _design(m, paper_design())
    _add_equations(m)
    return m


def original_design() -> dict[str, float]:
    """The original suspension, measured on its equilibrium geometry (Table 8 PP2, axis 12 with
    the original 0.70° camber): rod lengths, spindle frame constants and local coordinates."""
    g = {k: np.array(v, float) for k, v in TABLE8["2"].items()}
    g["12"] = np.array(ORIGINAL_12)
    g.update({k: np.array(v) for k, v in CHASSIS.items()})
    d = {}
    for (a, b), L in zip(RODS, ("L1_6", "L2_7", "L3_8", "L4_9", "L5_10")):
        d[L] = float(np.linalg.norm(g[a] - g[b]))
    e6, e9, e12 = g["6"] - g["11"], g["9"] - g["11"], g["12"] - g["11"]
    d["L6_11"], d["L9_11"] = float(np.linalg.norm(e6)), float(np.linalg.norm(e9))
    d["D6_12"], d["D6_9"], d["D9_12"] = float(e6 @ e12), float(e6 @ e9), float(e9 @ e12)
    B = np.column_stack([e9, e12, e6])
    for p in ("7", "8", "10"):
        c = np.linalg.solve(B, g[p] - g["11"])
        for j in range(3):
            d[f"c{p}_{j + 1}"] = float(c[j])
    d["L11_12"] = float(np.linalg.norm(e12))
    return d


def original_analysis() -> Analysis:
    """Kinematic analysis of the original suspension, driven by the wheel-centre height z11."""
    m = Model(3, ["0"], name="five_link_original")
    for k, v in CHASSIS.items():
        m.point(k, fixed=v)
    pose = {k: list(map(float, v)) for k, v in TABLE8["2"].items()}
    pose["12"] = list(ORIGINAL_12)
    for k in KNUCKLE + ("11", "12"):
        m.point(k, initial=pose[k])
    _design(m, original_design(), fixed=True)
    _add_equations(m)
    m.add("distance", label="axis_11_12", points=["11", "12"], length="L11_12")
    # a consistent equilibrium pose of the original: solve at z11 = 0 from the Table 8 values
    an = Analysis(m, {}, pose, Drive("coordinate", "11", axis="z"))
    return an


def travel_poses(travel: np.ndarray) -> list[dict[str, list[float]]]:
    """Knuckle poses of the original suspension at wheel-centre heights ``travel`` (one sweep
    from equilibrium up, one down)."""
    an = original_analysis()
    travel = np.asarray(travel, float)
    q0, ok = an.solve(0.0, an.q0)
    assert ok, "original suspension does not assemble at equilibrium"
    up = travel >= 0
    out: list[dict[str, list[float]] | None] = [None] * len(travel)
    for mask, order in ((up, np.argsort(travel)), (~up, np.argsort(-travel))):
        idx = [i for i in order if mask[i]]
        if not idx:
            continue
        s = an.sweep(travel[idx], q_start=q0, value_start=0.0)
        assert s.complete, s.message
        for j, i in enumerate(idx):
            out[i] = an.coordinates(s.q[j])
    return out  # type: ignore[return-value]


def lateral_target(z: np.ndarray) -> np.ndarray:
    """Wheel-centre y along the travel: 0.768 m at equilibrium, 10 mm inboard at ±0.1 m."""
    return 0.768 - 1.0 * np.asarray(z) ** 2


def scaled_model(N: int, poses: list[dict[str, list[float]]] | None = None) -> Model:
    """The paper's formulation with ``N`` precision points along the travel −0.1..0.1 m."""
    z = np.linspace(-0.1, 0.1, N)
    poses = travel_poses(z) if poses is None else poses
    pps = [str(i) for i in range(N)]
    m = Model(3, pps, name=f"five_link_N{N}")
    for k, v in CHASSIS.items():
        m.point(k, fixed=v)
    for k in KNUCKLE:
        m.point(k, initial=dict(zip(pps, map(itemgetter(k), poses))))
    y = lateral_target(z)
    # the targets' rows in one array call each (the same floats as float(y[i]) - AXIS_LENGTH)
    zero = np.zeros(N)
    m.point("11", prescribed=dict(zip(pps, np.column_stack([zero, y, z]).tolist())))
    m.point("12", prescribed=dict(zip(pps, np.column_stack([zero, y - AXIS_LENGTH, z]).tolist())))
    d = original_design()
    d.pop("L11_12")
    _design(m, d)
    _add_equations(m)
    return m


# --- the hand-written model a user would write for scipy (no natsynth objects) ----------------
def paper_flat() -> tuple[np.ndarray, callable]:
    """x = [6,7,8,9,10 at PP1..PP3 (45), L1_6..L5_10, L6_11, L9_11, D6_12, D6_9, D9_12,
    c7(3), c8(3), c10(3)] and a plain residual function of x (57 rows)."""
    chassis = np.array([CHASSIS[k] for k in ("1", "2", "3", "4", "5")])
    w11 = np.array([TABLE8[p]["11"] for p in "123"])
    w12 = np.array([TABLE8[p]["12"] for p in "123"])
    q0 = np.array([[TABLE8[p][k] for k in KNUCKLE] for p in "123"]).ravel()
    d = paper_design()
    b0 = [d[k] for k in ("L1_6", "L2_7", "L3_8", "L4_9", "L5_10", "L6_11", "L9_11",
                         "D6_12", "D6_9", "D9_12")]
    b0 += TABLE10["7"] + TABLE10["8"] + TABLE10["10"]
    x0 = np.concatenate([q0, b0])

    def residual(x):
        out = []
        b = x[45:]
        L, L611, L911, D612, D69, D912 = b[0:5], b[5], b[6], b[7], b[8], b[9]
        C = b[10:19].reshape(3, 3)
        for i in range(3):
            P = x[15 * i:15 * i + 15].reshape(5, 3)  # 6, 7, 8, 9, 10
            r6, r7, r8, r9, r10 = P
            r11, r12 = w11[i], w12[i]
            for j in range(5):
                dd = chassis[j] - P[j]
                out.append(dd @ dd - L[j] ** 2)
            e6, e9, e12 = r6 - r11, r9 - r11, r12 - r11
            out.append(e6 @ e6 - L611 ** 2)
            out.append(e9 @ e9 - L911 ** 2)
            out.append(e6 @ e12 - D612)
            out.append(e6 @ e9 - D69)
            out.append(e9 @ e12 - D912)
            for r, c in ((r7, C[0]), (r8, C[1]), (r10, C[2])):
                out.extend(r - r11 - c[0] * e9 - c[1] * e12 - c[2] * e6)
        return np.array(out)

    return x0, residual
