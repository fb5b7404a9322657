"""``g2nav-safe bench``: the project's speed targets, measured in one run.

Each figure is the median of many timed runs; tiny operations are timed in
batches so the clock's resolution does not dominate. Every figure is also
given as a ratio to a reference measured in the same run (a numpy copy of
the same 20k points), because absolute timings on shared machines are noisy.

:func:`missed_targets` names the figures that miss their target; ``g2nav-safe bench``
reports them, and ``g2nav-safe bench --check`` also exits 1 if there are any.
"""

from __future__ import annotations

import dataclasses
import itertools
import logging
import math
import platform
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from g2nav_safe.config import StackSettings, from_mapping
from g2nav_safe.types import FloatArray, Pose2D, TrackedObject, Twist2D

if TYPE_CHECKING:
    from g2nav_safe.sim.crowd import WallGeometry
    from g2nav_safe.sim.shapes import DynamicShapes
    from g2nav_safe.sim.world import World


@dataclass(frozen=True)
class Figure:
    name: str
    median_s: float
    p90_s: float
    runs: int
    target_s: float | None
    ratio_to_copy: float
    ratio_target: float | None = None

    @property
    def ok(self) -> bool:
        ok = True
        if self.target_s is not None:
            ok = ok and self.median_s <= self.target_s
        if self.ratio_target is not None:
            ok = ok and self.ratio_to_copy <= self.ratio_target
        return ok


def time_it(fn: Callable[[], Any], runs: int, min_batch_s: float = 2e-4) -> list[float]:
    """Per-call times [s] of ``runs`` batches, each batch long enough to time well."""
    fn()  # warm-up (imports, caches)
    t0 = time.perf_counter()
    fn()
    single = max(time.perf_counter() - t0, 1e-7)
    batch = max(1, int(min_batch_s / single))
    out = []
    for _ in range(runs):
        t0 = time.perf_counter()
        for _ in range(batch):
            fn()
        out.append((time.perf_counter() - t0) / batch)
    return out


def mid360_like_cloud(n: int, rng: np.random.Generator) -> np.ndarray:
    """A synthetic 360-degree frame in a 4 m wide corridor [m].

    Half the returns hit the ground (removed by the height filter), 40 % the
    corridor walls at y = +-2 m, 10 % the ceiling at 3 m; the robot stands in
    free space, so planners have a way forward.
    """
    n_ground, n_wall = n // 2, (2 * n) // 5
    n_ceil = n - n_ground - n_wall
    ground = np.column_stack([rng.uniform(-10, 10, n_ground), rng.uniform(-2, 2, n_ground),
                              rng.normal(0.0, 0.01, n_ground)])
    wall_y = np.where(rng.random(n_wall) < 0.5, -2.0, 2.0) + rng.normal(0.0, 0.01, n_wall)
    wall = np.column_stack([rng.uniform(-10, 10, n_wall), wall_y, rng.uniform(0.0, 2.5, n_wall)])
    ceil = np.column_stack([rng.uniform(-10, 10, n_ceil), rng.uniform(-2, 2, n_ceil), np.full(n_ceil, 3.0)])
    pts = np.vstack([ground, wall, ceil])
    return pts[rng.permutation(n)]


def crowd(k: int, rng: np.random.Generator) -> tuple[TrackedObject, ...]:
    pos = np.column_stack([rng.uniform(-8.0, 8.0, k), rng.uniform(-1.8, 1.8, k)])
    pos[np.hypot(pos[:, 0], pos[:, 1]) < 1.5] += np.array([3.0, 0.0])  # keep the robot's own spot free
    vel = rng.normal(0.0, 0.8, (k, 2))
    scores = rng.choice([-1.0, 0.0, 1.0, 3.0, 5.0, None], k)  # type: ignore[arg-type]
    return tuple(TrackedObject(i, pos[i], vel[i], 0.3, None if scores[i] is None else float(scores[i]))
                 for i in range(k))


def cbf_filter_case(settings: StackSettings) -> tuple[Any, Any, Twist2D, Twist2D]:
    """The CBF-QP benchmark case: 15 agents ahead (30 barrier rows, all in the QP), a nominal that violates.

    Returns ``(guard, obstacles, nominal, measured)``; the filter solves a QP with 30 rows
    every call and warm-starts from the previous call's solution.
    """
    from guards.cbf import CbfQpGuard, Obstacles

    guard = CbfQpGuard(settings.cbf, settings.robot, settings.costmap, settings.reflex_zone,
                       1.0 / settings.control_rate_hz)
    k = 15
    ang = np.linspace(-0.5, 0.5, k)
    xy = np.column_stack([1.6 * np.cos(ang), 1.6 * np.sin(ang)])
    vel = -0.6 * xy / np.hypot(xy[:, 0], xy[:, 1])[:, None]
    obstacles = Obstacles(xy, np.full(k, 0.2), vel, np.full(k, settings.cbf.agent_velocity_error_mps),
                          tuple(f"agent{i}" for i in range(k)))
    return guard, obstacles, Twist2D(1.0, 0.3), Twist2D(0.3, 0.2)


def stack_cases(points_xyz: np.ndarray, objects: tuple[TrackedObject, ...], runs: int
                ) -> list[tuple[str, Callable[[], Any], float | None, float | None, int]]:
    """The control stack's own figures: the follow stage, the planning stage, the synchronous cycle.

    Each follow call gets a new :class:`~g2nav_safe.perception.types.PerceptionResult` of the
    same 20k points (a new LiDAR frame), so the shared obstacle-point preprocessing is
    rebuilt every call, as on the robot. Default settings (160 x 160 grid) unless named.
    """
    from g2nav_safe.perception.types import PerceptionResult
    from g2nav_safe.pipeline import ControlStack, CycleInput
    from g2nav_safe.types import Frame

    goal = Pose2D(6.0, 0.5, 0.0, Frame.ODOM)
    origin = Pose2D(0.0, 0.0, 0.0, Frame.ODOM)
    measured = Twist2D(0.8, 0.0)
    clock = {"t": 1.0}

    def cycle_input() -> CycleInput:
        clock["t"] += 0.1
        t = clock["t"]
        return CycleInput(t, origin, measured, t, goal, PerceptionResult.of_points(points_xyz, t, objects))

    out: list[tuple[str, Callable[[], Any], float | None, float | None, int]] = []
    for stages, target in ((("input", "reflex"), 0.5e-3), (("input", "reflex", "cbf"), 1e-3)):
        # the obstacle memory's update has its own figure (memory_case); here the follow stage alone
        s = from_mapping(StackSettings, {"guards": {"stages": list(stages)},
                                         "planner": {"max_plan_age_s": 10.0}, "memory": {"enabled": False}})
        follower = ControlStack(s)
        follower.plan(cycle_input())  # one plan, then follow it frame after frame
        out.append((f"follow stage (pursuit + guards {', '.join(stages)}), 20k pts, 30 objects, memory off",
                    lambda f=follower: f.follow(cycle_input()), target, None, runs))
    big = from_mapping(StackSettings, {"costmap": {"size_m": 20.0, "resolution_m": 0.1}})
    planning = ControlStack(big)
    out.append(("planning stage (costmap 200x200 + casadi warm), 20k pts, 30 agents",
                lambda: planning.plan(cycle_input()), 5e-3, None, max(10, runs // 4)))
    sync = ControlStack(StackSettings())
    out.append(("full synchronous cycle (plan + follow + memory update), 20k pts, 30 agents",
                lambda: sync.step(cycle_input()), 5e-3, None, max(10, runs // 4)))
    return out


def oversize_cases(runs: int) -> list[tuple[str, Callable[[], Any], float | None, float | None, int]]:
    """Too much input (issue 10): a 2M-point frame and 10k tracked objects are refused (input_too_large)
    before any stage touches them, within 2 ms; a frame of exactly ``input_check.max_frame_points``
    points is accepted and timed (no target: it shows what the limit costs on this machine)."""
    from g2nav_safe.perception.types import PerceptionResult
    from g2nav_safe.pipeline import ControlStack, CycleInput
    from g2nav_safe.types import Frame

    rng = np.random.default_rng(1)
    goal = Pose2D(6.0, 0.5, 0.0, Frame.ODOM)
    origin = Pose2D(0.0, 0.0, 0.0, Frame.ODOM)
    s = StackSettings()
    huge = PerceptionResult.of_points(mid360_like_cloud(2_000_000, rng), 1.0)
    many = PerceptionResult.of_points(mid360_like_cloud(20_000, rng), 1.0, crowd(10_000, rng))
    at_limit = mid360_like_cloud(s.input_check.max_frame_points, rng)
    clock = {"t": 1.0}

    def step(stack: ControlStack, perception: PerceptionResult | None = None) -> Any:
        clock["t"] += 0.1
        t = clock["t"]
        p = perception if perception is not None else PerceptionResult.of_points(at_limit, t)
        return stack.step(CycleInput(t, origin, Twist2D(0.8, 0.0), t, goal, p))

    refusing = ControlStack(s)
    accepting = ControlStack(s)
    return [
        ("full synchronous cycle refusing a 2M-point frame (input_too_large)",
         lambda: step(refusing, huge), 2e-3, None, max(10, runs // 4)),
        ("full synchronous cycle refusing 10k tracked objects (input_too_large)",
         lambda: step(refusing, many), 2e-3, None, max(10, runs // 4)),
        (f"full synchronous cycle at input_check.max_frame_points ({s.input_check.max_frame_points // 1000}k pts)",
         lambda: step(accepting), None, None, max(3, runs // 40)),
    ]


def memory_case(runs: int) -> tuple[str, Callable[[], Any], float | None, float | None, int]:
    """The obstacle memory's update (:meth:`~g2nav_safe.memory.ObstacleMemory.update`) per Mid-360 frame.

    The simulator's LiDAR (20k rays) in the ``corridor`` scenario with its 50 people, the robot
    driving 0.1 m per frame along it (30 frames, then the drive starts again from a reset
    memory). No point is registered, so the people are remembered too and their trails are
    cleared by rays: more work than on the robot, where the tracker registers them.
    """
    from g2nav_safe.memory import ObstacleMemory
    from g2nav_safe.sim.crowd import Crowd
    from g2nav_safe.sim.lidar import Lidar, LidarSpec
    from g2nav_safe.sim.scenarios import build_scenario
    from g2nav_safe.types import Frame

    corridor = build_scenario("corridor", 0)
    people = Crowd(corridor.agents, corridor.world, rng=np.random.default_rng(0))
    lidar = Lidar(LidarSpec(), np.random.default_rng(1))
    frames = []
    for i in range(30):
        pose = Pose2D(2.0 + 0.1 * i, 0.0, 0.0, Frame.ODOM)
        frames.append((pose, lidar.scan(corridor.world, pose, people.shapes(0.1 * i)).points_xyz))
        people.step(0.1, 0.1 * i, pose.xy, np.array([1.0, 0.0]), 0.35)
    memory = ObstacleMemory.from_settings(StackSettings())
    state = {"k": 0}

    def update() -> Any:
        k = state["k"]
        state["k"] += 1
        if k % len(frames) == 0:
            memory.reset()
        pose, pts = frames[k % len(frames)]
        return memory.update(0.1 * (k % len(frames)), pose, pts)
    n = round(float(np.mean([len(p) for _, p in frames])) / 1000.0)
    return (f"obstacle memory update, Mid-360 frame ({n}k returns of 20k rays), corridor",
            update, 3e-3, None, runs)


def tracker_case(n_tracks: int = 30, n_frames: int = 100, seed: int = 0) -> Callable[[], Any]:
    """One :meth:`~g2nav_safe.perception.tracking.Tracker.update` per call with ``n_tracks`` live tracks.

    ``n_tracks`` people walk circles (radius 1 m, 0.6 m/s, 5 cm position noise, camera boxes),
    10 Hz; the observations of ``n_frames`` frames (one lap) are made beforehand, so a call times
    the update alone (predict, gate, assign, filter, life cycle) and the tracks stay alive.
    """
    from g2nav_safe.config import TrackingSettings
    from g2nav_safe.perception.tracking import Tracker
    from g2nav_safe.perception.types import Observation
    from g2nav_safe.types import Frame

    rng = np.random.default_rng(seed)
    centres = np.column_stack([rng.uniform(-8.0, 8.0, n_tracks), rng.uniform(-8.0, 8.0, n_tracks)])
    phase = rng.uniform(0.0, 2.0 * math.pi, n_tracks)
    frames = []
    for k in range(n_frames):
        a = phase + 2.0 * math.pi * k / n_frames
        xy = centres + np.column_stack([np.cos(a), np.sin(a)]) + rng.normal(0.0, 0.05, (n_tracks, 2))
        u = 600.0 + 40.0 * xy[:, 1]  # a box that moves with the person
        frames.append(tuple(Observation(xy[i], 0.3, "person", 0.9, "cluster", (u[i] - 20.0, 100.0, u[i] + 20.0, 300.0),
                                        np.arange(8 * i, 8 * i + 8)) for i in range(n_tracks)))
    tracker = Tracker(TrackingSettings())
    pose = Pose2D(0.0, 0.0, 0.0, Frame.ODOM)
    clock = {"k": 0}

    def update() -> Any:
        k = clock["k"]
        clock["k"] += 1
        return tracker.update(frames[k % n_frames], pose, 0.1 * k)
    for _ in range(5):  # the tracks are born and confirmed before timing
        update()
    return update


def perception_cases(runs: int) -> tuple[list[tuple[str, Callable[[], Any], float | None, float | None, int]],
                                           list[str]]:
    """The perception stage's figures (issue 11) and the lines of those skipped on this installation.

    Registration of 10 boxes and the whole stage (``sim`` detector, 10 camera boxes, LiDAR fill,
    tracking, mask) run on :func:`~g2nav_safe.perception.registration.bench_registration_case`
    (20k points); the ``lidar`` detector on :func:`mid360_like_cloud`; the tracker on
    :func:`tracker_case`. A figure whose part is missing (not built yet, or its optional
    dependency, e.g. open3d, not installed) is skipped with its reason instead.
    """
    from g2nav_safe.errors import MissingDependency
    from g2nav_safe.types import Frame

    rng = np.random.default_rng(2)
    builders: list[tuple[str, Callable[[], Callable[[], Any]], float, int]] = []

    def registration() -> Callable[[], Any]:
        from g2nav_safe.perception.registration import bench_registration_case

        registrar, pts, dets = bench_registration_case(20_000, 10)
        return lambda: registrar.register(pts, dets)

    def lidar() -> Callable[[], Any]:
        from g2nav_safe.perception.detectors.lidar import LidarDetector

        detector = LidarDetector(StackSettings())
        pts = mid360_like_cloud(20_000, rng)
        return lambda: detector.detect_points(pts, 1.0)

    def whole_stage() -> Callable[[], Any]:
        from g2nav_safe.perception.base import SensorFrame
        from g2nav_safe.perception.registration import bench_registration_case
        from g2nav_safe.perception.stack import StackPerception

        try:  # registration clusters the crops with open3d: without it every frame is invalid
            import open3d  # noqa: F401
        except ImportError as exc:
            raise MissingDependency("the perception stage (DBSCAN)", "open3d", "perception") from exc
        _, pts, dets = bench_registration_case(20_000, 10)
        stage = StackPerception(StackSettings(), detector="sim")
        pose = Pose2D(0.0, 0.0, 0.0, Frame.ODOM)
        clock = {"t": 0.0}

        def perceive() -> Any:
            clock["t"] += 0.1
            t = clock["t"]
            res = stage.perceive(SensorFrame(t, pts, t, pose, Twist2D(0.0, 0.0), t, None, t, dets))
            if not res.valid:  # a figure of a failing stage would time its error path
                raise RuntimeError(f"perception stage invalid on the bench frame: {res.error}")
            return res
        return perceive

    few = max(10, runs // 4)
    builders.append(("perception: registration, 10 boxes in 20k points", registration, 10e-3, few))
    builders.append(("perception: tracker update, 30 tracks", tracker_case, 1e-3, runs))
    builders.append(("perception: lidar detector, 20k points", lidar, 15e-3, few))
    builders.append(("perception: whole stage (sim detector), 20k points", whole_stage, 20e-3, few))
    cases: list[tuple[str, Callable[[], Any], float | None, float | None, int]] = []
    skipped: list[str] = []
    for name, build, target, n in builders:
        try:
            fn = build()
            fn()  # a missing dependency may show only on the first call (open3d's DBSCAN)
        except ImportError as exc:
            skipped.append(f"{name}: skipped ({exc})")
            continue
        cases.append((name, fn, target, None, n))
    return cases, skipped


def social_case(runs: int) -> tuple[str, Callable[[], Any], float | None, float | None, int]:
    """The social stage's figure (issue 12): one embedded-reasoner assessment of 30 objects.

    The scene is :func:`~g2nav_safe.social.backends.embedded.bench_embedded_case` (boxes, box
    histories, wrong depths, a label image): every check runs. Target 1 ms.
    """
    from g2nav_safe.social.backends.embedded import bench_embedded_case

    reasoner, request = bench_embedded_case(30)
    return ("social: embedded reasoner, 30 objects", lambda: reasoner.assess(request), 1e-3, None, runs)


def run_bench(runs: int = 200, quick: bool = False, progress: bool = True) -> list[Figure]:
    """Measure every target; ``quick`` cuts repeats (for a smoke check)."""
    from tqdm import tqdm

    from g2nav_safe.costmap import CostmapBuilder
    from guards.base import GuardInput
    from guards.cbf import CbfQpGuard
    from guards.reflex_zone import ReflexZoneGuard, reflex_zone_mask
    from planners import available_planners, make_planner

    if quick:
        runs = 5
    rng = np.random.default_rng(0)
    pts3 = mid360_like_cloud(20_000, rng)
    pts = np.ascontiguousarray(pts3[:, :2])
    big = from_mapping(StackSettings, {"costmap": {"size_m": 20.0, "resolution_m": 0.1}})
    objects = crowd(30, rng)
    goal = np.array([6.0, 0.5])
    builder = CostmapBuilder(big.costmap, big.robot)
    cm = builder.build(goal, pts3, objects)
    start = Pose2D(0.0, 0.0, 0.0)
    goal_pose = Pose2D(6.0, 0.5, 0.0)
    guard = ReflexZoneGuard(big.reflex_zone, big.robot, big.costmap, big.input_check)
    ginp = GuardInput(time_s=1.0, cycle=1, points_xyz=pts3, points_stamp_s=1.0, measured=Twist2D(1.0, 0.3),
                      odom_stamp_s=1.0, command=Twist2D(1.0, 0.3), objects=objects)

    cases: list[tuple[str, Callable[[], Any], float | None, float | None, int]] = [
        ("numpy copy of 20k points (reference)", lambda: pts.copy(), None, None, runs),
        ("reflex zone mask, box, 20k points", lambda: reflex_zone_mask(pts, 1.0, 0.0), None, 25.0, runs),
        ("reflex zone mask, arc, 20k points", lambda: reflex_zone_mask(pts, 1.0, 0.6), None, 25.0, runs),
        ("reflex guard apply, 20k points, 30 objects", lambda: guard.apply(ginp), None, None, runs),
        ("costmap build 200x200, 30 agents, 20k points",
         lambda: builder.build(goal, pts3, objects), 5e-3, None, max(10, runs // 4)),
    ]
    cbf, cbf_obstacles, cbf_cmd, cbf_measured = cbf_filter_case(big)
    cbf_guard = CbfQpGuard(big.cbf, big.robot, big.costmap, big.reflex_zone, 1.0 / big.control_rate_hz,
                           input_check=big.input_check)
    cbf_cycle = {"k": 0}

    def cbf_apply():
        cbf_cycle["k"] += 1  # a new cycle each call: no reuse of the last cycle's constraint set
        return cbf_guard.apply(dataclasses.replace(ginp, cycle=cbf_cycle["k"]))
    cases.append(("cbf-qp filter, 30 constraints, warm",
                  lambda: cbf.filter_command(cbf_obstacles, cbf_cmd, cbf_measured), 200e-6, None, runs))
    cases.append(("cbf guard apply, 20k points, 30 agents (thinning + QP)", cbf_apply, None, None, runs))
    for name, target in (("gradient", 2e-3), ("casadi", 10e-3)):
        if name not in available_planners():
            continue
        planner = make_planner(name, big)
        first = planner.plan(cm, start, goal_pose)
        warm = first.trajectory if first.found else None

        def call(planner=planner, warm=warm):
            return planner.plan(cm, start, goal_pose, warm_start=warm)
        label = f"{name} planner warm, {big.planner.steps} waypoints"
        if not first.found:
            label += f" [NO PLAN: {first.reason[:30]}]"
        cases.append((label, call, target, None,
                      max(10, runs // 4)))

    cases += stack_cases(pts3, objects, runs)
    cases += oversize_cases(runs)
    cases.append(memory_case(runs))
    perception, skipped = perception_cases(runs)
    cases += perception
    for line in skipped:
        logging.getLogger(__name__).warning("bench: %s", line)
    cases.append(social_case(runs))
    from g2nav_safe.social.traversability import bench_traversability_case

    # one social cycle's traversability: a 1280x720 label image into the odom memory, then the mask
    cases.append(("social: traversability, 1280x720 labels + 20 m mask at 0.1 m",
                  bench_traversability_case(20.0, 0.1), 10e-3, None, max(10, runs // 4)))

    # simulator parts, on the corridor the episode figure uses
    from g2nav_safe.sim.crowd import Crowd
    from g2nav_safe.sim.lidar import Lidar, LidarSpec
    from g2nav_safe.sim.scenarios import build_scenario
    from g2nav_safe.types import Frame

    corridor = build_scenario("corridor", 0)
    sim_crowd = Crowd(corridor.agents, corridor.world, rng=np.random.default_rng(0))
    sim_lidar = Lidar(LidarSpec(), np.random.default_rng(0))
    shapes = sim_crowd.shapes(0.0)
    sim_state = {"t": 0.0}

    def crowd_step():
        sim_crowd.step(0.1, sim_state["t"], np.array([0.0, 0.0]), np.array([1.0, 0.0]), 0.35)
        sim_state["t"] += 0.1
    cases.append(("sim: LiDAR scan, 20k rays, corridor with 50 people",
                  lambda: sim_lidar.scan(corridor.world, Pose2D(5.0, 0.0, 0.0, Frame.ODOM), shapes), None, None,
                  max(10, runs // 4)))
    # no target of their own: the episode's real-time factor below is the simulator's target
    cases.append(("sim: crowd step 0.1 s, 50 people, corridor walls", crowd_step, None, None, max(10, runs // 2)))
    # what a model is shown (issue 12): the corridor's 50 people and walls, rays at half size
    from g2nav_safe.sim.camera import CameraSpec
    from g2nav_safe.sim.camera_image import render_camera

    image_spec = CameraSpec(width_px=640, height_px=480, fx=320.0, fy=320.0, cx=320.0, cy=240.0)
    cases.append(("sim camera image 640x480, scale 0.5, corridor with 50 people",
                  lambda: render_camera(corridor.world, Pose2D(5.0, 0.0, 0.0, Frame.ODOM), shapes, image_spec,
                                        scale=0.5), 30e-3, None, max(10, runs // 4)))

    results: list[Figure] = []
    ref = None
    it = tqdm(cases, desc="bench", disable=not progress, leave=False)
    for name, fn, target, ratio_target, n in it:
        it.set_postfix_str(name[:30])
        ts = time_it(fn, n)
        med = statistics.median(ts)
        if ref is None:
            ref = med
        p90 = float(np.percentile(ts, 90))
        results.append(Figure(name, med, p90, n, target, med / ref, ratio_target))
    return results


@dataclass(frozen=True)
class EpisodeFigure:
    """Speed of one closed-loop simulator episode.

    Attributes:
        scenario: scenario name and size.
        simulated_s: simulated time [s].
        wall_s: wall time [s].
        target_factor: required simulated/wall ratio.
        phases_s: wall time per phase [s] (simulator parts and the stack's stages).
        metrics: the episode's metrics (to show the run was a real one).
    """

    scenario: str
    simulated_s: float
    wall_s: float
    target_factor: float
    phases_s: dict[str, float]
    metrics: dict[str, Any]

    @property
    def factor(self) -> float:
        return self.simulated_s / self.wall_s if self.wall_s > 0 else 0.0

    @property
    def ok(self) -> bool:
        return self.factor >= self.target_factor


def run_episode_bench(quick: bool = False, progress: bool = False) -> EpisodeFigure:
    """One ``corridor`` episode (60 m, 50 people, full stack): simulated over wall time."""
    from g2nav_safe.sim.runner import RunOptions, run_episode
    from g2nav_safe.sim.scenarios import build_scenario

    sc = build_scenario("corridor", 0, length_m=60.0, pedestrians=50)
    res = run_episode(sc, StackSettings(), RunOptions(seed=0, progress=progress,
                                                       max_time_s=15.0 if quick else None))
    return EpisodeFigure(f"corridor 60 m, 50 people, seed 0{' (first 15 s)' if quick else ''}",
                         float(res.log.t_s[-1]), res.wall_time_s, 20.0, dict(res.timings_s), res.metrics)


# ------------------------------------------------- simulator parts timed on their own
# (the crowd's and the LiDAR's figures; moved here from sim/pedestrians.py and sim/lidar.py)

class _BenchWalls:
    """Stand-in static geometry for :func:`bench_crowd`: nearest point over a set of segments.

    Kept apart from ``sim.world`` so the crowd's figure does not depend on how the
    world answers the same query.
    """

    def __init__(self, segments: FloatArray) -> None:
        self.ax, self.ay = segments[:, 0, 0].copy(), segments[:, 0, 1].copy()
        self.abx = segments[:, 1, 0] - segments[:, 0, 0]
        self.aby = segments[:, 1, 1] - segments[:, 0, 1]
        self.inv_ab2 = 1.0 / np.maximum(self.abx ** 2 + self.aby ** 2, 1e-12)

    def nearest_point(self, xy: FloatArray,
                      z_band: tuple[float, float] = (0.0, 2.0)) -> tuple[FloatArray, FloatArray]:
        rx = np.subtract.outer(xy[:, 0], self.ax)
        ry = np.subtract.outer(xy[:, 1], self.ay)
        u = np.clip((rx * self.abx + ry * self.aby) * self.inv_ab2, 0.0, 1.0)
        qx = rx - u * self.abx  # from the nearest point on each segment to the query point
        qy = ry - u * self.aby
        d2 = qx * qx + qy * qy
        j = d2.argmin(axis=1)
        rows = np.arange(xy.shape[0])
        nearest = xy - np.column_stack([qx[rows, j], qy[rows, j]])
        return nearest, np.sqrt(d2[rows, j])


def _bench_segments(n_segments: int, half_size_m: float) -> FloatArray:
    """A square room split into ``n_segments - 4*k`` wall pieces plus square pillars."""
    n_pillars = max(0, (n_segments - 8) // 4)
    n_wall = n_segments - 4 * n_pillars
    per_side = max(1, n_wall // 4)
    h = half_size_m
    corners = np.array([[-h, -h], [h, -h], [h, h], [-h, h], [-h, -h]])
    segs = []
    for c0, c1 in itertools.pairwise(corners):
        ts = np.linspace(0.0, 1.0, per_side + 1)
        pts = c0 + ts[:, None] * (c1 - c0)
        segs += [(pts[i], pts[i + 1]) for i in range(per_side)]
    rng = np.random.default_rng(1)
    for cx, cy in rng.uniform(-0.7 * h, 0.7 * h, size=(n_pillars, 2)):
        sq = np.array([[cx - .2, cy - .2], [cx + .2, cy - .2], [cx + .2, cy + .2], [cx - .2, cy + .2],
                       [cx - .2, cy - .2]])
        segs += [(sq[i], sq[i + 1]) for i in range(4)]
    return np.array(segs[:n_segments], dtype=np.float64)


def bench_crowd(runs: int = 200, n_agents: int = 50, n_wall_segments: int = 60, dt_s: float = 0.1,
                world: WallGeometry | None = None) -> dict[str, Any]:
    """Time :meth:`~g2nav_safe.sim.crowd.Crowd.step` for a crowd crossing a walled room.

    Args:
        runs: timed calls (after 20 warm-up calls).
        n_agents: agents, half of them carrying bags, in two crossing flows and groups of three.
        n_wall_segments: segments of the stand-in geometry used when ``world`` is ``None``.
        dt_s: step length [s] (0.1 s = the 10 Hz control rate, i.e. two sub-steps).
        world: geometry to time against instead of the stand-in.

    Returns:
        ``median_ms``, ``p90_ms`` and ``max_ms`` per call, ``wall_query_median_ms``, ``runs``,
        ``n_agents``, ``n_wall_segments``, ``dt_s``, ``substeps``, ``target_ms`` (0.3) and ``ok``.
    """
    from g2nav_safe.sim.crowd import AgentSpec, BagSpec, Crowd

    half = 10.0
    geometry: Any = world if world is not None else _BenchWalls(_bench_segments(n_wall_segments, half))
    specs = []
    for i in range(n_agents):
        lane = -7.0 + 14.0 * (i % 25) / 25.0
        if i % 2 == 0:
            start, goal = (-8.0, lane), (8.0, lane)
        else:
            start, goal = (lane, 8.0), (lane, -8.0)
        specs.append(AgentSpec(start=start, waypoints=(goal, start), loop=True,
                               desired_speed_mps=1.0 + 0.02 * (i % 20),
                               group=i // 3 if i % 5 == 0 else None,
                               bag=BagSpec() if i % 2 else None))
    crowd = Crowd(specs, world=geometry, rng=np.random.default_rng(0))
    t = 0.0
    robot = np.array([0.0, 0.0])
    robot_v = np.array([0.5, 0.0])
    times = []
    for k in range(20 + runs):
        t0 = time.perf_counter()
        crowd.step(dt_s, t, robot, robot_v, 0.35)
        elapsed = time.perf_counter() - t0
        if k >= 20:
            times.append(elapsed)
        t += dt_s
    query = []
    xy = crowd.positions
    for _ in range(max(20, runs // 4)):
        t0 = time.perf_counter()
        geometry.nearest_point(xy, z_band=(0.1, 1.8))
        query.append(time.perf_counter() - t0)
    times_ms = sorted(1e3 * s for s in times)
    median_ms = statistics.median(times_ms)
    p = crowd.params
    return {
        "median_ms": median_ms,
        "p90_ms": times_ms[min(len(times_ms) - 1, int(0.9 * len(times_ms)))],
        "max_ms": times_ms[-1],
        "wall_query_median_ms": 1e3 * statistics.median(query),
        "runs": runs,
        "n_agents": n_agents,
        "n_wall_segments": n_wall_segments if world is None else None,
        "dt_s": dt_s,
        "substeps": max(1, math.ceil(dt_s / p.max_substep_s - 1e-9)),
        "target_ms": 0.3,
        "ok": median_ms <= 0.3,
    }


def bench_scene(n_shapes: int = 50, seed: int = 0) -> tuple[World, DynamicShapes]:
    """A representative scene: a 40 m x 6 m corridor of 1.4 m wall panels with 4 posts and
    ``n_shapes`` person-sized cylinders scattered inside it."""
    from g2nav_safe.sim.shapes import DynamicShapes
    from g2nav_safe.sim.world import Post, Segment, World

    rng = np.random.default_rng(seed)
    xs = np.linspace(-20.0, 20.0, 30)
    walls = [Segment((float(a), y), (float(b), y)) for y in (-3.0, 3.0) for a, b in itertools.pairwise(xs)]
    walls += [Segment((-20.0, -3.0), (-20.0, 3.0)), Segment((20.0, -3.0), (20.0, 3.0))]
    walls += [Segment((-5.0, 2.9), (5.0, 2.9), 0.35, 0.55, "pipe")]
    posts = [Post((float(x), 0.0), 0.15) for x in (-12.0, -4.0, 4.0, 12.0)]
    world = World(walls, posts)
    xy = np.column_stack([rng.uniform(-19.0, 19.0, n_shapes), rng.uniform(-2.6, 2.6, n_shapes)])
    shapes = DynamicShapes(xy=xy, radius_m=rng.uniform(0.2, 0.3, n_shapes),
                           z_m=np.column_stack([np.zeros(n_shapes), rng.uniform(1.5, 1.9, n_shapes)]),
                           velocity_xy=np.zeros((n_shapes, 2)), kind=("person",) * n_shapes,
                           label=("person",) * n_shapes, owner=np.arange(n_shapes, dtype=np.int64))
    return world, shapes


def bench_lidar(runs: int = 50) -> dict[str, float]:
    """Median time of :meth:`~g2nav_safe.sim.lidar.Lidar.scan` on :func:`bench_scene` (61 segments, 4 posts,
    50 people).

    Args:
        runs: timed scans per mode (after one warm-up scan).

    Returns:
        ``scan_3d_ms`` (default 3d spec, 40 x 500 = 20k rays), ``scan_2d_ms`` (720 beams),
        ``rays_3d``, ``points_3d`` (returns of the last 3d frame), ``rays_2d``, ``runs``.
    """
    from g2nav_safe.errors import InputError
    from g2nav_safe.sim.lidar import Lidar, LidarSpec
    from g2nav_safe.types import Frame

    if not isinstance(runs, int) or runs < 1:
        raise InputError("runs", "an integer >= 1", f"got {runs!r}")
    world, shapes = bench_scene()
    out: dict[str, float] = {}
    for mode in ("3d", "2d"):
        lidar = Lidar(LidarSpec(mode=mode), np.random.default_rng(1))
        pose = Pose2D(-15.0, 0.3, 0.2, Frame.ODOM)
        frame = lidar.scan(world, pose, shapes)
        times = []
        for i in range(runs):
            p = Pose2D(-15.0 + 30.0 * i / runs, 0.3, 0.2 + 0.1 * i, Frame.ODOM)  # along the corridor
            t0 = time.perf_counter()
            frame = lidar.scan(world, p, shapes)
            times.append(time.perf_counter() - t0)
        out[f"scan_{mode}_ms"] = 1e3 * statistics.median(times)
        out[f"rays_{mode}"] = float(lidar.spec.n_rays)
        if mode == "3d":
            out["points_3d"] = float(len(frame))
    out["runs"] = float(runs)
    logging.getLogger(__name__).info("bench_lidar: %s", out)
    return out


def format_episode(fig: EpisodeFigure) -> str:
    lines = [(f"episode: {fig.scenario}: simulated {fig.simulated_s:.1f} s in {fig.wall_s:.2f} s wall = "
             f"{fig.factor:.1f}x real time (target >= {fig.target_factor:g}x) {'yes' if fig.ok else 'NO'}"),
             f"  success={fig.metrics.get('success')} collisions={fig.metrics.get('collisions')}",
             "  where the time goes (share of wall time):"]
    top = {k: v for k, v in fig.phases_s.items() if not k.startswith("stack.")}
    for k, v in sorted(top.items(), key=lambda kv: -kv[1]):
        lines.append(f"    {k:24s} {v:7.3f} s {100.0 * v / fig.wall_s:5.1f}%")
        if k == "stack":
            for sk, sv in sorted(((k2, v2) for k2, v2 in fig.phases_s.items() if k2.startswith("stack.")),
                                 key=lambda kv: -kv[1]):
                lines.append(f"      {sk[6:]:22s} {sv:7.3f} s {100.0 * sv / fig.wall_s:5.1f}%")
    return "\n".join(lines)


def format_table(figs: list[Figure]) -> str:
    head = f"{'benchmark':64s} {'median':>10s} {'p90':>10s} {'x copy':>8s} {'target':>14s} ok"
    lines = [head, "-" * len(head)]
    for f in figs:
        tgt = []
        if f.target_s is not None:
            tgt.append(f"<={f.target_s * 1e3:g} ms")
        if f.ratio_target is not None:
            tgt.append(f"<={f.ratio_target:g}x")
        lines.append(f"{f.name:64s} {_fmt(f.median_s):>10s} {_fmt(f.p90_s):>10s} {f.ratio_to_copy:8.1f} "
                     f"{' '.join(tgt):>14s} {'yes' if f.ok else 'NO'}")
    return "\n".join(lines)


def _fmt(s: float) -> str:
    return f"{s * 1e6:.1f} us" if s < 1e-3 else f"{s * 1e3:.2f} ms"


def to_json(figs: list[Figure], episode: EpisodeFigure | None = None) -> dict[str, Any]:
    out: dict[str, Any] = {
        "machine": {"python": platform.python_version(), "processor": platform.processor() or platform.machine(),
                    "numpy": np.__version__},
        "figures": [{"name": f.name, "median_s": f.median_s, "p90_s": f.p90_s, "runs": f.runs,
                     "target_s": f.target_s, "ratio_to_copy": f.ratio_to_copy,
                     "ratio_target": f.ratio_target, "ok": f.ok} for f in figs],
    }
    if episode is not None:
        out["episode"] = {"scenario": episode.scenario, "simulated_s": episode.simulated_s, "wall_s": episode.wall_s,
                          "realtime_factor": episode.factor, "target_factor": episode.target_factor,
                          "ok": episode.ok, "phases_s": episode.phases_s}
    return out


def missed_targets(figs: list[Figure], episode: EpisodeFigure | None = None) -> list[str]:
    """One line per missed target: the figure's name, what was measured and the target.

    A figure with a target misses it when its median (``target_s``) or its ratio to the
    copy reference (``ratio_target``) is above the target; a planner figure that timed a
    failed plan (``[NO PLAN ...]`` in its name) is a miss too, since the target is about
    successful plans. The episode misses when its real-time factor is below its target.
    """
    out = []
    for f in figs:
        why = []
        if f.target_s is not None and f.median_s > f.target_s:
            why.append(f"median {_fmt(f.median_s)} > {_fmt(f.target_s)}")
        if f.ratio_target is not None and f.ratio_to_copy > f.ratio_target:
            why.append(f"{f.ratio_to_copy:.1f}x copy > {f.ratio_target:g}x")
        if "[NO PLAN" in f.name and (f.target_s is not None or f.ratio_target is not None):
            why.append("timed a failed plan")
        if why:
            out.append(f"{f.name}: {', '.join(why)}")
    if episode is not None and not episode.ok:
        out.append(f"episode {episode.scenario}: {episode.factor:.1f}x real time < {episode.target_factor:g}x")
    return out

