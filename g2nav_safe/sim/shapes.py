"""Moving shapes of the simulated world, shared by the crowd, the sensors and the metrics.

Every moving thing the LiDAR and the camera can see (people, the bags they carry)
is a vertical cylinder: a centre, a radius and a height band, all in the ``odom``
(world) frame. One :class:`DynamicShapes` value is a snapshot at one instant.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: shape kinds; ``person`` shapes are what perception tracks, ``bag`` shapes are carried objects
KINDS = ("person", "bag")


@dataclass(frozen=True)
class DynamicShapes:
    """Snapshot of all moving cylinders at one instant (odom frame).

    Attributes:
        xy: ``(M, 2)`` centres [m].
        radius_m: ``(M,)`` radii [m].
        z_m: ``(M, 2)`` height band ``(z_min, z_max)`` above the ground [m].
        velocity_xy: ``(M, 2)`` velocities [m/s].
        kind: ``(M,)`` entries of :data:`KINDS`.
        label: ``(M,)`` semantic labels for the camera (``"person"``, ``"bag"``, ...).
        owner: ``(M,)`` index of the agent a shape belongs to (a person owns itself, a bag its carrier).
    """

    xy: FloatArray
    radius_m: FloatArray
    z_m: FloatArray
    velocity_xy: FloatArray
    kind: tuple[str, ...]
    label: tuple[str, ...]
    owner: NDArray[np.int64]

    @staticmethod
    def empty() -> DynamicShapes:
        return DynamicShapes(np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2)), np.zeros((0, 2)), (), (),
                             np.zeros(0, dtype=np.int64))

    def __len__(self) -> int:
        return int(self.xy.shape[0])

    def of_kind(self, kind: str) -> NDArray[np.bool_]:
        """Bool mask of the shapes of ``kind``."""
        return np.array([k == kind for k in self.kind], dtype=bool)

    @staticmethod
    def concat(parts: list[DynamicShapes]) -> DynamicShapes:
        parts = [p for p in parts if len(p)]
        if not parts:
            return DynamicShapes.empty()
        return DynamicShapes(np.vstack([p.xy for p in parts]), np.concatenate([p.radius_m for p in parts]),
                             np.vstack([p.z_m for p in parts]), np.vstack([p.velocity_xy for p in parts]),
                             sum((p.kind for p in parts), ()), sum((p.label for p in parts), ()),
                             np.concatenate([p.owner for p in parts]))
