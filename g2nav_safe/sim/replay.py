"""Replay of recorded pedestrian trajectories (ETH/UCY) as a non-reactive crowd.

The recordings are the ETH/BIWI hotel and UCY zara sequences in the common
"Social-GAN" text format: one observation per line, four TAB-separated numbers
``frame_id ped_id x y`` (positions in metres), rows sorted by frame, a person
observed every 10 video frames = 0.4 s at 25 fps. Sources: Pellegrini et al.,
"You'll never walk alone", ICCV 2009 (ETH/BIWI); Lerner, Chrysanthou & Lischinski,
"Crowds by example", Eurographics 2007 (UCY).

A recorded person moves as recorded whatever the robot does: between two samples
the position is interpolated linearly and the velocity is the segment's finite
difference. A person is present (``active``) only from its first to its last
sample, and not inside a gap of its track (a jump of more than one frame step).
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.errors import G2NavError, InputError
from g2nav_safe.sim.shapes import DynamicShapes, FloatArray

logger = logging.getLogger(__name__)

__all__ = ["BusyMoment", "ReplayCrowd", "ReplayData", "Trajectories", "busiest_moment", "busiest_time",
           "default_data_dir", "find_replay_data", "list_replay_scenes", "load_trajectories", "replay_extent"]

#: video frame rate of the ETH/UCY recordings [frames/s]
FPS = 25.0
#: frames between two observations of one person in the recordings
FRAME_STEP = 10
#: environment variable naming the data root (the folder that holds ``pedestrians/``)
DATA_ENV = "G2NAV_DATA"
#: tolerance on times [s] when deciding whether a time is at a sample
_TIME_EPS_S = 1e-9


def default_data_dir(search_from: Sequence[Path] | None = None) -> Path:
    """The data root that holds ``pedestrians/``.

    ``$G2NAV_DATA`` if set; otherwise the first ``shared/data`` directory found in
    the search folders or any of their parents (so a repository checked out beside
    ``shared/`` finds ``../shared/data``).

    Args:
        search_from: folders to search upward from; default: the working directory and
            the folder of this file.

    Raises:
        G2NavError: ``$G2NAV_DATA`` is not a directory, or no ``shared/data`` was found.
    """
    env = os.environ.get(DATA_ENV)
    if env:
        root = Path(env).expanduser()
        if not root.is_dir():
            raise G2NavError(f"{DATA_ENV}={env!r} is not a directory; it must name the data root "
                             "(the folder that holds pedestrians/)")
        return root.resolve()
    bases = [Path.cwd(), Path(__file__).resolve().parent] if search_from is None else list(search_from)
    for base in bases:
        base = Path(base).resolve()
        for folder in (base, *base.parents):
            candidate = folder / "shared" / "data"
            if candidate.is_dir():
                return candidate
    raise G2NavError(f"no data directory: set {DATA_ENV} to the data root (the folder that holds "
                     f"pedestrians/), or place it at shared/data in or above {', '.join(map(str, bases))}")


def _looks_like_trajectory_file(path: Path) -> bool:
    """True if the first non-blank line has four numbers (the Social-GAN format)."""
    try:
        with path.open("r", encoding="utf-8", errors="replace") as fh:
            for line in fh:
                if line.strip():
                    parts = line.split()
                    if len(parts) != 4:
                        return False
                    try:
                        [float(p) for p in parts]
                    except ValueError:
                        return False
                    return True
    except OSError:
        return False
    return False


def list_replay_scenes(root: Path | str | None = None) -> dict[str, Path]:
    """Trajectory files of the recorded scenes, by scene name.

    A scene is a sub-folder of ``pedestrians/`` with a ``*.txt`` file in the
    Social-GAN format directly inside it (deeper folders such as ``original_ewap/``
    and files in other formats are ignored). A folder with one such file is named
    after the folder (``"biwi_hotel"``), one with several as ``"folder/stem"``.

    Args:
        root: the data root (holding ``pedestrians/``) or the ``pedestrians`` folder itself;
            default :func:`default_data_dir`.

    Raises:
        G2NavError: the folder does not exist.
    """
    base = default_data_dir() if root is None else Path(root)
    folder = base / "pedestrians" if (base / "pedestrians").is_dir() else base
    if not folder.is_dir():
        raise G2NavError(f"no pedestrian data at {folder}: expected a folder of scene folders")
    scenes: dict[str, Path] = {}
    for sub in sorted(p for p in folder.iterdir() if p.is_dir()):
        files = [f for f in sorted(sub.glob("*.txt")) if f.is_file() and _looks_like_trajectory_file(f)]
        for f in files:
            scenes[sub.name if len(files) == 1 else f"{sub.name}/{f.stem}"] = f
    return scenes


class ReplayData(NamedTuple):
    """What :func:`find_replay_data` found.

    Attributes:
        scenes: scene name -> trajectory file (empty if none).
        root: the data root searched, or ``None`` if none was found.
        problem: one line saying why there are no scenes and how to point
            ``$G2NAV_DATA`` at them; ``""`` when there are scenes.
    """

    scenes: dict[str, Path]
    root: Path | None
    problem: str


_HOW = (f"set {DATA_ENV} to the data root, the folder that holds pedestrians/ "
        f"(e.g. export {DATA_ENV}=/path/to/shared/data), or place it at shared/data in or above the "
        "working directory (../shared/data beside a checkout)")


def find_replay_data(root: Path | str | None = None) -> ReplayData:
    """The replayable scenes, or why there are none, without raising (for listings).

    Args:
        root: the data root; default :func:`default_data_dir`.
    """
    try:
        base = default_data_dir() if root is None else Path(root)
    except G2NavError as exc:
        reason = str(exc).split(";")[0] if os.environ.get(DATA_ENV) else "no ETH/UCY data found"
        return ReplayData({}, None, f"{reason}: {_HOW}")
    try:
        scenes = list_replay_scenes(base)
    except G2NavError:
        scenes = {}
    if not scenes:
        where = base / "pedestrians" if (base / "pedestrians").is_dir() else base
        return ReplayData({}, base, f"no ETH/UCY scenes (folders of Social-GAN *.txt files) in {where}: {_HOW}")
    return ReplayData(scenes, base, "")


@dataclass(frozen=True, eq=False)
class Trajectories:
    """Recorded tracks of ``P`` pedestrians, packed pedestrian by pedestrian.

    Rows ``offsets[i]:offsets[i+1]`` of ``frames``, ``times_s`` and ``xy`` are
    pedestrian ``i``'s observations in time order. Pedestrians are ordered by first
    appearance (then by id).

    Attributes:
        ids: ``(P,)`` pedestrian ids from the file.
        start_time_s: ``(P,)`` time of each pedestrian's first observation [s].
        end_time_s: ``(P,)`` time of its last observation [s].
        offsets: ``(P+1,)`` row offsets into the packed arrays.
        frames: ``(R,)`` video frame ids.
        times_s: ``(R,)`` ``frames / fps`` [s].
        xy: ``(R, 2)`` positions [m] in the recording's frame.
        frame_step: frames between two consecutive observations of one person.
        fps: video frame rate [frames/s].
        name: scene name (the file stem if loaded from a file).
        source: the file it was loaded from, if any.
    """

    ids: NDArray[np.int64]
    start_time_s: FloatArray
    end_time_s: FloatArray
    offsets: NDArray[np.int64]
    frames: NDArray[np.int64]
    times_s: FloatArray
    xy: FloatArray
    frame_step: int = FRAME_STEP
    fps: float = FPS
    name: str = ""
    source: Path | None = None

    @property
    def frame_step_s(self) -> float:
        """Time between two observations of one person [s] (0.4 s in ETH/UCY)."""
        return self.frame_step / self.fps

    @property
    def n_pedestrians(self) -> int:
        return int(self.ids.shape[0])

    @property
    def n_rows(self) -> int:
        return int(self.frames.shape[0])

    def track(self, i: int) -> tuple[FloatArray, FloatArray]:
        """``(times [s], xy [m])`` of pedestrian ``i`` (an index, not an id)."""
        a, b = int(self.offsets[i]), int(self.offsets[i + 1])
        return self.times_s[a:b], self.xy[a:b]

    @staticmethod
    def from_rows(frames: Any, ped_ids: Any, xy: Any, *, fps: float = FPS, frame_step: int = FRAME_STEP,
                  name: str = "", source: Path | None = None) -> Trajectories:
        """Pack observations given in any order.

        Args:
            frames: ``(R,)`` integer frame ids.
            ped_ids: ``(R,)`` integer pedestrian ids.
            xy: ``(R, 2)`` positions [m].
            fps: video frame rate [frames/s].
            frame_step: frames between two observations of one person; a larger jump is a gap.
            name: scene name.
            source: file of origin.

        Raises:
            InputError: shapes disagree, values are not finite, or a ``(frame, id)`` pair repeats.
        """
        f = np.asarray(frames)
        p = np.asarray(ped_ids)
        pts = np.asarray(xy, dtype=float)
        if f.ndim != 1 or f.shape != p.shape or pts.shape != (f.shape[0], 2):
            raise InputError("trajectories", "frames (R,), ped_ids (R,) and xy (R, 2)",
                             f"shapes {f.shape}, {p.shape}, {pts.shape}")
        if f.shape[0] == 0:
            raise InputError("trajectories", "at least one observation", "none")
        if not (np.isfinite(pts).all() and np.isfinite(f.astype(float)).all()):
            raise InputError("trajectories", "finite frame ids and positions", "non-finite values")
        if not (math.isfinite(fps) and fps > 0) or isinstance(frame_step, bool) or int(frame_step) < 1:
            raise InputError("trajectories.fps/frame_step", "fps > 0 and frame_step >= 1",
                             f"{fps}, {frame_step}")
        f = f.astype(np.int64)
        p = p.astype(np.int64)
        uid, inverse = np.unique(p, return_inverse=True)
        first_frame = np.full(uid.shape[0], np.iinfo(np.int64).max)
        np.minimum.at(first_frame, inverse, f)
        rank_of_uid = np.lexsort((uid, first_frame))  # by first appearance, then id
        rank = np.empty_like(rank_of_uid)
        rank[rank_of_uid] = np.arange(uid.shape[0])
        row_rank = rank[inverse]
        order = np.lexsort((f, row_rank))
        f, row_rank, pts = f[order], row_rank[order], pts[order]
        dup = (np.diff(f) == 0) & (np.diff(row_rank) == 0)
        if dup.any():
            k = int(np.flatnonzero(dup)[0])
            raise InputError("trajectories", "each (frame, pedestrian) pair once",
                             f"frame {f[k]} of pedestrian {uid[rank_of_uid[row_rank[k]]]} repeats")
        counts = np.bincount(row_rank, minlength=uid.shape[0])
        offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        times = f / float(fps)
        return Trajectories(ids=uid[rank_of_uid], start_time_s=times[offsets[:-1]].copy(),
                            end_time_s=times[offsets[1:] - 1].copy(), offsets=offsets, frames=f,
                            times_s=times, xy=pts, frame_step=int(frame_step), fps=float(fps), name=name,
                            source=source)


def load_trajectories(path: Path | str, *, fps: float = FPS, frame_step: int = FRAME_STEP) -> Trajectories:
    """Read a Social-GAN format file (``frame_id ped_id x y`` per line, TAB-separated).

    Blank lines are skipped. Frame and pedestrian ids may be written as floats
    (``10.0``) but must be whole numbers.

    Args:
        path: the file.
        fps: video frame rate [frames/s] (25 for ETH/UCY).
        frame_step: frames between two observations of one person (10 for ETH/UCY).

    Raises:
        InputError: a malformed line, named as ``file:line`` -- not four columns, a
            value that is not a number, not finite or not whole, a frame id smaller
            than the line before, or a ``(frame, id)`` pair that occurs twice;
            or a file with no observation.
        G2NavError: the file cannot be read.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise G2NavError(f"cannot read pedestrian trajectories from {path}: {exc}") from exc
    frames: list[int] = []
    ids: list[int] = []
    xs: list[float] = []
    ys: list[float] = []
    seen: set[tuple[int, int]] = set()
    prev_frame: int | None = None
    names = ("frame_id", "ped_id", "x", "y")
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        where = f"{path}:{lineno}"
        parts = line.split()
        if len(parts) != 4:
            raise InputError(where, "4 TAB-separated columns: frame_id ped_id x y",
                             f"got {len(parts)} columns: {line.strip()[:80]!r}")
        values = []
        for name, token in zip(names, parts):
            try:
                value = float(token)
            except ValueError:
                raise InputError(where, f"a number for {name}", f"got {token!r}") from None
            if not math.isfinite(value):
                raise InputError(where, f"a finite number for {name}", f"got {token!r}")
            values.append(value)
        frame_f, ped_f, x, y = values
        if not (frame_f.is_integer() and ped_f.is_integer()) or frame_f < 0:
            raise InputError(where, "whole numbers for frame_id (>= 0) and ped_id",
                             f"got {parts[0]!r} and {parts[1]!r}")
        frame, ped = int(frame_f), int(ped_f)
        if prev_frame is not None and frame < prev_frame:
            raise InputError(where, "frame ids in non-decreasing order",
                             f"frame {frame} after frame {prev_frame}")
        if (frame, ped) in seen:
            raise InputError(where, "each (frame_id, ped_id) pair once",
                             f"frame {frame}, pedestrian {ped} repeats")
        seen.add((frame, ped))
        prev_frame = frame
        frames.append(frame)
        ids.append(ped)
        xs.append(x)
        ys.append(y)
    if not frames:
        raise InputError(str(path), "at least one observation", "no data lines")
    traj = Trajectories.from_rows(np.array(frames, dtype=np.int64), np.array(ids, dtype=np.int64),
                                  np.column_stack([xs, ys]), fps=fps, frame_step=frame_step,
                                  name=path.stem, source=path)
    logger.info("loaded %d observations of %d pedestrians from %s", traj.n_rows, traj.n_pedestrians, path)
    return traj


def replay_extent(traj: Trajectories) -> tuple[float, float, float, float]:
    """``(xmin, ymin, xmax, ymax)`` [m] of all observations, in the recording's frame."""
    lo = traj.xy.min(axis=0)
    hi = traj.xy.max(axis=0)
    return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))


class BusyMoment(NamedTuple):
    """A busy moment of a recording.

    Attributes:
        time_s: replay time [s] (use it as ``ReplayCrowd(t0_s=...)``).
        people: people present at ``time_s`` (with a duration: the mean over the window).
        centroid_xy: mean position [m] of the people present at ``time_s`` (recording frame).
    """

    time_s: float
    people: float
    centroid_xy: tuple[float, float]


def busiest_moment(traj: Trajectories, duration_s: float = 0.0) -> BusyMoment:
    """The observation time with the most people present (earliest on a tie).

    With ``duration_s > 0``: the start of the window ``[t, t + duration_s]`` with the
    most people on average over the observation times (0.4 s grid, empty frames count
    as zero), among windows that end within the recording if there are any.

    Args:
        traj: the recording.
        duration_s: window length [s], >= 0.

    Raises:
        InputError: ``duration_s`` is negative or not finite.
    """
    if not (isinstance(duration_s, (int, float)) and math.isfinite(duration_s) and duration_s >= 0):
        raise InputError("busiest_moment.duration_s", "a finite number >= 0", repr(duration_s))
    frames, counts = np.unique(traj.frames, return_counts=True)
    times = frames / traj.fps
    if duration_s > 0.0:
        csum = np.concatenate([[0], np.cumsum(counts)])
        end = np.searchsorted(times, times + duration_s + _TIME_EPS_S, side="right")
        slots = math.floor(duration_s / traj.frame_step_s + 1e-9) + 1
        score = (csum[end] - csum[np.arange(times.shape[0])]) / slots
        fits = times + duration_s <= times[-1] + _TIME_EPS_S
        if fits.any():
            score = np.where(fits, score, -np.inf)
    else:
        score = counts.astype(float)
    k = int(np.argmax(score))
    at = traj.frames == frames[k]
    centroid = traj.xy[at].mean(axis=0)
    return BusyMoment(time_s=float(times[k]), people=float(score[k]),
                      centroid_xy=(float(centroid[0]), float(centroid[1])))


def busiest_time(traj: Trajectories, duration_s: float = 0.0) -> float:
    """Replay time [s] of :func:`busiest_moment`: a ``t0_s`` that starts an episode in the crowd."""
    return busiest_moment(traj, duration_s).time_s


class ReplayCrowd:
    """Recorded pedestrians replayed as a crowd that ignores the robot.

    Same interface as :class:`g2nav_safe.sim.crowd.Crowd`: ``positions``,
    ``velocities``, ``radii``, ``active``, ``step(...)`` and ``shapes(t_s)``.
    Episode time ``t`` is replay time ``t + t0_s``; the state after construction
    is at ``t = 0`` and ``step(dt_s, t_s, ...)`` moves it to ``t_s + dt_s``.
    Recorded positions ``p`` are placed in the world (odom) frame as
    ``R(rotation_rad) p + offset_xy``.

    Args:
        traj: the recording.
        t0_s: replay time at episode time 0 [s].
        offset_xy: translation ``(x, y)`` [m] applied after the rotation.
        rotation_rad: rotation [rad] of the recording about its origin.
        radius_m: radius of every person [m].
        max_agents: keep at most this many pedestrians: those still to be seen at
            ``t0_s`` (and, with a window, seen inside it), earliest first.
        window: ``(xmin, ymin, xmax, ymax)`` [m] in the world frame; a person is active
            only while inside it. ``None``: no limit.
        height_m: height of every person [m] (the shape spans ``(0, height_m)``).

    Raises:
        InputError: a bad transform, radius, window or ``max_agents``.
    """

    def __init__(self, traj: Trajectories, *, t0_s: float = 0.0, offset_xy: Any = (0.0, 0.0),
                 rotation_rad: float = 0.0, radius_m: float = 0.25, max_agents: int | None = None,
                 window: Any = None, height_m: float = 1.75) -> None:
        if not isinstance(traj, Trajectories):
            raise InputError("traj", "a Trajectories", type(traj).__name__)
        for name, value in (("t0_s", t0_s), ("rotation_rad", rotation_rad)):
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise InputError(f"replay.{name}", "a finite number", repr(value))
        for name, value in (("radius_m", radius_m), ("height_m", height_m)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise InputError(f"replay.{name}", "a finite number > 0", repr(value))
        offset = np.asarray(offset_xy, dtype=float)
        if offset.shape != (2,) or not np.isfinite(offset).all():
            raise InputError("replay.offset_xy", "a pair of finite numbers", repr(offset_xy))
        if max_agents is not None and (isinstance(max_agents, bool) or not isinstance(max_agents, int)
                                       or max_agents < 0):
            raise InputError("replay.max_agents", "an integer >= 0 or None", repr(max_agents))
        box: FloatArray | None = None
        if window is not None:
            box = np.asarray(window, dtype=float)
            if box.shape != (4,) or not np.isfinite(box).all() or box[2] <= box[0] or box[3] <= box[1]:
                raise InputError("replay.window", "(xmin, ymin, xmax, ymax) with xmin < xmax, ymin < ymax",
                                 repr(window))
        self.traj = traj
        self.t0_s = float(t0_s)
        self._window = box
        c, s = math.cos(rotation_rad), math.sin(rotation_rad)
        self._rot = np.array([[c, -s], [s, c]])
        world_xy = traj.xy @ self._rot.T + offset

        # which pedestrians become agents
        candidates = np.flatnonzero(traj.end_time_s >= self.t0_s - _TIME_EPS_S)
        if box is not None:
            inside = ((world_xy[:, 0] >= box[0]) & (world_xy[:, 0] <= box[2])
                      & (world_xy[:, 1] >= box[1]) & (world_xy[:, 1] <= box[3])
                      & (traj.times_s >= self.t0_s - traj.frame_step_s))
            owner = np.repeat(np.arange(traj.n_pedestrians), np.diff(traj.offsets))
            seen_inside = np.bincount(owner[inside], minlength=traj.n_pedestrians) > 0
            candidates = candidates[seen_inside[candidates]]
        if max_agents is not None:
            candidates = candidates[:max_agents]  # pedestrians are stored by first appearance
        self._ped = candidates
        n = candidates.shape[0]
        self._n = n

        # packed rows of the chosen pedestrians; key = rank * span + time, sorted
        lo, hi = traj.offsets[candidates], traj.offsets[candidates + 1]
        counts = hi - lo
        rows = np.concatenate([np.arange(a, b) for a, b in zip(lo, hi)]) if n else np.zeros(0, dtype=np.int64)
        self._first = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64) if n else rows
        self._last = self._first + counts - 1
        self._times = traj.times_s[rows]
        self._xy = world_xy[rows]
        frames = traj.frames[rows]
        self._span_s = float(traj.times_s.max() - min(traj.times_s.min(), 0.0)) + 10.0
        rank = np.repeat(np.arange(n), counts)
        self._keys = rank * self._span_s + self._times
        # segment k -> k+1 is a gap if the frames jump by more than one step (and at a track's last row)
        gap = np.ones(rows.shape[0], dtype=bool)
        if rows.shape[0] > 1:
            gap[:-1] = (np.diff(frames) > traj.frame_step) | (rank[1:] != rank[:-1])
        self._gap_after = gap
        seg_dt = np.ones(rows.shape[0])
        seg_dxy = np.zeros((rows.shape[0], 2))
        if rows.shape[0] > 1:
            seg_dt[:-1] = np.diff(self._times)
            seg_dxy[:-1] = np.diff(self._xy, axis=0)
        seg_dt = np.where(gap | (seg_dt <= 0), 1.0, seg_dt)
        self._seg_dt = seg_dt
        self._seg_vel = np.where(gap[:, None], 0.0, seg_dxy / seg_dt[:, None])

        self._radius = np.full(n, float(radius_m))
        self._height_m = float(height_m)
        self._positions = np.zeros((n, 2))
        self._velocities = np.zeros((n, 2))
        self._active = np.zeros(n, dtype=bool)
        self._time_s = 0.0
        self.set_time(0.0)
        logger.debug("replay of %s: %d of %d pedestrians from t0 = %.1f s", traj.name or "trajectories", n,
                     traj.n_pedestrians, self.t0_s)

    # ----------------------------------------------------------------- state
    @property
    def n_agents(self) -> int:
        return self._n

    @property
    def pedestrian_ids(self) -> NDArray[np.int64]:
        """``(N,)`` the recording's pedestrian id of each agent."""
        return self.traj.ids[self._ped].copy()

    @property
    def positions(self) -> FloatArray:
        """``(N, 2)`` centres [m] (world frame); inactive agents keep their last value."""
        return self._positions.copy()

    @property
    def velocities(self) -> FloatArray:
        """``(N, 2)`` velocities [m/s] (zero while inactive)."""
        return self._velocities.copy()

    @property
    def radii(self) -> FloatArray:
        """``(N,)`` radii [m]."""
        return self._radius.copy()

    @property
    def active(self) -> NDArray[np.bool_]:
        """``(N,)`` True while a person is in the recording (and inside the window)."""
        return self._active.copy()

    @property
    def time_s(self) -> float:
        """Episode time of the current state [s]."""
        return self._time_s

    def set_time(self, t_s: float) -> None:
        """Put every agent where the recording has it at episode time ``t_s`` [s]."""
        if not (isinstance(t_s, (int, float)) and math.isfinite(t_s)):
            raise InputError("replay.t_s", "a finite number", repr(t_s))
        self._time_s = float(t_s)
        n = self._n
        if n == 0:
            return
        t = self.t0_s + float(t_s)
        rank = np.arange(n)
        k = np.searchsorted(self._keys, rank * self._span_s + t + _TIME_EPS_S, side="right") - 1
        k = np.clip(k, self._first, self._last)
        t_k = self._times[k]
        present = (t >= self._times[self._first] - _TIME_EPS_S) & (t <= self._times[self._last] + _TIME_EPS_S)
        at_sample = np.abs(t - t_k) <= _TIME_EPS_S
        gap = self._gap_after[k]
        present &= at_sample | ~gap
        frac = np.where(gap, 0.0, np.clip((t - t_k) / self._seg_dt[k], 0.0, 1.0))
        k1 = np.where(gap, k, k + 1)
        xy = self._xy[k] + frac[:, None] * (self._xy[k1] - self._xy[k])
        vel = self._seg_vel[k]
        # at the last sample of a track (or before a gap) keep the velocity of the segment leading to it
        prev = np.maximum(k - 1, self._first)
        use_prev = gap & (k > self._first) & ~self._gap_after[prev]
        vel = np.where(use_prev[:, None], self._seg_vel[prev], vel)
        if self._window is not None:
            w = self._window
            present &= (xy[:, 0] >= w[0]) & (xy[:, 0] <= w[2]) & (xy[:, 1] >= w[1]) & (xy[:, 1] <= w[3])
        self._positions = np.where(present[:, None], xy, self._positions)
        self._velocities = np.where(present[:, None], vel, 0.0)
        self._active = present

    def step(self, dt_s: float, t_s: float, robot_xy: Any = None, robot_velocity_xy: Any = None,
             robot_radius_m: float = 0.0) -> None:
        """Move to episode time ``t_s + dt_s``; the robot arguments are ignored (non-reactive).

        Raises:
            InputError: ``dt_s`` is not a finite number > 0 or ``t_s`` is not finite.
        """
        if not (isinstance(dt_s, (int, float)) and math.isfinite(dt_s) and dt_s > 0):
            raise InputError("replay.step.dt_s", "a finite number > 0", repr(dt_s))
        if not (isinstance(t_s, (int, float)) and math.isfinite(t_s)):
            raise InputError("replay.step.t_s", "a finite number", repr(t_s))
        self.set_time(float(t_s) + float(dt_s))

    def shapes(self, t_s: float) -> DynamicShapes:
        """Cylinders of the active persons at the current state (kind ``"person"``, owner = agent index).

        Args:
            t_s: episode time [s]; accepted for interface parity with ``Crowd``, the
                state is the one set by the last :meth:`step` / :meth:`set_time`.
        """
        idx = np.flatnonzero(self._active)
        m = idx.shape[0]
        return DynamicShapes(xy=self._positions[idx].copy(), radius_m=self._radius[idx].copy(),
                             z_m=np.tile([0.0, self._height_m], (m, 1)).reshape(m, 2),
                             velocity_xy=self._velocities[idx].copy(), kind=("person",) * m,
                             label=("person",) * m, owner=idx.astype(np.int64))

