"""The ``lidar`` detector on synthetic scenes: what it reports, where, and which input points."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from g2nav_safe.config import CameraSettings, LidarDetectorSettings, StackSettings
from g2nav_safe.errors import InputError
from g2nav_safe.perception.camera_model import CameraModel
from g2nav_safe.perception.detectors.lidar import (
    ClusterShape,
    LidarDetector,
    bench_lidar_case,
    classify_cluster,
    person_points,
    weighted_dbscan,
)


def _box_faces(cx, cy, lx, ly, height_m, rng, n=1500, z0=0.0, visible_only=True):
    """Surface points of the vertical faces of an axis-aligned box [m] (only those facing the origin)."""
    faces = []  # (outward normal, centre, half extent along the face)
    for sx in (-1.0, 1.0):
        faces.append((np.array([sx, 0.0]), np.array([cx + sx * lx / 2, cy]), np.array([0.0, ly / 2])))
    for sy in (-1.0, 1.0):
        faces.append((np.array([0.0, sy]), np.array([cx, cy + sy * ly / 2]), np.array([lx / 2, 0.0])))
    if visible_only:
        faces = [f for f in faces if f[0] @ (-f[1]) > 0.0]
    out = []
    for _, centre, half in faces:
        t = rng.uniform(-1.0, 1.0, n // len(faces))
        xy = centre + t[:, None] * half
        out.append(np.column_stack([xy, rng.uniform(z0, z0 + height_m, len(t))]))
    return np.vstack(out)


def _ground(rng, n=4000, noise=0.01):
    return np.column_stack([rng.uniform(-15, 15, n), rng.uniform(-15, 15, n), rng.normal(0.0, noise, n)])


@pytest.fixture
def rng():
    return np.random.default_rng(7)


@pytest.fixture
def detector():
    return LidarDetector()


def test_a_person_seen_from_one_side_is_a_person_at_its_centre(detector, rng):
    person = person_points(4.0, 1.5, rng, visible_only=True)
    obs = detector.detect_points(np.vstack([_ground(rng), person]), 0.0)
    assert len(obs) == 1
    o = obs[0]
    assert o.label == "person" and o.source == "lidar"
    # the median of the visible half lies ~0.18 m in front of the centre; the detector corrects for it
    assert np.hypot(*(o.position - [4.0, 1.5])) < 0.1
    assert 0.15 < o.radius_m < 0.4
    assert 1.5 < o.height_m <= 1.75 and 0.0 < o.confidence <= 1.0


def test_a_full_cylinder_person_is_placed_at_its_centre_too(detector, rng):
    obs = detector.detect_points(person_points(-3.0, 2.0, rng, visible_only=False), 0.0)
    assert [o.label for o in obs] == ["person"]
    assert np.hypot(*(obs[0].position - [-3.0, 2.0])) < 0.1


def test_a_wall_is_structure_and_not_reported(detector, rng):
    wall = _box_faces(5.0, 0.0, 0.1, 8.0, 2.5, rng, n=3000)
    assert detector.detect_points(np.vstack([_ground(rng), wall]), 0.0) == ()


def test_a_wall_beside_a_person_leaves_only_the_person(detector, rng):
    wall = _box_faces(6.0, 0.0, 0.1, 8.0, 2.5, rng, n=3000)
    person = person_points(3.0, -1.0, rng)
    obs = detector.detect_points(np.vstack([wall, person]), 0.0)
    assert [o.label for o in obs] == ["person"]


@pytest.mark.parametrize("cx, cy, lx, ly", [(8.0, 3.0, 4.5, 1.8), (8.0, -4.0, 1.8, 4.5),
                                            (0.0, 6.0, 4.5, 1.8)])
def test_a_car_box_is_a_car_near_its_centre(detector, rng, cx, cy, lx, ly):
    car = _box_faces(cx, cy, lx, ly, 1.5, rng)
    obs = detector.detect_points(np.vstack([_ground(rng), car]), 0.0)
    assert [o.label for o in obs] == ["car"]
    assert np.hypot(*(obs[0].position - [cx, cy])) < 0.5
    assert obs[0].radius_m > 1.5


def test_a_car_seen_from_behind_by_a_roof_sensor_is_a_car(detector, rng):
    rear = _box_faces(10.0, 0.5, 4.5, 1.8, 1.5, rng, n=600)
    roof = np.column_stack([rng.uniform(7.75, 9.5, 600), rng.uniform(-0.4, 1.4, 600), np.full(600, 1.5)])
    obs = detector.detect_points(np.vstack([_ground(rng), rear, roof]), 0.0)
    assert [o.label for o in obs] == ["car"]


def test_a_bag_is_a_bag(detector, rng):
    bag = _box_faces(2.0, -0.5, 0.4, 0.3, 0.55, rng, n=400)
    obs = detector.detect_points(np.vstack([_ground(rng), bag]), 0.0)
    assert [o.label for o in obs] == ["bag"]
    assert np.hypot(*(obs[0].position - [2.0, -0.5])) < 0.15
    assert obs[0].height_m < 0.6


def test_a_pole_is_a_pole_and_a_table_is_not_reported(detector, rng):
    pole = person_points(3.0, 3.0, rng, n=300, radius_m=0.05, height_m=3.0)
    table = _box_faces(-3.0, 0.0, 1.2, 1.2, 0.6, rng, n=800, z0=0.15)
    obs = detector.detect_points(np.vstack([_ground(rng), pole, table]), 0.0)
    assert [o.label for o in obs] == ["pole"]
    assert np.hypot(*(obs[0].position - [3.0, 3.0])) < 0.1


@pytest.mark.parametrize("points", [np.zeros((0, 3)), "ground", "flat ground"])
def test_an_empty_or_all_ground_cloud_gives_nothing(detector, rng, points):
    if isinstance(points, str):
        points = _ground(rng, 20000) if points == "ground" else _ground(rng, 5000, noise=0.0)
    assert detector.detect_points(points, 0.0) == ()


def test_points_above_the_band_or_out_of_range_are_ignored(rng):
    det = LidarDetector(LidarDetectorSettings(max_range_m=10.0))
    far = person_points(12.0, 0.0, rng)
    overhead = person_points(2.0, 0.0, rng) + [0.0, 0.0, 2.5]  # a sign above head height
    assert det.detect_points(np.vstack([far, overhead]), 0.0) == ()


@pytest.mark.parametrize("voxel_m", [0.0, 0.05, 0.2])
def test_point_indices_index_the_input_cloud(rng, voxel_m):
    det = LidarDetector(LidarDetectorSettings(voxel_m=voxel_m))
    person = person_points(3.0, 0.0, rng)
    cloud = np.vstack([_ground(rng), person, _box_faces(6.0, 4.0, 0.3, 0.3, 0.6, rng, n=300)])
    perm = rng.permutation(len(cloud))
    shuffled = cloud[perm]
    is_person = np.zeros(len(cloud), bool)
    is_person[len(cloud) - 300 - len(person):len(cloud) - 300] = True
    is_person = is_person[perm]
    obs = det.detect_points(shuffled, 0.0)
    people = [o for o in obs if o.label == "person"]
    assert len(people) == 1
    idx = people[0].point_indices
    assert idx.dtype == np.intp and len(np.unique(idx)) == len(idx)
    assert is_person[idx].all()  # every index is one of the person's rows of the INPUT cloud
    in_band = is_person & (shuffled[:, 2] >= 0.15)
    assert set(idx) == set(np.flatnonzero(in_band))  # and all of its points in the height band


def test_voxels_change_the_timing_not_the_answer(rng):
    cloud = bench_lidar_case(20000, seed=3)
    with_vox = LidarDetector(LidarDetectorSettings(voxel_m=0.05)).detect_points(cloud, 0.0)
    without = LidarDetector(LidarDetectorSettings(voxel_m=0.0)).detect_points(cloud, 0.0)
    assert [o.label for o in with_vox] == [o.label for o in without] == ["person"] * 6
    for a, b in zip(with_vox, without):
        assert np.hypot(*(a.position - b.position)) < 0.05


def test_bench_case_has_six_people_among_corridor_walls(detector):
    cloud = bench_lidar_case()
    assert cloud.shape == (20000, 3)
    obs = detector.detect_points(cloud, 0.0)
    truth = np.array([(2.0, 0.5), (3.5, -1.0), (5.0, 1.2), (-2.5, 0.0), (-4.0, -1.3), (7.0, 0.3)])
    assert [o.label for o in obs] == ["person"] * 6
    got = np.array([o.position for o in obs])
    err = np.min(np.hypot(*(got[:, None, :] - truth[None]).transpose(2, 0, 1)), axis=1)
    assert err.max() < 0.1


def test_two_legs_in_a_flat_scan_are_one_person_and_a_straight_piece_is_not(detector, rng):
    def leg(x, y):
        return person_points(x, y, rng, n=12, radius_m=0.06, height_m=0.0)[:, :2]

    legs = np.vstack([leg(2.0, 0.15), leg(2.1, -0.15)])
    straight = np.column_stack([np.full(40, 3.5), np.linspace(1.0, 1.5, 40)])
    scan = np.column_stack([np.vstack([legs, straight]), np.full(len(legs) + 40, 0.3)])
    obs = detector.detect_points(scan, 0.0)
    assert [o.label for o in obs] == ["person"]
    assert obs[0].height_m is None
    assert np.hypot(*(obs[0].position - [2.05, 0.0])) < 0.1
    assert set(obs[0].point_indices) == set(range(len(legs)))


def _scan(bearings, ranges, height_m=0.3):
    xy = ranges[:, None] * np.column_stack([np.cos(bearings), np.sin(bearings)])
    return np.column_stack([xy, np.full(len(ranges), height_m)])


@pytest.mark.parametrize("occluders", [True, False])
def test_a_piece_of_wall_between_two_shadows_is_not_a_person(detector, rng, occluders):
    bearings = np.arange(-0.5, 0.5, 0.006)
    ranges = 4.0 + rng.uniform(-0.05, 0.05, len(bearings))  # a jagged wall 4 m away
    sides = (np.abs(bearings) > 0.07) & (np.abs(bearings) < 0.16)  # 0.36 m gaps in the wall: > eps
    # two people 2.5 m away (0.35 m apart) hide the wall on both sides of its middle 0.56 m; or the
    # wall is broken there
    legs = 2.5 + 0.06 * np.abs(np.sin((np.abs(bearings[sides]) - 0.07) / 0.09 * np.pi))
    ranges[sides] = legs if occluders else 9.0
    obs = detector.detect_points(_scan(bearings, ranges), 0.0)
    middle = [o for o in obs if abs(o.position[0] - 4.0) < 0.3 and abs(o.position[1]) < 0.3]
    if occluders:
        assert middle == []
        assert len([o for o in obs if abs(o.position[0] - 2.5) < 0.3]) == 2  # the people are reported
    else:
        assert [o.label for o in middle] == ["person"]  # alone, the piece is the size of legs


def test_flat_clouds_score_lower_than_clouds_with_height():
    three_d = classify_cluster(ClusterShape(0.4, 0.2, 1.7, 200))
    flat = classify_cluster(ClusterShape(0.4, 0.2, None, 200))
    assert three_d[0] == flat[0] == "person"
    assert flat[1] < three_d[1]


def test_sparse_clusters_score_lower():
    dense = classify_cluster(ClusterShape(0.5, 0.3, 1.7, 100), min_points=5)
    sparse = classify_cluster(ClusterShape(0.5, 0.3, 1.7, 6), min_points=5)
    assert sparse[1] < dense[1]


def test_a_camera_gives_the_image_box_of_a_cluster_in_view_and_none_behind(rng):
    camera = CameraModel.from_settings(CameraSettings())
    det = LidarDetector(StackSettings(), camera=camera)
    ahead, behind = person_points(5.0, 0.0, rng), person_points(-4.0, 0.0, rng)
    obs = {round(float(o.position[0])): o for o in det.detect_points(np.vstack([ahead, behind]), 0.0)}
    assert obs[-4].box_xyxy is None
    x0, y0, x1, y1 = obs[5].box_xyxy
    uv, _ = camera.project(np.array([[5.0, 0.0, 0.0], [5.0, 0.0, 1.75]]))
    # the box spans the person from the feet (ground footprint) to the head, around its centre column
    assert x0 < uv[0, 0] < x1
    assert y0 == pytest.approx(uv[1, 1], abs=15.0) and y1 == pytest.approx(uv[0, 1], abs=15.0)
    w = camera.K[0, 0] * 0.5 / 5.0
    assert (x1 - x0) == pytest.approx(w, rel=0.3)


def test_boxes_asked_for_later_are_the_boxes_the_detector_gives(rng):
    # the stack defers the image boxes (boxes=False, then image_box for the clusters it keeps): same boxes exactly
    camera = CameraModel.from_settings(CameraSettings())
    det = LidarDetector(StackSettings(), camera=camera)
    pts = np.vstack([_ground(rng), person_points(5.0, 0.5, rng), person_points(-4.0, 0.0, rng),
                     person_points(3.0, -1.5, rng), _box_faces(6.0, 3.0, 0.4, 0.4, 0.5, rng, n=400)])
    eager, deferred = det.detect_points(pts, 0.0), det.detect_points(pts, 0.0, boxes=False)
    assert len(eager) == len(deferred) >= 4
    assert all(o.box_xyxy is None for o in deferred)
    assert [o.box_xyxy for o in eager] == [det.image_box(pts[o.point_indices]) for o in deferred]
    assert sum(o.box_xyxy is not None for o in eager) >= 2 and any(o.box_xyxy is None for o in eager)
    for a, b in zip(eager, deferred, strict=True):
        np.testing.assert_array_equal(a.position, b.position)
        np.testing.assert_array_equal(a.point_indices, b.point_indices)
        assert (a.label, a.radius_m, a.confidence, a.height_m) == (b.label, b.radius_m, b.confidence, b.height_m)
    assert LidarDetector(StackSettings()).image_box(pts[:10]) is None   # no camera model, no box


@pytest.mark.parametrize("points, what", [(np.zeros((5, 2)), "shape (5, 2)"),
                                          (np.array([[1.0, 2.0, math.nan]]), "1 of 1 rows")])
def test_a_malformed_cloud_is_refused_naming_the_field(detector, points, what):
    with pytest.raises(InputError) as err:
        detector.detect_points(points, 0.0)
    assert err.value.field == "points_xyz" and what in str(err.value)


def test_the_detector_refuses_settings_of_the_wrong_kind():
    with pytest.raises(InputError, match="settings"):
        LidarDetector(StackSettings().perception.tracking)


def _same_partition(a, b):
    """Whether two label arrays split the rows the same way (up to renumbering; noise must match)."""
    if not ((a < 0) == (b < 0)).all():
        return False
    pairs = set(zip(a[a >= 0].tolist(), b[b >= 0].tolist()))
    return len(pairs) == len(set(a[a >= 0].tolist())) == len(set(b[b >= 0].tolist()))


def test_weighted_dbscan_on_unit_weights_matches_open3d(rng):
    o3d = pytest.importorskip("open3d")
    blobs = [rng.normal(c, 0.08, (40, 2)) for c in ((0, 0), (2, 0), (0, 3))]
    xy = np.vstack(blobs + [rng.uniform(-5, 5, (30, 2))])  # three blobs and scattered noise
    ours = weighted_dbscan(xy, np.ones(len(xy), int), 0.3, 4)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.column_stack([xy, np.zeros(len(xy))])))
    theirs = np.asarray(cloud.cluster_dbscan(0.3, 4, False))
    core_like = np.zeros(len(xy), bool)
    core_like[:120] = True  # the blobs' points are core or border of one blob: no ambiguity there
    assert _same_partition(ours[core_like], theirs[core_like])
    assert ((ours[120:] < 0) == (theirs[120:] < 0)).all()
    assert len(set(ours[:120].tolist())) == 3


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 400), degree=st.floats(0.0, 3.0))
def test_the_component_roots_are_scipys_components_named_by_their_smallest_node(seed, n, degree):
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    from g2nav_safe.perception.detectors.lidar import _component_roots

    rng = np.random.default_rng(seed)
    m = int(degree * n)
    a, b = rng.integers(0, n, m), rng.integers(0, n, m)
    roots = _component_roots(n, a, b)
    _, comp = connected_components(csr_matrix((np.ones(m), (a, b)), shape=(n, n)), directed=False)
    # the same partition, in the same order (scipy numbers its components by their smallest node)
    np.testing.assert_array_equal(np.unique(roots, return_inverse=True)[1], comp)
    assert (roots <= np.arange(n)).all() and (roots[roots] == roots).all()


def test_weighted_dbscan_gives_the_labels_of_the_sparse_graph_components_on_a_frame():
    # the union-find replaced scipy's connected_components: the frame's labels must not move
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    pts = bench_lidar_case(20000, seed=4)
    xy = pts[(pts[:, 2] >= 0.15) & (pts[:, 2] <= 2.3), :2]   # the detector's height band: no ground, no ceiling
    detector = LidarDetector()
    centres, _, counts = detector._voxels(xy)
    eps, min_points = 0.3, 4
    ours = weighted_dbscan(centres, counts, eps, min_points)
    # the former implementation, verbatim but for the graph
    n, w = len(centres), counts.astype(float)
    pairs = cKDTree(centres).query_pairs(eps, output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    core = w + np.bincount(i, w[j], n) + np.bincount(j, w[i], n) >= min_points
    both = core[i] & core[j]
    _, comp = connected_components(csr_matrix((np.ones(int(both.sum())), (i[both], j[both])), shape=(n, n)),
                                   directed=False)
    ref = np.where(core, comp, -1).astype(np.intp)
    border = core[i] & ~core[j]
    ref[j[border]] = comp[i[border]]
    border = core[j] & ~core[i]
    ref[i[border]] = comp[j[border]]
    _, ref[ref >= 0] = np.unique(ref[ref >= 0], return_inverse=True)
    np.testing.assert_array_equal(ours, ref)
    assert ours.max() >= 5   # the corridor's people and walls: several clusters


def test_a_weight_counts_as_that_many_points(rng):
    # two voxels of 3 points each, 0.1 m apart: core as 6 points, noise as 2 unit points
    xy = np.array([[0.0, 0.0], [0.1, 0.0]])
    assert (weighted_dbscan(xy, np.array([3, 3]), 0.3, 4) == 0).all()
    assert (weighted_dbscan(xy, np.array([1, 1]), 0.3, 4) == -1).all()
    assert weighted_dbscan(np.zeros((0, 2)), np.zeros(0, int), 0.3, 4).shape == (0,)


@settings(max_examples=30)
@given(seed=st.integers(0, 10_000), n_people=st.integers(0, 5), voxel_m=st.sampled_from([0.0, 0.05, 0.1]))
def test_point_indices_are_disjoint_in_band_and_in_range(seed, n_people, voxel_m):
    rng = np.random.default_rng(seed)
    s = LidarDetectorSettings(voxel_m=voxel_m, max_range_m=12.0)
    spots = rng.uniform(-14.0, 14.0, (n_people, 2))
    cloud = np.vstack([_ground(rng, 2000)] + [person_points(x, y, rng, n=120) for x, y in spots])
    obs = LidarDetector(s).detect_points(cloud, 0.0)
    seen = np.concatenate([o.point_indices for o in obs]) if obs else np.zeros(0, np.intp)
    assert len(np.unique(seen)) == len(seen)  # no point in two observations
    if len(seen):
        assert seen.min() >= 0 and seen.max() < len(cloud)
        z = cloud[seen, 2]
        assert ((z >= s.min_height_m) & (z <= s.max_height_m)).all()
        assert (np.hypot(cloud[seen, 0], cloud[seen, 1]) <= s.max_range_m).all()
    dist = np.hypot(spots[:, 0], spots[:, 1])
    apart = all(np.hypot(*(a - b)) > 1.0 for i, a in enumerate(spots) for b in spots[i + 1:])
    clear = (np.abs(dist - s.max_range_m) > 0.5).all()  # none cut by the range limit
    if apart and clear:  # people in range and apart are each reported, as people
        assert sum(o.label == "person" for o in obs) == int((dist < s.max_range_m).sum())


@pytest.mark.parametrize("gap_m", [0.0, 0.15, 0.28])
@pytest.mark.parametrize("n_people", [2, 3])
def test_people_side_by_side_in_one_cluster_are_each_a_person(detector, rng, gap_m, n_people):
    # surfaces closer than cluster_eps_m (0.3): DBSCAN merges them into one cluster wider than a person
    centres = [(3.0, (i - (n_people - 1) / 2) * (0.5 + gap_m)) for i in range(n_people)]
    cloud = np.vstack([_ground(rng)] + [person_points(x, y, rng) for x, y in centres])
    obs = detector.detect_points(cloud, 0.0)
    assert [o.label for o in obs] == ["person"] * n_people
    for c in centres:
        assert min(np.hypot(*(o.position - c)) for o in obs) < 0.15
    seen = np.concatenate([o.point_indices for o in obs])
    assert len(np.unique(seen)) == len(seen)
    assert (np.abs(cloud[seen, 2]) > 0.1).all()  # person points, no ground


def test_a_low_wall_of_person_height_is_not_split_into_people(detector, rng):
    # 1.8 m high, 2 m long: as wide as a row of people, but a line (no arcs)
    wall = _box_faces(3.0, 0.0, 0.05, 2.0, 1.8, rng, n=3000)
    assert detector.detect_points(np.vstack([_ground(rng), wall]), 0.0) == ()


def test_a_person_beside_a_bag_is_not_split(detector, rng):
    # a person and a bag next to each other: the bag part is not a person, so the cluster is left whole
    bag = person_points(3.0, -0.55, rng, radius_m=0.2, height_m=0.6)
    obs = detector.detect_points(np.vstack([person_points(3.0, 0.0, rng), bag]), 0.0)
    assert sum(o.label == "person" for o in obs) <= 1


@pytest.mark.parametrize("gap_m", [0.05, 0.25])
def test_people_against_a_tall_wall_are_peeled_off_it(detector, rng, gap_m):
    # a 3 m wall along y = 2; people closer to it than cluster_eps_m merge with it into one structure
    wall = _box_faces(0.0, 2.0, 20.0, 0.05, 3.0, rng, n=6000)
    centres = [(2.0, 1.975 - 0.25 - gap_m), (4.0, 1.975 - 0.25 - gap_m)]
    cloud = np.vstack([_ground(rng), wall] + [person_points(x, y, rng) for x, y in centres])
    obs = detector.detect_points(cloud, 0.0)
    assert [o.label for o in obs] == ["person", "person"]
    for c in centres:  # the side against the wall stays with it: the centre moves off the wall a little
        assert min(np.hypot(*(o.position - c)) for o in obs) < 0.2
    seen = np.concatenate([o.point_indices for o in obs])
    assert (cloud[seen, 1] < 1.9).all()  # no wall point is a person's


@pytest.mark.parametrize("distance_m, length_m", [(1.0, 6.0), (1.25, 12.0)])
def test_a_wall_seen_only_low_near_the_sensor_is_still_not_reported(detector, rng, distance_m, length_m):
    # beside the sensor its beams (mount 0.45 m, top beam 52 deg) reach only part of the wall's height,
    # lower than a person there; 2 cm range noise makes the wall 8 cm thick (the corridor's wall)
    wall = _box_faces(distance_m, 0.0, 0.05, length_m, 3.0, rng, n=12000)
    wall = wall[wall[:, 2] < 0.45 + 1.28 * np.hypot(wall[:, 0], wall[:, 1])]
    wall[:, 0] += rng.normal(0.0, 0.02, len(wall))
    assert detector.detect_points(np.vstack([_ground(rng), wall]), 0.0) == ()


def test_a_person_beside_the_sensor_against_a_low_seen_wall_takes_no_wall_point(detector, rng):
    # the corridor case: the wall 1.25 m beside the sensor is seen lower than a person there, and
    # the person standing against it merges with that stretch; a wall point in a person is a
    # point the reflex zone would ignore
    wall = _box_faces(1.25, 0.0, 0.05, 12.0, 3.0, rng, n=12000)
    wall[:, 0] += rng.normal(0.0, 0.02, len(wall))
    person = person_points(1.25 - 0.025 - 0.25 - 0.05, 0.4, rng, n=600)
    ground = _ground(rng)
    cloud = np.vstack([ground, wall, person])
    cloud = cloud[cloud[:, 2] < 0.45 + 1.28 * np.hypot(cloud[:, 0], cloud[:, 1])]
    is_wall = np.zeros(len(cloud), dtype=bool)
    is_wall[len(ground):len(ground) + int((wall[:, 2] < 0.45 + 1.28 * np.hypot(wall[:, 0], wall[:, 1])).sum())] = True
    for o in detector.detect_points(cloud, 0.0):
        assert not is_wall[o.point_indices].any(), (o.label, int(is_wall[o.point_indices].sum()))


# ---------------------------------------------------------------- occluded slivers (a person partly hidden)

def _sim_scan(world, people_xy, seed):
    """One simulated LiDAR scan from the origin of upright 1.75 m people (r 0.25 m) in ``world``."""
    from g2nav_safe.sim.lidar import Lidar, LidarSpec
    from g2nav_safe.sim.shapes import DynamicShapes
    from g2nav_safe.types import Pose2D

    n = len(people_xy)
    shapes = DynamicShapes(np.array(people_xy, dtype=float).reshape(-1, 2), np.full(n, 0.25),
                           np.tile([0.0, 1.75], (n, 1)).reshape(-1, 2), np.zeros((n, 2)), ("person",) * n,
                           ("person",) * n, np.arange(n))
    return Lidar(LidarSpec(), np.random.default_rng(seed)).scan(world, Pose2D(0.0, 0.0, 0.0), shapes).points_xyz


#: a walker 6 m away whose left side a walker 3 m away hides: only a sliver of their right side is seen
_HIDDEN_XY = (6.0, 6.0 * math.tan(math.radians(3.2)))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_person_partly_hidden_behind_a_nearer_one_is_a_sliver_on_their_surface(seed):
    from g2nav_safe.sim.world import World

    pts = _sim_scan(World(()), [(3.0, 0.0), _HIDDEN_XY], seed)
    det = LidarDetector()
    obs, slivers = det.detect_with_slivers(pts, 0.0)
    assert [o.label for o in obs] == ["person", "pole"]   # the sliver's class is unchanged
    assert [o.label for o in det.detect_points(pts, 0.0)] == ["person", "pole"]
    assert len(slivers) == 1
    v = slivers[0]
    # its centroid is on the hidden person's surface (within the body's radius of the centre, + range noise)
    assert np.hypot(*(v.position - _HIDDEN_XY)) <= 0.25 + 0.03
    assert 1.3 <= v.top_m <= 1.9 and v.spread_m < 0.2
    assert np.array_equal(v.point_indices, obs[1].point_indices)
    # the sliver is the hidden person's limb: the centre lies a body radius across the ray, toward the shadow
    assert np.hypot(*(v.position + 0.25 * v.toward_shadow - _HIDDEN_XY)) < 0.15


@pytest.mark.parametrize("case", ["post in the open", "tall post behind a person", "between two shadows",
                                  "beside a wall", "beyond the sliver range"])
def test_no_sliver_where_the_sliver_could_be_something_else(case):
    from g2nav_safe.sim.world import Post, Segment, World

    hidden_far = (12.0, 12.0 * math.tan(math.radians(3.2)))
    world, people = {
        "post in the open": (World((), (Post((5.9, 0.55), 0.04, 0.0, 1.7, "post"),)), []),
        "tall post behind a person": (World((), (Post((5.9, 0.55), 0.04, 0.0, 2.4, "post"),)), [(3.0, 0.0)]),
        "between two shadows": (World(()), [(3.0, 0.0), _HIDDEN_XY, (2.95, 0.55)]),
        "beside a wall": (World((Segment((0.0, 0.9), (12.0, 0.9), 0.0, 2.5, "wall"),)), [(3.0, 0.0), _HIDDEN_XY]),
        "beyond the sliver range": (World(()), [(6.0, 0.0), hidden_far]),
    }[case]
    for seed in range(3):
        obs, slivers = LidarDetector().detect_with_slivers(_sim_scan(world, people, seed), 0.0)
        assert slivers == ()
        if case.startswith(("post", "tall")):
            assert "pole" in [o.label for o in obs]


def test_a_post_behind_a_person_is_a_sliver_but_stays_a_pole():
    """The documented limitation: a pole of person height beside a nearer person's shadow cannot be
    told from a hidden person; it is a sliver (its clearance disc is vouched) and still a pole."""
    from g2nav_safe.sim.world import Post, World

    world = World((), (Post((5.9, 0.55), 0.04, 0.0, 1.7, "post"),))
    obs, slivers = LidarDetector().detect_with_slivers(_sim_scan(world, [(3.0, 0.0)], 0), 0.0)
    assert [o.label for o in obs] == ["person", "pole"] and len(slivers) == 1
