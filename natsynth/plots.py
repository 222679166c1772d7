"""Matplotlib figures of a run: solver vs MuJoCo, in the style of the paper's Figs 9, 17-18.

Drawn on ``matplotlib.figure.Figure`` with the Agg canvas directly, never through ``pyplot``: no
backend selection, no figure manager, no global state, and matplotlib's import is paid only when
a figure is drawn (``import natsynth.plots`` costs nothing: ``title_text`` is used without it).
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from natsynth.output_files import atomic_write_bytes

#: precision points labelled in a figure at most (thousands of labels take minutes to place)
MAX_LABELS = 12


def title_text(title: str, limit: int = 100) -> str:
    """A title as a figure shows it: control characters as \\xNN, ``$`` not read as mathtext,
    cut to ``limit`` characters (a 100,000-character mechanism name must not cost minutes)."""
    t = "".join(c if c.isprintable() else f"\\x{ord(c):02x}" for c in str(title))
    t = t.replace("$", r"\$")
    return t if len(t) <= limit else t[: limit - 1] + "…"


def _labelled(n: int) -> range:
    """Which of ``n`` precision points get a label: all of a few, else evenly spread ones."""
    return range(0, n, max(1, -(-n // MAX_LABELS)))


def _legend(ax, n_points: int) -> None:
    """A legend where it hides least ("best") for ordinary figures; a fixed corner for thousands
    of points, where matplotlib's search over every drawn point takes minutes."""
    ax.legend(loc="best" if n_points <= 2000 else "upper right", fontsize=8)


def subplots(nrows: int = 1, ncols: int = 1, *, figsize: tuple[float, float], squeeze: bool = True,
             margins: dict[str, float] | None = None):
    """``pyplot.subplots`` without pyplot: a Figure on its own Agg canvas. ``margins``
    (``Figure.subplots_adjust``'s keywords) fix the layout, so ``_save`` need not measure every
    artist to crop the figure (a whole extra draw); without them ``_save`` crops tightly."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    if margins:
        fig.subplots_adjust(**margins)
    fig._natsynth_fixed = bool(margins)
    return fig, fig.subplots(nrows, ncols, squeeze=squeeze)


def _save(fig, path: Path) -> None:
    buf = io.BytesIO()
    tight = {} if getattr(fig, "_natsynth_fixed", False) else {"bbox_inches": "tight"}
    # PIL's default zlib level 6: level 1 saved 12 ms of 57 on the suspension figure for 9 % more
    # bytes (which report.html embeds too) - not worth it
    fig.savefig(buf, format="png", dpi=120, **tight)
    atomic_write_bytes(path, buf.getvalue())


def _axes_unit(ax, unit: str) -> None:
    ax.set_xlabel(f"x [{unit}]" if unit else "x")
    ax.set_ylabel(f"y [{unit}]" if unit else "y")


#: one colour per branch of the input (the MuJoCo markers stay red, the solver's lines take these)
BRANCH_COLOURS = ("tab:blue", "tab:green", "tab:purple", "tab:orange", "tab:brown", "tab:olive")


def _branch_runs(branch: np.ndarray) -> list[tuple[int, int, int]]:
    """(start, stop, label) of each run of equal labels; a run's line includes the next sample,
    so consecutive runs touch at the limit position between them."""
    runs, start = [], 0
    for k in range(1, len(branch) + 1):
        if k == len(branch) or branch[k] != branch[start]:
            runs.append((start, min(k + 1, len(branch)), int(branch[start])))
            start = k
    return runs


def _solver_by_branch(ax, solver: np.ndarray, branch: np.ndarray | None,
                      limits: list[tuple[int, float]] | None) -> None:
    """The solver's circuit, one colour per branch, each limit position marked with its input angle."""
    if branch is None or len(branch) != len(solver):
        ax.plot(solver[:, 0], solver[:, 1], "-", color="tab:blue", lw=2, label="solver (kinematic analysis)")
        return
    seen: set[int] = set()
    for a, b, lab in _branch_runs(np.asarray(branch)):
        ax.plot(solver[a:b, 0], solver[a:b, 1], "-", lw=2.2, color=BRANCH_COLOURS[lab % len(BRANCH_COLOURS)],
                label=None if lab in seen else f"solver, branch {lab}")
        seen.add(lab)
    for i, (k, deg) in enumerate(limits or []):
        if 0 <= k < len(solver):
            ax.plot(solver[k, 0], solver[k, 1], "D", ms=8, mfc="white", mec="black", mew=1.5,
                    label="limit position" if i == 0 else None, zorder=5)
            ax.annotate(f"limit {deg:.2f}°", solver[k, :2], textcoords="offset points", xytext=(8, -14),
                        fontsize=9, fontweight="bold")


def coupler_path(path: Path, title: str, solver: np.ndarray, mujoco_xy: np.ndarray,
                 targets: np.ndarray, fixed: dict[str, np.ndarray],
                 evolution: list[tuple[str, np.ndarray]] | None = None, unit: str = "",
                 branch: np.ndarray | None = None, limits: list[tuple[int, float]] | None = None,
                 target_labels: list[str] | None = None) -> None:
    """Coupler path (solver line, MuJoCo dots) through the precision points, and optionally the
    path's evolution over the iterations (paper Fig. 9). Lengths as given (the caller scales them
    to the spec's unit); ``unit`` labels the axes ("" for a unitless spec). ``branch``: the branch
    label of each solver sample (one colour each), ``limits``: (solver sample, input angle in deg)
    of each limit position, ``target_labels``: a label per precision point (e.g. its branch)."""
    n = 2 if evolution else 1
    fig, axes = subplots(1, n, figsize=(6.5 * n, 5.5), squeeze=False)
    ax = axes[0, 0]
    _solver_by_branch(ax, solver, branch, limits)
    step = max(len(mujoco_xy) // 60, 1)
    ax.plot(mujoco_xy[::step, 0], mujoco_xy[::step, 1], "o", ms=3.5, mfc="none", color="tab:red",
            label="MuJoCo")
    ax.plot(targets[:, 0], targets[:, 1], "k*", ms=11 if len(targets) <= 50 else 3, label="precision points")
    centre = np.mean(solver[:, :2], axis=0) if len(solver) else np.mean(targets[:, :2], axis=0)
    for i in _labelled(len(targets)):
        text = target_labels[i] if target_labels else f"P{i + 1}"
        # outward from the path's centre: labels of neighbouring points on a loop do not collide
        d = targets[i, :2] - centre
        d = d / (np.linalg.norm(d) or 1.0)
        ax.annotate(text, targets[i], textcoords="offset points", xytext=(10 * d[0], 10 * d[1] - 4),
                    ha="left" if d[0] >= 0 else "right", fontsize=9)
    for name, p in fixed.items():
        ax.plot(p[0], p[1], "ks", ms=6)
        ax.annotate(name, p[:2], textcoords="offset points", xytext=(5, -12))
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    _axes_unit(ax, unit)
    _legend(ax, len(solver) + len(mujoco_xy) + len(targets))
    ax.set_title(title_text(title))
    if evolution:
        ax = axes[0, 1]
        for label, p in evolution:
            ax.plot(p[:, 0], p[:, 1], "-", lw=1.5, label=label)
        ax.plot(targets[:, 0], targets[:, 1], "k*", ms=11)
        for p in fixed.values():
            ax.plot(p[0], p[1], "ks", ms=6)
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
        _axes_unit(ax, unit)
        _legend(ax, sum(len(p) for _, p in evolution) + len(targets))
        ax.set_title("coupler path over the iterations (paper Fig. 9)")
    _save(fig, path)


def function_curves(path: Path, title: str, x_deg: np.ndarray, curves: dict[str, tuple],
                    targets: list[tuple[float, float, str]], ylabel: str = "output angle from +x [deg]") -> None:
    """Output angles vs input angle: ``curves[name] = (solver_deg, mujoco_deg)``."""
    fig, ax = subplots(figsize=(7.5, 5))
    for i, (name, (s, m)) in enumerate(curves.items()):
        c = f"C{i}"
        ax.plot(x_deg, s, "-", color=c, lw=2, label=f"{name}: solver")
        step = max(len(x_deg) // 60, 1)
        ax.plot(x_deg[::step], m[::step], "o", ms=3.5, mfc="none", color=c, label=f"{name}: MuJoCo")
    for i, (x, y, lbl) in enumerate(targets):
        ax.plot(x, y, "k*", ms=10 if len(targets) <= 50 else 3)
        if i in _labelled(len(targets)):
            ax.annotate(lbl, (x, y), textcoords="offset points", xytext=(5, 5), fontsize=8)
    ax.set_xlabel("input (crank) angle [deg]")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    _legend(ax, len(x_deg) * max(len(curves), 1) + len(targets))
    ax.set_title(title_text(title))
    _save(fig, path)


#: the suspension figure's panels: (quantity, y label)
_WHEEL_PANELS = (("lateral_mm", "lateral displacement [mm]"), ("camber_deg", "camber [deg]"),
                 ("toe_deg", "toe [deg] (+ toe-in)"))
#: figures begun by :func:`suspension_begin`, by path, until :func:`suspension_curves` finishes them
_begun: dict[str, tuple] = {}


def _wheel_series(axes, travel_mm: np.ndarray, series: dict[str, dict[str, np.ndarray]]) -> None:
    """Each series on each panel: labels with "MuJoCo" as markers, others as lines; the original
    design's (its label has "original") grey and dotted, the checked design's (synthesised, or a
    what-if's) in colour."""
    for ax, (q, _) in zip(axes, _WHEEL_PANELS):
        for label, s in series.items():
            if q not in s:
                continue
            x = s.get("travel_mm", travel_mm)
            if "MuJoCo" in label:
                step = max(len(x) // 40, 1)
                ax.plot(x[::step], s[q][::step], "o", ms=4, mfc="none", label=label,
                        color="tab:gray" if "original" in label else "tab:red")
            else:
                ax.plot(x, s[q], ":" if "original" in label else "-", lw=2, label=label,
                        color="tab:gray" if "original" in label else "tab:blue")


def _wheel_axes():
    # fixed margins (no tight crop): 1620 x 564 px, the cropped figure's size and text; one legend
    # for the three panels (they show the same series) and at most 6 y ticks: half the text
    # objects of three legends and 9-10 ticks each, the same curves and markers
    return subplots(1, 3, figsize=(13.5, 4.7),
                    margins={"left": 0.06, "right": 0.99, "bottom": 0.11, "top": 0.84, "wspace": 0.25})


def suspension_begin(path: Path, travel_mm: np.ndarray, series: dict[str, dict[str, np.ndarray]]) -> None:
    """The suspension figure's panels and its first series (the synthesised design's), drawn
    before the rest exists: a worker does it while the run sweeps the original design, then
    :func:`suspension_curves` of the same ``path`` adds the rest. Each panel gets the same artists
    in the same order as in one call, so the PNG is the same bytes (tests/test_plots_worker.py)."""
    fig, axes = _wheel_axes()
    _wheel_series(axes, travel_mm, series)
    _begun.clear()  # one at a time: a run that failed before finishing its figure leaves none behind
    _begun[str(path)] = (fig, axes, list(series))


def suspension_curves(path: Path, title: str, travel_mm: np.ndarray,
                      series: dict[str, dict[str, np.ndarray]],
                      targets: dict[str, list[tuple[float, float]]] | None = None) -> None:
    """Lateral wheel-centre displacement, camber (paper Figs 17-18) and toe vs travel.

    ``series[label] = {"travel_mm", "camber_deg", "lateral_mm", "toe_deg"}``; labels with "MuJoCo"
    are drawn as markers, others as lines (dotted when "original" is in the label). A figure
    :func:`suspension_begin` started for ``path`` with the first of these series is finished.
    """
    from matplotlib.ticker import MaxNLocator

    fig, axes, done = _begun.pop(str(path), (None, None, None))
    if done is None or list(series)[: len(done)] != done:
        fig, axes, done = (*_wheel_axes(), [])
    _wheel_series(axes, travel_mm, {k: v for k, v in series.items() if k not in done})
    handles: dict[str, object] = {}
    for ax, (q, ylabel) in zip(axes, _WHEEL_PANELS):
        for x, y in (targets or {}).get(q, []):
            ax.plot(x, y, "k*", ms=10)
        ax.set_xlabel("wheel travel [mm]")
        ax.set_ylabel(ylabel)
        ax.yaxis.set_major_locator(MaxNLocator(6))
        ax.grid(alpha=0.3)
        for h, lbl in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lbl, h)
    fig.legend(list(handles.values()), list(handles), loc="upper center", bbox_to_anchor=(0.5, 0.935),
               ncol=max(len(handles), 1), fontsize=9, frameon=False)
    fig.suptitle(title_text(title))
    _save(fig, path)
