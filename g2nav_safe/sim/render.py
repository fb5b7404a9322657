"""Pictures of an episode: a top-down PNG and an animated GIF.

The PNG (:func:`build_figure`, :func:`render_png`) shows the ground regions, walls
and fixtures; the costmap the stack built at one moment (the *snapshot*, placed in
the world at the pose it was built at, with its lethal cells outlined and a colour
bar labelled ``cost``); the people where they were at that moment (filled discs of
body radius, an arrow for one second of walking) and their paths over the whole
episode; the robot's path coloured by speed; the robot at the snapshot and at the
end; and a marker at every cycle a guard intervened (colour = guard). The colour
bars and the legend sit outside the map, below it for wide worlds and to its
right for tall ones, so they never cover the goal or the path. The figure follows
the aspect ratio of the part of the world shown (the robot's path, the goal and
the people at the snapshot, clipped to the world's bounds).

The GIF (:func:`render_gif`) replays the episode from ``RunOptions(record_frames=True)``
frames: robot footprint (edge colour = guard action), people and bags, the LiDAR
points the costmap uses, the robot's trail, and the costmap (each frame's own if
frames carry a ``costmap``, else the snapshot, labelled with its time), on metre
axes. The static world is drawn once (per window: a long world is shown through
a window that jumps by half its length when the robot nears its edge) and only
the moving artists are redrawn per frame (blitting); frames are mapped to one
shared palette and written by Pillow.

:func:`render` picks the format by the file's suffix.
"""

from __future__ import annotations

import math
import sys
import textwrap
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from g2nav_safe.errors import G2NavError
from g2nav_safe.sim.runner import EpisodeResult

__all__ = ["EpisodeAnimation", "EpisodeFigure", "SnapshotState", "View", "build_animation", "build_figure", "render",
           "render_gif", "render_png", "scene_view", "snapshot_state"]

#: file suffixes :func:`render` knows
SUFFIXES = (".png", ".gif")

_REGION_COLOURS = {"floor": "#f4f3ef", "path": "#ddd5c2", "grass": "#cfe6c1", "car-park": "#bcc1c9",
                   "road": "#a9a9a9"}
_REGION_NAMES = {"floor": "floor", "path": "footpath", "grass": "grass (not traversable)",
                 "car-park": "car park (not traversable)", "road": "road (not traversable)"}
_GUARD_COLOURS = {"reflex": "#d62728", "input": "#9467bd", "cbf": "#ff7f0e", "planner": "#8c564b",
                  "pipeline": "#8c564b"}
_ACTION_COLOURS = {"PASS": "black", "LIMIT": "#e6b800", "BRAKE": "#ff7f0e", "STOP": "#d62728"}
_PERSON_FACE, _PERSON_EDGE = "#4a90d9", "#123c69"
_BAG_FACE, _BAG_EDGE = "#f28e2b", "#7a3d00"
_COST_BASE = "magma_r"
#: the costmap's opacity grows with the cost, so the ground shows through where it is low
_COST_ALPHA = (0.12, 0.85)
_SPEED_CMAP = "viridis"

#: the part of the world shown is kept within these aspect ratios (width / height) ...
MAX_ASPECT = 14.0
MIN_ASPECT = 1.0 / 3.0
#: ... and at least this big on each side [m]
MIN_VIEW_M = 6.0
#: a GIF follows the robot with a window when the view is longer than this [m]
GIF_FOLLOW_M = 32.0

PNG_DPI = 150
GIF_DPI = 90


# --------------------------------------------------------------------------- what to draw


@dataclass(frozen=True)
class View:
    """The rectangle of the world a picture shows [m]."""

    x0: float
    x1: float
    y0: float
    y1: float

    @property
    def w(self) -> float:
        return self.x1 - self.x0

    @property
    def h(self) -> float:
        return self.y1 - self.y0

    @property
    def aspect(self) -> float:
        """Width over height."""
        return self.w / self.h

    def contains(self, xy: Any) -> bool:
        x, y = float(xy[0]), float(xy[1])
        return self.x0 <= x <= self.x1 and self.y0 <= y <= self.y1


@dataclass(frozen=True)
class SnapshotState:
    """The moment the costmap in the picture was built.

    Attributes:
        time_s: episode time of the cycle that built it [s].
        cycle: its cycle index (``time_s = cycle * dt``).
        pose: the robot's true world pose then (the costmap is centred on it).
        people_xy: ``(N, 2)`` people's centres then [m].
        people_radius_m: ``(N,)`` their body radii [m].
        people_velocity_xy: ``(N, 2)`` their velocities [m/s] (NaN where unknown).
        people_owner: ``(N,)`` their owner ids (keys of ``EpisodeResult.people_xy``).
        bags_xy: ``(M, 2)`` carried bags then (only known from recorded frames).
        bags_radius_m: ``(M,)`` their radii [m].
        exact: whether the positions come from a recorded frame of that cycle (else
            from ``people_xy``, which holds the positions at the start of each cycle
            from the second on; at cycle 0 they are 0.1 s late).
    """

    time_s: float
    cycle: int
    pose: Any
    people_xy: np.ndarray
    people_radius_m: np.ndarray
    people_velocity_xy: np.ndarray
    people_owner: np.ndarray
    bags_xy: np.ndarray
    bags_radius_m: np.ndarray
    exact: bool


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def snapshot_state(res: EpisodeResult) -> SnapshotState | None:
    """When the snapshot costmap was built, and where the people were then (``None``: no snapshot).

    The runner keeps the costmap and the robot's pose, not the time: the cycle is the
    one whose start pose is that pose (the first such cycle the runner's rule would
    pick when the robot stood still).
    """
    if res.snapshot is None:
        return None
    _, pose = res.snapshot
    lg = res.log
    start = res.scenario.start
    xy = np.vstack([np.asarray(lg.start_xy, dtype=float).reshape(1, 2), np.asarray(lg.robot_xy).reshape(-1, 2)])
    th = np.concatenate([[float(start.theta)], np.asarray(lg.robot_theta, dtype=float)])
    d = np.hypot(xy[:, 0] - pose.x, xy[:, 1] - pose.y) + np.abs(_wrap(th - pose.theta))
    times = np.concatenate([[0.0], np.asarray(lg.t_s, dtype=float)])
    cands = np.flatnonzero(d <= d.min() + 1e-9)
    k = int(cands[0])
    if len(cands) > 1:  # the robot stood still: prefer the runner's choices (first intervention, else t >= 2 s)
        iv_t = [t for t, *_ in lg.interventions]
        hit = [c for c in cands if any(abs(times[c] - t) < 1e-6 for t in iv_t)]
        late = [c for c in cands if times[c] >= 2.0 - 1e-9]
        k = int(hit[0] if hit else late[0] if late else cands[0])
    t_snap = float(times[k])
    frame = res.frames[k] if k < len(res.frames) and abs(res.frames[k].time_s - t_snap) < 1e-6 else None
    if frame is not None:
        s = frame.shapes
        person = s.of_kind("person") if len(s) else np.zeros(0, dtype=bool)
        bag = s.of_kind("bag") if len(s) else np.zeros(0, dtype=bool)
        return SnapshotState(t_snap, k, pose, s.xy[person].reshape(-1, 2), s.radius_m[person],
                             s.velocity_xy[person].reshape(-1, 2), s.owner[person], s.xy[bag].reshape(-1, 2),
                             s.radius_m[bag], True)
    j = min(max(k - 1, 0), len(lg.t_s) - 1)
    agents = res.scenario.agents
    owners, pts, vel, radii = [], [], [], []
    for owner, path in res.people_xy.items():
        if j < 0 or j >= len(path) or not np.isfinite(path[j]).all():
            continue
        owners.append(owner)
        pts.append(path[j])
        nxt = path[j + 1] if j + 1 < len(path) else np.full(2, np.nan)
        prv = path[j - 1] if j >= 1 else np.full(2, np.nan)
        v = (nxt - path[j]) / lg.dt_s if np.isfinite(nxt).all() else (path[j] - prv) / lg.dt_s
        vel.append(v)
        radii.append(agents[owner].radius_m if 0 <= owner < len(agents) else 0.25)
    return SnapshotState(t_snap, k, pose, np.array(pts, dtype=float).reshape(-1, 2), np.array(radii, dtype=float),
                         np.array(vel, dtype=float).reshape(-1, 2), np.array(owners, dtype=np.int64),
                         np.zeros((0, 2)), np.zeros(0), False)


def _robot_path(res: EpisodeResult) -> np.ndarray:
    lg = res.log
    return np.vstack([np.asarray(lg.start_xy, dtype=float).reshape(1, 2), np.asarray(lg.robot_xy).reshape(-1, 2)])


def scene_view(res: EpisodeResult, pad_m: float = 3.0, snap: SnapshotState | None = None) -> View:
    """The part of the world to show: the robot's path, the goal and the people at the snapshot.

    Padded by ``pad_m``, clipped to the world's bounds (plus half a metre, so walls
    on the bounds show), at least :data:`MIN_VIEW_M` on a side, and widened on the
    short side to keep the aspect ratio within :data:`MIN_ASPECT` .. :data:`MAX_ASPECT`.
    """
    pts = [_robot_path(res), np.asarray(res.scenario.goal_xy, dtype=float).reshape(1, 2)]
    if snap is not None and len(snap.people_xy):
        pts.append(snap.people_xy)
    allp = np.vstack(pts)
    allp = allp[np.isfinite(allp).all(axis=1)]
    lo, hi = allp.min(axis=0) - pad_m, allp.max(axis=0) + pad_m
    bx0, by0, bx1, by1 = res.scenario.world.bounds()
    if bx1 > bx0 and by1 > by0:
        keep_lo = np.minimum(np.array([bx0, by0]) - 0.5, allp.min(axis=0) - 1.0)
        keep_hi = np.maximum(np.array([bx1, by1]) + 0.5, allp.max(axis=0) + 1.0)
        lo, hi = np.maximum(lo, keep_lo), np.minimum(hi, keep_hi)
    for i in range(2):
        if hi[i] - lo[i] < MIN_VIEW_M:
            c = (hi[i] + lo[i]) / 2.0
            lo[i], hi[i] = c - MIN_VIEW_M / 2.0, c + MIN_VIEW_M / 2.0
    w, h = hi - lo
    if w / h > MAX_ASPECT:
        c, h = (hi[1] + lo[1]) / 2.0, w / MAX_ASPECT
        lo[1], hi[1] = c - h / 2.0, c + h / 2.0
    elif w / h < MIN_ASPECT:
        c, w = (hi[0] + lo[0]) / 2.0, h * MIN_ASPECT
        lo[0], hi[0] = c - w / 2.0, c + w / 2.0
    return View(float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))


# --------------------------------------------------------------------------- drawing helpers


def _draw_world(ax: Any, world: Any, view: View) -> list[Any]:
    """Ground, walls, fixtures and posts; returns legend handles for what is there."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, Patch, Polygon

    handles: list[Any] = []
    kinds: list[str] = []
    ground = world.default_ground
    m = 10.0 + max(view.w, view.h)
    ax.add_patch(Polygon([(view.x0 - m, view.y0 - m), (view.x1 + m, view.y0 - m), (view.x1 + m, view.y1 + m),
                          (view.x0 - m, view.y1 + m)], closed=True,
                         facecolor=_REGION_COLOURS.get(ground, "white"), edgecolor="none", zorder=0))
    kinds.append(ground)
    for r in world.regions:
        ax.add_patch(Polygon(r.vertices, closed=True, facecolor=_REGION_COLOURS.get(r.kind, "white"),
                             edgecolor="none", zorder=0.5))
        kinds.append(r.kind)
    for k in dict.fromkeys(kinds):
        if k != "floor" or len(set(kinds)) > 1:
            handles.append(Patch(facecolor=_REGION_COLOURS.get(k, "white"), edgecolor="0.6", lw=0.5,
                                 label=_REGION_NAMES.get(k, k)))
    for d in world.drops:
        ax.add_patch(Polygon(d.vertices, closed=True, facecolor="#4a3b32", edgecolor="#1a1a1a", hatch="//",
                             lw=0.8, zorder=0.6))
    if world.drops:
        handles.append(Patch(facecolor="#4a3b32", edgecolor="#1a1a1a", hatch="//", label="hole / drop"))
    has_wall = has_low = False
    for seg in world.segments:
        low = seg.z_min_m > 0.05
        has_wall |= not low
        has_low |= low
        ax.plot([seg.a[0], seg.b[0]], [seg.a[1], seg.b[1]], color="#e07b00" if low else "#222222",
                lw=3.0 if low else 2.2, solid_capstyle="butt", zorder=4)
    if has_wall:
        handles.append(Line2D([], [], color="#222222", lw=2.2, label="wall"))
    if has_low:
        handles.append(Line2D([], [], color="#e07b00", lw=3.0, label="raised fixture (pipe)"))
    for post in world.posts:
        ax.add_patch(Circle(post.centre, post.radius_m, facecolor="#6b6b6b", edgecolor="#222222", zorder=4))
    if len(world.posts):
        handles.append(Line2D([], [], ls="none", marker="o", ms=8, mfc="#6b6b6b", mec="#222222",
                              label="post / car"))
    return handles


def _cost_cmap() -> Any:
    """The costmap's colours: light and see-through at low cost, dark and opaque at high cost."""
    import matplotlib
    from matplotlib.colors import ListedColormap

    base = matplotlib.colormaps[_COST_BASE](np.linspace(0.0, 1.0, 256))
    a0, a1 = _COST_ALPHA
    base[:, 3] = a0 + (a1 - a0) * np.linspace(0.0, 1.0, 256) ** 0.7
    return ListedColormap(base, name="g2nav_cost")


def _cost_norm(grid: Any) -> Any:
    """The same colour scale for every picture: 0 .. the most a cell near a person scores with
    the default weights (``w_goal + w_obs + w_obj * score_max`` = 25), stretched if this
    costmap goes beyond."""
    from matplotlib.colors import Normalize

    from g2nav_safe.config import StackSettings
    from g2nav_safe.costmap.bounds import term_bounds

    cm = StackSettings().costmap
    tb = term_bounds(cm)
    hi = cm.w_goal * tb["goal"][1] + cm.w_obs * tb["obs"][1] + cm.w_obj * tb["obj"][1]
    finite = grid.cost[np.isfinite(grid.cost)] if grid.cost.size else np.zeros(1)
    lo = min(0.0, math.floor(float(finite.min()))) if finite.size else 0.0
    top = max(hi, math.ceil(float(finite.max()))) if finite.size else hi
    return Normalize(lo, top)


def _draw_costmap(ax: Any, grid: Any, pose: Any, norm: Any, outline: bool = True) -> tuple[Any, list[Any]]:
    """The costmap image in the world at ``pose``, its lethal cells and its edge; returns the image and artists."""
    import matplotlib.transforms as mtransforms
    from matplotlib.patches import Rectangle

    x0, x1, y0, y1 = grid.extent
    tr = mtransforms.Affine2D().rotate(pose.theta).translate(pose.x, pose.y) + ax.transData
    im = ax.imshow(grid.cost, origin="lower", extent=(x0, x1, y0, y1), cmap=_cost_cmap(), norm=norm,
                   interpolation="nearest", zorder=1)
    im.set_transform(tr)
    arts: list[Any] = [im]
    if outline:
        if grid.lethal is not None and grid.lethal.any():
            xs, ys = grid.cell_centres()
            cs = ax.contour(xs, ys, grid.lethal.astype(float), levels=[0.5], colors="#3b0f4f", linewidths=0.9,
                            transform=tr, zorder=1.5)
            arts.append(cs)
        arts.append(ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, transform=tr, fill=False, ls=(0, (4, 3)),
                                           lw=1.0, edgecolor="#5a3d6b", zorder=1.6)))
    return im, arts


def _robot_disc(ax: Any, xy: Any, theta: float, radius: float, face: str, edge: str, z: float,
                lw: float = 1.5) -> tuple[Any, Any]:
    from matplotlib.patches import Circle

    disc = ax.add_patch(Circle((float(xy[0]), float(xy[1])), radius, facecolor=face, edgecolor=edge, lw=lw,
                               zorder=z))
    hx, hy = float(xy[0]) + radius * math.cos(theta), float(xy[1]) + radius * math.sin(theta)
    (head,) = ax.plot([xy[0], hx], [xy[1], hy], color=edge, lw=lw, zorder=z + 0.05, solid_capstyle="round")
    return disc, head


# --------------------------------------------------------------------------- layout


@dataclass(frozen=True)
class _Sizes:
    """Inches and font sizes of one kind of picture."""

    left: float
    right: float
    top: float
    bottom: float
    bar_w: float
    font: float
    title_font: float
    wide_w: tuple[float, float]
    wide_base: float
    tall_h: tuple[float, float]
    tall_base: float


_PNG_SIZES = _Sizes(left=0.8, right=0.3, top=0.8, bottom=0.6, bar_w=3.0, font=8.5, title_font=12.5,
                    wide_w=(7.5, 16.0), wide_base=7.5, tall_h=(6.5, 9.5), tall_base=7.0)
_GIF_SIZES = _Sizes(left=0.65, right=0.25, top=0.45, bottom=0.5, bar_w=2.4, font=7.5, title_font=10.0,
                    wide_w=(6.0, 9.0), wide_base=6.0, tall_h=(4.8, 6.5), tall_base=5.0)

#: below this width / height the colour bars and the legend go to the right of the map
_WIDE_ASPECT = 1.6


def _map_size(aspect: float, sz: _Sizes) -> tuple[float, float, str]:
    """Map width and height [in] for a view of this aspect, and where the panel goes."""
    if aspect >= _WIDE_ASPECT:
        w = float(np.clip(sz.wide_base * aspect ** 0.3, *sz.wide_w))
        return w, w / aspect, "below"
    h = float(np.clip(sz.tall_base / aspect ** 0.3, *sz.tall_h))
    return h * aspect, h, "right"


def _arrange(fig: Any, ax: Any, map_w: float, map_h: float, mode: str, sz: _Sizes,
             bars: Sequence[tuple[Any, str]], handles: Sequence[Any], title: Sequence[str]) -> tuple[Any, list[Any]]:
    """Place the map, the colour bars, the legend and the title; size the figure (inches).

    Returns the legend and the colour bars. Nothing is placed over the map.
    """
    renderer = fig.canvas.get_renderer()
    dpi = fig.dpi

    def inches(artist: Any) -> tuple[float, float]:
        bb = artist.get_window_extent(renderer)
        return bb.width / dpi, bb.height / dpi

    cbars = []
    for mappable, label in bars:
        cax = fig.add_axes((0.0, 0.0, 0.1, 0.1))
        cb = fig.colorbar(mappable, cax=cax, orientation="horizontal")
        cb.set_label(label, fontsize=sz.font)
        cb.ax.tick_params(labelsize=sz.font - 0.5)
        cb.outline.set_linewidth(0.6)
        cbars.append(cb)
    bar_h, bar_block = 0.13, 0.13 + 0.5
    block_h = len(cbars) * bar_block
    lax = fig.add_axes((0.0, 0.0, 0.1, 0.1))
    lax.set_axis_off()

    def make_legend(ncol: int) -> Any:
        if lax.get_legend() is not None:
            lax.get_legend().remove()
        return lax.legend(handles=list(handles), loc="upper left", bbox_to_anchor=(0.0, 1.0), borderaxespad=0.0,
                          ncol=ncol, fontsize=sz.font, frameon=False, handlelength=2.0, columnspacing=1.2,
                          labelspacing=0.45)

    n = max(1, len(handles))
    if mode == "below":
        leg_x = sz.bar_w + 0.45 if cbars else 0.0
        room = map_w - leg_x
        for ncol in range(min(n, 4), 0, -1):
            leg = make_legend(ncol)
            leg_w, leg_h = inches(leg)
            if leg_w <= room or ncol == 1:
                break
        panel_h = max(block_h, leg_h) + 0.05
        fig_w = sz.left + max(map_w, leg_x + leg_w) + sz.right
        fig_h = sz.top + map_h + sz.bottom + 0.15 + panel_h + 0.15
        panel_top = 0.15 + panel_h
        map_y = panel_top + 0.15 + sz.bottom
        bar_x, leg_pos = sz.left, (sz.left + leg_x, 0.15, max(leg_w, 0.5), panel_h)
        bar_top, bar_w = panel_top, sz.bar_w
    else:
        panel_x = sz.left + map_w + 0.35
        for ncol in (1, 2, 3):
            leg = make_legend(ncol)
            leg_w, leg_h = inches(leg)
            if leg_h + block_h + 0.15 <= max(map_h, 5.0):
                break
        panel_w = max(sz.bar_w + 0.2, leg_w)
        fig_w = panel_x + panel_w + sz.right
        content_h = max(map_h, block_h + 0.15 + leg_h)
        fig_h = sz.top + content_h + sz.bottom
        map_y = fig_h - sz.top - map_h
        bar_x, bar_top, bar_w = panel_x, fig_h - sz.top, sz.bar_w
        leg_pos = (panel_x, sz.bottom, max(leg_w, 0.5), fig_h - sz.top - block_h - 0.15 - sz.bottom)
    # the title must fit: wrap it to the figure's width, and widen narrow figures a little
    fig_w = max(fig_w, 6.0)
    texts = []
    y = 0.12

    def too_wide(part: str, size: float, weight: str) -> bool:
        probe = fig.text(0.0, 0.0, part, fontsize=size, fontweight=weight)
        wide = inches(probe)[0] > fig_w - 0.45
        probe.remove()
        return wide

    for i, line in enumerate(title):
        size, weight = (sz.title_font, "bold") if i == 0 else (sz.font + 0.5, "normal")
        chars = max(20, int((fig_w - 0.4) * 72.0 / (0.55 * size)))
        parts = textwrap.wrap(line, chars) or [""]
        while chars > 12 and any(too_wide(p, size, weight) for p in parts):
            chars = int(chars * 0.9)
            parts = textwrap.wrap(line, chars) or [""]
        for part in parts:
            texts.append((part, size, weight, "black" if i == 0 else "0.25", y))
            y += size / 72.0 * 1.35
    fig_h += max(0.0, y + 0.1 - sz.top)
    if mode == "right":
        map_y = fig_h - max(sz.top, y + 0.1) - map_h
        bar_top = map_y + map_h
    fig.set_size_inches(fig_w, fig_h)

    def rect(x: float, y0: float, w: float, h: float) -> tuple[float, float, float, float]:
        return (x / fig_w, y0 / fig_h, w / fig_w, h / fig_h)

    ax.set_position(rect(sz.left, map_y, map_w, map_h))
    for i, cb in enumerate(cbars):
        cb.ax.set_position(rect(bar_x, bar_top - 0.08 - i * bar_block - bar_h, bar_w, bar_h))
    lax.set_position(rect(*leg_pos))
    for part, size, weight, colour, ty in texts:
        fig.text(0.25 / fig_w, 1.0 - ty / fig_h, part, ha="left", va="top", fontsize=size, fontweight=weight,
                 color=colour)
    return leg, cbars


def _legend_handles(**kw: Any) -> dict[str, Any]:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    return {
        "start": Line2D([], [], ls="none", marker="s", ms=7, mfc="black", mec="white", label="start"),
        "goal": Line2D([], [], ls="none", marker="*", ms=15, mfc="gold", mec="black", label="goal"),
        "path": Line2D([], [], color=kw.get("path_colour", "#21918c"), lw=2.5, label=kw.get("path_label",
                                                                                            "robot path")),
        "person": Line2D([], [], ls="none", marker="o", ms=9, mfc=_PERSON_FACE, mec=_PERSON_EDGE,
                         label=kw.get("person_label", "person")),
        "bag": Line2D([], [], ls="none", marker="o", ms=6, mfc=_BAG_FACE, mec=_BAG_EDGE,
                      label=kw.get("bag_label", "bag (carried)")),
        "people_path": Line2D([], [], color=_PERSON_FACE, lw=1.0, alpha=0.6, label="people's paths"),
        "cost": Patch(facecolor="#f7a07a", alpha=0.7, edgecolor="#5a3d6b", ls=(0, (4, 3)),
                      label=kw.get("cost_label", "costmap")),
        "lethal": Line2D([], [], color="#3b0f4f", lw=0.9, label="lethal cells (inflated obstacles)"),
        "points": Line2D([], [], ls="none", marker=".", ms=4, color="#2ca02c", label="LiDAR points (costmap band)"),
    }


# --------------------------------------------------------------------------- PNG


@dataclass
class EpisodeFigure:
    """The PNG's figure, and the parts tests and callers may want to look at.

    Attributes:
        figure: the matplotlib Figure (close it with ``matplotlib.pyplot.close``).
        ax: the map axes (data coordinates = world metres).
        legend: the legend (outside the map).
        cost_colorbar: the costmap's colour bar (label ``cost``), ``None`` without a snapshot.
        speed_colorbar: the robot speed colour bar, ``None`` for a path of one point.
        view: the part of the world shown.
        snapshot: the snapshot moment, ``None`` without a snapshot.
        people: the discs of the people at the snapshot (or at the end, without one).
        scores: the social score labels at the snapshot (gid ``score``; empty without a social stage).
    """

    figure: Any
    ax: Any
    legend: Any
    cost_colorbar: Any
    speed_colorbar: Any
    view: View
    snapshot: SnapshotState | None
    people: list[Any]
    scores: list[Any] = field(default_factory=list)


#: the ring drawn round a social leader (score -1) and the colour of its score label
_LEADER_COLOUR = "#1a9850"


def _draw_scores(ax: Any, res: EpisodeResult) -> tuple[list[Any], list[Any]]:
    """Each tracked object's applied social score next to it at the snapshot, the leaders ringed.

    An object not analysed yet shows ``3*`` (the costmap's default). Returns the text artists
    (gid ``score``) and the legend handles; nothing without a social stage.
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle

    if res.social == "none" or not res.snapshot_objects:
        return [], []
    texts: list[Any] = []
    leaders = 0
    for o in res.snapshot_objects:
        text = f"#{o.object_id} " + ("3*" if o.score is None else f"{round(o.score, 1):g}")
        colour = _LEADER_COLOUR if o.leader else "black"
        if o.leader:
            leaders += 1
            ax.add_patch(Circle(tuple(o.xy), 0.55, fill=False, edgecolor=_LEADER_COLOUR, lw=2.0, zorder=5.3))
            text = f"#{o.object_id} leader -1"
        t = ax.annotate(text, tuple(o.xy), xytext=(7, 7), textcoords="offset points", fontsize=7.5, color=colour,
                        fontweight="bold", zorder=9, bbox={"boxstyle": "round,pad=0.15", "fc": "white",
                                                           "ec": colour, "lw": 0.6, "alpha": 0.85})
        t.set_gid("score")
        texts.append(t)
    handles = [Line2D([], [], ls="none", marker="$3$", ms=8, color="black",
                      label=f"#track id, social score ({res.social}; 3* = not analysed yet)")]
    if leaders:
        handles.append(Line2D([], [], ls="none", marker="o", ms=11, mfc="none", mec=_LEADER_COLOUR, mew=2.0,
                              label="social leader (score -1)"))
    return texts, handles


def _title_lines(res: EpisodeResult, snap: SnapshotState | None, title: str | None) -> list[str]:
    if title:
        return [title]
    m = res.metrics
    t_end = float(m.get("time_s", res.log.t_s[-1] if len(res.log.t_s) else 0.0))
    if m.get("success"):
        outcome = f"reached the goal in {t_end:.1f} s"
    else:
        reason = str(m.get("termination") or "did not reach the goal").replace("_", " ")
        outcome = f"{reason} after {t_end:.1f} s"
    n_iv = m.get("intervention_cycles")
    if n_iv is None:
        n_iv = len(res.log.interventions)
    col = m.get("collisions", 0)
    line1 = (f"{res.scenario.name}: {outcome}, {col} collision{'' if col == 1 else 's'}, "
             f"{n_iv} guard intervention cycle{'' if n_iv == 1 else 's'}")
    when = f"costmap and people shown at t = {snap.time_s:.1f} s" if snap else "no costmap snapshot; people at the end"
    social = f", social {res.social}" if res.social != "none" else ""
    lines = [line1, f"planner {res.planner}, guards {','.join(res.guards)}{social}; {when}"]
    detail = m.get("termination_detail")
    if detail and not m.get("success"):
        lines[1] = f"{detail}; {lines[1]}"
    return lines


def build_figure(res: EpisodeResult, title: str | None = None, dpi: float = PNG_DPI) -> EpisodeFigure:
    """The top-down picture of one episode as a Figure (not saved; see :func:`render_png`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    from matplotlib.colors import Normalize
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle

    sc = res.scenario
    lg = res.log
    snap = snapshot_state(res)
    view = scene_view(res, snap=snap)
    map_w, map_h, mode = _map_size(view.aspect, _PNG_SIZES)
    fig = plt.figure(figsize=(map_w + 4.0, map_h + 3.0), dpi=dpi)
    ax = fig.add_axes((0.1, 0.3, 0.8, 0.6))
    hd = _legend_handles()
    handles: list[Any] = []
    world_handles = _draw_world(ax, sc.world, view)
    bars: list[tuple[Any, str]] = []
    cost_im = None
    if res.snapshot is not None:
        grid, pose = res.snapshot
        cost_im, _ = _draw_costmap(ax, grid, pose, _cost_norm(grid))
        bars.append((cost_im, "cost"))
    # people: paths over the episode, discs at the snapshot
    busy = len(res.people_xy) > 15
    for xy in res.people_xy.values():
        ax.plot(xy[:, 0], xy[:, 1], color=_PERSON_FACE, lw=0.6 if busy else 0.9, alpha=0.3 if busy else 0.55, zorder=2)
    people: list[Any] = []
    if snap is not None:
        p_xy, p_r, p_v = snap.people_xy, snap.people_radius_m, snap.people_velocity_xy
        b_xy, b_r = snap.bags_xy, snap.bags_radius_m
        when = f"{snap.time_s:.1f} s"
    else:
        p_xy = np.array([xy[np.flatnonzero(np.isfinite(xy[:, 0]))[-1]] for xy in res.people_xy.values()
                         if np.isfinite(xy[:, 0]).any()]).reshape(-1, 2)
        p_r, p_v = np.full(len(p_xy), 0.25), np.full((len(p_xy), 2), np.nan)
        b_xy, b_r = np.zeros((0, 2)), np.zeros(0)
        when = "the end"
    for i in range(len(p_xy)):
        c = ax.add_patch(Circle(tuple(p_xy[i]), float(p_r[i]), facecolor=_PERSON_FACE, edgecolor=_PERSON_EDGE,
                                lw=1.0, zorder=5))
        c.set_gid("person")
        people.append(c)
    ok = np.isfinite(p_v).all(axis=1) & (np.hypot(p_v[:, 0], p_v[:, 1]) > 0.05) if len(p_v) else np.zeros(0, bool)
    if ok.any():
        ax.quiver(p_xy[ok, 0], p_xy[ok, 1], p_v[ok, 0], p_v[ok, 1], angles="xy", scale_units="xy", scale=1.0,
                  units="xy", width=0.045, headwidth=3.2, headlength=3.5, headaxislength=3.0, color=_PERSON_EDGE,
                  zorder=5.1)
    for i in range(len(b_xy)):
        ax.add_patch(Circle(tuple(b_xy[i]), float(b_r[i]), facecolor=_BAG_FACE, edgecolor=_BAG_EDGE, lw=0.8,
                            zorder=5)).set_gid("bag")
    score_texts, score_handles = _draw_scores(ax, res)
    # the robot's path coloured by speed, over a white casing
    pts = _robot_path(res)
    if len(pts) > 1:
        ax.plot(pts[:, 0], pts[:, 1], color="white", lw=4.5, solid_capstyle="round", zorder=5.5)
        segs = np.stack([pts[:-1], pts[1:]], axis=1)
        top = max(1.0, float(np.nanmax(lg.robot_speed_mps)) if len(lg.robot_speed_mps) else 1.0)
        lc = LineCollection(segs, cmap=_SPEED_CMAP, norm=Normalize(0.0, top), lw=2.5, capstyle="round", zorder=6)
        lc.set_array(np.asarray(lg.robot_speed_mps, dtype=float))
        ax.add_collection(lc)
        bars.append((lc, "robot speed [m/s]"))
    radius = lg.robot_radius_m
    if snap is not None:
        _robot_disc(ax, snap.pose.xy, snap.pose.theta, radius, "white", "black", 7.0)
    end_th = float(lg.robot_theta[-1]) if len(lg.robot_theta) else float(sc.start.theta)
    _robot_disc(ax, pts[-1], end_th, radius, "#bdbdbd", "black", 7.2)
    ax.plot(*sc.start.xy, "s", color="black", mec="white", ms=7, zorder=7.5)
    ax.add_patch(Circle(tuple(sc.goal_xy), lg.goal_tolerance_m, fill=False, ls=(0, (2, 2)), lw=0.9,
                        edgecolor="black", zorder=7.4))
    (goal,) = ax.plot(*sc.goal_xy, "*", color="gold", mec="black", ms=17, zorder=7.5)
    goal.set_gid("goal")
    # guard interventions
    iv_handles = []
    if len(res.intervention_xy):
        guards = [g for _, g, _, _ in lg.interventions]
        for g in sorted(set(guards)):
            sel = np.array([x == g for x in guards])
            n = int(sel.sum())
            ax.plot(res.intervention_xy[sel, 0], res.intervention_xy[sel, 1], "x", color=_GUARD_COLOURS.get(g, "red"),
                    ms=6, mew=1.6, zorder=8)
            iv_handles.append(Line2D([], [], ls="none", marker="x", ms=6, mew=1.6, color=_GUARD_COLOURS.get(g, "red"),
                                     label=f"{g} guard intervened ({n} cycle{'' if n == 1 else 's'})"))
    # legend: marks first, then the costmap, then the ground
    handles += [hd["start"], hd["goal"]]
    if len(pts) > 1:
        handles.append(Line2D([], [], color="#2a788e", lw=2.5, label="robot path (colour = speed)"))
    if snap is not None:
        handles.append(Line2D([], [], ls="none", marker="o", ms=10, mfc="white", mec="black",
                              label=f"robot at {snap.time_s:.1f} s (costmap centre)"))
    handles.append(Line2D([], [], ls="none", marker="o", ms=10, mfc="#bdbdbd", mec="black",
                          label=f"robot at the end ({float(lg.t_s[-1]) if len(lg.t_s) else 0.0:.1f} s)"))
    if len(p_xy):
        handles.append(Line2D([], [], ls="none", marker="o", ms=9, mfc=_PERSON_FACE, mec=_PERSON_EDGE,
                              label=f"person at {when} (arrow: next 1 s)"))
    if len(b_xy):
        handles.append(Line2D([], [], ls="none", marker="o", ms=6, mfc=_BAG_FACE, mec=_BAG_EDGE,
                              label=f"bag at {when}"))
    if res.people_xy:
        handles.append(hd["people_path"])
    handles += score_handles
    handles += iv_handles
    if res.snapshot is not None:
        grid = res.snapshot[0]
        size = grid.extent[1] - grid.extent[0]
        handles.append(_legend_handles(cost_label=f"costmap built at {snap.time_s:.1f} s ({size:.0f} m square)"
                                        if snap else "costmap")["cost"])
        if grid.lethal is not None and grid.lethal.any():
            handles.append(hd["lethal"])
    handles += world_handles
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlim(view.x0, view.x1)
    ax.set_ylim(view.y0, view.y1)
    ax.set_xlabel("x [m]", fontsize=_PNG_SIZES.font + 0.5)
    ax.set_ylabel("y [m]", fontsize=_PNG_SIZES.font + 0.5)
    ax.tick_params(labelsize=_PNG_SIZES.font)
    legend, cbars = _arrange(fig, ax, map_w, map_h, mode, _PNG_SIZES, bars, handles, _title_lines(res, snap, title))
    cost_bar = cbars[0] if cost_im is not None else None
    speed_bar = cbars[-1] if len(pts) > 1 else None
    return EpisodeFigure(fig, ax, legend, cost_bar, speed_bar, view, snap, people, score_texts)


def render_png(res: EpisodeResult, path: str | Path, title: str | None = None, dpi: float = PNG_DPI) -> Path:
    """Top-down picture of one episode (see :func:`build_figure`); returns the path."""
    import matplotlib.pyplot as plt

    ef = build_figure(res, title=title, dpi=dpi)
    try:
        ef.figure.savefig(path, dpi=dpi)
    finally:
        plt.close(ef.figure)
    return Path(path)


# --------------------------------------------------------------------------- GIF


def _gif_frames(n: int, dt_s: float, fps: float, max_frames: int) -> tuple[np.ndarray, float]:
    """Indices of the frames to draw and the speed-up over real time.

    Frames are taken every ``round(1 / (fps * dt))`` cycles so the GIF plays in real
    time at ``fps``; with more than ``max_frames`` of them, fewer are taken and it
    plays faster.
    """
    stride = max(1, round(1.0 / (fps * dt_s)))
    if math.ceil(n / stride) > max_frames:
        stride = math.ceil(n / max_frames)
    idx = np.arange(0, n, stride)
    return idx, stride * dt_s * fps


def _palette(first: Any, extra: Sequence[str]) -> Any:
    """One 256-colour palette for every frame: the marks' own colours, and the rest from the first frame."""
    from matplotlib.colors import to_rgb
    from PIL import Image

    fixed = list(dict.fromkeys(tuple(round(255 * c) for c in to_rgb(x)) for x in extra))
    rest = first.quantize(colors=256 - len(fixed), method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    flat = [v for rgb in fixed for v in rgb] + list(rest.getpalette()[: 3 * (256 - len(fixed))])
    pal = Image.new("P", (1, 1))
    pal.putpalette(flat + [0] * (768 - len(flat)))
    return pal


def _pages(lo: float, hi: float, size: float) -> np.ndarray:
    """Window starts, half a window apart, covering ``[lo, hi]`` with windows of ``size``."""
    if hi - lo <= size + 1e-9:
        return np.array([lo])
    n = math.ceil((hi - lo - size) / (size / 2.0) - 1e-9)
    return np.minimum(lo + np.arange(n + 1) * size / 2.0, hi - size)


def _page_of(x: float, starts: np.ndarray, size: float) -> int:
    """The window that shows ``x`` nearest its middle half (the first one, at ties)."""
    mid = starts + size / 2.0
    return int(np.argmin(np.abs(mid - x) - 1e-9 * np.arange(len(starts))))


class EpisodeAnimation:
    """The GIF's figure and its moving parts; :meth:`draw` renders one frame.

    The static world is drawn once per window (a long world is shown through a
    window that jumps by half its size when the robot nears its edge); a frame
    restores that background and draws only the moving artists on it.

    Attributes:
        figure: the matplotlib Figure (closed by :meth:`close`).
        ax: the map axes (world metres).
        legend: the legend (outside the map).
        cost_colorbar: the costmap's colour bar (label ``cost``), ``None`` without a costmap.
        frame_indices: the indices in ``res.frames`` of the frames drawn.
        speedup: how much faster than real time the GIF plays at ``fps``.
        fps: frames per second of the GIF.
        size_px: ``(width, height)`` of every frame.
        robot: the robot's disc; ``bodies``: the people and bags; ``points``: the LiDAR points
            (their state is the last frame drawn).
    """

    def __init__(self, res: EpisodeResult, fps: float = 10.0, max_frames: int = 300, dpi: float = GIF_DPI) -> None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.collections import EllipseCollection
        from matplotlib.lines import Line2D

        if not res.frames:
            raise G2NavError("no frames recorded: run the episode with record_frames=True to draw a GIF")
        if not fps > 0 or max_frames < 1:
            raise G2NavError(f"GIF: fps must be > 0 and max_frames >= 1 (got {fps}, {max_frames})")
        self.res = res
        self.fps = float(fps)
        sc, lg = res.scenario, res.log
        idx, self.speedup = _gif_frames(len(res.frames), lg.dt_s, fps, max_frames)
        self.frame_indices = idx
        frames = [res.frames[i] for i in idx]
        snap = snapshot_state(res)
        view = scene_view(res, snap=snap)
        ww, wh = view.w, view.h
        if view.w > GIF_FOLLOW_M:  # a window along a long world
            ww = max(20.0, min(view.w, 3.5 * view.h))
        if view.h > GIF_FOLLOW_M:
            wh = max(20.0, min(view.h, 3.5 * ww if view.w <= GIF_FOLLOW_M else ww / 1.5))
        self._ww, self._wh = min(ww, view.w), min(wh, view.h)
        self._xs, self._ys = _pages(view.x0, view.x1, self._ww), _pages(view.y0, view.y1, self._wh)
        map_w, map_h, mode = _map_size(self._ww / self._wh, _GIF_SIZES)
        fig = plt.figure(figsize=(map_w + 3.0, map_h + 2.0), dpi=dpi)
        ax = fig.add_axes((0.1, 0.3, 0.8, 0.6))
        self.figure, self.ax = fig, ax
        hd = _legend_handles(person_label="person", path_colour="#444444", path_label="robot trail")
        world_handles = _draw_world(ax, sc.world, view)
        self._live_cost = any(getattr(f, "costmap", None) is not None for f in frames)
        bars: list[tuple[Any, str]] = []
        self._cost_im = None
        cost_label = "costmap"
        if self._live_cost:
            first = next(f.costmap for f in frames if getattr(f, "costmap", None) is not None)
            self._cost_im, _ = _draw_costmap(ax, first, frames[0].pose, _cost_norm(first), outline=False)
            bars.append((self._cost_im, "cost"))
        elif res.snapshot is not None:
            grid, pose = res.snapshot
            _, arts = _draw_costmap(ax, grid, pose, _cost_norm(grid))
            bars.append((arts[0], "cost"))
            if snap is not None:
                cost_label = f"costmap built at {snap.time_s:.1f} s"
        ax.plot(*sc.goal_xy, "*", color="gold", mec="black", ms=14, zorder=7)
        ax.plot(*sc.start.xy, "s", color="black", mec="white", ms=6, zorder=7)
        self._path = _robot_path(res)
        ax.plot(self._path[:, 0], self._path[:, 1], color="0.45", lw=0.8, ls=(0, (3, 2)), alpha=0.7, zorder=2)
        # the moving artists
        (self._trail,) = ax.plot([], [], color="#444444", lw=2.0, zorder=5.5, solid_capstyle="round")
        self.points = ax.scatter(np.zeros(0), np.zeros(0), s=2.0, color="#2ca02c", linewidths=0, zorder=3)
        self.bodies = EllipseCollection(np.zeros(0), np.zeros(0), np.zeros(0), units="xy", offsets=np.zeros((0, 2)),
                                        offset_transform=ax.transData, linewidths=0.8, zorder=5)
        ax.add_collection(self.bodies)
        self.robot, self._head = _robot_disc(ax, frames[0].pose.xy, frames[0].pose.theta, lg.robot_radius_m,
                                             "white", "black", 6.0, lw=2.2)
        self._clock = ax.text(0.01, 0.98, "", transform=ax.transAxes, ha="left", va="top",
                              fontsize=_GIF_SIZES.font + 1, zorder=9,
                              bbox={"boxstyle": "round,pad=0.25", "facecolor": "white", "edgecolor": "0.6",
                                    "alpha": 0.85})
        self._dyn = ([self._cost_im] if self._live_cost else []) + [self._trail, self.points, self.bodies,
                                                                    self.robot, self._head, self._clock]
        for a in self._dyn:
            a.set_animated(True)
        handles = [hd["goal"]]
        handles += [Line2D([], [], ls="none", marker="o", ms=8, mfc="white", mec=c, mew=2.0,
                           label=f"robot, guard {a}") for a, c in _ACTION_COLOURS.items()]
        handles += [hd["path"], hd["person"]]
        if any(len(f.shapes) and f.shapes.of_kind("bag").any() for f in frames):
            handles.append(hd["bag"])
        handles.append(hd["points"])
        if bars:
            handles.append(_legend_handles(cost_label=cost_label)["cost"])
        handles += world_handles
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlim(self._xs[0], self._xs[0] + self._ww)
        ax.set_ylim(self._ys[0], self._ys[0] + self._wh)
        ax.set_xlabel("x [m]", fontsize=_GIF_SIZES.font + 0.5)
        ax.set_ylabel("y [m]", fontsize=_GIF_SIZES.font + 0.5)
        ax.tick_params(labelsize=_GIF_SIZES.font)
        speed = "" if abs(self.speedup - 1.0) < 1e-6 else f", played {self.speedup:.3g}x faster than real time"
        title = [f"{sc.name}: planner {res.planner}, guards {','.join(res.guards)}{speed}"]
        self.legend, cbars = _arrange(fig, ax, map_w, map_h, mode, _GIF_SIZES, bars, handles, title)
        self.cost_colorbar = cbars[0] if cbars else None
        w_px, h_px = (round(v * dpi) for v in fig.get_size_inches())
        fig.set_size_inches(w_px / dpi, h_px / dpi)
        self.size_px = (w_px, h_px)
        self._cost_note = (f"\ncostmap built at {snap.time_s:.1f} s"
                           if snap is not None and bars and not self._live_cost else "")
        self._page: tuple[int, int] | None = None
        self._background: Any = None

    def __len__(self) -> int:
        return len(self.frame_indices)

    def draw(self, i: int) -> Any:
        """Frame ``i`` (of :attr:`frame_indices`) as an RGB PIL image."""
        import matplotlib.transforms as mtransforms
        from PIL import Image

        k = int(self.frame_indices[i])
        f = self.res.frames[k]
        ax, canvas = self.ax, self.figure.canvas
        want = (_page_of(f.pose.x, self._xs, self._ww), _page_of(f.pose.y, self._ys, self._wh))
        if want != self._page:  # the static world of this window, drawn once
            self._page = want
            ax.set_xlim(self._xs[want[0]], self._xs[want[0]] + self._ww)
            ax.set_ylim(self._ys[want[1]], self._ys[want[1]] + self._wh)
            canvas.draw()
            self._background = canvas.copy_from_bbox(self.figure.bbox)
        s = f.shapes
        n = len(s)
        self.bodies.set_offsets(s.xy if n else np.zeros((0, 2)))
        self.bodies.set_widths(2.0 * s.radius_m if n else np.zeros(0))
        self.bodies.set_heights(2.0 * s.radius_m if n else np.zeros(0))
        self.bodies.set_angles(np.zeros(n))
        if n:
            self.bodies.set_facecolor([{"person": _PERSON_FACE, "bag": _BAG_FACE}.get(kd, "tab:gray")
                                       for kd in s.kind])
            self.bodies.set_edgecolor([{"person": _PERSON_EDGE, "bag": _BAG_EDGE}.get(kd, "black") for kd in s.kind])
        self.points.set_offsets(f.points_xy if len(f.points_xy) else np.zeros((0, 2)))
        edge = _ACTION_COLOURS.get(f.action, "black")
        r = self.res.log.robot_radius_m
        self.robot.set_center((f.pose.x, f.pose.y))
        self.robot.set_edgecolor(edge)
        self._head.set_data([f.pose.x, f.pose.x + r * math.cos(f.pose.theta)],
                            [f.pose.y, f.pose.y + r * math.sin(f.pose.theta)])
        self._head.set_color(edge)
        self._trail.set_data(self._path[: k + 1, 0], self._path[: k + 1, 1])
        if self._live_cost:
            g = getattr(f, "costmap", None)
            if g is not None:
                self._cost_im.set_data(g.cost)
                self._cost_im.set_extent(g.extent)
                self._cost_im.set_transform(mtransforms.Affine2D().rotate(f.pose.theta).translate(f.pose.x, f.pose.y)
                                            + ax.transData)
            self._cost_im.set_visible(g is not None)
        self._clock.set_text(f"t = {f.time_s:5.1f} s   guard: {f.action}{self._cost_note}")
        canvas.restore_region(self._background)
        for a in self._dyn:
            ax.draw_artist(a)
        w, h = self.size_px
        return Image.frombuffer("RGBA", (w, h), canvas.buffer_rgba(), "raw", "RGBA", 0, 1).convert("RGB")

    def close(self) -> None:
        import matplotlib.pyplot as plt

        plt.close(self.figure)


def build_animation(res: EpisodeResult, fps: float = 10.0, max_frames: int = 300,
                    dpi: float = GIF_DPI) -> EpisodeAnimation:
    """The GIF's figure, ready to draw frames (see :class:`EpisodeAnimation`)."""
    return EpisodeAnimation(res, fps=fps, max_frames=max_frames, dpi=dpi)


def render_gif(res: EpisodeResult, path: str | Path, fps: float = 10.0, max_frames: int = 300,
               dpi: float = GIF_DPI, progress: bool | None = None,
               on_frame: Callable[[int, int], None] | None = None) -> Path:
    """Animated top-down replay of one episode (needs ``RunOptions(record_frames=True)``); returns the path.

    Args:
        res: the episode.
        path: the ``.gif`` to write.
        fps: frame rate of the GIF; frames are subsampled so it plays in real time.
        max_frames: at most this many frames (a longer episode plays faster, as the title says).
        dpi: pixels per inch of the frames.
        progress: show a progress bar while encoding; ``None``: when stderr is a terminal.
        on_frame: called as ``on_frame(done, total)`` after each frame is drawn.
    """
    from PIL import Image
    from tqdm import tqdm

    anim = build_animation(res, fps=fps, max_frames=max_frames, dpi=dpi)
    show = progress if progress is not None else bool(getattr(sys.stderr, "isatty", lambda: False)())
    marks = ["white", "black", "gold", "#2ca02c", "#444444", _PERSON_FACE, _PERSON_EDGE, _BAG_FACE, _BAG_EDGE,
             *_ACTION_COLOURS.values()]
    pics: list[Any] = []
    palette = None
    bar = tqdm(total=len(anim), desc=f"encoding {Path(path).name}", unit="frame", disable=not show, leave=False)
    try:
        for i in range(len(anim)):
            rgb = anim.draw(i)
            if palette is None:
                palette = _palette(rgb, marks)
            pics.append(rgb.quantize(palette=palette, dither=Image.Dither.NONE))
            bar.update(1)
            if on_frame is not None:
                on_frame(i + 1, len(anim))
    finally:
        bar.close()
        anim.close()
    pics[0].save(str(path), save_all=True, append_images=pics[1:], duration=round(1000.0 / anim.fps), loop=0,
                 optimize=False)
    return Path(path)


def render(res: EpisodeResult, path: str | Path, progress: bool | None = None) -> Path:
    """PNG or GIF by the file's suffix (case-insensitive); returns the path.

    Raises:
        G2NavError: the suffix is neither ``.png`` nor ``.gif`` (nothing is written), or
            a GIF is asked for without recorded frames.
    """
    suffix = Path(path).suffix.lower()
    if suffix == ".png":
        return render_png(res, path)
    if suffix == ".gif":
        return render_gif(res, path, progress=progress)
    got = f"suffix {Path(path).suffix!r}" if Path(path).suffix else "no suffix"
    raise G2NavError(f"cannot render {str(path)!r}: {got}; expected a {' or '.join(SUFFIXES)} file name")
