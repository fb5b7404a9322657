"""The numpy backend of the costmap's pure term formulas.

The closed forms of the terms (``goal_cost``, ``geodesic_cost``, ``obstacle_cost``,
``truncated_gaussian``, ``clip_score``, ``trav_cost``, ``reflex_cost_clip``,
``reflex_paint``) are written once, with plain arithmetic and the few operations of
an ``ops`` backend: ``where``, ``minimum``, ``maximum``, ``clip``, ``exp`` and
``asarray``. The costmap runs them with :data:`NUMPY_OPS` (elementwise on arrays and
floats); the z3 proofs in ``proofs/`` run the very same functions on symbolic reals
with a z3 backend.
"""

from __future__ import annotations

from typing import Any

import numpy as np


class _NumpyOps:
    """Elementwise numpy operations (arrays and Python floats)."""

    where = staticmethod(np.where)
    minimum = staticmethod(np.minimum)
    maximum = staticmethod(np.maximum)
    clip = staticmethod(np.clip)
    exp = staticmethod(np.exp)

    @staticmethod
    def asarray(a: Any) -> Any:
        return np.asarray(a, dtype=np.float64)


#: The backend the costmap runs.
NUMPY_OPS = _NumpyOps()
