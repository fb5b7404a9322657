"""The CBF-QP safety filter (guard stage ``"cbf"``): the smallest change to a command that keeps every barrier.

Modules:

* :mod:`guards.cbf.barrier`: the model, the discrete-time barrier formulas
  (:func:`barrier_value`, :func:`barrier_row`, :func:`next_barrier`; plain arithmetic, so the
  z3 proofs run them too) and :class:`BarrierProblem`, one cycle's rows;
* :mod:`guards.cbf.obstacles`: where the barriers come from (LiDAR structure thinned on a
  grid, tracked agents): :class:`Obstacles`, :func:`thin_points`;
* :mod:`guards.cbf.backends`: the QP solvers and their registry (:func:`make_backend`:
  ``daqp``, ``osqp``, ``qpsolvers:<solver>``);
* :mod:`guards.cbf.guard`: :class:`CbfQpGuard`, the filter as a guard stage.
"""

from guards.cbf.backends import (
    QpBackend,
    QpBackendNotFound,
    QpResult,
    available_backends,
    make_backend,
)
from guards.cbf.barrier import (
    PASS_TOL,
    VERIFY_TOL,
    BarrierProblem,
    barrier_row,
    barrier_value,
    next_barrier,
)
from guards.cbf.guard import CbfQpGuard, FilterOutcome
from guards.cbf.obstacles import ObstacleLabels, Obstacles, thin_points

__all__ = [
    "PASS_TOL",
    "VERIFY_TOL",
    "BarrierProblem",
    "CbfQpGuard",
    "FilterOutcome",
    "ObstacleLabels",
    "Obstacles",
    "QpBackend",
    "QpBackendNotFound",
    "QpResult",
    "available_backends",
    "barrier_row",
    "barrier_value",
    "make_backend",
    "next_barrier",
    "thin_points",
]
