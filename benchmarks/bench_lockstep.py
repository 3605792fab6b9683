"""Lockstep rate over DDS: the arena node and six separate agent processes flying a fixed policy.

Prints steps/s, the per-step latency (p50 / p99 / max: from one state to the next, i.e. state out ->
six actions in -> step -> next state out) and each process's CPU per step. Not a test: figures only.

    python benchmarks/bench_lockstep.py                  # 3v3, red scripted, blue random, 20 episodes
    python benchmarks/bench_lockstep.py --episodes 50 --agent support   # the minimal agent of tests/support
    python benchmarks/bench_lockstep.py --n-envs 256 --red-policy actor --blue-policy actor --explore
    python benchmarks/bench_lockstep.py --auth-compare --rounds 2   # keys off / on, alternating, same run

``--auth-compare`` runs the default variant without keys and with this run's keyrings (uav_duel_sim.auth:
agents tag their actions and check their tag in every state, the arena checks every action tag and tags
every state per UAV and its feed), alternating ``--rounds`` times, and prints the
mean of each and the change.

With ``--n-envs N`` the arena node steps N arenas (the batched messages, docs/arena-node.md) and the
figure that counts is arena-steps/s (steps/s x N); it is printed beside the core's own rate measured in
a pinned child process in the same run (`BatchArena` of N arenas on random actions, and the same plus the six
actors' batched forward passes: what a headless trainer does per step), with the ratio, and the
serialized size of each batched message at this N. ``actor`` agents fly ``--policy-file`` (blue UAV k
flies red actor k's network), greedy unless ``--explore`` (sampled, with behaviour log-probabilities).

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
SHIPPED_POLICY = REPO / "ros2_ws" / "src" / "uav_duel_agents" / "policies" / "cm_maddpg_red.safetensors"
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


SAMPLE_S = 0.02  # seconds between CPU snapshots (7 /proc reads, ~0.1 ms)
# Processes to run beside the arena and the agents (e.g. a viewer): (env, arena namespace) -> name -> Popen.
SideProcs = Callable[[dict[str, str], str], dict[str, "subprocess.Popen[bytes]"]]


def run_variant(
    label: str,
    extra: list[str],
    args: argparse.Namespace,
    domain: int,
    side: SideProcs | None = None,
    keyed: bool = False,
) -> dict[str, float]:
    import rclpy
    import rclpy.experimental
    from rclpy.context import Context
    from rosgraph_msgs.msg import Clock

    from uav_duel_sim import ros_topics
    from uav_duel_sim.core.params import ArenaParams

    p = ArenaParams()
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    env["UAV_DUEL_INSECURE"] = "0" if keyed else "1"  # without keys the nodes must be told (require_auth)
    # Per run: another benchmark on the same domain (the machine is shared) must not answer this arena.
    ns = f"/bench{domain}_{os.getpid()}"
    logdir = Path(f"/tmp/bench_lockstep_{os.getpid()}")
    logdir.mkdir(exist_ok=True)
    procs: dict[str, subprocess.Popen[bytes]] = {}
    logs = {}
    rings: dict[str, Path] = {}
    if keyed:  # what the swarm runner does: a fresh key set, each process its own keyring
        from uav_duel_sim import auth

        # the swarm runner's needs (uav_duel_agents.swarm.key_needs): actions tagged by the agents, states
        # tagged per UAV by the arena, the feed tagged (no learner here: nobody checks it, the arena pays)
        links = [f(ns, u) for f in (auth.action_label, auth.state_label) for u in p.names]
        needs = {"arena": auth.KeyNeeds([*links, auth.feed_label(ns)], verify=True)}
        needs.update(
            {
                u: auth.KeyNeeds([auth.action_label(ns, u), auth.state_label(ns, u)], verify=True)
                for u in p.names
            }
        )
        rings = auth.make_run_keys(logdir / f"keys_{label.replace(' ', '_')}_{time.monotonic_ns()}", needs)
    arrivals: list[tuple[int, float]] = []
    dt_ns = round(p.dt * 1e9)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("bench_lockstep", context=ctx)
    node.create_subscription(
        Clock,
        f"{ns}/{ros_topics.CLOCK_TOPIC}",
        lambda m: arrivals.append(
            ((m.clock.sec * 1_000_000_000 + m.clock.nanosec + dt_ns // 2) // dt_ns, time.perf_counter())
        ),
        ros_topics.CLOCK_QOS,
    )
    executor = rclpy.experimental.EventsExecutor(context=ctx)
    executor.add_node(node)
    argv = [exe("uav_duel_sim", "arena"), "--ros-args", "-r", f"__ns:={ns}"]
    argv += ["-p", f"episodes:={args.episodes * args.n_envs}", "-p", "action_timeout_s:=2.0", *extra]
    argv += ["-p", f"n_envs:={args.n_envs}"]
    logs["arena"] = open(logdir / "arena.log", "wb")  # noqa: SIM115
    arena_env = dict(env, UAV_DUEL_KEYRING=str(rings["arena"])) if keyed else env
    procs["arena"] = subprocess.Popen(argv, env=arena_env, stdout=logs["arena"], stderr=subprocess.STDOUT)

    # The agents only once this process sees the arena's clock: the arena starts stepping as soon as the
    # agents are matched, and a fast arena (N = 1 plays an episode in ~0.3 s) finished before a clock reader
    # that matched late saw the warm-up end ("no measurement window" in two of four short runs).
    clock_topic, seen_by = f"{ns}/{ros_topics.CLOCK_TOPIC}", time.monotonic() + args.timeout
    while node.count_publishers(clock_topic) == 0 and time.monotonic() < seen_by:
        if procs["arena"].poll() is not None:
            break  # its exit code is reported below
        executor.spin_once(timeout_sec=0.05)
    for k, uav in enumerate(p.names):
        policy = args.red_policy if k < p.n_red else args.blue_policy
        if args.agent == "real":
            argv = [exe("uav_duel_agents", "agent"), "--ros-args", "-r", f"__ns:={ns}"]
            argv += ["-p", f"uav:={uav}", "-p", f"policy:={policy}", "-p", f"seed:={k + 1}"]
            if policy == "actor":
                argv += ["-p", f"policy_file:={args.policy_file}", "-p", "live_weights:=false"]
                argv += [
                    "-p",
                    f"actor_name:={p.names[k % p.n_red]}",
                    "-p",
                    f"explore:={str(args.explore).lower()}",
                ]
        else:
            argv = [sys.executable, str(SUPPORT_AGENT), uav, "--pilot", policy, "--seed", str(k + 1)]
            argv += ["--ros-args", "-r", f"__ns:={ns}"]
        logs[uav] = open(logdir / f"{uav}.log", "wb")  # noqa: SIM115
        agent_env = dict(env, UAV_DUEL_KEYRING=str(rings[uav])) if keyed else env
        procs[uav] = subprocess.Popen(argv, env=agent_env, stdout=logs[uav], stderr=subprocess.STDOUT)

    if side is not None:
        procs.update(side(env, ns))
    per_ep = p.t_max + 1  # clock ticks per episode: steps 0..t_max
    cpu_pids: dict[str, int] = {}
    first: tuple[tuple[int, float], dict[str, float]] | None = None  # (clock tick, CPU) at the window start
    last = first
    next_sample = 0.0
    samples = 0
    deadline = time.monotonic() + args.timeout
    try:
        while procs["arena"].poll() is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
            now = time.monotonic()
            if arrivals and arrivals[-1][0] >= per_ep and now >= next_sample:  # past the warm-up episode
                # Every SAMPLE_S: on an idle machine N = 256 arenas play the measured episodes of
                # `--episodes 3` in about half a second, and the window runs from the first snapshot after
                # the warm-up to the last one taken while the arena still ran; at one snapshot per 0.2 s a
                # late first snapshot (a busy monitor, or a clock subscription matched late: the arena
                # publishes the clock only once it has a subscriber) left one snapshot and no window
                next_sample = now + SAMPLE_S
                samples += 1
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
    if rc != 0:
        sys.exit(f"{label}: the arena exited {rc}; see {logdir}/*.log")
    if first is None or last is None or last[0][0] <= first[0][0]:
        seen = (
            f"clock ticks {arrivals[0][0]}..{arrivals[-1][0]} received" if arrivals else "no clock received"
        )
        sys.exit(f"{label}: no measurement window ({seen}, {samples} CPU snapshots after the warm-up episode "
                 f"of {per_ep} ticks); see {logdir}/*.log")  # fmt: skip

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
    arena_steps = n_steps / wall * args.n_envs
    print(
        f"{label:>26}: {n_steps / wall:7.0f} steps/s over {n_steps} steps = {arena_steps:,.0f} arena-steps/s"
        f" (N = {args.n_envs})" + f" | latency p50 {np.percentile(lat, 50) * 1e3:.2f}"
        f" ms, p99 {np.percentile(lat, 99) * 1e3:.2f} ms, max {lat.max() * 1e3:.1f} ms ({len(lat)} samples) |"
        f" CPU/step: arena {cpu['arena']:.0f} us, agents {agents_us:.0f} us in all{beside}"
    )
    return {
        "steps_per_s": n_steps / wall,
        "arena_steps_per_s": arena_steps,
        "p50": float(np.percentile(lat, 50)),
        "p99": float(np.percentile(lat, 99)),
        **{f"cpu_us:{n}": v for n, v in cpu.items()},
    }


def auth_costs(n_envs: int, reps: int = 20000) -> tuple[float, float]:
    """Microseconds per action message of the agent's tag and the arena's check (uav_duel_sim.auth, what
    agent_node._tag and arena_node._auth_problem do): a load-independent view of what keys cost a step."""
    from uav_duel_sim import auth

    key, run, label = bytes(32), bytes(16), auth.action_label("/bench", "adv1")
    actions, logp = bytes(n_envs), bytes(4 * n_envs)

    def payload() -> bytes:
        if n_envs == 1:
            return auth.action_payload(run, label, 3, 7, 5, 12)
        return auth.action_batch_payload(run, label, 3, 7, 12, b"", actions, logp)

    t0 = time.perf_counter()
    for _ in range(reps):
        tag = auth.tag(key, payload())
    t1 = time.perf_counter()
    for _ in range(reps):
        auth.check_tag(key, payload(), tag)
    t2 = time.perf_counter()
    return (t1 - t0) / reps * 1e6, (t2 - t1) / reps * 1e6


def state_auth_costs(n_envs: int, reps: int = 2000) -> dict[str, float]:
    """Microseconds per state (3v3) of the arena's six per-UAV GMAC tags and of one agent's check
    (uav_duel_sim.auth.state_tags / check_state_tag), beside Ed25519 over the same bytes (the alternative: one
    signature per state, every agent verifying it), and per step of the feed's tag (one TransitionBatch / RolloutBatch
    of 100 steps, per step of it): what arena_node._tag_state, agent_node._state_authentic and
    arena_node._feed do."""
    from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

    from uav_duel_msgs.msg import RolloutBatch, TransitionBatch
    from uav_duel_sim import auth

    rng = np.random.default_rng(0)
    run, names = bytes(16), [f"u{k}" for k in range(6)]
    labels, keys = [auth.state_label("/b", u) for u in names], [bytes([k + 1]) * 32 for k in range(6)]
    shape = (6,) if n_envs == 1 else (n_envs, 6)
    state, cool = rng.standard_normal((*shape, 4)), rng.integers(0, 5, shape)
    batched = n_envs > 1

    def timed(fn: Callable[[], object], n: int = reps) -> float:
        """The best of 10 rounds of n // 10 calls: on a loaded machine the mean measures the other load."""
        import timeit

        k = max(n // 10, 1)
        return min(timeit.repeat(fn, number=k, repeat=10)) / k * 1e6

    macs = [auth.Gmac(k, run, lb) for k, lb in zip(keys, labels, strict=True)]

    def arena() -> bytes:
        return auth.state_tags(run, macs, batched, 1 << 40, 5, 3, 7, 100, 0, state, cool)

    tags = arena()
    mine = auth.Gmac(keys[2], run, labels[2])

    def agent() -> None:
        auth.check_state_tag(mine, 2, tags, batched, 3, 7, 100, 0, state, cool)

    signer = Ed25519PrivateKey.generate()
    verifier = signer.public_key()
    payload = b"".join(auth.state_parts(run, batched, 1 << 40, 5, 3, 7, 100, 0, state, cool))
    sig = signer.sign(payload)
    if batched:
        feed = RolloutBatch(n_steps=100, n_envs=n_envs, n_agents=6, n_red=3)
        feed.states = rng.standard_normal(101 * n_envs * 24).astype(np.float32).tolist()
        feed.actions = rng.integers(0, 6, 100 * n_envs * 6).astype(np.uint8).tolist()
        feed.rewards = feed.log_probs = rng.standard_normal(100 * n_envs * 6).astype(np.float32).tolist()
    else:
        feed = TransitionBatch(n_steps=100, n_agents=6, obs_dim=14)
        feed.obs = feed.next_obs = rng.standard_normal(100 * 6 * 14).astype(np.float32).tolist()
        feed.rewards = rng.standard_normal(600).astype(np.float32).tolist()
    feed_mac = auth.Gmac(bytes(32), run, auth.feed_label("/b"))
    return {
        "arena: 6 tags": timed(arena),
        "agent: check": timed(agent),
        "ed25519 sign (arena)": timed(lambda: signer.sign(payload), reps // 4),
        "ed25519 verify (agent)": timed(lambda: verifier.verify(sig, payload), reps // 4),
        "feed tag per step": timed(lambda: auth.feed_tag(feed_mac, feed, 1 << 40, 5), 20) / 100,
    }


def core_rates(n_envs: int, policy_file: Path) -> tuple[float, float]:
    """`core_rates_here` in a child process with the nodes' environment (one BLAS thread, threads.pin_env):
    this process's numpy was loaded unpinned, and a batched matmul would spin up BLAS threads here."""
    from uav_duel_sim.threads import pin_env

    out = subprocess.run(
        [sys.executable, __file__, "--core-rates", str(n_envs), "--policy-file", str(policy_file)],
        env=pin_env(dict(os.environ)), capture_output=True, text=True, check=True, timeout=120,
    )  # fmt: skip
    core, with_policy = out.stdout.split()[-2:]
    return float(core), float(with_policy)


def core_rates_here(n_envs: int, policy_file: Path, seconds: float = 3.0) -> tuple[float, float]:
    """Arena-steps/s of the core alone (BatchArena of N arenas, random actions), and of the core plus six
    actors' batched forward passes on their observations (what a headless step does)."""
    from uav_duel_agents.policy_file import load_policy
    from uav_duel_sim.core.arena import BatchArena
    from uav_duel_sim.core.params import ArenaParams

    p = ArenaParams()
    arena = BatchArena(p, n_envs=n_envs, seed=0)
    actors = list(load_policy(policy_file).actors.values())
    rng = np.random.default_rng(0)
    rates = []
    for with_policy in (False, True):
        obs = arena.reset()
        steps, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            if with_policy:
                acts = np.stack(
                    [
                        actors[k % len(actors)].greedy(np.ascontiguousarray(obs[:, k]))
                        for k in range(p.n_agents)
                    ],
                    1,
                )
            else:
                acts = rng.integers(0, 6, (n_envs, p.n_agents))
            res = arena.step(acts)
            obs = res.obs
            steps += 1
            if res.truncated[0]:
                obs = arena.reset()
        rates.append(steps * n_envs / (time.perf_counter() - t0))
    return rates[0], rates[1]


def message_sizes(n_envs: int) -> dict[str, int]:
    """Serialized bytes of each batched message at N arenas (3v3, a rollout of one whole episode)."""
    from rclpy.serialization import serialize_message

    from uav_duel_msgs.msg import ActionBatch
    from uav_duel_sim import convert
    from uav_duel_sim.core.params import ArenaParams

    p = ArenaParams()
    n, a, s = n_envs, p.n_agents, p.t_max
    state = convert.fill_state_batch(
        convert.make_state_batch(p.names, p.n_red, s, n), 0, 0, convert.sim_time(0, p.dt),
        np.zeros((n, a, 4)), np.zeros((n, a), int),
    )  # fmt: skip
    action = convert.fill_action_batch(ActionBatch(name="adv1"), 0, 0, 1, np.zeros(n, int), np.zeros(n))
    rollout = convert.RolloutArrays(
        "/bench/arena", 0, 0, 0, p.n_red, np.arange(n), np.zeros((s + 1, n, a, 4), np.float32),
        np.zeros((s + 1, n, a), int), np.zeros((s, n, a), int), np.zeros((s, n, a), np.float32),
        np.zeros((s, n, p.n_red), np.float32), np.zeros((s, a), np.uint32), np.zeros((s, a), bool),
        np.zeros(s, bool), np.zeros(s, bool),
    )  # fmt: skip
    z = np.zeros((n, a))
    result = convert.episode_results_to_msg(
        "/bench/arena", 0, s, p.names, p.n_red, z, z, z, z, z, np.zeros(n, int)
    )
    msgs = {
        "ArenaStateBatch": state,
        "ActionBatch (with log-probs)": action,
        f"RolloutBatch ({s} steps)": convert.rollout_to_msg(rollout),
        "EpisodeResultBatch": result,
    }
    return {k: len(serialize_message(m)) for k, m in msgs.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=20, help="episodes per variant (the first is warm-up)")
    ap.add_argument(
        "--variants", default="default,no-uav-topics", help=f"comma list of {', '.join(VARIANTS)}"
    )
    ap.add_argument("--red-policy", default="scripted", help="agent policy of the red UAVs")
    ap.add_argument("--blue-policy", default="random", help="agent policy of the blue UAVs")
    ap.add_argument(
        "--n-envs", type=int, default=1, help="arenas of the arena node (N > 1: batched messages)"
    )
    ap.add_argument("--policy-file", type=Path, default=SHIPPED_POLICY, help="what actor agents fly")
    ap.add_argument("--explore", action="store_true", help="actor agents sample (with log-probabilities)")
    ap.add_argument("--core-rates", type=int, default=0, help=argparse.SUPPRESS)  # the child of core_rates
    ap.add_argument(
        "--agent",
        default="real",
        choices=("real", "support"),
        help="real: uav_duel_agents' agent node; support: tests/support/lockstep_agent.py (minimal)",
    )
    ap.add_argument("--timeout", type=float, default=300.0, help="seconds per variant at most")
    ap.add_argument(
        "--auth-compare", action="store_true", help="the default variant without and with keys, alternating"
    )
    ap.add_argument("--rounds", type=int, default=2, help="--auth-compare: off/on pairs")
    args = ap.parse_args()
    if args.core_rates:
        print(*core_rates_here(args.core_rates, args.policy_file))
        return
    if args.auth_compare:
        if args.agent != "real":
            sys.exit("--auth-compare needs --agent real (the support agent sends no tags)")
        rates: dict[bool, list[float]] = {False: [], True: []}
        for r in range(args.rounds):
            for keyed in (False, True) if r % 2 == 0 else (True, False):
                label = f"auth {'on' if keyed else 'off'} (round {r + 1})"
                res = run_variant(label, [], args, domain=90 + (os.getpid() + r) % 10, keyed=keyed)
                rates[keyed].append(res["arena_steps_per_s"])
        off, on = float(np.mean(rates[False])), float(np.mean(rates[True]))
        tag_us, check_us = auth_costs(args.n_envs)
        print(
            f"per action message: tag {tag_us:.2f} us (agent), check {check_us:.2f} us (arena); per step "
            f"{6 * tag_us:.1f} us of agent CPU and {6 * check_us:.1f} us of arena CPU for 3v3"
        )
        costs = state_auth_costs(args.n_envs)
        print("per state / step (us): " + ", ".join(f"{k} {v:.1f}" for k, v in costs.items()))
        print(
            f"auth off {off:,.0f} / on {on:,.0f} arena-steps/s (N = {args.n_envs}, mean of {args.rounds}): "
            f"{on / off - 1:+.1%} with authentication (load {os.getloadavg()[0]:.1f})"
        )
        return
    print(
        f"lockstep benchmark: arena + 6 {args.agent} agent processes (red {args.red_policy}, blue {args.blue_policy}"
        f"{', exploring' if args.explore else ''}), N = {args.n_envs} arenas, "
        f"{args.episodes} episodes x 100 steps per variant, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}, "
        f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', '(unset: the nodes pin 1)')}"
    )
    if args.n_envs > 1:
        sizes = message_sizes(args.n_envs)
        print("serialized sizes: " + ", ".join(f"{k} {v:,} B" for k, v in sizes.items()))
    results = [
        run_variant(label, VARIANTS[label], args, domain=90 + (os.getpid() + k) % 10)
        for k, label in enumerate(args.variants.split(","))
    ]
    core, core_policy = core_rates(args.n_envs, args.policy_file)
    best = max(r["arena_steps_per_s"] for r in results)
    print(
        f"core alone (one pinned process, same run): {core:,.0f} arena-steps/s; core + six actors' forward "
        f"passes: {core_policy:,.0f}; through DDS (best variant): {best:,.0f} = {best / core:.1%} of the core "
        f"alone, {best / core_policy:.1%} of core + policy (load {os.getloadavg()[0]:.1f})"
    )


if __name__ == "__main__":
    main()
