"""The g2nav-safe command: run, scenarios, audit, bench, config; its help, version, errors and exit codes."""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

import g2nav_safe
from g2nav_safe import bench, cli
from g2nav_safe.bench import EpisodeFigure, Figure
from g2nav_safe.cli import build_parser, main

DIGITS = cli.JSON_SIGNIFICANT_DIGITS


def json_floats(obj):
    """Every float in a parsed JSON document."""
    if isinstance(obj, float):
        yield obj
    elif isinstance(obj, dict):
        for v in obj.values():
            yield from json_floats(v)
    elif isinstance(obj, list):
        for v in obj:
            yield from json_floats(v)


def strict_json(path: Path):
    """Parse ``path``; NaN/Infinity (not JSON) fail the test."""
    def refuse(name):
        raise AssertionError(f"{path.name} holds {name}, which is not JSON")

    return json.loads(path.read_text(), parse_constant=refuse)


def assert_rounded(data, digits: int = DIGITS) -> None:
    floats = list(json_floats(data))
    assert floats, "no floats at all: the check would be vacuous"
    too_long = [x for x in floats if float(f"{x:.{digits}g}") != x]
    assert not too_long, f"floats with more than {digits} significant digits: {too_long[:5]}"


def subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    raise AssertionError("no sub-commands")


def cli_subprocess(*args: str, cwd: Path, closed_stdout: bool = False) -> subprocess.CompletedProcess:
    """``python -m g2nav_safe ARGS``; with ``closed_stdout`` the reader of its stdout is gone before it writes."""
    cmd = [sys.executable, "-m", "g2nav_safe", *args]
    if not closed_stdout:
        return subprocess.run(cmd, check=False, cwd=cwd, capture_output=True, text=True, timeout=300)
    proc = subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    proc.stdout.close()  # like `| head` that has already exited
    err = proc.stderr.read()
    rc = proc.wait(timeout=300)
    return subprocess.CompletedProcess(cmd, rc, "", err)


@pytest.fixture
def no_simulation(monkeypatch):
    """Fail the test if an episode is simulated."""
    from g2nav_safe.sim import runner

    def refuse(*args, **kwargs):
        raise AssertionError("an episode was simulated")

    monkeypatch.setattr(runner, "run_episode", refuse)


@pytest.fixture(scope="module")
def run_log(tmp_path_factory) -> Path:
    """The audit log of one ``run --scenario step-in --planner straight`` (the reflex guard intervenes)."""
    log = tmp_path_factory.mktemp("run") / "run.jsonl"
    assert main(["run", "--scenario", "step-in", "--planner", "straight", "--audit", str(log), "--quiet"]) == 0
    return log


# ------------------------------------------------------------------ run / scenarios (the simulator)

RUN_METRIC_KEYS = ("success", "collisions", "svt_s", "time_s", "distance_m", "min_clearance_m", "intimate_s",
                   "personal_s", "path_irregularity", "mean_abs_jerk", "off_traversable_s", "intervention_cycles")
SCENARIO_NAMES = ("corridor", "crossing", "overtaking", "head-on-group", "doorway", "step-in", "swinging-bag",
                  "protruding-pipe", "car-park", "narrow-path")


def test_run_step_in_without_guards_writes_rounded_metrics_and_collides(tmp_path, capsys):
    js = tmp_path / "m.json"
    rc = main(["run", "--scenario", "step-in", "--planner", "straight", "--guards", "none", "--json", str(js),
               "--quiet"])
    assert rc == 0
    data = strict_json(js)
    for key in RUN_METRIC_KEYS:
        assert key in data, key
    assert data["scenario"] == "step-in" and data["planner"] == "straight" and data["guards"] == ["input"]
    assert data["collisions"] >= 1 and data["collisions_by_kind"]["person"] >= 1
    assert data["success"] is False
    assert_rounded(data)
    out = capsys.readouterr().out
    assert "collisions" in out and "planner straight" in out


@pytest.mark.parametrize("spec, stages", [("cbf", ["input", "cbf"]), ("reflex,cbf", ["input", "reflex", "blind_zone", "cbf"])])
def test_run_with_the_cbf_guard(tmp_path, spec, stages):
    js = tmp_path / "m.json"
    rc = main(["run", "--scenario", "step-in", "--planner", "straight", "--guards", spec, "--json", str(js),
               "--quiet"])
    assert rc == 0
    data = json.loads(js.read_text())
    assert data["guards"] == stages and data["collisions"] == 0


@pytest.mark.parametrize("spec", ["bogus", "reflex,bogus", ","])
def test_run_refuses_an_unknown_guards_value_naming_the_option(capsys, no_simulation, spec):
    rc = main(["run", "--scenario", "step-in", "--guards", spec, "--quiet"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "--guards" in err


@pytest.mark.parametrize("args, option", [(["--plan-rate-hz", "0"], "--plan-rate-hz"),
                                          (["--plan-rate-hz", "nan"], "--plan-rate-hz"),
                                          (["--plan-latency-s", "-1"], "--plan-latency-s"),
                                          (["--plan-max-age-s", "0"], "--plan-max-age-s")])
def test_run_refuses_a_bad_planning_rate_latency_or_age_naming_the_option(capsys, no_simulation, args, option):
    rc = main(["run", "--scenario", "step-in", "--quiet", *args])
    assert rc == 2
    assert capsys.readouterr().err.startswith(f"error: {option}")


def test_run_warns_when_every_plan_would_be_too_old_to_follow(capsys):
    rc = main(["run", "--scenario", "step-in", "--planner", "straight", "--quiet", "--plan-rate-hz", "2",
               "--plan-latency-s", "0.5"])
    out, err = capsys.readouterr()
    assert rc == 0 and "planner.max_plan_age_s (0.5 s)" in err and "--plan-max-age-s" in err
    assert "plan_age:stale_plan" in out  # and the follow stage did brake for it


@pytest.mark.parametrize("spec, stages", [
    ("none", ("input",)),
    ("reflex", ("input", "reflex", "blind_zone")),  # the reflex preset brings the blind-zone stage
    ("reflex+cbf", ("input", "reflex", "blind_zone", "cbf")),
    ("reflex,cbf", ("input", "reflex", "blind_zone", "cbf")),
    ("cbf+reflex", ("input", "reflex", "blind_zone", "cbf")),  # cbf goes last
    ("cbf, reflex, cbf", ("input", "reflex", "blind_zone", "cbf")),
    ("input+reflex", ("input", "reflex", "blind_zone")),
    ("blind_zone+reflex", ("input", "blind_zone", "reflex")),
    ("cbf", ("input", "cbf")),
])
def test_guard_specs_become_stages_with_input_first_and_cbf_last(spec, stages):
    from guards.registry import guard_stages

    assert guard_stages(spec) == stages
    assert not hasattr(cli, "guard_stages")  # one home: guards.registry


def test_an_unknown_guard_in_a_spec_lists_the_registered_ones(capsys, no_simulation):
    assert main(["run", "--guards", "reflex+vlm", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "--guards: unknown guard 'vlm'; available: blind_zone, cbf, input, reflex" in err


def _config_file(tmp_path, text):
    p = tmp_path / "c.yaml"
    p.write_text(text)
    return str(p)


@pytest.mark.parametrize("text, expected", [
    ("guards:\n  stages: [input, lidar]\n", "guards.stages[1]: unknown guard 'lidar'; available: blind_zone, cbf, input, reflex"),
    ("guards:\n  stages: [input, cbf, reflex]\n",
     "guards.stages: got ['input', 'cbf', 'reflex'], expected 'cbf' as the last stage"),
    ("planner:\n  fallback: [gradient, rrt]\n", "planner.fallback[1]: unknown planner 'rrt'; available:"),
])
def test_run_and_config_refuse_unknown_names_and_a_bad_order_from_the_registries(tmp_path, capsys, no_simulation,
                                                                                text, expected):
    path = _config_file(tmp_path, text)
    assert main(["run", "--config", path, "--quiet"]) == 2
    assert expected in capsys.readouterr().err
    for argv in (["config", "--config", path], ["config", "--check", "--config", path]):
        assert main(argv) == 2
        assert expected in capsys.readouterr().err


def test_run_checks_the_names_after_the_command_line_overrides(tmp_path, monkeypatch, capsys):
    from g2nav_safe.sim import runner

    seen = []

    def record(scenario, settings, *args, **kwargs):
        seen.append(settings)
        raise KeyboardInterrupt  # stop before simulating (main exits 130)

    monkeypatch.setattr(runner, "run_episode", record)
    path = _config_file(tmp_path, "planner:\n  name: rrt\n")
    assert main(["run", "--config", path, "--planner", "straight", "--quiet"]) == 130
    assert seen and seen[0].planner.name == "straight"


def test_config_check_prints_one_line(tmp_path, capsys):
    assert main(["config", "--check"]) == 0
    assert capsys.readouterr().out == "settings OK: the embedded defaults\n"
    path = _config_file(tmp_path, "input_check:\n  max_perception_age_s: 0.5\n")
    assert main(["config", "--check", "--config", path]) == 0
    assert capsys.readouterr().out == f"settings OK: {path}\n"


def test_config_prints_the_input_check_section(capsys):
    assert main(["config"]) == 0
    data = yaml.safe_load(capsys.readouterr().out)
    assert data["input_check"]["max_perception_age_s"] == 0.3
    assert "max_points_age_s" in data["input_check"] and "max_points_age_s" not in data["reflex_zone"]
    assert data["planner"]["max_plan_age_s"] == 0.5


def test_the_planner_choices_come_from_the_registry():
    from planners import known_planners

    run = subcommands(build_parser())["run"]
    action = next(a for a in run._actions if "--planner" in a.option_strings)
    assert list(action.choices) == known_planners()


def test_run_refuses_an_unknown_scenario_listing_the_available_ones(capsys, no_simulation):
    rc = main(["run", "--scenario", "roundabout", "--quiet"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "roundabout" in err
    for name in SCENARIO_NAMES:
        assert name in err


def test_run_refuses_a_corridor_longer_than_150_m(capsys, no_simulation):
    rc = main(["run", "--scenario", "corridor", "--length-m", "200", "--quiet"])
    assert rc == 2
    assert "corridor.length_m" in capsys.readouterr().err


@pytest.mark.parametrize("args, option, expected", [
    (["--seed", "-1"], "--seed", "an integer >= 0"),
    (["--seeds", "0"], "--seeds", "an integer >= 1"),
    (["--seeds", "3", "--render", "x.png"], "--seeds", "1 when --audit or --render is given"),
])
def test_run_refuses_bad_counts_in_one_line_naming_the_option(capsys, no_simulation, args, option, expected):
    rc = main(["run", "--scenario", "step-in", "--quiet", *args])
    assert rc == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"error: {option}: ") and expected in err, err
    assert "Traceback" not in err


def test_a_negative_seed_is_one_line_from_the_installed_command_too(tmp_path):
    res = cli_subprocess("run", "--seed", "-1", cwd=tmp_path)
    assert res.returncode == 2
    assert res.stderr == "error: --seed: got -1, expected an integer >= 0\n"


@pytest.mark.parametrize("option, value, expected", [
    ("--json", "{tmp}/no-such-dir/m.json", "does not exist"),
    ("--audit", "{tmp}/no-such-dir/a.jsonl", "does not exist"),
    ("--render", "{tmp}/no-such-dir/r.png", "does not exist"),
    ("--render", "{tmp}/r.jpg", "ending in .png or .gif"),
    ("--render", "{tmp}/r", "ending in .png or .gif"),
    ("--json", "{tmp}", "not a directory"),
    ("--audit", "{tmp}/a-file/a.jsonl", "is not a directory"),
])
def test_output_paths_are_checked_before_the_episode(tmp_path, capsys, no_simulation, option, value, expected):
    (tmp_path / "a-file").write_text("x")
    path = value.format(tmp=tmp_path)
    rc = main(["run", "--scenario", "step-in", "--quiet", option, path])
    assert rc == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {option}: got {path!r}") and expected in err, err
    assert err.count("\n") == 1


def test_an_unwritable_output_directory_is_refused_before_the_episode(tmp_path, capsys, no_simulation):
    # a directory no file can be created in, whoever we are (root passes os.access checks)
    if not Path("/proc/self").is_dir():
        pytest.skip("no /proc on this system")
    rc = main(["run", "--scenario", "step-in", "--quiet", "--json", "/proc/m.json"])
    assert rc == 2
    err = capsys.readouterr().err
    assert err.startswith("error: --json: got '/proc/m.json'") and "writable" in err, err


def test_a_capital_gif_suffix_is_accepted():
    cli.check_output_path("--render", "RUN.GIF", (".png", ".gif"))
    cli.check_output_path("--render", "", (".png", ".gif"))  # '' = no picture
    cli.check_output_path("--json", None)


def test_scenarios_lists_all_ten(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    listed = [line.split()[0] for line in out.splitlines()[:10]]
    assert listed == list(SCENARIO_NAMES)
    for line in out.splitlines()[:10]:
        assert len(line.split()) > 2  # a name and a description


def test_run_writes_an_audit_log_that_verifies(run_log, capsys):
    from guards.audit import verify_log

    rep = verify_log(run_log)
    assert rep.ok, rep.why
    assert rep.lines >= 2
    records = [json.loads(line) for line in run_log.read_text().splitlines()]
    assert any(r.get("guard") == "reflex" for r in records)
    assert main(["audit", "--verify", str(run_log)]) == 0
    assert "hash chain intact" in capsys.readouterr().out


def test_audit_verify_names_the_first_edited_line(run_log, tmp_path, capsys):
    lines = run_log.read_text().splitlines()
    assert len(lines) >= 2
    rec = json.loads(lines[1])
    rec["action"] = "PASS" if rec["action"] != "PASS" else "STOP"
    lines[1] = json.dumps(rec)
    bad = tmp_path / "tampered.jsonl"
    bad.write_text("\n".join(lines) + "\n")
    assert main(["audit", "--verify", str(bad)]) == 1
    assert "line 2" in capsys.readouterr().out


def test_audit_summary_lists_guards(run_log, capsys):
    assert main(["audit", str(run_log)]) == 0
    out = capsys.readouterr().out
    assert "reflex" in out


# ------------------------------------------------------------------ bench

def test_bench_quick_writes_every_figure_rounded(tmp_path, capsys):
    js = tmp_path / "b.json"
    assert main(["bench", "--quick", "--json", str(js)]) == 0
    data = strict_json(js)
    names = [f["name"] for f in data["figures"]]
    assert any("reflex zone mask" in n for n in names)
    assert any("full synchronous cycle" in n for n in names) and any("follow stage" in n for n in names)
    assert all(f["median_s"] > 0 for f in data["figures"])
    assert not any("NO PLAN" in n for n in names), "planner benchmarks must time successful plans"
    assert "realtime_factor" in data["episode"]
    assert isinstance(data["missed_targets"], list)
    assert_rounded(data)


FAST = Figure("fast op", 1.2345678e-6, 2.0e-6, 5, 1e-3, 1.0)
SLOW = Figure("slow op", 2.0e-2, 3.0e-2, 5, 1e-2, 3.0)
WIDE = Figure("wide op", 1.0e-6, 1.0e-6, 5, None, 40.0, 25.0)
UNTARGETED = Figure("untargeted op", 9.0, 9.0, 5, None, 1.0)


@pytest.fixture
def fake_bench(monkeypatch):
    """``bench`` with the figures given to ``set(...)`` instead of measured ones."""
    state: dict = {"figs": [], "episode": None}

    def run_bench(runs=200, quick=False, progress=True):
        return list(state["figs"])

    def run_episode_bench(quick=False, progress=False):
        assert state["episode"] is not None, "the episode was not expected to run"
        return state["episode"]

    monkeypatch.setattr(bench, "run_bench", run_bench)
    monkeypatch.setattr(bench, "run_episode_bench", run_episode_bench)
    return state


@pytest.mark.parametrize("check", [False, True])
def test_bench_check_exits_1_and_names_the_missed_targets(tmp_path, capsys, fake_bench, check):
    fake_bench["figs"] = [FAST, SLOW, WIDE, UNTARGETED]
    js = tmp_path / "b.json"
    rc = main(["bench", "--no-episode", "--json", str(js), *(["--check"] if check else [])])
    out, err = capsys.readouterr()
    assert rc == (1 if check else 0)
    missed = strict_json(js)["missed_targets"]
    assert [m.split(":")[0] for m in missed] == ["slow op", "wide op"]
    assert "2 targets missed" in out and "slow op" in out and "wide op" in out
    if check:
        assert err.startswith("error: bench --check: 2 targets missed") and "slow op" in err and "wide op" in err
        assert "fast op" not in err and "untargeted" not in err
    else:
        assert err == ""


def test_bench_check_passes_when_every_target_is_met(tmp_path, capsys, fake_bench):
    fake_bench["figs"] = [FAST, UNTARGETED]
    fake_bench["episode"] = EpisodeFigure("corridor", 20.0, 1.0, 10.0, {}, {})
    js = tmp_path / "b.json"
    assert main(["bench", "--check", "--json", str(js)]) == 0
    assert "every target met" in capsys.readouterr().out
    data = strict_json(js)
    assert data["missed_targets"] == []
    assert data["figures"][0]["median_s"] == 1.235e-6  # 4 significant digits, not 4 decimals


def test_bench_check_fails_on_a_slow_episode(tmp_path, capsys, fake_bench):
    fake_bench["figs"] = [FAST]
    fake_bench["episode"] = EpisodeFigure("corridor", 20.0, 4.0, 10.0, {}, {})
    assert main(["bench", "--check", "--json", str(tmp_path / "b.json")]) == 1
    assert "episode corridor: 5.0x real time < 10x" in capsys.readouterr().err


def test_a_planner_figure_that_timed_a_failed_plan_is_a_miss():
    fig = Figure("casadi planner warm, 20 waypoints [NO PLAN: infeasible]", 1e-3, 1e-3, 5, 10e-3, 1.0)
    assert bench.missed_targets([fig]) == [f"{fig.name}: timed a failed plan"]


def test_bench_refuses_a_bad_json_path_and_zero_runs_before_measuring(tmp_path, capsys, fake_bench):
    fake_bench["figs"] = None  # list(None) would fail: nothing may be measured
    assert main(["bench", "--json", str(tmp_path / "missing" / "b.json")]) == 2
    assert capsys.readouterr().err.startswith("error: --json: ")
    assert main(["bench", "--runs", "0"]) == 2
    assert capsys.readouterr().err == "error: --runs: got 0, expected an integer >= 1\n"


# ------------------------------------------------------------------ JSON rounding

def test_round_floats_walks_containers_and_writes_non_finite_as_null():
    data = {"a": 0.123456789, "b": [1.0 / 3.0, (2.0 / 3.0, math.nan)], "c": math.inf, "d": -math.inf,
            "e": True, "f": 7, "g": "x", "h": None, "i": np.float64(12345.678), "j": np.array([0.5, 1e-7 / 3]),
            "k": np.int64(3), "l": 123456.0}
    got = cli.round_floats(data)
    assert got == {"a": 0.1235, "b": [0.3333, [0.6667, None]], "c": None, "d": None, "e": True, "f": 7,
                   "g": "x", "h": None, "i": 12350.0, "j": [0.5, 3.333e-08], "k": 3, "l": 123500.0}
    assert type(got["e"]) is bool and type(got["k"]) is int
    json.dumps(got, allow_nan=False)


def test_write_json_file_rounds_and_refuses_nothing(tmp_path):
    path = tmp_path / "x.json"
    cli.write_json_file(path, {"x": [math.pi, math.nan]})
    assert strict_json(path) == {"x": [3.142, None]}


# ------------------------------------------------------------------ config

def test_config_prints_defaults_and_rejects_bad_files(tmp_path, capsys):
    assert main(["config"]) == 0
    data = yaml.safe_load(capsys.readouterr().out)
    assert data["reflex_zone"]["horizon_s"] == 1.5
    bad = tmp_path / "bad.yaml"
    bad.write_text("robot:\n  max_speed_mps: 9\n")
    assert main(["config", "--config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "robot.max_speed_mps" in err and "(0.0, 5.0]" in err


# ------------------------------------------------------------------ version and help

def test_version_comes_from_the_installed_metadata(capsys):
    from importlib.metadata import version

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out == f"g2nav-safe {version('g2nav-safe')}\n"
    assert version("g2nav-safe") == g2nav_safe.__version__, "g2nav_safe.__version__ lags pyproject.toml"


def test_version_falls_back_to_the_source_without_metadata(monkeypatch):
    import importlib.metadata as md

    def missing(name):
        raise md.PackageNotFoundError(name)

    monkeypatch.setattr(md, "version", missing)
    assert cli.package_version() == g2nav_safe.__version__


def test_the_top_level_help_says_what_the_tool_does(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "100")
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "a safety-verified social navigation stack" in text
    assert "The main job is `run`" in text
    for name in ("run", "scenarios", "certify", "bench", "audit", "config", "--version"):
        assert name in text


def test_every_argument_of_every_command_has_help_showing_its_default(monkeypatch):
    monkeypatch.setenv("COLUMNS", "1000")  # no line wrapping: values stay whole
    parser = build_parser()
    subs = subcommands(parser)
    assert {"run", "scenarios", "certify", "bench", "audit", "config"} <= set(subs)
    checked = 0
    for name, sp in [("g2nav-safe", parser), *subs.items()]:
        text = " ".join(sp.format_help().split())
        assert "(default: None)" not in text, f"{name}: a default of None is shown as such"
        for action in sp._actions:
            if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
                continue
            label = f"{name} {'/'.join(action.option_strings) or action.dest}"
            assert action.help and action.help.strip(), f"{label}: no help text"
            if not action.option_strings or isinstance(action, argparse._VersionAction):
                continue  # a positional is required: it has no default
            shown = cli.HelpFormatter(sp.prog)._get_help_string(action) or ""
            assert "default" in shown, f"{label}: the help does not say the default"
            if action.default not in (None, False, argparse.SUPPRESS):
                assert f"default: {action.default}" in text, f"{label}: default {action.default!r} not shown"
            checked += 1
    assert checked >= 25


def test_verbose_is_accepted_before_and_after_the_command():
    p = build_parser()
    assert p.parse_args(["-v", "config"]).verbose is True
    assert p.parse_args(["config", "-v"]).verbose is True
    assert p.parse_args(["config"]).verbose is False


# ------------------------------------------------------------------ errors and exit codes

@pytest.mark.parametrize("name", ["demo", "scenes"])
def test_retired_commands_say_what_to_use_instead(capsys, name):
    assert name not in subcommands(build_parser())
    assert main([name, "--scene", "free-space"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"error: {name} was retired: ")
    assert "g2nav-safe run --scenario NAME" in err or "g2nav-safe scenarios" in err


def test_demo_is_gone():
    with pytest.raises(ModuleNotFoundError):
        import g2nav_safe.demo  # noqa: F401


def _raise(exc: BaseException):
    def cmd(args):
        raise exc

    return cmd


def test_an_unexpected_error_is_one_line_with_a_hint(monkeypatch, capsys):
    monkeypatch.setattr(cli, "_cmd_config", _raise(RuntimeError("boom\nsecond line")))
    assert main(["config"]) == 2
    err = capsys.readouterr().err
    assert err == "error: RuntimeError: boom; second line (rerun with -v for the traceback)\n"


@pytest.mark.parametrize("argv", [["-v", "config"], ["config", "-v"]])
def test_verbose_prints_the_traceback_of_an_unexpected_error(monkeypatch, capsys, argv):
    monkeypatch.setattr(cli, "_cmd_config", _raise(ZeroDivisionError("float division by zero")))
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("Traceback (most recent call last):")
    assert err.splitlines()[-1] == "error: ZeroDivisionError: float division by zero"


def test_ctrl_c_is_one_line_and_exit_130(monkeypatch, capsys):
    monkeypatch.setattr(cli, "_cmd_config", _raise(KeyboardInterrupt()))
    assert main(["config"]) == 130
    assert capsys.readouterr().err == "interrupted\n"


def test_a_broken_pipe_exits_141_without_a_message(monkeypatch, capsys):
    monkeypatch.setattr(cli, "_cmd_config", _raise(BrokenPipeError(32, "Broken pipe")))
    assert main(["config"]) == 141
    assert capsys.readouterr().err == ""


class _ClosedPipe:
    """A stdout whose reader has gone: every write and flush fails with EPIPE."""

    def __init__(self):
        self.attempts = 0

    def write(self, text):
        self.attempts += 1
        raise BrokenPipeError(32, "Broken pipe")

    def flush(self):
        raise BrokenPipeError(32, "Broken pipe")


def test_the_work_goes_on_when_stdout_has_no_reader(monkeypatch, capsys, fake_bench, tmp_path):
    fake_bench["figs"] = [FAST, SLOW]
    pipe = _ClosedPipe()
    monkeypatch.setattr(sys, "stdout", pipe)
    js = tmp_path / "b.json"
    assert main(["bench", "--no-episode", "--json", str(js)]) == 141
    assert sys.stdout is pipe  # put back
    assert pipe.attempts >= 2  # the report went on (into the void), not stopped at the first line
    assert strict_json(js)["missed_targets"]
    assert main(["bench", "--no-episode", "--check", "--json", str(js)]) == 1  # a failed check still says so
    assert "slow op" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["audit", "audit --verify", "config"])
def test_a_closed_stdout_is_quiet_for_the_real_command(tmp_path, run_log, command):
    args = [*command.split(), str(run_log)] if command.startswith("audit") else [command]
    res = cli_subprocess(*args, cwd=tmp_path, closed_stdout=True)
    assert res.stderr == ""
    assert res.returncode == 141


def test_a_closed_stdout_after_an_episode_is_quiet(tmp_path):
    res = cli_subprocess("run", "--scenario", "step-in", "--planner", "straight", "--quiet", "--json", "m.json",
                         cwd=tmp_path, closed_stdout=True)
    assert res.stderr == ""
    assert res.returncode == 141
    assert (tmp_path / "m.json").exists()  # the work was done; only the report had no reader


def test_proofs_without_z3_say_what_to_install_in_one_line(tmp_path):
    code = ("import runpy, sys\n"
            "sys.modules['z3'] = None  # import z3 raises ModuleNotFoundError, as without z3-solver\n"
            "runpy.run_module('proofs', run_name='__main__', alter_sys=True)\n")
    res = subprocess.run([sys.executable, "-c", code], check=False, cwd=tmp_path, capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 2, res.stderr
    assert res.stdout == ""
    assert res.stderr.count("\n") == 1 and "Traceback" not in res.stderr
    assert res.stderr.startswith("error: ") and "z3" in res.stderr and 'pip install ".[proofs]"' in res.stderr
