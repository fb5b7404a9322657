"""The obstacle memory inside the control stack: fed once per cloud, seen by the guards and the costmap,
and, in closed loop, the low box in the LiDAR's blind zone that was hit without it."""

from __future__ import annotations

import numpy as np
import pytest

from g2nav_safe.config import StackSettings, from_mapping
from g2nav_safe.memory import OBSTACLE, MemoryView
from g2nav_safe.perception.types import PerceptionResult
from g2nav_safe.pipeline import ControlStack, CycleInput
from g2nav_safe.sim.runner import run_episode
from g2nav_safe.sim.scenarios import Scenario
from g2nav_safe.sim.world import Region, Segment, World
from g2nav_safe.types import Frame, Pose2D, Twist2D
from guards.audit import MemoryAuditSink
from guards.base import Action

GOAL = Pose2D(10.0, 0.0, 0.0)
_g = np.linspace(-6.0, 6.0, 13)
GROUND = np.column_stack([np.repeat(_g, 13), np.tile(_g, 13), np.zeros(169)])
#: the top edge of a low box, as the LiDAR sees it from 3 m (robot frame)
BOX_FACE = np.column_stack([np.full(7, 3.0), np.linspace(-0.3, 0.3, 7), np.full(7, 0.12)])


def settings(memory: bool, **more: object) -> StackSettings:
    return from_mapping(StackSettings, {"planner": {"name": "straight"}, "guards": {"stages": ["input", "reflex"]},
                                        "memory": {"enabled": memory}, **more})


def cycle(t: float, pose: Pose2D, points: np.ndarray, v: float = 1.0) -> CycleInput:
    return CycleInput(time_s=t, pose=pose, measured=Twist2D(v, 0.0), odom_stamp_s=t, goal=GOAL,
                      perception=PerceptionResult.of_points(points, t))


def drive_up_to_the_box(stack: ControlStack) -> list:
    """Frame 1 sees the box 3 m ahead; then the robot is 1.9 m on and the box is out of view."""
    outs = [stack.step(cycle(0.0, Pose2D(0.0, 0.0, 0.0), np.concatenate([BOX_FACE, GROUND])))]
    outs.append(stack.step(cycle(0.1, Pose2D(1.9, 0.0, 0.0), GROUND)))
    return outs


def test_the_reflex_zone_brakes_for_a_remembered_box_the_frame_no_longer_holds() -> None:
    sink = MemoryAuditSink()
    stack = ControlStack(settings(True), audit=sink)
    outs = drive_up_to_the_box(stack)
    assert outs[0].guard.action == Action.PASS  # 3 m ahead: beyond the 1.5 m zone
    last = outs[1].guard
    assert last.action == Action.BRAKE and last.guard == "reflex"
    reflex = next(r for r in last.results if r.guard == "reflex")
    assert reflex.evidence["points_remembered_hit"] >= 3
    assert reflex.evidence["n_remembered"] >= 5  # the face's voxels (7 points, 0.1 m apart)
    # the audit record of the trigger says how many points were remembered
    rec = next(r for r in sink.records if r.get("guard") == "reflex" and r.get("action") == "BRAKE")
    assert rec["evidence"]["points_remembered_hit"] >= 3
    # and the costmap of that cycle has the box lethal 1.1 m ahead
    cm = outs[1].costmap
    assert cm is not None and float(cm.value(np.array([[1.1, 0.0]]))[0]) >= 0.99 * float(cm.value(
        np.array([[1.1, 0.0]])).max())


def test_without_memory_the_box_is_forgotten() -> None:
    stack = ControlStack(settings(False))
    outs = drive_up_to_the_box(stack)
    assert stack.memory is None
    assert outs[1].guard.action == Action.PASS


def test_the_guards_get_the_memory_seen_from_the_cycle_pose() -> None:
    stack = ControlStack(settings(True))
    drive_up_to_the_box(stack)
    assert stack.memory is not None
    view = stack._memory_view(Pose2D(1.9, 0.0, 0.0))
    assert isinstance(view, MemoryView)
    assert view.cell_state(np.array([[1.1, 0.0]]))[0] == OBSTACLE


def test_one_cloud_is_learnt_once_and_reset_forgets() -> None:
    stack = ControlStack(settings(True))
    inp = cycle(0.0, Pose2D(0.0, 0.0, 0.0), np.concatenate([BOX_FACE, GROUND]))
    stack.step(inp)
    assert stack.memory is not None
    first = stack.memory.last_update
    stack.follow(inp)  # the same cloud again: not fed twice
    assert stack.memory.last_update is first
    stack.reset()
    assert len(stack.memory) == 0
    out = stack.step(cycle(0.0, Pose2D(1.9, 0.0, 0.0), GROUND))  # time may start again
    assert out.guard.action == Action.PASS


def test_a_cloud_the_memory_refuses_does_not_break_the_cycle() -> None:
    stack = ControlStack(settings(True))
    stack.step(cycle(1.0, Pose2D(0.0, 0.0, 0.0), np.concatenate([BOX_FACE, GROUND])))
    out = stack.step(cycle(0.5, Pose2D(1.9, 0.0, 0.0), GROUND))  # time went backwards
    assert out.command.v == 0.0  # the guards refuse the cycle; no traceback
    assert out.guard is not None and out.guard.action >= Action.BRAKE


# -- closed loop ----------------------------------------------------------------------------------------

def _box(cx: float, cy: float, hx: float, hy: float, h: float) -> tuple[Segment, ...]:
    c = [(cx - hx, cy - hy), (cx + hx, cy - hy), (cx + hx, cy + hy), (cx - hx, cy + hy)]
    return tuple(Segment(c[i], c[(i + 1) % 4], z_max_m=h, label="low box") for i in range(4))


def low_box(seed: int) -> Scenario:
    """A 0.15 m box 0.4 x 0.6 m on the straight path to the goal, 5.5-6.5 m ahead."""
    rng = np.random.default_rng(seed)
    world = World(_box(6.0 + rng.uniform(-0.5, 0.5), rng.uniform(-0.1, 0.1), 0.2, 0.3, 0.15),
                  regions=(Region(((-2.0, -5.0), (14.0, -5.0), (14.0, 5.0), (-2.0, 5.0)), "floor"),))
    return Scenario("low-box-memory", "a low box in the blind zone", world, (),
                    Pose2D(0.0, 0.0, 0.0, Frame.ODOM), (10.0, 0.0), 14.0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_low_box_is_hit_without_memory_and_not_with_it(seed: int) -> None:
    without = run_episode(low_box(seed), settings(False)).metrics
    assert without["collisions"] >= 1  # the failure of issue 10: seen from 2-5 m, hit at speed
    with_memory = run_episode(low_box(seed), settings(True)).metrics
    assert with_memory["collisions"] == 0
    assert with_memory["termination"] != "error"


def test_the_bench_has_the_memory_update_figure() -> None:
    from g2nav_safe.bench import memory_case
    from g2nav_safe.memory import MemoryUpdate

    name, update, target, _, _ = memory_case(5)
    assert "obstacle memory update" in name and target == 3e-3
    ups = [update() for _ in range(3)]
    assert all(isinstance(u, MemoryUpdate) for u in ups)
    assert ups[-1].n_voxels > 100 and ups[-1].n_seen > 100  # the corridor's walls and people
