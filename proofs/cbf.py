"""Property 5: a command that satisfies the CBF row keeps the barrier over one control period.

Formulas checked: :func:`guards.cbf.barrier.barrier_value` (``h``), :func:`guards.cbf.barrier.barrier_row`
(the linear constraint ``ax*ux + ay*uy >= b`` the filter's QP imposes) and
:func:`guards.cbf.barrier.next_barrier` (the exact ``h`` after one period), run on z3 reals.
They are imported when the property runs: without :mod:`guards.cbf.barrier` the property fails
with ``guards.cbf.barrier not available``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from proofs.core import TIMEOUT_MS, Outcome, Result, Vars, Z3Ops, check, result

ASSUMPTIONS_5 = """\
The filter's model over one control period dt: the controlled point's velocity u = (ux, uy) and
the agent's velocity w = (wx, wy) are constant, so d = p - o moves by (u - w) dt. For all reals
dx, dy, dist, r, ux, uy, wx, wy, w_pred = (wpx, wpy), gamma, dt, delta with
  dist >= 0 and dist^2 = dx^2 + dy^2 (dist = |d|),   h = barrier_value(dx, dy, r) >= 0,
  0 < gamma <= 1,   dt > 0,   delta >= 0,
  |w - w_pred|^2 <= delta^2 (the agent within the stated speed-error bound),
  (ax, ay, b) = barrier_row(dx, dy, dist, h, wpx, wpy, delta, gamma, dt) and ax*ux + ay*uy >= b:
(a) next_barrier(dx, dy, ux, uy, wx, wy, dt, r) >= (1 - gamma) h  (the discrete CBF condition);
(b) next_barrier(...) >= 0  (forward invariance of {h >= 0} over the period);
(c) (a) also when dist is only an over-estimate, dist^2 >= dx^2 + dy^2 (as barrier_row documents).
Proof structure: the lemma d.e <= dist*delta for e = w - w_pred (Cauchy-Schwarz, dist^2 >= |d|^2,
|e|^2 <= delta^2, dist, delta >= 0) is proved as its own check and then assumed in (a) and (c),
which follow from dt > 0, the row and the lemma alone; (b) is proved from (a) and
(1 - gamma) h >= 0, each a check.
Not covered: that the QP's solution satisfies its rows (the guard verifies every solution to 1e-6),
the actuation model (average velocity between the measured and the commanded one), the LiDAR
discs covering their points, and rounding."""


def _cbf_functions() -> tuple[Callable[..., Any], Callable[..., Any], Callable[..., Any]] | None:
    try:
        from guards.cbf.barrier import barrier_row, barrier_value, next_barrier
    except Exception:  # noqa: BLE001 - a missing or broken module fails the property, not the run
        return None
    return barrier_value, barrier_row, next_barrier


def prove_cbf_forward_invariance(barrier_value: Callable[..., Any] | None = None,
                                 barrier_row: Callable[..., Any] | None = None,
                                 next_barrier: Callable[..., Any] | None = None,
                                 timeout_ms: int = TIMEOUT_MS) -> Result:
    """Property 5: the CBF row implies ``h_{k+1} >= (1 - gamma) h_k >= 0`` for every agent within the bound."""
    name = "cbf_row_keeps_barrier_one_period"
    started = time.perf_counter()
    if barrier_value is None or barrier_row is None or next_barrier is None:
        found = _cbf_functions()
        if found is None:
            return Result(name, False, None, ASSUMPTIONS_5, "guards.cbf.barrier not available", (),
                          time.perf_counter() - started)
        barrier_value = barrier_value or found[0]
        barrier_row = barrier_row or found[1]
        next_barrier = next_barrier or found[2]
    outcomes: list[Outcome] = []

    def setup(overestimate: bool) -> tuple[Vars, Z3Ops, list[Any], list[Any], Any, list[Any], Any, Any]:
        vs, ops = Vars(), Z3Ops()
        dx, dy, dist, r, ux, uy, wx, wy, wpx, wpy, gamma, dt, delta = vs.reals(
            "dx dy dist r ux uy wx wy wpx wpy gamma dt delta")
        h = barrier_value(dx, dy, r)
        ax, ay, b = barrier_row(dx, dy, dist, h, wpx, wpy, delta, gamma, dt)
        ex, ey = wx - wpx, wy - wpy
        d2 = dx * dx + dy * dy
        assume = [dist >= 0, dist * dist >= d2 if overestimate else dist * dist == d2,
                  h >= 0, gamma > 0, gamma <= 1, dt > 0, delta >= 0, ex * ex + ey * ey <= delta * delta,
                  ax * ux + ay * uy >= b]
        # Cauchy-Schwarz for d and e = w - w_pred: proved below as its own check, then used
        lemma = dx * ex + dy * ey <= dist * delta
        lemma_assume = [dist >= 0, dist * dist >= d2, delta >= 0, ex * ex + ey * ey <= delta * delta]
        # (a) needs only these: the row, dt > 0 and the lemma
        needed = [dt > 0, ax * ux + ay * uy >= b, lemma]
        return (vs, ops, assume, lemma_assume, lemma, needed, (1 - gamma) * h,
                next_barrier(dx, dy, ux, uy, wx, wy, dt, r))

    vs, ops, assume, lemma_assume, lemma, needed, decayed, h_next = setup(False)
    outcomes.append(check("lemma_cauchy_schwarz", lemma, lemma_assume, vs, ops, timeout_ms=timeout_ms))
    outcomes.append(check("dcbf_decay", h_next >= decayed, assume + [lemma], vs, ops, sufficient=needed, timeout_ms=timeout_ms))
    outcomes.append(check("decayed_barrier_nonnegative", decayed >= 0, assume, vs, ops, timeout_ms=timeout_ms))
    outcomes.append(check("forward_invariance", h_next >= 0, [h_next >= decayed, decayed >= 0], vs, ops, timeout_ms=timeout_ms))
    vs, ops, assume, lemma_assume, lemma, needed, decayed, h_next = setup(True)
    outcomes.append(check("dcbf_decay_dist_overestimate", h_next >= decayed, assume + [lemma], vs, ops,
                          sufficient=needed, timeout_ms=timeout_ms))
    return result(name, outcomes, ASSUMPTIONS_5, started)
