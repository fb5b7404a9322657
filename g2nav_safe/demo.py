"""A small closed loop over the named scenes: the stack drives a kinematic robot.

This is the project's first main job while the full simulator (issue 3) is
being built: it exercises costmap, planner (with fallback), guards, Pure
Pursuit and the audit log end to end on the scenes of :mod:`g2nav_safe.scenes`
and reports what happened, with a picture.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from g2nav_safe.config import StackSettings
from g2nav_safe.pipeline import AuditSink, ControlStack, CycleInput
from g2nav_safe.scenes import Scene
from g2nav_safe.types import CostmapGrid, Pose2D, Twist2D


@dataclass
class EpisodeResult:
    """What one demo episode measured."""

    scene: str
    planner: str
    reached: bool
    time_s: float
    min_clearance_m: float
    collisions: int
    interventions: dict[str, int]
    cycle_ms_median: float
    cycle_ms_max: float
    path_xy: np.ndarray = field(repr=False)
    people_xy: list[np.ndarray] = field(repr=False)
    brake_xy: np.ndarray = field(repr=False)
    snapshot: CostmapGrid | None = field(repr=False, default=None)
    snapshot_pose: Pose2D | None = field(repr=False, default=None)

    def row(self) -> dict[str, Any]:
        return {"scene": self.scene, "planner": self.planner, "reached": self.reached,
                "time_s": round(self.time_s, 2), "min_clearance_m": round(self.min_clearance_m, 3),
                "collisions": self.collisions, "interventions": dict(self.interventions),
                "cycle_ms_median": round(self.cycle_ms_median, 2), "cycle_ms_max": round(self.cycle_ms_max, 2)}


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = float(np.clip((p - a) @ ab / max(ab @ ab, 1e-12), 0.0, 1.0))
    return float(np.hypot(*(p - (a + t * ab))))


def clearance(scene: Scene, xy: np.ndarray, t_s: float, radius_m: float) -> float:
    """Distance from the robot's footprint to the nearest wall or person [m] (negative: overlap)."""
    d = math.inf
    for a, b in scene.walls:
        d = min(d, _segment_distance(xy, np.array(a), np.array(b)))
    for person in scene.people:
        d = min(d, float(np.hypot(*(xy - person.position(t_s)))) - person.radius_m)
    return d - radius_m


def run_episode(scene: Scene, settings: StackSettings | None = None, planner: str | None = None,
                audit: AuditSink | None = None, snapshot_time_s: float = 1.0) -> EpisodeResult:
    """Drive the robot through ``scene`` at the control rate until goal, collision-free timeout."""
    settings = settings or StackSettings()
    stack = ControlStack(settings, audit=audit, planner=planner)
    dt = stack.dt_s
    pose = Pose2D(0.0, 0.0, 0.0)
    twist = Twist2D(0.0, 0.0)
    goal = Pose2D(scene.goal_xy[0], scene.goal_xy[1], 0.0)
    radius = settings.robot.footprint_radius_m
    path = [pose.xy]
    brakes: list[np.ndarray] = []
    cycle_ms: list[float] = []
    interventions: dict[str, int] = {}
    min_clear = math.inf
    collisions = 0
    in_contact = False
    reached = False
    snapshot = None
    snap_pose = None
    t = 0.0
    steps = round(scene.time_limit_s / dt)
    for _ in range(steps):
        pts, objects, registered = scene.observe(pose, t)
        out = stack.step(CycleInput(time_s=t, pose=pose, measured=twist, odom_stamp_s=t, goal=goal,
                                    points_xyz=pts, points_stamp_s=t, objects=objects,
                                    registered_mask=registered))
        cycle_ms.append(out.timings_s.get("total", 0.0) * 1e3)
        if snapshot is None and t >= snapshot_time_s and out.costmap is not None:
            snapshot, snap_pose = out.costmap, pose
        if out.guard is not None and out.guard.action.name != "PASS":
            key = f"{out.guard.guard}:{out.guard.reason.value}"
            interventions[key] = interventions.get(key, 0) + 1
            brakes.append(pose.xy)
        if out.goal_reached:
            reached = True
            break
        cmd = out.command
        # unicycle (or holonomic) integration over one period
        th = pose.theta
        if settings.robot.model == "holonomic":
            dx = (cmd.v * math.cos(th) - cmd.vy * math.sin(th)) * dt
            dy = (cmd.v * math.sin(th) + cmd.vy * math.cos(th)) * dt
        else:
            dx, dy = cmd.v * math.cos(th + 0.5 * cmd.omega * dt) * dt, cmd.v * math.sin(th + 0.5 * cmd.omega * dt) * dt
        pose = Pose2D(pose.x + dx, pose.y + dy, math.atan2(math.sin(th + cmd.omega * dt), math.cos(th + cmd.omega * dt)),
                      pose.frame)
        twist = cmd
        t += dt
        path.append(pose.xy)
        c = clearance(scene, pose.xy, t, radius)
        min_clear = min(min_clear, c)
        contact = c < 0.0 and abs(cmd.v) > 0.05
        if contact and not in_contact:
            collisions += 1
        in_contact = c < 0.0
    people = [np.array([p.position(tt) for tt in np.arange(0.0, t + dt, dt)]) for p in scene.people]
    ms = np.array(cycle_ms) if cycle_ms else np.zeros(1)
    return EpisodeResult(scene.name, planner or settings.planner.name, reached, t, min_clear, collisions,
                         interventions, float(np.median(ms)), float(ms.max()), np.array(path), people,
                         np.array(brakes).reshape(-1, 2), snapshot, snap_pose)


def render(results: list[EpisodeResult], scenes: dict[str, Scene], path: str) -> None:
    """Top-down picture: costmap snapshot, walls, robot path, people, guard interventions."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(results)
    cols = min(n, 2)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(6.5 * cols, 5.0 * rows), squeeze=False)
    for ax, res in zip(axes.ravel(), results):
        scene = scenes[res.scene]
        if res.snapshot is not None and res.snapshot_pose is not None:
            cm, sp = res.snapshot, res.snapshot_pose
            _x0, _x1, _y0, _y1 = cm.extent
            # the snapshot is in the robot frame at sp; draw it rotated into the world
            xs, ys = cm.cell_centres()
            c, s = math.cos(sp.theta), math.sin(sp.theta)
            wx = sp.x + c * xs - s * ys
            wy = sp.y + s * xs + c * ys
            im = ax.pcolormesh(wx, wy, np.clip(cm.cost, -1, 12), cmap="magma", shading="auto", alpha=0.85,
                               edgecolors="none", linewidth=0, antialiased=False, rasterized=True)
            fig.colorbar(im, ax=ax, shrink=0.8, label="cost (clipped at 12)")
        for a, b in scene.walls:
            ax.plot([a[0], b[0]], [a[1], b[1]], color="cyan", lw=3)
        for ppl in res.people_xy:
            ax.plot(ppl[:, 0], ppl[:, 1], color="lime", lw=1.5, ls="--")
            ax.plot(*ppl[-1], "o", color="lime")
        ax.plot(res.path_xy[:, 0], res.path_xy[:, 1], color="white", lw=2, label="robot path")
        if len(res.brake_xy):
            ax.plot(res.brake_xy[:, 0], res.brake_xy[:, 1], "x", color="red", ms=6, label="guard intervened")
        ax.plot(*scene.goal_xy, "*", color="yellow", ms=14, label="goal")
        ax.set_xlim(-1.5, 8.0)
        ax.set_ylim(-4.5, 4.5)
        ax.set_aspect("equal")
        status = "reached" if res.reached else "NOT reached"
        ax.set_title(f"{res.scene} [{res.planner}]: {status} in {res.time_s:.1f} s, "
                     f"min clearance {res.min_clearance_m:.2f} m")
        ax.legend(loc="lower right", fontsize=7)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
