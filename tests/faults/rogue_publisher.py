"""A rogue node on the swarm's DDS domain: forges the learner's weights and exploration for one UAV.

    python rogue_publisher.py UAV SECONDS [KEYRING] [--ros-args ...]

It captures the learner's real (signed, latched) ActorWeights of UAV, then publishes on the same topics,
over and over for SECONDS, everything an attacker without the run's keys can make:
- unsigned weights and exploration of a much higher version / sequence,
- weights and exploration with an HMAC of a key of its own in the (retired, unread) auth_tag, unsigned,
- the captured real message with a higher version (its signature no longer matches),
- the captured real message unchanged (a replay: not newer than what the agent flies).
With KEYRING (an agent's keyring of the run: a compromised agent), also what that agent's keys can make:
- weights and exploration with an HMAC of the agent's own action key in auth_tag, unsigned,
- weights and exploration with this run's id, signed by an Ed25519 key of its own.
Prints one line per kind sent, then, once its readers have acknowledged everything, "rogue done".
"""

from __future__ import annotations

import array
import copy
import dataclasses
import sys
import tempfile
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import rclpy
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor

from uav_duel_agents import weights as wmod
from uav_duel_msgs.msg import ActorWeights, Exploration
from uav_duel_sim import auth, ros_topics

ROGUE_KEY = b"the-rogues-own-key-0123456789"


def tensors(hidden: int = 8) -> dict[str, np.ndarray]:
    """An actor that always HOLDs (what the rogue would like the UAV to fly)."""
    bias = np.zeros(6, np.float32)
    bias[0] = 50.0
    return {
        "fc0.weight": np.zeros((hidden, 14), np.float32),
        "fc0.bias": np.zeros(hidden, np.float32),
        "fc1.weight": np.zeros((6, hidden), np.float32),
        "fc1.bias": bias,
    }


def hmac_tagged(msg: Any, key: bytes, payload: Callable[[Any], bytes]) -> Any:
    """`msg` with an HMAC of `key` in auth_tag: what the retired shared-key path took; now no signature."""
    msg.auth_tag = array.array("B", auth.tag(key, payload(msg)))
    return msg


def main() -> int:
    uav, seconds = sys.argv[1], float(sys.argv[2])
    keyring = sys.argv[3] if len(sys.argv) > 3 and not sys.argv[3].startswith("-") else ""
    rclpy.init(args=sys.argv)
    node = rclpy.create_node("rogue")
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    captured: list[ActorWeights] = []
    node.create_subscription(
        ActorWeights, ros_topics.weights_topic(uav), captured.append, ros_topics.LATCHED_QOS
    )
    weights = node.create_publisher(ActorWeights, ros_topics.weights_topic(uav), ros_topics.LATCHED_QOS)
    exploration = node.create_publisher(Exploration, ros_topics.exploration_topic(), ros_topics.LATCHED_QOS)
    deadline = time.monotonic() + 30
    while not captured and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.1)
    if not captured:
        print("rogue: no real weights to capture", flush=True)
        return 1
    real = captured[-1]
    print(f"rogue: captured version {real.version}", flush=True)
    raised = copy.deepcopy(real)
    raised.version = real.version + 100  # keeps the real signature: it no longer matches
    wp, ep = wmod.weights_payload, wmod.exploration_payload
    forged = [
        ("unsigned", wmod.weights_to_msg(uav, real.version + 1000, "x", tensors())),
        (
            "own_key",
            hmac_tagged(wmod.weights_to_msg(uav, real.version + 1001, "x", tensors()), ROGUE_KEY, wp),
        ),
        ("raised_copy", raised),
        ("replay", real),
    ]
    explore = [
        ("unsigned", wmod.exploration_to_msg(1000, 50.0)),
        ("own_key", hmac_tagged(wmod.exploration_to_msg(1001, 50.0), ROGUE_KEY, ep)),
    ]
    if keyring:
        agent = auth.load_keyring(keyring)
        assert agent is not None
        (agent_key,) = agent.hmac_keys.values()
        with tempfile.TemporaryDirectory() as d:  # a key pair of its own, carrying the run's id
            own = auth.load_keyring(auth.make_run_keys(d, {"rogue": auth.KeyNeeds(sign=True)})["rogue"])
        assert own is not None
        own = dataclasses.replace(own, run_id=agent.run_id)
        forged += [
            (
                "agent_key",
                hmac_tagged(wmod.weights_to_msg(uav, real.version + 1002, "x", tensors()), agent_key, wp),
            ),
            ("own_signature", wmod.weights_to_msg(uav, real.version + 1003, "x", tensors(), ring=own)),
        ]
        explore += [
            ("agent_key", hmac_tagged(wmod.exploration_to_msg(1002, 50.0), agent_key, ep)),
            ("own_signature", wmod.exploration_to_msg(1003, 50.0, ring=own)),
        ]
    # Matched by the agent before the first forgery (its own subscription is the weights' other reader):
    # on a loaded machine discovery can take longer than the attempts.
    deadline = time.monotonic() + 30
    while (
        weights.get_subscription_count() < 2 or exploration.get_subscription_count() < 1
    ) and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        for kind, msg in forged:
            weights.publish(msg)
            print(f"rogue: weights {kind}", flush=True)
            ex.spin_once(timeout_sec=0.05)
        for kind, msg in explore:
            exploration.publish(msg)
            print(f"rogue: exploration {kind}", flush=True)
        ex.spin_once(timeout_sec=0.2)
    for pub in (weights, exploration):  # every forgery reached the readers before "done"
        pub.wait_for_all_acked(Duration(seconds=10))
    print("rogue done", flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
