"""Every uav_duel_msgs type crosses DDS between two real processes with all field values intact."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from support.msg_fill import fill, to_plain
from support.ros_procs import RosProcesses, ros_context

pytestmark = pytest.mark.ros

MSG_DIR = Path(__file__).resolve().parents[1] / "ros2_ws" / "src" / "uav_duel_msgs" / "msg"
TYPES = sorted(p.stem for p in MSG_DIR.glob("*.msg"))


def test_every_type_is_listed_in_cmake() -> None:
    cmake = (MSG_DIR.parent / "CMakeLists.txt").read_text()
    assert TYPES and all(f'"msg/{t}.msg"' in cmake for t in TYPES)


def test_every_message_type_round_trips_between_processes(ros: RosProcesses) -> None:
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    import uav_duel_msgs.msg as m

    echo = ros.python(str(Path(__file__).parent / "support" / "msg_echo.py"), *TYPES, name="echo")
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    with ros_context(ros.domain_id) as ctx:
        node = rclpy.create_node("msg_probe", context=ctx)
        sent, got, pubs = {}, {}, {}
        for seed, name in enumerate(TYPES, start=1):
            cls = getattr(m, name)
            sent[name] = fill(cls(), seed)
            pubs[name] = node.create_publisher(cls, f"/echo_in/{name}", qos)
            node.create_subscription(
                cls, f"/echo_out/{name}", lambda msg, n=name: got.setdefault(n, msg), qos
            )
        executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        deadline = time.monotonic() + 30
        while len(got) < len(TYPES) and time.monotonic() < deadline and echo.alive():
            for name in TYPES:
                if name not in got:
                    pubs[name].publish(sent[name])
            executor.spin_once(timeout_sec=0.2)
        node.destroy_node()
    missing = sorted(set(TYPES) - set(got))
    assert not missing, f"no echo for {missing}\n{echo.output()}"
    for name in TYPES:
        assert to_plain(got[name]) == to_plain(sent[name]), name
