"""The guard chain: most restrictive wins, limits compose, audit records only when they say something."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from g2nav_safe.config import GuardSettings, StackSettings
from g2nav_safe.errors import G2NavError, InputError
from g2nav_safe.types import ZERO_TWIST, CostInjection, Twist2D
from guards import GuardNotAvailable, GuardNotFound, make_chain, make_guard
from guards.base import Action, GuardInput, GuardResult, Reason
from guards.chain import GuardChain, limit_command
from guards.input_check import InputCheckGuard
from guards.reflex_zone import ReflexZoneGuard
from tests.guards.inputs import SETTINGS, corridor, make_input, person_points, with_points


class Scripted:
    """A guard that returns a fixed action (and records what it saw)."""

    def __init__(self, name: str, action: Action = Action.PASS, reason: Reason = Reason.CLEAR,
                 limit: float = math.inf, injection: CostInjection | None = None) -> None:
        self.name = name
        self.action, self.reason, self.limit, self.injection = action, reason, limit, injection
        self.seen: list[GuardInput] = []
        self.resets = 0

    def apply(self, inp: GuardInput) -> GuardResult:
        self.seen.append(inp)
        cmd = ZERO_TWIST if self.action >= Action.BRAKE else inp.command
        return GuardResult(self.name, self.action, self.reason, self.limit, cmd, inp.trajectory,
                           {"n": 1}, self.injection)

    def reset(self) -> None:
        self.resets += 1


class Raising:
    name = "broken"

    def apply(self, inp: GuardInput) -> GuardResult:
        raise ZeroDivisionError("oops")


class ReturnsNone:
    name = "sloppy"

    def apply(self, inp: GuardInput):
        return None


def test_most_restrictive_action_wins_whatever_the_order():
    for order in ([Action.PASS, Action.STOP, Action.LIMIT, Action.BRAKE],
                  [Action.BRAKE, Action.LIMIT, Action.STOP, Action.PASS]):
        stages = [Scripted(f"g{i}", a, Reason.HOLDING if a else Reason.CLEAR,
                           0.5 if a == Action.LIMIT else math.inf) for i, a in enumerate(order)]
        res = GuardChain(stages).apply(make_input())
        assert res.action == Action.STOP
        assert res.guard == stages[order.index(Action.STOP)].name
        assert res.command == ZERO_TWIST and res.speed_limit_mps == 0.0


def test_all_pass_lets_the_command_through_unchanged():
    inp = make_input(command=Twist2D(0.8, 0.2))
    res = GuardChain([Scripted("a"), Scripted("b")]).apply(inp)
    assert (res.action, res.reason) == (Action.PASS, Reason.CLEAR)
    assert res.command == Twist2D(0.8, 0.2) and res.speed_limit_mps == math.inf


def test_limit_scales_the_speed_and_keeps_the_curvature():
    res = GuardChain([Scripted("slow", Action.LIMIT, Reason.CLEAR, 0.4)]).apply(
        make_input(command=Twist2D(0.8, 0.4)))
    assert res.action == Action.LIMIT and res.speed_limit_mps == 0.4
    assert res.command.v == pytest.approx(0.4) and res.command.omega == pytest.approx(0.2)
    assert res.command.omega / res.command.v == pytest.approx(0.4 / 0.8)


def test_lowest_limit_decides_between_limits():
    res = GuardChain([Scripted("a", Action.LIMIT, limit=0.6), Scripted("b", Action.LIMIT, limit=0.3)]).apply(
        make_input())
    assert res.guard == "b" and res.speed_limit_mps == 0.3 and res.command.speed == pytest.approx(0.3)


def test_each_stage_sees_the_limit_and_command_left_by_the_previous_ones():
    first = Scripted("first", Action.LIMIT, limit=0.5)
    second = Scripted("second")
    GuardChain([first, second]).apply(make_input(command=Twist2D(1.0, 0.5), speed_limit_mps=0.9))
    assert first.seen[0].speed_limit_mps == 0.9 and first.seen[0].command.speed == pytest.approx(0.9)
    assert second.seen[0].speed_limit_mps == 0.5 and second.seen[0].command == Twist2D(0.5, 0.25)


def test_stages_after_a_stop_still_run_and_see_a_zero_command():
    later = Scripted("later")
    res = GuardChain([Scripted("stopper", Action.STOP, Reason.STALE_POINTS, 0.0), later]).apply(make_input())
    assert len(later.seen) == 1
    assert later.seen[0].command == ZERO_TWIST and later.seen[0].speed_limit_mps == 0.0
    assert res.reason == Reason.STALE_POINTS


def test_a_stage_that_raises_stops_the_robot_with_guard_error():
    after = Scripted("after")
    res = GuardChain([Scripted("ok"), Raising(), after]).apply(make_input())
    assert (res.action, res.guard, res.reason) == (Action.STOP, "broken", Reason.GUARD_ERROR)
    assert res.results[1].evidence["error"] == "ZeroDivisionError"
    assert len(after.seen) == 1 and res.command == ZERO_TWIST


def test_a_stage_returning_garbage_counts_as_guard_error():
    res = GuardChain([ReturnsNone()]).apply(make_input())
    assert (res.action, res.reason) == (Action.STOP, Reason.GUARD_ERROR)
    assert res.results[0].evidence["error"] == "InvalidResult"


def test_a_nan_speed_limit_from_a_stage_counts_as_guard_error():
    res = GuardChain([Scripted("nan", Action.LIMIT, limit=math.nan)]).apply(make_input())
    assert (res.action, res.reason) == (Action.STOP, Reason.GUARD_ERROR)


def test_records_only_for_non_pass_results_and_state_changes():
    g = Scripted("g")
    quiet = Scripted("quiet")
    chain = GuardChain([g, quiet])
    assert chain.apply(make_input(cycle=1)).records == ()            # PASS from the start: nothing
    g.action, g.reason = Action.BRAKE, Reason.UNREGISTERED_POINTS_IN_ZONE
    r2 = chain.apply(make_input(cycle=2)).records
    assert [(r["guard"], r["action"], r["state_change"]) for r in r2] == [("g", "BRAKE", True)]
    r3 = chain.apply(make_input(cycle=3)).records                      # still braking: logged, no change
    assert [(r["action"], r["state_change"]) for r in r3] == [("BRAKE", False)]
    g.reason = Reason.HOLDING
    r4 = chain.apply(make_input(cycle=4)).records                      # same action, new reason: a change
    assert [(r["reason"], r["state_change"]) for r in r4] == [("holding_after_trigger", True)]
    g.action, g.reason = Action.PASS, Reason.CLEAR
    r5 = chain.apply(make_input(cycle=5)).records                      # back to PASS: logged once
    assert [(r["action"], r["state_change"], r["cycle"]) for r in r5] == [("PASS", True, 5)]
    assert chain.apply(make_input(cycle=6)).records == ()


def test_records_carry_the_commands_in_and_out_and_the_evidence():
    chain = GuardChain([Scripted("slow", Action.LIMIT, limit=0.5)])
    rec = chain.apply(make_input(command=Twist2D(1.0, 0.2), time_s=12.5, cycle=9)).records[0]
    assert rec["cmd_in"] == {"v": 1.0, "omega": 0.2, "vy": 0.0}
    assert rec["cmd_out"]["v"] == pytest.approx(0.5) and rec["cmd_out"]["omega"] == pytest.approx(0.1)
    assert rec["evidence"] == {"n": 1} and rec["time_s"] == 12.5 and rec["cycle"] == 9


def test_reset_forgets_states_and_resets_the_stages():
    g = Scripted("g", Action.BRAKE, Reason.HOLDING)
    chain = GuardChain([g])
    chain.apply(make_input())
    g.action, g.reason = Action.PASS, Reason.CLEAR
    chain.reset()
    assert g.resets == 1
    assert chain.apply(make_input()).records == ()  # after reset PASS is the initial state: no record


def test_injections_are_collected_and_merged():
    a = CostInjection(np.array([[1.0, 0.0]]), np.array([8.0]), 0.4)
    b = CostInjection(np.array([[2.0, 0.0], [2.0, 1.0]]), np.array([2.0, 3.0]), 0.5)
    res = GuardChain([Scripted("a", injection=a), Scripted("b", injection=b)]).apply(make_input())
    assert res.injections == (a, b)
    merged = res.injection
    assert merged is not None and merged.points_xy.shape == (3, 2) and merged.radius_m == 0.5
    assert merged.costs.tolist() == [8.0, 2.0, 3.0]


#: the default stages without the blind zone (these inputs carry no obstacle memory)
REFLEX_ONLY = dataclasses.replace(SETTINGS, guards=GuardSettings(stages=("input", "reflex")))


def test_real_chain_brakes_for_a_person_and_records_it():
    chain = make_chain(REFLEX_ONLY)
    assert chain.apply(make_input(time_s=10.0, cycle=1)).action == Action.PASS
    res = chain.apply(make_input(with_points(corridor(), person_points(1.0, 0.0)), time_s=10.1, cycle=2))
    assert (res.action, res.guard, res.reason) == (Action.BRAKE, "reflex", Reason.UNREGISTERED_POINTS_IN_ZONE)
    assert res.injection is not None
    assert [r["guard"] for r in res.records] == ["reflex"]


def test_real_chain_stops_on_stale_points_from_both_stages():
    res = make_chain(REFLEX_ONLY).apply(make_input(points_age_s=5.0))
    assert (res.action, res.guard, res.reason) == (Action.STOP, "input", Reason.STALE_POINTS)
    assert [r.reason for r in res.results] == [Reason.STALE_POINTS, Reason.STALE_POINTS]


def test_limit_command_leaves_slow_commands_and_turns_in_place_alone():
    assert limit_command(Twist2D(0.3, 1.0), 0.5) == Twist2D(0.3, 1.0)
    assert limit_command(Twist2D(0.0, 1.0), 0.0) == Twist2D(0.0, 1.0)
    assert limit_command(Twist2D(1.0, 1.0), math.nan) == ZERO_TWIST
    held = limit_command(Twist2D(0.6, 0.3, 0.8), 0.5)  # holonomic: the speed is |(v, vy)|
    assert held.speed == pytest.approx(0.5) and held.omega == pytest.approx(0.15)


def test_chain_given_garbage_stops_without_raising():
    res = GuardChain([Scripted("a")]).apply("not an input")  # type: ignore[arg-type]
    assert (res.action, res.guard, res.reason) == (Action.STOP, "chain", Reason.GUARD_ERROR)
    assert res.command == ZERO_TWIST and len(res.records) == 1


def test_chain_refuses_something_that_is_not_a_guard():
    with pytest.raises(InputError):
        GuardChain([object()])  # type: ignore[list-item]


def test_empty_chain_passes():
    res = GuardChain([]).apply(make_input())
    assert (res.action, res.guard) == (Action.PASS, "chain")


# --- building guards by name ----------------------------------------------------------------------------

def test_make_guard_builds_the_named_guards():
    assert isinstance(make_guard("input", SETTINGS), InputCheckGuard)
    assert isinstance(make_guard("reflex", SETTINGS), ReflexZoneGuard)


def test_unknown_guard_name_lists_the_available_ones():
    with pytest.raises(GuardNotFound) as exc:
        make_guard("lidar", SETTINGS)
    assert isinstance(exc.value, G2NavError)
    assert exc.value.available == ["blind_zone", "cbf", "input", "reflex"]
    assert "blind_zone, cbf, input, reflex" in str(exc.value)


def test_a_known_guard_that_is_not_built_yet_says_so(monkeypatch):
    from guards import registry

    monkeypatch.setattr(registry, "_NOT_YET", {"vlm": "the VLM social guard"})
    with pytest.raises(GuardNotAvailable) as exc:
        make_guard("vlm", SETTINGS)
    assert "not available yet" in str(exc.value) and "VLM" in str(exc.value)


def test_make_chain_follows_the_configured_order():
    s = StackSettings(guards=GuardSettings(stages=("input", "reflex")))
    assert make_chain(s).names == ("input", "reflex")
    assert make_chain(StackSettings(guards=GuardSettings(stages=("input", "cbf")))).names == ("input", "cbf")


def test_brake_ramps_from_the_last_sent_command_at_the_chain_deceleration():
    inp = dataclasses.replace(make_input(), command=Twist2D(0.9, 0.2), last_sent=Twist2D(0.8, 0.4), dt_s=0.1)
    res = GuardChain([Scripted("b", Action.BRAKE, Reason.HOLDING)], brake_decel_mps2=2.0).apply(inp)
    assert res.action == Action.BRAKE
    assert res.command.v == pytest.approx(0.6) and res.command.omega == pytest.approx(0.3)  # curvature kept
    assert res.speed_limit_mps == pytest.approx(0.6)
    # never faster than the command it replaces
    slow = dataclasses.replace(inp, command=Twist2D(0.3, 0.0))
    assert GuardChain([Scripted("b", Action.BRAKE)], brake_decel_mps2=2.0).apply(slow).command.speed \
        == pytest.approx(0.3)
    # the default chain (no deceleration given) brakes to zero at once
    assert GuardChain([Scripted("b", Action.BRAKE)]).apply(inp).command == ZERO_TWIST


def test_a_stage_after_a_brake_judges_the_ramp_and_a_stop_stays_zero():
    inp = dataclasses.replace(make_input(), command=Twist2D(1.0, 0.0), last_sent=Twist2D(1.0, 0.0), dt_s=0.1)
    later = Scripted("later")
    res = GuardChain([Scripted("b", Action.BRAKE), later], brake_decel_mps2=2.5).apply(inp)
    assert later.seen[0].command.v == pytest.approx(0.75) and res.command.v == pytest.approx(0.75)
    res = GuardChain([Scripted("s", Action.STOP), Scripted("b", Action.BRAKE)], brake_decel_mps2=2.5).apply(inp)
    assert res.action == Action.STOP and res.command == ZERO_TWIST


def test_chain_refuses_a_deceleration_that_is_not_positive():
    with pytest.raises(InputError, match="brake_decel_mps2"):
        GuardChain([], brake_decel_mps2=0.0)
