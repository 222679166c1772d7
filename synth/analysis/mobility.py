"""Mobility of a design: how many degrees of freedom its analysis model keeps with the drive held
(0 for a mechanism the drive alone moves), and which points move along each free direction — the
diagnosis of a lost or duplicated link before any sweep wanders in the free direction."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kinematics import Analysis, _q_of


@dataclass
class Mobility:
    """Degrees of freedom of the analysis model with the drive held (0 for a mechanism that the
    drive alone moves). ``free_points[i]``: the points that move most along null direction i."""

    dof: int
    free_points: list[list[str]]
    message: str


def _mobility_at(an: Analysis, q: np.ndarray, rtol: float) -> tuple[int, np.ndarray]:
    J = an.problem.jacobian_dense(q)
    nx = an.problem.nx
    if J.size == 0:
        return nx, np.eye(nx)
    _, s, vt = np.linalg.svd(J)
    rank = int((s > rtol * max(s[0], 1e-300)).sum())
    return nx - rank, vt[rank:]


def mobility(analysis: Analysis, configurations: list[dict[str, list[float]]] | None = None,
             rtol: float = 1e-8) -> Mobility:
    """Degrees of freedom left with the drive held: nx − rank of the constraint Jacobian
    (drive equation included) at the analysis' pose.

    A configuration can be singular by accident (a limit position of the input drops the rank
    while the mechanism is still rigid), so when ``configurations`` are given (e.g. the other
    precision poses) the smallest count over them is taken: a missing constraint shows at every
    pose. Each null direction names the points whose displacement in it is at least a third of
    the largest, and the message suggests pairs of a free and a non-free point on one body that
    no constraint links yet.
    """
    an = analysis
    poses = [an.q0] + [_q_of(an, c) for c in configurations or []]
    values = [None] + [an.drive.value(c) for c in configurations or []]
    best: tuple[int, np.ndarray] | None = None
    drive0 = float(an.problem.consts[an._slot])
    for q, v in zip(poses, values):
        an.set_drive(drive0 if v is None else v)
        res = _mobility_at(an, q, rtol)
        if best is None or res[0] < best[0]:
            best = res
        if best[0] == 0:
            break
    an.set_drive(drive0)
    assert best is not None
    dof, null = best
    if dof == 0:
        return Mobility(0, [], "with the drive held the mechanism has no degree of freedom left")
    names = list(an.problem.layout.entity_index)
    nx = an.problem.nx
    free: list[list[str]] = []
    for v in null:
        move = {}
        for n in names:
            ix = an.problem.layout.entity_index[n][0]
            ix = ix[ix < nx]
            if ix.size:
                move[n] = float(np.linalg.norm(v[ix]))
        top = max(move.values()) if move else 0.0
        free.append(sorted((n for n, m in move.items() if m >= top / 3 and m > 0), key=lambda n: -move[n]))
    moving = sorted({n for f in free for n in f}, key=names.index)
    word = "degree" if dof == 1 else "degrees"
    msg = (f"with the drive held the mechanism still has {dof} {word} of freedom: "
           f"point{'s' if len(moving) > 1 else ''} {', '.join(moving)} move{'' if len(moving) > 1 else 's'} freely")
    hint = _hint(an, moving)
    return Mobility(dof, free, msg + (f" — add a constraint between {hint}" if hint else
                                      " — add a constraint that ties them to the rest of the mechanism"))


def _hint(an: Analysis, moving: list[str]) -> str:
    """Pairs (free point, non-free point of the same body) that no constraint links yet."""
    linked: set[frozenset[str]] = set()
    ents = set(an.model.entities)
    for c in an.model.constraints:
        refs = set()
        for v in c.fields.values():
            for x in (v if isinstance(v, (list, tuple)) else [v]):
                if isinstance(x, str) and x in ents:
                    refs.add(x)
        linked.update(frozenset((a, b)) for a in refs for b in refs if a != b)
    bodies = [b.get("points", []) for b in an.meta_bodies] if an.meta_bodies else []
    pairs = []
    for p in moving:
        for body in bodies:
            if p not in body:
                continue
            for o in body:
                if o != p and o not in moving and frozenset((p, o)) not in linked:
                    pairs.append(f"{p} and {o}")
    return " or ".join(pairs[:3])
