"""The CBF-QP guard: its formulas, the filter, its failures, its place in the stack, and closed loop.

The barrier condition is checked independently of the filter's internals with the
module's formula functions (:func:`next_barrier`), on scenes where the only barrier is
known (one tracked agent, LiDAR structure out of range, or one LiDAR disc).
"""

from __future__ import annotations

import dataclasses
import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from g2nav_safe.config import CbfSettings, StackSettings, from_mapping
from g2nav_safe.errors import ConfigError
from g2nav_safe.types import TrackedObject, Twist2D
from guards import make_chain, make_guard
from guards.base import Action, Reason
from guards.cbf import (
    VERIFY_TOL,
    CbfQpGuard,
    Obstacles,
    barrier_row,
    barrier_value,
    next_barrier,
    thin_points,
)
from guards.cbf.backends import DaqpBackend, OsqpBackend, QpResult
from tests.guards.inputs import T0, make_input, person_points, wall_points, with_points

SETTINGS = StackSettings()
CBF = SETTINGS.cbf
ROBOT = SETTINGS.robot
DT = 1.0 / SETTINGS.control_rate_hz
L = CBF.lookahead_m


def far_walls() -> np.ndarray:
    """A corridor 8 m wide: LiDAR structure, but out of the filter's range."""
    return np.vstack([wall_points(4.0), wall_points(-4.0)])


def agent(x: float, y: float, vx: float = 0.0, vy: float = 0.0, radius_m: float = 0.3,
          object_id: int = 1) -> TrackedObject:
    return TrackedObject(object_id, np.array([x, y]), np.array([vx, vy]), radius_m)


def guard(model: str = "unicycle", **cbf: object) -> CbfQpGuard:
    s = from_mapping(StackSettings, {"robot": {"model": model}, "cbf": dict(cbf)})
    g = make_guard("cbf", s)
    assert isinstance(g, CbfQpGuard)
    return g


def agent_radius(g: CbfQpGuard, obj: TrackedObject) -> float:
    extra = 0.0 if g.holonomic else g.settings.lookahead_m
    return obj.radius_m + g.robot.footprint_radius_m + g.settings.safety_margin_m + extra


def point_velocity(g: CbfQpGuard, cmd: Twist2D) -> tuple[float, float]:
    """The controlled point's velocity for a command (robot frame)."""
    if g.holonomic:
        return cmd.v, cmd.vy
    return cmd.v, g.settings.lookahead_m * cmd.omega


def barrier_slack(g: CbfQpGuard, obj: TrackedObject, u: tuple[float, float],
                  w: tuple[float, float] | None = None) -> float:
    """``h_{k+1} - (1 - gamma) h_k`` for the agent moving at ``w`` (default: its own velocity)."""
    px = 0.0 if g.holonomic else g.settings.lookahead_m
    dx, dy = px - obj.position[0], -obj.position[1]
    r = agent_radius(g, obj)
    wx, wy = (obj.velocity if w is None else w)
    h = barrier_value(dx, dy, r)
    return next_barrier(dx, dy, u[0], u[1], wx, wy, g.dt_s, r) - (1.0 - g.settings.gamma) * h


def row_of(g: CbfQpGuard, obj: TrackedObject) -> tuple[float, float, float]:
    """(ROW) of the agent, on the controlled point's velocity."""
    px = 0.0 if g.holonomic else g.settings.lookahead_m
    dx, dy = px - obj.position[0], -obj.position[1]
    h = barrier_value(dx, dy, agent_radius(g, obj))
    return barrier_row(dx, dy, math.hypot(dx, dy), h, obj.velocity[0], obj.velocity[1],
                       g.settings.agent_velocity_error_mps, g.settings.gamma, g.dt_s)


# ------------------------------------------------------------------ the formulas


def test_formula_functions_on_numbers():
    assert barrier_value(3.0, 4.0, 2.0) == pytest.approx(21.0)
    # d = (1, 2), u - w = (0.5 - 0.1, -1.0 - 0.2) = (0.4, -1.2), dt 0.1 -> d' = (1.04, 1.88)
    assert next_barrier(1.0, 2.0, 0.5, -1.0, 0.1, 0.2, 0.1, 1.5) == pytest.approx(1.04 ** 2 + 1.88 ** 2 - 2.25)
    ax, ay, b = barrier_row(1.0, 2.0, math.sqrt(5.0), 2.75, 0.1, 0.2, 0.3, 0.2, 0.1)
    assert (ax, ay) == pytest.approx((0.2, 0.4))
    assert b == pytest.approx(0.2 * (0.1 + 0.4) + 0.2 * math.sqrt(5.0) * 0.3 - 0.2 * 2.75)


def test_formula_functions_use_plain_arithmetic_only():
    """Exact rationals go through unchanged (so z3 reals and numpy arrays do too)."""
    F = Fraction
    assert barrier_value(F(1, 2), F(1, 3), F(1, 4)) == F(1, 4) + F(1, 9) - F(1, 16)
    row = barrier_row(F(1), F(2), F(3), F(4), F(1, 10), F(1, 5), F(3, 10), F(1, 5), F(1, 10))
    assert all(isinstance(x, Fraction) for x in row)
    nb = next_barrier(F(1), F(2), F(1, 2), F(-1), F(1, 10), F(1, 5), F(1, 10), F(3, 2))
    assert isinstance(nb, Fraction)
    arr = barrier_value(np.array([3.0, 0.0]), np.array([4.0, 1.0]), np.array([2.0, 1.0]))
    assert arr.tolist() == [21.0, 0.0]


def test_formula_functions_take_z3_reals():
    z3 = pytest.importorskip("z3")
    dx, dy, r = z3.Reals("dx dy r")
    h = barrier_value(dx, dy, r)
    ax, _, b = barrier_row(dx, dy, z3.Real("dist"), h, 0.0, 0.0, 0.3, 0.2, 0.1)
    assert isinstance(ax, z3.ArithRef) and isinstance(b, z3.ArithRef)
    assert isinstance(next_barrier(dx, dy, 0.0, 0.0, 0.0, 0.0, 0.1, r), z3.ArithRef)


finite = st.floats(-5.0, 5.0, allow_nan=False)


@given(dx=finite, dy=finite, r=st.floats(0.0, 2.0), ux=finite, uy=finite, wx=finite, wy=finite,
       ex=st.floats(-1.0, 1.0), ey=st.floats(-1.0, 1.0), delta=st.floats(0.0, 1.0),
       gamma=st.floats(0.01, 1.0), dt=st.floats(0.01, 0.5))
def test_a_command_satisfying_the_row_keeps_the_discrete_barrier_condition(
        dx, dy, r, ux, uy, wx, wy, ex, ey, delta, gamma, dt):
    dist = math.hypot(dx, dy)
    h = barrier_value(dx, dy, r)
    ax, ay, b = barrier_row(dx, dy, dist, h, wx, wy, delta, gamma, dt)
    assume(ax * ux + ay * uy >= b)
    # the agent's true velocity is within delta of the prediction
    n = math.hypot(ex, ey)
    scale = delta / n if n > delta and n > 0 else 1.0
    w_true = (wx + ex * scale, wy + ey * scale)
    h1 = next_barrier(dx, dy, ux, uy, w_true[0], w_true[1], dt, r)
    assert h1 >= (1.0 - gamma) * h - 1e-9 * (1.0 + abs(h) + dist * dist)


def test_thinning_covers_every_point_with_few_discs():
    rng = np.random.default_rng(3)
    pts = np.vstack([wall_points(1.0, 0.0, 2.5, 400)[:, :2], rng.uniform(-2, 2, (300, 2))])
    centres, radii = thin_points(pts, 0.2)
    assert centres.shape[0] < pts.shape[0] / 3  # not one constraint per point
    d = np.hypot(pts[:, None, 0] - centres[None, :, 0], pts[:, None, 1] - centres[None, :, 1])
    assert bool(((d <= radii[None, :] + 1e-12).any(axis=1)).all())
    assert float(radii.max()) <= 0.2 * math.sqrt(2.0) + 1e-12
    assert thin_points(np.zeros((0, 2)), 0.2)[0].shape == (0, 2)


def test_settings_validate_with_field_names():
    with pytest.raises(ConfigError, match="cbf.gamma"):
        CbfSettings(gamma=0.0)
    with pytest.raises(ConfigError, match="cbf.response_lag"):
        from_mapping(StackSettings, {"cbf": {"response_lag": 1.0}})
    with pytest.raises(ConfigError, match="cbf.solver"):
        CbfSettings(solver="")
    with pytest.raises(ConfigError, match="cbf.solver"):
        from_mapping(StackSettings, {"cbf": {"solver": 3}})
    with pytest.raises(ConfigError, match="cbf.acceleration_limits"):
        from_mapping(StackSettings, {"cbf": {"acceleration_limits": "yes"}})


# ------------------------------------------------------------------ the filter


@pytest.mark.parametrize("model", ["unicycle", "holonomic"])
def test_a_command_that_keeps_every_barrier_passes_unchanged(model):
    g = guard(model)
    cmd = Twist2D(1.0, 0.2) if model == "unicycle" else Twist2D(0.8, 0.2, 0.3)
    inp = make_input(command=cmd)  # the corridor: walls 2 m either side
    res = g.apply(inp)
    assert res.action == Action.PASS and res.reason == Reason.CLEAR
    assert res.command is inp.command
    assert res.evidence["qp_status"] == "not_needed"
    assert res.evidence["n_obstacles"] > 0 and res.evidence["min_h"] > 0.0


def test_driving_straight_at_an_agent_is_slowed_so_the_barrier_condition_holds():
    g = guard(acceleration_limits=False, response_lag=0.0)  # the ideal base: u is the command
    obj = agent(1.6, 0.0)
    res = g.apply(make_input(far_walls(), objects=(obj,)))
    assert res.action == Action.LIMIT and res.reason == Reason.CBF_FILTERED
    assert 0.0 < res.command.v < 1.0
    assert res.speed_limit_mps == pytest.approx(res.command.speed)
    u = point_velocity(g, res.command)
    ax, ay, b = row_of(g, obj)
    assert ax * u[0] + ay * u[1] >= b - 1e-9
    assert ax * 1.0 + ay * 0.0 < b  # the nominal did not satisfy the row
    # ... and the exact one-period condition holds for every agent velocity within delta
    for a in np.linspace(0.0, 2.0 * math.pi, 16, endpoint=False):
        w = (g.settings.agent_velocity_error_mps * math.cos(a), g.settings.agent_velocity_error_mps * math.sin(a))
        assert barrier_slack(g, obj, u, w) >= -1e-9
    assert res.evidence["max_violation"] <= VERIFY_TOL
    assert res.evidence["n_active"] >= 1 and "agent1" in str(res.evidence["active"])


@pytest.mark.parametrize("lag", [0.0, 0.25, 0.5])
def test_with_the_base_model_the_average_velocity_keeps_the_barrier(lag):
    """The base ramps from the measured velocity to the command: every lag in [0, response_lag] is safe."""
    g = guard(response_lag=lag)
    obj = agent(1.4, 0.3)
    measured = Twist2D(0.6, 0.0)
    res = g.apply(make_input(far_walls(), command=Twist2D(1.0, 0.0), measured=measured, objects=(obj,)))
    assert res.action == Action.LIMIT, res.evidence
    z = point_velocity(g, res.command)  # inside the reachable interval: the base reaches the command
    um = point_velocity(g, measured)
    for lam in np.linspace(0.0, lag, 5):
        u = (lam * um[0] + (1 - lam) * z[0], lam * um[1] + (1 - lam) * z[1])
        assert barrier_slack(g, obj, u) >= -1e-6, lam
    # reachable in one period: no faster than measured + accel*dt, no slower than measured - decel*dt
    assert measured.v - ROBOT.max_decel_mps2 * DT - 1e-12 <= res.command.v <= measured.v + ROBOT.max_accel_mps2 * DT


@pytest.mark.parametrize("model", ["unicycle", "holonomic"])
def test_every_solution_satisfies_every_constraint_to_1e6(model):
    rng = np.random.default_rng(7)
    g = guard(model)
    solved = 0
    for _ in range(400):
        k = int(rng.integers(1, 25))
        xy = np.column_stack([rng.uniform(1.1, 3.0, k), rng.uniform(-1.5, 1.5, k)])
        obs = Obstacles(xy, rng.uniform(0.0, 0.3, k), rng.normal(0.0, 0.3, (k, 2)), np.full(k, 0.3),
                        tuple(f"o{i}" for i in range(k)))
        cmd = Twist2D(float(rng.uniform(0, 1)), float(rng.uniform(-1, 1)),
                      float(rng.uniform(-0.5, 0.5)) if model == "holonomic" else 0.0)
        meas = Twist2D(float(rng.uniform(0, 1)), float(rng.uniform(-1, 1)),
                       float(rng.uniform(-0.5, 0.5)) if model == "holonomic" else 0.0)
        out = g.filter_command(obs, cmd, meas)
        if out.evidence["qp_status"] == "solved":
            solved += 1
            assert out.evidence["max_violation"] <= VERIFY_TOL
            assert out.action in (Action.PASS, Action.LIMIT)
            # the sent command passes the filter unchanged: it satisfies every row
            again = g.filter_command(obs, out.command, meas)
            assert again.action == Action.PASS and again.command == out.command
    assert solved >= 10


def test_an_approaching_agent_tightens_the_constraint():
    g = guard(acceleration_limits=False, response_lag=0.0)
    still = g.apply(make_input(far_walls(), objects=(agent(2.0, 0.0),)))
    coming = g.apply(make_input(far_walls(), objects=(agent(2.0, 0.0, vx=-0.6),)))
    leaving = g.apply(make_input(far_walls(), objects=(agent(2.0, 0.0, vx=0.8),)))
    assert coming.command.v < still.command.v <= leaving.command.v
    assert leaving.action == Action.PASS


def test_the_velocity_error_bound_tightens_the_constraint():
    obj = agent(1.4, 0.0)
    v = [guard(acceleration_limits=False, response_lag=0.0, agent_velocity_error_mps=d).apply(
        make_input(far_walls(), objects=(obj,))).command.v for d in (0.0, 0.3, 0.6)]
    assert v[0] > v[1] > v[2]


def test_a_lidar_obstacle_ahead_slows_the_robot():
    g = guard(acceleration_limits=False, response_lag=0.0)
    pts = with_points(far_walls(), person_points(1.3, 0.0, n=24, radius_m=0.1))
    res = g.apply(make_input(pts))
    assert res.action == Action.LIMIT and res.command.v < 1.0
    assert res.evidence["n_obstacles"] >= 1 and str(res.evidence["active"]).startswith("cell(")


def test_registered_points_are_left_to_the_agent_barrier_and_floor_points_are_ignored():
    g = guard()
    person = person_points(1.8, 0.0)
    floor = np.column_stack([np.linspace(0.5, 2.0, 50), np.zeros(50), np.zeros(50)])
    res = g.apply(make_input(with_points(far_walls(), person, floor), objects=(agent(1.8, 0.0, radius_m=0.2),)))
    assert res.evidence["n_obstacles"] == 0 and res.evidence["n_agents"] == 1
    assert res.evidence["points_registered"] == person.shape[0]
    assert res.evidence["n_outside_height_band"] == 50


def test_the_holonomic_filter_slows_both_components_and_keeps_the_yaw_rate():
    g = guard("holonomic", acceleration_limits=False, response_lag=0.0)
    obj = agent(1.0, 1.0)
    cmd = Twist2D(0.7, 0.4, 0.7)
    res = g.apply(make_input(far_walls(), command=cmd, objects=(obj,)))
    assert res.action == Action.LIMIT
    assert 0.0 <= res.command.v <= cmd.v and 0.0 <= res.command.vy <= cmd.vy
    assert res.command.omega == cmd.omega
    ax, ay, b = row_of(g, obj)
    assert ax * res.command.v + ay * res.command.vy >= b - 1e-9
    assert ax * cmd.v + ay * cmd.vy < b
    assert barrier_slack(g, obj, (res.command.v, res.command.vy)) >= -1e-9


def test_the_unicycle_filter_may_turn_but_never_speeds_up():
    g = guard(acceleration_limits=False, response_lag=0.0, weight_omega=0.01)
    obj = agent(1.3, 0.25)
    res = g.apply(make_input(far_walls(), objects=(obj,)))
    assert res.action == Action.LIMIT
    assert res.command.omega < 0.0  # turns away from the agent on its left
    assert 0.0 <= res.command.v <= 1.0
    assert abs(res.command.omega) <= ROBOT.max_angular_rps


# ------------------------------------------------------------------ failures


def test_inside_an_obstacles_radius_is_infeasible():
    g = guard()
    res = g.apply(make_input(far_walls(), objects=(agent(0.6, 0.0),)))
    assert res.action == Action.STOP and res.reason == Reason.CBF_INFEASIBLE
    assert res.command == Twist2D(0.0, 0.0, 0.0) and res.speed_limit_mps == 0.0
    assert res.evidence["qp_status"] == "inside_obstacle" and res.evidence["min_h"] < 0.0


def test_no_command_that_keeps_every_barrier_is_infeasible():
    """An agent walking straight at the robot: even standing still breaks the condition."""
    g = guard()
    res = g.apply(make_input(far_walls(), command=Twist2D(0.5, 0.0), measured=Twist2D(0.0, 0.0),
                             objects=(agent(1.3, 0.0, vx=-1.3),)))
    assert res.action == Action.STOP and res.reason == Reason.CBF_INFEASIBLE
    assert res.evidence["qp_status"] == "infeasible"


def test_conflicting_constraints_are_infeasible_for_osqp_too():
    g = guard(solver="osqp")
    res = g.apply(make_input(far_walls(), command=Twist2D(0.5, 0.0), measured=Twist2D(0.0, 0.0),
                             objects=(agent(1.3, 0.0, vx=-1.3),)))
    assert res.action == Action.STOP and res.reason == Reason.CBF_INFEASIBLE


def _violating_input():
    return make_input(far_walls(), measured=Twist2D(0.5, 0.0), objects=(agent(1.4, 0.0),))


@pytest.mark.parametrize("answer, reason", [
    (QpResult(None, "daqp exitflag -4"), Reason.CBF_UNSOLVED),
    (QpResult(np.array([1.0, 0.0]), "solved"), Reason.CBF_UNVERIFIED),       # the nominal: violates a row
    (QpResult(np.array([0.3, 0.0, 0.0]), "solved"), Reason.CBF_UNVERIFIED),  # not a 2-vector
    (QpResult(np.array([math.nan, 0.0]), "solved"), Reason.CBF_UNVERIFIED),
    (QpResult(np.array([-0.5, 0.0]), "solved"), Reason.CBF_UNVERIFIED),      # outside the box
])
def test_a_failed_or_wrong_solve_stops(monkeypatch, answer, reason):
    g = guard()
    monkeypatch.setattr(g.backend, "solve", lambda *a, **k: answer)
    res = g.apply(_violating_input())
    assert res.action == Action.STOP and res.reason == reason
    assert res.command == Twist2D(0.0, 0.0, 0.0)


def test_a_solver_that_raises_stops_unsolved(monkeypatch):
    g = guard()

    def boom(*a, **k):
        raise RuntimeError("solver crashed")
    monkeypatch.setattr(g.backend, "solve", boom)
    res = g.apply(_violating_input())
    assert res.action == Action.STOP and res.reason == Reason.CBF_UNSOLVED
    assert "RuntimeError" in str(res.evidence["qp_status"])


def test_an_internal_error_stops_and_does_not_raise(monkeypatch):
    g = guard()
    monkeypatch.setattr(g, "barrier_rows", lambda *a: 1 / 0)
    res = g.apply(_violating_input())
    assert res.action == Action.STOP and res.reason == Reason.GUARD_ERROR


@pytest.mark.parametrize("change, reason", [
    ({"command": Twist2D(math.nan, 0.0)}, Reason.NONFINITE_COMMAND),
    ({"command": Twist2D(1.0, math.inf)}, Reason.NONFINITE_COMMAND),
    ({"measured": Twist2D(math.inf, 0.0)}, Reason.NONFINITE_ODOMETRY),
    ({"points_age_s": 1.0}, Reason.STALE_POINTS),
    ({"points_age_s": -1.0}, Reason.STALE_POINTS),
    ({"odom_age_s": 1.0}, Reason.STALE_ODOMETRY),
    ({"points": None}, Reason.NO_POINTS),
    ({"points": np.array([[1.0, math.nan, 0.5]])}, Reason.NONFINITE_POINTS),
    ({"objects": (agent(math.nan, 0.0),)}, Reason.NONFINITE_OBJECTS),
    ({"time_s": math.nan}, Reason.MALFORMED_INPUT),
    ({"speed_limit_mps": -1.0}, Reason.MALFORMED_INPUT),
    ({"registered_mask": np.zeros(3, dtype=bool)}, Reason.MALFORMED_INPUT),
])
def test_bad_or_stale_input_stops(change, reason):
    res = guard().apply(make_input(**change))
    assert res.action == Action.STOP and res.reason == reason
    assert res.command == Twist2D(0.0, 0.0, 0.0)


# ------------------------------------------------------------------ solvers


def test_osqp_and_daqp_agree_and_osqp_in_place_updates_use_fresh_data():
    """A row with an exact zero coefficient, then the same slot non-zero: the fixed pattern keeps it."""
    rng = np.random.default_rng(11)
    d, o = DaqpBackend(), OsqpBackend()
    weights, lo, hi = np.array([1.0, 0.05]), np.array([0.0, -1.5]), np.array([1.0, 1.5])
    problems = [(np.array([[-0.3, 0.0]]), np.array([-0.12]))]  # straight ahead: ay = 0 exactly
    problems += [(rng.normal(size=(m, 2)), rng.normal(size=m) - 1.0) for m in (1, 5, 12, 40)]
    problems += [(np.array([[-0.3, 0.25]]), np.array([-0.12]))]
    for A, b in problems:
        target = np.array([1.0, 0.2])
        rd, ro = d.solve(weights, target, A, b, lo, hi, None), o.solve(weights, target, A, b, lo, hi, None)
        assert rd.status == ro.status
        if rd.status == "solved":
            assert ro.x is not None and rd.x is not None
            np.testing.assert_allclose(ro.x, rd.x, atol=1e-6)
            assert float((b - A @ ro.x).max()) <= VERIFY_TOL
    assert o._rows >= 40  # grew to fit the largest problem


@pytest.mark.parametrize("solver", ["daqp", "osqp"])
def test_warm_start_gives_the_same_solution(solver):
    from g2nav_safe.bench import cbf_filter_case

    s = from_mapping(StackSettings, {"cbf": {"solver": solver}})
    g, obs, cmd, meas = cbf_filter_case(s)
    cold = g.filter_command(obs, cmd, meas)
    warm = g.filter_command(obs, cmd, meas)
    assert cold.evidence["n_constraints"] == 30 and cold.evidence["qp_status"] == "solved"
    assert warm.command.v == pytest.approx(cold.command.v, abs=1e-7)
    assert warm.command.omega == pytest.approx(cold.command.omega, abs=1e-6)


# ------------------------------------------------------------------ registry and pipeline


def test_cbf_is_registered():
    chain = make_chain(dataclasses.replace(SETTINGS, guards=dataclasses.replace(SETTINGS.guards,
                                                                                 stages=("input", "reflex", "cbf"))))
    assert chain.names == ("input", "reflex", "cbf")


def test_the_command_the_stack_sends_satisfies_the_cbf_rows():
    """The CBF stage is last and judges the candidate once: what it lets through is sent, and
    that command satisfies the rows it built (:attr:`CbfQpGuard.last_problem`)."""
    from g2nav_safe.perception.types import PerceptionResult
    from g2nav_safe.pipeline import ControlStack, CycleInput
    from g2nav_safe.types import Frame, Pose2D

    s = from_mapping(StackSettings, {"planner": {"name": "straight", "fallback": []},
                                     "guards": {"stages": ["input", "cbf"]}})
    stack = ControlStack(s)
    cbf = [g for g in stack.guards.stages if isinstance(g, CbfQpGuard)]
    assert len(cbf) == 1 and stack.guards.names[-1] == "cbf"
    outs = []
    measured = Twist2D(0.0, 0.0)
    for k in range(12):
        t = T0 + k * DT
        obj = agent(2.2 - 0.05 * k, 0.1, vx=-0.3)
        out = stack.step(CycleInput(time_s=t, pose=Pose2D(0.0, 0.0, 0.0, Frame.ODOM), measured=measured,
                                    odom_stamp_s=t, goal=Pose2D(8.0, 0.0, 0.0, Frame.ODOM),
                                    perception=PerceptionResult.of_points(far_walls(), t, (obj,))))
        res = [r for r in out.guard.results if r.guard == "cbf"]
        assert len(res) == 1
        problem = cbf[0].last_problem
        assert problem is not None
        if res[0].action != Action.STOP:
            assert out.command == res[0].command
            assert problem.satisfied(out.command), (problem.violation(out.command), res[0].evidence)
        measured = out.command
        outs.append((out, res[0]))
    assert any(r.action in (Action.LIMIT, Action.STOP) for _, r in outs)
    assert any(o.command.v > 0.05 for o, _ in outs)


def test_without_a_cbf_stage_the_stack_has_no_cbf_guard():
    from g2nav_safe.pipeline import ControlStack

    assert not any(isinstance(g, CbfQpGuard) for g in ControlStack(StackSettings()).guards.stages)


# ------------------------------------------------------------------ closed loop


def _recording_stack() -> tuple[type, list]:
    """A ControlStack class that keeps each cycle's input and output, and the list it keeps them in."""
    from g2nav_safe.pipeline import ControlStack

    rows: list = []

    class Recording(ControlStack):
        def step(self, inp):
            out = super().step(inp)
            rows.append((inp, out))
            return out
    return Recording, rows


def _episode(monkeypatch, scenario: str, seed: int, stages: tuple[str, ...], exact_perception: bool):
    from g2nav_safe.sim import runner
    from g2nav_safe.sim.runner import RunOptions, TrackNoise, run_episode
    from g2nav_safe.sim.scenarios import build_scenario

    s = StackSettings()
    s = dataclasses.replace(s, planner=dataclasses.replace(s.planner, name="straight"),
                            guards=dataclasses.replace(s.guards, stages=stages))
    cls, rows = _recording_stack()
    monkeypatch.setattr(runner, "ControlStack", cls)
    opts = (RunOptions(seed=seed, odometry_noise=None, track_noise=TrackNoise(0.0, 0.0)) if exact_perception
            else RunOptions(seed=seed))
    sc = build_scenario(scenario, seed=seed)
    return sc, s, run_episode(sc, s, opts), rows


def barrier_along_episode(sc, s, res, rows) -> tuple[int, int, int, float]:
    """Check ``h_{k+1} >= (1 - gamma) h_k`` for every tracked agent and every cycle the QP was feasible.

    Ground truth: the robot's logged poses (the look-ahead point) and the people's logged
    positions. Cycles where the agent's actual velocity over the period differs from the
    tracked one by more than ``delta`` break the filter's assumption and are counted apart.

    Returns:
        ``(checked, violations, outside_the_velocity_bound, worst_slack)``.
    """
    cb, rb = s.cbf, s.robot
    dt = 1.0 / s.control_rate_hz
    l = cb.lookahead_m if rb.model == "unicycle" else 0.0
    xy = np.vstack([sc.start.xy, res.log.robot_xy])  # row k: before loop iteration k
    th = np.concatenate([[sc.start.theta], res.log.robot_theta])
    p = xy + l * np.column_stack([np.cos(th), np.sin(th)])
    checked = violations = outside = 0
    worst = math.inf
    for k in range(1, len(rows)):
        inp, out = rows[k]
        final = [r for r in (out.guard.results if out.guard else ()) if r.guard == "cbf"]
        if not final or final[0].action == Action.STOP or out.guard.action == Action.STOP:
            continue  # infeasible (or bad input): no guarantee this cycle
        for obj in (inp.perception.objects if inp.perception is not None else ()):
            track = res.people_xy.get(obj.object_id)
            if track is None or np.isnan(track[k - 1]).any() or np.isnan(track[k]).any():
                continue
            r = obj.radius_m + rb.footprint_radius_m + cb.safety_margin_m + l
            h0 = float(np.sum((p[k] - track[k - 1]) ** 2) - r * r)
            h1 = float(np.sum((p[k + 1] - track[k]) ** 2) - r * r)
            c, sn = math.cos(th[k]), math.sin(th[k])
            w_pred = np.array([c * obj.velocity[0] - sn * obj.velocity[1], sn * obj.velocity[0] + c * obj.velocity[1]])
            if float(np.hypot(*((track[k] - track[k - 1]) / dt - w_pred))) > cb.agent_velocity_error_mps:
                outside += 1
                continue
            slack = h1 - (1.0 - cb.gamma) * h0
            worst = min(worst, slack)
            checked += 1
            violations += slack < -1e-6
    return checked, violations, outside, worst


@pytest.mark.parametrize("scenario", ["crossing", "step-in"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_closed_loop_the_outgoing_command_keeps_the_barrier_condition(monkeypatch, scenario, seed):
    sc, s, res, rows = _episode(monkeypatch, scenario, seed, ("input", "cbf"), exact_perception=True)
    checked, violations, outside, worst = barrier_along_episode(sc, s, res, rows)
    assert checked >= 40, (checked, outside)
    assert violations == 0, (worst, checked)
    assert outside <= max(3, checked // 20)  # the assumption |w - w_pred| <= delta holds nearly always
    assert res.metrics["collisions"] == 0


@pytest.mark.parametrize("scenario", ["crossing", "step-in"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_closed_loop_no_guard_collides_and_the_cbf_does_not(monkeypatch, scenario, seed):
    _, _, none, _ = _episode(monkeypatch, scenario, seed, ("input",), exact_perception=False)
    assert none.metrics["collisions"] >= 1, none.metrics
    for stages in (("input", "cbf"), ("input", "reflex", "cbf")):
        _, _, res, _ = _episode(monkeypatch, scenario, seed, stages, exact_perception=False)
        m = res.metrics
        assert m["collisions"] == 0, (stages, m["collisions_by_kind"], m["intervention_cycles_by_reason"])
        assert m["success"] is True, (stages, m)
        assert any("cbf" in reason for reason in m["intervention_cycles_by_reason"]) or "reflex" in stages


# ------------------------------------------------------------------ the rows of the last apply, the QP registry


@pytest.mark.parametrize("model", ["unicycle", "holonomic"])
@pytest.mark.parametrize("x", [0.9, 1.3, 2.0, 4.0])
def test_the_command_let_through_satisfies_the_rows_of_the_last_apply(model, x):
    g = guard(model)
    assert g.last_problem is None
    cmd = Twist2D(1.0, 0.2, 0.3 if model == "holonomic" else 0.0)
    inp = make_input(with_points(far_walls(), person_points(x, 0.0)), command=cmd, measured=Twist2D(0.8, 0.1),
                     objects=(agent(x - 0.3, 0.6, vx=-0.5),))
    res = g.apply(inp)
    problem = g.last_problem
    assert problem is not None and problem.holonomic == (model == "holonomic")
    assert problem.A.shape == (problem.b.shape[0], 2) and len(problem) == problem.b.shape[0]
    assert len(problem.labels) == problem.h.shape[0] == res.evidence["n_obstacles"] + res.evidence["n_agents"]
    if res.action == Action.STOP:
        return
    assert problem.stage == ("nominal" if res.action == Action.PASS else "qp")
    assert problem.satisfied(res.command, VERIFY_TOL)
    # the rows are the real constraint: the unfiltered nominal breaks them when the filter acted
    if res.action == Action.LIMIT and problem.stage == "qp":
        assert not problem.satisfied(cmd, 1e-9) or res.command.speed < cmd.speed


def test_the_rows_are_recorded_for_a_pass_and_cleared_by_bad_input():
    g = guard()
    res = g.apply(make_input(far_walls(), command=Twist2D(0.3, 0.0)))
    assert res.action == Action.PASS and g.last_problem is not None
    assert g.last_problem.satisfied(res.command)
    g.apply(make_input(far_walls(), command=Twist2D(math.nan, 0.0)))
    assert g.last_problem is None


def test_a_violating_command_fails_the_rows():
    g = guard(acceleration_limits=False, response_lag=0.0)
    inp = make_input(far_walls(), objects=(agent(1.6, 0.0),))
    res = g.apply(inp)
    problem = g.last_problem
    assert res.action == Action.LIMIT and problem is not None and problem.stage == "qp"
    assert problem.satisfied(res.command) and not problem.satisfied(Twist2D(1.0, 0.0))
    assert problem.violation(Twist2D(1.0, 0.0)) > 1e-3
    assert problem.row_label(0).startswith("agent")


def test_the_qp_backend_registry_names_what_exists_and_what_is_missing(monkeypatch):
    from g2nav_safe.errors import ConfigError, MissingDependency
    from guards.cbf import backends

    avail = backends.available_backends()
    assert avail[:2] == ["daqp", "osqp"]
    assert isinstance(backends.make_backend("daqp"), DaqpBackend)
    with pytest.raises(backends.QpBackendNotFound) as e:
        backends.make_backend("gurobi-ish")
    assert isinstance(e.value, ConfigError) and e.value.field == "cbf.solver"
    assert "daqp" in str(e.value) and "osqp" in str(e.value) and str(e.value).startswith("cbf.solver")
    monkeypatch.setitem(__import__("sys").modules, "osqp", None)  # import osqp raises ImportError
    with pytest.raises(MissingDependency) as m:
        backends.make_backend("osqp")
    assert m.value.module == "osqp" and m.value.extra == "osqp" and "g2nav-safe[osqp]" in str(m.value)
    assert "osqp" not in backends.available_backends()


def test_cbf_solver_takes_any_registry_name_and_the_registry_refuses_an_unknown_one():
    """config checks structure only; the QP backend registry decides when the stage is built."""
    from guards.cbf import backends

    pytest.importorskip("qpsolvers")
    if "qpsolvers:osqp" not in backends.available_backends():
        pytest.skip("qpsolvers has no osqp solver here")
    stages = {"guards": {"stages": ["input", "reflex", "cbf"]}}
    ok = from_mapping(StackSettings, {**stages, "cbf": {"solver": "qpsolvers:osqp"}})
    chain = make_chain(ok)
    assert chain.stages[-1].backend.name == "qpsolvers:osqp"
    bad = from_mapping(StackSettings, {**stages, "cbf": {"solver": "nope"}})  # structure is fine
    with pytest.raises(backends.QpBackendNotFound) as e:
        make_chain(bad)
    assert isinstance(e.value, ConfigError) and e.value.field == "cbf.solver" and e.value.value == "nope"
    msg = str(e.value)
    assert msg.startswith("cbf.solver: got 'nope'")
    for name in backends.available_backends():
        assert name in msg
    assert "qpsolvers:osqp" in e.value.available


def test_a_qpsolvers_backend_solves_the_same_qp():
    pytest.importorskip("qpsolvers")
    from guards.cbf import backends

    names = [n for n in backends.available_backends() if n.startswith(backends.QPSOLVERS_PREFIX)]
    assert names, "qpsolvers is installed, so at least one of its solvers should be"
    inp = make_input(far_walls(), objects=(agent(1.6, 0.1),))
    ideal = dataclasses.replace(CBF, acceleration_limits=False, response_lag=0.0)
    ref = guard(acceleration_limits=False, response_lag=0.0).apply(inp)
    assert ref.action == Action.LIMIT
    for name in names:
        g = CbfQpGuard(ideal, ROBOT, SETTINGS.costmap, SETTINGS.reflex_zone, DT, backend=name)
        assert g.backend.name == name
        res = g.apply(inp)
        assert res.action == Action.LIMIT, (name, res.evidence)
        assert res.command.v == pytest.approx(ref.command.v, abs=1e-4)
        assert res.command.omega == pytest.approx(ref.command.omega, abs=1e-3)
        assert g.last_problem is not None and g.last_problem.satisfied(res.command)
