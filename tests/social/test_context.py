"""SocialState: which reply is applied, what it does to a perception result, the verification actions."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from g2nav_safe.config import StackSettings, from_mapping
from g2nav_safe.errors import InputError
from g2nav_safe.perception.types import PerceptionResult
from g2nav_safe.social.context import SocialState, VerificationAction, carry_out
from g2nav_safe.social.parse import parse_reply
from g2nav_safe.social.types import DEFAULT_SCORE, SCORE_MAX, ObjectAssessment, SocialReply, SocialRequest
from g2nav_safe.types import TrackedObject, TraversableMask


def _settings(**social: object) -> StackSettings:
    return from_mapping(StackSettings, {"social": dict(social)})


def _person(oid: int, x: float = 3.0, y: float = 0.0) -> TrackedObject:
    return TrackedObject(oid, np.array([x, y]), np.array([-0.5, 0.1]), radius_m=0.3)


def _result(ids: tuple[int, ...] = (1, 2, 3), stamp_s: float = 10.0) -> PerceptionResult:
    pts = np.array([[2.0, 1.0, 0.5], [2.0, -1.0, 0.5], [4.0, 0.0, 0.3]])
    return PerceptionResult.of_points(pts, stamp_s, tuple(_person(i, 2.0 + i, 0.3 * i) for i in ids),
                                      registered=np.array([True, False, False]))


def _reply(stamp_s: float, *assessments: ObjectAssessment, error: str | None = None) -> SocialReply:
    return SocialReply(request_stamp_s=stamp_s, backend="test", assessments={a.object_id: a for a in assessments},
                       error=error)


def _scores(result: PerceptionResult) -> dict[int, float | None]:
    return {o.object_id: o.score for o in result.objects}


# -- offer -----------------------------------------------------------------------------------------


def test_a_good_reply_is_applied_and_counted() -> None:
    state = SocialState(_settings())
    assert state.offer(_reply(9.0, ObjectAssessment(1, score=4)), 10.0) == (True, "applied")
    assert state.applied is not None and state.applied_stamp_s == 9.0
    assert state.counts["applied"] == 1


def test_a_failed_reply_is_not_applied_and_keeps_the_applied_one() -> None:
    state = SocialState(_settings())
    state.offer(_reply(9.0, ObjectAssessment(1, score=4)), 10.0)
    req = SocialRequest(stamp_s=9.5, objects=())
    ok, why = state.offer(SocialReply.failed(req, "test", "timeout after 8 s"), 10.0)
    assert not ok and why == "failed: timeout after 8 s"
    assert state.applied_stamp_s == 9.0 and state.counts["failed"] == 1
    assert _scores(state.apply(_result(), 10.0))[1] == 4.0


def test_an_older_reply_is_refused_after_a_newer_one() -> None:
    state = SocialState(_settings())
    assert state.offer(_reply(9.0, ObjectAssessment(1, score=1)), 10.0)[0]
    assert state.offer(_reply(8.0, ObjectAssessment(1, score=5)), 10.0) == (False, "older than the applied reply")
    assert state.offer(_reply(9.0, ObjectAssessment(1, score=5)), 10.0) == (False, "older than the applied reply")
    assert state.counts["older"] == 2
    assert _scores(state.apply(_result(), 10.0))[1] == 1.0


def test_a_reply_about_a_snapshot_older_than_the_max_age_is_refused() -> None:
    state = SocialState(_settings(max_reply_age_s=5.0))
    assert state.offer(_reply(2.8, ObjectAssessment(1, score=1)), 10.0) == (False, "too old: 7.2 s > 5 s")
    assert state.applied is None and state.counts["too_old"] == 1
    assert state.offer(_reply(5.0, ObjectAssessment(1, score=1)), 10.0)[0]  # exactly the max age: applied


def test_a_reply_from_the_future_or_with_a_nan_stamp_is_refused() -> None:
    state = SocialState(_settings())
    ok, why = state.offer(_reply(1e12, ObjectAssessment(1, score=1)), 10.0)
    assert not ok and why.startswith("from the future")
    ok, why = state.offer(_reply(float("nan"), ObjectAssessment(1, score=1)), 10.0)
    assert not ok and why.startswith("bad stamp")
    # neither locked out a normal reply
    assert state.offer(_reply(9.0, ObjectAssessment(1, score=1)), 10.0)[0]


def test_a_hand_built_reply_with_malformed_assessments_is_refused() -> None:
    state = SocialState(_settings())
    bad = SocialReply(9.0, "test", {1: {"score": -1}})  # type: ignore[dict-item]
    ok, why = state.offer(bad, 10.0)
    assert not ok and why.startswith("malformed") and state.counts["malformed"] == 1
    misfiled = SocialReply(9.0, "test", {2: ObjectAssessment(1, score=-1)})
    assert state.offer(misfiled, 10.0)[1] == "malformed: assessment of id 1 filed under '2'"
    assert state.applied is None


def test_offer_rejects_what_is_not_a_reply_or_a_time() -> None:
    state = SocialState(_settings())
    with pytest.raises(InputError, match="reply"):
        state.offer("person_1: 4", 10.0)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="now_s"):
        state.offer(_reply(9.0), float("inf"))


# -- apply -----------------------------------------------------------------------------------------


def test_covered_objects_get_their_score_and_the_others_keep_the_default() -> None:
    state = SocialState(_settings())
    state.offer(_reply(9.5, ObjectAssessment(1, score=-1), ObjectAssessment(2, score=5)), 10.0)
    out = state.apply(_result((1, 2, 3)), 10.0)
    assert _scores(out) == {1: -1.0, 2: 5.0, 3: None}


def test_an_irrelevant_object_without_its_own_score_is_zero_with_one_it_keeps_it() -> None:
    req = SocialRequest(9.5, tuple(_person(i) for i in (1, 2)))
    reply = parse_reply('{"objects": [{"id": 1, "relevant": false}, {"id": 2, "relevant": false, "score": 1.5}]}',
                        req, "test")
    state = SocialState(_settings())
    assert state.offer(reply, 10.0)[0]
    assert _scores(state.apply(_result((1, 2)), 10.0)) == {1: 0.0, 2: 1.5}


def test_new_objects_carry_the_default_until_a_reply_covers_them() -> None:
    state = SocialState(_settings())
    state.offer(_reply(9.5, ObjectAssessment(1, score=4)), 10.0)
    out = state.apply(_result((1, 7)), 10.2)
    assert _scores(out) == {1: 4.0, 7: None}
    state.offer(_reply(10.2, ObjectAssessment(1, score=4), ObjectAssessment(7, score=2)), 10.5)
    assert _scores(state.apply(_result((1, 7)), 10.5)) == {1: 4.0, 7: 2.0}


def test_assessments_about_gone_ids_are_dropped_and_do_not_come_back() -> None:
    state = SocialState(_settings())
    state.offer(_reply(9.5, ObjectAssessment(1, score=4), ObjectAssessment(2, score=5)), 10.0)
    assert _scores(state.apply(_result((1,)), 10.0)) == {1: 4.0}
    assert state.applied is not None and set(state.applied.assessments) == {1}
    # a new track that reuses the id later is not given the old object's score
    assert _scores(state.apply(_result((1, 2)), 10.1)) == {1: 4.0, 2: None}


def test_scores_return_to_the_default_once_the_applied_reply_is_too_old(caplog: pytest.LogCaptureFixture) -> None:
    state = SocialState(_settings(max_reply_age_s=2.0))
    state.offer(_reply(9.5, ObjectAssessment(1, score=5)), 10.0)
    assert _scores(state.apply(_result(), 11.5)) == {1: 5.0, 2: None, 3: None}
    with caplog.at_level(logging.INFO, logger="g2nav_safe.social.context"):
        assert _scores(state.apply(_result(), 11.6)) == {1: None, 2: None, 3: None}
        assert _scores(state.apply(_result(), 11.7)) == {1: None, 2: None, 3: None}
    assert state.applied is None
    assert sum("expired" in r.message for r in caplog.records) == 1  # the transition, not every cycle
    # the expired reply's stamp still bounds what is newer
    assert state.offer(_reply(9.0, ObjectAssessment(1, score=5)), 10.0)[1] == "older than the applied reply"


def test_only_scores_and_the_traversable_mask_change() -> None:
    state = SocialState(_settings())
    state.offer(_reply(9.5, ObjectAssessment(1, score=5), ObjectAssessment(2, score=-1)), 10.0)
    res = _result()
    mask = TraversableMask(np.ones((4, 4), dtype=bool), 0.5, (-1.0, -1.0))
    out = state.apply(res, 10.0, traversable=mask)
    assert out.cloud is res.cloud and out.stamp_s == res.stamp_s and out.error is None
    assert out.traversable is mask
    for a, b in zip(res.objects, out.objects, strict=True):
        assert a.object_id == b.object_id and a.label == b.label and a.radius_m == b.radius_m
        np.testing.assert_array_equal(a.position, b.position)
        np.testing.assert_array_equal(a.velocity, b.velocity)
    assert res.objects[0].score is None  # the input is not changed


def test_without_a_reply_the_result_is_the_same_object_and_the_mask_is_replaced_when_given() -> None:
    state = SocialState(_settings())
    res = _result()
    assert state.apply(res, 10.0) is res
    mask = TraversableMask(np.zeros((2, 2), dtype=bool), 1.0, (0.0, 0.0))
    out = state.apply(res, 10.0, traversable=mask)
    assert out.traversable is mask and out.objects == res.objects


def test_an_invalid_result_passes_through_unchanged() -> None:
    state = SocialState(_settings())
    state.offer(_reply(9.5, ObjectAssessment(1, score=5)), 10.0)
    bad = PerceptionResult.invalid(10.0, "detector raised")
    mask = TraversableMask(np.zeros((2, 2), dtype=bool), 1.0, (0.0, 0.0))
    assert state.apply(bad, 10.0, traversable=mask) is bad


def test_apply_rejects_bad_arguments_naming_them() -> None:
    state = SocialState(_settings())
    with pytest.raises(InputError, match="result"):
        state.apply(object(), 10.0)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="now_s"):
        state.apply(_result(), float("nan"))
    with pytest.raises(InputError, match="traversable"):
        state.apply(_result(), 10.0, traversable=np.ones((2, 2), dtype=bool))  # type: ignore[arg-type]
    with pytest.raises(InputError, match="settings"):
        SocialState(_settings().social)  # type: ignore[arg-type]


# -- verification ----------------------------------------------------------------------------------


def test_a_depth_mismatch_gives_one_reregister_action_per_reply() -> None:
    state = SocialState(_settings())
    state.offer(_reply(9.5, ObjectAssessment(2, score=3, depth_ok=False, reason="box on the wall")), 10.0)
    state.apply(_result(), 10.0)
    actions = state.verification_actions()
    assert actions == [VerificationAction("depth", 2, 9.5, "box on the wall")]
    assert actions[0].as_record() == {"kind": "depth", "object_id": 2, "request_stamp_s": 9.5,
                                      "reason": "box on the wall"}
    assert state.verification_actions() == []  # each once
    state.apply(_result(), 10.1)
    assert state.verification_actions() == []
    state.offer(_reply(10.0, ObjectAssessment(2, depth_ok=False)), 10.5)
    assert [a.kind for a in state.verification_actions()] == ["depth"]  # the next reply: again


def test_a_heading_mismatch_raises_the_score_until_a_later_reply_clears_it() -> None:
    state = SocialState(_settings(heading_score_bump=1.0))
    state.offer(_reply(9.0, ObjectAssessment(1, score=2, heading_ok=False), ObjectAssessment(2, score=4.5,
                                                                                             heading_ok=False)),
                10.0)
    assert _scores(state.apply(_result(), 10.0)) == {1: 3.0, 2: SCORE_MAX, 3: None}  # capped at 5
    assert [(a.kind, a.object_id) for a in state.verification_actions()] == [("heading", 1), ("heading", 2)]
    # a later reply not covering 1 keeps its flag (the default + bump), clears 2
    state.offer(_reply(9.5, ObjectAssessment(2, score=4.5)), 10.2)
    assert _scores(state.apply(_result(), 10.2)) == {1: DEFAULT_SCORE + 1.0, 2: 4.5, 3: None}
    assert state.heading_flags == {1}
    state.offer(_reply(9.8, ObjectAssessment(1, score=2)), 10.4)
    assert _scores(state.apply(_result(), 10.4))[1] == 2.0 and state.heading_flags == frozenset()


def test_heading_flags_expire_with_the_reply() -> None:
    state = SocialState(_settings(max_reply_age_s=1.0))
    state.offer(_reply(9.8, ObjectAssessment(1, score=2, heading_ok=False)), 10.0)
    assert _scores(state.apply(_result(), 10.0))[1] == 3.0
    state.apply(_result(), 11.0)  # 1.2 s old: expired
    assert state.heading_flags == frozenset()
    state.offer(_reply(10.9, ObjectAssessment(2, score=4)), 11.0)  # a newer reply, silent about 1
    assert _scores(state.apply(_result(), 11.0)) == {1: None, 2: 4.0, 3: None}


def test_a_heading_flag_and_a_pending_action_go_with_the_id() -> None:
    state = SocialState(_settings())
    state.offer(_reply(9.0, ObjectAssessment(3, heading_ok=False, depth_ok=False)), 10.0)
    state.apply(_result((1, 2)), 10.0)
    assert state.heading_flags == frozenset() and state.verification_actions() == []


def test_with_verify_off_there_are_no_actions_and_no_bump() -> None:
    state = SocialState(_settings(verify=False))
    state.offer(_reply(9.0, ObjectAssessment(1, score=2, heading_ok=False, depth_ok=False)), 10.0)
    assert _scores(state.apply(_result(), 10.0))[1] == 2.0
    assert state.verification_actions() == [] and state.heading_flags == frozenset()


def test_a_verification_action_of_an_unknown_kind_is_refused() -> None:
    with pytest.raises(InputError, match="verification.kind"):
        VerificationAction("colour", 1, 0.0)


# -- carry_out -------------------------------------------------------------------------------------


class _Perception:
    """A stand-in for StackPerception: reregister finds another cluster for id 1 only."""

    def __init__(self) -> None:
        from g2nav_safe.config import PerceptionSettings
        from g2nav_safe.perception.tracking import Tracker

        self.tracker = Tracker(PerceptionSettings().tracking)
        self.reregistered: list[int] = []

    def reregister(self, track_id: int) -> object | None:
        self.reregistered.append(track_id)
        return object() if track_id == 1 else None


def test_carry_out_reregisters_and_widens_a_real_tracks_velocity() -> None:
    from g2nav_safe.perception.types import Observation
    from g2nav_safe.types import Pose2D

    perception = _Perception()
    (track,) = perception.tracker.update([Observation(np.array([3.0, 0.0]), 0.3, "person")], Pose2D(0, 0, 0), 1.0)
    before = np.diag(track.velocity_cov).copy()
    assert carry_out(VerificationAction("heading", track.track_id, 1.0), perception) == (True, "velocity widened")
    (after,) = perception.tracker.tracks
    assert np.all(np.diag(after.velocity_cov) > before)
    np.testing.assert_array_equal(after.velocity, track.velocity)  # widened, not zeroed
    assert carry_out(VerificationAction("depth", 1, 1.0), perception) == (True, "reregistered")
    assert carry_out(VerificationAction("depth", 2, 1.0), perception) == (
        False, "left as is (no other cluster, or no camera detection)")
    assert perception.reregistered == [1, 2]


def test_carry_out_never_raises_for_a_gone_track_or_a_perception_without_the_methods() -> None:
    done, outcome = carry_out(VerificationAction("heading", 99, 1.0), _Perception())
    assert not done and outcome.startswith("failed: InputError")
    assert carry_out(VerificationAction("depth", 1, 1.0), object()) == (False, "not supported by perception object")
    assert carry_out(VerificationAction("heading", 1, 1.0), object()) == (False, "not supported by perception object")
