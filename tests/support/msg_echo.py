"""A node that republishes every uav_duel_msgs message it receives on /echo_in/<Type> to /echo_out/<Type>."""

from __future__ import annotations

import sys

import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy

import uav_duel_msgs.msg as m


def main() -> None:
    rclpy.init()
    node = rclpy.create_node("msg_echo")
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    keep = []
    for name in sys.argv[1:]:
        cls = getattr(m, name)
        pub = node.create_publisher(cls, f"/echo_out/{name}", qos)
        keep.append(node.create_subscription(cls, f"/echo_in/{name}", pub.publish, qos))
    node.get_logger().info(f"echoing {len(keep)} types")
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
