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
    cells[("step-in", "reflex")].intervention_cycles_by_reason = {"reflex:predicted_contact": 3}
    md, js, png = cert.write_report(checks, cells, tmp_path, 1.0)
    data = json.loads(js.read_text())
    assert data["passed"] is False
    assert [c["passed"] for c in data["checks"]] == [True, False]
    assert data["sweep"][0]["intervention_cycles_total"] == 3
    text = md.read_text()
    assert "FAILED" in text.splitlines()[0] and "**FAIL**" in text
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_sweep_on_step_in_guards_off_collide_and_the_reflex_does_not(monkeypatch):
    monkeypatch.setattr(cert, "GUARD_SETS", {"none": "none", "reflex": "reflex"})
    cells = cert.run_sweep(seeds=1, jobs=1, scenarios=("step-in",), latency_scenarios=("step-in",),
                           hazard_scenarios=())
    checks = {c.name: c for c in cert.sweep_checks(cells)}
    assert checks["step-in / guards off collide"].passed
    assert checks["step-in / reflex has no at-fault collision"].passed
    # planning at 2 Hz with plans 0.5 s late: the guards, on every LiDAR frame, still prevent it
    late = cert.latency_case("step-in")
    assert checks[f"{late} / guards off collide"].passed
    assert checks[f"{late} / reflex has no at-fault collision"].passed
    assert cells[("step-in", "reflex")].intervention_cycles_by_reason
    assert cells[("step-in", "reflex")].intervention_times_s


@pytest.mark.parametrize("bad", [0, -3])
def test_certify_refuses_a_bad_seed_count(bad, capsys):
    from g2nav_safe.cli import main

    assert main(["certify", "--seeds", str(bad)]) == 2
    assert "--seeds" in capsys.readouterr().err


# ------------------------------------------------------------------ preflight: what is missing, before the sweep


@pytest.fixture
def no_checkout(tmp_path, monkeypatch):
    """Working directory without tests/, package as if installed into site-packages (a non-editable install)."""
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    monkeypatch.setattr(cert, "_beside_package", lambda: tmp_path / "site-packages")
    return work


@pytest.fixture
def sweep_spy(monkeypatch):
    calls = []

    def fake_sweep(**kw):
        calls.append(kw)
        return {}
    monkeypatch.setattr(cert, "run_sweep", fake_sweep)
    return calls


def make_tests_tree(root):
    for f in cert.PROPERTY_TESTS:
        (root / f).parent.mkdir(parents=True, exist_ok=True)
        (root / f).write_text("")
    return root


def test_certify_without_tests_stops_at_once_with_one_line_saying_what_to_do(no_checkout, sweep_spy, capsys):
    from g2nav_safe.cli import main

    assert cert.find_tests_root() is None
    assert main(["certify", "--seeds", "1", "--out", str(no_checkout / "report")]) == 2
    assert sweep_spy == []  # the sweep never started
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "property tests" in err and 'pip install ".[test]"' in err and "--tests DIR" in err
    assert str(no_checkout) in err  # where it looked
    assert not (no_checkout / "report").exists()


def test_the_tests_are_found_in_the_working_directory_or_given_with_tests(no_checkout, tmp_path):
    assert cert.find_tests_root() is None
    make_tests_tree(no_checkout)
    assert cert.find_tests_root() == no_checkout.resolve()
    other = make_tests_tree(tmp_path / "checkout")
    # --tests DIR: the checkout or its tests/ folder; only that one is looked at
    assert cert.find_tests_root(other) == other.resolve()
    assert cert.find_tests_root(other / "tests") == other.resolve()
    assert cert.find_tests_root(tmp_path / "nowhere") is None
    with pytest.raises(cert.CertifyError, match="--tests"):
        cert.preflight(skip_proofs=True, tests=tmp_path / "nowhere")
    # a tests/ folder without the property-test files is not a match
    (tmp_path / "other" / "tests").mkdir(parents=True)
    assert cert.find_tests_root(cwd=tmp_path / "other") is None


def test_an_editable_install_finds_the_tests_beside_the_package_source():
    # this repository's checkout: tests/ beside g2nav_safe/
    assert cert.find_tests_root(cwd=cert._beside_package() / "g2nav_safe") == cert._beside_package()


def test_missing_z3_stops_certify_before_the_sweep(monkeypatch, sweep_spy, capsys, tmp_path):
    from g2nav_safe.cli import main

    monkeypatch.setitem(sys.modules, "z3", None)  # import z3 -> ImportError
    with pytest.raises(cert.CertifyError, match="'z3'") as exc:
        cert.preflight(skip_tests=True)
    assert 'pip install ".[test]"' in str(exc.value) and "--skip-proofs" in str(exc.value)
    assert main(["certify", "--skip-tests", "--out", str(tmp_path / "r")]) == 2
    assert sweep_spy == []
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "z3" in err and "pip install" in err
    # without the proofs, z3 is not needed
    assert cert.preflight(skip_tests=True, skip_proofs=True) is None


def test_missing_pytest_or_hypothesis_is_named(monkeypatch):
    monkeypatch.setitem(sys.modules, "hypothesis", None)
    with pytest.raises(cert.CertifyError, match="'hypothesis'"):
        cert.preflight(skip_proofs=True)
    assert cert.preflight(skip_tests=True, skip_proofs=True) is None


def test_everything_missing_is_named_in_one_error(no_checkout, monkeypatch):
    monkeypatch.setitem(sys.modules, "z3", None)
    with pytest.raises(cert.CertifyError) as exc:
        cert.preflight()
    msg = str(exc.value)
    assert "\n" not in msg and "property tests" in msg and "z3" in msg
    assert len(exc.value.missing) == 2


def fake_episode(job):
    scenario, guard_set, seed = job
    return {"scenario": scenario, "guard_set": guard_set, "seed": seed, "collisions": int(guard_set == "none"),
            "success": guard_set != "none", "min_clearance_m": 0.3, "intervention_cycles_by_reason": {}, "times": []}


def test_without_a_terminal_the_sweep_prints_plain_progress_lines(monkeypatch, capsys):
    monkeypatch.setattr(cert, "_episode", fake_episode)
    cert.run_sweep(seeds=5, jobs=1, progress=True, scenarios=("step-in", "crossing"),
                   latency_scenarios=(), hazard_scenarios=())  # capsys: not a TTY
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert lines[0] == "certify: sweep 0/40 episodes" and lines[-1] == "certify: sweep 40/40 episodes"
    assert "certify: sweep 4/40 episodes" in lines and len(lines) == 11
    assert "\r" not in err and "it/s" not in err and "episode/s" not in err  # no tqdm bar
    cert.run_sweep(seeds=1, jobs=1, progress=False, scenarios=("step-in",), latency_scenarios=(), hazard_scenarios=())
    assert capsys.readouterr().err == ""


def test_the_sweep_holds_the_low_obstacle_cases_with_guards_none_and_reflex(monkeypatch):
    monkeypatch.setattr(cert, "_episode", fake_episode)
    cells = cert.run_sweep(seeds=2, jobs=1, scenarios=(), latency_scenarios=())
    assert set(cells) == {(sc, g) for sc in ("low-box", "stump", "overhang", "kerb", "hole") for g in ("none", "reflex")}
    checks = {c.name: c for c in cert.sweep_checks(cells)}
    assert checks["hole / guards off collide"].passed and checks["low-box / reflex has no at-fault collision"].passed


def test_certify_reports_each_part_and_the_skipped_ones(monkeypatch, capsys, tmp_path):
    monkeypatch.setattr(cert, "_episode", fake_episode)
    ok, checks, (md, js, _) = cert.certify(tmp_path, seeds=2, jobs=1, progress=True, skip_tests=True,
                                           skip_proofs=True)
    assert ok and {c.part for c in checks} == {"efficacy"}
    err = capsys.readouterr().err
    # 4 x 4 x 2, 2 latency cases x 2 x 2, and 5 low-obstacle cases x 2 x 2
    assert "certify: sweep:" in err and "certify: sweep 60/60 episodes" in err
    assert json.loads(js.read_text())["skipped"] == ["property tests", "proofs"]
    assert "Skipped (not run, so not certified): property tests, proofs" in md.read_text()


def test_property_tests_run_from_a_read_only_copy_one_check_per_test(tmp_path, monkeypatch):
    root = tmp_path / "copy"
    (root / "tests").mkdir(parents=True)
    (root / "tests" / "test_props.py").write_text("def test_holds():\n    assert True\n\n\n"
                                                  "def test_breaks():\n    assert 1 == 2\n")
    monkeypatch.setattr(cert, "PROPERTY_TESTS", ("tests/test_props.py",))
    assert cert.find_tests_root(root) == root.resolve()
    (root / "tests").chmod(0o555)
    root.chmod(0o555)
    try:
        checks = cert.run_property_tests(root)
    finally:
        root.chmod(0o755)
        (root / "tests").chmod(0o755)
    assert sorted((c.name.split("::")[-1], c.passed) for c in checks) == [("test_breaks", False), ("test_holds", True)]
    assert sorted(p.name for p in root.iterdir()) == ["tests"]  # nothing written into the copy


# ------------------------------------------------------------------ certify --social: the sweep's episodes and the report


def test_the_closed_loop_names_default_to_the_ground_truth_and_no_social_stage():
    from g2nav_safe.config import StackSettings

    assert cert.closed_loop() == {"perception": "ground-truth", "detector": None, "social": "none"}
    # the detector is the settings' when the stack perception runs without --detector
    assert cert.closed_loop("stack", None, "embedded") == {
        "perception": "stack", "detector": StackSettings().perception.detector, "social": "embedded"}
    assert cert.closed_loop("stack", "lidar")["detector"] == "lidar"


def test_certify_social_runs_every_sweep_episode_with_it_and_names_it_in_the_report(monkeypatch, tmp_path, capsys):
    import functools

    from g2nav_safe.cli import main
    from g2nav_safe.sim import runner

    # one scenario, guards off and the reflex, one seed: the pass rule still has to hold with the social stage
    monkeypatch.setattr(cert, "GUARD_SETS", {"none": "none", "reflex": "reflex"})
    monkeypatch.setattr(cert, "run_sweep", functools.partial(cert.run_sweep, scenarios=("step-in",),
                                                             latency_scenarios=(), hazard_scenarios=()))
    ran = []
    run_episode = runner.run_episode

    def spy(scenario, settings, options=None, *args, **kwargs):
        res = run_episode(scenario, settings, options, *args, **kwargs)
        ran.append((options.social, res.metrics["social_replies"]))
        return res
    monkeypatch.setattr(runner, "run_episode", spy)
    out = tmp_path / "report"
    status = main(["certify", "--seeds", "1", "--jobs", "1", "--skip-tests", "--skip-proofs", "--social", "embedded",
                   "--out", str(out)])
    assert status == 0, capsys.readouterr()
    assert len(ran) == 2 and all(social == "embedded" and replies > 0 for social, replies in ran)
    data = json.loads((out / "certify.json").read_text())
    assert data["closed_loop"] == {"perception": "ground-truth", "detector": None, "social": "embedded"}
    assert {row["guard_set"] for row in data["sweep"]} == {"none", "reflex"}
    md = (out / "certify.md").read_text()
    assert "Closed loop: planner `straight`, perception `ground-truth`, social `embedded`." in md
    assert "## efficacy sweep (planner `straight`, perception `ground-truth`, social `embedded`)" in md


def test_certify_hands_its_social_backend_to_every_episode_and_none_by_default(monkeypatch, tmp_path):
    seen = []

    def fake(job, perception=None, detector=None, social=None):
        seen.append(social)
        return fake_episode(job)
    monkeypatch.setattr(cert, "_episode", fake)
    cert.certify(tmp_path, seeds=1, jobs=1, skip_tests=True, skip_proofs=True, social="ollama")
    assert set(seen) == {"ollama"}
    assert json.loads((tmp_path / "certify.json").read_text())["closed_loop"]["social"] == "ollama"
    seen.clear()
    cert.certify(tmp_path, seeds=1, jobs=1, skip_tests=True, skip_proofs=True)
    assert set(seen) == {None}  # the runner's default: RunOptions.social "none"
    assert json.loads((tmp_path / "certify.json").read_text())["closed_loop"]["social"] == "none"


def test_certify_refuses_an_unknown_social_backend_before_any_work(sweep_spy, capsys):
    from g2nav_safe.cli import main

    with pytest.raises(SystemExit) as info:
        main(["certify", "--skip-tests", "--skip-proofs", "--social", "no-such-backend"])
    assert info.value.code == 2 and "--social" in capsys.readouterr().err
    assert sweep_spy == []
