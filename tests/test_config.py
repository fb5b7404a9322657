"""Settings: validation names the field and its range; YAML round trip."""

from __future__ import annotations

import pytest
import yaml

from g2nav_safe.config import ReflexZoneSettings, StackSettings, from_mapping, load_settings, to_mapping
from g2nav_safe.errors import ConfigError
from g2nav_safe.registries import validate_names
from guards.registry import GuardNotFound, StageOrderError
from planners import UnknownPlanner


def test_defaults_are_the_go2w_and_paper_values():
    s = StackSettings()
    assert s.robot.max_speed_mps == 1.0
    assert s.reflex_zone.horizon_s == 1.5 and s.reflex_zone.width_m == 0.8
    assert s.costmap.default_score == 3.0


def test_out_of_range_value_names_field_and_range():
    with pytest.raises(ConfigError) as exc:
        from_mapping(StackSettings, {"reflex_zone": {"width_m": -0.1}})
    assert exc.value.field == "reflex_zone.width_m"
    assert "(0.0, 5.0]" in str(exc.value)


def test_unknown_key_lists_the_allowed_ones():
    with pytest.raises(ConfigError) as exc:
        from_mapping(StackSettings, {"planner": {"nam": "casadi"}})
    assert exc.value.field == "planner.nam" and "name" in exc.value.expected


def test_wrong_type_is_rejected():
    with pytest.raises(ConfigError, match="a number"):
        ReflexZoneSettings(horizon_s="long")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="integer"):
        ReflexZoneSettings(min_points=2.5)  # type: ignore[arg-type]


def test_config_checks_structure_only_and_the_registries_refuse_unknown_names():
    # the settings take any string: which names exist is the registries' business
    s = from_mapping(StackSettings, {"planner": {"name": "rrt"}})
    assert s.planner.name == "rrt"
    with pytest.raises(UnknownPlanner) as exc:
        validate_names(s)
    assert isinstance(exc.value, ConfigError) and exc.value.field == "planner.name"
    assert "rrt" in str(exc.value) and "gradient" in str(exc.value) and str(exc.value).startswith("planner.name: ")
    with pytest.raises(ConfigError, match=r"planner.fallback\[1\]"):
        validate_names(from_mapping(StackSettings, {"planner": {"fallback": ["gradient", "rrt"]}}))


def test_an_unknown_qp_backend_is_refused_when_the_settings_are_checked_with_a_cbf_stage():
    bad = {"guards": {"stages": ["input", "reflex", "cbf"]}, "cbf": {"solver": "nope"}}
    with pytest.raises(ConfigError) as exc:
        validate_names(from_mapping(StackSettings, bad))
    assert exc.value.field == "cbf.solver" and "daqp" in str(exc.value)
    validate_names(from_mapping(StackSettings, {"cbf": {"solver": "nope"}}))  # no cbf stage: not used


def test_an_unknown_guard_stage_is_refused_by_the_registry_naming_the_field_and_the_names():
    s = from_mapping(StackSettings, {"guards": {"stages": ["input", "lidar"]}})
    with pytest.raises(GuardNotFound) as exc:
        validate_names(s)
    assert isinstance(exc.value, ConfigError) and exc.value.field == "guards.stages[1]"
    assert str(exc.value) == "guards.stages[1]: unknown guard 'lidar'; available: blind_zone, cbf, input, reflex"


def test_load_settings_asks_the_registries(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("guards:\n  stages: [input, reflex, vlm]\n")
    with pytest.raises(GuardNotFound, match=r"guards.stages\[2\]: unknown guard 'vlm'"):
        load_settings(p)
    assert load_settings(p, check_names=False).guards.stages == ("input", "reflex", "vlm")
    p.write_text("planner:\n  name: astar\n")
    with pytest.raises(UnknownPlanner, match="planner.name: unknown planner 'astar'"):
        load_settings(p)


@pytest.mark.parametrize("stages, field", [
    (["input", "input"], "guards.stages[1]"),
    (["input", 3], "guards.stages[1]"),
    ([""], "guards.stages[0]"),
    ("input", "guards.stages"),
])
def test_stages_must_be_a_list_of_distinct_strings(stages, field):
    with pytest.raises(ConfigError) as exc:
        from_mapping(StackSettings, {"guards": {"stages": stages}})
    assert exc.value.field == field


def test_planner_names_must_be_strings():
    with pytest.raises(ConfigError) as exc:
        from_mapping(StackSettings, {"planner": {"name": 3}})
    assert exc.value.field == "planner.name"
    with pytest.raises(ConfigError) as exc:
        from_mapping(StackSettings, {"planner": {"fallback": ["gradient", "gradient"]}})
    assert exc.value.field == "planner.fallback[1]" and "duplicate" in exc.value.expected


def test_cbf_must_be_the_last_guard_stage():
    s = from_mapping(StackSettings, {"guards": {"stages": ["input", "cbf", "reflex"]}})
    with pytest.raises(StageOrderError) as exc:
        validate_names(s)
    assert exc.value.field == "guards.stages" and "last" in str(exc.value) and "sent" in str(exc.value)
    validate_names(from_mapping(StackSettings, {"guards": {"stages": ["input", "reflex", "cbf"]}}))


def test_max_plan_age_is_a_planner_setting():
    assert StackSettings().planner.max_plan_age_s == 0.5
    assert from_mapping(StackSettings, {"planner": {"max_plan_age_s": 10}}).planner.max_plan_age_s == 10.0
    for bad in (0.0, -1.0, 10.01):
        with pytest.raises(ConfigError) as exc:
            from_mapping(StackSettings, {"planner": {"max_plan_age_s": bad}})
        assert exc.value.field == "planner.max_plan_age_s" and "(0.0, 10.0]" in str(exc.value)


def test_cross_field_box_zone_drift_check():
    with pytest.raises(ConfigError, match="omega_eps"):
        from_mapping(StackSettings, {"reflex_zone": {"omega_eps": 0.9, "horizon_s": 3.0}})


def test_yaml_round_trip(tmp_path):
    s = from_mapping(StackSettings, {"robot": {"max_speed_mps": 0.8}, "guards": {"stages": ["input"]}})
    p = tmp_path / "c.yaml"
    p.write_text(yaml.safe_dump(to_mapping(s)))
    assert load_settings(p) == s


def test_unreadable_and_invalid_yaml_files_are_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="readable"):
        load_settings(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("robot: [1, 2\n")
    with pytest.raises(ConfigError, match="valid YAML"):
        load_settings(bad)


@pytest.mark.parametrize("changes, error, field", [
    ({"guards": {"stages": ["input", "lidar"]}}, GuardNotFound, "guards.stages[1]"),
    ({"guards": {"stages": ["cbf", "reflex"]}}, StageOrderError, "guards.stages"),
    ({"planner": {"name": "rrt"}}, UnknownPlanner, "planner.name"),
    ({"planner": {"fallback": ["straight", "rrt"]}}, UnknownPlanner, "planner.fallback[1]"),
])
def test_building_the_stack_fails_with_the_registries_error(changes, error, field):
    from g2nav_safe.pipeline import ControlStack

    with pytest.raises(error) as exc:
        ControlStack(from_mapping(StackSettings, changes))
    assert isinstance(exc.value, ConfigError) and exc.value.field == field
    assert field in str(exc.value)
