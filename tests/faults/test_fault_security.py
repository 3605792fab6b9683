"""The learner's signed topics against a rogue publisher process and an earlier run's weights, and
discovery kept on this host.

With this run's keyrings the real learner signs every ActorWeights and Exploration (Ed25519, over the run id
and the canonical payload); the agent refuses unsigned and wrongly signed ones. An earlier run's weights of a
high version, latched on the topic before the learner starts (a bag replayed), are refused and lock nothing
out: the agent then flies the learner's version 1 (issue 22, item 4: the retired shared HMAC key took them,
and then refused the real run's weights as stale). A rogue process on the same domain, while the real
learner publishes, tries everything it can without the keys (tests/faults/rogue_publisher.py): the agent
keeps the learner's version and temperature, and counts each refusal under its reason.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fault_support import START_TIMEOUT, Watch, agent_status_topic, ros_args, start_learner, write_config

from support.ros_procs import REPO, RosProcesses, ros_context
from uav_duel_msgs.msg import ActorWeights, ArenaState, Exploration, UavAction
from uav_duel_sim import auth, ros_topics

ROGUE = Path(__file__).resolve().parent / "rogue_publisher.py"


@pytest.mark.ros
def test_a_rogue_publisher_cannot_make_an_agent_fly_its_weights(ros: RosProcesses, tmp_path: Path) -> None:
    from agent_harness import biased_tensors, state_msg

    from uav_duel_agents import weights as wmod
    from uav_duel_sim.core.params import Action

    needs = {
        "learner": auth.KeyNeeds(sign=True),
        "adv1": auth.KeyNeeds([auth.action_label("/s1", "adv1")], verify=True),
    }
    rings = auth.make_run_keys(tmp_path / "keys", needs)
    earlier = auth.load_keyring(auth.make_run_keys(tmp_path / "earlier", needs)["learner"])
    assert earlier is not None
    agent = ros.run(
        "uav_duel_agents", "agent",
        *ros_args("/s1", uav="adv1", policy="actor", explore=True, status_period=0.2),
        name="agent", env={auth.KEYRING_ENV: str(rings["adv1"])},
    )  # fmt: skip
    with ros_context(ros.domain_id) as ctx:
        w = Watch(ctx)
        topic = agent_status_topic("/s1", "adv1")
        w.watch_status(topic)
        actions = w.collect(UavAction, "/s1/actions", ros_topics.ACTION_QOS)
        states = w.publisher(ArenaState, "/s1/arena/state", ros_topics.STATE_QOS)

        def c() -> dict[str, int]:
            return w.counters(topic)

        # The earlier run's weights and temperature, latched before this run's learner publishes anything.
        old_weights = w.publisher(ActorWeights, ros_topics.weights_topic("adv1"), ros_topics.LATCHED_QOS)
        old_exploration = w.publisher(Exploration, ros_topics.exploration_topic(), ros_topics.LATCHED_QOS)
        old_weights.publish(wmod.weights_to_msg("adv1", 5000, "x", biased_tensors(Action.HOLD), ring=earlier))
        old_exploration.publish(wmod.exploration_to_msg(5000, 50.0, ring=earlier))
        w.spin_until(
            lambda: c().get("weights_rejected_bad_signature", 0) >= 1
            and c().get("exploration_rejected_bad_signature", 0) >= 1,
            START_TIMEOUT, "the agent to refuse the earlier run's weights", [agent],
        )  # fmt: skip
        assert c()["weights_accepted"] == 0 and c()["policy_version"] == 0
        learner = start_learner(ros, write_config(tmp_path / "learner.yaml"), keyring=rings["learner"])
        w.spin_until(
            lambda: c().get("policy_version") == 1 and c().get("exploration_sequence") == 1,
            START_TIMEOUT, "the learner's weights (version 1) and temperature", [learner, agent],
        )  # fmt: skip
        for pub in (
            old_weights,
            old_exploration,
        ):  # the replay ends: the rogue captures the learner's message
            w.node.destroy_publisher(pub)
        rogue = ros.python(str(ROGUE), "adv1", "6", name="rogue")
        w.spin_until(lambda: "rogue done" in rogue.output(), 60, "the rogue's attempts", [learner, agent])
        # Every forgery reached the agent ("done" comes after the acknowledgements): wait for its status to
        # count the refusals (it may not count each one: its reader keeps the newest sample only).
        w.spin_until(
            lambda: all(c().get(f"weights_rejected_{r}", 0) >= 1 for r in ("unsigned", "stale_version"))
            and c().get("weights_rejected_bad_signature", 0) >= 2 and c().get("exploration_rejected", 0) >= 3,
            30, "the agent to count the refusals", [learner, agent],
        )  # fmt: skip
        got = c()
        for reason in ("unsigned", "bad_signature", "stale_version"):
            assert got[f"weights_rejected_{reason}"] >= 1, (reason, got)
        assert (
            got["weights_rejected_bad_signature"] >= 2
        )  # the earlier run's, and the real one with a raised version
        assert got["exploration_rejected"] >= 3
        assert got["weights_accepted"] == 1 and got["policy_version"] == 1, got
        assert got["exploration_accepted"] == 1 and got["exploration_sequence"] == 1, got
        # And it flies the learner's actor: every answer carries the learner's version.
        for step in range(3):
            n = len(actions)
            msg = state_msg(0, step)
            w.spin_until(
                lambda msg=msg, n=n: (states.publish(msg), w.spin(0.1), len(actions) > n)[-1],
                20, "an answer", [agent],
            )  # fmt: skip
            assert actions[-1][1].policy_version == 1
        w.close()
    assert learner.alive() and agent.alive()
    log = agent.output()
    assert "(unsigned)" in log and "(bad_signature)" in log and "still flying version 1" in log


@pytest.mark.ros
def test_the_retired_shared_key_stops_agent_and_learner_saying_what_replaces_it(
    ros: RosProcesses, tmp_path: Path
) -> None:
    """A parameter file that still sets key_file, or the old environment variable, is refused at start (exit 2,
    one error line naming it, why it was retired and the keyring), never silently ignored."""
    params = tmp_path / "agent.yaml"
    params.write_text("/**:\n  ros__parameters:\n    key_file: secrets/hmac.key\n")
    agent = ros.run(
        "uav_duel_agents", "agent", "--ros-args", "-p", "uav:=adv1", "-p", "policy:=actor",
        "-p", "live_weights:=true", "--params-file", str(params), name="agent",
    )  # fmt: skip
    learner = ros.run(
        "uav_duel_learner",
        "learner",
        name="learner",
        env={"UAV_DUEL_HMAC_KEY_FILE": str(tmp_path / "hmac.key")},
    )
    for proc, what in (
        (agent, "parameter 'key_file'"),
        (learner, "environment variable UAV_DUEL_HMAC_KEY_FILE"),
    ):
        assert proc.popen.wait(START_TIMEOUT) == 2, proc.output()
        out = proc.output()
        errors = [line for line in out.splitlines() if line.startswith(("[ERROR]", "[FATAL]"))]
        assert len(errors) == 1 and "Traceback" not in out, out
        assert all(w in errors[0] for w in (what, "retired", "run id", "keyring", "docs/faults.md")), errors[
            0
        ]


def test_discovery_stays_on_this_host_unless_opened_up() -> None:
    """setup/env.sh defaults to LOCALHOST; no node overrides the middleware's discovery settings."""
    env_sh = (REPO / "setup" / "env.sh").read_text()
    assert re.search(
        r'ROS_AUTOMATIC_DISCOVERY_RANGE="\$\{ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST\}"', env_sh
    )
    offenders = []
    for path in (REPO / "ros2_ws" / "src").rglob("*.py"):
        text = path.read_text()
        for word in (
            "ROS_AUTOMATIC_DISCOVERY_RANGE",
            "ROS_STATIC_PEERS",
            "ROS_LOCALHOST_ONLY",
            "FASTRTPS_DEFAULT_PROFILES",
        ):
            if word in text and "environ[" in text:
                offenders.append(f"{path}: {word}")
    for path in (REPO / "learner" / "uav_duel_learner").rglob("*.py"):
        if "ROS_AUTOMATIC_DISCOVERY_RANGE" in path.read_text():
            offenders.append(str(path))
    assert not offenders, offenders
