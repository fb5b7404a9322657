"""Machine-checked (z3) proofs of the guards' and the costmap's properties.

Each property imports the formulas it speaks of from the code (the very functions the
stack runs, written as pure arithmetic with an ``ops`` backend) and the constants and
settings ranges they depend on, and asks z3 to refute it; see ``proofs/README.md`` for
the statements and their assumptions in plain maths.

``python -m proofs`` runs them all; :func:`run_all` is what ``g2nav-safe certify`` calls.

Importing this package does not import z3: the properties, :data:`PROPERTIES` and
:class:`Result` are loaded on first use, so that without z3 ``python -m proofs`` can say
so in one line (:func:`z3_available`, :data:`Z3_MISSING`) instead of a traceback.
"""

from __future__ import annotations

import importlib
import importlib.util
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from collections.abc import Callable

    from proofs.blind_zone import prove_blind_zone_geometry
    from proofs.cbf import prove_cbf_forward_invariance
    from proofs.core import Result
    from proofs.costmap import prove_costmap_term_bounds
    from proofs.near_field import prove_near_field_covers_footprint
    from proofs.zone import (
        prove_zone_contains_path,
        prove_zone_is_documented_set,
        prove_zone_mirror_and_monotone,
    )

    PROPERTIES: tuple[Callable[[], Result], ...]

#: What to do when z3 is missing (one line, for ``python -m proofs`` and ``certify``).
Z3_MISSING = ('the z3 proofs need the Python module z3 (package z3-solver), which is not installed: '
              'pip install ".[proofs]" (or ".[test]") in the checkout')

#: public name -> the module that defines it (imported on first use; all of them import z3)
_LAZY = {
    "Result": "proofs.core",
    "prove_blind_zone_geometry": "proofs.blind_zone",
    "prove_cbf_forward_invariance": "proofs.cbf",
    "prove_costmap_term_bounds": "proofs.costmap",
    "prove_near_field_covers_footprint": "proofs.near_field",
    "prove_zone_contains_path": "proofs.zone",
    "prove_zone_is_documented_set": "proofs.zone",
    "prove_zone_mirror_and_monotone": "proofs.zone",
}


def z3_available() -> bool:
    """True if the Python module ``z3`` can be imported (without importing it)."""
    try:
        return importlib.util.find_spec("z3") is not None
    except (ImportError, ValueError):
        return False


def _properties() -> tuple[Callable[[], Result], ...]:
    """The properties: 1-5 in the order of the issue, then 6 (the zone is exactly its documented set), then 7
    (the LiDAR's blind zone and clearing)."""
    from proofs.blind_zone import prove_blind_zone_geometry
    from proofs.cbf import prove_cbf_forward_invariance
    from proofs.costmap import prove_costmap_term_bounds
    from proofs.near_field import prove_near_field_covers_footprint
    from proofs.zone import (
        prove_zone_contains_path,
        prove_zone_is_documented_set,
        prove_zone_mirror_and_monotone,
    )

    return (
        prove_zone_contains_path,
        prove_zone_mirror_and_monotone,
        prove_near_field_covers_footprint,
        prove_costmap_term_bounds,
        prove_cbf_forward_invariance,
        prove_zone_is_documented_set,
        prove_blind_zone_geometry,
    )


def __getattr__(name: str) -> Any:
    """``PROPERTIES``, ``Result`` and the ``prove_*`` functions, imported on first use."""
    if name == "PROPERTIES":
        value: Any = _properties()
    elif name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
    else:
        raise AttributeError(f"module 'proofs' has no attribute {name!r}")
    globals()[name] = value
    return value


def run_all() -> list[Result]:
    """Run every property; one :class:`Result` each (a crash in a property is a failed result).

    Raises:
        ModuleNotFoundError: if z3 is not installed (see :data:`Z3_MISSING`).
    """
    from proofs.core import Result

    results = []
    for prop in __getattr__("PROPERTIES"):
        try:
            results.append(prop())
        except Exception as exc:  # noqa: BLE001 - a crashing property is a failed one, with the reason
            name = prop.__name__.removeprefix("prove_")
            results.append(Result(name, False, None, "", f"error: {type(exc).__name__}: {exc}"))
    return results


__all__ = [
    "PROPERTIES",
    "Z3_MISSING",
    "Result",
    "prove_blind_zone_geometry",
    "prove_cbf_forward_invariance",
    "prove_costmap_term_bounds",
    "prove_near_field_covers_footprint",
    "prove_zone_contains_path",
    "prove_zone_is_documented_set",
    "prove_zone_mirror_and_monotone",
    "run_all",
    "z3_available",
]
