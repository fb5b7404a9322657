"""g2nav-safe certify: each part's verdict, the sweep's pass rule, and the report."""

from __future__ import annotations

import json
import sys
import types

import pytest

from g2nav_safe import certify as cert


def cell(scenario: str, guard_set: str, seeds: int = 3, colliding: int = 0, error: str = "") -> cert.SweepCell:
    return cert.SweepCell(scenario, guard_set, seeds, collisions=colliding, colliding_episodes=colliding,
                          min_clearance_m=-0.1 if colliding else 0.4, error=error)


def test_guards_off_must_collide_in_every_episode_and_guards_on_in_none():
    cells = {("step-in", "none"): cell("step-in", "none", colliding=3),
             ("step-in", "reflex"): cell("step-in", "reflex", colliding=0)}
    assert all(c.passed for c in cert.sweep_checks(cells))
    # a scenario where guards off do not always collide proves nothing about the guards
    cells[("step-in", "none")] = cell("step-in", "none", colliding=2)
    assert [c.passed for c in cert.sweep_checks(cells)] == [False, True]
    cells[("step-in", "none")] = cell("step-in", "none", colliding=3)
    cells[("step-in", "reflex")] = cell("step-in", "reflex", colliding=1)
    assert [c.passed for c in cert.sweep_checks(cells)] == [True, False]


def test_a_guard_set_that_cannot_run_fails_its_check():
    cells = {("crossing", "cbf"): cell("crossing", "cbf", error="guard 'cbf' is not available")}
    (check,) = cert.sweep_checks(cells)
    assert not check.passed and "not available" in check.detail


def test_proofs_that_cannot_be_imported_fail_the_part(monkeypatch):
    monkeypatch.setitem(sys.modules, "proofs", types.ModuleType("proofs"))  # no run_all
    (check,) = cert.run_proofs()
    assert check.part == "proofs" and not check.passed and "run_all" in check.detail


def test_a_crashing_prover_fails_the_part_with_the_reason(monkeypatch):
    mod = types.ModuleType("proofs")

    def run_all():
        raise RuntimeError("z3 went away")
    mod.run_all = run_all  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "proofs", mod)
    (check,) = cert.run_proofs()
    assert not check.passed and "z3 went away" in check.detail


def test_report_says_failed_when_any_check_fails(tmp_path):
    checks = [cert.Check("proofs", "p1", True), cert.Check("efficacy", "step-in / reflex", False, "1 collision")]
    cells = {("step-in", "reflex"): cell("step-in", "reflex", colliding=1)}
    cells[("step-in", "reflex")].intervention_times_s = [1.0, 1.1, 4.0]
    cells[("step-in", "reflex")].interventions_by_reason = {"reflex:predicted_contact": 3}
    md, js, png = cert.write_report(checks, cells, tmp_path, 1.0)
    data = json.loads(js.read_text())
    assert data["passed"] is False
    assert [c["passed"] for c in data["checks"]] == [True, False]
    assert data["sweep"][0]["interventions_total"] == 3
    text = md.read_text()
    assert "FAILED" in text.splitlines()[0] and "**FAIL**" in text
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_sweep_on_step_in_guards_off_collide_and_the_reflex_does_not(monkeypatch):
    monkeypatch.setattr(cert, "GUARD_SETS", {"none": "none", "reflex": "reflex"})
    cells = cert.run_sweep(seeds=1, jobs=1, scenarios=("step-in",))
    checks = {c.name: c for c in cert.sweep_checks(cells)}
    assert checks["step-in / guards off collide"].passed
    assert checks["step-in / reflex has no at-fault collision"].passed
    assert cells[("step-in", "reflex")].interventions_by_reason
    assert cells[("step-in", "reflex")].intervention_times_s


@pytest.mark.parametrize("bad", [0, -3])
def test_certify_refuses_a_bad_seed_count(bad, capsys):
    from g2nav_safe.cli import main

    assert main(["certify", "--seeds", str(bad)]) == 2
    assert "--seeds" in capsys.readouterr().err
