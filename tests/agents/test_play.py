"""A person flies a UAV from Foxglove (docs/play.md): a real arena, the human agent and the viewer, and a
Foxglove WebSocket client written here that advertises a Twist channel and steers adv1.

Three processes: the arena flies every other UAV itself (idle pilots), the agent node flies adv1 with
policy human and holds adv1's run keys (its actions are tagged and checked, as any agent's), the viewer takes
the client's commands. The test process is a ROS node that hears every ArenaState. The lockstep arena
waits for adv1's answer every step, so what the states show follows the commands, not the clock; the test
waits on the states it sees, never on a sleep.
"""

from __future__ import annotations

import json
import math
import re
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from support.foxglove_client import FoxgloveClient
from support.ros_procs import RosProcesses, ros_context
from uav_duel_msgs.msg import ArenaState, EpisodeResult, NodeStatus
from uav_duel_sim import auth, ros_topics
from uav_duel_sim.core.params import ArenaParams, uav_names

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "sim"))
from arena_listener import LISTEN_QOS
from test_viewer_node import ros_args, start_viewer

pytestmark = pytest.mark.ros

NS = "/play"
NAMES = uav_names(3, 3)
WAIT = 90.0
K = 6  # steps of "turn left" the test wants to see
# Every episode starts at point blank: the teams stand still (speed 0; idle pilots hold) 0.1 apart, facing
# each other (no jitter), inside r_hit (0.15) and the cone. adv1 turns in place; a shot lands when it faces
# blue again, i.e. in each new episode until it turns.
POINT_BLANK = {
    "spawn_speed": 0.0, "spawn_x_near": 0.05, "spawn_x_far": 0.05, "spawn_y_span": 0.0, "spawn_y_jitter": 0.0,
    "spawn_yaw_jitter": 0.0,
}  # fmt: skip
TURN = ArenaParams().turn_step


def left_runs(steps: list[tuple[int, int, float]]) -> list[int]:
    """Lengths of the runs of consecutive steps in which adv1 turned left by one turn step."""
    runs, n, last = [], 0, None
    for ep, t, d in steps:
        if abs(d - TURN) < 1e-6 and last == (ep, t - 1) and n:
            n += 1
        elif abs(d - TURN) < 1e-6:
            if n:
                runs.append(n)
            n = 1
        else:
            if n:
                runs.append(n)
            n = 0
        last = (ep, t)
    return runs + ([n] if n else [])


def test_a_foxglove_client_flies_the_human_uav(ros: RosProcesses, tmp_path: Path) -> None:
    labels = [auth.action_label(NS, u) for u in NAMES] + [auth.state_label(NS, u) for u in NAMES]
    rings = auth.make_run_keys(
        tmp_path / "keys",
        {
            "arena": auth.KeyNeeds([*labels, auth.feed_label(NS)], verify=True),
            "adv1": auth.KeyNeeds([auth.action_label(NS, "adv1"), auth.state_label(NS, "adv1")], verify=True),
        },
    )
    ros.run(
        "uav_duel_sim", "arena",
        *ros_args(NS, red_pilot="idle", blue_pilot="idle", **{"pilot.adv1": "agent"}, start_min_subscribers=2,
                  action_timeout_s=30.0, publish_uav_topics=False, **POINT_BLANK),
        name="arena", env={auth.KEYRING_ENV: str(rings["arena"])},
    )  # fmt: skip
    agent = ros.run(
        "uav_duel_agents", "agent", *ros_args(NS, uav="adv1", policy="human", status_period=0.2, command_timeout_s=60.0),
        name="human", env={auth.KEYRING_ENV: str(rings["adv1"])},
    )  # fmt: skip
    viewer, port = start_viewer(ros, NS, command_uavs="['adv1']")
    cmd_topic = f"{NS}/uav/adv1/cmd_vel"
    assert f"client commands on {cmd_topic}, {NS}/uav/adv1/fire" in viewer.output()

    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    with ros_context(ros.domain_id) as ctx:
        node = rclpy.create_node("play_probe", context=ctx)
        # Kept as they come, not as a store of every state: the lockstep arena plays ~1,000 steps/s here, and a
        # loop that re-sorts all of them each turn fell behind its own Foxglove socket on a loaded machine.
        steps: list[tuple[int, int, float]] = []  # (episode, step, adv1's yaw change into this step)
        seen = {"n": 0, "last": None}

        def on_state(m: ArenaState) -> None:
            prev, key = seen["last"], (m.episode, m.step)
            if prev is not None and (prev.episode, prev.step + 1) == key:
                d = math.remainder(m.uavs[0].pose.theta - prev.uavs[0].pose.theta, 2 * math.pi)
                steps.append((m.episode, m.step, d))
            seen["n"] += 1
            seen["last"] = m

        node.create_subscription(ArenaState, f"{NS}/arena/state", on_state, LISTEN_QOS)
        status: list[NodeStatus] = []
        node.create_subscription(
            NodeStatus, f"{NS}/{ros_topics.agent_status_topic('adv1')}", status.append, ros_topics.STATUS_QOS
        )
        results: list[EpisodeResult] = []
        node.create_subscription(EpisodeResult, f"{NS}/episode_result", results.append, LISTEN_QOS)

        def counters() -> dict[str, int]:
            return (
                dict(zip(status[-1].counter_names, status[-1].counter_values, strict=True)) if status else {}
            )

        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        # The states are taken on their own thread, as fast as they come: a loop that took one callback per turn
        # beside its Foxglove socket fell behind the ~1,000 states/s of the lockstep arena on a loaded machine and
        # judged long-gone steps (the hold phase timed out).
        stop = threading.Event()

        def spin() -> None:
            while not stop.is_set():
                executor.spin_once(timeout_sec=0.05)

        spinner = threading.Thread(target=spin, daemon=True)
        spinner.start()
        try:
            pilot = FoxgloveClient(f"ws://127.0.0.1:{port}")
            pilot.pump_until(lambda: pilot.server_info is not None, WAIT, "the server's info")
            assert "clientPublish" in pilot.server_info["capabilities"]
            assert "json" in pilot.server_info.get("supportedEncodings", [])
            sent = {"n": 0}  # client messages the pilot sent (the viewer's summary counts the forwarded ones)

            def publish(channel: int, data: bytes) -> None:
                pilot.publish(channel, data)
                sent["n"] += 1

            def until(pred: Callable[[], bool], what: str, send: Callable[[], None] | None = None) -> None:
                deadline = time.monotonic() + WAIT
                next_send = 0.0
                while not pred():
                    now = time.monotonic()
                    if now > deadline:
                        raise TimeoutError(f"timed out waiting for {what}\n{ros.logs()}")
                    if send is not None and now >= next_send:
                        # A person's controller repeats its command at its rate (the layout's Teleop panel: 10 Hz);
                        # faster, a loaded viewer falls behind and later commands queue behind earlier ones.
                        send()
                        next_send = now + 0.1
                    pilot.pump(0.02)

            # No command yet: the human pilot holds, and the arena steps (lockstep on adv1's answers).
            until(lambda: seen["n"] >= 20, "20 states before any command")
            assert all(abs(d) < 1e-9 for _, _, d in steps), "adv1 turned with no command"

            pilot.advertise(1, cmd_topic, "geometry_msgs/msg/Twist")
            left = json.dumps({"linear": {"x": 0.0}, "angular": {"z": 1.0}}).encode()
            until(lambda: any(n >= K for n in left_runs(steps[-4 * K :])), f"{K} steps of left turn",
                  send=lambda: publish(1, left))  # fmt: skip
            hold = json.dumps({"linear": {"x": 0.0}, "angular": {"z": 0.0}}).encode()

            # The latest command wins: the hold stops the turn (a Twist is fresh for 60 s here, so nothing else
            # could); the test waits until it sees 10 steps of holding after the turn.
            def holds_again() -> bool:
                return len(steps) > 10 and all(abs(d) < 1e-9 for _, _, d in steps[-10:])

            until(holds_again, "adv1 to hold after the turn", send=lambda: publish(1, hold))
            # adv1 only ever held or turned left by exactly one turn step, and turned left K steps in a row
            bad = [s for s in steps if abs(s[2]) >= 1e-9 and abs(s[2] - TURN) >= 1e-6]
            assert not bad, bad
            assert max(left_runs(steps)) >= K

            # The fire button (std_msgs/Bool, the layout's Publish panel): its channel is accepted, and a press
            # lands a hit through ROS (the arena's EpisodeResults count adv1's hits; the agent counts the shot once
            # a state shows the weapon cooling). The press is repeated, as a person presses again: one sent before
            # the agent's reader matched the viewer's new writer would be lost.
            pilot.advertise(2, f"{NS}/uav/adv1/fire", "std_msgs/msg/Bool")
            until(
                lambda: f"publishes {NS}/uav/adv1/fire" in viewer.output(),
                "the viewer to accept the fire channel",
            )
            hits_before = sum(r.hits[0] for r in results)
            press = json.dumps({"data": True}).encode()
            until(lambda: sum(r.hits[0] for r in results) > hits_before and counters().get("human_fired", 0) >= 1,
                  "a hit of adv1 after the fire press", send=lambda: publish(2, press))  # fmt: skip

            # A client publishing on another UAV's topic is refused, told why, and counted.
            rogue = FoxgloveClient(f"ws://127.0.0.1:{port}")
            rogue.advertise(7, f"{NS}/uav/adv2/cmd_vel", "geometry_msgs/msg/Twist")
            rogue.publish(7, left)
            rogue.pump_until(
                lambda: any("refused client publish (topic)" in s.get("message", "") for s in rogue.status),
                WAIT,
                "the refusal's status message",
            )

            # the agent heard the turn and the hold, and the presses (Twists are best effort: some may be dropped)
            until(lambda: counters().get("human_twists", 0) >= 2 and counters().get("human_fires", 0) >= 1,
                  "the agent's counters")  # fmt: skip
            c = counters()
            assert c["human_refused"] == 0 and c["states_rejected"] == 0
            for cl in (pilot, rogue):
                cl.close()
            assert viewer.stop() == 0
            out = viewer.output()
            summary = re.search(
                r"client commands: (\d+) channels accepted, (\d+) messages forwarded, (\d+) refused \((.*)\)",
                out,
            )
            assert summary, out[-2000:]
            assert (
                summary.group(1) == "2" and 3 <= int(summary.group(2)) <= sent["n"]
            )  # the turn, the hold, a press
            assert (
                "topic 1" in summary.group(4) and "channel 1" in summary.group(4) and summary.group(3) == "2"
            )
            assert agent.alive()
        finally:
            stop.set()  # the thread ends its spin_once before the executor goes
            spinner.join(10)
            executor.shutdown()
        node.destroy_node()
