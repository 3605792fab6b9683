"""Load and soak: several arenas with their six agents each, feeding one learner, for a long time.

    python benchmarks/soak.py                          # 2 arenas, 10 minutes, a sample every 30 s
    nice -n 10 python benchmarks/soak.py --arenas 3 --duration 600 --json soak.json

Not a test (too long for the suite; tests/faults/test_fault_soak_smoke.py runs it for 20 s). Prints, per
sample: every arena's step rate over the interval, the RSS of every process; at the end:

- step rate per arena: mean, min, max, coefficient of variation and the slope of a least-squares line
  (steps/s per minute: a stable run has a slope near 0);
- memory: each process's RSS at the start and end of the measured part and its least-squares slope in
  MB per minute after a warm-up (a leak shows as a steady positive slope);
- delivery of the reliable transition batches, counted at both ends from the status topics: the batches
  every arena published (its NodeStatus `transition_batches`) against what the learner received, lost
  (sequence gaps), refused; and an independent count by this script's own raw subscriptions.

The arenas are stopped first (SIGINT: each publishes its last partial batch and its final status), then
the learner's counters are read once they stop moving. The arenas start only once the learner and this
script are matched on their transitions topic (`start_min_transition_subscribers: 2`), so every batch can
and must arrive: the exit status is 1 if one did not (or a process died). Each arena runs in lockstep at
full speed (episodes of `--t-max` steps, red flying the learner's live weights with exploration, blue the
random pilot).

Keys: like the swarm runner, a fresh key set per run (uav_duel_agents.swarm.make_keys for the same
topology: actions, states and the feed tagged, the learner's weights and status signed), each process its
own keyring in ``UAV_DUEL_KEYRING``; ``--insecure`` runs without (nothing authenticated).
"""

from __future__ import annotations

import argparse
import json
import signal
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))

from support.ros_procs import Proc, RosProcesses, ros_context  # noqa: E402

NAMES = ["adv1", "adv2", "adv3", "agt1", "agt2", "agt3"]
#: The learner of the soak: the real algorithm, sized so that its updates leave CPU for the arenas.
SOAK_LEARNER = {
    "algo": "maddpg",
    "learner": {
        "batch_size": 128,
        "buffer_size": 50_000,  # full within minutes: the learner's RSS then shows leaks, not filling
        "warmup_steps": 2000,
        "updates_per_step": 0.02,
        "actor_hidden": [64, 64],
        "critic_hidden": [64, 64],
    },
}


def run_keys(spaces: list[str], directory: Path) -> dict[str, Path]:
    """This run's keyrings, process name -> file: the swarm runner's rule (key_needs) for the same topology."""
    from uav_duel_agents.swarm import make_keys, parse_swarm

    swarm = {"arenas": [{"namespace": ns[1:]} for ns in spaces], "learner": {}}
    return make_keys(parse_swarm(swarm), directory)


def rss_mb(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def slope_per_min(t: list[float], y: list[float]) -> float:
    """Least-squares slope of y over t (seconds), per minute."""
    if len(t) < 3:
        return float("nan")
    return float(np.polyfit(np.asarray(t) / 60.0, np.asarray(y), 1)[0])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--arenas", type=int, default=2)
    ap.add_argument("--duration", type=float, default=600.0, help="seconds of measured running")
    ap.add_argument("--sample", type=float, default=30.0, help="seconds between samples")
    ap.add_argument("--warmup", type=float, default=30.0, help="seconds before the first sample")
    ap.add_argument("--t-max", type=int, default=100)
    ap.add_argument("--learner-config", help="LearnerConfig / trainer YAML (default: SOAK_LEARNER)")
    ap.add_argument("--json", help="write every sample and the summary here")
    ap.add_argument("--insecure", action="store_true", help="no keys: nothing is authenticated")
    args = ap.parse_args()

    tmp = Path(tempfile.mkdtemp(prefix="uav_duel_soak."))
    cfg = Path(args.learner_config) if args.learner_config else tmp / "learner.yaml"
    if not args.learner_config:
        cfg.write_text(yaml.safe_dump(SOAK_LEARNER))
    spaces = [f"/soak{k + 1}" for k in range(args.arenas)]
    ros = RosProcesses(tmp)
    stopping = []
    signal.signal(signal.SIGTERM, lambda *_: stopping.append(1))
    procs: dict[str, Proc] = {}
    rings = {} if args.insecure else run_keys(spaces, tmp / "keys")

    def key_env(name: str) -> dict[str, str]:
        return {"UAV_DUEL_INSECURE": "1"} if args.insecure else {"UAV_DUEL_KEYRING": str(rings[name])}

    try:
        procs["learner"] = ros.run(
            "uav_duel_learner", "learner", "--ros-args", "-p", f"config_file:={cfg}",
            "-p", f"arena_namespaces:={spaces!r}", "-p", "status_period:=1.0", name="learner",
            env=key_env("learner"),
        )  # fmt: skip
        for ns in spaces:
            for k, uav in enumerate(NAMES):
                policy = ["policy:=actor", "explore:=true"] if uav.startswith("adv") else ["policy:=random"]
                extra = [x for p in policy for x in ("-p", p)]
                procs[f"{ns[1:]}/{uav}"] = ros.run(
                    "uav_duel_agents", "agent", "--ros-args", "-r", f"__ns:={ns}", "-p", f"uav:={uav}",
                    "-p", f"seed:={k + 1}", *extra, name=f"{ns[1:]}_{uav}", env=key_env(f"{ns[1:]}/{uav}"),
                )  # fmt: skip
        with ros_context(ros.domain_id) as ctx:
            import rclpy
            from rclpy.executors import SingleThreadedExecutor

            from uav_duel_msgs.msg import NodeStatus, TransitionBatch
            from uav_duel_sim import ros_topics

            node = rclpy.create_node("soak_monitor", context=ctx)
            ex = SingleThreadedExecutor(context=ctx)
            ex.add_node(node)
            status: dict[str, dict[str, int]] = {}

            def keep(topic: str):
                def cb(m: NodeStatus) -> None:
                    status[topic] = dict(
                        zip(m.counter_names, (int(v) for v in m.counter_values), strict=True)
                    )

                return cb

            learner_topic = ros_topics.learner_node_status_topic()
            node.create_subscription(NodeStatus, learner_topic, keep(learner_topic), ros_topics.STATUS_QOS)
            seen: dict[str, list[int]] = {ns: [] for ns in spaces}  # the seq numbers this script received
            for ns in spaces:
                node.create_subscription(
                    NodeStatus, f"{ns}/{ros_topics.ARENA_STATUS_TOPIC}", keep(ns), ros_topics.STATUS_QOS
                )
                node.create_subscription(
                    TransitionBatch, f"{ns}/{ros_topics.TRANSITIONS_TOPIC}",
                    lambda m, ns=ns: seen[ns].append(int(m.seq)), ros_topics.TRANSITIONS_QOS,
                )  # fmt: skip

            def spin(seconds: float) -> None:
                end = time.monotonic() + seconds
                while time.monotonic() < end and not stopping:
                    ex.spin_once(timeout_sec=0.05)

            deadline = time.monotonic() + 180
            while learner_topic not in status and time.monotonic() < deadline:
                spin(0.5)
            print(
                f"learner up ({'ok' if learner_topic in status else 'NOT HEARD'}); starting {len(spaces)} arenas"
            )
            for ns in spaces:
                procs[f"{ns[1:]}/arena"] = ros.run(
                    "uav_duel_sim", "arena", "--ros-args", "-r", f"__ns:={ns}", "-p", f"t_max:={args.t_max}",
                    "-p", "first_episode:=-1", "-p", "markers_rate_hz:=0.0", "-p", "publish_uav_topics:=false",
                    "-p", "status_period_s:=1.0", "-p", "action_timeout_s:=1.0",
                    # the learner and this script read every batch from the first one
                    "-p", "start_min_transition_subscribers:=2", "-p", "start_wait_s:=120.0", name=f"{ns[1:]}_arena",
                    env=key_env(f"{ns[1:]}/arena"),
                )  # fmt: skip
            spin(args.warmup)
            samples: list[dict] = []
            t0 = time.monotonic()
            last = {ns: status.get(ns, {}).get("steps", 0) for ns in spaces}
            t_last = t0
            print(f"{'t/s':>6} " + " ".join(f"{ns[1:] + ' st/s':>11}" for ns in spaces)
                  + "  RSS MB: learner, arenas, agents (min-max)")  # fmt: skip
            while time.monotonic() - t0 < args.duration and not stopping:
                spin(min(args.sample, args.duration - (time.monotonic() - t0)))
                now = time.monotonic()
                steps = {ns: status.get(ns, {}).get("steps", 0) for ns in spaces}
                rates = {ns: (steps[ns] - last[ns]) / (now - t_last) for ns in spaces}
                rss = {name: rss_mb(p.pid) for name, p in procs.items()}
                dead = [name for name, p in procs.items() if not p.alive()]
                samples.append({"t": now - t0, "rates": rates, "rss": rss, "dead": dead})
                agents = [v for k, v in rss.items() if "/a" in k and not k.endswith("arena") and v]
                arenas = [v for k, v in rss.items() if k.endswith("arena") and v]
                print(f"{now - t0:6.0f} " + " ".join(f"{rates[ns]:11.1f}" for ns in spaces)
                      + f"  {rss['learner'] or 0:.0f}, {' '.join(f'{a:.0f}' for a in arenas)}, "
                      f"{min(agents):.0f}-{max(agents):.0f}" + (f"  DEAD: {dead}" if dead else ""), flush=True)  # fmt: skip
                last, t_last = steps, now

            # --- stop the arenas, let the last batches and counters arrive, then count both ends
            for ns in spaces:
                procs[f"{ns[1:]}/arena"].signal(signal.SIGINT)
            for ns in spaces:
                procs[f"{ns[1:]}/arena"].popen.wait(30)
            spin(3.0)
            prev = None
            for _ in range(20):
                cur = status.get(learner_topic, {}).get("batches_received")
                if cur == prev:
                    break
                prev = cur
                spin(1.5)
            node.destroy_node()
        lc = status.get(learner_topic, {})
        sent = {ns: status.get(ns, {}).get("transition_batches", 0) for ns in spaces}
        before_match = {ns: (min(seen[ns]) if seen[ns] else 0) for ns in spaces}
        summary: dict = {"arenas": args.arenas, "duration_s": args.duration, "t_max": args.t_max}
        print("\n=== step rate per arena (steps/s over each interval) ===")
        for ns in spaces:
            r = [s["rates"][ns] for s in samples]
            t = [s["t"] for s in samples]
            if not r:
                continue
            cv = statistics.pstdev(r) / statistics.mean(r) if statistics.mean(r) else float("nan")
            sl = slope_per_min(t, r)
            summary[f"rate{ns}"] = {"mean": statistics.mean(r), "min": min(r), "max": max(r), "cv": cv,
                                    "slope_per_min": sl}  # fmt: skip
            print(f"{ns}: mean {statistics.mean(r):.1f}, min {min(r):.1f}, max {max(r):.1f}, CV {cv:.1%}, "
                  f"slope {sl:+.2f} steps/s per min")  # fmt: skip
        print(
            "\n=== RSS per process (MB): first -> last sample, least-squares slope after the first third ==="
        )
        mem = {}
        for name in procs:
            ts = [(s["t"], s["rss"][name]) for s in samples if s["rss"].get(name)]
            if not ts:
                continue
            cut = ts[len(ts) // 3 :]
            sl = slope_per_min([a for a, _ in cut], [b for _, b in cut])
            mem[name] = {"first": ts[0][1], "last": ts[-1][1], "slope_mb_per_min": sl}
            print(f"{name:>16}: {ts[0][1]:7.1f} -> {ts[-1][1]:7.1f}   slope {sl:+.3f} MB/min")
        summary["rss"] = mem
        print("\n=== reliable transition batches, counted at both ends ===")
        total = sum(sent.values())
        got = lc.get("batches_received", 0)
        print(f"published by the arenas (NodeStatus transition_batches): {total}  ({sent})")
        print(f"received by the learner: {got}; lost (gaps) {lc.get('batches_lost')}, "
              f"rejected {lc.get('batches_rejected')}, duplicates {lc.get('batches_duplicate')}")  # fmt: skip
        print(f"first sequence number this script saw per arena (0: from the start): {before_match}")
        print(f"received by this script's own subscriptions: { {ns: len(v) for ns, v in seen.items()} }")
        print(f"learner: {lc.get('transitions_received')} transitions, {lc.get('updates')} updates, "
              f"{lc.get('updates_skipped')} written off, weights version {lc.get('policy_version')}")  # fmt: skip
        summary.update(sent=sent, learner=lc, monitor_received={ns: len(v) for ns, v in seen.items()})
        dead = sorted({d for s in samples for d in s["dead"]})
        print(f"processes that died during the run: {dead or 'none'}")
        if args.json:
            Path(args.json).write_text(json.dumps({"samples": samples, "summary": summary}, indent=1))
        # Exit 1 if a process died or a batch is missing at the learner.
        return 0 if not dead and got == total and not lc.get("batches_lost") else 1
    finally:
        ros.stop_all()


if __name__ == "__main__":
    sys.exit(main())
