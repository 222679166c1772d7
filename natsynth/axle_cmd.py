"""``natsynth axle AXLE.toml --travel LO HI --roll LO HI --rack LO HI --steps N --out DIR``.

An axle table (a double-wishbone corner + ``[axle]``: docs/hardpoints.md) → both corners, springs
and anti-roll bar in one natural-coordinate model (synth.suspension.axle) → heave, roll and rack
sweeps and the axle metrics (synth.suspension.axle_metrics). Writes, as one output set:
{heave,roll,steer}_{solver,mujoco}.csv, model_axle.xml (both wheels, bar arms and drop links in one
MJCF: natsynth.axle_mujoco), axle.json (the design-point figures and the agreement per column),
axle.png. Exit 0: every sweep reached and solver and MuJoCo agree within --tol on every column of
the three sweeps; 1: they differ or MuJoCo reported a problem (said so); 2: bad input (one line)
or a station that does not assemble.
"""

from __future__ import annotations

import json
from pathlib import Path

from natsynth.errors import CLIError


def _plot(heave: dict, roll: dict, steer: dict, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .plots import title_text

    fig, axs = plt.subplots(2, 3, figsize=(13, 7), constrained_layout=True)
    panels = [
        (axs[0, 0], heave, "travel_mm", [("left_camber_deg", "camber L"), ("left_toe_deg", "toe L")], "deg"),
        (axs[1, 0], heave, "travel_mm", [("left_spring_motion_ratio", "spring MR"),
                                         ("left_arb_link_motion_ratio", "drop link MR")], "motion ratio"),
        (axs[0, 1], roll, "roll_deg", [("left_camber_deg", "camber L"), ("right_camber_deg", "camber R"),
                                       ("left_steer_deg", "steer L"), ("right_steer_deg", "steer R")], "deg"),
        (axs[1, 1], roll, "roll_deg", [("roll_centre_z_mm", "roll centre z")], "mm"),
        (axs[0, 2], steer, "rack_mm", [("left_steer_deg", "steer L"), ("right_steer_deg", "steer R")], "deg"),
        (axs[1, 2], steer, "rack_mm", [("left_camber_deg", "camber L"), ("right_camber_deg", "camber R")], "deg")]
    for a, cols, x, ys, unit in panels:
        for k, lab in ys:
            if k in cols:
                a.plot(cols[x], cols[k], label=lab)
        a.set_xlabel(x.replace("_mm", " (mm)").replace("_deg", " (deg)").replace("_", " "))
        a.set_ylabel(unit)
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle(title_text(title))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _mujoco(folder: Path, ax, sol: dict, prov: dict, name: str, tol: float) -> tuple[dict, bool]:
    """The two-wheel MJCF, MuJoCo's three sweeps (CSVs) and the agreement: (report, agree)."""
    import numpy as np

    from natsynth.synth.suspension.metrics import DELTA

    from . import axle_mujoco as am
    from .analyze import IC_NOTE, _write_csv

    t, phi, rk = sol["heave"]["travel_mm"] / 1e3, sol["roll"]["roll_deg"], sol["steer"]["rack_mm"] / 1e3
    reach = max(float(np.abs(t).max()), float(np.abs(sol["roll"]["left_travel_mm"]).max() / 1e3)) + 0.01
    from natsynth.mjcf_export import ExportError

    try:
        text = am.axle_mjcf(ax, reach, prov)
    except ExportError as e:
        return {"mujoco": f"NOT RUN: the exporter refuses this axle ({e.reason})", "agree": False}, False
    xml = folder / "model_axle.xml"
    xml.write_text(text)
    mj, problems = {}, []
    for stem, (cols, msg) in (("heave", am.heave(str(xml), ax, t, DELTA)),
                              ("roll", am.roll(str(xml), ax, phi, DELTA, 0.01)),
                              ("steer", am.steer(str(xml), ax, rk))):
        mj[stem] = cols
        if msg:
            problems.append(f"{stem}: {msg}")
        _write_csv(folder / f"{stem}_mujoco.csv", cols, prov, f"natsynth axle of {name}: {stem} mujoco")
    # heave and roll difference wheel travel over ± DELTA (their velocity columns go by that span)
    diff = {stem: am.agreement(sol[stem], mj[stem], DELTA if stem != "steer" else None) for stem in mj}
    missing = {stem: [c for c in sol[stem] if c not in mj[stem]] for stem in mj}
    bad = [f"{stem}.{c} {d:.3g}" for stem, dd in diff.items() for c, d in dd.items() if not d <= tol]
    agree = not bad and not problems and not any(missing.values())
    rep = {"mujoco": "ran", "agreement_compared": diff, "agreement_note": IC_NOTE + "; the roll centre "
           "(roll_centre_y_mm, roll_centre_z_mm) likewise, d its distance from the centreline at the ground",
           "agreement_tol": tol, "not_compared": missing,
           "mujoco_problems": problems, "agree": agree, "disagreeing": bad}
    return rep, agree


def axle(path: str, travel_mm: tuple[float, float], roll_deg: tuple[float, float], rack_mm: tuple[float, float],
         steps: int, out: str, jitter=None, tol: float = 1e-6) -> int:
    """``jitter`` (natsynth.jitter.Jitter, development hook): both corners' hardpoints jittered."""
    import dataclasses

    import numpy as np

    from natsynth.synth.core.errors import SpecError
    from natsynth.synth.suspension.axle import load_axle
    from natsynth.synth.suspension.axle_metrics import heave_curves, roll_curves, roll_stiffness, steer_curves
    from natsynth.synth.suspension.metrics import TravelNotReached

    from .analyze import _write_csv, check_ranges
    from .outputset import OutputSet, check_out
    from .provenance import provenance

    check_ranges(travel_mm, steps, tol, rack_mm, roll_deg)
    if not roll_deg[0] < 0 < roll_deg[1] or not rack_mm[0] < 0 < rack_mm[1]:
        raise CLIError(f"--roll / --rack: each range must contain the design (LO < 0 < HI), got "
                       f"{roll_deg[0]} {roll_deg[1]} / {rack_mm[0]} {rack_mm[1]}")
    check_out(out, inputs=[path])
    try:
        ax = load_axle(path)
    except SpecError as e:
        raise CLIError(str(e)) from None
    if jitter is not None:
        from .jitter import jitter_hardpoints

        ax = dataclasses.replace(ax, left=jitter_hardpoints(ax.left, jitter), right=jitter_hardpoints(ax.right, jitter))
    name = ax.left.name
    try:
        heave = heave_curves(ax, np.linspace(*travel_mm, steps) * 1e-3)
        roll = roll_curves(ax, np.linspace(*roll_deg, steps))
        steer = steer_curves(ax, np.linspace(*rack_mm, steps) * 1e-3)
    except TravelNotReached as e:
        raise CLIError(f"{path}: {e}") from None
    k = roll_stiffness(ax)
    i0 = int(np.argmin(np.abs(roll["roll_deg"])))
    summary = {**k,
               "roll_camber_deg_per_deg": float(roll["left_roll_camber_deg_per_deg"][i0]),
               "roll_steer_deg_per_deg": float(roll["left_roll_steer_deg_per_deg"][i0]),
               "roll_centre_z_mm": float(roll["roll_centre_z_mm"][i0]),
               "roll_centre_z_range_mm": [float(roll["roll_centre_z_mm"].min()), float(roll["roll_centre_z_mm"].max())],
               "roll_centre_y_range_mm": [float(roll["roll_centre_y_mm"].min()), float(roll["roll_centre_y_mm"].max())]}
    if "ackermann_pct" in steer:
        summary["ackermann_pct_at_rack_ends"] = [float(steer["ackermann_pct"][0]), float(steer["ackermann_pct"][-1])]
    if "steering_ratio" in steer:
        summary["steering_ratio_at_design"] = float(steer["steering_ratio"][int(np.argmin(np.abs(steer["rack_mm"])))])
    prov = provenance(None)
    with OutputSet(out, info={"axle": path, "command": "axle"}) as s:
        for stem, cols in (("heave", heave), ("roll", roll), ("steer", steer)):
            _write_csv(s.path / f"{stem}_solver.csv", cols, prov, f"natsynth axle of {name}: {stem} solver")
        rep, agree = _mujoco(s.path, ax, {"heave": heave, "roll": roll, "steer": steer}, prov, name, tol)
        (s.path / "axle.json").write_text(json.dumps({"axle": path, "provenance": prov, **summary, **rep},
                                                     indent=2) + "\n")
        _plot(heave, roll, steer, s.path / "axle.png", f"{name} axle")
    print(f"axle {name}: wheel rate {k['wheel_rate_n_per_mm']:.4g} N/mm (MR {k['spring_motion_ratio']:.4g}), "
          f"in roll {k['wheel_rate_roll_n_per_mm']:.4g} N/mm; roll stiffness {k['roll_stiffness_nm_per_deg']:.4g} "
          f"Nm/deg; roll camber {summary['roll_camber_deg_per_deg']:.4g}, roll steer "
          f"{summary['roll_steer_deg_per_deg']:.4g} deg/deg; roll centre z {summary['roll_centre_z_mm']:.4g} mm")
    if rep["mujoco"] != "ran":
        print(f"MuJoCo: {rep['mujoco']}")
        print(f"wrote {Path(out)}/ (heave_solver.csv, roll_solver.csv, steer_solver.csv, axle.json, axle.png)")
        return 1
    n = sum(len(d) for d in rep["agreement_compared"].values())
    worst = max(d for dd in rep["agreement_compared"].values() for d in dd.values())
    print(f"solver vs MuJoCo on {n} columns of the heave, roll and steer sweeps x {steps} stations: "
          + (f"AGREE within {tol:g} (largest difference {worst:.3g})" if agree else
             "DIFFER: " + ", ".join(rep["disagreeing"][:8]) + (f"; MuJoCo: {rep['mujoco_problems']}"
                                                              if rep["mujoco_problems"] else "")))
    print(f"wrote {Path(out)}/ ({{heave,roll,steer}}_{{solver,mujoco}}.csv, model_axle.xml, axle.json, axle.png)")
    return 0 if agree else 1


def cmd_axle(args) -> int:
    from .jitter import parse

    return axle(args.axle, tuple(args.travel), tuple(args.roll), tuple(args.rack), args.steps, args.out,
                jitter=parse(args.jitter), tol=args.tol)


def register(sub) -> None:
    a = sub.add_parser("axle", help="an axle (two corners, springs, anti-roll bar): heave, roll and steer sweeps")
    a.add_argument("axle", help="axle table (.toml: a double-wishbone corner + [axle]; docs/hardpoints.md)")
    a.add_argument("--travel", nargs=2, type=float, default=[-50.0, 50.0], metavar=("LO", "HI"),
                   help="heave: both wheels' travel, mm (default -50 50)")
    a.add_argument("--roll", nargs=2, type=float, default=[-3.0, 3.0], metavar=("LO", "HI"),
                   help="body roll, deg (default -3 3)")
    a.add_argument("--rack", nargs=2, type=float, default=[-30.0, 30.0], metavar=("LO", "HI"),
                   help="rack travel along y, mm (default -30 30)")
    a.add_argument("--steps", type=int, default=21, help="stations per sweep (2 .. 10,001; default 21)")
    a.add_argument("--out", required=True, help="output folder (one complete set)")
    a.add_argument("--tol", type=float, default=1e-6, help="agreement tolerance, deg and mm (default 1e-6)")
    from .jitter import add_jitter_option

    add_jitter_option(a)
    a.set_defaults(func=cmd_axle)
