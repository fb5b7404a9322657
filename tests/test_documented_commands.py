"""Every command the README documents exists, and each one runs once as a user would run it.

The README's command table is the contract: each of its rows that starts with
``| `g2nav-safe NAME`` or ``| `python -m proofs`` names a command. Every sub-command
the parser has must have a row, every row must name a sub-command the parser has, and
every sub-command is run here once, as a subprocess from an empty directory, with
cheap arguments (the step-in episode, a quick bench, a one-seed certify sweep).
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from g2nav_safe.cli import build_parser

README = Path(__file__).resolve().parents[1] / "README.md"
#: a command-table row: its first cell is the command in backticks
ROW = re.compile(r"^\|\s*`((?:g2nav-safe|python -m proofs)\b[^`]*)`\s*\|")


def readme_commands() -> list[str]:
    """The commands in the first cells of the README's table rows (``g2nav-safe ...``, ``python -m proofs``)."""
    if not README.is_file():
        pytest.skip("no README.md beside tests/ (an installed copy of the tests)")
    return [m.group(1).replace("\\|", "|") for line in README.read_text().splitlines() if (m := ROW.match(line))]


def documented_subcommands() -> set[str]:
    """The sub-command named by each ``g2nav-safe`` row (its first word that is not an option)."""
    names = set()
    for cmd in readme_commands():
        words = cmd.split()
        if words[0] != "g2nav-safe":
            continue
        name = next((w for w in words[1:] if not w.startswith("-")), None)
        if name is not None:
            names.add(name)
    return names


def parser_subcommands() -> set[str]:
    for action in build_parser()._actions:
        if isinstance(action, argparse._SubParsersAction):
            return set(action.choices)
    raise AssertionError("the parser has no sub-commands")


def g2nav(*args: str, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    """``g2nav-safe ARGS`` as the installed command would run it (``python -m g2nav_safe``)."""
    return python("-m", "g2nav_safe", *args, cwd=cwd, timeout=timeout)


def python(*args: str, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    res = subprocess.run([sys.executable, *args], check=False, cwd=cwd, capture_output=True, text=True,
                         timeout=timeout)
    assert res.returncode == 0, f"{' '.join(args)} exited {res.returncode}:\n{res.stdout[-2000:]}\n{res.stderr[-2000:]}"
    assert "Traceback" not in res.stderr, res.stderr
    return res


# ------------------------------------------------------------------ the README's table against the parser

def test_every_subcommand_has_a_row_in_the_readme_command_table():
    missing = parser_subcommands() - documented_subcommands()
    assert not missing, f"sub-commands without a row in README.md's command table: {sorted(missing)}"


def test_every_readme_row_names_a_command_that_exists():
    stale = documented_subcommands() - parser_subcommands()
    assert not stale, f"README.md documents commands the parser does not have: {sorted(stale)}"


def test_the_readme_documents_the_proofs_and_the_version():
    assert any(cmd.startswith("python -m proofs") for cmd in readme_commands()), "no `python -m proofs` row"
    assert "g2nav-safe --version" in README.read_text(), "README.md does not mention g2nav-safe --version"


def test_every_subcommand_is_run_below():
    assert parser_subcommands() <= set(RUN_BELOW), f"not run here: {sorted(parser_subcommands() - set(RUN_BELOW))}"


# ------------------------------------------------------------------ each command once

#: the sub-commands the tests below run
RUN_BELOW = ("run", "scenarios", "certify", "bench", "audit", "config", "table", "perception-check", "vlm-check")


@pytest.fixture(scope="module")
def episode(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    """One documented ``run`` with every output: metrics JSON, audit log, picture."""
    d = tmp_path_factory.mktemp("run")
    res = g2nav("run", "--scenario", "step-in", "--seed", "0", "--json", "m.json", "--audit", "a.jsonl",
                "--render", "r.png", "--quiet", cwd=d)
    return d, res


def test_help_and_version(tmp_path):
    assert "safety-verified social navigation stack" in " ".join(g2nav("--help", cwd=tmp_path).stdout.split())
    out = g2nav("--version", cwd=tmp_path).stdout
    assert re.fullmatch(r"g2nav-safe \d+\.\d+\S*\n", out), out


def test_run(episode):
    d, res = episode
    assert "step-in (seed 0" in res.stdout and "success" in res.stdout
    metrics = json.loads((d / "m.json").read_text())
    assert metrics["scenario"] == "step-in" and metrics["seed"] == 0 and "collisions" in metrics
    assert (d / "r.png").stat().st_size > 10_000
    assert (d / "a.jsonl").stat().st_size > 0


def test_scenarios(tmp_path):
    out = g2nav("scenarios", cwd=tmp_path).stdout
    assert "step-in" in out and "corridor" in out


def test_config_and_a_file_of_its_output(tmp_path):
    out = g2nav("config", cwd=tmp_path).stdout
    assert "horizon_s" in yaml.safe_load(out)["reflex_zone"]
    (tmp_path / "settings.yaml").write_text(out)
    assert g2nav("config", "--config", "settings.yaml", cwd=tmp_path).stdout == out


def test_audit_summary_and_verify(episode):
    d, _ = episode
    assert "records" in g2nav("audit", "a.jsonl", cwd=d).stdout
    assert "hash chain intact" in g2nav("audit", "--verify", "a.jsonl", cwd=d).stdout


def test_bench(tmp_path):
    res = g2nav("bench", "--quick", "--no-episode", "--runs", "2", "--json", "b.json", cwd=tmp_path)
    assert "full synchronous cycle" in res.stdout and "follow stage" in res.stdout
    assert json.loads((tmp_path / "b.json").read_text())["figures"]


def test_proofs(tmp_path):
    pytest.importorskip("z3", reason="python -m proofs needs the proofs extra (z3-solver)")
    out = python("-m", "proofs", cwd=tmp_path).stdout
    assert re.search(r"^(\d+) proved, 0 failed$", out, re.MULTILINE), out


def test_certify_with_the_smallest_settings(tmp_path):
    # one seed per scenario and guard set (16 episodes, ~1 min on 2 cores); the property
    # tests are skipped here because they are the test suite itself, run by pytest anyway
    res = g2nav("certify", "--seeds", "1", "--skip-tests", "--out", "report", cwd=tmp_path, timeout=600)
    assert "certification PASSED" in res.stdout
    assert (tmp_path / "report" / "certify.md").is_file() and (tmp_path / "report" / "certify.json").is_file()


def test_table_for_one_scenario(tmp_path):
    # the step-in rows (default stack and the straight planner with guards none / the default's), two seeds
    res = g2nav("table", "--seeds", "2", "--scenario", "step-in", "--out", "t.md", "--json", "t.json",
                "--quiet", cwd=tmp_path)
    table = (tmp_path / "t.md").read_text()
    assert "| `step-in` | `straight` | none | 0/2 | 2/2 |" in table, table
    assert "| `step-in` | `straight` | reflex,blind_zone | 2/2 | 0/2 |" in table, table
    assert "g2nav-safe table --seeds 2" in res.stdout
    assert len(json.loads((tmp_path / "t.json").read_text())["rows"]) == 3


def test_vlm_check_against_a_loopback_model_server(tmp_path):
    """The documented ``vlm-check`` sends one scene to a server (the loopback fake) and reports the parsed
    reply: the object the fake scores is in the JSON with its (clamped) score."""
    from tests.social.fake_server import FakeModelServer, Scripted

    with FakeModelServer(default=Scripted(text='{"objects": [{"id": 0, "score": 9}]}')) as srv:
        res = g2nav("vlm-check", "--vlm-url", srv.openai_url, "--vlm-model", "m", "--at-s", "0", "--json", "v.json",
                    cwd=tmp_path)
    report = json.loads((tmp_path / "v.json").read_text())
    assert res.returncode == 0 and report["ok"], res.stdout + res.stderr
    assert "reply parsed in" in res.stdout and "clamped to 5" in res.stdout  # the latency and the rejection


def test_perception_check_on_the_shipped_kitti_frames(tmp_path):
    from g2nav_safe.errors import G2NavError
    from g2nav_safe.sim.replay import default_data_dir

    try:
        kitti = default_data_dir() / "kitti_sample"
    except G2NavError as exc:
        pytest.skip(f"shared data not found: {exc}")
    if not (kitti / "training" / "calib").is_dir():
        pytest.skip(f"no KITTI frames at {kitti}")
    res = g2nav("perception-check", "--kitti", str(kitti), "--json", "k.json", "--no-detectors", cwd=tmp_path)
    stats = json.loads((tmp_path / "k.json").read_text())
    text = json.dumps(stats)
    assert "median_error_m" in text and "p90_error_m" in text
    assert "Pedestrian" in res.stdout and "Car" in res.stdout
