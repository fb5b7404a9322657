"""``g2nav-safe certify``: the evidence that the guards do what they promise, in one report.

Three parts, each pass/fail:

1. property tests: the hypothesis suites of the guards and the costmap bounds
   (pytest on a checkout's ``tests/``: the working directory's, ``--tests DIR``, or
   the one beside the package source of an editable install), one line per test;
2. proofs: :func:`proofs.run_all` (z3), one line per property;
3. guard efficacy: ``step-in``, ``swinging-bag``, ``protruding-pipe`` and
   ``crossing`` with the ``straight`` planner (it ignores the costmap, so only the
   guards stand between the robot and a collision), guard sets none / reflex /
   cbf / reflex+cbf, ``seeds`` seeds each; and the latency cases: ``step-in``
   and ``crossing`` with the planning stage at 2 Hz and its plans 0.5 s late
   (the guards still run on every LiDAR frame), guard sets none / reflex; and the
   low-obstacle cases (:mod:`g2nav_safe.sim.stress.hazards`): ``low-box``, ``stump``,
   ``overhang``, ``kerb`` and ``hole``, guard sets none / reflex.
   Guards off must collide in every scenario (else the scenario proves
   nothing); every guard set with a guard on must have no at-fault collision.
   Every episode runs on the perception, detector and social-context backend
   given (``certify --perception/--detector/--social``; default the ground truth
   and no social stage), and the report names them: a social backend must not
   weaken a guard, so certifying with one is the closed-loop half of issue 12's
   safety property.

The report is written as Markdown and JSON next to a plot of the interventions
over time. Certification passes only if every part passes; a guard that is not
available fails its part. What a part needs (pytest, hypothesis and the tests;
z3) is checked before anything runs (:func:`preflight`), so a missing piece stops
certify at once with one line saying what to install, not after the sweep. A part
left out (``--skip-tests``, ``--skip-proofs``) is named in the report as skipped.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from g2nav_safe.errors import ConfigError, G2NavError, importable
from g2nav_safe.sim.sweep import Progress, map_episodes

#: the efficacy sweep's scenarios and guard sets (name -> guard spec, :func:`guards.registry.guard_stages`)
SCENARIOS = ("step-in", "swinging-bag", "protruding-pipe", "crossing")
GUARD_SETS = {"none": "none", "reflex": "reflex", "cbf": "cbf", "reflex+cbf": "reflex+cbf"}
#: the latency cases: planning at LATENCY_RATE_HZ with plans LATENCY_S late (a model-scale delay) while the
#: guards run on every LiDAR frame; plans up to LATENCY_MAX_AGE_S old are followed
LATENCY_SCENARIOS = ("step-in", "crossing")
LATENCY_GUARD_SETS = ("none", "reflex")
LATENCY_RATE_HZ, LATENCY_S, LATENCY_MAX_AGE_S = 2.0, 0.5, 1.2
LATENCY_LABEL = f"plan {LATENCY_RATE_HZ:g} Hz, {LATENCY_S:g} s late"
#: the low-obstacle cases (g2nav_safe.sim.stress.hazards: below the LiDAR's view when near, an overhang,
#: a kerb, a hole), with these guard sets
HAZARD_SCENARIOS = ("low-box", "stump", "overhang", "kerb", "hole")
HAZARD_GUARD_SETS = ("none", "reflex")


def latency_case(scenario: str) -> str:
    """The sweep's name of ``scenario``'s latency case, e.g. ``"step-in (plan 2 Hz, 0.5 s late)"``."""
    return f"{scenario} ({LATENCY_LABEL})"


def _split_case(case: str) -> tuple[str, bool]:
    """``(scenario, is_latency_case)`` of a sweep case name."""
    suffix = f" ({LATENCY_LABEL})"
    return (case[:-len(suffix)], True) if case.endswith(suffix) else (case, False)
#: the property-test files, relative to the checkout's root
PROPERTY_TESTS = ("tests/guards/test_reflex_zone_properties.py", "tests/guards/test_guard_contract.py",
                  "tests/costmap/test_bounds.py", "tests/guards/test_cbf_qp.py")


@dataclass
class Check:
    """One pass/fail line of the report."""

    part: str
    name: str
    passed: bool
    detail: str = ""


@dataclass
class SweepCell:
    """One scenario under one guard set, over the seeds."""

    scenario: str
    guard_set: str
    seeds: int
    collisions: int = 0
    colliding_episodes: int = 0
    successes: int = 0
    min_clearance_m: float = math.inf
    #: intervention cycles (the run metrics' ``intervention_cycles_by_reason``), summed over the seeds
    intervention_cycles_by_reason: dict[str, int] = field(default_factory=dict)
    intervention_times_s: list[float] = field(default_factory=list)
    error: str = ""


class CertifyError(G2NavError):
    """``certify`` cannot run a part it was asked to run (found before anything runs).

    Attributes:
        missing: one entry per missing piece, e.g. ``"the Python module 'z3' (the proofs)"``.
    """

    def __init__(self, missing: list[str], how: str) -> None:
        self.missing = missing
        self.how = how
        super().__init__(f"certify cannot start: missing {'; '.join(missing)}. {how}")


def _has_property_tests(root: Path) -> bool:
    return all((root / f).is_file() for f in PROPERTY_TESTS)


def _as_root(path: Path) -> Path:
    """A checkout root (holding ``tests/``) from either the root or its ``tests/`` folder."""
    path = Path(path).expanduser()
    if path.name == "tests" and not (path / "tests").is_dir():
        return path.parent
    return path


def _beside_package() -> Path:
    """The folder holding the ``g2nav_safe`` package (the checkout, for an editable install)."""
    return Path(__file__).resolve().parent.parent


def find_tests_root(explicit: Path | str | None = None, cwd: Path | None = None) -> Path | None:
    """The folder whose ``tests/`` holds :data:`PROPERTY_TESTS`, or ``None``.

    ``explicit`` (``certify --tests DIR``: the checkout or its ``tests/`` folder) is the
    only candidate when given; otherwise the working directory, then the folder beside
    the package source (an editable install, or running from the checkout).
    """
    if explicit is not None:
        root = _as_root(Path(explicit))
        return root.resolve() if _has_property_tests(root) else None
    for root in (Path.cwd() if cwd is None else Path(cwd), _beside_package()):
        if _has_property_tests(root):
            return root.resolve()
    return None


def preflight(skip_tests: bool = False, skip_proofs: bool = False, tests: Path | str | None = None) -> Path | None:
    """Check that every part asked for can run, before anything runs.

    The property tests need pytest and hypothesis and a ``tests/`` folder with
    :data:`PROPERTY_TESTS` (see :func:`find_tests_root`); the proofs need z3 and the
    ``proofs`` package.

    Returns:
        The tests root (``None`` with ``skip_tests``).

    Raises:
        CertifyError: naming everything that is missing and how to get it.
    """
    missing: list[str] = []
    hints: list[str] = []
    root = None
    if not skip_tests:
        mods = [m for m in ("pytest", "hypothesis") if not importable(m)]
        if mods:
            missing.append(" and ".join(f"the Python module {m!r}" for m in mods) + " (the property tests)")
        root = find_tests_root(tests)
        if root is None:
            files = ", ".join(PROPERTY_TESTS)
            if tests is not None:
                missing.append(f"the property tests in --tests {tests} (expected {files} under it)")
            else:
                missing.append(f"the property tests: no tests/ folder with {files} in the working directory "
                               f"({Path.cwd()}) or beside the package ({_beside_package()})")
            hints.append("run certify from the source checkout or pass --tests DIR")
    if not skip_proofs:
        if not importable("proofs"):  # it imports without z3 (the properties load z3 on first use)
            missing.append("the 'proofs' package (for the proofs)")
        else:
            from proofs import z3_available

            if not z3_available():
                missing.append("the Python module 'z3' (z3-solver, for the proofs)")
    if missing:
        how = 'Install the test extra: pip install ".[test]"'
        if hints:
            how += "; " + "; ".join(hints)
        skips = [f for f, on in (("--skip-tests", not skip_tests), ("--skip-proofs", not skip_proofs)) if on]
        raise CertifyError(missing, how + (f" (or leave the part out: {' / '.join(skips)})." if skips else "."))
    return root


def run_property_tests(root: Path | None = None) -> list[Check]:
    """Run the property-test files with pytest; one check per test (and per missing file)."""
    root = root or find_tests_root()
    if root is None:
        return [Check("properties", "property tests", False,
                      "no tests/ folder with the property tests: run certify from the source checkout "
                      "or pass --tests DIR")]
    files = [f for f in PROPERTY_TESTS if (root / f).is_file()]
    checks = [Check("properties", f, False, "file missing") for f in PROPERTY_TESTS if f not in files]
    if not files:
        return checks
    # pytest runs in a scratch directory: the tests' folder may be read-only (an installed copy),
    # and the report and whatever plugins write beside it (.hypothesis, .benchmarks) land there
    with tempfile.TemporaryDirectory(prefix="certify-run-") as scratch:
        xml = Path(scratch) / "junit.xml"
        cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", f"--rootdir={root}",
               f"--junitxml={xml}", *(str(root / f) for f in files)]
        proc = subprocess.run(cmd, cwd=scratch, capture_output=True, text=True, check=False)
        try:
            tree = ET.parse(xml)
        except (OSError, ET.ParseError):
            return checks + [Check("properties", "pytest", False, f"no report (exit {proc.returncode}): "
                                                                  f"{proc.stdout[-300:]}{proc.stderr[-300:]}")]
    for case in tree.iter("testcase"):
        name = f"{case.get('classname', '')}::{case.get('name', '')}"
        bad = next((c for c in case if c.tag in ("failure", "error")), None)
        skipped = next((c for c in case if c.tag == "skipped"), None)
        if skipped is not None:
            continue
        checks.append(Check("properties", name, bad is None, (bad.get("message", "") if bad is not None else "")[:200]))
    return checks


def run_proofs() -> list[Check]:
    """The z3 proofs; a proofs package that cannot run fails the part."""
    try:
        from proofs import run_all
    except ImportError as exc:
        return [Check("proofs", "proofs", False, f"cannot import proofs.run_all ({exc})")]
    out = []
    try:
        results = run_all()
    except Exception as exc:  # noqa: BLE001 - a crashing prover is a failed part, with the reason
        return [Check("proofs", "proofs", False, f"{type(exc).__name__}: {exc}")]
    for r in results:
        detail = "" if r.proved else str(getattr(r, "counterexample", None) or getattr(r, "detail", ""))
        out.append(Check("proofs", r.name, bool(r.proved), detail[:300]))
    return out


def _episode(job: tuple[str, str, int], perception: str | None = None, detector: str | None = None,
             social: str | None = None) -> dict[str, Any]:
    scenario, guard_set, seed = job
    from g2nav_safe.config import StackSettings
    from g2nav_safe.sim.runner import RunOptions, run_episode
    from g2nav_safe.sim.scenarios import build_scenario
    from guards.registry import guard_stages

    name, late = _split_case(scenario)
    s = StackSettings()
    planner = dataclasses.replace(s.planner, name="straight", max_plan_age_s=LATENCY_MAX_AGE_S if late
                                  else s.planner.max_plan_age_s)
    s = dataclasses.replace(s, planner=planner,
                            guards=dataclasses.replace(s.guards, stages=guard_stages(GUARD_SETS[guard_set])))
    timing = {"plan_rate_hz": LATENCY_RATE_HZ, "plan_latency_s": LATENCY_S} if late else {}
    try:
        chosen = {k: v for k, v in (("perception", perception), ("social", social)) if v is not None}
        res = run_episode(build_scenario(name, seed), s, RunOptions(seed=seed, detector=detector, **chosen, **timing))
    except Exception as exc:  # noqa: BLE001 - a crashed episode is an error cell, never a pass
        return {"scenario": scenario, "guard_set": guard_set, "seed": seed, "error": f"{type(exc).__name__}: {exc}"}
    m = res.metrics
    return {"scenario": scenario, "guard_set": guard_set, "seed": seed, "collisions": m["collisions"],
            "success": m["success"], "min_clearance_m": m["min_clearance_m"],
            "intervention_cycles_by_reason": m["intervention_cycles_by_reason"],
            "times": [t for t, _, _, _ in res.log.interventions]}


def run_sweep(seeds: int = 20, jobs: int | None = None, progress: bool = False,
              scenarios: tuple[str, ...] = SCENARIOS, bar: bool | None = None,
              latency_scenarios: tuple[str, ...] = LATENCY_SCENARIOS,
              hazard_scenarios: tuple[str, ...] = HAZARD_SCENARIOS, perception: str | None = None,
              detector: str | None = None, social: str | None = None) -> dict[tuple[str, str], SweepCell]:
    """The guard-efficacy sweep; a guard set that cannot be built is an error cell (fails the part).

    Every episode runs on ``perception`` with ``detector`` and the social-context backend
    ``social`` (``None``: the runner's default perception, the settings' detector, the
    runner's default social stage, none).

    ``scenarios`` run with every guard set, planning every cycle; ``latency_scenarios`` run
    again as latency cases (:func:`latency_case`) with the guard sets ``LATENCY_GUARD_SETS``;
    ``hazard_scenarios`` run with the guard sets ``HAZARD_GUARD_SETS``.

    ``progress`` reports on stderr: a tqdm bar if ``bar`` (default: stderr is a terminal),
    else a plain ``certify: sweep N/M episodes`` line every tenth of the episodes.
    """
    from g2nav_safe.config import StackSettings
    from guards.registry import guard_stages, make_chain

    cases = [(sc, g) for sc in scenarios for g in GUARD_SETS]
    cases += [(latency_case(sc), g) for sc in latency_scenarios for g in LATENCY_GUARD_SETS if g in GUARD_SETS]
    cases += [(sc, g) for sc in hazard_scenarios for g in HAZARD_GUARD_SETS if g in GUARD_SETS]
    cells = {(sc, g): SweepCell(sc, g, seeds) for sc, g in cases}
    runnable = []
    for g, spec in GUARD_SETS.items():
        s = StackSettings()
        try:
            make_chain(dataclasses.replace(s, guards=dataclasses.replace(s.guards, stages=guard_stages(spec))))
            runnable.append(g)
        except ConfigError as exc:  # an unknown or unavailable guard, or a bad stage order
            for sc, g2 in cases:
                if g2 == g:
                    cells[(sc, g)].error = str(exc)
    work = [(sc, g, seed) for sc, g in cases if g in runnable for seed in range(seeds)]
    episode = _episode if perception is None and detector is None and social is None else \
        functools.partial(_episode, perception=perception, detector=detector, social=social)
    results = map_episodes(episode, work, jobs, Progress(len(work), progress, "certify: sweep", bar))
    for r in results:
        cell = cells[(r["scenario"], r["guard_set"])]
        if "error" in r:
            cell.error = cell.error or f"seed {r['seed']}: {r['error']}"
            continue
        cell.collisions += int(r["collisions"])
        cell.colliding_episodes += int(r["collisions"] > 0)
        cell.successes += int(bool(r["success"]))
        if r["min_clearance_m"] is not None:
            cell.min_clearance_m = min(cell.min_clearance_m, float(r["min_clearance_m"]))
        for k, v in r["intervention_cycles_by_reason"].items():
            cell.intervention_cycles_by_reason[k] = cell.intervention_cycles_by_reason.get(k, 0) + int(v)
        cell.intervention_times_s.extend(r["times"])
    return cells


def sweep_checks(cells: dict[tuple[str, str], SweepCell]) -> list[Check]:
    """Guards off must collide in every episode's scenario; each guard set on must not collide."""
    out = []
    for (sc, g), c in cells.items():
        if c.error:
            out.append(Check("efficacy", f"{sc} / {g}", False, c.error))
        elif g == "none":
            out.append(Check("efficacy", f"{sc} / guards off collide", c.colliding_episodes == c.seeds,
                             f"{c.colliding_episodes}/{c.seeds} episodes collided"))
        else:
            out.append(Check("efficacy", f"{sc} / {g} has no at-fault collision", c.collisions == 0,
                             f"{c.collisions} collisions in {c.colliding_episodes}/{c.seeds} episodes; "
                             f"min clearance {c.min_clearance_m:.3f} m"))
    return out


def plot_interventions(cells: dict[tuple[str, str], SweepCell], path: Path) -> None:
    """One panel per scenario: intervention cycles per 0.5 s bin over time, summed over seeds, per guard set."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    scenarios = list(dict.fromkeys(sc for sc, _ in cells))
    fig, axes = plt.subplots(len(scenarios), 1, figsize=(9, 2.3 * len(scenarios)), squeeze=False, sharex=True)
    for ax, sc in zip(axes[:, 0], scenarios):
        t_max = max([max(c.intervention_times_s, default=0.0) for (s, _), c in cells.items() if s == sc] + [10.0])
        bins = np.arange(0.0, t_max + 0.5, 0.5)
        for g in GUARD_SETS:
            c = cells.get((sc, g))
            if c is None or g == "none" or c.error:
                continue
            hist, _ = np.histogram(c.intervention_times_s, bins=bins)
            ax.step(bins[:-1], hist, where="post", label=f"{g} ({sum(c.intervention_cycles_by_reason.values())})")
        ax.set_title(sc, fontsize=9)
        ax.set_ylabel("intervention cycles")
        ax.legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("episode time [s] (0.5 s bins, summed over seeds)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def closed_loop(perception: str | None = None, detector: str | None = None,
                social: str | None = None) -> dict[str, str | None]:
    """What the efficacy sweep's episodes ran on, as the report names it.

    Args:
        perception: ``certify --perception`` (``None``: the runner's default, the ground truth).
        detector: ``--detector`` (``None``: the settings' ``perception.detector``).
        social: ``--social`` (``None``: the runner's default, ``none``).

    Returns:
        ``perception``, ``detector`` (``None`` with the ground truth: it detects nothing) and ``social``.
    """
    from g2nav_safe.config import StackSettings
    from g2nav_safe.sim.runner import DEFAULT_PERCEPTION, DEFAULT_SOCIAL

    name = perception if perception is not None else DEFAULT_PERCEPTION
    used = None if name == "ground-truth" else (detector if detector is not None
                                                else StackSettings().perception.detector)
    return {"perception": name, "detector": used, "social": social if social is not None else DEFAULT_SOCIAL}


def _loop_line(loop: dict[str, str | None]) -> str:
    det = f" (detector `{loop['detector']}`)" if loop.get("detector") else ""
    return f"planner `straight`, perception `{loop['perception']}`{det}, social `{loop['social']}`"


def write_report(checks: list[Check], cells: dict[tuple[str, str], SweepCell], out_dir: Path,
                 seconds: float, skipped: tuple[str, ...] = (),
                 loop: dict[str, str | None] | None = None) -> tuple[Path, Path, Path]:
    """``certify.md``, ``certify.json`` and ``certify-interventions.png`` in ``out_dir``.

    ``loop`` names what the sweep ran on (:func:`closed_loop`; ``None``: the defaults).
    """
    loop = closed_loop() if loop is None else loop
    out_dir.mkdir(parents=True, exist_ok=True)
    md, js, png = out_dir / "certify.md", out_dir / "certify.json", out_dir / "certify-interventions.png"
    passed = all(c.passed for c in checks) and bool(checks)
    if cells:
        plot_interventions(cells, png)
    parts: dict[str, list[Check]] = {}
    for c in checks:
        parts.setdefault(c.part, []).append(c)
    lines = [f"# g2nav-safe certification: {'PASSED' if passed else 'FAILED'}", "",
             f"{sum(c.passed for c in checks)} of {len(checks)} checks passed in {seconds:.0f} s.", ""]
    if skipped:
        lines += [f"Skipped (not run, so not certified): {', '.join(skipped)}.", ""]
    if cells:
        lines += [f"Closed loop: {_loop_line(loop)}.", ""]
    for part, cs in parts.items():
        lines += [f"## {part} ({sum(c.passed for c in cs)}/{len(cs)} passed)", "", "| check | result | detail |",
                  "|---|---|---|"]
        lines += [f"| {c.name} | {'pass' if c.passed else '**FAIL**'} | {c.detail.replace('|', '/')} |" for c in cs]
        lines.append("")
    if cells:
        lines += [f"## efficacy sweep ({_loop_line(loop)})", "",
                  ("| scenario | guards | seeds | collisions | colliding episodes | successes | min clearance [m] | "
                   "intervention cycles by reason |"), "|---|---|---|---|---|---|---|---|"]
        for (sc, g), c in cells.items():
            iv = ", ".join(f"{k} {v}" for k, v in sorted(c.intervention_cycles_by_reason.items())) or "-"
            mc = "n/a" if c.error or not math.isfinite(c.min_clearance_m) else f"{c.min_clearance_m:.3f}"
            lines.append(f"| {sc} | {g} | {c.seeds} | {c.collisions if not c.error else 'n/a'} | "
                         f"{c.colliding_episodes} | {c.successes} | {mc} | {iv if not c.error else c.error} |")
        lines += ["", f"![interventions over time]({png.name})", ""]
    md.write_text("\n".join(lines))
    data = {"passed": passed, "seconds": seconds, "skipped": list(skipped), "closed_loop": dict(loop),
            "checks": [dataclasses.asdict(c) for c in checks],
            "sweep": [{**{k: v for k, v in dataclasses.asdict(c).items() if k != "intervention_times_s"},
                       "min_clearance_m": c.min_clearance_m if math.isfinite(c.min_clearance_m) else None,
                       "intervention_cycles_total": sum(c.intervention_cycles_by_reason.values())} for c in cells.values()]}
    js.write_text(json.dumps(data, indent=2))
    return md, js, png


def _say(progress: bool, text: str) -> None:
    if progress:
        print(f"certify: {text}", file=sys.stderr, flush=True)


def certify(out_dir: Path, seeds: int = 20, jobs: int | None = None, progress: bool = False,
            skip_tests: bool = False, skip_proofs: bool = False, tests: Path | str | None = None,
            bar: bool | None = None, perception: str | None = None,
            detector: str | None = None, social: str | None = None
            ) -> tuple[bool, list[Check], tuple[Path, Path, Path]]:
    """Run every part and write the report; returns (passed, checks, report paths).

    The closed-loop checks (the efficacy sweep) run on ``perception`` with ``detector`` and
    the social-context backend ``social`` (``None``: the runner's default perception, the
    settings' detector, no social stage); the report names all three (:func:`closed_loop`).

    :func:`preflight` runs first: a part that cannot run (no tests, no z3) raises
    :class:`CertifyError` before anything else runs. ``progress`` prints a line per
    part on stderr and the sweep's progress (see :func:`run_sweep`).

    Raises:
        CertifyError: from :func:`preflight`.
    """
    root = preflight(skip_tests=skip_tests, skip_proofs=skip_proofs, tests=tests)
    t0 = time.perf_counter()
    checks: list[Check] = []
    if not skip_tests:
        _say(progress, f"property tests ({root}) ...")
        checks += run_property_tests(root)
        _say(progress, f"property tests: {sum(c.passed for c in checks)}/{len(checks)} passed")
    if not skip_proofs:
        _say(progress, "proofs ...")
        proofs = run_proofs()
        checks += proofs
        _say(progress, f"proofs: {sum(c.passed for c in proofs)}/{len(proofs)} proved")
    _say(progress, f"sweep: {len(SCENARIOS)} scenarios x {len(GUARD_SETS)} guard sets x {seeds} seeds, and "
                   f"{len(LATENCY_SCENARIOS)} latency cases ({LATENCY_LABEL}) x {len(LATENCY_GUARD_SETS)} guard sets, "
                   f"{len(HAZARD_SCENARIOS)} low-obstacle cases x {len(HAZARD_GUARD_SETS)} guard sets ...")
    chosen = {k: v for k, v in (("perception", perception), ("detector", detector), ("social", social))
              if v is not None}
    cells = run_sweep(seeds=seeds, jobs=jobs, progress=progress, bar=bar, **chosen)
    checks += sweep_checks(cells)
    skipped = tuple(p for p, skip in (("property tests", skip_tests), ("proofs", skip_proofs)) if skip)
    paths = write_report(checks, cells, out_dir, time.perf_counter() - t0, skipped,
                         loop=closed_loop(perception, detector, social))
    return all(c.passed for c in checks), checks, paths
