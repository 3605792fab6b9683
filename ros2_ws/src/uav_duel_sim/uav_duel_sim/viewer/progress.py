"""The learner's progress as a flat JSON record for Foxglove's Plot panel (no rclpy, no foxglove).

TrainingStatus carries cumulative counts; what a person watches is the rate (updates/s) and one weights
version, so the viewer serves this record beside the raw TrainingStatus (docs/viewer.md).
"""

from __future__ import annotations

from collections import deque
from typing import Any

# The JSON schema of the record (foxglove channel schema "jsonschema"; the title is its schema name).
PROGRESS_SCHEMA: dict[str, Any] = {
    "title": "uav_duel.LearnerProgress",
    "type": "object",
    "properties": {
        "algorithm": {"type": "string"},
        "episodes": {"type": "integer", "description": "episodes the learner has seen"},
        "env_steps": {"type": "integer", "description": "transitions received"},
        "updates": {"type": "integer", "description": "gradient updates done"},
        "win_rate": {"type": "number", "description": "red win rate over the last win_window episodes"},
        "win_window": {"type": "integer"},
        "tau_exp": {"type": "number", "description": "exploration temperature"},
        "weights_version": {"type": "integer", "description": "newest weights version published"},
        "updates_per_s": {"type": "number", "description": "over the last 10 s of statuses"},
        "update_backlog": {"type": "integer"},
        "batches_lost": {"type": "integer"},
    },
}


class WindowRate:
    """Events per second over the last `window_s` seconds of (time, cumulative count) samples."""

    def __init__(self, window_s: float = 10.0) -> None:
        self.samples: deque[tuple[float, float]] = deque()
        self.window_s = window_s

    def add(self, t: float, count: float) -> None:
        self.samples.append((t, count))
        while len(self.samples) > 2 and self.samples[1][0] < t - self.window_s:
            self.samples.popleft()

    def rate(self) -> float:
        if len(self.samples) < 2:
            return 0.0
        (t0, c0), (t1, c1) = self.samples[0], self.samples[-1]
        return (c1 - c0) / (t1 - t0) if t1 > t0 else 0.0


def progress_record(status: Any, updates_per_s: float) -> dict[str, Any]:
    """The record of one TrainingStatus (any object with its fields: rclpy's message, a rosbags one)."""
    versions = list(status.policy_versions)
    return {
        "algorithm": str(status.algorithm),
        "episodes": int(status.episodes),
        "env_steps": int(status.env_steps),
        "updates": int(status.updates),
        "win_rate": float(status.win_rate),
        "win_window": int(status.win_window),
        "tau_exp": float(status.tau_exp),
        "weights_version": max(versions) if versions else 0,
        "updates_per_s": round(float(updates_per_s), 3),
        "update_backlog": int(status.update_backlog),
        "batches_lost": int(status.batches_lost),
    }
