"""Perception in the closed loop: the runner's perception options, its schedule, the camera it
gets, the tracking metrics of an episode, and the command-line flags."""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from g2nav_safe.config import CameraSettings, StackSettings
from g2nav_safe.errors import ConfigError
from g2nav_safe.perception import available_perception
from g2nav_safe.perception.ground_truth import GroundTruthPerception
from g2nav_safe.perception.types import Observation, PerceptionResult
from g2nav_safe.sim import runner
from g2nav_safe.sim.camera import CameraSpec
from g2nav_safe.sim.runner import (
    PerceptionSchedule,
    RunOptions,
    Simulation,
    camera_spec_from_settings,
    run_episode,
)
from g2nav_safe.sim.scenarios import build_scenario

needs_stack = pytest.mark.skipif("stack" not in available_perception(), reason="the stack perception is not registered")


class CountingPerception:
    """Ground-truth tracks from ``perceive``, counted; ``carry`` gives the bare cloud, counted.

    ``last_observations``: per camera box of the frame perceived, an observation at the true
    shape's centre, ``offset_m`` further along robot x when the box has a wrong depth.
    """

    name = "counting"

    def __init__(self, settings: StackSettings | None = None, offset_m: float = 0.0) -> None:
        self.inner = GroundTruthPerception(settings)
        self.offset_m = offset_m
        self.perceived: list[float] = []
        self.carried: list[float] = []
        self.last_observations: tuple[Observation, ...] = ()

    def reset(self) -> None:
        self.inner.reset()

    def perceive(self, frame: Any) -> PerceptionResult:
        self.perceived.append(round(frame.time_s, 6))
        truth = frame.truth
        c, s = math.cos(truth.pose.theta), math.sin(truth.pose.theta)
        rot = np.array([[c, s], [-s, c]])
        obs = []
        for i, box in enumerate(truth.boxes):
            xy = rot @ (truth.shapes.xy[box.shape_index] - truth.pose.xy)
            obs.append(Observation(xy + [self.offset_m if box.wrong_depth else 0.0, 0.0], 0.3, box.label,
                                   detection_index=i))
        self.last_observations = tuple(obs)
        return self.inner.perceive(frame)

    def carry(self, frame: Any) -> PerceptionResult:
        self.carried.append(round(frame.time_s, 6))
        return PerceptionResult.of_points(frame.points_xyz, frame.time_s)


@pytest.fixture
def counting(monkeypatch):
    """Every episode's perception is one CountingPerception (returned)."""
    box: dict[str, CountingPerception] = {}

    def make(name, settings=None, *, field="perception", **options):
        box["p"] = CountingPerception(settings, **box.get("kw", {}))
        return box["p"]

    monkeypatch.setattr(runner, "make_perception", make)
    return box


def _frame(t: float) -> SimpleNamespace:
    return SimpleNamespace(time_s=t)


class _Stub:
    def __init__(self) -> None:
        self.perceived: list[float] = []
        self.carried: list[float] = []
        self.last_observations = ()

    def perceive(self, frame):
        self.perceived.append(round(frame.time_s, 6))
        return PerceptionResult.of_points(np.zeros((1, 3)), frame.time_s)

    def carry(self, frame):
        self.carried.append(round(frame.time_s, 6))
        return PerceptionResult.of_points(np.ones((1, 3)), frame.time_s)


# ------------------------------------------------------------------ the schedule


def test_perception_runs_at_its_rate_on_the_frame_it_starts_on_and_carry_fills_the_frames_between():
    stub, sched = _Stub(), PerceptionSchedule(2.0, 0.3)
    got = []
    for k in range(12):
        res, ran = sched.step(stub, _frame(0.1 * k))
        got.append((res.cloud.points_xyz[0, 0], [round(f.time_s, 6) for f, _ in ran]))
    # runs start at 0, 0.5, 1.0 s and are perceived when due, 0.3 s later, on the frame they started on
    # (the run of 1.0 s is due at 1.3 s, after the last frame)
    assert stub.perceived == [0.0, 0.5]
    assert [k for k, (_, ran) in enumerate(got) if ran] == [3, 8]
    assert got[3][1] == [0.0] and got[8][1] == [0.5]
    # every frame's result is the carry of that frame (a late result is never the current cloud)
    assert stub.carried == [round(0.1 * k, 6) for k in range(12)]
    assert all(x == 1.0 for x, _ in got)


def test_a_synchronous_schedule_perceives_every_frame_and_never_carries():
    stub, sched = _Stub(), PerceptionSchedule(None, 0.0)
    for k in range(4):
        res, ran = sched.step(stub, _frame(0.1 * k))
        assert res.cloud.points_xyz[0, 0] == 0.0 and len(ran) == 1
    assert stub.perceived == [0.0, 0.1, 0.2, 0.3] and stub.carried == []


def test_at_a_rate_without_latency_the_run_frames_use_their_own_result():
    stub, sched = _Stub(), PerceptionSchedule(5.0, 0.0)
    own = [sched.step(stub, _frame(0.1 * k))[0].cloud.points_xyz[0, 0] == 0.0 for k in range(6)]
    assert own == [True, False, True, False, True, False]
    assert stub.perceived == [0.0, 0.2, 0.4] and stub.carried == [0.1, 0.3, 0.5]


def test_a_late_invalid_result_is_passed_on_as_invalid_with_the_current_cloud():
    class Failing(_Stub):
        def perceive(self, frame):
            super().perceive(frame)
            return PerceptionResult.invalid(frame.time_s, "frame.image: bad")

    stub, sched = Failing(), PerceptionSchedule(None, 0.1)
    first, _ = sched.step(stub, _frame(0.0))
    assert first.valid  # nothing has arrived yet: the carry
    res, _ = sched.step(stub, _frame(0.1))
    assert not res.valid and "frame.image: bad" in res.error and res.stamp_s == 0.1
    assert res.cloud is not None and res.cloud.points_xyz[0, 0] == 1.0


def test_ground_truth_perception_runs_every_frame_whatever_the_schedule():
    class NoCarry:
        def __init__(self):
            self.n = 0

        def perceive(self, frame):
            self.n += 1
            return PerceptionResult.of_points(np.zeros((1, 3)), frame.time_s)

    p, sched = NoCarry(), PerceptionSchedule(1.0, 0.5)
    for k in range(5):
        sched.step(p, _frame(0.1 * k))
    assert p.n == 5


def test_run_options_refuse_a_perception_rate_or_latency_out_of_range():
    with pytest.raises(ConfigError, match="perception_rate_hz"):
        RunOptions(perception_rate_hz=0.0)
    with pytest.raises(ConfigError, match="perception_latency_s"):
        RunOptions(perception_latency_s=-0.1)
    with pytest.raises(ConfigError, match="RunOptions.detector"):
        RunOptions(detector="")


# ------------------------------------------------------------------ in an episode


def test_in_an_episode_perception_runs_on_its_schedule_and_the_guards_on_every_frame(counting, monkeypatch):
    from g2nav_safe.pipeline import ControlStack

    steps: list[float] = []
    real_step = ControlStack.step

    def counted(self, inp):
        steps.append(round(inp.time_s, 6))
        return real_step(self, inp)

    monkeypatch.setattr(ControlStack, "step", counted)
    res = run_episode(build_scenario("crossing", seed=0),
                      options=RunOptions(seed=0, max_time_s=2.0, perception="counting", perception_rate_hz=2.5))
    p = counting["p"]
    assert p.perceived == [0.0, 0.4, 0.8, 1.2, 1.6]
    assert len(p.carried) == 20 - 5 and not set(p.carried) & set(p.perceived)
    assert steps == [round(0.1 * k, 6) for k in range(20)]  # the stack (its guards) on every frame
    assert len(res.log.tracking) == 20 and res.perception == "counting"


def test_tracking_metrics_of_ground_truth_tracks_are_perfect_up_to_their_noise(counting):
    res = run_episode(build_scenario("crossing", seed=0),
                      options=RunOptions(seed=0, max_time_s=4.0, perception="counting"))
    m = res.metrics
    assert sum(f.gt_ids.size for f in res.log.tracking) > 20  # people were seen
    assert m["mota"] == 1.0 and m["id_switches"] == 0
    # the stand-in's noise: 0.05 m and 0.1 m/s per axis
    assert 0.03 < m["track_position_rmse_m"] < 0.12 and 0.07 < m["track_velocity_rmse_mps"] < 0.25


def test_ground_truth_episodes_have_no_tracking_metrics():
    res = run_episode(build_scenario("crossing", seed=0),
                      options=RunOptions(seed=0, max_time_s=0.5, perception="ground-truth"))
    assert res.log.tracking is None and res.metrics["mota"] is None and res.detector is None


def test_observations_of_wrong_depth_boxes_placed_far_from_their_shape_are_counted(counting):
    counting["kw"] = {"offset_m": 2.5}
    options = RunOptions(seed=0, max_time_s=3.0, perception="counting", camera=CameraSpec(wrong_depth_prob=0.5))
    res = run_episode(build_scenario("crossing", seed=0), options=options)
    m = res.metrics
    assert m["wrong_depth_observations"] > 0
    assert m["wrong_depth_misregistered"] == m["wrong_depth_observations"]
    counting["kw"] = {"offset_m": 0.5}  # placed within 1 m of the shape: no registration error
    m = run_episode(build_scenario("crossing", seed=0), options=options).metrics
    assert m["wrong_depth_observations"] > 0 and m["wrong_depth_misregistered"] == 0


def test_a_perception_without_a_ground_stage_gets_the_worlds_traversable_mask(counting):
    seen: list[Any] = []
    from g2nav_safe.pipeline import ControlStack

    real = ControlStack.step

    def spy(self, inp):
        seen.append(inp.perception.traversable)
        return real(self, inp)

    sc = build_scenario("narrow-path", seed=0)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(ControlStack, "step", spy)
        run_episode(sc, options=RunOptions(seed=0, max_time_s=0.5, perception="counting", perception_rate_hz=5.0))
    assert len(seen) == 5 and all(t is not None for t in seen)  # the carried frames too


# ------------------------------------------------------------------ the camera


def test_the_simulated_camera_takes_the_geometry_of_the_perception_settings():
    cs = CameraSettings(width_px=640, height_px=480, fx=400.0, fy=410.0, cx=320.0, cy=250.0, x_m=0.3, z_m=0.6,
                        pitch_deg=10.0)
    spec = camera_spec_from_settings(cs)
    assert (spec.width_px, spec.height_px, spec.fx, spec.fy, spec.cx, spec.cy) == (640, 480, 400.0, 410.0, 320.0, 250.0)
    assert spec.mount_x_m == 0.3 and spec.mount_height_m == 0.6 and spec.pitch_rad == pytest.approx(math.radians(10))
    from g2nav_safe.perception.camera_model import CameraModel

    model, expected = spec.model(), CameraModel.from_settings(cs)
    pts = np.array([[3.0, 0.5, 1.0], [6.0, -1.0, 0.2]])
    np.testing.assert_allclose(model.project(pts)[0], expected.project(pts)[0], atol=1e-9)


@pytest.mark.parametrize("field,value", [("y_m", 0.1), ("roll_deg", 5.0), ("yaw_deg", -20.0), ("z_m", 0.0),
                                         ("kitti_calib", "calib.txt")])
def test_camera_settings_the_simulator_cannot_model_are_refused_naming_the_field(field, value):
    with pytest.raises(ConfigError, match=f"perception.camera.{field}"):
        camera_spec_from_settings(dataclasses.replace(CameraSettings(), **{field: value}))


def test_the_camera_is_on_only_when_the_perception_reads_its_boxes():
    sc, s = build_scenario("crossing", seed=0), StackSettings()
    assert Simulation(sc, s, RunOptions(perception="ground-truth")).camera is None
    assert Simulation(sc, s, RunOptions(perception="stack", detector="lidar")).camera is None
    cam = Simulation(sc, s, RunOptions(perception="stack", detector="sim")).camera
    assert cam is not None and cam.spec == camera_spec_from_settings(s.perception.camera)


# ------------------------------------------------------------------ the stack in the loop


@needs_stack
def test_a_crossing_episode_on_the_stack_tracks_the_people():
    res = run_episode(build_scenario("crossing", seed=0),
                      options=RunOptions(seed=0, max_time_s=6.0, perception="stack", detector="sim"))
    m = res.metrics
    assert res.perception == "stack" and res.detector == "sim"
    assert sum(f.track_ids.size for f in res.log.tracking) > 0  # objects reach the stack
    assert m["mota"] is not None and m["mota"] > 0.5
    assert m["id_switches"] <= 3
    assert m["collisions"] == 0 and m["termination"] != "error"


# ------------------------------------------------------------------ the command line


def test_run_on_ground_truth_perception_still_works(tmp_path, capsys):
    import json

    from g2nav_safe.cli import main

    out = tmp_path / "m.json"
    assert main(["run", "--scenario", "step-in", "--perception", "ground-truth", "--json", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "perception ground-truth" in text
    doc = json.loads(out.read_text())
    assert doc["perception"] == "ground-truth" and doc["detector"] is None and doc["mota"] is None


@pytest.mark.parametrize("command", [["run"], ["table", "--seeds", "1"], ["certify", "--skip-tests", "--skip-proofs"]])
def test_an_unknown_detector_exits_2_naming_the_available_ones(command, capsys, monkeypatch):
    from g2nav_safe.cli import main

    monkeypatch.setattr(runner, "run_episode", lambda *a, **k: pytest.fail("an episode was simulated"))
    assert main([*command, "--detector", "nope"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: --detector: unknown detector 'nope'") and "sim" in err and "lidar" in err
    assert len(err.splitlines()) == 1
