"""Learner node throughput while a real arena runs: prints figures (no assertions). Noisy on a shared machine.

    python benchmarks/bench_learner_node.py [--algo cm-maddpg] [--seconds 60] [--agents red|all]
        [--ratio 0.25] [--batch 1024] [--warmup 2000] [--torch-threads 1]

Starts `ros2 run uav_duel_sim arena` (lockstep), the agent nodes (`--agents red`: the three red actors with
live weights and exploration, blue flown by the arena's random pilot; `all`: blue as three random agent
nodes too) and `ros2 run uav_duel_learner learner` with the default LearnerConfig of the algorithm except
for the flags given, on a fresh ROS domain. After warm-up it measures over `--seconds`: arena steps/s
(transitions stored per second), learner updates/s, mean update time in the node, the update backlog,
updates written off, and batch loss. Compare with the in-process update cost of the learner benchmarks.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "tests" / "learner_node"))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--algo", default="cm-maddpg")
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--agents", choices=("red", "all"), default="red")
    ap.add_argument("--ratio", type=float, default=0.25, help="updates_per_step")
    ap.add_argument("--batch", type=int, default=1024)
    ap.add_argument("--warmup", type=int, default=2000)
    ap.add_argument("--torch-threads", type=int, default=1)
    ap.add_argument("--backlog", type=int, default=1000, help="max_update_backlog")
    args = ap.parse_args()

    from learner_probe import LearnerProbe

    from support.ros_procs import RosProcesses, ros_context

    tmp = Path(tempfile.mkdtemp(prefix="bench_learner_node."))
    cfg = tmp / "learner.yaml"
    cfg.write_text(yaml.safe_dump({"algo": args.algo, "learner": {
        "batch_size": args.batch, "warmup_steps": args.warmup, "updates_per_step": args.ratio}}))  # fmt: skip
    ros = RosProcesses(tmp)
    os.environ["UAV_DUEL_INSECURE"] = "1"  # no keys here: the nodes' require_auth defaults to false
    try:
        ros.run("uav_duel_learner", "learner", "--ros-args", "-p", f"config_file:={cfg}",
                "-p", "arena_namespaces:=['/arena1']", "-p", f"torch_threads:={args.torch_threads}",
                "-p", f"max_update_backlog:={args.backlog}", "-p", "status_period:=0.5")  # fmt: skip
        red = ["adv1", "adv2", "adv3"]
        blue = ["agt1", "agt2", "agt3"] if args.agents == "all" else []
        for u in red:
            ros.run("uav_duel_agents", "agent", "--ros-args", "-r", "__ns:=/arena1", "-p", f"uav:={u}",
                    "-p", "policy:=actor", "-p", "explore:=true", name=f"agent_{u}")  # fmt: skip
        for u in blue:
            ros.run("uav_duel_agents", "agent", "--ros-args", "-r", "__ns:=/arena1", "-p", f"uav:={u}",
                    "-p", "policy:=random", name=f"agent_{u}")  # fmt: skip
        arena_args = ["-p", "markers_rate_hz:=0.0"] + ([] if blue else ["-p", "blue_pilot:=random"])
        ros.run("uav_duel_sim", "arena", "--ros-args", "-r", "__ns:=/arena1", *arena_args)
        with ros_context(ros.domain_id) as ctx:
            probe = LearnerProbe(ctx)
            print(f"{args.algo}, batch {args.batch}, ratio {args.ratio}, agents {args.agents}, "
                  f"torch_threads {args.torch_threads}: waiting for warm-up ({args.warmup} transitions) ...")  # fmt: skip
            probe.spin_until(lambda: probe.counters.get("updates", 0) > 0, 300, "the first update")
            probe.spin(2.0)
            c0, t0 = dict(probe.counters), time.monotonic()
            probe.spin(args.seconds)
            c1, t1 = dict(probe.counters), time.monotonic()
            probe.close()
        dt = t1 - t0
        steps = c1["transitions_accepted"] - c0["transitions_accepted"]
        ups = c1["updates"] - c0["updates"]
        mean_ms = (c1["update_ns_total"] - c0["update_ns_total"]) / max(ups, 1) / 1e6
        cpu_ms = (c1["update_cpu_ns_total"] - c0["update_cpu_ns_total"]) / max(ups, 1) / 1e6
        print(f"window {dt:.1f} s:")
        print(f"  arena transitions stored  {steps / dt:8.1f} /s")
        print(
            f"  learner updates           {ups / dt:8.1f} /s  (wanted {args.ratio * steps / dt:.1f} /s at the ratio)"
        )
        print(
            f"  update time in the node   {mean_ms:8.1f} ms wall mean ({cpu_ms:.1f} ms CPU of the worker thread), "
            f"{c1['update_ns_max'] / 1e6:.1f} ms max"
        )
        print(f"  backlog at end            {c1['update_backlog']:8d} updates, "
              f"{c1['updates_skipped'] - c0['updates_skipped']} written off in the window")  # fmt: skip
        print(f"  batches lost / rejected   {c1['batches_lost']} / {c1['batches_rejected']}, "
              f"weights version {c1['policy_version']}, episodes {c1['episodes']}")  # fmt: skip
    finally:
        ros.stop_all()
    return 0


if __name__ == "__main__":
    sys.exit(main())
