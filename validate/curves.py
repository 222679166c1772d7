"""Golden curve files and regression comparison.

A curve file is CSV: optional ``#`` comment lines (provenance), one header row of quantity names
with the unit as the last ``_`` part (``travel_mm,camber_deg,toe_deg,lateral_mm``), then one row
per sweep point. The first column is the abscissa (the drive value or wheel travel). Numbers are
written with 15 significant digits so that a round trip is exact to ~1e-15 relative.
"""

from __future__ import annotations

import csv
import datetime as _dt
import io
import os
from dataclasses import dataclass, field

import numpy as np


@dataclass
class Curves:
    """Columns read from (or to be written to) a curve file.

    Attributes
    ----------
    columns : dict[str, np.ndarray]
        Quantity name (with unit suffix) -> (N,) values, in file order; the first is the abscissa.
    comments : list[str]
        The ``#`` lines without the leading ``#`` and space.
    """

    columns: dict[str, np.ndarray]
    comments: list[str] = field(default_factory=list)

    @property
    def abscissa(self) -> str:
        """Name of the first column."""
        return next(iter(self.columns))

    def __getitem__(self, k: str) -> np.ndarray:
        return self.columns[k]

    def __contains__(self, k: object) -> bool:
        return k in self.columns

    def __len__(self) -> int:
        return len(self.columns[self.abscissa]) if self.columns else 0


def write_curves(path: str | os.PathLike, curves: dict[str, np.ndarray] | Curves,
                 provenance: str | None = None, comments: list[str] | None = None) -> None:
    """Write curves as CSV with a provenance comment header.

    Parameters
    ----------
    path : path
        Output file (parent directories are created).
    curves : dict or Curves
        Name -> (N,) array, abscissa first; all of one length.
    provenance : str, optional
        Written as ``# natsynth validate curves; <provenance>; written <UTC time>``.
    comments : list[str], optional
        More ``#`` lines.
    """
    cols = curves.columns if isinstance(curves, Curves) else curves
    if not cols:
        raise ValueError("no columns to write")
    arrs = {k: np.asarray(v, float).ravel() for k, v in cols.items()}
    n = {a.size for a in arrs.values()}
    if len(n) != 1:
        raise ValueError(f"columns of different lengths: { {k: a.size for k, a in arrs.items()} }")
    for k in arrs:
        if "," in k or k.startswith("#"):
            raise ValueError(f"bad column name {k!r}")
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    head = [f"natsynth validate curves; {provenance or 'no provenance'}; written {stamp}"]
    head += list(comments or [])
    with open(path, "w", newline="") as f:
        for c in head:
            f.write(f"# {c}\n")
        w = csv.writer(f, lineterminator="\n")
        w.writerow(list(arrs))
        for row in np.column_stack(list(arrs.values())):
            w.writerow([f"{x:.15g}" for x in row])


def read_curves(path: str | os.PathLike) -> Curves:
    """Read a curve CSV written by ``write_curves`` (or any CSV with one header row).

    Returns
    -------
    Curves
        Empty cells and ``nan`` read as NaN.
    """
    with open(path, newline="") as f:
        text = f.read()
    comments, body = [], []
    for line in text.splitlines():
        if line.startswith("#"):
            comments.append(line[1:].strip())
        elif line.strip():
            body.append(line)
    rows = list(csv.reader(io.StringIO("\n".join(body))))
    if not rows:
        raise ValueError(f"{path}: no header row")
    head = [h.strip() for h in rows[0]]
    data = np.array([[float(x) if x.strip() else np.nan for x in r] for r in rows[1:]], float)
    data = data.reshape(len(rows) - 1, len(head))
    return Curves({h: data[:, j] for j, h in enumerate(head)}, comments)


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
    """

    golden_path: str
    abscissa: str
    quantities: list[QuantityDiff]
    problems: list[str] = field(default_factory=list)
    interpolated: bool = False
    n_points: int = 0
    measurement: object | None = field(default=None, repr=False)

    @property
    def passed(self) -> bool:
        """True when every compared quantity is within tolerance and there is no problem."""
        return not self.problems and all(q.passed for q in self.quantities)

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
                "problems": list(self.problems), "interpolated": self.interpolated, "n_points": self.n_points,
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
    cols = measurement.curves(length_scale, length_unit)
    problems += [f"sweep: {m}" for m in getattr(measurement, "messages", [])]
    return cols, problems


def compare_to_golden(measurement, golden_csv: str | os.PathLike, tolerances: dict[str, float],
                      length_scale: float = 1000.0, length_unit: str = "mm") -> RegressionReport:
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
        are not compared.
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
    meas, problems = _measured_columns(measurement, length_scale, length_unit)
    xa = gold.abscissa
    xg = gold[xa]
    rep = RegressionReport(golden_path=os.fspath(golden_csv), abscissa=xa, quantities=[], problems=problems,
                           n_points=len(xg))
    names = [k for k in tolerances if k != "*"]
    if "*" in tolerances:
        names += [k for k in gold.columns if k != xa and k in meas and k not in names]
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
                          length_scale: float = 1000.0, length_unit: str = "mm") -> RegressionReport:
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


def regress(model, golden_csv: str | os.PathLike, tolerances: dict[str, float] | None = None, *,
            drive: str | None = None, sites: list[str] | None = None, wheel=None, angles=None,
            settle=None, length_scale: float = 1000.0, length_unit: str = "mm") -> RegressionReport:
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
    drive, sites, wheel, angles, settle
        Passed to ``validate.Sweeper``.
    length_scale, length_unit : float, str
        Length unit of the golden columns (default mm for a model in m).

    Returns
    -------
    RegressionReport
        With ``measurement`` set to the new ``SweepMeasurement``.
    """
    from .sweep import Sweeper  # curves stays importable on its own

    gold = read_curves(golden_csv)
    xa = gold.abscissa
    x = gold[xa]
    sw = Sweeper(model, drive, sites, wheel, angles, settle=settle)
    if xa == "drive_deg":
        values = np.radians(x)
    elif xa == f"drive_{length_unit}":
        values = x / length_scale
    elif xa == f"travel_{length_unit}":
        values = sw.reference + x / length_scale
    else:
        raise ValueError(f"{golden_csv}: abscissa {xa!r} is not drive_deg, drive_{length_unit} "
                         f"or travel_{length_unit}")
    meas = sw.run(values, warn=False)
    if tolerances is None:
        tolerances = default_tolerances([c for c in gold.columns if c != xa])
    rep = compare_to_golden(meas, golden_csv, tolerances, length_scale, length_unit)
    rep.measurement = meas
    return rep
