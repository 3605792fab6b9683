"""Lockstep rate over DDS: the arena node and six separate agent processes flying a fixed policy.

Prints steps/s, the per-step latency (p50 / p99 / max: from one state to the next, i.e. state out ->
six actions in -> step -> next state out) and each process's CPU per step. Not a test: figures only.

    python benchmarks/bench_lockstep.py                  # 3v3, red scripted, blue random, 20 episodes
    python benchmarks/bench_lockstep.py --episodes 50 --agent support   # the minimal agent of tests/support

The latency is measured by this process from the arrival times of the arena's `clock` messages (tiny,
cheap to receive): the clock value tells the step, so a lost best-effort sample only removes a sample.
The first episode is a warm-up and is not measured.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
INSTALL = REPO / "ros2_ws" / "install"
SUPPORT_AGENT = REPO / "tests" / "support" / "lockstep_agent.py"
# Per-UAV topics and markers cost nothing while nobody subscribes (the arena checks), so the variants
# differ only when a recorder or a visualiser listens.
VARIANTS = {
    "default": [],
    "no-uav-topics": ["-p", "publish_uav_topics:=false"],
}


def exe(pkg: str, name: str) -> str:
    path = INSTALL / pkg / "lib" / pkg / name
    if not path.exists():
        sys.exit(f"{path} is missing: run `bash setup/setup.sh` first")
    return str(path)


def cpu_seconds(pid: int) -> float:
    """utime + stime of a process (and of nothing else), in seconds."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except FileNotFoundError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def python_child(pid: int) -> int:
    """The interpreter that does the work (the wheels' bootstrap may re-exec in a child)."""
    try:
        kids = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    except FileNotFoundError:
        return pid
    return python_child(int(kids[0])) if kids else pid


# Processes to run beside the arena and the agents (e.g. a viewer): (env, arena namespace) -> name -> Popen.
SideProcs = Callable[[dict[str, str], str], dict[str, "subprocess.Popen[bytes]"]]


def run_variant(
    label: str, extra: list[str], args: argparse.Namespace, domain: int, side: SideProcs | None = None
) -> dict[str, float]:
    import rclpy
    import rclpy.experimental
    from rclpy.context import Context
    from rosgraph_msgs.msg import Clock

    from uav_duel_sim import ros_io
    from uav_duel_sim.core.params import ArenaParams

    p = ArenaParams()
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    ns = f"/bench{domain}"
    procs: dict[str, subprocess.Popen[bytes]] = {}
    logs = {}
    for k, uav in enumerate(p.names):
        policy = args.red_policy if k < p.n_red else args.blue_policy
        if args.agent == "real":
            argv = [exe("uav_duel_agents", "agent"), "--ros-args", "-r", f"__ns:={ns}"]
            argv += ["-p", f"uav:={uav}", "-p", f"policy:={policy}", "-p", f"seed:={k + 1}"]
        else:
            argv = [sys.executable, str(SUPPORT_AGENT), uav, "--pilot", policy, "--seed", str(k + 1)]
            argv += ["--ros-args", "-r", f"__ns:={ns}"]
        logs[uav] = open(f"/tmp/bench_lockstep_{uav}.log", "wb")  # noqa: SIM115
        procs[uav] = subprocess.Popen(argv, env=env, stdout=logs[uav], stderr=subprocess.STDOUT)

    if side is not None:
        procs.update(side(env, ns))
    arrivals: list[tuple[int, float]] = []
    dt_ns = round(p.dt * 1e9)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("bench_lockstep", context=ctx)
    node.create_subscription(
        Clock,
        f"{ns}/{ros_io.CLOCK_TOPIC}",
        lambda m: arrivals.append(
            ((m.clock.sec * 1_000_000_000 + m.clock.nanosec + dt_ns // 2) // dt_ns, time.perf_counter())
        ),
        ros_io.CLOCK_QOS,
    )
    executor = rclpy.experimental.EventsExecutor(context=ctx)
    executor.add_node(node)
    argv = [exe("uav_duel_sim", "arena"), "--ros-args", "-r", f"__ns:={ns}"]
    argv += ["-p", f"episodes:={args.episodes}", "-p", "action_timeout_s:=2.0", *extra]
    logs["arena"] = open("/tmp/bench_lockstep_arena.log", "wb")  # noqa: SIM115
    procs["arena"] = subprocess.Popen(argv, env=env, stdout=logs["arena"], stderr=subprocess.STDOUT)

    per_ep = p.t_max + 1  # clock ticks per episode: steps 0..t_max
    cpu_pids: dict[str, int] = {}
    first: tuple[tuple[int, float], dict[str, float]] | None = None  # (clock tick, CPU) at the window start
    last = first
    next_sample = 0.0
    deadline = time.monotonic() + args.timeout
    try:
        while procs["arena"].poll() is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
            now = time.monotonic()
            if arrivals and arrivals[-1][0] >= per_ep and now >= next_sample:  # past the warm-up episode
                next_sample = now + 0.2
                cpu_pids = cpu_pids or {n: python_child(pr.pid) for n, pr in procs.items()}
                tick = arrivals[-1]
                snap = {n: cpu_seconds(pid) for n, pid in cpu_pids.items()}
                if procs["arena"].poll() is None and not any(np.isnan(v) for v in snap.values()):
                    last = (tick, snap)
                    first = first or last
        for _ in range(10):
            executor.spin_once(timeout_sec=0.02)
    finally:
        rc = procs["arena"].wait(30) if procs["arena"].poll() is None else procs["arena"].returncode
        for name, pr in procs.items():
            if name != "arena" and pr.poll() is None:
                pr.send_signal(signal.SIGINT)
        for pr in procs.values():
            try:
                pr.wait(10)
            except subprocess.TimeoutExpired:
                pr.kill()
        node.destroy_node()
        ctx.try_shutdown()
        for fh in logs.values():
            fh.close()
    if rc != 0 or first is None or last is None or last[0][0] <= first[0][0]:
        sys.exit(f"{label}: the arena exited {rc} or ran too briefly; see /tmp/bench_lockstep_*.log")

    ticks = dict(arrivals)
    (t_first, cpu0), (t_last, cpu1) = first, last
    # Steps in the window: clock ticks that are a step (not an episode's step 0 published by a reset).
    window = [k for k in ticks if t_first[0] < k <= t_last[0]]
    n_steps = sum(1 for k in window if k % per_ep != 0)
    wall = t_last[1] - t_first[1]
    every = [k for k in ticks if k > t_first[0] and k % per_ep != 0 and k - 1 in ticks]
    lat = np.array([ticks[k] - ticks[k - 1] for k in every])
    cpu = {n: (cpu1[n] - cpu0[n]) / n_steps * 1e6 for n in procs}
    agents_us = sum(v for n, v in cpu.items() if n in p.names)
    beside = "".join(f", {n} {v:.0f} us" for n, v in cpu.items() if n != "arena" and n not in p.names)
    print(
        f"{label:>26}: {n_steps / wall:7.0f} steps/s over {n_steps} steps | latency p50 {np.percentile(lat, 50) * 1e3:.2f}"
        f" ms, p99 {np.percentile(lat, 99) * 1e3:.2f} ms, max {lat.max() * 1e3:.1f} ms ({len(lat)} samples) |"
        f" CPU/step: arena {cpu['arena']:.0f} us, agents {agents_us:.0f} us in all{beside}"
    )
    return {
        "steps_per_s": n_steps / wall,
        "p50": float(np.percentile(lat, 50)),
        "p99": float(np.percentile(lat, 99)),
        **{f"cpu_us:{n}": v for n, v in cpu.items()},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=20, help="episodes per variant (the first is warm-up)")
    ap.add_argument(
        "--variants", default="default,no-uav-topics", help=f"comma list of {', '.join(VARIANTS)}"
    )
    ap.add_argument("--red-policy", default="scripted", help="agent policy of the red UAVs")
    ap.add_argument("--blue-policy", default="random", help="agent policy of the blue UAVs")
    ap.add_argument(
        "--agent",
        default="real",
        choices=("real", "support"),
        help="real: uav_duel_agents' agent node; support: tests/support/lockstep_agent.py (minimal)",
    )
    ap.add_argument("--timeout", type=float, default=300.0, help="seconds per variant at most")
    args = ap.parse_args()
    print(
        f"lockstep benchmark: arena + 6 {args.agent} agent processes (red {args.red_policy}, blue {args.blue_policy}), "
        f"{args.episodes} episodes x 100 steps per variant, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}"
    )
    for k, label in enumerate(args.variants.split(",")):
        run_variant(label, VARIANTS[label], args, domain=90 + (os.getpid() + k) % 10)


if __name__ == "__main__":
    main()
