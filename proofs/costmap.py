"""Property 4: every costmap term within its documented bounds; lethal cells above the lethal floor.

Formulas checked (each imported, run on z3 reals through :class:`proofs.core.Z3Ops`):

* bounds: :func:`g2nav_safe.costmap.bounds.term_bounds`, :func:`~g2nav_safe.costmap.bounds.total_bounds`,
  :func:`~g2nav_safe.costmap.bounds.lethal_floor`, :func:`~g2nav_safe.costmap.bounds.combine`;
* ``C_goal``: :func:`g2nav_safe.costmap.goal.goal_cost` (Euclidean, with
  :func:`~g2nav_safe.costmap.goal.goal_norm_m`) and :func:`~g2nav_safe.costmap.goal.geodesic_cost`;
* ``C_obs``: :func:`g2nav_safe.costmap.obstacles.obstacle_cost` and
  :func:`~g2nav_safe.costmap.obstacles.is_lethal`;
* ``C_obj``: :func:`g2nav_safe.costmap.social.clip_score` and
  :func:`~g2nav_safe.costmap.social.truncated_gaussian`;
* ``C_trav``: :func:`g2nav_safe.costmap.traversable.trav_cost`;
* ``C_reflex``: :func:`g2nav_safe.costmap.builder.reflex_cost_clip` and
  :func:`~g2nav_safe.costmap.builder.reflex_paint`.

The weights and the other settings are z3 reals ranging over what
:class:`~g2nav_safe.config.CostmapSettings` validates (read from its field metadata).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import z3

from g2nav_safe.config import CostmapSettings, RobotSettings
from g2nav_safe.costmap.bounds import LETHAL_COST, combine, lethal_floor, term_bounds, total_bounds
from g2nav_safe.costmap.builder import reflex_cost_clip, reflex_paint
from g2nav_safe.costmap.goal import geodesic_cost, goal_cost, goal_norm_m
from g2nav_safe.costmap.obstacles import is_lethal, obstacle_cost
from g2nav_safe.costmap.social import clip_score, truncated_gaussian
from g2nav_safe.costmap.traversable import trav_cost
from proofs.core import (
    TIMEOUT_MS,
    Outcome,
    Result,
    Vars,
    Z3Ops,
    check,
    identity,
    in_range,
    maximum2,
    range_text,
    result,
    symbolic_settings,
)

#: The settings fields the costmap terms and their bounds depend on.
SETTINGS_FIELDS: tuple[str, ...] = ("w_goal", "w_obs", "w_obj", "score_min", "score_max", "trav_penalty",
                                    "reflex_cost_max", "resolution_m", "size_m", "cost_scaling_per_m",
                                    "inflation_radius_m", "trav_ramp_m")

ASSUMPTIONS_4 = f"""\
Settings: every field below is a real in its validated range (CostmapSettings' metadata):
{", ".join(range_text(CostmapSettings, n) for n in SETTINGS_FIELDS)};
{range_text(RobotSettings, 'footprint_radius_m')}. r = footprint/resolution, reach = (footprint + inflation)/resolution [cells].
Bounds (lo, hi) are term_bounds(settings) for each term; total_bounds and lethal_floor as the code computes them.
goal (euclidean): any distance d >= 0 and d_norm = goal_norm_m(size_m). goal (geodesic): any real
  relative distance and shift, d_norm > 0 (the clip bounds it; inf -> 1 in floating point is not modelled).
obs: any distance d >= 0 [cells]. exp is only known to satisfy exp(z) > 0, exp(z) <= 1 for z <= 0,
  exp(z) >= 1 for z >= 0. Also: is_lethal(d, r) -> obstacle_cost = LETHAL_COST.
obj: C_obj = clip_score(sum) for any real sum of the scored Gaussians; each Gaussian
  truncated_gaussian(q) in [0, 1] for any q >= 0 (the squared Mahalanobis distance).
trav: any d_out >= 0 [m].
reflex: the layer starts at 0; painting a disc with any real raw cost (clipped by reflex_cost_clip)
  keeps a cell in [lo, hi] (induction over the discs; the centre cell is painted the same way).
total: lo <= combine(...) <= hi for every term in its bounds and lethal in {{0, 1}}.
lethal floor: on a lethal cell (lethal = 1, obs = obstacle_cost(d) with is_lethal(d, r)), every other
  term in its bounds and any social score sum: combine(...) >= lethal_floor(settings).
Real arithmetic: the floating-point argument for the floor (w_obs*1.0 is exact, adding non-negative
terms never rounds below it) is in docs/costmap.md, not machine-checked; NaN inputs are not modelled."""


def _settings(vs: Vars) -> tuple[Any, list[Any]]:
    return symbolic_settings(CostmapSettings, SETTINGS_FIELDS, vs)


def _in(value: Any, bounds: tuple[Any, Any]) -> Any:
    return z3.And(bounds[0] <= value, value <= bounds[1])


def prove_costmap_term_bounds(combine_fn: Callable[..., Any] = combine,
                              obstacle_fn: Callable[..., Any] = obstacle_cost,
                              timeout_ms: int = TIMEOUT_MS) -> Result:
    """Property 4: each term within ``term_bounds``, the total within ``total_bounds``, lethal cells >= the floor."""
    started = time.perf_counter()
    outcomes: list[Outcome] = []

    def setup() -> tuple[Vars, Z3Ops, Any, list[Any], dict[str, tuple[Any, Any]]]:
        vs, ops = Vars(), Z3Ops()
        s, ranges = _settings(vs)
        return vs, ops, s, ranges, term_bounds(s, num=identity)

    # C_goal, Euclidean and geodesic
    vs, ops, s, ranges, b = setup()
    d = vs.real("dist_m")
    outcomes.append(check("goal_euclidean", _in(goal_cost(d, goal_norm_m(s.size_m), ops), b["goal"]),
                          ranges + [d >= 0], vs, ops, timeout_ms=timeout_ms))
    vs, ops, s, ranges, b = setup()
    rel, shift, norm = vs.reals("relative_m shift_m norm_m")
    outcomes.append(check("goal_geodesic", _in(geodesic_cost(rel, shift, norm, ops), b["goal"]),
                          ranges + [norm > 0], vs, ops, timeout_ms=timeout_ms))

    # C_obs
    vs, ops, s, ranges, b = setup()
    d, fp = vs.reals("d_cells footprint_radius_m")
    ranges += [in_range(fp, RobotSettings, "footprint_radius_m"), d >= 0]
    r_cells = fp / s.resolution_m
    reach = (fp + s.inflation_radius_m) / s.resolution_m
    obs = obstacle_fn(d, r_cells, reach, s.resolution_m, s.cost_scaling_per_m, ops)
    outcomes.append(check("obs", _in(obs, b["obs"]), ranges, vs, ops, timeout_ms=timeout_ms))
    outcomes.append(check("obs_lethal_is_lethal_cost", z3.Implies(is_lethal(d, r_cells), obs == LETHAL_COST),
                          ranges, vs, ops, timeout_ms=timeout_ms))

    # C_obj
    vs, ops, s, ranges, b = setup()
    acc = vs.real("sum_of_scored_gaussians")
    outcomes.append(check("obj", _in(clip_score(acc, s, ops), b["obj"]), ranges, vs, ops, timeout_ms=timeout_ms))
    vs, ops, s, ranges, b = setup()
    q = vs.real("q")
    outcomes.append(check("obj_gaussian_in_0_1", _in(truncated_gaussian(q, ops), (0, 1)), [q >= 0], vs, ops, timeout_ms=timeout_ms))

    # C_trav
    vs, ops, s, ranges, b = setup()
    d = vs.real("d_out_m")
    outcomes.append(check("trav", _in(trav_cost(d, s.trav_penalty, s.trav_ramp_m, ops), b["trav"]),
                          ranges + [d >= 0], vs, ops, timeout_ms=timeout_ms))

    # C_reflex: 0 is in bounds, and painting a disc keeps a cell in bounds
    vs, ops, s, ranges, b = setup()
    outcomes.append(check("reflex_initial", _in(z3.RealVal(0), b["reflex"]), ranges, vs, ops, timeout_ms=timeout_ms))
    vs, ops, s, ranges, b = setup()
    cell, raw = vs.reals("cell raw_cost")
    in_disc = vs.bool("in_disc")
    painted = reflex_paint(cell, reflex_cost_clip(raw, s.reflex_cost_max, ops), in_disc, ops)
    outcomes.append(check("reflex_paint", _in(painted, b["reflex"]), ranges + [_in(cell, b["reflex"])],
                          vs, ops, timeout_ms=timeout_ms))

    # the total, and the lethal floor
    vs, ops, s, ranges, b = setup()
    goal, obs_v, obj, trav, reflex, lethal = vs.reals("goal obs obj trav reflex lethal")
    terms = [_in(goal, b["goal"]), _in(obs_v, b["obs"]), _in(obj, b["obj"]), _in(trav, b["trav"]),
             _in(reflex, b["reflex"]), z3.Or(lethal == 0, lethal == 1)]
    lo, hi = total_bounds(s, maximum=maximum2, num=identity)
    total = combine_fn(goal, obs_v, obj, trav, reflex, lethal, s, maximum=maximum2)
    outcomes.append(check("total", _in(total, (lo, hi)), ranges + terms, vs, ops, timeout_ms=timeout_ms))

    vs, ops, s, ranges, b = setup()
    goal, obj, trav, reflex, d, fp = vs.reals("goal obj trav reflex d_cells footprint_radius_m")
    r_cells = fp / s.resolution_m
    reach = (fp + s.inflation_radius_m) / s.resolution_m
    obs = obstacle_fn(d, r_cells, reach, s.resolution_m, s.cost_scaling_per_m, ops)
    assume = ranges + [in_range(fp, RobotSettings, "footprint_radius_m"), d >= 0, is_lethal(d, r_cells),
                       _in(goal, b["goal"]), _in(obj, b["obj"]), _in(trav, b["trav"]), _in(reflex, b["reflex"])]
    total = combine_fn(goal, obs, obj, trav, reflex, 1, s, maximum=maximum2)
    outcomes.append(check("lethal_floor", total >= lethal_floor(s, num=identity), assume, vs, ops, timeout_ms=timeout_ms))
    return result("costmap_terms_within_bounds_and_lethal_floor", outcomes, ASSUMPTIONS_4, started)
