"""What the atlas measures on a solved design: ground links, four-bar links, Grashof type,
transmission angle, link-length ratio. Read from the spec's ``[[body]]`` and ``[drive]`` sections."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from natsynth.synth.analysis.kinematics import Drive
from natsynth.synth.analysis.linkage import grashof  # noqa: F401 - re-exported: the atlas's classification
from natsynth.synth.core.model import Model


def ground_drives(model: Model) -> list[Drive]:
    """Every ground link as a crank input: a body with one fixed point (the pivot) and one moving
    joint point. The declared ``[drive]`` first, when it is one of them."""
    out: list[Drive] = []
    for b in model.meta.get("body", []):
        pts = [p for p in b.get("points", []) if p in model.entities and not model.entities[p].vector]
        fixed = [p for p in pts if model.entities[p].kind == "fixed"]
        moving = [p for p in pts if model.entities[p].kind == "moving"]
        if len(fixed) == 1 and len(moving) == 1:
            out.append(Drive("crank", moving[0], fixed[0]))
    d = model.meta.get("drive")
    if d and d.get("kind") == "crank":
        decl = Drive.from_meta(d)
        out = [decl] + [g for g in out if (g.point, g.pivot) != (decl.point, decl.pivot)]
    return out


@dataclass
class FourBar:
    """Joint names of a four-bar A-1-2-B driven at A-1 (1 on the input, 2 on the output)."""

    A: str
    p1: str
    p2: str
    B: str

    def lengths(self, c: dict[str, list[float]]) -> dict[str, float]:
        r = {k: np.asarray(c[v], float) for k, v in (("A", self.A), ("1", self.p1), ("2", self.p2),
                                                     ("B", self.B))}
        return {"ground": float(np.linalg.norm(r["B"] - r["A"])), "input": float(np.linalg.norm(r["1"] - r["A"])),
                "coupler": float(np.linalg.norm(r["2"] - r["1"])), "output": float(np.linalg.norm(r["2"] - r["B"]))}

    def transmission_deg(self, c: dict[str, list[float]]) -> float:
        """Transmission angle μ between coupler 1→2 and output B→2, folded to [0°, 90°]."""
        a = np.asarray(c[self.p1], float) - np.asarray(c[self.p2], float)
        b = np.asarray(c[self.B], float) - np.asarray(c[self.p2], float)
        cos = float(a @ b) / max(float(np.linalg.norm(a) * np.linalg.norm(b)), 1e-300)
        mu = math.degrees(math.acos(max(-1.0, min(1.0, cos))))
        return min(mu, 180.0 - mu)


def four_bar(model: Model) -> FourBar | None:
    """The four-bar of a planar spec with two ground links and a coupler joining their tips."""
    drives = ground_drives(model)
    if model.dim != 2 or len(drives) != 2 or "drive" not in model.meta:
        return None
    d_in, d_out = drives
    for b in model.meta.get("body", []):
        if d_in.point in b.get("points", []) and d_out.point in b.get("points", []):
            return FourBar(d_in.pivot, d_in.point, d_out.point, d_out.pivot)
    return None


def joint_links(model: Model, c: dict[str, list[float]]) -> list[float]:
    """Lengths between joint points of every body (a joint: a point in two bodies, or fixed) and
    between the fixed points: the links a designer would have to make."""
    bodies = model.meta.get("body", [])
    count: dict[str, int] = {}
    for b in bodies:
        for p in b.get("points", []):
            count[p] = count.get(p, 0) + 1
    fixed = [n for n, e in model.entities.items() if e.kind == "fixed" and not e.vector]
    out = []
    for b in bodies + [{"points": fixed}]:
        joints = [p for p in b.get("points", []) if p in c and (count.get(p, 0) > 1 or p in fixed)]
        for i, a in enumerate(joints):
            for bb in joints[i + 1:]:
                out.append(float(np.linalg.norm(np.subtract(c[a], c[bb]))))
    return [v for v in out if v > 0]
