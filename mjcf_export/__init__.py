"""Export a synthesised mechanism to MuJoCo MJCF: :func:`export_mjcf` and :func:`write_mjcf`.

The contract with ``validate`` (which reads these files without ``synth``) is
``docs/mjcf_conventions.md``; in short:

Structure
    Planar mechanisms lie in z = 0 and every joint turns about +z. Fixed points are sites of the
    world body. Each ``[[body]]`` is a MuJoCo body of a spanning tree grown from the world over
    shared points (one shared point: hinge z / ball; two, spatial: hinge about their line; more:
    welded); a body with no path to ground floats (slides + hinge z / ball). Each shared point the
    tree does not hold closes a loop: site ``P:B`` on body ``B`` plus a ``connect`` equality
    ``loop:P:B`` to the canonical site ``P``. Spatial two-point bodies between carried points are
    two-site spatial tendons ``B`` held by tendon equalities ``rod:B`` (no spurious spin).
    A distance between two bodies no ``[[body]]`` joins becomes such a rod; a ``coordinate``
    constraint on a moving point becomes a one-point body ``slider@P`` on world slides; a fixed point
    ``M`` on a line carried by one body (``collinear`` / ``point_on_line``: the MacPherson strut)
    becomes a body ``strut@M`` on the world (ball at ``M``, then a slide along the line) with a
    ``weld`` ``strut:strut@M`` to that body (:mod:`mjcf_export.strut`); any other
    constraint MuJoCo could not enforce is refused (``strict=False``: listed in
    ``natsynth:unrepresented``). Body frames are world-aligned. The pose is written as given and
    must already assemble: the exporter solves nothing, it evaluates the design's equations once at
    the pose (:mod:`mjcf_export.pose`) and refuses one whose largest row exceeds 1e-6 × scale², so
    every equality holds at ``qpos0``. Polishing a synthesis pose onto its design is the caller's
    (the app's ``natsynth.export_pose``, with synth's kinematic analysis).

Names
    The canonical site of point ``P`` is named ``P`` (whitespace, ``%`` and control characters
    percent-encoded per UTF-8 byte: MuJoCo tuples split names on whitespace, and XML cannot hold
    NUL, BEL, ...); it is on the world for a fixed point, else on the biggest body holding ``P``.
    Derived names join escaped parts with ``:``. ``<custom>`` text fields (the mechanism name, output
    names) percent-encode only ``%`` and control characters; comments show controls as ``\\xNN`` and
    never contain ``--``. So the file is well-formed XML and holds exactly the spec's bodies whatever
    the names say (:mod:`mjcf_export.text`, :mod:`mjcf_export.writer`).

Errors
    Every input that cannot be exported raises :class:`ExportError` (a ``ValueError``) with one line
    naming the entity or field and why (:mod:`mjcf_export.inputs` checks design, pose and metadata
    first, :mod:`mjcf_export.pose` that the pose assembles); a body tree deeper than
    :data:`mjcf_export.topology.MAX_DEPTH` (MuJoCo's XML parser stops near 500 nested elements) is
    refused.

Drive
    Joint ``drive``: a hinge about +z at the pivot (crank; the crank body hangs from the world by
    it) or a slide along the world axis of the body carrying the driven point, whose frame origin
    is that point (coordinate). Its ``ref`` is the pose's drive value, so ``qpos`` of ``drive`` is
    the absolute drive value: the angle of point − pivot from +x (rad, unwrapped) or the point's
    world coordinate (length unit). Joint equality ``drive`` holds ``qpos = qpos0 + eq_data[e, 0]``;
    to set an absolute value ``v``: ``m.eq_data[e, 0] = v - m.qpos0[m.jnt_qposadr[j]]``.

Metadata (``<custom>``; a text, tuple and/or numeric under one name)
    ``natsynth:format`` (text ``natsynth-mjcf 1``), ``natsynth:mechanism`` (text),
    ``natsynth:dim`` (numeric), ``natsynth:points`` (tuple of the canonical sites; prm 1 = fixed),
    ``natsynth:drive`` (text ``crank`` / ``coordinate z``; tuple: joint, equality, driven-point
    site, pivot site), ``natsynth:drive_range`` (numeric, absolute low/high),
    ``natsynth:pose_correction`` (numeric: largest Newton correction the caller made to the pose,
    length; only when the caller passes ``pose_correction``),
    ``natsynth:pose_residual`` (numeric: the design equations' largest residual at the written pose,
    from the exporter's check; absent with ``check_pose=False``),
    ``natsynth:wheel`` (text side; tuple centre and axis-point sites; numeric radius, width),
    ``natsynth:output:NAME`` (text ``point``/``angle``; tuple of its sites),
    ``natsynth:unrepresented`` (text, only with ``strict=False``).

Precision
    Numbers are written at full double precision (|x| < 1e-14 as 0). ``mj_saveLastXML`` of
    mujoco 4.0.1 writes 6 significant digits unless its private XML precision is raised, so a
    re-saved file is no longer exactly assembled (see the conventions page).

Solver
    ``discrete`` integrator, Newton, tolerance 1e-12, gravity 0, contacts off, equality
    ``solref 0.0001 1`` / ``solimp 0.99 0.9999 0.001 0.5 2`` (``integrator="implicitfast"``: 1 ms,
    ``solref 0.002 1``), joint damping 50/s × mass scale. Unit masses with explicit inertias:
    the sweep is quasi-static, so masses only set how fast it settles.
"""

from .export import ExportError, export_mjcf, write_mjcf
from .names import site_name

__all__ = ["ExportError", "export_mjcf", "site_name", "write_mjcf"]
