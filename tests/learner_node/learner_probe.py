"""The test process as a stand-in arena for the learner node: publishes transition batches and episode
results, collects weights, exploration, status and (when it drives an agent) the agent's actions."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from uav_duel_msgs.msg import (
    ActorWeights,
    ArenaState,
    EpisodeResult,
    Exploration,
    NodeStatus,
    TrainingStatus,
    TransitionBatch,
    UavAction,
)
from uav_duel_sim import convert, ros_topics
from uav_duel_sim.core.params import uav_names

N_RED, N_BLUE, OBS_DIM = 3, 3, 14
NAMES = uav_names(N_RED, N_BLUE)
A = len(NAMES)

#: A small, fast configuration for node tests (the algorithm is the real one, only smaller).
SMALL_CONFIG = {
    "algo": "maddpg",
    "learner": {
        "batch_size": 32,
        "buffer_size": 5000,
        "warmup_steps": 100,
        "updates_per_step": 1.0,
        "actor_hidden": [32],
        "critic_hidden": [32],
    },
}


def write_config(path: Path, **learner: Any) -> Path:
    cfg = {"algo": SMALL_CONFIG["algo"], "learner": {**SMALL_CONFIG["learner"], **learner}}
    path.write_text(yaml.safe_dump(cfg))
    return path


def batch_arrays(
    seq: int, steps: int = 50, version: int = 0, arena: str = "/arena1/arena"
) -> convert.TransitionArrays:
    rng = np.random.default_rng(1000 + seq)
    trunc = np.zeros(steps, bool)
    trunc[-1] = True
    return convert.TransitionArrays(
        arena=arena,
        seq=seq,
        episode=seq,
        first_step=0,
        obs=rng.uniform(-1, 1, (steps, A, OBS_DIM)).astype(np.float32),
        actions=rng.integers(0, 6, (steps, A)),
        rewards=rng.normal(size=(steps, A)).astype(np.float32),
        next_obs=rng.uniform(-1, 1, (steps, A, OBS_DIM)).astype(np.float32),
        terminated=np.zeros(steps, bool),
        truncated=trunc,
        policy_versions=np.full((steps, A), version, np.uint32),
        defaulted=np.zeros((steps, A), bool),
    )


def batch_msg(seq: int, **kw: Any) -> TransitionBatch:
    return convert.transitions_to_msg(batch_arrays(seq, **kw))


def result_msg(episode: int, winner: int, arena: str = "/arena1/arena", steps: int = 50) -> EpisodeResult:
    z = np.zeros(A)
    return convert.episode_result_to_msg(arena, episode, steps, NAMES, N_RED, z, z, z, z, z, winner)


def state_msg(episode: int, step: int, t_max: int = 1000) -> ArenaState:
    rng = np.random.default_rng(step)
    return convert.make_state_msgs(
        NAMES, N_RED, t_max, episode, step, convert.sim_time(step, 0.1),
        rng.uniform(-1, 1, (A, 2)), rng.uniform(-np.pi, np.pi, A), rng.uniform(0.1, 1, A),
        np.zeros(A, np.int64), np.zeros(A), np.zeros(A, np.int64), np.zeros(A, np.int64),
    )  # fmt: skip


class LearnerProbe:
    """A node of the test process (inside `ros_context`) around one learner."""

    def __init__(
        self, ctx: Any, namespace: str = "/arena1", prefix: str = ros_topics.DEFAULT_LEARNER_PREFIX
    ) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.node = rclpy.create_node("learner_probe", context=ctx)
        n = self.node
        self.weights: dict[str, list[ActorWeights]] = {u: [] for u in NAMES[:N_RED]}
        self.exploration: list[Exploration] = []
        self.training: list[TrainingStatus] = []
        self.counters: dict[str, int] = {}
        self.last_rejection = ""
        self.actions: list[UavAction] = []
        ns = namespace.rstrip("/")
        self.transitions_pub = n.create_publisher(
            TransitionBatch, f"{ns}/{ros_topics.TRANSITIONS_TOPIC}", ros_topics.TRANSITIONS_QOS
        )
        self.result_pub = n.create_publisher(
            EpisodeResult, f"{ns}/{ros_topics.EPISODE_RESULT_TOPIC}", ros_topics.RESULT_QOS
        )
        self.state_pub = n.create_publisher(
            ArenaState, f"{ns}/{ros_topics.ARENA_STATE_TOPIC}", ros_topics.STATE_QOS
        )
        n.create_subscription(
            UavAction, f"{ns}/{ros_topics.ACTIONS_TOPIC}", self.actions.append, ros_topics.ACTION_QOS
        )
        for u in self.weights:
            n.create_subscription(
                ActorWeights,
                ros_topics.weights_topic(u, prefix),
                self.weights[u].append,
                ros_topics.LATCHED_QOS,
            )
        n.create_subscription(
            Exploration, ros_topics.exploration_topic(prefix), self.exploration.append, ros_topics.LATCHED_QOS
        )
        n.create_subscription(
            TrainingStatus,
            ros_topics.training_status_topic(prefix),
            self.training.append,
            ros_topics.STATUS_QOS,
        )
        n.create_subscription(
            NodeStatus, ros_topics.learner_node_status_topic(prefix), self._on_status, ros_topics.STATUS_QOS
        )
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(n)

    def _on_status(self, msg: NodeStatus) -> None:
        self.counters = dict(zip(msg.counter_names, (int(v) for v in msg.counter_values), strict=True))
        self.last_rejection = msg.last_rejection

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.02)

    def spin_until(self, predicate: Callable[[], bool], timeout: float, what: str, alive: Any = None) -> None:
        deadline = time.monotonic() + timeout
        while not predicate():
            if alive is not None and not alive.alive():
                raise AssertionError(
                    f"{alive.name} exited (code {alive.popen.returncode}) while waiting for {what}"
                )
            if time.monotonic() > deadline:
                raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}")
            self.executor.spin_once(timeout_sec=0.02)

    def versions(self, uav: str = "adv1") -> list[int]:
        return [int(m.version) for m in self.weights[uav]]

    def latest_version(self, uav: str = "adv1") -> int:
        v = self.versions(uav)
        return v[-1] if v else 0

    def wait_connected(self, timeout: float, alive: Any = None) -> None:
        """Until the learner subscribes to this arena's topics (publishing earlier could be lost)."""
        self.spin_until(
            lambda: (
                self.transitions_pub.get_subscription_count() > 0
                and self.result_pub.get_subscription_count() > 0
            ),
            timeout,
            "the learner's subscriptions",
            alive,
        )

    def wait_disconnected(self, timeout: float) -> None:
        """Until no learner reads this arena's topics. A learner killed -9 leaves its readers matched to
        this probe's writers until its DDS lease runs out (seconds); until then `wait_connected` is met
        by the dead learner's readers, and a message sent to a restarted one could reach only those."""
        self.spin_until(
            lambda: (
                self.transitions_pub.get_subscription_count() == 0
                and self.result_pub.get_subscription_count() == 0
            ),
            timeout,
            "the killed learner's subscriptions to go",
        )

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
