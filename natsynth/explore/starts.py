"""Multi-start sample space: scrambled Sobol points in a box of design variables and start positions.

The box has one dimension per free design variable and one per coordinate of every moving entity
(by default one start position shared by all precision points, as the paper starts Example 1):

* a design variable's box is its bounds; an unbounded side reaches ``spread`` × max(|v₀|, 0.1 ×
  size) beyond the start value v₀ (size = the extent of the known points), so a length of 10
  explores [0, 20] with the default spread 1;
* a moving point's box is the box of the known points (fixed points, prescribed targets, the
  start positions) enlarged by ``spread`` / 2 × its extent on every side: where a linkage that
  reaches those points can have its joints. ``poses = "shared"`` (default) samples one start
  position per moving entity for all precision points (the paper's way); ``"independent"`` one
  per precision point (more dimensions; on Example 1 it reaches solutions the shared starts miss).
  ``"rigid"`` (planar, one prescribed point): one start position per moving entity at the first
  precision point and one rotation angle per later precision point; every moving point is
  carried with the prescribed point by that rigid motion (P_i + R(θ_i)(q − P_1)), so the starts
  keep every distance to the prescribed point and between moving points (the coupler's) exact.

Moving unit vectors start at a random direction (normalised box sample).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from natsynth.synth.core.model import Model

#: starts beyond this are refused (a typo like --starts 2e9 must not queue a day of work)
MAX_STARTS = 1_000_000


@dataclass
class StartBox:
    """Lower/upper corner of the sample box and what each dimension sets."""

    lower: np.ndarray
    upper: np.ndarray
    names: list[str]  # "design:NAME" or "entity:NAME:k"
    size: float       # extent of the known points (length unit)

    @property
    def dim(self) -> int:
        return len(self.names)


def known_points(model: Model) -> np.ndarray:
    """Every point the spec states: fixed points (design-variable coordinates at their start
    values), prescribed targets at every precision point, and the moving points' start values."""
    rows = []
    for e in model.entities.values():
        if e.vector:
            continue
        if e.kind == "fixed":
            rows.append([model.design[c].value if isinstance(c, str) else float(c) for c in e.value])
        else:
            rows.extend(np.asarray(v, float) for v in e.initial.values())
    return np.array(rows, float)


POSES = ("shared", "independent", "rigid")


def default_poses(model: Model) -> str:
    """explore's default: ``rigid`` where it applies (planar, one prescribed point), else
    ``independent``. Example 1 at 2000 starts (seed 0): rigid 15 distinct exact designs, independent 9
    (docs/explore.md, benchmarks/homotopy_tracker.json)."""
    try:
        _prescribed_point(model)
    except ValueError:
        return "independent"
    return "rigid"


def _prescribed_point(model: Model) -> str:
    """The one prescribed point of a planar model ("rigid" starts move the rest with it)."""
    names = [n for n, e in model.entities.items() if e.kind == "prescribed" and not e.vector]
    if model.dim != 2 or len(names) != 1:
        raise ValueError("poses 'rigid' needs a planar spec with exactly one prescribed point")
    return names[0]


def start_box(model: Model, spread: float = 1.0, poses: str = "shared") -> StartBox:
    """The sample box of ``model`` (see the module docstring)."""
    pts = known_points(model)
    lo_p, hi_p = pts.min(axis=0), pts.max(axis=0)
    size = max(float((hi_p - lo_p).max()), 1e-12)
    ext = np.maximum(hi_p - lo_p, 0.1 * size)
    lower, upper, names = [], [], []
    for v in model.design.values():
        if v.fixed:
            continue
        reach = spread * max(abs(v.value), 0.1 * size)
        lower.append(v.lower if math.isfinite(v.lower) else v.value - reach)
        upper.append(v.upper if math.isfinite(v.upper) else v.value + reach)
        names.append(f"design:{v.name}")
    if poses not in POSES:
        raise ValueError(f"poses must be one of {', '.join(POSES)}, got {poses!r}")
    tags = [""] if poses != "independent" else [f"@{pp}" for pp in model.precision_points]
    if poses == "rigid":
        _prescribed_point(model)
        for pp in model.precision_points[1:]:
            lower.append(-math.pi)
            upper.append(math.pi)
            names.append(f"rotation:{pp}")
    for e in model.entities.values():
        if e.kind != "moving":
            continue
        for tag in tags:
            for k in range(model.dim):
                if e.vector:
                    lower.append(-1.0)
                    upper.append(1.0)
                else:
                    lower.append(lo_p[k] - 0.5 * spread * ext[k])
                    upper.append(hi_p[k] + 0.5 * spread * ext[k])
                names.append(f"entity:{e.name}{tag}:{k}")
    return StartBox(np.array(lower), np.array(upper), names, size)


def sobol_starts(box: StartBox, n: int, seed: int) -> np.ndarray:
    """``n`` scrambled Sobol points in ``box`` (rows); the same (n, seed) always gives the same rows."""
    from scipy.stats import qmc

    if box.dim == 0:
        return np.zeros((n, 0))
    import warnings

    with warnings.catch_warnings():  # n need not be a power of 2: the balance warning is noise here
        warnings.simplefilter("ignore", UserWarning)
        u = qmc.Sobol(d=box.dim, scramble=True, seed=seed).random(n)
    return box.lower + u * (box.upper - box.lower)


def start_model(model: Model, box: StartBox, row: np.ndarray, share: bool = False) -> Model:
    """A copy of ``model`` whose start values are the sample ``row``. ``share``: the copy shares
    with ``model`` everything a start does not set (constraints, meta, fixed and prescribed
    entities; new design variables and moving entities): a tenth of a deep copy's cost, for a
    caller that changes neither (explore's solve: its records are tested equal to a deep copy's)."""
    m = _shallow(model) if share else model.copy()
    by_entity: dict[str, np.ndarray] = {}
    turn: dict[str, float] = {}
    for (tag, rest, k), v in zip(_columns(tuple(box.names)), row):
        if tag == "design":
            m.design[rest].value = float(v)
        elif tag == "rotation":
            turn[rest] = float(v)
        else:
            by_entity.setdefault(rest, np.zeros(model.dim))[k] = v
    for key, c in by_entity.items():
        ent, _, pp_only = key.partition("@")
        e = m.entities[ent]
        if e.vector:
            c = c / max(float(np.linalg.norm(c)), 1e-12)
        for pp in [pp_only] if pp_only else m.precision_points:
            e.initial[pp] = c.copy() if pp not in turn else _carried(m, pp, c, turn[pp])
    return m


@functools.lru_cache(maxsize=8)
def _columns(names: tuple[str, ...]) -> list[tuple[str, str, int]]:
    """What each column of a box's rows sets: (tag, the design variable / pose / entity key,
    coordinate), the names read once per box rather than once per start."""
    out = []
    for name in names:
        tag, _, rest = name.partition(":")
        if tag in ("design", "rotation"):
            out.append((tag, rest, 0))
        else:
            ent, _, k = rest.rpartition(":")
            out.append((tag, ent, int(k)))
    return out


def _shallow(model: Model) -> Model:
    m = _copy(model)
    m.design = {k: _copy(v) for k, v in model.design.items()}
    m.entities = {k: _own_initial(e) if e.kind == "moving" else e for k, e in model.entities.items()}
    return m


def _copy(o):
    """``copy.copy`` of a plain record (a model, entity or design variable: attributes in its
    ``__dict__``, no copy protocol of its own), without the reduce protocol's detour (5 µs)."""
    c = object.__new__(type(o))
    c.__dict__.update(o.__dict__)
    return c


def _own_initial(e):
    c = _copy(e)
    c.initial = dict(e.initial)
    return c


def _carried(m: Model, pp: str, q: np.ndarray, angle: float) -> np.ndarray:
    """q (a position at the first precision point) carried by the rigid motion that takes the
    prescribed point from its first position to its position at ``pp``, turning by ``angle``."""
    P = m.entities[_prescribed_point(m)].initial
    p1, pi = np.asarray(P[m.precision_points[0]], float), np.asarray(P[pp], float)
    c, s = math.cos(angle), math.sin(angle)
    d = q - p1
    return pi + np.array([c * d[0] - s * d[1], s * d[0] + c * d[1]])
