"""Compiled problems reused across models of one structure (issue 12: compile once and reuse).

The motion strategy compiles the same few structures over and over — the analysis of one
configuration, the assembly of all precision points, the pose and residual rows of the reduced
method — each time with other design values, poses or weights. Binding a model's constraints to
its layout is cheap; what costs is :class:`synth.core.problem.Problem`'s set-up (groups, fused kernel,
CSR pattern: ~20 ms for the five-link), and that depends only on the structure: the kinds and
their parameters, the index of every argument into ``z``, the weights and the sizes of ``x``
and of the constants. When a binding has the structure of one already set up, the new problem
takes that set-up and only its own values (``x0``, bounds, constants, layout, model, instances):
the same numbers as a fresh compile, bit for bit.
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from typing import Any

import numpy as np

from .constraints.base import Instance
from .fused import fuse_default
from .layout import Layout
from .model import Model
from .problem import Problem

#: structures kept (least recently used dropped): a motion-valid synthesis uses about ten
MAX_KEPT = 64
#: larger problems are not kept (their set-up is a small part of their solve, and 64 of them
#: would hold a lot of memory)
MAX_KEPT_ROWS = 20_000
_KEPT: OrderedDict[bytes, dict[str, Any]] = OrderedDict()
_LOCK = threading.Lock()     # sweeps and Monte-Carlo runs may synthesise from several threads



class _Bound(Problem):
    """The binding :meth:`Problem.from_model` makes, without the set-up (see :func:`compile_model`)."""

    def __init__(self, layout: Layout, instances: list[Instance], checks: list[Instance],
                 fuse: bool | None = None) -> None:
        self.layout, self.instances, self.checks, self.fuse_arg = layout, instances, checks, fuse


def _key(layout: Layout, instances: list[Instance], checks: list[Instance], fuse: bool | None) -> bytes:
    """Everything the set-up of :class:`Problem` reads besides values: kinds and parameters (as
    the grouping keys them), argument indices, weights, the sizes of x and the constants."""
    h = hashlib.blake2b(digest_size=20)
    fused = fuse_default(fuse)
    h.update(repr((fused, layout.nx, len(layout.consts), len(instances), len(checks))).encode())
    for group in (instances, checks):
        for inst in group:
            kind = inst.kind
            h.update(f"{kind.key()}|{inst.weight!r}|{len(inst.index)}".encode())
            for ix in inst.index:
                h.update(repr(ix.shape).encode())
                h.update(np.ascontiguousarray(ix).tobytes())
        h.update(b"/")
    return h.digest()


def problem_of(layout: Layout, instances: list[Instance], checks: list[Instance],
               fuse: bool | None = None) -> Problem:
    """``Problem(layout, instances, checks)``, with the set-up of an earlier problem of the same
    structure when there is one."""
    key = _key(layout, instances, checks, fuse)
    with _LOCK:
        shared = _KEPT.get(key)
        if shared is not None:
            _KEPT.move_to_end(key)
    if shared is None:
        p = Problem(layout, instances, checks, fuse=fuse)
        if p.m <= MAX_KEPT_ROWS:
            # the set-up as it is right after construction (lazy structure is built per problem)
            with _LOCK:
                _KEPT[key] = {k: v for k, v in p.__dict__.items() if k not in Problem.OWN}
                if len(_KEPT) > MAX_KEPT:
                    _KEPT.popitem(last=False)
        return p
    p = object.__new__(Problem)
    p.__dict__.update(shared)
    p._bind(layout, instances, checks)  # the model's own values, as Problem.__init__ takes them
    return p


def compile_model(model: Model, include_functional: bool = True, fuse: bool | None = None) -> Problem:
    """``Problem.from_model(model, include_functional, fuse)``, reusing the set-up of an earlier
    problem of the same structure (:func:`problem_of`)."""
    b = _Bound.from_model(model, include_functional=include_functional, fuse=fuse)
    return problem_of(b.layout, b.instances, b.checks, b.fuse_arg)
