"""Parameter homotopy: a solution set at generic complex parameters, found by monodromy, stored,
and tracked to any real targets (precision points, pivots) with one path per stored solution.

Parameters are constant slots of ``z`` kept symbolic in the polynomial export: by default the
coordinates of every fixed and prescribed entity (ground pivots, prescribed points). A start
pair (x*, p*) comes from Newton on F(x, p) = 0 in x and p together from a complex perturbation
of a known real solution (or a random point): a generic point of the incidence variety. Monodromy
loops p* → p₁ → p₂ → p* with random complex p₁, p₂ permute the fibre over p*; new endpoints are
added until ``stall`` loops in a row add none. That saturation is evidence, not a proof: the
count is checked by a second, independent run (another seed) reaching the same set.
"""

from __future__ import annotations

import io
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..solvers.newton import newton
from .engine import track
from .polynomial import Poly, PolySystem, export, square_down


def default_params(problem) -> list[int]:
    """Constant slots of the coordinates of fixed and prescribed entities."""
    lay = problem.layout
    slots: set[int] = set()
    for name, e in lay.model.entities.items():
        if e.kind in ("fixed", "prescribed"):
            ix = lay.entity_index[name]
            slots |= {int(s) for s in ix.ravel() if s >= lay.nx}
    return sorted(slots)


def parametric_system(problem, x_ref: np.ndarray | None = None, seed: int = 0,
                      params: list[int] | None = None) -> PolySystem:
    """The square system with ``params`` (default :func:`default_params`) kept symbolic."""
    ps = export(problem, default_params(problem) if params is None else params)
    used = {v for p in ps.rows for v in p.variables()}
    ps.params = [s for s in ps.params if s in used]
    return square_down(ps, x_ref, seed)


def param_values(ps: PolySystem) -> np.ndarray:
    return ps.problem.consts[np.array(ps.params, dtype=int) - ps.nx].astype(complex) if ps.params \
        else np.zeros(0, complex)


#: arrays a start set file must hold (n_paths is newer and optional); its largest accepted size:
#: a monodromy set of thousands of solutions is a few MB
START_KEYS = ("p", "x", "params", "R", "names", "loops", "history")
MAX_START_BYTES = 256 * 2**20


def _read(path: str | Path) -> bytes:
    """The file's bytes by the one capped reader (a FIFO or /dev/zero is refused, not read)."""
    from ..core.errors import SpecError
    from ..spec.files import read_regular_file

    try:
        return read_regular_file(path, limit=MAX_START_BYTES, field="start")
    except SpecError as e:
        raise e.in_file(str(path)) from None


@dataclass
class StartSet:
    """Solutions ``x`` (n, nx) of the square system at complex parameters ``p`` (polynomial
    unknowns: λ = L² for squared-only lengths)."""

    p: np.ndarray
    x: np.ndarray
    params: list[int]
    R: np.ndarray
    names: list[str]
    loops: int = 0
    history: list[int] = field(default_factory=list)
    n_paths: int = 0          # paths the monodromy tracked to find the set

    def save(self, path: str | Path) -> None:
        np.savez(path, p=self.p, x=self.x, params=np.array(self.params), R=self.R,
                 names=np.array(self.names), loops=self.loops, history=np.array(self.history),
                 n_paths=self.n_paths)

    @classmethod
    def load(cls, path: str | Path) -> StartSet:
        """A saved start set; anything that is not one (a folder, a device, another archive, a
        truncated file) is a SpecError naming ``start`` (the one capped reader reads it)."""

        from ..core.errors import SpecError

        data = _read(path)
        try:
            d = np.load(io.BytesIO(data), allow_pickle=False)
            if not isinstance(d, np.lib.npyio.NpzFile):
                raise ValueError("a single .npy array, not an .npz archive")
            missing = [k for k in START_KEYS if k not in d.files]
            if missing:
                raise ValueError(f"missing {', '.join(missing)}")
            return cls(d["p"].astype(complex), d["x"].astype(complex), [int(v) for v in d["params"]],
                       d["R"], [str(n) for n in d["names"]], int(d["loops"]), [int(v) for v in d["history"]],
                       int(d["n_paths"]) if "n_paths" in d.files else 0)
        except (ValueError, TypeError, OSError, EOFError, zipfile.BadZipFile) as e:
            raise SpecError("start", f"not a start_set.npz written by natsynth homotopy "
                                     f"({str(e).splitlines()[0][:160] if str(e) else type(e).__name__})",
                            str(path)) from None

    def check_fits(self, ps: PolySystem, where: str = "start") -> None:
        """SpecError unless this set was made for ``ps`` (same unknowns and parameters)."""
        from ..core.errors import SpecError

        x, p = np.asarray(self.x), np.asarray(self.p)
        if x.ndim != 2 or x.shape[1] != ps.nx or x.shape[0] == 0:
            raise SpecError(where, f"holds solutions of shape {x.shape}; this system has {ps.nx} unknowns")
        if p.shape != (len(ps.params),) or list(self.params) != list(ps.params):
            raise SpecError(where, f"made for {p.size} parameters, this system has {len(ps.params)} "
                                   f"(a start set of another spec?)")
        if list(self.names) != list(ps.names):
            raise SpecError(where, "its unknowns are named differently: a start set of another spec")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(p))):
            raise SpecError(where, "holds values that are not finite")


class _Jac:
    """F and ∂F/∂(x, p) of ``polys`` (default: the square ones; x unknowns, p parameter slots)."""

    def __init__(self, ps: PolySystem, polys: list[Poly] | None = None) -> None:
        self.ps = ps
        self.polys = ps.square if polys is None else polys
        self.vars = list(range(ps.nx)) + list(ps.params)
        self.d: list[list[Poly]] = [[f.diff(v) for v in self.vars] for f in self.polys]

    def __call__(self, x: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        vals = self.ps._values(x, p)
        F = np.array([f.evaluate(vals) for f in self.polys])
        J = np.array([[g.evaluate(vals) if g.terms else 0.0 for g in row] for row in self.d], complex)
        return F, J


def start_pair(ps: PolySystem, rng: np.random.Generator, x_ref: np.ndarray | None = None,
               scale: float = 0.3, iters: int = 60, attempts: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """A generic complex point (x*, p*) where every row of the *full* system vanishes: minimum-norm
    Newton in x and p from a complex perturbation of (x_ref, p), smaller at each failed attempt.

    Newton on the square system alone may land on a component of square-down artefacts (seen on
    Example 1: a 222-solution fibre none of which solved the full system); monodromy never leaves
    the component it starts on, so the start must be on the true one."""
    jac = _Jac(ps, ps.rows)
    sq = _Jac(ps)
    nx = ps.nx
    p_ref = param_values(ps)
    size = max(1.0, float(np.abs(p_ref).max(initial=0.0)))
    base = ps.to_poly_x(x_ref if x_ref is not None else ps.problem.x0)
    for _ in range(attempts):
        x = base + scale * size * (rng.standard_normal(nx) + 1j * rng.standard_normal(nx))
        p = p_ref + scale * size * (rng.standard_normal(p_ref.size) + 1j * rng.standard_normal(p_ref.size))
        x, p = _min_norm_newton(jac, x, p, 1e-13 * size**2, iters)
        F, _ = jac(x, p)
        _, Js = sq(x, p)
        if np.abs(F).max() <= 1e-9 * size**2 and np.linalg.matrix_rank(Js[:, :nx]) == nx:
            return x, p
        scale *= 0.5
    if x_ref is not None:
        # Example 1: from every perturbation Newton lands where the Jacobian has rank 24 < 26 (a
        # positive-dimensional component through the design); then loops are based at the real
        # target itself, whose fibre is the one wanted (regular there: rank checked)
        x, p = ps.to_poly_x(x_ref), p_ref.astype(complex)
        _, Js = sq(x, p)
        if np.linalg.matrix_rank(Js[:, :nx]) == nx:
            return x, p
    raise RuntimeError("could not find a regular start pair (Newton in x and p did not converge)")


def _min_norm_newton(jac, x: np.ndarray, p: np.ndarray, tol: float, iters: int) -> tuple[np.ndarray, np.ndarray]:
    """Newton in (x, p) together, minimum-norm (least-squares) steps, until max |F| ≤ ``tol``."""
    nx, last = x.size, {}

    def residual(y: np.ndarray) -> np.ndarray:
        F, last["J"] = jac(y[:nx], y[nx:])
        return F

    def step(y: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, None]:
        return np.linalg.lstsq(last["J"], -F, rcond=None)[0], None   # J at y: the last evaluated
    y = newton(residual, np.concatenate([x, p]), step, tol=tol, max_iter=iters).x
    return y[:nx], y[nx:]


def _merge(known: np.ndarray, new: np.ndarray, tol: float = 1e-6) -> tuple[np.ndarray, int]:
    added = 0
    rows = list(known)
    for y in new:
        if not np.all(np.isfinite(y)):
            continue
        if all(np.abs(y - k).max() > tol * max(1.0, np.abs(k).max()) for k in rows):
            rows.append(y)
            added += 1
    return (np.array(rows) if rows else known), added


def _random_params(p: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    size = max(1.0, float(np.abs(p).max(initial=0.0)))
    return p + 0.5 * size * (rng.standard_normal(p.size) + 1j * rng.standard_normal(p.size))


def monodromy(ps: PolySystem, seed: int = 0, x_ref: np.ndarray | None = None, loops: int = 3,
              stall: int = 1, max_rounds: int = 200, workers: int | None = None, log=None,
              checkpoint: str | Path | None = None) -> StartSet:
    """The fibre over a generic p* by monodromy (see the module doc).

    ``loops`` fixed loops p* → p₁ → p₂ → p*; every known solution is tracked once around each
    of them (a solution found later is tracked around all of them too), so the set closes under
    the group the loops generate at a cost of 3 paths per solution and loop. Then ``stall``
    fresh loops must each add nothing; one that adds something becomes a fixed loop.
    ``checkpoint``: a file the current (possibly incomplete) set is saved to after every round.
    """
    rng = np.random.default_rng(seed)
    x0, p0 = start_pair(ps, rng, x_ref)
    S = x0[None, :]
    edges = [(_random_params(p0, rng), _random_params(p0, rng)) for _ in range(loops)]
    done = [0] * len(edges)   # solutions 0..done[j]-1 have been around loop j (S only grows)
    hist, quiet, rounds, n_paths = [1], 0, 0, 0
    while rounds < max_rounds:
        rounds += 1
        j = min(range(len(edges)), key=lambda k: done[k] - len(S))
        if done[j] == len(S):          # closed under the fixed loops: try a fresh one
            if quiet >= stall:
                break
            edges.append((_random_params(p0, rng), _random_params(p0, rng)))
            done.append(0)
            j = len(edges) - 1
            quiet += 1
        todo = S[done[j]:]
        p1, p2 = edges[j]
        e1 = track(ps, todo, p0, p1, workers)
        e2 = track(ps, e1.x, p1, p2, workers)
        e3 = track(ps, e2.x, p2, p0, workers)
        n_paths += len(todo) + len(e1.x) + len(e2.x)
        done[j] = len(S)
        S, added = _merge(S, e3.x)
        if added and j >= loops:
            quiet = 0   # the fresh loop found something: keep closing under it
        hist.append(len(S))
        if checkpoint is not None:
            StartSet(p0, S, list(ps.params), ps.R, list(ps.names), len(edges), hist, n_paths).save(checkpoint)
        if log:
            log(f"  monodromy: loop {j} tracked {len(todo)}, {len(S)} solutions (+{added}), "
                f"{n_paths} paths so far")
    return StartSet(p0, S, list(ps.params), ps.R, list(ps.names), len(edges), hist, n_paths)


def track_to(ps: PolySystem, start: StartSet, p_target: np.ndarray | None = None,
             workers: int | None = None):
    """Track a stored start set to ``p_target`` (default: the model's own real parameters)."""
    p_target = param_values(ps) if p_target is None else np.asarray(p_target, complex)
    return track(ps, start.x, start.p, p_target, workers)


def track_via(ps: PolySystem, start: StartSet, rng: np.random.Generator, workers: int | None = None):
    """Track the stored set to the model's parameters through a random complex point:
    (endpoints, paths tracked)."""
    mid = _random_params(start.p, rng)
    e1 = track(ps, start.x, start.p, mid, workers)
    e2 = track(ps, e1.x, mid, param_values(ps), workers)
    return e2, e1.n_paths + e2.n_paths
