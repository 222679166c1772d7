"""Every run-derived number of README.md and docs/*.md, written from a fresh run (or, for runs of
minutes to hours, from the committed output file the text names).

    python -m benchmarks.docs                 # run every generator, rewrite the marked numbers
    python -m benchmarks.docs --check         # exit 1 listing every marked number that differs
    python -m benchmarks.docs --only paper sensitivity [--check]
    python -m benchmarks.docs --tier fast     # only the generators of one tier

A number in the docs is marked ``<!-- num:KEY -->VALUE<!-- /num -->`` and a generated table
``<!-- table:KEY -->`` … ``<!-- /table -->`` (HTML comments: GitHub renders them as nothing, in
prose and in table cells alike). Each generator returns {KEY: text} for its own keys; the text is
formatted here, never typed into the docs by hand.

Tiers, because the test suite can afford only the first:

* ``fast``: syntheses and solver-side analyses (~3 s; ``tests/test_docs_numbers.py`` checks them
  in the default suite): the paper's examples, the five-link (paper model, trap, motion-valid and
  curve designs), its original suspension, the free-pivot four-bar, the sensitivities;
* ``slow``: ``natsynth run`` / ``analyze`` / ``tune`` / ``regress`` with MuJoCo, ``montecarlo``, the
  five-link variants, the guarded four-bar and the Burmester homotopy (~90 s, half of it
  Bertini's linear-product paths; ``pytest -m slow``); these also regenerate
  the docs images they own (not compared by --check: a PNG is not byte-reproducible across
  matplotlib versions);
* ``committed``: homotopy continuation (tens of minutes), the 2,000-start atlases and every timing
  (the speed targets, the explore throughput, the Burmester and Dask wall times): read from the
  committed record under ``benchmarks/`` that the docs name, with the date and load it records, so
  --check compares the docs against that file, not against a fresh run; a new measurement is a new
  record (the benchmark script's ``--json``), committed, then ``python -m benchmarks.docs``.

Formats: a residual at the rounding floor is written as its order of magnitude and checked to a
decade (:func:`mag`); a MuJoCo residual is written as a bound, rounded up to one digit (:func:`up1`);
timings are never measured here, because they are the machine's, not the code's: they come from
records (committed tier). A setting the docs quote (a default, a test's jitter) is read from the code
that owns it, and a corpus count from the corpus (``settings``). Output files are read by
their stable fields: JSON keys, CSV columns by name (``#`` provenance lines skipped wherever they
are, a length column in ``_mm`` or ``_m``), never a command's printed report.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import json
import math
import re
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from natsynth.synth.core.problem import Problem

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"
IMG = ROOT / "docs" / "img"
NUM = re.compile(r"<!-- num:(?P<key>[\w.\-]+) -->(?P<val>.*?)<!-- /num -->", re.S)
TABLE = re.compile(r"<!-- table:(?P<key>[\w.\-]+) -->\n(?P<val>.*?)<!-- /table -->", re.S)
TIERS = ("fast", "slow", "committed")


def doc_files() -> list[Path]:
    """The documents whose numbers this script owns."""
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


# --- formatting: the docs' own style (unicode minus, fixed digits) ---------------------------------
def fx(x: float, digits: int, sign: bool = False) -> str:
    """``x`` with ``digits`` decimals, a unicode minus, and a ``+`` on positives when ``sign``."""
    s = f"{x:+.{digits}f}" if sign else f"{x:.{digits}f}"
    if float(s.replace("+", "")) == 0:         # no "−0.00"
        s = s.replace("-", "").replace("+", "+" if sign else "")
    return s.replace("-", "−")


def sci(x: float, digits: int = 1) -> str:
    """1.2e-25 style (ASCII, as the solvers print it)."""
    return f"{x:.{digits}e}"


class Val(str):
    """A generated text that --check compares loosely: ``decades`` > 0 accepts any value within
    that many powers of ten of the fresh one (a residual at the rounding floor: its last digits,
    even its mantissa, depend on the BLAS and the platform, only its order of magnitude does not)."""
    decades: float = 0.0

    def __new__(cls, text: str, decades: float = 0.0):
        v = super().__new__(cls, text)
        v.decades = decades
        return v


def mag(x: float) -> Val:
    """A residual at the rounding floor: its order of magnitude ("7e-28"), checked to a decade."""
    return Val(f"{x:.0e}".replace("e-0", "e-"), decades=1.0)


def up1(x: float) -> str:
    """A bound: ``x`` rounded *up* to one significant digit ("within 9e-10" for 8.3e-10)."""
    e = math.floor(math.log10(x))
    d = math.ceil(x / 10**e - 1e-9)
    if d == 10:
        d, e = 1, e + 1
    return f"{d}e{e}"


# --- the registry -----------------------------------------------------------------------------------
@dataclass
class Context:
    """Scratch space for one run; generators record the images they made as (made, docs path)."""
    tmp: Path
    images: list[tuple[Path, Path]] = field(default_factory=list)


@dataclass
class Generator:
    name: str
    tier: str
    fn: Callable[[Context], dict[str, str]]


GENERATORS: dict[str, Generator] = {}


def generator(name: str, tier: str) -> Callable:
    assert tier in TIERS, tier

    def register(fn: Callable[[Context], dict[str, str]]) -> Callable[[Context], dict[str, str]]:
        GENERATORS[name] = Generator(name, tier, fn)
        return fn
    return register


def load(spec: str):
    from natsynth.synth.synthesis import load_spec

    return load_spec(EXAMPLES / spec)


def solve(spec: str):
    """``spec`` as ``natsynth synthesize`` solves it: the one public entry point."""
    from natsynth.synth.synthesis import synthesize

    m = load(spec)
    return m, synthesize(m)


def quiet_cli(argv: list[str], expect: int = 0) -> int:
    """``natsynth ARGV`` with its report swallowed (the numbers are read from its output files);
    an exit status other than ``expect`` stops the generator with the command's last words."""
    from natsynth.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    if rc != expect:
        tail = "\n".join((out.getvalue() + err.getvalue()).strip().splitlines()[-8:])
        raise RuntimeError(f"natsynth {' '.join(argv)}: exit {rc}, expected {expect}:\n{tail}")
    return rc


# --- markers -----------------------------------------------------------------------------------------
def markers(text: str) -> list[tuple[str, str]]:
    """(key, value) of every marker in ``text``, numbers and tables."""
    return [(m["key"], m["val"]) for m in NUM.finditer(text)] + \
        [(m["key"], m["val"]) for m in TABLE.finditer(text)]


def rewrite(text: str, values: dict[str, str]) -> str:
    """``text`` with every marker whose key is in ``values`` set to the fresh value."""
    def num(m: re.Match) -> str:
        v = values.get(m["key"])
        return m[0] if v is None else f"<!-- num:{m['key']} -->{v}<!-- /num -->"

    def table(m: re.Match) -> str:
        v = values.get(m["key"])
        return m[0] if v is None else f"<!-- table:{m['key']} -->\n{v.rstrip()}\n<!-- /table -->"
    return TABLE.sub(table, NUM.sub(num, text))


def close(old: str, new: str) -> bool:
    """A loose value (:class:`Val` with ``decades``) within its decades of the fresh one."""
    d = getattr(new, "decades", 0.0)
    if not d:
        return False
    try:
        a, b = float(old.strip().replace("−", "-")), float(new.strip().replace("−", "-"))
    except ValueError:
        return False
    return a > 0 and b > 0 and abs(math.log10(a / b)) <= d


def stale(text: str, values: dict[str, str], where: str = "") -> list[str]:
    """One line per marker in ``text`` whose value differs from ``values`` (keys not in ``values``
    are someone else's: another --only selection)."""
    out = []
    for key, old in markers(text):
        new = values.get(key)
        if new is not None and old.strip() != new.strip() and not close(old, new):
            o, n = (old.strip(), new.strip()) if "\n" not in old else ("(table)", "(regenerated table)")
            out.append(f"{where}{key}: docs say {o!r}, fresh run gives {n!r}")
    return out


def orphans(texts: dict[str, str], values: dict[str, str], names: list[str]) -> list[str]:
    """Marked keys of the selected generators that no generator made, and made keys no document
    marks: either means the docs and this script disagree about what is checked."""
    marked = {k for t in texts.values() for k, _ in markers(t)}
    mine = {k for k in marked if k.split(".")[0] in names}
    return [f"marked but not generated: {k}" for k in sorted(mine - set(values))] + \
        [f"generated but marked nowhere: {k}" for k in sorted(set(values) - marked)]


# --- reading output files robustly ------------------------------------------------------------------
def read_csv(path: Path) -> list[dict[str, str]]:
    """Rows of a natsynth CSV: ``#`` provenance lines (today's first line; a sidecar tomorrow)
    skipped wherever they are."""
    lines = [ln for ln in path.read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    return list(csv.DictReader(lines))


def column(rows: list[dict[str, str]], stem: str) -> tuple[list[float], float]:
    """Column ``stem_mm`` or ``stem_m`` (whichever the file has) in mm, and the factor used."""
    for suffix, f in (("_mm", 1.0), ("_m", 1000.0)):
        if stem + suffix in rows[0]:
            return [float(r[stem + suffix]) * f for r in rows], f
    raise KeyError(f"no column {stem}_mm or {stem}_m in {list(rows[0])[:6]}…")


def check(validation: dict, name_start: str) -> dict:
    """The one check of validation.json whose name starts with ``name_start``."""
    hits = [c for c in validation["checks"] if c["name"].startswith(name_start)]
    assert len(hits) == 1, (name_start, [c["name"] for c in hits])
    return hits[0]


def run_spec(ctx: Context, spec: str, expect: int) -> Path:
    """``natsynth run examples/SPEC --out TMP/NAME`` once per context, exit status ``expect``
    (1: a run whose verdict the docs report as FAIL)."""
    out = ctx.tmp / Path(spec).stem
    if not out.exists():
        quiet_cli(["run", str(EXAMPLES / spec), "--out", str(out)], expect)
    return out


def design_text(design: dict[str, float], names: list[str], digits: int = 4) -> str:
    return ", ".join(f"{n} {fx(design[n], digits)}" for n in names)


# --- fast: syntheses and solver-side analyses ---------------------------------------------------------
@generator("paper", "fast")
def gen_paper(ctx: Context) -> dict[str, str]:
    """The paper's examples as ``natsynth synthesize`` solves them (README table, Python sample)."""
    out: dict[str, str] = {}
    for key, spec, names in (("ex1", "fourbar_path.toml", ["L1A", "L12", "L2B", "L13", "L23", "W"]),
                             ("wiper1", "wiper_linkage1.toml", ["LA", "L12", "L2B"]),
                             ("wiper2", "wiper_linkage2.toml", ["L23", "LC"])):
        _, r = solve(spec)
        assert r.solved, (spec, r.message)
        rk = r.rank
        out[f"{key}.size"] = f"{rk.n_equations} / {rk.n_unknowns}"
        if key != "wiper2":        # the table gives stage 2's size only
            out[f"{key}.redundant"] = str(rk.n_equations - rk.rank)
        if key == "ex1":
            links = {n: v for n, v in r.design.items() if n.startswith("L")}
            assert min(links, key=lambda n: abs(links[n])) == "L12", links   # the coupler
            sup = str.maketrans("0123456789", "⁰¹²³⁴⁵⁶⁷⁸⁹")
            out |= {"ex1.rank": str(rk.rank), "ex1.shortest": fx(abs(links["L12"]), 2),
                    "ex1.unknowns": str(rk.n_unknowns), "ex1.td": "2" + str(rk.n_unknowns).translate(sup)}
        out |= {f"{key}.phi0": fx(r.objective_initial, 2), f"{key}.phi": mag(r.objective_final),
                f"{key}.iter": str(r.iterations), f"{key}.design": design_text(r.design, names)}
    _, r = solve("fourbar_guidance.toml")
    assert r.solved, r.message
    out["guidance.phi"] = mag(r.objective_final)
    _, r = solve("rssr_function.toml")
    assert r.solved, r.message
    out["rssr.iter"] = str(r.iterations)
    return out


@generator("guarded", "slow")
def gen_guarded(ctx: Context) -> dict[str, str]:
    """Example 1 with a branch guard: no exact design left, trf's stop (solver side, but 246 trf
    iterations and scipy's import: ~0.8 s, more than the default suite's share)."""
    _, r = solve("fourbar_path_guarded.toml")
    assert r.outcome == "not_solved", r.outcome
    (c23,) = [c for c in r.constraints if c.get("label") == "coupler_23"]
    return {"phi": fx(r.objective_final, 3), "coupler_off": fx(c23["max_abs"], 2)}


@generator("fivelink", "fast")
def gen_fivelink(ctx: Context) -> dict[str, str]:
    """The five-link suspension, solver side: the paper's model, its trap, the motion-valid design
    and the curve design (README headline, docs/five_link.md)."""
    from natsynth.synth.suspension.motion_check import motion_check

    out: dict[str, str] = {}
    m, r = solve("five_link.toml")
    p = Problem.from_model(m)
    assert p.m % len(m.precision_points) == 0, (p.m, m.precision_points)
    out |= {"paper.eq": str(p.m), "paper.unknowns": str(p.nx), "paper.per_pp": str(p.m // len(m.precision_points)),
            "paper.phi0": fx(r.objective_initial, 4),
            "paper.phi": mag(r.objective_final), "paper.iter": str(r.iterations)}
    # the trap: the same equations with every switch off, as natsynth synthesize / run solve it
    m, r = solve("five_link_paper.toml")
    assert r.solved, r.message
    rep = motion_check(m, r, baseline=m)
    pp3 = {x["precision_point"]: x for x in rep.precision_points}["3"]
    out |= {"trap.phi": mag(r.objective_final), "trap.iter": str(r.iterations),
            "trap.camber": fx(pp3["camber_deg"], 2), "trap.lateral": fx(pp3["lateral"] * 1e3, 2),
            "trap.toe": fx(pp3["toe_deg"], 1), "trap.off_mm": fx(pp3["pose_distance"] * 1e3, 1)}
    for key, spec in (("motion", "five_link_motion.toml"), ("curve", "five_link_curve.toml")):
        _, r = solve(spec)
        assert r.accepted, (spec, r.message)
        mo = r.strategy.motion
        assert mo.ok, mo.problems
        by = {round(x["travel"], 4): x for x in mo.precision_points}
        lo, hi = (by[-0.1], by[0.1]) if key == "motion" else (None, None)
        rods = ["rod_1_6", "rod_2_7", "rod_3_8", "rod_4_9", "rod_5_10"]
        moves = ", ".join(f"{n}: {fx(mo.knuckle_moves[n] * 1e3, 1 if key == 'motion' else 0)}"
                          for n in ("6", "7", "8", "9", "10"))
        out |= {f"{key}.worst_camber": fx(mo.worst_camber_error_deg, 3),
                f"{key}.clearance": fx(mo.rod_clearance * 1e3, 1), f"{key}.moves": moves,
                f"{key}.ratios": ", ".join(fx(mo.rod_length_ratio[n], 3 if key == "motion" else 2) for n in rods)}
        if key == "motion":
            eq = by[0.0]
            table8 = load("five_link.toml")
            p8 = Problem.from_model(table8)
            t8 = p8.coordinates(p8.x0)["2"]       # Table 8's equilibrium
            got = r.coordinates[mo.reference]
            axis = max(float(np.linalg.norm(np.asarray(got[p]) - np.asarray(t8[p]))) for p in ("11", "12"))
            out |= {"motion.stage_iters": " + ".join(str(s["iterations"]) for s in r.strategy.stages),
                    "motion.pair": " and ".join(n.removeprefix("rod_").replace("_", "-")
                                                for n in mo.rod_clearance_pair),
                    "motion.at": fx(mo.rod_clearance_travel * 1e3, 0), "motion.axis_move": fx(axis * 1e3, 1)}
            for tag, x in (("lo", lo), ("eq", eq), ("hi", hi)):   # lateral, longitudinal 0 at eq by definition
                out |= {f"motion.{tag}.camber": fx(x["camber_deg"], 4, sign=tag != "eq"),
                        f"motion.{tag}.toe": fx(x["toe_deg"], 2)}
                out |= {} if tag == "eq" else {f"motion.{tag}.lateral": fx(x["lateral"] * 1e3, 2),
                                               f"motion.{tag}.longitudinal": fx(x["longitudinal"] * 1e3, 2, True)}
        else:
            t = np.asarray(mo.travel)
            i0, i1 = int(np.argmin(np.abs(t + 0.1))), int(np.argmin(np.abs(t - 0.1)))
            out |= {"curve.n": str(len(mo.precision_points)),
                    "curve.pair": " / ".join(n.removeprefix("rod_").replace("_", "-") for n in mo.rod_clearance_pair),
                    "curve.iter": str(r.iterations), "curve.max_ratio": fx(max(mo.rod_length_ratio.values()), 2),
                    "curve.max_move": fx(max(mo.knuckle_moves.values()) * 1e3, 0),
                    "curve.worst_lateral": fx(mo.worst_lateral_error * 1e3, 2),
                    "curve.camber_ends": f"{fx(mo.camber_deg[i0], 3, True)}° / {fx(mo.camber_deg[i1], 3, True)}°",
                    "curve.lateral_ends": f"{fx(mo.lateral[i0] * 1e3, 2)} / {fx(mo.lateral[i1] * 1e3, 2)}",
                    "curve.toe_ends": f"{fx(mo.toe_deg[i0], 2)}° / {fx(mo.toe_deg[i1], 2)}°",
                    "curve.long_ends": f"{fx(mo.longitudinal[i0] * 1e3, 1, True)} / "
                                       f"{fx(mo.longitudinal[i1] * 1e3, 1, True)}"}
    return out


@generator("original", "fast")
def gen_original(ctx: Context) -> dict[str, str]:
    """The five-link's original suspension (paper Fig. 14): Tables 9-10 as printed, assembled from
    Table 8's equilibrium, and rebuilt from that pose with the axis Table 10 implies; ±100 mm in 41
    stations by kinematic analysis (docs/five_link.md §2, README headline)."""
    import itertools

    from natsynth.synth.analysis.assembly import design_from_pose, sweep_travel
    from natsynth.synth.suspension.wheel import segment_distance, wheel_angles

    m = load("five_link.toml")
    pose = Problem.from_model(m).coordinates(Problem.from_model(m).x0)["2"]
    printed = {k: v.value for k, v in m.design.items()}
    pose_orig = dict(pose, **{"12": [0.0, 0.686, -0.001]})
    rebuilt = design_from_pose(m, pose_orig, "2")
    out = {"rebuilt.D9_12": fx(rebuilt["D9_12"], 6), "printed.c8_1": fx(printed["c8_1"], 2),
           "printed.max_coef": fx(max(abs(v) for k, v in printed.items() if re.fullmatch(r"c\d+_\d", k)), 1)}
    rods = [(str(i), str(i + 5)) for i in range(1, 6)]
    for key, design, start in (("printed", printed, pose), ("rebuilt", rebuilt, pose_orig)):
        tr = sweep_travel(m, design, start, np.linspace(-0.1, 0.1, 41), 0.0)
        assert tr.ok.all(), tr.message
        c = tr.coords
        k = int(np.argmin(np.abs(tr.values)))
        cam, toe = (np.degrees(a) for a in wheel_angles(c["11"], c["12"], "left"))
        lat, lon = (c["11"][:, 1] - c["11"][k, 1]) * 1e3, (c["11"][:, 0] - c["11"][k, 0]) * 1e3
        hor = np.hypot(lat, lon)
        gaps = {(a, b): float(segment_distance(c[a[0]], c[a[1]], c[b[0]], c[b[1]]).min())
                for a, b in itertools.combinations(rods, 2)}
        pair = min(gaps, key=gaps.get)
        d = 3 if key == "printed" else 2   # the table's own digits
        out |= {f"{key}.eq_camber": fx(cam[k], d), f"{key}.eq_toe": fx(toe[k], 2),
                f"{key}.camber": f"{fx(cam[0], 3, True)} / {fx(cam[-1], 3, True)}",
                f"{key}.lateral": f"{fx(lat[0], 2)} / {fx(lat[-1], 2)}",
                f"{key}.longitudinal": f"{fx(lon[0], 2, True)} / {fx(lon[-1], 2, True)}",
                f"{key}.horizontal": f"{fx(hor[0], 2)} / {fx(hor[-1], 2)}",
                f"{key}.clearance": fx(gaps[pair] * 1e3, 1),
                f"{key}.pair": " and ".join("-".join(r) for r in pair)}
        if key == "printed":
            out["printed.moved_mm"] = fx(tr.reference_moved * 1e3, 1)
        else:
            out |= {"rebuilt.camber_short": f"{fx(cam[0], 2, True)}° / {fx(cam[-1], 2, True)}°",
                    "rebuilt.lateral_short": f"{fx(lat[0], 1)} / {fx(lat[-1], 1)}",
                    "rebuilt.horizontal_short": f"{fx(hor[0], 1)} / {fx(hor[-1], 1)}",
                    "rebuilt.swing": f"{fx(cam[0] - cam[k], 2, True)}° / {fx(cam[-1] - cam[k], 2, True)}°",
                    "rebuilt.swing_short": f"{fx(cam[0] - cam[k], 1, True)}° / {fx(cam[-1] - cam[k], 1, True)}°"}
    assert out.pop("printed.pair") == out["rebuilt.pair"]   # the docs name the pair once
    return out


@generator("freepivots", "fast")
def gen_freepivots(ctx: Context) -> dict[str, str]:
    """Example 1 with free pivots: the synthesis (docs/explore.md)."""
    _, r = solve("fourbar_path_free_pivots.toml")
    assert r.solved, r.message
    d = r.design
    return {"iter": str(r.iterations), "phi0": fx(r.objective_initial, 1), "phi": mag(r.objective_final),
            "pivots": f"A = ({fx(d['xA'], 3)}, {fx(d['yA'], 3)}), B = ({fx(d['xB'], 3)}, {fx(d['yB'], 3)})",
            "design": design_text(d, ["L1A", "L12", "L2B", "L13", "L23"], 3)}


@generator("sensitivity", "fast")
def gen_sensitivity(ctx: Context) -> dict[str, str]:
    """``natsynth sensitivity examples/five_link.toml``, full bump, the largest hardpoint entries."""
    from natsynth.explore.sensitivity import compute, ranking

    ws, to_mm = compute(load("five_link.toml"), "five_link.toml")
    hard = [x for x in ranking(ws, to_mm) if x["unit"] == "per mm"]
    out = {}
    for key, q, n, unit in (("camber", "camber_deg_bump", 3, "°/mm"), ("toe", "toe_deg_bump", 3, "°/mm"),
                            ("track", "track_mm_bump", 1, "mm/mm")):
        top = sorted(hard, key=lambda x: -abs(x[q]))[:n]
        out[key] = ", ".join(f"{x['parameter']} ({fx(x[q], 3 if q != 'track_mm_bump' else 2, True)}"
                             f"{' ' + unit if i == 0 else ''})" for i, x in enumerate(top))
    return out


@generator("table_sens", "fast")
def gen_table_sens(ctx: Context) -> dict[str, str]:
    """docs/explore.md's hardpoint-table sensitivities (``natsynth sensitivity
    examples/suspensions/double_wishbone.toml --travel -80 80``) and the worst agreement of the
    table derivatives with central differences of analyze's sweep on moved tables."""
    from natsynth.synth.suspension.hardpoints import load_hardpoints
    from natsynth.synth.suspension.metrics import solver_curves
    from natsynth.synth.suspension.table_sensitivity import table_sensitivity

    from natsynth.explore.table import ranking

    h = load_hardpoints(EXAMPLES / "suspensions" / "double_wishbone.toml")
    t = np.array([-0.08, 0.0, 0.08])
    s = table_sensitivity(h, t)
    rows = ranking(h, s)
    out = {}
    for key in ("toe", "camber"):
        col = f"{key}_deg_per_mm_bump"
        top = sorted(rows, key=lambda r: -abs(r[col]))[:3]
        out[key] = ", ".join(f"{r['coordinate']} ({fx(r[col], 3, True)}{' °/mm' if i == 0 else ''})"
                             for i, r in enumerate(top))
    worst, hh = 0.0, 1e-5
    for j, c in enumerate(s.coordinates):
        pt, ax = c.split(".")
        e = np.zeros(3)
        e["xyz".index(ax)] = hh
        cp, cm = solver_curves(h.moved({pt: e}), t), solver_curves(h.moved({pt: -e}), t)
        for key, col, f in (("camber", "camber_deg", np.radians), ("toe", "toe_deg", np.radians),
                            ("y", "wheel_centre_y_mm", lambda v: v * 1e-3)):
            fd = (f(cp[col]) - f(cm[col])) / (2 * hh)
            worst = max(worst, float(np.abs(fd - s.derivs[key][:, j]).max() / np.abs(s.derivs[key]).max()))
    out["fd"] = mag(worst)
    from natsynth.explore.table import DEFAULT_TRAVEL_MM

    out["travel"] = " ".join(fx(v, 0) for v in DEFAULT_TRAVEL_MM)
    return out


@generator("scaling", "fast")
def gen_scaling(ctx: Context) -> dict[str, str]:
    """README's characteristic-units paragraph: how far the paper's designs move when their specs
    are solved unscaled (``synth.solvers.scaling.ENABLED`` off) instead of in characteristic units."""
    from natsynth.synth.solvers import scaling
    from natsynth.synth.synthesis import synthesize

    move = 0.0
    for spec in ("fourbar_path.toml", "wiper_linkage1.toml", "wiper_linkage2.toml"):
        a = synthesize(load(spec))
        was, scaling.ENABLED = scaling.ENABLED, False
        try:
            b = synthesize(load(spec))
        finally:
            scaling.ENABLED = was
        assert a.solved and b.solved, spec
        move = max(move, max(abs(a.design[k] - b.design[k]) / max(1.0, abs(a.design[k])) for k in a.design))
    return {"paper_move": mag(move)}


def _test_module(name: str):
    """tests/NAME.py imported by path (tests/ is not a package)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(f"_docs_{name}", ROOT / "tests" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod             # dataclasses look their module up there
    try:
        spec.loader.exec_module(mod)
    finally:
        del sys.modules[spec.name]
    return mod


@generator("polynomial", "fast")
def gen_polynomial(ctx: Context) -> dict[str, str]:
    """docs/homotopy.md §1: Example 1's and Burmester's polynomial systems as ``synth.homotopy.polynomial``
    exports and squares them down (Example 1 at the Gauss-Newton solution, the default reference)."""
    from natsynth.synth.homotopy.burmester import burmester_model
    from natsynth.synth.homotopy.polynomial import polynomial_system

    sup = str.maketrans("0123456789", "⁰¹²³⁴⁵⁶⁷⁸⁹")
    m, r = solve("fourbar_path.toml")
    ps = polynomial_system(Problem.from_model(m), r.x)
    keys = sorted(ps.kept)
    assert all(len(k) == 1 for k in keys), keys          # one block per precision point
    bp = Problem.from_model(burmester_model())
    bs = polynomial_system(bp, None)
    n, nb = len(ps.squared), len(bs.squared)
    return {"ex1.rows": str(len(ps.rows)), "ex1.rank": str(sum(ps.kept.values())),
            "ex1.kept": ", ".join(str(ps.kept[k]) for k in keys),
            "ex1.copies": f"2{str(n).translate(sup)} = {2**n}",
            "burmester.copies": f"2{str(nb).translate(sup)} = {2**nb}",
            "burmester.unknowns": str(bp.nx)}


@generator("textbook", "fast")
def gen_textbook(ctx: Context) -> dict[str, str]:
    """docs/textbook.md: each examples/textbook/ design as natsynth synthesises it, beside the closed
    form or the independent fit that tests/test_textbook.py writes from the textbook (numpy / scipy),
    and the largest difference between the two."""
    tb = _test_module("test_textbook")
    out: dict[str, str] = {}

    def gap(x: float) -> Val:  # an exact 0 is written as the rounding floor, so --check compares decades
        return mag(max(x, 1e-16))
    _, r = solve("textbook/log10_generator.toml")
    t = tb.log10_task()
    want = dict(zip("abc", tb.freudenstein(np.radians(t["theta_deg"]), np.radians(t["phi_deg"]), 1.0)))
    err = tb.log10_structural_error()
    out |= {"log10.x": ", ".join(fx(v, 4) for v in t["x"]), "log10.design": design_text(r.design, list(want), 6),
            "log10.diff": gap(max(abs(r.design[k] - v) for k, v in want.items())),
            "log10.dy": fx(err["dy"], 3), "log10.dphi": fx(err["dphi_deg"], 2), "log10.x_worst": fx(err["x_worst"], 0)}
    _, r = solve("textbook/offset_slider_crank.toml")
    sc = tb.slider_crank(100.0, 1.2, 20.0)
    mm = {k: 1e3 * r.design[k] for k in ("a", "b")}  # the solver's design is SI; the task is in mm
    out |= {"slider.alpha": fx(sc["alpha_deg"], 4), "slider.design": design_text(mm, ["a", "b"], 4),
            "slider.diff": gap(max(abs(mm[k] - sc[k]) for k in mm))}
    _, r = solve("textbook/watt_sixbar.toml")
    w = tb.watt_task()
    loops = (*tb.freudenstein(np.radians(w["theta_deg"]), np.radians(w["phi_deg"]), 1.0),
             *tb.freudenstein(np.radians(w["arm_deg"]), np.radians(w["psi_deg"]), 1.2))
    want = dict(zip(("a1", "b1", "c1", "a2", "b2", "c2"), loops))
    out |= {"watt.design": design_text(r.design, list(want) + ["L23"], 4),
            "watt.diff": gap(max(abs(r.design[k] - v) for k, v in want.items()))}
    _, r = solve("textbook/burmester_five_pose.toml")
    pairs = tb.burmester_pairs(tb.burmester_poses())
    ours = [np.array([r.design[k] for k in keys])
            for keys in (("xi1", "eta1", "ax", "ay"), ("xi2", "eta2", "bx", "by"))]
    c0, rot = np.array(tb.burmester_poses()[0][:2]), tb._rot(tb.burmester_poses()[0][2])
    rows = ["| pair | circle point (ξ, η) | centre point (ax, ay) | L | natsynth |", "|---|---|---|---|---|"]
    for i, p in enumerate(pairs, 1):
        hit = [k for k, o in enumerate(ours, 1) if np.abs(o - p).max() < 1e-6]
        length = np.linalg.norm(c0 + rot @ p[:2] - p[2:])
        rows.append(f"| {i} | ({fx(p[0], 4)}, {fx(p[1], 4)}) | ({fx(p[2], 4)}, {fx(p[3], 4)}) | {fx(length, 4)} "
                    f"| {'dyad ' + str(hit[0]) if hit else '—'} |")
    out |= {"burmester.pairs": "\n".join(rows), "burmester.count": str(len(pairs)),
            "burmester.diff": gap(max(np.abs(pairs - o).max(axis=1).min() for o in ours))}
    return out


@generator("layers", "fast")
def gen_layers(ctx: Context) -> dict[str, str]:
    """The layers of synth and the libraries' import rules, drawn from the contract itself
    (pyproject's [tool.importlinter]) and each layer's one-sentence docstring: the page cannot
    describe a house other than the one lint-imports checks."""
    import ast
    import tomllib

    contracts = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]
    [layers] = [c for c in contracts if c["type"] == "layers"]
    rows = ["| layer (top first) | purpose | modules |", "|---|---|---|"]
    for line in layers["layers"]:
        for name in (n.strip() for n in line.replace(":", "|").split("|")):
            path = ROOT / "synth" / name
            init = path / "__init__.py" if path.is_dir() else path.with_suffix(".py")
            doc = ast.get_docstring(ast.parse(init.read_text())) or ""
            purpose = " ".join(doc.split("\n\n")[0].split())
            purpose = purpose.split(". ")[0].rstrip(".") + "."
            purpose = re.sub(r":\w+:`~?([^`]+)`", r"`\1`", purpose).replace("``", "`")
            mods = sorted(q.stem if q.parent == path else f"{q.parent.name}/" for q in path.rglob("*.py")
                          if q.name != "__init__.py" and "__pycache__" not in q.parts) if path.is_dir() else []
            mods = list(dict.fromkeys(mods))
            same = " (beside: " + ", ".join(f"`{n.strip()}`" for n in line.replace(":", "|").split("|")
                                            if n.strip() != name) + ")" if "|" in line else ""
            rows.append(f"| `synth.{name}`{same} | {purpose} | {', '.join(mods) or '(one module)'} |")
    rules = [f"* {c['name']}" for c in contracts if c["type"] != "layers"]
    return {"synth": "\n".join(rows), "rules": "\n".join(rules)}


@generator("settings", "fast")
def gen_settings(ctx: Context) -> dict[str, str]:
    """Counts of the test corpora and the settings the README quotes, read from the code and the
    tests that own them, so a new case or a changed default changes the text."""
    import inspect
    import tomllib

    from natsynth.synth.core.model import MAX_NAME
    from natsynth.synth.solvers.trf import trf
    from natsynth.synth.spec.files import MAX_FILE_BYTES
    from natsynth.synth.spec.load import MAX_FROM_DEPTH
    from natsynth.synth.spec.options import MAX_STEPS, SOLVER_INT_BOUNDS
    from natsynth.synth.spec.sections import MAX_CRANK_DEG, MAX_RANGE_SIZES
    from natsynth.validate.curves import MAX_CURVE_BYTES
    from natsynth.validate.model import MAX_MODEL_BYTES

    from natsynth.result_file import MAX_RESULT_BYTES

    bad_specs = tomllib.loads((ROOT / "tests" / "bad_specs" / "EXPECTED.toml").read_text(encoding="utf-8"))
    with tempfile.TemporaryDirectory(prefix="natsynth-docs-cases-") as tmp:
        inputs = _test_module("test_bad_inputs")._cases(Path(tmp))   # the corpus files + the special files
    src = (ROOT / "tests" / "test_perturbed_verdicts.py").read_text()
    jit = re.search(r"^JITTERS = \[\(rel, seed\) for rel in \(([^)]*)\) for seed in range\((\d+)\)\]$", src, re.M)
    assert jit, "tests/test_perturbed_verdicts.py: JITTERS changed form"
    rels = sorted(float(x) for x in jit[1].split(","))
    assert len(rels) == 2, rels
    out = {"bad_specs": str(len(bad_specs)), "bad_inputs": str(len(inputs)),
            "trf_max_iter": str(inspect.signature(trf).parameters["max_iter"].default),
            "jitter_small": f"{rels[0]:.0e}".replace("e-0", "e-"),
            "jitter_large": f"{rels[1]:.0e}".replace("e-0", "e-"), "jitter_seeds": jit[2],
            "max_iter": f"{SOLVER_INT_BOUNDS['max_iter']:,}".replace(",", " "),
            "line_search": str(SOLVER_INT_BOUNDS["line_search_points"]),
            "steps": f"{MAX_STEPS:,}".replace(",", " "), "crank": f"{MAX_CRANK_DEG:g}",
            "crank_turns": f"{MAX_CRANK_DEG / 360:g}", "range_sizes": f"{MAX_RANGE_SIZES:g}",
            "name": str(MAX_NAME), "from_depth": str(MAX_FROM_DEPTH),
            "cap_spec": str(MAX_FILE_BYTES // 2**20), "cap_model": str(MAX_MODEL_BYTES // 2**20),
            "cap_golden": str(MAX_CURVE_BYTES // 2**20), "cap_result": str(MAX_RESULT_BYTES // 2**20)}
    # docs/explore.md and docs/mjcf_conventions.md
    from natsynth.mjcf_export import writer

    # docs/architecture.md's batched sweeps, the loop-equation formulation's size (README, homotopy.md)
    from natsynth.synth.analysis import kinematics
    from natsynth.synth.homotopy import path5

    from natsynth.explore import cli as explore_cli
    from natsynth.explore import cluster
    from natsynth.explore.explore import explore

    out |= {"batch_min": str(kinematics.BATCH_MIN), "batch_stride": str(kinematics.BATCH_STRIDE),
            "batch_anchors": str(kinematics.BATCH_ANCHORS),
            "chord_cond": f"{kinematics.CHORD_MAX_COND:.0e}".replace("e+0", "e"),
            "jump_ratio": f"{inspect.signature(kinematics.Analysis.sweep).parameters['jump_ratio'].default:g}",
            "path5_nx": str(path5.NX)}
    sig = inspect.signature(explore).parameters
    out |= {"max_starts": f"{explore_cli.MAX_STARTS:,}".replace(",", " "),
            "connect_s": f"{cluster.SCHEDULER_TIMEOUT_S:g}",
            "merge_tol": f"{sig['merge_tol'].default:.0e}".replace("e-0", "e-"),
            "prove": str(sig["prove"].default), "tiny": f"{writer.TINY:.0e}",
            "damping": f"{writer.DAMPING_RATE:g}", "armature": f"{writer.ARMATURE_RATIO:.0e}".replace("e-0", "e-")}
    from natsynth.synth.suspension import checks as hardpoint_checks

    out["damper_on_line_mm"] = f"{hardpoint_checks.ON_LINE_M * 1e3:g}"
    from natsynth.synth.suspension import hardpoints as hardpoint_tables

    out["strut_min_mm"] = f"{hardpoint_checks.PIVOT_AXIS_MIN_M * 1e3:g}"
    out["strut_coincident_m"] = _num(hardpoint_tables.STRUT_COINCIDENT_M)
    return out


def _num(x: float) -> str:
    """A setting as the docs write it: 1e-6, 1e6, 0.0005, 100,000."""
    if (isinstance(x, int) or float(x).is_integer()) and 1 <= abs(x) < 1e6:
        return f"{int(x):,}" if abs(x) >= 10_000 else str(int(x))
    t = f"{x:g}"
    return t.replace("e-0", "e-").replace("e+0", "e").replace("e+", "e")


@generator("defaults", "fast")
def gen_defaults(ctx: Context) -> dict[str, str]:
    """docs/spec.md's defaults and bounds, docs/five_link.md's [analysis] table and the README's
    verdict tolerances, read from the constants and signatures that own them."""
    import inspect

    from natsynth.synth.solvers import outcome
    from natsynth.synth.solvers.gauss_newton import gauss_newton
    from natsynth.synth.solvers.levenberg_marquardt import levenberg_marquardt
    from natsynth.synth.solvers.trf import trf
    from natsynth.synth.spec.options import (
        ANALYSIS_DEFAULTS,
        MAX_STEPS,
        MAX_SWEEP_STATIONS,
        SOLVER_INT_BOUNDS,
        VALIDATE_DEFAULTS,
        VALIDATE_TOL_MAX,
    )

    def default(fn, name):
        return inspect.signature(fn).parameters[name].default
    v, vm, a = VALIDATE_DEFAULTS, VALIDATE_TOL_MAX, ANALYSIS_DEFAULTS
    assert v["angle_tol_deg"] == v["agreement_tol_deg"] and vm["angle_tol_deg"] == vm["agreement_tol_deg"]
    assert default(levenberg_marquardt, "max_iter") == default(trf, "max_iter")
    sweeps = re.findall(r"steps or (\d+)", (ROOT / "natsynth" / "sweeps.py").read_text())
    assert len(sweeps) == 2, sweeps                     # crank, then coordinate
    out = {f"validate.{k}": _num(v[k]) for k in ("position_tol_rel", "agreement_tol_rel", "angle_tol_deg",
                                                 "agreement_tol_mm", "margin_deg")}
    out |= {f"validate.max.{k}": _num(vm[k]) for k in ("position_tol_rel", "agreement_tol_rel", "angle_tol_deg",
                                                       "agreement_tol_mm")}
    out |= {"validate.steps": f"{sweeps[0]} crank, {sweeps[1]} coordinate", "steps_max": _num(MAX_STEPS),
            "stations_max": _num(MAX_SWEEP_STATIONS)}
    out |= {f"analysis.{k}": _num(a[k]) for k in ("camber_target_deg", "camber_tolerance_deg", "lateral_tolerance",
                                                  "branch_tolerance", "min_rod_clearance", "sweep_step")}
    lo, hi = a["rod_length_ratio"]
    out |= {"analysis.ratio": f"[{lo:.1f}, {hi:.1f}]", "analysis.ratio_short": f"[{lo:g}, {hi:g}]"}
    out |= {"solver.max_iter": f"gn {default(gauss_newton, 'max_iter')}, lm and trf {default(trf, 'max_iter')}",
            "solver.max_iter_max": _num(SOLVER_INT_BOUNDS["max_iter"]),
            "solver.line_search": _num(default(gauss_newton, "line_search_points")),
            "solver.line_search_max": _num(SOLVER_INT_BOUNDS["line_search_points"]),
            "solver.step_fraction": _num(default(gauss_newton, "step_fraction")),
            "solver.step_pct": _num(100 * default(gauss_newton, "step_fraction")),
            "solved_tol": _num(outcome.DEFAULT_TOL), "short_link": _num(100 * outcome.SHORT_LINK)}
    return out


# --- slow: natsynth run (MuJoCo) and the Monte-Carlo bands ------------------------------------------
@generator("runs", "slow")
def gen_runs(ctx: Context) -> dict[str, str]:
    """``natsynth run`` of Example 1, its free-pivot variant and the five-link trap and design:
    what MuJoCo measures (README, docs/explore.md, docs/five_link.md) and the two images."""
    from natsynth.synth.suspension.wheel import wheel_angles

    out: dict[str, str] = {}
    d = run_spec(ctx, "fourbar_path.toml", 1)
    v = json.loads((d / "validation.json").read_text())
    lim = v["branches_mujoco"]["limit_positions_deg"]
    pps = v["precision_points_mujoco"]
    out |= {"ex1.limits": f"{fx(min(lim), 6)}° and {fx(max(lim), 6)}°",
            "ex1.limit_hi": fx(max(lim), 4), "ex1.limit_hi2": fx(max(lim), 2),
            "ex1.p14": ", ".join(f"{fx(x['drive_deg'], 3)}°" for x in pps[:4]),
            "ex1.p5": fx(pps[4]["drive_deg"], 3),
            "ex1.within": up1(max(x["distance_rel"] for x in pps))}
    ctx.images.append((d / "coupler_path.png", IMG / "fourbar_circuit.png"))

    d = run_spec(ctx, "fourbar_guidance.toml", 0)
    lim = json.loads((d / "validation.json").read_text())["branches_mujoco"]["limit_positions_deg"]
    assert len(lim) == 2 and abs(lim[0] + lim[1]) < 1e-6, lim     # symmetric: ±
    out["guidance.limit"] = fx(abs(lim[0]), 6)

    d = run_spec(ctx, "fourbar_path_free_pivots.toml", 0)
    v = json.loads((d / "validation.json").read_text())
    lim = v["branches_mujoco"]["limit_positions_deg"]
    pps = v["precision_points_mujoco"]
    assert all(x["branch"] == 0 for x in pps)
    out |= {"free.cranks": ", ".join(f"{fx(x['drive_deg'], 2)}°" for x in pps),
            "free.limits": f"{fx(lim[0], 4)}°, {fx(lim[1], 4)}°",
            "free.within": up1(max(x["distance_rel"] for x in pps))}

    d = run_spec(ctx, "five_link_paper.toml", 1)
    v = json.loads((d / "validation.json").read_text())
    off = check(v, "P3: MuJoCo sweep passes through the precision pose")["value"]
    out |= {"trap.percent": fx(off * 100, 1), "trap.fraction": fx(off, 3)}

    d = run_spec(ctx, "five_link_motion.toml", 0)
    rows = read_csv(d / "curves_mujoco.csv")
    travel, _ = column(rows, "drive")
    xyz = {p: np.array([column(rows, f"{p}.{a}")[0] for a in "xyz"]).T for p in ("11", "12")}
    cam, toe = (np.degrees(a) for a in wheel_angles(xyz["11"], xyz["12"], "left"))
    i0 = int(np.argmin(np.abs(np.asarray(travel))))
    lat = xyz["11"][:, 1] - xyz["11"][i0, 1]
    for tag, want in (("lo", -100.0), ("eq", 0.0), ("hi", 100.0)):
        i = int(np.argmin(np.abs(np.asarray(travel) - want)))
        assert abs(travel[i] - want) < 1e-6, (want, travel[i])
        out |= {f"mujoco.{tag}.camber": fx(cam[i], 4, sign=tag != "eq"), f"mujoco.{tag}.toe": fx(toe[i], 2)}
        out |= {} if tag == "eq" else {f"mujoco.{tag}.lateral": fx(lat[i], 2)}
    v = json.loads((d / "validation.json").read_text())
    out |= {"mujoco.agree_camber": up1(check(v, "camber_deg, solver vs MuJoCo")["value"]),
            "mujoco.agree_lateral": up1(check(v, "lateral_mm, solver vs MuJoCo")["value"])}
    ctx.images.append((d / "suspension_curves.png", IMG / "five_link_curves.png"))
    return out


#: below this a proof's figure (deg, or relative to the size) is at the rounding floor of MuJoCo's
#: and the solver's arithmetic: --check accepts it within a decade (its digit depends on the BLAS)
ROUNDING_FLOOR = 1e-9


def floor_bound(x: float) -> str:
    """:func:`up1` of ``x``, compared within a decade when ``x`` is at the rounding floor."""
    return Val(up1(x), 1.0) if x < ROUNDING_FLOOR else up1(x)


def proof(d: Path) -> dict[str, str]:
    """What README's "Proof in MuJoCo" table reports of one ``natsynth run``, as bounds (rounded up):
    loop-closure violation, point-path and angle agreement, worst target, swing of each output."""
    v = json.loads((d / "validation.json").read_text())
    checks = v["checks"]
    angles = [c["value"] for c in checks if c["group"] == "agreement" and c["name"].endswith("angle, solver vs MuJoCo")]
    targets = [c["value"] for c in checks if c["group"] == "targets"]
    out = {"loop": floor_bound(check(v, "largest loop-closure violation")["value"]),
           "paths": floor_bound(check(v, "point paths, solver vs MuJoCo")["value"])}
    if angles:
        out["angle"] = floor_bound(max(angles))
    if targets:
        out["targets"] = floor_bound(max(max(targets), 1e-300))
    for sw in v.get("swing", {}).values():
        out["swing"] = fx(sw["swing_deg"], 6)
    return out


@generator("proofs", "slow")
def gen_proofs(ctx: Context) -> dict[str, str]:
    """README's "Proof in MuJoCo" table and the RSSR / quick-return sentences: ``natsynth run`` of
    both wiper stages, Example 1, the RSSR and the quick-return (wiper stage 2's swing: rocker C,
    its last rocker)."""
    import mujoco

    out = {}
    qpos0 = 0.0          # docs/mjcf_conventions.md: the exported file is assembled at qpos0
    for key, spec, rc, cells in (("wiper1", "wiper_linkage1.toml", 0, ("angle", "loop", "targets", "swing")),
                                 ("wiper2", "wiper_linkage2.toml", 0, ("angle", "loop", "targets", "swing")),
                                 ("fourbar", "fourbar_path.toml", 1, ("paths", "loop")),
                                 ("rssr", "rssr_function.toml", 0, ("paths", "loop", "targets")),
                                 ("quick", "quick_return.toml", 0, ("paths", "angle", "loop", "targets", "swing"))):
        d = run_spec(ctx, spec, rc)
        got = proof(d)
        out |= {f"{key}.{k}": got[k] for k in cells}
        mm = mujoco.MjModel.from_xml_path(str(d / "model.xml"))
        md = mujoco.MjData(mm)
        mujoco.mj_forward(mm, md)
        eq = md.efc_type[:md.nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY
        assert eq.any(), spec
        qpos0 = max(qpos0, float(np.abs(md.efc_pos[:md.nefc][eq]).max()))
    # the quick-return's rocker extremes on MuJoCo's 1° sweep: the strokes and the time ratio
    rows = read_csv(run_spec(ctx, "quick_return.toml", 0) / "curves_mujoco.csv")
    crank = [float(r["drive_deg"]) for r in rows]
    rocker = [float(r["rocker_deg"]) for r in rows]
    hi, lo = crank[rocker.index(max(rocker))], crank[rocker.index(min(rocker))]
    a, b = sorted((hi % 360, lo % 360))
    out |= {"qpos0": Val(up1(max(qpos0, 1e-300)), decades=1.0),          # rounding level: to a decade
            "quick.extremes": f"{fx(a, 0)}° and {fx(b, 0)}°",
            "quick.strokes": f"{fx(360 - (b - a), 0)}° and {fx(b - a, 0)}°",
            "quick.ratio": fx((360 - (b - a)) / (b - a), 0)}
    return out


TOE_WEIGHTS = (None, 0.005, 0.01, 0.02, 0.05)


@generator("toe", "slow")
def gen_toe(ctx: Context) -> dict[str, str]:
    """docs/five_link.md §4's trade-off table: five_link_motion.toml with its toe row's weight
    changed (or the row deleted), each synthesised and motion-checked (solver side, ~1.5 s; in this
    tier only to keep the default suite short)."""
    import re

    from natsynth.synth.synthesis import load_spec, synthesize

    src = (EXAMPLES / "five_link_motion.toml").read_text()
    block = re.search(r'\[\[constraint\]\][^\n]*\nkind = "position"\nlabel = "toe_travel"\n(?:[^\[\n][^\n]*\n)*', src)
    assert block and "weight = 0.01\n" in block[0], "five_link_motion.toml: the toe_travel row changed"
    rss = []
    rows = ["| toe weight | moves, rss (mm) | largest (mm) | toe −100 / +100 (deg) | clearance (mm) "
            "| worst camber between (deg) | rod ratios | motion check |", "|---|---|---|---|---|---|---|---|"]
    for w in TOE_WEIGHTS:
        text = src.replace(block[0], "" if w is None else block[0].replace("weight = 0.01", f"weight = {w}"))
        spec = ctx.tmp / f"toe_{w}" / "five_link_motion.toml"
        spec.parent.mkdir()
        spec.write_text(text)
        r = synthesize(load_spec(spec))
        mo = r.strategy.motion
        mv = np.array(list(mo.knuckle_moves.values())) * 1e3
        rss.append(float(np.sqrt((mv**2).sum())) / 1e3)
        by = {round(x["travel"], 4): x for x in mo.precision_points}
        d = 1 if w is None else 2
        toe = f"{fx(by[-0.1]['toe_deg'], d, w is None)} / {fx(by[0.1]['toe_deg'], d, w is None)}"
        ratios = mo.rod_length_ratio.values()
        if mo.ok:
            verdict = "pass"
        else:
            a, b = (n.removeprefix("rod_").replace("_", "-") for n in mo.rod_clearance_pair)
            assert mo.rod_clearance < 0.005, mo.problems
            verdict = f"fails: rods {a} / {b} {fx(mo.rod_clearance * 1e3, 2)} mm apart"
        name = "no toe row" if w is None else ("**0.01** (spec)" if w == 0.01 else f"{w:g}")
        rows.append(f"| {name} | {fx(float(np.sqrt((mv**2).sum())), 0)} | {fx(mv.max(), 0)} | {toe} "
                    f"| {fx(mo.rod_clearance * 1e3, 1)} | {fx(mo.worst_camber_error_deg, 2)} "
                    f"| {fx(min(ratios), 2)}-{fx(max(ratios), 2)} | {verdict} |")
    return {"table": "\n".join(rows), "rss_range": f"{fx(min(rss), 1)}-{fx(max(rss), 1)}"}


@generator("suspensions", "slow")
def gen_suspensions(ctx: Context) -> dict[str, str]:
    """README's hardpoint-table section: ``natsynth analyze`` of the double wishbone and the
    multi-link (solver vs MuJoCo), ``natsynth tune`` of the two bump-steer cases (~20 s)."""
    out = {}
    for key, spec, lo, hi, steps in (("dw", "double_wishbone.toml", -80, 80, 81),
                                     ("ml", "multilink.toml", -150, 150, 41)):
        d = ctx.tmp / f"analyze_{key}"
        quiet_cli(["analyze", str(EXAMPLES / "suspensions" / spec), "--travel", str(lo), str(hi),
                   "--steps", str(steps), "--out", str(d)])
        a = json.loads((d / "agreement.json").read_text())
        assert a["agree"], a.get("mujoco_problems")
        # positions and angles: every _deg / _mm column but the instant centres, the swing-arm
        # lengths to them, the roll centre (compared at a lever, see the text) and the gradients
        pa = {k: v for k, v in a["agreement_max_abs"].items() if k.endswith(("_deg", "_mm"))
              and not k.startswith(("fvic", "svic", "roll_centre")) and k not in ("fvsa_length_mm", "svsa_length_mm")}
        out[f"{key}.agree"] = floor_bound(max(pa.values()))   # ~1e-11: its digit is the BLAS's
    for key, spec in (("dw", "double_wishbone_bump_steer.toml"), ("mp", "macpherson_bump_steer.toml")):
        d = ctx.tmp / f"tune_{key}"
        quiet_cli(["tune", str(EXAMPLES / "suspensions" / spec), "--out", str(d)])
        t = json.loads((d / "tune.json").read_text())
        (target,) = t["targets"]
        assert target["met"] and t["target_met_on_mujoco"] and t["measured_on"] == "MuJoCo", t
        moves = {end: ", ".join(f"{a} {fx(t['moves_mm'][f'trackrod_{end}.{a}'], 1, True)}" for a in "xyz")
                 for end in ("inboard", "outboard")}
        out |= {f"{key}.toe": fx(target["max_abs_error"], 4), f"{key}.inner": moves["inboard"],
                f"{key}.outer": moves["outboard"],
                f"{key}.camber": fx(t["camber_curve_change_max_abs_deg"], 3)}
    return out


@generator("golden", "slow")
def gen_golden(ctx: Context) -> dict[str, str]:
    """README's golden-curve paragraph: chassis hardpoint 1 of the golden synthesised five-link moved
    by 1 mm in x (the rod keeps its length, as tests/test_golden.py does), re-measured by
    ``natsynth regress``; and the wiper's --perturb failure line."""
    import mujoco

    from natsynth import validate

    gold = ROOT / "tests" / "golden"
    xml = gold / "five_link_synthesised.xml"
    spec = mujoco.MjSpec.from_file(str(xml))
    site = next(x for x in spec.sites if x.name == "1")
    site.pos = np.asarray(site.pos) + np.array([0.001, 0.0, 0.0])
    m_old = mujoco.MjModel.from_xml_path(str(xml))
    d_old = mujoco.MjData(m_old)
    mujoco.mj_forward(m_old, d_old)
    m_new = spec.compile()
    d_new = mujoco.MjData(m_new)
    mujoco.mj_forward(m_new, d_new)
    for eq in spec.equalities:                  # tendon equalities: keep the design rod length
        if eq.type == mujoco.mjtEq.mjEQ_TENDON:
            t = mujoco.mj_name2id(m_old, mujoco.mjtObj.mjOBJ_TENDON, eq.name1)
            eq.data[0] = d_old.ten_length[t] - d_new.ten_length[t]
    moved = ctx.tmp / "golden_moved.xml"
    moved.write_text(spec.to_xml())
    rep = validate.regress(moved, gold / "five_link_synthesised.csv")
    assert not rep.ok
    cam = next(q for q in rep.quantities if q.name == "camber_deg")
    out = {"camber": fx(cam.max_abs_diff, 3), "at": fx(cam.at * (1000 if abs(cam.at) <= 1 else 1), 0, True)}
    d = ctx.tmp / "perturbed"
    quiet_cli(["run", str(EXAMPLES / "wiper_linkage1.toml"), "--out", str(d), "--perturb", "L2B=0.05"], 1)
    v = json.loads((d / "validation.json").read_text())
    bad = [c for c in v["checks"] if c["requirement"] and not c["ok"]]
    assert bad and bad[0]["name"].startswith("P1: rocker_angle"), [c["name"] for c in bad]
    out["perturb"] = f"`{bad[0]['name']}`"
    return out


@generator("exports", "slow")
def gen_exports(ctx: Context) -> dict[str, str]:
    """docs/mjcf_conventions.md: the assembly correction an export writes (``natsynth:pose_correction``,
    made by ``natsynth.export_pose`` before the exporter's check) of the five-link least-squares
    designs at the equilibrium pose."""
    from natsynth.synth.strategies.motion import synthesize_on_motion
    from natsynth.synth.synthesis import motion_check

    from natsynth.export_pose import assembled_pose

    out = {}
    for key, poses in (("unknowns", "unknowns"), ("analysis", None)):
        m = load("five_link_motion.toml")
        r = synthesize_on_motion(m, poses=poses, motion_check=motion_check)
        model = r.strategy.model if getattr(r.strategy, "model", None) is not None else m
        _, c = assembled_pose(model, r.design, r.coordinates["2"], max_correction=0.05)
        out[key] = fx(c * 1e3, 1) if key == "unknowns" else mag(c)   # the latter: rounding level
    return out


@generator("guard", "slow")
def gen_guard(ctx: Context) -> dict[str, str]:
    """docs/five_link.md's switch table, the assembly-mode guard's row: five_link_motion.toml
    without the linedet guard, with and without the toe row (solver side)."""
    from natsynth.synth.synthesis import load_spec, synthesize

    src = (EXAMPLES / "five_link_motion.toml").read_text()
    toe = re.search(r'\[\[constraint\]\][^\n]*\nkind = "position"\nlabel = "toe_travel"\n(?:[^\[\n][^\n]*\n)*', src)
    guard = re.search(r'\[\[constraint\]\]\nkind = "linedet"\n(?:[^\[\n][^\n]*\n)*', src)
    assert toe and guard, "five_link_motion.toml: the toe row or the guard changed"
    out = {}
    for key, text in (("bare", src.replace(toe[0], "").replace(guard[0], "")), ("toe", src.replace(guard[0], ""))):
        spec = ctx.tmp / f"guard_{key}" / "five_link_motion.toml"
        spec.parent.mkdir()
        spec.write_text(text)
        mo = synthesize(load_spec(spec)).strategy.motion
        by = {round(x["travel"], 4): x for x in mo.precision_points}
        if key == "bare":
            assert not mo.ok
            out |= {"bare.toe": fx(by[-0.1]["toe_deg"], 1), "bare.wander": fx(mo.worst_camber_error_deg, 1),
                    "bare.camber": fx(by[-0.1]["camber_deg"], 2)}
        else:
            assert mo.ok, mo.problems
            mv = np.array(list(mo.knuckle_moves.values())) * 1e3
            out["toe.rss"] = fx(float(np.sqrt((mv**2).sum())), 0)
    return out


@generator("burmester", "slow")
def gen_burmester(ctx: Context) -> dict[str, str]:
    """Five-pose Burmester guidance by homotopy (Bertini 2, the optional extra): total degree and
    linear product, two random γ each (~30-60 s, most of it linear product); docs/homotopy.md §3
    and README."""
    from natsynth.synth.homotopy import homotopy_solutions
    from natsynth.synth.homotopy.burmester import burmester_model

    counts = set()
    for start in ("total_degree", "linear_product"):
        for seed in (1, 2):
            rep = homotopy_solutions(burmester_model(), gamma_seed=seed, start_system=start, workers=1)
            counts.add((rep.n_paths, rep.finite, len(rep.real), rep.singular, rep.at_infinity,
                        rep.total_degree, rep.mhom_count))
    assert len(counts) == 1, f"the four runs disagree: {counts}"
    paths, finite, real, singular, inf, td, mh = counts.pop()
    return {"paths": str(paths), "finite": str(finite), "real": str(real), "singular": str(singular),
            "infinity": str(inf), "total_degree": str(td), "mhom": f"{mh:,}"}


@generator("variants", "slow")
def gen_variants(ctx: Context) -> dict[str, str]:
    """docs/five_link.md's what-ifs on the solver side: the paper's formulation from kinematic starts
    (collides), the motion-valid spec with its poses as unknowns (off the motion). Cheap, but not
    headline figures: kept out of the default suite's share."""
    from natsynth.synth.strategies.motion import synthesize_on_motion
    from natsynth.synth.synthesis import motion_check

    out: dict[str, str] = {}
    sr = synthesize_on_motion(load("five_link_paper.toml"), start="kinematic", check=True,
                              motion_check=motion_check)
    k = sr.strategy.motion
    out |= {"kin.clearance": fx(k.rod_clearance * 1e3, 2), "kin.at": fx(k.rod_clearance_travel * 1e3, 0),
            "kin.pair": " and ".join(n.removeprefix("rod_").replace("_", "-") for n in k.rod_clearance_pair),
            "kin.rod38": fx(k.rod_length_ratio["rod_3_8"], 2)}
    # the same spec with the poses as unknowns of the one least squares (the paper's way)
    sr = synthesize_on_motion(load("five_link_motion.toml"), poses="unknowns", check=True,
                              motion_check=motion_check)
    pp = sr.strategy.motion.precision_points
    gaps = [x["pose_distance"] * 1e3 for x in pp]
    eq = next(x for x in pp if abs(x["travel"]) < 1e-9)
    out |= {"unknowns.phi": f"{sr.objective_final:.1e}".replace("e-0", "e-"),
            "unknowns.gaps": f"{fx(min(gaps), 1)}-{fx(max(gaps), 1)}",
            "unknowns.lateral": fx(min(x["lateral"] for x in pp) * 1e3, 1),
            "unknowns.camber": fx(eq["camber_deg"], 2)}
    return out


@generator("figures", "slow")
def gen_figures(ctx: Context) -> dict[str, str]:
    """docs/img/suspension_metrics.png by its own script (docs/img/suspension_metrics_figure.py),
    run in a scratch folder so that --check writes nothing; no numbers."""
    import runpy

    work = ctx.tmp / "figures"
    (work / "docs" / "img").mkdir(parents=True)
    (work / "examples").symlink_to(EXAMPLES)
    with contextlib.chdir(work):
        runpy.run_path(str(IMG / "suspension_metrics_figure.py"), run_name="__main__")
    ctx.images.append((work / "docs" / "img" / "suspension_metrics.png", IMG / "suspension_metrics.png"))
    return {}


MC_TOLERANCES = (0.1, 1, 5, 20)
MC_SAMPLES = 200


@generator("montecarlo", "slow")
def gen_montecarlo(ctx: Context) -> dict[str, str]:
    """``natsynth montecarlo examples/five_link.toml`` over all 15 chassis coordinates, uniform ±t,
    200 samples, seed 0, at each t of the table (docs/explore.md)."""
    lines = []
    failed = []
    camber_ratio, shift = {}, {}
    for t in MC_TOLERANCES:
        d = ctx.tmp / f"mc_{t:g}"
        quiet_cli(["montecarlo", str(EXAMPLES / "five_link.toml"), "--tolerance",
                        *[f"{p}={t:g}" for p in "12345"], "--samples", str(MC_SAMPLES), "--seed", "0",
                        "--workers", "1", "--out", str(d)])
        rows = read_csv(d / "montecarlo.csv")
        failed.append(len(read_csv(d / "failed_samples.csv")))
        cells = []
        for q in ("camber_deg", "toe_deg", "track_mm"):
            mc = max(float(r[f"{q}_mc_std"]) for r in rows)
            lin = max(float(r[f"{q}_lin_std"]) for r in rows)
            cells.append(fx(mc / lin, 3))
            camber_ratio.setdefault(t, mc / lin)
        shifts = []
        for q in ("camber_deg", "toe_deg"):
            lin = max(float(r[f"{q}_lin_std"]) for r in rows)
            sh = max(abs(float(r[f"{q}_mc_mean"]) - float(r[f"{q}_nominal"])) for r in rows) / lin
            shift[t] = max(shift.get(t, 0.0), sh)
            shifts.append(fx(sh, 2))
        lines.append(f"| {t:g} | " + " | ".join(cells) + f" | {shifts[0]} / {shifts[1]} |")
    head = ("| t (mm) | camber σ ratio | toe σ ratio | track σ ratio | MC mean − nominal (in σ_lin), camber / toe |\n"
            "|---|---|---|---|---|\n")
    lo, hi = MC_TOLERANCES[0], MC_TOLERANCES[-1]
    return {"table": head + "\n".join(lines), "failed": str(max(failed)) if len(set(failed)) > 1 else str(failed[0]),
            "t_max": f"{hi:g}", "t_min": f"{lo:g}", "t_agree": f"{MC_TOLERANCES[-2]:g}",
            "samples": str(MC_SAMPLES), "sampling": fx(100 / math.sqrt(2 * (MC_SAMPLES - 1)), 0),   # σ's standard error
            "excess": fx(100 * (camber_ratio[hi] / camber_ratio[lo] - 1), 0),
            "shift": fx(shift[hi], 1)}


# --- committed: records of runs too long for a check ----------------------------------------------
@generator("homotopy", "committed")
def gen_homotopy(ctx: Context) -> dict[str, str]:
    """Example 1's homotopy certificate, ``benchmarks/homotopy_example1.json``."""
    rec = json.loads((ROOT / "benchmarks" / "homotopy_example1.json").read_text())
    run1 = json.loads((ROOT / "benchmarks" / "homotopy_example1_run1.json").read_text())
    c = rec["counts"]
    assert c["finite"] == c["real"] + c["complex"] == rec["union"]["n"]
    seed1 = {v["n_a"] for k, v in rec["comparisons"].items() if k.startswith("reduced reduced_seed1 vs")}
    assert len(seed1) == 1, seed1
    # the first monodromy run against the 36 (stored as homotopy_example1_solutions.npy): the ones it
    # missed are the six real designs with the longest links (|x| holds λ = L² of the longest)
    mono = rec["comparisons"]["natsynth monodromy vs stored U36.npy"]
    U = np.load(ROOT / "benchmarks" / "homotopy_example1_solutions.npy")
    missed = U[mono["only_b"]]
    big = np.abs(missed).max(axis=1)
    assert (np.abs(missed.imag).max(axis=1) <= 1e-8 * big).all(), "a missed solution is not real"
    links = sorted(max(abs(v) for n, v in r["design"].items() if n.startswith("L")) for r in rec["real"])
    far = links[-len(missed):]
    assert np.allclose(sorted(np.sqrt(big)), far, rtol=1e-6), (sorted(np.sqrt(big)), far)
    bd, via = rec["back_direct"], rec["back_via_random_point"]
    more = {"mono_finite": str(mono["n_a"]), "mono_real": str(c["real"] - len(missed)),
            "mono_missed": str(len(missed)), "far_links": f"{fx(far[0], 0)} to {fx(far[-1], 0)}",
            "far_x": f"{big.min():.1e} to {big.max():.1e}".replace("e+0", "e"),
            "back_direct": f"{bd['paths']} paths, {bd['finite']} finite",
            "back_via": f"{via['paths']} paths, {via['finite']} finite"}
    return more | {"seed1": str(seed1.pop()), "seed2": str(run1["runs"]["reduced seed 2"]["finite"]),
            "union": str(rec["union"]["n"]), "finite": str(c["finite"]), "real": str(c["real"]),
            "pairs": str(c["complex"] // 2),
            "singular": "none" if c["singular"] == 0 else str(c["singular"]),
            "reduced_paths": str(run1["runs"]["reduced seed 2"]["paths"]),
            "cond": f"{c['max_jacobian_condition']:.1e}".replace("e+0", "e"),
            "defect_free": "none" if c["defect_free"] == 0 else str(c["defect_free"])}


def _load_range(*loads) -> str:
    """The 1-minute load averages of a record as "a–b" (one decimal)."""
    lo, hi = min(loads), max(loads)
    return fx(lo, 1) if fx(lo, 1) == fx(hi, 1) else f"{fx(lo, 1)}–{fx(hi, 1)}"


@generator("tracker", "committed")
def gen_tracker(ctx: Context) -> dict[str, str]:
    """The vectorised tracker's record (``benchmarks/homotopy_tracker.json``) and the 2,000-start
    multi-start atlases of Example 1 by poses (``benchmarks/explore_{rigid,independent}2000/``),
    matched design by design against the certified real designs
    (``benchmarks/homotopy_tracker_example1_solutions.csv``)."""
    rec = json.loads((ROOT / "benchmarks" / "homotopy_tracker.json").read_text())
    full, bare = rec["example1"]
    ni = rec["new_instance"]
    tp = {(r["mode"].split(" ")[0], r["workers"]): r for r in rec["throughput"]}
    names = ["L1A", "L12", "L2B", "L13", "L23", "W"]
    cert = np.array([[float(r[n]) for n in names] for r in read_csv(ROOT / "benchmarks" /
                     "homotopy_tracker_example1_solutions.csv") if r["real"] == "1"])
    out = {"ex1.seconds": fx(full["seconds"], 0), "ex1.bare": fx(bare["seconds"], 0),
           "ex1.load": fx(full["load_before"], 1), "ex1.finite": str(full["finite"]), "ex1.real": str(full["real"]),
           "new.seconds": fx(ni["seconds"], 1), "new.load": fx(ni["load_before"], 1), "new.finite": str(ni["finite"]),
           "paths": str(tp["this", 1]["paths"]), "numpy": fx(tp["this", 1]["paths_per_second"], 0),
           "w1": fx(tp["dask", 1]["paths_per_second"], 0), "w2": fx(tp["dask", 2]["paths_per_second"], 0),
           "tp.load": fx(tp["dask", 2]["load_before"], 1), "certified_real": str(len(cert))}
    for poses in ("rigid", "independent"):
        d = ROOT / "benchmarks" / f"explore_{poses}2000"
        rows = np.array([[float(r[n]) for n in names] for r in read_csv(d / "solutions.csv")])
        gap = [float((np.abs(cert - r).max(axis=1) / np.abs(r).max()).min()) for r in rows]
        hits = {int(np.argmin(np.abs(cert - r).max(axis=1))) for r in rows}
        assert max(gap) < 1e-6 and len(hits) == len(rows), (poses, max(gap))
        out[f"{poses}.found"] = str(len(rows))
        if poses == "rigid":
            out["rigid.gap"] = sci(max(gap))
    return out


@generator("dask", "committed")
def gen_dask(ctx: Context) -> dict[str, str]:
    """README's Dask path-tracking timings, ``benchmarks/homotopy_dask.json`` (no date in it)."""
    rec = json.loads((ROOT / "benchmarks" / "homotopy_dask.json").read_text())
    rows = {(r["mode"].split(" ")[0], r["workers"]): r for r in rec["rows"]}
    (paths,) = {r["paths"] for r in rec["rows"]}
    return {"paths": str(paths), "serial": fx(rows["serial", 1]["seconds"], 0),
            "w1": fx(rows["dask", 1]["seconds"], 0), "w2": fx(rows["dask", 2]["seconds"], 0),
            "load": _load_range(*(x for r in rec["rows"] for x in (r["load_before"], r["load_after"]))),
            "cores": str(rec["cores"])}


@generator("ninepoint", "committed")
def gen_ninepoint(ctx: Context) -> dict[str, str]:
    """The nine-point family: two monodromy runs and the example's instance on Dask
    (``benchmarks/ninepoint_monodromy*.json``, ``benchmarks/ninepoint_instance.json``)."""
    b = ROOT / "benchmarks"
    m0 = json.loads((b / "ninepoint_monodromy.json").read_text())
    m1 = json.loads((b / "ninepoint_monodromy_seed1.json").read_text())
    ins = json.loads((b / "ninepoint_instance.json").read_text())
    out = {"published": f"{m0['published_solutions']:,}", "orbits_published": f"{m0['published_orbits']:,}"}
    for tag, m in (("m0", m0), ("m1", m1)):
        out |= {f"{tag}.orbits": f"{m['orbits']:,}", f"{tag}.solutions": f"{m['solutions']:,}",
                f"{tag}.paths": f"{m['paths']:,}", f"{tag}.seconds": fx(m["seconds"], 0),
                f"{tag}.lost": str(m["lost_paths"]), f"{tag}.rounds": str(m["rounds"]),
                f"{tag}.load": _load_range(m["load_before"][0], m["load_after"][0])}
    out["m0.kb"] = fx(m0["stored_bytes"] / 1e3, 0)
    out |= {f"i.{k}": (f"{ins[k]:,}" if isinstance(ins[k], int) else str(ins[k]))
            for k in ("workers", "paths", "regular_endpoints", "singular", "diverged", "failed", "solutions",
                      "settled_by_tight_rule", "settled_by_endgame", "lost",
                      "at_infinity", "classified", "merged_into_known_orbit", "cognate_triples", "real",
                      "real_triples", "real_polished", "defect_free", "verdict")}
    out["i.singular_ends"] = str(len(ins["singular_ends"]))
    ill = [d for d in ins["suspect_paths"] if d["how"] == "endgame"]
    out["i.endgame_cond"] = ", ".join(up1(d["cond"]) for d in ill) or "none"
    out["i.endgame_size"] = ", ".join(fx(d["size"], 0) for d in ill) or "none"
    out["i.suspects"] = "; ".join(f"{d['path']}: {d['direct']}, {up1(d['direct_cond'])} → {d['ended']} by {d['how']}"
                                  + (f" (cycle {d['cycle']})" if d["how"] == "endgame" else "")
                                  for d in ins["suspect_paths"]) or "none"
    out |= {"i.residual": up1(ins["max_relative_residual"]), "i.model_residual": up1(ins["model_max_residual"]),
            "i.solve_s": fx(ins["solve_s"], 0), "i.classify_s": fx(ins["classify_s"], 0),
            "i.solve_min": fx(ins["solve_s"] / 60, 1), "i.target": "meets" if ins["solve_s"] <= 1800 else "MISSES",
            "i.budget_s": fx(ins["classify_budget_s"], 0),
            "i.classify_load": _load_range(ins["load_after_tracking"][0], ins["load_after_classify"][0]),
            "i.cluster_s": fx(ins["cluster_start_s"], 1), "i.built": "yes" if ins["hand_built_found"] else "NO",
            "i.load": _load_range(ins["load_before"][0], ins["load_after_tracking"][0], ins["load_after"][0]),
            "i.grashof": ", ".join(f"{v} {k}" for k, v in sorted(ins["grashof"].items(), key=lambda kv: -kv[1]))}
    ex = json.loads((b / "ninepoint_explore.json").read_text())   # the command's own homotopy.json
    out |= {"e.seconds": fx(ex["seconds"], 0), "e.finite": f"{ex['finite']:,}", "e.real": str(ex["real"]),
            "e.defect_free": str(ex["defect_free"]), "e.completeness": ex["completeness"]}
    return out


@generator("burmester_speed", "committed")
def gen_burmester_speed(ctx: Context) -> dict[str, str]:
    """docs/homotopy.md's Burmester timing table, ``benchmarks/homotopy_burmester.json``
    (``python -m benchmarks.homotopy burmester --workers 1 2 --json …``)."""
    rec = json.loads((ROOT / "benchmarks" / "homotopy_burmester.json").read_text())
    names = {"total_degree": "total degree", "linear_product": "linear product",
             "monodromy": "monodromy (fibre {f}) + 2 routes to the target"}
    lines = ["| method | workers | paths | finite / real / ∞ | wall s | paths/s |", "|---|---|---|---|---|---|"]
    for r in rec["rows"]:
        lines.append(f"| {names[r['method']].format(f=r.get('monodromy_fibre'))} | {r['workers']} | {r['paths']} "
                     f"| {r['finite']} / {r['real']} / {r['at_infinity']} | {fx(r['seconds'], 1)} "
                     f"| {fx(r['paths_per_second'], 2)} |")
    td = [r["seconds"] for r in rec["rows"] if r["method"] == "total_degree"]
    (fibre,) = {r["monodromy_fibre"] for r in rec["rows"] if r["method"] == "monodromy"}
    return {"table": "\n".join(lines), "date": rec["date_utc"], "cores": str(rec["cores"]),
            "load": _load_range(rec["load_before"][0], rec["load_after"][0]),
            "td_range": f"{fx(min(td), 1)}–{fx(max(td), 1)}", "fibre": str(fibre)}


@generator("table_mc", "committed")
def gen_table_mc(ctx: Context) -> dict[str, str]:
    """docs/explore.md's table Monte Carlo against its linear propagation, from the record
    ``benchmarks/table_montecarlo.json`` (``python -m benchmarks.table_montecarlo --json …``)."""
    rec = json.loads((ROOT / "benchmarks" / "table_montecarlo.json").read_text())
    lines = ["| re-alignment | wall (s) | failed | camber σ rebound MC / linear (°) | camber σ bump | toe σ rebound "
             "| toe σ bump | worst linear − MC |", "|---|---|---|---|---|---|---|---|"]
    for mode, m in rec["modes"].items():
        cells = [f"{fx(m[k]['mc_std'], 4)} / {fx(m[k]['lin_std'], 4)}"
                 for k in ("camber_deg_rebound", "camber_deg_bump", "toe_deg_rebound", "toe_deg_bump")]
        worst = max(m[k]["rel_diff"] for k in m if k.endswith(("_rebound", "_bump")))
        lines.append(f"| {mode} | {fx(m['wall_s'], 0)} | {m['failed']} | " + " | ".join(cells)
                     + f" | {fx(100 * worst, 2)} % ({'PASS' if worst <= 0.05 else 'MISS'}: ≤ 5 %) |")
    return {"table": "\n".join(lines) + "\n", "samples": f"{rec['samples']:,}",
            "date": f"{rec['date']}, {rec['workers']} workers, load {fx(rec['load_average'], 1)}"}


@generator("throughput", "committed")
def gen_throughput(ctx: Context) -> dict[str, str]:
    """docs/explore.md's multi-start throughput, ``benchmarks/explore_kernel.json``
    (``python3 benchmarks/explore.py --json benchmarks/explore_kernel.json``)."""
    rec = json.loads((ROOT / "benchmarks" / "explore_kernel.json").read_text())
    one, two, bare = rec["one"], rec["two"], rec["bare_s_per_start"]
    sp = rec["speedup"]
    over = 100 * (1 / one["starts_per_s"] / bare - 1)
    table = ("| load (1 min) before / after | bare ms/start | 1 worker starts/s | 2 workers starts/s | speed-up "
             "| empty task | batched overhead |\n|---|---|---|---|---|---|---|\n"
             f"| {fx(rec['load_before'][0], 1)} / {fx(rec['load_after'][0], 1)} | {fx(bare * 1e3, 1)} "
             f"| {fx(one['starts_per_s'], 2)} | {fx(two['starts_per_s'], 2)} "
             f"| {fx(sp, 2)}× (aim 1.7×: {'PASS' if sp >= 1.7 else 'MISS'}) | {fx(one['empty_task_ms'], 1)} ms "
             f"| {fx(over, 1, True)} % per start |")
    task_s = one["batch"] * bare
    return {"table": table, "date": rec["date_utc"], "cores": str(rec["cores"]),
            "empty": fx(one["empty_task_ms"], 1), "batch": str(one["batch"]), "task_s": fx(task_s, 2),
            "share": fx(100 * one["empty_task_ms"] / 1e3 / task_s, 1),
            "per_task": fx(one["one_start_per_task_s"] * 1e3, 0),
            "bare": fx(bare * 1e3, 0)}


SPEED = ROOT / "benchmarks" / "results_2026-12-24.json"


def _only_groups(argv: list[str]) -> str:
    """The groups a record's ``--only`` named (up to the next option), and its ``--sizes``."""
    def after(flag: str) -> list[str]:
        if flag not in argv:
            return []
        rest = argv[argv.index(flag) + 1:]
        return rest[:next((i for i, a in enumerate(rest) if a.startswith("--")), len(rest))]
    sizes = after("--sizes")
    return ", ".join(after("--only")) + (f"` with `--sizes {' '.join(sizes)}" if sizes else "")


def _measured(t: dict) -> str:
    """A target's measured value to three significant digits, in its unit."""
    v, u = t["measured"], t["unit"]
    if v is None:
        return "not measured"
    text = f"{v:,.0f}" if abs(v) >= 1000 else f"{v:.3g}"
    return f"{text}×" if u == "×" else f"{text} {u}"


@generator("speed", "committed")
def gen_speed(ctx: Context) -> dict[str, str]:
    """README's speed targets, the ``targets`` of the committed ``benchmarks/run.py --json`` record
    (``SPEED``), with its date, load and the import floors its start-up group timed."""
    rec = json.loads(SPEED.read_text())
    mach = rec["machine"]
    lines = ["| target | measured | |", "|---|---|---|"]
    for t in rec["targets"]:
        note = f" ({t['note']})" if t["note"] else ""
        lines.append(f"| {t['target']} | {_measured(t)}{note} | {t['verdict']} |")
    rows = {r["case"]: r for r in rec["rows"]}

    def limit(name: str) -> float:
        (t,) = [t for t in rec["targets"] if t["target"] == name]
        return t["limit"]
    floor = rows["wall: import numpy, mujoco, matplotlib.pyplot"]["time"]["median_s"]
    return {"table": "\n".join(lines), "date": mach["date_utc"], "cores": str(mach["cpus"]),
            "load": _load_range(mach["load_average"][0], mach["load_average_end"][0]),
            "groups": _only_groups(rec["argv"]),
            "wall": fx(rec["wall_time_s"], 0), "file": f"`{SPEED.relative_to(ROOT)}`",
            "numpy": fx(rows["wall: python -c 'import numpy'"]["time"]["median_s"], 2), "floor": fx(floor, 2),
            "misses": str(sum(t["verdict"] == "MISS" for t in rec["targets"])),
            "targets": str(len(rec["targets"])), "repeats": str(rec["repeats"]),
            "syn_limit": f"{limit('natsynth synthesize fourbar_path.toml ≤ 0.25 s wall (bytecode cached)'):g}",
            "run_limit": f"{limit('natsynth run five_link_motion.toml ≤ 1.3 s wall (bytecode cached)'):g}"}


def _kernel_line(c: dict) -> tuple[str, str]:
    """One case of benchmarks/kernel.json as issue 28's line: both regimes' ratios and times."""
    r, best, wbest = c["rows"], c["best_scipy"], c.get("best_scipy_warm")
    if not best:
        return "no scipy method converged", "MISS"
    nat, ref = r["natsynth compiled"], r[best]
    text = (f"cold ×{fx(c['ratio_vs_best_scipy'], 2)} ({fx(nat['median_s'] * 1e3, 3)} vs "
            f"{best.removeprefix('scipy ').split(' ')[0]} {fx(ref['median_s'] * 1e3, 3)} ms)")
    if wbest:
        text += (f", warm ×{fx(c['ratio_vs_best_scipy_warm'], 2)} ({fx(nat['warm_median_s'] * 1e3, 3)} vs "
                 f"{fx(r[wbest]['warm_median_s'] * 1e3, 3)} ms)")
    return text + f"; load {_load_range(c['load_before'][0], c['load_after'][0])}", c["acceptance"]


def _verdict(ok: bool) -> str:
    return "PASS" if ok else "MISS"


def _auto_row(warm: dict) -> str:
    """The same command under ``NATSYNTH_KERNEL=auto`` when the record has it (numba loaded)."""
    auto = warm.get("by_variant", {}).get("worker_kernel_auto")
    return f" as typed; under auto {fx(auto['wall_s'], 2)} s, numba loaded" if auto else ""


@generator("speed28", "committed")
def gen_speed28(ctx: Context) -> dict[str, str]:
    """README's table of issue 28's acceptance (the optional compiled kernel), line by line, from
    the committed records: benchmarks/kernel.json, the ``SPEED`` record's sweep and scaling targets,
    benchmarks/explore_kernel.json (the speed-up at explore's own default batches) and
    benchmarks/main_job.json."""
    bench = ROOT / "benchmarks"
    kern = json.loads((bench / "kernel.json").read_text())
    speed = json.loads(SPEED.read_text())
    expl = json.loads((bench / "explore_kernel.json").read_text())
    job = json.loads((bench / "main_job.json").read_text())
    targets, mach = {t["target"]: t for t in speed["targets"]}, speed["machine"]
    lines = ["| acceptance line | measured | record | |", "|---|---|---|---|"]
    for c in kern["cases"]:
        text, verdict = _kernel_line(c)
        line = f"{c['case']} ≥ {c['target_factor']:g}× scipy's best converged method (analytic J), cold and warm"
        if c["spec"] == "five_link.toml":
            line += ", and ≤ 1.5 ms"
        lines.append(f"| {line} | {text} | `kernel.json` | {verdict} |")
    sweep = targets["compiled sweep of the five-link ≥ 200,000 points/s (1001 values)"]
    lines.append(f"| five-link sweep ≥ 200,000 points/s (1001 values) | {_measured(sweep)} "
                 f"(load {_load_range(mach['load_average'][0], mach['load_average_end'][0])}) "
                 f"| `{SPEED.name}` | {sweep['verdict']} |")
    # both explore lines are judged by the interleaved rounds at explore's own split (medians); the
    # batch sweep's one run per size is shown beside it
    best1 = max(v["starts_per_s"] for v in expl["dask_one"]["by_batch"].values())
    d = expl["defaults"]
    lines.append(f"| explore, Example 1: ≥ 150 starts/s on one worker | {fx(d['one_starts_per_s'], 1)} starts/s "
                 f"(median of the rounds at explore's own batch {d['batch_one']}; best single run of the batch "
                 f"sweep {fx(best1, 1)}) | `explore_kernel.json` | {_verdict(d['one_starts_per_s'] >= 150)} |")
    lines.append(f"| explore: 2 workers ≥ 1.7× one (idle machine) | ×{fx(d['speedup'], 2)} at explore's default "
                 f"batches ({d['batch_one']} and {d['batch_two']}); load "
                 f"{_load_range(expl['load_before'][0], expl['load_after'][0])} | `explore_kernel.json` "
                 f"| {_verdict(d['speedup'] >= 1.7)} |")
    for name, line in (("scaling N=10000 build + compile + solve + rank ≤ 3 s (compiled)",
                        "N = 10,000 in ≤ 3 s end to end"),
                       ("scaling N=10000 whole-job peak memory ≤ 300 MiB (compiled)",
                        "N = 10,000 in ≤ 300 MiB (the whole job: traced and RSS, the larger)"),
                       ("scaling (build+compile+solve)/N flat within 1.5× (N=100..10000, compiled)",
                        "time per point flat within 1.5× (N = 100 … 10,000)")):
        t = targets[name]
        lines.append(f"| {line} | {_measured(t)} | `{SPEED.name}` | {t['verdict']} |")
    warm, first = job["warm"]["worker"], job["fresh"]["first_ever"]
    loads = [x for pair in job["warm"]["load_before_after_each_pair"] for x in pair[:1]]
    lines.append(f"| `natsynth run examples/five_link_motion.toml` ≤ 1.3 s median (caches warm, load < 1) "
                 f"| {fx(warm['wall_s'], 2)} s (median of {job['warm']['runs']}, `NATSYNTH_KERNEL` "
                 f"{warm.get('NATSYNTH_KERNEL', 'not recorded')}{_auto_row(job['warm'])}, load {_load_range(*loads)}) "
                 f"| `main_job.json` | {_verdict(warm['wall_s'] <= 1.3)} |")
    pip = job["fresh"]["fresh_font_cache_only"]
    lines.append(f"| first-ever run after install ≤ 3.5 s | {fx(first['wall_s'], 2)} s with no bytecode "
                 f"(an install that compiles none: uv, `pip --no-compile`), {fx(pip['wall_s'], 2)} s after pip's "
                 f"install (bytecode compiled by pip); a new font cache in both; load "
                 f"{fx(job['fresh']['load_before'][0], 1)} | `main_job.json` | {_verdict(first['wall_s'] <= 3.5)} |")
    return {"table": "\n".join(lines),
            "misses": str(sum(" MISS" in ln for ln in lines[2:])), "lines": str(len(lines) - 2)}


@generator("coldfloor", "committed")
def gen_coldfloor(ctx: Context) -> dict[str, str]:
    """The cold floor of the lean path (benchmarks/cold_floor.json): its table, and the range over
    the cases of the best scipy method's cold ratio over the least Python and over the compiled
    call alone."""
    from benchmarks import cold_floor

    rec = json.loads(cold_floor.JSON.read_text())

    def span(head: str) -> str:
        r = [c["ratio_vs_best_scipy"][head] for c in rec["cases"] if c["best_scipy"]]
        return f"×{fx(min(r), 2)}–{fx(max(r), 2)}"
    return {"table": cold_floor.table(rec), "least": span("least Python"), "alone": span("compiled call alone"),
            "synthesize": span("synthesize"), "reps": str(rec["cases"][0]["reps"])}


@generator("atlas", "committed")
def gen_atlas(ctx: Context) -> dict[str, str]:
    """The multi-start atlases of Example 1, ``benchmarks/homotopy_atlas*/summary.json``."""
    out = {}
    for key, folder in (("shared", "homotopy_atlas2000"), ("ind", "homotopy_atlas2000ind"),
                        ("ind20000", "homotopy_atlas20000ind")):
        s = json.loads((ROOT / "benchmarks" / folder / "summary.json").read_text())
        disc = {n: k for n, k, _ in s["discovery"]}
        if key == "ind20000":      # flat since the first checkpoint with the final count
            first = min(n for n, k, _ in s["discovery"] if k == s["distinct_solutions"])
            out["ind20000.flat"] = f"{round((s['starts'] - first) / 100) * 100:,}"
            out["ind20000.starts"] = f"{s['starts']:,}"
        else:                      # the docs table has the 2000-start runs only
            out |= {f"{key}.starts": f"{s['starts']:,}", f"{key}.distinct": str(s["distinct_solutions"]),
                    f"{key}.converged": str(s["accepted"]), f"{key}.exact": str(s["exact"]),
                    f"{key}.defect_free": str(s["defect_free"]),
                    f"{key}.curve": ", ".join(str(disc[n]) for n in (1, 16, 32, 256, 512, 1024, s["starts"]))}
            if key == "ind":       # still rising: what the last checkpoint added
                prev = sorted(disc)[-2]
                out |= {"ind.late": str(disc[s["starts"]] - disc[prev]), "ind.late_from": str(prev)}
    pair = [json.loads((ROOT / "benchmarks" / f / "summary.json").read_text())
            for f in ("homotopy_atlas2000", "homotopy_atlas2000ind")]
    assert len({(x["seed"], x["starts"]) for x in pair}) == 1, "the two 2,000-start atlases differ in seed or size"
    out["seed"] = str(pair[0]["seed"])
    # which of homotopy's 18 real designs each atlas found (design variables to 1e-6 relative)
    real = json.loads((ROOT / "benchmarks" / "homotopy_example1.json").read_text())["real"]
    names = list(real[0]["design"])
    for key, folder in (("shared", "homotopy_atlas2000"), ("ind", "homotopy_atlas2000ind"),
                        ("ind20000", "homotopy_atlas20000ind")):
        found = read_csv(ROOT / "benchmarks" / folder / "solutions.csv")
        hit = [any(all(abs(float(f[n]) - r["design"][n]) <= 1e-6 * max(1.0, abs(r["design"][n])) for n in names)
                   for f in found) for r in real]
        out[f"{key}.of_real"] = str(sum(hit))
        if key == "ind20000":
            links = sorted(max(abs(v) for n, v in r["design"].items() if n.startswith("L"))
                           for r, h in zip(real, hit) if not h)
            out |= {"ind20000.missed": str(len(links)),
                    "ind20000.missed_links": f"{fx(links[0], 0)}–{fx(links[-1], 0)}"}
    rows = read_csv(ROOT / "benchmarks" / "homotopy_atlas2000ind" / "solutions.csv")
    groups: dict[str, list[str]] = {}
    for r in rows:
        groups.setdefault(r["defects"].replace("+", " + "), []).append(f"#{r['id']}")
    paper = next(r for r in rows if r["baseline"] == "true")
    low = sum(float(r["min_transmission_deg"]) < 2.0 for r in rows)
    shared = read_csv(ROOT / "benchmarks" / "homotopy_atlas2000" / "solutions.csv")
    out |= {"ind.groups": "; ".join(f"{k}: {', '.join(v)}" for k, v in groups.items()),
            "ind.counts": ", ".join(f"{len(v)} {k}" for k, v in groups.items()),
            "ind.paper": f"#{paper['id']}, {paper['starts_found']} starts, "
                         f"μ_min {fx(float(paper['min_transmission_deg']), 1)}°",
            "ind.low_mu": str(low),
            "shared.paper_hits": next(r["starts_found"] for r in shared if r["baseline"] == "true")}
    return out


# --- running ------------------------------------------------------------------------------------------
def collect(names: list[str], ctx: Context, log=print) -> dict[str, str]:
    """Run the named generators; every key is prefixed by its generator's name."""
    values: dict[str, str] = {}
    for n in names:
        t = time.perf_counter()
        for k, v in GENERATORS[n].fn(ctx).items():
            values[f"{n}.{k}"] = v
        log(f"  {n:<14} {GENERATORS[n].tier:<9} {time.perf_counter() - t:6.1f} s")
    return values


def selection(only: list[str] | None, tier: str | None) -> list[str]:
    names = list(GENERATORS) if not only else only
    bad = [n for n in names if n not in GENERATORS]
    if bad:
        raise SystemExit(f"benchmarks.docs: unknown generator(s) {', '.join(bad)}; "
                         f"known: {', '.join(GENERATORS)}")
    return [n for n in names if tier is None or GENERATORS[n].tier == tier]



# --- committed: the table every example's verdict is tested against -------------------------------
VERDICTS = ROOT / "tests" / "expected_verdicts.toml"


def _verdict_fmt(value: float, tol: float) -> str:
    """``value`` to the digits its tolerance leaves meaningful, and the tolerance."""
    if tol == 0 or value == 0:
        return f"{value:g}" + (f" ± {tol:g}" if tol else "")
    return f"{value:.{max(0, -math.floor(math.log10(tol)))}f} ± {tol:g}"


@generator("verdicts", "committed")
def gen_verdicts(ctx: Context) -> dict[str, str]:
    """README's table of every example's verdict, from tests/expected_verdicts.toml (the table the
    slow tests compare each run with), so the README cannot claim a verdict no test checks. A
    known failure in the table (a test marked xfail) is footnoted with its reason."""
    import tomllib

    examples = tomllib.loads(VERDICTS.read_text(encoding="utf-8"))["example"]
    lines = ["<!-- generated by python -m benchmarks.docs from tests/expected_verdicts.toml: edit that file -->",
             "",
             "| example | command | verdict (exit) | headline numbers (tolerance: `tests/expected_verdicts.toml`) |",
             "|---|---|---|---|"]
    notes: list[str] = []
    for ex in examples:
        args = " ".join(ex.get("args", []))
        verdict = f"{ex['verdict']} ({ex['exit']})"
        for key, what in (("known_failure", ""), ("perturbed_known_failure", "under jitter: ")):
            if key in ex:
                notes.append(f"{ex['name']}, {what}{ex[key]}")
                verdict += f" [{len(notes)}]"
        nums = "; ".join(f"{n['name']} {_verdict_fmt(n['value'], n['tol'])}" for n in ex["number"])
        lines.append(f"| `{ex['file'].removeprefix('examples/')}` | `{ex['command']}{' ' + args if args else ''}` "
                     f"| {verdict} | {nums.replace('|', chr(92) + '|')} |")
    if notes:
        lines += ["", *(f"[{i}] Known failure (its test is xfail, not strict): {t}" for i, t in enumerate(notes, 1))]
    return {"examples": "\n".join(lines)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.docs", description=__doc__.split("\n")[0])
    ap.add_argument("--check", action="store_true", help="compare, write nothing; exit 1 on a stale number")
    ap.add_argument("--only", nargs="+", metavar="NAME", help=f"generators: {', '.join(GENERATORS)}")
    ap.add_argument("--tier", choices=TIERS)
    a = ap.parse_args(argv)
    names = selection(a.only, a.tier)
    texts = {p: p.read_text() for p in doc_files()}
    with tempfile.TemporaryDirectory(prefix="natsynth-docs-") as tmp:
        ctx = Context(Path(tmp))
        values = collect(names, ctx)
        problems = orphans({str(p): t for p, t in texts.items()}, values, names)
        for p, t in texts.items():
            rel = p.relative_to(ROOT)
            problems += stale(t, values, f"{rel}: ") if a.check else []
            if not a.check and rewrite(t, values) != t:
                p.write_text(rewrite(t, values))
                print(f"  wrote {rel}")
        for made, dest in ctx.images if not a.check else []:
            shutil.copyfile(made, dest)
            print(f"  wrote {dest.relative_to(ROOT)}")
    for line in problems:
        print(line)
    if a.check:
        print(f"benchmarks.docs --check: {len(problems)} problem(s)")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())

