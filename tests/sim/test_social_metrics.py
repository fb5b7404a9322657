"""The social-context metrics of an episode (``social_metrics``, the social keys of ``compute_metrics``)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from g2nav_safe.errors import InputError
from g2nav_safe.sim import metrics as M
from g2nav_safe.sim.metrics import SocialCounts
from tests.sim.test_metrics import DT, make_log


def test_without_a_social_stage_every_social_metric_is_none() -> None:
    m = M.compute_metrics(make_log())
    assert {k: m[k] for k in M.SOCIAL_KEYS} == dict.fromkeys(M.SOCIAL_KEYS)


def test_recall_and_precision_come_from_the_true_flags() -> None:
    counts = SocialCounts(replies=10, applied=8, failed=2, depth_flags=4, depth_true_flags=3, depth_positives=6,
                          reregistrations=2, reregistrations_skipped=2, heading_flags=5)
    m = M.compute_metrics(make_log(social=counts))
    assert m["verify_depth_recall"] == pytest.approx(3 / 6)
    assert m["verify_depth_precision"] == pytest.approx(3 / 4)
    assert (m["social_replies"], m["social_replies_applied"], m["social_failed"]) == (10, 8, 2)
    assert (m["reregistrations"], m["reregistrations_skipped"], m["verify_heading_flags"]) == (2, 2, 5)
    json.dumps(m)  # plain JSON values


def test_recall_is_undefined_without_positives_and_precision_without_flags() -> None:
    m = M.compute_metrics(make_log(social=SocialCounts(replies=3, applied=3)))
    assert m["verify_depth_recall"] is None and m["verify_depth_precision"] is None
    assert m["verify_depth_flags"] == 0


def test_leader_time_counts_the_rows_with_a_leader() -> None:
    leader = np.zeros(50, dtype=bool)
    leader[5:17] = True
    m = M.compute_metrics(make_log(social=SocialCounts(leader=leader)))
    assert m["social_leader_s"] == pytest.approx(12 * DT)


@pytest.mark.parametrize("counts, field", [
    (SocialCounts(depth_flags=1, depth_true_flags=2, depth_positives=2), "social.depth_true_flags"),
    (SocialCounts(replies=-1), "social.replies"),
    (SocialCounts(applied=1.5), "social.applied"),  # type: ignore[arg-type]
])
def test_inconsistent_counts_are_refused_naming_the_field(counts: SocialCounts, field: str) -> None:
    with pytest.raises(InputError) as err:
        M.compute_metrics(make_log(social=counts))
    assert err.value.field == field


def test_aggregate_summarises_the_social_keys_over_the_runs_that_have_them() -> None:
    with_stage = M.compute_metrics(make_log(social=SocialCounts(replies=4, depth_flags=2, depth_true_flags=1,
                                                                depth_positives=1)))
    without = M.compute_metrics(make_log())
    agg = M.aggregate([with_stage, without])
    assert agg["social_replies"]["n"] == 1 and agg["social_replies"]["mean"] == 4
    assert agg["verify_depth_precision"]["mean"] == pytest.approx(0.5)
    assert "social_replies" in M.format_metrics_table(agg)
