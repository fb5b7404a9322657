"""The ``g2nav-safe`` command.

Sub-commands:
    run       one closed-loop episode of a named scenario in the simulator (the main job)
    scenarios list the scenarios
    certify   property tests, z3 proofs and a guard-efficacy sweep -> a report
    demo      drive the guarded stack through the named scenes (embedded defaults)
    bench     measure the speed targets; prints a table and writes JSON
    audit     summarise an audit log, or ``--verify`` its hash chain
    scenes    list the demo scenes
    config    print the default settings as YAML
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Sequence

from g2nav_safe.errors import G2NavError


def _cmd_demo(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from g2nav_safe.config import load_settings
    from g2nav_safe.demo import render, run_episode
    from g2nav_safe.scenes import SCENES, get_scene
    from guards.audit import AuditLog

    settings = load_settings(args.config)
    names = args.scene or list(SCENES)
    scenes = {n: get_scene(n) for n in names}
    audit = AuditLog(args.audit) if args.audit else None
    results = []
    for name in tqdm(names, desc="demo", disable=not sys.stderr.isatty()):
        results.append(run_episode(scenes[name], settings, planner=args.planner, audit=audit))
    if audit is not None:
        audit.close()
    print(f"{'scene':16s} {'planner':9s} {'reached':8s} {'time_s':>7s} {'min_clear_m':>11s} "
          f"{'collisions':>10s} {'cycle_ms':>9s}  interventions")
    for r in results:
        iv = ", ".join(f"{k} x{v}" for k, v in sorted(r.interventions.items())) or "-"
        print(f"{r.scene:16s} {r.planner:9s} {r.reached!s:8s} {r.time_s:7.1f} {r.min_clearance_m:11.3f} "
              f"{r.collisions:10d} {r.cycle_ms_median:9.2f}  {iv}")
    if args.render:
        render(results, scenes, args.render)
        print(f"picture written to {args.render}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump([r.row() for r in results], fh, indent=2)
    if args.audit:
        print(f"audit log written to {args.audit} (check it with: g2nav-safe audit --verify {args.audit})")
    return 0


def guard_stages(spec: str) -> tuple[str, ...]:
    """``--guards`` value -> guard stages; the input-validity stage always runs first."""
    from g2nav_safe.errors import ConfigError

    names = [n.strip() for n in spec.split(",") if n.strip()]
    if names == ["none"]:
        return ("input",)
    for n in names:
        if n not in ("reflex", "cbf"):
            raise ConfigError("--guards", spec, "reflex,cbf | reflex | cbf | none")
    if not names:
        raise ConfigError("--guards", spec, "reflex,cbf | reflex | cbf | none")
    return ("input",) + tuple(dict.fromkeys(names))


def _cmd_run(args: argparse.Namespace) -> int:
    import dataclasses

    from g2nav_safe.config import load_settings
    from g2nav_safe.errors import ConfigError
    from g2nav_safe.sim.metrics import aggregate, format_metrics_table
    from g2nav_safe.sim.runner import RunOptions, run_episode
    from g2nav_safe.sim.scenarios import build_scenario, load_scenario_file, replay_scenario
    from guards.audit import AuditLog
    from guards.registry import make_chain

    settings = load_settings(args.config)
    changes = {}
    if args.planner:
        changes["planner"] = dataclasses.replace(settings.planner, name=args.planner)
    if args.guards:
        changes["guards"] = dataclasses.replace(settings.guards, stages=guard_stages(args.guards))
    if changes:
        settings = dataclasses.replace(settings, **changes)
    make_chain(settings)  # refuse an unavailable guard before simulating anything
    def build(seed: int):
        if args.replay:
            return replay_scenario(args.replay, seed=seed)
        if args.scenario_file:
            return load_scenario_file(args.scenario_file, seed=seed)
        params = {}
        if args.length_m is not None:
            params["length_m"] = args.length_m
        if args.pedestrians is not None:
            params["pedestrians"] = args.pedestrians
        return build_scenario(args.scenario, seed=seed, **params)

    if args.seeds < 1:
        raise ConfigError("--seeds", args.seeds, "an integer >= 1")
    scenario = build(args.seed)
    render = args.render or ""
    progress = sys.stderr.isatty() and not args.quiet
    header = f"planner {settings.planner.name}, guards {','.join(settings.guards.stages)}"
    if args.seeds > 1:
        from tqdm import tqdm

        if args.audit or render:
            raise ConfigError("--seeds", args.seeds, "1 when --audit or --render is given (one episode)")
        seeds = list(range(args.seed, args.seed + args.seeds))
        runs, wall, sim_t = [], 0.0, 0.0
        for seed in tqdm(seeds, desc=scenario.name, unit="episode", disable=not progress):
            res = run_episode(build(seed), settings, RunOptions(seed=seed))
            runs.append(res.metrics)
            wall += res.wall_time_s
            sim_t += float(res.log.t_s[-1])
        agg = aggregate(runs)
        print(format_metrics_table(agg, title=f"{scenario.name} (seeds {seeds[0]}..{seeds[-1]}, {header})"))
        print(f"simulated {sim_t:.1f} s in {wall:.1f} s wall ({sim_t / wall:.1f}x real time)")
        if args.json:
            with open(args.json, "w") as fh:
                json.dump({"scenario": scenario.name, "seeds": seeds, "planner": settings.planner.name,
                           "guards": list(settings.guards.stages), "aggregate": agg, "runs": runs}, fh, indent=2)
            print(f"metrics written to {args.json}")
        return 0
    options = RunOptions(seed=args.seed, record_frames=render.lower().endswith(".gif"),
                         snapshot_time_s=args.snapshot_s, progress=progress)
    audit = AuditLog(args.audit) if args.audit else None
    try:
        res = run_episode(scenario, settings, options, audit=audit)
    finally:
        if audit is not None:
            audit.close()
    m = res.metrics
    print(format_metrics_table(m, title=f"{scenario.name} (seed {args.seed}, {header})"))
    print(f"simulated {res.log.t_s[-1]:.1f} s in {res.wall_time_s:.1f} s wall ({res.realtime_factor:.1f}x real time)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"scenario": scenario.name, "seed": args.seed, "planner": settings.planner.name,
                       "guards": list(settings.guards.stages), **m}, fh, indent=2)
        print(f"metrics written to {args.json}")
    if render:
        from g2nav_safe.sim.render import render as draw

        draw(res, render)
        print(f"picture written to {render}")
    if args.audit:
        print(f"audit log written to {args.audit} (check it with: g2nav-safe audit --verify {args.audit})")
    return 0


def _cmd_certify(args: argparse.Namespace) -> int:
    from pathlib import Path

    from g2nav_safe.certify import certify
    from g2nav_safe.errors import ConfigError

    if args.seeds < 1:
        raise ConfigError("--seeds", args.seeds, "an integer >= 1")
    if args.jobs is not None and args.jobs < 1:
        raise ConfigError("--jobs", args.jobs, "an integer >= 1")
    # a part that cannot run (no tests, no z3) stops here, before the sweep, with one line
    ok, checks, (md, js, png) = certify(Path(args.out), seeds=args.seeds, jobs=args.jobs, progress=True,
                                        skip_tests=args.skip_tests, skip_proofs=args.skip_proofs,
                                        tests=args.tests)
    parts: dict[str, list] = {}
    for c in checks:
        parts.setdefault(c.part, []).append(c)
    for part, cs in parts.items():
        print(f"{part:11s} {sum(c.passed for c in cs):4d}/{len(cs):<4d} passed")
        for c in cs:
            if not c.passed:
                print(f"  FAIL {c.name}: {c.detail}")
    skipped = [name for name, on in (("property tests", args.skip_tests), ("proofs", args.skip_proofs)) if on]
    note = f" (skipped, not certified: {', '.join(skipped)})" if skipped else ""
    print(f"certification {'PASSED' if ok else 'FAILED'}{note}; report: {md} {js} {png}")
    return 0 if ok else 1


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from g2nav_safe.sim.scenarios import describe_scenarios

    for name, desc in describe_scenarios():
        print(f"{name:16s} {desc}")
    try:
        from g2nav_safe.sim.replay import list_replay_scenes

        scenes = sorted(list_replay_scenes())
    except G2NavError:
        scenes = []
    if scenes:
        print("\nreplayed real crowds (g2nav-safe run --replay NAME): " + ", ".join(scenes))
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from g2nav_safe.bench import format_episode, format_table, run_bench, run_episode_bench, write_json

    figs = run_bench(runs=args.runs, quick=args.quick, progress=sys.stderr.isatty())
    print(format_table(figs))
    episode = None
    if not args.no_episode:
        episode = run_episode_bench(quick=args.quick, progress=sys.stderr.isatty())
        print(format_episode(episode))
    write_json(figs, args.json, episode)
    print(f"results written to {args.json}")
    return 0


def _cmd_audit(args: argparse.Namespace) -> int:
    from guards.audit import format_summary, summarise_log, verify_log

    if args.verify:
        rep = verify_log(args.file)
        if rep.ok:
            print(f"OK: {rep.lines} lines, hash chain intact")
            return 0
        print(f"BROKEN at line {rep.first_bad_line}: {rep.why}")
        return 1
    print(format_summary(summarise_log(args.file)))
    return 0


def _cmd_scenes(args: argparse.Namespace) -> int:
    from g2nav_safe.scenes import SCENES

    for s in SCENES.values():
        print(f"{s.name:16s} {s.description}")
    return 0


def _cmd_config(args: argparse.Namespace) -> int:
    import yaml

    from g2nav_safe.config import load_settings, to_mapping

    print(yaml.safe_dump(to_mapping(load_settings(args.config)), sort_keys=False), end="")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="g2nav-safe", description=__doc__.split("\n")[0])
    p.add_argument("-v", "--verbose", action="store_true", help="log stage transitions")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="one closed-loop episode of a scenario in the simulator (the main job)")
    r.add_argument("--scenario", default="crossing", help="scenario name (see `g2nav-safe scenarios`)")
    r.add_argument("--scenario-file", help="a scenario YAML file instead of a named one")
    r.add_argument("--replay", metavar="SCENE", help="replayed ETH/UCY crowd (e.g. ucy_zara01) instead of a scenario")
    r.add_argument("--planner", choices=["casadi", "gradient", "straight"], help="planner (default: settings)")
    r.add_argument("--guards", help="reflex,cbf | reflex | cbf | none (default: settings; the input check always runs)")
    r.add_argument("--seed", type=int, default=0, help="seed of the scenario and the sensors")
    r.add_argument("--seeds", type=int, default=1, help="run this many seeds from --seed on and aggregate")
    r.add_argument("--config", help="YAML settings file")
    r.add_argument("--json", help="write the metrics as JSON")
    r.add_argument("--audit", help="write the audit log (JSON lines)")
    r.add_argument("--render", help="draw a top-down picture (FILE.png) or an animation (FILE.gif)")
    r.add_argument("--snapshot-s", type=float, help="time of the costmap in the picture (default: first intervention)")
    r.add_argument("--length-m", type=float, help="corridor length [m] (corridor only, up to 150)")
    r.add_argument("--pedestrians", type=int, help="number of people (corridor only)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=_cmd_run)

    ce = sub.add_parser("certify", help="property tests, z3 proofs and a guard-efficacy sweep -> a report")
    ce.add_argument("--out", default="certify-report",
                    help="directory for certify.md, certify.json and the plot (default: certify-report)")
    ce.add_argument("--seeds", type=int, default=20, help="seeds per scenario and guard set (default: 20)")
    ce.add_argument("--jobs", type=int, help="parallel episodes (default: the CPU count)")
    ce.add_argument("--tests", metavar="DIR",
                    help="checkout (or its tests/ folder) holding the property tests (default: ./tests, "
                         "else the tests/ beside the package source of an editable install)")
    ce.add_argument("--skip-tests", action="store_true",
                    help="skip the property tests: no pytest, hypothesis or tests/ needed (default: run them)")
    ce.add_argument("--skip-proofs", action="store_true",
                    help="skip the z3 proofs: z3 not needed (default: run them)")
    ce.set_defaults(func=_cmd_certify)

    sc = sub.add_parser("scenarios", help="list the scenarios")
    sc.set_defaults(func=_cmd_scenarios)

    d = sub.add_parser("demo", help="drive the guarded stack through the named scenes")
    d.add_argument("--scene", action="append", help="scene name (repeatable; default: all)")
    d.add_argument("--planner", choices=["casadi", "gradient", "straight"], help="planner (default: settings)")
    d.add_argument("--config", help="YAML settings file")
    d.add_argument("--render", default="demo.png", help="picture to write ('' for none)")
    d.add_argument("--json", help="write per-scene results as JSON")
    d.add_argument("--audit", default="demo-audit.jsonl", help="audit log to write ('' for none)")
    d.set_defaults(func=_cmd_demo)

    b = sub.add_parser("bench", help="measure the speed targets")
    b.add_argument("--runs", type=int, default=200, help="timed batches per figure")
    b.add_argument("--quick", action="store_true", help="few repeats (a smoke check, not a measurement)")
    b.add_argument("--json", default="bench.json", help="where to write the results")
    b.add_argument("--no-episode", action="store_true", help="skip the closed-loop corridor episode")
    b.set_defaults(func=_cmd_bench)

    a = sub.add_parser("audit", help="summarise or verify an audit log")
    a.add_argument("file")
    a.add_argument("--verify", action="store_true", help="check the hash chain; non-zero exit if broken")
    a.set_defaults(func=_cmd_audit)

    s = sub.add_parser("scenes", help="list the demo scenes")
    s.set_defaults(func=_cmd_scenes)

    c = sub.add_parser("config", help="print the settings (defaults, or a file merged over them)")
    c.add_argument("--config", help="YAML settings file")
    c.set_defaults(func=_cmd_config)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        return int(args.func(args))
    except G2NavError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except FileNotFoundError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
