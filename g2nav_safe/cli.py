"""The ``g2nav-safe`` command.

Sub-commands:
    run       one closed-loop episode of a named scenario in the simulator (the main job)
    scenarios list the scenarios
    certify   property tests, z3 proofs and a guard-efficacy sweep -> a report
    bench     measure the speed targets; prints a table and writes JSON (``--check``: exit 1 on a miss)
    table     every scenario over many seeds -> rates and the README's scenario table
    audit     summarise an audit log, or ``--verify`` its hash chain
    config    print the settings as YAML (``--check``: only validate them, names included)
    perception-check  register the labelled boxes of KITTI / nuScenes frames: error per label (calibration check)
    vlm-check one rendered scene to a vision-language model server: the parsed reply, latency, rejections

``demo`` and ``scenes`` (a kinematic loop over four planner-contract scenes) were retired:
``run`` is the main job; naming them prints one line that says what to use instead.

Exit status: 0 done; 1 a check failed (``certify``, ``bench --check``, ``audit --verify``, a
``vlm-check`` call);
2 a usage or input error, or any unexpected error (one ``error: ...`` line on stderr;
``-v`` adds the traceback); 130 interrupted (Ctrl-C); 141 (= 128 + SIGPIPE) the reader of
stdout went away (``| head``): the rest of the report is dropped quietly, the command still
writes its files, and it exits with the status a Unix tool killed by SIGPIPE has, so
``set -o pipefail`` still tells a cut-off output from a complete one (a non-zero status of
the command itself, e.g. a failed ``bench --check``, is kept instead).

JSON files (``run --json``, ``bench --json``) hold floats rounded to
:data:`JSON_SIGNIFICANT_DIGITS` significant digits; NaN and infinities are written as null.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import sys
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from g2nav_safe.errors import ConfigError, G2NavError

#: significant digits of the floats in the JSON files the commands write: the metrics' own
#: noise (seed to seed, run to run) is far larger, and unlike fixed decimals it keeps
#: microsecond timings (``bench``) as meaningful as metres
JSON_SIGNIFICANT_DIGITS = 4

#: sub-commands that were removed, and the one line that says what to use instead
RETIRED_COMMANDS = {
    "demo": "demo was retired: use g2nav-safe run --scenario NAME (g2nav-safe scenarios lists the names)",
    "scenes": "scenes was retired: g2nav-safe scenarios lists the simulator's scenarios",
}

DESCRIPTION = """\
g2nav-safe: a safety-verified social navigation stack after G2-Nav. Every control
cycle builds a bird's-eye costmap with social terms, plans a trajectory (casadi,
gradient or straight, with fallback), passes the command through guard stages
that audit every intervention (input check, reflex zone, optional CBF-QP filter)
and follows the plan with Pure Pursuit.

The main job is `run`: one closed-loop episode of a named scenario in the
simulator (a Go2-W-like robot, a social-force or replayed crowd, a Mid-360-like
LiDAR), the full stack on its embedded defaults, and the paper's metrics.
`certify` collects the evidence for the guards, `bench` measures the speed
targets, `audit` reads the audit logs the runs write."""

EPILOG = """\
examples:
  g2nav-safe run                                    # the crossing scenario, default stack
  g2nav-safe run --scenario corridor --seeds 5      # five seeds, aggregated
  g2nav-safe run --scenario step-in --render run.png --audit run.jsonl
  g2nav-safe audit --verify run.jsonl
  g2nav-safe certify --seeds 20                     # the evidence for the guards

exit status: 0 done, 1 a check failed, 2 a usage or input error (one line; -v adds
the traceback), 130 interrupted, 141 stdout closed early (e.g. | head)"""


def round_floats(obj: Any, digits: int = JSON_SIGNIFICANT_DIGITS) -> Any:
    """``obj`` with every float rounded to ``digits`` significant digits, ready for JSON.

    Walks dicts, lists and tuples (tuples become lists); NaN and infinities become
    ``None`` (JSON has no such numbers); numpy scalars and arrays become Python values;
    booleans, integers and strings are kept as they are.
    """
    if obj is None or isinstance(obj, (bool, int, str)):
        return obj
    if isinstance(obj, float):
        if not math.isfinite(obj):
            return None
        return float(f"{obj:.{digits}g}")
    if isinstance(obj, dict):
        return {k: round_floats(v, digits) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [round_floats(v, digits) for v in obj]
    if hasattr(obj, "tolist"):  # numpy scalar or array
        return round_floats(obj.tolist(), digits)
    return obj


def write_json_file(path: str | os.PathLike[str], data: Any, digits: int = JSON_SIGNIFICANT_DIGITS) -> None:
    """Write ``data`` as indented JSON with its floats rounded (:func:`round_floats`)."""
    with open(path, "w") as fh:
        json.dump(round_floats(data, digits), fh, indent=2, allow_nan=False)
        fh.write("\n")


def check_count(option: str, value: int, minimum: int) -> None:
    """Refuse an integer option below ``minimum``, naming the option."""
    if value < minimum:
        raise ConfigError(option, value, f"an integer >= {minimum}")


def check_output_path(option: str, path: str | None, suffixes: tuple[str, ...] = ()) -> None:
    """Refuse an output file that could not be written, before any work is done.

    The file's directory must exist and be writable (tried by creating and removing a
    temporary file there), the path must not be a directory, and with ``suffixes`` its
    name must end in one of them (case-insensitive). ``None`` or ``""`` (no output) passes.

    Raises:
        ConfigError: naming ``option``, the path and what is wrong with it.
    """
    import tempfile

    if not path:
        return
    p = Path(path)
    if suffixes and p.suffix.lower() not in suffixes:
        raise ConfigError(option, path, f"a file name ending in {' or '.join(suffixes)}")
    if p.is_dir():
        raise ConfigError(option, path, "a file name, not a directory")
    parent = p.parent
    if not parent.exists():
        raise ConfigError(option, path, f"a file in an existing directory ({str(parent)!r} does not exist)")
    if not parent.is_dir():
        raise ConfigError(option, path, f"a file in a directory ({str(parent)!r} is not a directory)")
    try:
        with tempfile.TemporaryFile(dir=parent):
            pass
    except OSError as exc:
        raise ConfigError(option, path, f"a file in a writable directory (cannot create a file in "
                                        f"{str(parent)!r}: {exc.strerror or exc})") from None
    if p.exists() and not os.access(p, os.W_OK):
        raise ConfigError(option, path, "a writable file (it exists and is read-only)")


def _plan_timing(args: argparse.Namespace, settings: Any) -> tuple[Any, dict[str, Any]]:
    """The run's planning rate and latency (RunOptions keywords), with --plan-max-age-s applied.

    Raises:
        ConfigError: a rate, latency or age out of range (naming the option).
    """
    import dataclasses

    from g2nav_safe.sim.runner import check_plan_timing

    rate, latency, age = args.plan_rate_hz, args.plan_latency_s, args.plan_max_age_s
    check_plan_timing(rate, latency, "--plan-rate-hz", "--plan-latency-s")
    if age is not None:
        try:
            planner = dataclasses.replace(settings.planner, max_plan_age_s=age)
        except ConfigError as exc:
            raise ConfigError("--plan-max-age-s", age, exc.expected) from None
        settings = dataclasses.replace(settings, planner=planner)
    oldest = latency + (1.0 / rate if rate is not None else 0.0)
    if oldest > settings.planner.max_plan_age_s:
        print(f"warning: plans are up to {oldest:.2f} s old before the next one arrives, more than "
              f"planner.max_plan_age_s ({settings.planner.max_plan_age_s:g} s): the follow stage brakes "
              f"(stale_plan) until then; raise it with --plan-max-age-s", file=sys.stderr)
    return settings, {"plan_rate_hz": rate, "plan_latency_s": latency}


def _perception_choice(args: argparse.Namespace, settings: Any, timing: bool = True) -> dict[str, Any]:
    """The run's perception options (RunOptions keywords) from ``--perception``, ``--detector`` and,
    with ``timing``, ``--perception-rate-hz`` / ``--perception-latency-s``; the detector is checked
    against the detector registry here, before any episode runs.

    Raises:
        ConfigError: an unknown detector (listing the available ones), a rate or latency out of range.
    """
    from g2nav_safe.sim.runner import DEFAULT_PERCEPTION, check_detector, check_plan_timing

    out: dict[str, Any] = {"perception": args.perception or DEFAULT_PERCEPTION, "detector": args.detector}
    if args.detector is not None:
        check_detector(args.detector, settings, "--detector")
    elif out["perception"] != "ground-truth":
        check_detector(settings.perception.detector, settings, "perception.detector")
    if timing:
        check_plan_timing(args.perception_rate_hz, args.perception_latency_s, "--perception-rate-hz",
                          "--perception-latency-s")
        out.update(perception_rate_hz=args.perception_rate_hz, perception_latency_s=args.perception_latency_s)
    return out


def _social_choice(args: argparse.Namespace, settings: Any, timing: bool = True) -> tuple[Any, dict[str, Any]]:
    """The run's social stage (RunOptions keywords) from ``--social`` and, with ``timing``,
    ``--social-rate-hz`` / ``--social-latency-s``; ``--vlm-url`` / ``--vlm-model`` replace
    ``social.server.base_url`` / ``model`` in the returned settings. The backend is built once
    here (a missing extra, an unknown name: refused before any episode runs).

    Raises:
        ConfigError: an unknown backend (listing the available ones), a missing extra, a bad URL,
            a rate or latency out of range (naming the option).
    """
    import dataclasses

    from g2nav_safe.sim.runner import check_social_timing
    from g2nav_safe.social.registry import make_backend

    server = settings.social.server
    for option, key in (("vlm_url", "base_url"), ("vlm_model", "model")):
        value = getattr(args, option, None)
        if value is None:
            continue
        try:
            server = dataclasses.replace(server, **{key: value})
        except ConfigError as exc:
            raise ConfigError("--" + option.replace("_", "-"), value, exc.expected) from None
    settings = dataclasses.replace(settings, social=dataclasses.replace(settings.social, server=server))
    name = args.social
    make_backend(name, settings, field="--social")  # an unknown name or a missing extra: refused here
    out: dict[str, Any] = {"social": name}
    if timing:
        check_social_timing(args.social_rate_hz, args.social_latency_s, "--social-rate-hz", "--social-latency-s")
        out.update(social_rate_hz=args.social_rate_hz, social_latency_s=args.social_latency_s)
    return settings, out


def _social_names(text: str | None) -> list[str]:
    """``--social a,b`` of ``table``: the backends, each once, in order (``None``: none given)."""
    if text is None:
        return []
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise ConfigError("--social", text, "one or more backend names, comma-separated")
    return list(dict.fromkeys(names))


def _perception_label(options: dict[str, Any], settings: Any) -> str:
    """``perception stack (detector sim)`` or ``perception ground-truth``, for the printed title."""
    name = options["perception"]
    if name == "ground-truth":
        return f"perception {name}"
    return f"perception {name} (detector {options['detector'] or settings.perception.detector})"


def _cmd_run(args: argparse.Namespace) -> int:
    import dataclasses

    from g2nav_safe.config import load_settings
    from g2nav_safe.errors import AuditWriteError
    from g2nav_safe.registries import validate_names
    from g2nav_safe.sim.metrics import aggregate, format_metrics_table
    from g2nav_safe.sim.runner import RunOptions, run_episode
    from g2nav_safe.sim.scenarios import build_scenario, load_scenario_file, replay_scenario
    from guards.audit import AuditLog, load_key
    from guards.registry import guard_stages, make_chain

    # every refusal that needs no simulation comes first: a bad option costs no episode
    check_count("--seed", args.seed, 0)
    check_count("--seeds", args.seeds, 1)
    if args.seeds > 1 and (args.audit or args.render):
        raise ConfigError("--seeds", args.seeds, "1 when --audit or --render is given (one episode)")
    check_output_path("--json", args.json)
    check_output_path("--audit", args.audit)
    if args.audit_key_file and not args.audit:
        raise ConfigError("--audit-key-file", args.audit_key_file, "--audit FILE as well (the log it seals)")
    audit_key = load_key(args.audit_key_file) if args.audit else None  # a bad key: refused before any work
    check_output_path("--render", args.render, (".png", ".gif"))
    settings = load_settings(args.config, check_names=False)  # names: after --planner/--guards
    changes = {}
    if args.planner:
        changes["planner"] = dataclasses.replace(settings.planner, name=args.planner)
    if args.guards:
        changes["guards"] = dataclasses.replace(settings.guards, stages=guard_stages(args.guards))
    if changes:
        settings = dataclasses.replace(settings, **changes)
    validate_names(settings)  # the registries refuse an unknown name or a bad stage order ...
    make_chain(settings)  # ... and an unavailable guard, before anything is simulated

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

    scenario = build(args.seed)
    settings, timing = _plan_timing(args, settings)
    perception = _perception_choice(args, settings)
    timing.update(perception)
    settings, social = _social_choice(args, settings)
    timing.update(social)
    render = args.render or ""
    progress = sys.stderr.isatty() and not args.quiet
    header = (f"planner {settings.planner.name}, guards {','.join(settings.guards.stages)}, "
              f"{_perception_label(perception, settings)}, social {social['social']}")
    described = {"perception": perception["perception"],
                 "detector": None if perception["perception"] == "ground-truth"
                 else perception["detector"] or settings.perception.detector, "social": social["social"]}
    if args.seeds > 1:
        from tqdm import tqdm

        seeds = list(range(args.seed, args.seed + args.seeds))
        runs, wall, sim_t = [], 0.0, 0.0
        for seed in tqdm(seeds, desc=scenario.name, unit="episode", disable=not progress):
            res = run_episode(build(seed), settings, RunOptions(seed=seed, **timing))
            runs.append(res.metrics)
            wall += res.wall_time_s
            sim_t += float(res.log.t_s[-1])
        agg = aggregate(runs)
        print(format_metrics_table(agg, title=f"{scenario.name} (seeds {seeds[0]}..{seeds[-1]}, {header})"))
        print(f"simulated {sim_t:.1f} s in {wall:.1f} s wall ({sim_t / wall:.1f}x real time)")
        if args.json:
            write_json_file(args.json, {"scenario": scenario.name, "seeds": seeds, "planner": settings.planner.name,
                                        "guards": list(settings.guards.stages), **described, "aggregate": agg,
                                        "runs": runs})
            print(f"metrics written to {args.json}")
        return 0
    options = RunOptions(seed=args.seed, record_frames=render.lower().endswith(".gif"),
                         snapshot_time_s=args.snapshot_s, progress=progress, **timing)
    audit = AuditLog(args.audit, key=audit_key) if args.audit else None  # a device, a bad log: refused here
    audit_error: str | None = None
    try:
        res = run_episode(scenario, settings, options, audit=audit)
    finally:
        if audit is not None:
            try:
                audit.close()
            except AuditWriteError as exc:  # reported after the metrics, which are written regardless
                audit_error = str(exc)
    m = res.metrics
    print(format_metrics_table(m, title=f"{scenario.name} (seed {args.seed}, {header})"))
    print(f"simulated {res.log.t_s[-1]:.1f} s in {res.wall_time_s:.1f} s wall ({res.realtime_factor:.1f}x real time)")
    if args.json:
        write_json_file(args.json, {"scenario": scenario.name, "seed": args.seed, "planner": settings.planner.name,
                                    "guards": list(settings.guards.stages), **described, **m})
        print(f"metrics written to {args.json}")
    if render:
        from g2nav_safe.sim.render import render as draw

        draw(res, render, progress=progress)  # --quiet (or no terminal) silences the GIF's bar too
        print(f"picture written to {render}")
    if audit is not None:
        key_opt = f" --key-file {args.audit_key_file}" if args.audit_key_file else ""
        print(f"audit log written to {args.audit} (check it with: g2nav-safe audit --verify{key_opt} {args.audit})")
        print(audit.anchor_line())
        if audit_error is not None:
            print(f"error: {_one_line(audit_error)}", file=sys.stderr)
            return 2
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
    from g2nav_safe.config import StackSettings

    _perception_choice(args, StackSettings(), timing=False)  # an unknown detector: refused before any work
    from g2nav_safe.social.registry import make_backend

    make_backend(args.social, StackSettings(), field="--social")  # a missing extra: refused before any work
    ok, checks, (md, js, png) = certify(Path(args.out), seeds=args.seeds, jobs=args.jobs, progress=True,
                                        skip_tests=args.skip_tests, skip_proofs=args.skip_proofs,
                                        tests=args.tests, perception=args.perception, detector=args.detector,
                                        social=args.social)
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
    from g2nav_safe.sim.replay import find_replay_data
    from g2nav_safe.sim.scenarios import describe_scenarios

    for name, desc in describe_scenarios():
        print(f"{name:16s} {desc}")
    stress = describe_scenarios(stress=True)[len(describe_scenarios()):]
    if stress:
        print("\nstress scenarios (not in the README table; g2nav-safe run --scenario NAME):")
        for name, desc in stress:
            print(f"{name:18s} {desc}")
    data = find_replay_data()
    if data.scenes:
        print(f"\nreplayed real crowds (g2nav-safe run --replay NAME), from {data.root}: "
              + ", ".join(sorted(data.scenes)))
    else:
        print(f"\nreplayed real crowds (g2nav-safe run --replay NAME): none: {data.problem}")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from g2nav_safe import bench

    check_count("--runs", args.runs, 1)
    check_output_path("--json", args.json)
    figs = bench.run_bench(runs=args.runs, quick=args.quick, progress=sys.stderr.isatty())
    print(bench.format_table(figs))
    episode = None
    if not args.no_episode:
        episode = bench.run_episode_bench(quick=args.quick, progress=sys.stderr.isatty())
        print(bench.format_episode(episode))
    missed = bench.missed_targets(figs, episode)
    write_json_file(args.json, {**bench.to_json(figs, episode), "missed_targets": missed})
    print(f"results written to {args.json}")
    if not missed:
        print("every target met")
        return 0
    print(f"{len(missed)} target{'s' if len(missed) != 1 else ''} missed:")
    for line in missed:
        print(f"  {line}")
    if args.check:
        print(f"error: bench --check: {len(missed)} target{'s' if len(missed) != 1 else ''} missed: "
              + "; ".join(missed), file=sys.stderr)
        return 1
    return 0


def _cmd_table(args: argparse.Namespace) -> int:
    from g2nav_safe.sim import sweep

    check_count("--seeds", args.seeds, 1)
    check_count("--seed", args.seed, 0)
    if args.jobs is not None:
        check_count("--jobs", args.jobs, 1)
    check_output_path("--json", args.json)
    check_output_path("--out", args.out, (".md",))
    from g2nav_safe.config import StackSettings

    _perception_choice(args, StackSettings(), timing=False)  # an unknown detector: refused before the sweep
    socials = _social_names(args.social)
    from g2nav_safe.social.registry import make_backend

    for name in socials:  # an unknown backend or a missing extra: refused before the sweep
        make_backend(name, StackSettings(), field="--social")
    rows = sweep.default_rows(args.perception, args.detector, social=socials or (None,))
    if args.scenario:
        known = {r.scenario for r in rows}
        for name in args.scenario:
            if name not in known:
                raise ConfigError("--scenario", name, "one of " + ", ".join(sorted(known)))
        rows = [r for r in rows if r.scenario in args.scenario]
    if args.readme and args.scenario:
        raise ConfigError("--readme", args.readme, "no --scenario (the README's table holds every row)")
    seeds = range(args.seed, args.seed + args.seeds)
    results = sweep.run_sweep(rows, seeds, jobs=args.jobs, progress=not args.quiet, label="table")
    table = sweep.markdown_table(results)
    caption = sweep.caption(seeds, args.perception, args.detector, socials)
    print(caption + "\n\n" + table)
    if args.out:
        Path(args.out).write_text(caption + "\n\n" + table + "\n")
        print(f"table written to {args.out}")
    if args.json:
        write_json_file(args.json, sweep.to_json(results, list(seeds)))
        print(f"episodes written to {args.json}")
    if args.readme:
        sweep.update_readme(args.readme, table, caption)
        print(f"table replaced in {args.readme}")
    return 0


def _cmd_audit(args: argparse.Namespace) -> int:
    from g2nav_safe.errors import InputError
    from guards.audit import anchor_path, check_audit_file, format_summary, load_key, summarise_log
    from guards.audit.verify import iter_records, verify_log

    if not args.verify:
        for option in ("key_file", "anchor"):
            if getattr(args, option):
                raise ConfigError(f"--{option.replace('_', '-')}", getattr(args, option), "--verify as well")
    if args.anchor and not os.path.lexists(args.anchor):
        raise InputError("--anchor", "an existing anchor file", f"{args.anchor}: no such file")
    anchor = args.anchor or anchor_path(args.file)
    has_anchor = bool(args.anchor) or anchor.exists()
    # missing, empty (without an anchor), a device, or not an audit log at all: one line, exit 2
    check_audit_file(args.file, allow_empty=args.verify and has_anchor)
    if args.verify:
        key = load_key(args.key_file, field="--key-file")
        if key is None:
            first = next((rec for rec, _ in iter_records(args.file) if rec is not None), None)
            if first is not None and "mac" in first:
                raise InputError("--key-file", "the key the log was written with",
                                 f"the log is keyed (key id {str(first.get('key_id'))[:20]})")
        rep = verify_log(args.file, key, anchor if has_anchor else False)
        if rep.unreadable:
            raise InputError(f"audit log {args.file}", "a readable file", rep.why)
        print(rep.summary())
        return 0 if rep.ok else 1
    print(format_summary(summarise_log(args.file)))
    return 0


def _cmd_config(args: argparse.Namespace) -> int:
    import yaml

    from g2nav_safe.config import load_settings, to_mapping

    settings = load_settings(args.config)  # structure, ranges, and the names (asked of the registries)
    if args.check:
        print(f"settings OK: {args.config or 'the embedded defaults'}")
        return 0
    print(yaml.safe_dump(to_mapping(settings), sort_keys=False), end="")
    return 0


def _cmd_perception_check(args: argparse.Namespace) -> int:
    from g2nav_safe.config import load_settings
    from g2nav_safe.perception import datasets
    from g2nav_safe.perception.check import format_report, registration_check

    check_output_path("--json", args.json)
    settings = load_settings(args.config, check_names=False)
    if args.kitti:
        root = datasets.kitti_root(args.kitti)
        ids = datasets.kitti_frame_ids(root)
        samples: Any = datasets.load_kitti(root, ids)
        total = len(ids)
    else:
        total = datasets.nuscenes_frame_count(args.nuscenes)
        samples = datasets.load_nuscenes(args.nuscenes, args.camera)
    report = registration_check(samples, settings, lidar=not args.no_detectors, hog=not args.no_detectors,
                                progress=sys.stderr.isatty(), total=total)
    print(format_report(report))
    if args.json:
        write_json_file(args.json, report.to_json())
        print(f"results written to {args.json}")
    return 0


#: the spacing of the images a vlm-check request sends [s] (the newest at --at-s)
VLM_CHECK_IMAGE_SPACING_S = 0.5


def vlm_check_request(scenario: Any, settings: Any, *, seed: int = 0, at_s: float = 2.0) -> Any:
    """The social request ``vlm-check`` sends: ``scenario`` simulated with the robot standing still until
    ``at_s``, its rendered camera images (the last ``social.history_images``, 0.5 s apart), the
    ground-truth tracks seen by the LiDAR with their camera boxes, the label image and the goal.

    The boxes and the request are the closed loop's (:func:`g2nav_safe.sim.social_loop.with_owner_boxes`,
    :func:`~g2nav_safe.sim.social_loop.social_request`): each track gets its own person shape's box (a
    carrier never its bag's), at every image's time."""
    import numpy as np

    from g2nav_safe.geometry import to_robot_frame
    from g2nav_safe.perception.ground_truth import GroundTruthPerception
    from g2nav_safe.sim.camera_image import render_camera
    from g2nav_safe.sim.runner import RunOptions, Simulation, camera_spec_from_settings
    from g2nav_safe.sim.social_loop import RENDER_SCALE, social_request, with_owner_boxes
    from g2nav_safe.types import Twist2D

    spec = camera_spec_from_settings(settings.perception.camera)
    sim = Simulation(scenario, settings, RunOptions(seed=seed, camera=spec))
    perception = GroundTruthPerception(settings, rng=sim.track_rng)
    n = max(1, settings.social.history_images)
    times = sorted({max(0.0, round(at_s - k * VLM_CHECK_IMAGE_SPACING_S, 6)) for k in range(n)})
    dt = 1.0 / settings.control_rate_hz
    images: list[tuple[float, Any]] = []
    history: dict[int, list[tuple[float, Any]]] = {}
    shot = perceived = None
    for t in times:
        while sim.time_s < t - 1e-9:
            sim.advance(Twist2D(0.0, 0.0), min(dt, t - sim.time_s))
        frame = sim.sense()
        perceived = with_owner_boxes(perception.perceive(frame), frame.truth)
        for o in perceived.objects:
            if o.box_xyxy is not None:
                history.setdefault(int(o.object_id), []).append((sim.time_s, o.box_xyxy))
        shot = render_camera(scenario.world, sim.robot.pose, sim.shapes, spec, scale=RENDER_SCALE,
                             stamp_s=sim.time_s)
        images.append((sim.time_s, shot.rgb))
    goal = to_robot_frame(sim.robot.pose, np.asarray(scenario.goal_xy, dtype=float))
    return social_request(sim.time_s, perceived.objects, history, images=images,  # type: ignore[union-attr]
                          robot_velocity=np.zeros(2), goal=goal, camera=spec.model(),
                          labels=shot.labels, label_names=tuple(shot.names))  # type: ignore[union-attr]


def format_vlm_check(request: Any, reply: Any) -> str:
    """``vlm-check``'s report: per object of the request what the reply says (or that it keeps the default),
    the ground labels, the latency and what was rejected."""
    from g2nav_safe.social.types import DEFAULT_SCORE

    def yes(flag: bool) -> str:
        return "yes" if flag else "NO"

    lines = [f"{'id':>5}  {'label':<10} {'range_m':>7}  {'score':>5}  relevant  depth_ok  heading_ok  reason"]
    for obj in request.objects:
        rng = float((obj.position[0] ** 2 + obj.position[1] ** 2) ** 0.5)
        head = f"{obj.object_id:>5}  {obj.label[:10]:<10} {rng:7.1f}"
        a = reply.assessments.get(int(obj.object_id))
        if a is None:
            lines.append(f"{head}  {'-':>5}  (not in the reply: keeps its score, {DEFAULT_SCORE:g} if new)")
        else:
            lines.append(f"{head}  {a.score:5.1f}  {yes(a.relevant):<8}  {yes(a.depth_ok):<8}  "
                         f"{yes(a.heading_ok):<10}  {_one_line(a.reason)[:60]}")
    lines.append(f"traversable: {', '.join(reply.traversable_labels) or '-'}; "
                 f"non-traversable: {', '.join(reply.non_traversable_labels) or '-'}")
    lines.append(f"rejected: {len(reply.rejected)}" + "".join(f"\n  {r.what}: {r.why}" for r in reply.rejected))
    return "\n".join(lines)


def _cmd_vlm_check(args: argparse.Namespace) -> int:
    import dataclasses

    from g2nav_safe.config import load_settings
    from g2nav_safe.sim.scenarios import build_scenario
    from g2nav_safe.social.registry import make_backend

    check_count("--seed", args.seed, 0)
    if not math.isfinite(args.at_s) or not 0.0 <= args.at_s <= 60.0:
        raise ConfigError("--at-s", args.at_s, "a time in [0, 60] [s]")
    check_output_path("--json", args.json)
    settings = load_settings(args.config, check_names=False)
    if not args.vlm_model:
        raise ConfigError("--vlm-model", args.vlm_model, "the model's name on the server")
    server = dataclasses.replace(settings.social.server, base_url=args.vlm_url, model=args.vlm_model)
    settings = dataclasses.replace(settings, social=dataclasses.replace(settings.social, backend=args.backend,
                                                                        server=server))
    scenario = build_scenario(args.scenario, seed=args.seed)
    backend = make_backend(args.backend, settings, field="--backend")  # a missing extra: refused here
    request = vlm_check_request(scenario, settings, seed=args.seed, at_s=args.at_s)
    print(f"{scenario.name} (seed {args.seed}) at t = {request.stamp_s:g} s: {len(request.objects)} objects, "
          f"{len(request.images)} images -> {args.backend} {args.vlm_model} at {args.vlm_url}")
    reply = backend.assess(request)  # type: ignore[union-attr]
    if reply.ok:
        print(f"reply parsed in {reply.latency_s:.2f} s")
        print(format_vlm_check(request, reply))
    else:
        print(f"call failed after {reply.latency_s:.2f} s: {reply.error}")
    if args.json:
        write_json_file(args.json, {
            "scenario": scenario.name, "seed": args.seed, "t_s": request.stamp_s, "backend": args.backend,
            "model": args.vlm_model, "url": args.vlm_url, "ok": reply.ok, "error": reply.error,
            "latency_s": reply.latency_s, "objects": [int(o.object_id) for o in request.objects],
            "assessments": [dataclasses.asdict(a) for a in reply.assessments.values()],
            "traversable": list(reply.traversable_labels), "non_traversable": list(reply.non_traversable_labels),
            "rejected": [dataclasses.asdict(r) for r in reply.rejected], "raw_text": reply.raw_text})
        print(f"reply written to {args.json}")
    return 0 if reply.ok else 1


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Keeps the description's paragraphs; every option's help ends with its default.

    A help text that already says ``default`` is left alone (for defaults that are not a
    plain value: ``(default: settings)``); a flag gets ``(default: off)``, any other
    option ``(default: VALUE)``.
    """

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if not action.option_strings or action.default is argparse.SUPPRESS or "default" in text:
            return text
        if action.nargs == 0:
            return f"{text} (default: off)"
        return f"{text} (default: %(default)s)"


def package_version() -> str:
    """The installed distribution's version; the source's ``__version__`` if it is not installed."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("g2nav-safe")
    except PackageNotFoundError:
        from g2nav_safe import __version__

        return __version__


def _planner_names() -> list[str]:
    """The planner registry's names (``--planner`` choices)."""
    from planners import known_planners

    return known_planners()


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="g2nav-safe", description=DESCRIPTION, epilog=EPILOG,
                                formatter_class=HelpFormatter)
    verbose_help = "log stage transitions, and print the traceback of an unexpected error"
    p.add_argument("-v", "--verbose", action="store_true", help=verbose_help)
    p.add_argument("--version", action="version", version=f"%(prog)s {package_version()}",
                   help="print the version and exit")
    # -v also after the sub-command; SUPPRESS keeps a -v given before it
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("-v", "--verbose", action="store_true", default=argparse.SUPPRESS,
                        help=f"{verbose_help} (default: off)")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND",
                           title="commands (g2nav-safe COMMAND -h for its options)")

    def command(name: str, text: str) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=text, description=text, parents=[common], formatter_class=HelpFormatter)

    r = command("run", "one closed-loop episode of a scenario in the simulator (the main job)")
    r.add_argument("--scenario", default="crossing", help="scenario name (see `g2nav-safe scenarios`)")
    r.add_argument("--scenario-file", metavar="FILE",
                   help="a scenario YAML file instead of a named one (default: none, use --scenario)")
    r.add_argument("--replay", metavar="SCENE",
                   help="replayed ETH/UCY crowd (e.g. ucy_zara01) instead of a scenario (default: none)")
    r.add_argument("--planner", choices=_planner_names(),
                   help="planner (default: the settings' planner.name, casadi)")
    r.add_argument("--guards", help="reflex+cbf | reflex | cbf | none (or comma-separated); the input "
                                    "check always runs first and cbf last; reflex brings the blind_zone "
                                    "stage with it "
                                    "(default: the settings' guards.stages, input + reflex + blind_zone)")
    r.add_argument("--seed", type=int, default=0, help="seed of the scenario and the sensors, an integer >= 0")
    r.add_argument("--seeds", type=int, default=1, help="run this many seeds from --seed on and aggregate")
    r.add_argument("--config", metavar="FILE", help="YAML settings file (default: the embedded defaults)")
    r.add_argument("--json", metavar="FILE", help="write the metrics as JSON (default: not written)")
    r.add_argument("--audit", metavar="FILE", help="write the audit log, JSON lines, and its anchor FILE.anchor "
                                                   "(default: not written)")
    r.add_argument("--audit-key-file", metavar="K",
                   help="seal the audit log with HMAC-SHA256 under the secret key in K (mode 0600; "
                        "default: $G2NAV_AUDIT_KEY if set, else unkeyed)")
    r.add_argument("--render", metavar="FILE",
                   help="draw a top-down picture (FILE.png) or an animation (FILE.gif) (default: none)")
    r.add_argument("--snapshot-s", type=float, metavar="S",
                   help="time of the costmap in the picture [s] (default: the first intervention)")
    r.add_argument("--length-m", type=float, metavar="M",
                   help="corridor length [m], 10 to 150 (corridor only; default: the scenario's, 60)")
    r.add_argument("--pedestrians", type=int, metavar="N",
                   help="number of people (corridor only; default: the scenario's, 50)")
    r.add_argument("--plan-rate-hz", type=float, metavar="R",
                   help="run the planning stage at R Hz; the guarded follow stage still runs every LiDAR "
                        "frame (default: plan every cycle)")
    r.add_argument("--plan-latency-s", type=float, default=0.0, metavar="L",
                   help="each plan reaches the follow stage L s after its data, in simulated time (default: 0)")
    r.add_argument("--plan-max-age-s", type=float, metavar="A",
                   help="follow plans up to A s old, then brake (stale_plan) (default: the settings' "
                        "planner.max_plan_age_s, 0.5)")
    from g2nav_safe.perception import available_perception
    from g2nav_safe.sim.runner import DEFAULT_PERCEPTION, RUN_PERCEPTION

    def perception_flags(parser: argparse.ArgumentParser, timing: bool = True,
                         default: str = DEFAULT_PERCEPTION) -> None:
        parser.add_argument("--perception", choices=available_perception(),
                            default=None if default == DEFAULT_PERCEPTION else default,
                            help="what turns each sensor frame into tracks, the registered cloud and the ground "
                                 "mask: stack (detection, depth registration, tracking; the perception extra) or "
                                 f"the simulator's ground-truth (default: {default})")
        parser.add_argument("--detector", metavar="NAME",
                            help="the stack perception's detector: sim (the simulated camera's boxes), lidar, "
                                 "hog, ... (default: the settings' perception.detector, sim)")
        if timing:
            parser.add_argument("--perception-rate-hz", type=float, metavar="R",
                                help="run perception at R Hz; the frames between carry its tracks forward and "
                                     "the guards still run every LiDAR frame (default: every frame)")
            parser.add_argument("--perception-latency-s", type=float, default=0.0, metavar="L",
                                help="each perception result is used L s after its frame, in simulated time "
                                     "(default: 0)")

    perception_flags(r, default=RUN_PERCEPTION)
    from g2nav_safe.sim.runner import RUN_SOCIAL
    from g2nav_safe.social.registry import known_backends

    r.add_argument("--social", choices=known_backends(), default=RUN_SOCIAL,
                   help="the social-context stage: embedded (the geometric reasoner), openai (an OpenAI-compatible "
                        "model server), ollama (the native Ollama API) or none (every object keeps the default "
                        "score 3); with a backend the camera's rendered labels give the traversable mask")
    r.add_argument("--vlm-url", metavar="URL",
                   help="the model server's base URL for --social openai|ollama (default: the settings' "
                        "social.server.base_url)")
    r.add_argument("--vlm-model", metavar="NAME",
                   help="the model's name on the server (default: the settings' social.server.model)")
    r.add_argument("--social-rate-hz", type=float, metavar="R",
                   help="social requests per second of simulated time (default: the settings' social.rate_hz)")
    r.add_argument("--social-latency-s", type=float, metavar="L",
                   help="each social reply arrives L s after its request, in simulated time (default: the "
                        "backend's nominal latency: 0 for embedded, 1.5 for the model servers)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=_cmd_run)

    ce = command("certify", "property tests, z3 proofs and a guard-efficacy sweep -> a report")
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
    perception_flags(ce, timing=False)
    from g2nav_safe.sim.runner import DEFAULT_SOCIAL

    ce.add_argument("--social", choices=known_backends(), default=DEFAULT_SOCIAL,
                    help="the social-context stage every sweep episode runs with (embedded, openai, ollama or "
                         "none); the report names it: a backend must not weaken a guard "
                         f"(default: {DEFAULT_SOCIAL})")
    ce.set_defaults(func=_cmd_certify)

    sc = command("scenarios", "list the scenarios (and the replayable ETH/UCY scenes)")
    sc.set_defaults(func=_cmd_scenarios)

    b = command("bench", "measure the speed targets")
    b.add_argument("--runs", type=int, default=200, help="timed batches per figure")
    b.add_argument("--quick", action="store_true", help="5 batches per figure and a 15 s episode "
                                                        "(a smoke check, not a measurement)")
    b.add_argument("--json", metavar="FILE", default="bench.json", help="where to write the results")
    b.add_argument("--no-episode", action="store_true", help="skip the closed-loop corridor episode")
    b.add_argument("--check", action="store_true",
                   help="exit 1 if a target is missed (without it, misses are only reported)")
    b.set_defaults(func=_cmd_bench)

    t = command("table", "every scenario over many seeds: success and collision rates -> the README's table")
    t.add_argument("--seeds", type=int, default=20, help="seeds per row (default: 20)")
    t.add_argument("--seed", type=int, default=0, help="first seed (default: 0)")
    t.add_argument("--jobs", type=int, help="parallel episodes (default: the CPU count)")
    t.add_argument("--scenario", action="append", metavar="NAME",
                   help="only this scenario's rows (repeatable; default: every row)")
    t.add_argument("--out", metavar="FILE.md", help="write the table as Markdown (default: not written)")
    t.add_argument("--json", metavar="FILE", help="write every episode's metrics and each row's summary "
                                                  "(default: not written)")
    t.add_argument("--readme", metavar="FILE", help="replace the table between the scenario-table markers "
                                                    "of this Markdown file, e.g. README.md (default: not written)")
    t.add_argument("--quiet", action="store_true", help="no progress (default: a bar on a terminal, "
                                                        "else a line every tenth of the episodes)")
    perception_flags(t, timing=False)
    t.add_argument("--social", metavar="NAMES",
                   help="social-context backends, comma-separated (e.g. none,embedded): each scenario's rows "
                        "once per backend, a social column in the table (default: none, no column)")
    t.set_defaults(func=_cmd_table)

    a = command("audit", "summarise or verify an audit log")
    a.add_argument("file", metavar="FILE", help="the audit log (JSON lines, as run --audit writes it)")
    a.add_argument("--verify", action="store_true",
                   help="check the hash chain (and the anchor FILE.anchor if present); exit 1 if it is broken")
    a.add_argument("--key-file", metavar="K",
                   help="with --verify: check the HMAC of every record with the key in K "
                        "(default: $G2NAV_AUDIT_KEY if set)")
    a.add_argument("--anchor", metavar="A", help="with --verify: the anchor file (default: FILE.anchor if present)")
    a.set_defaults(func=_cmd_audit)

    c = command("config", "print the settings (defaults, or a file merged over them)")
    c.add_argument("--config", metavar="FILE", help="YAML settings file (default: the embedded defaults)")
    c.add_argument("--check", action="store_true",
                   help="only validate (ranges, and the guard and planner names against their registries); "
                        "print one line")
    c.set_defaults(func=_cmd_config)

    pc = command("perception-check", "register the labelled 2D boxes of KITTI or nuScenes frames in their "
                                     "LiDAR cloud and print the error to the labelled 3D centres per label "
                                     "(checks a calibration)")
    where = pc.add_mutually_exclusive_group(required=True)
    where.add_argument("--kitti", metavar="DIR", help="a KITTI object folder (DIR/training/{image_2,velodyne,"
                                                      "calib,label_2}, or the training folder itself) (no default: "
                                                      "--kitti or --nuscenes is required)")
    where.add_argument("--nuscenes", metavar="DIR", help="a folder holding info.derived.json (the mmdetection3d "
                                                         "info file as JSON) and the files it names (no default: "
                                                         "--kitti or --nuscenes is required)")
    pc.add_argument("--camera", default="CAM_FRONT", help="with --nuscenes: the camera whose 2D boxes are registered")
    pc.add_argument("--config", metavar="FILE", help="YAML settings file (default: the embedded defaults)")
    pc.add_argument("--json", metavar="FILE", help="write the statistics as JSON (default: not written)")
    pc.add_argument("--no-detectors", action="store_true",
                    help="only the registration check (skip the lidar and hog detectors)")
    pc.set_defaults(func=_cmd_perception_check)

    vc = command("vlm-check", "send one rendered scene of a scenario to a vision-language model server and print "
                              "the parsed reply per object, the latency and what was rejected (exit 1 if the "
                              "call failed)")
    vc.add_argument("--vlm-url", required=True, metavar="URL",
                    help="the server's base URL: OpenAI-compatible http://HOST:8000/v1, Ollama http://HOST:11434 "
                         "(no default: required)")
    vc.add_argument("--vlm-model", required=True, metavar="NAME",
                    help="the model's name on the server (no default: required)")
    vc.add_argument("--backend", choices=("openai", "ollama"), default="openai",
                    help="the server's API: openai (chat completions) or ollama (native /api/chat)")
    vc.add_argument("--scenario", default="crossing", help="scenario name (see `g2nav-safe scenarios`)")
    vc.add_argument("--seed", type=int, default=0, help="seed of the scenario and the sensors, an integer >= 0")
    vc.add_argument("--at-s", type=float, default=2.0, metavar="S",
                    help="the scene after the robot has stood S seconds (0 to 60; the images are 0.5 s apart)")
    vc.add_argument("--config", metavar="FILE", help="YAML settings file: social.server's key variable, timeout "
                                                     "and retries, social's prompt (default: the embedded defaults)")
    vc.add_argument("--json", metavar="FILE", help="write the reply as JSON (default: not written)")
    vc.set_defaults(func=_cmd_vlm_check)
    return p


def retired_command(argv: Sequence[str]) -> str | None:
    """The one-line notice if the sub-command in ``argv`` was retired, else ``None``."""
    for token in argv:
        if not token.startswith("-"):  # the first word that is not an option is the sub-command
            return RETIRED_COMMANDS.get(token)
    return None


def _one_line(text: str) -> str:
    return "; ".join(line.strip() for line in str(text).strip().splitlines() if line.strip())


def _silence(stream: Any) -> None:
    """Point ``stream``'s file descriptor at /dev/null (the Python docs' recipe for EPIPE)."""
    try:
        fd = stream.fileno()
    except (AttributeError, OSError, ValueError):  # not a real file (e.g. captured in tests)
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, fd)
    os.close(devnull)


class _PipeSafeStdout:
    """``sys.stdout`` that survives its reader going away (``| head``).

    The first write or flush that fails with EPIPE points the stream at /dev/null and
    sets :attr:`reader_gone`; the command carries on (its files are still written: the
    report only has no reader), and :func:`main` exits 141 at the end instead of a
    ``BrokenPipeError`` traceback here or in the interpreter's flush at exit.
    """

    def __init__(self, stream: Any) -> None:
        self.stream = stream
        self.reader_gone = False

    def _gone(self) -> None:
        self.reader_gone = True
        _silence(self.stream)

    def write(self, text: str) -> int:
        try:
            return self.stream.write(text)
        except BrokenPipeError:
            self._gone()
            return len(text)

    def flush(self) -> None:
        try:
            self.stream.flush()
        except BrokenPipeError:
            self._gone()

    def __getattr__(self, name: str) -> Any:
        return getattr(self.stream, name)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command; returns the exit status (see the module docstring).

    Errors end in one ``error: ...`` line on stderr and status 2: a
    :class:`~g2nav_safe.errors.G2NavError` or a missing file as its message, anything
    else as ``error: <type>: <message>`` with a hint that ``-v`` prints the traceback.
    Ctrl-C ends with one line and 130. If stdout's reader goes away (``| head``), the
    rest of the output is dropped quietly, the command finishes its work (files), and
    the status is 141 (= 128 + SIGPIPE, what a Unix tool killed by SIGPIPE gives), or
    the command's own status if that is not 0.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    verbose = False
    stdout = _PipeSafeStdout(sys.stdout)
    sys.stdout = stdout
    try:
        notice = retired_command(argv)
        if notice is not None:
            print(f"error: {notice}", file=sys.stderr)
            return 2
        args = build_parser().parse_args(argv)
        verbose = bool(getattr(args, "verbose", False))
        logging.basicConfig(level=logging.INFO if verbose else logging.WARNING,
                            format="%(levelname)s %(name)s: %(message)s")
        status = int(args.func(args))
        stdout.flush()  # a closed pipe shows here, not in the interpreter's flush at exit
        return status if status != 0 or not stdout.reader_gone else 141
    except BrokenPipeError:  # e.g. a library writing to sys.__stdout__ directly
        _silence(stdout.stream)
        return 141
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except (G2NavError, FileNotFoundError) as exc:
        if verbose:
            traceback.print_exc()
        print(f"error: {_one_line(str(exc))}", file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - the last line of defence: one line, not a traceback
        if verbose:
            traceback.print_exc()
            hint = ""
        else:
            hint = " (rerun with -v for the traceback)"
        print(f"error: {type(exc).__name__}: {_one_line(str(exc))}{hint}", file=sys.stderr)
        return 2
    finally:
        sys.stdout = stdout.stream


if __name__ == "__main__":
    sys.exit(main())
