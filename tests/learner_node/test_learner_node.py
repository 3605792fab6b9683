"""The learner node as a real process: transitions in over DDS, weights out to a real agent process.

The test process stands in for the arena (learner_probe.LearnerProbe): it publishes TransitionBatch and
EpisodeResult messages, including malformed ones, and ArenaState for an agent, and reads back the weights,
status and the agent's actions. The arena-driven test is in test_learner_with_arena.py.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from learner_probe import (
    N_RED,
    NAMES,
    OBS_DIM,
    LearnerProbe,
    batch_arrays,
    batch_msg,
    result_msg,
    state_msg,
    write_config,
)

from support.ros_procs import INSTALL, RosProcesses, ros_context
from uav_duel_agents import weights as wmod
from uav_duel_agents.policy_file import load_policy
from uav_duel_learner.checkpoint import BUFFER_FILE, STATE_FILE
from uav_duel_learner.node_core import latest_checkpoint
from uav_duel_msgs.msg import EpisodeResult, TransitionBatch
from uav_duel_sim import auth, convert, ros_topics

pytestmark = pytest.mark.ros

START_TIMEOUT = 40.0  # a cold start of a torch process on 2 busy cores


#: The installed default parameters file (learner/config/learner.yaml): every test loads it, then overrides.
PARAMS_FILE = INSTALL / "uav_duel_learner" / "share" / "uav_duel_learner" / "config" / "learner.yaml"


def learner_args(config: Path, *extra: str, namespaces: str = "['/arena1']") -> list[str]:
    return ["--ros-args", "--params-file", str(PARAMS_FILE), "-p", f"config_file:={config}",
            "-p", f"arena_namespaces:={namespaces}", "-p", "status_period:=0.2", *extra]  # fmt: skip


def test_learns_from_batches_rejects_bad_ones_and_a_real_agent_flies_the_weights(
    ros: RosProcesses, tmp_path: Path
) -> None:
    rings = auth.make_run_keys(
        tmp_path / "keys",
        {
            "learner": auth.KeyNeeds(sign=True),
            "adv1": auth.KeyNeeds([auth.action_label("/arena1", "adv1")], verify=True),
        },
    )
    agent_ring = auth.load_keyring(rings["adv1"])  # the test checks the signatures as an agent would
    cfg = write_config(tmp_path / "learner.yaml")
    learner = ros.run(
        "uav_duel_learner", "learner",
        *learner_args(cfg, "-p", "publish_every_updates:=20", "-p", f"keyring:={rings['learner']}",
                      namespaces="['/arena1', 'arena2', '/arena1/']"),  # two arenas, one listed twice
    )  # fmt: skip
    agent = ros.run(
        "uav_duel_agents", "agent", "--ros-args", "-r", "__ns:=/arena1", "-p", "uav:=adv1",
        "-p", "policy:=actor", "-p", "live_weights:=true", "-p", f"keyring:={rings['adv1']}", name="agent_adv1",
    )  # fmt: skip
    with ros_context(ros.domain_id) as ctx:
        probe = LearnerProbe(ctx)
        arena2 = probe.node.create_publisher(
            TransitionBatch, "/arena2/transitions", ros_topics.TRANSITIONS_QOS
        )
        arena2_results = probe.node.create_publisher(
            EpisodeResult, "/arena2/episode_result", ros_topics.RESULT_QOS
        )
        try:
            probe.wait_connected(START_TIMEOUT, alive=learner)
            probe.spin_until(
                lambda: arena2.get_subscription_count() == 1, 10, "the learner on /arena2", learner
            )
            # At start, before any data: version 1 of every red actor (latched) and a temperature.
            probe.spin_until(
                lambda: all(probe.weights.values()) and probe.exploration, 20, "initial weights", learner
            )
            assert probe.versions() == [1]
            for u in NAMES[:N_RED]:
                version, tensors = wmod.weights_from_msg(probe.weights[u][-1], u, OBS_DIM, 6, ring=agent_ring)
                assert version == 1 and tensors["fc0.weight"].shape == (32, OBS_DIM)
            assert (
                probe.exploration[-1].tau_exp > 0
                and wmod.exploration_from_msg(probe.exploration[-1], ring=agent_ring)[0] >= 1
            )

            # The agent flies version 1: its actions say so.
            step = 0

            def agent_flies(version: int) -> bool:
                nonlocal step
                probe.state_pub.publish(state_msg(0, step % 999))
                step += 1
                probe.spin(0.05)
                return any(a.name == "adv1" and a.policy_version >= version for a in probe.actions)

            probe.spin_until(lambda: agent_flies(1), START_TIMEOUT, "the agent flying version 1", agent)

            # Data: seq 0..11 with seq 8 never sent, seq 3..5 malformed, seq 6 sent twice.
            bad = {3: batch_msg(3), 4: batch_msg(4), 5: batch_arrays(5)}
            bad[3].obs = bad[3].obs[:-1]  # one value short
            bad[4].actions = bytes([9]) + bytes(bad[4].actions[1:])  # action 9 does not exist
            bad[5].rewards[0, 0] = np.nan
            bad[5] = convert.transitions_to_msg(bad[5])
            for seq in [0, 1, 2, 3, 4, 5, 6, 7, 6, 9, 10, 11]:
                probe.transitions_pub.publish(bad.get(seq) or batch_msg(seq))
            for ep, winner in enumerate(
                [EpisodeResult.WINNER_RED, EpisodeResult.WINNER_BLUE, EpisodeResult.WINNER_RED]
            ):
                probe.result_pub.publish(result_msg(ep, winner))
            broken = result_msg(3, EpisodeResult.WINNER_RED)
            broken.winner = 7
            probe.result_pub.publish(broken)
            # A second arena: its own sequence numbers and episode ids (episode 0 again is not a duplicate).
            for seq in (0, 1):
                arena2.publish(batch_msg(seq, arena="/arena2/arena"))
            arena2_results.publish(result_msg(0, EpisodeResult.WINNER_RED, arena="/arena2/arena"))

            # 10 good batches of 50 = 500 transitions; 1 update per transition stored once the buffer holds
            # the 100 warm-up transitions (the batch that completes warm-up counts): 450 updates.
            expected = 450
            probe.spin_until(
                lambda: probe.counters.get("updates", 0) >= expected and probe.counters.get("episodes", 0) >= 4,
                60, f"{expected} updates and 4 episodes", learner,
            )  # fmt: skip
            probe.spin(0.5)
            c = probe.counters
            assert c["batches_received"] == 14
            assert c["batches_rejected"] == 3 and c["batches_duplicate"] == 1 and c["batches_lost"] == 1
            assert c["transitions_accepted"] == 500 and c["buffer_size"] == 500
            assert c["updates"] == expected, "the update ratio (1 per transition after warm-up) is exact"
            assert c["episode_results_rejected"] == 1 and c["episodes"] == 4
            assert probe.last_rejection  # the reason of the newest rejection is published
            status = probe.training[-1]
            assert status.algorithm == "maddpg" and status.updates == expected and status.env_steps == 500
            assert math.isclose(status.win_rate, 3 / 4, rel_tol=1e-6) and status.episodes == 4
            assert status.batches_rejected == 3 and status.batches_lost == 1

            # Weights every 20 updates, versions rising; the agent picked up a newer version than 1.
            versions = probe.versions()
            assert versions == sorted(set(versions)) and versions[-1] == 1 + expected // 20
            assert all(probe.versions(u)[-1] == versions[-1] for u in NAMES[:N_RED])
            first = wmod.weights_from_msg(probe.weights["adv1"][0], "adv1", OBS_DIM, 6, ring=agent_ring)[1]
            last = wmod.weights_from_msg(probe.weights["adv1"][-1], "adv1", OBS_DIM, 6, ring=agent_ring)[1]
            assert not np.array_equal(first["fc0.weight"], last["fc0.weight"]), "the actor learned nothing"
            probe.spin_until(
                lambda: agent_flies(versions[-1]), 20, f"the agent flying version {versions[-1]}", agent
            )
            assert learner.alive() and agent.alive()
        finally:
            probe.close()
    assert learner.stop() == 0, learner.output()


def test_kill9_and_restart_resumes_with_rising_versions_then_exports_and_exits_0(
    ros: RosProcesses, tmp_path: Path
) -> None:
    cfg = write_config(tmp_path / "learner.yaml")
    ckpt = tmp_path / "ckpt"
    common = [
        "-p",
        "publish_every_updates:=10",
        "-p",
        f"checkpoint_dir:={ckpt}",
        "-p",
        "checkpoint_every_updates:=50",
    ]
    first = ros.run("uav_duel_learner", "learner", *learner_args(cfg, *common), name="learner_first")
    with ros_context(ros.domain_id) as ctx:
        probe = LearnerProbe(ctx)
        try:
            probe.wait_connected(START_TIMEOUT, alive=first)
            for seq in range(6):  # 300 transitions: 250 updates
                probe.transitions_pub.publish(batch_msg(seq))
            # Every update these transitions allow (250), and this probe holding the version of the last
            # one: `before` must be the newest version the learner ever published (what its sidecar keeps),
            # not one that a still-updating learner has since overtaken.
            probe.spin_until(
                lambda: probe.counters.get("updates", 0) >= 250 and probe.counters.get("checkpoints_written", 0) >= 1
                and probe.latest_version() == 1 + probe.counters["updates"] // 10,
                60, "250 updates, a checkpoint and their weights version", first,
            )  # fmt: skip
            before = probe.latest_version()
            assert before >= 20
            first.kill9()
            probe.wait_disconnected(120)  # before the restart: only its readers may match then
            updates_at_kill = probe.counters["updates"]

            # The restart resumes from the newest checkpoint (written at <= 250 updates) and publishes
            # above every version ever published, at once, although its weights are the checkpoint's.
            second = ros.run(
                "uav_duel_learner", "learner",
                *learner_args(cfg, *common, "-p", f"max_updates:={updates_at_kill + 60}",
                              "-p", f"export_path:={tmp_path / 'policy.safetensors'}"),
                name="learner_second",
            )  # fmt: skip
            probe.spin_until(
                lambda: probe.latest_version() > before, START_TIMEOUT, "a version above the old", second
            )
            resumed = probe.latest_version()
            assert resumed == before + 1  # the sidecar kept the newest version, not the checkpoint's
            probe.spin_until(lambda: "resumed from" in second.output(), 10, "the resume log line", second)
            # More data: the buffer was not checkpointed, so 100 warm-up transitions again, then updates.
            probe.wait_connected(10, alive=second)
            for seq in range(6, 12):
                probe.transitions_pub.publish(batch_msg(seq))
            probe.spin_until(lambda: not second.alive(), 90, "the learner to reach max_updates and exit")
            probe.spin(0.5)
            assert second.popen.returncode == 0, second.output()
            versions = probe.versions()
            assert versions == sorted(set(versions)), "versions never went down or repeated"
            assert versions[-1] > resumed
            seqs = [int(m.sequence) for m in probe.exploration]
            assert len(seqs) >= 2 and seqs == sorted(set(seqs)), (
                "exploration sequences rise across the restart"
            )

            pf = load_policy(tmp_path / "policy.safetensors")
            assert list(pf.actors) == NAMES[:N_RED]
            assert pf.metadata["policy_version"] == versions[-1] and pf.metadata["algorithm"] == "maddpg"
            last = wmod.weights_from_msg(probe.weights["adv2"][-1], "adv2", OBS_DIM, 6)[1]
            np.testing.assert_array_equal(pf.actors["adv2"].tensors()["fc0.weight"], last["fc0.weight"])
        finally:
            probe.close()


def test_checkpoint_buffer_true_resumes_with_the_replay_buffer_and_no_new_warm_up(
    ros: RosProcesses, tmp_path: Path
) -> None:
    """`checkpoint_buffer: true`: the restarted learner holds the checkpointed transitions (buffer_size)
    and updates on the next batch at once; with an empty buffer those 50 transitions would still be
    inside the 100 of warm-up, and no update would come."""
    cfg = write_config(tmp_path / "learner.yaml")  # batch 32, warm-up 100, 1 update per transition
    ckpt = tmp_path / "ckpt"
    common = [
        "-p",
        f"checkpoint_dir:={ckpt}",
        "-p",
        "checkpoint_every_updates:=50",
        "-p",
        "checkpoint_buffer:=true",
    ]
    first = ros.run("uav_duel_learner", "learner", *learner_args(cfg, *common), name="learner_first")
    with ros_context(ros.domain_id) as ctx:
        probe = LearnerProbe(ctx)
        try:
            probe.wait_connected(START_TIMEOUT, alive=first)
            for seq in range(4):  # 200 transitions: 150 updates (as in the test above), no credit left
                probe.transitions_pub.publish(batch_msg(seq))
            probe.spin_until(
                lambda: probe.counters.get("updates", 0) >= 150 and probe.counters.get("checkpoints_written", 0) >= 3,
                60, "150 updates and their checkpoint", first,
            )  # fmt: skip
            first.kill9()
            probe.wait_disconnected(120)  # before the restart: only its readers may match then
            newest = latest_checkpoint(ckpt)
            assert newest is not None and (newest / BUFFER_FILE).is_file(), newest
            st = json.loads((newest / STATE_FILE).read_text())["state"]
            saved = {"buffer_size": st["buffer"]["size"], "updates": st["algo"]["updates"]}
            assert saved == {"buffer_size": 200, "updates": 150}, saved

            second = ros.run(
                "uav_duel_learner", "learner", *learner_args(cfg, *common), name="learner_second"
            )
            probe.spin_until(lambda: "resumed from" in second.output(), START_TIMEOUT, "the resume", second)
            probe.wait_connected(10, alive=second)
            probe.spin_until(
                lambda: probe.counters.get("buffer_size", 0) == saved["buffer_size"]
                and probe.counters.get("updates", -1) == saved["updates"],
                30, "the restored buffer in the status", second,
            )  # fmt: skip
            probe.transitions_pub.publish(batch_msg(4))
            probe.spin_until(
                lambda: probe.counters.get("updates", 0) >= saved["updates"] + 50,
                60, "50 updates on the next 50 transitions (no new warm-up)", second,
            )  # fmt: skip
            assert probe.counters["buffer_size"] == saved["buffer_size"] + 50
        finally:
            probe.close()
    assert second.stop() == 0, second.output()


def test_bad_config_is_one_clear_error_and_a_nonzero_exit(ros: RosProcesses, tmp_path: Path) -> None:
    cfg = write_config(tmp_path / "learner.yaml", gamma=1.5)
    bad_value = ros.run("uav_duel_learner", "learner", *learner_args(cfg), name="bad_gamma")
    good = write_config(tmp_path / "good.yaml")
    # (without the params file: rcl keeps a file's integer over a command-line string of the same name)
    bad_type = ros.run(
        "uav_duel_learner", "learner", "--ros-args", "-p", f"config_file:={good}",
        "-p", "publish_every_updates:=often", name="bad_type",
    )  # fmt: skip
    for proc, words in (
        (bad_value, ["gamma", "must be in [0, 1)"]),
        (bad_type, ["publish_every_updates", "int"]),
    ):
        proc.popen.wait(60)
        out = proc.output()
        assert proc.popen.returncode == 2, out
        assert all(w in out for w in words) and "Traceback" not in out, out
