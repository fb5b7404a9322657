"""Draw docs/blind-zone.png: the LiDAR's blind zone, side view and top view.

Everything drawn is computed by :mod:`g2nav_safe.memory.blind_zone` from the ``sensor``
settings (the defaults: the Mid-360 model at 0.45 m, beams from -7 to 52 degrees) and
the stack's lowest obstacle (``costmap.min_height_m``): the unobservable region is the
set where :meth:`~g2nav_safe.memory.blind_zone.BlindZone.observable` is false, sampled on
a grid, not a hand-drawn wedge.

    python tools/blind_zone_figure.py [--out docs/blind-zone.png]
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from g2nav_safe.config import StackSettings
from g2nav_safe.memory.blind_zone import BlindZone
from g2nav_safe.types import Twist2D
from guards.base import GuardInput
from guards.registry import make_guard


def main(argv: list[str] | None = None) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/blind-zone.png")
    args = ap.parse_args(argv)

    s = StackSettings()
    bz = BlindZone.from_settings(s.sensor)
    h_min = s.costmap.min_height_m
    H = bz.mount_height_m
    r_low, r_ground = bz.radius_m(h_min), bz.ground_radius_m
    fig, (side, top) = plt.subplots(1, 2, figsize=(14, 5.0), gridspec_kw={"width_ratios": [1.5, 1.0]})

    # side view: distance ahead of the sensor x, height z; a point is blind if a vertical sliver there
    # (height band [z, z + dz]) is crossed by no beam
    xs = np.linspace(0.0, 5.0, 501)
    zs = np.linspace(0.0, 2.0, 401)
    dz = zs[1] - zs[0]
    blind = np.zeros((zs.size, xs.size), dtype=bool)
    pts = np.column_stack([xs, np.zeros_like(xs)])
    for i, z in enumerate(zs):
        blind[i] = ~bz.observable(pts, float(z), float(z + dz))
    side.contourf(xs, zs, blind.astype(float), levels=[0.5, 1.5], colors=["#f4a3a3"])
    for e_deg in (s.sensor.lowest_elevation_deg, s.sensor.highest_elevation_deg):
        t = math.tan(math.radians(e_deg))
        end = min(5.0, -H / t) if t < 0 else 5.0
        side.plot([0, end], [H, H + end * t], color="#1f4e9c", lw=1.5)
    for e_deg in np.linspace(s.sensor.lowest_elevation_deg, s.sensor.highest_elevation_deg, 14)[1:-1]:
        t = math.tan(math.radians(e_deg))
        end = min(5.0, -H / t) if t < 0 else 5.0
        side.plot([0, end], [H, H + end * t], color="#1f4e9c", lw=0.4, alpha=0.5)
    side.axhline(h_min, color="0.3", ls=":", lw=1)
    side.axvline(r_low, color="#b22222", ls="--", lw=1)
    side.axvline(r_ground, color="0.3", ls="--", lw=1)
    for h, label in ((0.15, "box 0.15 m"),):
        r = bz.radius_m(h)
        side.add_patch(plt.Rectangle((r, 0.0), 0.25, h, color="#6b4f2a"))
        side.annotate(f"{label}: seen from {r:.2f} m", (r + 0.12, h), (r + 0.4, 0.55),
                      arrowprops={"arrowstyle": "->", "lw": 0.8}, fontsize=8)
    side.plot([0], [H], "o", color="#1f4e9c")
    side.text(0.05, H + 0.06, f"LiDAR {H:.2f} m", fontsize=8, color="#1f4e9c")
    side.text(r_low + 0.05, 1.2, f"obstacles {h_min:.2f} m tall\nseen from {r_low:.2f} m", fontsize=8,
              color="#b22222")
    side.text(r_ground + 0.05, 1.75, f"ground seen\nfrom {r_ground:.2f} m", fontsize=8, color="0.3")
    side.text(0.35, 0.12, "blind below\nthe lowest beam", fontsize=8, color="#8b0000")
    r_shelf = bz.radius_above_m(0.7)
    side.text(0.02, 1.6, f"blind above the highest beam\n(a table top at 0.7 m: within {r_shelf:.2f} m)",
              fontsize=8, color="#8b0000")
    side.set_xlim(0, 5)
    side.set_ylim(0, 2)
    side.set_xlabel("horizontal distance from the sensor [m]")
    side.set_ylabel("height above the ground [m]")
    side.set_title(f"side view: beams {s.sensor.lowest_elevation_deg:g} to {s.sensor.highest_elevation_deg:g} deg; "
                   "red: no beam passes")

    # top view: the blind disc of the lowest obstacle about the sensor, the start assumption's disc,
    # the footprint, and the region the blind-zone guard checks at full speed
    top.add_patch(Circle((s.sensor.mount_x_m, 0.0), r_low, color="#f4a3a3", label=f"blind for h = {h_min:g} m"))
    start_r = r_low + s.blind_zone.start_free_margin_m
    top.add_patch(Circle((s.sensor.mount_x_m, 0.0), start_r, fill=False, ls="--", color="0.3",
                         label=f"start assumption: free ({start_r:.2f} m)"))
    top.add_patch(Circle((s.sensor.mount_x_m, 0.0), r_ground, fill=False, color="0.5", lw=0.8,
                         label=f"lowest beam on the ground ({r_ground:.2f} m)"))
    top.add_patch(Circle((0.0, 0.0), s.robot.footprint_radius_m, color="#444444", label="footprint"))
    v = s.robot.max_speed_mps
    for w, alpha in ((0.0, 0.8), (0.8, 0.35)):
        cmd = Twist2D(v, w)
        inp = GuardInput(time_s=0.0, cycle=1, points_xyz=None, points_stamp_s=None, measured=cmd, odom_stamp_s=0.0,
                         command=cmd, last_sent=cmd)
        cells = make_guard("blind_zone", s).path_cells(inp, 0.02)  # the guard's own region, sampled finely
        top.plot(cells.xy[:, 0], cells.xy[:, 1], "s", ms=0.6, color="#2e8b57", alpha=alpha,
                 label=(f"checked at {v:g} m/s (straight; turning {w:g} rad/s):\nmust be seen free" if w else None))
    top.set_aspect("equal")
    lim = start_r + 0.3
    top.set_xlim(-lim, lim)
    top.set_ylim(-lim, lim)
    top.set_xlabel("x (forward) [m]")
    top.set_ylabel("y [m]")
    top.set_title("top view, robot frame")
    top.legend(loc="center left", bbox_to_anchor=(1.02, 0.5), fontsize=7, markerscale=8)
    fig.tight_layout()
    fig.savefig(args.out, dpi=100, bbox_inches="tight")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
