"""The vectorised build and compile (stop 34: coordinates checked as one array, the layout, the
fused kernel's layout and the Jacobian pattern built by array calls) against the per-point code
they replaced (tests/_reference_compile.py, copied from 1ce4f66): the same arrays, dtypes and
numbers bit for bit — exact equality, no tolerance, since nothing is computed differently, only
laid out in fewer calls — on every bundled example, the benchmark's five-link and models whose
groups mix unknown and constant columns row by row."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from _reference_compile import OldKernelLayout, OldLayout, old_csr
from natsynth.synth import Model, SpecError
from natsynth.synth.core import arguments
from natsynth.synth.core import model as model_mod
from natsynth.synth.core import problem as problem_mod
from natsynth.synth.core.layout import Layout
from natsynth.synth.core.problem import Problem
from natsynth.synth.synthesis import load_spec

ROOT = Path(__file__).parent.parent
EXAMPLES = ROOT / "examples"


def _same(a, b, what: str) -> None:
    if isinstance(b, np.ndarray):
        assert isinstance(a, np.ndarray) and a.dtype == b.dtype, (what, getattr(a, "dtype", a), b.dtype)
        np.testing.assert_array_equal(a, b, err_msg=what)
        if b.dtype.kind == "f":  # to the bit (-0.0 and 0.0 apart)
            np.testing.assert_array_equal(np.ascontiguousarray(a).view(np.uint64),
                                          np.ascontiguousarray(b).view(np.uint64), err_msg=what)
    elif isinstance(b, list) and b and isinstance(b[0], (np.ndarray, tuple)):
        assert len(a) == len(b), what
        for i, (u, v) in enumerate(zip(a, b)):
            _same(u, v, f"{what}[{i}]")
    elif isinstance(b, tuple):
        for i, (u, v) in enumerate(zip(a, b, strict=True)):
            _same(u, v, f"{what}[{i}]")
    else:
        assert a == b, what


def _five_link(N: int) -> Model:
    if str(ROOT) not in sys.path:
        sys.path.append(str(ROOT))
    from benchmarks import fivelink

    m = fivelink.scaled_model(N)
    for k in list(m.design):  # as benchmarks/run.py's scaling group adds them
        m.add("anchor", design=k, weight=1e-3 * math.sqrt(N), at=[m.precision_points[0]])
    return m


def _mixed() -> Model:
    """One distance group whose rows differ: fixed–moving (a constant column) and moving–moving,
    a point named at one precision point (name@pp) and a literal length."""
    m = Model(2, ["1", "2", "3"])
    m.point("A", fixed=[0.0, 0.0])
    m.point("B", initial={"1": [1, 0], "2": [0.9, 0.3], "3": (0.8, 0.5)})
    m.point("C", initial=[2.0, 0.5])
    m.design_variable("L", 1.0)
    m.add("distance", points=["A", "B"], length="L")
    m.add("distance", points=["B", "C"], length=1.2)
    m.add("distance", points=["B@1", "C@2"], length="L")
    m.add("distance", points=["A", "C"], length=2.0, at=["1", "3"])
    m.add("anchor", design="L", at=["2"])
    return m


def _models():
    specs = sorted(EXAMPLES.glob("*.toml")) + sorted(EXAMPLES.glob("textbook/*.toml"))
    return [(p.stem, lambda p=p: load_spec(p)) for p in specs] + [
        ("five_link_N40", lambda: _five_link(40)), ("mixed", _mixed)]


MODELS = _models()


def _compile_recorded(model: Model, monkeypatch) -> tuple[Problem, dict]:
    """Problem.from_model, keeping what the kernel and the pattern were built from."""
    seen: dict = {}

    class Recording(problem_mod.FusedKernel):
        def __init__(self, groups, nx, nz, nrows):
            seen["kernel"] = (list(groups), nx, nz, nrows)
            super().__init__(groups, nx, nz, nrows)

    def unique_inverse(key):
        seen["key"] = key.copy()
        return real(key)

    real = problem_mod.unique_inverse
    monkeypatch.setattr(problem_mod, "FusedKernel", Recording)
    monkeypatch.setattr(problem_mod, "unique_inverse", unique_inverse)
    p = Problem.from_model(model)
    monkeypatch.undo()
    return p, seen


@pytest.mark.parametrize("make", [m[1] for m in MODELS], ids=[m[0] for m in MODELS])
def test_layout_equals_the_per_point_layout(make):
    model = make()
    new, old = Layout(model), OldLayout(model)
    for name in ("x0", "lower", "upper"):
        _same(getattr(new, name), getattr(old, name), name)
    assert new.x_names == old.x_names and (new.n_q, new.nx) == (old.n_q, old.nx)
    assert new.consts == old.consts and [type(c) for c in new.consts] == [type(c) for c in old.consts]
    assert new.design_index == old.design_index and new.pp_index == old.pp_index
    assert list(new.entity_index) == list(old.entity_index)
    for k, v in old.entity_index.items():
        _same(new.entity_index[k], v, f"entity_index[{k}]")


KERNEL = ("form_cols", "form_vals", "form_id", "form_const", "nforms", "polynomial", "F", "coef", "rows",
          "term_row", "all_rows", "nterms", "e_q", "e_u", "e_entry", "jac_key", "jac_rows", "jac_cols")


@pytest.mark.parametrize("make", [m[1] for m in MODELS], ids=[m[0] for m in MODELS])
def test_kernel_layout_and_pattern_equal_the_old_ones(make, monkeypatch):
    p, seen = _compile_recorded(make(), monkeypatch)
    groups, nx, nz, nrows = seen["kernel"]
    old = OldKernelLayout(groups, nx, nz, nrows)
    for name in KERNEL:
        _same(getattr(p.kernel, name), getattr(old, name), name)
    assert (p.kernel.e_factor is None) == (old.e_factor is None)
    if old.e_factor is not None:
        _same(p.kernel.e_factor, old.e_factor, "e_factor")
    assert len(p.kernel.special) == len(old.special)
    for (f, src), (g, ref) in zip(p.kernel.special, old.special):
        assert f == g
        _same(src, ref, "special")
    rows, cols = _old_pattern(p)
    keep = cols < p.nx
    _same(seen["key"], rows[keep].astype(np.int64) * max(p.nx, 1) + cols[keep], "pattern keys")
    if p._rest:  # (every row fused: no scatter, so neither is kept)
        _same(p._gkeep, keep, "pattern kept")
    else:
        assert p._gkeep is None and p._slot is None
    indices, indptr, slot, uniq = old_csr(rows[keep], cols[keep], p.m, p.nx)
    _same(p._csr_indices, indices, "csr indices")
    _same(p._csr_indptr, indptr, "csr indptr")
    # the slots in CSR's own index type (int32 when it fits: 6 + 4 MiB at 10,000 precision points)
    if p._rest:
        _same(p._slot, slot.astype(p._csr_indices.dtype), "slot")
    _same(p._kernel_slot, np.searchsorted(uniq, p.kernel.jac_key).astype(p._csr_indices.dtype), "kernel slot")


def _old_pattern(p: Problem) -> tuple[np.ndarray, np.ndarray]:
    """Every Jacobian block's (row, column) in group order, as _build_groups laid them out at
    1ce4f66 (rows from each group's residual positions, columns from its index arrays)."""
    rows, cols, at = [], [], 0
    for kind, index, _ in p._groups:
        R, m = index[0].shape[0], kind.n_eq()
        base = p._gpos[at:at + R * m].reshape(R, m)
        at += R * m
        for ix in index:
            k = ix.shape[1]
            rows.append(np.broadcast_to(base[:, :, None], (R, m, k)).ravel())
            cols.append(np.broadcast_to(ix[:, None, :], (R, m, k)).ravel())
    return np.concatenate(rows), np.concatenate(cols)


def test_mixed_rows_take_the_entry_by_entry_path(monkeypatch):
    """_mixed's distance group has rows with a constant column and rows without: the builder's
    per-entry path (not the per-template one) runs, and the test above holds it to the old one."""
    _, seen = _compile_recorded(_mixed(), monkeypatch)
    nx = seen["kernel"][1]
    mixed = 0
    for g in seen["kernel"][0]:
        keep = g.ixcat[:, g.template.e_col] < nx
        mixed += not (keep == keep[0]).all()
    assert mixed


@pytest.mark.parametrize("make", [m[1] for m in MODELS], ids=[m[0] for m in MODELS])
def test_coordinates_checked_at_once_equal_row_by_row(make, monkeypatch):
    """A model built with the one-array check holds the same coordinates as one built row by
    row (coords_rows switched off: every row through arguments.coords)."""
    a = make()
    monkeypatch.setattr(model_mod, "_coords_rows", lambda rows, dim: None)
    b = make()
    assert list(a.entities) == list(b.entities)
    for name, e in b.entities.items():
        assert list(a.entities[name].initial) == list(e.initial)
        for p, v in e.initial.items():
            _same(a.entities[name].initial[p], v, f"{name}@{p}")


GOOD_ROWS = [[[1, 2.5], [3, 4]], [(np.float32(0.5), np.int64(3)), [np.float64(-1e12), np.int32(7)]],
             [[10**12, 0.1], [0, -0.0]]]
BAD_ROWS = {  # (rows, dim 2): why the one-array check defers to coords, which names the entry
    "bool": [[True, 1.0], [0.0, 1.0]], "string": [["1", 2.0], [0.0, 1.0]], "none": [[None, 1.0], [0, 1]],
    "nan": [[math.nan, 1.0], [0, 1]], "inf": [[0, 1], [math.inf, 1.0]], "too_large": [[0, 1], [0, 1e13]],
    "huge_int": [[0, 10**400], [0, 1]], "short": [[0, 1], [0.0]], "long": [[0, 1, 2], [0, 1, 2]],
    "nested": [[[0], 1], [0, 1]], "complex": [[1j, 0], [0, 1]],
    "numpy_bool": [[np.bool_(True), 1.0], [0, 1]], "fraction_like": [[0.5, 1], "ab"],
}


@pytest.mark.parametrize("rows", GOOD_ROWS)
def test_coords_rows_equals_coords_row_by_row(rows):
    got = arguments.coords_rows(rows, 2)
    want = np.array([arguments.coords(r, 2, "f") for r in rows])
    _same(got, want, "rows")


@pytest.mark.parametrize("rows", list(BAD_ROWS.values()), ids=list(BAD_ROWS))
def test_bad_rows_are_named_by_the_row_by_row_check(rows, monkeypatch):
    """coords_rows refuses every row it cannot convert exactly, and Model.point then raises the
    row-by-row check's error: the same field and message as without the one-array check."""
    assert arguments.coords_rows(rows, 2) is None

    def build():
        m = Model(2, ["p", "q"])
        m.point("C", initial={"p": rows[0], "q": rows[1]})

    with pytest.raises(SpecError) as fast:
        build()
    monkeypatch.setattr(model_mod, "_coords_rows", lambda rows, dim: None)
    with pytest.raises(SpecError) as slow:
        build()
    assert str(fast.value) == str(slow.value)
    assert fast.value.field.startswith("points.C.initial.")
    assert "\n" not in str(fast.value)


def test_array_rows_go_row_by_row_to_the_same_values():
    """A row that is a numpy array is left to coords (one call per row), with the same values."""
    rows = [np.array([0.5, 1.0], np.float32), [2, 3]]
    assert arguments.coords_rows(rows, 2) is None
    m = Model(2, ["p", "q"])
    m.point("C", initial={"p": rows[0], "q": rows[1]})
    _same(np.array(list(m.entities["C"].initial.values())), np.array([[0.5, 1.0], [2.0, 3.0]]), "C")
