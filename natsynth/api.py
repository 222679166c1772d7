"""``natsynth.run(spec)`` for notebooks and scripts: the ``natsynth run`` job, returning a
:class:`RunResult` instead of an exit status.

The run is the CLI's own (``natsynth.pipeline.run``: the same synthesis, export, sweeps, checks and
output set), so a notebook and a shell reach the same verdict from the same files. Its report goes
to ``RunResult.log`` instead of the screen unless ``echo=True``; the result object reads what the
run wrote (``result.json``, ``validation.json``, the curve tables).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["RunResult", "run"]


@dataclass
class RunResult:
    """What one run gave. ``ok``: PASS (every requirement checked and met); ``code``: the CLI's
    exit status (0 PASS, 1 a verdict failed or the synthesis was not accepted); ``checks``:
    validation.json's lines; ``design``: the design variables in the spec's units; ``curves``:
    ``{"solver": ..., "mujoco": ...}``, each a pandas DataFrame when pandas is installed, else a
    dict of numpy arrays (one column per quantity, its unit in its name); ``folder``: the output
    set; ``log``: the report the CLI would have printed."""

    ok: bool
    code: int
    checks: list[dict[str, Any]]
    design: dict[str, float]
    outcome: str
    folder: Path
    log: str
    curves: dict[str, Any] = field(default_factory=dict)

    @property
    def failed(self) -> list[dict[str, Any]]:
        """The requirements that failed."""
        return [c for c in self.checks if c.get("requirement", True) and not c["ok"]]

    def plot(self, columns: list[str] | None = None):
        """A matplotlib Figure: ``columns`` against the drive, the solver as lines and MuJoCo as
        markers; by default the angle columns (``*_deg``), else the first three quantities."""
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        mj, so = self.curves.get("mujoco"), self.curves.get("solver")
        if mj is None:
            raise ValueError(f"{self.folder}: no curves were written (outcome {self.outcome})")
        names = list(mj.keys())
        x = next(n for n in names if n.startswith("drive_") or n.startswith("travel_"))
        rest = [n for n in names if n != x]
        cols = columns or [n for n in rest if n.endswith("_deg")] or rest[:3]
        unknown = [c for c in cols if c not in mj]
        if unknown:
            raise KeyError(f"no column {unknown[0]!r}; the columns: {', '.join(rest)}")
        fig, axes = plt.subplots(len(cols), 1, figsize=(7, 2.2 * len(cols)), squeeze=False, sharex=True)
        for ax, c in zip(axes[:, 0], cols):
            if so is not None and c in so:
                ax.plot(so[x], so[c], "-", lw=2, label="solver")
            ax.plot(mj[x], mj[c], "o", ms=3, mfc="none", color="tab:red", label="MuJoCo")
            ax.set_ylabel(c)
            ax.grid(alpha=0.3)
        axes[0, 0].legend(fontsize=8)
        axes[-1, 0].set_xlabel(x)
        fig.tight_layout()
        return fig

    def _repr_html_(self) -> str:
        from .report_html import ELEMENT_STYLE, check_table, verdict_sentence

        word = "PASS" if self.ok else "FAIL"
        return (f"<style>{ELEMENT_STYLE}</style><div class='verdict {word.lower()}'>{word}"
                f"<span class='why'>{verdict_sentence(self.checks)}</span></div>{check_table(self.checks)}")


def _table(path: Path):
    from natsynth.validate.curves import read_curves

    cols = dict(read_curves(path).columns)
    try:
        import pandas as pd
    except ImportError:
        return cols
    return pd.DataFrame(cols)


def run(spec: str | Path, out: str | Path | None = None, *, steps: int = 0, method: str | None = None,
        check: bool = False, echo: bool = False) -> RunResult:
    """Run ``natsynth run`` (``check=True``: ``natsynth check``) on ``spec``; ``out`` defaults to
    a new temporary folder (kept: the result points into it). Bad input raises the CLI's error
    (:class:`natsynth.errors.CLIError`, the message one line naming file, field and problem)."""
    from . import outputset, pipeline
    from .errors import CLIError

    for name, value in (("spec", spec), ("out", out)):
        if not (isinstance(value, (str, os.PathLike)) or (name == "out" and value is None)):
            raise CLIError(f"natsynth.run: {name}: expected a file path (str or os.PathLike), got "
                           f"{type(value).__name__} {value!r:.60}")

    folder = Path(out) if out is not None else Path(tempfile.mkdtemp(prefix="natsynth-run-")) / "out"
    buf = io.StringIO()
    try:
        with contextlib.nullcontext() if echo else contextlib.redirect_stdout(buf):
            code = pipeline.run(str(spec), str(folder), method=method, steps=steps, hold=check)
    finally:  # a Ctrl-C at the first instruction of an output set's __exit__ skips its cleanup
        outputset.discard_unfinished()
    # a synthesis that was not accepted publishes result.failed.json beside the previous set's
    # files (natsynth.outputset carry_previous): those are an earlier run's, not this one's
    failed = (folder / "result.failed.json").is_file()
    res_file = folder / ("result.failed.json" if failed else "result.json")
    res = json.loads(res_file.read_text())
    val_file = folder / "validation.json"
    val = {} if failed else json.loads(val_file.read_text())
    curves = {} if failed else {side: _table(folder / f"curves_{side}.csv") for side in ("solver", "mujoco")
                                if (folder / f"curves_{side}.csv").is_file()}
    return RunResult(ok=code == 0, code=code, checks=val.get("checks", []), design=res.get("design", {}),
                     outcome=res.get("outcome", ""), folder=folder, log=buf.getvalue(), curves=curves)
