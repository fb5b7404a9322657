"""Stress scenarios: situations outside the ten of the README's table.

Each submodule holds one family and its own ``SCENARIOS`` mapping (name -> (description,
builder)), with builders of the same signature as :mod:`g2nav_safe.sim.scenarios`'
(``builder(rng, **params) -> Scenario``):

* :mod:`.hazards`: low obstacles, overhangs, kerbs and holes (the LiDAR's blind zone);
* :mod:`.liveness`: following a slow person, counterflow, dense crowds;
* :mod:`.goals`: starting at a wall, goals inside obstacles, behind walls, on untraversable ground.

``build_scenario(name)`` and ``g2nav-safe run --scenario NAME`` build them by name.
"""

from __future__ import annotations

from g2nav_safe.sim.stress import goals, hazards, liveness

#: name -> (one-line description, builder), all families
STRESS_SCENARIOS = {**hazards.SCENARIOS, **liveness.SCENARIOS, **goals.SCENARIOS}

__all__ = ["STRESS_SCENARIOS"]
