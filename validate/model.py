"""Loading an MJCF for validation: drive resolution, natsynth metadata, quasi-static options.

Nothing here knows about ``synth``: a model is an MJCF file (ours or a user's) or an ``MjModel``,
and everything is found by MuJoCo names. The natsynth naming and ``<custom>`` conventions are
those of ``docs/mjcf_conventions.md`` (format ``natsynth-mjcf 1``); a file without that metadata
works as long as the caller names the drive and the sites.
"""

from __future__ import annotations

import contextlib
import copy
import os
from collections.abc import Iterator
from dataclasses import dataclass, field

import mujoco
import numpy as np

from .files import check_regular_file

_OBJ = mujoco.mjtObj
DRIVE_EQ_ADDED = "validate:drive"   # name of the joint equality we add when the drive is a bare joint
#: Largest MJCF file ``validate`` parses: far above any mechanism (ours are a few kB), far below
#: what would exhaust memory when a device or a runaway generator is passed as the model.
MAX_MODEL_BYTES = 64 * 2**20


class ModelError(ValueError):
    """The model cannot be loaded or used (one line, no file prefix: callers add the file name)."""


def one_line(text: object) -> str:
    """MuJoCo's multi-line error texts as one line (``a; b; c``)."""
    return "; ".join(ln.strip() for ln in str(text).splitlines() if ln.strip())


def check_input_file(path: str | os.PathLike, max_bytes: int, what: str = "") -> None:
    """Refuse anything but an existing regular file of at most ``max_bytes``.

    A FIFO would block the reader forever and ``/dev/zero`` would be read until memory runs out,
    so the file type and size are checked on an open descriptor (which also proves it readable)
    before MuJoCo reads a byte. Raises ``ModelError``.
    """
    check_regular_file(path, max_bytes, what, ModelError)


@contextlib.contextmanager
def mujoco_warnings() -> Iterator[list[str]]:
    """Collect MuJoCo's own warnings instead of letting it print them on stderr.

    MuJoCo writes e.g. "XML contains a 'NaN'" straight to stderr, which would break the one-line
    error convention; the collected texts are reported by the caller where they matter.
    """
    got: list[str] = []
    old = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(got.append)
    try:
        yield got
    finally:
        mujoco.set_mju_user_warning(old)


@dataclass(frozen=True)
class QuasiStatic:
    """Solver options that make ``mj_step`` a quasi-static assembly solver.

    Applied to a private copy of the model (the caller's ``MjModel`` is never modified). The
    values are those measured in ``shared/docs/mujoco-notes.md``: with them 6-8 ``mj_step`` per
    drive value reach machine precision. None of them changes *where* a kinematic mechanism
    settles (there is no load: gravity, springs, actuators, contacts and friction loss are off, and
    damping acts only while moving); they only change how fast it gets there.

    Attributes
    ----------
    timestep : float
        s. Large on purpose: with the ``discrete`` integrator a step is nearly a Newton step.
    eq_solref, eq_solimp : tuple
        Written into every equality (stiff, almost hard constraints; ``refsafe`` is disabled so
        MuJoCo does not clamp the time constant to 2 timesteps).
    iterations, tolerance : int, float
        Newton constraint solver iterations and tolerance per step.
    """

    timestep: float = 0.01
    iterations: int = 50
    tolerance: float = 1e-12
    eq_solref: tuple[float, float] = (1e-4, 1.0)
    eq_solimp: tuple[float, float, float, float, float] = (0.99, 0.9999, 0.001, 0.5, 2.0)

    def apply(self, m: mujoco.MjModel) -> None:
        """Write the options into ``m`` in place (``m`` must be our private copy)."""
        m.opt.timestep = self.timestep
        m.opt.integrator = mujoco.mjtIntegrator.mjINT_DISCRETE
        m.opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
        m.opt.iterations = self.iterations
        m.opt.tolerance = self.tolerance
        m.opt.gravity[:] = 0.0
        dis = mujoco.mjtDisableBit
        # loads would make soft constraints sag (a kinematic answer must not depend on solref)
        m.opt.disableflags |= int(dis.mjDSBL_CONTACT | dis.mjDSBL_REFSAFE | dis.mjDSBL_ACTUATION
                                  | dis.mjDSBL_SPRING | dis.mjDSBL_FRICTIONLOSS | dis.mjDSBL_GRAVITY)
        if m.neq:
            m.eq_solref[:] = self.eq_solref
            m.eq_solimp[:] = self.eq_solimp


@dataclass
class Drive:
    """The resolved input: a hinge or slide joint held by a one-joint equality.

    Attributes
    ----------
    joint, equality : str
        MuJoCo names.
    joint_id, eq_id, qpos_adr, dof_adr : int
        Indices into the model arrays.
    kind : str
        ``"hinge"`` (values in rad) or ``"slide"`` (values in the model's length unit).
    qpos0 : float
        Value of the drive joint in the written (design) pose, rad or length. The equality target
        is relative to it: ``eq_data[eq_id, 0] = value - qpos0``.
    added : bool
        True when the file had no equality on the joint and ``validate`` added one.
    """

    joint: str
    equality: str
    joint_id: int
    eq_id: int
    qpos_adr: int
    dof_adr: int
    kind: str
    qpos0: float
    added: bool = False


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


def _name(m: mujoco.MjModel, obj: int, i: int) -> str:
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
    return [_name(m, int(m.tuple_objtype[k]), int(m.tuple_objid[k])) for k in range(a, a + n)]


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
        nm = _name(m, _OBJ.mjOBJ_TEXT, i)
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


def load(source: str | os.PathLike | mujoco.MjModel | mujoco.MjSpec, drive: str | None,
         quasi_static: QuasiStatic | None,
         warnings_out: list[str] | None = None) -> tuple[mujoco.MjModel, Drive, str]:
    """Load ``source`` into a private model and resolve the drive.

    Parameters
    ----------
    source : path, MjModel or MjSpec
        An MJCF path, an already compiled model (copied, never modified) or a spec.
    drive : str or None
        Name of a joint equality (``type="joint"``, one joint) or of a hinge/slide joint. ``None``:
        the natsynth convention, equality ``drive`` (else a joint ``drive``).
    quasi_static : QuasiStatic or None
        Options applied to the private copy; ``None`` keeps the model's own options.
    warnings_out : list, optional
        Receives MuJoCo's warnings while parsing (e.g. "XML contains a 'NaN'"), one line each.

    Returns
    -------
    (model, drive, label)
        ``label`` names the source for provenance (file path or ``"<MjModel>"``).

    Raises
    ------
    ModelError (a ValueError)
        If the file is not a regular readable file of at most ``MAX_MODEL_BYTES``, MuJoCo cannot
        load it, or the drive cannot be found, is not a hinge/slide, or is a bare joint of an ``MjModel``
        (an equality can only be added when the XML or spec is available).
    """
    spec: mujoco.MjSpec | None = None
    if isinstance(source, mujoco.MjModel):
        m, label = copy.copy(source), "<MjModel>"
    elif isinstance(source, mujoco.MjSpec):
        spec, label = source, "<MjSpec>"
        m = spec.compile()
    else:
        label = os.fspath(source)
        check_input_file(label, MAX_MODEL_BYTES)
        with mujoco_warnings() as said:
            try:
                m = mujoco.MjModel.from_xml_path(label)
            except ValueError as e:  # MuJoCo's parse / compile errors
                raise ModelError(f"not a loadable MJCF: {one_line(e)}") from None
        if warnings_out is not None:
            warnings_out += [one_line(w) for w in said]
    d = _resolve_drive(m, drive)
    if d is None:
        # a bare joint: add a joint equality on it, which needs the spec
        jname = drive or "drive"
        if mujoco.mj_name2id(m, _OBJ.mjOBJ_JOINT, jname) < 0:
            raise ModelError(f"drive {jname!r}: no joint equality and no joint of that name "
                             "(name the input with --drive)")
        if spec is None:
            if isinstance(source, mujoco.MjModel):
                raise ValueError(f"drive joint {jname!r} has no joint equality holding it; pass the XML path "
                                 "(validate then adds one) or add <equality><joint joint1=...>")
            with mujoco_warnings():
                spec = mujoco.MjSpec.from_file(label)
        else:
            spec = spec.copy() if hasattr(spec, "copy") else spec
        spec.add_equality(name=DRIVE_EQ_ADDED, type=mujoco.mjtEq.mjEQ_JOINT, name1=jname)
        try:
            m = spec.compile()
        except ValueError as e:
            raise ModelError(f"cannot add a joint equality on drive {jname!r}: {one_line(e)}") from None
        d = _resolve_drive(m, DRIVE_EQ_ADDED)
        assert d is not None
        d.added = True
    if quasi_static is not None:
        quasi_static.apply(m)
    return m, d, label


def _resolve_drive(m: mujoco.MjModel, name: str | None) -> Drive | None:
    eq = -1
    names = [name] if name else ["drive"]
    for nm in names:
        eq = mujoco.mj_name2id(m, _OBJ.mjOBJ_EQUALITY, nm)
        if eq >= 0:
            break
    if eq >= 0:
        if m.eq_type[eq] != mujoco.mjtEq.mjEQ_JOINT or m.eq_obj2id[eq] >= 0:
            raise ModelError(f"equality {names[0]!r} is not a one-joint joint equality (name the input with --drive)")
        jid = int(m.eq_obj1id[eq])
    else:
        jid = mujoco.mj_name2id(m, _OBJ.mjOBJ_JOINT, names[0])
        if jid < 0:
            raise ModelError(f"drive {names[0]!r}: no equality or joint of that name (name the input with --drive)")
        cands = [i for i in range(m.neq) if m.eq_type[i] == mujoco.mjtEq.mjEQ_JOINT
                 and m.eq_obj1id[i] == jid and m.eq_obj2id[i] < 0]
        if not cands:
            return None
        eq = cands[0]
    jt = int(m.jnt_type[jid])
    kinds = {int(mujoco.mjtJoint.mjJNT_HINGE): "hinge", int(mujoco.mjtJoint.mjJNT_SLIDE): "slide"}
    if jt not in kinds:
        raise ModelError(f"drive joint {_name(m, _OBJ.mjOBJ_JOINT, jid)!r} must be a hinge or a slide")
    qadr = int(m.jnt_qposadr[jid])
    return Drive(joint=_name(m, _OBJ.mjOBJ_JOINT, jid), equality=_name(m, _OBJ.mjOBJ_EQUALITY, eq),
                 joint_id=jid, eq_id=int(eq), qpos_adr=qadr, dof_adr=int(m.jnt_dofadr[jid]),
                 kind=kinds[jt], qpos0=float(m.qpos0[qadr]))


def site_ids(m: mujoco.MjModel, names: list[str]) -> np.ndarray:
    """Site ids of ``names``; raises ``ValueError`` listing every unknown name."""
    ids = [mujoco.mj_name2id(m, _OBJ.mjOBJ_SITE, n) for n in names]
    bad = [n for n, i in zip(names, ids) if i < 0]
    if bad:
        raise ModelError(f"unknown site(s) {bad}; the model has {m.nsite} sites (choose them with --sites)")
    return np.array(ids, dtype=int)


def all_site_names(m: mujoco.MjModel) -> list[str]:
    """Every named site of ``m`` in id order."""
    return [n for n in (_name(m, _OBJ.mjOBJ_SITE, i) for i in range(m.nsite)) if n]
