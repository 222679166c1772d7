"""Prove a mechanism in MuJoCo: quasi-static drive sweeps measured from MuJoCo's own state.

``validate`` reads only an MJCF (ours or a user's) plus the names of the drive and of the sites to
measure; it never imports ``synth`` or ``mjcf_export``. Main entry points:

* ``sweep(model, drive=None, values=None, sites=None, wheel=None, angles=None) -> SweepMeasurement``
* ``compare_to_golden(measurement, golden_csv, tolerances) -> RegressionReport`` and
  ``assert_matches_golden`` (pytest), ``write_curves`` / ``read_curves`` for golden CSV files.

Conventions (ISO 8855 vehicle axes, x forward, y left, z up): camber > 0 = wheel top leans
outboard, toe > 0 = toe-in; see ``geometry.camber_toe_deg``.
"""

from .curves import (
    Curves,
    QuantityDiff,
    RegressionReport,
    assert_matches_golden,
    compare_to_golden,
    read_curves,
    write_curves,
)
from .geometry import camber_toe_deg, detect_branch_jumps, planar_angle_deg
from .model import Drive, QuasiStatic, read_metadata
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

__all__ = [
    "Curves", "Drive", "QuantityDiff", "QuasiStatic", "RegressionReport", "SettleOptions", "SweepFailure",
    "SweepMeasurement", "Sweeper", "SweepWarning", "WheelMeasurement", "WheelSpec", "assert_matches_golden",
    "camber_toe_deg", "compare_to_golden", "detect_branch_jumps", "planar_angle_deg", "read_curves",
    "read_metadata", "sweep", "write_curves",
]
