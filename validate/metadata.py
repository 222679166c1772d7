"""natsynth's ``<custom>`` metadata of a compiled MJCF (``docs/mjcf_conventions.md``).

Read from the compiled model only (texts, tuples, numerics by their ``natsynth:`` names), so a
file without that metadata reads as an empty ``Metadata``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

_OBJ = mujoco.mjtObj


@dataclass
class Metadata:
    """natsynth ``<custom>`` metadata found in a model (all fields optional).

    Attributes
    ----------
    texts : dict[str, str]
        Every ``<text>`` whose name starts with ``natsynth:``.
    drive_range : tuple[float, float] | None
        Absolute drive values (rad or length), from ``natsynth:drive_range``.
    points : list[str]
        Canonical sites of the natural-coordinate points (``natsynth:points``).
    wheel : tuple[str, str, str] | None
        (centre site, axis-point site, side) from ``natsynth:wheel``.
    outputs : dict[str, tuple[str, list[str]]]
        Output name -> (kind, sites) from ``natsynth:output:NAME``.
    drive_tuple : list[str]
        Names in the ``natsynth:drive`` tuple.
    unrepresented : list[str]
        Constraint labels of ``natsynth:unrepresented``: constraints of the design that the file
        does not make MuJoCo enforce (an export with ``strict=False``). Non-empty means a sweep
        measures a different mechanism, so it is never OK unless explicitly allowed.
    """

    texts: dict[str, str] = field(default_factory=dict)
    drive_range: tuple[float, float] | None = None
    points: list[str] = field(default_factory=list)
    wheel: tuple[str, str, str] | None = None
    outputs: dict[str, tuple[str, list[str]]] = field(default_factory=dict)
    #: angle outputs measured about an axis (a spatial revolute): name -> (axis, reference), each (3,)
    output_frames: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    drive_tuple: list[str] = field(default_factory=list)
    unrepresented: list[str] = field(default_factory=list)
    #: unit of every length in the file (``natsynth:length_unit``: "m", "mm", ...); "" = not stated
    length_unit: str = ""


#: millimetres per length unit an MJCF may state
MM_PER_UNIT = {"m": 1000.0, "cm": 10.0, "mm": 1.0}


def output_lengths(length_unit: str) -> tuple[float, str]:
    """(factor, suffix) for reporting lengths of a file in ``length_unit``: mm when the unit is
    known (``("m")`` → (1000, "mm")); a file that states no unit is reported in its own numbers,
    suffixed ``u``, never assumed to be in metres."""
    if length_unit in MM_PER_UNIT:
        return MM_PER_UNIT[length_unit], "mm"
    return 1.0, "u"


def obj_name(m: mujoco.MjModel, obj: int, i: int) -> str:
    return mujoco.mj_id2name(m, obj, int(i)) or ""


def _text(m: mujoco.MjModel, i: int) -> str:
    # text_size counts the final NUL (see docs/mjcf_conventions.md)
    a, n = int(m.text_adr[i]), int(m.text_size[i])
    return bytes(m.text_data[a:a + max(n - 1, 0)]).decode("utf-8", "replace")


def _tuple_names(m: mujoco.MjModel, name: str) -> list[str] | None:
    i = mujoco.mj_name2id(m, _OBJ.mjOBJ_TUPLE, name)
    if i < 0:
        return None
    a, n = int(m.tuple_adr[i]), int(m.tuple_size[i])
    return [obj_name(m, int(m.tuple_objtype[k]), int(m.tuple_objid[k])) for k in range(a, a + n)]


def _numeric(m: mujoco.MjModel, name: str) -> np.ndarray | None:
    i = mujoco.mj_name2id(m, _OBJ.mjOBJ_NUMERIC, name)
    if i < 0:
        return None
    a, n = int(m.numeric_adr[i]), int(m.numeric_size[i])
    return np.array(m.numeric_data[a:a + n], dtype=float)


def read_metadata(m: mujoco.MjModel) -> Metadata:
    """Read the natsynth ``<custom>`` entries of ``m`` (missing entries stay empty).

    Parameters
    ----------
    m : mujoco.MjModel
        Any model; one without natsynth metadata gives an empty ``Metadata``.

    Returns
    -------
    Metadata
    """
    md = Metadata()
    for i in range(m.ntext):
        nm = obj_name(m, _OBJ.mjOBJ_TEXT, i)
        if nm.startswith("natsynth:"):
            md.texts[nm] = _text(m, i)
    r = _numeric(m, "natsynth:drive_range")
    if r is not None and r.size >= 2:
        md.drive_range = (float(r[0]), float(r[1]))
    md.unrepresented = md.texts.get("natsynth:unrepresented", "").split()
    md.length_unit = md.texts.get("natsynth:length_unit", "").strip()
    md.points = _tuple_names(m, "natsynth:points") or []
    md.drive_tuple = _tuple_names(m, "natsynth:drive") or []
    w = _tuple_names(m, "natsynth:wheel")
    if w and len(w) >= 2:
        md.wheel = (w[0], w[1], md.texts.get("natsynth:wheel", "").strip() or "auto")
    for nm, kind in md.texts.items():
        if nm.startswith("natsynth:output:"):
            md.outputs[nm[len("natsynth:output:"):]] = (kind.strip(), _tuple_names(m, nm) or [])
            frame = _numeric(m, nm)
            if kind.strip() == "angle" and frame is not None and frame.size == 6 and np.all(np.isfinite(frame)):
                md.output_frames[nm[len("natsynth:output:"):]] = (frame[:3], frame[3:])
    return md
