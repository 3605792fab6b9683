"""Agents flying in the real arena process, started by the swarm command from a swarm file.

`ros2 run uav_duel_agents swarm FILE` brings up `ros2 run uav_duel_sim arena` and six agents (adv1 flies a
policy file, adv2-3 the scripted pilot, the blue team random); the test process listens to the arena's
topics like any other node. The swarm must exit by itself when the arena has played its episodes, with
no process left behind, and no agent may have been replaced by the lockstep default.
"""

from __future__ import annotations

import contextlib
import re
from pathlib import Path

import pytest
import yaml
from agent_harness import biased_tensors

from support.ros_procs import RosProcesses, ros_context, wait_for
from uav_duel_msgs.msg import EpisodeResult, TransitionBatch, UavAction
from uav_duel_sim import convert, ros_topics
from uav_duel_sim.core.params import Action

pytestmark = pytest.mark.ros


def pid_alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def test_swarm_flies_six_agents_in_the_real_arena_and_exits_with_it(
    ros: RosProcesses, tmp_path: Path
) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from uav_duel_agents.policy_file import save_policy

    save_policy(tmp_path / "red.safetensors", {"adv1": biased_tensors(Action.FIRE)}, {"policy_version": 42})
    episodes = 5
    swarm = {
        "episodes": episodes,
        "grace_s": 5.0,
        "arenas": [
            {
                "namespace": "arena1",
                # this test's listener is matched before step 0 (five episodes can take under a second)
                # and no step is given up on: a loaded machine can keep an agent from answering in 0.5 s
                "params": {"start_min_transition_subscribers": 1, "action_timeout_s": 0.0},
                "red": {"policy": "scripted"},
                "blue": {"policy": "random"},
                "agents": {
                    "adv1": {"policy": "actor", "policy_file": "red.safetensors", "live_weights": False}
                },
            }
        ],
    }
    f = tmp_path / "swarm.yaml"
    f.write_text(yaml.safe_dump(swarm))
    names = ["adv1", "adv2", "adv3", "agt1", "agt2", "agt3"]
    with ros_context(ros.domain_id) as ctx:
        node = rclpy.create_node("listener", context=ctx)
        results: list[EpisodeResult] = []
        batches: list[TransitionBatch] = []
        actions: list[UavAction] = []
        for topic, kind, store, qos in (
            (ros_topics.EPISODE_RESULT_TOPIC, EpisodeResult, results, ros_topics.RESULT_QOS),
            (ros_topics.TRANSITIONS_TOPIC, TransitionBatch, batches, ros_topics.TRANSITIONS_QOS),
            (ros_topics.ACTIONS_TOPIC, UavAction, actions, ros_topics.ACTION_QOS),
        ):
            node.create_subscription(kind, "/arena1/" + topic, store.append, qos)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        proc = ros.run("uav_duel_agents", "swarm", str(f), name="swarm")
        torch_free: dict[str, bool] = {}

        def check_maps() -> None:
            # once the arena has played an episode, the agents are flying: none has libtorch mapped
            if torch_free or not (results or batches):
                return
            for name, pid in re.findall(r"\[swarm\] started arena1/(a\w+\d) \(pid (\d+)\)", proc.output()):
                with contextlib.suppress(FileNotFoundError):
                    torch_free[name] = "torch" not in Path(f"/proc/{pid}/maps").read_text()

        def done() -> bool:
            executor.spin_once(timeout_sec=0.02)
            check_maps()
            return proc.popen.poll() is not None

        wait_for(done, 240, f"the swarm to finish {episodes} episodes\n{proc.output()}")
        for _ in range(20):
            executor.spin_once(timeout_sec=0.05)
        node.destroy_node()
    out = proc.output()
    assert proc.popen.returncode == 0, out
    assert "every arena has finished" in out
    pids = [int(p) for p in re.findall(r"\[swarm\] started \S+ \(pid (\d+)\)", out)]
    assert len(pids) == 7 and not [p for p in pids if pid_alive(p)]
    # every agent answered every step (the arena replaced none of them by the lockstep default)
    for uav in names:
        assert re.search(rf"\[arena1/{uav}\] .*{uav}: {episodes * 100} states answered", out), (uav, out)
    assert results, out  # matched with the transitions topic, but a moment later it may miss the first
    for r in results:
        assert list(r.names) == names and list(r.defaulted_actions) == [0] * 6, r
    assert len(batches) == episodes, out  # one per episode, every one (the arena waited for the listener)
    for b in batches:
        t = convert.transitions_from_msg(b, n_agents=6, obs_dim=14)
        assert (t.actions[:, 0] == Action.FIRE).all() and (t.policy_versions[:, 0] == 42).all()  # the file
        assert (t.policy_versions[:, 1:] == 0).all() and not t.defaulted.any()
    for a in actions:  # whatever the listener saw of the action traffic is consistent with that
        assert (
            (a.action, a.policy_version) == (Action.FIRE, 42) if a.name == "adv1" else a.policy_version == 0
        )
    assert sorted(torch_free) == names and all(torch_free.values()), torch_free
