"""The registries' shared parts: lazily imported entries and the not-installed note."""

from __future__ import annotations

import pytest

import planners
from g2nav_safe.errors import LazyClass, MissingDependency, not_installed_note
from g2nav_safe.perception import registry as perception_registry


def test_a_lazy_class_loads_only_when_its_dependency_imports():
    entry = LazyClass("planners.straight", "StraightPlanner", "core", "numpy")
    assert entry.installed() and entry.load("planner 'straight'").__name__ == "StraightPlanner"
    missing = LazyClass("planners.straight", "StraightPlanner", "fancy", "no_such_module_xyz")
    assert not missing.installed()
    with pytest.raises(MissingDependency) as exc:
        missing.load("planner 'x'")
    assert "planner 'x'" in str(exc.value) and "g2nav-safe[fancy]" in str(exc.value)


def test_the_not_installed_note_names_each_missing_entry_and_its_extra():
    assert not_installed_note({}) == ""
    assert not_installed_note({"a": "x", "b": "y"}) == \
        "; not installed: a (pip install 'g2nav-safe[x]'), b (pip install 'g2nav-safe[y]')"


def test_a_planner_or_perception_whose_dependency_is_missing_is_listed_and_refused(monkeypatch):
    from g2nav_safe.config import StackSettings

    monkeypatch.setitem(planners._REGISTRY, "fancy", LazyClass("planners.gradient", "GradientPlanner", "fx",
                                                             "no_such_module_xyz"))
    assert "fancy" in planners.known_planners() and "fancy" not in planners.available_planners()
    with pytest.raises(MissingDependency, match=r"g2nav-safe\[fx\]"):
        planners.make_planner("fancy", StackSettings())
    with pytest.raises(planners.UnknownPlanner, match=r"not installed: fancy \(pip install 'g2nav-safe\[fx\]'\)"):
        planners.make_planner("nope", StackSettings())
    monkeypatch.setitem(perception_registry._REGISTRY, "camera",
                        LazyClass("g2nav_safe.perception.ground_truth", "GroundTruthPerception", "perception",
                                  "no_such_module_xyz"))
    assert perception_registry.available_perception() == ["ground-truth", "stack"]  # "camera" is not available
    with pytest.raises(MissingDependency, match=r"g2nav-safe\[perception\]"):
        perception_registry.make_perception("camera")
    with pytest.raises(perception_registry.PerceptionNotFound, match="not installed: camera"):
        perception_registry.make_perception("nope")
