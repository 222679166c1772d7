"""A run's curves (one table per side, written as CSV) and figures: the coupler path over the whole
circuit with the paper's Fig. 9 evolution, output vs input angles."""

from __future__ import annotations

import math

import numpy as np

from natsynth.synth.analysis.kinematics import Analysis

from . import measure
from .context import RunContext
from .sweeps import size_of


def collect_curves(ctx: RunContext) -> None:
    """Every point's path and every output angle, solver and MuJoCo, into ``ctx.curves``."""
    mj, crank = ctx.mj, ctx.drive.rotary
    cm, cs = ctx.curves["mujoco"], ctx.curves["solver"]
    cm["drive"] = np.degrees(mj["drive"]) if crank else mj["drive"]
    cs["drive"] = np.degrees(ctx.s_vals) if crank else ctx.s_vals
    for p in ctx.points:
        cm[p] = mj["sites"][p]
        if ctx.s_coords:
            cs[p] = measure.xyz(ctx.s_coords, p)
    for o in ctx.model.meta.get("output", []):
        if o["kind"] != "angle":
            continue
        frm, to = o["segment"]
        cm[o["name"]] = measure.output_angle_deg(o, mj["sites"][frm], mj["sites"][to])
        if ctx.aligned:
            cs[o["name"]] = measure.output_angle_deg(o, measure.xyz(ctx.s_coords, frm), measure.xyz(ctx.s_coords, to))


def write_curves(ctx: RunContext) -> None:
    """``curves_solver.csv`` and ``curves_mujoco.csv`` through natsynth's one CSV writer (header row
    first; the run's provenance in the sidecar ``curves_<side>.csv.json``):
    one column per quantity with its unit in the name (``drive_deg``, a point's path as
    ``name.x_mm``, an output angle ``name_deg``): lengths in mm for a spec that states a unit (SI
    inside, mm where people read them), in model units ``_u`` for a unitless one; names are the
    MJCF's escaped site names, so a comma or quote in a spec name cannot break the CSV."""
    from natsynth.mjcf_export import site_name
    from natsynth.synth.spec.units import length_label
    from natsynth.validate.curves import write_curves as write

    crank = ctx.drive.rotary
    factor, length = length_label(ctx.model)
    angles = {o["name"] for o in ctx.model.meta.get("output", []) if o["kind"] == "angle"}
    for side, c in ctx.curves.items():
        cols: dict[str, np.ndarray] = {}
        for k, v in c.items():
            v = np.asarray(v)
            if k == "drive":
                cols[f"drive_{'deg' if crank else length}"] = v if crank else v * factor
            elif v.ndim == 1:
                cols[f"{site_name(k)}_{'deg' if k in angles else length}"] = v if k in angles else v * factor
            else:
                for j, ax in enumerate("xyz"[: v.shape[1]]):
                    cols[f"{site_name(k)}.{ax}_{length}"] = v[:, j] * factor
        if len(cols) > 1:
            n = min(len(v) for v in cols.values())
            write(ctx.outdir / f"curves_{side}.csv", {k: v[:n] for k, v in cols.items()},
                  provenance=ctx.provenance, about=f"natsynth run of {site_name(ctx.model.name)[:100]}, {side} sweep")


def draw(ctx: RunContext) -> None:
    """The run's figures (crank drives; a wheel's are in natsynth.wheel_outputs)."""
    from natsynth.mjcf_export import site_name

    from . import plots
    from .plots_worker import draw as plot

    model, result, drive, curves = ctx.model, ctx.result, ctx.drive, ctx.curves
    if not drive.rotary:
        return
    prescribed = [n for n, e in model.entities.items() if e.kind == "prescribed" and not e.vector]
    # fixed points at the solved design: a pivot whose coordinates are design variables too
    first = result.coordinates[model.precision_points[0]]
    fixed = {n: np.pad(np.asarray(first[n], float), (0, 3 - model.dim))
             for n, e in model.entities.items() if e.kind == "fixed" and not e.vector and n in first}
    if prescribed:
        p = prescribed[0]
        targets = np.array([result.coordinates[pp][p] for pp in model.precision_points])
        s_path = measure.xyz(ctx.solver_circuit, p) if ctx.solver_circuit else curves["solver"].get(p, np.zeros((0, 3)))
        m_path = ctx.trace.sites[site_name(p)] if ctx.trace is not None else curves["mujoco"][p]
        # drawn in the spec's own length unit (SI inside)
        from natsynth.synth.spec.units import length_to_spec, spec_unit

        k = length_to_spec(model)
        plot(ctx.figures, "coupler_path.png", plots.coupler_path, ctx.outdir / "coupler_path.png",
             f"{model.name}: coupler point {p} over the whole circuit",
             np.asarray(s_path) * k, np.asarray(m_path) * k, targets * k,
             {n: v * k for n, v in fixed.items()},
             [(lbl, np.asarray(c) * k) for lbl, c in _evolution(model, result, drive, p, ctx.problem)],
             unit=spec_unit(model) or "", **_branch_marks(ctx))
    angles = [o for o in model.meta.get("output", []) if o["kind"] == "angle"]
    if angles:
        x = curves["mujoco"]["drive"]
        cs = {o["name"]: (curves["solver"].get(o["name"], np.full_like(x, np.nan)), curves["mujoco"][o["name"]])
              for o in angles}
        marks = []
        for pp in model.precision_points:
            c = result.coordinates[pp]
            xin = math.degrees(drive.value(c))
            for o in angles:
                frm, to = o["segment"]
                ends = [np.pad(np.asarray(c[n], float), (0, 3 - len(c[n])))[None, :] for n in (frm, to)]
                xin = x.min() + (xin - x.min()) % 360  # into the swept interval
                marks.append((xin, float(measure.output_angle_deg(o, *ends)[0]), f"P{pp} {o['name']}"))
        about = {f"of joint {o['joint']} about its axis" if "axis" in o else "from +x" for o in angles}
        ylabel = f"output angle {about.pop()} [deg]" if len(about) == 1 else "output angle [deg]"
        plot(ctx.figures, "output_angles.png", plots.function_curves, ctx.outdir / "output_angles.png",
             f"{model.name}: output vs input", x, cs, marks, ylabel=ylabel)
    if ctx.angle_targets:  # a function generator: how far each pair's output is from the one asked
        from .plots_function import structural_error

        pp, x_in, want, got, tol = zip(*ctx.angle_targets)
        tols = [t for t in tol if t is not None]
        plot(ctx.figures, "structural_error.png", structural_error, ctx.outdir / "structural_error.png",
             plots.title_text(f"{model.name}: structural error per precision point (MuJoCo)"),
             np.array(x_in), np.array(want), np.array(got), labels=[f"P{p}" for p in pp],
             tolerance_deg=min(tols) if tols else None)


def animate(ctx: RunContext) -> None:
    """``motion.gif``: the MuJoCo sweep frame by frame (natsynth.animation), precision points
    marked; drawn in this process (Pillow only) while a worker draws the matplotlib figures."""
    from .animation import write_gif

    mj, model = ctx.curves["mujoco"], ctx.model
    paths = {p: np.asarray(mj[p], float) for p in ctx.points if p in mj and np.asarray(mj[p]).ndim == 2}
    if not paths or "drive" not in mj:
        return
    bodies = [[n for n in b.get("points", []) if n in paths] for b in model.meta.get("body", [])]
    prescribed = [n for n, e in model.entities.items() if e.kind == "prescribed" and not e.vector]
    targets = [np.pad(np.asarray(ctx.result.coordinates[pp][n], float), (0, 3 - model.dim))
               for n in prescribed for pp in model.precision_points]
    unit = "deg" if ctx.drive.rotary else (ctx.unit or "model units")
    caps = [f"{model.name[:60]}: MuJoCo sweep, drive {v:.4g} {unit}" for v in np.asarray(mj["drive"], float)]
    write_gif(ctx.outdir / "motion.gif", paths, [b for b in bodies if len(b) >= 2], targets, caps)


def _branch_marks(ctx: RunContext) -> dict:
    """The solver circuit's branch labels, its limit positions and each precision point's label
    with its branch: what the coupler-path figure needs to show a branch or circuit defect."""
    sb = ctx.branches or {}
    if not ctx.solver_circuit or ctx.solver_branch is None:
        return {}
    limits = [(int(lm["sample"]), float(lm["drive_deg"])) for lm in sb.get("limit_positions", [])
              if "sample" in lm and "drive_deg" in lm]
    where = {p["precision_point"]: p for p in sb.get("precision_points", [])}
    labels = []
    for pp in ctx.model.precision_points:
        p = where.get(pp, {})
        labels.append(f"P{pp} (branch {p['branch']})" if p.get("reached") else f"P{pp} (not on this circuit)")
    return {"branch": np.asarray(ctx.solver_branch), "limits": limits, "target_labels": labels}


def _evolution(model, result, drive, point, problem) -> list[tuple[str, np.ndarray]]:
    """Coupler path of the mechanism at a few iterations (paper Fig. 9); ``problem``: ``model``
    compiled (the layout of the iterates)."""
    from natsynth.synth.analysis.branches import trace_circuit

    hist = result.history
    if not hist or len(hist[0]) != problem.nx:
        return []  # another strategy's iterates (another layout): no Fig. 9 to draw
    # beyond the history budget only the first and last iterates are kept in full (history_kept)
    full = getattr(result, "history_kept", "full") == "full"
    picks = sorted({0, len(hist) // 4, len(hist) // 2, len(hist) - 1} if full else {0, len(hist) - 1})
    out = []
    for i in picks:
        x = hist[i]
        design = problem.design_values(x)
        pose = problem.coordinates(x)[model.precision_points[0]]
        # an iterate's design variables need not agree exactly (the paper's start is rounded to
        # two decimals): draw its least-squares assembly, and say so in the label
        an = Analysis(model, design, pose, drive, tol=1e-3)
        th = drive.value(pose)
        q, ok = an.solve(th, an.q0, max_iter=100)
        if not ok:
            out.append((f"iteration {i} (does not assemble)", np.zeros((0, 3))))
            continue
        exact = an.residual_norm(q) <= 1e-12 * an.scale**2
        circ = trace_circuit(an, q, th, size_of(pose), max_steps=3000)
        coords = [an.problem.coordinates(qq)["0"] for qq in circ.q]
        out.append((f"iteration {i}" + ("" if exact else " (least-squares assembly)"), measure.xyz(coords, point)))
    return out
