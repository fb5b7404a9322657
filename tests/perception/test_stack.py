"""The perception stage ``stack`` on simulated frames: people tracked from the camera and from the
LiDAR, their points registered, everything else (walls, boxes, bags) left to the reflex zone."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import pytest

pytest.importorskip("open3d")

from g2nav_safe.config import StackSettings, from_mapping
from g2nav_safe.errors import ConfigError, InputError
from g2nav_safe.perception import SensorFrame, make_perception
from g2nav_safe.perception.stack import CARRY_MAX_AGE_S, StackPerception
from g2nav_safe.sim.camera import Camera, CameraSpec
from g2nav_safe.sim.lidar import HIT_STATIC, Lidar, LidarSpec
from g2nav_safe.sim.shapes import DynamicShapes
from g2nav_safe.sim.world import Post, Segment, World
from g2nav_safe.types import Pose2D, Twist2D

DT_S = 0.1
ORIGIN = Pose2D(0.0, 0.0, 0.0)  # the robot stands at the odom origin: robot frame == odom frame
WALL = Segment((8.0, -4.0), (8.0, 4.0), 0.0, 2.5, "wall")
BOX = Post((3.0, -2.0), 0.3, 0.0, 0.6, "box")   # static: the world's, not a shape, so no camera box
WALL_AND_BOX = World((WALL,), (BOX,))


@dataclass(frozen=True)
class Mover:
    """A shape moving at a constant velocity (odom frame)."""

    start_xy: tuple[float, float]
    velocity_xy: tuple[float, float] = (0.0, 0.0)
    radius_m: float = 0.25
    z_m: tuple[float, float] = (0.0, 1.75)
    kind: str = "person"
    label: str = "person"

    def xy(self, t_s: float) -> np.ndarray:
        return np.asarray(self.start_xy) + t_s * np.asarray(self.velocity_xy)


BAG = Mover((4.0, -1.0), radius_m=0.15, z_m=(0.1, 0.55), kind="bag", label="bag")


class Scene:
    """Frames of a static robot at the origin watching ``movers`` in ``world`` with the simulator's sensors."""

    def __init__(self, movers: list[Mover], world: World = WALL_AND_BOX, *, seed: int = 0,
                 camera: CameraSpec | None = None, lidar: LidarSpec | None = None) -> None:
        rl, rc = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
        self.movers = movers
        self.world = world
        self.camera_spec = camera or CameraSpec()
        self.lidar = Lidar(lidar or LidarSpec(), rl)
        self.camera = Camera(self.camera_spec, rc)

    def shapes(self, t_s: float) -> DynamicShapes:
        m = self.movers
        return DynamicShapes(np.array([a.xy(t_s) for a in m]).reshape(-1, 2), np.array([a.radius_m for a in m]),
                             np.array([a.z_m for a in m]).reshape(-1, 2),
                             np.array([a.velocity_xy for a in m], dtype=float).reshape(-1, 2),
                             tuple(a.kind for a in m), tuple(a.label for a in m), np.arange(len(m)))

    def frame(self, k: int) -> tuple[SensorFrame, np.ndarray, tuple]:
        """Frame ``k`` (at ``k * DT_S``), the LiDAR hit ids of its points and the camera boxes."""
        t = k * DT_S
        shapes = self.shapes(t)
        scan = self.lidar.scan(self.world, ORIGIN, shapes)
        boxes = self.camera.observe(self.world, ORIGIN, shapes)
        frame = SensorFrame(t, scan.points_xyz, t, ORIGIN, Twist2D(0.0, 0.0), t, image_stamp_s=t,
                            detections=tuple(b.detection for b in boxes))
        return frame, scan.hit, boxes


def _stack(scene: Scene, **perception) -> StackPerception:
    settings = from_mapping(StackSettings, {"perception": perception}) if perception else StackSettings()
    return StackPerception(settings, detector="sim", camera=scene.camera_spec.model())


def _near(objects, xy, tol_m: float, label: str | None = None):
    best = [o for o in objects if np.hypot(*(o.position - xy)) <= tol_m and (label is None or o.label == label)]
    return min(best, key=lambda o: np.hypot(*(o.position - xy))) if best else None


def _body(frame: SensorFrame, hit: np.ndarray, shape: int) -> np.ndarray:
    """The shape's points above the ground clearance (what registration and the LiDAR detector see)."""
    return (hit == shape) & (frame.points_xyz[:, 2] >= 0.15)


def _static(frame: SensorFrame, hit: np.ndarray, near_xy, within_m: float) -> np.ndarray:
    p = frame.points_xyz
    return (hit == HIT_STATIC) & (np.hypot(p[:, 0] - near_xy[0], p[:, 1] - near_xy[1]) <= within_m)


def test_a_person_walking_toward_the_robot_is_tracked_and_registered_but_the_wall_and_a_box_are_not():
    walker = Mover((6.0, 0.3), (-1.0, 0.0))
    scene = Scene([walker])
    stack = _stack(scene)
    n_feet = n_feet_registered = 0
    for k in range(11):
        frame, hit, boxes = scene.frame(k)
        assert len(boxes) == 1 and boxes[0].label == "person"   # the camera sees them
        res = stack.perceive(frame)
        assert res.valid and res.traversable is None and res.stamp_s == frame.time_s
        assert res.cloud.points_xyz is frame.points_xyz or np.array_equal(res.cloud.points_xyz, frame.points_xyz)
        person = _near(res.objects, walker.xy(frame.time_s), 0.2, "person")
        if k < 2:
            assert person is None                       # tentative until the third hit
            assert not res.cloud.registered.any()       # and a tentative track registers nothing
            continue
        assert person is not None, (k, [(o.label, o.position) for o in res.objects])
        reg = res.cloud.registered
        body = _body(frame, hit, 0)
        assert reg[body].mean() >= 0.9, reg[body].mean()
        assert not reg[hit != 0].any()                  # only the person: no wall, box or ground point
        z = frame.points_xyz[:, 2]
        feet = (hit == 0) & (z > 0.04) & (z < 0.15)      # below the clusters: else the memory keeps them
        n_feet += int(feet.sum())
        n_feet_registered += int(reg[feet].sum())
        assert _static(frame, hit, (8.0, 0.0), 4.5).any() and _static(frame, hit, BOX.centre, 0.5).any()
    assert n_feet > 0 and n_feet_registered >= 0.9 * n_feet, (n_feet, n_feet_registered)
    assert person.velocity[0] < -0.5 and abs(person.velocity[1]) < 0.4, person.velocity
    assert person.box_xyxy is not None and "person" in person.tags
    # what the stage remembers of the frame: the camera observation and which detection it came from
    cams = [o for o in stack.last_observations if o.detection_index == 0]
    assert len(cams) == 1 and cams[0].source == "cluster"
    assert set(stack.timings_ms) == {"detect", "register", "lidar", "track", "mask", "total"}
    assert stack.timings_ms["total"] >= stack.timings_ms["register"] > 0.0


@pytest.mark.parametrize("lidar_fill", [True, False])
def test_a_person_beside_the_robot_is_tracked_from_the_lidar_only_with_lidar_fill(lidar_fill):
    beside = Mover((0.5, 2.0), (0.3, 0.0))    # 80 degrees left: outside the camera's 90 degrees
    scene = Scene([beside])
    stack = _stack(scene, lidar_fill=lidar_fill)
    for k in range(6):
        frame, hit, boxes = scene.frame(k)
        assert boxes == ()
        res = stack.perceive(frame)
    person = _near(res.objects, beside.xy(frame.time_s), 0.2, "person")
    body = _body(frame, hit, 0)
    if lidar_fill:
        assert person is not None and person.box_xyxy is None
        assert res.cloud.registered[body].mean() >= 0.9
        assert not res.cloud.registered[hit != 0].any()
        assert {o.source for o in stack.last_observations} == {"lidar"}
    else:
        assert person is None and res.objects == ()
        assert not res.cloud.registered.any()


def test_a_bag_is_tracked_but_its_points_stay_obstacles():
    scene = Scene([BAG])
    stack = _stack(scene)
    for k in range(5):
        frame, hit, boxes = scene.frame(k)
        assert [b.label for b in boxes] == ["bag"]
        res = stack.perceive(frame)
    bag = _near(res.objects, BAG.xy(0.0), 0.3)
    assert bag is not None and bag.label == "bag"
    assert (hit == 0).sum() >= 5 and not res.cloud.registered.any()


def test_a_wrong_depth_box_registers_the_background_and_reregister_moves_the_track_to_the_person():
    # a LiDAR well above the camera sees the wall over the person's head inside the person's box (about
    # 25 points); the camera attaches every box to the background's depth (the wall's)
    standing = Mover((4.0, 0.0))
    scene = Scene([standing], World((WALL,)), camera=CameraSpec(wrong_depth_prob=1.0),
                  lidar=LidarSpec(mount_height_m=1.6, vfov_deg=(-40.0, 40.0), n_elevations=60))
    stack = _stack(scene)
    for k in range(4):
        frame, _, boxes = scene.frame(k)
        assert boxes[0].wrong_depth and boxes[0].depth_m > 7.0
        res = stack.perceive(frame)
    assert res.valid
    cam = {tid: o for tid, o in stack.last_assignments.items() if o.detection_index == 0}
    assert len(cam) == 1
    (tid, obs), = cam.items()
    assert obs.source == "cluster" and abs(obs.position[0] - 8.0) < 0.6   # the wall, not the person
    # the LiDAR detector calls the wall structure: the wall's points are not registered as the person's
    wall = res.cloud.points_xyz[:, 0] > 7.5
    assert len(obs.point_indices) >= 5 and np.isin(obs.point_indices, np.flatnonzero(wall)).all()
    assert next(t for t in stack.tracker.tracks if t.track_id == tid).confirmed   # it would register
    assert not res.cloud.registered[wall].any()
    moved = stack.reregister(tid)
    assert moved is not None and moved.detection_index == 0 and moved.source == "cluster"
    assert np.hypot(*(moved.position - standing.xy(0.0))) < 0.3
    track = next(t for t in stack.tracker.tracks if t.track_id == tid)
    assert np.hypot(*(track.position - standing.xy(0.0))) < 0.3
    assert stack.last_assignments[tid] is moved
    # a track without a camera detection in the last frame is left as it is
    lidar_only = [t for t, o in stack.last_assignments.items() if o.detection_index < 0]
    for t in lidar_only:
        assert stack.reregister(t) is None
    assert stack.reregister(10_000) is None
    with pytest.raises(InputError, match="track_id"):
        stack.reregister("1")


def test_carry_keeps_the_mask_on_a_moving_person_between_runs_and_lets_it_go_when_stale():
    walker = Mover((6.0, 0.3), (-1.0, 0.0))
    scene = Scene([walker])
    stack = _stack(scene)
    for k in range(5):
        res = stack.perceive(scene.frame(k)[0])
    assert res.cloud.registered.any()
    last_t = 4 * DT_S
    for k in (5, 6, 7):                            # 0.1 to 0.3 s after the last run, the person walked on
        frame, hit, _ = scene.frame(k)
        carried = stack.carry(frame)
        assert carried.valid and carried.stamp_s == frame.time_s
        reg = carried.cloud.registered
        assert reg[_body(frame, hit, 0)].mean() >= 0.8
        assert not reg[hit == HIT_STATIC].any() and not reg[frame.points_xyz[:, 2] <= 0.04].any()
        person = _near(carried.objects, walker.xy(frame.time_s), 0.25, "person")
        assert person is not None and person.stamp_s == pytest.approx(last_t)
    k_stale = 5 + round(CARRY_MAX_AGE_S / DT_S)
    frame, _, _ = scene.frame(k_stale)
    assert not stack.carry(frame).cloud.registered.any()


def test_the_lidar_detector_alone_tracks_without_a_camera():
    scene = Scene([Mover((4.0, 0.0)), Mover((0.5, 2.0))])
    settings = from_mapping(StackSettings, {"perception": {"detector": "lidar", "camera": {"enabled": False}}})
    stack = StackPerception(settings)
    assert stack.camera is None and stack.registrar is None
    for k in range(4):
        frame, hit, _ = scene.frame(k)
        res = stack.perceive(frame)
    for i, m in enumerate(scene.movers):
        assert _near(res.objects, m.xy(frame.time_s), 0.2, "person") is not None
        assert res.cloud.registered[_body(frame, hit, i)].mean() >= 0.9


def test_a_camera_detector_without_a_camera_model_is_refused():
    settings = from_mapping(StackSettings, {"perception": {"camera": {"enabled": False}}})
    with pytest.raises(ConfigError, match=r"perception\.camera\.enabled"):
        StackPerception(settings, detector="sim")


def test_the_stack_is_registered_and_refuses_options_it_does_not_know():
    p = make_perception("stack", StackSettings(), rng=np.random.default_rng(0))
    assert isinstance(p, StackPerception) and p.name == "stack" and p.detector.name == "sim"
    with pytest.raises(InputError, match=r"options\.colour"):
        make_perception("stack", colour="red")
    with pytest.raises(ConfigError, match="perception.detector"):
        StackPerception(detector="no-such-detector")


def test_reset_forgets_the_tracks():
    scene = Scene([Mover((4.0, 0.0))])
    stack = _stack(scene)
    for k in range(4):
        res = stack.perceive(scene.frame(k)[0])
    assert res.objects
    stack.reset()
    assert stack.tracker.tracks == () and stack.last_observations == () and stack.last_assignments == {}
    again = stack.perceive(scene.frame(0)[0])   # time may start over after a reset
    assert again.valid and again.objects == () and not again.cloud.registered.any()


def test_non_finite_rows_are_left_out_and_the_mask_stays_aligned_with_the_cloud():
    walker = Mover((4.0, 0.3))
    scene = Scene([walker])
    stack = _stack(scene)
    for k in range(4):
        frame, hit, _ = scene.frame(k)
        pts = frame.points_xyz.copy()
        pts[::7] = np.nan
        res = stack.perceive(dataclasses.replace(frame, points_xyz=pts))
        assert res.valid
    assert res.cloud.points_xyz.shape == pts.shape and np.isnan(res.cloud.points_xyz[::7]).all()
    reg = res.cloud.registered
    assert not reg[::7].any()
    body = _body(frame, hit, 0)
    body[::7] = False
    assert reg[body].mean() >= 0.9 and not reg[hit != 0].any()


def test_without_the_lidar_detector_a_camera_cluster_registers_on_its_own():
    walker = Mover((5.0, 0.3))
    scene = Scene([walker])
    stack = _stack(scene, lidar_fill=False)
    assert stack.lidar is None
    for k in range(4):
        frame, hit, _ = scene.frame(k)
        res = stack.perceive(frame)
    assert _near(res.objects, walker.xy(0.0), 0.35, "person") is not None
    reg = res.cloud.registered
    assert reg[_body(frame, hit, 0)].mean() >= 0.5 and not reg[hit != 0].any()   # the shrunk crop's cluster
    assert {o.source for o in stack.last_observations} == {"cluster"}


def test_a_lidar_only_person_in_the_camera_view_is_tracked_but_not_registered():
    # the camera reports nothing (a miss, or a box sent elsewhere): in its view, the LiDAR alone registers nothing
    walker, beside = Mover((4.0, 0.3)), Mover((0.5, 2.0))
    scene = Scene([walker, beside])
    stack = _stack(scene)
    for k in range(5):
        frame, hit, _ = scene.frame(k)
        res = stack.perceive(dataclasses.replace(frame, detections=()))
    ahead = _near(res.objects, walker.xy(0.0), 0.2, "person")
    assert ahead is not None and ahead.box_xyxy is not None            # tracked, seen in the image's area
    assert not res.cloud.registered[hit == 0].any()
    assert res.cloud.registered[_body(frame, hit, 1)].mean() >= 0.9  # outside the view the LiDAR registers


@pytest.mark.parametrize(("gap_m", "reported"), [(0.1, 1), (0.6, 2)])
def test_two_tracks_of_one_object_are_reported_once_but_two_people_side_by_side_twice(gap_m, reported):
    from g2nav_safe.perception.types import Observation

    scene = Scene([])
    stack = _stack(scene)
    for k in range(4):   # the tracker holds two confirmed tracks: one object observed twice, or two people
        obs = [Observation(np.array([4.0, 0.3 + dy]), 0.25, "person", source="lidar") for dy in (0.0, gap_m)]
        stack.tracker.update(obs, ORIGIN, k * DT_S)
    assert sum(t.confirmed for t in stack.tracker.tracks) == 2
    objects = stack.carry(scene.frame(3)[0]).objects
    assert len(objects) == reported


def test_a_person_the_camera_saw_stays_registered_when_only_the_lidar_sees_them_in_the_view():
    walker = Mover((4.0, 0.3))
    scene = Scene([walker])
    stack = _stack(scene)
    for k in range(4):
        stack.perceive(scene.frame(k)[0])
    frame, hit, boxes = scene.frame(4)
    assert boxes
    res = stack.perceive(dataclasses.replace(frame, detections=()))   # occluded for the camera now
    assert {o.source for o in stack.last_observations} == {"lidar"}
    assert res.cloud.registered[_body(frame, hit, 0)].mean() >= 0.9


class _EagerBoxes:
    """The LiDAR detector behind a plain object: the stack cannot defer its image boxes (the reference path)."""

    name = "lidar"
    uses_points = True

    def __init__(self, detector) -> None:
        self.detector = detector

    def detect_points(self, points_xyz, stamp_s):
        return self.detector.detect_points(points_xyz, stamp_s)


def test_the_deferred_lidar_boxes_give_the_same_frames_as_the_detectors_own_boxes():
    # the stack asks for the image boxes of unexplained clusters only; the result must be the eager path's, exactly
    from g2nav_safe.perception.detectors.lidar import LidarDetector

    movers = [Mover((6.0, 0.3), (-1.0, 0.0)), Mover((0.5, 2.0)), Mover((-2.0, -1.0), (0.3, 0.0)), BAG,
              Mover((4.5, -1.5), (0.0, 0.5))]
    scene = Scene(movers, seed=3)
    fast, reference = _stack(scene), _stack(scene)
    assert isinstance(fast.lidar, LidarDetector)
    reference.lidar = _EagerBoxes(LidarDetector(reference.settings, camera=reference.camera))
    lidar_boxes = set()
    for k in range(12):
        frame, _, _ = scene.frame(k)
        if k in (6, 7):   # the camera misses everyone: LiDAR-only people in the view need their boxes
            frame = dataclasses.replace(frame, detections=())
        a, b = fast.perceive(frame), reference.perceive(frame)
        np.testing.assert_array_equal(a.cloud.registered, b.cloud.registered)
        assert [(o.object_id, o.label, o.box_xyxy, o.tags) for o in a.objects] == \
            [(o.object_id, o.label, o.box_xyxy, o.tags) for o in b.objects]
        for x, y in zip(a.objects, b.objects, strict=True):
            np.testing.assert_allclose(x.position, y.position, rtol=0.0, atol=1e-9)
            np.testing.assert_allclose(x.velocity, y.velocity, rtol=0.0, atol=1e-9)
        obs_a, obs_b = fast.last_observations, reference.last_observations
        assert [(o.source, o.label, o.box_xyxy, o.detection_index) for o in obs_a] == \
            [(o.source, o.label, o.box_xyxy, o.detection_index) for o in obs_b]
        for x, y in zip(obs_a, obs_b, strict=True):
            np.testing.assert_array_equal(x.point_indices, y.point_indices)
            np.testing.assert_allclose(x.position, y.position, rtol=0.0, atol=1e-9)
        lidar_boxes |= {o.box_xyxy is not None for o in obs_a if o.source == "lidar"}
    assert lidar_boxes == {True, False}   # LiDAR-only observations in the view (a box) and outside it (none)


# ---------------------------------------------------------------- occluded slivers

#: a walker 6 m away whose left side a walker 3 m away hides: the LiDAR sees a sliver of them (a "pole")
HIDDEN_XY = (6.0, 6.0 * float(np.tan(np.radians(3.2))))


@pytest.mark.parametrize("detector", ["lidar", "sim"])
def test_a_partly_hidden_person_vouches_their_clearance_but_is_never_registered_nor_a_person(detector):
    from g2nav_safe.memory.blind_zone import footprint_discs

    scene = Scene([Mover((3.0, 0.0)), Mover(HIDDEN_XY)], World(()))
    if detector == "lidar":
        stack = StackPerception(from_mapping(StackSettings, {"perception": {"detector": "lidar",
                                                                            "camera": {"enabled": False}}}))
    else:
        stack = _stack(scene)
    for k in range(5):
        frame, hit, _ = scene.frame(k)
        res = stack.perceive(frame)
        surface = [f for f in res.footprints if f.on_surface]
        assert len(surface) == 1 and np.hypot(*(surface[0].position - HIDDEN_XY)) <= 0.25 + 0.03
        assert not res.cloud.registered[hit == 1].any()      # the sliver's points stay obstacles
        assert _near(res.objects, HIDDEN_XY, 0.6, "person") is None
    bz = StackSettings().blind_zone
    centres, radii = footprint_discs(surface, bz.people_vouch_shrink_m, bz.people_vouch_max_radius_m,
                                     bz.people_vouch_clearance_m, bz.people_vouch_min_body_radius_m)
    # the clearance about a point of the surface, no body radius: inside the person's body + clearance disc
    assert radii == pytest.approx([bz.people_vouch_clearance_m - bz.people_vouch_shrink_m])
    assert np.hypot(*(centres[0] - HIDDEN_XY)) + radii[0] <= 0.25 + bz.people_vouch_clearance_m
    assert _near(res.objects, (3.0, 0.0), 0.2, "person") is not None   # the occluder is tracked as before


def test_a_post_behind_a_person_stays_an_obstacle_and_never_a_person():
    """A post of person height beside a nearer person's shadow cannot be told from a hidden person's
    sliver: it vouches its clearance and is not tracked (a sliver is no observation), but its points stay
    obstacles and no person is made of it."""
    post = Post((5.9, 0.55), 0.04, 0.0, 1.7, "post")
    scene = Scene([Mover((3.0, 0.0))], World((), (post,)))
    stack = StackPerception(from_mapping(StackSettings, {"perception": {"detector": "lidar",
                                                                        "camera": {"enabled": False}}}))
    for k in range(6):
        frame, hit, _ = scene.frame(k)
        res = stack.perceive(frame)
        near_post = _static(frame, hit, post.centre, 0.2)
        assert near_post.sum() >= 5 and not res.cloud.registered[near_post].any()
    assert _near(res.objects, (5.9, 0.55), 0.6) is None
    assert [t.label for t in stack.tracker.tracks] == ["person"]   # the occluder only


def test_footprint_discs_give_a_surface_point_the_clearance_alone():
    from g2nav_safe.memory.blind_zone import footprint_discs
    from g2nav_safe.perception.types import PersonFootprint

    fps = [PersonFootprint((2.0, 0.0), 0.0, 0.0, on_surface=True), PersonFootprint((3.0, 0.0), 0.05, 0.1, True),
           PersonFootprint((4.0, 0.0), 0.0, 0.0)]   # a centre footprint of radius 0 vouches for nothing
    centres, radii = footprint_discs(fps, shrink_m=0.05, max_radius_m=0.5, clearance_m=0.25, min_body_radius_m=0.25)
    assert centres.tolist() == [[2.0, 0.0], [3.0, 0.0]]
    assert radii == pytest.approx([0.2, 0.05])   # 0.25 - 0.05; 0.25 - 2 * 0.1


def test_a_tracked_person_hidden_but_for_a_sliver_keeps_their_track_and_vouches_yet_registers_nothing():
    settings = from_mapping(StackSettings, {"perception": {"detector": "lidar", "camera": {"enabled": False}}})
    stack = StackPerception(settings)
    alone, hidden = Scene([Mover(HIDDEN_XY)], World(())), Scene([Mover(HIDDEN_XY), Mover((3.0, 0.0))], World(()))
    for k in range(4):
        res = stack.perceive(alone.frame(k)[0])
    (person,) = [o for o in res.objects if o.label == "person"]
    for k in range(4, 4 + 2 * settings.perception.tracking.delete_misses):   # an occluder steps in
        frame, hit, _ = hidden.frame(k)
        res = stack.perceive(frame)
        _, slivers = stack.lidar.detect_with_slivers(frame.points_xyz, frame.time_s)
        assert len(slivers) == 1 and (hit[slivers[0].point_indices] == 0).all()
        assert not res.cloud.registered[slivers[0].point_indices].any()   # a sliver may be a pole
        if k >= 4 + 5:   # the carry of its last registration is over
            assert not res.cloud.registered[hit == 0].any()
    (track,) = [t for t in stack.tracker.tracks if t.track_id == person.object_id]
    assert track.label == "person" and track.misses == 0
    # its footprint is at its centre (corrected by the sliver), shrunk by the filter's uncertainty
    centred = [f for f in res.footprints if not f.on_surface and np.hypot(*(f.position - HIDDEN_XY)) < 0.15]
    assert len(centred) == 1 and 0.0 < centred[0].sigma_m <= 0.15
    assert _near(res.objects, HIDDEN_XY, 0.6) is None   # not an observation: out of the scene after 0.5 s
