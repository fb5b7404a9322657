"""Settings: validation names the field and its range; YAML round trip."""

from __future__ import annotations

import pytest
import yaml

from g2nav_safe.config import ReflexZoneSettings, StackSettings, from_mapping, load_settings, to_mapping
from g2nav_safe.errors import ConfigError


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


def test_unknown_planner_name_and_fallback_rejected():
    with pytest.raises(ConfigError, match="planner.name"):
        from_mapping(StackSettings, {"planner": {"name": "rrt"}})
    with pytest.raises(ConfigError, match=r"planner.fallback\[1\]"):
        from_mapping(StackSettings, {"planner": {"fallback": ["gradient", "rrt"]}})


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
