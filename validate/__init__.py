"""Prove a mechanism in MuJoCo: quasi-static drive sweeps measured from MuJoCo's own state.

``validate`` reads only an MJCF (ours or a user's) plus the names of the drive and of the sites to
measure; it never imports ``synth`` or ``mjcf_export``. Main entry points:

* ``sweep(model, drive=None, values=None, sites=None, wheel=None, angles=None, *, ...,
  allow_unrepresented=False) -> SweepMeasurement``
  (``Sweeper(model, ...).run(values)`` to sweep one model many times);
* ``compare_to_golden(measurement, golden_csv, tolerances) -> RegressionReport`` and
  ``assert_matches_golden`` (pytest), ``write_curves`` / ``read_curves`` for golden CSV files;
  ``regress(model, golden_csv, tolerances=None, allow_unrepresented=False)`` re-sweeps at the golden
  abscissa and compares; ``curves_text`` / ``SweepMeasurement.csv_text()`` give the CSV text for a
  caller's own atomic writer;
* ``write_table`` (:mod:`validate.tables`): natsynth's one CSV writer, header row first (any CSV
  reader's defaults read it), provenance in the sidecar ``<file>.csv.json`` (``read_sidecar``).

Verdicts are honest: a model whose ``natsynth:unrepresented`` lists constraints MuJoCo does not
enforce, or whose state goes non-finite, is never ``ok`` (``allow_unrepresented=True`` downgrades
the first to a warning); a regression that compares no quantity fails. Bad input (a file that is
not a regular MJCF / curve file, an unknown drive or site, a NaN tolerance) raises a ``ValueError``
subclass (``ModelError``, ``CurveFileError``, ``ToleranceError``) whose text is one line.

Example::

    m = validate.sweep("out/five_link.xml")          # drive, range, wheel from natsynth metadata
    m.raise_if_failed()                               # unsettled point / branch jump -> SweepFailure
    m.to_csv("out/curves.csv", columns=["travel_mm", "camber_deg", "toe_deg", "lateral_mm"])
    validate.assert_matches_golden(m, "tests/golden/five_link.csv", {"camber_deg": 1e-4})

Units: drive values are absolute ``qpos`` of the drive joint (rad for a hinge, the model's length
unit for a slide); positions are the model's length unit; ``curves()`` / CSV report lengths in mm
(model in m) and angles in degrees.

Conventions (ISO 8855 vehicle axes: x forward, y left, z up; spin axis ``a = centre - axis_point``
pointing outboard):

* camber > 0 when the top of the wheel leans outboard: ``atan2(-a_z, hypot(a_x, a_y))``, the same
  formula for a left and a right wheel (leaning the top outboard tilts the outboard axis down);
* toe > 0 for toe-in (front of the wheel towards the vehicle centre): ``atan2(a_x, a_y)`` on the
  left, ``atan2(a_x, -a_y)`` on the right (toe-in turns the outboard axis forward on both sides);
* wheel-centre ``longitudinal`` / ``lateral`` / ``vertical`` are plain x / y / z changes from the
  reference pose (the written design pose unless ``reference=`` is given), for either side;
* planar angles are of the segment from -> to, from +x towards +y, unwrapped along the sweep.
"""

from .curves import CurveFileError, Curves, curves_text, read_curves, write_curves
from .geometry import camber_toe_deg, detect_branch_jumps, planar_angle_deg
from .model import DriveJoint, ModelError, QuasiStatic, read_metadata
from .sweep import (
    SettleOptions,
    Sweeper,
    SweepFailure,
    SweepMeasurement,
    SweepWarning,
    WheelMeasurement,
    WheelSpec,
    sweep,
)
from .tables import read_sidecar, write_table

__all__ = [
    "DEFAULT_TOLERANCES", "CurveFileError", "Curves", "DriveJoint", "ModelError", "QuantityDiff", "ToleranceError",
    "curves_text", "QuasiStatic", "RegressionReport",
    "SettleOptions", "SweepFailure", "SweepMeasurement", "SweepWarning", "Sweeper", "WheelMeasurement",
    "WheelSpec", "assert_matches_golden", "camber_toe_deg", "compare_to_golden", "detect_branch_jumps",
    "planar_angle_deg", "read_curves", "read_metadata", "read_sidecar", "regress", "sweep", "write_curves",
    "write_table",
]

#: the golden-file comparison (:mod:`validate.regression`), imported on first use: a sweep that
#: compares with no golden file (every ``natsynth run``) does not load it (~5-10 ms)
_REGRESSION = ("DEFAULT_TOLERANCES", "QuantityDiff", "RegressionReport", "ToleranceError", "assert_matches_golden",
               "compare_to_golden", "regress")


def __getattr__(name: str):
    if name in _REGRESSION:
        from . import regression

        return getattr(regression, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
