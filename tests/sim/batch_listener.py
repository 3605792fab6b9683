"""The test process as a node that listens to a batched arena's topics (n_envs > 1) and can answer it."""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
from arena_listener import LISTEN_QOS, Listening

from uav_duel_msgs.msg import ActionBatch, ArenaStateBatch, EpisodeResultBatch, NodeStatus, RolloutBatch
from uav_duel_sim import cdr, convert, ros_topics


class BatchListener(Listening):
    """Collects a batched arena's states, every agent's ActionBatch, rollouts, results and status."""

    def __init__(self, ctx: Any, namespace: str, name: str = "batch_listener") -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.node = rclpy.create_node(name, context=ctx)
        self.ns = namespace
        self.states: list[convert.StateBatchArrays] = []
        self.sent: list[cdr.ActionBatchArrays] = []  # every agent's answers, as they were sent
        self.rollouts: list[convert.RolloutArrays] = []
        self.results: list[convert.EpisodeResultArrays] = []
        self.status: list[NodeStatus] = []
        t, sub = self.topic, self.node.create_subscription
        sub(
            RolloutBatch,
            t(ros_topics.ROLLOUT_TOPIC),
            lambda m: self.rollouts.append(convert.rollout_from_msg(m)),
            LISTEN_QOS,
        )
        sub(
            EpisodeResultBatch,
            t(ros_topics.EPISODE_RESULT_BATCH_TOPIC),
            lambda m: self.results.append(convert.episode_results_from_msg(m)),
            LISTEN_QOS,
        )
        sub(NodeStatus, t(ros_topics.ARENA_STATUS_TOPIC), self.status.append, LISTEN_QOS)
        self.garbage = 0  # ActionBatch bytes that are none (a test's malformed ones)
        self.sent_sub = sub(
            ActionBatch, t(ros_topics.ACTION_BATCH_TOPIC), self._on_sent, LISTEN_QOS, raw=True
        )
        # The state reader last: the arena's start gate counts it (see ArenaListener).
        sub(ArenaStateBatch, t(ros_topics.ARENA_STATE_BATCH_TOPIC), self._on_state, LISTEN_QOS)
        self.actions = self.node.create_publisher(
            ActionBatch, t(ros_topics.ACTION_BATCH_TOPIC), ros_topics.ACTION_QOS
        )
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.node)

    def _on_sent(self, data: bytes) -> None:
        try:
            self.sent.append(cdr.action_batch_from_bytes(data))
        except convert.MessageError:
            self.garbage += 1

    def _on_state(self, msg: ArenaStateBatch) -> None:
        self.states.append(convert.state_batch_from_msg(msg))

    def send(
        self, name: str, episode: int, step: int, actions: Any, version: int = 0, log_probs: Any = None
    ) -> None:
        msg = convert.fill_action_batch(
            ActionBatch(name=name), episode, step, version, np.asarray(actions),
            None if log_probs is None else np.asarray(log_probs),
        )  # fmt: skip
        self.actions.publish(msg)

    def round_rollout(self, episode: int) -> convert.RolloutArrays:
        """One round's rollouts joined in step order (checks that they tile it and that states chain)."""
        parts = sorted((r for r in self.rollouts if r.episode == episode), key=lambda r: r.first_step)
        assert parts, f"no rollout of round {episode}"
        step = 0
        for r in parts:
            assert r.first_step == step, f"round {episode}: rollout starts at {r.first_step}, expected {step}"
            step += r.n_steps
        for a, b in itertools.pairwise(parts):
            np.testing.assert_array_equal(a.states[-1], b.states[0])  # the last state is the next's first
        cat = {
            k: np.concatenate([getattr(r, k) for r in parts])
            for k in (
                "actions",
                "rewards",
                "log_probs",
                "policy_versions",
                "defaulted",
                "terminated",
                "truncated",
            )
        }
        return convert.RolloutArrays(
            parts[0].arena, parts[0].seq, episode, 0, parts[0].n_red, parts[0].env_ids,
            np.concatenate([parts[0].states[:1], *(r.states[1:] for r in parts)]),
            np.concatenate([parts[0].cooldowns[:1], *(r.cooldowns[1:] for r in parts)]), **cat,
        )  # fmt: skip
