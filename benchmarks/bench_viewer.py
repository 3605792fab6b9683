"""What the viewer costs the lockstep: arena + six agent processes, without and with a viewer (docs/viewer.md).

Variants, run in turn in the same run (rounds interleave them, so a change in the machine's load hits all):
  none     the lockstep alone
  idle     a viewer serving the arena, no client connected (it holds no DDS reader then)
  watched  a viewer and a Foxglove client (a separate process) subscribed to the scene, the arena state
           and the learner progress: the viewer reads every state, draws at scene_rate_hz and forwards
           the state at topic_rate_hz
  raw      (not run by default) a client on the raw arena state only: the viewer takes every state and
           forwards at topic_rate_hz but decodes none (what receiving every state costs by itself)

    python benchmarks/bench_viewer.py                    # 2 rounds x 3 variants x 20 episodes
    python benchmarks/bench_viewer.py --rounds 3 --episodes 30 --agent support
    python benchmarks/bench_viewer.py --n-envs 16 --episodes 5   # a batched arena (ArenaStateBatch)

With ``--n-envs N`` the arena node steps N arenas and publishes ArenaStateBatch (the six agents answer
with ActionBatch); the client watches the batched state, and the viewer draws arena ``--arena-index``.

Prints bench_lockstep's line per run (steps/s, latency, CPU per step of every process, the viewer's and
the client's too), then the mean steps/s per variant and its change against `none`. Not a test: figures.
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_lockstep import REPO, exe, run_variant

CLIENT = REPO / "tests" / "support" / "foxglove_client.py"
VARIANTS = ("none", "idle", "watched")
CLIENT_VARIANTS = ("watched", "raw")


def client_topics(variant: str, ns: str, n_envs: int = 1) -> list[str]:
    from uav_duel_sim import ros_topics

    topic = ros_topics.ARENA_STATE_BATCH_TOPIC if n_envs > 1 else ros_topics.ARENA_STATE_TOPIC
    state = ros_topics.arena_topic(ns, topic)
    if variant == "raw":
        return [state]
    return [ros_topics.arena_topic(ns, ros_topics.SCENE_TOPIC), state, ros_topics.learner_progress_topic()]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def viewer_side(variant: str, args: argparse.Namespace):  # type: ignore[no-untyped-def]
    """The side processes of a variant, for bench_lockstep.run_variant."""

    def start(env: dict[str, str], ns: str) -> dict[str, subprocess.Popen[bytes]]:
        if variant == "none":
            return {}
        port = free_port()
        argv = [exe("uav_duel_sim", "viewer"), "--ros-args", "-p", f"port:={port}"]
        argv += ["-p", f"arena_namespaces:=['{ns}']", "-p", f"scene_rate_hz:={args.scene_rate_hz}"]
        argv += ["-p", f"topic_rate_hz:={args.topic_rate_hz}", "-p", f"arena_index:={args.arena_index}"]
        log = open(f"/tmp/bench_viewer_{variant}.log", "wb")  # noqa: SIM115 - lives as long as the process
        procs = {"viewer": subprocess.Popen(argv, env=env, stdout=log, stderr=subprocess.STDOUT)}
        if variant in CLIENT_VARIANTS:
            topics = client_topics(variant, ns, args.n_envs)
            clog = open("/tmp/bench_viewer_client.log", "wb")  # noqa: SIM115
            procs["client"] = subprocess.Popen(
                [sys.executable, str(CLIENT), f"ws://127.0.0.1:{port}", *topics],
                env=env,
                stdout=clog,
                stderr=subprocess.STDOUT,
            )
        return procs

    return start


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=2, help="times each variant runs (interleaved)")
    ap.add_argument("--episodes", type=int, default=20, help="episodes per run (the first is warm-up)")
    ap.add_argument("--variants", default=",".join(VARIANTS), help="comma list of none, idle, watched, raw")
    ap.add_argument("--scene-rate-hz", type=float, default=20.0)
    ap.add_argument("--topic-rate-hz", type=float, default=20.0)
    ap.add_argument("--red-policy", default="scripted")
    ap.add_argument("--blue-policy", default="random")
    ap.add_argument("--agent", default="real", choices=("real", "support"))
    ap.add_argument(
        "--n-envs", type=int, default=1, help="arenas of the arena node (N > 1: batched messages)"
    )
    ap.add_argument("--arena-index", type=int, default=0, help="the arena the viewer draws")
    ap.add_argument("--timeout", type=float, default=300.0, help="seconds per run at most")
    args = ap.parse_args()
    variants = args.variants.split(",")
    print(
        f"viewer benchmark: arena of N = {args.n_envs} + 6 {args.agent} agents (red {args.red_policy}, "
        f"blue {args.blue_policy}), "
        f"{args.episodes} episodes per run, {args.rounds} rounds of {', '.join(variants)}; scene "
        f"{args.scene_rate_hz:g} Hz, topics {args.topic_rate_hz:g} Hz; {os.cpu_count()} CPUs, "
        f"load {os.getloadavg()[0]:.1f} at the start"
    )
    rates: dict[str, list[float]] = {v: [] for v in variants}
    k = 0
    for r in range(args.rounds):
        for v in variants:
            res = run_variant(
                f"{v} (round {r + 1})", [], args, 90 + (os.getpid() + k) % 10, viewer_side(v, args)
            )
            rates[v].append(res["steps_per_s"])
            k += 1
    base = np.mean(rates["none"]) if rates.get("none") else float("nan")
    print(f"load {os.getloadavg()[0]:.1f} at the end")
    for v, xs in rates.items():
        change = (np.mean(xs) / base - 1) * 100 if v != "none" else 0.0
        runs = ", ".join(f"{x:.0f}" for x in xs)
        print(f"{v:>8}: {np.mean(xs):6.0f} steps/s mean ({runs}); {change:+.1f}% against none")


if __name__ == "__main__":
    main()
