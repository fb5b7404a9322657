"""``python -m proofs``: one line per property, then ``N proved, M failed``; exit 1 if any failed."""

from __future__ import annotations

import sys

from proofs import run_all


def main() -> int:
    results = run_all()
    for r in results:
        print(r.line(), flush=True)
    proved = sum(r.proved for r in results)
    print(f"{proved} proved, {len(results) - proved} failed")
    return 0 if proved == len(results) else 1


if __name__ == "__main__":
    sys.exit(main())
