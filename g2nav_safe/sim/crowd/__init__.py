"""Simulated pedestrians: the crowd's specs, the social-force model, and scripted paths.

- :mod:`g2nav_safe.sim.crowd.specs`: :class:`AgentSpec`, :class:`BagSpec`,
  :class:`SocialForceParams` and the :class:`WallGeometry` protocol;
- :mod:`g2nav_safe.sim.crowd.social_force`: :class:`Crowd`, the vectorised
  social-force crowd (equations and integration in its docstring);
- :mod:`g2nav_safe.sim.crowd.scripted`: :class:`ScriptedPaths`, the polylines
  scripted agents follow exactly.

Replayed ETH/UCY people are :class:`g2nav_safe.sim.replay.ReplayCrowd` (same interface
as :class:`Crowd`). The crowd's timing, ``bench_crowd``, is in :mod:`g2nav_safe.bench`.
"""

from g2nav_safe.sim.crowd.scripted import ScriptedPaths
from g2nav_safe.sim.crowd.social_force import ROBOT_AT_REST_MPS, Crowd
from g2nav_safe.sim.crowd.specs import AgentSpec, BagSpec, SocialForceParams, WallGeometry

__all__ = ["ROBOT_AT_REST_MPS", "AgentSpec", "BagSpec", "Crowd", "ScriptedPaths", "SocialForceParams",
           "WallGeometry"]
