"""The floor under the lockstep rate: the same messages, no arena and no policy.

    python benchmarks/lockstep_floor.py hub --steps 2000 --peers 6    # prints steps/s and CPU per step
    python benchmarks/lockstep_floor.py peer adv1                      # one per UAV (started by the hub)

The hub publishes one prebuilt ArenaState per step (only `step` changes) and waits for one UavAction from
each peer; a peer answers each state with a prebuilt UavAction. Everything else the arena node and the
agents do per step is absent, so `bench_lockstep.py`'s figures can be read against this one, measured in
the same conditions (the machine is shared: run them back to back).
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import rclpy
import rclpy.experimental
from rclpy.signals import SignalHandlerOptions

from uav_duel_msgs.msg import ArenaState, UavAction
from uav_duel_sim import convert, ros_topics
from uav_duel_sim.core.params import uav_names


def peer(name: str) -> None:
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop: list[int] = []
    signal.signal(signal.SIGINT, lambda s, _f: stop.append(s))
    node = rclpy.create_node(f"floor_{name}")
    pub = node.create_publisher(UavAction, ros_topics.ACTIONS_TOPIC, ros_topics.ACTION_QOS)
    answer = UavAction(name=name)

    def on_state(msg: ArenaState) -> None:
        answer.episode, answer.step = msg.episode, msg.step
        pub.publish(answer)

    node.create_subscription(ArenaState, ros_topics.ARENA_STATE_TOPIC, on_state, ros_topics.STATE_QOS)
    node.create_timer(0.1, lambda: None)
    ex = rclpy.experimental.EventsExecutor(context=node.context)
    ex.add_node(node)
    c0 = time.process_time()
    while not stop:
        ex.spin_once(timeout_sec=0.1)
    print(f"cpu {time.process_time() - c0}", flush=True)  # includes the idle start-up wait: ~1 ms
    rclpy.try_shutdown()


def hub(n_steps: int, n_peers: int) -> None:
    names = uav_names(3, 3)[:n_peers]
    procs = [
        subprocess.Popen([sys.executable, __file__, "peer", nm], stdout=subprocess.PIPE, text=True)
        for nm in names
    ]
    rclpy.init()
    node = rclpy.create_node("floor_hub")
    pub = node.create_publisher(ArenaState, ros_topics.ARENA_STATE_TOPIC, ros_topics.STATE_QOS)
    a = len(uav_names(3, 3))
    z = np.zeros(a)
    state = convert.make_state_msgs(
        uav_names(3, 3), 3, 100, 0, 0, convert.sim_time(0, 0.1), np.zeros((a, 2)), z, z, z, z, z, z
    )
    got = [0]
    times: list[float] = []

    def on_action(msg: UavAction) -> None:
        if msg.step != state.step:
            return
        got[0] += 1
        if got[0] == n_peers:
            got[0] = 0
            times.append(time.perf_counter())
            state.step += 1
            pub.publish(state)

    node.create_subscription(UavAction, ros_topics.ACTIONS_TOPIC, on_action, ros_topics.ACTION_QOS)
    ex = rclpy.experimental.EventsExecutor(context=node.context)
    ex.add_node(node)
    deadline = time.monotonic() + 60
    while pub.get_subscription_count() < n_peers and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
    time.sleep(1.0)  # let the peers' publishers match too
    cpu0 = time.process_time()
    pub.publish(state)
    while len(times) < n_steps and time.monotonic() < deadline + 120:
        ex.spin_once(timeout_sec=0.5)
        if not times and time.monotonic() > deadline:
            pub.publish(state)  # a lost first state
    cpu = time.process_time() - cpu0
    for p in procs:
        p.send_signal(signal.SIGINT)
    peer_cpu = sum(float(p.communicate(timeout=10)[0].split()[-1]) for p in procs)
    lat = np.diff(times)
    print(
        f"floor ({n_peers} peer processes, ArenaState out / UavAction in, EventsExecutor): "
        f"{(len(times) - 1) / (times[-1] - times[0]):.0f} steps/s, p50 {np.percentile(lat, 50) * 1e3:.2f} ms, "
        f"p99 {np.percentile(lat, 99) * 1e3:.2f} ms | CPU/step: hub {cpu / len(times) * 1e6:.0f} us, "
        f"peers {peer_cpu / len(times) * 1e6:.0f} us in all "
        f"({os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f})"
    )
    rclpy.try_shutdown()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("role", choices=("hub", "peer"))
    ap.add_argument("name", nargs="?", default="")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--peers", type=int, default=6)
    args = ap.parse_args()
    if args.role == "peer":
        peer(args.name)
    else:
        os.environ.setdefault("ROS_DOMAIN_ID", str(80 + os.getpid() % 10))
        hub(args.steps, args.peers)


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    main()
