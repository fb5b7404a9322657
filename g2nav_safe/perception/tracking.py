"""Multi-object tracking: constant-velocity Kalman filters in the odom frame, gated Hungarian assignment.

Each object (a person, a bag, a pole: any label) is one constant-velocity Kalman filter with
state ``x = (p_x, p_y, v_x, v_y)`` in the ``odom`` frame, so the robot's own motion is not read
as the object's. Between frames every track is predicted over ``dt`` with

    F = [[I, dt I], [0, I]],    Q = sigma_a^2 [[dt^4/4 I, dt^3/2 I], [dt^3/2 I, dt^2 I]]

(the discrete white-acceleration model, ``sigma_a = process_accel_std_mps2``; filterpy's
``Q_discrete_white_noise(2, dt, sigma_a^2, block_size=2, order_by_dim=False)``). An observation
``z`` (the registered position, moved into ``odom``) has ``H = [I 0]`` and ``R = sigma_z^2 I``
with ``sigma_z = measurement_std_m``, or ``fallback_measurement_std_m`` for a pinhole-fallback
position. The update is filterpy's (Joseph form). The filters of all tracks run as one
vectorised numpy computation; ``tests/perception/test_tracking.py`` checks it against filterpy's
``KalmanFilter`` to 1e-9 (filterpy is in the ``perception`` extra and not needed at run time).

Association (per frame):
    * gate: observation ``j`` may update track ``i`` only if the squared Mahalanobis distance
      ``d2 = y^T S^-1 y`` (``y = z_j - H x_i``, ``S = H P_i H^T + R_j``) is at most
      ``chi2.ppf(gate_probability, 2)``, or its centre is within ``MIN_GATE_M`` (0.6 m) of the
      prediction whatever the covariance (a settled track's gate shrinks to about 0.4 m, and a
      cluster's centre jumps further when a neighbour merges with it or leaves it: without this
      floor the track was dropped and reborn, about 3 % of the frames of a dense row of walkers);
      an observation outside every gate starts a new track;
    * cost of a gated pair: ``(d2 + ln(det S / r^2)) / gate`` (the negative log-likelihood up to a
      constant, ``r`` the measurement variance: without the log term a new or coasting track, whose
      wide covariance shrinks ``d2``, takes a settled track's observation), ``+ iou_weight (1 - IoU)`` when the
      observation has a box and the track got one in the previous frame (an older box is stale:
      the object and the robot moved), ``+ label_mismatch_cost`` when the labels differ;
      gated-out pairs get a cost far above any gated one and are never assigned; the assignment
      minimises the total cost (Hungarian, ``scipy.optimize.linear_sum_assignment``), so it
      first makes as many gated pairs as it can.

Label policy: an observation of a different label may update a track (a person's cluster is
sometimes classified ``"bag"``), at the extra cost above. The track keeps the label (and the
tags) of its most confident camera observation (``source`` ``"cluster"`` or ``"pinhole"``); a
``"lidar"`` observation's label counts only while the track has had no camera observation, and
then the LiDAR label with the largest summed confidence over the track's LiDAR observations wins
(ties: the newer; a walker's cluster cut to a sliver by an occluder is classed a pole now and then,
and the most confident single class kept such tracks poles for good).

Life cycle: a track is born with one hit, is confirmed after ``confirm_hits`` hits, and is
deleted after ``delete_misses`` consecutive frames without an observation (a tentative track
after 2). Ids are ints counting up from 1, never reused (until :meth:`Tracker.reset`). The
speed is clipped to ``max_speed_mps`` after every update.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment
from scipy.stats import chi2

from g2nav_safe.config import TrackingSettings
from g2nav_safe.errors import InputError
from g2nav_safe.geometry import rotate_to_robot, to_odom_frame, to_robot_frame
from g2nav_safe.perception.types import Observation, PersonFootprint
from g2nav_safe.types import Pose2D, TrackedObject

__all__ = ["Track", "Tracker", "box_iou", "cv_predict", "cv_update"]

logger = logging.getLogger(__name__)

_CAMERA_SOURCES = frozenset(("cluster", "pinhole"))
_TENTATIVE_MAX_MISSES = 2
_NOT_GATED = 1e9  # cost of a gated-out pair: far above any gated pair's
#: an observation this close to a track's prediction is inside its gate whatever the covariance [m]
MIN_GATE_M = 0.6
_EMPTY_INDICES = np.zeros(0, dtype=np.intp)
_EMPTY_INDICES.flags.writeable = False


def cv_predict(x: NDArray[np.float64], p: NDArray[np.float64], dt_s: NDArray[np.float64] | float,
               accel_var: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Constant-velocity prediction of ``n`` filters (``x' = F x``, ``P' = F P F^T + Q``).

    Args:
        x: ``(n, 4)`` states ``(p_x, p_y, v_x, v_y)`` [m, m/s].
        p: ``(n, 4, 4)`` covariances.
        dt_s: ``(n,)`` or scalar prediction interval [s] (>= 0).
        accel_var: white-acceleration variance ``sigma_a^2`` [(m/s^2)^2].

    Returns:
        New ``(x, p)`` (the inputs are not modified).
    """
    dt = np.broadcast_to(np.asarray(dt_s, dtype=float), (len(x),))
    xn = x.copy()
    xn[:, :2] += dt[:, None] * x[:, 2:]
    # F P F^T in blocks (A = P_pp, B = P_pv, C = P_vp, D = P_vv): A + dt(B + C) + dt^2 D, B + dt D, ...
    d = dt[:, None, None]
    pa, pb, pc, pd = p[:, :2, :2], p[:, :2, 2:], p[:, 2:, :2], p[:, 2:, 2:]
    pn = np.empty_like(p)
    pn[:, :2, :2] = pa + d * (pb + pc) + d * d * pd
    pn[:, :2, 2:] = pb + d * pd
    pn[:, 2:, :2] = pc + d * pd
    pn[:, 2:, 2:] = pd
    dt2 = dt * dt
    q_pp, q_pv, q_vv = accel_var * dt2 * dt2 / 4.0, accel_var * dt2 * dt / 2.0, accel_var * dt2
    for k in (0, 1):
        pn[:, k, k] += q_pp
        pn[:, k, k + 2] += q_pv
        pn[:, k + 2, k] += q_pv
        pn[:, k + 2, k + 2] += q_vv
    return xn, pn


def cv_update(x: NDArray[np.float64], p: NDArray[np.float64], z: NDArray[np.float64],
              r_var: NDArray[np.float64] | float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Kalman update of ``k`` filters with position measurements (``H = [I 0]``, ``R = r I``).

    The covariance update is the Joseph form ``(I - KH) P (I - KH)^T + K R K^T``, as filterpy's.

    Args:
        x: ``(k, 4)`` states.
        p: ``(k, 4, 4)`` covariances.
        z: ``(k, 2)`` measured positions [m].
        r_var: ``(k,)`` or scalar measurement variance [m^2].

    Returns:
        New ``(x, p)`` (the inputs are not modified).
    """
    r = np.broadcast_to(np.asarray(r_var, dtype=float), (len(x),))
    y = z - x[:, :2]
    a, b, d = p[:, 0, 0] + r, p[:, 0, 1], p[:, 1, 1] + r  # S = H P H^T + R (symmetric 2x2)
    s_inv = np.empty((len(x), 2, 2))
    det = a * d - b * b
    s_inv[:, 0, 0], s_inv[:, 1, 1] = d / det, a / det
    s_inv[:, 0, 1] = s_inv[:, 1, 0] = -b / det
    gain = p[:, :, :2] @ s_inv  # (k, 4, 2)
    xn = x + np.einsum("kij,kj->ki", gain, y)
    i_kh = np.broadcast_to(np.eye(4), p.shape).copy()
    i_kh[:, :, :2] -= gain
    pn = i_kh @ p @ np.swapaxes(i_kh, 1, 2) + r[:, None, None] * (gain @ np.swapaxes(gain, 1, 2))
    return xn, pn


def box_iou(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Intersection over union of every box of ``a`` ``(n, 4)`` with every box of ``b`` ``(m, 4)`` (xyxy).

    Returns:
        ``(n, m)`` IoU in ``[0, 1]`` (0 for two empty boxes).
    """
    ix = np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0])
    iy = np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1])
    inter = np.clip(ix, 0.0, None) * np.clip(iy, 0.0, None)
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0.0, inter / np.where(union > 0.0, union, 1.0), 0.0)


class Track(NamedTuple):
    """One tracked object (odom frame), as the tracker holds it after a frame (immutable; its arrays
    are read-only copies of the tracker's state).

    Attributes:
        track_id: stable id (ints from 1, never reused).
        position: ``(2,)`` position in ``odom`` [m].
        velocity: ``(2,)`` velocity in ``odom`` [m/s].
        position_cov: ``(2, 2)`` covariance of ``position`` [m^2].
        velocity_cov: ``(2, 2)`` covariance of ``velocity`` [(m/s)^2].
        label: the label of its most confident camera observation (see the module's label policy).
        radius_m: footprint radius of its last observation [m].
        box_xyxy: image box of its last observation [px], ``None`` if that had none.
        confidence: the detector's confidence of its last observation.
        tags: the tags of the observation that gave the label.
        hits: observations that updated it (its birth is the first).
        misses: consecutive frames without an observation.
        confirmed: it had ``confirm_hits`` hits (stays confirmed until deleted).
        last_update_s: time of its last observation [s].
        point_indices: this frame's cluster indices into the cloud (empty when missed this frame).
        source: ``source`` of its last observation (``"cluster"``, ``"lidar"``, ``"pinhole"``).
    """

    track_id: int
    position: NDArray[np.float64]
    velocity: NDArray[np.float64]
    position_cov: NDArray[np.float64]
    velocity_cov: NDArray[np.float64]
    label: str
    radius_m: float
    box_xyxy: tuple[float, float, float, float] | None
    confidence: float
    tags: tuple[str, ...]
    hits: int
    misses: int
    confirmed: bool
    last_update_s: float
    point_indices: NDArray[np.intp]
    source: str


class _Book:
    """The mutable bookkeeping of one track beside its filter state (row ``i`` of the arrays)."""

    __slots__ = ("box", "confidence", "confirmed", "has_box_now", "hits", "label", "label_rank", "last_surface_s",
                 "last_update_s", "lidar_votes", "misses", "point_indices", "radius_m", "source", "tags", "track_id")

    def __init__(self, track_id: int, obs: Observation, stamp_s: float) -> None:
        self.track_id = track_id
        self.last_surface_s = -math.inf   # last update by a point of its surface (update_surface)
        self.hits = 1
        self.misses = 0
        self.confirmed = False
        self.label_rank = (-1, -1.0)
        self.lidar_votes: dict[str, float] = {}
        self.label = obs.label
        self.tags = obs.tags
        self.observe(obs, stamp_s)

    def observe(self, obs: Observation, stamp_s: float) -> None:
        self.radius_m = obs.radius_m
        self.box = obs.box_xyxy
        self.has_box_now = obs.box_xyxy is not None
        self.confidence = obs.confidence
        self.source = obs.source
        self.point_indices = obs.point_indices
        self.last_update_s = stamp_s
        if obs.source in _CAMERA_SOURCES:
            rank = (1, obs.confidence)
        else:  # LiDAR classes by the votes (summed confidence): one sliver classed a pole does not stick
            self.lidar_votes[obs.label] = self.lidar_votes.get(obs.label, 0.0) + obs.confidence
            rank = (0, self.lidar_votes[obs.label])
            if self.label_rank[0] == 0 and obs.label != self.label:
                self.label_rank = (0, self.lidar_votes.get(self.label, 0.0))
        if rank >= self.label_rank:  # ties: the newer observation
            self.label_rank = rank
            self.label = obs.label
            self.tags = obs.tags


def _check_stamp(stamp_s: object, field: str = "stamp_s") -> float:
    if isinstance(stamp_s, bool) or not isinstance(stamp_s, (int, float, np.floating, np.integer)) \
            or not math.isfinite(stamp_s):
        raise InputError(field, "a finite time [s]", repr(stamp_s))
    return float(stamp_s)


def _check_query(pose: object, stamp_s: object, max_age_s: object) -> tuple[Pose2D, float, float]:
    """``(pose, stamp, max_age)`` of a scene query, checked (InputError naming the field)."""
    pose = _check_pose(pose)
    stamp = _check_stamp(stamp_s)
    age = _check_stamp(max_age_s, "max_age_s")
    if age < 0.0:
        raise InputError("max_age_s", "a duration >= 0 [s]", repr(max_age_s))
    return pose, stamp, age


def _check_pose(pose: object) -> Pose2D:
    if not isinstance(pose, Pose2D):
        raise InputError("pose", "a Pose2D (the robot's odom pose)", f"got {type(pose).__name__}")
    try:
        finite = all(math.isfinite(float(v)) for v in (pose.x, pose.y, pose.theta))
    except (TypeError, ValueError):
        finite = False
    if not finite:
        raise InputError("pose", "a Pose2D with finite x, y [m] and theta [rad]", repr(tuple(pose[:3])))
    return pose


def _check_observations(observations: object) -> tuple[Observation, ...]:
    if isinstance(observations, Observation) or not isinstance(observations, Iterable):
        raise InputError("observations", "a sequence of Observation", f"got {type(observations).__name__}")
    obs = tuple(observations)
    for k, o in enumerate(obs):
        if not isinstance(o, Observation):
            raise InputError(f"observations[{k}]", "an Observation", f"got {type(o).__name__}")
    return obs


class Tracker:
    """Multi-object tracker: one constant-velocity Kalman filter per object, in ``odom`` (see the module).

    Args:
        settings: the tracking settings (``perception.tracking``).

    Example:
        >>> tracker = Tracker(TrackingSettings())
        >>> tracks = tracker.update(observations, pose, stamp_s)        # doctest: +SKIP
        >>> objects = tracker.scene(pose, stamp_s, max_age_s=0.5)       # doctest: +SKIP
    """

    def __init__(self, settings: TrackingSettings | None = None) -> None:
        if settings is None:
            settings = TrackingSettings()
        if not isinstance(settings, TrackingSettings):
            raise InputError("settings", "a TrackingSettings", f"got {type(settings).__name__}")
        self.settings = settings
        self._gate = float(chi2.ppf(settings.gate_probability, 2))
        self._accel_var = settings.process_accel_std_mps2 ** 2
        self._r_cluster = settings.measurement_std_m ** 2
        self._r_pinhole = settings.fallback_measurement_std_m ** 2
        self._v0_var = settings.init_velocity_std_mps ** 2
        self._max_tentative_misses = min(_TENTATIVE_MAX_MISSES, settings.delete_misses)
        self.reset()

    # ------------------------------------------------------------------ state

    def reset(self) -> None:
        """Forget every track; ids start again from 1."""
        self._x = np.zeros((0, 4))
        self._p = np.zeros((0, 4, 4))
        self._t = np.zeros(0)  # time each filter was last predicted to [s]
        self._books: list[_Book] = []
        self._next_id = 1
        self._tracks: tuple[Track, ...] = ()
        self._assigned: dict[int, int] = {}

    @property
    def tracks(self) -> tuple[Track, ...]:
        """All live tracks (tentative and confirmed), as after the last call that changed them."""
        return self._tracks

    @property
    def assignments(self) -> dict[int, int]:
        """Which observation of the last :meth:`update` each track took: track id -> index into that
        call's observations (a track born from it included; tracks missed in it are absent)."""
        return dict(self._assigned)

    @property
    def gate(self) -> float:
        """The chi-square (2 dof) gate on the squared Mahalanobis distance."""
        return self._gate

    # ------------------------------------------------------------------ per frame

    def update(self, observations: Iterable[Observation], pose: Pose2D, stamp_s: float) -> tuple[Track, ...]:
        """Predict every track to ``stamp_s``, assign the observations, update, start and delete tracks.

        Args:
            observations: this frame's observations, robot frame at ``pose``.
            pose: the robot's odometry pose when the observations were taken.
            stamp_s: their time [s]; not earlier than any track's last prediction (equal is fine).

        Returns:
            All live tracks after the frame.

        Raises:
            InputError: a bad pose, observation or stamp (the field is named); the tracker is unchanged.
        """
        obs = _check_observations(observations)
        pose = _check_pose(pose)
        stamp = _check_stamp(stamp_s)
        self._check_not_before(self._t, stamp)
        self._x, self._p = cv_predict(self._x, self._p, stamp - self._t, self._accel_var)
        self._t[:] = stamp
        z = to_odom_frame(pose, np.array([o.position for o in obs]).reshape(-1, 2))
        r = np.array([self._r_pinhole if o.source == "pinhole" else self._r_cluster for o in obs])
        rows, cols = self._associate(obs, z, r)
        if len(rows):
            xs, ps = cv_update(self._x[rows], self._p[rows], z[cols], r[cols])
            self._x[rows], self._p[rows] = xs, ps
            self._clip_speed(rows)
        matched = np.zeros(len(self._books), dtype=bool)
        matched[rows] = True
        assigned: dict[int, int] = {}
        for i, j in zip(rows.tolist(), cols.tolist(), strict=True):
            book = self._books[i]
            assigned[book.track_id] = j
            book.hits += 1
            book.misses = 0
            book.observe(obs[j], stamp)
        for i in np.flatnonzero(~matched).tolist():
            book = self._books[i]
            book.misses += 1
            book.point_indices = _EMPTY_INDICES
            book.has_box_now = False
        keep = [not self._expired(b) for b in self._books]
        if not all(keep):
            for b, k in zip(self._books, keep, strict=True):
                if not k:
                    logger.debug("track %d deleted after %d misses", b.track_id, b.misses)
            self._drop(np.asarray(keep, dtype=bool))
        born = np.ones(len(obs), dtype=bool)
        born[cols] = False
        first_id = self._next_id
        new = np.flatnonzero(born).tolist()
        self._birth([obs[j] for j in new], z[born], r[born], stamp)
        assigned.update({first_id + k: j for k, j in enumerate(new)})
        self._assigned = assigned
        for b in self._books:
            if not b.confirmed and b.hits >= self.settings.confirm_hits:
                b.confirmed = True
                logger.debug("track %d (%s) confirmed", b.track_id, b.label)
        return self._publish()

    def reinitialise(self, track_id: int, observation: Observation, pose: Pose2D,
                     stamp_s: float) -> Track:
        """Re-registration: put track ``track_id`` at ``observation`` (its first frame's uncertainty).

        The position becomes the observation's (``odom``), its covariance ``R`` of the observation's
        source, the velocity covariance the new-track prior ``init_velocity_std_mps^2 I`` with no
        position-velocity correlation; the velocity estimate is kept (clipped). Id, hits and label
        history stay; the observation counts like an update of this frame (points, box, label
        policy, ``last_update_s``), not as an extra hit.

        Raises:
            InputError: unknown ``track_id``, a bad observation, pose or stamp (the field is named).
        """
        i = self._row(track_id)
        if not isinstance(observation, Observation):
            raise InputError("observation", "an Observation", f"got {type(observation).__name__}")
        pose = _check_pose(pose)
        stamp = _check_stamp(stamp_s)
        self._check_not_before(self._t[i:i + 1], stamp)
        x, _ = cv_predict(self._x[i:i + 1], self._p[i:i + 1], stamp - self._t[i], self._accel_var)
        r = self._r_pinhole if observation.source == "pinhole" else self._r_cluster
        self._x[i, :2] = to_odom_frame(pose, observation.position)
        self._x[i, 2:] = x[0, 2:]
        self._p[i] = np.diag([r, r, self._v0_var, self._v0_var])
        self._t[i] = stamp
        self._clip_speed(np.array([i]))
        book = self._books[i]
        book.misses = 0
        book.observe(observation, stamp)
        return self._publish()[i]

    def inflate_velocity(self, track_id: int, zero: bool = False) -> Track:
        """Make track ``track_id``'s velocity less trusted (upstream verification found it suspect).

        Adds the new-track prior ``init_velocity_std_mps^2 I`` to the velocity covariance (the
        covariance stays positive definite); with ``zero`` the velocity estimate is also set to 0.

        Raises:
            InputError: unknown ``track_id``.
        """
        i = self._row(track_id)
        self._p[i, 2, 2] += self._v0_var
        self._p[i, 3, 3] += self._v0_var
        if zero:
            self._x[i, 2:] = 0.0
        return self._publish()[i]

    def update_surface(self, track_id: int, centre_xy: NDArray[np.float64], pose: Pose2D, stamp_s: float,
                       std_m: float) -> Track:
        """Correct a track missed by this frame with a centre inferred from a sliver of its surface.

        The measurement ``centre_xy`` (e.g. a body radius across the ray from the visible limb of a
        person partly hidden) with noise ``std_m``, the Kalman update of :func:`cv_update`. The
        track's misses are reset (it is still there), but nothing
        else changes: not its label, hits, box, points or ``last_update_s`` (the scene and the
        registered mask's carry read that: a sliver is no observation), only ``last_surface_s``, by
        which :meth:`person_footprints` gives it a footprint with its filter's own uncertainty.

        Args:
            track_id: a live track updated at most up to ``stamp_s`` (call after :meth:`update`).
            centre_xy: ``(2,)`` the inferred centre, robot frame at ``pose`` [m].
            pose: the robot's odometry pose.
            stamp_s: the frame's time [s].
            std_m: the measurement's standard deviation [m].

        Raises:
            InputError: unknown ``track_id``, a bad point, pose or stamp (the field is named).
        """
        i = self._row(track_id)
        p = np.asarray(centre_xy, dtype=float).reshape(-1)
        if p.shape != (2,) or not np.isfinite(p).all():
            raise InputError("centre_xy", "a finite (x, y) [m]", repr(centre_xy))
        pose = _check_pose(pose)
        stamp = _check_stamp(stamp_s)
        self._check_not_before(self._t[i:i + 1], stamp)
        x, pp = cv_predict(self._x[i:i + 1], self._p[i:i + 1], stamp - self._t[i], self._accel_var)
        z = to_odom_frame(pose, p)
        self._x[i:i + 1], self._p[i:i + 1] = cv_update(x, pp, z[None, :], float(std_m) ** 2)
        self._t[i] = stamp
        self._clip_speed(np.array([i]))
        book = self._books[i]
        book.misses = 0
        book.last_surface_s = stamp
        return self._publish()[i]

    def scene(self, pose: Pose2D, stamp_s: float, max_age_s: float) -> tuple[TrackedObject, ...]:
        """The confirmed tracks as the scene dictionary, robot frame at ``pose``, predicted to ``stamp_s``.

        Tracks not updated within ``max_age_s`` of ``stamp_s`` are left out. Positions and
        velocities are rotated into the robot frame (the velocity covariance as ``R C R^T``);
        ``score`` is ``None`` (the social stage sets it) and ``stamp_s`` the track's last update.
        The tracker's state is not changed.

        Raises:
            InputError: a bad pose, stamp (or one before a track's last prediction) or ``max_age_s``.
        """
        pose, stamp, age = _check_query(pose, stamp_s, max_age_s)
        sel = [i for i, b in enumerate(self._books) if b.confirmed and stamp - b.last_update_s <= age]
        if not sel:
            return ()
        x, p = self._predicted(sel, stamp)
        pos = to_robot_frame(pose, x[:, :2])
        vel = rotate_to_robot(pose, x[:, 2:])
        c, s = math.cos(pose.theta), math.sin(pose.theta)
        rot = np.array([[c, s], [-s, c]])  # odom -> robot
        vcov = rot @ p[:, 2:, 2:] @ rot.T
        out = []
        for k, i in enumerate(sel):
            b = self._books[i]
            out.append(TrackedObject(b.track_id, pos[k], vel[k], b.radius_m, None, b.label, b.last_update_s,
                                     b.box, vcov[k], b.tags))
        return tuple(out)

    def person_footprints(self, pose: Pose2D, stamp_s: float, max_age_s: float, labels: frozenset[str],
                          min_hits: int = 2) -> tuple[PersonFootprint, ...]:
        """Where the tracker has people standing at ``stamp_s`` (robot frame at ``pose``), with the
        uncertainty of each position: the evidence of the blind zone's people assumption
        (:class:`~g2nav_safe.perception.types.PersonFootprint`).

        A track of one of ``labels`` gives a footprint when it was updated at ``stamp_s`` with at
        least ``min_hits`` hits (a person seen now: confirmed or about to be), or when it is confirmed
        and was updated within ``max_age_s`` (a person hidden for a moment, predicted). ``sigma_m`` is
        how far the prediction may have carried the person since they were last seen: after ``tau``
        seconds unseen, ``sqrt(tau^2 lambda_max(P_vv) + q tau^4 / 4)`` (the velocity uncertainty and
        the filter's acceleration noise ``q``), 0 for a person seen in this frame (whose position
        error the blind zone's ``people_vouch_shrink_m`` covers). It grows while a track coasts, and
        the disc vouched shrinks by twice it. The state is not changed.

        Raises:
            InputError: as :meth:`scene`.
        """
        pose, stamp, age = _check_query(pose, stamp_s, max_age_s)
        sel = [i for i, b in enumerate(self._books) if b.label in labels and (
            (b.last_update_s == stamp and b.hits >= min_hits) or (b.confirmed and stamp - b.last_update_s <= age)
            or (b.confirmed and b.last_surface_s == stamp))]
        if not sel:
            return ()
        x, p = self._predicted(sel, stamp)
        pos = to_robot_frame(pose, x[:, :2])
        tau = np.array([stamp - self._books[i].last_update_s for i in sel])
        vvar = np.maximum(np.linalg.eigvalsh(p[:, 2:, 2:])[:, -1], 0.0)
        sigma = np.sqrt(tau ** 2 * vvar + self._accel_var * tau ** 4 / 4.0)
        # corrected by a surface point now (update_surface): the filter's own position uncertainty
        surface = np.array([self._books[i].last_surface_s == stamp and stamp > self._books[i].last_update_s
                            for i in sel])
        if surface.any():
            psd = np.sqrt(np.maximum(np.linalg.eigvalsh(p[surface, :2, :2])[:, -1], 0.0))
            sigma[surface] = np.where(tau[surface] <= age, np.minimum(sigma[surface], psd), psd)
        return tuple(PersonFootprint(pos[k], self._books[i].radius_m, float(sigma[k])) for k, i in enumerate(sel))

    # ------------------------------------------------------------------ internals

    def _predicted(self, sel: list[int], stamp: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The states and covariances of rows ``sel`` predicted to ``stamp`` (odom); the state is not changed."""
        rows = np.asarray(sel, dtype=np.intp)
        self._check_not_before(self._t[rows], stamp)
        return cv_predict(self._x[rows], self._p[rows], stamp - self._t[rows], self._accel_var)

    @staticmethod
    def _check_not_before(t: NDArray[np.float64], stamp: float) -> None:
        if len(t) and stamp < float(t.max()):
            raise InputError("stamp_s", f"a time >= the tracks' last prediction ({float(t.max())!r} s)",
                             repr(stamp))

    def _row(self, track_id: object) -> int:
        for i, b in enumerate(self._books):
            if b.track_id == track_id:
                return i
        raise InputError("track_id", "the id of a live track", f"{track_id!r}; live: "
                         f"{[b.track_id for b in self._books]}")

    def _associate(self, obs: tuple[Observation, ...], z: NDArray[np.float64],
                   r: NDArray[np.float64]) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """Gated Hungarian assignment: ``(track rows, observation columns)`` of the assigned pairs."""
        n, m = len(self._books), len(obs)
        if n == 0 or m == 0:
            return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
        p = self._p
        y = z[None, :, :] - self._x[:, None, :2]
        a = p[:, 0, 0][:, None] + r[None, :]
        b = p[:, 0, 1][:, None]
        d = p[:, 1, 1][:, None] + r[None, :]
        det = a * d - b * b
        d2 = (d * y[..., 0] ** 2 - 2.0 * b * y[..., 0] * y[..., 1] + a * y[..., 1] ** 2) / det
        gated = (d2 <= self._gate) | (y[..., 0] ** 2 + y[..., 1] ** 2 <= MIN_GATE_M ** 2)
        if not gated.any():
            return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
        # the negative log-likelihood's terms: an uncertain (new, coasting) track does not win an
        # observation over a settled one just because its wide covariance shrinks the distance
        cost = (d2 + np.log(det / (r[None, :] ** 2))) / self._gate
        w = self.settings.iou_weight
        if w > 0.0:
            tb = [bk.box if bk.has_box_now else None for bk in self._books]
            ob = [o.box_xyxy for o in obs]
            ti = [i for i, bx in enumerate(tb) if bx is not None]
            oj = [j for j, bx in enumerate(ob) if bx is not None]
            if ti and oj:
                iou = box_iou(np.array([tb[i] for i in ti]), np.array([ob[j] for j in oj]))
                if len(ti) == n and len(oj) == m:
                    cost += w * (1.0 - iou)
                else:
                    cost[np.ix_(ti, oj)] += w * (1.0 - iou)
        lc = self.settings.label_mismatch_cost
        if lc > 0.0:
            cost += lc * (np.array([bk.label for bk in self._books])[:, None]
                          != np.array([o.label for o in obs])[None, :])
        cost = np.where(gated, cost, _NOT_GATED)
        rows, cols = linear_sum_assignment(cost)
        ok = gated[rows, cols]
        return rows[ok].astype(np.intp), cols[ok].astype(np.intp)

    def _clip_speed(self, rows: NDArray[np.intp]) -> None:
        v = self._x[rows, 2:]
        speed = np.hypot(v[:, 0], v[:, 1])
        vmax = self.settings.max_speed_mps
        fast = speed > vmax
        if fast.any():
            self._x[rows[fast], 2:] = v[fast] * (vmax / speed[fast])[:, None]

    def _expired(self, b: _Book) -> bool:
        limit = self.settings.delete_misses if b.confirmed else self._max_tentative_misses
        return b.misses >= limit

    def _drop(self, keep: NDArray[np.bool_]) -> None:
        self._x, self._p, self._t = self._x[keep], self._p[keep], self._t[keep]
        self._books = [b for b, k in zip(self._books, keep.tolist(), strict=True) if k]

    def _birth(self, obs: list[Observation], z: NDArray[np.float64], r: NDArray[np.float64],
               stamp: float) -> None:
        if not obs:
            return
        k = len(obs)
        x = np.zeros((k, 4))
        x[:, :2] = z
        p = np.zeros((k, 4, 4))
        p[:, 0, 0] = p[:, 1, 1] = r
        p[:, 2, 2] = p[:, 3, 3] = self._v0_var
        self._x = np.concatenate([self._x, x])
        self._p = np.concatenate([self._p, p])
        self._t = np.concatenate([self._t, np.full(k, stamp)])
        for o in obs:
            self._books.append(_Book(self._next_id, o, stamp))
            self._next_id += 1

    def _publish(self) -> tuple[Track, ...]:
        x = self._x.copy()
        p = self._p.copy()
        x.flags.writeable = False
        p.flags.writeable = False
        self._tracks = tuple(
            Track(b.track_id, x[i, :2], x[i, 2:], p[i, :2, :2], p[i, 2:, 2:], b.label, b.radius_m, b.box,
                  b.confidence, b.tags, b.hits, b.misses, b.confirmed, b.last_update_s, b.point_indices,
                  b.source)
            for i, b in enumerate(self._books))
        return self._tracks
