"""The social-context stage in the simulator's closed loop: deterministic, latency in simulated time,
fail-safe with a broken backend, scores in the stack's input, the traversable mask from the camera's
labels, and the verification actions audited apart from the guards."""

from __future__ import annotations

import dataclasses
import types
from typing import Any

import numpy as np
import pytest

from g2nav_safe.config import StackSettings
from g2nav_safe.errors import ConfigError
from g2nav_safe.perception.types import PerceptionResult
from g2nav_safe.pipeline import ControlStack
from g2nav_safe.sim import runner
from g2nav_safe.sim.runner import RunOptions, SimTruth, run_episode
from g2nav_safe.sim.scenarios import build_scenario
from g2nav_safe.social import registry
from g2nav_safe.social.types import ObjectAssessment, SocialReply, SocialRequest
from g2nav_safe.types import Pose2D, TrackedObject, TraversableMask, Twist2D
from guards.audit import MemoryAuditSink


class StackSpy:
    """Wraps ``ControlStack.step``: the perception result the stack got each cycle, by time."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.seen: list[tuple[float, Any]] = []
        spy = self

        class Spied(ControlStack):
            def step(self, inp: Any) -> Any:
                spy.seen.append((inp.time_s, inp.perception))
                return super().step(inp)

        monkeypatch.setattr(runner, "ControlStack", Spied)

    def scores(self) -> list[tuple[float, dict[int, float | None]]]:
        return [(t, {o.object_id: o.score for o in p.objects}) for t, p in self.seen if p is not None]

    def first_scored_s(self) -> float | None:
        return next((t for t, s in self.scores() if any(v is not None for v in s.values())), None)


class RaisingBackend:
    name = "raising"
    nominal_latency_s = 0.0

    def __init__(self) -> None:
        self.calls = 0

    def assess(self, request: SocialRequest) -> SocialReply:
        self.calls += 1
        raise RuntimeError("the model server fell over")


class FailingBackend(RaisingBackend):
    name = "failing"

    def assess(self, request: SocialRequest) -> SocialReply:
        self.calls += 1
        return SocialReply.failed(request, self.name, "HTTP 500")


class FlaggingBackend(RaisingBackend):
    """Calls every object's depth and heading wrong (score 4)."""

    name = "flagging"

    def assess(self, request: SocialRequest) -> SocialReply:
        self.calls += 1
        return SocialReply(request.stamp_s, self.name, {
            o.object_id: ObjectAssessment(o.object_id, True, 4.0, depth_ok=False, heading_ok=False, reason="test")
            for o in request.objects})


def use_backend(monkeypatch: pytest.MonkeyPatch, backend: Any) -> None:
    """``make_backend`` gives ``backend`` for any name but ``none`` (the run still names a real backend)."""
    real = registry.make_backend

    def fake(name: str, settings: Any = None, *, camera: Any = None, field: str = "social.backend") -> Any:
        return None if name == "none" else backend

    monkeypatch.setattr(registry, "make_backend", fake)
    assert real is not fake


def short(name: str = "head-on-group", seed: int = 0, **options: Any) -> Any:
    return run_episode(build_scenario(name, seed=seed), None, RunOptions(seed=seed, max_time_s=8.0, **options))


def test_embedded_episode_is_deterministic_per_seed(monkeypatch: pytest.MonkeyPatch) -> None:
    spy = StackSpy(monkeypatch)
    a = short(social="embedded")
    first = spy.scores()
    spy.seen.clear()
    b = short(social="embedded")
    assert a.metrics == b.metrics
    np.testing.assert_array_equal(a.log.robot_xy, b.log.robot_xy)
    assert first == spy.scores()
    assert a.metrics["social_replies"] >= 7  # 1 Hz over 8 s
    assert a.social == "embedded"


def test_scores_reach_the_stack_and_none_leaves_them_default(monkeypatch: pytest.MonkeyPatch) -> None:
    spy = StackSpy(monkeypatch)
    short(social="embedded")
    scored = [s for _, s in spy.scores() if any(v is not None for v in s.values())]
    assert scored, "no score reached the stack"
    assert all(-1.0 <= v <= 5.0 for s in scored for v in s.values() if v is not None)
    spy.seen.clear()
    res = short(social="none")
    assert spy.first_scored_s() is None
    assert res.metrics["social_replies"] is None


def test_latency_is_honoured_in_simulated_time(monkeypatch: pytest.MonkeyPatch) -> None:
    spy = StackSpy(monkeypatch)
    short(social="embedded", social_latency_s=2.0)
    first = spy.first_scored_s()
    assert first is not None and first >= 2.0 - 1e-9
    spy.seen.clear()
    short(social="embedded", social_latency_s=0.0)
    assert spy.first_scored_s() == pytest.approx(0.0)


@pytest.mark.parametrize("backend", [RaisingBackend(), FailingBackend()], ids=["raises", "failed-replies"])
def test_a_failing_backend_keeps_every_default_and_the_same_guard_behaviour(
        monkeypatch: pytest.MonkeyPatch, backend: RaisingBackend) -> None:
    reference = short(social="none")
    use_backend(monkeypatch, backend)
    spy = StackSpy(monkeypatch)
    res = short(social="embedded")
    assert backend.calls >= 7
    assert spy.first_scored_s() is None
    assert res.metrics["social_failed"] == res.metrics["social_replies"] >= 7
    assert res.metrics["social_replies_applied"] == 0
    assert res.log.interventions == reference.log.interventions
    np.testing.assert_array_equal(res.log.robot_xy, reference.log.robot_xy)
    assert res.metrics["termination"] == reference.metrics["termination"]


def test_car_park_mask_comes_from_the_rendered_labels_not_the_ground_truth(
        monkeypatch: pytest.MonkeyPatch) -> None:
    truth_masks: list[TraversableMask] = []
    real = SimTruth.traversable_mask

    def marked(self: SimTruth, size_m: float, resolution_m: float) -> TraversableMask | None:
        m = real(self, size_m, resolution_m)
        if m is not None:
            truth_masks.append(m)
        return m

    monkeypatch.setattr(SimTruth, "traversable_mask", marked)
    spy = StackSpy(monkeypatch)
    short("car-park", social="embedded")
    masks = [p.traversable for _, p in spy.seen if p is not None and p.traversable is not None]
    assert masks, "the camera's labels gave no mask"
    assert any((~m.mask).any() for m in masks)  # the car park seen as off limits
    assert not any(m is t for m in masks for t in truth_masks)  # no ground-truth mask reached the stack
    spy.seen.clear()
    short("car-park", social="none")  # unchanged without a social stage: the ground truth's mask
    assert any(p.traversable is not None for _, p in spy.seen if p is not None)


def test_verification_actions_are_audited_as_social_records_not_interventions(
        monkeypatch: pytest.MonkeyPatch) -> None:
    backend = FlaggingBackend()
    use_backend(monkeypatch, backend)
    sink = MemoryAuditSink()
    res = run_episode(build_scenario("head-on-group", seed=0), None,
                      RunOptions(seed=0, max_time_s=6.0, social="embedded"), audit=sink)
    social = [r for r in sink.records if r["guard"] == "social"]
    m = res.metrics
    assert m["verify_depth_flags"] > 0 and m["verify_heading_flags"] > 0
    # the ground truth has no reregister and no tracker: every depth action skipped, counted, audited
    assert m["reregistrations"] == 0 and m["reregistrations_skipped"] == m["verify_depth_flags"]
    assert {r["action"] for r in social} == {"REREGISTER", "WIDEN_VELOCITY"}
    assert all(r["evidence"]["done"] is False for r in social)
    assert len(social) == m["verify_depth_flags"] + m["verify_heading_flags"]
    assert "social" not in m["intervention_cycles_by_guard"]
    assert m["intervention_cycles"] == len([e for e in res.log.interventions if e[2] != "PASS"])


def test_heading_flags_widen_the_stack_trackers_velocity(monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("open3d")
    from g2nav_safe.perception.tracking import Tracker

    widened: list[int] = []
    real = Tracker.inflate_velocity

    def counted(self: Tracker, track_id: int, zero: bool = False) -> Any:
        widened.append(int(track_id))
        return real(self, track_id, zero)

    monkeypatch.setattr(Tracker, "inflate_velocity", counted)
    use_backend(monkeypatch, FlaggingBackend())
    res = run_episode(build_scenario("crossing", seed=0), None,
                      RunOptions(seed=0, max_time_s=5.0, social="embedded", perception="stack"))
    assert res.metrics["verify_heading_flags"] > 0
    assert len(widened) == res.metrics["verify_heading_flags"]
    assert res.metrics["reregistrations"] + res.metrics["reregistrations_skipped"] == res.metrics["verify_depth_flags"]


@pytest.mark.parametrize("options, field", [
    ({"social": "gpt-7"}, "RunOptions.social"),
    ({"social": ""}, "RunOptions.social"),
    ({"social_rate_hz": 0.0}, "social_rate_hz"),
    ({"social_rate_hz": 100.0}, "social_rate_hz"),
    ({"social_latency_s": -1.0}, "social_latency_s"),
    ({"social_latency_s": float("nan")}, "social_latency_s"),
])
def test_bad_social_options_are_refused_naming_the_field(options: dict[str, Any], field: str) -> None:
    with pytest.raises(ConfigError) as err:
        RunOptions(**options)
    assert err.value.field == field


def test_social_none_from_the_settings_and_from_the_options_agree() -> None:
    s = StackSettings()
    off = dataclasses.replace(s, social=dataclasses.replace(s.social, backend="none"))
    assert RunOptions(social=None).social_name(off) == "none"
    assert RunOptions(social=None).social_name(s) == s.social.backend
    assert RunOptions().social_name(s) == runner.DEFAULT_SOCIAL == "none"


def test_the_picture_shows_each_score_and_rings_the_leader() -> None:
    import matplotlib.pyplot as plt

    from g2nav_safe.sim.render import build_figure
    from g2nav_safe.sim.runner import SnapshotObject

    res = short(social="embedded")
    assert res.snapshot_objects, "no objects kept at the snapshot"
    ef = build_figure(res)
    try:
        texts = [t.get_text() for t in ef.scores]
        assert len(texts) == len(res.snapshot_objects)
        for o, text in zip(res.snapshot_objects, texts):
            assert text.startswith(f"#{o.object_id} ")
    finally:
        plt.close(ef.figure)
    lead = dataclasses.replace(res, snapshot_objects=(SnapshotObject(7, np.array([3.0, 0.0]), -1.0, "person"),
                                                      SnapshotObject(8, np.array([4.0, 1.0]), None, "person")))
    ef = build_figure(lead)
    try:
        assert [t.get_text() for t in ef.scores] == ["#7 leader -1", "#8 3*"]
        assert any("leader" in t.get_text() for t in ef.legend.get_texts())
    finally:
        plt.close(ef.figure)
    ef = build_figure(dataclasses.replace(lead, social="none"))
    try:
        assert ef.scores == []
    finally:
        plt.close(ef.figure)


def _fake_episode(args: tuple[Any, int]) -> tuple[Any, dict[str, Any]]:
    """A sweep job without a simulation: the social rows lead one person for 2 s."""
    from g2nav_safe.sim import metrics as M
    from tests.sim.test_metrics import make_log

    row, seed = args
    social = None if row.social_label == "none" else M.SocialCounts(replies=3, applied=3, depth_flags=2,
                                                                     depth_true_flags=1, depth_positives=4,
                                                                     leader=[True] * 20)
    return row, {"seed": seed, **M.compute_metrics(make_log(social=social))}


def test_table_gets_a_row_per_social_backend(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
                                             tmp_path: Any) -> None:
    from g2nav_safe import cli
    from g2nav_safe.sim import sweep

    real = sweep.run_sweep
    monkeypatch.setattr(sweep, "run_sweep", lambda rows, seeds, **kw: real(rows, seeds, jobs=1, runner=_fake_episode))
    out = tmp_path / "t.json"
    assert cli.main(["table", "--seeds", "2", "--scenario", "crossing", "--social", "none,embedded", "--quiet",
                     "--json", str(out)]) == 0
    text = capsys.readouterr().out
    lines = [ln for ln in text.splitlines() if ln.startswith("| `crossing` | `casadi`")]
    assert len(lines) == 2 and "| `none` |" in lines[0] and "| `embedded` |" in lines[1]
    assert "| leader [s] |" in text and "--social none,embedded" in text
    import json

    rows = [r for r in json.loads(out.read_text())["rows"] if r["planner"] == "casadi"]
    assert [r["social"] for r in rows] == ["none", "embedded"]
    assert rows[1]["summary"]["verify_depth_recall"] == pytest.approx(2 / 8)  # pooled: 1+1 true of 4+4
    assert rows[1]["summary"]["verify_depth_precision"] == pytest.approx(2 / 4)
    assert rows[0]["summary"]["verify_depth_recall"] is None


@pytest.mark.parametrize("argv, message", [
    (["run", "--social", "embedded", "--social-rate-hz", "0"], "--social-rate-hz"),
    (["run", "--social", "embedded", "--social-latency-s", "-2"], "--social-latency-s"),
    (["run", "--social", "openai", "--vlm-url", "ftp://host"], "--vlm-url"),
    (["table", "--social", "embedded,gpt-7"], "--social"),
    (["table", "--social", ","], "--social"),
])
def test_bad_social_flags_are_refused_before_any_episode(argv: list[str], message: str,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    from g2nav_safe import cli

    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {message}")


def test_vlm_flags_replace_the_server_settings() -> None:
    from g2nav_safe import cli

    args = cli.build_parser().parse_args(["run", "--social", "openai", "--vlm-url", "http://127.0.0.1:9/v1",
                                          "--vlm-model", "tiny-vlm", "--social-latency-s", "2"])
    settings, options = cli._social_choice(args, StackSettings())
    assert (settings.social.server.base_url, settings.social.server.model) == ("http://127.0.0.1:9/v1", "tiny-vlm")
    assert options == {"social": "openai", "social_rate_hz": None, "social_latency_s": 2.0}
    assert RunOptions(**options).social == "openai"


class BadStampBackend(RaisingBackend):
    """Replies whose stamp is NaN, a string or from the future: refused, never a crash."""

    name = "bad-stamps"

    def assess(self, request: SocialRequest) -> SocialReply:
        self.calls += 1
        stamp: Any = (float("nan"), "soon", request.stamp_s + 100.0)[self.calls % 3]
        return SocialReply(stamp, self.name, {o.object_id: ObjectAssessment(o.object_id, score=5.0)
                                              for o in request.objects})


def test_replies_with_bad_stamps_are_refused_and_the_episode_goes_on(monkeypatch: pytest.MonkeyPatch) -> None:
    use_backend(monkeypatch, BadStampBackend())
    spy = StackSpy(monkeypatch)
    res = short(social="embedded")
    assert res.metrics["termination"] != "error"
    assert res.metrics["social_replies"] >= 7 and res.metrics["social_replies_applied"] == 0
    assert spy.first_scored_s() is None


def test_a_coasting_tracks_stale_box_is_not_sent(monkeypatch: pytest.MonkeyPatch) -> None:
    """A track not updated for a while keeps its last image box; the request leaves it out."""
    from g2nav_safe.sim import social_loop

    requests: list[SocialRequest] = []

    class Recording(RaisingBackend):
        name = "recording"
        needs_images = False  # the embedded reasoner's way: every frame's boxes

        def assess(self, request: SocialRequest) -> SocialReply:
            requests.append(request)
            return SocialReply.failed(request, self.name, "only recording")

    stage = social_loop.SimSocialStage(Recording(), StackSettings(), rate_hz=10.0, latency_s=0.0)
    fresh = TrackedObject(1, [3.0, 0.0], [0.0, 0.0], stamp_s=1.0, box_xyxy=(10.0, 10.0, 20.0, 40.0))
    stale = TrackedObject(2, [-1.0, 1.0], [0.0, 0.0], stamp_s=0.2, box_xyxy=(600.0, 10.0, 640.0, 90.0))
    frame = types.SimpleNamespace(truth=types.SimpleNamespace(boxes=()), pose=Pose2D(0.0, 0.0, 0.0),
                                  measured=Twist2D(0.0, 0.0))
    result = PerceptionResult(1.0, None, (fresh, stale), None)  # type: ignore[arg-type]
    stage.step(1.0, frame, result, None, [], np.array([5.0, 0.0]), 0)
    (req,) = requests
    boxes = {o.object_id: o.box_xyxy for o in req.objects}
    assert boxes == {1: (10.0, 10.0, 20.0, 40.0), 2: None}
    assert set(req.box_history) == {1}


def test_only_the_ground_truths_tracks_get_the_cameras_boxes_by_owner() -> None:
    """The ground truth's ids are the shapes' owners, so it gets their camera boxes; another
    perception's ids are its own, and an owner's box must never be pinned on them."""
    from g2nav_safe.perception.ground_truth import GroundTruthPerception
    from g2nav_safe.sim import social_loop

    settings = StackSettings()
    scenario = build_scenario("head-on-group", seed=0)
    sim = runner.Simulation(scenario, settings, RunOptions(seed=0, social="embedded"))
    frame = sim.sense()
    truth_perception = GroundTruthPerception(settings, rng=sim.track_rng)
    result = truth_perception.perceive(frame)
    assert result.objects and frame.truth.boxes
    seen: dict[str, SocialRequest] = {}

    class Recording(RaisingBackend):
        name = "recording"
        needs_images = False

        def assess(self, request: SocialRequest) -> SocialReply:
            seen[self.key] = request
            return SocialReply.failed(request, self.name, "only recording")

    for key, perception in (("truth", truth_perception), ("other", object())):
        backend = Recording()
        backend.key = key  # type: ignore[attr-defined]
        stage = social_loop.SimSocialStage(backend, settings, rate_hz=1.0, latency_s=0.0,
                                           camera_spec=sim.camera.spec)
        stage.step(0.0, frame, result, perception, [], np.asarray(scenario.goal_xy, dtype=float), 0)
    owners = frame.truth.shapes.owner
    person_boxes = {int(owners[b.shape_index]): b.box_xyxy for b in frame.truth.boxes
                    if frame.truth.shapes.kind[b.shape_index] == "person"}
    got = {o.object_id: o.box_xyxy for o in seen["truth"].objects}
    assert {k: v for k, v in got.items() if v is not None} == {k: person_boxes[k] for k in got if k in person_boxes}
    assert any(v is not None for v in got.values())
    assert all(o.box_xyxy is None for o in seen["other"].objects)
    assert seen["truth"].labels is not None and seen["truth"].labels.shape == (sim.camera.spec.height_px,
                                                                               sim.camera.spec.width_px)
