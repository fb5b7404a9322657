"""Documented bounds of the costmap terms and the one formula that combines them.

Paper eq. 2-3 (G2-Nav), with the reflex injection added by this project::

    C = w_goal * C_goal + w_obs * C_obs + w_obj * C_obj_eff + C_trav + C_reflex

    C_obj_eff = C_obj                 on free cells
              = max(C_obj, 0)         on lethal cells

Term bounds (each is enforced by the code that builds the term):

=========  ===============================  ======================================
term       range                            why
=========  ===============================  ======================================
goal       [0, 1]                           ``min(1, dist / d_norm)``
obs        [0, LETHAL_COST] = [0, 1]        lethal = 1, decay ``exp(-k d) <= 1``
obj        [score_min, score_max] = [-1,5]  sum of scored Gaussians, then clipped
trav       [0, trav_penalty]                ``penalty * min(1, d_out / ramp)``
reflex     [0, reflex_cost_max]             injected disc costs, clipped
=========  ===============================  ======================================

Consequences used by the planner, the guards and the z3 proofs:

* ``total_bounds``: ``lo = w_obj * score_min``, ``hi = w_goal + w_obs + w_obj * score_max
  + trav_penalty + reflex_cost_max``.
* ``lethal_floor``: on a lethal cell every term except ``w_obs * C_obs`` is >= 0 (the
  negative part of ``C_obj`` is dropped there), so the total is >= ``w_obs * LETHAL_COST``
  whatever the social scores: a leader's attraction never cancels a wall.

Both bounds are computed by :func:`combine` itself, applied to the extreme term values,
so they hold exactly in floating point too: IEEE rounding is monotone, and the code and
the bound evaluate the same expression in the same order.

:func:`combine` uses only ``+``, ``*`` and one ``maximum``, so it works elementwise on
numpy arrays, on plain floats, and on symbolic values when a proof passes its own
``maximum`` (e.g. ``lambda a, b: z3.If(a >= b, a, b)``) and a 0/1 ``lethal``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from g2nav_safe.config import CostmapSettings

#: Value of ``C_obs`` on a lethal cell (inside the robot's footprint radius of an obstacle).
LETHAL_COST: float = 1.0

#: Upper bound of ``C_goal``.
GOAL_COST_MAX: float = 1.0

#: Tolerance [cells] when comparing a distance in cells with a radius in cells, so a radius
#: that is a whole number of cells (0.3 m at 0.05 m = 6 cells) includes that ring exactly
#: even though ``6 * 0.05 != 0.3`` in floating point.
CELL_TOLERANCE: float = 1e-9

TERM_NAMES: tuple[str, ...] = ("goal", "obs", "obj", "trav", "reflex")


def term_bounds(settings: CostmapSettings, num: Callable[[Any], Any] = float) -> dict[str, tuple[Any, Any]]:
    """Closed interval ``(lo, hi)`` of each unweighted term, keyed by layer name.

    ``num`` converts the settings' values (a proof passes the identity for symbolic settings).
    """
    return {
        "goal": (0.0, GOAL_COST_MAX),
        "obs": (0.0, LETHAL_COST),
        "obj": (num(settings.score_min), num(settings.score_max)),
        "trav": (0.0, num(settings.trav_penalty)),
        "reflex": (0.0, num(settings.reflex_cost_max)),
    }


def combine(goal: Any, obs: Any, obj: Any, trav: Any, reflex: Any, lethal: Any,
            settings: CostmapSettings,
            maximum: Callable[[Any, Any], Any] = np.maximum) -> Any:
    """Total cost from the unweighted terms (paper eq. 2-3 plus the reflex term).

    Args:
        goal: ``C_goal`` in [0, 1].
        obs: ``C_obs`` in [0, 1].
        obj: ``C_obj`` in [score_min, score_max].
        trav: ``C_trav`` in [0, trav_penalty].
        reflex: ``C_reflex`` in [0, reflex_cost_max].
        lethal: bool mask or 0/1 value; where set, the negative part of ``obj`` is dropped.
        settings: the weights ``w_goal``, ``w_obs``, ``w_obj``.
        maximum: elementwise max; a proof passes a symbolic one.

    Returns:
        The total cost, same shape/kind as the inputs.
    """
    # obj + lethal*(max(obj,0) - obj) is exactly max(obj, 0) on lethal cells and exactly
    # obj elsewhere (x - x == 0 and 0 - x == -x are exact in IEEE arithmetic).
    obj_eff = obj + lethal * (maximum(obj, 0.0) - obj)
    return (settings.w_goal * goal + settings.w_obs * obs + settings.w_obj * obj_eff
            + trav + reflex)


def total_bounds(settings: CostmapSettings, maximum: Callable[[Any, Any], Any] = max,
                 num: Callable[[Any], Any] = float) -> tuple[Any, Any]:
    """``(lo, hi)`` of the total cost over all valid term values.

    ``maximum`` and ``num`` as in :func:`combine` and :func:`term_bounds` (a proof passes
    symbolic ones).
    """
    b = term_bounds(settings, num)
    lo = combine(b["goal"][0], b["obs"][0], b["obj"][0], b["trav"][0], b["reflex"][0], 0, settings,
                 maximum=maximum)
    hi = combine(b["goal"][1], b["obs"][1], b["obj"][1], b["trav"][1], b["reflex"][1], 0, settings,
                 maximum=maximum)
    return num(lo), num(hi)


def lethal_floor(settings: CostmapSettings, num: Callable[[Any], Any] = float) -> Any:
    """Lowest total cost a lethal cell can have: ``w_obs * LETHAL_COST``."""
    return num(settings.w_obs * LETHAL_COST)
