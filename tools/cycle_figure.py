"""Draw docs/cycle.png: the planning stage at its own rate and latency against the follow stage.

The timeline is computed by the simulator's own ``PlanSchedule`` and the stack's
``Latest`` mailbox, not drawn by hand: which plan each follow step uses and how old it is.

    python tools/cycle_figure.py [--rate-hz 2] [--latency-s 0.5] [--out docs/cycle.png]
"""

from __future__ import annotations

import argparse
from types import SimpleNamespace

import numpy as np

from g2nav_safe.sim.runner import PlanSchedule
from g2nav_safe.stack.stamped import Latest, Stamped


class _Timeline:
    """Stands in for the control stack under :class:`PlanSchedule`: records plans and what each follow uses."""

    def __init__(self) -> None:
        self.plans: Latest[int] = Latest()
        self.starts: list[tuple[float, float]] = []
        self.follows: list[tuple[float, float | None]] = []

    def plan(self, inp: SimpleNamespace, latency_s: float = 0.0) -> None:
        self.plans.offer(Stamped(len(self.starts), inp.time_s, inp.time_s + latency_s))
        self.starts.append((inp.time_s, inp.time_s + latency_s))

    def follow(self, inp: SimpleNamespace) -> None:
        newest = self.plans.newest(inp.time_s)
        self.follows.append((inp.time_s, None if newest is None else newest.age_s(inp.time_s)))


def timeline(rate_hz: float, latency_s: float, dt_s: float, until_s: float
             ) -> tuple[list[tuple[float, float]], list[tuple[float, float | None]]]:
    """(plan start, arrival) per plan, and (follow time, age of the plan used or None) per follow step."""
    stack, schedule = _Timeline(), PlanSchedule(rate_hz, latency_s)
    for k in range(round(until_s / dt_s) + 1):
        schedule.step(stack, SimpleNamespace(time_s=k * dt_s))  # type: ignore[arg-type]
    return stack.starts, stack.follows


def draw(rate_hz: float, latency_s: float, max_age_s: float, out: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dt = 0.1
    starts, follows = timeline(rate_hz, latency_s, dt, 3.0)
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(9, 4.4), sharex=True,
                                  gridspec_kw={"height_ratios": [1.3, 1]}, constrained_layout=True)
    colours = plt.get_cmap("tab10")
    for i, (t0, t1) in enumerate(starts):
        c = colours(i % 10)
        ax.barh(2, t1 - t0 if t1 > t0 else 0.02, left=t0, height=0.5, color=c, alpha=0.55)
        ax.annotate("", xy=(t1, 1.15), xytext=(t1, 1.75), arrowprops={"arrowstyle": "->", "color": c})
        ax.text(t0 + 0.02, 2.0, f"plan {i}", va="center", fontsize=8)
    used: dict[float, int] = {}
    for t, age in follows:
        if age is None:
            ax.plot([t], [1], "x", color="0.4")
            continue
        idx = max(i for i, (t0, _) in enumerate(starts) if abs((t - age) - t0) < 1e-6)
        used[t] = idx
        ax.plot([t], [1], "o", color=colours(idx % 10), ms=6)
    ax.set_yticks([1, 2], ["follow stage\n(every LiDAR frame)", "planning stage"])
    ax.set_ylim(0.5, 2.6)
    ax.set_title(f"planning at {rate_hz:g} Hz, plans arrive {latency_s:g} s after their data; "
                 f"the follow stage runs at {1 / dt:g} Hz on the newest arrived plan", fontsize=9)
    ts = np.array([t for t, a in follows if a is not None])
    ages = np.array([a for _, a in follows if a is not None])
    ax2.step(ts, ages, where="post", color="k", label="age of the plan followed")
    ax2.axhline(max_age_s, color="tab:red", ls="--", label=f"planner.max_plan_age_s = {max_age_s:g} s")
    ax2.fill_between(ts, 0, 1, where=ages > max_age_s, step="post", color="tab:red", alpha=0.12,
                     transform=ax2.get_xaxis_transform(), label="BRAKE stale_plan")
    ax2.set_ylabel("plan age [s]")
    ax2.set_xlabel("time [s]")
    ax2.set_ylim(0, max(ages.max(), max_age_s) * 1.25)
    ax2.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate-hz", type=float, default=2.0)
    ap.add_argument("--latency-s", type=float, default=0.5)
    ap.add_argument("--max-age-s", type=float, default=1.2, help="the certify latency cases' plan age limit")
    ap.add_argument("--out", default="docs/cycle.png")
    a = ap.parse_args()
    draw(a.rate_hz, a.latency_s, a.max_age_s, a.out)


if __name__ == "__main__":
    main()
