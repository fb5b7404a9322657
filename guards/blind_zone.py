"""The blind-zone guard: never drive into space the LiDAR cannot see and has not seen free.

The Mid-360 model (``sensor`` settings: mount 0.45 m, lowest beam -7 degrees) cannot see
an obstacle of height ``h`` within :func:`~g2nav_safe.memory.blind_zone.blind_radius` of
the sensor (3.26 m for the stack's lowest obstacle, ``h = costmap.min_height_m = 0.05`` m).
Whatever the robot is about to drive over within its stopping distance lies inside that
disc, so this frame's points say nothing about it. The obstacle memory
(``g2nav_safe.memory``) does: each of its cells is unknown, seen free (a ray passed
through it low enough, or a ground return landed in it, from further away) or a
remembered obstacle (which the reflex zone already treats as points).

Rule: take the region the footprint sweeps if the robot keeps its current motion for one
control period and then brakes at ``robot.max_decel_mps2``, plus ``blind_zone.margin_m``
along the path and ``blind_zone.width_margin_m`` to the sides: a band of half-width
``rho = footprint + width margin`` along the predicted path of centre-travel length
``L = v*dt + v^2 / (2 a) + margin`` (the reflex zone's geometry,
:func:`~guards.reflex_zone.zone_contains`, with ``v*T = L`` and ``W = 2 rho``, for the
commanded and the measured yaw rate) together with the disc of radius ``rho`` about the
path's end and about its start (the robot's place now). If any memory cell meeting that region
is unknown, BRAKE with
``unobserved_cells_in_path`` (evidence: how many, the nearest one's distance), and pass
those cells to the next costmap as cost so the planner goes round them. Cells wholly under
the footprint now are the robot's own and are not asked about.

Isolated gaps (``blind_zone.fill_isolated_cells``, on by default): an unknown cell whose 8
neighbours in the memory's odom grid were all seen free counts as free. The simulated
Mid-360 leaves such single-cell gaps in the ground it saw (its lowest beam's elevation
shifts from frame to frame), and one of them held the robot for good in the ``corridor``
scenario. The price, stated in the README: an obstacle that fits inside one memory cell
(0.1 m) and was never seen can be missed; the memory's "seen free" is per cell already.
It needs the memory's pose (``MemoryView.pose``) to find the neighbours exactly; without
it no cell counts as isolated.

Sampling: the memory's cells are squares of edge ``res`` in the odom frame, at any angle
to the robot. The region is grown by ``res*(1/sqrt(2) + 1/2)`` and sampled on a lattice of
spacing ``res/sqrt(2)``: every cell that meets the region has its inscribed disc (radius
``res/2``) inside the grown region, and that disc holds a lattice point, so every such
cell is asked about.

No memory in the input while the stage runs: STOP ``no_obstacle_memory`` (fail closed).
The stage cannot be built with ``memory.enabled: false`` (a ConfigError from the
registry says so): without the memory nothing can be known about the blind zone.
A motion that does not translate (stopped, turning in place) sweeps only the footprint
and passes. Bad input STOPs with its reason (time, command, odometry; see
:mod:`guards.input_check`); an exception inside is STOP ``guard_internal_error``.

The start assumption (documented for the operator): at the first cycle the robot cannot
have seen its own blind disc, so the stack takes the disc of radius ``blind radius +
blind_zone.start_free_margin_m`` around the sensor as free (:func:`start_free_disc`,
marked in the memory with ``mark_free_disc``). Beyond it the LiDAR sees the ground.

The people assumption (documented in the README): the ground under each person perception
tracks in a frame counts as seen free at that time, a disc of their radius +
``blind_zone.people_vouch_clearance_m`` - ``people_vouch_shrink_m``
(:func:`~g2nav_safe.memory.blind_zone.people_footprints`, marked by the stack after the
memory takes the cloud). Without it a robot following a person is held for good: the floor
the person hid while it was far enough to be seen is inside the blind disc once the robot
is there. Bags and other objects never vouch; this stage only reads the memory's states.
"""

from __future__ import annotations

import logging
import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.config import (
    BlindZoneSettings,
    CostmapSettings,
    InputCheckSettings,
    ReflexZoneSettings,
    RobotSettings,
    SensorSettings,
    StackSettings,
)
from g2nav_safe.errors import ConfigError
from g2nav_safe.memory.blind_zone import FREE, OBSTACLE, UNKNOWN, BlindZone, CellMemory
from g2nav_safe.types import ZERO_TWIST, CostInjection, Pose2D
from guards.base import Action, GuardInput, GuardResult, Reason
from guards.input_check import InputProblem, check_motion, check_time, internal_error_result, stop_result
from guards.reflex_zone import ZoneBox, _travel_frame, zone_bbox, zone_exact

logger = logging.getLogger(__name__)

__all__ = ["BlindZoneGuard", "PathCells", "check_memory_enabled", "start_free_disc", "stopping_travel_m"]

_SQRT2 = math.sqrt(2.0)


def check_memory_enabled(settings: StackSettings, building: bool = False) -> None:
    """Refuse settings that run the stage (``guards.stages`` holds it, or ``building`` it) without the
    obstacle memory it reads (it would only ever STOP).

    Raises:
        ConfigError: naming ``memory.enabled``.
    """
    memory = getattr(settings, "memory", None)
    runs = building or "blind_zone" in settings.guards.stages
    if runs and memory is not None and not memory.enabled:
        raise ConfigError("memory.enabled", False,
                          "true while guards.stages holds 'blind_zone' (the stage reads the obstacle memory; "
                          "remove it from guards.stages to run without memory)")


def stopping_travel_m(speed_mps: float, dt_s: float, decel_mps2: float) -> float:
    """Centre travel [m] of one control period at ``speed_mps`` followed by braking at ``decel_mps2``."""
    v = abs(speed_mps)
    return v * dt_s + v * v / (2.0 * decel_mps2)


def start_free_disc(pose: Pose2D, sensor: SensorSettings, min_height_m: float,
                    margin_m: float) -> tuple[NDArray[np.float64], float]:
    """``(centre_xy_odom, radius_m)`` of the start assumption's disc: the blind disc of obstacles
    ``min_height_m`` tall about the sensor at ``pose`` (odom), grown by ``margin_m``."""
    blind = BlindZone.from_settings(sensor)
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    centre = np.array([pose.x + c * sensor.mount_x_m, pose.y + s * sensor.mount_x_m])
    return centre, blind.radius_m(min_height_m) + margin_m


class PathCells(NamedTuple):
    """The lattice points standing for the memory cells the stopping path meets (robot frame).

    Attributes:
        xy: ``(K, 2)`` points [m].
        distance_m: ``(K,)`` their distance from the robot centre [m].
        length_m: the centre-travel length ``L`` checked [m].
        half_width_m: ``rho``, the half-width of the swept band before growing [m].
    """

    xy: NDArray[np.float64]
    distance_m: NDArray[np.float64]
    length_m: float
    half_width_m: float


class BlindZoneGuard:
    """BRAKE before the footprint enters a memory cell that was never seen free (see the module docstring).

    Args:
        settings: the ``blind_zone`` section.
        robot: footprint and braking deceleration.
        reflex: ``omega_eps`` (below it the path is the straight box, as in the reflex zone).
        costmap: ``min_height_m`` (the lowest obstacle; the blind radius is for it) and the
            injected cost's value and radius.
        sensor: the LiDAR model the blind radius comes from.
        input_check: the odometry age limit.
        dt_s: the control period [s].
    """

    name = "blind_zone"

    def __init__(self, settings: BlindZoneSettings, robot: RobotSettings, reflex: ReflexZoneSettings,
                 costmap: CostmapSettings, sensor: SensorSettings, input_check: InputCheckSettings | None = None,
                 dt_s: float = 0.1) -> None:
        self.settings = settings
        self.robot = robot
        self.reflex = reflex
        self.costmap = costmap
        self.sensor = sensor
        self.input_check = InputCheckSettings() if input_check is None else input_check
        self.dt_s = float(dt_s)
        self.blind = BlindZone.from_settings(sensor)
        self.blind_radius_m = self.blind.radius_m(costmap.min_height_m)
        self._braking = False
        self._held_since: float | None = None  # when the current run of unobserved-cell brakes began
        self._last_unknown_s = -math.inf       # the last cycle with unobserved cells in the path

    def reset(self) -> None:
        """Forget whether the last cycle braked and since when."""
        self._braking = False
        self._held_since = None
        self._last_unknown_s = -math.inf

    def apply(self, inp: GuardInput) -> GuardResult:
        try:
            return self._apply(inp)
        except Exception as exc:  # fail closed, never raise in the loop
            logger.exception("blind-zone guard raised")
            return internal_error_result(self.name, exc, inp)

    # -- the region ----------------------------------------------------------------------------------
    def path_cells(self, inp: GuardInput, resolution_m: float) -> PathCells:
        """The lattice points of the grown stopping region for ``inp``'s motion (empty if it does not translate)."""
        frame = _travel_frame(inp.command, inp.measured, inp.last_sent)
        v = frame.speed
        rho = self.robot.footprint_radius_m + self.settings.width_margin_m
        if v <= 0.0:
            return PathCells(np.zeros((0, 2)), np.zeros(0), 0.0, rho)
        length = stopping_travel_m(v, self.dt_s, self.robot.max_decel_mps2) + self.settings.margin_m
        grown = rho + resolution_m * (1.0 / _SQRT2 + 0.5)
        horizon = length / v
        eps = self.reflex.omega_eps
        omegas = list(dict.fromkeys((frame.turn_sign * float(inp.command.omega),
                                     frame.turn_sign * float(inp.measured.omega))))
        ends = [_path_end(v, w, length, eps) for w in omegas]
        box = ZoneBox(-grown, grown, -grown, grown)
        for w, end in zip(omegas, ends, strict=True):
            zb = zone_bbox(v, w, horizon, 2.0 * grown, eps)
            box = box.union(ZoneBox(end[0] - grown, end[0] + grown, end[1] - grown, end[1] + grown))
            if zb is not None:
                box = box.union(zb)
        rbox = frame.box_to_robot(box)
        step = resolution_m / _SQRT2
        xs = np.arange(math.floor(rbox.xmin / step), math.ceil(rbox.xmax / step) + 1) * step
        ys = np.arange(math.floor(rbox.ymin / step), math.ceil(rbox.ymax / step) + 1) * step
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        px, py = gx.ravel(), gy.ravel()
        zx, zy = frame.to_zone(px, py)
        inside = np.zeros(px.shape, dtype=bool)
        for w, end in zip(omegas, ends, strict=True):
            band, _ = zone_exact(zx, zy, v, w, horizon, 2.0 * grown, eps)
            inside |= band | ((zx - end[0]) ** 2 + (zy - end[1]) ** 2 <= grown * grown)
        dist = np.hypot(px, py)
        inside |= dist <= grown  # the path's start: the band's sector is cut square there, the footprint is not
        # a cell wholly under the footprint now is the robot's own
        inside &= dist > self.robot.footprint_radius_m - resolution_m * _SQRT2
        return PathCells(np.column_stack([px[inside], py[inside]]), dist[inside], length, rho)

    # -- the decision --------------------------------------------------------------------------------
    def _stop(self, problem: InputProblem, inp: GuardInput) -> GuardResult:
        return stop_result(self.name, problem, inp)

    def _apply(self, inp: GuardInput) -> GuardResult:
        problem = check_time(inp.time_s)
        if problem is not None:
            return self._stop(problem, inp)
        problem = check_motion(inp, float(inp.time_s), self.input_check.max_odom_age_s)
        if problem is not None:
            return self._stop(problem, inp)
        memory = inp.memory
        if memory is None:
            return self._stop(InputProblem(Reason.NO_MEMORY, "memory",
                                           "the blind-zone stage needs the obstacle memory"), inp)
        if not (hasattr(memory, "cell_state") and hasattr(memory, "resolution_m")):  # CellMemory, cheaply
            return self._stop(InputProblem(Reason.MALFORMED_INPUT, "memory", "not an obstacle memory",
                                           {"type": type(memory).__name__}), inp)
        res = memory.resolution_m
        if isinstance(res, bool) or not isinstance(res, (int, float)) or not math.isfinite(res) or res <= 0.0:
            return self._stop(InputProblem(Reason.MALFORMED_INPUT, "memory.resolution_m",
                                           "not a positive finite cell size", {"value": str(res)}), inp)
        cells = self.path_cells(inp, float(res))
        n = int(cells.xy.shape[0])
        evidence: dict[str, float | int | str] = {
            "cells_checked": n,
            "check_length_m": cells.length_m,
            "blind_radius_m": self.blind_radius_m,
        }
        if n == 0:
            evidence.update(cells_unobserved=0, cells_free=0, cells_remembered=0)
            return self._pass(inp, evidence)
        states = np.asarray(memory.cell_state(cells.xy))
        if states.shape != (n,) or states.dtype.kind not in "iu" or states.min() < UNKNOWN or states.max() > OBSTACLE:
            return self._stop(InputProblem(Reason.MALFORMED_INPUT, "memory.cell_state",
                                           f"not ({n},) codes 0, 1 or 2", {"shape": str(states.shape)}), inp)
        unknown = states == UNKNOWN
        n_gaps = 0
        if self.settings.fill_isolated_cells and unknown.any():
            gaps = self._isolated(memory, cells.xy[unknown])
            if gaps is not None and gaps.any():
                n_gaps = int(np.count_nonzero(gaps))
                unknown[np.flatnonzero(unknown)[gaps]] = False
        evidence["cells_isolated_unobserved"] = n_gaps
        n_unknown = int(np.count_nonzero(unknown))
        evidence.update(cells_unobserved=n_unknown, cells_free=int(np.count_nonzero(states == FREE)),
                        cells_remembered=int(np.count_nonzero(states == OBSTACLE)))
        if n_unknown == 0:
            return self._pass(inp, evidence)
        dist = cells.distance_m[unknown]
        evidence["nearest_unobserved_m"] = float(dist.min())
        evidence["unobserved_in_blind_disc"] = int(np.count_nonzero(
            self.blind.in_blind_disc(cells.xy[unknown], self.costmap.min_height_m)))
        if not self._braking:
            logger.info("blind-zone brake at t=%.3f: %d unobserved cells in the stopping path, nearest %.2f m",
                        float(inp.time_s), n_unknown, float(dist.min()))
        self._braking = True
        now = float(inp.time_s)
        # a run of holds: unobserved cells in the path with gaps of at most a second (creeping at a
        # lower speed shortens the checked path, so a clear cycle or two between holds is one run)
        if self._held_since is None or now < self._last_unknown_s or now - self._last_unknown_s > 1.0:
            self._held_since = now
        self._last_unknown_s = now
        held_s = now - self._held_since
        evidence["held_s"] = held_s
        after = float(self.settings.creep_after_s)
        if after > 0.0 and held_s >= after:
            # held this long, the cells are most likely occluded floor the LiDAR can no longer see:
            # creep into them (an invisible low obstacle is then met at creep speed, not at full speed)
            creep = min(float(self.settings.creep_speed_mps), float(inp.speed_limit_mps))
            cmd = inp.command
            if abs(cmd.v) > creep:
                cmd = cmd._replace(v=math.copysign(creep, cmd.v), omega=cmd.omega * creep / abs(cmd.v))
            return GuardResult(self.name, Action.LIMIT, Reason.UNOBSERVED_CREEP, creep, cmd, inp.trajectory,
                               evidence, self._injection(cells.xy[unknown], dist))
        return GuardResult(self.name, Action.BRAKE, Reason.UNOBSERVED_IN_PATH, 0.0, ZERO_TWIST, inp.trajectory,
                           evidence, self._injection(cells.xy[unknown], dist))

    @staticmethod
    def _isolated(memory: CellMemory, xy: NDArray[np.float64]) -> NDArray[np.bool_] | None:
        """Which unknown cells at ``xy`` (robot frame) have all 8 neighbours (odom grid) seen free.

        ``None`` if the memory does not say which pose its robot frame belongs to (``pose``):
        then the neighbours cannot be found exactly and no cell counts as isolated.
        """
        pose = getattr(memory, "pose", None)
        theta = getattr(pose, "theta", None)
        if not isinstance(theta, (int, float)) or not math.isfinite(theta):
            return None
        res = float(memory.resolution_m)
        c, s = math.cos(theta), math.sin(theta)
        # odom offsets (i*res, j*res) in the robot frame: p + that lies in the neighbour cell (i, j)
        offsets = np.array([(i * res, j * res) for i in (-1, 0, 1) for j in (-1, 0, 1) if i or j])
        robot = np.column_stack([c * offsets[:, 0] + s * offsets[:, 1], -s * offsets[:, 0] + c * offsets[:, 1]])
        around = (xy[:, None, :] + robot[None, :, :]).reshape(-1, 2)
        states = np.asarray(memory.cell_state(around)).reshape(xy.shape[0], 8)
        return np.all(states == FREE, axis=1)

    def _pass(self, inp: GuardInput, evidence: dict[str, float | int | str]) -> GuardResult:
        if self._braking:
            logger.info("blind-zone brake released at t=%.3f", float(inp.time_s))
        self._braking = False
        return GuardResult(self.name, Action.PASS, Reason.CLEAR, float(inp.speed_limit_mps), inp.command,
                           inp.trajectory, evidence)

    def _injection(self, xy: NDArray[np.float64], dist: NDArray[np.float64]) -> CostInjection | None:
        """Cost at the nearest unobserved cells, so the next plan goes round them."""
        k = self.settings.max_inject_points
        if k == 0:
            return None
        order = np.argsort(dist, kind="stable")[:k]
        return CostInjection(np.ascontiguousarray(xy[order]), np.full(order.size, self.costmap.reflex_cost_max),
                             self.costmap.reflex_radius_m)


def _path_end(v: float, omega: float, length_m: float, eps: float) -> tuple[float, float]:
    """End of the centre path of length ``length_m`` in the zone frame (the box's axis below ``eps``)."""
    if omega == 0.0 or abs(omega) < eps:
        return length_m, 0.0
    r = abs(v / omega)
    phi = length_m / r
    return r * math.sin(phi), math.copysign(r * (1.0 - math.cos(phi)), omega)

