"""The viewer node with a real Foxglove client over a real socket, while a real arena runs.

Every test starts `ros2 run uav_duel_sim arena` and `ros2 run uav_duel_sim viewer` as processes on the
test's own ROS domain; the test process is a ROS node (it hears what the arena published, and plays the
learner's TrainingStatus) and a Foxglove client (tests/support/foxglove_client.py). Waits are on events
(messages received, log lines), with generous timeouts: the CI machine is a loaded 2-core box.
"""

from __future__ import annotations

import json
import re
import socket
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rclpy.serialization import deserialize_message

sys.path.insert(0, str(Path(__file__).resolve().parent))

import contextlib

from arena_listener import LISTEN_QOS

from support.foxglove_client import FoxgloveClient
from support.ros_procs import Proc, RosProcesses, ros_context, wait_for
from uav_duel_msgs.msg import ArenaState, ArenaStateBatch, TrainingStatus
from uav_duel_sim import convert, ros_topics
from uav_duel_sim.bag.schema import full_definition_text
from uav_duel_sim.core.params import uav_names

pytestmark = pytest.mark.ros

NAMES = uav_names(3, 3)
WAIT = 90.0  # seconds: a loaded 2-core machine starts a node process in seconds, not minutes


def ros_args(ns: str | None = None, **params: object) -> list[str]:
    args = ["--ros-args"] + (["-r", f"__ns:={ns}"] if ns else [])
    for k, v in params.items():
        args += ["-p", f"{k}:={str(v).lower() if isinstance(v, bool) else v}"]
    return args


def start_viewer(ros: RosProcesses, ns: str, **params: object) -> tuple[Proc, int]:
    viewer = ros.run(
        "uav_duel_sim", "viewer", *ros_args(None, port=0, arena_namespaces=f"['{ns}']", **params)
    )
    found: list[str] = []

    def serving() -> bool:
        assert viewer.alive(), viewer.output()
        found[:] = re.findall(r"serving on ws://127\.0\.0\.1:(\d+)", viewer.output())
        return bool(found)

    wait_for(serving, WAIT, "the viewer to serve")
    return viewer, int(found[0])


def start_arena(ros: RosProcesses, ns: str) -> Proc:
    """Realtime at 20 steps/s with the arena's own pilots (scripted red, random blue): a light steady run.

    It waits for one state subscriber (this test's probe), so the probe hears every state from step 0.
    """
    return ros.run(
        "uav_duel_sim",
        "arena",
        *ros_args(
            ns, mode="realtime", dt=0.05, red_pilot="scripted", blue_pilot="random", start_min_subscribers=1
        ),
    )


class Probe:
    """The test as a ROS node: every ArenaState the arena published, keyed by (episode, step)."""

    def __init__(self, ctx: Any, ns: str) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.node = rclpy.create_node("viewer_probe", context=ctx)
        self.states: dict[tuple[int, int], ArenaState] = {}
        self.state_topic = ros_topics.arena_topic(ns, ros_topics.ARENA_STATE_TOPIC)
        self.node.create_subscription(
            ArenaState,
            self.state_topic,
            lambda m: self.states.__setitem__((m.episode, m.step), m),
            LISTEN_QOS,
        )
        self.status_pub = self.node.create_publisher(
            TrainingStatus, ros_topics.training_status_topic(), ros_topics.STATUS_QOS
        )
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.node)

    def readers(self) -> int:
        return self.node.count_subscribers(self.state_topic)


def until(
    probe: Probe,
    clients: list[FoxgloveClient],
    predicate: Callable[[], bool],
    what: str,
    timeout: float = WAIT,
) -> None:
    """Spin the probe and pump every client until `predicate` holds."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}")
        probe.executor.spin_once(timeout_sec=0.01)
        for c in clients:
            c.pump(0.02)


def set_arena_index(probe: Probe, index: int) -> None:
    """`ros2 param set /viewer arena_index N`, through the viewer's parameter service."""
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(probe.node, "/viewer")
    until(probe, [], client.services_are_ready, "the viewer's parameter service")
    future = client.set_parameters([Parameter("arena_index", value=index)])
    until(probe, [], future.done, "the parameter to be set")
    assert future.result().results[0].successful


def uav_poses(msg: Any) -> list[tuple[str, float, float, float]]:
    return [(u.name, u.pose.x, u.pose.y, u.pose.theta) for u in msg.uavs]


def test_client_gets_the_arena_state_scene_and_progress(ros: RosProcesses) -> None:
    ns = "/vw"
    state_topic, scene_topic = f"{ns}/arena/state", f"{ns}/arena/scene"
    status_topic, progress_topic = ros_topics.training_status_topic(), ros_topics.learner_progress_topic()
    with ros_context(ros.domain_id) as ctx:
        probe = Probe(ctx, ns)
        viewer, port = start_viewer(ros, ns)
        arena = start_arena(ros, ns)
        until(probe, [], lambda: len(probe.states) > 0, "the arena's first state")
        assert probe.readers() == 1, "the viewer reads the state with no client watching"

        client = FoxgloveClient(f"ws://127.0.0.1:{port}")
        assert client.subprotocol == "foxglove.sdk.v1"
        client.subscribe(state_topic, scene_topic, status_topic, progress_topic)
        assert client.server_info is not None and client.server_info["capabilities"] == []  # read-only
        ch = client.channels[state_topic]
        # The ROS topic as it is: the bag writer's schema, CDR.
        assert (ch["encoding"], ch["schemaEncoding"], ch["schemaName"]) == (
            "cdr",
            "ros2msg",
            "uav_duel_msgs/msg/ArenaState",
        )
        assert ch["schema"] == full_definition_text("uav_duel_msgs/msg/ArenaState")
        assert client.channels[scene_topic]["schemaName"] == "foxglove.SceneUpdate"
        assert client.channels[progress_topic]["encoding"] == "json"

        updates = [0]

        def got_all() -> bool:
            # Play the learner: a TrainingStatus per pass (volatile, so the viewer hears those after it
            # subscribed), 10 more updates each time.
            updates[0] += 10
            status = TrainingStatus(algorithm="cm-maddpg", episodes=3, updates=updates[0], win_rate=0.5)
            status.tau_exp, status.agents, status.policy_versions = 0.25, NAMES[:3], [4, 6, 5]
            probe.status_pub.publish(status)
            m = client.messages
            rates = [json.loads(d)["updates_per_s"] for _, d in m[progress_topic]]
            return len(m[state_topic]) >= 5 and len(m[scene_topic]) >= 5 and any(r > 0 for r in rates)

        until(probe, [client], got_all, "states, scenes and progress over the WebSocket")
        assert probe.readers() == 2  # the viewer subscribed because a client watches

        # Arena states: decoded from the advertised schema, the very poses the arena published.
        decode_state = client.decoder(state_topic)
        for _, data in client.messages[state_topic]:
            got = decode_state(data)
            until(
                probe, [], lambda g=got: (g.episode, g.step) in probe.states, "the probe to hear that state"
            )
            sent = probe.states[got.episode, got.step]
            assert uav_poses(got) == uav_poses(sent)
            assert uav_poses(deserialize_message(data, ArenaState)) == uav_poses(sent)  # the same bytes
        # Scenes: protobuf from the advertised FileDescriptorSet; each UAV's arrow on its published pose.
        decode_scene = client.decoder(scene_topic)
        for _, data in client.messages[scene_topic]:
            scene = decode_scene(data)
            ents = {e.id: e for e in scene.entities}
            info = {k.key: int(k.value) for k in ents["info"].metadata}
            key = (info["episode"], info["step"])
            until(probe, [], lambda k=key: k in probe.states, "the probe to hear the drawn state")
            sent = probe.states[key]
            for u in sent.uavs:
                e = ents[f"uav/{u.name}"]
                assert e.frame_id == "arena" and e.texts[0].text == u.name
                pos = e.arrows[0].pose.position
                assert (pos.x, pos.y) == (u.pose.x, u.pose.y)
        # The learner's progress for the Plot panel, and its TrainingStatus as it is.
        rec = json.loads(client.messages[progress_topic][-1][1])
        assert (rec["win_rate"], rec["tau_exp"], rec["weights_version"]) == (0.5, 0.25, 6)
        assert rec["updates_per_s"] > 0 and rec["updates"] > 0
        status = client.decoder(status_topic)(client.messages[status_topic][-1][1])
        assert list(status.policy_versions) == [4, 6, 5]

        # arena_index switches the drawn arena while running: ArenaState holds arena 0 only, so index 1
        # draws nothing (and says so), and 0 draws again.
        set_arena_index(probe, 1)
        wait_for(lambda: "holds no arena 1" in viewer.output(), WAIT, "the viewer to switch to arena 1")
        set_arena_index(probe, 0)
        seen = len(client.messages[scene_topic])
        until(
            probe, [client], lambda: len(client.messages[scene_topic]) > seen + 2, "scenes of arena 0 again"
        )

        # Nobody watching: the viewer drops its readers again (no cost to the lockstep).
        client.unsubscribe_all()
        until(probe, [client], lambda: probe.readers() == 1, "the viewer to unsubscribe from the state")
        client.close()
        assert viewer.alive() and arena.alive()
        assert viewer.stop() == 0
        assert "scenes from" in viewer.output()


class BatchProbe(Probe):
    """The probe of a batched arena (n_envs > 1): every ArenaStateBatch, keyed by (arena 0's episode, step),
    as the project reads it (convert.state_batch_from_msg)."""

    def __init__(self, ctx: Any, ns: str) -> None:
        super().__init__(ctx, ns)
        self.batches: dict[tuple[int, int], convert.StateBatchArrays] = {}
        self.batch_topic = ros_topics.arena_topic(ns, ros_topics.ARENA_STATE_BATCH_TOPIC)

        def on_batch(m: ArenaStateBatch) -> None:
            b = convert.state_batch_from_msg(m, NAMES)
            self.batches[b.episode, b.step] = b

        self.node.create_subscription(ArenaStateBatch, self.batch_topic, on_batch, LISTEN_QOS)

    def readers(self) -> int:
        return self.node.count_subscribers(self.batch_topic)


def set_param_result(probe: Probe, index: int) -> Any:
    """`ros2 param set /viewer arena_index N`: the SetParametersResult."""
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(probe.node, "/viewer")
    until(probe, [], client.services_are_ready, "the viewer's parameter service")
    future = client.set_parameters([Parameter("arena_index", value=index)])
    until(probe, [], future.done, "the parameter to be set")
    return future.result().results[0]


def test_batched_arena_scene_draws_arena_k(ros: RosProcesses) -> None:
    """A batched arena node (n_envs 4, its own pilots): the scene draws arena arena_index of the
    ArenaStateBatch, the raw batch is served as it is, and an arena the batch lacks is refused."""
    ns, n, k = "/vbt", 4, 2
    batch_topic, scene_topic = f"{ns}/arena/state_batch", f"{ns}/arena/scene"
    with ros_context(ros.domain_id) as ctx:
        probe = BatchProbe(ctx, ns)
        viewer, port = start_viewer(ros, ns, arena_index=k)
        arena = ros.run(
            "uav_duel_sim", "arena",
            *ros_args(ns, n_envs=n, mode="realtime", dt=0.05, red_pilot="scripted", blue_pilot="random",
                      start_min_subscribers=1),
        )  # fmt: skip
        until(probe, [], lambda: len(probe.batches) > 0, "the arena's first ArenaStateBatch")

        client = FoxgloveClient(f"ws://127.0.0.1:{port}")
        client.subscribe(batch_topic, scene_topic)
        ch = client.channels[batch_topic]
        assert (ch["encoding"], ch["schemaEncoding"], ch["schemaName"]) == (
            "cdr",
            "ros2msg",
            "uav_duel_msgs/msg/ArenaStateBatch",
        )
        assert ch["schema"] == full_definition_text("uav_duel_msgs/msg/ArenaStateBatch")

        def enough() -> bool:
            return len(client.messages[batch_topic]) >= 3 and len(client.messages[scene_topic]) >= 20

        until(probe, [client], enough, "batched states and scenes over the WebSocket")

        # The raw batch: decoded from the advertised schema, the very states the arena published.
        decode_batch = client.decoder(batch_topic)
        for _, data in client.messages[batch_topic]:
            got = decode_batch(data)
            key = (got.episode, got.step)
            until(probe, [], lambda kk=key: kk in probe.batches, "the probe to hear that batch")
            assert list(got.state) == probe.batches[key].state.ravel().tolist()

        decode_scene = client.decoder(scene_topic)

        def drawn(data: bytes, j: int) -> dict[str, Any]:
            """The scene's entities, checked to be arena j's: its episode id (arena 0's + j), its poses."""
            ents = {e.id: e for e in decode_scene(data).entities}
            info = {kv.key: int(kv.value) for kv in ents["info"].metadata}
            key = (info["episode"] - j, info["step"])
            until(probe, [], lambda: key in probe.batches, f"the batch of arena {j}'s scene")
            sent = probe.batches[key]
            assert sent.episodes()[j] == info["episode"]
            for i, name in enumerate(NAMES):
                e = ents[f"uav/{name}"]
                assert e.frame_id == "arena" and e.texts[0].text == name
                pos = e.arrows[0].pose.position
                assert (pos.x, pos.y) == tuple(sent.state[j, i, :2].tolist())
            assert not np.array_equal(sent.state[j], sent.state[0])  # another arena than arena 0
            return ents

        for _, data in client.messages[scene_topic]:
            drawn(data, k)
        # Shots are drawn as for one arena: a firing cone in arena k's scene sooner or later.
        until(
            probe,
            [client],
            lambda: any(drawn(d, k)["shots"].lines for _, d in client.messages[scene_topic][-5:]),
            "a firing cone in arena k's scene",
        )

        # An arena the batch does not hold is refused, and the viewer draws arena k on.
        res = set_param_result(probe, n + 3)
        assert not res.successful and "no arena 7" in res.reason and "0..3" in res.reason, res.reason
        seen = len(client.messages[scene_topic])
        until(probe, [client], lambda: len(client.messages[scene_topic]) > seen + 2, "scenes after it")
        drawn(client.messages[scene_topic][-1][1], k)
        # Switched while running: the first scene of arena 3 clears the panel, and arena 3 is drawn on.
        seen = len(client.messages[scene_topic])
        assert set_param_result(probe, 3).successful
        scenes = client.messages[scene_topic]

        def switched() -> list[bytes]:
            later = [d for _, d in scenes[seen:]]
            fresh = [i for i, d in enumerate(later) if decode_scene(d).deletions]
            return later[fresh[0] :] if fresh and len(later) - fresh[0] >= 3 else []

        until(probe, [client], lambda: bool(switched()), "scenes of arena 3")
        for data in switched():
            drawn(data, 3)
        client.close()
        assert viewer.alive() and arena.alive()
        assert viewer.stop() == 0
        assert "(0 undrawable)" in viewer.output(), viewer.output()


def test_bad_clients_do_not_take_the_viewer_down(ros: RosProcesses) -> None:
    ns = "/vb"
    scene_topic, state_topic = f"{ns}/arena/scene", f"{ns}/arena/state"
    with ros_context(ros.domain_id) as ctx:
        probe = Probe(ctx, ns)
        viewer, port = start_viewer(ros, ns)
        start_arena(ros, ns)
        url = f"ws://127.0.0.1:{port}"
        watcher = FoxgloveClient(url)
        watcher.subscribe(scene_topic)
        until(probe, [watcher], lambda: len(watcher.messages[scene_topic]) >= 2, "the first scenes")

        # A client that vanishes mid-stream: subscribed, receiving, then the socket is torn down.
        quitter = FoxgloveClient(url)
        quitter.subscribe(state_topic, scene_topic)
        until(
            probe, [watcher, quitter], lambda: len(quitter.messages[state_topic]) >= 1, "the quitter's data"
        )
        quitter.ws.socket.shutdown(socket.SHUT_RDWR)
        quitter.ws.socket.close()

        # A client that sends garbage of every kind the protocol can carry.
        rogue = FoxgloveClient(url)
        rogue.pump_until(lambda: scene_topic in rogue.channels, WAIT, "the rogue's channel list")
        garbage: list[str | bytes] = [
            "this is not json",
            "{" * 10_000,
            json.dumps({"op": "subscribe"}),
            json.dumps({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": 987654}]}),
            json.dumps({"op": "unsubscribe", "subscriptionIds": [42, "x"]}),
            json.dumps({"op": "no such op", "payload": [1, 2, 3]}),
            b"\xff\x00\x01\x02",
            b"\x01" + b"\x00" * 3,
            bytes(range(256)) * 64,
        ]
        for junk in garbage:
            try:
                rogue.ws.send(junk)
            except Exception:  # the server may hang up on a rogue: that is its right
                break
        # And a peer that is not a WebSocket client at all.
        with socket.create_connection(("127.0.0.1", port), timeout=10) as raw:
            raw.sendall(b"GARBAGE / HTTP/0.9\r\n\r\n\x00\xff" * 100)

        # The viewer goes on: the watcher keeps getting new scenes, and a new client gets served.
        seen = len(watcher.messages[scene_topic])
        until(
            probe,
            [watcher],
            lambda: len(watcher.messages[scene_topic]) >= seen + 5,
            "scenes after the rogues",
        )
        late = FoxgloveClient(url)
        late.subscribe(scene_topic)
        until(
            probe, [watcher, late], lambda: len(late.messages[scene_topic]) >= 1, "a scene for a new client"
        )
        assert viewer.alive(), viewer.output()
        wait_for(
            lambda: "foxglove: Invalid message" in viewer.output(), WAIT, "the viewer to log the garbage"
        )
        for c in (watcher, late, rogue):
            with contextlib.suppress(Exception):
                c.close()
        assert viewer.stop() == 0


def test_the_viewer_draws_with_the_arenas_own_parameters(ros: RosProcesses) -> None:
    """The viewer asks the arena node's parameter service for its ArenaParams (node_params.ask_arena_params,
    the recorder's and the learner's way too) and draws with them, not with its defaults."""
    ns = "/vparams"
    ros.run(
        "uav_duel_sim", "arena",
        *ros_args(ns, mode="realtime", dt=0.05, red_pilot="scripted", blue_pilot="random", r_hit=0.3, t_cool=7,
                  start_min_subscribers=1),
    )  # fmt: skip
    viewer, _ = start_viewer(ros, ns)
    wait_for(
        lambda: "drawing with the arena's ArenaParams" in viewer.output(), WAIT, "the arena's parameters"
    )
    assert "r_hit 0.3, c_min 0.75, t_cool 7" in viewer.output(), viewer.output()


def test_bad_parameters_exit_2(ros: RosProcesses) -> None:
    for args, text in (
        (["-p", "topics:=['states','bogus']"], "parameter 'topics'"),
        (["-p", "port:=70000"], "port"),
        (["-p", "learner_prefix:=learner"], "must be absolute"),
        (["-p", "scene_rat_hz:=5.0"], "unknown parameter"),
        (["-p", "command_uavs:=['adv9']"], "parameter 'command_uavs': 'adv9' is not one of"),
    ):
        proc = ros.run("uav_duel_sim", "viewer", "--ros-args", *args)
        proc.popen.wait(WAIT)
        assert proc.popen.returncode == 2, proc.output()
        assert text in proc.output()
    with socket.socket() as taken:  # a port somebody else holds: one error line, exit 1
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        proc = ros.run("uav_duel_sim", "viewer", "--ros-args", "-p", f"port:={taken.getsockname()[1]}")
        proc.popen.wait(WAIT)
        assert proc.popen.returncode == 1 and "cannot serve" in proc.output(), proc.output()
