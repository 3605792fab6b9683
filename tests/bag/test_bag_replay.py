"""The replay node over DDS: a bag's messages come back on the graph, in order, under a namespace."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from bag_helpers import norm, write_fake_bag
from rclpy.serialization import deserialize_message

from support.ros_procs import RosProcesses, ros_context
from uav_duel_sim.bag.mcap_bag import bag_topics
from uav_duel_sim.bag.qos import replay_qos
from uav_duel_sim.bag.schema import message_class

pytestmark = pytest.mark.ros


def test_replay_republishes_the_bag_in_order_under_a_namespace(ros: RosProcesses, tmp_path: Path) -> None:
    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile

    bag = tmp_path / "src"
    sent = write_fake_bag(bag, episodes=2, seed=4)  # log times 100 us apart: ~0.45 s at rate 1.0
    topics = bag_topics(bag)
    got: list[tuple[str, bytes]] = []
    with ros_context(ros.domain_id) as ctx:
        node = rclpy.create_node("replay_probe", context=ctx)
        for name, info in topics.items():
            offered = replay_qos(info.offered_qos_profiles, 1)
            qos = QoSProfile(
                history=HistoryPolicy.KEEP_ALL,
                depth=1,
                reliability=offered.reliability,
                durability=offered.durability,
            )
            node.create_subscription(
                message_class(info.type_name),
                "/replay" + name,
                lambda data, n=name: got.append((n, data)),
                qos,
                raw=True,
            )
        # every topic the comparison below checks must have matched the probe before the first message
        wait = ",".join(n for n in topics if n != "/clock")
        replay = ros.run(
            "uav_duel_sim", "replay", "--ros-args", "-p", f"bag:={bag}", "-p", "rate:=1.0",
            "-p", "namespace:=/replay", "-p", f"wait_for:=[{wait}]",
        )  # fmt: skip
        ex = rclpy.executors.SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        deadline = time.monotonic() + 60
        reliable = [(t, d) for t, d in sent if t != "/clock"]  # /clock is best effort
        while time.monotonic() < deadline and sum(1 for t, _ in got if t != "/clock") < len(reliable):
            ex.spin_once(timeout_sec=0.1)
        node.destroy_node()
    assert replay.popen.wait(30) == 0, replay.output()

    # Per topic in recorded order, field for field: the replay publishes the bag's bytes (DDS may pad the
    # CDR payload to a multiple of 4, so bytes are compared decoded). Across topics the probe's executor
    # takes them in its own order.
    def decoded(pairs: list[tuple[str, bytes]]) -> dict[str, list]:
        out: dict[str, list] = {}
        for t, d in pairs:
            out.setdefault(t, []).append(norm(deserialize_message(d, message_class(topics[t].type_name))))
        return out

    assert decoded([p for p in got if p[0] != "/clock"]) == decoded(reliable)
    assert f"replayed {len(sent)} messages" in replay.output()


def test_replay_refuses_a_missing_bag_and_unknown_topics(ros: RosProcesses, tmp_path: Path) -> None:
    missing = ros.run("uav_duel_sim", "replay", "--ros-args", "-p", f"bag:={tmp_path / 'none'}")
    bag = tmp_path / "b"
    write_fake_bag(bag, episodes=1, seed=1)
    unknown = ros.run("uav_duel_sim", "replay", "--ros-args", "-p", f"bag:={bag}", "-p", "topics:=[/nope]")
    assert missing.popen.wait(30) == 2 and "cannot replay" in missing.output()
    assert unknown.popen.wait(30) == 2 and "/nope" in unknown.output()
