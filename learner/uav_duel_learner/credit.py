"""The update ratio of the off-policy learners: one rule for the headless trainer and the learner node.

Every stored transition earns `updates_per_step` update credits once the replay buffer holds
`learning_starts` rows (the warm-up, and at least one batch: no credit during warm-up, so no burst of updates
when it ends); one gradient update spends one credit. A learner therefore never updates ahead of its data.
The learner node may also write off credit above a cap (`max_update_backlog`) when the data comes faster
than its CPU can update; the headless trainer spends all credit at once and never needs to.
"""

from __future__ import annotations

import math

from .config import LearnerConfig


def learning_starts(cfg: LearnerConfig) -> int:
    """Buffer rows before stored transitions earn credit: the warm-up, and at least one batch."""
    return max(cfg.warmup_steps, cfg.batch_size)


class UpdateCredit:
    """Unspent update credit (a float: `updates_per_step` may be fractional)."""

    def __init__(self, per_transition: float, starts: int, value: float = 0.0) -> None:
        self.per_transition = per_transition
        self.starts = starts
        self.value = value

    @classmethod
    def of(cls, cfg: LearnerConfig) -> UpdateCredit:
        return cls(cfg.updates_per_step, learning_starts(cfg))

    def earn(self, n: int, buffered: int) -> None:
        """n transitions were stored and the buffer now holds `buffered` rows."""
        if buffered >= self.starts:
            self.value += self.per_transition * n

    def ready(self, buffered: int) -> bool:
        """Whether one update may run now."""
        return self.value >= 1.0 and buffered >= self.starts

    def spend(self) -> None:
        self.value -= 1.0

    def write_off(self, cap: int) -> int:
        """Drop whole credits above `cap` (0: no cap); returns how many were dropped."""
        if cap <= 0 or self.value <= cap:
            return 0
        dropped = math.floor(self.value - cap)
        self.value -= dropped
        return dropped

    @property
    def backlog(self) -> int:
        """Whole updates owed (the learner node's `update_backlog` counter)."""
        return max(math.floor(self.value), 0)

    @staticmethod
    def checked(value: object, where: str) -> float:
        """A checkpointed credit, validated (a finite number >= 0); the caller sets `value` once all of its
        checkpoint has passed, so that a resume restores all of it or none."""
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
            or value < 0
        ):
            raise ValueError(f"{where}: {value!r} is not a finite number >= 0")
        return float(value)
