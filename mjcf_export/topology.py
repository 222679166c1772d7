"""From rigid groups of points to a MuJoCo kinematic tree plus loop-closing equalities.

Pure geometry and graph work, no XML: :func:`plan` returns a :class:`Plan` that
:mod:`mjcf_export.export` writes out (the tree grows in :class:`_Tree`; canonical sites and
loop-closing connects are :mod:`mjcf_export.closure`).

* Ground is the set of fixed points. A body is a spec ``[[body]]`` (its fixed points are ground
  attachments). A body whose points are all fixed is part of ground.
* Spatial two-point bodies whose two points are both carried by ground or by a bigger body are
  **rods**: a two-site spatial tendon with a tendon equality (a distance constraint without extra
  degrees of freedom, see ``shared/docs/mujoco-notes.md``).
* The other bodies form a spanning tree, breadth first from the world over shared points. The
  joint to the parent depends on the shared points: one point → hinge about z (planar) or ball
  (spatial); two points (spatial) → hinge about their line; more (or two, planar) → no joint
  (welded). A body with no path to the world floats: slides x, y(, z) + hinge z / ball.
* The drive forces two choices: a crank body hangs from the world by the ``drive`` hinge at the
  pivot; the body carrying a coordinate-driven point floats with its origin at that point and its
  slide along the drive axis is the ``drive`` joint.
* The canonical site of a moving point is on the biggest body holding it. Each other copy of the
  point that no chain of joints ties to the canonical one closes a loop: a site ``P:B`` on body
  B and a ``connect`` equality to the canonical site ``P``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from .bodies import Joint, Node
from .closure import canonical_sites, loop_sites
from .text import quote

AXIS_NAMES = ("x", "y", "z")
# deepest body nesting written: MuJoCo 4.0.1's XML parser (tinyxml2) refuses ~500 nested elements
# (measured: a chain of 499 bodies fails, 400 loads), and the writer recurses once per level
MAX_DEPTH = 400


@dataclass
class Plan:
    nodes: list[Node]              # breadth-first order (parents before children)
    roots: list[Node]              # children of the world
    rods: list[tuple[str, str, str]]              # (spec body name, point a, point b)
    ground_bodies: list[tuple[str, list[str]]]    # bodies with only fixed points (drawn on world)
    canonical: dict[str, Node | None]             # point → body of its canonical site (None: world)
    loops: list[tuple[str, Node]]                 # (point, body): site P:B connected to site P
    notes: list[str] = field(default_factory=list)
    #: weld equalities, relpose from qpos0 (the written pose): (name parts of the equality, body 1,
    #: body 2). A loop-closing pair's proxy and its child (below); a strut and its carrier
    #: (mjcf_export.strut)
    welds: list[tuple[tuple[str, str], Node, Node]] = field(default_factory=list)
    #: loop-closing spatial revolutes: (joint name, parent node or None for the world, child node, a
    #: world point on the axis off the joint point); the joint point itself closes as any shared point
    axis_loops: list[tuple[str, Node | None, Node, np.ndarray]] = field(default_factory=list)


def _collinear(pts: list[np.ndarray], tol: float) -> bool:
    if len(pts) < 3:
        return True
    a = pts[0]
    d = pts[1] - a
    nd = np.linalg.norm(d)
    if nd <= tol:
        return True
    return all(np.linalg.norm(np.cross(d / nd, p - a)) <= tol for p in pts[2:])


def plan(dim: int, coords: dict[str, np.ndarray], fixed: set[str], bodies: list[tuple[str, list[str]]],
         drive: dict | None, rods: str = "auto", sliders: dict[str, set[int]] | None = None,
         lines: dict[str, np.ndarray] | None = None, joints: list | None = None) -> Plan:
    """Lay out the tree. ``coords``: point → world coordinates (3,), already assembled.

    Parameters
    ----------
    dim
        2 (planar, every joint rotates about z) or 3.
    coords
        World coordinates of every point, length unit.
    fixed
        Names of the ground points.
    bodies
        ``(name, points)`` rigid groups, spec order.
    drive
        The spec's ``[drive]`` table or None.
    rods
        ``"auto"``: spatial two-point bodies between carried points become tendons; ``"body"``:
        never.
    sliders
        Moving point → world axes (0, 1, 2) whose coordinate a constraint holds constant: the
        point gets a one-point body ``slider@P`` on the world, sliding along the other axes, and
        is connected to it like any loop.
    joints
        Declared pairs (:class:`mjcf_export.joints.JointGeom`): a body joined to its tree parent by
        one gets that pair's MuJoCo joints instead of the ones its shared points suggest.
    """
    scale = max((float(np.abs(c).max()) for c in coords.values()), default=1.0) or 1.0
    joints = list(joints or ())
    ground_bodies = [(n, p) for n, p in bodies if all(q in fixed for q in p)]
    moving_bodies = [(n, p) for n, p in bodies if not all(q in fixed for q in p)]
    declared: dict[tuple[str | None, str], tuple] = {}  # (tree parent, body) -> (pair, reversed)
    for jg in joints:
        declared[(jg.parent, jg.child)] = (jg, False)
        if jg.parent is not None:
            declared.setdefault((jg.child, jg.parent), (jg, True))
    in_pair = {jg.child for jg in joints} | {jg.parent for jg in joints if jg.parent}
    crank = _crank(drive, moving_bodies)
    rod_list, tree_bodies = _rods(dim, fixed, moving_bodies, rods, crank, in_pair)
    tree = _Tree(dim, coords, 1e-9 * scale, tree_bodies, declared)
    tree.grow(fixed, drive, crank, _driven(drive, tree_bodies), sliders or {}, lines or {})
    axis_loops = _axis_loops(tree, joints, coords)
    welds = _proxies(tree, joints)
    for jg in joints:
        if jg.name not in tree.used and not (dim == 2 and jg.kind == "revolute") and jg.kind != "spherical":
            raise ValueError(f"{jg.kind} joint {quote(jg.name)} joins {quote(jg.child)}, which is not a "
                             "body of the kinematic tree")
        if jg.drive and jg.name not in tree.used:
            raise ValueError(f"the drive's joint {quote(jg.name)} is not a joint of the kinematic tree")
    canonical = canonical_sites(tree.nodes, fixed)
    loops = loop_sites(tree.nodes, welds, canonical, coords, fixed)
    return Plan(tree.nodes, tree.roots, rod_list, ground_bodies, canonical, loops, tree.notes, welds=welds,
                axis_loops=axis_loops)


def _crank(drive: dict | None, moving_bodies: list[tuple[str, list[str]]]) -> str | None:
    """The body a crank drive turns (it hangs from the world by the ``drive`` hinge), or None."""
    if drive is None or drive.get("kind") != "crank" or "joint" in drive:
        return None
    crank = next((n for n, p in moving_bodies if drive["pivot"] in p and drive["point"] in p), None)
    if crank is None:
        raise ValueError(f"no [[body]] holds both the crank pivot {quote(drive['pivot'])} and point "
                         f"{quote(drive['point'])}; add one (the crank must be a body)")
    return crank


def _rods(dim: int, fixed: set[str], moving_bodies: list[tuple[str, list[str]]], rods: str, crank: str | None,
          in_pair: set[str]) -> tuple[list[tuple[str, str, str]], list[tuple[str, list[str]]]]:
    """Rods (spatial two-point bodies whose points are carried by ground, a bigger body or the
    crank) and the bodies of the tree."""
    big = [set(p) for n, p in moving_bodies if len(p) > 2 or n == crank or n in in_pair]
    carried = set(fixed).union(*big)
    rod_list: list[tuple[str, str, str]] = []
    tree_bodies: list[tuple[str, list[str]]] = []
    for n, p in moving_bodies:
        if rods == "auto" and dim == 3 and len(p) == 2 and n != crank and n not in in_pair \
                and all(q in carried for q in p):
            rod_list.append((n, p[0], p[1]))
        else:
            tree_bodies.append((n, p))
    return rod_list, tree_bodies


def _driven(drive: dict | None, tree_bodies: list[tuple[str, list[str]]]) -> str | None:
    """The body that carries a coordinate-driven point (the biggest, then the first), or None."""
    if drive is None or drive.get("kind") != "coordinate":
        return None
    cands = [(len(p), -i, n) for i, (n, p) in enumerate(tree_bodies) if drive["point"] in p]
    if not cands:
        raise ValueError(f"the driven point {quote(drive['point'])} is on no moving body")
    return max(cands)[2]


class _Tree:
    """The spanning tree as it grows: nodes in breadth-first order and the bodies still pending."""

    def __init__(self, dim: int, coords: dict[str, np.ndarray], tol: float, tree_bodies: list[tuple[str, list[str]]],
                 declared: dict[tuple[str | None, str], tuple]) -> None:
        self.dim, self.coords, self.tol, self.declared = dim, coords, tol, declared
        self.nodes: list[Node] = []
        self.roots: list[Node] = []
        self.notes: list[str] = []
        self.used: set[str] = set()  # declared pairs placed as joints
        self.driven: str | None = None
        self.queue: deque[Node] = deque()
        # bodies not yet in the tree, in spec order (a dict: O(1) removal), and point -> bodies holding
        # it: growing the tree looks only at the bodies sharing a point, so it is linear in the spec size
        self.order = {n: i for i, (n, _) in enumerate(tree_bodies)}
        self.pending = dict.fromkeys(self.order)
        self.pts_of = dict(tree_bodies)
        self.holding: dict[str, list[str]] = {}
        for n, p in tree_bodies:
            for q in dict.fromkeys(p):
                self.holding.setdefault(q, []).append(n)

    def add(self, node: Node, parent: Node | None) -> None:
        node.parent = parent
        node.depth = parent.depth + 1 if parent else 1
        (parent.children if parent else self.roots).append(node)
        self.nodes.append(node)
        del self.pending[node.name]

    def floating(self, name: str, origin_point: str, drive_axis: str | None) -> Node:
        coords = self.coords
        node = Node(name, self.pts_of[name], coords[origin_point].copy(), attached="floating")
        for i in range(self.dim):
            ax = np.eye(3)[i]
            if drive_axis == AXIS_NAMES[i]:
                node.joints.append(Joint("slide", "drive", ax, float(coords[origin_point][i])))
            else:
                node.joints.append(Joint("slide", f"slide_{AXIS_NAMES[i]}", ax))
        node.joints.append(Joint("hinge", "hinge", np.array([0.0, 0.0, 1.0])) if self.dim == 2
                           else Joint("ball", "ball"))
        return node

    def from_pair(self, name: str, parent: Node | None, jg, reverse: bool, points: list[str] | None = None) -> Node:
        """The body on its declared pair: the pair's joints at its point (parent → child order,
        reversed when the tree hangs the pair's parent from its child)."""
        node = Node(name, self.pts_of[name] if points is None else points, jg.origin.copy(), held=set(jg.held))
        specs = list(reversed(jg.joints)) if reverse else jg.joints
        for k, (typ, axis) in enumerate(specs):
            drives = jg.drive and typ != "ball" and (len(specs) == 1 or typ == "slide")
            # one name per joint: the pair's name, with the joint type (or its rank) for a pair of two
            same = len({t for t, _ in specs}) < len(specs)
            role = "drive" if drives else jg.name if len(specs) == 1 else f"{jg.name}_{k + 1 if same else typ}"
            node.joints.append(Joint(typ, role, axis, jg.ref if drives else 0.0))
        node.attached = f"{'world' if parent is None else parent.name} by {jg.kind} joint {quote(jg.name)}"
        self.used.add(jg.name)
        return node

    def attach(self, name: str, parent: Node | None, shared: list[str]) -> Node:
        pair = self.declared.get((parent.name if parent is not None else None, name))
        if pair is not None:
            return self.from_pair(name, parent, *pair)
        pts = [self.coords[s] for s in shared]
        node = Node(name, self.pts_of[name], pts[0].copy())
        if self.dim == 2 and len(shared) == 1:
            node.joints.append(Joint("hinge", "hinge", np.array([0.0, 0.0, 1.0])))
            node.held = {shared[0]}
        elif self.dim == 3 and len(shared) == 1:
            node.joints.append(Joint("ball", "ball"))
            node.held = {shared[0]}
        elif self.dim == 3 and _collinear(pts, self.tol):
            # revolute about the line through the shared points: keeps the body's one rotation
            far = max(range(len(pts)), key=lambda k: np.linalg.norm(pts[k] - pts[0]))
            axis = pts[far] - pts[0]
            node.joints.append(Joint("hinge", "hinge", axis / np.linalg.norm(axis)))
            node.held = set(shared)
        else:
            node.held = set(shared)  # welded: no joint
        node.attached = f"{'world' if parent is None else parent.name} at {', '.join(shared)}"
        return node

    def drain(self) -> None:
        """Breadth first from the queued nodes: every pending body sharing a point with one."""
        while self.queue:
            cur = self.queue.popleft()
            mine = set(cur.points)
            # the pending bodies sharing a point with cur, in spec order (as a scan of all would)
            near = {n for p in mine for n in self.holding.get(p, ()) if n in self.pending}
            near |= {b for (a, b) in self.declared if a == cur.name and b in self.pending}
            for n in sorted(near, key=self.order.__getitem__):
                if n != self.driven:
                    child = self.attach(n, cur, [p for p in self.pts_of[n] if p in mine])
                    self.add(child, cur)
                    self.queue.append(child)

    def grow(self, fixed: set[str], drive: dict | None, crank: str | None, driven: str | None,
             sliders: dict[str, set[int]], lines: dict[str, np.ndarray]) -> None:
        """The crank and the sliders on the world, then breadth first over shared points: the world's
        tree first, then the driven body's, then any body left without a path to ground floats
        (biggest first)."""
        coords, self.driven = self.coords, driven
        if crank is not None:
            pv = drive["pivot"]
            d = coords[drive["point"]] - coords[pv]
            node = Node(crank, self.pts_of[crank], coords[pv].copy(), held={pv}, attached=f"world at {pv} (drive)")
            node.joints.append(Joint("hinge", "drive", np.array([0.0, 0.0, 1.0]), math.atan2(d[1], d[0])))
            self.add(node, None)
        for p, held_axes in sliders.items():
            node = Node(f"slider@{p}", [p], coords[p].copy(), attached=f"world, sliding point {p}",
                        slider=True)
            node.joints = [Joint("slide", f"slide_{AXIS_NAMES[i]}", np.eye(3)[i]) for i in range(self.dim)
                           if i not in held_axes]
            self.roots.append(node)
            self.nodes.append(node)
        for p, u in lines.items():  # a point on a fixed line (point_on_line): one slide along it
            node = Node(f"slider@{p}", [p], coords[p].copy(), attached=f"world, point {p} sliding on a line",
                        slider=True)
            node.joints = [Joint("slide", "slide_line", np.asarray(u, float))]
            self.roots.append(node)
            self.nodes.append(node)
        for n in list(self.pending):
            shared = [p for p in self.pts_of[n] if p in fixed]
            if (shared or (None, n) in self.declared) and n != driven:
                self.add(self.attach(n, None, shared), None)
        self.queue.extend(self.roots)
        self.drain()
        if driven is not None:
            node = self.floating(driven, drive["point"], drive["axis"])
            self.add(node, None)
            self.driven = None  # placed: later bodies may hang from it
            self.queue.append(node)
            self.drain()
        by_size = iter(sorted(self.order, key=lambda n: (-len(self.pts_of[n]), self.order[n])))  # then spec order
        while self.pending:
            name = next(n for n in by_size if n in self.pending)
            node = self.floating(name, self.pts_of[name][0], None)
            self.add(node, None)
            self.notes.append(f"body {quote(name)} has no path to ground: it floats")
            self.queue.append(node)
            self.drain()


def _axis_loops(tree: _Tree, joints: list,
                coords: dict[str, np.ndarray]) -> list[tuple[str, Node | None, Node, np.ndarray]]:
    """A spatial revolute off the tree: its point closes like any shared point (a connect), and a
    second connect at a point of the axis one mechanism size away holds the axis, leaving the turn."""
    node_of = {n.name: n for n in tree.nodes}
    size = float(np.linalg.norm(np.ptp(np.array(list(coords.values())), axis=0))) or 1.0
    axis_loops = []
    for jg in joints:
        if jg.name not in tree.used and tree.dim == 3 and jg.kind == "revolute" and jg.child in node_of \
                and (jg.parent is None or jg.parent in node_of):
            axis_loops.append((jg.name, node_of.get(jg.parent) if jg.parent else None, node_of[jg.child],
                               jg.origin + size * jg.joints[0][1]))
            tree.used.add(jg.name)
    return axis_loops


def _proxies(tree: _Tree, joints: list) -> list[tuple[tuple[str, str], Node, Node]]:
    """Any other pair off the tree (prismatic, cylindrical, universal, a planar slide): connects
    cannot hold it, so its own MuJoCo joints go on a point-less proxy body hung from the parent at
    the pair's point, and a weld (relpose from qpos0, the written pose) ties the proxy to the
    child. The pair's held point then coincides through the proxy: no connect for it as well."""
    node_of = {n.name: n for n in tree.nodes}
    welds: list[tuple[tuple[str, str], Node, Node]] = []
    for jg in joints:
        if jg.name in tree.used or jg.kind == "spherical" or (tree.dim == 2 and jg.kind == "revolute") \
                or jg.child not in node_of or not (jg.parent is None or jg.parent in node_of):
            continue
        parent = node_of.get(jg.parent) if jg.parent else None
        proxy = tree.from_pair(f"pair@{jg.name}", parent, jg, False, points=[])
        proxy.attached += f", welded to {quote(jg.child)} (the pair closes a loop)"
        proxy.parent, proxy.depth = parent, (parent.depth + 1 if parent else 1)
        (parent.children if parent else tree.roots).append(proxy)
        tree.nodes.append(proxy)
        welds.append((("pair", jg.name), proxy, node_of[jg.child]))
    return welds
