"""The tracker: constant-velocity Kalman filters in odom, gating, Hungarian assignment, track life cycle."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from g2nav_safe.config import TrackingSettings
from g2nav_safe.errors import InputError
from g2nav_safe.geometry import to_robot_frame
from g2nav_safe.perception.tracking import Track, Tracker, box_iou, cv_predict, cv_update
from g2nav_safe.perception.types import Observation
from g2nav_safe.types import Frame, Pose2D

DT = 0.1  # 10 Hz
ORIGIN = Pose2D(0.0, 0.0, 0.0, Frame.ODOM)


def seen(xy, label="person", source="cluster", confidence=0.9, box=None, radius=0.3, tags=()):
    """An observation at ``xy`` (robot frame)."""
    return Observation(np.asarray(xy, dtype=float), radius, label, confidence, source, box,
                       np.arange(3), None, -1, tags)


def track_of(tracker: Tracker, track_id: int) -> Track:
    (t,) = [t for t in tracker.tracks if t.track_id == track_id]
    return t


def observe_from(pose: Pose2D, odom_xy, noise_m: float, rng: np.random.Generator) -> Observation:
    """What the robot at ``pose`` sees of an object at ``odom_xy``, with position noise."""
    return seen(to_robot_frame(pose, np.asarray(odom_xy, dtype=float)) + rng.normal(0.0, noise_m, 2))


# ------------------------------------------------------------------ the filter against filterpy

def test_vectorised_filter_matches_filterpy_on_random_sequences():
    kalman = pytest.importorskip("filterpy.kalman", reason="filterpy (extra 'perception') is the reference")
    from filterpy.common import Q_discrete_white_noise

    rng = np.random.default_rng(3)
    accel_var = 1.5 ** 2
    for _ in range(20):
        kf = kalman.KalmanFilter(dim_x=4, dim_z=2)
        kf.x = rng.normal(0.0, 2.0, (4, 1))
        a = rng.normal(0.0, 1.0, (4, 4))
        kf.P = a @ a.T + 0.1 * np.eye(4)
        kf.H = np.eye(2, 4)
        x, p = kf.x[:, 0][None].copy(), kf.P[None].copy()
        for _ in range(30):
            dt = float(rng.uniform(0.0, 0.5))
            kf.F = np.array([[1, 0, dt, 0], [0, 1, 0, dt], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)
            kf.Q = Q_discrete_white_noise(2, dt, accel_var, block_size=2, order_by_dim=False)
            kf.predict()
            x, p = cv_predict(x, p, dt, accel_var)
            np.testing.assert_allclose(x[0], kf.x[:, 0], rtol=0, atol=1e-9)
            np.testing.assert_allclose(p[0], kf.P, rtol=0, atol=1e-9)
            if rng.random() < 0.8:
                z = rng.normal(0.0, 3.0, 2)
                r = float(rng.uniform(0.01, 1.0))
                kf.update(z, R=r * np.eye(2))
                x, p = cv_update(x, p, z[None], r)
                np.testing.assert_allclose(x[0], kf.x[:, 0], rtol=0, atol=1e-9)
                np.testing.assert_allclose(p[0], kf.P, rtol=0, atol=1e-9)


def test_filters_of_many_tracks_are_independent():
    rng = np.random.default_rng(0)
    a = rng.normal(0.0, 1.0, (5, 4, 4))
    x, p = rng.normal(0.0, 1.0, (5, 4)), a @ np.swapaxes(a, 1, 2) + np.eye(4)
    dt, z, r = rng.uniform(0.0, 0.3, 5), rng.normal(0.0, 1.0, (5, 2)), rng.uniform(0.01, 0.5, 5)
    xs, ps = cv_update(*cv_predict(x, p, dt, 2.0), z, r)
    for k in range(5):
        xk, pk = cv_update(*cv_predict(x[k:k + 1], p[k:k + 1], dt[k], 2.0), z[k:k + 1], r[k])
        np.testing.assert_allclose(xs[k], xk[0], atol=1e-12)
        np.testing.assert_allclose(ps[k], pk[0], atol=1e-12)


def test_box_iou_of_identical_disjoint_and_half_overlapping_boxes():
    a = np.array([[0.0, 0.0, 10.0, 10.0]])
    b = np.array([[0.0, 0.0, 10.0, 10.0], [20.0, 0.0, 30.0, 10.0], [5.0, 0.0, 15.0, 10.0]])
    np.testing.assert_allclose(box_iou(a, b), [[1.0, 0.0, 50.0 / 150.0]])


# ------------------------------------------------------------------ walking, standing, crossing

def test_a_walking_person_is_confirmed_after_3_frames_and_its_speed_found_in_20():
    """1.2 m/s, 5 cm position noise, default settings: after 20 frames (2 s) the speed error is
    within 0.15 m/s in at least 90 % of 100 runs (about 95 % over many), never above 0.3 m/s."""
    errors = []
    for seed in range(100):
        rng = np.random.default_rng(seed)
        tracker = Tracker(TrackingSettings())
        start, vel = np.array([4.0, -1.0]), np.array([0.0, 1.2])
        for k in range(20):
            tracks = tracker.update([observe_from(ORIGIN, start + vel * DT * k, 0.05, rng)], ORIGIN, DT * k)
            assert len(tracks) == 1 and tracks[0].track_id == 1
            assert tracks[0].confirmed == (k >= 2), f"frame {k + 1}: confirmed={tracks[0].confirmed}"
        errors.append(float(np.linalg.norm(tracks[0].velocity - vel)))
        assert np.linalg.norm(tracks[0].position - (start + vel * DT * 19)) <= 0.15
    errors = np.array(errors)
    assert np.mean(errors <= 0.15) >= 0.9 and np.median(errors) <= 0.1 and errors.max() <= 0.3, np.sort(errors)[-9:]


def test_a_person_standing_still_has_no_velocity_while_the_robot_drives_and_turns():
    rng = np.random.default_rng(1)
    tracker = Tracker(TrackingSettings())
    person = np.array([3.0, 1.0])
    poses = [Pose2D(0.8 * DT * k * math.cos(0.05 * k), 0.8 * DT * k * math.sin(0.05 * k), 0.1 * k, Frame.ODOM)
             for k in range(30)]
    seen_robot = []
    for k, pose in enumerate(poses):
        obs = observe_from(pose, person, 0.05, rng)
        seen_robot.append(obs.position)
        tracker.update([obs], pose, DT * k)
    (track,) = tracker.tracks
    assert np.linalg.norm(track.velocity) <= 0.15, track.velocity
    assert np.linalg.norm(track.position - person) <= 0.1
    # the scene was a real test of the odom frame: in the robot frame the person moved fast
    apparent = np.linalg.norm(np.diff(np.array(seen_robot), axis=0), axis=1) / DT
    assert np.median(apparent) > 0.5
    (obj,) = tracker.scene(poses[-1], DT * 29, 0.5)
    np.testing.assert_allclose(obj.position, to_robot_frame(poses[-1], track.position), atol=1e-9)


@pytest.mark.parametrize("seed", range(4))
def test_two_people_crossing_keep_their_ids(seed):
    rng = np.random.default_rng(seed)
    tracker = Tracker(TrackingSettings())
    # a walks right-forward, b left-forward; their paths cross, 0.5 m apart at frame 43 (4.3 s)
    start = (np.array([2.0, -2.5]), np.array([5.0, -2.0]))
    vel = (np.array([0.35, 1.2]), np.array([-0.35, 1.2]))
    ids: dict[int, int] = {}  # person -> track id
    closest = math.inf
    for k in range(70):
        truth = [start[i] + vel[i] * DT * k for i in (0, 1)]
        closest = min(closest, float(np.linalg.norm(truth[0] - truth[1])))
        obs = []
        for i in rng.permutation(2):  # the detector's order means nothing
            o = observe_from(ORIGIN, truth[i], 0.05, rng)
            obs.append(dataclasses.replace(o, point_indices=np.array([100 * i])))  # the truth, carried along
        tracks = tracker.update(obs, ORIGIN, DT * k)
        assert len(tracks) == 2
        follows = {int(t.point_indices[0]) // 100: t.track_id for t in tracks}  # person -> track this frame
        ids = ids or follows
        assert follows == ids, f"frame {k}: {follows}, were {ids}"
    assert closest < 0.6  # they did come close
    assert sorted(ids.values()) == [1, 2]


def _dense_row_switches(seed: int, tracker: Tracker, frames: int = 80) -> int:
    """Id switches of six people walking abreast 0.6 m apart (a dense corridor crowd): 5 cm noise,
    10 % of the observations missed and 10 % jumped by a further 15 cm (a cluster's centre moving
    as a neighbour merges and splits), observations in a random order."""
    rng = np.random.default_rng(seed)
    start = np.array([[2.0, (i - 2.5) * 0.6] for i in range(6)])
    vel = np.array([1.2, 0.0])
    owner: dict[int, int] = {}
    switches = 0
    for k in range(frames):
        obs, who = [], []
        for i in rng.permutation(6):
            if rng.random() < 0.1:
                continue
            jump = rng.normal(0.0, 0.15, 2) if rng.random() < 0.1 else 0.0
            obs.append(observe_from(ORIGIN, start[i] + vel * DT * k + jump, 0.05, rng))
            who.append(int(i))
        tracker.update(obs, ORIGIN, DT * k)
        for tid, j in tracker.assignments.items():
            switches += int(who[j] in owner and owner[who[j]] != tid)
            owner[who[j]] = tid
    return switches


def test_people_walking_in_a_dense_row_keep_their_ids():
    switches = [_dense_row_switches(seed, Tracker(TrackingSettings())) for seed in range(10)]
    # 6 people x 80 frames x 10 runs: a switch in about 1 % of the frames at most (the tracker
    # without the minimum gate and the likelihood cost: about 3 %)
    assert sum(switches) <= 30, switches


def test_a_new_track_does_not_take_a_settled_tracks_observation():
    # a settled walker, then a stray new track beside its prediction: the walker's next observation
    # is nearer the new track's wide gate centre in Mahalanobis terms, but it is the walker's
    tracker = Tracker(TrackingSettings())
    t = walk(tracker, 20)
    (old,) = tracker.tracks
    predicted = old.position + old.velocity * DT
    tracker.update([seen(predicted + (0.0, 0.0)), seen(predicted + (0.0, 0.55))], ORIGIN, t)
    assert [tr.track_id for tr in tracker.tracks] == [1, 2]
    nxt = old.position + old.velocity * 2 * DT + (0.0, 0.25)   # 0.25 m from 1, 0.32 m from 2
    tracker.update([seen(nxt)], ORIGIN, t + DT)
    assert tracker.assignments == {1: 0}


def test_an_observation_within_the_minimum_gate_updates_a_settled_track():
    from g2nav_safe.perception.tracking import MIN_GATE_M

    tracker = Tracker(TrackingSettings())
    t = walk(tracker, 30)
    (old,) = tracker.tracks
    s = old.position_cov[1, 1] + TrackingSettings().measurement_std_m ** 2
    jump = 0.9 * MIN_GATE_M
    assert jump ** 2 / s > tracker.gate  # outside the chi-square gate of a settled track
    tracker.update([seen(old.position + old.velocity * DT + (0.0, jump))], ORIGIN, t)
    assert [tr.track_id for tr in tracker.tracks] == [1] and tracker.assignments == {1: 0}


# ------------------------------------------------------------------ misses, deletion, gating

def walk(tracker: Tracker, frames: int, t0: float = 0.0, start=(3.0, 0.0), vel=(1.0, 0.0)) -> float:
    """``frames`` noise-free observations of one walker; returns the next frame's time."""
    start, vel = np.asarray(start), np.asarray(vel)
    for k in range(frames):
        t = t0 + DT * k
        tracker.update([seen(start + vel * t)], ORIGIN, t)
    return t0 + DT * frames


def test_a_missed_frame_keeps_the_id_and_the_track_coasts():
    tracker = Tracker(TrackingSettings())
    t = walk(tracker, 5)
    (before,) = tracker.update([], ORIGIN, t)
    assert before.misses == 1 and before.point_indices.size == 0
    np.testing.assert_allclose(before.position, [3.0 + t, 0.0], atol=0.05)  # predicted along its way
    (after,) = tracker.update([seen((3.0 + t + DT, 0.0))], ORIGIN, t + DT)
    assert after.track_id == before.track_id == 1 and after.misses == 0 and after.hits == 6


@pytest.mark.parametrize("misses", [1, 5, 15])
def test_a_confirmed_track_is_deleted_after_delete_misses_consecutive_misses(misses):
    tracker = Tracker(TrackingSettings(delete_misses=misses))
    t = walk(tracker, 4)
    for k in range(misses - 1):
        assert len(tracker.update([], ORIGIN, t + DT * k)) == 1
    assert tracker.update([], ORIGIN, t + DT * (misses - 1)) == ()


def test_a_tentative_track_is_deleted_after_two_misses():
    tracker = Tracker(TrackingSettings(confirm_hits=3))
    t = walk(tracker, 2)
    assert not tracker.tracks[0].confirmed
    assert len(tracker.update([], ORIGIN, t)) == 1
    assert tracker.update([], ORIGIN, t + DT) == ()


def test_an_observation_far_outside_the_gate_starts_a_new_track():
    tracker = Tracker(TrackingSettings())
    t = walk(tracker, 10)
    (old,) = tracker.tracks
    tracks = tracker.update([seen((old.position[0] + 3.0, 2.0))], ORIGIN, t)
    assert [tr.track_id for tr in tracks] == [1, 2]
    moved = track_of(tracker, 1)
    assert moved.misses == 1 and np.linalg.norm(moved.position - (old.position + old.velocity * DT)) < 1e-9
    assert not track_of(tracker, 2).confirmed


def test_the_gate_is_the_chi_square_quantile_of_the_mahalanobis_distance():
    tracker = Tracker(TrackingSettings(gate_probability=0.99))
    assert tracker.gate == pytest.approx(-2.0 * math.log(1.0 - 0.99))  # chi2 (2 dof) quantile
    d = TrackingSettings()
    # a new track predicted over DT, then S = P_xx + R along x: the gate's edge is sqrt(gate * S) away
    s = (2.0 * d.measurement_std_m ** 2 + DT ** 2 * d.init_velocity_std_mps ** 2
         + d.process_accel_std_mps2 ** 2 * DT ** 4 / 4.0)
    edge = math.sqrt(tracker.gate * s)
    inside = Tracker(TrackingSettings(gate_probability=0.99))
    inside.update([seen((2.0, 0.0))], ORIGIN, 0.0)
    assert [x.track_id for x in inside.update([seen((2.0 + 0.99 * edge, 0.0))], ORIGIN, DT)] == [1]
    outside = Tracker(TrackingSettings(gate_probability=0.99))
    outside.update([seen((2.0, 0.0))], ORIGIN, 0.0)
    assert [x.track_id for x in outside.update([seen((2.0 + 1.01 * edge, 0.0))], ORIGIN, DT)] == [1, 2]


def test_a_repeated_stamp_updates_without_prediction():
    tracker = Tracker(TrackingSettings())
    tracker.update([seen((2.0, 0.0))], ORIGIN, 1.0)
    (t,) = tracker.update([seen((2.02, 0.0))], ORIGIN, 1.0)
    assert t.track_id == 1 and t.hits == 2 and 2.0 < t.position[0] < 2.02


# ------------------------------------------------------------------ assignment cost: boxes and labels

def test_box_overlap_decides_between_two_equally_near_tracks():
    tracker = Tracker(TrackingSettings(iou_weight=1.0))
    left, right = (100.0, 50.0, 140.0, 200.0), (300.0, 50.0, 340.0, 200.0)
    tracker.update([seen((3.0, 0.3), box=left), seen((3.0, -0.3), box=right)], ORIGIN, 0.0)
    # one observation half-way between them, with the right one's box
    tracks = tracker.update([seen((3.0, 0.0), box=right)], ORIGIN, DT)
    assert track_of(tracker, 2).misses == 0 and track_of(tracker, 1).misses == 1, tracks


def test_a_different_label_costs_more_but_may_update_the_track():
    tracker = Tracker(TrackingSettings(label_mismatch_cost=0.5))
    tracker.update([seen((3.0, 0.25), label="person"), seen((3.0, -0.25), label="bag")], ORIGIN, 0.0)
    tracker.update([seen((3.0, 0.0), label="bag")], ORIGIN, DT)  # equally near: the label decides
    assert track_of(tracker, 2).misses == 0 and track_of(tracker, 1).misses == 1
    alone = Tracker(TrackingSettings(label_mismatch_cost=0.5))
    alone.update([seen((3.0, 0.0), label="person")], ORIGIN, 0.0)
    (t,) = alone.update([seen((3.05, 0.0), label="bag", source="lidar")], ORIGIN, DT)
    assert t.hits == 2 and t.label == "person"


def test_the_track_keeps_the_label_of_its_most_confident_camera_observation():
    tracker = Tracker(TrackingSettings())
    tracker.update([seen((3.0, 0.0), label="bag", source="lidar", confidence=1.0, tags=("small",))], ORIGIN, 0.0)
    assert tracker.tracks[0].label == "bag"  # no camera observation yet: the LiDAR's label
    tracker.update([seen((3.0, 0.0), label="person", source="cluster", confidence=0.6, tags=("child",))],
                   ORIGIN, DT)
    tracker.update([seen((3.0, 0.0), label="pole", source="lidar", confidence=1.0)], ORIGIN, 2 * DT)
    tracker.update([seen((3.0, 0.0), label="stroller", source="pinhole", confidence=0.4)], ORIGIN, 3 * DT)
    t = tracker.tracks[0]
    assert (t.label, t.tags, t.source) == ("person", ("child",), "pinhole")
    (t,) = tracker.update([seen((3.0, 0.0), label="wheelchair", confidence=0.8)], ORIGIN, 4 * DT)
    assert t.label == "wheelchair" and t.hits == 5


def test_a_lidar_only_track_takes_the_label_most_of_its_observations_vote_for():
    # a walker's cluster cut to a sliver once (a confident pole), then seen whole (less confident persons)
    tracker = Tracker(TrackingSettings())
    tracker.update([seen((3.0, 0.0), label="pole", source="lidar", confidence=0.9)], ORIGIN, 0.0)
    tracker.update([seen((3.0, 0.0), label="person", source="lidar", confidence=0.5)], ORIGIN, DT)
    assert tracker.tracks[0].label == "pole"   # 0.9 against 0.5
    tracker.update([seen((3.0, 0.0), label="person", source="lidar", confidence=0.5)], ORIGIN, 2 * DT)
    assert tracker.tracks[0].label == "person"  # 1.0 against 0.9
    tracker.update([seen((3.0, 0.0), label="pole", source="lidar", confidence=0.9)], ORIGIN, 3 * DT)
    assert tracker.tracks[0].label == "pole"   # 1.8 against 1.0: the votes, not the last frame


def test_a_pinhole_observation_is_trusted_as_its_fallback_noise():
    s = TrackingSettings(measurement_std_m=0.1, fallback_measurement_std_m=0.7)
    tracker = Tracker(s)
    tracker.update([seen((3.0, 0.0), source="pinhole"), seen((3.0, 4.0))], ORIGIN, 0.0)
    pin, clu = tracker.tracks
    np.testing.assert_allclose(pin.position_cov, 0.49 * np.eye(2))
    np.testing.assert_allclose(clu.position_cov, 0.01 * np.eye(2))
    # the same innovation moves a track less when it comes from a pinhole range
    a, b = Tracker(s), Tracker(s)
    for tr in (a, b):
        walk(tr, 5, start=(3.0, 0.0), vel=(0.0, 0.0))
    (ta,) = a.update([seen((3.3, 0.0), source="pinhole")], ORIGIN, 0.5)
    (tb,) = b.update([seen((3.3, 0.0), source="cluster")], ORIGIN, 0.5)
    assert 3.0 < ta.position[0] < tb.position[0] < 3.3


def test_every_label_is_tracked_bags_and_poles_too():
    tracker = Tracker(TrackingSettings())
    labels = ["person", "bag", "pole", "dog"]
    for k in range(3):
        tracker.update([seen((2.0 + k * 0.05, 1.5 * i), label=lab) for i, lab in enumerate(labels)], ORIGIN, DT * k)
    assert sorted(t.label for t in tracker.tracks if t.confirmed) == sorted(labels)


def test_the_speed_is_clipped_to_max_speed():
    tracker = Tracker(TrackingSettings(max_speed_mps=1.0, init_velocity_std_mps=50.0))
    tracker.update([seen((2.0, 0.0))], ORIGIN, 0.0)
    (t,) = tracker.update([seen((2.5, 0.0))], ORIGIN, DT)  # 5 m/s apparent
    assert np.linalg.norm(t.velocity) == pytest.approx(1.0)


# ------------------------------------------------------------------ scene, reinitialise, inflate_velocity

def test_the_scene_holds_confirmed_tracks_in_the_robot_frame_predicted_to_the_stamp():
    tracker = Tracker(TrackingSettings(confirm_hits=3))
    t = walk(tracker, 30, start=(3.0, 1.0), vel=(1.0, 0.0))  # confirmed walker, ...
    tracker.update([seen((3.0 + t, 1.0), box=(1.0, 2.0, 3.0, 4.0)), seen((0.0, 5.0), label="bag")], ORIGIN, t)
    pose = Pose2D(1.0, 1.0, math.pi / 2, Frame.ODOM)                 # ... and a tentative bag
    (obj,) = tracker.scene(pose, t + 0.2, max_age_s=0.5)
    walker = track_of(tracker, 1)
    odom_pos = walker.position + 0.2 * walker.velocity
    # robot frame at (1, 1) facing +y: x_robot = y_odom - 1, y_robot = -(x_odom - 1)
    np.testing.assert_allclose(obj.position, [odom_pos[1] - 1.0, -(odom_pos[0] - 1.0)], atol=1e-9)
    np.testing.assert_allclose(obj.velocity, [walker.velocity[1], -walker.velocity[0]], atol=1e-9)
    rot = np.array([[0.0, 1.0], [-1.0, 0.0]])
    predicted = walker.velocity_cov + 1.5 ** 2 * 0.2 ** 2 * np.eye(2)  # it grows with the prediction
    np.testing.assert_allclose(obj.velocity_cov, rot @ predicted @ rot.T, atol=1e-12)
    assert obj.object_id == 1 and obj.score is None and obj.stamp_s == pytest.approx(t)
    assert obj.box_xyxy == (1.0, 2.0, 3.0, 4.0) and obj.label == "person" and obj.radius_m == 0.3
    assert tracker.scene(pose, t + 0.6, max_age_s=0.5) == ()  # too old
    assert track_of(tracker, 1).position[0] == walker.position[0]  # the scene changed nothing


def test_reinitialise_resets_position_and_uncertainty_and_keeps_the_id():
    s = TrackingSettings()
    tracker = Tracker(s)
    t = walk(tracker, 10)
    before = track_of(tracker, 1)
    pose = Pose2D(1.0, 0.0, 0.0, Frame.ODOM)
    after = tracker.reinitialise(1, seen((4.0, 0.5), box=(5.0, 5.0, 9.0, 9.0)), pose, t - DT)
    assert after.track_id == 1 and after.hits == before.hits
    np.testing.assert_allclose(after.position, [5.0, 0.5])  # the observation, in odom
    np.testing.assert_allclose(after.position_cov, s.measurement_std_m ** 2 * np.eye(2))
    np.testing.assert_allclose(after.velocity_cov, s.init_velocity_std_mps ** 2 * np.eye(2))
    np.testing.assert_allclose(after.velocity, before.velocity)
    assert after.box_xyxy == (5.0, 5.0, 9.0, 9.0)
    np.testing.assert_array_equal(tracker.tracks[0].position, after.position)
    with pytest.raises(InputError) as err:
        tracker.reinitialise(7, seen((4.0, 0.5)), pose, t)
    assert err.value.field == "track_id"


@pytest.mark.parametrize("zero", [False, True])
def test_inflate_velocity_adds_the_prior_and_zero_drops_the_estimate(zero):
    s = TrackingSettings()
    tracker = Tracker(s)
    walk(tracker, 10)
    before = track_of(tracker, 1)
    after = tracker.inflate_velocity(1, zero=zero)
    np.testing.assert_allclose(after.velocity_cov, before.velocity_cov + s.init_velocity_std_mps ** 2 * np.eye(2))
    np.testing.assert_allclose(after.position, before.position)
    if zero:
        np.testing.assert_array_equal(after.velocity, [0.0, 0.0])
    else:
        np.testing.assert_allclose(after.velocity, before.velocity)
    with pytest.raises(InputError) as err:
        tracker.inflate_velocity(99)
    assert err.value.field == "track_id"


def test_assignments_name_the_observation_each_track_took():
    tracker = Tracker(TrackingSettings())
    tracker.update([seen((3.0, 0.0)), seen((0.0, 3.0))], ORIGIN, 0.0)
    assert tracker.assignments == {1: 0, 2: 1}
    tracker.update([seen((9.0, 9.0)), seen((0.02, 3.0))], ORIGIN, DT)  # 1 missed, 2 seen, 3 born
    assert tracker.assignments == {2: 1, 3: 0}
    tracker.update([], ORIGIN, 2 * DT)
    assert tracker.assignments == {}


def test_reset_forgets_tracks_and_restarts_ids():
    tracker = Tracker(TrackingSettings())
    walk(tracker, 3)
    tracker.reset()
    assert tracker.tracks == ()
    assert tracker.update([seen((1.0, 0.0))], ORIGIN, 0.0)[0].track_id == 1


def test_returned_tracks_cannot_change_the_tracker():
    tracker = Tracker(TrackingSettings())
    (t,) = tracker.update([seen((1.0, 0.0))], ORIGIN, 0.0)
    with pytest.raises(ValueError):
        t.position[0] = 5.0
    with pytest.raises(AttributeError):
        t.label = "bag"  # type: ignore[misc]


# ------------------------------------------------------------------ random scenes, bad input

@given(st.integers(0, 2**32 - 1), st.lists(st.integers(0, 8), min_size=5, max_size=25))
def test_thirty_tracks_with_random_births_and_deaths_never_crash_and_keep_unique_ids(seed, changes):
    rng = np.random.default_rng(seed)
    tracker = Tracker(TrackingSettings(delete_misses=3))
    objects = {i: (rng.uniform(-8, 8, 2), rng.normal(0, 1, 2)) for i in range(30)}
    next_obj, seen_ids, last_max = 30, set(), 0
    pose = ORIGIN
    for k, n_change in enumerate(changes):
        for _ in range(n_change):  # some leave, as many arrive
            if objects:
                objects.pop(int(rng.choice(list(objects))))
            objects[next_obj] = (rng.uniform(-8, 8, 2), rng.normal(0, 1, 2))
            next_obj += 1
        pose = Pose2D(pose.x + 0.05, pose.y, pose.theta + float(rng.normal(0, 0.1)), Frame.ODOM)
        obs = [observe_from(pose, p + v * DT * k, 0.05, rng) for p, v in objects.values() if rng.random() < 0.9]
        stamp = DT * k if rng.random() < 0.9 else DT * max(k - 1, 0)  # repeated stamps happen
        stamp = max(stamp, max((t.last_update_s for t in tracker.tracks), default=0.0))
        tracks = tracker.update(obs, pose, stamp)
        ids = [t.track_id for t in tracks]
        assert len(ids) == len(set(ids))
        new = set(ids) - seen_ids
        assert all(i > last_max for i in new)  # ids are new, counting up, never reused
        seen_ids |= new
        last_max = max([last_max, *ids])
        taken = tracker.assignments
        assert len(set(taken.values())) == len(taken) and set(taken) <= set(ids)
        assert all(0 <= j < len(obs) for j in taken.values())
        assert {t.track_id for t in tracks if t.misses == 0 and t.last_update_s == stamp} == set(taken)
        for t in tracks:
            assert np.isfinite(t.position).all() and np.isfinite(t.velocity_cov).all()
            assert np.linalg.eigvalsh(t.position_cov).min() > 0
            assert np.linalg.norm(t.velocity) <= tracker.settings.max_speed_mps + 1e-9
        assert all(o.is_finite() for o in tracker.scene(pose, stamp, 0.5))


@pytest.mark.parametrize("call, field", [
    (lambda tr: tr.update([seen((1.0, 0.0))], Pose2D(math.nan, 0.0, 0.0), 1.0), "pose"),
    (lambda tr: tr.update([seen((1.0, 0.0))], (0.0, 0.0, 0.0), 1.0), "pose"),
    (lambda tr: tr.update([seen((1.0, 0.0)), (1.0, 0.0)], ORIGIN, 1.0), "observations[1]"),
    (lambda tr: tr.update(seen((1.0, 0.0)), ORIGIN, 1.0), "observations"),
    (lambda tr: tr.update(None, ORIGIN, 1.0), "observations"),
    (lambda tr: tr.update([], ORIGIN, math.nan), "stamp_s"),
    (lambda tr: tr.update([], ORIGIN, 0.5), "stamp_s"),  # before the last frame
    (lambda tr: tr.update([], ORIGIN, None), "stamp_s"),
    (lambda tr: tr.scene(ORIGIN, 0.5, 1.0), "stamp_s"),
    (lambda tr: tr.scene(ORIGIN, 2.0, -1.0), "max_age_s"),
    (lambda tr: tr.scene(Pose2D(0.0, math.inf, 0.0), 2.0, 1.0), "pose"),
    (lambda tr: tr.reinitialise(1, "obs", ORIGIN, 2.0), "observation"),
    (lambda tr: tr.reinitialise(1, seen((1.0, 0.0)), ORIGIN, 0.0), "stamp_s"),
])
def test_bad_input_names_the_field_and_leaves_the_tracker_unchanged(call, field):
    tracker = Tracker(TrackingSettings(confirm_hits=1))
    tracker.update([seen((1.0, 0.0))], ORIGIN, 1.0)
    (before,) = tracker.tracks
    with pytest.raises(InputError) as err:
        call(tracker)
    assert err.value.field == field
    (after,) = tracker.tracks
    assert after.hits == before.hits and after.last_update_s == before.last_update_s
    np.testing.assert_array_equal(after.position, before.position)
    assert tracker.update([seen((1.0, 0.0))], ORIGIN, 1.1)[0].hits == 2


def test_settings_of_another_type_are_refused():
    with pytest.raises(InputError) as err:
        Tracker(dataclasses.replace)  # type: ignore[arg-type]
    assert err.value.field == "settings"


# ------------------------------------------------------------------ the people the blind zone may take as standing

def test_person_footprints_cover_people_seen_now_and_confirmed_people_hidden_for_a_moment():
    """Updated this frame with two hits or more, or confirmed and coasting within max_age; the
    prediction's sigma is 0 for a person seen now and grows while a track coasts (0.1 s unseen:
    tau * sigma_v); a bag and a one-hit track give none."""
    tracker = Tracker(TrackingSettings())
    labels = frozenset({"person"})
    tracker.update([seen((3.0, 0.0)), seen((3.0, 2.0), label="bag")], ORIGIN, 0.0)
    assert tracker.person_footprints(ORIGIN, 0.0, 0.5, labels) == ()  # one hit: not yet
    tracker.update([seen((3.0, 0.0)), seen((3.0, 2.0), label="bag")], ORIGIN, DT)
    (fp,) = tracker.person_footprints(ORIGIN, DT, 0.5, labels)  # two hits, updated now: tentative but standing
    np.testing.assert_allclose(fp.position, [3.0, 0.0], atol=0.05)
    assert fp.radius_m == pytest.approx(0.3) and fp.sigma_m == 0.0  # seen now: no prediction error
    t = DT
    for _ in range(3):  # confirmed
        t += DT
        tracker.update([seen((3.0, 0.0))], ORIGIN, t)
    seen_sigma = tracker.person_footprints(ORIGIN, t, 0.5, labels)[0].sigma_m
    sigmas = []
    for _ in range(5):  # hidden behind someone: coasting 0.1 .. 0.5 s
        t += DT
        tracker.update([], ORIGIN, t)
        (fp,) = tracker.person_footprints(ORIGIN, t, 0.5, labels)
        sigmas.append(fp.sigma_m)
    assert seen_sigma == 0.0 < sigmas[0] and all(a < b for a, b in itertools.pairwise(sigmas))
    t += DT
    tracker.update([], ORIGIN, t)
    assert tracker.person_footprints(ORIGIN, t, 0.5, labels) == ()  # hidden longer than max_age: none
    moved = Pose2D(1.0, 0.0, math.pi / 2, Frame.ODOM)  # robot frame at another pose
    tracker2 = Tracker(TrackingSettings())
    for k in range(3):
        tracker2.update([seen((2.0, 0.0))], ORIGIN, k * DT)
    (fp,) = tracker2.person_footprints(moved, 2 * DT, 0.5, labels)
    np.testing.assert_allclose(fp.position, to_robot_frame(moved, np.array([2.0, 0.0])), atol=1e-6)
    with pytest.raises(InputError, match="max_age_s"):
        tracker2.person_footprints(ORIGIN, 2 * DT, -1.0, labels)


# ------------------------------------------------------------------ a point of the surface (an occluded sliver)

def test_a_surface_point_keeps_a_hidden_person_alive_and_corrected_but_changes_nothing_else():
    tracker = Tracker(TrackingSettings(delete_misses=5))
    still = (6.0, 0.3)
    for k in range(5):
        tracker.update([seen(still, source="lidar")], ORIGIN, DT * k)
    (before,) = tracker.tracks
    t = DT * 5
    for k in range(12):   # hidden for longer than delete_misses: only a sliver of its right side shows
        tracker.update([], ORIGIN, t + DT * k)
        tracker.update_surface(before.track_id, (6.05, 0.3), ORIGIN, t + DT * k, 0.15)
    (after,) = tracker.tracks
    assert after.track_id == before.track_id and after.misses == 0
    assert (after.label, after.hits, after.last_update_s, after.box_xyxy) == ("person", 5, before.last_update_s, None)
    assert after.point_indices.size == 0
    assert np.hypot(*(after.position - (6.05, 0.3))) < 0.02   # moved to the measured centre
    stamp = t + DT * 11
    (fp,) = tracker.person_footprints(ORIGIN, stamp, 0.5, frozenset({"person"}))
    psd = math.sqrt(np.linalg.eigvalsh(np.asarray(after.position_cov))[-1])
    assert fp.sigma_m == pytest.approx(psd) and 0.0 < fp.sigma_m <= 0.15   # the filter's own uncertainty
    assert tracker.scene(ORIGIN, stamp, 0.5) == ()   # no observation for 1.2 s: not in the scene
    tracker.update([], ORIGIN, stamp + DT)            # no surface point now: a plain coasting track, too old
    assert tracker.person_footprints(ORIGIN, stamp + DT, 0.5, frozenset({"person"})) == ()


def test_update_surface_refuses_an_unknown_track_and_a_bad_point():
    tracker = Tracker(TrackingSettings())
    walk(tracker, 3)
    with pytest.raises(InputError, match="track_id"):
        tracker.update_surface(99, (1.0, 0.0), ORIGIN, 0.3, 0.15)
    with pytest.raises(InputError, match="centre_xy"):
        tracker.update_surface(1, (math.nan, 0.0), ORIGIN, 0.3, 0.15)
