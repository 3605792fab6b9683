"""The off-policy learner node with a batched arena (n_envs > 1): rollouts of N arenas into its buffer.

A real arena process of N arenas (its own pilots: no agent processes) sends RolloutBatch and
EpisodeResultBatch messages; the learner must store every arena-step as one joint transition (S * N per
rollout), count N episodes per round, track the rollouts' sequence numbers like TransitionBatch's, and
update. A forged rollout (NaN rewards) is rejected with its reason and costs nothing else.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from learner_probe import LearnerProbe, write_config

from support.ros_procs import RosProcesses, ros_context
from uav_duel_msgs.msg import RolloutBatch
from uav_duel_sim import convert, ros_topics

pytestmark = pytest.mark.ros


def test_learner_stores_every_arena_step_of_a_batched_arena_and_rejects_a_bad_rollout(
    ros: RosProcesses, tmp_path: Path
) -> None:
    n, t_max, rounds, steps = 16, 20, 3, 10
    cfg = write_config(tmp_path / "learner.yaml")  # batch 32, warm-up 100, 1 update per transition
    learner = ros.run(
        "uav_duel_learner", "learner", "--ros-args", "-p", f"config_file:={cfg}",
        "-p", "arena_namespaces:=['/arena1']", "-p", "status_period:=0.2", "-p", "max_update_backlog:=0",
    )  # fmt: skip
    with ros_context(ros.domain_id) as ctx:
        probe = LearnerProbe(ctx)
        forged = probe.node.create_publisher(
            RolloutBatch, f"/arena1/{ros_topics.ROLLOUT_TOPIC}", ros_topics.ROLLOUT_QOS
        )
        try:
            probe.spin_until(
                lambda: forged.get_subscription_count() > 0, 120, "the learner's rollout reader", learner
            )
            rng = np.random.default_rng(0)
            s, a = 4, 6
            bad = convert.RolloutArrays(
                "/forged/arena", 0, 0, 0, 3, np.arange(2), rng.random((s + 1, 2, a, 4), dtype=np.float32),
                np.zeros((s + 1, 2, a), int), np.zeros((s, 2, a), int), np.full((s, 2, a), np.nan, np.float32),
                np.zeros((s, 2, 3), np.float32), np.zeros((s, a), np.uint32), np.zeros((s, a), bool),
                np.zeros(s, bool), np.zeros(s, bool),
            )  # fmt: skip
            forged.publish(convert.rollout_to_msg(bad))
            arena = ros.run(
                "uav_duel_sim", "arena", "--ros-args", "-r", "__ns:=/arena1", "-p", f"n_envs:={n}",
                "-p", f"episodes:={n * rounds}", "-p", f"t_max:={t_max}", "-p", f"transition_batch_steps:={steps}",
                "-p", "red_pilot:=scripted", "-p", "blue_pilot:=random", "-p", "start_min_transition_subscribers:=1",
                "-p", "start_wait_s:=120.0", "-p", "markers_rate_hz:=0.0",
            )  # fmt: skip
            probe.spin_until(lambda: arena.popen.poll() is not None, 180, "the arena's rounds", learner)
            assert arena.popen.returncode == 0, arena.output()
            want = rounds * t_max * n
            probe.spin_until(
                lambda: probe.counters.get("transitions_accepted", 0) >= want
                and probe.counters.get("episodes", 0) >= n * rounds,
                60, f"{want} transitions and {n * rounds} episodes", learner,
            )  # fmt: skip
            probe.spin(0.5)
            c = probe.counters
            rollouts = rounds * t_max // steps
            assert c["batches_received"] == rollouts + 1 and c["batches_accepted"] == rollouts, c
            assert c["batches_rejected"] == 1 and "rewards holds NaN" in probe.last_rejection, (
                probe.last_rejection
            )
            assert c["batches_lost"] == 0 and c["batches_duplicate"] == 0 and c["arena_restarts"] == 0, c
            assert c["transitions_accepted"] == want and c["buffer_size"] == want, c  # S * N per rollout
            assert c["episode_results_received"] == n * rounds and c["episodes"] == n * rounds, c
            assert c["transitions_defaulted_actions"] == 0 and c["updates"] > 0, c
            assert probe.training[-1].env_steps == want
        finally:
            probe.close()
    assert learner.stop() == 0, learner.output()
