"""A rogue node on the swarm's DDS domain: forges the learner's weights and exploration for one UAV.

    python rogue_publisher.py UAV SECONDS [--ros-args ...]

It captures the learner's real (tagged, latched) ActorWeights of UAV, then publishes on the same topics,
over and over for SECONDS, everything an attacker without the key can make:
- untagged weights and exploration of a much higher version / sequence,
- weights and exploration tagged with a key of its own,
- the captured real message with a higher version (its tag no longer matches),
- the captured real message unchanged (a replay: not newer than what the agent flies).
Prints one line per kind sent, then, once its readers have acknowledged everything, "rogue done".
"""

from __future__ import annotations

import copy
import sys
import time

import numpy as np
import rclpy
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor

from uav_duel_agents import weights as wmod
from uav_duel_msgs.msg import ActorWeights, Exploration
from uav_duel_sim import ros_io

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


def main() -> int:
    uav, seconds = sys.argv[1], float(sys.argv[2])
    rclpy.init(args=sys.argv)
    node = rclpy.create_node("rogue")
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    captured: list[ActorWeights] = []
    node.create_subscription(ActorWeights, ros_io.weights_topic(uav), captured.append, ros_io.LATCHED_QOS)
    weights = node.create_publisher(ActorWeights, ros_io.weights_topic(uav), ros_io.LATCHED_QOS)
    exploration = node.create_publisher(Exploration, ros_io.exploration_topic(), ros_io.LATCHED_QOS)
    deadline = time.monotonic() + 30
    while not captured and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.1)
    if not captured:
        print("rogue: no real weights to capture", flush=True)
        return 1
    real = captured[-1]
    print(f"rogue: captured version {real.version}", flush=True)
    raised = copy.deepcopy(real)
    raised.version = real.version + 100  # keeps the real tag: it no longer matches
    forged = [
        ("untagged", wmod.weights_to_msg(uav, real.version + 1000, "x", tensors())),
        ("own_key", wmod.weights_to_msg(uav, real.version + 1001, "x", tensors(), key=ROGUE_KEY)),
        ("raised_copy", raised),
        ("replay", real),
    ]
    explore = [
        ("untagged", wmod.exploration_to_msg(1000, 50.0)),
        ("own_key", wmod.exploration_to_msg(1001, 50.0, key=ROGUE_KEY)),
    ]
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
