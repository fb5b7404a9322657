"""The perception registry: the names that exist, and an unknown name refused with the list."""

from __future__ import annotations

import pytest

from g2nav_safe.errors import ConfigError, G2NavError
from g2nav_safe.perception import Perception, PerceptionNotFound, available_perception, make_perception


def test_ground_truth_is_the_available_perception():
    assert available_perception() == ["ground-truth", "stack"]
    assert all(isinstance(make_perception(n), Perception) for n in available_perception())


@pytest.mark.parametrize("name", ["lidar-tracker", "", "Ground-Truth"])
def test_an_unknown_perception_is_refused_with_the_available_names(name):
    with pytest.raises(PerceptionNotFound) as err:
        make_perception(name)
    e = err.value
    assert isinstance(e, ConfigError) and isinstance(e, KeyError) and isinstance(e, G2NavError)
    assert e.name == name and e.available == available_perception() and e.field == "perception"
    assert str(e) == f"perception: unknown perception {name!r}; available: ground-truth, stack"


def test_the_error_names_where_the_name_came_from():
    with pytest.raises(PerceptionNotFound, match=r"^--perception: unknown perception 'x'"):
        make_perception("x", field="--perception")


def test_unknown_options_of_an_implementation_are_a_type_error():
    with pytest.raises(TypeError):
        make_perception("ground-truth", colour="red")
