"""`ros2 run uav_duel_sim recorder`: the system's topics into a rosbag2 MCAP bag (docs/recording.md).

Subscriptions are raw (the serialized CDR bytes are stored as they arrive, nothing is deserialised), so
a message costs the recorder one take and one append on the executor thread; the MCAP writing and the
zstd compression run on a writer thread behind an unbounded-but-watched queue. The DDS side never slows
the lockstep loop: every publisher of the system is keep-last, so a slow reader cannot block it, and the
recorder's reader history is deep (`depth`) so bursts wait in it rather than being overwritten.

Counts per topic - received by the callback, written to the bag - are published as NodeStatus on
``recorder/status`` and logged at the end; they are equal after a clean stop unless the bag failed.
SIGINT/SIGTERM: stop taking messages, write everything queued, finish the file and metadata.yaml.
"""

from __future__ import annotations

import collections
import datetime
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from uav_duel_msgs.msg import NodeStatus
from uav_duel_sim import ros_io
from uav_duel_sim.core.params import uav_names

from .mcap_bag import BagError, BagWriter, TopicInfo
from .qos import profile_dict

__all__ = ["RecorderNode", "main"]

EPISODE_RESULT_TYPE = "uav_duel_msgs/msg/EpisodeResult"

T = ParameterType
PARAMETERS: dict[str, tuple[Any, str, int]] = {
    "output": ("", "bag directory to create ('' = ./uav_duel_YYYY_MM_DD-HH_MM_SS)", T.PARAMETER_STRING),
    "topics": (
        [""],
        "record exactly these topics (relative names resolve in the node's namespace; types from ros_io "
        "or discovered); [''] = the default set below",
        T.PARAMETER_STRING_ARRAY,
    ),
    "arena_namespaces": (
        [""],
        "arenas to record ('' = the node's own namespace, '/' = the root namespace)",
        T.PARAMETER_STRING_ARRAY,
    ),
    "n_red": (3, "red team size (names the per-UAV topics)", T.PARAMETER_INTEGER),
    "n_blue": (3, "blue team size", T.PARAMETER_INTEGER),
    "learner_prefix": (ros_io.DEFAULT_LEARNER_PREFIX, "absolute prefix of the learner's topics", T.PARAMETER_STRING),
    "record_uav_states": (False, "also the per-UAV UavState topics (ArenaState holds them all)", T.PARAMETER_BOOL),
    "record_transitions": (True, "the TransitionBatch topic", T.PARAMETER_BOOL),
    "record_status": (True, "the arena's and the agents' NodeStatus topics", T.PARAMETER_BOOL),
    "record_learner": (True, "TrainingStatus (weights versions), the learner's NodeStatus, Exploration", T.PARAMETER_BOOL),
    "record_weights": (False, "the ActorWeights themselves (large)", T.PARAMETER_BOOL),
    "record_markers": (False, "the arena's MarkerArray", T.PARAMETER_BOOL),
    "record_clock": (True, "the arena's /clock", T.PARAMETER_BOOL),
    "split_episodes": (0, "start a new file every N episode results (0 = never)", T.PARAMETER_INTEGER),
    "max_bytes": (0, "start a new file when one reaches this many bytes (0 = never)", T.PARAMETER_INTEGER),
    "chunk_size": (1 << 20, "MCAP chunk size in bytes (before compression)", T.PARAMETER_INTEGER),
    "compression": ("zstd", "chunk compression: zstd | lz4 | none", T.PARAMETER_STRING),
    "flush_period": (2.0, "s: a received message reaches the file within this time (and at each episode end)", T.PARAMETER_DOUBLE),
    "depth": (1000, "reader history depth of every subscription (at least the topic's own QoS depth)", T.PARAMETER_INTEGER),
    "queue_limit": (1_000_000, "writer queue length at which the executor waits for the writer (no drop)", T.PARAMETER_INTEGER),
    "status_period": (1.0, "s between NodeStatus publications", T.PARAMETER_DOUBLE),
    "executor": ("single", "single | events (rclpy's experimental C++ EventsExecutor)", T.PARAMETER_STRING),
}  # fmt: skip


@dataclass
class _Topic:
    name: str
    type_name: str
    qos: QoSProfile  # the QoS its publisher uses (ros_io), or adapted from discovered offers
    received: int = 0
    written: int = 0
    declared: bool = False


class _Callback:
    """One subscription's callback; (data, info) so rclpy hands over the DDS message info too."""

    __slots__ = ("node", "topic")

    def __init__(self, node: RecorderNode, topic: _Topic) -> None:
        self.node, self.topic = node, topic

    def __call__(self, data: bytes, info: dict[str, Any]) -> None:
        self.node._on_message(self.topic, data, info)


def _resolve(namespace: str, topic: str, node_ns: str) -> str:
    if topic.startswith("/"):
        return topic
    ns = node_ns if namespace == "" else ("" if namespace.strip("/") == "" else namespace)
    return ros_io.arena_topic(ns, topic)


class RecorderNode(Node):
    def __init__(self) -> None:
        super().__init__("recorder")
        for name, (default, text, ptype) in PARAMETERS.items():
            self.declare_parameter(
                name, default, ParameterDescriptor(description=text, type=ptype, read_only=True)
            )
        g = lambda n: self.get_parameter(n).value  # noqa: E731
        for n in ("split_episodes", "max_bytes", "chunk_size", "depth", "queue_limit"):
            if g(n) < 0:
                raise ValueError(f"parameter {n} must be >= 0, got {g(n)}")
        if g("flush_period") <= 0 or g("status_period") <= 0:
            raise ValueError("parameters flush_period and status_period must be > 0")
        self.depth = max(1, int(g("depth")))
        self.queue_limit = max(1, int(g("queue_limit")))
        self.split_episodes = int(g("split_episodes"))
        self.flush_period = float(g("flush_period"))

        self.topics: dict[str, _Topic] = {}
        self._pending: dict[str, None] = {}  # explicit topics whose type is not known yet
        self._plan_topics()

        output = g("output") or f"uav_duel_{datetime.datetime.now().strftime('%Y_%m_%d-%H_%M_%S')}"
        custom = {
            "recorder": "uav_duel_sim recorder",
            "recorder_node": self.get_fully_qualified_name(),
            "n_red": str(g("n_red")),
            "n_blue": str(g("n_blue")),
            "arena_namespaces": ",".join(self._namespaces),
        }
        self.bag = BagWriter(
            Path(output),
            max_bytes=int(g("max_bytes")),
            chunk_size=int(g("chunk_size")),
            compression=str(g("compression")),
            custom_data=custom,
        )
        self._queue: collections.deque[tuple[Any, ...]] = collections.deque()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self.episodes = 0
        self.queue_waits = 0
        self.write_error = ""
        self._writer_thread = threading.Thread(target=self._writer_loop, name="bag-writer", daemon=True)
        self._writer_thread.start()

        self._subs = [self._subscribe(t) for t in self.topics.values()]
        self._status_pub = self.create_publisher(NodeStatus, ros_io.RECORDER_STATUS_TOPIC, ros_io.STATUS_QOS)
        self.create_timer(float(g("status_period")), self._publish_status)
        if self._pending:
            self.create_timer(0.5, self._discover)
        self.get_logger().info(
            f"recording {len(self.topics)} topics into {self.bag.bag_dir}"
            + (f" (waiting for {sorted(self._pending)})" if self._pending else "")
        )

    # ------------------------------------------------------------------ which topics
    def _plan_topics(self) -> None:
        g = lambda n: self.get_parameter(n).value  # noqa: E731
        names = uav_names(int(g("n_red")), int(g("n_blue")))
        node_ns = self.get_namespace()
        self._namespaces = [ns for ns in g("arena_namespaces")] or [""]
        arena = ros_io.arena_topic_specs(names)
        learner = ros_io.learner_topic_specs(names, str(g("learner_prefix")))
        explicit = [t for t in g("topics") if t]
        if explicit:
            known: dict[str, ros_io.TopicSpec] = {}
            for ns in self._namespaces:
                known.update({_resolve(ns, s.name, node_ns): s for s in arena})
            known.update({s.name: s for s in learner})
            for t in explicit:
                full = _resolve("", t, node_ns)
                spec = known.get(full)
                if spec is not None:
                    self.topics[full] = _Topic(full, spec.type_name, spec.qos)
                else:
                    self._pending[full] = None
            return
        groups = {"states", "actions", "results"}
        for flag, group in (
            ("record_transitions", "transitions"),
            ("record_status", "status"),
            ("record_markers", "markers"),
            ("record_clock", "clock"),
            ("record_learner", "learner"),
            ("record_weights", "weights"),
        ):
            if g(flag):
                groups.add(group)
        uav_state = {ros_io.uav_state_topic(n) for n in names}
        for ns in self._namespaces:
            for s in arena:
                if s.group in groups and (g("record_uav_states") or s.name not in uav_state):
                    full = _resolve(ns, s.name, node_ns)
                    self.topics[full] = _Topic(full, s.type_name, s.qos)
        for s in learner:
            if s.group in groups:
                self.topics[s.name] = _Topic(s.name, s.type_name, s.qos)

    def _subscription_qos(self, qos: QoSProfile) -> QoSProfile:
        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=max(self.depth, qos.depth),
            reliability=qos.reliability,
            durability=qos.durability,
        )

    def _subscribe(self, topic: _Topic) -> Any:
        from .schema import message_class

        return self.create_subscription(
            message_class(topic.type_name),
            topic.name,
            _Callback(self, topic),
            self._subscription_qos(topic.qos),
            raw=True,
        )

    def _discover(self) -> None:
        """Subscribe to explicit topics of unknown type once they appear, with QoS matching the offers."""
        graph = dict(self.get_topic_names_and_types())
        for name in list(self._pending):
            types = graph.get(name)
            if not types:
                continue
            offers = [i.qos_profile for i in self.get_publishers_info_by_topic(name)]
            if not offers:
                continue
            reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in offers)
            latched = all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offers)
            qos = QoSProfile(
                depth=self.depth,
                reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
            )
            topic = _Topic(name, types[0], qos)
            try:
                self._subs.append(self._subscribe(topic))
            except Exception as e:  # a type this install cannot import: say so, keep recording the rest
                self.get_logger().error(f"cannot record {name} ({types[0]}): {e}")
                del self._pending[name]
                continue
            self.topics[name] = topic
            del self._pending[name]
            self.get_logger().info(f"recording {name} ({types[0]})")

    # ------------------------------------------------------------------ executor thread
    def _on_message(self, topic: _Topic, data: bytes, info: dict[str, Any]) -> None:
        topic.received += 1
        if self.write_error:
            return  # the writer is gone: counted as received, not written, and not hoarded in memory
        if not topic.declared:
            self._declare(topic)
        recv = info.get("received_timestamp") or time.time_ns()
        q = self._queue
        if len(q) >= self.queue_limit:  # back-pressure, never a drop: the DDS reader history absorbs it
            self.queue_waits += 1
            while len(q) >= self.queue_limit and self._writer_thread.is_alive():
                self._wake.set()
                time.sleep(0.001)
        q.append(
            (
                topic,
                data,
                recv,
                info.get("source_timestamp") or recv,
                info.get("publication_sequence_number") or 0,
            )
        )
        self._wake.set()

    def _declare(self, topic: _Topic) -> None:
        """Channel metadata from the publishers actually offering the topic, as rosbag2 records it."""
        offers, hash_ = [], ""
        try:
            for ep in self.get_publishers_info_by_topic(topic.name):
                offers.append(profile_dict(ep.qos_profile))
                hash_ = hash_ or str(ep.topic_type_hash)
        except Exception as e:  # graph query failed: fall back to what ros_io says the publisher uses
            self.get_logger().warning(f"{topic.name}: no publisher info ({e}); storing ros_io's QoS")
        if not offers:
            offers = [profile_dict(topic.qos)]
        info = TopicInfo(topic.name, topic.type_name, offers, hash_ if hash_.startswith("RIHS01_") else "")
        self._queue.append((None, info))
        topic.declared = True

    def counters(self) -> tuple[list[str], list[int]]:
        names: list[str] = []
        values: list[int] = []
        for t in self.topics.values():
            names += [f"received:{t.name}", f"written:{t.name}"]
            values += [t.received, t.written]
        totals = {
            "received": sum(t.received for t in self.topics.values()),
            "written": sum(t.written for t in self.topics.values()),
            "queued": len(self._queue),
            "queue_waits": self.queue_waits,
            "episodes": self.episodes,
            "files": len(self.bag.files),
            "bytes": self.bag.bytes_written(),
        }
        return list(totals) + names, list(totals.values()) + values

    def _publish_status(self) -> None:
        msg = NodeStatus()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.node = self.get_fully_qualified_name()
        msg.counter_names, msg.counter_values = self.counters()
        msg.last_rejection = self.write_error
        self._status_pub.publish(msg)

    # ------------------------------------------------------------------ writer thread
    def _writer_loop(self) -> None:
        bag, q = self.bag, self._queue
        last_flush = time.monotonic()
        unflushed = 0
        try:
            while True:
                if not q:
                    if self._stop.is_set():
                        break
                    self._wake.wait(timeout=min(0.1, self.flush_period))
                    self._wake.clear()
                while q:
                    item = q.popleft()
                    topic = item[0]
                    if topic is None:  # a topic's declaration, queued before its first message
                        bag.add_topic(item[1])
                        continue
                    bag.write(topic.name, item[1], item[2], item[3], item[4])
                    topic.written += 1
                    unflushed += 1
                    if topic.type_name == EPISODE_RESULT_TYPE:
                        self.episodes += 1
                        bag.flush()  # a finished episode survives a kill -9
                        unflushed, last_flush = 0, time.monotonic()
                        if self.split_episodes and self.episodes % self.split_episodes == 0:
                            bag.split()
                if unflushed and time.monotonic() - last_flush >= self.flush_period:
                    bag.flush()
                    unflushed, last_flush = 0, time.monotonic()
        except Exception as e:  # disk full, bad path: say so loudly; the counts show what is missing
            self.write_error = f"bag writer stopped: {type(e).__name__}: {e}"
            rclpy.logging.get_logger("recorder").error(self.write_error)

    def finish(self) -> str:
        """Write everything queued, close the bag (metadata.yaml); returns the summary line."""
        self._stop.set()
        self._wake.set()
        self._writer_thread.join()
        try:
            self.bag.close()
        except Exception as e:
            self.write_error = self.write_error or f"closing the bag failed: {e}"
        received = sum(t.received for t in self.topics.values())
        written = sum(t.written for t in self.topics.values())
        per_topic = ", ".join(
            f"{t.name} {t.written}/{t.received}" for t in self.topics.values() if t.received
        )
        return (
            f"bag {self.bag.bag_dir}: wrote {written} of {received} received messages "
            f"({self.episodes} episodes, {len(self.bag.files)} file(s)); written/received per topic: {per_topic}"
            + (f"; ERROR: {self.write_error}" if self.write_error else "")
        )


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv if argv is None else argv
    rclpy.init(args=argv)
    node: RecorderNode | None = None
    try:
        node = RecorderNode()
        if node.get_parameter("executor").value == "events":
            executor: rclpy.executors.Executor = rclpy.experimental.EventsExecutor()
        else:
            executor = rclpy.executors.SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok(context=node.context):
            executor.spin_once(timeout_sec=0.5)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (BagError, ValueError) as e:
        rclpy.logging.get_logger("recorder").fatal(f"cannot record: {e}")
        return 2
    finally:
        if node is not None:
            summary = node.finish()
            rclpy.logging.get_logger("uav_duel_recorder").info(summary)
            node.destroy_node()
        rclpy.try_shutdown()
    return 0 if node is None or not node.write_error else 1


if __name__ == "__main__":
    sys.exit(main())
