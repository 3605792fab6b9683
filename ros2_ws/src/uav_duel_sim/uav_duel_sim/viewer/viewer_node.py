"""`ros2 run uav_duel_sim viewer`: arenas and training live in Foxglove, over its WebSocket protocol.

The Foxglove SDK runs the WebSocket server in this process (docs/viewer.md). What it serves:

* the system's ROS topics as they are: schema encoding ``ros2msg`` with the bag writer's full definition
  text (``bag.schema.full_definition_text``), message encoding ``cdr``, the bytes of a raw subscription;
* per arena namespace a ``foxglove.SceneUpdate`` channel ``<ns>/arena/scene`` that draws the arena
  (``viewer.scene``), from its state topics (``viewer.frames.STATE_DECODERS``: ArenaState, or arena
  ``arena_index`` of a batched arena's ArenaStateBatch);
* ``<learner_prefix>/progress``: TrainingStatus as flat JSON with updates/s, for the Plot panel;
* per arena namespace ``<ns>/arena/score``: each EpisodeResult as a score record (``viewer.score``), and with
  ``log_scores`` the score line in the log at every episode's end (``make play``).

Client publishing (docs/play.md): with ``command_uavs`` the server advertises the SDK's client-publish
capability, and a client may send geometry_msgs/Twist and std_msgs/Bool on exactly those UAVs'
``uav/<name>/cmd_vel`` and ``uav/<name>/fire`` topics, which the viewer publishes into ROS for the UAV's
human pilot (``viewer.commands`` decides; every other advertisement or message is refused, counted and
its reason sent to the clients as a status message). Without ``command_uavs`` nothing a client sends
reaches the ROS graph.

Cost: a DDS subscription exists only while a client is subscribed to a channel that needs it (checked
every RECONCILE_S), so with no client the viewer adds no reader to any topic. Per-step topics are read on
the viewer's own timer from a keep-last reader (no callback per step; see _Source), forwarded at most
``topic_rate_hz`` times a second, and the scene is built at most ``scene_rate_hz`` times a second, only
while somebody watches it. The server binds to 127.0.0.1 unless ``host`` says
otherwise; the protocol has no authentication.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import sys
import time
from collections.abc import Callable
from typing import Any

import foxglove
import rclpy
from foxglove.channels import SceneUpdateChannel
from foxglove.websocket import Capability, StatusLevel
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import HistoryPolicy, QoSProfile

from uav_duel_msgs.msg import EpisodeResult, TrainingStatus
from uav_duel_sim import cdr, convert, node_params, ros_topics
from uav_duel_sim.bag.schema import full_definition_text, message_class
from uav_duel_sim.core.params import ArenaParams
from uav_duel_sim.node_params import ConfigError, Param, arena_param
from uav_duel_sim.node_runner import EXIT_FAILURE, Refusal, run_node
from uav_duel_sim.viewer.commands import ENCODINGS, Bool, ClientCommands, CommandRefused, command_topics
from uav_duel_sim.viewer.frames import STATE_DECODERS
from uav_duel_sim.viewer.progress import PROGRESS_SCHEMA, WindowRate, progress_record
from uav_duel_sim.viewer.scene import SceneTrack
from uav_duel_sim.viewer.score import SCORE_SCHEMA, Tally, score_line

RECONCILE_S = 0.1  # how often subscriptions are matched to the clients' subscriptions
MAX_POLL_S = 0.05  # per-step topics are read at least this often (topic_rate_hz 0 = all that came)
PARAMS_RETRY_S = 2.0  # an arena's parameter request unanswered this long is sent again
ARENA_NODE_NAME = "arena"  # the arena node's default name: where its ArenaParams are asked
PER_STEP_GROUPS = ("states", "uav_states", "actions", "clock")  # throttled to topic_rate_hz
# Readers of the other topics (results, transitions, rollouts, status, the learner's) keep at most this many:
# x the largest message of each, what the viewer holds (docs/faults.md, Readers).
EVENT_DEPTH = ros_topics.TRANSITIONS_READER_QOS.depth
TOPIC_GROUPS = ("states", "uav_states", "actions", "results", "transitions", "status", "markers", "clock")
TOPIC_GROUPS += ("learner", "weights")

PARAMS: dict[str, Param] = {
    "arena_namespaces": Param(
        [""], "arenas to serve ('' = the node's own namespace, '/' = the root namespace)"
    ),
    # The core's default and range (at most 255 here, as before), until the arena's own ArenaParams are known.
    "n_red": dataclasses.replace(arena_param("n_red", "until the arena's own ArenaParams are known"), hi=255),
    "n_blue": dataclasses.replace(
        arena_param("n_blue", "until the arena's own ArenaParams are known"), hi=255
    ),
    "learner_prefix": Param(ros_topics.DEFAULT_LEARNER_PREFIX, "absolute prefix of the learner's topics"),
    "host": Param(
        "127.0.0.1",
        "address the WebSocket server binds to: 127.0.0.1 = this machine only; 0.0.0.0 = every interface "
        "(anyone who reaches the port sees every state and training status: the protocol has no auth)",
    ),
    "port": Param(8765, "WebSocket port (0 = any free port; the log names it)", 0, 65535),
    "topics": Param(
        ["states", "results", "status", "learner"],
        "groups of topics served as they are (ros_topics TopicSpec groups; uav_states = the per-UAV UavState)",
        choices=TOPIC_GROUPS,
    ),
    "topic_rate_hz": Param(
        20.0,
        "per-step topics (states, actions, clock) forwarded at most this often, each (0 = all)",
        0.0,
        1e6,
    ),
    "scene_rate_hz": Param(20.0, "SceneUpdates per second at most, each arena (0 = no scene)", 0.0, 1000.0),
    "arena_index": Param(
        0,
        "which arena to draw: k of a batched arena's ArenaStateBatch (n_envs > 1: 0..n_envs-1), 0 of an "
        "ArenaState; settable while running (an arena the states show missing is refused)",
        0,
        1_000_000,
        read_only=False,
    ),
    "state_depth": Param(
        200,
        "per-step samples kept between two polls (newest win): with fewer steps than this per poll the scene "
        "sees every step and every shot",
        1,
        100000,
    ),
    "shot_linger_s": Param(
        0.5, "wall seconds a shot's cone and a hit stay drawn (a new episode clears them)", 0.0, 60.0
    ),
    "ask_arena_params": Param(
        True, "ask each arena node for its ArenaParams (team sizes, r_hit, c_min, t_cool, half_size)"
    ),
    "command_uavs": Param(
        [""],
        "UAVs a Foxglove client may fly: their uav/<name>/cmd_vel (Twist) and uav/<name>/fire (Bool) in "
        "every served arena are accepted from clients and published into ROS (docs/play.md); [''] = none, "
        "no client publishing",
    ),
    "log_scores": Param(False, "log each episode's score line (hits, winner, games so far) at its end"),
}


class _Source:
    """One DDS topic the viewer may read: made a subscription only while somebody wants its data.

    A per-step topic (``polled``) is read on the viewer's poll timer, not by a callback per message: its
    reader keeps the newest `depth` samples (keep-last: DDS overwrites older ones, the writer is never held
    up) and each poll takes what is there. So the viewer's Python work follows its own rates, not the
    lockstep's. Other topics (results, status, the learner's) come rarely and are taken as they arrive.
    """

    def __init__(self, name: str, type_name: str, qos: Any, period: float, polled: bool) -> None:
        self.name, self.type_name, self.period, self.polled = name, type_name, period, polled
        self.qos = qos
        self.channel: foxglove.Channel | None = None  # the raw channel, if the topic is served as it is
        self.consumers: list[tuple[Callable[[], bool], Callable[[bytes], None]]] = []  # (wanted, on_bytes)
        self.sub: Any = None
        self.next_forward = 0.0
        self.received = self.forwarded = 0

    def wanted(self) -> bool:
        if self.channel is not None and self.channel.has_sinks():
            return True
        return any(want() for want, _ in self.consumers)

    def on_bytes(self, data: bytes) -> None:
        self.received += 1
        self._forward(data)
        for _, consume in self.consumers:
            consume(data)

    def poll(self, limit: int) -> None:
        """Take the samples the reader holds (oldest first, at most `limit`), forward the newest."""
        if self.sub is None:
            return
        taken = [data for data, _ in cdr.take_serialized(self.sub, limit)]
        if not taken:
            return
        self.received += len(taken)
        self._forward(taken[-1])
        for _, consume in self.consumers:
            for data in taken:
                consume(data)

    def _forward(self, data: bytes) -> None:
        ch = self.channel
        if ch is not None and ch.has_sinks():
            now = time.monotonic()
            if now >= self.next_forward:
                self.next_forward = now + 0.9 * self.period  # a poll a little early must not skip
                ch.log(data, log_time=time.time_ns())
                self.forwarded += 1


class _ArenaView:
    """The scene of one arena namespace: frames decoded from its state topics into a SceneTrack.

    Every state type of STATE_DECODERS feeds it (ArenaState and ArenaStateBatch): which one an arena node
    publishes depends on its n_envs, which the viewer does not know in advance; a topic nobody publishes
    costs a reader that never receives anything.
    """

    def __init__(self, node: ViewerNode, namespace: str, params: ArenaParams) -> None:
        self.node, self.namespace = node, namespace
        self.channel = SceneUpdateChannel(node.resolve(namespace, ros_topics.SCENE_TOPIC), context=node.fox)
        self.track = SceneTrack(params, label=namespace.strip("/"), linger_s=node.shot_linger_s)
        self.decoders: dict[str, Any] = {}
        self._make_decoders()
        self.frames = self.decode_errors = self.scenes = 0
        self.params_known = False
        self._missing_warned = False
        self.score = foxglove.Channel(
            node.resolve(namespace, ros_topics.SCORE_TOPIC), schema=SCORE_SCHEMA, context=node.fox
        )
        self.tally = Tally()

    def score_wanted(self) -> bool:
        return self.node.cfg["log_scores"] or self.score.has_sinks()

    def on_result(self, data: bytes) -> None:
        """An EpisodeResult: the score record on the score channel, the score line in the log."""
        msg = cdr.deserialize_or_none(data, EpisodeResult)
        if msg is None:
            self.node.get_logger().warning("an EpisodeResult that is not valid CDR: skipped")
            return
        rec = self.tally.record(msg, self.params.n_red)
        self.score.log(rec, log_time=time.time_ns())
        if self.node.cfg["log_scores"]:
            self.node.get_logger().info(score_line(rec, self.namespace.strip("/")))

    @property
    def params(self) -> ArenaParams:
        return self.track.p

    def _make_decoders(self) -> None:
        self.decoders = {t: r.make(self.params) for t, r in STATE_DECODERS.items()}

    def set_params(self, p: ArenaParams) -> None:
        self.track.set_params(p)
        self._make_decoders()

    def reset(self) -> None:
        """Start afresh (another arena drawn): the batched reader's hit counters belong to the old one."""
        self.track.reset()
        self._make_decoders()
        self._missing_warned = False

    def arenas(self) -> list[int] | None:
        """The arenas the last state held (None: not known, no batched state seen)."""
        for t, dec in self.decoders.items():
            held = STATE_DECODERS[t].arenas(dec)
            if held is not None:
                return held
        return None

    def watched(self) -> bool:
        return self.node.scene_period > 0 and self.channel.has_sinks()

    def on_state(self, state_type: str, data: bytes) -> None:
        if not self.watched():
            self.track.pause()  # the next frame after a pause has no predecessor (no stale shots)
            return
        reader, dec = STATE_DECODERS[state_type], self.decoders[state_type]
        try:
            frame = reader.frame(data, self.node.arena_index, dec)
        except convert.MessageError as exc:
            self.decode_errors += 1
            self.node.get_logger().warning(
                f"{self.namespace or '/'}: a state the viewer cannot draw ({self.decode_errors} so far): {exc}",
                throttle_duration_sec=5.0,
            )
            return
        if frame is None:
            if not self._missing_warned:
                self._missing_warned = True
                self.node.get_logger().warning(
                    f"{self.namespace or '/'}: {state_type.rsplit('/', 1)[-1]} holds no arena "
                    f"{self.node.arena_index}: nothing to draw (it holds {reader.holds(dec)}; "
                    "set arena_index to one of them)"
                )
            return
        self.frames += 1
        self.track.add(frame, time.monotonic_ns())

    def publish_scene(self) -> None:
        if not self.watched():
            return
        stamp = time.time_ns()
        scene = self.track.scene(time.monotonic_ns(), stamp)
        if scene is not None:
            self.channel.log(scene, log_time=stamp)
            self.scenes += 1


class _Listener:
    """The SDK's callbacks (its own thread): log who watches what, hand client publishing to the node."""

    def __init__(self, logger: Any, node: ViewerNode) -> None:
        self.log = logger
        self.node = node

    def on_client_advertise(self, client: Any, channel: Any) -> None:
        self.node.on_client_advertise(client.id, channel)

    def on_client_unadvertise(self, client: Any, client_channel_id: int) -> None:
        self.node.commands.unadvertise(client.id, client_channel_id)

    def on_message_data(self, client: Any, client_channel_id: int, data: bytes) -> None:
        self.node.on_client_message(client.id, client_channel_id, data)

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self.log.info(f"client {client.id} subscribed to {channel.topic}")

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        self.log.info(f"client {client.id} unsubscribed from {channel.topic}")


class _RosLogHandler(logging.Handler):
    """The SDK's log records (a client's bad message, a dropped connection) into the ROS log."""

    def __init__(self, logger: Any) -> None:
        super().__init__(logging.INFO)
        self.log = logger

    def emit(self, record: logging.LogRecord) -> None:
        text = f"foxglove: {record.getMessage()}"
        # The SDK's errors are about one client's connection (reset, bad message): the server goes on.
        if record.levelno >= logging.WARNING:
            self.log.warning(text)
        else:
            self.log.info(text)


class ViewerNode(Node):
    def __init__(self) -> None:
        super().__init__("viewer")
        cfg = node_params.declare(self, PARAMS)
        if err := ros_topics.learner_prefix_error(cfg["learner_prefix"]):
            raise ConfigError(err)
        self.cfg = cfg
        self.arena_index: int = cfg["arena_index"]
        self.scene_period = 1.0 / cfg["scene_rate_hz"] if cfg["scene_rate_hz"] > 0 else 0.0
        self.shot_linger_s: float = cfg["shot_linger_s"]
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.fox = foxglove.Context()
        self._reader = Node(f"{self.get_name()}_reader", namespace=self.get_namespace(), context=self.context)
        self.sources: dict[str, _Source] = {}
        self.views: list[_ArenaView] = []
        self._param_asks: list[list[Any]] = []  # [view, client, asked_at] until answered
        params = ArenaParams(n_red=cfg["n_red"], n_blue=cfg["n_blue"])
        self._plan(params)
        self.updates_rate = WindowRate()
        self._setup_commands(params)
        self.server = foxglove.start_server(
            name=f"uav_duel viewer {self.get_fully_qualified_name()}",
            host=cfg["host"],
            port=cfg["port"],
            context=self.fox,
            server_listener=_Listener(self.get_logger(), self),
            capabilities=[Capability.ClientPublish] if self._command_pubs else None,
            supported_encodings=list(ENCODINGS) if self._command_pubs else None,
        )
        self.create_timer(RECONCILE_S, self._reconcile)
        rates = [r for r in (cfg["scene_rate_hz"], cfg["topic_rate_hz"]) if r > 0]
        self._next_scene = 0.0
        self.create_timer(1.0 / max(rates) if rates else MAX_POLL_S, self._poll)
        if self._param_asks:
            self.create_timer(0.5, self._ask_arena_params)
        where = f"ws://{cfg['host']}:{self.server.port}"
        self.get_logger().info(
            f"serving on {where}: {len(self.sources)} topics, scene of "
            f"{', '.join(v.namespace or '/' for v in self.views) or 'no arena'}"
            + ("" if cfg["host"] in ("127.0.0.1", "localhost", "::1") else "; OPEN TO THE NETWORK (no auth)")
            + (f"; client commands on {', '.join(self._command_pubs)}" if self._command_pubs else "")
        )

    # ------------------------------------------------------------------ client publishing (docs/play.md)
    def _setup_commands(self, params: ArenaParams) -> None:
        """A ROS publisher for each command topic of `command_uavs` in each arena namespace."""
        from geometry_msgs.msg import Twist
        from std_msgs.msg import Bool as RosBool

        uavs = [u for u in self.cfg["command_uavs"] if u]
        for u in uavs:
            if u not in params.names:
                raise ConfigError(f"parameter 'command_uavs': {u!r} is not one of {params.names}")
        namespaces = dict.fromkeys(self.cfg["arena_namespaces"] or [""])
        topics = command_topics(namespaces, uavs, self.get_namespace())
        self.commands = ClientCommands(topics)
        types = {ros_topics.TWIST_TYPE: Twist, ros_topics.BOOL_TYPE: RosBool}
        self._command_pubs = {
            t: self.create_publisher(types[tn], t, ros_topics.COMMAND_WRITER_QOS) for t, tn in topics.items()
        }
        self._twist_type, self._bool_type = Twist, RosBool

    def _refused(self, err: CommandRefused) -> None:
        """A refused client publish: logged (throttled) and told to the clients as a status message."""
        text = f"refused client publish ({err.reason}): {err}"[:500]
        self.get_logger().warning(text, throttle_duration_sec=1.0)
        server = getattr(self, "server", None)
        if server is not None:
            server.publish_status(text, StatusLevel.Warning, id=f"refused-{err.reason}")

    def on_client_advertise(self, client: int, channel: Any) -> None:
        try:
            self.commands.advertise(client, channel.id, channel.topic, channel.encoding, channel.schema_name)
        except CommandRefused as err:
            self._refused(err)
            return
        self.get_logger().info(f"client {client} publishes {channel.topic} ({channel.encoding})")

    def on_client_message(self, client: int, channel: int, data: bytes) -> None:
        """A client's message (the SDK's thread): published into ROS if its channel was accepted."""
        try:
            topic, cmd = self.commands.message(client, channel, data)
        except CommandRefused as err:
            self._refused(err)
            return
        if isinstance(cmd, Bool):
            msg = self._bool_type(data=cmd.data)
        else:
            msg = self._twist_type()
            msg.linear.x, msg.linear.y, msg.linear.z = cmd.linear
            msg.angular.x, msg.angular.y, msg.angular.z = cmd.angular
        self._command_pubs[topic].publish(msg)

    # ------------------------------------------------------------------ what to serve
    def resolve(self, namespace: str, topic: str) -> str:
        return ros_topics.arena_topic(namespace, topic, self.get_namespace())

    def _source(self, name: str, type_name: str, qos: Any, per_step: bool) -> _Source:
        src = self.sources.get(name)
        if src is None:
            period = 1.0 / self.cfg["topic_rate_hz"] if per_step and self.cfg["topic_rate_hz"] > 0 else 0.0
            # per step: keep the newest state_depth samples between polls (see _Source); an event topic's
            # reader at most EVENT_DEPTH (its writer's depth is for the recorder: the viewer shows the newest)
            depth = self.cfg["state_depth"] if per_step else min(qos.depth, EVENT_DEPTH)
            qos = QoSProfile(
                history=HistoryPolicy.KEEP_LAST,
                depth=depth,
                reliability=qos.reliability,
                durability=qos.durability,
            )
            src = self.sources[name] = _Source(name, type_name, qos, period, polled=per_step)
        return src

    def _serve(self, src: _Source) -> None:
        """Serve the topic as it is: the bag's ros2msg schema text, the CDR bytes."""
        if src.channel is None:
            schema = foxglove.Schema(
                name=src.type_name, encoding="ros2msg", data=full_definition_text(src.type_name).encode()
            )
            src.channel = foxglove.Channel(src.name, schema=schema, message_encoding="cdr", context=self.fox)

    def _plan(self, params: ArenaParams) -> None:
        groups = set(self.cfg["topics"])
        names = params.names
        uav_state = {ros_topics.uav_state_topic(n) for n in names}
        for ns in dict.fromkeys(self.cfg["arena_namespaces"] or [""]):
            view: _ArenaView | None = None
            for spec in ros_topics.arena_topic_specs(names):
                group = "uav_states" if spec.name in uav_state else spec.group
                src = None
                if group in groups:
                    src = self._source(
                        self.resolve(ns, spec.name), spec.type_name, spec.qos, group in PER_STEP_GROUPS
                    )
                    self._serve(src)
                if spec.type_name in STATE_DECODERS and self.cfg["scene_rate_hz"] > 0:
                    src = src or self._source(self.resolve(ns, spec.name), spec.type_name, spec.qos, True)
                    first = view is None
                    if view is None:
                        view = _ArenaView(self, ns, params)
                        self.views.append(view)
                    src.consumers.append((view.watched, functools.partial(view.on_state, spec.type_name)))
                    if first and self.cfg["ask_arena_params"]:
                        arena = f"{src.name.rsplit('/' + spec.name, 1)[0]}/{ARENA_NODE_NAME}"
                        self._param_asks.append([view, AsyncParameterClient(self, arena), 0.0])
            if view is not None:  # the score of each episode (viewer.score): wanted by a client or log_scores
                res = self._source(
                    self.resolve(ns, ros_topics.EPISODE_RESULT_TOPIC),
                    "uav_duel_msgs/msg/EpisodeResult",
                    ros_topics.RESULT_QOS,
                    False,
                )
                res.consumers.append((view.score_wanted, view.on_result))
        prefix = self.cfg["learner_prefix"]
        for spec in ros_topics.learner_topic_specs(names, prefix):
            if spec.group in groups:
                self._serve(self._source(spec.name, spec.type_name, spec.qos, False))
        status = ros_topics.training_status_topic(prefix)
        src = self._source(status, "uav_duel_msgs/msg/TrainingStatus", ros_topics.STATUS_QOS, False)
        self.progress = foxglove.Channel(
            ros_topics.learner_progress_topic(prefix), schema=PROGRESS_SCHEMA, context=self.fox
        )
        src.consumers.append((self.progress.has_sinks, self._on_training_status))

    # ------------------------------------------------------------------ timers (executor thread)
    def _reconcile(self) -> None:
        """A subscription for every topic somebody watches, none for the others."""
        for src in self.sources.values():
            want = src.wanted()
            if want and src.sub is None:
                # raw: the bytes are forwarded as they are, and only the scene's fields are read. A polled
                # topic's reader lives on a node no executor spins: no callback per message.
                owner = self._reader if src.polled else self
                src.sub = owner.create_subscription(
                    message_class(src.type_name), src.name, src.on_bytes, src.qos, raw=True
                )
                self.get_logger().info(f"watching {src.name}")
            elif not want and src.sub is not None:
                (self._reader if src.polled else self).destroy_subscription(src.sub)
                src.sub = None
                self.get_logger().info(f"no client watches {src.name}: unsubscribed")

    def _poll(self) -> None:
        """Read the per-step topics, then draw (one timer: the scene shows what was just read)."""
        for src in self.sources.values():
            if src.polled:
                src.poll(self.cfg["state_depth"])
        now = time.monotonic()
        if self.scene_period > 0 and now >= self._next_scene:
            self._next_scene = now + self.scene_period * 0.9  # the timer's own jitter must not skip a scene
            for view in self.views:
                view.publish_scene()

    def _on_training_status(self, data: bytes) -> None:
        msg = cdr.deserialize_or_none(data, TrainingStatus)
        if msg is None:
            self.get_logger().warning(
                "a TrainingStatus that is not valid CDR: skipped", throttle_duration_sec=5.0
            )
            return
        self.updates_rate.add(time.monotonic(), float(msg.updates))
        if self.progress.has_sinks():
            self.progress.log(progress_record(msg, self.updates_rate.rate()), log_time=time.time_ns())

    def _ask_arena_params(self) -> None:
        """Each arena's ArenaParams from its parameter service (every field is an arena parameter)."""
        now = time.monotonic()
        for entry in self._param_asks:
            view, client, asked = entry
            if (
                view.params_known
                or (asked and now - asked < PARAMS_RETRY_S)
                or not client.services_are_ready()
            ):
                continue
            entry[2] = now
            node_params.ask_arena_params(
                client, lambda prm, _values, why, v=view: self._got_arena_params(v, prm, why)
            )

    def _got_arena_params(self, view: _ArenaView, params: ArenaParams | None, problem: str) -> None:
        if view.params_known:
            return
        if params is None:  # not an arena of this project, or a failed request: keep the defaults
            self.get_logger().warning(
                f"{view.namespace or '/'}: no usable ArenaParams from the arena ({problem})"
            )
            view.params_known = True
            return
        view.params_known = True
        if params != view.params:
            view.set_params(params)
        self.get_logger().info(
            f"{view.namespace or '/'}: drawing with the arena's ArenaParams ({params.n_red}v{params.n_blue}, "
            f"r_hit {params.r_hit}, c_min {params.c_min}, t_cool {params.t_cool})"
        )

    def _on_set_parameters(self, params: list[Any]) -> SetParametersResult:
        for prm in params:
            if prm.name != "arena_index":
                continue
            try:
                value = node_params.check(prm.name, prm.value, PARAMS[prm.name])
            except ConfigError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            if problem := self._arena_index_problem(value):
                self.get_logger().warning(f"arena_index {value} rejected: {problem}")
                return SetParametersResult(successful=False, reason=problem)
            if value != self.arena_index:
                self.arena_index = value
                for view in self.views:
                    view.reset()
                self.get_logger().info(f"drawing arena_index {value}")
        return SetParametersResult(successful=True)

    def _arena_index_problem(self, value: int) -> str | None:
        """Why `value` draws nothing, if every arena whose states say what they hold lacks it."""
        held = {v.namespace or "/": v.arenas() for v in self.views}
        known = {ns: ids for ns, ids in held.items() if ids is not None}
        if not known or any(value in ids for ids in known.values()):
            return None
        where = "; ".join(f"{ns} (it holds {_span(ids)})" for ns, ids in known.items())
        return f"no arena {value} in {where}"

    def summary(self) -> str:
        got = sum(s.received for s in self.sources.values())
        sent = sum(s.forwarded for s in self.sources.values())
        scenes = ", ".join(
            f"{v.namespace or '/'}: {v.scenes} scenes from {v.frames} states ({v.decode_errors} undrawable)"
            for v in self.views
        )
        text = f"received {got} messages, forwarded {sent}; {scenes or 'no scene'}"
        if self._command_pubs:
            c = self.commands.counts
            why = ", ".join(
                f"{k[len('refused_') :]} {v}" for k, v in c.items() if k.startswith("refused_") and v
            )
            text += (
                f"; client commands: {c['advertised']} channels accepted, {c['forwarded']} messages forwarded, "
                f"{self.commands.refused()} refused" + (f" ({why})" if why else "")
            )
        return text

    def close(self) -> None:
        """Stop serving; both nodes (this one and its reader) are destroyed."""
        self.server.stop()
        self._reader.destroy_node()
        self.destroy_node()


def _span(ids: list[int]) -> str:
    return f"0..{len(ids) - 1}" if ids == list(range(len(ids))) else str(ids)


def main(argv: list[str] | None = None) -> int:
    sdk_log = logging.getLogger("foxglove")
    sdk_log.addHandler(_RosLogHandler(rclpy.logging.get_logger("viewer")))
    sdk_log.propagate = False
    foxglove.set_log_level("INFO")
    return run_node(
        ViewerNode,
        name="viewer",
        argv=argv,
        # RuntimeError: the SDK could not listen (address in use, bad host)
        refusals=(Refusal(), Refusal((RuntimeError,), "cannot serve: ", EXIT_FAILURE)),
        executor="events",
        summary=lambda node, stopped: ("stopped by signal: " if stopped else "") + node.summary(),
        close=ViewerNode.close,  # both nodes: this one and its reader
    )


if __name__ == "__main__":
    sys.exit(main())
