"""One closed-loop episode: the simulated world, its sensors, and the guarded control stack.

:class:`Simulation` owns the world state (robot, crowd, sensors) and produces raw
sensor data each control period: a :class:`~g2nav_safe.perception.SensorFrame` (LiDAR
points, odometry, camera detections, each stamped) whose ``truth`` is a :class:`SimTruth`
(true pose, shapes, LiDAR hit ids, camera boxes with their ground truth). The run's
perception (``RunOptions.perception`` through :func:`~g2nav_safe.perception.make_perception`)
turns each frame into tracked objects, the registered cloud and the ground mask:

* ``"stack"`` (:class:`~g2nav_safe.perception.stack.StackPerception`; to become
  ``g2nav-safe run``'s default, :data:`RUN_PERCEPTION`, once it meets the closed-loop bar): the
  detector ``RunOptions.detector`` (default ``settings.perception.detector``, ``"sim"``: the
  simulated camera's boxes), depth registration in the LiDAR cloud and Kalman tracking. With
  the ``sim`` detector the simulated camera is on, with the geometry of
  ``settings.perception.camera`` (:func:`camera_spec_from_settings`) unless
  ``RunOptions.camera`` gives one, and perception is handed that camera's model, so the
  boxes and their registration agree. The stack has no traversability stage until the
  social-context stage supplies the region: in the simulator the world's traversable mask
  (what the ground-truth stand-in gives) is attached to its results as that stand-in.
  It runs at its own rate (:class:`PerceptionSchedule`: ``perception_rate_hz``,
  ``perception_latency_s``); on the frames between, its ``carry`` predicts the tracks to the
  frame and masks the current cloud, and the guards run on every LiDAR frame.
* ``"ground-truth"`` (:class:`~g2nav_safe.perception.ground_truth.GroundTruthPerception`,
  :data:`DEFAULT_PERCEPTION`, the reference the stack is measured against): tracks of the people the LiDAR saw, from the simulator's truth, on every frame.

Social context (``RunOptions.social``, default :data:`DEFAULT_SOCIAL` ``"none"``): with a backend
(``"embedded"``, ``"openai"``, ``"ollama"``) a :class:`~g2nav_safe.sim.social_loop.SimSocialStage`
sits between perception and the stack: requests at ``social_rate_hz``, replies ``social_latency_s``
later in simulated time, the applied scores written into the perception result every cycle, the
verification actions carried out on perception and audited (guard ``social``), and the traversable
mask taken from the simulated camera's rendered labels instead of the world's (docs/social.md). The
simulated camera is on whenever a social backend is.

With a perception other than the ground truth the episode's metrics include its tracking
quality against the truth (:func:`~g2nav_safe.sim.metrics.tracking_metrics`: MOTA, id
switches, position and velocity RMSE, wrong-depth registration errors).
:func:`run_episode` wires both to a :class:`~g2nav_safe.pipeline.ControlStack`
and records an :class:`~g2nav_safe.sim.metrics.EpisodeLog`.

Clocks: one control period ``dt = 1 / control_rate_hz`` (10 Hz by default, the
LiDAR's rate). In a period the stack sees the sensors at ``t``, its command acts
on the robot over ``[t, t + dt)`` and the crowd moves over the same interval.

Termination: every episode ends with one reason of
:data:`~g2nav_safe.sim.metrics.TERMINATION_REASONS` and a detail (metrics keys
``termination`` and ``termination_detail``; :func:`decide_termination`).
An exception in the simulator ends the episode as ``error``, with the
message, instead of a traceback; the control stack's own failures stay
fail-closed (a zero command for the cycle, the episode goes on) and end it as
``error`` only if the stack was still failing at the end.

Localisation: the goal is given in the world; the stack receives it in its
drifting ``odom`` frame through the exact ``map -> odom`` correction (the
simulator's stand-in for a localiser), so odometry noise acts as it does on the
robot (noisy measured twist and pose) without the goal wandering away.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from g2nav_safe.config import CameraSettings, StackSettings
from g2nav_safe.errors import ConfigError
from g2nav_safe.perception import SensorFrame, make_perception
from g2nav_safe.perception.ground_truth import GroundTruthPerception, TrackNoise
from g2nav_safe.perception.types import PerceptionResult
from g2nav_safe.pipeline import AuditSink, ControlStack, CycleInput, CycleOutput
from g2nav_safe.sim.camera import Camera, CameraBox, CameraSpec
from g2nav_safe.sim.crowd import Crowd
from g2nav_safe.sim.lidar import Lidar, LidarFrame, LidarSpec
from g2nav_safe.sim.metrics import WRONG_DEPTH_ERROR_M, EpisodeLog, TrackingFrame, compute_metrics
from g2nav_safe.sim.robot import OdometryNoise, SimRobot
from g2nav_safe.sim.scenarios import ROBOT_HEIGHT_M, Scenario
from g2nav_safe.sim.shapes import DynamicShapes
from g2nav_safe.sim.world import MAX_STEP_M
from g2nav_safe.types import CostmapGrid, Frame, Pose2D, TraversableMask, Twist2D

log = logging.getLogger(__name__)

__all__ = ["BLOCKED_MOVE_M", "BLOCKED_SHARE", "DEFAULT_PERCEPTION", "DEFAULT_SOCIAL", "END_WINDOW_S", "RUN_PERCEPTION",
           "RUN_SOCIAL", "CrowdLike", "CycleStatus", "EpisodeResult", "PerceptionSchedule", "PlanSchedule", "RunOptions",
           "SensorFrame", "SimTruth", "Simulation", "SnapshotObject", "TrackNoise", "camera_spec_from_settings",
           "check_detector", "check_plan_timing", "check_social_timing", "decide_termination", "run_episode"]

#: the perception of an episode when ``RunOptions.perception`` is not given: the simulator's ground
#: truth, the reference the perception stage is measured against (README, docs/perception.md)
DEFAULT_PERCEPTION = "ground-truth"
#: what ``g2nav-safe run`` perceives with by default. It becomes ``"stack"`` (the perception stage)
#: once the stack meets issue 11's closed-loop bar in every scenario; today ``corridor`` (50 people in
#: a 4 m corridor) does not reach the goal with it (README, docs/perception.md), so the ground truth
#: stays the default and ``--perception stack`` selects the stage.
RUN_PERCEPTION = DEFAULT_PERCEPTION
#: the social-context backend of an episode when ``RunOptions.social`` is not given: ``"none"`` (every
#: object keeps the default score 3, the world's traversable mask), the reference ``table``, ``sweep`` and
#: ``certify`` measure the stage against (``RunOptions(social=None)`` takes ``settings.social.backend``)
DEFAULT_SOCIAL = "none"
#: what ``g2nav-safe run`` uses by default (``--social``). It stays ``"none"``: over the ten scenarios x 5
#: seeds the embedded reasoner keeps 0 at-fault collisions and 50/50 goals, and it helps overtaking (SVT
#: 0.28 -> 0.14 s), the bag's clearance (0.38 -> 0.40 m) and car-park (0 s off the path from the camera's
#: labels alone), but it does not meet issue 12's bar: corridor (SVT 4.5 -> 4.9 s) and head-on-group
#: (0.38 -> 0.42 s) are not lower, and crossing is worse (1.7 -> 2.2 s). docs/social.md, "Measured".
RUN_SOCIAL = DEFAULT_SOCIAL

#: the end of an episode that did not reach its goal is judged over its last this many seconds [s]
END_WINDOW_S = 5.0
#: blocked by a guard: the guard chain did not PASS in at least this share of the window's cycles ...
BLOCKED_SHARE = 0.5
#: ... and the robot moved less than this over the window (net displacement) [m]
BLOCKED_MOVE_M = 0.5


class CrowdLike(Protocol):
    def step(self, dt_s: float, t_s: float, robot_xy: Any, robot_velocity_xy: Any, robot_radius_m: float) -> None: ...
    def shapes(self, t_s: float) -> DynamicShapes: ...


@dataclass(frozen=True)
class SimTruth:
    """The simulator's ground truth behind one :class:`~g2nav_safe.perception.SensorFrame` (its ``truth``).

    It has what :class:`~g2nav_safe.perception.ground_truth.GroundTruth` asks for, so
    :class:`~g2nav_safe.perception.ground_truth.GroundTruthPerception` can read it.

    Attributes:
        pose: the robot's true pose (world frame) at the frame's time.
        shapes: the moving shapes at that time (world frame).
        lidar: the LiDAR frame (its points are the frame's; ``hit``: the shape or surface each hit).
        boxes: the camera boxes with their ground truth (empty if the camera is off).
        world: the world (its ground decides the traversable mask).
    """

    pose: Pose2D
    shapes: DynamicShapes
    lidar: LidarFrame
    boxes: tuple[CameraBox, ...]
    world: Any

    @property
    def hit(self) -> np.ndarray:
        """Per LiDAR point: index into ``shapes``, or a negative ``HIT_*`` code."""
        return self.lidar.hit

    def traversable_mask(self, size_m: float, resolution_m: float) -> TraversableMask | None:
        """Ground-truth traversable ground around the robot (robot frame), or ``None`` if all is."""
        if not has_untraversable(self.world):
            return None
        return self.world.traversable_mask(self.pose, size_m, resolution_m)


@dataclass(frozen=True)
class RunOptions:
    """How to run one episode.

    Attributes:
        seed: seeds the sensors, the odometry and the perception stand-in.
        lidar: LiDAR model.
        camera: camera model, or ``None``: with a perception that reads the simulated camera's
            boxes (``stack`` with the ``sim`` detector) the camera of ``settings.perception.camera``
            (:func:`camera_spec_from_settings`), else no camera.
        odometry_noise: odometry noise, or ``None`` for perfect odometry.
        track_noise: noise of the ground-truth perception.
        perception: which perception turns the sensor frames into tracks (a name of
            :func:`~g2nav_safe.perception.available_perception`: ``"stack"``, ``"ground-truth"``;
            default :data:`DEFAULT_PERCEPTION`).
        detector: the ``stack`` perception's detector (a name of the detector registry);
            ``None``: ``settings.perception.detector`` (``"sim"``).
        snapshot_time_s: when to keep a costmap for the picture [s].
        record_frames: keep per-step state for an animation.
        progress: show a progress bar.
        robot_height_m: the robot body's height band top for contact checks [m] (the band
            starts at :data:`~g2nav_safe.sim.world.MAX_STEP_M`: lower shapes are driven over).
        max_time_s: stop earlier than the scenario's time limit (``None``: its limit).
        plan_rate_hz: run the planning stage at this rate (``None``: every cycle).
        plan_latency_s: a plan reaches the follow stage this long after the data it was
            made from [s] (simulated time; 0: at once).
        perception_rate_hz: run perception (not the ground truth, which runs every frame) at this
            rate (``None``: on every LiDAR frame); the frames between get its ``carry``.
        perception_latency_s: a perception run's result is used this long after the frame it
            started on [s] (simulated time; 0: at once).
        social: the social-context backend (a name of
            :func:`~g2nav_safe.social.registry.available_backends`: ``"embedded"``, ``"openai"``,
            ``"ollama"``, or ``"none"``: no social stage); ``None``: ``settings.social.backend``;
            default :data:`DEFAULT_SOCIAL`. With a backend the simulated camera is on (its boxes,
            its rendered label image) and the traversable mask comes from the camera's labels.
        social_rate_hz: social requests per second of simulated time (``None``: ``settings.social.rate_hz``).
        social_latency_s: a reply arrives this long after its request [s] (simulated time;
            ``None``: the backend's ``nominal_latency_s``).
    """

    seed: int = 0
    lidar: LidarSpec = field(default_factory=LidarSpec)
    camera: CameraSpec | None = None
    odometry_noise: OdometryNoise | None = field(default_factory=OdometryNoise)
    track_noise: TrackNoise = field(default_factory=TrackNoise)
    perception: str = DEFAULT_PERCEPTION
    detector: str | None = None
    snapshot_time_s: float | None = None
    record_frames: bool = False
    progress: bool = False
    robot_height_m: float = ROBOT_HEIGHT_M
    max_time_s: float | None = None
    plan_rate_hz: float | None = None
    plan_latency_s: float = 0.0
    perception_rate_hz: float | None = None
    perception_latency_s: float = 0.0
    social: str | None = DEFAULT_SOCIAL
    social_rate_hz: float | None = None
    social_latency_s: float | None = None

    def __post_init__(self) -> None:
        check_plan_timing(self.plan_rate_hz, self.plan_latency_s)
        check_plan_timing(self.perception_rate_hz, self.perception_latency_s, "perception_rate_hz",
                          "perception_latency_s")
        if not isinstance(self.perception, str) or not self.perception:
            raise ConfigError("RunOptions.perception", self.perception, "a perception name (a non-empty string)")
        if self.detector is not None and (not isinstance(self.detector, str) or not self.detector):
            raise ConfigError("RunOptions.detector", self.detector, "a detector name, or None for the settings'")
        if self.social is not None:
            from g2nav_safe.social.registry import check_backend_name

            check_backend_name(self.social, "RunOptions.social")
        check_social_timing(self.social_rate_hz, self.social_latency_s)

    def social_name(self, settings: StackSettings) -> str:
        """The social backend of the run: ``social``, else ``settings.social.backend``."""
        return self.social if self.social is not None else settings.social.backend

    def detector_name(self, settings: StackSettings) -> str:
        """The detector of the run: ``detector``, else ``settings.perception.detector``."""
        return self.detector if self.detector is not None else settings.perception.detector

    def needs_camera(self, settings: StackSettings) -> bool:
        """Whether the run's perception reads the simulated camera's boxes (``stack`` with ``sim``)."""
        return self.perception != "ground-truth" and self.detector_name(settings) == "sim"

    def needs_social_camera(self, settings: StackSettings) -> bool:
        """Whether the run has a social stage (it reads the camera's boxes and its rendered labels)."""
        return self.social_name(settings) != "none"


def check_plan_timing(rate_hz: Any, latency_s: Any, rate_field: str = "plan_rate_hz",
                      latency_field: str = "plan_latency_s") -> None:
    """Refuse a planning rate outside (0, 1000] Hz (``None``: every cycle) or a latency outside [0, 60] s.

    Raises:
        ConfigError: naming ``rate_field`` or ``latency_field``.
    """
    def real(x: Any) -> bool:
        return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)

    if rate_hz is not None and not (real(rate_hz) and 0.0 < rate_hz <= 1000.0):
        raise ConfigError(rate_field, rate_hz, "a rate in (0, 1000] Hz, or none to plan every cycle")
    if not (real(latency_s) and 0.0 <= latency_s <= 60.0):
        raise ConfigError(latency_field, latency_s, "a delay in [0, 60] s")


class PlanSchedule:
    """When the planning stage runs in simulated time (deterministic).

    Synchronous (``rate_hz=None``, ``latency_s=0``): plan and follow every cycle. Otherwise the
    planning stage runs at ``rate_hz`` on the data of the cycle it starts in (every cycle when
    ``rate_hz`` is None), and its plan reaches the follow stage ``latency_s`` later; the follow
    stage runs every cycle on the newest plan that has arrived.
    """

    def __init__(self, rate_hz: float | None, latency_s: float) -> None:
        self.period_s = None if rate_hz is None else 1.0 / rate_hz
        self.latency_s = latency_s
        self._next_s = -math.inf

    @property
    def synchronous(self) -> bool:
        return self.period_s is None and self.latency_s == 0.0

    def step(self, stack: ControlStack, inp: CycleInput) -> CycleOutput:
        if self.synchronous:
            return stack.step(inp)
        if inp.time_s >= self._next_s - 1e-9:
            stack.plan(inp, latency_s=self.latency_s)
            period = self.period_s or 0.0
            self._next_s = inp.time_s + period if self._next_s == -math.inf else self._next_s + period
        return stack.follow(inp)


def check_social_timing(rate_hz: Any, latency_s: Any, rate_field: str = "social_rate_hz",
                        latency_field: str = "social_latency_s") -> None:
    """Refuse a social rate outside (0, 50] Hz or a latency outside [0, 60] s (``None``: the default of each).

    Raises:
        ConfigError: naming ``rate_field`` or ``latency_field``.
    """
    def real(x: Any) -> bool:
        return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)

    if rate_hz is not None and not (real(rate_hz) and 0.0 < rate_hz <= 50.0):
        raise ConfigError(rate_field, rate_hz, "a rate in (0, 50] Hz, or none for social.rate_hz")
    if latency_s is not None and not (real(latency_s) and 0.0 <= latency_s <= 60.0):
        raise ConfigError(latency_field, latency_s, "a delay in [0, 60] s, or none for the backend's nominal latency")


def camera_spec_from_settings(camera: CameraSettings, base: CameraSpec | None = None) -> CameraSpec:
    """The simulated camera with the geometry perception assumes (``settings.perception.camera``).

    Width, height, ``fx``, ``fy``, ``cx``, ``cy``, the mount ``x_m`` / ``z_m`` and ``pitch_deg``
    are taken over; the detection limits and noise come from ``base`` (default
    :class:`~g2nav_safe.sim.camera.CameraSpec`'s). ``CameraSpec.model()`` of the result is the
    camera model of these settings.

    Raises:
        ConfigError: settings the simulated camera cannot model (it looks along robot +x from
            ``y = 0``, upright: ``y_m``, ``roll_deg`` and ``yaw_deg`` must be 0; no
            ``kitti_calib``; the optical centre above the ground, ``z_m`` > 0), naming the field.
    """
    for name in ("y_m", "roll_deg", "yaw_deg"):
        if getattr(camera, name) != 0.0:
            raise ConfigError(f"perception.camera.{name}", getattr(camera, name),
                              "0 in the simulator (its camera sits on the robot's centre line, looking along "
                              "robot +x, upright)")
    if camera.kitti_calib:
        raise ConfigError("perception.camera.kitti_calib", camera.kitti_calib,
                          "'' in the simulator (a KITTI calibration describes another robot's camera)")
    if camera.z_m <= 0.0:
        raise ConfigError("perception.camera.z_m", camera.z_m, "a height above the ground > 0 in the simulator")
    return dataclasses.replace(base or CameraSpec(), width_px=int(camera.width_px), height_px=int(camera.height_px),
                               fx=float(camera.fx), fy=float(camera.fy), cx=float(camera.cx), cy=float(camera.cy),
                               mount_x_m=float(camera.x_m), mount_height_m=float(camera.z_m),
                               pitch_rad=math.radians(camera.pitch_deg))


def check_detector(name: str, settings: StackSettings | None = None, field: str = "perception.detector") -> None:
    """Refuse a detector name the detector registry cannot build here (before any episode runs).

    Raises:
        ConfigError: the registry's ``DetectorNotFound`` (it lists the available detectors and
            names the extra of a known one that is not installed), naming ``field``.
    """
    from g2nav_safe.perception.detectors import available_detectors, make_detector

    if name not in available_detectors():
        make_detector(name, settings, field=field)  # raises, with the registry's message
        raise ConfigError(field, name, "one of " + ", ".join(available_detectors()))


class PerceptionSchedule:
    """When perception runs in simulated time (deterministic), like :class:`PlanSchedule`.

    Synchronous (``rate_hz=None``, ``latency_s=0``), or a perception without ``carry`` (the
    ground truth): ``perceive`` on every frame. Otherwise a run starts at ``rate_hz`` (every
    frame when None) on the frame of that cycle, and its result arrives ``latency_s`` later:
    ``perceive`` is called on the stored frame when its result is due (so the tracks of the
    frames between are those of the runs that had arrived), and the stack gets
    ``carry(frame)`` of the current frame: the arrived tracks predicted to it, with the
    current cloud's registered mask. A result that arrives at once (latency 0) is used as
    it is; an invalid one is passed on as invalid (the guards STOP), with the current cloud.
    """

    def __init__(self, rate_hz: float | None, latency_s: float) -> None:
        self.period_s = None if rate_hz is None else 1.0 / rate_hz
        self.latency_s = latency_s
        self._next_s = -math.inf
        self._pending: list[tuple[float, SensorFrame]] = []

    @property
    def synchronous(self) -> bool:
        return self.period_s is None and self.latency_s == 0.0

    def step(self, perception: Any, frame: SensorFrame
             ) -> tuple[PerceptionResult, list[tuple[SensorFrame, tuple[Any, ...]]]]:
        """The result for ``frame``'s cycle, and each ``(frame, last_observations)`` perceived in it."""
        if self.synchronous or not hasattr(perception, "carry"):
            res = perception.perceive(frame)
            return res, [(frame, tuple(getattr(perception, "last_observations", ())))]
        t = frame.time_s
        if t >= self._next_s - 1e-9:
            self._pending.append((t + self.latency_s, frame))
            period = self.period_s or 0.0
            self._next_s = t + period if self._next_s == -math.inf else self._next_s + period
        ran: list[tuple[SensorFrame, tuple[Any, ...]]] = []
        arrived: PerceptionResult | None = None
        while self._pending and self._pending[0][0] <= t + 1e-9:
            _, old = self._pending.pop(0)
            arrived = perception.perceive(old)
            ran.append((old, tuple(getattr(perception, "last_observations", ()))))
        if arrived is not None and ran[-1][0] is frame:
            return arrived, ran
        carried: PerceptionResult = perception.carry(frame)
        if arrived is not None and not arrived.valid:
            return PerceptionResult.invalid(t, f"perception of the frame at {ran[-1][0].time_s:.2f} s: "
                                               f"{arrived.error}", cloud=carried.cloud), ran
        return carried, ran


def _make_crowd(sc: Scenario, rng: np.random.Generator) -> CrowdLike:
    crowds: list[CrowdLike] = []
    if sc.agents:
        crowds.append(Crowd(sc.agents, sc.world, rng=rng))
    if sc.replay is not None:
        from g2nav_safe.sim.replay import ReplayCrowd, busiest_time, list_replay_scenes, load_trajectories

        scenes = list_replay_scenes(sc.replay.data_root)
        if sc.replay.scene not in scenes:
            raise ConfigError("replay.scene", sc.replay.scene, "one of the replay scenes " + ", ".join(sorted(scenes)))
        traj = load_trajectories(scenes[sc.replay.scene])
        t0 = sc.replay.t0_s if sc.replay.t0_s is not None else busiest_time(traj)
        crowds.append(ReplayCrowd(traj, t0_s=t0, offset_xy=sc.replay.offset_xy, rotation_rad=sc.replay.rotation_rad,
                                  max_agents=sc.replay.max_agents))
    if len(crowds) == 1:
        return crowds[0]
    return _Crowds(crowds)


class _Crowds:
    """Several crowds moving side by side (owners renumbered so they stay unique)."""

    def __init__(self, crowds: list[CrowdLike]) -> None:
        self.crowds = crowds

    def step(self, dt_s: float, t_s: float, robot_xy: Any, robot_velocity_xy: Any, robot_radius_m: float) -> None:
        for c in self.crowds:
            c.step(dt_s, t_s, robot_xy, robot_velocity_xy, robot_radius_m)

    #: owner ids of crowd k are offset by k * OWNER_STRIDE, so they stay stable as people come and go
    OWNER_STRIDE = 1_000_000

    def shapes(self, t_s: float) -> DynamicShapes:
        parts = []
        for k, c in enumerate(self.crowds):
            s = c.shapes(t_s)
            if len(s):
                parts.append(DynamicShapes(s.xy, s.radius_m, s.z_m, s.velocity_xy, s.kind, s.label,
                                           s.owner + k * self.OWNER_STRIDE))
        return DynamicShapes.concat(parts)


class Simulation:
    """World state and sensors of one scenario.

    Args:
        scenario: what to simulate.
        settings: the robot's limits and footprint come from ``settings.robot``.
        options: sensors, noise and seed.
    """

    def __init__(self, scenario: Scenario, settings: StackSettings, options: RunOptions) -> None:
        self.scenario = scenario
        self.options = options
        seq = np.random.SeedSequence([int(options.seed), 0x6E6176])
        r_crowd, r_lidar, r_cam, r_odom, r_track = (np.random.default_rng(s) for s in seq.spawn(5))
        self.robot = SimRobot(settings.robot, scenario.start, r_odom, options.odometry_noise)
        self.crowd = _make_crowd(scenario, r_crowd)
        self.lidar = Lidar(options.lidar, r_lidar)
        spec = options.camera
        wanted = options.needs_camera(settings) or options.needs_social_camera(settings)
        if spec is None and wanted and settings.perception.camera.enabled:
            spec = camera_spec_from_settings(settings.perception.camera)
        if spec is not None and scenario.camera_wrong_depth_prob > 0.0 and spec.wrong_depth_prob == 0.0:
            spec = dataclasses.replace(spec, wrong_depth_prob=scenario.camera_wrong_depth_prob)
        self.camera = Camera(spec, r_cam) if spec is not None else None
        self.track_rng = r_track
        self.time_s = 0.0
        self._shapes = self.crowd.shapes(0.0)

    @property
    def shapes(self) -> DynamicShapes:
        """The moving shapes now (world frame)."""
        return self._shapes

    def sense(self, timings: dict[str, float] | None = None) -> SensorFrame:
        """Sensor data at the current time, every stream stamped now; its ``truth`` is a :class:`SimTruth`."""
        t0 = time.perf_counter()
        frame = self.lidar.scan(self.scenario.world, self.robot.pose, self._shapes)
        t1 = time.perf_counter()
        boxes = self.camera.observe(self.scenario.world, self.robot.pose, self._shapes) if self.camera else ()
        t2 = time.perf_counter()
        if timings is not None:
            timings["lidar"] = timings.get("lidar", 0.0) + t1 - t0
            timings["camera"] = timings.get("camera", 0.0) + t2 - t1
        odom, measured = self.robot.odometry()
        t = self.time_s
        truth = SimTruth(self.robot.pose, self._shapes, frame, tuple(boxes), self.scenario.world)
        return SensorFrame(t, frame.points_xyz, t, odom, measured, t, image_stamp_s=t if self.camera else None,
                           detections=tuple(b.detection for b in boxes), truth=truth)

    def advance(self, command: Twist2D, dt_s: float, timings: dict[str, float] | None = None) -> None:
        """Apply ``command`` to the robot and move the crowd over one period."""
        t0 = time.perf_counter()
        # the crowd reacts to the robot as it is at the start of the period
        xy, vel = self.robot.pose.xy, self.robot.velocity_xy
        self.robot.step(command, dt_s)
        t1 = time.perf_counter()
        self.crowd.step(dt_s, self.time_s, xy, vel, self.robot.radius_m)
        self.time_s += dt_s
        self._shapes = self.crowd.shapes(self.time_s)
        t2 = time.perf_counter()
        if timings is not None:
            timings["robot"] = timings.get("robot", 0.0) + t1 - t0
            timings["crowd"] = timings.get("crowd", 0.0) + t2 - t1

    def traversable_mask(self, size_m: float, resolution_m: float) -> TraversableMask | None:
        """Ground-truth traversable ground around the robot (robot frame), or ``None`` if all is."""
        if not has_untraversable(self.scenario.world):
            return None
        return self.scenario.world.traversable_mask(self.robot.pose, size_m, resolution_m)


def has_untraversable(world: Any) -> bool:
    """Whether any ground of ``world`` is not traversable (else no mask is needed)."""
    from g2nav_safe.sim.world import REGION_TRAVERSABLE

    kinds = [r.kind for r in world.regions] + [world.default_ground]
    return not all(REGION_TRAVERSABLE[k] for k in kinds)


@dataclass
class Frame_:
    """What an animation frame shows (world frame)."""

    time_s: float
    pose: Pose2D
    shapes: DynamicShapes
    points_xy: np.ndarray
    action: str


@dataclass(frozen=True)
class SnapshotObject:
    """A tracked object as the stack saw it at the snapshot (for the picture's scores).

    Attributes:
        object_id: the track id.
        xy: ``(2,)`` its position in the world, placed with the robot's true pose like the costmap [m].
        score: its applied social score (``None``: not analysed, the costmap's default 3).
        label: its label.
    """

    object_id: int
    xy: np.ndarray
    score: float | None
    label: str

    @property
    def leader(self) -> bool:
        """Whether it is a social leader (score -1)."""
        from g2nav_safe.social.types import LEADER_SCORE

        return self.score is not None and self.score <= LEADER_SCORE


def _snapshot_objects(perceived: PerceptionResult | None, pose: Pose2D) -> tuple[SnapshotObject, ...]:
    if perceived is None or not perceived.valid:
        return ()
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    rot = np.array([[c, -s], [s, c]])  # robot -> world
    return tuple(SnapshotObject(int(o.object_id), rot @ np.asarray(o.position, dtype=float) + pose.xy,
                                None if o.score is None else float(o.score), str(o.label))
                 for o in perceived.objects)


@dataclass
class EpisodeResult:
    """Everything one episode produced.

    Attributes:
        scenario: the scenario run.
        metrics: :func:`g2nav_safe.sim.metrics.compute_metrics` of the log.
        log: the per-step record.
        people_xy: per agent (owner id) its positions over time, NaN where absent ``(K, 2)``.
        people_kind: per owner id, ``"person"``.
        snapshot: the costmap kept for the picture, and the world pose it was built at.
        frames: per-step animation state (if recorded).
        timings_s: wall time per phase over the whole episode [s].
        wall_time_s: wall time of the whole episode [s].
        cycle_ms: per-cycle wall time of the control stack [ms].
        planner: planner the stack was built with.
        guards: guard stages that ran.
        intervention_xy: ``(M, 2)`` robot position (world) at each intervention cycle [m].
        perception: the perception the episode ran on.
        detector: its detector (``None`` for the ground truth).
        social: the social-context backend it ran with (``"none"``: no social stage).
        snapshot_objects: the tracked objects the stack had at the snapshot, with their applied scores.
    """

    scenario: Scenario
    metrics: dict[str, Any]
    log: EpisodeLog
    people_xy: dict[int, np.ndarray]
    snapshot: tuple[CostmapGrid, Pose2D] | None
    frames: list[Frame_]
    timings_s: dict[str, float]
    wall_time_s: float
    cycle_ms: np.ndarray
    planner: str
    guards: tuple[str, ...]
    intervention_xy: np.ndarray
    perception: str = DEFAULT_PERCEPTION
    detector: str | None = None
    social: str = DEFAULT_SOCIAL
    snapshot_objects: tuple[SnapshotObject, ...] = ()

    @property
    def realtime_factor(self) -> float:
        """Simulated time over wall time."""
        return float(self.log.t_s[-1] / self.wall_time_s) if len(self.log.t_s) and self.wall_time_s > 0 else 0.0


@dataclass(frozen=True)
class CycleStatus:
    """What one control cycle ended in, for :func:`decide_termination`.

    Attributes:
        time_s: cycle time [s].
        xy: robot position (world) when the cycle started [m].
        guard: deciding guard when the chain did not PASS, else ``None``.
        reason: its reason (``Reason`` value), ``""`` if it passed.
        planned: a plan (trajectory) was found this cycle.
        stack_error: the stack's cycle failed (its fail-closed stop), with the message; or
            the audit log could not be written; ``None`` otherwise.
    """

    time_s: float
    xy: np.ndarray
    guard: str | None
    reason: str
    planned: bool
    stack_error: str | None = None


def decide_termination(statuses: list[CycleStatus], *, goal_reached: bool, sim_error: str | None,
                       end_xy: np.ndarray, goal_xy: np.ndarray, elapsed_s: float, limit_s: float,
                       stopped_early: bool, window_s: float = END_WINDOW_S,
                       unreachable: str | None = None) -> tuple[str, str]:
    """How an episode ended: ``(reason, detail)``; the first that holds, in this order:

    - ``goal_reached``: the robot got within the goal tolerance (the loop stopped there);
    - ``error``: the simulator raised (``sim_error``), or the control stack was failing
      (fail-closed stop, or an unwritable audit log) in the last cycle;
    - ``goal_unreachable``: the control stack declared the goal unreachable (``unreachable``,
      its reason: the static structure made it so for ``planner.unreachable_after_s``; the
      loop stopped there), or no planner found a path (or no costmap could be built) in any
      cycle of the last ``window_s`` seconds (the simulator does not judge reachability
      itself: it is the stack's verdict);
    - ``blocked_by_guard``: in the last ``window_s`` seconds the guard chain did not PASS in
      at least :data:`BLOCKED_SHARE` of the cycles and the robot moved less than
      :data:`BLOCKED_MOVE_M`; the detail names the guard and reason that held it most;
    - ``time_limit``: none of these (``stopped_early``: ``RunOptions.max_time_s`` ended it).
    """
    if goal_reached:
        return "goal_reached", f"within the goal tolerance after {elapsed_s:.1f} s"
    if sim_error is not None:
        return "error", f"simulator error at {elapsed_s:.1f} s: {sim_error}"
    to_goal = float(np.hypot(*(np.asarray(end_xy) - goal_xy)))
    if statuses and statuses[-1].stack_error is not None:
        failing = sum(1 for st in statuses if st.stack_error is not None)
        return "error", (f"the control stack was failing at the end (fail-closed stop; {failing} failed cycles): "
                         f"{statuses[-1].stack_error}")
    if unreachable is not None:
        return "goal_unreachable", f"the stack declared the goal unreachable after {elapsed_s:.1f} s: {unreachable}"
    t_end = statuses[-1].time_s if statuses else 0.0
    window = [st for st in statuses if st.time_s > t_end - window_s + 1e-9]
    span = f"the last {min(window_s, elapsed_s):.1f} s"
    if window and elapsed_s >= window_s - 1e-9 and not any(st.planned for st in window):
        return "goal_unreachable", f"no planner found a path to the goal in {span} ({to_goal:.1f} m away)"
    held = [st for st in window if st.guard is not None]
    if window and len(held) >= BLOCKED_SHARE * len(window):
        moved = float(np.hypot(*(np.asarray(end_xy) - window[0].xy)))
        if moved < BLOCKED_MOVE_M:
            counts: dict[str, int] = {}
            for st in held:  # the most frequent; on a tie the latest
                key = f"{st.guard}: {st.reason}"
                counts[key] = counts.pop(key, 0) + 1
            who = max(reversed(list(counts)), key=lambda k: counts[k])
            return "blocked_by_guard", (f"blocked by {who} ({len(held)} of {len(window)} cycles in {span}; "
                                        f"moved {moved:.2f} m, {to_goal:.1f} m from the goal)")
    if stopped_early:
        return "time_limit", f"stopped at max_time_s = {elapsed_s:.1f} s (run option), {to_goal:.1f} m from the goal"
    return "time_limit", f"goal not reached within {limit_s:g} s, {to_goal:.1f} m from the goal"


def _perception_options(options: RunOptions, settings: StackSettings, sim: Simulation) -> dict[str, Any]:
    """The keyword options of :func:`~g2nav_safe.perception.make_perception` for the run's perception."""
    if options.perception == "ground-truth":
        return {"noise": options.track_noise, "rng": sim.track_rng}
    if options.perception == "stack":
        # the camera the social stage switched on is not the perception's unless it reads its boxes
        ours = sim.camera is not None and (options.camera is not None or options.needs_camera(settings))
        camera = sim.camera.spec.model() if ours else None
        return {"detector": options.detector_name(settings), "camera": camera}
    return {}


#: the people the tracking metrics hold a perception to: those the ground-truth stand-in tracks
_TRUTH_RULE = TrackNoise()


def _true_people(truth: SimTruth) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(ids, xy, velocity)`` (robot frame) of the people the LiDAR saw: at least ``min_points``
    points on them and their centre within ``max_range_m`` (the ground-truth stand-in's rule)."""
    shapes, pose = truth.shapes, truth.pose
    n = len(shapes)
    if n == 0:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 2)), np.zeros((0, 2))
    hit = np.asarray(truth.hit)
    counts = np.bincount(hit[(hit >= 0) & (hit < n)], minlength=n)
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    rot = np.array([[c, s], [-s, c]])  # world -> robot
    rel = (shapes.xy - pose.xy) @ rot.T
    person = np.array([k == "person" for k in shapes.kind], dtype=bool)
    seen = person & (counts >= _TRUTH_RULE.min_points) & (np.hypot(rel[:, 0], rel[:, 1]) <= _TRUTH_RULE.max_range_m)
    return shapes.owner[seen].astype(np.int64), rel[seen], shapes.velocity_xy[seen] @ rot.T


def _wrong_depth_errors(truth: SimTruth, observations: tuple[Any, ...]) -> tuple[int, int]:
    """``(observations from a wrong-depth camera box, those placed > WRONG_DEPTH_ERROR_M from the shape)``."""
    total = bad = 0
    c, s = math.cos(truth.pose.theta), math.sin(truth.pose.theta)
    rot = np.array([[c, s], [-s, c]])
    for obs in observations:
        i = int(getattr(obs, "detection_index", -1))
        if not 0 <= i < len(truth.boxes) or not truth.boxes[i].wrong_depth:
            continue
        total += 1
        true_xy = rot @ (truth.shapes.xy[truth.boxes[i].shape_index] - truth.pose.xy)
        bad += int(float(np.hypot(*(np.asarray(obs.position) - true_xy))) > WRONG_DEPTH_ERROR_M)
    return total, bad


def _tracking_frame(truth: SimTruth, perceived: PerceptionResult,
                    ran: list[tuple[SensorFrame, tuple[Any, ...]]]) -> TrackingFrame:
    """One frame's record for the tracking metrics: the true people vs the person tracks the stack got."""
    ids, xy, vel = _true_people(truth)
    people = [o for o in perceived.objects if o.label == "person"]
    wrong = bad = 0
    for old, observations in ran:
        w, b = _wrong_depth_errors(old.truth, observations)
        wrong, bad = wrong + w, bad + b
    return TrackingFrame(ids, xy, vel, np.array([o.object_id for o in people], dtype=np.int64),
                         np.array([o.position for o in people]).reshape(-1, 2),
                         np.array([o.velocity for o in people]).reshape(-1, 2), wrong, bad)


def _drop_clearance(world: Any, xy: np.ndarray, radius: float) -> float:
    """Gap from the footprint to the nearest drop deeper than a step [m] (negative: it fell), ``inf`` if none."""
    return float(world.drop_clearance(xy.reshape(1, 2), radius)[0]) if world.drops else math.inf


def _clearances(world: Any, shapes: DynamicShapes, xy: np.ndarray, radius: float, height: float
                ) -> tuple[float, float, float, float]:
    # the robot drives over a shape no higher than a step (MAX_STEP_M), so the body band starts there
    static = float(world.clearance(xy.reshape(1, 2), radius, (MAX_STEP_M, height))[0])
    people = objects = centre = math.inf
    if len(shapes):
        d = np.hypot(shapes.xy[:, 0] - xy[0], shapes.xy[:, 1] - xy[1])
        gap = d - shapes.radius_m - radius
        # only shapes whose height band overlaps the robot's body can touch it
        low = shapes.z_m[:, 0] < height
        is_person = np.array([k == "person" for k in shapes.kind], dtype=bool)
        if (is_person & low).any():
            people = float(gap[is_person & low].min())
            centre = float(d[is_person].min())
        if (~is_person & low).any():
            objects = float(gap[~is_person & low].min())
    return static, people, objects, centre


def _initial_row(rows: dict[str, list[Any]], sim: Simulation, scenario: Scenario, radius: float,
                 height: float) -> None:
    """The state before the first step as the only row (the simulator failed before it recorded one)."""
    p = sim.robot.pose
    try:
        cs, cp, co, cc = _clearances(scenario.world, sim.shapes, p.xy, radius, height)
        cd = _drop_clearance(scenario.world, p.xy, radius)
    except Exception:  # noqa: BLE001 - the same failure again: record the pose without clearances
        cs = cp = co = cc = cd = math.inf
    for key, val in zip(("t", "xy", "th", "v", "cs", "cp", "co", "cc", "cd", "off"),
                        (sim.time_s, p.xy, p.theta, 0.0, cs, cp, co, cc, cd, False)):
        rows[key][:] = [val]


def _social_stage(options: RunOptions, settings: StackSettings, sim: Simulation, audit: AuditSink | None) -> Any:
    """The episode's social stage (:class:`~g2nav_safe.sim.social_loop.SimSocialStage`), ``None`` for ``none``."""
    name = options.social_name(settings)
    if name == "none":
        return None
    from g2nav_safe.sim.social_loop import SimSocialStage
    from g2nav_safe.social.registry import make_backend

    spec = sim.camera.spec if sim.camera is not None else None
    backend = make_backend(name, settings, camera=spec.model() if spec is not None else None,
                           field="RunOptions.social" if options.social is not None else "social.backend")
    rate = settings.social.rate_hz if options.social_rate_hz is None else options.social_rate_hz
    latency = options.social_latency_s
    if latency is None:
        latency = float(getattr(backend, "nominal_latency_s", 0.0))
    return SimSocialStage(backend, settings, rate_hz=rate, latency_s=latency, camera_spec=spec, audit=audit)


def run_episode(scenario: Scenario, settings: StackSettings | None = None, options: RunOptions | None = None,
                audit: AuditSink | None = None) -> EpisodeResult:
    """Run ``scenario`` in closed loop until the goal, the time limit, or the end of ``max_time_s``.

    An exception in the simulator (sensors, crowd, robot, bookkeeping) ends the episode:
    its metrics cover the steps before it and ``termination`` is ``error`` with the
    message (see :func:`decide_termination`). The control stack never raises (it fails
    closed by itself).
    """
    settings = settings or StackSettings()
    options = options or RunOptions()
    wall0 = time.perf_counter()
    sim = Simulation(scenario, settings, options)
    perception = make_perception(options.perception, settings, field="RunOptions.perception",
                                 **_perception_options(options, settings, sim))
    social = _social_stage(options, settings, sim, audit)
    # the stand-in for the social stage's traversable region (see the module docstring)
    attach_ground = social is None and not isinstance(perception, GroundTruthPerception)
    tracking: list[TrackingFrame] | None = None if isinstance(perception, GroundTruthPerception) else []
    stack = ControlStack(settings, audit=audit)
    schedule = PlanSchedule(options.plan_rate_hz, options.plan_latency_s)
    perception_schedule = PerceptionSchedule(options.perception_rate_hz, options.perception_latency_s)
    dt = stack.dt_s
    limit = scenario.time_limit_s if options.max_time_s is None else min(options.max_time_s, scenario.time_limit_s)
    steps = math.ceil(limit / dt - 1e-9)
    goal_xy = np.array(scenario.goal_xy, dtype=float)
    radius, height = sim.robot.radius_m, options.robot_height_m
    cm = settings.costmap
    timings: dict[str, float] = {}
    rows: dict[str, list[Any]] = {k: [] for k in ("t", "xy", "th", "v", "cs", "cp", "co", "cc", "cd", "off")}
    interventions: list[tuple[float, str, str, str]] = []
    iv_xy: list[np.ndarray] = []
    people: dict[int, list[tuple[int, np.ndarray]]] = {}
    frames: list[Frame_] = []
    cycle_ms: list[float] = []
    snapshot = provisional = None
    snap_objects: tuple[SnapshotObject, ...] = ()
    prov_objects: tuple[SnapshotObject, ...] = ()
    snap_t = options.snapshot_time_s
    statuses: list[CycleStatus] = []
    reached = False
    unreachable: str | None = None
    sim_error: str | None = None

    def record(k: int) -> None:
        s = sim.shapes
        p = sim.robot.pose
        cs, cp, co, cc = _clearances(scenario.world, s, p.xy, radius, height)
        cd = _drop_clearance(scenario.world, p.xy, radius)
        off = not bool(scenario.world.traversable_at(p.xy.reshape(1, 2))[0])
        # every value is computed before the first append: a failure leaves no partial row
        rows["t"].append(sim.time_s)
        rows["xy"].append(p.xy)
        rows["th"].append(p.theta)
        rows["v"].append(sim.robot.speed_mps)
        rows["cs"].append(cs)
        rows["cp"].append(cp)
        rows["co"].append(co)
        rows["cc"].append(cc)
        rows["cd"].append(cd)
        rows["off"].append(off)
        for j in np.flatnonzero(s.of_kind("person")) if len(s) else ():
            people.setdefault(int(s.owner[j]), []).append((k, s.xy[j].copy()))

    from tqdm import tqdm

    bar = tqdm(total=steps, desc=scenario.name, unit="cycle", disable=not options.progress, leave=False)
    try:
        for k in range(steps):
            t = sim.time_s
            frame = sim.sense(timings)
            t0 = time.perf_counter()
            perceived, ran = perception_schedule.step(perception, frame)
            if attach_ground and perceived.valid and perceived.traversable is None:
                perceived = dataclasses.replace(perceived, traversable=frame.truth.traversable_mask(
                    cm.size_m, cm.resolution_m))
            if tracking is not None:
                tracking.append(_tracking_frame(frame.truth, perceived, ran))
            goal_odom = sim.robot.world_to_odom(goal_xy)
            if social is not None:
                ts = time.perf_counter()
                perceived = social.step(t, frame, perceived, perception, ran, goal_odom, stack.cycle)
                timings["social"] = timings.get("social", 0.0) + time.perf_counter() - ts
            t1 = time.perf_counter()
            inp = CycleInput(time_s=t, pose=frame.pose, measured=frame.measured, odom_stamp_s=frame.odom_stamp_s,
                             goal=Pose2D(float(goal_odom[0]), float(goal_odom[1]), 0.0, Frame.ODOM),
                             perception=perceived)
            out = schedule.step(stack, inp)
            t2 = time.perf_counter()
            timings["perception"] = timings.get("perception", 0.0) + t1 - t0
            timings["stack"] = timings.get("stack", 0.0) + t2 - t1
            for key, val in out.timings_s.items():
                if key != "total":
                    timings[f"stack.{key}"] = timings.get(f"stack.{key}", 0.0) + val
            cycle_ms.append((t2 - t1) * 1e3)
            held = out.guard is not None and out.guard.action.name != "PASS"
            if held:
                interventions.append((t, out.guard.guard, out.guard.action.name, out.guard.reason.value))
                iv_xy.append(sim.robot.pose.xy)
            stack_error = None
            if out.audit_error is not None:
                stack_error = f"audit log not writable: {out.audit_error}"
            elif out.reason.startswith("cycle error"):
                stack_error = out.reason  # "cycle error: <type>: <message>"
            statuses.append(CycleStatus(t, sim.robot.pose.xy, out.guard.guard if held else None,
                                        out.guard.reason.value if held else "", out.plan is not None, stack_error))
            if out.costmap is not None and snapshot is None:
                # the chosen moment; by default the first intervention, else t = 2 s
                if snap_t is not None:
                    if t >= snap_t:
                        snapshot = (out.costmap, sim.robot.pose)
                elif out.guard is not None and out.guard.action.name != "PASS":
                    snapshot = (out.costmap, sim.robot.pose)
                elif provisional is None and t >= 2.0:
                    provisional = (out.costmap, sim.robot.pose)
                    prov_objects = _snapshot_objects(perceived, sim.robot.pose)
                if snapshot is not None:
                    snap_objects = _snapshot_objects(perceived, sim.robot.pose)
            if options.record_frames:
                pts = frame.points_xyz
                keep = pts[(pts[:, 2] > cm.min_height_m) & (pts[:, 2] < cm.max_height_m), :2][::8]
                c, s_ = math.cos(sim.robot.pose.theta), math.sin(sim.robot.pose.theta)
                world_pts = keep @ np.array([[c, s_], [-s_, c]]) + sim.robot.pose.xy
                frames.append(Frame_(t, sim.robot.pose, sim.shapes, world_pts,
                                     out.guard.action.name if out.guard is not None else "PASS"))
            sim.advance(out.command, dt, timings)
            record(k)
            bar.update(1)
            if float(np.hypot(*(sim.robot.pose.xy - goal_xy))) <= 0.5 or out.goal_reached:
                reached = True
                break
            if out.goal_unreachable:
                unreachable = out.reason
                break
    except Exception as exc:  # the simulator failed: end the episode here, with the reason
        log.exception("episode %s: the simulator failed", scenario.name)
        sim_error = f"{type(exc).__name__}: {exc}"
        if not rows["t"]:
            _initial_row(rows, sim, scenario, radius, height)
    finally:
        bar.close()
    if snapshot is None:
        snapshot, snap_objects = provisional, prov_objects
    t3 = time.perf_counter()
    ep = EpisodeLog(
        dt_s=dt, t_s=np.array(rows["t"]), robot_xy=np.array(rows["xy"]), robot_theta=np.array(rows["th"]),
        robot_speed_mps=np.array(rows["v"]), robot_radius_m=radius,
        clearance_static_m=np.array(rows["cs"]), clearance_people_m=np.array(rows["cp"]),
        clearance_objects_m=np.array(rows["co"]), centre_dist_people_m=np.array(rows["cc"]),
        clearance_drops_m=np.array(rows["cd"]) if scenario.world.drops else None,
        off_traversable=np.array(rows["off"], dtype=bool), goal_xy=goal_xy, goal_tolerance_m=0.5,
        tracking=None if tracking is None else tracking[:len(rows["t"])],
        social=None if social is None else social.counts,
        time_limit_s=scenario.time_limit_s, interventions=interventions, start_xy=scenario.start.xy,
        termination=decide_termination(
            statuses, goal_reached=reached, sim_error=sim_error, end_xy=np.asarray(rows["xy"][-1]),
            goal_xy=goal_xy, elapsed_s=len(rows["t"]) * dt, limit_s=scenario.time_limit_s,
            stopped_early=limit < scenario.time_limit_s - 1e-9, unreachable=unreachable))
    metrics = compute_metrics(ep)
    timings["metrics"] = time.perf_counter() - t3
    n = len(rows["t"])
    people_xy: dict[int, np.ndarray] = {}
    for owner, obs in people.items():
        arr = np.full((n, 2), np.nan)
        for k, xy in obs:
            arr[k] = xy
        people_xy[owner] = arr
    wall = time.perf_counter() - wall0
    return EpisodeResult(scenario, metrics, ep, people_xy, snapshot, frames, timings, wall,
                         np.array(cycle_ms), settings.planner.name, tuple(settings.guards.stages),
                         np.array(iv_xy).reshape(-1, 2), options.perception,
                         options.detector_name(settings) if options.perception != "ground-truth" else None,
                         options.social_name(settings), snap_objects)
