"""Write a synthesised mechanism as MJCF text (see the package docstring for the conventions).

This module reads the mechanism (which rigid groups exist, how each constraint appears in MuJoCo);
:mod:`mjcf_export.topology` lays out the tree and :mod:`mjcf_export.writer` writes the XML. Inputs
are checked first by :mod:`mjcf_export.inputs`, and that the pose assembles by
:mod:`mjcf_export.pose` (one evaluation of the design's equations: the exporter solves nothing).
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np
from natsynth.synth.core.model import Model

from natsynth.base.files import atomic_write_text

from .errors import ExportError
from .inputs import check_body_extent, check_meta, check_options, full_design, point_coords
from .joints import joint_geometry
from .kinds import INTRINSIC, LINE, SLIDER, parallel, point_on_line, representation, rod
from .pose import check_assembled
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


def export_mjcf(model: Model, design: dict[str, float], pose: dict[str, list[float]], *,
                drive_range: tuple[float, float] | None = None, check_pose: bool = True,
                pose_correction: float | None = None, integrator: str = "discrete", rods: str = "auto",
                strict: bool = True, provenance: dict[str, str | None] | None = None,
                design_note: str | None = None) -> str:
    """MJCF text of ``model`` at design ``design``, written in the configuration ``pose``.

    Parameters
    ----------
    model
        The mechanism; ``model.meta`` gives ``body``, ``drive``, ``output`` and ``wheel``.
    design
        Design-variable values (length unit, rad, ...): every free variable, each a finite
        number; a held (``fixed``) variable left out takes the model's value.
    pose
        ``{entity name: coordinates}`` of one assembled configuration (length unit; every entity
        that is not fixed, vectors too), e.g. ``Analysis.coordinates(q)``, or a synthesis
        result's ``coordinates["1"]`` polished on its design by
        :func:`natsynth.export_pose.assembled_pose` (the exporter solves nothing: MuJoCo holds the
        geometry the file states, so the pose must be the design's own).
    drive_range
        ``(low, high)`` absolute drive values written as ``natsynth:drive_range`` (rad for a
        crank, length unit for a coordinate drive). Default: the spec's ``range_deg`` / ``range``.
    check_pose
        Evaluate the design's equations once at ``pose`` (:mod:`mjcf_export.pose`) and refuse a
        pose that does not assemble (largest row above 1e-6 × scale²); the largest residual is
        written as ``natsynth:pose_residual``. False writes the pose as it is, unchecked.
    pose_correction
        The largest point correction the caller made when it assembled ``pose`` (length unit),
        written as ``natsynth:pose_correction``; None (a pose not polished here): left out.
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
    design_note
        What the design is when it is not a synthesis result (a what-if's change), written as the
        text field ``natsynth:design_note``; None (a synthesised or given design): left out.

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
        return _export(model, design, pose, drive_range, check_pose, pose_correction, integrator, rods, strict,
                       provenance, design_note)
    except ExportError:
        raise
    except (ValueError, KeyError, IndexError, TypeError, ArithmeticError, AssertionError, RecursionError) as e:
        # the checks in inputs.py should leave nothing for this: still one line, never a traceback
        # (the cause stays chained for --debug)
        raise ExportError(f"cannot export mechanism {quote(model.name)}: unexpected "
                          f"{type(e).__name__}: {one_line(str(e))}") from e


def _export(model: Model, design: dict[str, float], pose: dict[str, list[float]],
            drive_range: tuple[float, float] | None, check_pose: bool, pose_correction: float | None,
            integrator: str, rods: str, strict: bool, provenance: dict[str, str | None] | None = None,
            design_note: str | None = None) -> str:
    if design_note is not None and not isinstance(design_note, str):
        raise ExportError(f"design_note must be text, got {type(design_note).__name__}")
    if integrator not in INTEGRATORS:
        raise ExportError(f"integrator must be one of {', '.join(INTEGRATORS)}, got {quote(integrator)}")
    if rods not in ("auto", "body"):
        raise ExportError(f"rods must be 'auto' or 'body', got {quote(rods)}")
    drive_range, pose_correction = check_options(drive_range, pose_correction)
    check_meta(model)
    meta = model.meta
    drive = meta.get("drive")
    values = full_design(model, design)
    coords = point_coords(model, values, pose)  # checks the pose before anything uses it
    residual = check_assembled(model, values, pose) if check_pose else None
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
    pairs = joint_geometry(model, values, pose, coords)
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
    return Writer(model, coords, fixed, pl, integrator, drive_range, (pose_correction, residual), lost,
                  provenance, design_note).xml()


def write_mjcf(path: str | os.PathLike, xml: str) -> None:
    """Write ``xml`` to ``path`` atomically (never a half-written file)."""
    atomic_write_text(path, xml)
