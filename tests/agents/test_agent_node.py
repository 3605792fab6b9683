"""The agent node as a real process over DDS, driven by the test process acting as its arena.

The test process publishes the ArenaState of each step itself (agent_harness.Probe), so that a weights
update can be placed exactly in the middle of an episode; tests/agents/test_agent_in_arena.py flies agents
in the real arena process.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from agent_harness import NAMES, Probe, biased_tensors, state_msg

from support.ros_procs import Proc, RosProcesses, ros_context
from uav_duel_agents import weights as wmod
from uav_duel_agents.agent_node import observe
from uav_duel_sim import auth
from uav_duel_sim.core.observation import local_observations, observation_index
from uav_duel_sim.core.params import Action


def start_agent(ros: RosProcesses, uav: str, *params: str, env: dict[str, str] | None = None) -> Proc:
    args = ["--ros-args", "-p", f"uav:={uav}", "-p", "status_period:=0.2"]
    for p in params:
        args += ["-p", p]
    return ros.run("uav_duel_agents", "agent", *args, name=f"agent_{uav}", env=env)


def mapped_files(pid: int) -> str:
    return Path(f"/proc/{pid}/maps").read_text()


def test_observation_is_the_cores_local_observation() -> None:
    """The agent's allocation-free observation equals local_observations' row for every UAV."""
    msg = state_msg(3, 17)
    st = __import__("uav_duel_sim.convert", fromlist=["state_from_msg"]).state_from_msg(msg, NAMES)
    want = local_observations(st.pos, st.yaw + 4 * np.pi, st.speed, 3)  # unwrapped yaw in: both wrap it
    for u in msg.uavs:
        u.pose.theta += 4 * np.pi
    table = observation_index(3, 3, 4)
    for i in range(len(NAMES)):
        got = observe(msg, NAMES, np.zeros((6, 4)), table[i : i + 1], np.zeros((1, 14), np.float32))
        np.testing.assert_array_equal(got[0], want[i])


def test_an_agent_that_only_flies_imports_no_torch() -> None:
    code = (
        "import sys, uav_duel_agents.agent_node, uav_duel_agents.policy_file, uav_duel_agents.weights; "
        "sys.exit(3 if 'torch' in sys.modules else 0)"
    )
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


@pytest.mark.ros
@pytest.mark.parametrize("raw_state", ["true", "false"])
def test_pilot_agent_answers_every_state_with_version_zero(ros: RosProcesses, raw_state: str) -> None:
    """Both state paths: the raw-bytes decoder (default) and rclpy's typed messages."""
    agent = start_agent(ros, "agt2", "policy:=scripted", "n_red:=3", "n_blue:=3", f"raw_state:={raw_state}")
    with ros_context(ros.domain_id) as ctx:
        probe = Probe(ctx, ["agt2"])
        acts = [probe.step("agt2", 1, k) for k in range(5)]
        # a re-sent state gets the very same action again
        again = len(probe.actions)
        probe.state_pub.publish(state_msg(1, 4))
        probe.spin_until(lambda: len(probe.actions) > again, 10, "the answer to a re-sent state")
        # the last state of the episode needs no action
        n = len(probe.actions)
        probe.state_pub.publish(state_msg(1, 100, t_max=100))
        probe.spin_until(lambda: probe.counters("agt2").get("states_received", 0) >= 7, 10, "status")
        # a malformed state (UAVs out of arena order) is counted, not answered; the agent flies on
        bad = state_msg(1, 50)
        bad.uavs[3].name, bad.uavs[4].name = "agt2", "agt1"
        probe.state_pub.publish(bad)
        probe.spin_until(
            lambda: probe.counters("agt2").get("states_rejected", 0) == 1, 10, "a rejected state"
        )
        assert "agt" in probe.last_rejection["agt2"], probe.last_rejection
        for _ in range(10):
            probe.executor.spin_once(timeout_sec=0.02)
        unanswered = len(probe.actions) == n  # neither the last state nor the malformed one was answered
        acts.append(probe.step("agt2", 1, 5))
        probe.close()
    assert [a.step for a in acts] == list(range(6))
    # exactly the core's scripted pilot on agt2's own observation
    from uav_duel_sim.convert import state_from_msg
    from uav_duel_sim.core.params import TEAM_BLUE, ArenaParams
    from uav_duel_sim.core.pilots import PILOTS

    want = []
    for k in range(6):
        st = state_from_msg(state_msg(1, k), NAMES)
        obs = local_observations(st.pos, st.yaw, st.speed, 3)[NAMES.index("agt2")]
        want.append(int(PILOTS["scripted"](obs[None], None, ArenaParams(), team=TEAM_BLUE, cooldown=0)[0]))
    assert [a.action for a in acts] == want and len(set(want)) > 1
    assert all(a.episode == 1 and a.name == "agt2" and a.policy_version == 0 for a in acts)
    assert all(0 <= a.action < len(Action) for a in acts)
    assert probe.actions[again].action == acts[4].action and probe.actions[again].step == 4
    assert unanswered and len(probe.actions) == n + 1
    assert agent.alive(), agent.output()


@pytest.mark.ros
def test_weights_update_is_picked_up_mid_episode(ros: RosProcesses) -> None:
    agent = start_agent(ros, "adv1", "policy:=actor")
    with ros_context(ros.domain_id) as ctx:
        probe = Probe(ctx, ["adv1"])
        before = [probe.step("adv1", 7, k) for k in range(3)]  # no weights yet: HOLD, version 0
        probe.weights_pubs["adv1"].publish(
            wmod.weights_to_msg("adv1", 1, "maddpg", biased_tensors(Action.ACCELERATE))
        )
        probe.spin_until(
            lambda: probe.counters("adv1").get("weights_accepted") == 1, 20, "weights v1 accepted"
        )
        mid = [probe.step("adv1", 7, k) for k in range(3, 6)]
        probe.weights_pubs["adv1"].publish(
            wmod.weights_to_msg("adv1", 2, "maddpg", biased_tensors(Action.TURN_LEFT))
        )
        probe.spin_until(lambda: probe.counters("adv1").get("policy_version") == 2, 20, "weights v2 flown")
        after = [probe.step("adv1", 7, k) for k in range(6, 9)]
        probe.close()
    assert [(a.action, a.policy_version) for a in before] == [(Action.HOLD, 0)] * 3
    assert [(a.action, a.policy_version) for a in mid] == [(Action.ACCELERATE, 1)] * 3
    assert [(a.action, a.policy_version) for a in after] == [(Action.TURN_LEFT, 2)] * 3
    assert "torch" not in mapped_files(agent.pid)  # the flying agent never loaded libtorch
    assert agent.alive(), agent.output()


@pytest.mark.ros
def test_restarted_agent_receives_the_latest_weights_at_once(ros: RosProcesses) -> None:
    with ros_context(ros.domain_id) as ctx:
        probe = Probe(ctx, ["adv2"])
        for version, action in ((1, Action.DECELERATE), (2, Action.FIRE)):
            probe.weights_pubs["adv2"].publish(
                wmod.weights_to_msg("adv2", version, "cm-maddpg", biased_tensors(action))
            )
        for life in range(2):
            agent = start_agent(ros, "adv2", "policy:=actor")
            probe.status.pop("adv2", None)
            probe.spin_until(
                lambda: probe.counters("adv2").get("weights_accepted", 0) >= 1, 30, "latched weights"
            )
            first = probe.step("adv2", 1 + life, 0)
            counters = probe.counters("adv2")
            # transient local, depth 1: only the newest weights are delivered, the first state is already flown with them
            assert counters["weights_accepted"] == 1 and counters["policy_version"] == 2, counters
            assert (first.action, first.policy_version) == (Action.FIRE, 2)
            agent.kill9()  # a crash, not a clean stop: the next life starts from nothing
        probe.close()


@pytest.mark.ros
def test_rejected_updates_are_counted_and_the_agent_keeps_flying(ros: RosProcesses, tmp_path: Path) -> None:
    needs = {
        "learner": auth.KeyNeeds(sign=True),
        "adv3": auth.KeyNeeds([auth.action_label("", "adv3")], verify=True),
    }
    paths = auth.make_run_keys(tmp_path / "run", needs)
    signer = auth.load_keyring(paths["learner"])
    stranger = auth.load_keyring(auth.make_run_keys(tmp_path / "other", needs)["learner"])  # another run's
    agent = start_agent(ros, "adv3", "policy:=actor", env={auth.KEYRING_ENV: str(paths["adv3"])})
    good = wmod.weights_to_msg("adv3", 5, "cm-maddpg", biased_tensors(Action.TURN_RIGHT), ring=signer)

    def resign(m):  # a doctored message signed anew: the checks behind the signature run
        m.signature = list(signer.sign(wmod.signed_payload(signer.run_id, wmod.weights_payload(m))))
        return m

    nan = wmod.weights_to_msg("adv3", 9, "cm-maddpg", biased_tensors(Action.HOLD), ring=signer)
    nan.data[0] = float("nan")
    shape = wmod.weights_to_msg("adv3", 9, "cm-maddpg", biased_tensors(Action.HOLD), ring=signer)
    shape.tensors[0].shape = [14, 8]
    older = wmod.weights_to_msg("adv3", 4, "cm-maddpg", biased_tensors(Action.HOLD), ring=signer)
    forged = wmod.weights_to_msg("adv3", 9, "cm-maddpg", biased_tensors(Action.HOLD), ring=stranger)
    unsigned = wmod.weights_to_msg("adv3", 9, "cm-maddpg", biased_tensors(Action.HOLD))
    wrong = wmod.weights_to_msg("adv1", 9, "cm-maddpg", biased_tensors(Action.HOLD), ring=signer)
    bad = [("nan", resign(nan)), ("shape", resign(shape)), ("stale_version", older), ("bad_signature", forged),
           ("unsigned", unsigned), ("wrong_agent", wrong)]  # fmt: skip
    with ros_context(ros.domain_id) as ctx:
        probe = Probe(ctx, ["adv3"])
        probe.weights_pubs["adv3"].publish(good)
        probe.spin_until(lambda: probe.counters("adv3").get("policy_version") == 5, 30, "good weights flown")
        for k, (reason, msg) in enumerate(bad, start=1):
            probe.weights_pubs["adv3"].publish(msg)
            probe.spin_until(
                lambda k=k: probe.counters("adv3").get("weights_rejected") == k, 20, f"rejection {reason}"
            )
            assert probe.counters("adv3")[f"weights_rejected_{reason}"] == 1, (reason, probe.counters("adv3"))
            assert probe.last_rejection["adv3"].startswith(f"weights: {reason}")
            act = probe.step("adv3", 2, k)
            assert (act.action, act.policy_version) == (Action.TURN_RIGHT, 5), reason  # still the good policy
        probe.close()
    counters = probe.counters("adv3")
    assert counters["weights_accepted"] == 1 and counters["weights_rejected"] == len(bad)
    log = agent.output()
    assert all(f"({reason})" in log for reason, _ in bad), log
    assert agent.alive(), log


@pytest.mark.ros
def test_agent_flies_a_policy_file_and_takes_only_newer_live_weights(
    ros: RosProcesses, tmp_path: Path
) -> None:
    from uav_duel_agents.policy_file import save_policy

    path = tmp_path / "red.safetensors"
    save_policy(path, {"adv1": biased_tensors(Action.FIRE)}, {"policy_version": 12, "algorithm": "cm-maddpg"})
    # a blue UAV flying red adv1's network from the file (actor_name), with live weights on
    agent = start_agent(ros, "agt1", "policy:=actor", f"policy_file:={path}", "actor_name:=adv1")
    with ros_context(ros.domain_id) as ctx:
        probe = Probe(ctx, ["agt1"])
        first = probe.step("agt1", 1, 0)
        probe.weights_pubs["agt1"].publish(
            wmod.weights_to_msg("agt1", 11, "maddpg", biased_tensors(Action.HOLD))
        )
        probe.spin_until(
            lambda: probe.counters("agt1").get("weights_rejected_stale_version") == 1, 20, "stale"
        )
        still = probe.step("agt1", 1, 1)
        probe.weights_pubs["agt1"].publish(
            wmod.weights_to_msg("agt1", 13, "maddpg", biased_tensors(Action.TURN_LEFT))
        )
        probe.spin_until(lambda: probe.counters("agt1").get("policy_version") == 13, 20, "v13 flown")
        newer = probe.step("agt1", 1, 2)
        probe.close()
    assert [(a.action, a.policy_version) for a in (first, still, newer)] == [
        (Action.FIRE, 12), (Action.FIRE, 12), (Action.TURN_LEFT, 13)
    ]  # fmt: skip
    assert agent.alive(), agent.output()


@pytest.mark.ros
def test_agent_flies_a_file_sampled_at_the_files_tau(ros: RosProcesses, tmp_path: Path) -> None:
    """A file whose flight says "sample at tau 2" is flown so by an agent (flight:=file, the default): the
    distribution of its actions, not the parsed metadata. Logits favour TURN_LEFT by 2: greedy would give it
    always, tau 1 with P = e^2 / (e^2 + 5) = 0.596, tau 2 with P = e / (e + 5) = 0.352."""
    from uav_duel_agents.policy_file import save_policy

    tensors = biased_tensors(Action.TURN_LEFT)
    tensors["fc1.bias"][int(Action.TURN_LEFT)] = 2.0
    path = tmp_path / "sampled.safetensors"
    save_policy(path, {"adv1": tensors}, {"flight": {"mode": "sample", "tau": 2.0}})
    agent = start_agent(
        ros, "adv1", "policy:=actor", f"policy_file:={path}", "live_weights:=false", "seed:=3"
    )
    n = 240
    with ros_context(ros.domain_id) as ctx:
        probe = Probe(ctx, ["adv1"])
        acts = [probe.step("adv1", 1 + k // 100, k % 100).action for k in range(n)]
        probe.close()
    left = sum(a == Action.TURN_LEFT for a in acts) / n
    assert abs(left - np.exp(1.0) / (np.exp(1.0) + 5.0)) < 0.11, left  # 3.5 sd; tau 1 is 7 sd away
    assert len(set(acts)) >= 4, acts
    assert agent.alive(), agent.output()


@pytest.mark.ros
def test_bad_parameters_stop_the_agent_with_a_clear_error(ros: RosProcesses, tmp_path: Path) -> None:
    bad = [
        ("uav:=adv9",),
        ("uav:=adv1", "policy:=kamikaze"),
        ("uav:=adv1", "policy:=actor", f"policy_file:={tmp_path / 'missing.safetensors'}"),
        ("uav:=adv1", "policy:=actor", "mirror:=true", "live_weights:=false"),
        ("uav:=agt1", "policy:=actor", "mirror:=true"),
    ]
    procs = []
    for params in bad:
        args = ["--ros-args"]
        for p in params:
            args += ["-p", p]
        procs.append(ros.run("uav_duel_agents", "agent", *args, name="bad_agent"))
    wants = (
        "adv9",
        "kamikaze",
        "missing.safetensors",
        "'mirror': is for a blue UAV",
        "'mirror': needs live_weights",
    )
    for proc, want in zip(procs, wants, strict=True):
        rc = proc.popen.wait(60)
        assert rc == 2 and want in proc.output(), proc.output()


@pytest.mark.ros
def test_a_blue_agent_flies_the_red_team_in_the_mirror(ros: RosProcesses) -> None:
    """mirror:=true (`make play --blue team`): blue UAV agt1 flies the shipped red team's actor of adv3 on its
    observation turned by 180 degrees, as the panel plays a red-trained team as blue (evaluation's mirrored
    file policy): the same greedy actions, step for step."""
    from uav_duel_agents.policy_file import load_policy
    from uav_duel_sim import convert
    from uav_duel_sim.core.observation import mirror_observations

    path = Path(__file__).resolve().parents[2] / "ros2_ws/src/uav_duel_agents/policies/hunter_red.safetensors"
    actor = load_policy(path).actors["adv3"]  # blue UAV k flies red UAV n-1-k's actor
    agent = start_agent(
        ros, "agt1", "policy:=actor", f"policy_file:={path}", "mirror:=true", "live_weights:=false",
        "flight:=greedy",
    )  # fmt: skip
    steps = range(12)
    with ros_context(ros.domain_id) as ctx:
        probe = Probe(ctx, ["agt1"])
        got = [probe.step("agt1", 1, k).action for k in steps]
        probe.close()
    want, plain = [], []
    for k in steps:
        st = convert.state_from_msg(state_msg(1, k), NAMES)
        obs = local_observations(st.pos, st.yaw, st.speed, 3)[3:4]  # agt1's own observation
        want.append(int(actor.greedy(mirror_observations(obs, 3, 3), np.zeros(1, np.int64))[0]))
        plain.append(int(actor.greedy(obs, np.zeros(1, np.int64))[0]))
    assert got == want
    assert plain != want  # the mirror changes what the actor does: the test tells them apart
    assert agent.alive(), agent.output()
