"""Robot-centred bird's-eye costmap (paper eq. 2-3).

``C = w_goal*C_goal + w_obs*C_obs + w_obj*C_obj + C_trav + C_reflex``; one module per
term (:mod:`.goal`, :mod:`.obstacles`, :mod:`.social`, :mod:`.traversable`), the
combination and the documented bounds in :mod:`.bounds`, the per-cycle assembly in
:mod:`.builder`.
"""

from g2nav_safe.costmap.bounds import (
    CELL_TOLERANCE,
    GOAL_COST_MAX,
    LETHAL_COST,
    TERM_NAMES,
    combine,
    lethal_floor,
    term_bounds,
    total_bounds,
)
from g2nav_safe.costmap.builder import CostmapBuilder, build_costmap

__all__ = [
    "CELL_TOLERANCE",
    "GOAL_COST_MAX",
    "LETHAL_COST",
    "TERM_NAMES",
    "CostmapBuilder",
    "build_costmap",
    "combine",
    "lethal_floor",
    "term_bounds",
    "total_bounds",
]
