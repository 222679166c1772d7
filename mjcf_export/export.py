"""Write a synthesised mechanism as MJCF text (see the package docstring for the conventions).

This module reads the mechanism (which rigid groups exist, how each constraint appears in MuJoCo,
the assembled pose); :mod:`mjcf_export.topology` lays out the tree and :mod:`mjcf_export.writer`
writes the XML. Inputs are checked first by :mod:`mjcf_export.inputs`.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np
from natsynth.synth.core.model import Model

from natsynth.base.files import atomic_write_text

from .errors import ExportError
from .inputs import check_body_extent, check_meta, check_options, check_pose_entities, full_design, point_coords
from .joints import joint_geometry
from .kinds import INTRINSIC, LINE, SLIDER, parallel, point_on_line, representation, rod
from .strut import add_struts, find_struts
from .text import one_line, quote
from .topology import MAX_DEPTH, plan
from .writer import FORMAT, INTEGRATORS, MIN_FROMTO, Writer

__all__ = ["ExportError", "FORMAT", "INTEGRATORS", "export_mjcf", "write_mjcf"]


def _bodies(model: Model) -> tuple[list[tuple[str, list[str]]], list[str]]:
    """The rigid groups: the ``[[body]]`` entries, plus a rod for every distance constraint whose
    two points no body holds together (a distance between two bodies is physically a rod; a spec
    without ``[[body]]`` is then a pin-jointed rod mechanism)."""
    notes: list[str] = []
    points = {n for n, e in model.entities.items() if not e.vector}
    fixed = {p for p in points if model.entities[p].kind == "fixed"}
    out = [(str(b["name"]), [p for p in b["points"] if p in points]) for b in model.meta.get("body", [])]
    names = {n for n, _ in out}
    holders: dict[str, set[int]] = {}  # point -> indices into out: "held together" without a scan of out
    for i, (_, pts) in enumerate(out):
        for p in pts:
            holders.setdefault(p, set()).add(i)
    for c in model.constraints:
        pair = rod(c)
        if pair is None or c.at is not None:
            continue
        if any(not isinstance(p, str) or "@" in p or p not in points for p in pair) or set(pair) <= fixed:
            continue
        if holders.get(pair[0], set()) & holders.get(pair[1], set()):
            continue
        name = c.label if c.label not in names else f"{c.label}:{pair[0]}-{pair[1]}"
        for p in pair:
            holders.setdefault(p, set()).add(len(out))
        out.append((name, list(pair)))
        names.add(name)
        notes.append(f"rod {quote(name)} from distance constraint {quote(c.label)} (no [[body]] holds "
                     f"{pair[0]} and {pair[1]})")
    covered = set(holders)
    missing = [p for p in model.entities if p in points and p not in fixed and p not in covered]
    if missing:
        more = f" (and {len(missing) - 1} more)" if len(missing) > 1 else ""
        raise ExportError(f"moving point {quote(missing[0])}{more} belongs to no [[body]] and no distance "
                          "constraint: declare the rigid bodies that carry them")
    return out, notes


def _entity_refs(value: Any, model: Model) -> set[str]:
    """Entity names a constraint field mentions (``name@pp`` counts as ``name``)."""
    if isinstance(value, str):
        name = value.partition("@")[0]
        return {name} if name in model.entities else set()
    if isinstance(value, (list, tuple)):
        return set().union(*(_entity_refs(v, model) for v in value)) if value else set()
    if isinstance(value, dict):
        return set().union(*(_entity_refs(v, model) for v in value.values())) if value else set()
    return set()


def _fixed_direction(model: Model, ref, design: dict[str, float]) -> np.ndarray | None:
    """The world direction (3,) of a fixed unit vector name or a segment of two fixed points."""
    def value(name: str) -> np.ndarray | None:
        e = model.entities.get(name)
        if e is None or e.kind != "fixed":
            return None
        v = np.array([design.get(x, math.nan) if isinstance(x, str) else x for x in e.value], float)
        return np.concatenate([v, np.zeros(3 - model.dim)]) if np.all(np.isfinite(v)) else None

    if isinstance(ref, str):
        e = model.entities.get(ref)
        u = value(ref) if e is not None and e.vector else None
    elif isinstance(ref, list) and len(ref) == 2 and all(isinstance(r, str) for r in ref):
        a, b = value(ref[0]), value(ref[1])
        u = None if a is None or b is None else b - a
    else:
        u = None
    n = float(np.linalg.norm(u)) if u is not None else 0.0
    return u / n if n > 0 else None


def _representation(model: Model, bodies: list[tuple[str, list[str]]], design: dict[str, float] | None = None
                    ) -> tuple[dict[str, set[int]], list[str], dict[str, np.ndarray]]:
    """How each geometric constraint of the analysis model appears in MuJoCo.

    A constraint among entities of one rigid group (a body's points and ``vectors``) or among
    fixed entities only holds by rigidity; ``unit`` is intrinsic; a ``coordinate`` constraint on a
    moving point becomes a slider. Anything else (e.g. a distance between points of two different
    bodies that no ``[[body]]`` joins) would be silently lost: returned as unrepresented labels.
    """
    from natsynth.synth.core.constraints import KINDS, describes_configuration

    groups = [set(pts) for _, pts in bodies]
    for i, b in enumerate(model.meta.get("body", [])):
        if i < len(groups):
            groups[i] |= set(b.get("vectors", []))
    member: dict[str, list[int]] = {}  # entity -> groups holding it (no scan of every group per constraint)
    for i, g in enumerate(groups):
        for n in g:
            member.setdefault(n, []).append(i)
    fixed = {n for n, e in model.entities.items() if e.kind == "fixed"}
    sliders: dict[str, set[int]] = {}
    lines: dict[str, np.ndarray] = {}  # moving point -> direction of the fixed line it slides on
    lost: list[str] = []
    # the rows a declared pair implies are held by that pair's MuJoCo joints (mjcf_export.joints)
    by_pair = {label for j in model.meta.get("joint", []) for label in j.get("constraints", [])}
    for c in model.constraints:
        if c.kind not in KINDS:
            raise ExportError(f"constraint {quote(c.label)}: unknown kind {quote(c.kind)}")
        if c.label in by_pair:
            continue
        if not describes_configuration(KINDS[c.kind], c.fields, c.at):
            continue  # not a fact about the geometry of one configuration
        refs = set().union(*(_entity_refs(v, model) for v in c.fields.values()))
        rep = representation(KINDS[c.kind], c.fields)  # read off what the kind declares (.kinds)
        if rep == SLIDER:  # a coordinate is relative to ground, whatever body holds it
            moving = refs - fixed
            if moving:
                p = next(iter(moving))
                if model.entities[p].vector or c.fields.get("axis") not in ("x", "y", "z")[:model.dim]:
                    lost.append(c.label)  # a vector's component has no slider: MuJoCo would not hold it
                else:
                    sliders.setdefault(p, set()).add("xyz".index(c.fields["axis"]))
            continue
        if rep == LINE:
            # a moving point on a line fixed in the world (fixed origin, fixed direction): a
            # one-point slider body on the world with one slide along the line
            p, o, direction = point_on_line(c)
            u = _fixed_direction(model, direction, design or {})
            if isinstance(p, str) and p not in fixed and o in fixed and u is not None \
                    and p not in sliders and p not in lines:
                lines[p] = u
                continue
        if rep == INTRINSIC or refs <= fixed:
            continue
        anchor = next(iter(refs))
        if any(refs <= groups[i] for i in member.get(anchor, ())):
            continue
        lost.append(c.label)
    return sliders, lost, lines


def _on_line(model: Model, label: str, fixed: set[str]) -> str | None:
    """The moving point of a point-on-line constraint (a ``cross2d`` / ``collinear`` whose other
    points are fixed: the slider of a slider-crank written in natural coordinates), else None."""
    c = next(c for c in model.constraints if c.label == label)
    if parallel(c) is None:
        return None
    moving = set().union(*(_entity_refs(v, model) for v in c.fields.values())) - fixed
    return next(iter(moving)) if len(moving) == 1 else None


def _strings(v: Any):
    if isinstance(v, str):
        yield v
    elif isinstance(v, (list, tuple)):
        for x in v:
            yield from _strings(x)
    elif isinstance(v, dict):
        for x in v.values():
            yield from _strings(x)


ASSEMBLY_RESIDUAL = 1e-6  # accepted |Φ| / scale² of a least-squares assembly (inconsistent design)


def _assemble(model: Model, design: dict[str, float], pose: dict[str, list[float]],
              drive: dict[str, Any]) -> tuple[dict[str, list[float]], float]:
    """Newton-polish the pose on the frozen design's geometric constraints at its own drive value.

    Why: a synthesis result satisfies its constraints only to the solver tolerance (or, for an
    over-determined problem, not at all); MuJoCo would hold whatever geometry the file states.
    Solving the analysis model makes every body, rod and loop in the file the design's own.
    A design whose redundant equations disagree slightly (e.g. a synthesised triple-product value
    a little off 1) has no exact assembly: its least-squares one is accepted when the residual is
    below ``ASSEMBLY_RESIDUAL`` × scale². Returns the coordinates and the largest residual left
    (synth's residual units: length² for distances, ...).
    """
    from natsynth.synth.analysis.kinematics import Analysis, Drive
    from natsynth.synth.core.constraints import KINDS, describes_configuration
    from natsynth.synth.core.errors import SpecError

    if drive["kind"] == "crank" and model.dim != 2:
        raise ExportError("synth's kinematic analysis has no spatial crank, so the pose cannot be "
                          "polished", api="pass assemble=False with an exactly assembled pose")
    check_pose_entities(model, pose)
    geometric = model.copy()
    geometric.constraints = [c for c in geometric.constraints
                             if describes_configuration(KINDS[c.kind], c.fields, c.at)]
    from natsynth.synth.analysis.drives import fixed_values

    drv = Drive.from_meta(drive)
    full = {**fixed_values(model, design), **{n: list(v) for n, v in pose.items()}}
    try:
        an = Analysis(geometric, design, full, drv)
        q, _ = an.solve(drv.value(full), an.q0, tol=1e-14, max_iter=50)
        residual = an.residual_norm(q)
    except SpecError as e:  # the analysis model rebuilt from this model and pose is refused
        raise ExportError(f"the pose cannot be assembled: {one_line(str(e))}") from e
    except np.linalg.LinAlgError as e:
        raise ExportError(f"the pose cannot be assembled: the assembly equations are singular ({e})") from e
    if not np.all(np.isfinite(q)) or not residual <= ASSEMBLY_RESIDUAL * an.scale ** 2:
        raise ExportError(f"the pose does not assemble at the given design (Newton stops at residual "
                          f"{residual:.3g}): it is not a configuration of this design",
                          api="pass a configuration of this design, or assemble=False to write the pose as it is")
    return an.coordinates(q), residual


def export_mjcf(model: Model, design: dict[str, float], pose: dict[str, list[float]], *,
                drive_range: tuple[float, float] | None = None, assemble: bool = True,
                max_correction: float = 1e-2, integrator: str = "discrete", rods: str = "auto",
                strict: bool = True, provenance: dict[str, str | None] | None = None) -> str:
    """MJCF text of ``model`` at design ``design``, written in the configuration ``pose``.

    Parameters
    ----------
    model
        The mechanism; ``model.meta`` gives ``body``, ``drive``, ``output`` and ``wheel``.
    design
        Design-variable values (length unit, rad, ...): every free variable, each a finite
        number; a held (``fixed``) variable left out takes the model's value.
    pose
        ``{entity name: coordinates}`` of one assembled configuration (length unit), e.g.
        ``SynthesisResult.coordinates["1"]`` or ``Analysis.coordinates(q)``.
    drive_range
        ``(low, high)`` absolute drive values written as ``natsynth:drive_range`` (rad for a
        crank, length unit for a coordinate drive). Default: the spec's ``range_deg`` / ``range``.
    assemble
        Newton-polish ``pose`` on the design's geometric constraints first (needs a drive); the
        largest point correction is written as ``natsynth:pose_correction`` (length unit).
    max_correction
        Largest accepted correction relative to the mechanism size (bounding-box diagonal): a
        bigger one means ``pose`` is far from any configuration of ``design`` (or Newton went to
        another branch), which is an :class:`ExportError`. The default 1 % admits the mm-sized
        corrections of a least-squares (not exact) synthesis such as the motion-valid five-link.
    integrator
        ``"discrete"`` (default, see the MuJoCo notes) or ``"implicitfast"`` (the fallback).
    rods
        ``"auto"``: spatial two-point bodies between carried points become tendons; ``"body"``:
        always bodies with a ball joint.
    strict
        A geometric constraint that MuJoCo would not enforce (its entities are on no single body,
        and it is not a ``coordinate`` slider) is an :class:`ExportError`; with False it is
        listed in ``natsynth:unrepresented`` instead.
    provenance
        What made the file (the app's ``natsynth.provenance.provenance()``: versions and the spec's
        SHA-256), written as the JSON text field ``natsynth:provenance``. The exporter takes it as
        an argument: a library does not import the app that calls it.

    Returns
    -------
    str
        The MJCF document (UTF-8 text), well-formed XML whatever the names contain (see
        :mod:`mjcf_export.writer`).

    Raises
    ------
    ExportError
        For every input that cannot be exported (one line naming the entity or field and why).
    """
    if not isinstance(model, Model):  # a path or None: say so, not AttributeError on .entities
        raise ExportError(f"model: expected a natsynth.synth.Model (natsynth.synth.load_spec reads a "
                          f"spec), got {type(model).__name__}")
    try:
        return _export(model, design, pose, drive_range, assemble, max_correction, integrator, rods, strict,
                       provenance)
    except ExportError:
        raise
    except (ValueError, KeyError, IndexError, TypeError, ArithmeticError, AssertionError, RecursionError) as e:
        # the checks in inputs.py should leave nothing for this: still one line, never a traceback
        # (the cause stays chained for --debug)
        raise ExportError(f"cannot export mechanism {quote(model.name)}: unexpected "
                          f"{type(e).__name__}: {one_line(str(e))}") from e


def _export(model: Model, design: dict[str, float], pose: dict[str, list[float]],
            drive_range: tuple[float, float] | None, assemble: bool, max_correction: float, integrator: str,
            rods: str, strict: bool, provenance: dict[str, str | None] | None = None) -> str:
    if integrator not in INTEGRATORS:
        raise ExportError(f"integrator must be one of {', '.join(INTEGRATORS)}, got {quote(integrator)}")
    if rods not in ("auto", "body"):
        raise ExportError(f"rods must be 'auto' or 'body', got {quote(rods)}")
    drive_range = check_options(drive_range, max_correction)
    check_meta(model)
    meta = model.meta
    drive = meta.get("drive")
    values = full_design(model, design)
    correction = residual = None
    polished: dict[str, list[float]] = {}
    given = point_coords(model, values, pose)  # checks the pose before anything uses it
    if assemble and drive is not None:
        polished, residual = _assemble(model, values, pose, drive)
        coords = point_coords(model, values, {**pose, **polished})
        worst = max(coords, key=lambda p: float(np.abs(coords[p] - given[p]).max()))
        correction = float(np.abs(coords[worst] - given[worst]).max())
        allc = np.array(list(given.values()))
        size = float(np.linalg.norm(allc.max(axis=0) - allc.min(axis=0))) or 1.0
        if correction > max_correction * size:
            raise ExportError(f"the pose does not assemble at the given design: assembling it moves point "
                              f"{quote(worst)} by {correction:.3g} (more than {max_correction:g} x the "
                              f"mechanism size {size:.3g})",
                              api="pass a configuration of this design, or assemble=False to write the pose as it is")
    else:
        coords = given
    allc = np.array(list(coords.values()))
    check_body_extent(model, coords, max(1e-9 * float(np.linalg.norm(allc.max(axis=0) - allc.min(axis=0))),
                                         2 * MIN_FROMTO))
    wheel = meta.get("wheel")
    if wheel is not None and not np.any(coords[wheel["centre"]] != coords[wheel["axis_point"]]):
        raise ExportError(f"wheel: centre {quote(wheel['centre'])} and axis point {quote(wheel['axis_point'])} "
                          "coincide in the pose, so the wheel has no spin axis")
    fixed = {n for n, e in model.entities.items() if e.kind == "fixed" and not e.vector}
    bodies, notes = _bodies(model)
    sliders, lost, lines = _representation(model, bodies, values)
    struts, lost = find_struts(model, bodies, lost)  # a fixed point on a body's line: a strut body
    if lost and strict:
        more = f" (and {len(lost) - 1} more)" if len(lost) > 1 else ""
        guide = _on_line(model, lost[0], fixed)
        why = (f"keeps point {quote(guide)} on a line through fixed points, and the export has sliders only "
               "along world axes (a 'coordinate' constraint)" if guide else
               "relates entities that no single [[body]] holds")
        raise ExportError(f"constraint {quote(lost[0])}{more} {why}, so MuJoCo would not enforce it: add the "
                          "[[body]] tables that carry them",
                          api="or pass strict=False to export without them (listed in natsynth:unrepresented)")
    pairs = joint_geometry(model, values, {**pose, **polished}, coords)
    try:
        pl = plan(model.dim, coords, fixed, bodies, drive, rods=rods, sliders=sliders, lines=lines, joints=pairs)
    except ValueError as e:
        raise ExportError(str(e)) from None
    add_struts(pl, struts, coords)
    depth = max((n.depth for n in pl.nodes), default=0)
    if depth > MAX_DEPTH:
        raise ExportError(f"the kinematic tree is {depth} bodies deep (MuJoCo's XML parser stops near 500 "
                          f"nested elements; at most {MAX_DEPTH}): join bodies or close loops nearer ground")
    pl.notes[:0] = notes
    if drive is not None and drive_range is None:
        if "range_deg" in drive:
            drive_range = tuple(math.radians(x) for x in drive["range_deg"])
        elif "range" in drive:
            drive_range = tuple(float(x) for x in drive["range"])
    return Writer(model, coords, fixed, pl, integrator, drive_range, (correction, residual), lost,
                  provenance).xml()


def write_mjcf(path: str | os.PathLike, xml: str) -> None:
    """Write ``xml`` to ``path`` atomically (never a half-written file)."""
    atomic_write_text(path, xml)
