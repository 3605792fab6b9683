"""The test process as a node that listens to one arena's topics (and can publish actions to it)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
from rclpy.qos import QoSProfile, ReliabilityPolicy

from support.ros_procs import wait_for
from uav_duel_msgs.msg import ArenaState, EpisodeResult, NodeStatus, TransitionBatch, UavAction, UavState
from uav_duel_sim import convert, ros_topics

# Deep queues on the listening side, so that a busy test process loses nothing it was sent.
LISTEN_QOS = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)


class Listening:
    """What every listener of an arena does: its topics, the executor, the arena's newest counters."""

    node: Any
    ns: str
    executor: Any
    status: list[NodeStatus]

    def topic(self, rel: str) -> str:
        return ros_topics.arena_topic(self.ns, rel)

    def spin_until(self, predicate: Callable[[], bool], timeout: float, what: str) -> None:
        def check() -> bool:
            self.executor.spin_once(timeout_sec=0.02)
            return predicate()

        wait_for(check, timeout, what, interval=0.0)

    def drain(self, seconds: float = 0.5) -> None:
        """Take in what has arrived: spin for `seconds`, then on until a spin brings nothing new.

        After the arena's exit (it waits for its readers' acknowledgements first) every message is in this
        process's reader queues; a test process the loaded machine held up past `seconds` must still take
        them all before the test counts them, so the end is an empty spin, not the clock alone.
        """

        def held() -> int:
            return sum(len(v) for v in vars(self).values() if isinstance(v, list))

        end = time.monotonic() + seconds
        while True:
            before = held()
            self.executor.spin_once(timeout_sec=0.02)
            now = time.monotonic()
            # (a live arena's stream may never pause: then the old bound, generously, is the end)
            if now >= end and (held() == before or now >= end + 30.0):
                return

    def fly_until_exit(
        self,
        arena: Any,
        name: str,
        action: Any,
        t_max: int,
        timeout: float,
        before: tuple[int, Callable] | None,
    ) -> None:
        """Fly UAV `name` from this test (`action` at every new step) until `arena` exits; `before = (step,
        call)`: call() before answering that step of the first episode (say, kill an agent: the arena cannot
        run ahead of it, since it waits for this answer)."""
        answered: set[tuple[int, int]] = set()

        def fly() -> bool:
            if self.actions.get_subscription_count() < 1:  # an answer before the match is lost
                return arena.popen.poll() is not None
            for s in self.states:
                key = (s.episode, s.step)
                if s.step >= t_max or key in answered:
                    continue
                if before is not None and key == (self.states[0].episode, before[0]):
                    before[1]()
                self.send(name, *key, action)
                answered.add(key)
            return arena.popen.poll() is not None

        self.spin_until(fly, timeout, "the arena to finish its episodes")

    def counters(self) -> dict[str, int]:
        """The newest NodeStatus as a dict ({} before the first)."""
        if not self.status:
            return {}
        s = self.status[-1]
        return dict(zip(s.counter_names, (int(v) for v in s.counter_values), strict=True))

    def close(self) -> None:
        self.node.destroy_node()


class ArenaListener(Listening):
    """Collects an arena's states, transitions, results and status; `spin_until` drives the executor."""

    def __init__(
        self,
        ctx: Any,
        namespace: str,
        name: str = "listener",
        uav_topic: str | None = None,
        executor: Any = None,
    ) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.node = rclpy.create_node(name, context=ctx)
        self.ns = namespace
        self.states: list[ArenaState] = []
        self.uav_states: list[UavState] = []
        self.batches: list[TransitionBatch] = []
        self.results: list[EpisodeResult] = []
        self.status: list[NodeStatus] = []
        t = self.topic
        sub = self.node.create_subscription
        sub(TransitionBatch, t(ros_topics.TRANSITIONS_TOPIC), self.batches.append, LISTEN_QOS)
        sub(EpisodeResult, t(ros_topics.EPISODE_RESULT_TOPIC), self.results.append, LISTEN_QOS)
        sub(NodeStatus, t(ros_topics.ARENA_STATUS_TOPIC), self.status.append, LISTEN_QOS)
        if uav_topic is not None:
            sub(UavState, t(ros_topics.uav_state_topic(uav_topic)), self.uav_states.append, LISTEN_QOS)
        # The state reader last: it is what the arena's start gate counts (start_min_subscribers), and a
        # participant announces its readers in creation order, so once the arena has matched this one it
        # has matched the readers above too (and sends them every message from step 0).
        sub(ArenaState, t(ros_topics.ARENA_STATE_TOPIC), self.states.append, LISTEN_QOS)
        self.actions = self.node.create_publisher(
            UavAction, t(ros_topics.ACTIONS_TOPIC), ros_topics.ACTION_QOS
        )
        self.executor = executor if executor is not None else SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.node)  # a shared executor spins every listener of a test

    def send(self, name: str, episode: int, step: int, action: int, version: int = 0) -> None:
        self.actions.publish(
            UavAction(episode=episode, step=step, name=name, action=action, policy_version=version)
        )

    def transitions(self) -> list[convert.TransitionArrays]:
        return [convert.transitions_from_msg(b) for b in self.batches]

    def episode_arrays(self, episode: int) -> dict[str, np.ndarray]:
        """One episode's transitions concatenated in step order (checks that the batches tile it)."""
        parts = sorted((t for t in self.transitions() if t.episode == episode), key=lambda t: t.first_step)
        assert parts, f"no transitions of episode {episode}"
        step = 0
        for t in parts:
            assert t.first_step == step, f"episode {episode}: batch starts at {t.first_step}, expected {step}"
            step += t.n_steps
        keys = (
            "obs",
            "actions",
            "rewards",
            "next_obs",
            "terminated",
            "truncated",
            "policy_versions",
            "defaulted",
        )
        return {k: np.concatenate([getattr(t, k) for t in parts]) for k in keys}
