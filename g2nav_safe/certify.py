"""``g2nav-safe certify``: the evidence that the guards do what they promise, in one report.

Three parts, each pass/fail:

1. property tests: the hypothesis suites of the guards and the costmap bounds
   (pytest on the source checkout's ``tests/``), one line per test;
2. proofs: :func:`proofs.run_all` (z3), one line per property;
3. guard efficacy: ``step-in``, ``swinging-bag``, ``protruding-pipe`` and
   ``crossing`` with the ``straight`` planner (it ignores the costmap, so only the
   guards stand between the robot and a collision), guard sets none / reflex /
   cbf / reflex+cbf, ``seeds`` seeds each. Guards off must collide in every
   scenario (else the scenario proves nothing); every guard set with a guard on
   must have no at-fault collision.

The report is written as Markdown and JSON next to a plot of the interventions
over time. Certification passes only if every part passes; a part that cannot
run (no tests directory, a guard that is not available) fails it.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

#: the efficacy sweep's scenarios and guard sets (name -> ``--guards`` value)
SCENARIOS = ("step-in", "swinging-bag", "protruding-pipe", "crossing")
GUARD_SETS = {"none": "none", "reflex": "reflex", "cbf": "cbf", "reflex+cbf": "reflex,cbf"}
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
    interventions_by_reason: dict[str, int] = field(default_factory=dict)
    intervention_times_s: list[float] = field(default_factory=list)
    error: str = ""


def _source_root() -> Path | None:
    here = Path(__file__).resolve().parent.parent
    return here if (here / "tests").is_dir() else None


def run_property_tests(root: Path | None = None) -> list[Check]:
    """Run the property-test files with pytest; one check per test (and per missing file)."""
    root = root or _source_root()
    if root is None:
        return [Check("properties", "property tests", False,
                      "no tests/ directory next to the package: run certify from a source checkout")]
    files = [f for f in PROPERTY_TESTS if (root / f).is_file()]
    checks = [Check("properties", f, False, "file missing") for f in PROPERTY_TESTS if f not in files]
    if not files:
        return checks
    xml = root / ".certify-junit.xml"
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", f"--junitxml={xml}", *files]
    proc = subprocess.run(cmd, cwd=root, capture_output=True, text=True, check=False)
    try:
        tree = ET.parse(xml)
    except (OSError, ET.ParseError):
        return checks + [Check("properties", "pytest", False, f"no report (exit {proc.returncode}): "
                                                              f"{proc.stdout[-300:]}{proc.stderr[-300:]}")]
    finally:
        xml.unlink(missing_ok=True)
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


def _episode(job: tuple[str, str, int]) -> dict[str, Any]:
    scenario, guard_set, seed = job
    from g2nav_safe.cli import guard_stages
    from g2nav_safe.config import StackSettings
    from g2nav_safe.sim.runner import RunOptions, run_episode
    from g2nav_safe.sim.scenarios import build_scenario

    s = StackSettings()
    s = dataclasses.replace(s, planner=dataclasses.replace(s.planner, name="straight"),
                            guards=dataclasses.replace(s.guards, stages=guard_stages(GUARD_SETS[guard_set])))
    try:
        res = run_episode(build_scenario(scenario, seed), s, RunOptions(seed=seed))
    except Exception as exc:  # noqa: BLE001 - a crashed episode is an error cell, never a pass
        return {"scenario": scenario, "guard_set": guard_set, "seed": seed, "error": f"{type(exc).__name__}: {exc}"}
    m = res.metrics
    return {"scenario": scenario, "guard_set": guard_set, "seed": seed, "collisions": m["collisions"],
            "success": m["success"], "min_clearance_m": m["min_clearance_m"],
            "interventions_by_reason": m["interventions_by_reason"],
            "times": [t for t, _, _, _ in res.log.interventions]}


def run_sweep(seeds: int = 20, jobs: int | None = None, progress: bool = False,
              scenarios: tuple[str, ...] = SCENARIOS) -> dict[tuple[str, str], SweepCell]:
    """The guard-efficacy sweep; a guard set that cannot be built is an error cell (fails the part)."""
    from tqdm import tqdm

    from g2nav_safe.cli import guard_stages
    from g2nav_safe.config import StackSettings
    from guards.registry import GuardNotFound, make_chain

    cells = {(sc, g): SweepCell(sc, g, seeds) for sc in scenarios for g in GUARD_SETS}
    runnable = []
    for g, spec in GUARD_SETS.items():
        s = StackSettings()
        try:
            make_chain(dataclasses.replace(s, guards=dataclasses.replace(s.guards, stages=guard_stages(spec))))
            runnable.append(g)
        except GuardNotFound as exc:
            for sc in scenarios:
                cells[(sc, g)].error = str(exc)
    work = [(sc, g, seed) for sc in scenarios for g in runnable for seed in range(seeds)]
    jobs = jobs or max(1, min(len(work), os.cpu_count() or 1))
    bar = tqdm(total=len(work), desc="certify sweep", unit="episode", disable=not progress)
    results = []
    if jobs == 1:
        for w in work:
            results.append(_episode(w))
            bar.update(1)
    else:
        with ProcessPoolExecutor(jobs) as ex:
            for r in ex.map(_episode, work):
                results.append(r)
                bar.update(1)
    bar.close()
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
        for k, v in r["interventions_by_reason"].items():
            cell.interventions_by_reason[k] = cell.interventions_by_reason.get(k, 0) + int(v)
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
    """One panel per scenario: interventions per 0.5 s bin over time, summed over seeds, per guard set."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    scenarios = sorted({sc for sc, _ in cells}, key=list(SCENARIOS).index)
    fig, axes = plt.subplots(len(scenarios), 1, figsize=(9, 2.3 * len(scenarios)), squeeze=False, sharex=True)
    for ax, sc in zip(axes[:, 0], scenarios):
        t_max = max([max(c.intervention_times_s, default=0.0) for (s, _), c in cells.items() if s == sc] + [10.0])
        bins = np.arange(0.0, t_max + 0.5, 0.5)
        for g in GUARD_SETS:
            c = cells.get((sc, g))
            if c is None or g == "none" or c.error:
                continue
            hist, _ = np.histogram(c.intervention_times_s, bins=bins)
            ax.step(bins[:-1], hist, where="post", label=f"{g} ({sum(c.interventions_by_reason.values())})")
        ax.set_title(sc, fontsize=9)
        ax.set_ylabel("interventions")
        ax.legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("episode time [s] (0.5 s bins, summed over seeds)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def write_report(checks: list[Check], cells: dict[tuple[str, str], SweepCell], out_dir: Path,
                 seconds: float) -> tuple[Path, Path, Path]:
    """``certify.md``, ``certify.json`` and ``certify-interventions.png`` in ``out_dir``."""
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
    for part, cs in parts.items():
        lines += [f"## {part} ({sum(c.passed for c in cs)}/{len(cs)} passed)", "", "| check | result | detail |",
                  "|---|---|---|"]
        lines += [f"| {c.name} | {'pass' if c.passed else '**FAIL**'} | {c.detail.replace('|', '/')} |" for c in cs]
        lines.append("")
    if cells:
        lines += ["## efficacy sweep (planner `straight`)", "",
                  ("| scenario | guards | seeds | collisions | colliding episodes | successes | min clearance [m] | "
                   "interventions by reason |"), "|---|---|---|---|---|---|---|---|"]
        for (sc, g), c in cells.items():
            iv = ", ".join(f"{k} {v}" for k, v in sorted(c.interventions_by_reason.items())) or "-"
            mc = "n/a" if c.error or not math.isfinite(c.min_clearance_m) else f"{c.min_clearance_m:.3f}"
            lines.append(f"| {sc} | {g} | {c.seeds} | {c.collisions if not c.error else 'n/a'} | "
                         f"{c.colliding_episodes} | {c.successes} | {mc} | {iv if not c.error else c.error} |")
        lines += ["", f"![interventions over time]({png.name})", ""]
    md.write_text("\n".join(lines))
    data = {"passed": passed, "seconds": seconds,
            "checks": [dataclasses.asdict(c) for c in checks],
            "sweep": [{**{k: v for k, v in dataclasses.asdict(c).items() if k != "intervention_times_s"},
                       "min_clearance_m": c.min_clearance_m if math.isfinite(c.min_clearance_m) else None,
                       "interventions_total": sum(c.interventions_by_reason.values())} for c in cells.values()]}
    js.write_text(json.dumps(data, indent=2))
    return md, js, png


def certify(out_dir: Path, seeds: int = 20, jobs: int | None = None, progress: bool = False,
            skip_tests: bool = False) -> tuple[bool, list[Check], tuple[Path, Path, Path]]:
    """Run every part and write the report; returns (passed, checks, report paths)."""
    t0 = time.perf_counter()
    checks: list[Check] = []
    if not skip_tests:
        if progress:
            print("certify: property tests ...", file=sys.stderr)
        checks += run_property_tests()
    if progress:
        print("certify: proofs ...", file=sys.stderr)
    checks += run_proofs()
    cells = run_sweep(seeds=seeds, jobs=jobs, progress=progress)
    checks += sweep_checks(cells)
    paths = write_report(checks, cells, out_dir, time.perf_counter() - t0)
    return all(c.passed for c in checks), checks, paths
