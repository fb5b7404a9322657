"""Many-seed sweeps: rates, the table and the README markers (episodes faked, except one real row)."""

from __future__ import annotations

import json
import re

import pytest

from g2nav_safe.errors import ConfigError
from g2nav_safe.sim import sweep
from g2nav_safe.sim.sweep import README_BEGIN, README_END, Row


def _metrics(seed: int, success: bool = True, collisions: int = 0, termination: str = "goal_reached") -> dict:
    return {"seed": seed, "success": success, "collisions": collisions, "termination": termination,
            "time_s": 10.0 + seed, "distance_m": 5.0, "svt_s": 0.0, "intimate_s": 0.0, "personal_s": 1.0,
            "off_traversable_s": 0.0, "min_clearance_m": 0.5 - 0.1 * seed}


def _fake(job):
    row, seed = job
    if row.scenario == "boom" and seed == 1:
        return row, {"seed": seed, "error": "RuntimeError: boom"}
    ok = not (row.scenario == "corridor" and seed == 2)
    return row, _metrics(seed, success=ok, termination="goal_reached" if ok else "time_limit")


def test_one_unlucky_seed_shows_as_a_rate_with_its_seed_and_reason():
    res = sweep.run_sweep([Row("corridor")], range(5), jobs=1, runner=_fake)
    s = sweep.summarise(res[Row("corridor")])
    assert (s["successes"], s["episodes"]) == (4, 5)
    assert s["failed_seeds"] == [2] and s["terminations"] == {"goal_reached": 4, "time_limit": 1}
    assert s["time_s"] == pytest.approx(12.0) and s["min_clearance_m"] == pytest.approx(0.1)
    line = sweep.markdown_table(res).splitlines()[2]
    assert "| 4/5 |" in line and "| 0/5 |" in line and "time_limit 1" in line


def test_a_crashed_episode_is_an_error_never_a_success():
    res = sweep.run_sweep([Row("boom")], range(3), jobs=1, runner=_fake)
    s = sweep.summarise(res[Row("boom")])
    assert s["successes"] == 2 and s["episodes"] == 3 and s["errors"] == {1: "RuntimeError: boom"}
    assert 1 in s["failed_seeds"] and "error 1" in sweep.markdown_table(res)


def test_the_table_has_a_header_a_rule_and_one_line_per_row_in_order():
    rows = sweep.default_rows()
    assert rows[0] == Row("corridor") and Row("step-in", "straight", ("input",)) in rows
    res = sweep.run_sweep(rows, range(2), jobs=1, runner=_fake)
    lines = sweep.markdown_table(res).splitlines()
    assert len(lines) == 2 + len(rows)
    assert set(lines[1]) <= set("|-") and lines[0].count("|") == lines[1].count("|") == lines[2].count("|")
    assert "| `step-in` | `straight` | none |" in lines[2 + rows.index(Row("step-in", "straight", ("input",)))]


def test_update_readme_replaces_only_between_the_markers(tmp_path):
    p = tmp_path / "README.md"
    p.write_text(f"# t\n\nbefore\n{README_BEGIN}\nold table\n{README_END}\nafter\n")
    sweep.update_readme(p, "| new |", "caption")
    text = p.read_text()
    assert "old table" not in text and "| new |" in text and "caption" in text
    assert text.startswith("# t\n\nbefore\n") and text.endswith(f"{README_END}\nafter\n")
    sweep.update_readme(p, "| newer |", "caption")  # idempotent markers
    assert p.read_text().count(README_BEGIN) == 1 and "| new |" not in p.read_text()
    q = tmp_path / "other.md"
    q.write_text("no markers\n")
    with pytest.raises(ConfigError, match="--readme"):
        sweep.update_readme(q, "x", "y")


def test_no_seeds_is_refused():
    with pytest.raises(ConfigError, match="seeds"):
        sweep.run_sweep([Row("corridor")], [], runner=_fake)


def test_a_real_row_runs_in_worker_processes_and_writes_json(tmp_path):
    row = Row("step-in", "straight", ("input", "reflex"))
    res = sweep.run_sweep([row], [0, 1], jobs=2)
    eps = res[row]
    assert [m["seed"] for m in eps] == [0, 1]
    assert all(m["collisions"] == 0 and m["termination"] for m in eps)
    from g2nav_safe.cli import write_json_file

    write_json_file(tmp_path / "t.json", sweep.to_json(res, [0, 1]))
    doc = json.loads((tmp_path / "t.json").read_text())
    assert doc["rows"][0]["summary"]["episodes"] == 2 and doc["seeds"] == [0, 1]


def test_the_readme_holds_the_generated_table():
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    assert text.count(README_BEGIN) == 1 and text.count(README_END) == 1
    body = text[text.index(README_BEGIN):text.index(README_END)]
    # the table is the command's output (its caption names the seeds it was run with)
    assert re.search(r"`g2nav-safe table --seeds \d+` \(seeds 0-\d+; default stack", body), body[:300]
    assert body.count("\n| `") == len(sweep.default_rows())
