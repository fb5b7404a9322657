"""QP backends of the CBF-QP filter, and their registry.

Every backend solves the filter's problem (two variables, tens of rows)::

    minimise    sum_j w_j (z_j - t_j)^2
    subject to  A z >= b,   lo <= z <= hi

and returns a :class:`QpResult`: ``x`` and ``"solved"``, ``None`` and ``"infeasible"``, or
``None`` and the solver's own word for a failure. The filter verifies every solution
against its own box and rows before it uses it (:mod:`guards.cbf.guard`), whichever
backend produced it.

Registry (:func:`make_backend`, :func:`available_backends`), like the planners':

* ``daqp`` (default; direct call): a dense dual active-set solver, exact at this size.
* ``osqp`` (direct call): OSQP with ``eps_abs = eps_rel = 1e-9`` and polishing. The
  problem is set up once with a **fixed sparsity pattern**: a dense ``(rows, 2)``
  constraint matrix with every entry stored (unused rows have zero coefficients and
  infinite bounds), so that the in-place ``update(Ax=...)`` always writes the same
  positions; dropping structural zeros would make an in-place update silently use stale
  data. A cycle that needs more rows than allocated sets the problem up again with twice
  as many.
* ``qpsolvers:<solver>``: any solver `qpsolvers <https://qpsolvers.github.io/qpsolvers/>`_
  has installed (``qpsolvers:daqp``, ``qpsolvers:osqp``, ``qpsolvers:quadprog``, ...),
  through ``qpsolvers.solve_qp``. It builds its problem anew every call (tens of
  microseconds more than the direct paths), which is why ``daqp`` and ``osqp`` keep
  their direct paths.

``daqp`` and ``osqp`` warm-start from the last solution; the ``qpsolvers`` route passes
it as ``initvals``.

Errors: an unknown name raises :class:`QpBackendNotFound` (a
:class:`~g2nav_safe.errors.ConfigError` on ``cbf.solver`` listing the available names);
a known backend whose package is not installed raises
:class:`~g2nav_safe.errors.MissingDependency` naming the module and the pip extra.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any, NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.errors import ConfigError, MissingDependency, importable, not_installed_note

logger = logging.getLogger(__name__)

__all__ = ["QPSOLVERS_PREFIX", "DaqpBackend", "OsqpBackend", "QpBackend", "QpBackendNotFound", "QpResult",
           "QpsolversBackend", "available_backends", "make_backend"]

_INF_BOUND = 1e30
#: prefix of the names routed through qpsolvers: ``qpsolvers:<solver>``
QPSOLVERS_PREFIX = "qpsolvers:"


class QpResult(NamedTuple):
    """A backend's answer: ``x`` (``None`` unless solved) and ``status``."""

    x: NDArray[np.float64] | None
    status: str   # "solved", "infeasible" or the solver's own word for a failure


class QpBackend(Protocol):
    """What the filter needs of a QP backend."""

    name: str

    def solve(self, weights: NDArray[np.float64], target: NDArray[np.float64], A: NDArray[np.float64],
              b: NDArray[np.float64], lo: NDArray[np.float64], hi: NDArray[np.float64],
              warm: NDArray[np.float64] | None) -> QpResult:
        """Minimise ``sum w (z - target)^2`` s.t. ``A z >= b``, ``lo <= z <= hi``; never raises for data."""
        ...


class QpBackendNotFound(ConfigError, KeyError):
    """An unknown QP backend name (``cbf.solver``).

    Attributes (besides ``field``, ``value``, ``expected``):
        name: the requested name.
        available: the names that can be used on this installation.
        unavailable: known names that cannot, mapped to the pip extra to install.
    """

    def __init__(self, name: str, available: list[str], unavailable: dict[str, str]) -> None:
        self.name = name
        self.available = available
        self.unavailable = unavailable
        expected = "one of " + (", ".join(available) or "none") + not_installed_note(unavailable)
        super().__init__("cbf.solver", name, expected)

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class DaqpBackend:
    """daqp: dense dual active-set QP solver (exact for small dense problems)."""

    name = "daqp"

    def __init__(self) -> None:
        import daqp

        self._daqp = daqp

    def solve(self, weights: NDArray[np.float64], target: NDArray[np.float64], A: NDArray[np.float64],
              b: NDArray[np.float64], lo: NDArray[np.float64], hi: NDArray[np.float64],
              warm: NDArray[np.float64] | None) -> QpResult:
        H = np.diag(weights)
        f = -weights * target
        m = A.shape[0]
        bupper = np.concatenate([hi, np.full(m, _INF_BOUND)])
        blower = np.concatenate([lo, b])
        sense = np.zeros(m + 2, dtype=np.int32)
        kw: dict[str, Any] = {"primal_tol": 1e-12}
        if warm is not None:
            kw["primal_start"] = np.clip(warm, lo, hi)
        x, _, exitflag, _ = self._daqp.solve(H, f, np.ascontiguousarray(A), bupper, blower, sense, **kw)
        if exitflag == 1:
            return QpResult(np.asarray(x, dtype=np.float64), "solved")
        if exitflag == -1:
            return QpResult(None, "infeasible")
        return QpResult(None, f"daqp exitflag {exitflag}")


class OsqpBackend:
    """OSQP with a fixed sparsity pattern, updated in place.

    The constraint matrix is ``[I_2; A; 0]`` with ``rows`` allocated rows, stored dense
    (every entry, zeros included) in CSC order, so ``update(Ax=...)`` always writes
    the full data array in the same order. Set up with all-ones data (nothing can be
    dropped as a zero), then overwritten by the first update.
    """

    name = "osqp"

    def __init__(self) -> None:
        import osqp
        from scipy import sparse

        self._osqp = osqp
        self._sparse = sparse
        self._prob: Any = None
        self._rows = 0
        major = int(str(getattr(osqp, "__version__", "1")).split(".")[0] or 1)
        self._settings: dict[str, Any] = {"eps_abs": 1e-9, "eps_rel": 1e-9, "verbose": False,
                                          "max_iter": 20000}
        self._solve_kw: dict[str, Any] = {}
        if major >= 1:
            self._settings.update(polishing=True, warm_starting=True, polish_refine_iter=5)
            self._solve_kw["raise_error"] = False  # a failed solve is reported by status, not raised
        else:
            self._settings.update(polish=True, warm_start=True, polish_refine_iter=5)

    def _setup(self, rows: int) -> None:
        n = rows + 2
        sp = self._sparse
        A = sp.csc_matrix((np.ones(2 * n), np.tile(np.arange(n), 2), np.array([0, n, 2 * n])), shape=(n, 2))
        P = sp.csc_matrix((np.ones(2), np.array([0, 1]), np.array([0, 1, 2])), shape=(2, 2))
        prob = self._osqp.OSQP()
        prob.setup(P=P, q=np.zeros(2), A=A, l=np.full(n, -np.inf), u=np.full(n, np.inf), **self._settings)
        self._prob, self._rows = prob, rows

    def solve(self, weights: NDArray[np.float64], target: NDArray[np.float64], A: NDArray[np.float64],
              b: NDArray[np.float64], lo: NDArray[np.float64], hi: NDArray[np.float64],
              warm: NDArray[np.float64] | None) -> QpResult:
        m = A.shape[0]
        if self._prob is None or m > self._rows:
            self._setup(max(16, 2 * self._rows, 1 << max(m - 1, 0).bit_length()))
        n = self._rows + 2
        full = np.zeros((n, 2))
        full[0, 0] = full[1, 1] = 1.0
        full[2:2 + m] = A
        lower = np.full(n, -np.inf)
        upper = np.full(n, np.inf)
        lower[:2], upper[:2] = lo, hi
        lower[2:2 + m] = b
        self._prob.update(Px=np.asarray(weights, dtype=np.float64), q=-weights * target,
                          Ax=full.ravel(order="F"), l=lower, u=upper)
        if warm is not None:
            self._prob.warm_start(x=np.clip(warm, lo, hi))
        res = self._prob.solve(**self._solve_kw)
        status = str(res.info.status).lower()
        if status == "solved":
            return QpResult(np.asarray(res.x, dtype=np.float64), "solved")
        if "primal infeasible" in status:
            return QpResult(None, "infeasible")
        return QpResult(None, f"osqp {status}")


#: solver options for the qpsolvers route: tolerances tight enough for the 1e-6 verification
#: (qpsolvers' OSQP defaults, 1e-3, fail it and the filter STOPs unverified)
_QPSOLVERS_OPTIONS: dict[str, dict[str, Any]] = {
    "osqp": {"eps_abs": 1e-9, "eps_rel": 1e-9, "polish": True, "max_iter": 20000},
}


class QpsolversBackend:
    """Any solver qpsolvers has installed, through ``qpsolvers.solve_problem`` (``qpsolvers:<solver>``).

    The problem is built anew every call. qpsolvers reports only whether a solution was
    found, so a failure here is ``"<name>: no solution"`` (the filter STOPs with
    ``CBF_UNSOLVED``), infeasible or not.
    """

    def __init__(self, solver: str) -> None:
        import qpsolvers

        self._qp = qpsolvers
        self.solver = solver
        self.name = QPSOLVERS_PREFIX + solver

    def solve(self, weights: NDArray[np.float64], target: NDArray[np.float64], A: NDArray[np.float64],
              b: NDArray[np.float64], lo: NDArray[np.float64], hi: NDArray[np.float64],
              warm: NDArray[np.float64] | None) -> QpResult:
        w = np.asarray(weights, dtype=np.float64)
        G = -np.ascontiguousarray(A, dtype=np.float64) if A.shape[0] else None
        h = -np.asarray(b, dtype=np.float64) if A.shape[0] else None
        problem = self._qp.Problem(np.diag(w), -w * target, G, h, None, None,
                                   np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64))
        init = None if warm is None else np.clip(warm, lo, hi)
        sol = self._qp.solve_problem(problem, solver=self.solver, initvals=init,
                                     **_QPSOLVERS_OPTIONS.get(self.solver, {}))
        if sol.found and sol.x is not None:
            return QpResult(np.asarray(sol.x, dtype=np.float64), "solved")
        return QpResult(None, f"{self.name}: no solution")


class _Entry(NamedTuple):
    factory: Callable[[], QpBackend]
    requires: str   # the module whose absence makes it unavailable
    extra: str      # the pip extra that installs it


_REGISTRY: dict[str, _Entry] = {
    "daqp": _Entry(DaqpBackend, "daqp", "daqp"),
    "osqp": _Entry(OsqpBackend, "osqp", "osqp"),
}


def _qpsolvers_available() -> list[str]:
    if not importable("qpsolvers"):
        return []
    import qpsolvers

    return sorted(str(s) for s in qpsolvers.available_solvers)


def available_backends() -> list[str]:
    """Names :func:`make_backend` can build on this installation (direct ones first)."""
    direct = [n for n, e in _REGISTRY.items() if importable(e.requires)]
    return direct + [QPSOLVERS_PREFIX + s for s in _qpsolvers_available()]


def make_backend(name: str) -> QpBackend:
    """The QP backend registered as ``name`` (``daqp``, ``osqp`` or ``qpsolvers:<solver>``).

    Raises:
        QpBackendNotFound: unknown name, or a qpsolvers solver that is not installed (the
            message lists the available names).
        MissingDependency: ``daqp``, ``osqp`` or the ``qpsolvers`` route without its package.
    """
    entry = _REGISTRY.get(name)
    if entry is not None:
        if not importable(entry.requires):
            raise MissingDependency(f"the CBF-QP backend {name!r}", entry.requires, entry.extra)
        return entry.factory()
    if isinstance(name, str) and name.startswith(QPSOLVERS_PREFIX):
        if not importable("qpsolvers"):
            raise MissingDependency(f"the CBF-QP backend {name!r}", "qpsolvers", "qpsolvers")
        solver = name[len(QPSOLVERS_PREFIX):]
        if solver in _qpsolvers_available():
            return QpsolversBackend(solver)
    avail = available_backends()
    missing = {n: e.extra for n, e in _REGISTRY.items() if n not in avail}
    if not importable("qpsolvers"):
        missing[QPSOLVERS_PREFIX + "<solver>"] = "qpsolvers"
    raise QpBackendNotFound(str(name), avail, missing)
