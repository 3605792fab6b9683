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

from support.ros_procs import Proc, RosProcesses, ros_context, wait_for
from uav_duel_agents.policy_file import load_policy
from uav_duel_msgs.msg import NodeStatus, TransitionBatch
from uav_duel_sim import convert, ros_topics
from uav_duel_sim.core.params import ArenaParams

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
        t = convert.transitions_from_msg(msg)
        adv1_versions_in_data.append(int(t.policy_versions[:, 0].max()))

    with ros_context(ros.domain_id) as ctx:
        probe = LearnerProbe(ctx)
        probe.node.create_subscription(
            TransitionBatch, f"/arena1/{ros_topics.TRANSITIONS_TOPIC}", on_batch, ros_topics.TRANSITIONS_QOS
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


def test_arena_back_pressure_keeps_the_learner_on_its_update_ratio(ros: RosProcesses, tmp_path: Path) -> None:
    """`max_learner_backlog`: an arena holds its next episode while the learner's update_backlog is above
    it, so that a slow learner keeps its update ratio instead of writing updates off.

    A deliberately slow learner (batch 256, 256-wide critics, three updates per transition) against arenas
    flown by their own pilots (hundreds of steps/s). Without back-pressure (/arena1, 60 episodes: about
    2,800 update credits against the learner's max_update_backlog of 300) updates are written off
    (updates_skipped): the control that shows this test can fail. It would pass only if the learner kept
    up 2.8 updates per transition while the arena ran free; a loaded rehearsal measured about one (at one
    update per transition this control once failed). Then the test waits for the learner to work its
    backlog off, and /arena2 (20 episodes, max_learner_backlog 1) holds each episode until the learner has
    caught up: at most EPISODES_PER_STATUS (2) episodes begin on one status, 60 credits each, so even two
    statuses read before their episodes' batches arrived leave 1 + 4 * 60 < 300. Nothing more is written
    off, and the arena reports its holds.
    """
    cfg = write_config(
        tmp_path / "learner.yaml",
        batch_size=256,
        warmup_steps=256,
        critic_hidden=[256, 256],
        updates_per_step=3.0,
    )
    learner = ros.run(
        "uav_duel_learner", "learner", "--ros-args", "-p", f"config_file:={cfg}",
        "-p", "arena_namespaces:=['/arena1', '/arena2']", "-p", "status_period:=0.1",
        "-p", "max_update_backlog:=300",
    )  # fmt: skip

    def arena(ns: str, backlog: int, episodes: int) -> Proc:
        return ros.run(
            "uav_duel_sim", "arena", "--ros-args", "-r", f"__ns:={ns}", "-p", "t_max:=20", "-p", f"episodes:={episodes}",
            "-p", "red_pilot:=scripted", "-p", "blue_pilot:=random", "-p", "markers_rate_hz:=0.0",
            "-p", "publish_uav_topics:=false", "-p", "start_min_transition_subscribers:=2",
            "-p", "start_wait_s:=120.0", "-p", f"max_learner_backlog:={backlog}", name=f"arena{ns[-1]}",
        )  # fmt: skip

    with ros_context(ros.domain_id) as ctx:
        probe = LearnerProbe(ctx)
        arena_status: dict[str, dict[str, int]] = {}
        for ns in ("/arena1", "/arena2"):
            # The arena starts once the learner and this probe read its transitions (the gate of 2 above):
            # an arena that ran its few seconds before the probe discovered it would leave no status here.
            probe.node.create_subscription(
                TransitionBatch,
                f"{ns}/{ros_topics.TRANSITIONS_TOPIC}",
                lambda _m: None,
                ros_topics.TRANSITIONS_QOS,
                raw=True,
            )
            probe.node.create_subscription(
                NodeStatus, f"{ns}/{ros_topics.ARENA_STATUS_TOPIC}",
                lambda m, ns=ns: arena_status.__setitem__(ns, dict(zip(m.counter_names, m.counter_values, strict=True))),
                ros_topics.STATUS_QOS,
            )  # fmt: skip
        try:

            def play(ns: str, backlog: int, episodes: int, transitions: int) -> None:
                """One arena's episodes to its exit, then the learner holding all its transitions."""
                proc = arena(ns, backlog, episodes)
                probe.spin_until(
                    lambda: proc.popen.poll() is not None, 180, f"{ns}'s {episodes} episodes", learner
                )
                assert proc.popen.returncode == 0, proc.output()
                probe.spin_until(
                    lambda: probe.counters.get("transitions_received", 0) >= transitions, 30, f"{transitions} transitions"
                )  # fmt: skip

            play("/arena1", 0, 60, 1200)
            skipped = probe.counters["updates_skipped"]
            assert skipped > 0, (
                f"the control: a free-running arena outran the slow learner ({probe.counters})"
            )
            # the control's backlog (up to 300) worked off before the held phase
            probe.spin_until(
                lambda: bool(probe.training) and probe.training[-1].env_steps >= 1200
                and probe.training[-1].update_backlog <= 1,
                120, "the learner to work off the control's backlog", learner,
            )  # fmt: skip
            play("/arena2", 1, 20, 1600)
            # Each arena's last status (sent as it closes, before it exits) counts its episodes.
            played = {"/arena1": 60, "/arena2": 20}
            probe.spin_until(
                lambda: all(arena_status.get(ns, {}).get("episodes", 0) >= n for ns, n in played.items()),
                30, "the arenas' last status",
            )  # fmt: skip
            c = probe.counters
            print(f"learner {c}\narenas {arena_status}")  # in the report if an assertion fails
            assert c["updates_skipped"] == skipped, f"back-pressure on, still written off: {c}"
            assert c["batches_lost"] == 0 and c["batches_rejected"] == 0, c
            assert arena_status["/arena2"]["episodes_held"] > 0 and arena_status["/arena2"]["held_ms"] > 0
            assert arena_status["/arena1"]["episodes_held"] == 0
            assert max(s.update_backlog for s in probe.training) > 0
        finally:
            probe.close()
    assert learner.stop() == 0, learner.output()


def test_the_exported_policy_file_carries_the_arenas_parameters(ros: RosProcesses, tmp_path: Path) -> None:
    """The learner node's policy file names the ArenaParams its arena played with (asked of the arena's
    parameter service at export), as the headless trainer's does; a non-default r_hit shows they are the
    arena's and not the defaults."""
    policy = tmp_path / "policy.safetensors"
    learner = ros.run(
        "uav_duel_learner", "learner", "--ros-args", "-p", f"config_file:={write_config(tmp_path / 'l.yaml')}",
        "-p", "arena_namespaces:=['/arena1']", "-p", "max_episodes:=2", "-p", f"export_path:={policy}",
    )  # fmt: skip
    arena = ros.run(
        "uav_duel_sim", "arena", "--ros-args", "-r", "__ns:=/arena1", "-p", "t_max:=20", "-p", "r_hit:=0.2",
        "-p", "red_pilot:=scripted", "-p", "blue_pilot:=random", "-p", "markers_rate_hz:=0.0",
        "-p", "publish_uav_topics:=false",
    )  # fmt: skip
    wait_for(lambda: not learner.alive(), 120, "the learner to reach max_episodes, export and exit")
    assert learner.stop() == 0, learner.output()
    assert arena.alive(), arena.output()
    assert load_policy(policy).metadata["arena_params"] == ArenaParams(t_max=20, r_hit=0.2).to_dict()
