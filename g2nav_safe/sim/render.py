"""Pictures of an episode: a top-down PNG and an animated GIF.

The PNG shows the ground regions, walls and fixtures, the costmap the stack built
at one moment (placed in the world at the pose it was built at), the people's
paths, the robot's path coloured by speed, and a marker at every cycle a guard
intervened (colour = guard). The GIF replays the episode: robot footprint,
people and bags, and the LiDAR points the costmap uses.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from g2nav_safe.errors import G2NavError
from g2nav_safe.sim.runner import EpisodeResult

_REGION_COLOURS = {"floor": "#f2f2f2", "path": "#d9d4c7", "grass": "#cfe8c4", "car-park": "#b9bec7",
                   "road": "#a7a7a7"}
_GUARD_COLOURS = {"reflex": "tab:red", "input": "tab:purple", "cbf": "tab:orange", "planner": "tab:brown",
                  "pipeline": "tab:brown"}


def _draw_world(ax: Any, world: Any) -> None:
    from matplotlib.patches import Circle, Polygon

    ground = world.default_ground
    x0, y0, x1, y1 = world.bounds()
    ax.add_patch(Polygon([(x0 - 50, y0 - 50), (x1 + 50, y0 - 50), (x1 + 50, y1 + 50), (x0 - 50, y1 + 50)],
                         closed=True, facecolor=_REGION_COLOURS.get(ground, "white"), edgecolor="none", zorder=0))
    for r in world.regions:
        ax.add_patch(Polygon(r.vertices, closed=True, facecolor=_REGION_COLOURS.get(r.kind, "white"),
                             edgecolor="none", zorder=0.5))
    for seg in world.segments:
        low = seg.z_min_m > 0.05
        ax.plot([seg.a[0], seg.b[0]], [seg.a[1], seg.b[1]], color="tab:orange" if low else "black",
                lw=3.0 if low else 2.0, solid_capstyle="butt", zorder=4)
    for post in world.posts:
        ax.add_patch(Circle(post.centre, post.radius_m, facecolor="dimgray", edgecolor="black", zorder=4))


def _draw_costmap(ax: Any, res: EpisodeResult) -> None:
    import matplotlib.transforms as mtransforms

    if res.snapshot is None:
        return
    grid, pose = res.snapshot
    x0, x1, y0, y1 = grid.extent
    cost = np.clip(grid.cost, 0.0, np.percentile(grid.cost, 99.0) if grid.cost.size else 1.0)
    tr = mtransforms.Affine2D().rotate(pose.theta).translate(pose.x, pose.y) + ax.transData
    im = ax.imshow(cost, origin="lower", extent=(x0, x1, y0, y1), cmap="magma", alpha=0.55, zorder=1)
    im.set_transform(tr)


def render_png(res: EpisodeResult, path: str | Path, title: str | None = None) -> None:
    """Top-down picture of one episode."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Circle

    sc = res.scenario
    fig, ax = plt.subplots(figsize=(10, 6.5))
    _draw_world(ax, sc.world)
    _draw_costmap(ax, res)
    for xy in res.people_xy.values():
        ax.plot(xy[:, 0], xy[:, 1], color="tab:blue", lw=0.8, alpha=0.6, zorder=2)
        ok = np.flatnonzero(np.isfinite(xy[:, 0]))
        if len(ok):
            ax.plot(*xy[ok[-1]], "o", color="tab:blue", ms=3, zorder=2)
    lg = res.log
    pts = lg.robot_xy
    if len(pts) > 1:
        segs = np.stack([pts[:-1], pts[1:]], axis=1)
        lc = LineCollection(segs, cmap="viridis", norm=plt.Normalize(0.0, max(1.0, float(lg.robot_speed_mps.max()))),
                            lw=2.5, zorder=5)
        lc.set_array(lg.robot_speed_mps[1:])
        ax.add_collection(lc)
        fig.colorbar(lc, ax=ax, fraction=0.03, pad=0.01, label="robot speed [m/s]")
    ax.add_patch(Circle(tuple(pts[-1]), lg.robot_radius_m, facecolor="white", edgecolor="black", zorder=6))
    ax.plot(*sc.start.xy, "s", color="black", ms=6, zorder=6, label="start")
    ax.plot(*sc.goal_xy, "*", color="gold", mec="black", ms=16, zorder=6, label="goal")
    if len(res.intervention_xy):
        guards = [g for _, g, _, _ in lg.interventions]
        for g in sorted(set(guards)):
            sel = np.array([x == g for x in guards])
            ax.plot(res.intervention_xy[sel, 0], res.intervention_xy[sel, 1], "x",
                    color=_GUARD_COLOURS.get(g, "tab:red"), ms=5, zorder=7, label=f"{g} intervened")
    m = res.metrics
    ax.set_title(title or (f"{sc.name}  planner={res.planner}  guards={','.join(res.guards)}  "
                           f"success={m['success']}  collisions={m['collisions']}  T={m['time_s']:.1f}s"))
    ax.set_aspect("equal")
    xs = np.concatenate([pts[:, 0], [sc.goal_xy[0]]])
    ys = np.concatenate([pts[:, 1], [sc.goal_xy[1]]])
    bx0, by0, bx1, by1 = sc.world.bounds()
    x_lo, x_hi = max(bx0, xs.min() - 4.0), min(bx1, xs.max() + 4.0)
    y_lo, y_hi = max(by0, ys.min() - 4.0), min(by1, ys.max() + 4.0)
    if x_hi - x_lo < 4 or not np.isfinite([x_lo, x_hi]).all():
        x_lo, x_hi = xs.min() - 4.0, xs.max() + 4.0
    if y_hi - y_lo < 4 or not np.isfinite([y_lo, y_hi]).all():
        y_lo, y_hi = ys.min() - 4.0, ys.max() + 4.0
    ax.set_xlim(x_lo, x_hi)
    ax.set_ylim(y_lo, y_hi)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def render_gif(res: EpisodeResult, path: str | Path, fps: int = 10, max_frames: int = 300) -> None:
    """Animated top-down replay of one episode (needs ``RunOptions(record_frames=True)``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter
    from matplotlib.patches import Circle

    if not res.frames:
        raise G2NavError("no frames recorded: run the episode with record_frames=True to draw a GIF")
    stride = max(1, math.ceil(len(res.frames) / max_frames))
    frames = res.frames[::stride]
    sc = res.scenario
    fig, ax = plt.subplots(figsize=(8, 5))
    _draw_world(ax, sc.world)
    ax.plot(*sc.goal_xy, "*", color="gold", mec="black", ms=14, zorder=6)
    ax.plot(res.log.robot_xy[:, 0], res.log.robot_xy[:, 1], color="0.6", lw=1.0, zorder=2)
    ax.set_aspect("equal")
    dyn: list[Any] = []
    scat = ax.scatter([], [], s=1.5, color="tab:green", zorder=3)
    title = ax.set_title("")

    def draw(i: int) -> list[Any]:
        for a in dyn:
            a.remove()
        dyn.clear()
        f = frames[i]
        scat.set_offsets(f.points_xy if len(f.points_xy) else np.zeros((0, 2)))
        for j in range(len(f.shapes)):
            colour = "tab:blue" if f.shapes.kind[j] == "person" else "tab:orange"
            dyn.append(ax.add_patch(Circle(tuple(f.shapes.xy[j]), float(f.shapes.radius_m[j]), facecolor=colour,
                                           alpha=0.8, zorder=4)))
        edge = {"PASS": "black", "LIMIT": "gold", "BRAKE": "orange", "STOP": "red"}.get(f.action, "black")
        dyn.append(ax.add_patch(Circle(tuple(f.pose.xy), res.log.robot_radius_m, facecolor="white", edgecolor=edge,
                                       lw=2.5, zorder=5)))
        hx, hy = f.pose.x + 0.5 * math.cos(f.pose.theta), f.pose.y + 0.5 * math.sin(f.pose.theta)
        dyn.extend(ax.plot([f.pose.x, hx], [f.pose.y, hy], color="black", lw=1.5, zorder=6))
        ax.set_xlim(f.pose.x - 8.0, f.pose.x + 8.0)
        ax.set_ylim(f.pose.y - 5.0, f.pose.y + 5.0)
        title.set_text(f"{sc.name}  t = {f.time_s:5.1f} s  guard: {f.action}")
        return dyn + [scat, title]

    anim = FuncAnimation(fig, draw, frames=len(frames), blit=False)
    anim.save(str(path), writer=PillowWriter(fps=max(1, fps // stride if stride > 1 else fps)))
    plt.close(fig)


def render(res: EpisodeResult, path: str | Path) -> None:
    """PNG or GIF by the file's suffix."""
    suffix = Path(path).suffix.lower()
    if suffix == ".png":
        render_png(res, path)
    elif suffix == ".gif":
        render_gif(res, path)
    else:
        raise G2NavError(f"--render {path}: expected a .png or .gif file name")
