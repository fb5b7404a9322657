"""Refresh the lock file ``constraints.txt``: exact versions of everything the default
install and the ``test`` extra pull in, resolved in a fresh virtual environment.

Usage (from the checkout, on the machine kind CI uses: Debian 12, CPython 3.11)::

    python tools/lock.py                 # writes constraints.txt (extras test,models)
    python tools/lock.py --extras test,ros --out constraints.txt

Then run the test suite against the new lock (``bash .ci/run`` in a fresh clone) and
commit ``constraints.txt`` with a message naming what changed. The README's install
commands and ``.ci/run`` install with ``pip install -c constraints.txt ...``, so every
machine gets the versions CI saw; ``tests/test_lock.py`` checks the installed versions
against this file.

Refresh on purpose only (a new dependency, a wanted upgrade, a security fix): a closed-loop
result must not change because an install resolved a newer release.
"""

from __future__ import annotations

import argparse
import datetime as dt
import platform
import subprocess
import sys
import tempfile
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PROJECT = "g2nav-safe"


def resolve(extras: list[str]) -> list[str]:
    """``name==version`` lines of a fresh venv with the project and ``extras`` installed."""
    with tempfile.TemporaryDirectory(prefix="g2nav-lock-") as tmp:
        env = Path(tmp) / "venv"
        venv.create(env, with_pip=True)
        py = env / "bin" / "python"
        subprocess.run([py, "-m", "pip", "install", "--quiet", "--upgrade", "pip"], check=True)
        target = f"{ROOT}[{','.join(extras)}]" if extras else str(ROOT)
        subprocess.run([py, "-m", "pip", "install", "--quiet", target], check=True)
        out = subprocess.run([py, "-m", "pip", "freeze", "--exclude", PROJECT], check=True,
                             capture_output=True, text=True).stdout
    lines = [ln.strip() for ln in out.splitlines() if ln.strip() and not ln.startswith("#")]
    bad = [ln for ln in lines if "==" not in ln]
    if bad:
        raise SystemExit(f"lock: pip freeze gave lines that are not name==version: {bad}")
    return sorted(lines, key=lambda ln: ln.split("==")[0].lower())


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--extras", default="test,models", help="extras to resolve with the project (default: test,models)")
    p.add_argument("--out", default=str(ROOT / "constraints.txt"), help="lock file to write (default: constraints.txt)")
    args = p.parse_args()
    extras = [e.strip() for e in args.extras.split(",") if e.strip()]
    lines = resolve(extras)
    header = [
        "# Lock file: exact versions for `pip install -c constraints.txt ...` (README, .ci/run).",
        (f"# Resolved {dt.date.today().isoformat()} by `python tools/lock.py --extras {','.join(extras)}`"
         f" on Python {platform.python_version()} ({sys.platform}, {platform.machine()})."),
        "# Refresh on purpose only; see tools/lock.py.",
    ]
    Path(args.out).write_text("\n".join(header + lines) + "\n")
    print(f"lock: {len(lines)} pinned distributions written to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
