"""Scripted pedestrians: agents that follow their polyline exactly, evaluated for all of them at once.

Scripted agents move exactly along ``start -> waypoints[0] -> ... -> waypoints[-1]``
at their desired speed and feel no force; they still repel the others (the crowd
in :mod:`g2nav_safe.sim.crowd.social_force` counts them as sources). An agent
waits, visible, at its start until its ``start_time_s``, stands still for each of
its ``pauses``, and after its final waypoint a non-looping agent has arrived (the
crowd removes it). A looping agent repeats ``waypoints[-1] -> waypoints[0] -> ...``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.sim.crowd.specs import AgentSpec
from g2nav_safe.sim.shapes import FloatArray

__all__ = ["ScriptedPaths"]


class ScriptedPaths:
    """Polylines of the scripted agents, evaluated for all of them at once by arc length."""

    def __init__(self, specs: Sequence[AgentSpec]) -> None:
        polylines = []
        first_len = []
        for s in specs:
            pts = [s.start, *s.waypoints]
            if s.loop:
                pts += list(s.waypoints)  # a second pass holds the cycle wp[-1] -> wp[0] -> ... -> wp[-1]
            p = np.asarray(pts, dtype=np.float64)
            cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
            polylines.append((p, cum))
            first_len.append(cum[len(s.waypoints)])
        n_vertices = max(len(p) for p, _ in polylines)
        n = len(specs)
        self.vertices = np.zeros((n, n_vertices, 2))
        self.cum_m = np.zeros((n, n_vertices))
        for i, (p, cum) in enumerate(polylines):
            self.vertices[i, : len(p)] = p
            self.vertices[i, len(p):] = p[-1]
            self.cum_m[i, : len(p)] = cum
            self.cum_m[i, len(p):] = cum[-1]
        self.total_m = self.cum_m[:, -1].copy()
        self.first_m = np.asarray(first_len, dtype=np.float64)
        self.cycle_m = self.total_m - self.first_m
        self.loop = np.array([s.loop for s in specs], dtype=bool)
        self.speed_mps = np.array([s.desired_speed_mps for s in specs], dtype=np.float64)
        self.start_time_s = np.array([s.start_time_s for s in specs], dtype=np.float64)
        # pauses: arc length where each begins and its length, padded with zero-length pauses
        n_p = max((len(s.pauses) for s in specs), default=0)
        self.pause_at_m = np.zeros((n, n_p))
        self.pause_s = np.zeros((n, n_p))
        for i, s in enumerate(specs):
            for k, (idx, dur) in enumerate(s.pauses):
                self.pause_at_m[i, k] = polylines[i][1][idx + 1]
                self.pause_s[i, k] = dur

    def _walking_time(self, elapsed_s: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
        """Elapsed time minus the time spent standing at pauses so far [s], and who stands now."""
        if not self.pause_s.size:
            return elapsed_s, np.zeros(len(elapsed_s), dtype=bool)
        # pause k starts once the agent has walked to it and stood through the earlier ones
        reach = self.pause_at_m / self.speed_mps[:, None] + np.cumsum(self.pause_s, axis=1) - self.pause_s
        e = elapsed_s[:, None]
        stood = np.clip(e - reach, 0.0, self.pause_s).sum(axis=1)
        standing = ((e >= reach) & (e < reach + self.pause_s)).any(axis=1)
        return elapsed_s - stood, standing

    def evaluate(self, t_s: float) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
        """Positions [m], velocities [m/s] and "arrived" flags at time ``t_s`` [s]."""
        elapsed = np.maximum(t_s - self.start_time_s, 0.0)
        walking, standing = self._walking_time(elapsed)
        moving = (t_s >= self.start_time_s) & ~standing
        s = self.speed_mps * walking
        arrived = ~self.loop & (s >= self.total_m)
        wrap = self.loop & (s > self.first_m) & (self.cycle_m > 0.0)
        cycle = np.where(self.cycle_m > 0.0, self.cycle_m, 1.0)
        s = np.where(wrap, self.first_m + np.mod(s - self.first_m, cycle), np.minimum(s, self.total_m))
        n_vertices = self.cum_m.shape[1]
        j = np.clip((self.cum_m <= s[:, None]).sum(axis=1) - 1, 0, n_vertices - 2)
        rows = np.arange(len(s))
        a, b = self.vertices[rows, j], self.vertices[rows, j + 1]
        seg = b - a
        seg_len = self.cum_m[rows, j + 1] - self.cum_m[rows, j]
        safe = np.where(seg_len > 0.0, seg_len, 1.0)
        frac = np.where(seg_len > 0.0, (s - self.cum_m[rows, j]) / safe, 0.0)
        xy = a + frac[:, None] * seg
        direction = np.where((seg_len > 0.0)[:, None], seg / safe[:, None], 0.0)
        vel = direction * (self.speed_mps * (moving & ~arrived))[:, None]
        return xy, vel, arrived
