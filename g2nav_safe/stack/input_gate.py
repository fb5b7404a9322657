"""The control stack's input gate: a cycle input no stage can use is refused before either stage runs.

:func:`refusal` is what :class:`~g2nav_safe.pipeline.ControlStack` asks first in
``plan``, ``follow`` and ``step``. It answers with the
:class:`~guards.input_check.InputProblem` (the field, the reason to STOP with) or ``None``:

==========================  ==========================================================
input                       reason
==========================  ==========================================================
not a ``CycleInput``        MALFORMED_INPUT (field ``input``; ``step(None)`` included)
``time_s``                  MALFORMED_INPUT (not a finite number)
``pose``                    NONFINITE_ODOMETRY (NaN or infinite) / MALFORMED_INPUT
``measured``                NONFINITE_ODOMETRY / MALFORMED_INPUT (not a Twist2D)
``goal``                    MALFORMED_INPUT (not a finite Pose2D)
``perception``              MALFORMED_INPUT (not a PerceptionResult or None)
cloud, tracked objects      INPUT_TOO_LARGE: more than ``input_check.max_frame_points``
                            points or ``input_check.max_objects`` objects (refused
                            before the costmap or a guard touches them)
==========================  ==========================================================

Everything else (stamps, the cloud's shape and values, the objects' values, the plan)
is the guard chain's input check (:class:`~guards.input_check.InputCheckGuard`). The
gate is pure and never raises.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from g2nav_safe.config import InputCheckSettings
from g2nav_safe.perception.types import PerceptionResult
from guards.base import Reason
from guards.input_check import InputProblem, check_object_count, check_pose, check_time, check_twist, is_real

__all__ = ["refusal", "time_of"]


def time_of(inp: Any) -> float:
    """``inp.time_s`` as a float when it is a real number, else NaN (for the refusal's audit record)."""
    t = getattr(inp, "time_s", None)
    return float(t) if is_real(t) else math.nan


def refusal(inp: Any, settings: InputCheckSettings) -> InputProblem | None:
    """Why no stage can use ``inp`` (``None``: the stages may run; see the module docstring)."""
    from g2nav_safe.pipeline import CycleInput  # the pipeline imports this module

    if not isinstance(inp, CycleInput):
        return InputProblem(Reason.MALFORMED_INPUT, "input", "not a CycleInput", {"type": type(inp).__name__})
    problem = (check_time(inp.time_s)
               or check_pose(inp.pose, "pose", Reason.NONFINITE_ODOMETRY)
               or check_twist(inp.measured, "measured", Reason.NONFINITE_ODOMETRY)
               or check_pose(inp.goal, "goal", Reason.MALFORMED_INPUT))
    if problem is not None or inp.perception is None:
        return problem
    perception = inp.perception
    if not isinstance(perception, PerceptionResult):
        return InputProblem(Reason.MALFORMED_INPUT, "perception", "not a PerceptionResult",
                            {"type": type(perception).__name__})
    points = getattr(perception.cloud, "points_xyz", None)
    if isinstance(points, np.ndarray) and points.ndim and points.shape[0] > settings.max_frame_points:
        return InputProblem(Reason.INPUT_TOO_LARGE, "points_xyz", f"more than {settings.max_frame_points} points "
                            "(input_check.max_frame_points)", {"n_points": int(points.shape[0])})
    return check_object_count(perception.objects, settings.max_objects)
