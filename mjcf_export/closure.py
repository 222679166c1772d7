"""Where each point's canonical site goes and which other copies of it close a loop.

The second half of :func:`mjcf_export.topology.plan`: once the tree is laid out, a point held by
several bodies has one canonical site (on the world or the biggest body) and every copy that no
chain of joints ties to it gets a site ``P:B`` and a ``connect`` equality.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

    from .bodies import Node


def canonical_sites(nodes: list[Node], fixed: set[str]) -> dict[str, Node | None]:
    """Canonical site: ground for a fixed point, else the body with the most points that holds it
    (the knuckle rather than a rod, the coupler rather than a crank); ties in tree order."""
    canonical: dict[str, Node | None] = {p: None for p in fixed}
    for node in sorted(nodes, key=lambda n: -len(n.points)):  # stable: tree order within a size
        for p in node.points:
            canonical.setdefault(p, node)
    return canonical


def loop_sites(nodes: list[Node], welds: list[tuple[tuple[str, str], Node, Node]],
               canonical: dict[str, Node | None], coords: dict[str, np.ndarray],
               fixed: set[str]) -> list[tuple[str, Node]]:
    """The loop-closing connects. Copies of a point on different bodies that a joint already makes
    coincide form one class (union-find); every class but the canonical one needs exactly one
    connect, so no equality is redundant with a joint or with another equality."""
    root: dict[tuple[str, int | None], tuple[str, int | None]] = {}

    def find(k: tuple[str, int | None]) -> tuple[str, int | None]:
        while root.setdefault(k, k) != k:
            root[k] = root[root[k]]  # path halving: long chains of held points stay cheap
            k = root[k]
        return k

    for node in nodes:
        for p in node.held:
            root[find((p, id(node)))] = find((p, id(node.parent) if node.parent else None))
    for _, proxy, child in welds:
        for p in proxy.held:
            root[find((p, id(child)))] = find((p, id(proxy)))
    on: dict[str, list[Node]] = {}  # point -> nodes holding it, in tree order
    for node in nodes:
        for p in dict.fromkeys(node.points):
            on.setdefault(p, []).append(node)
    loops: list[tuple[str, Node]] = []
    for p in coords:
        holders = on.get(p, [])
        canon = canonical.get(p)
        done = {find((p, id(canon) if canon else None))} if (holders or p in fixed) else set()
        for n in holders:
            cls = find((p, id(n)))
            if cls not in done:
                done.add(cls)
                loops.append((p, n))
    return loops
