"""Command-to-action latency of the human pilot (docs/play.md): a scripted Foxglove client steers adv1.

    python benchmarks/bench_play.py [--speed 0.5] [--episodes 2] [--variants play,immediate]

A realtime arena at `--speed` (one step per dt / speed of wall time; the arena's own scripted pilots fly
the other five UAVs), the agent node flying adv1 with policy human (and adv1's run keys), the viewer, and
this script as a Foxglove WebSocket client (tests/support/foxglove_client.py) and a ROS node hearing
every ArenaState. The client sends turn left / turn right in turn, each 2-3 steps after the one before at
a random phase of the step, and times each from the moment it was sent to the arrival of the first state
in which adv1 turned the new way: the step that applied it (the state goes out right after the step).
Client -> viewer is a local WebSocket, so the send time is the viewer's receipt to within a millisecond.

Variants: ``play`` (``make play``'s: the human pilot answers each state at once and sends the step's answer
again whenever a command changes it, ``reanswer``; the realtime arena takes the newest before its tick,
``realtime_newest_wins``) and ``immediate`` (it answers at once and only once, and the arena keeps the first
answer, so a command counts only at the step after the next). Printed per variant: median and p99 latency in ms and in steps, the share of commands applied at
the first step that came after them (latency under one step), and adv1's defaulted steps (EpisodeResult).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))

from support.foxglove_client import FoxgloveClient  # noqa: E402
from support.ros_procs import RosProcesses, ros_context, wait_for  # noqa: E402

NS = "/bench_play"


def run_variant(name: str, reanswer: bool, speed: float, episodes: int, seed: int) -> dict[str, float]:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from uav_duel_msgs.msg import ArenaState, EpisodeResult
    from uav_duel_sim import auth
    from uav_duel_sim.core.params import ArenaParams, uav_names

    p = ArenaParams()
    step_s = p.dt / speed
    names = uav_names(p.n_red, p.n_blue)
    with tempfile.TemporaryDirectory(prefix="bench_play-") as tmp:
        tmp_path = Path(tmp)
        labels = [auth.action_label(NS, u) for u in names] + [auth.state_label(NS, u) for u in names]
        rings = auth.make_run_keys(
            tmp_path / "keys",
            {
                "arena": auth.KeyNeeds([*labels, auth.feed_label(NS)], verify=True),
                "adv1": auth.KeyNeeds(
                    [auth.action_label(NS, "adv1"), auth.state_label(NS, "adv1")], verify=True
                ),
            },
        )
        ros = RosProcesses(tmp_path)
        try:
            ros.run(
                "uav_duel_sim", "arena", "--ros-args", "-r", f"__ns:={NS}", "-p", "mode:=realtime",
                "-p", f"realtime_speed:={speed}", "-p", "red_pilot:=scripted", "-p", "blue_pilot:=scripted",
                "-p", "pilot.adv1:=agent", "-p", f"episodes:={episodes}", "-p", "start_min_subscribers:=2",
                "-p", f"realtime_newest_wins:={str(reanswer).lower()}",
                "-p", f"seed:={seed}", name="arena", env={auth.KEYRING_ENV: str(rings["arena"])},
            )  # fmt: skip
            ros.run(
                "uav_duel_agents", "agent", "--ros-args", "-r", f"__ns:={NS}", "-p", "uav:=adv1",
                "-p", "policy:=human",
                "-p", f"reanswer:={str(reanswer).lower()}",
                name="human", env={auth.KEYRING_ENV: str(rings["adv1"])},
            )  # fmt: skip
            viewer = ros.run(
                "uav_duel_sim", "viewer", "--ros-args", "-p", "port:=0", "-p", f"arena_namespaces:=['{NS}']",
                "-p", "command_uavs:=['adv1']", "-p", "scene_rate_hz:=0.0",
            )  # fmt: skip
            port: list[str] = []

            def serving() -> bool:
                port[:] = re.findall(r"serving on ws://127\.0\.0\.1:(\d+)", viewer.output())
                return bool(port)

            wait_for(serving, 120, "the viewer")
            with ros_context(ros.domain_id) as ctx:
                node = rclpy.create_node("bench_play", context=ctx)
                arrivals: dict[tuple[int, int], tuple[float, float]] = {}  # (ep, step) -> (t, adv1 yaw)
                results: list[EpisodeResult] = []
                qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
                node.create_subscription(
                    ArenaState,
                    f"{NS}/arena/state",
                    lambda m: arrivals.__setitem__(
                        (m.episode, m.step), (time.monotonic(), m.uavs[0].pose.theta)
                    ),
                    qos,
                )
                node.create_subscription(EpisodeResult, f"{NS}/episode_result", results.append, qos)
                ex = SingleThreadedExecutor(context=ctx)
                ex.add_node(node)
                client = FoxgloveClient(f"ws://127.0.0.1:{port[0]}")
                client.advertise(1, f"{NS}/uav/adv1/cmd_vel", "geometry_msgs/msg/Twist")
                rng = random.Random(seed)
                sent: list[tuple[float, float]] = []  # (send time, turn sign)
                sign, next_send = 1.0, 0.0
                deadline = time.monotonic() + episodes * p.t_max * step_s + 120
                while len(results) < episodes and time.monotonic() < deadline:
                    now = time.monotonic()
                    if arrivals and now >= next_send:
                        # every command is repeated every 50 ms until the next one (a Teleop panel's stream)
                        if not sent or now - sent[-1][0] >= rng.uniform(2.0, 3.0) * step_s:
                            sign = -sign
                            sent.append((time.monotonic(), sign))
                        client.publish(1, json.dumps({"angular": {"z": sign}}).encode())
                        next_send = now + 0.05
                    ex.spin_once(timeout_sec=0.002)
                    client.pump(0.0005)
                client.close()
                ex.shutdown()
                node.destroy_node()
        finally:
            ros.stop_all()
    # the first state after each command in which adv1 turned its way
    steps = sorted(arrivals.items())
    turns = []  # (arrival, sign of the yaw change into this state)
    for (key, (t, yaw)), (pkey, (_, pyaw)) in zip(steps[1:], steps[:-1], strict=True):
        if key[0] == pkey[0] and key[1] == pkey[1] + 1:
            d = math.remainder(yaw - pyaw, 2 * math.pi)
            turns.append((t, math.copysign(1.0, d) if abs(d) > 1e-9 else 0.0))
    lat = []
    for i, (ts, s) in enumerate(sent):
        # a turn of this command's sign before the command after next (the same sign again) is this one's
        until = sent[i + 2][0] if i + 2 < len(sent) else math.inf
        hit = next((t for t, d in turns if t > ts and d == s), None)
        if hit is not None and hit < until:
            lat.append(hit - ts)
    lat_a = np.array(lat)
    defaulted = sum(int(r.defaulted_actions[0]) for r in results)
    return {
        "variant": name,
        "step_ms": step_s * 1e3,
        "commands": len(sent),
        "timed": len(lat),
        "median_ms": float(np.median(lat_a) * 1e3) if lat else math.nan,
        "p99_ms": float(np.percentile(lat_a, 99) * 1e3) if lat else math.nan,
        "max_ms": float(lat_a.max() * 1e3) if lat else math.nan,
        "next_step_share": float(np.mean(lat_a < step_s)) if lat else math.nan,
        "episodes": len(results),
        "adv1_defaulted": defaulted,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--speed", type=float, default=0.5, help="realtime_speed (make play's default 0.5)")
    ap.add_argument("--episodes", type=int, default=2, help="episodes per variant (100 steps each)")
    ap.add_argument("--variants", default="play,immediate")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    variants = {"play": True, "immediate": False}  # reanswer (and the arena's realtime_newest_wins)
    print(f"load average at start: {os.getloadavg()[0]:.1f}", flush=True)
    for v in args.variants.split(","):
        r = run_variant(v, variants[v], args.speed, args.episodes, args.seed)
        print(
            f"{v:>9} (reanswer {variants[v]}, step {r['step_ms']:.0f} ms): "
            f"{r['timed']}/{r['commands']} commands timed: median {r['median_ms']:.0f} ms "
            f"({r['median_ms'] / r['step_ms']:.2f} steps), p99 {r['p99_ms']:.0f} ms "
            f"({r['p99_ms'] / r['step_ms']:.2f} steps), max {r['max_ms']:.0f} ms; applied at the next step: "
            f"{100 * r['next_step_share']:.0f}%; adv1 defaulted steps {r['adv1_defaulted']} in {r['episodes']} "
            f"episodes",
            flush=True,
        )
    print(f"load average at end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
