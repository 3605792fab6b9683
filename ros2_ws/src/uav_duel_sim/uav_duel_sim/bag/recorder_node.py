"""`ros2 run uav_duel_sim recorder`: the system's topics into a rosbag2 MCAP bag (docs/recording.md).

Subscriptions are raw (the serialized CDR bytes are stored as they arrive, nothing is deserialised), so
a message costs the recorder one take and one append on the executor thread; the MCAP writing and the
zstd compression run on a writer thread behind a large queue. The DDS side never slows the lockstep
loop: every publisher of the system is keep-last, so a slow reader cannot block it; the recorder's
reader history is keep-all, so a burst the executor has not taken yet waits in it instead of being
overwritten (what can still be lost is a sample the publisher's own keep-last history dropped before
the recorder's reader acknowledged it: the publisher's depth bounds how far the recorder may lag).

Counts per topic - received by the callback, written to the bag - are published as NodeStatus on
``recorder/status`` and logged at the end; they are equal after a clean stop unless the bag failed.
SIGINT/SIGTERM: take what DDS already delivered, write everything queued, finish the file and
metadata.yaml. After a kill -9, `uav_duel_sim.bag.recover` gets back every flushed chunk.
"""

from __future__ import annotations

import collections
import datetime
import heapq
import itertools
import json
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import rclpy
import rclpy.executors
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from uav_duel_msgs.msg import NodeStatus
from uav_duel_sim import cdr, convert, node_params, ros_topics
from uav_duel_sim.core.params import uav_names
from uav_duel_sim.node_params import ConfigError, Param, arena_param
from uav_duel_sim.node_runner import EXIT_FAILURE, EXIT_OK, Refusal, run_node

from .mcap_bag import COMPRESSIONS, BagError, BagWriter, TopicInfo
from .qos import profile_dict

__all__ = ["RecorderNode", "main"]

EPISODE_RESULT_TYPE = "uav_duel_msgs/msg/EpisodeResult"
EPISODE_RESULT_BATCH_TYPE = "uav_duel_msgs/msg/EpisodeResultBatch"  # N episodes in one message
ARENA_STATE_TYPE = "uav_duel_msgs/msg/ArenaState"
STATE_TYPES = (ARENA_STATE_TYPE, "uav_duel_msgs/msg/ArenaStateBatch")  # an arena's state: its parameters
ARENA_NODE_NAME = "arena"  # the arena node's default name (ros2 run uav_duel_sim arena)
PARAM_POLL_S, PARAM_TRIES, PARAM_RETRY_S = 0.1, 600, 0.3  # ask the arena as soon as its services appear
DRAIN_IDLE_S = 0.3  # after a stop signal: keep taking messages until none came for this long
# ... but no longer than this: in a running system status topics never fall silent for DRAIN_IDLE_S, and a
# stop signal must stop the recorder (docs/faults.md).
DRAIN_MAX_S = 2.0
DRAIN_MAX = 10_000  # messages one callback takes from its subscription at most (then the others' turn)
# Single-arena or batched arena messages (or both). Not both by default: a subscribed topic nobody publishes
# holds every message back for the whole reorder window, which under load let an episode split fall early.
ARENA_MESSAGES = ("single", "batched", "both")

PARAMETERS: dict[str, Param] = {
    "output": Param("", "bag directory to create ('' = ./uav_duel_YYYY_MM_DD-HH_MM_SS)"),
    "topics": Param(
        [""],
        "record exactly these topics (relative names resolve in the node's namespace; types from ros_topics "
        "or discovered); [''] = the default set below",
    ),
    "arena_namespaces": Param(
        [""],
        "arenas to record: '' = the recorder's own namespace (a recorder started in an arena's namespace "
        "records that arena), '/' = the root namespace, any other entry absolute ('arena1' = '/arena1')",
    ),
    "n_red": arena_param("n_red", "names the per-UAV topics"),
    "n_blue": arena_param("n_blue", "names the per-UAV topics"),
    "learner_prefix": Param(ros_topics.DEFAULT_LEARNER_PREFIX, "absolute prefix of the learner's topics"),
    "record_uav_states": Param(False, "also the per-UAV UavState topics (ArenaState holds them all)"),
    "record_transitions": Param(True, "the TransitionBatch topic"),
    "record_status": Param(True, "the arena's and the agents' NodeStatus topics"),
    "record_learner": Param(True, "TrainingStatus (weights versions), the learner's NodeStatus, Exploration"),
    "record_weights": Param(False, "the ActorWeights themselves (large)"),
    "record_markers": Param(False, "the arena's MarkerArray"),
    "record_clock": Param(True, "the arena's /clock"),
    "record_arena_params": Param(True, "ask each arena node for its ArenaParams, store them in custom_data (for resim)"),
    "arena_messages": Param("single", "which arenas' messages: single (n_envs = 1: ArenaState, UavAction, ...) | batched (n_envs > 1: ArenaStateBatch, ActionBatch, ...) | both", choices=ARENA_MESSAGES),
    "record_envs": Param([-1], "arena nodes with n_envs > 1: keep only these arenas' rows of the batched messages ([-1] = all)", -1),
    "split_episodes": Param(0, "start a new file every N episode results (0 = never)", 0),
    "max_bytes": Param(0, "start a new file when one reaches this many bytes (0 = never)", 0),
    "chunk_size": Param(1 << 20, "MCAP chunk size in bytes (before compression)", 0),
    "compression": Param("zstd", "chunk compression: zstd | lz4 | none", choices=COMPRESSIONS),
    "reorder_window": Param(2.0, "s a message may wait for slower topics so the file is in receive-time order", 0.0),
    "flush_period": Param(2.0, "s: a received message reaches the file within this time (and at each episode end; > 0)", 0.0, lo_open=True),
    "history": Param("keep_all", "reader history: keep_all (nothing delivered is ever overwritten) | keep_last", choices=("keep_all", "keep_last")),
    "depth": Param(1000, "keep_last: reader history depth (at least the topic's own QoS depth)", 1),
    "queue_limit": Param(1_000_000, "writer queue length at which the executor waits for the writer (no drop)", 1),
    "status_period": Param(1.0, "s between NodeStatus publications (> 0)", 0.0, lo_open=True),
}  # fmt: skip


@dataclass
class _Topic:
    name: str
    type_name: str
    qos: QoSProfile  # the QoS its publisher uses (ros_topics), or adapted from discovered offers
    received: int = 0
    lost: int = 0  # samples the middleware reports lost before this reader got them (message_lost event)
    written: int = 0
    declared: bool = False
    sub: Any = None  # the subscription (its publisher count goes into the status)


class _Callback:
    """One subscription's callback; (data, info) so rclpy hands over the DDS message info too.

    After the message the executor took, it takes whatever else that subscription holds: rclpy's
    executor takes one message per ready subscription per wait, so a topic with six messages a step
    (the actions) would otherwise fall ever further behind the others, and each wait costs more than
    a take.
    """

    __slots__ = ("node", "sub", "topic")

    def __init__(self, node: RecorderNode, topic: _Topic) -> None:
        self.node, self.topic = node, topic
        self.sub: Any = None

    def __call__(self, data: bytes, info: dict[str, Any]) -> None:
        on_message, topic = self.node._on_message, self.topic
        on_message(topic, data, info)
        sub = self.sub
        if sub is None:
            return
        for data, info in cdr.take_serialized(sub, DRAIN_MAX):
            on_message(topic, data, info)


def _arena_ns(state_topic: str) -> str:
    """The arena namespace of one of its state topics ("/a1/arena/state_batch" -> "/a1", root: "/")."""
    for rel in (ros_topics.ARENA_STATE_TOPIC, ros_topics.ARENA_STATE_BATCH_TOPIC):
        ns = ros_topics.topic_namespace(state_topic, rel)
        if ns is not None:
            return ns
    return state_topic


class RecorderNode(Node):
    def __init__(self) -> None:
        super().__init__("recorder")
        g = node_params.declare(self, PARAMETERS).__getitem__
        self.depth = int(g("depth"))
        self.keep_all = g("history") == "keep_all"
        self.queue_limit = int(g("queue_limit"))
        self.split_episodes = int(g("split_episodes"))
        envs = [int(k) for k in g("record_envs")]
        if envs != [-1] and (not envs or min(envs) < 0):
            raise ConfigError(
                f"parameter 'record_envs': must be [-1] (all) or arena indices >= 0, got {envs}"
            )
        self.record_envs: list[int] | None = None if envs == [-1] else sorted(set(envs))
        self.flush_period = float(g("flush_period"))
        self.reorder_window = max(0.0, float(g("reorder_window")))

        self.topics: dict[str, _Topic] = {}
        self._pending: dict[str, None] = {}  # explicit topics whose type is not known yet
        self._param_clients: dict[str, list[Any]] = {}  # custom_data key -> [client, node, tries, asked]
        self._param_timer: Any = None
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
        self.flushed = 0  # messages in chunks handed to the OS (they survive a kill -9)
        self.queue_waits = 0
        self.write_error = ""
        self._writer_thread = threading.Thread(target=self._writer_loop, name="bag-writer", daemon=True)
        self._writer_thread.start()

        self._subs = [self._subscribe(t) for t in self.topics.values()]
        if g("record_arena_params"):
            self._prepare_arena_params()
        self._status_pub = self.create_publisher(
            NodeStatus, ros_topics.RECORDER_STATUS_TOPIC, ros_topics.STATUS_QOS
        )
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
        arena = ros_topics.arena_topic_specs(names)
        learner = ros_topics.learner_topic_specs(names, str(g("learner_prefix")))
        explicit = [t for t in g("topics") if t]
        if explicit:
            known: dict[str, ros_topics.TopicSpec] = {}
            for ns in self._namespaces:
                known.update({ros_topics.arena_topic(ns, s.name, node_namespace=node_ns): s for s in arena})
            known.update({s.name: s for s in learner})
            for t in explicit:
                full = ros_topics.arena_topic("", t, node_namespace=node_ns)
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
        uav_state = {ros_topics.uav_state_topic(n) for n in names}
        kinds = {"single": ("single", "both"), "batched": ("batched", "both"), "both": ARENA_MESSAGES}
        arena = [s for s in arena if s.arena_messages in kinds[g("arena_messages")]]
        for ns in self._namespaces:
            for s in arena:
                if s.group in groups and (g("record_uav_states") or s.name not in uav_state):
                    full = ros_topics.arena_topic(ns, s.name, node_namespace=node_ns)
                    self.topics[full] = _Topic(full, s.type_name, s.qos)
        for s in learner:
            if s.group in groups:
                self.topics[s.name] = _Topic(s.name, s.type_name, s.qos)

    def _subscription_qos(self, qos: QoSProfile) -> QoSProfile:
        return QoSProfile(
            history=HistoryPolicy.KEEP_ALL if self.keep_all else HistoryPolicy.KEEP_LAST,
            depth=max(self.depth, qos.depth),
            reliability=qos.reliability,
            durability=qos.durability,
        )

    def _subscribe(self, topic: _Topic) -> Any:
        from .schema import message_class

        callback = _Callback(self, topic)

        def on_lost(info: Any, topic: _Topic = topic) -> None:
            # A writer dropped samples this reader never got (its keep-last history overwrote them while
            # the recorder lagged): the bag has a gap, so say so in the counters and the log.
            topic.lost += int(info.total_count_change)
            self.get_logger().warning(
                f"{topic.name}: {topic.lost} messages lost before the recorder got them",
                throttle_duration_sec=2.0,
            )

        callback.sub = self.create_subscription(
            message_class(topic.type_name),
            topic.name,
            callback,
            self._subscription_qos(topic.qos),
            raw=True,
            event_callbacks=SubscriptionEventCallbacks(message_lost=on_lost),
        )
        topic.sub = callback.sub
        return callback.sub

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
                if topic.type_name in STATE_TYPES and self.get_parameter("record_arena_params").value:
                    self._ask_arena_params(topic.name, ep.node_namespace, ep.node_name)
        except Exception as e:  # graph query failed: fall back to what ros_topics says the publisher uses
            self.get_logger().warning(f"{topic.name}: no publisher info ({e}); storing ros_topics' QoS")
        if not offers:
            offers = [profile_dict(topic.qos)]
        info = TopicInfo(topic.name, topic.type_name, offers, hash_ if hash_.startswith("RIHS01_") else "")
        self._queue.append((None, info))
        topic.declared = True

    # ------------------------------------------------------------------ the arena's parameters
    def _ask_arena_params(self, state_topic: str, node_ns: str, node_name: str) -> None:
        """Fetch the arena node's ArenaParams (every field is one of its parameters) into custom_data.

        Stored as JSON under "arena_params:<arena namespace>", where `resim` finds them: a bag of an
        arena run with other than the default parameters then re-simulates with the right ones.
        """
        arena_ns = _arena_ns(state_topic)
        key = f"arena_params:{arena_ns}"
        fq = f"{node_ns.rstrip('/')}/{node_name}"
        entry = self._param_clients.get(key)
        if entry is not None and entry[1] == fq:
            entry[2] = min(entry[2], PARAM_TRIES // 2)  # the arena is up now: keep asking a while
            return
        # Not the node expected at start-up: a client made now (its discovery costs a moment of DDS work).
        self._param_clients[key] = [AsyncParameterClient(self, fq), fq, 0, 0.0]

    def _prepare_arena_params(self) -> None:
        """Clients for the arenas' parameter services made before recording starts: creating service
        endpoints mid-run makes DDS discovery work that can delay reception for tens of ms."""
        for topic in self.topics.values():
            if topic.type_name not in STATE_TYPES:
                continue
            arena_ns = _arena_ns(topic.name)
            if f"arena_params:{arena_ns}" in self._param_clients:
                continue  # the arena's other state topic (single and batched): one node, one client
            fq = f"{'' if arena_ns == '/' else arena_ns}/{ARENA_NODE_NAME}"
            self._param_clients[f"arena_params:{arena_ns}"] = [AsyncParameterClient(self, fq), fq, 0, 0.0]
        self._param_timer = self.create_timer(PARAM_POLL_S, self._poll_arena_params)

    def _poll_arena_params(self) -> None:
        now = time.monotonic()
        for key, entry in self._param_clients.items():
            client, fq, tries, asked = entry
            # asked: 0 not yet, < 0 answered, else when asked; a request unanswered for PARAM_RETRY_S is
            # sent again (a service's first response is lost if it goes out before the server has
            # matched the client's response reader: "failed to send response (timeout)").
            if asked < 0 or tries >= PARAM_TRIES or (asked and now - asked < PARAM_RETRY_S):
                continue
            entry[2] += 1
            if client.services_are_ready():
                self.get_logger().debug(f"asking {fq} for its ArenaParams")
                entry[3] = now
                node_params.ask_arena_params(
                    client, lambda prm, values, why, k=key, n=fq: self._got_arena_params(k, n, values, why)
                )
            elif entry[2] == PARAM_TRIES:
                self.get_logger().warning(f"{fq} offers no parameter service: no arena_params in the bag")

    def _got_arena_params(self, key: str, node: str, params: dict[str, Any], problem: str) -> None:
        if problem:  # only a valid set is worth storing
            self.get_logger().warning(f"parameters of {node} are not an ArenaParams ({problem}): not stored")
            return
        if self._param_clients[key][3] < 0:
            return  # a repeated request answered too
        self._param_clients[key][3] = -1
        self.get_logger().info(f"stored the ArenaParams of {node} as {key}")
        self._queue.append((None, ("custom", key, json.dumps(params, sort_keys=True))))
        self._wake.set()

    def counters(self) -> tuple[list[str], list[int]]:
        names: list[str] = []
        values: list[int] = []
        for t in self.topics.values():
            names += [f"received:{t.name}", f"written:{t.name}", f"lost:{t.name}", f"publishers:{t.name}"]
            values += [t.received, t.written, t.lost, t.sub.get_publisher_count() if t.sub is not None else 0]
        totals = {
            "received": sum(t.received for t in self.topics.values()),
            "lost": sum(t.lost for t in self.topics.values()),
            "written": sum(t.written for t in self.topics.values()),
            "queued": len(self._queue),
            "queue_waits": self.queue_waits,
            "flushed": self.flushed,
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
        """Write queued messages in receive-time order, splitting and flushing at episode ends.

        The executor delivers each topic in order but the topics interleaved by its own schedule, so
        messages wait in a heap until every topic has been heard from past their receive time (or
        `reorder_window` has passed): the file is in log-time order, and an episode split falls after
        the episode's last state and action, not wherever the EpisodeResult happened to be taken.
        """
        bag, q = self.bag, self._queue
        heap: list[tuple[int, int, _Topic, bytes, int, int]] = []
        last_seen: dict[int, int] = {}  # id(topic) -> newest receive time taken from the queue
        counter = itertools.count()
        window = int(self.reorder_window * 1e9)
        last_flush = time.monotonic()
        unflushed = 0
        try:
            while True:
                stopping = self._stop.is_set()
                if not q and not heap and stopping:
                    break
                if not q:
                    self._wake.wait(timeout=min(0.05, self.flush_period))
                    self._wake.clear()
                while q:
                    item = q.popleft()
                    topic = item[0]
                    if topic is None:  # a topic's declaration (before its first message), or custom data
                        if isinstance(item[1], tuple):
                            bag.custom_data[item[1][1]] = item[1][2]
                        else:
                            bag.add_topic(item[1])
                        continue
                    heapq.heappush(heap, (item[2], next(counter), topic, item[1], item[3], item[4]))
                    last_seen[id(topic)] = item[2]
                # Safe to write: older than what every topic has already delivered (a topic heard from
                # not at all, or not within the window, holds nothing back for longer than the window).
                floor = time.time_ns() - window
                mark = min((max(last_seen.get(id(t), 0), floor) for t in self.topics.values()), default=floor)
                if stopping:
                    mark = 1 << 63
                while heap and heap[0][0] <= mark:
                    log_time, _, topic, data, pub_time, seq = heapq.heappop(heap)
                    if self.record_envs is not None and topic.type_name in convert.BATCHED_TYPES:
                        data = self._select_envs(topic, data)
                    bag.write(topic.name, data, log_time, pub_time, seq)
                    topic.written += 1
                    unflushed += 1
                    if topic.type_name in (EPISODE_RESULT_TYPE, EPISODE_RESULT_BATCH_TYPE):
                        before = self.episodes
                        self.episodes += self._episodes_in(topic, data)
                        bag.flush()  # a finished episode survives a kill -9
                        unflushed, last_flush = 0, time.monotonic()
                        self.flushed = bag.message_count
                        n = self.split_episodes
                        if n and self.episodes // n > before // n:  # a batch of N counts N episodes
                            bag.split()
                if unflushed and time.monotonic() - last_flush >= self.flush_period:
                    bag.flush()
                    unflushed, last_flush = 0, time.monotonic()
                    self.flushed = bag.message_count
        except Exception as e:  # disk full, bad path: say so loudly; the counts show what is missing
            self.write_error = f"bag writer stopped: {type(e).__name__}: {e}"
            rclpy.logging.get_logger("recorder").error(self.write_error)

    def _select_envs(self, topic: _Topic, data: bytes) -> bytes:
        """The rows of the `record_envs` arenas of a batched message (what arrived, if it is not valid)."""
        from rclpy.serialization import serialize_message

        from .schema import message_class

        msg = cdr.deserialize_or_none(data, message_class(topic.type_name))
        if msg is None:
            return data  # a rogue's bytes: recorded as they came (the bag records the wire)
        try:
            return serialize_message(convert.select_envs(msg, self.record_envs or []))
        except convert.MessageError:
            return data

    @staticmethod
    def _episodes_in(topic: _Topic, data: bytes) -> int:
        """Episodes one result message ends: 1, or the rows of an EpisodeResultBatch."""
        if topic.type_name == EPISODE_RESULT_TYPE:
            return 1
        from uav_duel_msgs.msg import EpisodeResultBatch

        msg = cdr.deserialize_or_none(data, EpisodeResultBatch)
        return int(msg.n_envs) if msg is not None else 0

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
            + (
                f"; LOST before reception: {sum(t.lost for t in self.topics.values())} messages"
                if any(t.lost for t in self.topics.values())
                else ""
            )
        )


def _drain(node: RecorderNode, executor: rclpy.executors.Executor) -> None:
    """After a stop signal: keep taking until the subscriptions were idle for DRAIN_IDLE_S (at most DRAIN_MAX_S)."""
    idle_since, seen = time.monotonic(), -1
    drain_end = idle_since + DRAIN_MAX_S
    while (
        rclpy.ok(context=node.context)
        and time.monotonic() - idle_since < DRAIN_IDLE_S
        and time.monotonic() < drain_end
    ):
        executor.spin_once(timeout_sec=0.02)
        received = sum(t.received for t in node.topics.values())
        if received != seen:
            seen, idle_since = received, time.monotonic()


def _finish(node: RecorderNode, _stopped: bool) -> int:
    """Write everything queued, close the bag; the summary line; exit 1 if the bag failed."""
    rclpy.logging.get_logger("uav_duel_recorder").info(node.finish())
    return EXIT_FAILURE if node.write_error else EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """Spin until SIGINT/SIGTERM, then take what DDS already delivered, then close the bag.

    rclpy's own handlers would shut the context at once and leave delivered-but-untaken messages in the
    reader histories; the runner's handlers only set a flag, and `_drain` keeps taking until the
    subscriptions have been idle for `DRAIN_IDLE_S` (at most `DRAIN_MAX_S`), so a clean stop records
    everything received.
    """
    return run_node(
        RecorderNode,
        name="recorder",
        argv=argv,
        refusals=(Refusal((BagError, ValueError), "cannot record: ", fatal=True, running=True),),
        # Not the EventsExecutor: in the Jazzy wheels (rclpy 7.1.x) it fails on raw subscriptions whose
        # callbacks take the message info ("SystemError: null argument to internal routine").
        executor="single",
        after_stop=_drain,
        finish=_finish,
    )


if __name__ == "__main__":
    sys.exit(main())
