"""The test process as a stand-in arena: publishes ArenaState, collects the agents' actions and status.

Used where a test needs to control exactly which state an agent sees and when (a weights update in the
middle of an episode); the tests that fly agents in the real arena start `ros2 run uav_duel_sim arena`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from uav_duel_msgs.msg import ActorWeights, ArenaState, Exploration, NodeStatus, UavAction
from uav_duel_sim import convert, ros_topics
from uav_duel_sim.core.params import uav_names

N_RED, N_BLUE = 3, 3
NAMES = uav_names(N_RED, N_BLUE)


def biased_tensors(
    action: int, hidden: int = 8, obs_dim: int = 14, n_actions: int = 6
) -> dict[str, np.ndarray]:
    """An actor whose greedy action is always `action` (zero weights, one large output bias)."""
    bias = np.zeros(n_actions, dtype=np.float32)
    bias[action] = 10.0
    return {
        "fc0.weight": np.zeros((hidden, obs_dim), dtype=np.float32),
        "fc0.bias": np.zeros(hidden, dtype=np.float32),
        "fc1.weight": np.zeros((n_actions, hidden), dtype=np.float32),
        "fc1.bias": bias,
    }


def state_msg(episode: int, step: int, t_max: int = 100, seed: int = 0) -> ArenaState:
    rng = np.random.default_rng(seed * 100_003 + step)
    a = len(NAMES)
    return convert.make_state_msgs(
        NAMES,
        N_RED,
        t_max,
        episode,
        step,
        convert.sim_time(step, 0.1),
        rng.uniform(-1, 1, (a, 2)),
        rng.uniform(-np.pi, np.pi, a),
        rng.uniform(0, 1, a),
        np.zeros(a, dtype=np.int64),
        np.zeros(a),
        np.zeros(a, dtype=np.int64),
        np.zeros(a, dtype=np.int64),
    )


class Probe:
    """A node of the test process (inside `ros_context`)."""

    def __init__(self, ctx: Any, uavs: list[str]) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.node = rclpy.create_node("probe", context=ctx)
        self.actions: list[UavAction] = []
        self.status: dict[str, dict[str, int]] = {}
        self.last_rejection: dict[str, str] = {}
        self.state_pub = self.node.create_publisher(
            ArenaState, ros_topics.ARENA_STATE_TOPIC, ros_topics.STATE_QOS
        )
        self.node.create_subscription(
            UavAction, ros_topics.ACTIONS_TOPIC, self.actions.append, ros_topics.ACTION_QOS
        )
        self.weights_pubs = {
            u: self.node.create_publisher(ActorWeights, ros_topics.weights_topic(u), ros_topics.LATCHED_QOS)
            for u in uavs
        }
        self.exploration_pub = self.node.create_publisher(
            Exploration, ros_topics.exploration_topic(), ros_topics.LATCHED_QOS
        )
        for u in uavs:
            self.node.create_subscription(
                NodeStatus,
                ros_topics.agent_status_topic(u),
                lambda m, u=u: self._on_status(u, m),
                ros_topics.STATUS_QOS,
            )
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.node)

    def _on_status(self, uav: str, msg: NodeStatus) -> None:
        self.status[uav] = dict(zip(msg.counter_names, (int(v) for v in msg.counter_values), strict=True))
        self.last_rejection[uav] = msg.last_rejection

    def spin_until(self, predicate: Callable[[], bool], timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}")
            self.executor.spin_once(timeout_sec=0.05)

    def action_for(self, uav: str, episode: int, step: int) -> UavAction | None:
        for a in reversed(self.actions):
            if a.name == uav and a.episode == episode and a.step == step:
                return a
        return None

    def step(self, uav: str, episode: int, step: int, timeout: float = 30.0, t_max: int = 100) -> UavAction:
        """Publish the state of (episode, step) until `uav` answers it; returns the answer."""
        msg = state_msg(episode, step, t_max)
        deadline = time.monotonic() + timeout
        while True:
            self.state_pub.publish(msg)
            t_resend = time.monotonic() + 0.5
            while time.monotonic() < t_resend:
                self.executor.spin_once(timeout_sec=0.02)
                got = self.action_for(uav, episode, step)
                if got is not None:
                    return got
            if time.monotonic() > deadline:
                raise TimeoutError(
                    f"{uav} did not answer episode {episode} step {step} within {timeout:.0f} s"
                )

    def counters(self, uav: str) -> dict[str, int]:
        return self.status.get(uav, {})

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
