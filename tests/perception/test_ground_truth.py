"""GroundTruthPerception: the simulator's ground-truth stand-in for perception, through the Perception protocol."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import pytest

from g2nav_safe.errors import ConfigError, InputError
from g2nav_safe.perception import Perception, PerceptionResult, RegisteredCloud, SensorFrame, make_perception
from g2nav_safe.perception.ground_truth import GroundTruthPerception, TrackNoise
from g2nav_safe.sim.lidar import HIT_GROUND, HIT_STATIC, Lidar, LidarSpec
from g2nav_safe.sim.shapes import DynamicShapes
from g2nav_safe.sim.world import World
from g2nav_safe.types import Frame, Pose2D, TrackedObject, TraversableMask, Twist2D

EXACT = TrackNoise(position_m=0.0, velocity_mps=0.0)


@dataclass(frozen=True)
class Truth:
    """A minimal ground truth (what GroundTruthPerception reads), without a simulator."""

    pose: Pose2D
    shapes: DynamicShapes
    hit: np.ndarray
    mask: TraversableMask | None = None

    def traversable_mask(self, size_m: float, resolution_m: float) -> TraversableMask | None:
        return self.mask


def shapes(xy, kind, velocity=None, owner=None, radius=None) -> DynamicShapes:
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    m = len(xy)
    z = np.array([[0.0, 1.75] if k == "person" else [0.25, 0.75] for k in kind])
    return DynamicShapes(
        xy, np.asarray(radius if radius is not None else [0.25 if k == "person" else 0.15 for k in kind], float),
        z, np.zeros((m, 2)) if velocity is None else np.asarray(velocity, dtype=float), tuple(kind),
        tuple(kind), np.arange(m, dtype=np.int64) if owner is None else np.asarray(owner, dtype=np.int64))


def frame_of(hit, s: DynamicShapes, pose: Pose2D, t: float = 0.0, points=None, mask=None) -> SensorFrame:
    hit = np.asarray(hit, dtype=np.int64)
    if points is None:
        points = np.column_stack([np.arange(len(hit), dtype=float), np.zeros(len(hit)), np.full(len(hit), 0.5)])
    return SensorFrame(t, points, t, pose, Twist2D(0.0, 0.0), t, truth=Truth(pose, s, hit, mask))


def perceive(frame: SensorFrame, noise: TrackNoise = EXACT, rng=0) -> PerceptionResult:
    return GroundTruthPerception(noise=noise, rng=rng).perceive(frame)


def rot(theta: float) -> np.ndarray:
    """World -> robot rotation."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, s], [-s, c]])


# ------------------------------------------------------------------ the protocol


def test_ground_truth_perception_conforms_to_the_protocol_and_is_registered():
    p = make_perception("ground-truth")
    assert isinstance(p, GroundTruthPerception) and isinstance(p, Perception)
    assert p.name == "ground-truth"
    pose = Pose2D(0.0, 0.0, 0.0, Frame.ODOM)
    res = p.perceive(frame_of([0] * 6, shapes([[3.0, 0.0]], ("person",)), pose, t=1.5))
    assert isinstance(res, PerceptionResult) and isinstance(res.cloud, RegisteredCloud)
    assert p.reset() is None


def test_registry_passes_settings_and_options():
    from g2nav_safe.config import CostmapSettings, StackSettings

    settings = dataclasses.replace(StackSettings(), costmap=dataclasses.replace(CostmapSettings(), size_m=12.0))
    noise = TrackNoise(min_points=3)
    p = make_perception("ground-truth", settings, noise=noise, rng=np.random.default_rng(1))
    assert p.noise is noise and p.mask_size_m == 12.0
    assert p.mask_resolution_m == settings.costmap.resolution_m


def test_the_result_carries_the_frame_s_points_and_stamps():
    pose = Pose2D(0.0, 0.0, 0.0, Frame.ODOM)
    pts = np.random.default_rng(0).normal(size=(7, 3))
    frame = SensorFrame(4.2, pts, 4.1, pose, Twist2D(0.0, 0.0), 4.2,
                        truth=Truth(pose, shapes([[3.0, 0.0]], ("person",)), np.array([0] * 6 + [HIT_GROUND])))
    res = perceive(frame)
    assert res.stamp_s == 4.2
    assert res.cloud.stamp_s == 4.1
    np.testing.assert_array_equal(res.cloud.points_xyz, pts)
    assert [o.stamp_s for o in res.objects] == [4.2]


def test_a_frame_without_truth_is_refused():
    frame = SensorFrame(0.0, np.zeros((3, 3)), 0.0, Pose2D(0.0, 0.0, 0.0), Twist2D(0.0, 0.0), 0.0)
    with pytest.raises(InputError, match="frame.truth") as err:
        GroundTruthPerception().perceive(frame)
    assert err.value.field == "frame.truth" and "simulator" in str(err.value)


def test_truth_not_aligned_with_the_points_is_refused():
    pose = Pose2D(0.0, 0.0, 0.0)
    frame = SensorFrame(0.0, np.zeros((3, 3)), 0.0, pose, Twist2D(0.0, 0.0), 0.0,
                        truth=Truth(pose, DynamicShapes.empty(), np.zeros(4, dtype=np.int64)))
    with pytest.raises(InputError) as err:
        GroundTruthPerception().perceive(frame)
    assert err.value.field == "frame.truth.hit"
    with pytest.raises(InputError) as err:
        GroundTruthPerception().perceive(dataclasses.replace(frame, truth=object()))
    assert err.value.field.startswith("frame.truth.")
    with pytest.raises(InputError) as err:
        GroundTruthPerception().perceive("not a frame")  # type: ignore[arg-type]
    assert err.value.field == "frame"


def test_reset_rewinds_the_noise():
    pose = Pose2D(0.0, 0.0, 0.3, Frame.ODOM)
    frame = frame_of([0] * 10, shapes([[4.0, 0.0]], ("person",)), pose)
    p = GroundTruthPerception(noise=TrackNoise(), rng=np.random.default_rng(11))
    a = p.perceive(frame).objects[0].position
    b = p.perceive(frame).objects[0].position
    assert not np.array_equal(a, b)
    p.reset()
    np.testing.assert_array_equal(p.perceive(frame).objects[0].position, a)


def test_the_traversable_mask_comes_from_the_truth():
    pose = Pose2D(0.0, 0.0, 0.0)
    mask = TraversableMask(np.ones((4, 4), dtype=bool), 0.5, (-1.0, -1.0))
    assert perceive(frame_of([HIT_GROUND], DynamicShapes.empty(), pose, mask=mask)).traversable is mask
    assert perceive(frame_of([HIT_GROUND], DynamicShapes.empty(), pose)).traversable is None


@pytest.mark.parametrize("kwargs, field", [({"position_m": -0.1}, "track_noise.position_m"),
                                           ({"velocity_mps": math.nan}, "track_noise.velocity_mps"),
                                           ({"max_range_m": -1.0}, "track_noise.max_range_m"),
                                           ({"min_points": 0}, "track_noise.min_points")])
def test_bad_track_noise_is_refused_naming_the_field(kwargs, field):
    with pytest.raises(ConfigError) as err:
        TrackNoise(**kwargs)
    assert err.value.field == field


# ------------------------------------------------------------------ tracks and the registered mask
# (these were the tests of sim.runner.ground_truth_tracks, which GroundTruthPerception replaces)


def test_a_person_seen_by_the_lidar_becomes_a_track_in_the_robot_frame():
    pose = Pose2D(1.0, 2.0, 0.7, Frame.ODOM)
    people = shapes([[5.0, 3.0], [0.0, 6.0]], ("person", "person"), velocity=[[-1.0, 0.5], [0.3, 0.0]],
                    owner=[4, 9])
    scan = Lidar(LidarSpec(), np.random.default_rng(0)).scan(World(), pose, people)
    assert (scan.hit == 0).sum() >= 5 and (scan.hit == 1).sum() >= 5
    res = perceive(frame_of(scan.hit, people, pose, t=2.0, points=scan.points_xyz))
    objects, registered = res.objects, res.cloud.registered
    assert [o.object_id for o in objects] == [4, 9]
    for o, i in zip(objects, (0, 1)):
        assert isinstance(o, TrackedObject)
        want = rot(pose.theta) @ (people.xy[i] - pose.xy)
        np.testing.assert_allclose(o.position, want, atol=1e-12)
        np.testing.assert_allclose(o.velocity, rot(pose.theta) @ people.velocity_xy[i], atol=1e-12)
        assert o.radius_m == 0.25 and o.score is None and o.label == "person" and o.stamp_s == 2.0
    # the first person: 4.12 m away at bearing atan2(1, 4) - 0.7 (to the right of the heading)
    assert float(np.hypot(*objects[0].position)) == pytest.approx(math.hypot(4.0, 1.0))
    assert math.atan2(objects[0].position[1], objects[0].position[0]) == pytest.approx(math.atan2(1, 4) - 0.7)
    # registered marks exactly the points that hit the two people, index-aligned with the cloud
    assert res.cloud.points_xyz is not None and len(res.cloud) == len(scan)
    np.testing.assert_array_equal(registered, scan.hit >= 0)
    np.testing.assert_array_equal(res.cloud.points_xyz[registered], scan.points_xyz[scan.hit >= 0])


def test_track_noise_is_applied_and_seeded():
    pose = Pose2D(0.0, 0.0, 0.3, Frame.ODOM)
    people = shapes([[4.0, 0.0]], ("person",))
    frame = frame_of([0] * 10, people, pose)
    noise = TrackNoise(position_m=0.05, velocity_mps=0.1)
    a = perceive(frame, noise, np.random.default_rng(5)).objects
    b = perceive(frame, noise, np.random.default_rng(5)).objects
    c = perceive(frame, noise, np.random.default_rng(6)).objects
    exact = rot(pose.theta) @ people.xy[0]
    assert 0.0 < float(np.hypot(*(a[0].position - exact))) < 0.5
    np.testing.assert_array_equal(a[0].position, b[0].position)
    assert not np.array_equal(a[0].position, c[0].position)


def test_the_noise_draws_are_four_normals_per_tracked_person_in_shape_order():
    # the closed-loop results depend on it: the same draws, in the same order, as the former stand-in
    pose = Pose2D(0.0, 0.0, 0.0, Frame.ODOM)
    people = shapes([[3.0, 0.0], [20.0, 0.0], [5.0, 1.0]], ("person", "person", "person"))
    noise = TrackNoise(position_m=0.05, velocity_mps=0.1)
    res = perceive(frame_of([0] * 6 + [1] * 6 + [2] * 6, people, pose), noise, np.random.default_rng(3))
    e = np.random.default_rng(3).standard_normal((2, 4))  # person 1 is out of range: no draw
    for o, i, row in zip(res.objects, (0, 2), e):
        np.testing.assert_allclose(o.position, people.xy[i] + 0.05 * row[:2], atol=1e-12)
        np.testing.assert_allclose(o.velocity, 0.1 * row[2:], atol=1e-12)


@pytest.mark.parametrize("min_points", [1, 5, 12])
def test_a_person_is_tracked_from_min_points_returns(min_points):
    pose = Pose2D(0.0, 0.0, 0.0, Frame.ODOM)
    people = shapes([[3.0, 0.0], [4.0, 1.0]], ("person", "person"))
    # person 0 gets exactly min_points returns, person 1 one fewer
    hit = [0] * min_points + [1] * (min_points - 1) + [HIT_GROUND, HIT_STATIC]
    res = perceive(frame_of(hit, people, pose), dataclasses.replace(EXACT, min_points=min_points))
    assert [o.object_id for o in res.objects] == [0]
    np.testing.assert_array_equal(res.cloud.registered, np.asarray(hit) == 0)


def test_a_person_beyond_max_range_is_not_tracked():
    pose = Pose2D(0.0, 0.0, 0.0, Frame.ODOM)
    people = shapes([[14.0, 0.0], [16.0, 0.0]], ("person", "person"))
    res = perceive(frame_of([0] * 10 + [1] * 10, people, pose))
    assert [o.object_id for o in res.objects] == [0]
    assert res.cloud.registered.sum() == 10 and res.cloud.registered[:10].all()


def test_bags_are_never_tracked_and_their_points_stay_unregistered():
    pose = Pose2D(2.0, -1.0, -1.2, Frame.ODOM)
    # a person carrying a bag (both owned by agent 3), and a bag alone (owner 7)
    s = shapes([[3.0, -4.0], [3.4, -4.0], [5.0, -2.0]], ("person", "bag", "bag"), owner=[3, 3, 7])
    hit = [1] * 40 + [0] * 8 + [2] * 40 + [HIT_GROUND] * 5
    res = perceive(frame_of(hit, s, pose))
    assert [o.object_id for o in res.objects] == [3]
    assert res.objects[0].label == "person"
    np.testing.assert_allclose(res.objects[0].position, rot(pose.theta) @ (s.xy[0] - pose.xy), atol=1e-12)
    np.testing.assert_array_equal(res.cloud.registered, np.asarray(hit) == 0)
    # only bags in view: nothing tracked, nothing registered
    res = perceive(frame_of([1] * 40 + [2] * 40, s, pose))
    assert res.objects == () and not res.cloud.registered.any()


def test_no_shapes_gives_no_tracks():
    res = perceive(frame_of([HIT_GROUND, HIT_STATIC], DynamicShapes.empty(), Pose2D(0.0, 0.0, 0.0, Frame.ODOM)))
    assert res.objects == () and res.cloud.registered.shape == (2,) and not res.cloud.registered.any()
