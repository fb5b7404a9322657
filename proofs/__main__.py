"""``python -m proofs``: one line per property, then ``N proved, M failed``; exit 1 if any failed.

Without z3 it prints one line saying what to install (:data:`proofs.Z3_MISSING`) and exits 2.
"""

from __future__ import annotations

import sys

from proofs import Z3_MISSING, run_all, z3_available


def main() -> int:
    if not z3_available():
        print(f"error: {Z3_MISSING}", file=sys.stderr)
        return 2
    try:
        results = run_all()
    except ModuleNotFoundError as exc:  # z3 found but broken, or removed meanwhile
        if exc.name is None or exc.name.split(".")[0] != "z3":
            raise
        print(f"error: {Z3_MISSING}", file=sys.stderr)
        return 2
    for r in results:
        print(r.line(), flush=True)
    proved = sum(r.proved for r in results)
    print(f"{proved} proved, {len(results) - proved} failed")
    return 0 if proved == len(results) else 1


if __name__ == "__main__":
    sys.exit(main())
