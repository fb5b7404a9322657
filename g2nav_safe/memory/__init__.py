"""Obstacle memory: what the stack saw, kept in the odom frame (see :mod:`.obstacle_memory`).

* :class:`ObstacleMemory`: obstacle voxels (unregistered points in the height band, and drops)
  and seen-free ground cells, cleared by rays that pass through them or by age, in a
  rolling window around the robot;
* :class:`MemoryView`: the memory seen from one pose, what ``GuardInput.memory`` holds:
  ``resolution_m``, ``cell_state(xy_robot) -> (K,) int8`` (:data:`UNKNOWN` 0,
  :data:`FREE` 1, :data:`OBSTACLE` 2), ``free_time(xy_robot)``, ``mark_free_disc(center_xy_odom, radius_m)``.
"""

from g2nav_safe.memory.obstacle_memory import (
    FREE,
    OBSTACLE,
    UNKNOWN,
    MemoryUpdate,
    MemoryView,
    ObstacleMemory,
)

__all__ = ["FREE", "OBSTACLE", "UNKNOWN", "MemoryUpdate", "MemoryView", "ObstacleMemory"]
