"""The control stack's two stages and the stamped results that pass between them.

- :mod:`g2nav_safe.stack.planning`: costmap + planner with fallback (may be slow);
- :mod:`g2nav_safe.stack.follow`: Pure Pursuit + the guard chain, on every LiDAR frame;
- :mod:`g2nav_safe.stack.stamped`: :class:`Stamped` results and the :class:`Latest` mailbox;
- :mod:`g2nav_safe.stack.input_gate`: the input no stage can use, refused before either runs.

:class:`g2nav_safe.pipeline.ControlStack` composes them.
"""

from g2nav_safe.stack.follow import FollowResult, FollowStage, build_chain
from g2nav_safe.stack.planning import Plan, PlanningStage, move_trajectory
from g2nav_safe.stack.stamped import Latest, Stamped

__all__ = ["FollowResult", "FollowStage", "Latest", "Plan", "PlanningStage", "Stamped", "build_chain",
           "move_trajectory"]
