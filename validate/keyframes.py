"""Keyframes of an MJCF at given site positions: the joint values that put every named site where
a configuration says, found with MuJoCo's own kinematics (so ``python -m mujoco.viewer`` can step
through a design's precision points).

Why by fitting and not by converting the configuration into joint values directly: the joint
values follow from the exporter's tree, joint references and loop closures, which this package does
not know (and must not: ``validate`` reads only the MJCF). Damped Gauss-Newton on the site
positions, with ``mj_jacSite`` and ``mj_integratePos`` (ball-joint quaternions stay unit), from the
written pose or the previous keyframe: when every site of every body is where the configuration
puts it, the loops close by themselves. A keyframe is kept only when the largest site error is
within ``tol`` (relative to the sites' extent); otherwise the caller is told which one failed.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import mujoco
import numpy as np

from .model import ModelError, load_mjcf_text

MAX_ITER = 60


def _fit(m: mujoco.MjModel, d: mujoco.MjData, q0: np.ndarray, ids: np.ndarray, target: np.ndarray,
         tol_abs: float) -> tuple[np.ndarray, float]:
    q = q0.copy()
    jac = np.zeros((3, m.nv))
    err = np.inf
    for _ in range(MAX_ITER):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        r = (d.site_xpos[ids] - target).ravel()
        err = float(np.abs(r).max()) if r.size else 0.0
        if err <= tol_abs * 1e-3:
            break
        J = np.empty((3 * len(ids), m.nv))
        for k, sid in enumerate(ids):
            mujoco.mj_jacSite(m, d, jac, None, int(sid))
            J[3 * k:3 * k + 3] = jac
        # min-norm step: a rotation the sites do not see (a body spinning on its own axis) stays put
        dq = np.linalg.lstsq(J, -r, rcond=1e-12)[0]
        mujoco.mj_integratePos(m, q, dq, 1.0)
    return q, err


def fit_keyframes(xml: str, targets: Mapping[str, Mapping[str, Sequence[float]]],
                  tol: float = 1e-9) -> list[tuple[str, np.ndarray, float]]:
    """(name, qpos, largest site error) per keyframe: ``targets[name][site] = (x, y, z)`` (every
    site of the model whose name, or whose first ``:``-separated part, is a key). Raises
    :class:`ModelError` naming the keyframe whose sites cannot be met within ``tol`` × extent."""
    m = load_mjcf_text(xml).model
    d = mujoco.MjData(m)
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, i) or "" for i in range(m.nsite)]
    out: list[tuple[str, np.ndarray, float]] = []
    q = m.qpos0.copy()
    for key, pts in targets.items():
        ids, tgt = [], []
        for i, n in enumerate(names):
            base = n if n in pts else n.split(":", 1)[0]
            if base in pts:
                ids.append(i)
                tgt.append(np.pad(np.asarray(pts[base], float), (0, 3 - len(pts[base]))))
        if not ids:
            raise ModelError(f"keyframe {key}: no site of the model is named in its configuration")
        target = np.array(tgt)
        extent = max(float(np.ptp(target, axis=0).max()), 1e-12)
        best = None
        for start in (q, m.qpos0):   # the previous keyframe (a neighbour), else the written pose
            qk, err = _fit(m, d, start, np.array(ids), target, tol * extent)
            if best is None or err < best[1]:
                best = (qk, err)
            if err <= tol * extent:
                break
        qk, err = best
        if not err <= tol * extent:
            raise ModelError(f"keyframe {key}: the sites cannot be put on the configuration (largest error "
                             f"{err:.3g}, {err / extent:.3g} of the extent)")
        out.append((key, qk, err / extent))
        q = qk
    return out


def with_keyframes(xml: str, keys: Sequence[tuple[str, np.ndarray]]) -> str:
    """The MJCF text with a ``<keyframe>`` element holding one ``<key name qpos>`` per entry."""
    if not keys:
        return xml
    lines = ["  <keyframe>"] + [f"    <key name={_quoteattr(n)} qpos=\"{' '.join(repr(float(v)) for v in q)}\"/>"
                                for n, q in keys] + ["  </keyframe>"]
    at = xml.rindex("</mujoco>")
    return xml[:at] + "\n".join(lines) + "\n" + xml[at:]


def _quoteattr(text: str) -> str:
    """``xml.sax.saxutils.quoteattr(text)``, the same characters (tests/test_main_job_imports.py compares
    them), without its import of urllib.request, http.client and ssl (~30 ms of every run)."""
    text = text.replace("&", "&amp;").replace(">", "&gt;").replace("<", "&lt;")
    text = text.replace("\n", "&#10;").replace("\r", "&#13;").replace("\t", "&#9;")
    if '"' not in text:
        return f'"{text}"'
    return f"'{text}'" if "'" not in text else '"{}"'.format(text.replace('"', "&quot;"))
