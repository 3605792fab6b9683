"""`ros2 run uav_duel_sim replay --ros-args -p bag:=DIR -p rate:=1.0`: a bag's topics back onto the graph.

Messages are published as the serialized bytes stored in the bag (rclpy's Publisher.publish takes
``bytes`` and hands them to rmw untouched), in recorded order, at the recorded log-time spacing divided
by `rate` (0 = as fast as possible). Each topic is offered with the recorded QoS (reliable/transient
local only when every recorded publisher offered it, history keep-last `depth`), optionally under a
namespace prefix, so agents, the analysis or RViz/Foxglove can be driven from a bag (docs/recording.md).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from uav_duel_sim import ros_topics

from .mcap_bag import BagError, bag_topics, iter_raw_messages
from .qos import replay_qos
from .schema import SchemaError, message_class

__all__ = ["ReplayNode", "main"]

T = ParameterType
PARAMETERS: dict[str, tuple[Any, str, int]] = {
    "bag": ("", "bag directory (or one .mcap file) to replay", T.PARAMETER_STRING),
    "rate": (1.0, "speed factor of the recorded timing (2.0 = twice as fast; 0 = as fast as possible)", T.PARAMETER_DOUBLE),
    "topics": ([""], "replay only these recorded topics ([''] = all)", T.PARAMETER_STRING_ARRAY),
    "namespace": ("", "prefix every topic with this namespace ('' = the recorded names)", T.PARAMETER_STRING),
    "depth": (1000, "history depth of the replay publishers", T.PARAMETER_INTEGER),
    "start_delay": (0.5, "s to wait after creating the publishers (discovery) before the first message", T.PARAMETER_DOUBLE),
    "wait_for": ([""], "recorded topics that must each have a subscriber before replay starts", T.PARAMETER_STRING_ARRAY),
    "wait_timeout": (30.0, "s to wait for that subscriber before giving up", T.PARAMETER_DOUBLE),
    "loop": (False, "start again at the end", T.PARAMETER_BOOL),
}  # fmt: skip


class ReplayNode(Node):
    def __init__(self) -> None:
        super().__init__("replay")
        for name, (default, text, ptype) in PARAMETERS.items():
            self.declare_parameter(
                name, default, ParameterDescriptor(description=text, type=ptype, read_only=True)
            )
        g = lambda n: self.get_parameter(n).value  # noqa: E731
        if not g("bag"):
            raise ValueError("parameter bag is required (-p bag:=DIR)")
        if g("rate") < 0:
            raise ValueError(f"parameter rate must be >= 0, got {g('rate')}")
        self.bag = Path(g("bag"))
        self.rate = float(g("rate"))
        recorded = bag_topics(self.bag)
        wanted = [t for t in g("topics") if t]
        missing = [t for t in wanted if t not in recorded]
        if missing:
            raise ValueError(f"topics {missing} are not in the bag (it has {sorted(recorded)})")
        self.topics = {n: recorded[n] for n in (wanted or recorded)}
        self.namespace = str(g("namespace"))
        self.pubs: dict[str, Any] = {}
        self.published: dict[str, int] = {n: 0 for n in self.topics}
        for name, info in self.topics.items():
            try:
                cls = message_class(info.type_name)
            except SchemaError as e:
                self.get_logger().warning(f"not replaying {name}: {e}")
                continue
            qos = replay_qos(info.offered_qos_profiles, int(g("depth")))
            self.pubs[name] = self.create_publisher(cls, self.out_name(name), qos)
        self.get_logger().info(
            f"replaying {len(self.pubs)} topics of {self.bag} at rate {self.rate or 'max'}"
            + (f" under {self.namespace}" if self.namespace else "")
        )

    def out_name(self, recorded: str) -> str:
        """Where a recorded (absolute) topic is republished: moved under the `namespace` parameter."""
        return ros_topics.arena_topic(self.namespace, recorded.lstrip("/"))

    def _sleep_until(self, deadline: float) -> bool:
        while rclpy.ok(context=self.context):
            left = deadline - time.monotonic()
            if left <= 0:
                return True
            time.sleep(min(left, 0.05))
        return False

    def wait_ready(self) -> bool:
        g = lambda n: self.get_parameter(n).value  # noqa: E731
        if not self._sleep_until(time.monotonic() + float(g("start_delay"))):
            return False
        deadline = time.monotonic() + float(g("wait_timeout"))
        for topic in (t for t in g("wait_for") if t):
            if topic not in self.pubs:
                raise ValueError(f"wait_for: {topic!r} is not a replayed topic")
            while self.pubs[topic].get_subscription_count() == 0:
                if time.monotonic() > deadline:
                    raise TimeoutError(f"no subscriber on {self.out_name(topic)} after {g('wait_timeout')} s")
                if not self._sleep_until(time.monotonic() + 0.05):
                    return False
        return True

    def play_once(self) -> bool:
        """One pass over the bag; False if stopped (SIGINT/SIGTERM) before the end."""
        first: int | None = None
        start = time.monotonic()
        for m in iter_raw_messages(self.bag, topics=list(self.pubs)):
            if not rclpy.ok(context=self.context):
                return False
            if first is None:
                first = m.log_time
            if self.rate > 0:
                due = start + (m.log_time - first) / 1e9 / self.rate
                if due > time.monotonic() and not self._sleep_until(due):
                    return False
            self.pubs[m.topic].publish(m.data)
            self.published[m.topic] += 1
        return True

    def wait_acked(self, timeout_s: float = 5.0) -> None:
        """Let reliable subscribers acknowledge the tail before the publishers go away."""
        for pub in self.pubs.values():
            pub.wait_for_all_acked(Duration(seconds=timeout_s))

    def summary(self) -> str:
        total = sum(self.published.values())
        per = ", ".join(f"{self.out_name(n)} {c}" for n, c in self.published.items() if c)
        return f"replayed {total} messages of {self.bag}: {per}"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv if argv is None else argv
    rclpy.init(args=argv)
    node: ReplayNode | None = None
    code = 0
    try:
        node = ReplayNode()
        if node.wait_ready():
            while node.play_once() and node.get_parameter("loop").value:
                pass
            node.wait_acked()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (BagError, SchemaError, ValueError, TimeoutError) as e:
        rclpy.logging.get_logger("replay").fatal(f"cannot replay: {e}")
        code = 2
    finally:
        if node is not None:
            rclpy.logging.get_logger("uav_duel_replay").info(node.summary())
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
