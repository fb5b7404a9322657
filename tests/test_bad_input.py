"""Bad input of every kind (issue 10, "Bad input"): a one-line error naming the field, or a STOP
with its reason in the audit log; never a traceback, never a hang."""

from __future__ import annotations

import pytest

from g2nav_safe.cli import main
from g2nav_safe.config import StackSettings, from_mapping, load_settings
from g2nav_safe.errors import ConfigError
from g2nav_safe.sim.scenarios import MAX_AGENTS, load_scenario_file, scenario_from_mapping
from g2nav_safe.yaml_input import MAX_FILE_BYTES


@pytest.fixture
def no_simulation(monkeypatch):
    """Fail the test if an episode is simulated (every bad file is refused before the run)."""
    from g2nav_safe.sim import runner

    def refuse(*args, **kwargs):
        raise AssertionError("an episode was simulated")

    monkeypatch.setattr(runner, "run_episode", refuse)


_BOMB = "\n".join(["a: &a [x, x, x, x, x, x, x, x, x]"]
                  + [f"{c}: &{c} [{', '.join([f'*{p}'] * 9)}]" for p, c in zip("abcdef", "bcdefg", strict=True)]
                  + ["goal: [1, 2]"]) + "\n"

#: (file contents, what the one error line must contain)
SCENARIO_FILES = {
    "binary": (b"\x00\x01\xff\xfe\x00 binary", ["a UTF-8 text file", "NUL byte"]),
    "latin-1": ('goal: [1, 2]\nname: "\xe9t\xe9"\n'.encode("latin-1"), ["UTF-8", "0xe9"]),
    "deeply nested": (("goal: " + "[" * 5000 + "]" * 5000 + "\n").encode(), ["nested more than", "line 1"]),
    "huge integer": (("goal: [1, 2]\ntime_limit_s: " + "9" * 400 + "\n").encode(),
                     ["400 digits", "line 2, column 15"]),
    "agents: 5": (b"goal: [1, 2]\nagents: 5\n", ["agents: got 5", "a list of agents"]),
    "posts: 1": (b"goal: [1, 2]\nposts: 1\n", ["posts: got 1", "a list of posts"]),
    "walls: a string": (b"goal: [1, 2]\nwalls: nope\n", ["walls: got 'nope'", "a list"]),
    "waypoints: a number": (b"goal: [1, 2]\nagents:\n  - {start: [0, 1], waypoints: 3}\n",
                            ["agents[0].waypoints", "a list"]),
    "non-numeric group": (b"goal: [1, 2]\nagents:\n  - {start: [0, 1], waypoints: [[1, 1]], group: abc}\n",
                          ["agents[0].group", "an integer"]),
    "quoted boolean": ((b"goal: [1, 2]\nagents:\n  - {start: [0, 1], waypoints: [[1, 1]], "
                        b"reactive_to_robot: 'false'}\n"), ["agents[0].reactive_to_robot", "true or false"]),
    "unknown replay scene": (b"goal: [5, 0]\nreplay: {scene: nope}\n", ["replay.scene", "nope", "biwi_hotel"]),
    "duplicate key": (b"goal: [1, 2]\ngoal: [3, 4]\n", ["'goal' a second time", "line 2, column 1"]),
    "alias bomb": (_BOMB.encode(), ["aliases and anchors are not allowed", "line 1"]),
    "1e300 goal": (b"goal: [1.0e300, 2]\n", ["goal", "<= 10000 m"]),
    "1e300 wall": (b"goal: [1, 2]\nwalls:\n  - {a: [-1.0e300, 0], b: [1.0e300, 0]}\n", ["walls[0].a", "10000"]),
    "absurd height": (b"goal: [1, 2]\nposts:\n  - {centre: [3, 0], radius_m: 0.2, z_max_m: 1.0e300}\n",
                      ["posts[0].z_max_m"]),
    "5000 agents": (("goal: [5, 0]\nagents:\n" + "  - {start: [0, 9], waypoints: [[1, 9]]}\n" * 5000).encode(),
                    ["agents", "5000 items", f"at most {MAX_AGENTS}"]),
    "a week long": (b"goal: [1, 2]\ntime_limit_s: 604800\n", ["time_limit_s", "3600"]),
    "parser error": (b"goal: [1, 2]\nagents: [\n  {start: [0, 1]\n", ["valid YAML", "line", "column"]),
}


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("error: ") and "Traceback" not in err
    assert "rerun with -v" not in lines[0], f"not a handled error: {lines[0]}"
    return lines[0]


@pytest.mark.parametrize("case", list(SCENARIO_FILES))
def test_a_bad_scenario_file_is_one_line_naming_the_field_and_exit_2(case, tmp_path, capsys, no_simulation):
    data, needles = SCENARIO_FILES[case]
    path = tmp_path / "bad.yaml"
    path.write_bytes(data)
    assert main(["run", "--scenario-file", str(path), "--planner", "straight", "--quiet"]) == 2
    line = _one_error_line(capsys)
    for needle in needles:
        assert needle in line, line
    with pytest.raises(ConfigError):
        load_scenario_file(path)


CONFIG_FILES = {
    "binary": (b"\xff\xfe\x00\x00robot", ["config", "UTF-8"]),
    "duplicate key": (b"robot:\n  max_speed_mps: 0.5\nrobot:\n  max_speed_mps: 2.0\n",
                      ["'robot' a second time", "line 3, column 1"]),
    "alias": (b"robot: &r {max_speed_mps: 0.5}\n", ["anchors are not allowed"]),
    "huge integer": (b"robot:\n  max_speed_mps: " + b"9" * 400 + b"\n", ["400 digits", "line 2"]),
    "quoted boolean": (b"input_check:\n  drop_nonfinite_points: 'false'\n",
                       ["input_check.drop_nonfinite_points", "true or false"]),
    "not a mapping": (b"- robot\n", ["config", "a mapping of settings"]),
}


@pytest.mark.parametrize("case", list(CONFIG_FILES))
def test_a_bad_settings_file_is_one_line_naming_the_field_and_exit_2(case, tmp_path, capsys, no_simulation):
    data, needles = CONFIG_FILES[case]
    path = tmp_path / "bad.yaml"
    path.write_bytes(data)
    assert main(["run", "--config", str(path), "--quiet"]) == 2
    line = _one_error_line(capsys)
    for needle in needles:
        assert needle in line, line


def test_a_file_larger_than_the_limit_is_refused_without_reading_it_all(tmp_path):
    path = tmp_path / "big.yaml"
    path.write_bytes(b"# padding\n" * (MAX_FILE_BYTES // 10 + 1))
    with pytest.raises(ConfigError, match=f"at most {MAX_FILE_BYTES} bytes"):
        load_settings(path)


def test_huge_integers_from_python_name_the_field():
    with pytest.raises(ConfigError) as exc:
        from_mapping(StackSettings, {"robot": {"max_speed_mps": 10 ** 400}})
    assert exc.value.field == "robot.max_speed_mps" and "401 digits" in str(exc.value)
    with pytest.raises(ConfigError, match=r"goal"):
        scenario_from_mapping({"goal": [10 ** 400, 0]})


def test_well_formed_files_still_load(tmp_path):
    path = tmp_path / "ok.yaml"
    path.write_text("name: ok\ngoal: [4, 0]\ntime_limit_s: 1e2\nagents:\n"
                    "  - {start: [2, 1], waypoints: [[2, -1], [2, 1]], reactive_to_robot: false, group: 3, loop: true}\n")
    sc = load_scenario_file(path)
    assert sc.time_limit_s == 100.0 and sc.agents[0].reactive_to_robot is False and sc.agents[0].group == 3
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text("robot:\n  max_speed_mps: 0.8\ninput_check:\n  drop_nonfinite_points: true\n")
    s = load_settings(cfg)
    assert s.robot.max_speed_mps == 0.8 and s.input_check.drop_nonfinite_points is True
