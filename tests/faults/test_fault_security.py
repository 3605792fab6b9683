"""HMAC on the learner's topics against a rogue publisher process, and discovery kept on this host.

With a key configured, the learner tags every ActorWeights and Exploration (HMAC-SHA256); the agent
refuses untagged and wrongly tagged ones. A rogue process on the same domain, while the real learner
publishes, tries everything it can without the key (tests/faults/rogue_publisher.py): the agent keeps the
learner's version and temperature, and counts each refusal under its reason.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fault_support import KEY_TEXT, START_TIMEOUT, Watch, agent_status_topic, start_learner, write_config

from support.ros_procs import REPO, RosProcesses, ros_context
from uav_duel_msgs.msg import ArenaState, UavAction
from uav_duel_sim import ros_topics

ROGUE = Path(__file__).resolve().parent / "rogue_publisher.py"


@pytest.mark.ros
def test_a_rogue_publisher_cannot_make_an_agent_fly_its_weights(ros: RosProcesses, tmp_path: Path) -> None:
    from agent_harness import state_msg

    key_file = tmp_path / "hmac.key"
    key_file.write_text(KEY_TEXT)
    key_file.chmod(0o600)  # owner-only, or the nodes refuse it
    key_file.chmod(0o600)
    learner = start_learner(ros, write_config(tmp_path / "learner.yaml"), key_file=key_file)
    agent = ros.run(
        "uav_duel_agents", "agent", "--ros-args", "-r", "__ns:=/s1", "-p", "uav:=adv1", "-p", "policy:=actor",
        "-p", "explore:=true", "-p", f"key_file:={key_file}", "-p", "status_period:=0.2", name="agent",
    )  # fmt: skip
    with ros_context(ros.domain_id) as ctx:
        w = Watch(ctx)
        topic = agent_status_topic("/s1", "adv1")
        w.watch_status(topic)
        actions = w.collect(UavAction, "/s1/actions", ros_topics.ACTION_QOS)
        states = w.publisher(ArenaState, "/s1/arena/state", ros_topics.STATE_QOS)

        def c() -> dict[str, int]:
            return w.counters(topic)

        w.spin_until(
            lambda: c().get("policy_version") == 1 and c().get("exploration_sequence") == 1,
            START_TIMEOUT, "the learner's weights (version 1) and temperature", [learner, agent],
        )  # fmt: skip
        rogue = ros.python(str(ROGUE), "adv1", "6", name="rogue")
        w.spin_until(lambda: "rogue done" in rogue.output(), 60, "the rogue's attempts", [learner, agent])
        # Every forgery reached the agent ("done" comes after the acknowledgements): wait for its status to
        # count the refusals (it may not count each one: its reader keeps the newest sample only).
        w.spin_until(
            lambda: all(c().get(f"weights_rejected_{r}", 0) >= 1 for r in ("untagged", "stale_version"))
            and c().get("weights_rejected_bad_tag", 0) >= 2 and c().get("exploration_rejected", 0) >= 2,
            30, "the agent to count the refusals", [learner, agent],
        )  # fmt: skip
        got = c()
        for reason in ("untagged", "bad_tag", "stale_version"):
            assert got[f"weights_rejected_{reason}"] >= 1, (reason, got)
        assert got["weights_rejected_bad_tag"] >= 2  # its own key, and the real message with a raised version
        assert got["exploration_rejected"] >= 2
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
    assert "(untagged)" in log and "(bad_tag)" in log and "still flying version 1" in log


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
