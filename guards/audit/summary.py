"""Summarising an audit log: counts, intervention cycles and stretches, and a readable table."""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from guards.audit.records import NOT_GUARDS
from guards.audit.verify import iter_records

__all__ = ["AuditSummary", "Intervention", "format_summary", "summarise_log", "summarise_records"]


class Intervention(NamedTuple):
    """A stretch during which a guard did not PASS.

    Attributes:
        guard: the guard.
        start_s: time of its first non-PASS record [s].
        duration_s: until its next PASS state-change record, or the log's last record [s].
        reason: reason of the first record.
        closed: False if the log ended before the guard returned to PASS.
    """

    guard: str
    start_s: float
    duration_s: float
    reason: str
    closed: bool


@dataclass
class AuditSummary:
    """Counts and the longest intervention of an audit log.

    Attributes:
        records: every record (line) of the log: guard decisions, including the
            PASS records that mark a guard's return to PASS, and the planner's and
            pipeline's records (see :data:`NOT_GUARDS`).
        intervention_cycles: control cycles with at least one non-PASS record of a
            guard (not :data:`NOT_GUARDS`), i.e. cycles in which the guard chain or the
            CBF output filter did not PASS: the same count as the ``intervention_cycles``
            of ``g2nav-safe run``'s metrics for the episode the log was written by.
        stretches_by_guard: per guard, its intervention stretches: a stretch runs from
            a non-PASS record to the guard's next PASS state-change record.
        longest, longest_by_guard: the longest stretch, overall and per guard.
        runs: episodes in the log (a record earlier than the one before starts a new run).
    """

    records: int = 0
    bad_lines: int = 0
    by_guard: dict[str, int] = field(default_factory=dict)
    by_action: dict[str, int] = field(default_factory=dict)
    by_reason: dict[str, int] = field(default_factory=dict)
    first_time_s: float | None = None
    last_time_s: float | None = None
    longest: Intervention | None = None
    longest_by_guard: dict[str, Intervention] = field(default_factory=dict)
    stretches_by_guard: dict[str, int] = field(default_factory=dict)
    runs: int = 0
    intervention_cycles: int = 0


def _time(rec: Mapping[str, Any]) -> float | None:
    t = rec.get("time_s")
    return float(t) if isinstance(t, (int, float)) and not isinstance(t, bool) else None


def summarise_records(records: Iterable[Mapping[str, Any]], bad_lines: int = 0) -> AuditSummary:
    """Summarise sealed (or unsealed) records, in log order."""
    by_guard: Counter[str] = Counter()
    by_action: Counter[str] = Counter()
    by_reason: Counter[str] = Counter()
    n_interventions: Counter[str] = Counter()
    cycles: set[tuple[int, Any]] = set()
    open_: dict[str, tuple[float, str]] = {}
    longest: dict[str, Intervention] = {}
    first_t: float | None = None
    last_t: float | None = None
    prev_t: float | None = None
    n = 0
    runs = 0

    def close(guard: str, end_s: float, closed: bool) -> None:
        start, reason = open_.pop(guard)
        iv = Intervention(guard, start, max(0.0, end_s - start), reason, closed)
        if guard not in longest or iv.duration_s > longest[guard].duration_s:
            longest[guard] = iv

    for rec in records:
        n += 1
        guard, action, reason = str(rec.get("guard")), str(rec.get("action")), str(rec.get("reason"))
        by_guard[guard] += 1
        by_action[action] += 1
        by_reason[reason] += 1
        t = _time(rec)
        if t is None:
            continue
        if first_t is None:
            first_t = t
        last_t = t
        if prev_t is None or t < prev_t:  # time went back: a new run (e.g. the next demo episode)
            runs += 1
            for g in list(open_):
                close(g, prev_t if prev_t is not None else t, False)
        prev_t = t
        if action != "PASS":
            if guard not in NOT_GUARDS:
                cycles.add((runs, rec.get("cycle")))
            if guard not in open_:
                open_[guard] = (t, reason)
                n_interventions[guard] += 1
        elif rec.get("state_change") and guard in open_:
            close(guard, t, True)
    for guard in list(open_):
        close(guard, last_t if last_t is not None else open_[guard][0], False)
    best = max(longest.values(), key=lambda iv: iv.duration_s, default=None)
    return AuditSummary(records=n, bad_lines=bad_lines, by_guard=dict(by_guard), by_action=dict(by_action),
                        by_reason=dict(by_reason), first_time_s=first_t, last_time_s=last_t, longest=best,
                        longest_by_guard=longest, stretches_by_guard=dict(n_interventions), runs=runs,
                        intervention_cycles=len(cycles))


def summarise_log(path: str | os.PathLike[str]) -> AuditSummary:
    """Counts by guard, action and reason, intervention cycles, time span, and the longest stretch.

    An intervention stretch of a guard runs from a non-PASS record of that guard to its
    next PASS record marked ``state_change`` (or the log's last record, if it
    never returns to PASS). A record earlier than the one before it starts a
    new run (a log appended to by several episodes): interventions still open
    end at the last record of their run. ``first_time_s``/``last_time_s`` are
    the times of the first and last records in file order. Lines that are not JSON objects (binary data, a
    ``NaN`` literal, nesting too deep, a line too long) are skipped and counted in ``bad_lines``;
    use :func:`verify_log` for integrity.

    Raises:
        OSError: the file cannot be read.
    """
    bad = 0

    def records() -> Iterator[dict[str, Any]]:
        nonlocal bad
        for rec, _ in iter_records(path):
            if rec is None:
                bad += 1
            else:
                yield rec

    summary = summarise_records(records())
    summary.bad_lines = bad
    return summary


def _fmt_t(t: float | None) -> str:
    return "-" if t is None else f"{t:.3f}"


def format_summary(summary: AuditSummary) -> str:
    """A readable plain-text table of an :class:`AuditSummary`.

    ``records`` counts every line; ``intervention cycles`` the cycles in which a guard
    did not PASS (the run metrics' ``intervention_cycles``); per guard, its records
    and its intervention stretches (non-PASS until its next PASS state change).
    """
    out = [(f"records              {summary.records}  (every line: guard decisions incl. returns to PASS, "
            "planner and pipeline records)"),
           f"intervention cycles  {summary.intervention_cycles}  (control cycles in which a guard did not PASS)",
           f"time span [s]        {_fmt_t(summary.first_time_s)} .. {_fmt_t(summary.last_time_s)}"
           + (f" ({summary.runs} runs: time restarts)" if summary.runs > 1 else "")]
    if summary.bad_lines:
        out.append(f"unreadable lines     {summary.bad_lines}")
    out.append("")
    head = f"{'guard':12s} {'records':>8s} {'stretches':>9s} {'longest [s]':>12s} {'from [s]':>10s}  reason"
    out += [head, "-" * len(head)]
    for guard in sorted(summary.by_guard):
        iv = summary.longest_by_guard.get(guard)
        if iv is None:
            out.append(f"{guard:12s} {summary.by_guard[guard]:8d} {0:9d} {'-':>12s} {'-':>10s}  -")
        else:
            mark = "" if iv.closed else " (until end of log)"
            n_iv = summary.stretches_by_guard.get(guard, 0)
            out.append(f"{guard:12s} {summary.by_guard[guard]:8d} {n_iv:9d} "
                       f"{iv.duration_s:12.3f} {iv.start_s:10.3f}  {iv.reason}{mark}")
    out.append("(a stretch: from a guard's non-PASS record to its next PASS state change)")
    for title, counts in (("action", summary.by_action), ("reason", summary.by_reason)):
        out.append("")
        width = max([len(title)] + [len(k) for k in counts])
        out.append(f"{title:{width}s} {'records':>8s}")
        out.append("-" * (width + 9))
        for key, count in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])):
            out.append(f"{key:{width}s} {count:8d}")
    out.append("")
    iv = summary.longest
    if iv is None:
        out.append("longest intervention stretch: none")
    else:
        out.append(f"longest intervention stretch: {iv.guard} from {iv.start_s:.3f} s for {iv.duration_s:.3f} s "
                   f"({iv.reason}{'' if iv.closed else ', still active at the end of the log'})")
    return "\n".join(out)
