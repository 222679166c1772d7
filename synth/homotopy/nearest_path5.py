"""Example 1's five-point family (synth.homotopy.families.fourbar_path5: pivots A, B and the five
coupler points as parameters) seen from the nearest-design search: the pivots as the parameters
that move, a spec at other pivots (:func:`model_at`), a real family solution as a natsynth design
(:func:`design_of`) and its circuit / branch / order defects by the project's traced-circuit
analysis (:func:`defects`, synth.analysis.branches).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core.model import Model
from ..core.problem import Problem
from . import path5

NP = 4                       # the pivots: the first four of the family's parameters
PIVOT_NAMES = ("xA", "yA", "xB", "yB")


def family(model: Model):
    """The five-point path family of ``model`` (synth.homotopy.families), or None."""
    from .families import family_of
    from .families.fourbar_path5 import FourbarPath5

    fam = family_of(model)
    return fam if isinstance(fam, FourbarPath5) else None


def pivots_of(model: Model) -> np.ndarray:
    """(xA, yA, xB, yB) of a path spec (numbers, or the design variables the pivots name)."""
    d = path5.data_of(model)
    return np.concatenate([d.A, d.B]).astype(float)


def model_at(model: Model, p: np.ndarray) -> Model:
    """A copy of ``model`` with the pivots A, B at ``p`` (design variables set, or numbers)."""
    m = model.copy()
    values: dict[str, float] = {}
    for name, (a, b) in (("A", (0, 1)), ("B", (2, 3))):
        ent = m.entities[name]
        for i, v in zip(range(2), (p[a], p[b])):
            if isinstance(ent.value[i], str):
                values[ent.value[i]] = float(v)
            else:
                ent.value[i] = float(v)
    return m.with_design(values) if values else m


def design_of(model_p: Model, y: np.ndarray) -> tuple[dict[str, float], dict[str, dict[str, list[float]]]]:
    """The design variables and the configurations per precision point of a real solution ``y``
    of the family at the pivots of ``model_p``."""
    pr = Problem.from_model(model_p)
    x = family(model_p).to_model_x(pr, np.asarray(y).real.astype(complex)).real
    return pr.design_values(x), pr.coordinates(x)


def defects(model_p: Model, design: dict[str, float],
            coordinates: dict[str, dict[str, list[float]]]) -> list[str]:
    """Circuit / branch / order defects by the project's classifier (the traced circuit,
    synth.analysis.branches.branch_report); a design the trace cannot follow is "not traced".

    The report's own two counts must agree, too: a trace that turns the crank fully on a linkage
    whose Grashof type allows one circuit only (non-Grashof: no link turns fully) has missed limit
    positions (the trace passes them within a hair of the change point s + l = p + q, where the
    closed form and MuJoCo still see them); such a design is "not certified", never defect-free."""
    from ..analysis.branches import branch_report
    from ..analysis.kinematics import Drive

    try:
        rep: dict[str, Any] = branch_report(model_p.with_design(design), design, coordinates,
                                            Drive.from_meta(model_p.meta["drive"]))
    except (np.linalg.LinAlgError, ValueError, RuntimeError, FloatingPointError) as e:
        return [f"not traced: {type(e).__name__}"]
    out = list(rep["defects"])
    if rep["full_rotation"] and rep["circuits_grashof"] == 1:
        out.append("not certified: full turn on a non-Grashof linkage")
    return out
