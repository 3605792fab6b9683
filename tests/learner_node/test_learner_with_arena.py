"""The whole loop over DDS: a real arena process feeds the learner, a real agent process flies its weights.

adv1 is flown by `ros2 run uav_duel_agents agent` (policy actor, live weights); the other red UAVs and the
blue team are flown by the arena's own core pilots, so the loop needs only three node processes on two
cores. The learner must take the arena's batches without a loss or a rejection, update, and publish
versions that the agent flies: its UavAction.policy_version rises, and so do the versions the arena
records in its transitions (the data the learner learns from was produced by the learner's own weights).
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from learner_probe import LearnerProbe, write_config

from support.ros_procs import RosProcesses, ros_context
from uav_duel_msgs.msg import TransitionBatch
from uav_duel_sim import ros_io

pytestmark = pytest.mark.ros


def test_learner_takes_a_real_arenas_transitions_and_a_real_agent_flies_rising_versions(
    ros: RosProcesses, tmp_path: Path
) -> None:
    cfg = write_config(tmp_path / "learner.yaml")  # batch 32, warm-up 100, 1 update per transition
    learner = ros.run(
        "uav_duel_learner", "learner", "--ros-args", "-p", f"config_file:={cfg}",
        "-p", "arena_namespaces:=['/arena1']", "-p", "publish_every_updates:=10", "-p", "status_period:=0.2",
    )  # fmt: skip
    agent = ros.run(
        "uav_duel_agents", "agent", "--ros-args", "-r", "__ns:=/arena1", "-p", "uav:=adv1",
        "-p", "policy:=actor", "-p", "live_weights:=true", "-p", "explore:=true", name="agent_adv1",
    )  # fmt: skip
    arena = ros.run(
        "uav_duel_sim", "arena", "--ros-args", "-r", "__ns:=/arena1", "-p", "t_max:=50",
        "-p", "transition_batch_steps:=25", "-p", "pilot.adv2:=scripted", "-p", "pilot.adv3:=scripted",
        "-p", "blue_pilot:=random", "-p", "markers_rate_hz:=0.0", "-p", "publish_uav_topics:=false",
    )  # fmt: skip
    adv1_versions_in_data: list[int] = []

    def on_batch(msg: TransitionBatch) -> None:
        t = ros_io.transitions_from_msg(msg)
        adv1_versions_in_data.append(int(t.policy_versions[:, 0].max()))

    with ros_context(ros.domain_id) as ctx:
        probe = LearnerProbe(ctx)
        probe.node.create_subscription(
            TransitionBatch, f"/arena1/{ros_io.TRANSITIONS_TOPIC}", on_batch, ros_io.TRANSITIONS_QOS
        )
        try:

            def adv1_flown() -> int:
                return max((a.policy_version for a in probe.actions if a.name == "adv1"), default=0)

            probe.spin_until(
                lambda: probe.counters.get("episodes", 0) >= 4
                and probe.counters.get("updates", 0) >= 50
                and adv1_flown() >= 4,
                90, "4 episodes, 50 updates and the agent flying version 4", learner,
            )  # fmt: skip
            c = probe.counters
            assert c["batches_accepted"] >= 8 and c["transitions_accepted"] >= 200
            assert c["batches_rejected"] == 0 and c["batches_lost"] == 0 and c["batches_duplicate"] == 0
            assert c["transitions_accepted"] % 25 == 0  # whole batches of the real arena
            versions = probe.versions()
            assert versions == sorted(set(versions))  # (the probe may join after version 1)
            flown = [a.policy_version for a in probe.actions if a.name == "adv1"]
            assert flown == sorted(flown), "the agent never went back to an older version"
            # 0 while no weights had arrived (HOLD), then the learner's versions, newer and newer.
            assert len(set(flown)) >= 3 and flown[-1] >= 4, "the agent picked up newer weights"
            # The learner's own weights produced part of its data: versions > 1 appear in the transitions.
            assert max(adv1_versions_in_data) >= 2
            status = probe.training[-1]
            assert status.episodes >= 4 and 0.0 <= status.win_rate <= 1.0
            assert learner.alive() and agent.alive() and arena.alive()
        finally:
            probe.close()
    assert learner.stop() == 0, learner.output()
