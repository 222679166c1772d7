"""Jitter: perturb every start and the solved design by a tiny relative amount (a development hook).

Why: on a fresh machine ``examples/wiper_linkage2.toml`` FAILed in MuJoCo because its synthesised
crank angle came out 3e-35 instead of 0 and a predictor divided by the difference. A verdict must not
depend on the last bits of a start or of the solved design, so the verdict tests
(``tests/test_perturbed_verdicts.py``) run every bundled example with

* every start — each free design variable's initial value and each moving point's (or vector's)
  initial coordinates — multiplied by ``1 + relative * N(0, 1)``, and
* the solved design (the design variables and the moving entities of the solved precision poses,
  or a suspension's hardpoints) multiplied the same way before export, so MuJoCo, the solver
  sweeps and every check see the jittered design,

and require the same verdicts and headline numbers. A value that is exactly zero cannot move under a
multiplicative jitter — and an exact zero is precisely what hid the wiper_linkage2 failure — so a
zero is moved by ``relative * N(0, 1)`` in the model's own unit instead. Held design variables,
fixed and prescribed points are data, not starts, and are never touched. Bounds are respected.

Reachable from Python (``jitter(model, relative, seed)``; ``natsynth.pipeline.run(..., jitter=...)``,
``natsynth.analyze.analyze(..., jitter=...)``) and from the CLI as the hidden option
``--jitter REL:SEED`` of ``run``, ``analyze`` and ``tune``. Random numbers: ``numpy.random.default_rng(seed)``,
drawn in the model's declaration order, so a (relative, seed) pair is reproducible.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from natsynth.errors import CLIError

if TYPE_CHECKING:  # numpy and the model load lazily: the option is registered at CLI start-up
    import numpy as np

    from natsynth.synth.core.model import Model

__all__ = ["Jitter", "add_jitter_option", "jitter", "parse"]


@dataclass
class Jitter:
    """One jitter: its relative size and seed, and the generator every draw comes from (starts
    first, then the solved design, so both are reproducible from the pair)."""

    relative: float
    seed: int
    rng: np.random.Generator = field(init=False, repr=False)

    def __post_init__(self) -> None:
        import numpy as np

        if not (math.isfinite(self.relative) and 0 < self.relative < 1e-3):
            raise CLIError(f"--jitter: the relative size must be in (0, 1e-3), got {self.relative}")
        self.rng = np.random.default_rng(self.seed)

    def scale(self, x: np.ndarray | float) -> np.ndarray:
        """``x * (1 + relative * N)``, and ``relative * N`` where ``x`` is exactly zero (see above)."""
        import numpy as np

        x = np.asarray(x, float)
        n = self.rng.standard_normal(x.shape)
        return np.where(x == 0.0, self.relative * n, x * (1.0 + self.relative * n))

    def record(self) -> dict[str, float | int]:
        return {"relative": self.relative, "seed": self.seed}


def parse(text: str | None) -> Jitter | None:
    """``REL:SEED`` (e.g. ``1e-12:3``) → a :class:`Jitter`; None for no option."""
    if text is None:
        return None
    rel, sep, seed = text.partition(":")
    try:
        return Jitter(float(rel), int(seed) if sep else 0)
    except ValueError:
        raise CLIError(f"--jitter {text}: expected REL:SEED, e.g. 1e-12:3") from None


def add_jitter_option(p) -> None:
    """The hidden development option ``--jitter REL:SEED``: not in --help, since it exists to test
    verdicts, not to design with."""
    import argparse

    p.add_argument("--jitter", metavar="REL:SEED", default=None, help=argparse.SUPPRESS)


def _clamp(v: float, lo: float, hi: float) -> float:
    return float(min(max(v, lo), hi))


def jitter_starts(model: Model, j: Jitter) -> Model:
    """A copy of ``model`` with every start jittered (free design variables, moving entities)."""
    m = model.copy()
    for dv in m.design.values():
        if not dv.fixed:  # a held value is data the user gave, not where a solver starts
            dv.value = _clamp(float(j.scale(dv.value)), dv.lower, dv.upper)
    for e in m.entities.values():
        if e.kind == "moving":  # fixed and prescribed coordinates are the problem, not its start
            e.initial = {pp: j.scale(c) for pp, c in e.initial.items()}
    return m


def jitter(model: Model, relative: float, seed: int) -> Model:
    """The public hook: ``model`` with every start multiplied by ``1 + relative * N(0, 1)``."""
    return jitter_starts(model, Jitter(relative, seed))


def jitter_design(model: Model, design: dict[str, float], j: Jitter) -> dict[str, float]:
    """The solved ``design`` jittered the same way (held variables kept; bounds respected)."""
    out = dict(design)
    for k, v in design.items():
        dv = model.design.get(k)
        if dv is None or dv.fixed:
            continue
        out[k] = _clamp(float(j.scale(v)), dv.lower, dv.upper)
    return out


def jitter_poses(model: Model, coordinates: dict[str, dict], j: Jitter) -> dict[str, dict]:
    """The solved poses (``result.coordinates``: precision point → entity → coordinates) with every
    moving entity's coordinates jittered: a crank angle read from a pose is where wiper_linkage2's
    3e-35-instead-of-0 lived. Fixed and prescribed entities are kept exactly."""
    moving = {n for n, e in model.entities.items() if e.kind == "moving"}
    return {pp: {n: ([float(v) for v in j.scale(c)] if n in moving else c) for n, c in pose.items()}
            for pp, pose in coordinates.items()}


def jitter_hardpoints(h, j: Jitter):
    """A suspension's hardpoints (its design) jittered; through ``Hardpoints.moved`` so a
    MacPherson's strut clamp stays on its axis and the corner still assembles."""
    moves = {k: j.scale(v) - v for k, v in h.points.items()}
    return h.moved(moves)
