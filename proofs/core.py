"""What every proof shares: the result type, the z3 backend of the pure formulas, the checker.

A property is proved by asking z3 for a model of ``assumptions and not claim``: ``unsat``
means the claim holds for every real assignment that meets the assumptions; ``sat`` gives
a counterexample; ``unknown`` (a timeout, or z3 giving up) is reported as a failure.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Iterable, Sequence
from fractions import Fraction
from types import SimpleNamespace
from typing import Any

import numpy as np
import z3

#: Per-check solver timeout [ms].
TIMEOUT_MS: int = 60_000


@dataclasses.dataclass(frozen=True)
class Result:
    """The outcome of one property.

    Attributes:
        name: the property's name.
        proved: True if every check of the property was proved.
        counterexample: for a refuted check, the values z3 found (``"check"`` names the
            check); ``None`` if proved or undecided.
        assumptions: the assumptions, in plain maths.
        detail: why it failed when there is no counterexample (``"unknown (timeout)"``,
            ``"guards.cbf.barrier not available"``); empty otherwise.
        checks: the names of the checks that make up the property.
        seconds: wall time of the property.
    """

    name: str
    proved: bool
    counterexample: dict[str, Any] | None
    assumptions: str
    detail: str = ""
    checks: tuple[str, ...] = ()
    seconds: float = 0.0

    def line(self) -> str:
        """``PROVED name`` or ``FAILED name: ...`` (the line ``python -m proofs`` prints)."""
        if self.proved:
            return f"PROVED {self.name}"
        if self.counterexample is not None:
            return f"FAILED {self.name}: counterexample {self.counterexample}"
        return f"FAILED {self.name}: {self.detail or 'not proved'}"


# --- the z3 backend of the pure formulas ------------------------------------------------------------------

def _concrete(value: Any) -> bool:
    return isinstance(value, (bool, np.bool_, int, float, np.floating, np.integer))


def _z3(value: Any) -> Any:
    if isinstance(value, (bool, np.bool_)):
        return z3.BoolVal(bool(value))
    if _concrete(value):
        return z3.RealVal(value)  # a float converts exactly (it is a dyadic rational)
    return value


def _decided(cond: Any) -> bool | None:
    """``cond`` as a Python bool if it is a constant (a Python value, or a z3 term that
    simplifies to true or false), else ``None``."""
    if _concrete(cond):
        return bool(cond)
    if z3.is_expr(cond) and not _has_free(cond):
        simple = z3.simplify(cond)
        if z3.is_true(simple):
            return True
        if z3.is_false(simple):
            return False
    return None


def _has_free(expr: Any) -> bool:
    todo, seen = [expr], set()
    while todo:
        e = todo.pop()
        if e.get_id() in seen:
            continue
        seen.add(e.get_id())
        if z3.is_const(e) and e.decl().kind() == z3.Z3_OP_UNINTERPRETED:
            return True
        todo.extend(e.children())
    return False


def evaluate(value: Any) -> Any:
    """A formula's result on numbers (z3 numerals in, e.g. ``z3.RealVal``) as a Python bool or float."""
    if _concrete(value):
        return value
    simple = z3.simplify(value)
    if z3.is_true(simple):
        return True
    if z3.is_false(simple):
        return False
    if z3.is_rational_value(simple):
        f = simple.as_fraction()
        return float(Fraction(f.numerator, f.denominator))
    if z3.is_algebraic_value(simple):
        return float(Fraction(simple.approx(20).as_fraction()))
    raise ValueError(f"not a constant: {simple}")


class Z3Ops:
    """The ``ops`` backend the pure formulas accept, for z3 terms (and Python constants).

    Implements the logic of :data:`guards.reflex_zone.NUMPY_OPS` (``and_``, ``or_``,
    ``not_``, ``branch``) and the arithmetic of :data:`g2nav_safe.costmap.ops.NUMPY_OPS`
    (``where``, ``minimum``, ``maximum``, ``clip``, ``exp``, ``asarray``).

    ``exp`` of a symbolic argument is a fresh real ``e`` with the facts the proofs may use,
    collected in :attr:`axioms`: ``e > 0``, ``a <= 0 -> e <= 1``, ``a >= 0 -> e >= 1``. Of a
    numeral it is the float ``math.exp`` of it (used when the formulas are evaluated on
    numbers, to compare with numpy).
    """

    def __init__(self) -> None:
        self.axioms: list[Any] = []
        self._fresh = 0

    # logic
    def and_(self, *terms: Any) -> Any:
        if all(_concrete(t) for t in terms):
            return all(bool(t) for t in terms)
        return z3.And(*[_z3(t) for t in terms])

    def or_(self, *terms: Any) -> Any:
        if all(_concrete(t) for t in terms):
            return any(bool(t) for t in terms)
        return z3.Or(*[_z3(t) for t in terms])

    def not_(self, term: Any) -> Any:
        return (not bool(term)) if _concrete(term) else z3.Not(term)

    def branch(self, cond: Any, then: Callable[[], Any], else_: Callable[[], Any]) -> Any:
        decided = _decided(cond)
        if decided is not None:
            return then() if decided else else_()
        return z3.If(cond, _z3(then()), _z3(else_()))

    # arithmetic
    def where(self, cond: Any, a: Any, b: Any) -> Any:
        decided = _decided(cond)
        if decided is not None:
            return a if decided else b
        return z3.If(cond, _z3(a), _z3(b))

    def minimum(self, a: Any, b: Any) -> Any:
        if _concrete(a) and _concrete(b):
            return min(a, b)
        return z3.If(_z3(a) <= _z3(b), _z3(a), _z3(b))

    def maximum(self, a: Any, b: Any) -> Any:
        if _concrete(a) and _concrete(b):
            return max(a, b)
        return z3.If(_z3(a) >= _z3(b), _z3(a), _z3(b))

    def clip(self, a: Any, lo: Any, hi: Any) -> Any:
        return self.minimum(self.maximum(a, lo), hi)  # np.clip's order: max with lo, then min with hi

    def exp(self, a: Any) -> Any:
        if _concrete(a):
            return math.exp(a)
        a = z3.simplify(a)
        if z3.is_rational_value(a):
            return z3.RealVal(math.exp(float(a.as_fraction())))
        self._fresh += 1
        e = z3.Real(f"exp_{self._fresh}")
        self.axioms += [e > 0, z3.Implies(a <= 0, e <= 1), z3.Implies(a >= 0, e >= 1)]
        return e

    @staticmethod
    def asarray(a: Any) -> Any:
        return a


def maximum2(a: Any, b: Any) -> Any:
    """Symbolic ``max`` for :func:`g2nav_safe.costmap.bounds.combine` and friends."""
    return Z3Ops().maximum(a, b)


def minimum2(a: Any, b: Any) -> Any:
    """Symbolic ``min``."""
    return Z3Ops().minimum(a, b)


def identity(a: Any) -> Any:
    """``num`` for :func:`~g2nav_safe.costmap.bounds.term_bounds` on symbolic settings."""
    return a


# --- variables and symbolic settings ---------------------------------------------------------------------

class Vars:
    """Named z3 variables; their values make up a counterexample."""

    def __init__(self) -> None:
        self.named: dict[str, Any] = {}

    def real(self, name: str) -> Any:
        v = z3.Real(name)
        self.named[name] = v
        return v

    def reals(self, names: str) -> list[Any]:
        return [self.real(n) for n in names.split()]

    def bool(self, name: str) -> Any:
        v = z3.Bool(name)
        self.named[name] = v
        return v


def field_range(cls: type, name: str) -> tuple[float, float, bool, bool]:
    """``(lo, hi, lo_open, hi_open)`` of a numeric settings field, from its metadata (the validator's)."""
    for f in dataclasses.fields(cls):
        if f.name == name:
            return f.metadata["range"]
    raise KeyError(f"{cls.__name__}.{name}")


def in_range(value: Any, cls: type, name: str) -> Any:
    """z3 constraint: ``value`` lies in the allowed range of ``cls.name`` (what validation accepts)."""
    lo, hi, lo_open, hi_open = field_range(cls, name)
    parts = []
    if math.isfinite(lo):
        parts.append(value > lo if lo_open else value >= lo)
    if math.isfinite(hi):
        parts.append(value < hi if hi_open else value <= hi)
    return z3.And(*parts) if parts else z3.BoolVal(True)


def range_text(cls: type, name: str) -> str:
    lo, hi, lo_open, hi_open = field_range(cls, name)
    return f"{name} in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"


def symbolic_settings(cls: type, names: Iterable[str], vars_: Vars, prefix: str = "",
                      fixed: dict[str, Any] | None = None) -> tuple[SimpleNamespace, list[Any]]:
    """A stand-in for ``cls`` whose fields ``names`` are z3 reals within their validated ranges.

    Fields not named keep ``fixed`` values or the class defaults. Returns the stand-in and
    the range constraints.
    """
    default = cls()
    values = {f.name: getattr(default, f.name) for f in dataclasses.fields(cls)}
    values.update(fixed or {})
    constraints = []
    for n in names:
        v = vars_.real(prefix + n)
        values[n] = v
        constraints.append(in_range(v, cls, n))
    return SimpleNamespace(**values), constraints


# --- checking ------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class Outcome:
    check: str
    status: str                      # "proved", "refuted", "unknown"
    counterexample: dict[str, Any] | None = None
    reason: str = ""


def _value(v: Any) -> Any:
    if z3.is_true(v):
        return True
    if z3.is_false(v):
        return False
    if z3.is_rational_value(v):
        f = v.as_fraction()
        return float(Fraction(f.numerator, f.denominator))
    if z3.is_algebraic_value(v):
        return float(Fraction(v.approx(20).as_fraction()))
    return str(v)


#: The solvers tried in turn on one check, each with a share of its timeout: nlsat after z3's
#: equation solving first (fast on these problems), then z3's default nonlinear-real solver.
_STRATEGIES: tuple[tuple[str, float], ...] = (("nlsat", 0.25), ("qf_nra", 1.0))
#: Budget of the attempt on a check's ``sufficient`` assumptions [ms].
_SUFFICIENT_MS = 10_000


def _solver(strategy: str) -> Any:
    if strategy == "nlsat":
        return z3.Then("simplify", "propagate-values", "solve-eqs", "qfnra-nlsat").solver()
    return z3.SolverFor("QF_NRA")


def check(name: str, claim: Any, assumptions: Sequence[Any], vars_: Vars,
          ops: Z3Ops | None = None, timeout_ms: int = TIMEOUT_MS,
          sufficient: Sequence[Any] | None = None) -> Outcome:
    """Prove ``assumptions -> claim`` (plus the backend's axioms) for all reals.

    The solvers of ``_STRATEGIES`` are tried in turn within ``timeout_ms`` in all; a model
    is returned as a counterexample only after checking that it satisfies the assumptions
    and falsifies the claim.

    ``sufficient``: a subset of ``assumptions`` tried first (nonlinear solvers are much
    faster without the assumptions a claim does not need). If the claim follows from it,
    it follows from all of them; otherwise the verdict, and any counterexample, come
    from the full set.
    """
    if sufficient is not None:
        extra = [a for a in sufficient if not any(z3.eq(_z3(a), _z3(b)) for b in assumptions)]
        if extra:
            raise ValueError(f"check {name}: 'sufficient' holds assumptions not in the list: {extra}")
        first = check(name, claim, sufficient, vars_, ops, min(timeout_ms, _SUFFICIENT_MS))
        if first.status == "proved":
            return first
    facts = [_z3(a) for a in assumptions] + (list(ops.axioms) if ops is not None else [])
    negated = z3.Not(_z3(claim))
    deadline = time.perf_counter() + timeout_ms / 1000.0
    reason, timed_out = "", True   # no attempt at all: the budget was already spent
    for strategy, share in _STRATEGIES:
        left_ms = int((deadline - time.perf_counter()) * 1000)
        if left_ms <= 0:
            break
        budget_ms = max(1, min(left_ms, int(timeout_ms * share)))
        solver = _solver(strategy)
        solver.set("timeout", budget_ms)
        solver.add(*facts)
        solver.add(negated)
        tried = time.perf_counter()
        status = solver.check()
        if status == z3.unsat:
            return Outcome(name, "proved")
        if status == z3.sat:
            model = solver.model()
            if all(z3.is_true(model.eval(f, model_completion=True)) for f in [*facts, negated]):
                cex: dict[str, Any] = {"check": name}
                for key, var in vars_.named.items():
                    cex[key] = _value(model.eval(var, model_completion=True))
                return Outcome(name, "refuted", cex)
            reason, timed_out = "a model that does not check", False
            continue
        reason = solver.reason_unknown()
        spent_ms = (time.perf_counter() - tried) * 1000.0
        timed_out = "timeout" in reason or "canceled" in reason or spent_ms >= 0.9 * budget_ms
    return Outcome(name, "unknown", None, "unknown (timeout)" if timed_out else f"unknown ({reason})")


def result(name: str, outcomes: Sequence[Outcome], assumptions: str, started: float) -> Result:
    """Fold the checks of one property into its :class:`Result` (the first failure decides)."""
    checks = tuple(o.check for o in outcomes)
    seconds = time.perf_counter() - started
    for o in outcomes:
        if o.status == "refuted":
            return Result(name, False, o.counterexample, assumptions, f"check {o.check} refuted", checks, seconds)
    for o in outcomes:
        if o.status == "unknown":
            return Result(name, False, None, assumptions, f"{o.reason} in check {o.check}", checks, seconds)
    return Result(name, True, None, assumptions, "", checks, seconds)


def unit(c: Any, s: Any) -> Any:
    """``(c, s)`` is a point of the unit circle: the cosine and sine of one angle."""
    return c * c + s * s == 1
