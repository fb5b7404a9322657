"""The g2nav-safe command: demo, audit, bench, config."""

from __future__ import annotations

import json

import pytest
import yaml

from g2nav_safe.cli import main


def test_demo_writes_a_verifiable_audit_log_and_picture(tmp_path, capsys):
    log, png, js = tmp_path / "a.jsonl", tmp_path / "d.png", tmp_path / "d.json"
    rc = main(["demo", "--scene", "agent-crossing", "--scene", "wall-ahead", "--render", str(png),
               "--audit", str(log), "--json", str(js)])
    assert rc == 0
    assert png.stat().st_size > 10_000
    rows = json.loads(js.read_text())
    assert [r["scene"] for r in rows] == ["agent-crossing", "wall-ahead"]
    assert main(["audit", "--verify", str(log)]) == 0
    out = capsys.readouterr().out
    assert "hash chain intact" in out
    # tamper with one line: verification must fail and name it
    lines = log.read_text().splitlines()
    assert len(lines) >= 2
    rec = json.loads(lines[1])
    rec["action"] = "PASS" if rec["action"] != "PASS" else "STOP"
    lines[1] = json.dumps(rec)
    log.write_text("\n".join(lines) + "\n")
    assert main(["audit", "--verify", str(log)]) == 1
    assert "line 2" in capsys.readouterr().out


def test_audit_summary_lists_guards(tmp_path, capsys):
    log = tmp_path / "a.jsonl"
    assert main(["demo", "--scene", "agent-crossing", "--render", "", "--audit", str(log)]) == 0
    capsys.readouterr()
    assert main(["audit", str(log)]) == 0
    out = capsys.readouterr().out
    assert "reflex" in out or "planner" in out


def test_bench_quick_writes_every_figure(tmp_path, capsys):
    js = tmp_path / "b.json"
    assert main(["bench", "--quick", "--json", str(js)]) == 0
    data = json.loads(js.read_text())
    names = [f["name"] for f in data["figures"]]
    assert any("reflex zone mask" in n for n in names)
    assert any("full cycle" in n for n in names)
    assert all(f["median_s"] > 0 for f in data["figures"])
    assert not any("NO PLAN" in n for n in names), "planner benchmarks must time successful plans"


def test_config_prints_defaults_and_rejects_bad_files(tmp_path, capsys):
    assert main(["config"]) == 0
    data = yaml.safe_load(capsys.readouterr().out)
    assert data["reflex_zone"]["horizon_s"] == 1.5
    bad = tmp_path / "bad.yaml"
    bad.write_text("robot:\n  max_speed_mps: 9\n")
    assert main(["config", "--config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "robot.max_speed_mps" in err and "(0.0, 5.0]" in err


# ------------------------------------------------------------------ run / scenarios (the simulator)

RUN_METRIC_KEYS = ("success", "collisions", "svt_s", "time_s", "distance_m", "min_clearance_m", "intimate_s",
                   "personal_s", "path_irregularity", "mean_abs_jerk", "off_traversable_s", "interventions")
SCENARIO_NAMES = ("corridor", "crossing", "overtaking", "head-on-group", "doorway", "step-in", "swinging-bag",
                  "protruding-pipe", "car-park", "narrow-path")


@pytest.fixture
def no_simulation(monkeypatch):
    """Fail the test if an episode is simulated."""
    from g2nav_safe.sim import runner

    def refuse(*args, **kwargs):
        raise AssertionError("an episode was simulated")

    monkeypatch.setattr(runner, "run_episode", refuse)


def test_run_step_in_without_guards_writes_the_metrics_and_collides(tmp_path, capsys):
    js = tmp_path / "m.json"
    rc = main(["run", "--scenario", "step-in", "--planner", "straight", "--guards", "none", "--json", str(js),
               "--quiet"])
    assert rc == 0
    data = json.loads(js.read_text())
    for key in RUN_METRIC_KEYS:
        assert key in data, key
    assert data["scenario"] == "step-in" and data["planner"] == "straight" and data["guards"] == ["input"]
    assert data["collisions"] >= 1 and data["collisions_by_kind"]["person"] >= 1
    assert data["success"] is False
    out = capsys.readouterr().out
    assert "collisions" in out and "planner straight" in out


@pytest.mark.parametrize("spec, stages", [("cbf", ["input", "cbf"]), ("reflex,cbf", ["input", "reflex", "cbf"])])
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


def test_scenarios_lists_all_ten(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    listed = [line.split()[0] for line in out.splitlines()[:10]]
    assert listed == list(SCENARIO_NAMES)
    for line in out.splitlines()[:10]:
        assert len(line.split()) > 2  # a name and a description


def test_run_writes_an_audit_log_that_verifies(tmp_path, capsys):
    from guards.audit import verify_log

    log = tmp_path / "run.jsonl"
    rc = main(["run", "--scenario", "step-in", "--planner", "straight", "--audit", str(log), "--quiet"])
    assert rc == 0
    rep = verify_log(log)
    assert rep.ok, rep.why
    assert rep.lines >= 2
    records = [json.loads(line) for line in log.read_text().splitlines()]
    assert any(r.get("guard") == "reflex" for r in records)
    assert main(["audit", "--verify", str(log)]) == 0
    assert "hash chain intact" in capsys.readouterr().out
