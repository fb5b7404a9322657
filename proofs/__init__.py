"""Machine-checked (z3) proofs of the guards' and the costmap's properties.

Each property imports the formulas it speaks of from the code (the very functions the
stack runs, written as pure arithmetic with an ``ops`` backend) and the constants and
settings ranges they depend on, and asks z3 to refute it; see ``proofs/README.md`` for
the statements and their assumptions in plain maths.

``python -m proofs`` runs them all; :func:`run_all` is what ``g2nav-safe certify`` calls.
"""

from __future__ import annotations

from collections.abc import Callable

from proofs.cbf import prove_cbf_forward_invariance
from proofs.core import Result
from proofs.costmap import prove_costmap_term_bounds
from proofs.near_field import prove_near_field_covers_footprint
from proofs.zone import prove_zone_contains_path, prove_zone_is_documented_set, prove_zone_mirror_and_monotone

#: The properties: 1-5 in the order of the issue, then 6 (the zone is exactly its documented set).
PROPERTIES: tuple[Callable[[], Result], ...] = (
    prove_zone_contains_path,
    prove_zone_mirror_and_monotone,
    prove_near_field_covers_footprint,
    prove_costmap_term_bounds,
    prove_cbf_forward_invariance,
    prove_zone_is_documented_set,
)


def run_all() -> list[Result]:
    """Run every property; one :class:`Result` each (a crash in a property is a failed result)."""
    results = []
    for prop in PROPERTIES:
        try:
            results.append(prop())
        except Exception as exc:  # noqa: BLE001 - a crashing property is a failed one, with the reason
            name = prop.__name__.removeprefix("prove_")
            results.append(Result(name, False, None, "", f"error: {type(exc).__name__}: {exc}"))
    return results


__all__ = [
    "PROPERTIES",
    "Result",
    "prove_cbf_forward_invariance",
    "prove_costmap_term_bounds",
    "prove_near_field_covers_footprint",
    "prove_zone_contains_path",
    "prove_zone_is_documented_set",
    "prove_zone_mirror_and_monotone",
    "run_all",
]
