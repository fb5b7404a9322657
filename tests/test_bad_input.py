"""Bad input of every kind (issue 10, "Bad input"): a one-line error naming the field, or a STOP
with its reason in the audit log; never a traceback, never a hang."""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from g2nav_safe.cli import main
from g2nav_safe.config import StackSettings, from_mapping, load_settings
from g2nav_safe.errors import ConfigError
from g2nav_safe.perception.types import PerceptionResult
from g2nav_safe.pipeline import ControlStack, CycleInput
from g2nav_safe.sim.scenarios import MAX_AGENTS, load_scenario_file, scenario_from_mapping
from g2nav_safe.types import ZERO_TWIST, Pose2D, TrackedObject, Twist2D
from g2nav_safe.yaml_input import MAX_FILE_BYTES
from guards.audit import MemoryAuditSink
from guards.base import Action, Reason
from guards.input_check import InputCheckGuard
from guards.registry import check_stages, make_chain, make_guard
from tests.guards.inputs import T0, make_input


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


# --------------------------------------------------------------------------- the guard stages

def _settings(**sections) -> StackSettings:
    return from_mapping(StackSettings, sections)


def test_an_empty_stage_list_still_runs_the_input_check_first_and_nan_points_stop():
    stack = ControlStack(_settings(guards={"stages": []}), planner="straight")
    assert stack.guards.names[1:] == ("input",)  # after the plan-age check
    nan_cloud = EMPTY.copy()
    nan_cloud[5, 0] = math.nan
    out = stack.step(cycle_input(1.0, points=nan_cloud, measured=Twist2D(1.0, 0.0)))
    assert out.command == ZERO_TWIST and out.guard.reason == Reason.NONFINITE_POINTS
    stack = ControlStack(_settings(guards={"stages": ["reflex"]}), planner="straight")
    assert stack.guards.names[1:] == ("input", "reflex")


@pytest.mark.parametrize(("stages", "field"), [(["reflex", "input"], "guards.stages[1]"),
                                               (["input", "reflex", "reflex"], "guards.stages[2]")])
def test_the_input_check_only_first_and_no_stage_twice(tmp_path, stages, field):
    with pytest.raises(ConfigError) as exc:
        check_stages(tuple(stages))
    assert exc.value.field == field
    path = tmp_path / "c.yaml"
    path.write_text(f"guards:\n  stages: {stages}\n")
    with pytest.raises(ConfigError, match=re.escape(field)):
        load_settings(path)


# --------------------------------------------------------------------------- ControlStack is total

GOAL = Pose2D(6.0, 0.0, 0.0)
ORIGIN = Pose2D(0.0, 0.0, 0.0)
_g = np.linspace(-6.0, 6.0, 13)
EMPTY = np.column_stack([np.repeat(_g, 13), np.tile(_g, 13), np.zeros(169)])  # the ground


def cycle_input(t: float, *, points=EMPTY, measured=ZERO_TWIST, pose=ORIGIN, goal=GOAL, objects=(),
                registered_mask=None) -> CycleInput:
    perceived = dataclasses.replace(PerceptionResult.of_points(points, t, objects, registered_mask), stamp_s=t)
    return CycleInput(time_s=t, pose=pose, measured=measured, odom_stamp_s=t, goal=goal, perception=perceived)


def _stopped_with(out, sink, reason: Reason, field: str) -> None:
    assert out.command == ZERO_TWIST
    rec = [r for r in sink.records if r["action"] == "STOP" and r["reason"] == reason.value]
    assert rec, sink.records
    assert any(str(r["evidence"].get("field", "")).startswith(field) for r in rec), rec


JUNK_INPUTS = {
    "None": (None, "input"),
    "a tuple": ((1.0, ORIGIN, ZERO_TWIST, 1.0, GOAL, None), "input"),
    "measured None": (dataclasses.replace(cycle_input(1.0), measured=None), "measured"),
    "measured a tuple": (dataclasses.replace(cycle_input(1.0), measured=(0.5, 0.0)), "measured"),
    "non-numeric twist": (dataclasses.replace(cycle_input(1.0), measured=Twist2D("fast", 0.0)), "measured.v"),
    "perception a string": (dataclasses.replace(cycle_input(1.0), perception="cloud"), "perception"),
    "time a string": (dataclasses.replace(cycle_input(1.0), time_s="now"), "time_s"),
}


@pytest.mark.parametrize("case", list(JUNK_INPUTS))
@pytest.mark.parametrize("call", ["step", "follow", "plan"])
def test_the_stack_never_raises_on_junk_and_stops_with_the_field(case, call):
    inp, field = JUNK_INPUTS[case]
    sink = MemoryAuditSink()
    stack = ControlStack(audit=sink, planner="straight")
    result = getattr(stack, call)(inp)
    if call == "plan":
        assert result.trajectory is None and "input refused" in result.reason
        out = stack.follow(cycle_input(1.0))  # the refused plan was not offered; the records are written now
        assert out.command.speed == 0.0
    else:
        _stopped_with(result, sink, Reason.MALFORMED_INPUT, field)
    assert any(r["guard"] == "input" and r["action"] == "STOP" for r in sink.records)


@pytest.mark.parametrize(("change", "reason", "field"), [
    ({"pose": Pose2D(math.nan, 0.0, 0.0)}, Reason.NONFINITE_ODOMETRY, "pose.x"),
    ({"pose": Pose2D(0.0, 0.0, math.inf)}, Reason.NONFINITE_ODOMETRY, "pose.theta"),
    ({"goal": Pose2D(math.inf, 0.0, 0.0)}, Reason.MALFORMED_INPUT, "goal.x"),
    ({"goal": Pose2D(6.0, math.nan, 0.0)}, Reason.MALFORMED_INPUT, "goal.y"),
])
def test_a_non_finite_pose_or_goal_is_a_stop_with_its_reason(change, reason, field):
    sink = MemoryAuditSink()
    stack = ControlStack(audit=sink, planner="straight")
    for k in range(5):  # moving at speed first
        out = stack.step(cycle_input(0.1 * k, measured=Twist2D(0.8, 0.0)))
    assert out.command.v > 0.0
    out = stack.step(dataclasses.replace(cycle_input(0.5, measured=Twist2D(0.8, 0.0)), **change))
    _stopped_with(out, sink, reason, field)
    assert out.reason.startswith("input: ")


def _usable(name: str, value) -> bool:
    """Whether ``value`` is a usable ``name`` of :func:`cycle_input` (only junk is asserted on)."""
    real = isinstance(value, (int, float)) and not isinstance(value, bool)
    if name == "time_s":
        return real and math.isfinite(value)
    if name in ("pose", "goal"):
        return isinstance(value, Pose2D) and value.is_finite()
    if name == "measured":
        return isinstance(value, Twist2D) and value.is_finite()
    if name == "odom_stamp_s":
        return real and math.isfinite(value) and abs(value - 1.0) <= 0.3
    return value is None


@settings(max_examples=60, deadline=None)
@given(st.one_of(st.none(), st.integers(), st.text(max_size=5), st.floats(), st.tuples(st.floats(), st.floats()),
                 st.builds(Twist2D, st.floats(), st.floats()), st.builds(Pose2D, st.floats(), st.floats(),
                                                                          st.floats())),
       st.sampled_from(["time_s", "pose", "measured", "odom_stamp_s", "goal", "perception"]))
def test_any_junk_in_any_field_gives_a_zero_command_and_never_raises(value, name):
    max_speed = StackSettings().robot.max_speed_mps
    for call in ("step", "follow"):
        stack = ControlStack(planner="straight")
        inp = dataclasses.replace(cycle_input(1.0, measured=Twist2D(0.5, 0.0)), **{name: value})
        out = getattr(stack, call)(inp)
        assert isinstance(out.command, Twist2D) and out.command.is_finite() and isinstance(out.reason, str)
        assert out.command.speed <= max_speed + 1e-9
        if not _usable(name, value):
            assert out.command == ZERO_TWIST, (name, value, out.reason)


# --------------------------------------------------------------------------- the input check

@pytest.mark.parametrize("stages", [["input"], ["reflex"], ["cbf"], ["input", "reflex", "cbf"]])
def test_a_transposed_cloud_is_refused_by_every_stage_naming_the_shape(stages):
    transposed = np.ascontiguousarray(EMPTY.T)  # (3, 169): used to pass as 3 points
    s = _settings(guards={"stages": stages})
    for stage in stages:  # each guard on its own, and the chain
        res = make_guard(stage, s).apply(make_input(transposed))
        assert res.action == Action.STOP and res.reason == Reason.MALFORMED_INPUT, (stage, res.reason)
        assert res.evidence["field"] == "points_xyz" and res.evidence["shape"] == "(3, 169)"
        assert "transposed" in res.evidence["detail"]
    assert make_chain(s).apply(make_input(transposed)).command == ZERO_TWIST
    assert make_chain(s).apply(make_input(EMPTY)).action != Action.STOP  # the (169, 3) cloud is fine


def test_time_going_backwards_is_caught_by_the_input_check():
    guard = InputCheckGuard(StackSettings().input_check)
    assert guard.apply(make_input(time_s=T0)).action == Action.PASS
    res = guard.apply(make_input(time_s=T0 - 0.5))
    assert res.action == Action.STOP and res.reason == Reason.TIME_WENT_BACKWARDS
    assert res.evidence["last_time_s"] == T0
    assert guard.apply(make_input(time_s=T0)).action == Action.PASS  # the same time again is fine
    guard.reset()
    assert guard.apply(make_input(time_s=T0 - 0.5)).action == Action.PASS
    chain = make_chain(_settings(guards={"stages": []}))  # the input check alone still catches it
    assert chain.apply(make_input(time_s=T0)).action == Action.PASS
    assert chain.apply(make_input(time_s=T0 - 1.0)).reason == Reason.TIME_WENT_BACKWARDS


@pytest.mark.parametrize("limit", [math.nan, -1.0, "fast"])
def test_a_broken_speed_limit_is_a_stop_with_an_audit_record(limit):
    chain = make_chain(StackSettings())
    res = chain.apply(dataclasses.replace(make_input(), speed_limit_mps=limit))
    assert res.command == ZERO_TWIST and res.action == Action.STOP and res.reason == Reason.MALFORMED_INPUT
    assert any(r["reason"] == Reason.MALFORMED_INPUT.value and r["evidence"]["field"] == "speed_limit_mps"
               for r in res.records)


def test_more_points_or_objects_than_the_limits_stop_before_any_stage_runs(monkeypatch):
    s = StackSettings()
    sink = MemoryAuditSink()
    stack = ControlStack(s, audit=sink, planner="straight")

    def refuse(*args, **kwargs):
        raise AssertionError("the planning stage ran")

    monkeypatch.setattr(stack.planning, "plan", refuse)
    big = np.zeros((s.input_check.max_frame_points + 1, 3))
    out = stack.step(cycle_input(1.0, points=big, measured=Twist2D(0.5, 0.0)))
    _stopped_with(out, sink, Reason.INPUT_TOO_LARGE, "points_xyz")
    crowd = tuple(TrackedObject(i, np.array([5.0 + i * 1e-3, 3.0]), np.zeros(2), 0.2)
                  for i in range(s.input_check.max_objects + 1))
    out = stack.step(cycle_input(1.1, objects=crowd, measured=Twist2D(0.5, 0.0)))
    _stopped_with(out, sink, Reason.INPUT_TOO_LARGE, "objects")
    # the guards alone refuse them too
    res = InputCheckGuard(s.input_check).apply(make_input(big))
    assert res.reason == Reason.INPUT_TOO_LARGE
    res = InputCheckGuard(s.input_check).apply(make_input(objects=crowd))
    assert res.reason == Reason.INPUT_TOO_LARGE


def test_the_bench_refusal_cases_are_refusals_and_the_limit_case_is_not():
    from g2nav_safe import bench

    cases = {name: fn for name, fn, *_ in bench.oversize_cases(4)}
    assert len(cases) == 3
    for name, fn in cases.items():
        out = fn()
        refused = out.reason.startswith("input: input_too_large")
        assert refused == ("refusing" in name), (name, out.reason)


def test_an_invalid_perception_result_stops_with_perception_failed_and_the_reason_in_the_audit():
    sink = MemoryAuditSink()
    stack = ControlStack(_settings(), planner="straight", audit=sink)
    good = stack.step(cycle_input(1.0, measured=Twist2D(0.5, 0.0)))
    assert good.command.v > 0.0  # the same input, valid, drives
    bad_inp = cycle_input(1.1, measured=Twist2D(0.5, 0.0))
    bad = dataclasses.replace(bad_inp, perception=dataclasses.replace(
        bad_inp.perception, error="detector 'hog' raised ValueError: image of shape (4, 4)"))
    out = stack.step(bad)
    _stopped_with(out, sink, Reason.PERCEPTION_FAILED, "perception_error")
    rec = [r for r in sink.records if r["reason"] == Reason.PERCEPTION_FAILED.value][-1]
    assert "hog" in rec["evidence"]["perception_error"]
    # and it drives again once perception is valid
    again = stack.step(cycle_input(1.2, measured=Twist2D(0.0, 0.0)))
    assert again.guard.reason != Reason.PERCEPTION_FAILED
