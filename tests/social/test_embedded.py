"""The embedded geometric reasoner on hand-built requests: scores, leaders, depth and heading checks."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from g2nav_safe.config import StackSettings, from_mapping
from g2nav_safe.perception.camera_model import CameraModel
from g2nav_safe.social.backends.embedded import EmbeddedReasoner
from g2nav_safe.social.types import LEADER_SCORE, SCORE_MAX, SCORE_MIN, SocialBackend, SocialRequest
from g2nav_safe.types import TrackedObject

SETTINGS = StackSettings()
CAMERA = CameraModel.from_settings(SETTINGS.perception.camera)
PERSON_H = 1.7  # the registrar's prior height of a person [m]


def person(oid: int, xy, v=(0.0, 0.0), **kw) -> TrackedObject:
    return TrackedObject(oid, np.array(xy, float), np.array(v, float), 0.3, label="person", **kw)


def request(*objects, robot_v=(1.0, 0.0), goal=(10.0, 0.0), **kw) -> SocialRequest:
    return SocialRequest(stamp_s=2.0, objects=tuple(objects), robot_velocity=np.array(robot_v, float),
                         goal=None if goal is None else np.array(goal, float), **kw)


def assess(*objects, camera=None, settings=SETTINGS, **kw):
    return EmbeddedReasoner(settings, camera=camera).assess(request(*objects, **kw))


#: people scored by the time-to-collision formula up to 5, and capped at 3 unless head-on (the default)
UNCAPPED = from_mapping(StackSettings, {"social": {"embedded": {"person_max_score": 5.0}}})
CAPPED = from_mapping(StackSettings, {"social": {"embedded": {"person_max_score": 3.0}}})


def person_box(xy, radius=0.3, height=PERSON_H) -> tuple[float, float, float, float]:
    """The image box of a standing cylinder at ``xy`` (its near side's silhouette) [px]."""
    x, y = xy
    pts = np.array([[x - radius, y - radius, 0.0], [x - radius, y + radius, 0.0],
                    [x - radius, y - radius, height], [x - radius, y + radius, height]])
    uv, _ = CAMERA.project(pts)
    return (float(uv[:, 0].min()), float(uv[:, 1].min()), float(uv[:, 0].max()), float(uv[:, 1].max()))


# ---------------------------------------------------------------- scores


def test_a_person_walking_straight_at_the_robot_scores_5_a_crosser_is_capped_at_person_max_score():
    a = assess(person(1, (4.0, 0.0), (-1.2, 0.0)), settings=UNCAPPED).assessments[1]
    assert a.relevant and a.score == SCORE_MAX and "contact" in a.reason
    head_on = assess(person(1, (4.0, 0.0), (-1.2, 0.0)), settings=CAPPED).assessments[1]
    assert head_on.score == SCORE_MAX  # walking at the robot: not capped
    # crossing the path to meet the robot (contact in ~2 s): the formula's 5, capped at person_max_score
    crosser = person(1, (2.5, -2.5), (0.0, 1.2))
    assert assess(crosser, settings=UNCAPPED).assessments[1].score == SCORE_MAX
    assert assess(crosser, settings=CAPPED).assessments[1].score == 3.0
    bag = TrackedObject(2, np.array([4.0, 0.0]), np.array([-1.2, 0.0]), 0.2, label="bag")
    assert assess(bag).assessments[2].score == SCORE_MAX  # objects are not capped


def test_a_person_far_away_walking_away_is_not_relevant_and_scores_low():
    reply = assess(person(1, (7.0, 2.0), (1.5, 0.5)), person(2, (12.0, 0.0), (-1.0, 0.0)), robot_v=(0.5, 0.0))
    away, beyond = reply.assessments[1], reply.assessments[2]
    assert not away.relevant and away.score <= 1.0 and "away" in away.reason
    assert not beyond.relevant and beyond.score <= 1.0 and "beyond" in beyond.reason


def test_a_person_moving_away_scores_3_within_personal_space_2_nearby_and_0_only_when_far():
    # a person walking away keeps its personal space (>= 3); only a far one (person_far_m) is ignored
    reply = assess(person(1, (1.2, 0.9), (1.0, 0.6)), person(2, (2.5, 2.0), (1.0, 0.6)),
                   person(3, (4.0, 3.0), (1.0, 0.6)), robot_v=(0.5, 0.0))
    near, middle, far = reply.assessments[1], reply.assessments[2], reply.assessments[3]
    assert near.relevant and near.score == 3.0
    assert not middle.relevant and middle.score == 2.0 and "away" in middle.reason
    assert not far.relevant and far.score == 0.0


@pytest.mark.parametrize("xy, v, robot_v, why", [
    ((1.8, 0.4), (0.3, -1.0), (0.0, 0.0), "just ahead, crossing away from the path"),
    ((1.0, -1.4), (0.0, -0.9), (0.6, 0.0), "beside, walking off sideways"),
    ((6.0, 0.3), (-0.2, 0.0), (1.0, 0.0), "far ahead on the path, contact in 5 s"),
    ((7.0, -1.0), (-1.0, 0.2), (1.0, 0.0), "walking at the robot from 7 m"),
])
def test_a_person_on_a_collision_course_or_within_personal_space_never_scores_below_3(xy, v, robot_v, why):
    a = assess(person(1, xy, v), robot_v=robot_v).assessments[1]
    assert a.score >= 3.0 and a.relevant, why


@pytest.mark.parametrize("xy, v, robot_v", [
    ((2.0, 0.4), (0.3, -1.0), (0.0, 0.0)),   # crossing seed 0 at 7 s: the old rule scored it 0
    ((1.4, -1.6), (0.0, -0.9), (0.6, 0.0)),  # crossing seed 0 at 9 s: 0 too
    ((3.0, 2.5), (0.3, 0.5), (1.0, 0.0)),
])
def test_a_person_nearby_but_not_on_a_collision_course_scores_at_least_2(xy, v, robot_v):
    a = assess(person(1, xy, v), robot_v=robot_v).assessments[1]
    assert 2.0 <= a.score < 3.0


def test_a_nearer_contact_scores_higher_and_a_near_miss_lower_than_a_hit():
    reply = assess(person(1, (7.5, 0.0), (-0.3, 0.0)), person(2, (5.0, 0.0), (-0.3, 0.0)),
                   person(3, (5.0, 2.5), (-0.3, 0.0)), robot_v=(0.5, 0.0), settings=UNCAPPED)
    far, near, miss = (reply.assessments[i].score for i in (1, 2, 3))
    assert 1.0 <= far < near and miss < near


def test_walking_at_the_robot_scores_higher_than_crossing_at_the_same_place():
    # the same speed and the same closing speed; one heads at the robot, the other passes 2 m from it
    at = assess(person(1, (6.0, 3.0), (-0.6, -0.3)), robot_v=(0.0, 0.0)).assessments[1]
    across = assess(person(1, (6.0, 3.0), (-0.67, 0.0)), robot_v=(0.0, 0.0)).assessments[1]
    assert at.relevant and across.relevant and at.score > across.score + 0.5


def test_a_bag_beside_the_path_scores_at_least_4_a_person_there_does_not():
    bag = TrackedObject(7, np.array([4.0, 1.5]), np.zeros(2), 0.2, label="bag")
    reply = assess(bag, person(8, (4.0, -1.5)))
    assert reply.assessments[7].relevant and reply.assessments[7].score >= 4.0
    assert reply.assessments[8].score < 4.0


def test_an_object_away_from_the_path_or_behind_keeps_at_least_1():
    pole = TrackedObject(3, np.array([2.0, -6.0]), np.zeros(2), 0.15, label="pole")
    behind = TrackedObject(4, np.array([-5.0, -4.0]), np.zeros(2), 0.4, label="stroller")
    reply = assess(pole, behind)
    for oid in (3, 4):
        a = reply.assessments[oid]
        assert a.relevant and 1.0 <= a.score < 4.0


# ---------------------------------------------------------------- leaders


def test_a_person_ahead_walking_the_robots_way_at_its_speed_is_a_leader():
    a = assess(person(1, (3.0, 0.2), (1.0, 0.05))).assessments[1]
    assert a.score == LEADER_SCORE and a.relevant and a.reason.startswith("leader")


def test_the_same_person_walking_towards_the_robot_is_not_a_leader():
    a = assess(person(1, (3.0, 0.2), (-1.0, -0.05)), settings=UNCAPPED).assessments[1]
    assert a.score >= 4.0


@pytest.mark.parametrize("xy, v, why", [
    ((3.0, 0.2), (0.2, 0.0), "much slower than the robot"),
    ((3.0, 0.2), (0.5, 0.9), "crossing, not walking its way"),
    ((-3.0, 0.2), (1.0, 0.0), "behind the robot"),
    ((3.0, 3.5), (1.0, 0.0), "outside the corridor of the path"),
    ((7.5, 0.0), (1.0, 0.0), "beyond leader_max_range_m"),
    ((1.4, 0.0), (0.6, 0.0), "on a collision course (the robot closes in)"),
])
def test_a_person_is_not_a_leader_when(xy, v, why):
    assert assess(person(1, xy, v)).assessments[1].score != LEADER_SCORE, why


def _at(reasoner, stamp, *objects, **kw):
    return reasoner.assess(SocialRequest(stamp_s=stamp, objects=tuple(objects),
                                         robot_velocity=np.array(kw.get("robot_v", (1.0, 0.0)), float),
                                         goal=np.array((10.0, 0.0))))


def test_a_leader_whose_speed_reading_dips_stays_a_leader_a_fresh_reasoner_would_drop_it():
    r = EmbeddedReasoner(SETTINGS)
    assert _at(r, 1.0, person(1, (3.5, 0.2), (1.0, 0.0))).assessments[1].score == LEADER_SCORE
    dip = person(1, (3.5, 0.3), (0.45, 0.05))  # |0.45 - 1.0| > leader_speed_ratio: no new leader
    assert _at(r, 2.0, dip).assessments[1].score == LEADER_SCORE
    assert _at(EmbeddedReasoner(SETTINGS), 2.0, dip).assessments[1].score != LEADER_SCORE


def test_the_hold_ends_after_leader_hold_s_and_on_an_older_stamp():
    hold = SETTINGS.social.embedded.leader_hold_s
    dip = person(1, (3.5, 0.3), (0.45, 0.05))
    r = EmbeddedReasoner(SETTINGS)
    _at(r, 1.0, person(1, (3.5, 0.2), (1.0, 0.0)))
    assert _at(r, 1.0 + hold + 0.5, dip).assessments[1].score != LEADER_SCORE
    r2 = EmbeddedReasoner(SETTINGS)
    _at(r2, 5.0, person(1, (3.5, 0.2), (1.0, 0.0)))
    assert _at(r2, 1.0, dip).assessments[1].score != LEADER_SCORE  # a new episode: its clock starts again
    r3 = EmbeddedReasoner(SETTINGS)
    _at(r3, 1.0, person(1, (3.5, 0.2), (1.0, 0.0)))
    r3.reset()
    assert _at(r3, 2.0, dip).assessments[1].score != LEADER_SCORE


def test_a_held_leader_inside_the_following_gap_or_turning_at_the_robot_is_dropped():
    r = EmbeddedReasoner(SETTINGS)
    _at(r, 1.0, person(1, (3.5, 0.2), (1.0, 0.0)))
    close = _at(r, 2.0, person(1, (1.8, 0.2), (1.0, 0.0))).assessments[1]
    assert close.score >= 3.0  # within personal_space_m: never below person_near_score
    r = EmbeddedReasoner(SETTINGS)
    _at(r, 1.0, person(1, (3.5, 0.2), (1.0, 0.0)))
    assert _at(r, 2.0, person(1, (3.5, 0.2), (-1.0, 0.0))).assessments[1].score >= 3.0


def test_a_person_the_robot_catches_up_with_slowly_leads_a_fast_catch_up_does_not():
    slow = assess(person(1, (2.5, 0.1), (0.75, 0.0))).assessments[1]    # closing at 0.25 m/s, contact in 6 s
    fast = assess(person(1, (2.5, 0.1), (0.5, 0.0))).assessments[1]     # closing at 0.5 m/s
    assert slow.score == LEADER_SCORE
    assert fast.score >= 3.0 and "contact" in fast.reason


def test_one_leader_the_nearest_ahead_on_the_path():
    reply = assess(person(1, (5.0, 0.2), (1.0, 0.0)), person(2, (3.0, -0.3), (1.0, 0.0)))
    assert reply.assessments[2].score == LEADER_SCORE and reply.assessments[1].score != LEADER_SCORE
    many = from_mapping(StackSettings, {"social": {"embedded": {"leader_max_count": 2}}})
    both = assess(person(1, (5.0, 0.2), (1.0, 0.0)), person(2, (3.0, -0.3), (1.0, 0.0)), settings=many)
    assert {both.assessments[i].score for i in (1, 2)} == {LEADER_SCORE}


def test_a_standing_robot_takes_the_goal_direction_and_its_maximum_speed():
    goal_left = (0.0, 6.0)
    lead = assess(person(1, (0.5, 3.0), (0.0, 1.0)), robot_v=(0.0, 0.0), goal=goal_left).assessments[1]
    ahead = assess(person(1, (3.0, 0.0), (1.0, 0.0)), robot_v=(0.0, 0.0), goal=goal_left).assessments[1]
    assert lead.score == LEADER_SCORE and ahead.score != LEADER_SCORE


# ---------------------------------------------------------------- depth check


def test_a_box_at_the_wrong_registered_range_fails_the_depth_check_the_right_range_passes():
    true_xy = np.array([4.0, 0.5])
    box = person_box(true_xy)
    ray = (true_xy - CAMERA.position_robot[:2]) / np.linalg.norm(true_xy - CAMERA.position_robot[:2])
    behind_xy = true_xy + 3.0 * ray  # the background 3 m behind, on the same ray
    reply = assess(person(1, true_xy, box_xyxy=box), person(2, behind_xy, box_xyxy=box), camera=CAMERA)
    assert reply.assessments[1].depth_ok
    assert not reply.assessments[2].depth_ok and "depth" in reply.assessments[2].reason


def test_a_bag_hanging_above_the_ground_is_judged_by_its_own_prior_height():
    bag_h = 0.5  # the registrar's prior height of a bag
    xy = np.array([3.0, -0.4])
    box = person_box(xy, radius=0.2, height=bag_h)
    right = TrackedObject(1, xy, np.zeros(2), 0.2, label="bag", box_xyxy=box)
    wrong = TrackedObject(2, xy * 0.45, np.zeros(2), 0.2, label="bag", box_xyxy=box)  # registered in front
    reply = assess(right, wrong, camera=CAMERA)
    assert reply.assessments[1].depth_ok and not reply.assessments[2].depth_ok


def test_a_box_clipped_at_the_image_border_is_not_judged():
    x0, _, x1, _ = person_box((1.5, 0.0))
    clipped = (x0, 0.0, x1, float(CAMERA.height_px))  # a near person is cut at the top and bottom
    a = assess(person(1, (6.0, 0.0), box_xyxy=clipped), camera=CAMERA).assessments[1]
    assert a.depth_ok and "clipped" in a.reason


def test_a_label_without_a_prior_height_is_not_judged():
    box = person_box((4.0, 0.5))
    thing = TrackedObject(1, np.array([7.5, 0.9]), np.zeros(2), 0.3, label="sculpture", box_xyxy=box)
    a = assess(thing, camera=CAMERA).assessments[1]
    assert a.depth_ok and "no prior height" in a.reason
    assert not assess(person(1, (7.5, 0.9), box_xyxy=box), camera=CAMERA).assessments[1].depth_ok


def test_without_a_camera_depth_and_heading_are_not_judged():
    box = person_box((4.0, 0.5))
    a = assess(person(1, (9.0, 1.2), box_xyxy=box)).assessments[1]
    assert a.depth_ok and a.heading_ok


def test_the_requests_camera_takes_the_place_of_the_reasoners():
    box = person_box((4.0, 0.5))
    req = request(person(1, (7.5, 0.9), box_xyxy=box), camera=CAMERA)
    assert not EmbeddedReasoner(SETTINGS).assess(req).assessments[1].depth_ok


# ---------------------------------------------------------------- heading check


def _history(xy_now, v, dt=0.6, n=3):
    """Boxes of a person walking with ``v`` [m/s] over ``dt`` [s] up to now (robot standing)."""
    stamps = np.linspace(2.0 - dt, 2.0, n)
    return tuple((float(t), person_box(np.asarray(xy_now) - np.asarray(v) * (2.0 - t))) for t in stamps)


def test_a_track_velocity_opposite_to_the_box_motion_fails_the_heading_check():
    xy, v = (4.0, 0.0), (0.0, 1.0)  # walking to the robot's left: its box moves left in the image
    hist = {1: _history(xy, v), 2: _history(xy, v)}
    reply = assess(person(1, xy, v), person(2, xy, (0.0, -1.0)), robot_v=(0.0, 0.0), camera=CAMERA,
                   box_history=hist)
    assert reply.assessments[1].heading_ok
    assert not reply.assessments[2].heading_ok and "heading" in reply.assessments[2].reason


def test_the_robots_own_motion_is_taken_out_of_the_box_motion():
    # a standing person beside the path: the robot's forward motion alone moves its box outwards
    xy, robot_v = np.array([4.0, 1.0]), np.array([1.0, 0.0])
    stamps = np.linspace(1.4, 2.0, 3)
    hist = {1: tuple((float(t), person_box(xy + robot_v * (2.0 - t))) for t in stamps)}
    reply = assess(person(1, xy, (0.0, 0.0)), person(2, xy, (-1.0, -1.0)), robot_v=robot_v, camera=CAMERA,
                   box_history={1: hist[1], 2: hist[1]})
    assert reply.assessments[1].heading_ok and not reply.assessments[2].heading_ok


def test_a_box_clipped_at_the_border_is_read_only_along_the_free_axis():
    # a near person walking at the camera: its box is cut at the top, so the box centre moves down as
    # the bottom edge comes down, while the person's centre rises in the image
    def cut(box):
        return (box[0], max(box[1], 0.0), box[2], min(box[3], float(CAMERA.height_px)))
    xy, v = np.array([1.6, 0.0]), np.array([-1.0, 0.0])
    hist = {1: tuple((t, cut(person_box(xy - v * (2.0 - t)))) for t in (1.6, 1.8, 2.0))}
    assert hist[1][0][1][1] == 0.0  # cut at the top indeed
    a = assess(person(1, xy, v), robot_v=(0.0, 0.0), camera=CAMERA, box_history=hist).assessments[1]
    assert a.heading_ok


def test_a_box_that_barely_moves_is_not_judged():
    xy = (5.0, 0.0)
    still = {1: ((1.4, person_box(xy)), (2.0, person_box(xy)))}
    a = assess(person(1, xy, (0.0, 1.0)), robot_v=(0.0, 0.0), camera=CAMERA, box_history=still).assessments[1]
    assert a.heading_ok


def _noisy_history(xy_now, v, robot_v=(0.0, 0.0), n=6, dt=0.5, noise_px=2.0, seed=0):
    """``n`` boxes over ``dt`` [s] of a person walking with ``v`` (robot moving with ``robot_v``), each
    corner with Gaussian noise ``noise_px`` (the simulator's camera)."""
    rng = np.random.default_rng(seed)
    rel = np.asarray(v, float) - np.asarray(robot_v, float)
    out = []
    for t in np.linspace(2.0 - dt, 2.0, n):
        box = np.array(person_box(np.asarray(xy_now, float) - rel * (2.0 - t))) + rng.normal(0.0, noise_px, 4)
        out.append((float(t), tuple(float(b) for b in box)))
    return tuple(out)


def test_pixel_noise_on_slow_box_motion_raises_no_heading_alarm_over_many_draws():
    # people walking the robot's way or at it along the corridor: their boxes barely move sideways; the
    # old first-to-last test on 3 px called ~10 per episode wrong from the 2 px corner noise alone
    alarms = 0
    for seed in range(200):
        rng = np.random.default_rng(1000 + seed)
        xy = (rng.uniform(3.0, 9.0), rng.uniform(-1.5, 1.5))
        v = (rng.choice([-1.0, 1.0]) * rng.uniform(0.9, 1.4), rng.normal(0.0, 0.1))
        hist = {1: _noisy_history(xy, v, robot_v=(1.0, 0.0), seed=seed)}
        a = assess(person(1, xy, v), robot_v=(1.0, 0.0), camera=CAMERA, box_history=hist).assessments[1]
        alarms += not a.heading_ok
    assert alarms == 0


def test_a_flipped_sideways_velocity_is_caught_under_pixel_noise():
    caught = 0
    for seed in range(50):
        xy, v = (4.0, 0.5), (0.2, 1.0)
        hist = {1: _noisy_history(xy, v, seed=seed)}
        a = assess(person(1, xy, (-0.2, -1.0)), robot_v=(0.0, 0.0), camera=CAMERA, box_history=hist).assessments[1]
        caught += not a.heading_ok
    assert caught == 50


def test_a_track_standing_still_while_its_box_walks_sideways_fails_the_heading_check():
    xy, v = (4.0, 0.0), (0.0, 1.2)
    hist = {1: _noisy_history(xy, v), 2: _noisy_history(xy, (0.0, 0.0))}
    reply = assess(person(1, xy, (0.0, 0.0)), person(2, xy, (0.0, 0.0)), robot_v=(0.0, 0.0), camera=CAMERA,
                   box_history=hist)
    assert not reply.assessments[1].heading_ok and "projected velocity 0 px" in reply.assessments[1].reason
    assert reply.assessments[2].heading_ok


def test_one_jumping_box_does_not_turn_the_robust_fit():
    # the box moves left steadily (the track agrees); the newest box jumps far right: first-to-last
    # would read a rightward motion, the fit over all boxes still reads left
    xy, v = (4.0, 0.0), (0.0, 1.0)
    hist = list(_noisy_history(xy, v, noise_px=0.5))
    t, box = hist[-1]
    hist[-1] = (t, (box[0] + 120.0, box[1], box[2] + 120.0, box[3]))
    a = assess(person(1, xy, v), robot_v=(0.0, 0.0), camera=CAMERA, box_history={1: tuple(hist)}).assessments[1]
    assert a.heading_ok


def test_fewer_boxes_than_heading_min_boxes_are_not_judged():
    xy = (4.0, 0.0)
    hist = {1: _history(xy, (0.0, 1.0), n=2)}
    a = assess(person(1, xy, (0.0, -1.0)), robot_v=(0.0, 0.0), camera=CAMERA, box_history=hist).assessments[1]
    assert a.heading_ok
    hist3 = {1: _history(xy, (0.0, 1.0), n=3)}
    b = assess(person(1, xy, (0.0, -1.0)), robot_v=(0.0, 0.0), camera=CAMERA, box_history=hist3).assessments[1]
    assert not b.heading_ok


# ---------------------------------------------------------------- traversability, bad input, determinism


def test_the_ground_labels_are_the_configured_ones_the_camera_sees():
    labels = np.zeros((4, 4), dtype=np.int32)
    reply = assess(person(1, (3.0, 0.0)), labels=labels, label_names=("floor", "grass", "sky"))
    assert reply.traversable_labels == ("floor",) and reply.non_traversable_labels == ("grass",)
    blind = assess(person(1, (3.0, 0.0)))
    assert blind.traversable_labels == SETTINGS.social.traversable_labels
    assert blind.non_traversable_labels == SETTINGS.social.non_traversable_labels


def test_an_object_with_non_finite_values_is_rejected_by_name_and_the_others_assessed():
    bad = TrackedObject(5, np.array([np.nan, 1.0]), np.zeros(2))
    inf_v = TrackedObject(6, np.array([2.0, 1.0]), np.array([np.inf, 0.0]))
    reply = assess(person(1, (4.0, 0.0), (-1.0, 0.0)), bad, inf_v, person(1, (2.0, 0.0)), "not an object")
    assert reply.ok and set(reply.assessments) == {1}
    whats = {r.what: r.why for r in reply.rejected}
    assert "position" in whats["objects[1] (id 5)"] and "velocity" in whats["objects[2] (id 6)"]
    assert "repeated" in whats["objects[3] (id 1)"] and "objects[4]" in whats


def test_a_non_finite_robot_velocity_fails_the_reply_without_raising():
    reply = assess(person(1, (4.0, 0.0)), robot_v=(np.nan, 0.0))
    assert not reply.ok and "robot_velocity" in reply.error and not reply.assessments


def test_a_bad_goal_is_rejected_and_the_path_runs_along_the_heading():
    reply = assess(TrackedObject(7, np.array([4.0, 1.5]), np.zeros(2), 0.2, label="bag"), goal=(np.inf, 0.0))
    assert reply.ok and reply.assessments[7].score >= 4.0 and reply.rejected[0].what == "request.goal"


def test_the_reasoner_is_deterministic_and_order_independent():
    rng = np.random.default_rng(3)
    objs = [person(i, rng.uniform(-8, 8, 2), rng.uniform(-1.5, 1.5, 2)) for i in range(30)]
    first = EmbeddedReasoner(SETTINGS).assess(request(*objs))
    again = EmbeddedReasoner(SETTINGS).assess(request(*objs))
    shuffled = EmbeddedReasoner(SETTINGS).assess(request(*objs[::-1]))
    assert first.assessments == again.assessments == shuffled.assessments
    assert len({a.score for a in first.assessments.values()}) > 3  # not one score for everyone


def test_it_is_a_social_backend_with_no_nominal_latency():
    reasoner = EmbeddedReasoner(SETTINGS, camera=CAMERA)
    assert isinstance(reasoner, SocialBackend) and reasoner.name == "embedded" and reasoner.nominal_latency_s == 0.0
    assert reasoner.needs_images is False
    assert reasoner.assess(request(person(1, (3.0, 0.0)))).backend == "embedded"


def test_its_settings_shape_the_answer():
    wide = from_mapping(StackSettings, {"social": {"embedded": {"leader_angle_deg": 80.0}}})
    crossing = request(person(1, (3.0, 0.2), (0.5, 0.7)))
    assert EmbeddedReasoner(SETTINGS).assess(crossing).assessments[1].score != LEADER_SCORE
    assert EmbeddedReasoner(wide).assess(crossing).assessments[1].score == LEADER_SCORE


finite = st.floats(-20.0, 20.0, allow_nan=False)


@given(st.lists(st.tuples(finite, finite, st.floats(-3, 3), st.floats(-3, 3), st.floats(0.0, 2.0),
                          st.sampled_from(["person", "bag", "pole", "car", "unknown thing"])), max_size=12),
       st.tuples(st.floats(-2, 2), st.floats(-2, 2)))
def test_every_valid_object_gets_a_score_in_range(rows, robot_v):
    objs = [TrackedObject(i, np.array([x, y]), np.array([vx, vy]), r, label=lab,
                          box_xyxy=(600.0, 200.0, 680.0, 400.0)) for i, (x, y, vx, vy, r, lab) in enumerate(rows)]
    reply = EmbeddedReasoner(SETTINGS, camera=CAMERA).assess(request(*objs, robot_v=robot_v))
    assert reply.ok and set(reply.assessments) == set(range(len(rows)))
    assert all(SCORE_MIN <= a.score <= SCORE_MAX for a in reply.assessments.values())


def test_the_bench_figure_times_thirty_objects_with_every_check_running():
    from g2nav_safe import bench

    name, fn, target_s, _, runs = bench.social_case(8)
    assert name == "social: embedded reasoner, 30 objects" and target_s == 1e-3 and runs == 8
    reply = fn()
    assert reply.ok and len(reply.assessments) == 30 and reply.traversable_labels == ("floor",)
    wrong = {oid for oid, a in reply.assessments.items() if not a.depth_ok}
    assert wrong and all(oid % 5 == 1 for oid in wrong)  # only the ones registered 3 m too far


def test_on_the_simulators_camera_boxes_the_depth_check_finds_the_wrong_depths_nearby():
    """Boxes of the simulated camera (a third attached to the background's depth), registered where
    their depth puts them: within the relevant range every wrong depth is found and no right one."""
    from g2nav_safe.sim.camera import Camera, CameraSpec
    from g2nav_safe.sim.crowd import Crowd
    from g2nav_safe.sim.scenarios import build_scenario

    spec = CameraSpec(wrong_depth_prob=0.3)
    model = spec.model()
    reasoner = EmbeddedReasoner(SETTINGS, model)
    counts = {(True, True): 0, (True, False): 0, (False, True): 0, (False, False): 0}
    for name in ("corridor", "head-on-group", "swinging-bag", "crossing"):
        scenario = build_scenario(name, 0)
        crowd = Crowd(scenario.agents, scenario.world, rng=np.random.default_rng(0))
        camera = Camera(spec, np.random.default_rng(1))
        for k in range(0, 100, 10):
            shapes = crowd.shapes(0.1 * k)
            boxes = camera.observe(scenario.world, scenario.start, shapes)
            objs = []
            for i, b in enumerate(boxes):
                x0, y0, x1, y1 = b.box_xyxy
                xyz = model.point_at_depth(np.array([[0.5 * (x0 + x1), 0.5 * (y0 + y1)]]), b.depth_m)[0]
                objs.append(TrackedObject(i, xyz[:2], np.zeros(2), float(shapes.radius_m[b.shape_index]),
                                          label=b.label, box_xyxy=b.box_xyxy))
            reply = reasoner.assess(SocialRequest(0.1 * k, tuple(objs)))
            start = np.array([scenario.start.x, scenario.start.y])
            for i, b in enumerate(boxes):
                if np.hypot(*(shapes.xy[b.shape_index] - start)) <= SETTINGS.social.embedded.relevant_range_m:
                    counts[(b.wrong_depth, not reply.assessments[i].depth_ok)] += 1
    assert counts[(True, True)] >= 10  # the scenes had wrong depths to find
    assert counts[(True, False)] == 0 and counts[(False, True)] == 0, counts


any_number = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6))
any_box = st.one_of(st.none(), st.tuples(any_number, any_number, any_number, any_number))
any_history = st.one_of(st.just(()), st.lists(st.tuples(any_number, any_box), max_size=4).map(tuple),
                        st.just(("garbage",)), st.just(((1.0, "abcd"), (2.0, (1, 2, 3, 4)))))


@given(st.lists(st.tuples(any_box, any_history), min_size=1, max_size=6))
def test_any_boxes_and_box_histories_are_judged_or_skipped_never_a_failure(rows):
    objs = [person(i, (3.0 + i, 0.5 * i), (-0.5, 0.2), box_xyxy=box) for i, (box, _) in enumerate(rows)]
    hist = {i: h for i, (_, h) in enumerate(rows)}
    reply = EmbeddedReasoner(SETTINGS, camera=CAMERA).assess(request(*objs, box_history=hist))
    assert reply.ok and set(reply.assessments) == set(range(len(rows)))
