"""A hardpoint table's corner as the app checks and measures it: the design pose assembles, the
corner is rigid with the travel held (its WARNING lines on stderr), and the plain names and
numbers validate.metrics measures MuJoCo's corner by (validate stays synth-free). Shared by
``natsynth analyze`` and ``natsynth tune``."""

from __future__ import annotations

from natsynth.errors import CLIError
from natsynth.synth.core.problem import Problem


def corner_spec(h):
    """validate.metrics.CornerSpec of a Hardpoints (plain names and numbers: validate stays synth-free)."""
    from natsynth.mjcf_export import site_name
    from natsynth.synth.suspension.metrics import layout_of
    from natsynth.validate.metrics import CornerSpec

    lay = layout_of(h)
    up = [site_name(p) for p in h.upright_points]
    from natsynth.synth.suspension.hardpoints import STEER_HELD

    return CornerSpec(h.side, h.tyre_radius, up, tuple(site_name(p) for p in lay.steer_axis) if lay.steer_axis
                      else None, site_name("trackrod_inboard"), site_name(STEER_HELD[h.architecture]),
                      vehicle=dict(h.vehicle), mounts=mount_specs(h, lay.mounts))


def mount_specs(h, placed) -> list:
    """validate.metrics.MountSpec per mount (synth.suspension.mounts.Placed): the same body point,
    carried in MuJoCo by its body's sites (a link's two sites; a Kabsch fit of an arm's or the
    upright's sites from their design positions) instead of the solver's frame vectors."""
    import numpy as np

    from natsynth.mjcf_export import site_name
    from natsynth.synth.suspension.mounts import ARMS
    from natsynth.validate.metrics import MountSpec

    out = []
    for pl in placed:
        m = pl.mount
        length, ratio = m.columns
        ch = site_name(m.chassis) if m.chassis in h.chassis_points + h.upright_points else h.points[m.chassis]
        kw: dict = {"magnitude": m.legacy}
        if pl.how == "point":
            kw["site"] = site_name(m.body)
        elif pl.how == "line":
            kw["line"] = (site_name(pl.refs[0]), site_name(pl.refs[1]), pl.local[0])
        else:
            names = h.upright_points if m.on == "upright" else list(ARMS[h.architecture][m.on])
            kw |= {"rigid": [site_name(n) for n in names], "ref": np.array([h.points[n] for n in names]),
                   "point": np.array(h.points[m.body])}
        out.append(MountSpec(length, ratio, ch, **kw))
    return out


def check_assembles(h, model) -> None:
    """The design pose must satisfy the architecture's constraints (e.g. the strut top on the strut axis)."""
    import numpy as np

    p = Problem.from_model(model)
    r = p.residual(p.x0) if hasattr(p, "residual") else None
    if r is None:
        return
    r = np.asarray(r)
    if r.size and float(np.abs(r).max()) > 1e-9:
        raise CLIError(f"{h.file}: hardpoints: the points do not assemble as a {h.architecture} "
                       f"(largest constraint residual {float(np.abs(r).max()):.3g} m²/m at design)")


def hardpoint_sanity(h, model) -> None:
    """The table's WARNING lines on stderr; a corner that is not rigid with the travel held: exit 2."""
    import sys

    from natsynth.synth.core.errors import SpecError
    from natsynth.synth.suspension.checks import check_mobility

    for w in h.warnings:
        print(f"natsynth: {h.file}: {w}", file=sys.stderr)
    try:
        check_mobility(h, model)
    except SpecError as e:
        raise CLIError(str(e.in_file(h.file))) from None
