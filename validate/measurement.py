"""What a sweep measured: ``SweepMeasurement`` (status, arrays, tables) and the wheel quantities.

Kept apart from the sweep loop (``validate.sweep``) so the data, its status rules and its tables
(CSV, JSON, summary) can be read without the MuJoCo stepping machinery.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import mujoco
import numpy as np

from .curves import curves_text, write_curves
from .model import DriveJoint, output_lengths


def unrepresented_line(labels: list[str]) -> str:
    """The one line that says a measurement is of a model without some of its constraints."""
    return (f"MuJoCo does not enforce constraint(s) {', '.join(labels)} of the design "
            "(natsynth:unrepresented: exported with strict=False), so this sweep measures another mechanism")


class SweepWarning(UserWarning):
    """A sweep did not fully succeed (see ``SweepMeasurement.messages``)."""


class SweepFailure(RuntimeError):
    """Raised by ``sweep(..., strict=True)`` or ``SweepMeasurement.raise_if_failed()``."""



@dataclass(frozen=True)
class WheelSpec:
    """A wheel to measure: two sites on its spin axis.

    Attributes
    ----------
    centre : str
        Site at the wheel centre.
    axis_point : str
        Site on the spin axis, inboard of the centre; spin axis ``a = centre - axis_point``.
    side : {"left", "right", "auto"}
        Vehicle side (ISO 8855: left is y > 0). ``"auto"``: from the sign of the centre's y in
        the reference pose.
    """

    centre: str
    axis_point: str
    side: str = "auto"



@dataclass
class WheelMeasurement:
    """Wheel quantities along a sweep (ISO 8855: x forward, y left, z up).

    Attributes
    ----------
    side : str
        ``"left"`` or ``"right"``.
    camber_deg, toe_deg : (N,) arrays
        Absolute camber (+ = top outboard) and toe (+ = toe-in), deg.
    longitudinal, lateral, vertical : (N,) arrays
        Wheel-centre displacement from the reference pose along x, y, z (length unit). ``lateral`` is
        the plain y change (+ = towards the vehicle's left), for either side.
    reference_centre : (3,) array
        Wheel centre in the reference pose.
    reference_camber_deg, reference_toe_deg : float
        Camber and toe in the reference pose.
    """

    side: str
    camber_deg: np.ndarray
    toe_deg: np.ndarray
    longitudinal: np.ndarray
    lateral: np.ndarray
    vertical: np.ndarray
    reference_centre: np.ndarray
    reference_camber_deg: float
    reference_toe_deg: float


@dataclass
class SweepMeasurement:
    """The result of ``sweep``. Array axes: N sweep points, S sites.

    Attributes
    ----------
    source : str
        File path (or ``"<MjModel>"``) the model came from.
    drive : DriveJoint
        The resolved drive (joint, equality, kind, qpos0).
    values : (N,) array
        Commanded absolute drive values (rad for a hinge, length for a slide).
    drive_actual : (N,) array
        ``qpos`` of the drive joint after settling (absolute, same unit).
    reference : float
        Drive value of the reference pose (default the written pose, ``qpos0``).
    sites : list[str]
        Measured sites; ``paths[:, j]`` belongs to ``sites[j]``.
    paths : (N, S, 3) array
        Site positions ``site_xpos`` (length unit).
    reference_positions : (S, 3) array
        Site positions in the reference pose.
    angles : dict[str, np.ndarray]
        Planar angle of each requested segment (deg, from +x, unwrapped).
    angle_segments : dict[str, tuple[str, str]]
        The (from, to) sites of each angle.
    wheel : WheelMeasurement or None
    settled : (N,) bool array
    steps : (N,) int array
        ``mj_step`` calls used per point.
    eq_violation : (N,) array
        Largest ``|efc_pos|`` over the equality rows other than the drive's (loop closures, rods),
        at the final state (length or rad).
    drive_error : (N,) array
        ``drive_actual - values``.
    branch_jumps : list[int]
        Point indices reached by a discontinuous step.
    messages : list[str]
        One line per problem; empty when ``ok``.
    qpos : (N, nq) array
        Full settled configuration per point.
    elapsed_s : float
        Wall time of the sweep loop (excluding load and reference), s.
    unrepresented : list[str]
        Constraints the model lists in ``natsynth:unrepresented`` (MuJoCo does not enforce them).
    allow_unrepresented : bool
        The caller accepted measuring without them: they are then a loud line in ``notices``
        instead of a failure.
    notices : list[str]
        Warnings that do not fail the measurement (each one line, printed by ``summary``).
    """

    source: str
    drive: DriveJoint
    values: np.ndarray
    drive_actual: np.ndarray
    reference: float
    sites: list[str]
    paths: np.ndarray
    reference_positions: np.ndarray
    angles: dict[str, np.ndarray]
    angle_segments: dict[str, tuple[str, str]]
    wheel: WheelMeasurement | None
    settled: np.ndarray
    steps: np.ndarray
    eq_violation: np.ndarray
    drive_error: np.ndarray
    branch_jumps: list[int]
    messages: list[str]
    qpos: np.ndarray
    elapsed_s: float
    reference_steps: int = 0
    approach_steps: int = 0
    options: dict = field(default_factory=dict)
    mujoco_version: str = mujoco.__version__
    unrepresented: list[str] = field(default_factory=list)
    allow_unrepresented: bool = False
    notices: list[str] = field(default_factory=list)
    #: the file's length unit (``natsynth:length_unit``; "" when it states none)
    length_unit: str = ""
    #: (N,) False for a station beyond a limit position the sweep met (never reached, nan state);
    #: None: every station was tried
    reached: np.ndarray | None = None

    # ---- status ------------------------------------------------------------------------------
    @property
    def ok(self) -> bool:
        """True when every point settled to a finite state, the drive followed, no branch jump was
        seen and MuJoCo enforces every constraint of the design (or ``allow_unrepresented``)."""
        return not self.messages and (self.allow_unrepresented or not self.unrepresented)

    @property
    def points_per_s(self) -> float:
        """Sweep throughput, points per second of ``elapsed_s``."""
        return len(self.values) / self.elapsed_s if self.elapsed_s > 0 else math.inf

    def raise_if_failed(self) -> None:
        """Raise ``SweepFailure`` listing every problem, if there is any."""
        if not self.ok:
            msgs = self.messages or [unrepresented_line(self.unrepresented)]
            raise SweepFailure(f"MuJoCo sweep of {self.source} failed:\n  " + "\n  ".join(msgs))

    def path(self, site: str) -> np.ndarray:
        """(N, 3) positions of ``site`` (length unit)."""
        return self.paths[:, self.sites.index(site)]

    # ---- tables --------------------------------------------------------------------------------
    def curves(self, length_scale: float | None = None, length_unit: str | None = None) -> dict[str, np.ndarray]:
        """Named curves, abscissa first, with the unit in each name (``camber_deg``).

        Parameters
        ----------
        length_scale, length_unit : float, str
            Lengths are multiplied by ``length_scale`` and suffixed ``_<length_unit>``. Default:
            from the file's ``natsynth:length_unit`` (m → ×1000, ``_mm``); a file that states
            no unit is reported as it is, suffixed ``_u`` (never assumed to be metres).

        Returns
        -------
        dict[str, (N,) array]
            With a wheel: ``travel_<u>`` (commanded drive minus reference), ``camber_deg``,
            ``toe_deg``, ``lateral_<u>``, ``longitudinal_<u>``, ``vertical_<u>``; otherwise
            ``drive_deg`` / ``drive_<u>`` (absolute command). Then angles ``<name>_deg``, the
            measured drive ``drive_actual_*`` and every site's ``<site>_x_<u>``, ``_y_``, ``_z_``.
        """
        s, u = output_lengths(self.length_unit)
        s = s if length_scale is None else length_scale
        u = u if length_unit is None else length_unit
        hinge = self.drive.kind == "hinge"
        out: dict[str, np.ndarray] = {}
        if self.wheel is not None and not hinge:
            out[f"travel_{u}"] = (self.values - self.reference) * s
        elif hinge:
            out["drive_deg"] = np.degrees(self.values)
        else:
            out[f"drive_{u}"] = self.values * s
        if self.wheel is not None:
            w = self.wheel
            if hinge:
                out[f"vertical_{u}"] = w.vertical * s
            out["camber_deg"] = w.camber_deg
            out["toe_deg"] = w.toe_deg
            out[f"lateral_{u}"] = w.lateral * s
            out[f"longitudinal_{u}"] = w.longitudinal * s
            if not hinge:
                out[f"vertical_{u}"] = w.vertical * s
        for name, a in self.angles.items():
            out[f"{name}_deg"] = a
        out["drive_actual_deg" if hinge else f"drive_actual_{u}"] = (
            np.degrees(self.drive_actual) if hinge else self.drive_actual * s)
        for j, nm in enumerate(self.sites):
            for k, ax in enumerate("xyz"):
                out[f"{nm}_{ax}_{u}"] = self.paths[:, j, k] * s
        return out

    def _columns(self, length_scale: float | None, length_unit: str | None,
                 columns: list[str] | None) -> dict[str, np.ndarray]:
        c = self.curves(length_scale, length_unit)
        if columns is not None:
            missing = [k for k in columns if k not in c]
            if missing:
                raise ValueError(f"columns {missing} are not measured (have {list(c)[:8]}...)")
            c = {k: c[k] for k in columns}
        # a station that did not settle (or lies beyond a limit position) is no measurement: a
        # table has the settled rows only, so no CSV carries a guess as a curve point
        keep = np.asarray(self.settled, bool)
        return c if keep.all() else {k: v[keep] for k, v in c.items()}

    def csv_text(self, length_scale: float | None = None, length_unit: str | None = None,
                 columns: list[str] | None = None) -> str:
        """``curves()`` (or the chosen ``columns``) of the settled stations as golden-style CSV text
        (header row first, no comment line); ``to_csv`` writes it with its provenance sidecar."""
        return curves_text(self._columns(length_scale, length_unit, columns))

    def to_csv(self, path: str | os.PathLike, length_scale: float | None = None, length_unit: str | None = None,
               columns: list[str] | None = None, provenance: dict | None = None) -> None:
        """Write ``csv_text()`` to ``path`` atomically (an interrupted write keeps the old file), and
        the sidecar ``path.json``: ``provenance`` (the caller's versions and input SHA-256) and this
        sweep's own line (``provenance()``: source, drive, MuJoCo version, status) as ``about``."""
        write_curves(path, self._columns(length_scale, length_unit, columns), provenance=provenance,
                     about=f"natsynth validate curves; {self.provenance()}")

    def provenance(self) -> str:
        """One line: source, drive, MuJoCo version, status."""
        return (f"source={self.source}; drive={self.drive.equality}/{self.drive.joint} ({self.drive.kind}); "
                f"points={len(self.values)}; mujoco={self.mujoco_version}; ok={self.ok}; "
                f"max_eq_violation={float(np.max(self.eq_violation, initial=0.0)):.3g}")

    def to_dict(self) -> dict:
        """JSON-able summary and arrays (model units: rad, length)."""
        d = {
            "source": self.source,
            "mujoco_version": self.mujoco_version,
            "ok": self.ok,
            "messages": list(self.messages),
            "notices": list(self.notices),
            "unrepresented": list(self.unrepresented),
            "allow_unrepresented": self.allow_unrepresented,
            "drive": {"joint": self.drive.joint, "equality": self.drive.equality, "kind": self.drive.kind,
                      "qpos0": self.drive.qpos0, "equality_added": self.drive.added},
            "reference": self.reference,
            "values": self.values.tolist(),
            "drive_actual": self.drive_actual.tolist(),
            "drive_error": self.drive_error.tolist(),
            "settled": self.settled.tolist(),
            "reached": (np.ones(len(self.values), bool) if self.reached is None else self.reached).tolist(),
            "steps": self.steps.tolist(),
            "eq_violation": self.eq_violation.tolist(),
            "max_eq_violation": float(np.max(self.eq_violation, initial=0.0)),
            "branch_jumps": list(self.branch_jumps),
            "sites": list(self.sites),
            "paths": {nm: self.paths[:, j].tolist() for j, nm in enumerate(self.sites)},
            "angles_deg": {k: v.tolist() for k, v in self.angles.items()},
            "angle_segments": {k: list(v) for k, v in self.angle_segments.items()},
            "elapsed_s": self.elapsed_s,
            "points_per_s": self.points_per_s,
            "reference_steps": self.reference_steps,
            "approach_steps": self.approach_steps,
            "options": self.options,
        }
        if self.wheel is not None:
            w = self.wheel
            d["wheel"] = {"side": w.side, "camber_deg": w.camber_deg.tolist(), "toe_deg": w.toe_deg.tolist(),
                          "longitudinal": w.longitudinal.tolist(), "lateral": w.lateral.tolist(),
                          "vertical": w.vertical.tolist(), "reference_centre": w.reference_centre.tolist(),
                          "reference_camber_deg": w.reference_camber_deg,
                          "reference_toe_deg": w.reference_toe_deg}
        return _jsonable(d)

    def summary(self) -> str:
        """A few readable lines: status, steps, residuals, throughput."""
        n = len(self.values)
        lines = [f"{'OK' if self.ok else 'FAILED'}: {n} points of {self.drive.joint} ({self.drive.kind}) "
                 f"in {self.elapsed_s * 1e3:.2f} ms ({self.points_per_s:,.0f} points/s)",
                 f"  steps/point min {self.steps.min() if n else 0} median "
                 f"{float(np.median(self.steps)) if n else 0:g} max {self.steps.max() if n else 0}; "
                 f"max equality violation {float(np.max(self.eq_violation, initial=0)):.2e}; "
                 f"max |drive error| {float(np.max(np.abs(self.drive_error), initial=0)):.2e}"]
        lines += [f"  {m}" for m in self.notices]
        lines += [f"  {m}" for m in self.messages[:20]]
        if len(self.messages) > 20:
            lines.append(f"  ... {len(self.messages) - 20} more")
        return "\n".join(lines)



def _jsonable(x):
    """Plain JSON types; NaN/inf (not JSON) become None."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    return x



__all__ = ["SweepFailure", "SweepMeasurement", "SweepWarning", "WheelMeasurement", "WheelSpec"]
