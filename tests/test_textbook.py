"""The textbook tasks of examples/textbook/ (issue 22), each checked against a solution written
here from the textbook alone: numpy / scipy, nothing of natsynth's solver.

* log10_generator: Freudenstein's equation at three Chebyshev points, a 3 x 3 linear solve;
* offset_slider_crank: the closed form of stroke S, time ratio Q and offset e;
* watt_sixbar: two Freudenstein solves, one per loop, and the ternary link's law of cosines;
* burmester_five_pose: every real centre-point / circle-point pair of the five poses, found by
  scipy from a grid of starts on the four bilinear dyad equations; four found is Burmester's
  bound, so the set is complete, and natsynth's two dyads must be two of them.

Design tolerance: natsynth accepts a design when every hard row is within 1e-8 x size^k
(``defaults.solved_tol``; distance rows are length^2), so 1e-8 x the mechanism's size is the
claim on a length or a pivot, whatever one run happened to print (~1e-15 here). A wrong
Freudenstein root, the mirror assembly or another Burmester pair differs by 1e-2 or more.

The fast tests synthesise only (well under a second each); the MuJoCo runs, which compare what
the textbook asks of the motion itself (stroke and time ratio on MuJoCo's slider; the log10
generator's structural error over the whole range on MuJoCo's rocker; for four pairings of the
Burmester pairs, natsynth's verdict against the closed-form classifier tests/fourbar_closed_form.py),
are marked slow.
``tests/expected_verdicts.toml`` carries every example's verdict for the jitter tests.
"""

from __future__ import annotations

import csv
import functools
import json
import math
import re
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import fsolve

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))  # fourbar_closed_form, when run from elsewhere
TEXTBOOK = ROOT / "examples" / "textbook"
SOLVED_TOL = 1e-8  # natsynth's acceptance: every hard row within 1e-8 x size^k


# --- the textbook, in numpy ---------------------------------------------------------------------
def chebyshev(lo: float, hi: float, n: int) -> np.ndarray:
    """Chebyshev spacing of n precision points over [lo, hi] (Freudenstein's first choice)."""
    j = np.arange(1, n + 1)
    return (lo + hi) / 2 - (hi - lo) / 2 * np.cos((2 * j - 1) * np.pi / (2 * n))


def freudenstein(theta: np.ndarray, phi: np.ndarray, d: float) -> tuple[float, float, float]:
    """Crank a, coupler b, rocker c of the four-bar on ground d (pivots on +x) whose crank and
    rocker angles (rad, from +x) pass through three pairs: K1 cos φ - K2 cos θ + K3 = cos(θ - φ),
    K1 = d/a, K2 = d/c, K3 = (a² - b² + c² + d²) / (2ac)."""
    M = np.column_stack([np.cos(phi), -np.cos(theta), np.ones(3)])
    k1, k2, k3 = np.linalg.solve(M, np.cos(theta - phi))
    a, c = d / k1, d / k2
    return a, math.sqrt(a * a + c * c + d * d - 2 * a * c * k3), c


def rocker_angle(a: float, b: float, c: float, d: float, theta: np.ndarray, sigma: int) -> np.ndarray:
    """Rocker angle (rad, from +x) of the four-bar at crank angles θ, assembly mode σ = ±1."""
    p = np.column_stack([a * np.cos(theta) - d, a * np.sin(theta)])  # crank tip from the rocker pivot
    r = np.hypot(p[:, 0], p[:, 1])
    return np.arctan2(p[:, 1], p[:, 0]) + sigma * np.arccos((c * c + r * r - b * b) / (2 * c * r))


def log10_task() -> dict[str, np.ndarray]:
    """log10 x over 1 <= x <= 10, three Chebyshev points; θ = 90 + 120 (x - 1)/9, φ = 75 + 60 y."""
    x = chebyshev(1.0, 10.0, 3)
    return {"x": x, "theta_deg": 90 + 120 * (x - 1) / 9, "phi_deg": 75 + 60 * np.log10(x)}


def log10_structural_error(n: int = 2001) -> dict[str, float]:
    """The closed-form generator's worst miss over the range: rocker angle (deg) and y = log10 x."""
    t = log10_task()
    a, b, c = freudenstein(np.radians(t["theta_deg"]), np.radians(t["phi_deg"]), 1.0)
    sigma = _mode(a, b, c, 1.0, np.radians(t["theta_deg"]), np.radians(t["phi_deg"]))
    x = np.linspace(1.0, 10.0, n)
    err = log10_miss(x, np.degrees(rocker_angle(a, b, c, 1.0, np.radians(90 + 120 * (x - 1) / 9), sigma)))
    return {"dy": float(np.abs(err).max()), "dphi_deg": float(60 * np.abs(err).max()),
            "x_worst": float(x[np.argmax(np.abs(err))])}


def log10_miss(x: np.ndarray, phi_deg: np.ndarray) -> np.ndarray:
    """The generator's miss in y: (φ - φ_ideal(x)) / 60 deg, the angle difference wrapped."""
    return ((phi_deg - 75 - 60 * np.log10(x) + 180) % 360 - 180) / 60


def _mode(a, b, c, d, theta, phi) -> int:
    """The assembly mode that meets the prescribed rocker angles."""
    for sigma in (1, -1):
        if np.allclose(np.exp(1j * rocker_angle(a, b, c, d, theta, sigma)), np.exp(1j * phi), atol=1e-9):
            return sigma
    raise AssertionError("no assembly mode meets the precision points")


def slider_crank(S: float, Q: float, e: float) -> dict[str, float]:
    """Offset slider-crank of stroke S and time ratio Q at offset e: the triangle (crank pivot,
    both dead-centre slider positions) has sides b + a, b - a, base S at height e and apex angle
    α = 180 (Q - 1)/(Q + 1); its area and the law of cosines give a and b."""
    alpha = math.pi * (Q - 1) / (Q + 1)
    a = math.sqrt(S * S - 2 * S * e * math.tan(alpha / 2)) / 2
    b = math.sqrt(S * S + 2 * S * e / math.tan(alpha / 2)) / 2
    return {"a": a, "b": b, "alpha_deg": math.degrees(alpha)}


def watt_task() -> dict[str, np.ndarray]:
    """y = x³ over 1 <= x <= 2 as u = x^1.5 (loop 1) then y = u² (loop 2), three Chebyshev x."""
    x = chebyshev(1.0, 2.0, 3)
    u = x ** 1.5
    phi = 135 - 45 * (u - 1) / (2 ** 1.5 - 1)
    return {"x": x, "theta_deg": 240 + 120 * (x - 1), "phi_deg": phi, "arm_deg": phi - 120,
            "psi_deg": 120 + 45 * (u * u - 1) / 7}


def _rot(deg: float) -> np.ndarray:
    f = math.radians(deg)
    return np.array([[math.cos(f), -math.sin(f)], [math.sin(f), math.cos(f)]])


def burmester_pairs(poses: list[tuple[float, float, float]], span: float = 16.0, grid: int = 17) -> np.ndarray:
    """Every real (ξ, η, ax, ay) found: circle point m = (ξ, η) in the coupler frame (origin the
    pose's point, x along its angle) and centre point a, with |w_j - a|² = |w_1 - a|², w_j = P_j +
    R_j m, j = 2..5 (each linear in a). Starts: m on a grid over [-span, span]², a by least squares
    on the four rows; scipy's hybrd from each, kept when the equations hold to 1e-12 relative."""
    P = [np.array(p[:2]) for p in poses]
    R = [_rot(p[2]) for p in poses]

    def rows(m):
        w = [P[j] + R[j] @ m for j in range(5)]
        return (np.array([2 * (w[j] - w[0]) for j in range(1, 5)]),
                np.array([w[j] @ w[j] - w[0] @ w[0] for j in range(1, 5)]))

    def eqs(v):
        A, rhs = rows(v[:2])
        return A @ v[2:] - rhs

    found: list[np.ndarray] = []
    for mx in np.linspace(-span, span, grid):
        for my in np.linspace(-span, span, grid):
            A, rhs = rows(np.array([mx, my]))
            v0 = np.concatenate([[mx, my], np.linalg.lstsq(A, rhs, rcond=None)[0]])
            v, info, ier, _ = fsolve(eqs, v0, full_output=True, xtol=1e-14)
            scale = max(1.0, np.abs(v).max()) ** 2
            if ier == 1 and np.abs(eqs(v)).max() < 1e-12 * scale and np.abs(v).max() < 1e3:
                if all(np.abs(v - f).max() > 1e-7 * max(1.0, np.abs(f).max()) for f in found):
                    found.append(v)
    return np.array(sorted(found, key=lambda v: np.hypot(*v[:2])))


@functools.cache
def _pairs() -> np.ndarray:
    return burmester_pairs(burmester_poses())


def burmester_poses() -> list[tuple[float, float, float]]:
    """The five poses (x, y, φ deg) the spec's comment states; the test reads them from C and D."""
    doc = _doc("burmester_five_pose")
    C, D = doc["points"]["C"]["prescribed"], doc["points"]["D"]["prescribed"]
    return [(*C[p], math.degrees(math.atan2(D[p][1] - C[p][1], D[p][0] - C[p][0])))
            for p in doc["mechanism"]["precision_points"]]


# --- reading the examples -----------------------------------------------------------------------
def _doc(name: str) -> dict:
    return tomllib.loads((TEXTBOOK / f"{name}.toml").read_text(encoding="utf-8"))


def _angles(doc: dict, label: str) -> np.ndarray:
    c = next(c for c in doc["constraint"] if c.get("label") == label)
    return np.array([c["angle_deg"][p] for p in doc["mechanism"]["precision_points"]])


def _synthesize(name: str, method: str | None = None):
    from natsynth.synth import load_spec, synthesize

    r = synthesize(load_spec(TEXTBOOK / f"{name}.toml"), method=method)
    assert r.solved and r.accepted, (name, r.status_name, r.message)
    return r


# --- fast: the synthesis against the closed form -------------------------------------------------
#: every simultaneous method lands on the same design (the specs say gn)
METHODS = pytest.mark.parametrize("method", ["gn", "lm", "trf"])


@METHODS
def test_log10_generator_is_freudensteins_three_point_solution(method):
    doc, t = _doc("log10_generator"), log10_task()
    # the spec states the textbook's task: its angles are the formulas' to the last digit
    assert _angles(doc, "input") == pytest.approx(t["theta_deg"], abs=1e-12)
    assert _angles(doc, "output") == pytest.approx(t["phi_deg"], abs=1e-12)
    a, b, c = freudenstein(np.radians(t["theta_deg"]), np.radians(t["phi_deg"]), 1.0)
    r = _synthesize("log10_generator", method)
    size = 1.0 + a + b + c
    assert [r.design[k] for k in "abc"] == pytest.approx([a, b, c], abs=SOLVED_TOL * size)
    # the structural error vanishes at the precision points, not between them (three points
    # cannot follow log10's curvature near x = 1: docs/textbook.md quotes the worst miss)
    phi = np.degrees(rocker_angle(a, b, c, 1.0, np.radians(t["theta_deg"]), _mode(
        a, b, c, 1.0, np.radians(t["theta_deg"]), np.radians(t["phi_deg"]))))
    assert np.abs(log10_miss(t["x"], phi)).max() < 1e-12
    err = log10_structural_error()
    assert err["dy"] > 1e-3, err


@METHODS
def test_offset_slider_crank_meets_the_closed_form_and_the_dead_centres(method):
    S, Q, e = 0.100, 1.2, 0.020  # m (the spec is in mm; natsynth works in SI)
    want = slider_crank(S, Q, e)
    doc = _doc("offset_slider_crank")
    assert doc["mechanism"]["units"] == "mm" and doc["points"]["S"]["fixed"] == [0.0, -1e3 * e]
    tr = next(c for c in doc["constraint"] if c["label"] == "time_ratio")
    assert tr["angle_deg"] == pytest.approx(180 - want["alpha_deg"], abs=1e-12)
    r = _synthesize("offset_slider_crank", method)
    assert [r.design["a"], r.design["b"]] == pytest.approx([want["a"], want["b"]], abs=SOLVED_TOL * 2 * S)
    # the synthesised dead centres: slider S apart, crank 180 - α apart
    p1, p2 = (np.array([r.coordinates[pp][n] for pp in ("odc", "idc")]) for n in ("1", "2"))
    assert abs(p2[0, 0] - p2[1, 0]) == pytest.approx(S, abs=SOLVED_TOL * 2 * S)
    turn = math.degrees(math.atan2(p1[1, 1], p1[1, 0]) - math.atan2(p1[0, 1], p1[0, 0])) % 360
    forward = min(turn, 360 - turn)  # the shorter way round: the quick stroke
    assert forward == pytest.approx(180 - want["alpha_deg"], abs=1e-6)
    assert (360 - forward) / forward == pytest.approx(Q, abs=1e-7)  # the time ratio of the poses


@METHODS
def test_watt_sixbar_is_two_freudenstein_loops(method):
    doc, t = _doc("watt_sixbar"), watt_task()
    for label, key in (("input", "theta_deg"), ("intermediate", "phi_deg"), ("ternary_arm", "arm_deg"),
                       ("output", "psi_deg")):
        assert np.exp(1j * np.radians(_angles(doc, label))) == pytest.approx(
            np.exp(1j * np.radians(t[key])), abs=1e-12), label
    a1, b1, c1 = freudenstein(np.radians(t["theta_deg"]), np.radians(t["phi_deg"]), 1.0)
    a2, b2, c2 = freudenstein(np.radians(t["arm_deg"]), np.radians(t["psi_deg"]), 1.2)
    l23 = math.sqrt(c1 * c1 + a2 * a2 - 2 * c1 * a2 * math.cos(math.radians(120)))
    r = _synthesize("watt_sixbar", method)
    want = {"a1": a1, "b1": b1, "c1": c1, "a2": a2, "b2": b2, "c2": c2, "L23": l23}
    size = 2.2 + max(want.values())
    assert {k: r.design[k] for k in want} == pytest.approx(want, abs=SOLVED_TOL * size)
    # the overall task, read off natsynth's poses: the output angle at D gives x³ at each point
    pps = doc["mechanism"]["precision_points"]
    psi = [math.degrees(math.atan2(r.coordinates[p]["4"][1], r.coordinates[p]["4"][0] - 2.2)) for p in pps]
    assert (np.array(psi) - 120) * 7 / 45 + 1 == pytest.approx(t["x"] ** 3, abs=1e-6)


@METHODS
def test_burmester_dyads_are_two_of_the_four_burmester_pairs(method):
    pairs = _pairs()
    assert len(pairs) == 4, pairs  # Burmester's bound for five poses: the set is complete
    r = _synthesize("burmester_five_pose", method)
    size, hit = 5.0, []
    for xi, eta, ax, ay in ((r.design[k] for k in ("xi1", "eta1", "ax", "ay")),
                            (r.design[k] for k in ("xi2", "eta2", "bx", "by"))):
        gap = np.abs(pairs - [xi, eta, ax, ay]).max(axis=1)
        assert gap.min() < SOLVED_TOL * size, (gap, pairs)
        hit.append(int(np.argmin(gap)))
    assert hit == [0, 1], hit  # two different pairs: the crank-rocker's, its dyads 1 and 2
    # the dyad lengths are the centre-circle distances at pose 1
    C = np.array(burmester_poses()[0][:2])
    R1 = _rot(burmester_poses()[0][2])
    for xi, eta, ax, ay, L in ((r.design[k] for k in ("xi1", "eta1", "ax", "ay", "L1")),
                               (r.design[k] for k in ("xi2", "eta2", "bx", "by", "L2"))):
        assert np.linalg.norm(C + R1 @ [xi, eta] - [ax, ay]) == pytest.approx(L, abs=SOLVED_TOL * size)


def test_textbook_examples_ship_and_are_listed():
    from natsynth.examples_cmd import bundled

    names = {n for n, _ in bundled()}
    assert {f"textbook/{n}.toml" for n in ("log10_generator", "offset_slider_crank", "watt_sixbar",
                                           "burmester_five_pose")} <= names


# --- slow: what the textbook asks of the motion, measured on MuJoCo's sweep ------------------------
def _run(name: str, out: Path) -> list[dict[str, float]]:
    from natsynth.cli import main

    assert main(["run", str(TEXTBOOK / f"{name}.toml"), "--out", str(out)]) == 0
    with open(out / "curves_mujoco.csv", newline="") as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


@pytest.mark.slow
def test_offset_slider_crank_stroke_and_time_ratio_in_mujoco(tmp_path):
    """MuJoCo's slider travels S over the crank's full turn, and the crank turns 180 - α from
    the far dead centre to the near one (both are sweep stations: they are precision points)."""
    rows = _run("offset_slider_crank", tmp_path / "out")
    x = np.array([r["2.x_mm"] for r in rows])
    drive = np.array([r["drive_deg"] for r in rows])
    want = slider_crank(100.0, 1.2, 20.0)
    assert x.max() - x.min() == pytest.approx(100.0, abs=1e-6)  # mm; the checks' 1e-6 rel of ~200 mm
    turn = (drive[np.argmin(x)] - drive[np.argmax(x)]) % 360
    assert min(turn, 360 - turn) == pytest.approx(180 - want["alpha_deg"], abs=1e-9)


@pytest.mark.slow
def test_log10_generator_structural_error_in_mujoco(tmp_path):
    """MuJoCo's rocker over the crank's range 90..210 deg is the closed form's rocker to the checks'
    1e-6 deg, so its structural error against log10 x is the closed form's."""
    rows = _run("log10_generator", tmp_path / "out")
    theta = np.array([r["drive_deg"] for r in rows])
    phi = np.array([r["rocker_deg"] for r in rows])  # MuJoCo's rocker, the spec's [[output]]
    t = log10_task()
    a, b, c = freudenstein(np.radians(t["theta_deg"]), np.radians(t["phi_deg"]), 1.0)
    sigma = _mode(a, b, c, 1.0, np.radians(t["theta_deg"]), np.radians(t["phi_deg"]))
    want = np.degrees(rocker_angle(a, b, c, 1.0, np.radians(theta), sigma))
    assert np.abs((phi - want + 180) % 360 - 180).max() < 1e-6
    inside = (theta % 360 >= 90) & (theta % 360 <= 210)
    x = 1 + (theta[inside] % 360 - 90) * 9 / 120
    dy = np.abs(log10_miss(x, phi[inside])).max()
    assert dy == pytest.approx(log10_structural_error()["dy"], rel=1e-2)  # 1-deg stations vs 2001 points


def _pairing_spec(pairs: np.ndarray, crank: int, rocker: int, path: Path) -> Path:
    """burmester_five_pose.toml started on Burmester pair ``crank`` (dyad 1, driven) and pair
    ``rocker`` (dyad 2): design and circle-point starts replaced by those pairs' values."""
    poses = burmester_poses()
    text = (TEXTBOOK / "burmester_five_pose.toml").read_text(encoding="utf-8")
    for dyad, (pivot, k) in enumerate(((("ax", "ay"), crank), (("bx", "by"), rocker)), 1):
        xi, eta, ax, ay = (float(v) for v in pairs[k])
        w = [np.array(p[:2]) + _rot(p[2]) @ [xi, eta] for p in poses]
        starts = {pivot[0]: ax, pivot[1]: ay, f"xi{dyad}": xi, f"eta{dyad}": eta}
        for name, v in starts.items():
            text = re.sub(rf"^{name} = .*$", f"{name} = {v!r}", text, flags=re.M)
        length = float(np.hypot(*(w[0] - [ax, ay])))
        text = re.sub(rf"^L{dyad} = \{{ value = [^,]+", f"L{dyad} = {{ value = {length!r}", text, flags=re.M)
        initial = ", ".join(f'"{j + 1}" = [{float(p[0])!r}, {float(p[1])!r}]' for j, p in enumerate(w))
        text = re.sub(rf"(\[points\.{dyad}\][^\n]*\ninitial = ).*", rf"\g<1>{{ {initial} }}", text)
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.slow
@pytest.mark.parametrize("crank, rocker", [(0, 1), (0, 3), (1, 0), (0, 2)],
                         ids=["pairs12", "pairs14", "pairs21", "pairs13"])
def test_burmester_pairings_get_the_closed_form_classifiers_verdict(crank, rocker, tmp_path):
    """Any two Burmester pairs make a four-bar through the five poses, but only some move through
    them in order on one circuit. natsynth's run (MuJoCo's circuit trace) must give the verdict of
    tests/fourbar_closed_form.py (Grashof, limit positions, assembly mode; no natsynth code) for a
    crank-rocker that PASSes (1-2), one with limit positions outside the arc (1-4), a branch defect
    (2-1: the crank must reverse) and a circuit defect (1-3: P2..P5 on the other assembly)."""
    from fourbar_closed_form import classify

    from natsynth.cli import main

    poses, pairs = burmester_poses(), _pairs()
    p, q = pairs[crank], pairs[rocker]
    configs = [{"A": p[2:], "B": q[2:], "1": np.array(c[:2]) + _rot(c[2]) @ p[:2],
                "2": np.array(c[:2]) + _rot(c[2]) @ q[:2]} for c in poses]
    want = classify(configs, "A", "1", "2", "B")
    spec = _pairing_spec(pairs, crank, rocker, tmp_path / "pairing.toml")
    rc = main(["run", str(spec), "--out", str(tmp_path / "out"), "--steps", "73"])
    design = json.loads((tmp_path / "out" / "result.json").read_text())["design"]
    landed = [design[k] for k in ("xi1", "eta1", "ax", "ay", "xi2", "eta2", "bx", "by")]
    # size ~25: pair 4's dyad is 22 long
    assert landed == pytest.approx([*p, *q], abs=SOLVED_TOL * 25), "the solver left the pairs it started on"
    v = json.loads((tmp_path / "out" / "validation.json").read_text())
    # the defect check is written only when a defect is found; a PASS has none
    order = [c["detail"] for c in v["checks"] if c["name"].startswith("precision points on one branch")]
    got = sorted(set(re.findall(r"(circuit|branch|order) defect", " ".join(order))))
    assert got == sorted(want["defects"]) and rc == (1 if want["defects"] else 0), (got, want["defects"], rc)
    limits = sorted(x % 360 for x in v["branches_mujoco"]["limit_positions_deg"])
    assert limits == pytest.approx(sorted(x % 360 for x in want["ref_limits_deg"]), abs=1e-6)


def test_perturb_delta_is_in_the_spec_unit(tmp_path, capsys):
    from natsynth.cli import main

    rc = main(["run", str(TEXTBOOK / "offset_slider_crank.toml"), "--out", str(tmp_path / "out"),
               "--steps", "13", "--perturb", "a=0.5"])
    capsys.readouterr()
    what_if = json.loads((tmp_path / "out" / "result.perturbed.json").read_text())
    assert what_if["units"]["design"]["a"] == "mm"
    assert what_if["perturbation"]["a"] == pytest.approx(0.5)  # mm, as typed
    assert what_if["design"]["a"] == pytest.approx(slider_crank(100.0, 1.2, 20.0)["a"] + 0.5, abs=1e-6)
    assert rc == 1  # a 0.5 mm longer crank misses the dead-centre poses: the checks must catch it
