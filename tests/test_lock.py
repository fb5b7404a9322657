"""The lock file ``constraints.txt``: well formed, consistent with pyproject's ranges, and
the versions actually installed (the README and CI install with ``-c constraints.txt``).

Set ``G2NAV_UNLOCKED=1`` to run the suite on other versions on purpose (the version check
then skips, saying so).
"""

from __future__ import annotations

import os
import re
import tomllib
from importlib import metadata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
LOCK = ROOT / "constraints.txt"
_LINE = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([A-Za-z0-9.+!_-]+)$")


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _lock() -> dict[str, str]:
    pins: dict[str, str] = {}
    for n, raw in enumerate(LOCK.read_text().splitlines(), 1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        m = _LINE.match(line)
        assert m, f"constraints.txt:{n}: {line!r} is not name==version"
        key = _norm(m.group(1))
        assert key not in pins, f"constraints.txt:{n}: {m.group(1)} pinned twice"
        pins[key] = m.group(2)
    return pins


def _requirements() -> list[str]:
    """The default and test requirements, with the project's own extras the test extra names expanded."""
    from packaging.requirements import Requirement

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    extras = project["optional-dependencies"]
    out, todo, seen = list(project["dependencies"]), list(extras["test"]), set()
    while todo:
        spec = todo.pop(0)
        req = Requirement(spec)
        if _norm(req.name) == _norm(project["name"]):
            for extra in sorted(req.extras - seen):
                seen.add(extra)
                todo.extend(extras[extra])
        else:
            out.append(spec)
    return out


def test_lock_lines_are_exact_pins_without_duplicates():
    pins = _lock()
    assert len(pins) >= 10


def test_every_default_and_test_dependency_is_pinned_within_its_pyproject_range():
    from packaging.requirements import Requirement

    pins = _lock()
    for spec in _requirements():
        req = Requirement(spec)
        key = _norm(req.name)
        assert key in pins, f"{req.name} (pyproject: {spec}) is not in constraints.txt: run python tools/lock.py"
        assert req.specifier.contains(pins[key], prereleases=True), (
            f"constraints.txt pins {req.name}=={pins[key]}, outside pyproject's {spec}")


def test_pyproject_keeps_ranges_not_pins():
    # exact pins belong in the lock; the only == in pyproject is torch's CPU build (models extra)
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    specs = list(project["dependencies"]) + [s for extra in project["optional-dependencies"].values() for s in extra]
    pinned = [s for s in specs if "==" in s and not s.startswith("torch")]
    assert pinned == [], f"pin these in constraints.txt, keep a range in pyproject.toml: {pinned}"


def test_installed_versions_match_the_lock():
    if os.environ.get("G2NAV_UNLOCKED") == "1":
        pytest.skip("G2NAV_UNLOCKED=1: running on versions other than the lock, on purpose")
    wrong = []
    for key, version in sorted(_lock().items()):
        try:
            installed = metadata.version(key)
        except metadata.PackageNotFoundError:
            continue  # an extra that is not installed here
        if installed != version:
            wrong.append(f"{key} {installed} (lock: {version})")
    assert not wrong, ("installed versions differ from constraints.txt; install with "
                       "`pip install -c constraints.txt \".[test,models]\"` (or set G2NAV_UNLOCKED=1 on purpose): "
                       + ", ".join(wrong))


def test_ci_and_readme_install_with_the_lock():
    ci = (ROOT / ".ci" / "run").read_text()
    readme = (ROOT / "README.md").read_text()
    test_cmd = 'pip install -c constraints.txt ".[test,models]" && python -m pytest'
    assert test_cmd in ci
    assert test_cmd in readme.split("\n\n", 2)[1], "the README's opening commands install with the lock"
    assert 'pip install -c constraints.txt ".[perception]" && g2nav-safe run' in readme.split("\n\n", 2)[1]
