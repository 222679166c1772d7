"""Draw docs/img/suspension_metrics.png from the bundled double wishbone at design (run from the repo root)."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from natsynth.synth.suspension.hardpoints import load_hardpoints  # noqa: E402
from natsynth.synth.suspension.metrics import solver_curves  # noqa: E402

h = load_hardpoints("examples/suspensions/double_wishbone.toml")
c = {k: float(v[0]) for k, v in solver_curves(h, np.array([0.0])).items()}
P = {k: v * 1000 for k, v in h.points.items()}
fig, (af, asd) = plt.subplots(1, 2, figsize=(12, 5.5))
# front view (y-z), looking rearward along -x: left corner on the right of the centreline
for arm in (("upper_wishbone_inboard_front", "upper_wishbone_outboard"),
            ("lower_wishbone_inboard_front", "lower_wishbone_outboard")):
    a, b = P[arm[0]], P[arm[1]]
    af.plot([a[1], b[1]], [a[2], b[2]], "k-", lw=2)
    af.plot([b[1], c["fvic_y_mm"]], [b[2], c["fvic_z_mm"]], "k:", lw=0.6)
lbj, ubj = P["lower_wishbone_outboard"], P["upper_wishbone_outboard"]
u = (ubj - lbj) / np.linalg.norm(ubj - lbj)
g = lbj + u * (0 - lbj[2]) / u[2]
af.plot([g[1], ubj[1] + 60 * u[1]], [g[2], ubj[2] + 60 * u[2]], "C1-", lw=1.5, label="steering axis (ball joints)")
wc = P["wheel_centre"]
r = h.tyre_radius * 1000
cam = np.radians(c["camber_deg"])
top = wc + r * np.array([0, np.sin(cam), np.cos(cam)])
bot = np.array([0, c["contact_y_mm"], 0])
af.plot([bot[1], top[1]], [bot[2], top[2]], "C0-", lw=4, alpha=0.5, label="wheel plane (camber < 0: top inboard)")
af.plot(wc[1], wc[2], "C0o")
af.plot(bot[1], 0, "C3^", label="contact point")
af.plot([0, bot[1]], [c["roll_centre_z_mm"], 0], "C2--", lw=1, label="contact -> FVIC line")
af.plot(0, c["roll_centre_z_mm"], "C2s", label=f"roll centre z = {c['roll_centre_z_mm']:.1f} mm")
af.annotate("", (g[1], -25), (bot[1], -25), arrowprops=dict(arrowstyle="<->"))
af.text((g[1] + bot[1]) / 2, -60, f"scrub {c['scrub_radius_mm']:.1f} mm\n(< 0: axis meets the ground outboard)",
        ha="center", fontsize=8)
af.text(ubj[1] + 10, ubj[2] + 30, f"KPI {c['kpi_deg']:.2f}°", color="C1")
af.axhline(0, color="0.5", lw=0.8)
af.axvline(0, color="0.5", lw=0.8, ls=":")
af.set_xlim(-100, 1150)
af.set_ylim(-120, 700)
af.set_aspect("equal")
af.set_title(f"front view (y-z), ISO 8855, left corner; FVIC at y = {c['fvic_y_mm'] / 1000:.1f} m (off the plot)",
             fontsize=9)
af.set_xlabel("y, mm (left +)")
af.set_ylabel("z, mm (up +)")
af.legend(fontsize=7, loc="upper left")
# side view (x-z), x forward to the left of the page is ISO's view from the left: draw x to the right
asd.plot([g[0], ubj[0] + 60 * u[0]], [g[2], ubj[2] + 60 * u[2]], "C1-", lw=1.5)
asd.plot([lbj[0], ubj[0]], [lbj[2], ubj[2]], "ko")
th = np.linspace(0, 2 * np.pi, 100)
asd.plot(wc[0] + r * np.cos(th), wc[2] + r * np.sin(th), "C0-", alpha=0.4)
asd.plot(c["contact_x_mm"], 0, "C3^")
asd.annotate("", (g[0], -20), (c["contact_x_mm"], -20), arrowprops=dict(arrowstyle="<->"))
asd.text(g[0], -55, f"trail {c['trail_mm']:.1f} mm (> 0: axis meets the ground ahead)", fontsize=8, ha="center")
asd.text(ubj[0] - 150, ubj[2] + 40, f"caster {c['caster_deg']:.2f}° (> 0: top rearward)", color="C1", fontsize=8)
asd.axhline(0, color="0.5", lw=0.8)
asd.set_aspect("equal")
asd.set_xlim(-400, 400)
asd.set_ylim(-120, 700)
asd.set_title(f"side view (x-z), x forward +; SVIC at x = {c['svic_x_mm'] / 1000:.1f} m, z = {c['svic_z_mm']:.0f} mm",
              fontsize=9)
asd.set_xlabel("x, mm (forward +)")
fig.tight_layout()
fig.savefig("docs/img/suspension_metrics.png", dpi=90)
