"""Golden regression: compare measured curves with a golden curve file, or re-sweep a model at a
golden file's abscissa (``regress``).

This is the only module that needs both a curve file (``curves``) and a sweep (``sweep``); keeping
it apart is what keeps ``curves`` and ``sweep`` free of each other (no import cycle).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np

from .curves import CurveFileError, Curves, read_curves
from .model import output_lengths
from .sweep import Sweeper
from .tables import column_name


class ToleranceError(ValueError):
    """A tolerance is not a finite non-negative number, or names a quantity the golden file lacks."""


@dataclass
class QuantityDiff:
    """Comparison of one quantity against its golden curve.

    Attributes
    ----------
    name : str
        Column name (unit included).
    tolerance : float
        Allowed ``|measured - golden|`` in the column's unit.
    max_abs_diff : float
        Largest ``|Δ|`` (NaN counts as infinite).
    at : float
        Abscissa value where it occurs.
    golden, measured : float
        Values there.
    n_over : int
        Points over tolerance.
    passed : bool
    problem : str
        Set when the quantity could not be compared (missing column, ...).
    """

    name: str
    tolerance: float
    max_abs_diff: float = float("nan")
    at: float = float("nan")
    golden: float = float("nan")
    measured: float = float("nan")
    n_over: int = 0
    passed: bool = False
    problem: str = ""
    rows: list[tuple[float, float, float]] = field(default_factory=list)


@dataclass
class RegressionReport:
    """Result of ``compare_to_golden``.

    Attributes
    ----------
    golden_path : str
    abscissa : str
        Name of the abscissa column.
    quantities : list[QuantityDiff]
    problems : list[str]
        Problems that fail the report by themselves (unsettled sweep, abscissa mismatch, ...).
    interpolated : bool
        True when the measured curves were interpolated onto the golden abscissa.
    notices : list[str]
        Loud warnings that do not fail the report (e.g. an allowed unrepresented constraint).
    """

    golden_path: str
    abscissa: str
    quantities: list[QuantityDiff]
    problems: list[str] = field(default_factory=list)
    interpolated: bool = False
    n_points: int = 0
    measurement: object | None = field(default=None, repr=False)
    notices: list[str] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        """True when at least one quantity was compared, every compared quantity is within
        tolerance and there is no problem (nothing compared is not a pass)."""
        return not self.problems and bool(self.quantities) and all(q.passed for q in self.quantities)

    @property
    def ok(self) -> bool:
        """Alias of ``passed``."""
        return self.passed

    def __bool__(self) -> bool:
        return self.passed

    def failed(self) -> list[QuantityDiff]:
        """The quantities that did not pass."""
        return [q for q in self.quantities if not q.passed]

    def to_dict(self) -> dict:
        """JSON-able form (NaN as None)."""
        def f(x: float) -> float | None:
            return None if not np.isfinite(x) else float(x)
        return {"golden": self.golden_path, "abscissa": self.abscissa, "passed": self.passed,
                "problems": list(self.problems), "notices": list(self.notices),
                "interpolated": self.interpolated, "n_points": self.n_points,
                "quantities": [{"name": q.name, "tolerance": q.tolerance, "max_abs_diff": f(q.max_abs_diff),
                                "at": f(q.at), "golden": f(q.golden), "measured": f(q.measured),
                                "n_over": q.n_over, "passed": q.passed, "problem": q.problem}
                               for q in self.quantities]}

    def text(self, max_rows: int = 8) -> str:
        """A readable report: one line per quantity, then the worst rows of each failing one."""
        nf = len(self.failed())
        status = "PASS" if self.passed else f"FAIL ({nf} of {len(self.quantities)} quantities"
        if not self.passed:
            status += f", {len(self.problems)} problem(s))" if self.problems else ")"
        out = [f"golden regression {status} against {self.golden_path}",
               f"  abscissa {self.abscissa}: {self.n_points} golden points"
               + (" (measured curves interpolated onto them)" if self.interpolated else "")]
        out += [f"  {n}" for n in self.notices]
        out += [f"  problem: {p}" for p in self.problems]
        w = max([len(q.name) for q in self.quantities] + [8])
        out.append(f"  {'quantity':<{w}}  {'tol':>9}  {'max|Δ|':>11}  {'at ' + self.abscissa:>16}  "
                   f"{'golden':>13}  {'measured':>13}  result")
        for q in self.quantities:
            if q.problem:
                out.append(f"  {q.name:<{w}}  {q.tolerance:>9.3g}  {'':>11}  {'':>16}  {'':>13}  {'':>13}  "
                           f"FAIL: {q.problem}")
                continue
            res = "pass" if q.passed else f"FAIL ({q.n_over} point{'s' if q.n_over != 1 else ''} over)"
            out.append(f"  {q.name:<{w}}  {q.tolerance:>9.3g}  {q.max_abs_diff:>11.4g}  {q.at:>16.6g}  "
                       f"{q.golden:>13.6g}  {q.measured:>13.6g}  {res}")
        for q in self.failed():
            if not q.rows:
                continue
            out.append(f"  --- {q.name}: worst points over tolerance {q.tolerance:g} ---")
            out.append(f"    {self.abscissa:>14}  {'golden':>14}  {'measured':>14}  {'Δ':>12}")
            for x, g, mv in q.rows[:max_rows]:
                out.append(f"    {x:>14.6g}  {g:>14.8g}  {mv:>14.8g}  {mv - g:>+12.4g}")
            if len(q.rows) > max_rows:
                out.append(f"    ... {len(q.rows) - max_rows} more")
        return "\n".join(out)

    def __str__(self) -> str:
        return self.text()


def _measured_columns(measurement, length_scale: float, length_unit: str) -> tuple[dict, list[str]]:
    """Curves and status problems of whatever was passed as the measurement."""
    problems: list[str] = []
    if isinstance(measurement, Curves):
        return measurement.columns, problems
    if isinstance(measurement, dict):
        return measurement, problems
    if isinstance(measurement, (str, os.PathLike)):
        return read_curves(measurement).columns, problems
    # a SweepMeasurement (duck-typed: curves() and messages)
    # named as a golden written by the one CSV writer names them (a site "a,b" is column "a%2Cb_x_mm")
    cols = {column_name(k): v for k, v in measurement.curves(length_scale, length_unit).items()}
    problems += [f"sweep: {m}" for m in getattr(measurement, "messages", [])]
    if not problems and not getattr(measurement, "ok", True):
        problems.append("sweep: not ok")
    return cols, problems


def check_tolerances(tolerances: dict[str, float], gold: Curves, where: str = "") -> dict[str, float]:
    """``tolerances`` as floats, or ``ToleranceError`` (one line) for a key that is not a compared
    column of ``gold`` (nor ``"*"``) or a value that is not a finite number >= 0.

    A NaN tolerance would make every ``|Δ| > tol`` false, i.e. a silent pass of any curve.
    """
    pre = f"{where}: " if where else ""
    out: dict[str, float] = {}
    for k, v in tolerances.items():
        if k != "*" and k not in gold.columns:
            have = ", ".join(c for c in gold.columns if c != gold.abscissa) or "none"
            raise ToleranceError(f"{pre}tolerance for {k!r}: not a column of the golden file "
                                 f"(compared quantities: {have})")
        if k == gold.abscissa:
            raise ToleranceError(f"{pre}tolerance for {k!r}: that is the abscissa, not a compared quantity")
        try:
            t = float(v)
        except (TypeError, ValueError):
            raise ToleranceError(f"{pre}tolerance for {k!r}: {v!r} is not a number") from None
        if not math.isfinite(t) or t < 0:
            raise ToleranceError(f"{pre}tolerance for {k!r}: {v!r} must be a finite number >= 0")
        out[k] = t
    return out


def compare_to_golden(measurement, golden_csv: str | os.PathLike, tolerances: dict[str, float],
                      length_scale: float | None = None, length_unit: str | None = None) -> RegressionReport:
    """Compare measured curves with a golden CSV, quantity by quantity.

    Parameters
    ----------
    measurement : SweepMeasurement, Curves, dict or path
        The new curves. A ``SweepMeasurement`` that did not settle, or jumped branch, fails the
        report whatever the numbers say.
    golden_csv : path
        Golden file; its first column is the abscissa and must also be a measured column.
    tolerances : dict[str, float]
        Column name -> allowed ``|Δ|`` in that column's unit (e.g. ``{"camber_deg": 1e-3}``).
        Key ``"*"`` gives a default for every other common column. Columns without a tolerance
        are not compared; a report that compares nothing fails. A key that is not a golden
        column, or a value that is not finite and >= 0, raises ``ToleranceError``.
    length_scale, length_unit : float, str
        Passed to ``SweepMeasurement.curves`` (default: m reported in mm).

    Returns
    -------
    RegressionReport
        Per quantity: max ``|Δ|``, the abscissa value where it occurs, golden and measured values,
        points over tolerance, pass/fail. Measured curves are interpolated onto the golden
        abscissa when the grids differ.
    """
    gold = read_curves(golden_csv)
    tolerances = check_tolerances(tolerances, gold, os.fspath(golden_csv))
    return _compare(measurement, gold, os.fspath(golden_csv), tolerances, length_scale, length_unit)


def _compare(measurement, gold: Curves, golden_path: str, tolerances: dict[str, float],
             length_scale: float, length_unit: str) -> RegressionReport:
    meas, problems = _measured_columns(measurement, length_scale, length_unit)
    xa = gold.abscissa
    xg = gold[xa]
    rep = RegressionReport(golden_path=golden_path, abscissa=xa, quantities=[], problems=problems,
                           n_points=len(xg), notices=list(getattr(measurement, "notices", [])))
    names = [k for k in tolerances if k != "*"]
    if "*" in tolerances:
        names += [k for k in gold.columns if k != xa and k in meas and k not in names]
    if not names:
        rep.problems.append(f"no quantity compared: the golden file has {len(gold.columns) - 1} column(s) "
                            f"besides its abscissa {xa}"
                            + ("" if len(gold.columns) > 1 else " (a golden needs at least one measured curve)"))
    if xa not in meas:
        rep.problems.append(f"the measurement has no abscissa column {xa!r} (has {list(meas)[:6]}...)")
        rep.quantities = [QuantityDiff(k, float(tolerances.get(k, tolerances.get("*", 0.0))),
                                       problem="not compared (no abscissa)") for k in names]
        return rep
    xm = np.asarray(meas[xa], float)
    atol = 1e-9 * max(1.0, float(np.max(np.abs(xg)))) if xg.size else 0.0
    same = xm.shape == xg.shape and np.allclose(xm, xg, rtol=0, atol=atol)
    order = np.argsort(xm)
    if not same:
        rep.interpolated = True
        lo, hi = float(xm.min()), float(xm.max())
        outside = (xg < lo - 1e-12) | (xg > hi + 1e-12)
        if outside.any():
            rep.problems.append(f"{int(outside.sum())} golden points lie outside the measured range "
                                f"{xa} ∈ [{lo:g}, {hi:g}]")
    for k in names:
        tol = float(tolerances.get(k, tolerances.get("*", 0.0)))
        q = QuantityDiff(k, tol)
        rep.quantities.append(q)
        if k not in gold:
            q.problem = "not in the golden file"
            continue
        if k not in meas:
            q.problem = "not measured"
            continue
        ym = np.asarray(meas[k], float)
        if not same:
            ym = np.interp(xg, xm[order], ym[order], left=np.nan, right=np.nan)
        yg = gold[k]
        diff = np.abs(ym - yg)
        # a NaN on either side is an infinite difference, never a silent pass
        diff = np.where(np.isnan(diff) & ~(np.isnan(ym) & np.isnan(yg)), np.inf, diff)
        diff = np.nan_to_num(diff, nan=0.0)
        j = int(np.argmax(diff))
        q.max_abs_diff, q.at, q.golden, q.measured = float(diff[j]), float(xg[j]), float(yg[j]), float(ym[j])
        over = np.flatnonzero(diff > tol)
        q.n_over = int(over.size)
        q.passed = q.n_over == 0
        worst = over[np.argsort(-diff[over])]
        q.rows = [(float(xg[i]), float(yg[i]), float(ym[i])) for i in worst]
    return rep


def assert_matches_golden(measurement, golden_csv: str | os.PathLike, tolerances: dict[str, float],
                          length_scale: float | None = None, length_unit: str | None = None) -> RegressionReport:
    """pytest helper: ``compare_to_golden`` and raise ``AssertionError(report.text())`` on failure.

    Returns
    -------
    RegressionReport
        The passing report.
    """
    rep = compare_to_golden(measurement, golden_csv, tolerances, length_scale, length_unit)
    if not rep.passed:
        raise AssertionError("\n" + rep.text())
    return rep


#: Default tolerance per unit suffix of a column name (used when ``regress`` gets no tolerances):
#: far above MuJoCo's settling residual (~1e-13) and far below anything a design review notices.
DEFAULT_TOLERANCES: dict[str, float] = {"deg": 1e-6, "mm": 1e-6, "m": 1e-9, "rad": 1e-8}
DEFAULT_TOLERANCE = 1e-9


def default_tolerances(columns: list[str]) -> dict[str, float]:
    """Tolerance for each column from its unit suffix (``camber_deg`` -> ``DEFAULT_TOLERANCES['deg']``)."""
    return {c: DEFAULT_TOLERANCES.get(c.rsplit("_", 1)[-1], DEFAULT_TOLERANCE) for c in columns}


#: Most golden rows ``regress`` re-sweeps (each is a MuJoCo settle): bounds the time of a bad input.
MAX_GOLDEN_POINTS = 100_000


def regress(model, golden_csv: str | os.PathLike, tolerances: dict[str, float] | None = None, *,
            drive: str | None = None, sites: list[str] | None = None, wheel=None, angles=None,
            settle=None, length_scale: float | None = None, length_unit: str | None = None,
            allow_unrepresented: bool = False) -> RegressionReport:
    """Re-measure ``model`` in MuJoCo at the golden file's abscissa and compare.

    Parameters
    ----------
    model : path or MjModel
        The MJCF to sweep (see ``validate.sweep``).
    golden_csv : path
        Golden curves; the abscissa (first column) sets the drive values: ``drive_deg`` (absolute
        hinge angle), ``drive_<unit>`` (absolute slide value) or ``travel_<unit>`` (slide value
        relative to the reference/design pose).
    tolerances : dict, optional
        As for ``compare_to_golden``; default: every golden column, by unit
        (``DEFAULT_TOLERANCES``).
    drive, sites, wheel, angles, settle, allow_unrepresented
        Passed to ``validate.Sweeper`` (a model with ``natsynth:unrepresented`` constraints fails
        the report unless ``allow_unrepresented``).
    length_scale, length_unit : float, str
        Length unit of the golden columns (default mm for a model in m).

    Returns
    -------
    RegressionReport
        With ``measurement`` set to the new ``SweepMeasurement``.

    Raises
    ------
    CurveFileError, ToleranceError, ModelError (all ValueError)
        A malformed golden file, tolerance or model (one line each), before any sweep.
    """
    where = os.fspath(golden_csv)
    gold = read_curves(golden_csv)
    xa = gold.abscissa
    x = gold[xa]
    # everything about the golden and the tolerances is checked before any sweep
    if len(x) > MAX_GOLDEN_POINTS:
        raise CurveFileError(f"{where}: {len(x)} rows, more than the {MAX_GOLDEN_POINTS} a regression re-sweeps")
    if tolerances is None:
        tolerances = default_tolerances([c for c in gold.columns if c != xa])
    tolerances = check_tolerances(tolerances, gold, where)
    sw = Sweeper(model, drive, sites, wheel, angles, settle=settle, allow_unrepresented=allow_unrepresented)
    # lengths in the unit the model file states (natsynth:length_unit), unless the caller says
    file_scale, file_unit = output_lengths(sw.metadata.length_unit)
    length_scale = file_scale if length_scale is None else length_scale
    length_unit = file_unit if length_unit is None else length_unit
    if xa not in ("drive_deg", f"drive_{length_unit}", f"travel_{length_unit}"):
        raise CurveFileError(f"{where}: abscissa {xa!r} is not drive_deg, drive_{length_unit} "
                               f"or travel_{length_unit}")
    if xa == "drive_deg":
        if sw.drive.kind != "hinge":
            raise CurveFileError(f"{where}: abscissa drive_deg, but the drive {sw.drive.joint!r} is a slide")
        values = np.radians(x)
    else:
        if sw.drive.kind != "slide":
            raise CurveFileError(f"{where}: abscissa {xa}, but the drive {sw.drive.joint!r} is a hinge "
                                   "(its golden abscissa is drive_deg)")
        values = x / length_scale + (sw.reference if xa.startswith("travel_") else 0.0)
    meas = sw.run(values, warn=False)
    rep = _compare(meas, gold, where, tolerances, length_scale, length_unit)
    rep.measurement = meas
    dr = sw.metadata.drive_range
    if dr is not None and np.all(np.isfinite(dr)):
        lo, hi = min(dr), max(dr)
        out = int(np.sum((values < lo - 1e-12) | (values > hi + 1e-12)))
        if out:
            # not a failure by itself (the range is the exporter's sweep, not a joint limit), but a
            # point that does not settle there is most likely why
            rep.notices.append(f"note: {out} of {len(values)} golden points lie outside the model's "
                               f"natsynth:drive_range [{lo:g}, {hi:g}] (drive values, model units)")
    return rep
