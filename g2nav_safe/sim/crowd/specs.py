"""What a simulated crowd is made of: agents, the bags they carry, the model's parameters, and the walls.

:class:`AgentSpec` describes one pedestrian (start, waypoints, speed, body, group,
scripted or force-driven, pauses, bag), :class:`BagSpec` a bag carried at its side,
:class:`SocialForceParams` the parameters of the social-force model
(:mod:`g2nav_safe.sim.crowd.social_force`), and :class:`WallGeometry` the static
geometry the crowd avoids (implemented by :class:`g2nav_safe.sim.world.World`).
"""

from __future__ import annotations

import math
import typing
from dataclasses import dataclass
from typing import Protocol

from g2nav_safe.config import _num, _Validated
from g2nav_safe.errors import ConfigError, InputError
from g2nav_safe.sim.checks import check_number, finite_pair
from g2nav_safe.sim.shapes import FloatArray

__all__ = ["AgentSpec", "BagSpec", "SocialForceParams", "WallGeometry"]


class WallGeometry(Protocol):
    """Static geometry the crowd avoids (implemented by :class:`g2nav_safe.sim.world.World`)."""

    def nearest_point(self, xy: FloatArray, z_band: tuple[float, float]) -> tuple[FloatArray, FloatArray]:
        """Nearest point on static geometry within ``z_band`` [m] for each of ``xy`` ``(N, 2)`` [m].

        Returns:
            ``(N, 2)`` nearest points [m] and ``(N,)`` distances [m] (``inf`` where there is none).
        """
        ...


@dataclass(frozen=True)
class BagSpec:
    """A bag carried at the agent's side; it swings while the carrier walks.

    The bag centre sits ``offset_m`` to the carrier's ``side``. With walking
    fraction ``q = min(1, |v| / v0)`` and phase ``phi = 2 pi swing_hz t + phi0``
    it moves ``q * swing_amplitude_m * sin(phi)`` forward/back along the heading
    and ``q * swing_amplitude_m * sin(phi)**2 / 2`` further out sideways (a
    pendulum's bob rises outward at both ends of its swing).

    Attributes:
        side: ``"left"`` or ``"right"`` of the walking direction.
        offset_m: lateral distance of the bag centre from the carrier's centre [m].
        radius_m: bag radius [m].
        z_m: height band ``(z_min, z_max)`` of the bag above the ground [m].
        swing_amplitude_m: forward/back swing amplitude at full walking speed [m].
        swing_hz: swing frequency [Hz].
    """

    side: str = "right"
    offset_m: float = 0.38
    radius_m: float = 0.15
    z_m: tuple[float, float] = (0.25, 0.75)
    swing_amplitude_m: float = 0.2
    swing_hz: float = 0.9

    def __post_init__(self) -> None:
        if self.side not in ("left", "right"):
            raise InputError("bag.side", "'left' or 'right'", repr(self.side))
        check_number(self.offset_m, "bag.offset_m", 0.0, 3.0)
        check_number(self.radius_m, "bag.radius_m", 0.0, 2.0, lo_open=True)
        z = finite_pair(self.z_m, "bag.z_m")
        if not 0.0 <= z[0] < z[1]:
            raise InputError("bag.z_m", "0 <= z_min < z_max", repr(self.z_m))
        object.__setattr__(self, "z_m", z)
        check_number(self.swing_amplitude_m, "bag.swing_amplitude_m", 0.0, 2.0)
        check_number(self.swing_hz, "bag.swing_hz", 0.0, 10.0)


@dataclass(frozen=True)
class AgentSpec:
    """One simulated pedestrian (odom frame).

    Attributes:
        start: start position ``(x, y)`` [m].
        waypoints: goals ``(x, y)`` [m] visited in order; the last one is the destination.
        desired_speed_mps: free walking speed ``v0`` [m/s].
        radius_m: body radius [m].
        height_m: body height [m] (the person's shape spans ``(0, height_m)``).
        reactive_to_robot: the agent feels the robot's repulsion.
        group: agents with the same group id stay together (cohesion force).
        scripted: the agent follows its polyline at exactly ``desired_speed_mps`` and feels
            no force (a person stepping out from behind a corner, a runner).
        start_time_s: the agent stands still at ``start`` until this time [s].
        loop: after the last waypoint walk the list again (needs at least two waypoints).
        bag: a bag carried at the agent's side, or ``None``.
        label: semantic label of the person's shape.
        pauses: scripted agents only: ``(waypoint index, seconds)`` pairs; the agent stands
            still that long on reaching that waypoint (a person who steps into the path and stops).
    """

    start: tuple[float, float]
    waypoints: tuple[tuple[float, float], ...]
    desired_speed_mps: float = 1.3
    radius_m: float = 0.25
    height_m: float = 1.75
    reactive_to_robot: bool = True
    group: int | None = None
    scripted: bool = False
    start_time_s: float = 0.0
    loop: bool = False
    bag: BagSpec | None = None
    label: str = "person"
    pauses: tuple[tuple[int, float], ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", finite_pair(self.start, "agent.start"))
        try:
            wps = tuple(self.waypoints)
        except TypeError:
            raise InputError("agent.waypoints", "a sequence of (x, y) pairs", repr(self.waypoints)) from None
        if not wps:
            raise InputError("agent.waypoints", "at least one waypoint", "got none")
        object.__setattr__(self, "waypoints",
                           tuple(finite_pair(w, f"agent.waypoints[{i}]") for i, w in enumerate(wps)))
        check_number(self.desired_speed_mps, "agent.desired_speed_mps", 0.0, 10.0, lo_open=True)
        check_number(self.radius_m, "agent.radius_m", 0.0, 2.0, lo_open=True)
        check_number(self.height_m, "agent.height_m", 0.0, 3.0, lo_open=True)
        check_number(self.start_time_s, "agent.start_time_s", 0.0, 1e9)
        if self.group is not None and (isinstance(self.group, bool) or not isinstance(self.group, int)):
            raise InputError("agent.group", "an integer or None", repr(self.group))
        if self.loop and len(self.waypoints) < 2:
            raise InputError("agent.waypoints", "at least two waypoints for a looping agent",
                             f"got {len(self.waypoints)}")
        if self.bag is not None and not isinstance(self.bag, BagSpec):
            raise InputError("agent.bag", "a BagSpec or None", type(self.bag).__name__)
        pauses = []
        for i, pause in enumerate(self.pauses):
            try:
                idx, dur = pause
            except (TypeError, ValueError):
                raise InputError(f"agent.pauses[{i}]", "a (waypoint index, seconds) pair", repr(pause)) from None
            # not at the destination: an agent leaves the scene on arriving there
            if isinstance(idx, bool) or not isinstance(idx, int) or not 0 <= idx < len(self.waypoints) - 1:
                raise InputError(f"agent.pauses[{i}]",
                                 f"a waypoint index in [0, {len(self.waypoints) - 2}] (not the destination)",
                                 repr(idx))
            pauses.append((idx, check_number(dur, f"agent.pauses[{i}]", 0.0, 1e6)))
        if pauses and (not self.scripted or self.loop):
            raise InputError("agent.pauses", "pauses only on a scripted agent that does not loop",
                             repr(self.pauses))
        object.__setattr__(self, "pauses", tuple(sorted(pauses)))


@dataclass(frozen=True)
class SocialForceParams(_Validated):
    """Parameters of the social-force model (equations in :mod:`g2nav_safe.sim.crowd.social_force`).

    Forces are per unit mass [m/s²]; stiffnesses are per unit mass [1/s²].
    """

    _section: typing.ClassVar[str] = "social_force"
    relaxation_time_s: float = _num(0.5, 0.05, 5.0, doc="tau: time to relax to the desired velocity (HM95)")
    agent_strength_mps2: float = _num(3.0, 0.0, 100.0, doc="A: agent-agent repulsion at contact")
    agent_range_m: float = _num(0.3, 0.01, 5.0, doc="B: decay length of the agent-agent repulsion")
    anisotropy: float = _num(0.35, 0.0, 1.0, doc="lambda: weight of interactions from behind (1 = isotropic)")
    evasion_strength: float = _num(0.8, 0.0, 5.0,
                                   doc="s: sideways evasion as a share of the repulsion strength")
    evasion_range_m: float = _num(1.0, 0.01, 5.0, doc="B_E: decay length of the evasion (longer than B)")
    evasion_bias: float = _num(0.15, 0.01, 1.0,
                               doc="beta: n.t offset making a dead-ahead meeting a pass on the right")
    contact_stiffness_per_s2: float = _num(
        80.0, 0.0, 300.0, doc="k: body contact force per metre of overlap (explicitly integrated: "
                              "keep sqrt(k) * max_substep_s < 2)")
    wall_strength_mps2: float = _num(6.0, 0.0, 100.0, doc="A_W: wall repulsion at contact")
    wall_range_m: float = _num(0.12, 0.01, 5.0, doc="B_W: decay length of the wall repulsion")
    wall_z_min_m: float = _num(0.1, -1.0, 3.0, doc="lowest height of static geometry that blocks walking")
    wall_z_max_m: float = _num(1.8, 0.0, 5.0, doc="highest height of static geometry that blocks walking")
    robot_strength_mps2: float = _num(4.0, 0.0, 100.0, doc="A_R: robot repulsion at contact")
    robot_range_m: float = _num(0.5, 0.01, 5.0, doc="B_R: decay length of the robot repulsion")
    robot_lookahead_s: float = _num(
        1.0, 0.0, 5.0, doc="the robot repels from where it is and from where it will be after this long "
                           "at its present velocity, each with A_R / 2")
    group_stiffness_per_s2: float = _num(1.5, 0.0, 50.0, doc="K_g: pull towards the group centroid")
    group_radius_m: float = _num(0.6, 0.0, 10.0, doc="rho_g: no pull within this distance of the centroid")
    wall_requery_margin_m: float = _num(
        0.6, 0.0, 10.0, doc="agents farther than this beyond their radius from every wall are not re-queried "
                            "until they could be nearer (walls exert < A_W exp(-margin / B_W) there)")
    max_speed_factor: float = _num(1.3, 1.0, 3.0, doc="f_max: speed cap as a multiple of v0")
    waypoint_tolerance_m: float = _num(0.4, 0.01, 5.0, doc="a waypoint counts as reached within this")
    max_substep_s: float = _num(0.05, 0.001, 0.2, doc="longest integration sub-step")
    start_noise_m: float = _num(0.02, 0.0, 1.0, doc="std of the start jitter drawn from the rng (if given)")

    def _check(self) -> None:
        if self.wall_z_max_m <= self.wall_z_min_m:
            raise ConfigError("social_force.wall_z_max_m", self.wall_z_max_m,
                              f"a number greater than social_force.wall_z_min_m ({self.wall_z_min_m})")
        if math.sqrt(self.contact_stiffness_per_s2) * self.max_substep_s >= 2.0:
            raise ConfigError("social_force.contact_stiffness_per_s2", self.contact_stiffness_per_s2,
                              f"a number below (2 / max_substep_s)^2 = {(2.0 / self.max_substep_s) ** 2:.1f}")
