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
from uav_duel_msgs.msg import EpisodeResult, UavAction
from uav_duel_sim import ros_io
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
    episodes = 3
    swarm = {
        "episodes": episodes,
        "grace_s": 5.0,
        "arenas": [
            {
                "namespace": "arena1",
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
    with ros_context(ros.domain_id) as ctx:
        node = rclpy.create_node("listener", context=ctx)
        results: list[EpisodeResult] = []
        actions: list[UavAction] = []
        node.create_subscription(
            EpisodeResult, "/arena1/" + ros_io.EPISODE_RESULT_TOPIC, results.append, ros_io.RESULT_QOS
        )
        node.create_subscription(
            UavAction, "/arena1/" + ros_io.ACTIONS_TOPIC, actions.append, ros_io.ACTION_QOS
        )
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        proc = ros.run("uav_duel_agents", "swarm", str(f), name="swarm")
        torch_free: dict[str, bool] = {}

        def check_maps() -> None:
            # while the agents fly: none of them has libtorch mapped
            for name, pid in re.findall(r"\[swarm\] started arena1/(a\w+\d) \(pid (\d+)\)", proc.output()):
                if name not in torch_free and any(a.name == name for a in actions):
                    with contextlib.suppress(FileNotFoundError):
                        torch_free[name] = "torch" not in Path(f"/proc/{pid}/maps").read_text()

        def done() -> bool:
            executor.spin_once(timeout_sec=0.05)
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
    assert len(results) >= episodes - 1, out  # the first result may precede our subscription's match
    for r in results:
        assert list(r.names) == ["adv1", "adv2", "adv3", "agt1", "agt2", "agt3"]
        assert list(r.defaulted_actions) == [0] * 6, f"an agent missed the lockstep: {r}"
    adv1 = [a for a in actions if a.name == "adv1"]
    assert adv1 and all((a.action, a.policy_version) == (Action.FIRE, 42) for a in adv1)
    others = [a for a in actions if a.name != "adv1"]
    assert others and all(a.policy_version == 0 and 0 <= a.action < len(Action) for a in others)
    assert {a.name for a in actions} == {"adv1", "adv2", "adv3", "agt1", "agt2", "agt3"}
    assert torch_free and all(torch_free.values()), torch_free
