"""The ``lidar`` detector and the tracker on real laser scans of walking people (the leg_tracker demo bag).

``bags/leg_tracker/demo_stationary_simple_environment.bag`` (``../shared/data``): a stationary
robot, people walking past, 1265 LaserScans (512 beams over -90..+90 degrees, 0.02-5.6 m, 10 Hz,
126 s). Each scan becomes a flat cloud at z = 0.3 m (the ranges within range_min..range_max, at
angle_min + i * increment) and goes through the ``lidar`` detector (default settings: flat-cloud
classification by footprint) and the :class:`~g2nav_safe.perception.tracking.Tracker` (default
settings) with the pose fixed at the origin, at the scans' stamps. There are no labels, so the
checks are of stability and plausibility:

* a *walker* is a confirmed person track whose updated positions reach at least 1 m from its first
  one; its length is its number of updates;
* its speed is the median of the filter's speed over its confirmed updates;
* an *id switch*: a long track (at least 20 updates) ends and, within 2 s, a new confirmed track
  starts within 1 m of where the old one would be by then (its last position moved on by its last
  velocity): the same walker picked up under a new id after a gap;
* *static structure* is the 0.1 m cells a scan point falls in during at least half of the scans
  (walls, furniture); a confirmed track with at least 90 % of its updates within 0.3 m of such a
  cell and a median speed of at least 0.2 m/s is a *moving track on structure* (a false walker:
  a piece of wall left between the shadows of walkers, whose centre slides as the shadows move).

Measured (default settings; 10-12 s for the whole bag on 2 shared cores): 55 confirmed tracks of
208; 41 walkers, their lengths median 50 updates (5 s, about one crossing of the 3 m wide area the
people walk in), the longest 382, 2879 updates in all; 39 of the 41 walkers (95 %) have a median
speed within 0.2-2.0 m/s (median 0.79 m/s, the fastest 1.81 m/s), 2 slower (0.07 and 0.10 m/s:
people who mostly stood); 4 id switches among 33 long tracks; 10 moving tracks on structure with
36 updates in all (median 2 each); the static object at (3.6, 3.9) m gives two long still tracks
(397 and 138 updates, median speeds 0.01 and 0.02 m/s: re-acquired once after walkers hid it for
longer than the tracker's 15 misses).
"""

from pathlib import Path

import numpy as np
import pytest

from g2nav_safe.perception.detectors.lidar import LidarDetector
from g2nav_safe.types import Pose2D

BAGS = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "bags" / "leg_tracker"
BAG = BAGS / "demo_stationary_simple_environment.bag"
#: 197 scans (768 beams, +-135 degrees, 0.03-11 m) with the annotated leg positions of each
LEGS_BAG = BAGS / "positive_1_extracted.bag"
SCAN_HEIGHT_M = 0.3


def scan_points(msg, height_m=SCAN_HEIGHT_M):
    """``(N, 3)`` points of a LaserScan in its frame [m]: the valid ranges at ``z = height_m``."""
    ranges = np.asarray(msg.ranges, dtype=float)
    angles = msg.angle_min + np.arange(len(ranges)) * msg.angle_increment
    ok = np.isfinite(ranges) & (ranges >= msg.range_min) & (ranges <= msg.range_max)
    r, a = ranges[ok], angles[ok]
    return np.column_stack([r * np.cos(a), r * np.sin(a), np.full(len(r), height_m)])


def read_scans(path, topic="/scan"):
    """``[(stamp_s, points)]`` of every LaserScan on ``topic``, in bag order."""
    return [(stamp, scan_points(msg)) for stamp, msg in _messages(path, topic)]


def _messages(path, topic):
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        for conn, _, raw in reader.messages([c for c in reader.connections if c.topic == topic]):
            msg = reader.deserialize(raw, conn.msgtype)
            yield msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec, msg


class Run:
    """The bag through the detector and the tracker: per track, its rows
    ``(stamp, x, y, vx, vy, confirmed, updated)`` (one per frame it was live), and its label."""

    def __init__(self, scans):
        from g2nav_safe.perception.tracking import Tracker

        detector, tracker, pose = LidarDetector(), Tracker(), Pose2D(0.0, 0.0, 0.0)
        rows: dict[int, list] = {}
        self.labels: dict[int, str] = {}
        for stamp, pts in scans:
            for t in tracker.update(detector.detect_points(pts, stamp), pose, stamp):
                rows.setdefault(t.track_id, []).append((stamp, *t.position, *t.velocity, t.confirmed,
                                                        t.misses == 0))
                self.labels[t.track_id] = t.label
        self.rows = {k: np.array(v, dtype=float) for k, v in rows.items()}
        self.confirmed = {k: v for k, v in self.rows.items() if v[:, 5].any()}

    def updates(self, k):
        """The rows of track ``k`` where it was confirmed and updated."""
        v = self.confirmed[k]
        return v[(v[:, 5] > 0) & (v[:, 6] > 0)]

    def span_m(self, k):
        u = self.updates(k)
        return float(np.max(np.hypot(u[:, 1] - u[0, 1], u[:, 2] - u[0, 2])))

    def speed_mps(self, k):
        u = self.updates(k)
        return float(np.median(np.hypot(u[:, 3], u[:, 4])))

    def walkers(self):
        return [k for k in self.confirmed if self.labels[k] == "person" and self.span_m(k) >= 1.0]

    def moving_on_structure(self, cells, radius_m=0.3, share=0.9, speed_mps=0.2):
        """``(tracks, their updates)``: the confirmed tracks with at least ``share`` of their updates
        within ``radius_m`` of a static cell and a median speed of at least ``speed_mps``."""
        tracks, updates = [], 0
        for k in self.confirmed:
            u = self.updates(k)
            if len(u) == 0:
                continue
            d = np.min(np.hypot(cells[None, :, 0] - u[:, 1:2], cells[None, :, 1] - u[:, 2:3]), axis=1)
            if (d <= radius_m).mean() >= share and self.speed_mps(k) >= speed_mps:
                tracks.append(k)
                updates += len(u)
        return tracks, updates

    def id_switches(self, min_updates=20, gap_s=2.0, radius_m=1.0):
        """``(switches, long tracks)`` as the module docstring defines them."""
        ends, births = {}, {}
        for k, v in self.confirmed.items():
            u = v[v[:, 6] > 0]
            births[k] = (u[0, 0], u[0, 1:3])
            ends[k] = (u[-1, 0], u[-1, 1:3], u[-1, 3:5], len(u))
        long_tracks = [k for k, e in ends.items() if e[3] >= min_updates]
        switches = 0
        for k in long_tracks:
            t_end, p_end, v_end, _ = ends[k]
            for j, (t_born, p_born) in births.items():
                near = np.hypot(*(p_born - (p_end + v_end * (t_born - t_end)))) <= radius_m
                if j != k and t_end - 0.2 < t_born <= t_end + gap_s and near:
                    switches += 1
        return switches, len(long_tracks)


def _need(path):
    pytest.importorskip("rosbags", reason="reading the bag needs rosbags (pip install 'g2nav-safe[ros]')")
    if not path.is_file():
        pytest.skip(f"leg_tracker bag not found at {path} (shared/data beside the repository)")


@pytest.fixture(scope="module")
def scans():
    _need(BAG)
    return read_scans(BAG)


@pytest.fixture(scope="module")
def run(scans):
    pytest.importorskip("filterpy", reason="the tracker needs the perception extra")
    return Run(scans)


def static_cells(scans, cell_m=0.1, fraction=0.5):
    """``(M, 2)`` centres of the cells a scan point falls in during at least ``fraction`` of the scans."""
    counts: dict[tuple[int, int], int] = {}
    for _, pts in scans:
        for key in set(map(tuple, np.floor(pts[:, :2] / cell_m).astype(int).tolist())):
            counts[key] = counts.get(key, 0) + 1
    keys = np.array([k for k, c in counts.items() if c >= fraction * len(scans)], dtype=float)
    return (keys + 0.5) * cell_m


def test_the_bag_is_the_scans_described(scans):
    assert len(scans) == 1265
    stamps = np.array([s for s, _ in scans])
    assert np.median(np.diff(stamps)) == pytest.approx(0.1, abs=0.01)
    ranges = np.concatenate([np.hypot(p[:, 0], p[:, 1]) for _, p in scans[::50]])
    assert 0.02 <= ranges.min() and ranges.max() <= 5.6 + 1e-6


def test_walkers_are_tracked_over_many_frames(run):
    walkers = run.walkers()
    lengths = np.array([len(run.updates(k)) for k in walkers])
    assert len(walkers) >= 25  # measured 41 in 126 s
    assert np.median(lengths) >= 30  # measured 50 updates
    assert lengths.max() >= 200  # measured 382


def test_walkers_move_at_walking_speeds(run):
    speeds = np.array([run.speed_mps(k) for k in run.walkers()])
    walking = (speeds >= 0.2) & (speeds <= 2.0)
    assert walking.mean() >= 0.85  # measured 39 of 41
    assert (speeds > 2.0).sum() <= 2  # measured 0
    assert 0.5 <= np.median(speeds) <= 1.2  # measured 0.79 m/s


def test_id_switches_are_few(run):
    switches, long_tracks = run.id_switches()
    assert long_tracks >= 25  # measured 33
    assert switches <= 0.2 * long_tracks  # measured 4


def test_static_structure_gives_few_moving_tracks(run, scans):
    cells = static_cells(scans)
    assert len(cells) >= 20  # the walls and the furniture are there
    false_moving, their_updates = run.moving_on_structure(cells)
    walkers = run.walkers()
    assert len(false_moving) <= 0.4 * len(walkers)  # measured 10 against 41 walkers
    walker_updates = sum(len(run.updates(k)) for k in walkers)
    assert their_updates <= 0.05 * walker_updates  # measured 36 against 2879: brief (median 2 updates)


def test_the_static_object_is_one_long_still_track(run):
    # the object at (3.6, 3.9) m (a post or a piece of furniture) is seen in most scans
    still = [k for k in run.confirmed if len(run.updates(k)) >= 100 and run.span_m(k) < 0.3]
    assert still, "no long still track"
    for k in still:
        assert run.speed_mps(k) < 0.1  # measured 0.01 and 0.02 m/s


def test_annotated_legs_are_found_in_single_scans():
    """Each annotated leg of ``positive_1_extracted.bag`` has a person within 0.4 m (one scan at a time).

    Measured: 309 of 324 legs (95 %), the nearest person a median 0.09 m from the leg (a person's
    centre lies between its legs). The bag annotates the walker's legs only, so the other clusters
    reported (6 a scan in all) are not scored.
    """
    _need(LEGS_BAG)
    scans = read_scans(LEGS_BAG, "/training_scan")
    legs = [np.array([[q.position.x, q.position.y] for q in msg.poses]).reshape(-1, 2)
            for _, msg in _messages(LEGS_BAG, "/leg_cluster_positions")]
    assert len(scans) == len(legs) == 197
    detector, gaps = LidarDetector(), []
    for (stamp, pts), annotated in zip(scans, legs, strict=True):
        people = np.array([o.position for o in detector.detect_points(pts, stamp) if o.label == "person"])
        for leg in annotated:
            gaps.append(np.min(np.hypot(*(people - leg).T)) if len(people) else np.inf)
    gaps = np.array(gaps)
    assert len(gaps) == 324
    assert (gaps <= 0.4).mean() >= 0.9  # measured 0.95
    assert np.median(gaps) <= 0.2  # measured 0.09 m
