"""Loading an MJCF for validation: the one loader (``load_mjcf``), quasi-static options, the drive.

Nothing here knows about ``synth``: a model is an MJCF file (ours or a user's) or an ``MjModel``,
and everything is found by MuJoCo names. The natsynth naming and ``<custom>`` conventions are
those of ``docs/mjcf_conventions.md`` (format ``natsynth-mjcf 1``); a file without that metadata
works as long as the caller names the drive and the sites.
"""

from __future__ import annotations

import contextlib
import copy
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import mujoco
import numpy as np

from .files import check_regular_file
from .metadata import MM_PER_UNIT, Metadata, obj_name, output_lengths, read_metadata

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
class DriveJoint:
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



#: the options every load applies unless its caller keeps the file's own (``quasi_static=None``)
QUASI_STATIC = QuasiStatic()


@dataclass
class Loaded:
    """A private compiled copy of an MJCF and what is read off it once.

    Attributes
    ----------
    model : mujoco.MjModel
        Never the caller's object: a copy, with the quasi-static options applied when asked.
    metadata : Metadata
        The natsynth ``<custom>`` entries (empty for a file without them).
    label : str
        Names the source for provenance and messages: the file path, ``"<MjModel>"``,
        ``"<MjSpec>"`` or ``"<MJCF text>"``.
    warnings : list[str]
        MuJoCo's own warnings while parsing (e.g. "XML contains a 'NaN'"), one line each.
    """

    model: mujoco.MjModel
    metadata: Metadata
    label: str
    warnings: list[str] = field(default_factory=list)


def load_mjcf(source: str | os.PathLike | mujoco.MjModel | mujoco.MjSpec, *,
              quasi_static: QuasiStatic | None = QUASI_STATIC,
              edit: Callable[[mujoco.MjSpec], None] | None = None) -> Loaded:
    """The one way ``validate`` turns an MJCF into a model (sweeps, circuit traces, keyframes, metrics).

    A path is refused unless it is a regular readable file of at most ``MAX_MODEL_BYTES`` (checked
    on the open file before MuJoCo reads a byte); an ``MjModel`` is copied; ``edit`` changes the
    parsed spec before it is compiled (a path or an ``MjSpec``, which is copied first). Raises
    ``ModelError``: "not a loadable MJCF: ..." for a file MuJoCo cannot parse or compile; with
    ``edit``, MuJoCo's own one-line text for a spec the edit made uncompilable (the caller says
    what it added).
    """
    if isinstance(source, mujoco.MjModel):
        if edit is not None:
            raise ModelError("a compiled MjModel cannot be edited: pass the MJCF path or an MjSpec")
        return _loaded(copy.copy(source), "<MjModel>", [], quasi_static)
    if isinstance(source, mujoco.MjSpec):
        return _compiled(source if edit is None else source.copy(), "<MjSpec>", [], quasi_static, edit)
    label = os.fspath(source)
    check_input_file(label, MAX_MODEL_BYTES)
    with mujoco_warnings() as said:
        try:
            if edit is None:
                return _loaded(mujoco.MjModel.from_xml_path(label), label, said, quasi_static)
            spec = mujoco.MjSpec.from_file(label)
        except ValueError as e:  # MuJoCo's parse / compile errors
            raise ModelError(f"not a loadable MJCF: {one_line(e)}") from None
        return _compiled(spec, label, said, quasi_static, edit)


def load_mjcf_text(xml: str, *, quasi_static: QuasiStatic | None = QUASI_STATIC) -> Loaded:
    """``load_mjcf`` for MJCF text in memory (the exporter's own, before it is written)."""
    size = len(xml.encode("utf-8", "surrogatepass"))
    if size > MAX_MODEL_BYTES:
        raise ModelError(f"MJCF text of {size} bytes, more than the {MAX_MODEL_BYTES} validate reads")
    with mujoco_warnings() as said:
        try:
            return _loaded(mujoco.MjModel.from_xml_string(xml), "<MJCF text>", said, quasi_static)
        except ValueError as e:
            raise ModelError(f"not a loadable MJCF: {one_line(e)}") from None


def _compiled(spec: mujoco.MjSpec, label: str, said: list[str], quasi_static: QuasiStatic | None,
              edit: Callable[[mujoco.MjSpec], None] | None) -> Loaded:
    if edit is not None:
        edit(spec)
    try:
        m = spec.compile()
    except ValueError as e:
        raise ModelError(one_line(e) if edit is not None else f"not a loadable MJCF: {one_line(e)}") from None
    return _loaded(m, label, said, quasi_static)


def _loaded(m: mujoco.MjModel, label: str, said: list[str], quasi_static: QuasiStatic | None) -> Loaded:
    if quasi_static is not None:
        quasi_static.apply(m)
    return Loaded(m, read_metadata(m), label, [one_line(w) for w in said])


def load(source: str | os.PathLike | mujoco.MjModel | mujoco.MjSpec, drive: str | None,
         quasi_static: QuasiStatic | None) -> tuple[Loaded, DriveJoint]:
    """``load_mjcf`` and the drive resolved: a joint equality, or a bare joint given one.

    Parameters
    ----------
    source : path, MjModel or MjSpec
        An MJCF path, an already compiled model (copied, never modified) or a spec.
    drive : str or None
        Name of a joint equality (``type="joint"``, one joint) or of a hinge/slide joint. ``None``:
        the natsynth convention, equality ``drive`` (else a joint ``drive``).
    quasi_static : QuasiStatic or None
        Options applied to the private copy; ``None`` keeps the model's own options.

    Raises
    ------
    ModelError (a ValueError)
        If the file is not a regular readable file of at most ``MAX_MODEL_BYTES``, MuJoCo cannot
        load it, or the drive cannot be found or is not a hinge/slide; a ``ValueError`` for a bare
        joint of an ``MjModel`` (an equality can only be added when the XML or spec is available).
    """
    got = load_mjcf(source, quasi_static=quasi_static)
    d = resolve_drive(got.model, drive)
    if d is not None:
        return got, d
    jname = drive or "drive"
    if mujoco.mj_name2id(got.model, _OBJ.mjOBJ_JOINT, jname) < 0:
        raise ModelError(f"drive {jname!r}: no joint equality and no joint of that name "
                         "(name the input with --drive)")
    if isinstance(source, mujoco.MjModel):
        raise ValueError(f"drive joint {jname!r} has no joint equality holding it; pass the XML path "
                         "(validate then adds one) or add <equality><joint joint1=...>")

    def add_drive(spec: mujoco.MjSpec) -> None:
        spec.add_equality(name=DRIVE_EQ_ADDED, type=mujoco.mjtEq.mjEQ_JOINT, name1=jname)

    try:
        again = load_mjcf(source, quasi_static=quasi_static, edit=add_drive)
    except ModelError as e:
        raise ModelError(f"cannot add a joint equality on drive {jname!r}: {e}") from None
    d = resolve_drive(again.model, DRIVE_EQ_ADDED)
    assert d is not None
    d.added = True
    # the first parse's warnings: the second parse of the same file says the same
    return Loaded(again.model, again.metadata, again.label, got.warnings), d


def resolve_drive(m: mujoco.MjModel, name: str | None) -> DriveJoint | None:
    """The drive named ``name`` (``None``: ``drive``): ``None`` for a bare joint no equality holds."""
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
        raise ModelError(f"drive joint {obj_name(m, _OBJ.mjOBJ_JOINT, jid)!r} must be a hinge or a slide")
    qadr = int(m.jnt_qposadr[jid])
    return DriveJoint(joint=obj_name(m, _OBJ.mjOBJ_JOINT, jid), equality=obj_name(m, _OBJ.mjOBJ_EQUALITY, eq),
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
    return [n for n in (obj_name(m, _OBJ.mjOBJ_SITE, i) for i in range(m.nsite)) if n]


# MM_PER_UNIT, Metadata, output_lengths and read_metadata live in validate.metadata; importable
# from here as before
__all__ = ["DRIVE_EQ_ADDED", "MAX_MODEL_BYTES", "MM_PER_UNIT", "QUASI_STATIC", "DriveJoint", "Loaded", "Metadata",
           "ModelError", "QuasiStatic", "all_site_names", "check_input_file", "load", "load_mjcf", "load_mjcf_text",
           "mujoco_warnings", "one_line", "output_lengths", "read_metadata", "resolve_drive", "site_ids"]
