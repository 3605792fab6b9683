"""The one update-ratio rule (learner/uav_duel_learner/credit.py) on hand-made cases; the headless trainer and
the learner node driven by it side by side: tests/learner_node/test_node_core.py."""

from __future__ import annotations

import math

import pytest

from uav_duel_learner.config import LearnerConfig
from uav_duel_learner.credit import UpdateCredit, learning_starts


def test_credit_is_earned_only_after_the_warm_up_and_spent_one_update_at_a_time() -> None:
    c = UpdateCredit(0.25, starts=10)
    c.earn(8, buffered=8)  # warming up: nothing, and no burst later
    assert c.value == 0 and not c.ready(8)
    c.earn(6, buffered=14)
    assert c.value == pytest.approx(1.5) and c.ready(14) and c.backlog == 1
    c.spend()
    assert c.value == pytest.approx(0.5) and not c.ready(14)


def test_write_off_drops_whole_credits_above_the_cap_and_zero_means_no_cap() -> None:
    c = UpdateCredit(1.0, starts=0, value=7.5)
    assert c.write_off(0) == 0 and c.value == 7.5
    assert c.write_off(5) == 2 and c.value == pytest.approx(5.5)
    assert c.write_off(6) == 0


def test_learning_starts_is_the_warm_up_or_one_batch_whichever_is_more() -> None:
    assert learning_starts(LearnerConfig(warmup_steps=5000, batch_size=1024)) == 5000
    assert learning_starts(LearnerConfig(warmup_steps=100, batch_size=1024)) == 1024
    assert UpdateCredit.of(LearnerConfig(warmup_steps=100, batch_size=256)).starts == 256


@pytest.mark.parametrize("bad", [-1.0, math.nan, math.inf, "3", True, None])
def test_a_checkpointed_credit_must_be_a_finite_number_at_least_zero(bad: object) -> None:
    with pytest.raises(ValueError, match=r"node\.credit"):
        UpdateCredit.checked(bad, "node.credit")
    assert UpdateCredit.checked(2, "node.credit") == 2.0
