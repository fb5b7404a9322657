"""Validated settings: one frozen dataclass per stage, loaded through one path.

Every numeric field declares its allowed range in its metadata; construction
validates all fields and raises :class:`~g2nav_safe.errors.ConfigError` naming
the field (dotted path) and the allowed range. :func:`from_mapping` is the one
way settings are read from YAML, the CLI, tests and the ROS node.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from g2nav_safe.errors import ConfigError
from g2nav_safe.types import RobotModel

T = TypeVar("T")

_INF = math.inf


def _num(default: float, lo: float = -_INF, hi: float = _INF, *, lo_open: bool = False,
         hi_open: bool = False, doc: str = "") -> Any:
    """A numeric field with an allowed interval (closed unless marked open)."""
    return field(default=default, metadata={"range": (lo, hi, lo_open, hi_open), "doc": doc})


def _int(default: int, lo: int, hi: int, doc: str = "") -> Any:
    return field(default=default, metadata={"range": (lo, hi, False, False), "int": True, "doc": doc})


def _choice(default: str, choices: tuple[str, ...], doc: str = "") -> Any:
    return field(default=default, metadata={"choices": choices, "doc": doc})


def _describe(lo: float, hi: float, lo_open: bool, hi_open: bool) -> str:
    left = "(" if lo_open else "["
    right = ")" if hi_open else "]"
    return f"a number in {left}{lo}, {hi}{right}"


class _Validated:
    """Mixin: validate every field against its metadata after construction."""

    _section: typing.ClassVar[str] = ""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            name = f"{self._section}.{f.name}" if self._section else f.name
            meta = f.metadata
            if "range" in meta:
                lo, hi, lo_open, hi_open = meta["range"]
                is_int = meta.get("int", False)
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise ConfigError(name, value, "an integer" if is_int else "a number")
                if isinstance(value, int) and abs(value) > 10 ** 18:  # float() would overflow
                    raise ConfigError(name, f"an integer of {len(str(abs(value)))} digits",
                                      _describe(lo, hi, lo_open, hi_open))
                if is_int and not float(value).is_integer():
                    raise ConfigError(name, value, f"an integer in [{lo}, {hi}]")
                if not math.isfinite(float(value)):
                    raise ConfigError(name, value, _describe(lo, hi, lo_open, hi_open))
                bad = (value < lo or value > hi or (lo_open and value == lo)
                       or (hi_open and value == hi))
                if bad:
                    raise ConfigError(name, value, _describe(lo, hi, lo_open, hi_open))
                object.__setattr__(self, f.name, int(value) if is_int else float(value))
            elif "choices" in meta and value not in meta["choices"]:
                raise ConfigError(name, value, "one of " + ", ".join(meta["choices"]))
        self._check()

    def _check(self) -> None:
        """Cross-field checks; override."""


@dataclass(frozen=True)
class RobotSettings(_Validated):
    """Kinematic limits and footprint of the base (defaults: Unitree Go2-W)."""

    _section: typing.ClassVar[str] = "robot"
    model: str = _choice("unicycle", tuple(m.value for m in RobotModel))
    max_speed_mps: float = _num(1.0, 0.0, 5.0, lo_open=True)
    max_reverse_mps: float = _num(0.0, 0.0, 5.0)
    max_angular_rps: float = _num(1.5, 0.0, 10.0, lo_open=True)
    max_accel_mps2: float = _num(1.0, 0.0, 20.0, lo_open=True)
    max_decel_mps2: float = _num(2.5, 0.0, 20.0, lo_open=True)
    max_angular_accel_rps2: float = _num(4.0, 0.0, 50.0, lo_open=True)
    footprint_radius_m: float = _num(0.35, 0.05, 3.0)


@dataclass(frozen=True)
class CostmapSettings(_Validated):
    """Costmap geometry and term weights (paper eq. 2-3).

    C = w_goal*C_goal + w_obs*C_obs + w_obj*C_obj + C_trav (+ C_reflex, injected
    by the reflex-zone guard). Bounds per term: C_goal in [0, 1], C_obs in [0, 1]
    (1 = lethal), C_obj in [score_min, score_max] = [-1, 5], C_trav in
    [0, trav_penalty], C_reflex in [0, reflex_cost_max].
    """

    _section: typing.ClassVar[str] = "costmap"
    size_m: float = _num(16.0, 2.0, 100.0)
    resolution_m: float = _num(0.1, 0.01, 1.0)
    w_goal: float = _num(10.0, 0.0, 100.0, doc="weight of the navigation-function goal term")
    w_obs: float = _num(10.0, 0.0, 1000.0, lo_open=True)
    w_obj: float = _num(1.0, 0.0, 100.0)
    min_height_m: float = _num(0.05, -5.0, 5.0)
    max_height_m: float = _num(1.8, -5.0, 10.0)
    inflation_radius_m: float = _num(0.8, 0.0, 10.0, doc="distance beyond the footprint over which C_obs decays")
    cost_scaling_per_m: float = _num(6.0, 0.0, 100.0, lo_open=True)
    sigma_side_m: float = _num(0.35, 0.05, 5.0)
    sigma_front_m: float = _num(0.45, 0.05, 5.0)
    sigma_front_gain_s: float = _num(0.6, 0.0, 10.0)
    sigma_side_gain_s: float = _num(0.1, 0.0, 10.0)
    lead_time_s: float = _num(0.4, 0.0, 5.0)
    leader_trail_s: float = _num(1.2, 0.0, 10.0)
    default_score: float = _num(3.0, -1.0, 5.0)
    score_min: float = _num(-1.0, -1.0, -1.0)
    score_max: float = _num(5.0, 5.0, 5.0)
    trav_penalty: float = _num(3.0, 0.0, 1000.0)
    trav_ramp_m: float = _num(0.5, 0.0, 10.0, lo_open=True)
    trav_margin_m: float = _num(0.3, 0.0, 5.0, doc="erode the traversable mask by this much, so the footprint "
                                "(not only the centre) stays on traversable ground")
    reflex_cost_max: float = _num(8.0, 0.0, 1000.0)
    reflex_radius_m: float = _num(0.4, 0.0, 5.0)
    goal_metric: str = _choice(
        "geodesic", ("geodesic", "euclidean"),
        doc="C_goal: path distance around lethal cells (a navigation function) or the straight-line distance")
    goal_coarse_factor: int = _int(
        0, 0, 64,
        doc="fine cells per coarse cell of the geodesic C_goal; 0 = auto (about 0.4 m, at most "
            "floor(footprint_radius / resolution) + 1 so a coarse cell fits inside a wall's lethal band)")

    def _check(self) -> None:
        if self.max_height_m <= self.min_height_m:
            raise ConfigError("costmap.max_height_m", self.max_height_m,
                              f"a number greater than costmap.min_height_m ({self.min_height_m})")
        cells = self.size_m / self.resolution_m
        if cells > 2000:
            raise ConfigError("costmap.size_m", self.size_m,
                              f"at most 2000 cells across at resolution {self.resolution_m} m")

    @property
    def cells(self) -> int:
        """Cells along each side of the square grid."""
        return round(self.size_m / self.resolution_m)


@dataclass(frozen=True)
class InputCheckSettings(_Validated):
    """Input-validity limits (``guards/input_check.py``): what every guard checks before it trusts its input.

    The input-check stage applies all of them; the reflex and CBF guards apply the ones
    they rely on (stamp ages, non-finite and missing points), so each is safe on its own.
    Timing rule: an age ``time_s - stamp_s`` outside ``[-max_age, max_age]`` is stale (a
    stamp from the future means the clocks disagree).
    """

    _section: typing.ClassVar[str] = "input_check"
    max_points_age_s: float = _num(0.3, 0.0, 10.0, lo_open=True,
                                   doc="a LiDAR cloud older than this STOPs with stale_points")
    max_odom_age_s: float = _num(0.3, 0.0, 10.0, lo_open=True,
                                 doc="odometry older than this STOPs with stale_odometry")
    max_perception_age_s: float = _num(
        0.3, 0.0, 10.0, lo_open=True,
        doc="a perception result (tracked objects, registered mask) older than this STOPs with "
            "stale_perception (checked when the input carries a perception stamp)")
    drop_nonfinite_points: bool = False  # drop (and count) non-finite LiDAR rows instead of STOPping
    min_frame_points: int = _int(1, 0, 1000000, doc="a LiDAR frame with fewer points is missing data (STOP "
                                 "NO_POINTS): a 3D LiDAR always sees the ground; 0 for a planar scanner in the open")
    max_frame_points: int = _int(
        100000, 1, 10000000,
        doc="a LiDAR frame with more points STOPs with input_too_large before any stage uses it (a Mid-360 "
            "gives about 20k per 0.1 s frame; a 100k-point cycle takes 0.05-0.1 s on 2 cores, 2M took 1 s)")
    max_objects: int = _int(400, 0, 1000000,
                            doc="more tracked objects than this STOP with input_too_large (each adds about "
                                "0.3 ms to a cycle; the simulator's scenarios have at most 400 agents)")

    def _check(self) -> None:
        if not isinstance(self.drop_nonfinite_points, bool):
            raise ConfigError("input_check.drop_nonfinite_points", self.drop_nonfinite_points, "true or false")


@dataclass(frozen=True)
class ReflexZoneSettings(_Validated):
    """Reflex-zone guard (paper appendix eq. 1) and its near-field region.

    The input limits it applies (stamp ages, non-finite points, minimum frame size) are
    in :class:`InputCheckSettings` (section ``input_check``).
    """

    _section: typing.ClassVar[str] = "reflex_zone"
    horizon_s: float = _num(1.5, 0.0, 10.0, lo_open=True)
    width_m: float = _num(0.8, 0.0, 5.0, lo_open=True)
    omega_eps: float = _num(0.05, 0.0, 1.0, lo_open=True)
    near_field_margin_m: float = _num(0.15, 0.0, 2.0)
    swept_clearance_m: float = _num(
        0.05, 0.0, 2.0,
        doc="an unregistered near-field point holds a motion only within this of the footprint the motion "
            "sweeps over the horizon (>= near_field_margin_m: every near-field point holds, as before)")
    self_filter_radius_m: float = _num(0.0, 0.0, 2.0, doc="points nearer than this are the robot's own body")
    known_object_margin_m: float = _num(0.2, 0.0, 2.0)
    mask_trust_margin_m: float = _num(
        0.5, 0.0, 5.0, doc="a point flagged in the registered mask counts as explained only within this gap of a "
                           "tracked object's disc (a mask flagging a wall where no object is must not hide it)")
    min_points: int = _int(3, 1, 10000)
    release_delay_s: float = _num(0.3, 0.0, 10.0)
    max_inject_points: int = _int(64, 1, 100000)
    predict_contacts: bool = True
    contact_margin_m: float = _num(0.05, 0.0, 2.0, doc="gap to a tracked object's predicted path counted as contact")

    def _check(self) -> None:
        if not isinstance(self.predict_contacts, bool):
            raise ConfigError("reflex_zone.predict_contacts", self.predict_contacts, "true or false")


#: settings that moved to another section: old dotted name -> new dotted name (a file that still
#: uses the old name is refused with a pointer to the new one)
MOVED_SETTINGS: dict[str, str] = {
    f"reflex_zone.{name}": f"input_check.{name}"
    for name in ("max_points_age_s", "max_odom_age_s", "drop_nonfinite_points", "min_frame_points")
}


@dataclass(frozen=True)
class GradientSettings(_Validated):
    """Gradient-descent baseline planner."""

    _section: typing.ClassVar[str] = "planner.gradient"
    step_gain: float = _num(1.0, 0.0, 100.0, lo_open=True)
    smoothing: float = _num(0.5, 0.0, 0.99, doc="weight of the previous direction")
    goal_weight: float = _num(0.2, 0.0, 100.0)


@dataclass(frozen=True)
class CasadiSettings(_Validated):
    """CasADi/Ipopt trajectory optimiser."""

    _section: typing.ClassVar[str] = "planner.casadi"
    w_map: float = _num(1.0, 0.0, 1000.0)
    w_smooth: float = _num(4.0, 0.0, 1000.0)
    w_goal: float = _num(0.0, 0.0, 1000.0, doc="extra straight-line goal pull; 0: the costmap's navigation function alone")
    w_heading: float = _num(2.0, 0.0, 1000.0)
    trust_region_m: float = _num(0.6, 0.01, 10.0)
    max_lateral_accel_mps2: float = _num(1.5, 0.01, 50.0)
    max_iter: int = _int(60, 1, 10000)
    sqp_iterations_cold: int = _int(4, 1, 50)
    sqp_iterations_warm: int = _int(1, 1, 50)
    tol: float = _num(1e-4, 1e-12, 1.0, lo_open=True)
    max_waypoint_cost: float = _num(0.0, 0.0, 1e6, doc="if > 0, a verified plan keeps every waypoint below this total cost; 0: off (lethal cells are always refused)")
    reseed_warm: bool = True  # compare each warm solve with the best cold seed (see planners/casadi_nlp.py)
    reseed_margin: float = _num(
        0.02, 0.0, 1000.0, doc="a re-seeded solve replaces the warm one only if its objective is lower by this much")


@dataclass(frozen=True)
class PlannerSettings(_Validated):
    """Planner choice, fallback order and horizon.

    The names (``name``, ``fallback``) are checked against the planner registry
    (``planners.known_planners``) when the stack is built or the settings are loaded,
    not here: this class checks structure only.
    """

    _section: typing.ClassVar[str] = "planner"
    name: str = field(default="casadi", metadata={"doc": "the planner (a name in the planner registry)"})
    fallback: tuple[str, ...] = ("gradient",)
    steps: int = _int(20, 2, 500)
    dt_s: float = _num(0.2, 0.01, 5.0)
    limit_regress: bool = True  # cut plans that go back too far from the best progress (planners/progress.py)
    max_regress_m: float = _num(
        1.0, 0.0, 1000.0, doc="with limit_regress: a plan is cut where it goes farther than this back from the "
                              "best progress (geodesic distance to the goal) the robot has reached")
    max_plan_age_s: float = _num(
        0.5, 0.0, 10.0, lo_open=True,
        doc="a plan older than this makes the follow stage BRAKE with stale_plan")
    unreachable_after_s: float = _num(
        2.0, 0.0, 600.0,
        doc="the goal is declared unreachable (goal_unreachable) once the static structure has made it so "
            "(goal cell lethal or off the traversable ground, or no path to it) for this long; 0: never")
    gradient: GradientSettings = field(default_factory=GradientSettings)
    casadi: CasadiSettings = field(default_factory=CasadiSettings)

    def _check(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError("planner.name", self.name, "a planner name (a non-empty string)")
        _check_names("planner.fallback", self.fallback, "a planner name (a non-empty string)")


@dataclass(frozen=True)
class PurePursuitSettings(_Validated):
    """Regulated Pure Pursuit follower."""

    _section: typing.ClassVar[str] = "pure_pursuit"
    lookahead_time_s: float = _num(1.0, 0.0, 10.0)
    min_lookahead_m: float = _num(0.4, 0.01, 10.0)
    max_lookahead_m: float = _num(1.5, 0.01, 20.0)
    regulated_min_radius_m: float = _num(0.9, 0.0, 50.0)
    cost_slowdown_threshold: float = _num(4.0, 0.0, 1e6)
    cost_slowdown_gain: float = _num(0.08, 0.0, 10.0)
    min_regulated_speed_mps: float = _num(0.15, 0.0, 5.0)
    goal_slowdown_m: float = _num(1.0, 0.0, 20.0)
    goal_tolerance_m: float = _num(0.15, 0.0, 5.0)
    heading_gain: float = _num(2.0, 0.0, 50.0, doc="holonomic model: yaw-rate gain [1/s]")
    rotate_in_place_angle_rad: float = _num(
        math.pi / 3.0, 0.0, math.pi / 2.0,
        doc="unicycle: |bearing| of the lookahead point above which the robot turns in place [rad]")
    rotate_in_place_fraction: float = _num(
        0.5, 0.0, 1.0, lo_open=True,
        doc="unicycle: turn-in-place yaw rate as a fraction of robot.max_angular_rps")

    def _check(self) -> None:
        if self.max_lookahead_m < self.min_lookahead_m:
            raise ConfigError("pure_pursuit.max_lookahead_m", self.max_lookahead_m,
                              f"a number >= pure_pursuit.min_lookahead_m ({self.min_lookahead_m})")


@dataclass(frozen=True)
class CbfSettings(_Validated):
    """CBF-QP safety filter (``guards/cbf/``): discrete-time barriers on obstacles and tracked agents.

    ``solver`` is checked for structure only (a non-empty string); the QP backend registry
    (:func:`guards.cbf.backends.make_backend`) decides which names exist, and refuses an
    unknown one when the ``cbf`` stage is built (``QpBackendNotFound``, a ConfigError on
    ``cbf.solver`` listing the available names).
    """

    _section: typing.ClassVar[str] = "cbf"
    gamma: float = _num(0.2, 0.0, 1.0, lo_open=True,
                        doc="decay of the barrier condition h_{k+1} >= (1 - gamma) h_k per control period; "
                            "braking toward a wall needs about gamma/dt * v <= max_decel")
    lookahead_m: float = _num(0.1, 0.0, 1.0, lo_open=True,
                              doc="unicycle: distance of the controlled point ahead of the centre (added to r)")
    safety_margin_m: float = _num(0.05, 0.0, 2.0, doc="clearance kept beyond footprint + obstacle radius")
    agent_velocity_error_mps: float = _num(
        0.3, 0.0, 5.0, doc="delta: bound on |w - w_pred|, the tracked agent's velocity over a period vs the tracker's")
    obstacle_range_m: float = _num(2.5, 0.1, 50.0, doc="LiDAR points farther than this give no barrier")
    agent_range_m: float = _num(8.0, 0.1, 100.0, doc="tracked agents farther than this give no barrier")
    cell_m: float = _num(0.1, 0.01, 2.0, doc="grid on which LiDAR points are thinned: one covering disc per cell "
                         "(its radius, up to cell*sqrt(2)/2, inflates the structure)")
    weight_v: float = _num(1.0, 0.0, 1e6, lo_open=True, doc="QP weight of a change of v")
    weight_omega: float = _num(0.05, 0.0, 1e6, lo_open=True, doc="unicycle: QP weight of a change of omega")
    weight_vy: float = _num(1.0, 0.0, 1e6, lo_open=True, doc="holonomic: QP weight of a change of vy")
    response_lag: float = _num(
        0.5, 0.0, 0.9, doc="largest lag of the base within a period: its average velocity is "
                           "lag*measured + (1 - lag)*reached; the rows hold for every lag in [0, this]")
    acceleration_limits: bool = True  # the base reaches only measured +- robot accel/decel * dt in a period
    solver: str = field(default="daqp", metadata={
        "doc": "a QP backend of guards.cbf.backends: daqp (dense active set, exact), osqp (eps 1e-9, "
               "polished, fixed sparsity) or qpsolvers:<solver>; the registry checks the name"})

    def _check(self) -> None:
        if not isinstance(self.acceleration_limits, bool):
            raise ConfigError("cbf.acceleration_limits", self.acceleration_limits, "true or false")
        if not isinstance(self.solver, str) or not self.solver.strip():
            raise ConfigError("cbf.solver", self.solver,
                              "a QP backend name (a non-empty string: daqp, osqp or qpsolvers:<solver>)")


def _check_names(section: str, names: Any, what: str) -> None:
    """``names`` is a tuple of non-empty strings without duplicates (structure only: the
    registries decide which names exist)."""
    if not isinstance(names, tuple):
        raise ConfigError(section, names, "a list")
    seen: dict[str, int] = {}
    for i, name in enumerate(names):
        if not isinstance(name, str) or not name:
            raise ConfigError(f"{section}[{i}]", name, what)
        if name in seen:
            raise ConfigError(f"{section}[{i}]", name, f"no duplicates ({name!r} is already {section}[{seen[name]}])")
        seen[name] = i


@dataclass(frozen=True)
class GuardSettings(_Validated):
    """Which guard stages run, in order.

    The names are checked against the guard registry (``guards.registry``) when the
    chain is built or the settings are loaded, as is the order rule (``cbf`` last); this
    class checks structure only.
    """

    _section: typing.ClassVar[str] = "guards"
    stages: tuple[str, ...] = ("input", "reflex", "blind_zone")

    def _check(self) -> None:
        _check_names("guards.stages", self.stages, "a guard name (a non-empty string)")


@dataclass(frozen=True)
class SensorSettings(_Validated):
    """The LiDAR as the stack assumes it (robot frame): where it sits and what it can see.

    The obstacle memory and the blind zone (:mod:`g2nav_safe.memory`) are computed from
    these; they must describe the real sensor (the simulator's :class:`~g2nav_safe.sim.lidar.LidarSpec`
    defaults are the same Livox Mid-360 model). The ground is assumed flat at ``z = 0``.
    """

    _section: typing.ClassVar[str] = "sensor"
    mount_height_m: float = _num(0.45, 0.0, 10.0, lo_open=True, doc="LiDAR origin above the ground")
    mount_x_m: float = _num(0.0, -5.0, 5.0, doc="LiDAR origin ahead of the robot origin")
    lowest_elevation_deg: float = _num(-7.0, -89.0, 89.0, doc="the lowest beam's elevation (negative: down)")
    highest_elevation_deg: float = _num(52.0, -89.0, 89.0, doc="the highest beam's elevation")
    range_max_m: float = _num(40.0, 0.1, 1000.0, doc="longest measurable range")

    def _check(self) -> None:
        if self.highest_elevation_deg <= self.lowest_elevation_deg:
            raise ConfigError("sensor.highest_elevation_deg", self.highest_elevation_deg,
                              f"a number greater than sensor.lowest_elevation_deg ({self.lowest_elevation_deg})")


@dataclass(frozen=True)
class MemorySettings(_Validated):
    """The obstacle memory (:mod:`g2nav_safe.memory`): what the stack remembers of what it saw.

    Obstacle points (unregistered, in the costmap's height band) and drops (returns below
    the ground) are kept in the odom frame in voxels of ``resolution_m`` x ``resolution_m``
    x ``height_step_m`` within a rolling window of ``window_m`` around the robot, and are
    cleared only by a ray that passes through them (``clear_*``) or by age (``max_age_s``).
    """

    _section: typing.ClassVar[str] = "memory"
    enabled: bool = True
    window_m: float = _num(20.0, 2.0, 200.0, doc="side of the rolling window around the robot")
    resolution_m: float = _num(0.1, 0.02, 1.0, doc="horizontal cell size")
    height_step_m: float = _num(0.25, 0.02, 2.0, doc="vertical voxel size")
    max_age_s: float = _num(120.0, 0.1, 1e6, doc="an obstacle voxel not seen for this long is forgotten")
    free_max_age_s: float = _num(120.0, 0.1, 1e6,
                                 doc="a cell not seen free for this long is unknown again")
    drop_threshold_m: float = _num(0.08, 0.01, 5.0, doc="returns with z < -drop_threshold_m are drops (holes, kerbs)")
    ground_tolerance_m: float = _num(0.04, 0.0, 1.0, doc="returns with |z| <= this are ground (seen free)")
    free_range_m: float = _num(8.0, 0.5, 100.0, doc="ground returns within this horizontal range mark cells seen free")
    free_ray_span_m: float = _num(
        0.2, 0.0, 5.0, doc="a ground ray's low part vouches for the ground only this far (horizontally) before "
        "its return: a ray that lands beyond a hole crossed the hole low but proves no ground there")
    clear_azimuth_bin_deg: float = _num(0.5, 0.05, 5.0, doc="azimuth bin of the clearing range image")
    clear_elevation_bin_deg: float = _num(0.25, 0.05, 5.0, doc="elevation bin of the clearing range image")
    clear_margin_m: float = _num(0.1, 0.0, 2.0, doc="a clearing ray must return at least this far beyond the voxel")
    merge_radius_m: float = _num(8.0, 0.0, 100.0,
                                 doc="remembered voxels within this radius join the cycle's obstacle points")

    def _check(self) -> None:
        if self.window_m / self.resolution_m > 2000:
            raise ConfigError("memory.window_m", self.window_m,
                              f"at most 2000 cells across at resolution {self.resolution_m} m")


@dataclass(frozen=True)
class BlindZoneSettings(_Validated):
    """The blind-zone guard (``guards/blind_zone.py``): never drive into space the LiDAR cannot see
    and has not seen free.

    The unobservable disc is computed from the ``sensor`` section for obstacles of height
    ``costmap.min_height_m`` (lower ones are not obstacles to the stack); see
    :mod:`g2nav_safe.memory.blind_zone`.
    """

    _section: typing.ClassVar[str] = "blind_zone"
    margin_m: float = _num(0.2, 0.0, 5.0, doc="checked beyond the stopping distance along the path")
    width_margin_m: float = _num(0.05, 0.0, 2.0, doc="checked beyond the footprint on either side of the path")
    start_free_margin_m: float = _num(
        1.0, 0.0, 5.0, doc="the start assumption's disc (taken free at the first cycle) reaches this far beyond "
                           "the blind radius: the LiDAR's first frames see the ground ring just outside it "
                           "only in part")
    max_inject_points: int = _int(32, 0, 10000, doc="unobserved cells in the path passed to the next costmap as "
                                  "cost (0: none)")
    fill_isolated_cells: bool = True  # an unknown cell whose 8 neighbours were all seen free counts as free
    #: the ground under a person perception tracks in the cloud's frame counts as seen free (README)
    people_vouch: bool = True
    people_vouch_shrink_m: float = _num(0.05, 0.0, 1.0, doc="the disc taken free under a tracked person is their "
                                        "radius (plus the clearance) less this (the tracker's position error)")
    people_vouch_clearance_m: float = _num(0.25, 0.0, 1.0, doc="assumed: a walking person keeps this far from "
                                           "any obstacle on the floor, so the disc grows by it (README)")
    people_vouch_max_radius_m: float = _num(0.5, 0.0, 2.0, doc="the disc a tracked person vouches for has at "
                                            "most this radius")
    people_vouch_min_body_radius_m: float = _num(
        0.25, 0.0, 0.5, doc="assumed: a tracked person's body is at least this wide (radius; an adult's half "
        "shoulder width) when their disc is drawn: the radius perception measures on a person's visible side comes "
        "out short (0.22 m median for the simulator's 0.25 m people); 0 = the measured radius")
    creep_after_s: float = _num(
        3.0, 0.0, 1e6, doc="after braking this long for unobserved cells, let the robot creep into them at "
        "creep_speed_mps (LIMIT unobserved_cells_creep, audited): occlusion by walls and people otherwise holds "
        "it for good; 0: never (the stage only brakes)")
    creep_speed_mps: float = _num(0.25, 0.0, 1.0, doc="the creep speed into unobserved cells [m/s]")

    def _check(self) -> None:
        for name in ("fill_isolated_cells", "people_vouch"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"blind_zone.{name}", getattr(self, name), "true or false")


def _check_labels(field_name: str, value: Any) -> None:
    if not isinstance(value, tuple) or not all(isinstance(v, str) and v for v in value):
        raise ConfigError(field_name, value, "a list of non-empty label strings")


@dataclass(frozen=True)
class CameraSettings(_Validated):
    """The camera as perception assumes it: a distortion-free pinhole in the robot frame.

    The defaults are the simulator's camera (:class:`~g2nav_safe.sim.camera.CameraSpec`):
    1280 x 720, 90 degrees across, 0.2 m ahead of the robot origin and 0.4 m above the
    ground, looking along robot +x. ``kitti_calib`` (a KITTI ``calib/*.txt``; ``P2``,
    ``R0_rect``, ``Tr_velo_to_cam``) replaces the intrinsics and the extrinsics (the robot
    frame is then the Velodyne frame).
    """

    _section: typing.ClassVar[str] = "perception.camera"
    enabled: bool = True
    width_px: int = _int(1280, 1, 100_000)
    height_px: int = _int(720, 1, 100_000)
    fx: float = _num(640.0, 0.0, 1e6, lo_open=True, doc="focal length along image x [px]")
    fy: float = _num(640.0, 0.0, 1e6, lo_open=True, doc="focal length along image y [px]")
    cx: float = _num(640.0, -1e6, 1e6, doc="principal point x [px]")
    cy: float = _num(360.0, -1e6, 1e6, doc="principal point y [px]")
    x_m: float = _num(0.2, -10.0, 10.0, doc="optical centre ahead of the robot origin")
    y_m: float = _num(0.0, -10.0, 10.0, doc="optical centre left of the robot origin")
    z_m: float = _num(0.4, -10.0, 10.0, doc="optical centre above the ground")
    roll_deg: float = _num(0.0, -180.0, 180.0, doc="rotation about the optical axis")
    pitch_deg: float = _num(0.0, -89.0, 89.0, doc="downward tilt of the optical axis (positive: nose down)")
    yaw_deg: float = _num(0.0, -180.0, 180.0, doc="optical axis left of robot +x")
    kitti_calib: str = field(default="", metadata={"doc": "a KITTI calib file replacing the values above ('' none)"})

    def _check(self) -> None:
        if not isinstance(self.enabled, bool):
            raise ConfigError("perception.camera.enabled", self.enabled, "true or false")
        if not isinstance(self.kitti_calib, str):
            raise ConfigError("perception.camera.kitti_calib", self.kitti_calib, "a file path or ''")


@dataclass(frozen=True)
class RegistrationSettings(_Validated):
    """Depth registration of 2D boxes in the LiDAR cloud (:mod:`g2nav_safe.perception.registration`)."""

    _section: typing.ClassVar[str] = "perception.registration"
    box_shrink: float = _num(0.1, 0.0, 0.45, doc="fraction of the box's width and height cut from each side "
                             "before the frustum crop")
    ground_z_m: float = _num(0.0, -10.0, 10.0, doc="the ground's height in the cloud's frame")
    ground_clearance_m: float = _num(0.15, 0.0, 2.0, doc="points lower than this above the ground are ground, "
                                     "not objects")
    dbscan_eps_m: float = _num(0.3, 0.01, 5.0, doc="DBSCAN neighbourhood radius")
    dbscan_min_points: int = _int(4, 1, 1000, doc="DBSCAN core point threshold")
    min_points: int = _int(5, 1, 100_000, doc="a crop (or cluster) with fewer points falls back to the pinhole range")
    max_range_m: float = _num(60.0, 0.5, 1000.0, doc="points farther than this are not registered")
    exclude_radius_m: float = _num(0.5, 0.0, 10.0, doc="reregister drops the points within this radius of the "
                                   "rejected cluster's centre")
    default_height_m: float = _num(1.0, 0.05, 20.0, doc="prior height of a label without its own prior "
                                   "(pinhole fallback)")
    range_factor: float = _num(2.0, 1.0, 100.0, doc="a cluster is plausible for its label when its depth is "
                               "within this factor of the pinhole depth (box height, prior height)")
    score_tie: float = _num(0.1, 0.0, 1.0, doc="clusters scoring within this of the best are ties, won by the "
                            "nearest")
    #: place an object at the centre of its completed footprint (the LiDAR sees only its near side), not at
    #: the median of its visible points
    surface_completion: bool = True
    dbscan_eps_per_m: float = _num(0.03, 0.0, 0.2, doc="DBSCAN's radius grows with range, as the beams spread: "
                                   "eps = max(dbscan_eps_m, this x the crop's median depth) (about the LiDAR's "
                                   "vertical beam spacing [rad]; 0: fixed)")

    def _check(self) -> None:
        if not isinstance(self.surface_completion, bool):
            raise ConfigError("perception.registration.surface_completion", self.surface_completion, "true or false")


@dataclass(frozen=True)
class TrackingSettings(_Validated):
    """The multi-object tracker (:mod:`g2nav_safe.perception.tracking`): constant-velocity Kalman
    filters in the odom frame, chi-square gating, Hungarian assignment."""

    _section: typing.ClassVar[str] = "perception.tracking"
    confirm_hits: int = _int(3, 1, 1000, doc="a track is confirmed after this many hits")
    delete_misses: int = _int(15, 1, 100_000, doc="a track is deleted after this many consecutive misses")
    gate_probability: float = _num(0.99, 0.5, 1.0, hi_open=True, doc="chi-square gate (2 dof) on the "
                                   "Mahalanobis distance of an observation to a track's prediction")
    process_accel_std_mps2: float = _num(1.5, 0.0, 100.0, lo_open=True, doc="white-acceleration process noise")
    measurement_std_m: float = _num(0.12, 0.001, 10.0, doc="position measurement noise (cluster median)")
    fallback_measurement_std_m: float = _num(0.6, 0.001, 50.0, doc="measurement noise of a pinhole-fallback "
                                             "position")
    init_velocity_std_mps: float = _num(1.5, 0.01, 100.0, doc="velocity uncertainty of a new track")
    iou_weight: float = _num(0.5, 0.0, 10.0, doc="weight of (1 - box IoU) in the assignment cost")
    max_speed_mps: float = _num(4.0, 0.1, 100.0, doc="a track's speed is clipped to this")
    label_mismatch_cost: float = _num(0.5, 0.0, 100.0, doc="added to the assignment cost of an observation "
                                      "whose label differs from the track's (it may still update it)")


@dataclass(frozen=True)
class LidarDetectorSettings(_Validated):
    """The ``lidar`` detector (:mod:`g2nav_safe.perception.detectors.lidar`): clusters above the
    ground, classified by size and shape."""

    _section: typing.ClassVar[str] = "perception.lidar"
    ground_z_m: float = _num(0.0, -10.0, 10.0, doc="the ground's height in the cloud's frame")
    min_height_m: float = _num(0.15, 0.0, 5.0, doc="points lower than this above the ground are ground")
    max_height_m: float = _num(2.3, 0.1, 20.0, doc="points higher than this above the ground are ignored")
    max_range_m: float = _num(20.0, 0.5, 200.0, doc="horizontal range of the detector")
    cluster_eps_m: float = _num(0.3, 0.01, 5.0, doc="DBSCAN neighbourhood radius (horizontal clustering)")
    cluster_min_points: int = _int(4, 1, 1000, doc="DBSCAN core point threshold")
    min_points: int = _int(5, 1, 100_000, doc="smaller clusters are not reported")
    voxel_m: float = _num(0.05, 0.0, 1.0, doc="voxel downsampling before clustering (0: none)")


@dataclass(frozen=True)
class ModelDetectorSettings(_Validated):
    """The neural open-set detectors (``grounding-dino``, ``owlv2``; extra ``models``)."""

    _section: typing.ClassVar[str] = "perception.models"
    grounding_dino_dir: str = field(default="", metadata={"doc": "local directory of a Grounding DINO model "
                                                          "(transformers layout)"})
    owlv2_dir: str = field(default="", metadata={"doc": "local directory of an OWLv2 model (transformers layout)"})
    box_threshold: float = _num(0.3, 0.0, 1.0, doc="detections with a lower score are dropped")
    text_threshold: float = _num(0.25, 0.0, 1.0, doc="Grounding DINO: a phrase needs this score to name a box")
    device: str = _choice("cpu", ("cpu", "cuda"))

    def _check(self) -> None:
        for name in ("grounding_dino_dir", "owlv2_dir"):
            if not isinstance(getattr(self, name), str):
                raise ConfigError(f"perception.models.{name}", getattr(self, name), "a directory path or ''")


@dataclass(frozen=True)
class PerceptionSettings(_Validated):
    """Perception (:mod:`g2nav_safe.perception`): which detector, and the settings of each part.

    ``detector`` is checked against the detector registry when perception is built, not here.
    """

    _section: typing.ClassVar[str] = "perception"
    detector: str = field(default="sim", metadata={"doc": "the detector (a name in the detector registry)"})
    lidar_fill: bool = True  # LiDAR clusters no camera box explains (outside the view, missed) are observations too
    #: labels whose cluster points are marked registered (the reflex zone ignores them); others stay obstacles
    register_labels: tuple[str, ...] = ("person", "cyclist")
    #: the open-set vocabulary: the default tagger's tags and the text prompt of open-set detectors
    vocabulary: tuple[str, ...] = ("person", "cyclist", "bag", "stroller", "wheelchair", "dog", "pole", "car")
    max_track_age_s: float = _num(0.5, 0.0, 60.0, lo_open=True, doc="a track not updated for this long is "
                                  "not reported")
    camera: CameraSettings = field(default_factory=CameraSettings)
    registration: RegistrationSettings = field(default_factory=RegistrationSettings)
    tracking: TrackingSettings = field(default_factory=TrackingSettings)
    lidar: LidarDetectorSettings = field(default_factory=LidarDetectorSettings)
    models: ModelDetectorSettings = field(default_factory=ModelDetectorSettings)

    def _check(self) -> None:
        if not isinstance(self.detector, str) or not self.detector:
            raise ConfigError("perception.detector", self.detector, "a detector name (a non-empty string)")
        if not isinstance(self.lidar_fill, bool):
            raise ConfigError("perception.lidar_fill", self.lidar_fill, "true or false")
        _check_labels("perception.register_labels", self.register_labels)
        _check_labels("perception.vocabulary", self.vocabulary)


@dataclass(frozen=True)
class EmbeddedReasonerSettings(_Validated):
    """The embedded geometric reasoner (``social.backend: embedded``; :mod:`g2nav_safe.social.backends.embedded`)."""

    _section: typing.ClassVar[str] = "social.embedded"
    ttc_critical_s: float = _num(2.0, 0.1, 60.0, doc="an object this many seconds from contact (or less) scores 5")
    ttc_ignore_s: float = _num(10.0, 0.1, 600.0, doc="an object farther in time to contact than this scores low")
    relevant_range_m: float = _num(8.0, 0.5, 100.0, doc="objects farther than this are not relevant (score 0)")
    leader_angle_deg: float = _num(30.0, 0.0, 90.0, doc="a leader walks within this angle of the robot's heading")
    leader_speed_ratio: float = _num(0.5, 0.0, 1.0, doc="a leader's speed is within this fraction of the "
                                     "robot's (or of its maximum speed when the robot is slow)")
    leader_max_range_m: float = _num(6.0, 0.5, 50.0, doc="a leader is ahead of the robot within this range")
    depth_tolerance: float = _num(0.25, 0.01, 5.0, doc="depth check: the box-height range and the registered "
                                  "range may differ by this fraction before the depth is called wrong")
    heading_tolerance_deg: float = _num(60.0, 1.0, 180.0, doc="heading check: the box's image motion and the "
                                        "track's projected velocity may differ by this angle")
    heading_min_motion_px: float = _num(3.0, 0.0, 1000.0, doc="heading check: below this image motion the "
                                        "heading is not judged")
    heading_min_boxes: int = _int(3, 2, 32, doc="heading check: an object's box history needs this many boxes "
                                  "(a robust fit of the box centre's motion over all of them)")
    heading_pixel_noise_px: float = _num(1.5, 0.0, 100.0, doc="heading check: the least noise of a box "
                                         "centre per image [px] (the fit's residual spread when larger)")
    heading_noise_sigmas: float = _num(3.0, 0.0, 100.0, doc="heading check: the box's fitted motion must "
                                       "exceed this many of its standard errors (from the pixel noise)")
    heading_size_fraction: float = _num(0.05, 0.0, 10.0, doc="heading check: and this fraction of the "
                                        "box's height (a big box's centre moves more with limbs and edges)")
    heading_still_factor: float = _num(3.0, 1.0, 100.0, doc="heading check: when only one of the box and the "
                                       "projected track moves beyond the threshold, it must move this many "
                                       "thresholds to call the heading wrong")
    heading_still_gap: float = _num(0.7, 0.0, 2.0, doc="heading check: ... and the two motions differ by this "
                                    "fraction of the larger")
    contact_margin_m: float = _num(0.3, 0.0, 5.0, doc="a contact is a closest approach nearer than both radii "
                                   "plus this")
    miss_scale_m: float = _num(1.5, 0.05, 50.0, doc="a near miss this far beyond contact keeps 1/e of its "
                               "time-to-closest-approach score above 1")
    approach_bump: float = _num(1.0, 0.0, 6.0, doc="added to the score of an object walking straight at the "
                                "robot (scaled by the cosine of its approach angle)")
    min_speed_mps: float = _num(0.2, 0.0, 10.0, doc="an object slower than this has no heading (no approach "
                                "angle)")
    object_path_distance_m: float = _num(3.0, 0.0, 50.0, doc="a non-person object within this distance of the "
                                         "path (robot -> goal) scores at least object_near_path_score")
    object_near_path_score: float = _num(4.0, 1.0, 5.0, doc="the least score of a non-person object near the "
                                         "path (a bag can swing into it)")
    leader_corridor_m: float = _num(1.5, 0.1, 20.0, doc="a leader is within this distance of the path")
    personal_space_m: float = _num(2.0, 0.0, 20.0, doc="a person nearer than this is relevant, scores at least "
                                   "person_near_score and leads no one (the following gap)")
    slow_speed_mps: float = _num(0.2, 0.0, 5.0, doc="below this speed the robot stands: the leader rule "
                                 "takes the goal direction and robot.max_speed_mps")
    leader_closing_mps: float = _num(0.3, 0.0, 5.0, doc="a person ahead the robot closes in on slower than "
                                     "this [m/s] (and not within ttc_critical_s) may still lead: the robot follows")
    leader_max_count: int = _int(1, 0, 50, doc="at most this many leaders per reply: the held ones first, then "
                                 "the nearest ahead along the path")
    leader_hold_s: float = _num(2.5, 0.0, 60.0, doc="a leader of a reply within this long [s] keeps leading "
                                "under the looser hold conditions (hysteresis; the reasoner's own memory)")
    leader_hold_angle_deg: float = _num(20.0, 0.0, 90.0, doc="hold: leader_angle_deg plus this")
    leader_hold_speed_ratio: float = _num(0.3, 0.0, 2.0, doc="hold: leader_speed_ratio (and the closing "
                                          "speed, as a fraction of the robot's) plus this")
    leader_hold_m: float = _num(1.0, 0.0, 20.0, doc="hold: leader_max_range_m and leader_corridor_m plus this")
    person_near_score: float = _num(3.0, 0.0, 5.0, doc="the least score of a person on a collision course "
                                    "(contact within ttc_ignore_s) or within personal_space_m")
    person_min_score: float = _num(2.0, 0.0, 5.0, doc="the least score of any other person in relevant_range_m "
                                   "but one walking away farther than person_far_m")
    person_max_score: float = _num(3.0, 0.0, 5.0, doc="the most a person not walking at the robot scores "
                                   "(never below its floor). Ground truth, 5 seeds: crossing SVT 1.92 s at 3, "
                                   "2.2 s at 5 (none 1.7 s); corridor SVT / intimate 2.8 / 10.1 s at 3, 4.4 / "
                                   "13.2 s at 5 (none 4.5 / 12.8 s)")
    person_head_on_cos: float = _num(0.9, -1.0, 1.0, doc="person_max_score does not cap a person walking at "
                                     "the robot: the cosine of its approach angle at least this")
    person_far_m: float = _num(4.0, 0.0, 100.0, doc="a person walking away (not closing in) farther than this "
                               "scores 0")
    #: labels of people (the leader rule; any other label is an object such as a bag or a pole)
    people_labels: tuple[str, ...] = ("person", "pedestrian", "cyclist", "wheelchair")

    def _check(self) -> None:
        _check_labels("social.embedded.people_labels", self.people_labels)
        if self.ttc_ignore_s <= self.ttc_critical_s:
            raise ConfigError("social.embedded.ttc_ignore_s", self.ttc_ignore_s,
                              f"a time above social.embedded.ttc_critical_s ({self.ttc_critical_s})")


@dataclass(frozen=True)
class ModelServerSettings(_Validated):
    """A model server for ``social.backend: openai | ollama`` (:mod:`g2nav_safe.social.backends`)."""

    _section: typing.ClassVar[str] = "social.server"
    base_url: str = field(default="http://127.0.0.1:8000/v1", metadata={
        "doc": "the server's base URL (OpenAI-compatible: .../v1; Ollama: http://host:11434)"})
    model: str = field(default="", metadata={"doc": "the model's name on the server"})
    api_key_env: str = field(default="", metadata={
        "doc": "the environment variable holding the API key ('' = no key); the key is never logged"})
    timeout_s: float = _num(10.0, 0.1, 600.0, doc="per-call timeout [s]")
    max_retries: int = _int(2, 0, 2, doc="retries after a failed call (connection error, HTTP 429/5xx)")
    backoff_s: float = _num(0.5, 0.0, 60.0, doc="the first retry's wait [s]; doubled for the next")
    temperature: float = _num(0.0, 0.0, 2.0)
    max_tokens: int = _int(1024, 16, 65536, doc="the reply's token limit")
    vllm_structured_outputs: bool = field(default=False, metadata={
        "doc": "openai backend: also send the schema as extra_body structured_outputs (vLLM >= 0.12 only)"})

    def _check(self) -> None:
        for name in ("base_url", "model", "api_key_env"):
            if not isinstance(getattr(self, name), str):
                raise ConfigError(f"social.server.{name}", getattr(self, name), "a string")
        if not isinstance(self.vllm_structured_outputs, bool):
            raise ConfigError("social.server.vllm_structured_outputs", self.vllm_structured_outputs,
                              "true or false")
        if not self.base_url.startswith(("http://", "https://")):
            raise ConfigError("social.server.base_url", self.base_url, "an http:// or https:// URL")


@dataclass(frozen=True)
class SocialSettings(_Validated):
    """The social-context stage (:mod:`g2nav_safe.social`): which backend, its rate, and how replies apply.

    ``backend`` is checked against the social backend registry when the stage is built.
    """

    _section: typing.ClassVar[str] = "social"
    backend: str = field(default="embedded", metadata={"doc": "embedded | openai | ollama | none"})
    rate_hz: float = _num(1.0, 0.01, 50.0, doc="requests per second (a new one only when the last has returned)")
    max_reply_age_s: float = _num(5.0, 0.1, 600.0, doc="a reply about a snapshot older than this is not applied")
    history_images: int = _int(3, 0, 16, doc="the last n images sent with each request")
    image_max_side_px: int = _int(512, 64, 4096, doc="images are resized to at most this side")
    jpeg_quality: int = _int(85, 10, 100)
    heading_score_bump: float = _num(1.0, 0.0, 6.0, doc="a heading mismatch raises the object's score by this "
                                     "(capped at 5) until the tracker and the model agree again")
    verify: bool = True  # act on depth_ok/heading_ok (re-register, raise the score); false: scores only
    #: ground labels the robot may use / must keep off (the embedded reasoner's answer; a model's prompt lists both)
    traversable_labels: tuple[str, ...] = ("floor", "path", "sidewalk")
    non_traversable_labels: tuple[str, ...] = ("grass", "car-park", "road")
    exchange_log: str = field(default="", metadata={"doc": "JSONL file of every exchange ('' = not written)"})
    segmenter: str = field(default="palette", metadata={"doc": "camera image -> ground labels: palette (embedded, "
                                                        "the simulator's colours) | sam (extra models, sam_dir)"})
    sam_dir: str = field(default="", metadata={"doc": "directory of local SAM weights (save_pretrained) for "
                                               "segmenter sam"})
    embedded: EmbeddedReasonerSettings = field(default_factory=EmbeddedReasonerSettings)
    server: ModelServerSettings = field(default_factory=ModelServerSettings)

    def _check(self) -> None:
        if not isinstance(self.backend, str) or not self.backend:
            raise ConfigError("social.backend", self.backend, "a backend name (a non-empty string)")
        if not isinstance(self.verify, bool):
            raise ConfigError("social.verify", self.verify, "true or false")
        if not isinstance(self.exchange_log, str):
            raise ConfigError("social.exchange_log", self.exchange_log, "a file path or ''")
        if not isinstance(self.segmenter, str) or not self.segmenter:
            raise ConfigError("social.segmenter", self.segmenter, "a segmenter name (a non-empty string)")
        if not isinstance(self.sam_dir, str):
            raise ConfigError("social.sam_dir", self.sam_dir, "a directory path or ''")
        if self.segmenter == "sam" and not self.sam_dir:
            raise ConfigError("social.sam_dir", self.sam_dir, "a directory of SAM weights when social.segmenter is 'sam'")
        _check_labels("social.traversable_labels", self.traversable_labels)
        _check_labels("social.non_traversable_labels", self.non_traversable_labels)
        both = set(self.traversable_labels) & set(self.non_traversable_labels)
        if both:
            raise ConfigError("social.non_traversable_labels", sorted(both),
                              "labels not also in social.traversable_labels")


@dataclass(frozen=True)
class StackSettings(_Validated):
    """Everything one control stack needs."""

    _section: typing.ClassVar[str] = ""
    control_rate_hz: float = _num(10.0, 0.1, 1000.0)
    robot: RobotSettings = field(default_factory=RobotSettings)
    costmap: CostmapSettings = field(default_factory=CostmapSettings)
    input_check: InputCheckSettings = field(default_factory=InputCheckSettings)
    reflex_zone: ReflexZoneSettings = field(default_factory=ReflexZoneSettings)
    planner: PlannerSettings = field(default_factory=PlannerSettings)
    pure_pursuit: PurePursuitSettings = field(default_factory=PurePursuitSettings)
    guards: GuardSettings = field(default_factory=GuardSettings)
    cbf: CbfSettings = field(default_factory=CbfSettings)
    sensor: SensorSettings = field(default_factory=SensorSettings)
    blind_zone: BlindZoneSettings = field(default_factory=BlindZoneSettings)
    memory: MemorySettings = field(default_factory=MemorySettings)
    perception: PerceptionSettings = field(default_factory=PerceptionSettings)
    social: SocialSettings = field(default_factory=SocialSettings)

    def _check(self) -> None:
        # The box zone must contain the centre path of any |omega| < eps turn:
        # lateral drift v*eps*T^2/2 must stay inside the half width.
        rz, v = self.reflex_zone, self.robot.max_speed_mps
        if rz.omega_eps * rz.horizon_s > math.pi:
            # the near-straight box holds the path only while the turn stays under half a circle
            raise ConfigError("reflex_zone.omega_eps", rz.omega_eps,
                              f"a value with omega_eps*horizon_s <= pi (got {rz.omega_eps * rz.horizon_s:.3f})")
        drift = v * rz.omega_eps * rz.horizon_s ** 2 / 2.0
        if drift >= rz.width_m / 2.0:
            raise ConfigError("reflex_zone.omega_eps", rz.omega_eps,
                              f"a value with max_speed*eps*T^2/2 < width/2 (drift {drift:.3f} m)")


def from_mapping(cls: type[T], data: Mapping[str, Any] | None, prefix: str = "") -> T:
    """Build settings ``cls`` from a (YAML) mapping, recursively.

    Unknown keys are rejected with the list of allowed ones; values are
    validated by the dataclass itself.
    """
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(prefix or cls.__name__, data, "a mapping of settings")
    hints = typing.get_type_hints(cls)
    known = {f.name: f for f in dataclasses.fields(cls) if f.init}  # type: ignore[arg-type]
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        name = f"{prefix}.{key}" if prefix else str(key)
        if key not in known:
            moved = MOVED_SETTINGS.get(name)
            if moved is not None:
                raise ConfigError(name, value, f"the setting under its new name {moved} (it moved there)")
            raise ConfigError(name, value, "one of the settings " + ", ".join(sorted(known)))
        hint = hints[key]
        if dataclasses.is_dataclass(hint):
            kwargs[key] = from_mapping(hint, value, name)  # type: ignore[arg-type]
        elif typing.get_origin(hint) is tuple:
            if isinstance(value, str) or not isinstance(value, (list, tuple)):
                raise ConfigError(name, value, "a list")
            kwargs[key] = tuple(value)
        elif hint is bool:
            if not isinstance(value, bool):
                raise ConfigError(name, value, "true or false")
            kwargs[key] = value
        else:
            kwargs[key] = value
    return cls(**kwargs)


def load_settings(path: str | Path | None = None, *, check_names: bool = True) -> StackSettings:
    """Load :class:`StackSettings` from a YAML file (``None``: the defaults).

    With ``check_names`` the guard and planner names are also checked against their
    registries (:func:`g2nav_safe.registries.validate_names`), so a file naming an unknown
    stage or planner is refused here, naming the field and listing the available names.
    """
    data = None if path is None else read_yaml_file(path, "config")
    settings = StackSettings() if data is None else from_mapping(StackSettings, data, "config" if not
                                                                  isinstance(data, Mapping) else "")
    if check_names:
        from g2nav_safe.registries import validate_names  # the registries import this module

        validate_names(settings)
    return settings


def read_yaml_file(path: str | Path, field: str) -> Any:
    """The parsed contents of a YAML file; ConfigError(``field``) if unreadable, not UTF-8 text, too
    large, or not YAML the strict loader accepts (no aliases, no duplicate keys, bounded nesting and
    integers: :mod:`g2nav_safe.yaml_input`); a YAML error names the line and column."""
    from g2nav_safe.yaml_input import read_yaml_file as read_strict

    return read_strict(path, field)


def to_mapping(settings: Any) -> dict[str, Any]:
    """Plain-dict form of settings (for reports and round trips)."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(settings):
        v = getattr(settings, f.name)
        if dataclasses.is_dataclass(v):
            out[f.name] = to_mapping(v)
        elif isinstance(v, tuple):
            out[f.name] = list(v)
        else:
            out[f.name] = v
    return out
