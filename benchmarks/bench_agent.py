"""Agent per-step cost: prints figures (no assertions). Noisy on a shared machine: compare runs, not absolutes.

    python benchmarks/bench_agent.py [--steps N]

1. in-process: the agent's state callback (observation + policy + UavAction publish, no subscriber), per
   policy, on serialized bytes (the default raw subscription) and on a typed message (to which rclpy's own
   deserialization must be added), and the parts (deserialization, decoder, observe, forward pass);
2. over DDS: the round trip state -> action between this process and an agent process (one step at a time,
   as in lockstep), with the agent's own act latency from its NodeStatus counters.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "tests" / "agents"))


def per_call_us(fn, n: int) -> float:
    for _ in range(min(200, n)):
        fn()
    t = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t) / n * 1e6


def in_process(steps: int) -> None:
    from agent_harness import NAMES, state_msg
    from rclpy.parameter import Parameter
    from rclpy.serialization import deserialize_message, serialize_message

    from support.ros_procs import ros_context
    from uav_duel_agents import weights as wmod
    from uav_duel_agents.agent_node import AgentNode, observe
    from uav_duel_agents.policy_file import NumpyActor
    from uav_duel_msgs.msg import ArenaState
    from uav_duel_sim.cdr import ArenaStateDecoder
    from uav_duel_sim.core.observation import observation_index

    msgs = [state_msg(1, k % 100) for k in range(100)]
    raw = [serialize_message(m) for m in msgs]
    dec = ArenaStateDecoder(NAMES)
    deser_us = per_call_us(lambda: deserialize_message(raw[3], ArenaState), steps // 4)
    print(f"rclpy deserialize ArenaState (3v3):      {deser_us:7.1f} us")
    print(
        f"ArenaStateDecoder.decode (3v3):          {per_call_us(lambda: dec.decode(raw[3], np.zeros((6, 4))), steps):7.1f} us"
    )
    packed, table, out = np.zeros((6, 4)), observation_index(3, 3, 4)[0:1], np.zeros((1, 14), np.float32)
    print(
        f"observe (pack_state_into + gather):      {per_call_us(lambda: observe(msgs[3], NAMES, packed, table, out), steps):7.1f} us"
    )
    rng = np.random.default_rng(0)
    t = {
        "fc0.weight": rng.normal(size=(64, 14)).astype(np.float32),
        "fc0.bias": np.zeros(64, np.float32),
        "fc1.weight": rng.normal(size=(64, 64)).astype(np.float32),
        "fc1.bias": np.zeros(64, np.float32),
        "fc2.weight": rng.normal(size=(6, 64)).astype(np.float32),
        "fc2.bias": np.zeros(6, np.float32),
    }
    actor = NumpyActor(t)
    print(
        f"NumpyActor.greedy (14-64-64-6):          {per_call_us(lambda: actor.greedy(out[0]), steps):7.1f} us"
    )
    print(
        f"NumpyActor.sample (tau 1.0):             {per_call_us(lambda: actor.sample(out[0], 1.0, rng), steps):7.1f} us"
    )
    with ros_context(201) as ctx:
        for policy, extra in (
            ("idle", []),
            ("random", []),
            ("scripted", []),
            ("actor", []),
            ("actor", [Parameter("explore", value=True)]),
        ):
            node = AgentNode(
                "bench_agent",
                context=ctx,
                parameter_overrides=[
                    Parameter("uav", value="adv1"),
                    Parameter("policy", value=policy),
                    *extra,
                ],
            )
            if policy == "actor":
                node._on_weights(wmod.weights_to_msg("adv1", 1, "maddpg", t))
            k = iter(range(10**9))
            us = per_call_us(lambda node=node, k=k: node._on_state(msgs[next(k) % 100]), steps)
            k = iter(range(10**9))
            raw_us = per_call_us(lambda node=node, k=k: node._on_state_raw(raw[next(k) % 100]), steps)
            label = policy + (" explore" if extra else "")
            print(
                f"AgentNode {label:17s} per state: raw bytes {raw_us:7.1f} us | typed message {us:7.1f} us"
                f" + rclpy deserialization = {us + deser_us:7.1f} us"
            )
            node.destroy_node()


def over_dds(steps: int) -> None:
    from agent_harness import Probe

    from support.ros_procs import RosProcesses, ros_context

    ros = RosProcesses(Path("/tmp"), domain_id=202)
    try:
        for policy in ("scripted", "actor"):
            ros.run("uav_duel_agents", "agent", "--ros-args", "-p", "uav:=adv1", "-p", f"policy:={policy}",
                    "-p", "status_period:=0.2", name=f"bench_{policy}")  # fmt: skip
            with ros_context(ros.domain_id) as ctx:
                probe = Probe(ctx, ["adv1"])
                if policy == "actor":
                    from agent_harness import biased_tensors

                    from uav_duel_agents import weights as wmod

                    probe.weights_pubs["adv1"].publish(
                        wmod.weights_to_msg("adv1", 1, "maddpg", biased_tensors(3, 64))
                    )
                    probe.spin_until(
                        lambda probe=probe: probe.counters("adv1").get("weights_accepted") == 1, 30, "weights"
                    )
                probe.step("adv1", 1, 0)
                base = dict(probe.counters("adv1"))
                t = time.perf_counter()
                for k in range(1, steps + 1):
                    probe.step("adv1", 1 + k // 99, k % 99)
                rtt = (time.perf_counter() - t) / steps * 1e6
                probe.spin_until(
                    lambda probe=probe: probe.counters("adv1").get("actions_sent", 0) >= steps + 1,
                    10,
                    "status",
                )
                c = probe.counters("adv1")
                n = c["actions_sent"] - base.get("actions_sent", 0)
                act = (c["act_ns_total"] - base.get("act_ns_total", 0)) / max(1, n) / 1e3
                print(
                    f"DDS round trip state->action ({policy:8s}): {rtt:7.1f} us/step; agent act {act:6.1f} us mean, {c['act_ns_max'] / 1e3:.0f} us max"
                )
                probe.close()
            ros.stop_all()
            ros.procs.clear()
    finally:
        ros.stop_all()


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--steps", type=int, default=2000)
    args = parser.parse_args()
    print(
        f"host: {os.cpu_count()} cores; {subprocess.run(['uname', '-m'], capture_output=True, text=True).stdout.strip()}"
    )
    in_process(args.steps)
    over_dds(min(args.steps, 1000))


if __name__ == "__main__":
    main()
