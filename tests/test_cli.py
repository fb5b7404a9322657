"""The g2nav-safe command: demo, audit, bench, config."""

from __future__ import annotations

import json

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
