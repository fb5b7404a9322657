"""The ground-truth stand-in for perception: tracks what the LiDAR actually saw, from a simulator's truth.

:class:`GroundTruthPerception` reads ``frame.truth`` (anything with the attributes of
:class:`GroundTruth`; the simulator's is :class:`~g2nav_safe.sim.runner.SimTruth`) and
produces what a perception stage would:

* **tracks**: a shape of kind ``person`` is tracked when at least ``noise.min_points``
  LiDAR points hit it and its centre is within ``noise.max_range_m`` of the robot; its
  position relative to the true pose and its world velocity rotated into the robot
  frame each get Gaussian noise (``noise.position_m``, ``noise.velocity_mps``); the
  score is left unset (the default score until social context exists), the stamp is the
  frame's time. Bags and other non-person shapes are never tracked.
* **the registered mask**: a point is registered when it hit a tracked person; it
  travels with the frame's points in one :class:`~g2nav_safe.perception.types.RegisteredCloud`.
* **the traversable mask**: the truth's mask of the costmap's size and resolution, only
  when some ground of the world is not traversable (else ``None``).

Randomness: four standard normals per tracked person, in shape order, from the
generator given at construction; :meth:`GroundTruthPerception.reset` rewinds it.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from g2nav_safe.config import StackSettings
from g2nav_safe.errors import ConfigError, InputError
from g2nav_safe.perception.base import SensorFrame
from g2nav_safe.perception.types import PerceptionResult, RegisteredCloud
from g2nav_safe.types import Pose2D, TrackedObject, TraversableMask

__all__ = ["GroundTruth", "GroundTruthPerception", "TrackNoise"]


@dataclass(frozen=True)
class TrackNoise:
    """Noise of the ground-truth stand-in for perception.

    Attributes:
        position_m: position noise (std) [m].
        velocity_mps: velocity noise (std) [m/s].
        min_points: a person is tracked once the LiDAR returns this many points on them.
        max_range_m: and they are within this range [m].

    Raises:
        ConfigError: a negative or non-finite value (the field is named).
    """

    position_m: float = 0.05
    velocity_mps: float = 0.1
    min_points: int = 5
    max_range_m: float = 15.0

    def __post_init__(self) -> None:
        for name in ("position_m", "velocity_mps", "max_range_m"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v) or v < 0.0:
                raise ConfigError(f"track_noise.{name}", v, "a finite number >= 0")
        m = self.min_points
        if not isinstance(m, (int, np.integer)) or isinstance(m, bool) or m < 1:
            raise ConfigError("track_noise.min_points", m, "an integer >= 1")


class GroundTruth(Protocol):
    """What :class:`GroundTruthPerception` needs from ``SensorFrame.truth``.

    Attributes:
        pose: the robot's true pose (world frame) at the frame's time.
        shapes: the moving shapes at that time (world frame): ``xy``, ``velocity_xy``,
            ``radius_m``, ``kind``, ``label``, ``owner`` per shape (as
            :class:`~g2nav_safe.sim.shapes.DynamicShapes`).
        hit: ``(N,)`` int, per LiDAR point of the frame: the index of the shape it hit, ``< 0`` none.
    """

    pose: Pose2D
    shapes: Any

    @property
    def hit(self) -> np.ndarray: ...

    def traversable_mask(self, size_m: float, resolution_m: float) -> TraversableMask | None:
        """Traversable ground around the robot (robot frame), ``None`` if all ground is."""
        ...


class GroundTruthPerception:
    """Perception from the simulator's ground truth, with sensor-like noise.

    Args:
        settings: the costmap's ``size_m`` and ``resolution_m`` size the traversable mask
            (default: the default settings).
        noise: the track noise (default :class:`TrackNoise`).
        rng: the generator the noise is drawn from, or a seed (default: seed 0).
    """

    name = "ground-truth"

    def __init__(self, settings: StackSettings | None = None, *, noise: TrackNoise | None = None,
                 rng: np.random.Generator | int | None = None) -> None:
        settings = settings if settings is not None else StackSettings()
        if noise is not None and not isinstance(noise, TrackNoise):
            raise InputError("noise", "a TrackNoise", f"got {type(noise).__name__}")
        self.noise = noise if noise is not None else TrackNoise()
        self.mask_size_m = float(settings.costmap.size_m)
        self.mask_resolution_m = float(settings.costmap.resolution_m)
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(0 if rng is None else rng)
        self._rng_state = copy.deepcopy(self.rng.bit_generator.state)

    def reset(self) -> None:
        """Rewind the noise generator to its state at construction (the stand-in keeps no tracks)."""
        self.rng.bit_generator.state = copy.deepcopy(self._rng_state)

    def perceive(self, frame: SensorFrame) -> PerceptionResult:
        """Tracks, registered cloud and ground mask of ``frame``, from ``frame.truth``.

        Raises:
            InputError: ``frame`` is not a :class:`SensorFrame`, it has no truth, or its
                truth does not match its points.
        """
        if not isinstance(frame, SensorFrame):
            raise InputError("frame", "a perception SensorFrame", f"got {type(frame).__name__}")
        truth = frame.truth
        if truth is None:
            raise InputError("frame.truth", "the simulator's ground truth (true pose, shapes, LiDAR hit ids): "
                             "ground-truth perception runs only in the simulator", "the frame has none")
        for attr in ("pose", "shapes", "hit", "traversable_mask"):
            if not hasattr(truth, attr):
                raise InputError(f"frame.truth.{attr}", "ground truth with pose, shapes, hit and traversable_mask",
                                 f"a {type(truth).__name__} has no {attr!r}")
        hit = np.asarray(truth.hit)
        if hit.shape != (len(frame.points_xyz),) or not np.issubdtype(hit.dtype, np.integer):
            raise InputError("frame.truth.hit", f"an ({len(frame.points_xyz)},) int array aligned with the points",
                             f"shape {hit.shape}, dtype {hit.dtype}")
        objects, registered = self._tracks(truth.shapes, hit, truth.pose, frame.time_s)
        trav = truth.traversable_mask(self.mask_size_m, self.mask_resolution_m)
        cloud = RegisteredCloud(frame.points_xyz, registered, frame.points_stamp_s)
        return PerceptionResult(stamp_s=frame.time_s, cloud=cloud, objects=objects, traversable=trav)

    def _tracks(self, shapes: Any, hit: np.ndarray, pose: Pose2D, stamp_s: float
                ) -> tuple[tuple[TrackedObject, ...], np.ndarray]:
        noise, rng = self.noise, self.rng
        n = len(shapes)
        person = np.array([k == "person" for k in shapes.kind], dtype=bool)
        seen = hit[(hit >= 0) & (hit < n)]
        counts = np.bincount(seen, minlength=n) if n else np.zeros(0, dtype=np.int64)
        c, s = math.cos(pose.theta), math.sin(pose.theta)
        rot = np.array([[c, s], [-s, c]])  # world -> robot rotation
        objects: list[TrackedObject] = []
        tracked = np.zeros(n, dtype=bool)
        for i in np.flatnonzero(person & (counts >= noise.min_points)):
            rel = rot @ (shapes.xy[i] - pose.xy)
            if float(np.hypot(*rel)) > noise.max_range_m:
                continue
            e = rng.standard_normal(4)
            p = rel + noise.position_m * e[:2]
            v = rot @ shapes.velocity_xy[i] + noise.velocity_mps * e[2:]
            objects.append(TrackedObject(int(shapes.owner[i]), p, v, float(shapes.radius_m[i]), None,
                                         shapes.label[i], stamp_s=float(stamp_s)))
            tracked[i] = True
        registered = np.zeros(len(hit), dtype=bool)
        if tracked.any():
            ok = (hit >= 0) & (hit < n)
            registered[ok] = tracked[hit[ok]]
        return tuple(objects), registered
