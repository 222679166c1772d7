"""A planar four-bar A-1-2-B written as MJCF by hand (no synth, no mjcf_export), with its closed form.

Test code only. Crank A-1 (length ``a``, the drive), coupler 1-2 (``b``), rocker B-2 (``c``),
ground A-B (``g``) along +x. The assembly mode σ = sign((2 - 1) × (B - 1)) picks one of the two
closures; where |1 - B| reaches b + c or |b - c| the crank meets a limit position and the two modes
join. Link lengths are free, so a test can place limit positions inside a drive range.
"""

from __future__ import annotations

import math

import numpy as np

OPTION = """<option timestep="0.01" gravity="0 0 0" integrator="discrete" solver="Newton" iterations="50"
 tolerance="1e-12"><flag contact="disable" refsafe="disable"/></option>
<default><joint damping="50" armature="0.01"/><geom contype="0" conaffinity="0"/>
<equality solref="0.0001 1" solimp="0.99 0.9999 0.001 0.5 2"/></default>"""


def _f(v) -> str:
    return " ".join(f"{float(x):.17g}" for x in v)


def closed_form(phi, a: float, b: float, c: float, g: float, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Points 1 and 2 for crank angles ``phi`` (rad) in assembly mode ``sigma`` (±1); nan past a limit."""
    ph = np.asarray(phi, float)
    p1 = a * np.stack([np.cos(ph), np.sin(ph)], -1)
    d = np.array([g, 0.0]) - p1
    dn = np.linalg.norm(d, axis=-1, keepdims=True)
    u = d / dn
    along = (b**2 - c**2 + dn**2) / (2 * dn)
    with np.errstate(invalid="ignore"):
        h = np.sqrt(b**2 - along**2)
    perp = np.stack([-u[..., 1], u[..., 0]], -1)
    p2 = p1 + along * u - sigma * h * perp
    return p1, p2


def limits_deg(a: float, b: float, c: float, g: float) -> list[float]:
    """Crank angles in [0°, 180°] where the dyad 1-2-B is stretched or folded (limit positions)."""
    out = []
    for d in (b + c, abs(b - c)):
        cos = (a * a + g * g - d * d) / (2 * a * g)
        if -1.0 < cos < 1.0:
            out.append(math.degrees(math.acos(cos)))
    return sorted(out)


def four_bar_mjcf(p1, p2, g: float, phi0: float, *, coupler_sites: str = "", custom: str = "",
                  name: str = "fourbar") -> str:
    """The MJCF of a four-bar with its crank pivot A at the origin and its rocker pivot B at (g, 0),
    written with the crank tip at ``p1`` and the rocker tip at ``p2`` (2D or 3D), the crank hinge
    ``drive`` at ``phi0`` (rad); ``coupler_sites``: more sites on the coupler, in its frame at 1;
    ``custom``: the inside of ``<custom>`` (none when empty)."""
    p1, p2 = (np.pad(np.asarray(p, float), (0, 3 - len(p))) for p in (p1, p2))
    bb = np.array([g, 0.0, 0.0])
    return f"""<mujoco model="{name}"><compiler angle="radian"/>{OPTION}
<worldbody>
  <site name="A" pos="0 0 0"/><site name="B" pos="{_f(bb)}"/>
  <body name="crank">
    <joint name="drive" type="hinge" axis="0 0 1" ref="{phi0!r}"/>
    <geom type="capsule" fromto="0 0 0 {_f(p1)}" size="0.005" mass="0.1"/>
    <site name="1" pos="{_f(p1)}"/>
    <body name="coupler" pos="{_f(p1)}">
      <joint name="coupler:hinge" type="hinge" axis="0 0 1"/>
      <geom type="capsule" fromto="0 0 0 {_f(p2 - p1)}" size="0.005" mass="0.2"/>
      <site name="2:coupler" pos="{_f(p2 - p1)}"/>{coupler_sites}
    </body>
  </body>
  <body name="rocker" pos="{_f(bb)}">
    <joint name="rocker:hinge" type="hinge" axis="0 0 1"/>
    <geom type="capsule" fromto="0 0 0 {_f(p2 - bb)}" size="0.005" mass="0.2"/>
    <site name="2" pos="{_f(p2 - bb)}"/>
  </body>
</worldbody>
<equality>
  <joint name="drive" joint1="drive"/>
  <connect name="loop:2:coupler" site1="2:coupler" site2="2"/>
</equality>{f"<custom>{custom}</custom>" if custom else ""}
</mujoco>"""


#: the rocker angle B -> 2 as an output in natsynth's MJCF conventions (docs/mjcf_conventions.md)
ROCKER_OUTPUT = ('<tuple name="natsynth:output:rocker"><element objtype="site" objname="B"/>'
                 '<element objtype="site" objname="2"/></tuple><text name="natsynth:output:rocker" data="angle"/>')


def fourbar_xml(a: float, b: float, c: float, g: float, phi0: float, sigma: float = 1.0,
                drive_range: tuple[float, float] | None = None) -> str:
    """The MJCF of the four-bar written at crank angle ``phi0`` (rad) in mode ``sigma``."""
    p1, p2 = closed_form(phi0, a, b, c, g, sigma)
    custom = '<text name="natsynth:format" data="natsynth-mjcf 1"/>'
    if drive_range is not None:
        custom += f'<numeric name="natsynth:drive_range" data="{_f(drive_range)}"/>'
    return four_bar_mjcf(p1, p2, g, phi0, custom=custom + ROCKER_OUTPUT, name="fourbar_limits")
