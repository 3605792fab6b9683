"""The replay node over DDS: a bag's messages come back on the graph, in order, under a namespace."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from bag_helpers import norm, write_fake_bag
from rclpy.serialization import deserialize_message

from support.ros_procs import RosProcesses, ros_context
from uav_duel_sim.bag.mcap_bag import bag_topics, iter_raw_messages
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


class FakeClock:
    """The replay node's `time`: a sleep moves the clock on at once, so its schedule is checked exactly
    (not read off a loaded machine's wall clock)."""

    def __init__(self) -> None:
        self.now = 1000.0

    def monotonic(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        assert seconds > 0
        self.now += seconds


class PublishLog:
    """Stands in for one replay publisher: what it was handed, and when on the fake clock."""

    def __init__(self, topic: str, clock: FakeClock, log: list[tuple[float, str, bytes]]) -> None:
        self.topic, self.clock, self.log = topic, clock, log

    def publish(self, data: bytes) -> None:
        self.log.append((self.clock.now, self.topic, data))


@pytest.mark.parametrize("rate", [1.0, 2.5, 0.0])
def test_replay_waits_start_delay_then_keeps_the_recorded_spacing_over_rate(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, rate: float
) -> None:
    """docs/recording.md: `start_delay` s after the publishers exist, then the log-time spacing / `rate`
    (0: as fast as possible). The node's own code, in process, on a fake clock."""
    import rclpy

    from support.ros_procs import next_domain_id
    from uav_duel_sim.bag import replay_node

    bag = tmp_path / "src"
    write_fake_bag(bag, episodes=1, seed=2)  # log times 100 us apart
    recorded = list(iter_raw_messages(bag))
    clock = FakeClock()
    monkeypatch.setattr(replay_node, "time", clock)
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    args = ["replay", "--ros-args", "-p", f"bag:={bag}", "-p", f"rate:={rate}", "-p", "start_delay:=1.25"]
    rclpy.init(args=args, domain_id=next_domain_id())
    try:
        node = replay_node.ReplayNode()
        log: list[tuple[float, str, bytes]] = []
        node.pubs = {t: PublishLog(t, clock, log) for t in node.pubs}
        t0 = clock.now
        assert node.wait_ready() and clock.now == pytest.approx(t0 + 1.25, abs=1e-9) and log == []
        start = clock.now
        assert node.play_once()
        node.destroy_node()
    finally:
        rclpy.shutdown()
    assert [(t, d) for _, t, d in log] == [(m.topic, m.data) for m in recorded]  # all of it, in order
    first = recorded[0].log_time
    due = [start + ((m.log_time - first) / 1e9 / rate if rate else 0.0) for m in recorded]
    assert [at for at, _, _ in log] == pytest.approx(due, abs=1e-9)
    assert (log[-1][0] > start) == (rate > 0)  # a paced replay takes time, rate 0 none


def test_replay_refuses_a_negative_rate(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import rclpy

    from support.ros_procs import next_domain_id
    from uav_duel_sim.bag import replay_node

    write_fake_bag(tmp_path / "b", episodes=1, seed=1)
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    rclpy.init(
        args=["replay", "--ros-args", "-p", f"bag:={tmp_path / 'b'}", "-p", "rate:=-1.0"],
        domain_id=next_domain_id(),
    )
    try:
        with pytest.raises(ValueError, match=r"parameter .rate.: -1.0 is outside \[0, inf\]"):
            replay_node.ReplayNode()
    finally:
        rclpy.shutdown()


def test_replay_refuses_a_missing_bag_and_unknown_topics(ros: RosProcesses, tmp_path: Path) -> None:
    missing = ros.run("uav_duel_sim", "replay", "--ros-args", "-p", f"bag:={tmp_path / 'none'}")
    bag = tmp_path / "b"
    write_fake_bag(bag, episodes=1, seed=1)
    unknown = ros.run("uav_duel_sim", "replay", "--ros-args", "-p", f"bag:={bag}", "-p", "topics:=[/nope]")
    assert missing.popen.wait(30) == 2 and "cannot replay" in missing.output()
    assert unknown.popen.wait(30) == 2 and "/nope" in unknown.output()
