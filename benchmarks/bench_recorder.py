"""Recorder throughput and cost: prints figures (no assertions). Noisy on a shared 2-core machine.

    python benchmarks/bench_recorder.py [--episodes 20] [--scenarios pilots,agent] [--fake]

1. writer: BagWriter alone (no DDS) on the fake arena's serialized messages: messages/s, MB/s of CDR in,
   zstd ratio; the writer thread's cost per message.
2. over DDS, the arena node at its full lockstep rate, without and with the recorder (its default
   topics; --all-topics adds the per-UAV states and markers, which the arena publishes only when
   someone subscribes: then the arena's extra publishing is part of the difference), in two set-ups:
     pilots  the arena flies all six UAVs itself: nothing to wait for, the fastest loop there is;
     agent   one agent process (tests/support/lockstep_agent.py) flies adv1: a DDS round trip a step.
   Printed: the arena's steps/s (from its episode-end log lines, first episode excluded) with and
   without the recorder; the recorder's messages/s and MB/s (CDR and on disk), its CPU share (utime +
   stime over the arena's run, % of one core) and CPU per message; states lost (expected - recorded).
3. --fake: the unpaced fake arena (tests/bag/fake_arena.py), faster than any lockstep loop: what the
   recorder takes at most, and what a depth-10 publisher loses when the machine cannot keep up.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))
sys.path.insert(0, str(REPO / "tests" / "bag"))
sys.path.insert(0, str(REPO / "benchmarks"))

from bench_lockstep import cpu_seconds, exe, python_child  # noqa: E402

AGENT = REPO / "tests" / "support" / "lockstep_agent.py"
FAKE = REPO / "tests" / "bag" / "fake_arena.py"


def bench_writer(episodes: int, tmp: Path) -> None:
    from bag_helpers import fake_stream
    from rclpy.serialization import serialize_message

    from uav_duel_sim.bag.mcap_bag import BagWriter, TopicInfo
    from uav_duel_sim.bag.schema import split_type_name

    msgs = []
    for topic, m in fake_stream(episodes, seed=1):
        pkg = type(m).__module__.split(".")[0]
        msgs.append((topic, f"{pkg}/msg/{type(m).__name__}", serialize_message(m)))
    for _, t, _ in msgs[:1]:
        split_type_name(t)
    raw = sum(len(d) for _, _, d in msgs)
    bag = tmp / "writer"
    t0 = time.perf_counter()
    c0 = time.process_time()
    with BagWriter(bag) as w:
        for k, (topic, type_name, data) in enumerate(msgs):
            if topic not in w.topics:
                w.add_topic(TopicInfo(topic, type_name))
            w.write(topic, data, log_time=10**18 + k)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    disk = sum(f.stat().st_size for f in bag.glob("*.mcap"))
    print(
        f"writer (no DDS): {len(msgs)} msgs, {raw / 1e6:.2f} MB CDR -> {disk / 1e6:.2f} MB on disk (zstd x{raw / disk:.1f}) | "
        f"{len(msgs) / wall:,.0f} msgs/s, {raw / wall / 1e6:.1f} MB/s | {cpu / len(msgs) * 1e6:.1f} us CPU/msg"
    )


def _episode_times(log: str) -> list[float]:
    return [float(t) for t in re.findall(r"\[(\d+\.\d+)\] \[arena\]: episode \d+ done", log)]


def run_arena(
    scenario: str, episodes: int, record: bool, tmp: Path, domain: int, all_topics: bool = False
) -> dict[str, float]:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    procs: dict[str, subprocess.Popen[bytes]] = {}
    logs: dict[str, Path] = {}

    def start(name: str, argv: list[str]) -> None:
        logs[name] = tmp / f"{name}-{domain}.log"
        procs[name] = subprocess.Popen(argv, env=env, stdout=open(logs[name], "wb"), stderr=subprocess.STDOUT)  # noqa: SIM115

    bag = tmp / f"bag-{scenario}-{domain}"
    subscribers = 0
    if record:
        extra = ["-p", "record_uav_states:=true", "-p", "record_markers:=true"] if all_topics else []
        start("recorder", [exe("uav_duel_sim", "recorder"), "--ros-args", "-p", f"output:={bag}", *extra])
        subscribers += 1
    arena_args = ["-p", f"episodes:={episodes}", "-p", "red_pilot:=scripted", "-p", "blue_pilot:=random"]
    if scenario == "agent":
        start("agent", [sys.executable, str(AGENT), "adv1", "--pilot", "scripted"])
        arena_args += ["-p", "pilot.adv1:=agent"]
        subscribers += 1
    deadline = time.monotonic() + 30
    while record and "recording" not in logs["recorder"].read_text() and time.monotonic() < deadline:
        time.sleep(0.1)
    arena_args += ["-p", f"start_min_subscribers:={max(subscribers, 0)}", "-p", "start_wait_s:=20.0"]
    start("arena", [exe("uav_duel_sim", "arena"), "--ros-args", *arena_args])
    rec_pid = python_child(procs["recorder"].pid) if record else 0
    # The measured window: from the arena's first episode end (warm) to its last, polled from its log.
    window: list[tuple[float, float]] = []  # (wall time, recorder CPU s)
    seen = 0
    deadline = time.monotonic() + 600
    while procs["arena"].poll() is None and time.monotonic() < deadline:
        n = len(_episode_times(logs["arena"].read_text()))
        if n > seen:
            seen = n
            window.append((time.time(), cpu_seconds(rec_pid) if record else 0.0))
        time.sleep(0.02)
    procs["arena"].wait(60)
    for name in ("agent", "recorder"):
        if name in procs:
            procs[name].send_signal(2)
            procs[name].wait(60)
    times = _episode_times(logs["arena"].read_text())
    out = {"steps_per_s": (len(times) - 1) * 100 / (times[-1] - times[0]) if len(times) > 1 else float("nan")}
    if record:
        from uav_duel_sim.bag.mcap_bag import iter_raw_messages, read_metadata

        msgs = list(iter_raw_messages(bag))
        span = (msgs[-1].log_time - msgs[0].log_time) / 1e9
        (t0, cpu0), (t1, cpu1) = window[0], window[-2] if len(window) > 2 else window[-1]
        in_window = sum(1 for m in msgs if t0 * 1e9 <= m.log_time <= t1 * 1e9)
        raw = sum(len(m.data) for m in msgs)
        disk = sum(f.stat().st_size for f in bag.glob("*.mcap"))
        states = sum(1 for m in msgs if m.topic == "/arena/state")
        rec_log = logs["recorder"].read_text()
        got = re.search(r"wrote (\d+) of (\d+) received", rec_log)
        out.update(
            msgs=len(msgs), msgs_per_s=len(msgs) / span, cdr_mb_s=raw / span / 1e6, disk_mb_s=disk / span / 1e6,
            cpu_share=(cpu1 - cpu0) / (t1 - t0), cpu_us_per_msg=(cpu1 - cpu0) / max(1, in_window) * 1e6,
            states_lost=episodes * 101 - states, written_eq_received=bool(got and got[1] == got[2]),
            metadata_count=read_metadata(bag)["message_count"],
        )  # fmt: skip
    return out


def bench_fake(episodes: int, tmp: Path, domain: int) -> None:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    bag = tmp / "fake"
    log = tmp / "fake-recorder.log"
    rec = subprocess.Popen([exe("uav_duel_sim", "recorder"), "--ros-args", "-p", f"output:={bag}"], env=env,
                           stdout=open(log, "wb"), stderr=subprocess.STDOUT)  # fmt: skip  # noqa: SIM115
    while "recording" not in log.read_text():
        time.sleep(0.1)
    pid = python_child(rec.pid)
    c0 = cpu_seconds(pid)
    out = subprocess.run([sys.executable, str(FAKE), "--episodes", str(episodes)], env=env, capture_output=True,
                         text=True, timeout=600)  # fmt: skip
    sent = json.loads(out.stdout.strip().splitlines()[-1])
    c1 = cpu_seconds(pid)
    rec.send_signal(2)
    rec.wait(60)
    got = re.search(r"wrote (\d+) of (\d+) received", log.read_text())
    total = sum(sent["counts"].values())
    print(
        f"fake arena unpaced: published {total} msgs at {total / sent['elapsed_s']:,.0f} msgs/s "
        f"({sent['steps'] / sent['elapsed_s']:.0f} steps/s); recorder received {got[2] if got else '?'}, wrote "
        f"{got[1] if got else '?'} ({total - int(got[2]) if got else '?'} lost before the recorder could take them); "
        f"recorder CPU {(c1 - c0) / sent['elapsed_s'] * 100:.0f}% of a core while publishing"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--scenarios", default="pilots,agent")
    ap.add_argument("--fake", action="store_true", help="also the unpaced fake arena")
    ap.add_argument(
        "--all-topics",
        action="store_true",
        help="record the per-UAV states and markers too (the arena publishes those only when subscribed)",
    )
    args = ap.parse_args()
    print(f"recorder benchmark: {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f} (figures are noisy)")
    tmp = Path(tempfile.mkdtemp(prefix="bench_recorder_"))
    try:
        bench_writer(args.episodes, tmp)
        domain = 80 + os.getpid() % 10
        for scenario in args.scenarios.split(","):
            base = run_arena(scenario, args.episodes, False, tmp, domain)
            rec = run_arena(scenario, args.episodes, True, tmp, domain, args.all_topics)
            print(
                f"arena [{scenario}] {args.episodes} episodes: {base['steps_per_s']:.0f} steps/s without the recorder, "
                f"{rec['steps_per_s']:.0f} with it | recorder {rec['msgs_per_s']:,.0f} msgs/s, "
                f"{rec['cdr_mb_s']:.2f} MB/s CDR, {rec['disk_mb_s']:.2f} MB/s on disk, "
                f"CPU {rec['cpu_share'] * 100:.0f}% of a core ({rec['cpu_us_per_msg']:.0f} us/msg) | "
                f"{rec['msgs']} msgs, states lost {rec['states_lost']}, written == received: {rec['written_eq_received']}"
            )
        if args.fake:
            bench_fake(args.episodes, tmp, domain)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
