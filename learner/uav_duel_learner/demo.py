"""`make demo`: CM-MADDPG trained online across ROS nodes, then the bag, a report and the final policy file.

    python -m uav_duel_learner.demo [--minutes 5] [--out runs/demo-<timestamp>] [--seed 0]
        [--episodes N] [--blue random|scripted|idle] [--t-max T] [--learner-config FILE.yaml]

The demo is just a swarm (docs/agents.md): it writes a swarm file into the run directory - one arena, six
agent nodes (red: `actor` flying the learner's live weights with exploration; blue: `random`), the
learner node (CM-MADDPG) and the recorder - and runs it with the swarm runner's Python API
(`uav_duel_agents.swarm.Swarm`), every node its own process talking over DDS: transitions flow to the
learner, weights flow back, the agents pick them up mid-episode. The demo process itself is a small rclpy
node (`DemoMonitor`) that only listens: the learner's TrainingStatus, the arena's and the agents' counters
and the episode results drive the live console line.

Start gate, and why: the learner needs seconds to import torch, far longer than the agents and the arena.
An arena that started at once would play its first episodes against a learner that is not listening (lost
transitions) with red agents that have no weights yet (HOLD, which wins ~90% against random blue: a
fake "start" win rate). The arena therefore waits for `start_min_subscribers` = six agents + the
recorder + one more: the demo subscribes to the arena's state only once the learner reports in and every
red agent flies the learner's first weights. So episode 1 is flown by the untrained learner policy, and
the bag and the learner see every episode.

End: by default when `--minutes` of wall time are nearly used up - the budget covers the whole run: what the
start-up took and REPORT_RESERVE_S for the report are taken from it, the rest is training - at the next
episode end: the arena is stopped first (so the bag holds whole episodes), then the rest
(the learner writes its shutdown checkpoint, the recorder closes the bag). `--episodes N` plays exactly N
episodes instead. Then `uav_duel_sim.bag.analyze` writes the report (CSV, JSON, plots) from the bag, the
final red actors are exported from the learner's checkpoint (the learner node's own `export_policy`), and
the figures are printed: the win rate of the first vs the last 50 episodes (from the bag), arena steps/s,
learner updates/s, and for comparison fixed red teams and the exported policy flown greedily, in the core.

Outputs in the run directory: swarm.yaml, learner.yaml (the demo's learner schedule), swarm.log (every
node's output), bag/, checkpoints/, report/, policy.safetensors, demo.json (the printed figures).
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as _dt
import json
import logging
import math
import os
import shlex
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from uav_duel_agents.swarm import Swarm, SwarmConfig, load_swarm_file
from uav_duel_sim import ros_io
from uav_duel_sim.core.params import ArenaParams, uav_names
from uav_duel_sim.viewer.progress import WindowRate

log = logging.getLogger("uav_duel_learner.demo")

ARENA_NS = "/arena1"
LEARNER_PREFIX = ros_io.DEFAULT_LEARNER_PREFIX
ALGORITHM = "cm-maddpg"
DEFAULT_MINUTES = 5.0
UNLIMITED_EPISODES = 1_000_000  # the swarm file needs a number; the time budget ends the run first
GATE_TIMEOUT_S = 300.0  # the learner (torch import) and the agents must be up by then
END_WAIT_S = 20.0  # after the arena stopped: time for the learner to take the last batch and result
STATUS_EVERY_S = 15.0  # console line period when stdout is not a terminal
REPORT_RESERVE_S = (
    60.0  # of the time budget, kept for stopping, the analysis and the export (~70 s at load 17)
)
MIN_TRAIN_S = 30.0  # training time even when the start-up ate the budget

#: The demo's learner schedule: Table 3 / LearnerConfig defaults except these (docs/learner.md). Chosen so
#: that learning shows within five minutes on two shared cores: batch 256 costs a third of batch 1024 per
#: update (benchmarks/bench_update.py), 1/8 update per transition keeps the learner within what is left of
#: the CPU next to the arena and six agents, K_meta 100 gives a few Reptile steps in a few hundred
#: episodes. warmup_steps stays the default 5,000: the first 50 episodes (100 steps each) are flown by the
#: untrained policy, the honest "start" the end is compared with.
DEMO_LEARNER: dict[str, Any] = {
    "batch_size": 256,
    "updates_per_step": 0.125,
    "k_meta": 100,
    "warmup_steps": 5000,
    "buffer_size": 100_000,
}
PUBLISH_EVERY_UPDATES = 25  # a new weights version about every episode at the demo's rates
# Back-pressure (docs/learner-node.md): the arena holds its next episode while the learner is more than this
# many updates behind, so the run keeps the schedule's update ratio (without it, on two cores the learner
# fell behind and wrote off a quarter of its updates). 200 = 16 episodes of credit at 1/8 per transition;
# far below the learner's max_update_backlog (1000), so nothing is written off.
MAX_LEARNER_BACKLOG = 200
LEARNER_STATUS_PERIOD_S = 0.25  # the arena sees the backlog fall within this
COMPARE_WINDOW = 50  # episodes at the start and at the end whose win rates are compared


@dataclass
class DemoOptions:
    """What `run_demo` does; the CLI flags map onto these fields one to one."""

    minutes: float = DEFAULT_MINUTES  # wall-time budget of the whole run (ignored when episodes > 0)
    episodes: int = 0  # > 0: play exactly this many episodes instead of a time budget
    out: Path | None = None  # run directory (default runs/demo-<timestamp>)
    seed: int = 0
    blue: str = "random"  # the blue team's pilot
    t_max: int | None = None  # steps per episode (default: the arena's, 100)
    learner: dict[str, Any] = field(default_factory=dict)  # LearnerConfig overrides on top of DEMO_LEARNER
    publish_every_updates: int = PUBLISH_EVERY_UPDATES
    baselines: bool = True  # evaluate fixed red teams and the exported policy in the core at the end
    progress: bool | None = None  # live console line: None = a refreshed line on a terminal, else periodic
    command: str = ""  # recorded in the exported policy's provenance


class DemoError(RuntimeError):
    """The demo could not run to its end; the text says what failed and where its log is."""


# --- the swarm file ---------------------------------------------------------------------------------
def learner_config_dict(opts: DemoOptions) -> dict[str, Any]:
    """The demo's LearnerConfig overrides (validated against LearnerConfig before anything starts)."""
    from .config import LearnerConfig

    data = {**DEMO_LEARNER, **opts.learner}
    LearnerConfig.for_algorithm(ALGORITHM, data)  # ValueError naming the field
    return data


def build_swarm(opts: DemoOptions, run_dir: Path) -> dict[str, Any]:
    """The demo's swarm file (a plain dict, as written to run_dir/swarm.yaml); paths are absolute."""
    run_dir = run_dir.resolve()
    n_agents = len(uav_names(ArenaParams().n_red, ArenaParams().n_blue))
    arena_params: dict[str, Any] = {
        # six agents + the recorder + the demo's start gate (see the module docstring)
        "start_min_subscribers": n_agents + 2,
        # and the learner + the recorder on the transitions: batches sent before the learner matched the
        # arena would never reach it (under load its reader can lag its state reader)
        "start_min_transition_subscribers": 2,
        "start_wait_s": 3600.0,  # the demo decides when to give up (GATE_TIMEOUT_S)
        "max_learner_backlog": MAX_LEARNER_BACKLOG,
        "learner_prefix": LEARNER_PREFIX,
    }
    if opts.t_max is not None:
        arena_params["t_max"] = int(opts.t_max)
    return {
        "episodes": opts.episodes if opts.episodes > 0 else UNLIMITED_EPISODES,
        "on_failure": "stop",
        "grace_s": 20.0,  # the learner's shutdown checkpoint and the recorder's last chunk, on busy cores
        "learner_prefix": LEARNER_PREFIX,
        "arenas": [
            {
                "namespace": ARENA_NS.strip("/"),
                "seed": opts.seed,
                "params": arena_params,
                "red": {"policy": "actor", "live_weights": True, "explore": True},
                "blue": {"policy": opts.blue},
                "recorder": {"params": {"output": str(run_dir / "bag")}},
            }
        ],
        "learner": {
            "params": {
                "algorithm": ALGORITHM,
                "config_file": str(run_dir / "learner.yaml"),
                "checkpoint_dir": str(run_dir / "checkpoints"),
                "publish_every_updates": int(opts.publish_every_updates),
                "checkpoint_every_s": 60.0,
                "status_period": LEARNER_STATUS_PERIOD_S,
                "seed": opts.seed,
            }
        },
    }


def write_run_files(opts: DemoOptions, run_dir: Path) -> SwarmConfig:
    """learner.yaml and swarm.yaml into the run directory; the swarm file validated by the swarm runner."""
    run_dir.mkdir(parents=True, exist_ok=True)
    learner = learner_config_dict(opts)
    (run_dir / "learner.yaml").write_text(
        "# LearnerConfig overrides of the demo (uav_duel_learner.demo.DEMO_LEARNER + --learner-config)\n"
        + yaml.safe_dump(learner, sort_keys=True)
    )
    swarm = build_swarm(opts, run_dir)
    (run_dir / "swarm.yaml").write_text(
        "# The demo's swarm: python -m uav_duel_agents.swarm THIS (docs/agents.md); written by the demo\n"
        + yaml.safe_dump(swarm, sort_keys=False)
    )
    return load_swarm_file(run_dir / "swarm.yaml")


# --- the listening node ---------------------------------------------------------------------------
def _counters(msg: Any) -> dict[str, int]:
    return dict(zip(msg.counter_names, (int(v) for v in msg.counter_values), strict=False))


def make_monitor(red: list[str]) -> Any:
    """The demo's rclpy node (built here so that importing this module does not need rclpy)."""
    from rclpy.node import Node

    from uav_duel_msgs.msg import ArenaState, EpisodeResult, NodeStatus, TrainingStatus

    class DemoMonitor(Node):
        """Listens to the learner, the arena and the red agents; opens the arena's start gate."""

        def __init__(self) -> None:
            super().__init__("demo")
            self.red = red
            self.training: Any = None  # last TrainingStatus
            self.learner_counters: dict[str, int] = {}
            self.arena_counters: dict[str, int] = {}
            self.agent_counters: dict[str, dict[str, int]] = {}
            self.versions_seen: dict[str, list[int]] = {n: [] for n in red}  # distinct, in arrival order
            self.results: dict[int, int] = {}  # episode -> winner
            self.result_times: list[float] = []
            self.arena_started_at: float | None = None
            self.steps_rate, self.updates_rate = WindowRate(), WindowRate()
            self._gate: Any = None
            qos = ros_io.STATUS_QOS
            self.create_subscription(
                TrainingStatus, ros_io.training_status_topic(LEARNER_PREFIX), self._on_training, qos
            )
            self.create_subscription(
                NodeStatus, ros_io.learner_node_status_topic(LEARNER_PREFIX), self._on_learner, qos
            )
            self.create_subscription(
                NodeStatus, ros_io.arena_topic(ARENA_NS, ros_io.ARENA_STATUS_TOPIC), self._on_arena, qos
            )
            self.create_subscription(
                EpisodeResult,
                ros_io.arena_topic(ARENA_NS, ros_io.EPISODE_RESULT_TOPIC),
                self._on_result,
                ros_io.RESULT_QOS,
            )
            for name in red:
                self.create_subscription(
                    NodeStatus,
                    ros_io.arena_topic(ARENA_NS, ros_io.agent_status_topic(name)),
                    lambda msg, name=name: self._on_agent(name, msg),
                    qos,
                )
            self._state_type = ArenaState

        def _on_training(self, msg: Any) -> None:
            self.training = msg
            self.updates_rate.add(time.monotonic(), float(msg.updates))

        def _on_learner(self, msg: Any) -> None:
            self.learner_counters = _counters(msg)

        def _on_arena(self, msg: Any) -> None:
            self.arena_counters = _counters(msg)
            self.steps_rate.add(time.monotonic(), float(self.arena_counters.get("steps", 0)))

        def _on_agent(self, name: str, msg: Any) -> None:
            c = _counters(msg)
            self.agent_counters[name] = c
            v = c.get("policy_version", 0)
            seen = self.versions_seen[name]
            if v and (not seen or seen[-1] != v):
                seen.append(v)

        def _on_result(self, msg: Any) -> None:
            if int(msg.episode) not in self.results:
                self.results[int(msg.episode)] = int(msg.winner)
                self.result_times.append(time.monotonic())

        def ready(self) -> bool:
            """The learner reports in and every red agent flies its weights (version >= 1)."""
            return self.training is not None and all(
                self.agent_counters.get(n, {}).get("policy_version", 0) >= 1 for n in self.red
            )

        def waiting_for(self) -> str:
            missing = [] if self.training is not None else ["the learner"]
            missing += [n for n in self.red if self.agent_counters.get(n, {}).get("policy_version", 0) < 1]
            return ", ".join(missing) or "the arena"

        def open_gate(self) -> None:
            """Subscribe to the arena's state: the last subscriber the arena waits for before it starts."""
            if self._gate is None:
                self._gate = self.create_subscription(
                    self._state_type,
                    ros_io.arena_topic(ARENA_NS, ros_io.ARENA_STATE_TOPIC),
                    self._on_state,
                    ros_io.STATE_QOS,
                )

        def _on_state(self, _msg: Any) -> None:
            if self.arena_started_at is None:
                self.arena_started_at = time.monotonic()

        def close_gate(self) -> None:
            """Once the arena runs the gate has done its job (its every-step messages cost CPU)."""
            if self._gate is not None and self.arena_started_at is not None:
                self.destroy_subscription(self._gate)
                self._gate = False  # closed for good

    return DemoMonitor()


# --- the run ---------------------------------------------------------------------------------------
@dataclass
class DemoResult:
    """What the demo measured and wrote (also run_dir/demo.json)."""

    run_dir: Path
    figures: dict[str, Any]
    bag: Path
    report: Path
    policy: Path


def _fmt_s(s: float) -> str:
    s = max(0, round(s))
    return f"{s // 60}:{s % 60:02d}"


class _Console:
    """The live line: refreshed in place on a terminal, else printed every STATUS_EVERY_S seconds."""

    def __init__(self, live: bool) -> None:
        self.live = live
        self.last = 0.0
        self.width = 0

    def show(self, text: str, force: bool = False) -> None:
        now = time.monotonic()
        if self.live:
            if force or now - self.last >= 0.5:
                sys.stdout.write("\r" + text.ljust(self.width))
                sys.stdout.flush()
                self.width = len(text)
                self.last = now
        elif force or now - self.last >= STATUS_EVERY_S:
            print(text, flush=True)
            self.last = now

    def done(self) -> None:
        if self.live and self.width:
            sys.stdout.write("\n")
            sys.stdout.flush()
            self.width = 0


def status_line(mon: Any, elapsed: float, budget: float | None, episodes_target: int) -> str:
    tr = mon.training
    n = len(mon.results)
    wr = f"{tr.win_rate:.3f}" if tr is not None and tr.episodes else "  -  "
    tau = f"{tr.tau_exp:.3f}" if tr is not None else "-"
    ver = max(tr.policy_versions) if tr is not None and len(tr.policy_versions) else 0
    when = f"{_fmt_s(elapsed)}/{_fmt_s(budget)}" if budget else _fmt_s(elapsed)
    ep = f"{n}/{episodes_target}" if episodes_target else f"{n}"
    return (
        f"[demo {when}] episode {ep}  W200 {wr}  tau_exp {tau}  weights v{ver}  "
        f"{mon.steps_rate.rate():.0f} steps/s  {mon.updates_rate.rate():.1f} updates/s"
    )


def _tail(path: Path, lines: int = 25) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
    except OSError:
        return ""


def run_demo(opts: DemoOptions) -> DemoResult:
    """Run the whole demo (see the module docstring); DemoError if a node died or never came up."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    run_dir = (opts.out or Path("runs") / f"demo-{_dt.datetime.now().strftime('%Y%m%d-%H%M%S')}").resolve()
    if (run_dir / "bag").exists():
        raise DemoError(f"{run_dir}/bag exists already: choose another --out")
    config = write_run_files(opts, run_dir)
    red = uav_names(ArenaParams().n_red, ArenaParams().n_blue)[: ArenaParams().n_red]
    swarm_log_path = run_dir / "swarm.log"
    budget = None if opts.episodes > 0 else opts.minutes * 60.0
    live = sys.stdout.isatty() if opts.progress is None else opts.progress
    console = _Console(live)

    # Our own signal handling: Ctrl-C ends the training early but still writes the report and the policy;
    # a second Ctrl-C stops at once.
    stop_requests: list[int] = []
    old_handlers = {
        s: signal.signal(s, lambda sig, _f: stop_requests.append(sig))
        for s in (signal.SIGINT, signal.SIGTERM)
    }
    swarm_logger = logging.getLogger("uav_duel_agents.swarm")
    with swarm_log_path.open("w") as swarm_log:
        file_handler = logging.StreamHandler(swarm_log)
        file_handler.setFormatter(logging.Formatter("[swarm] %(message)s"))
        swarm_logger.addHandler(file_handler)
        swarm_logger.propagate = False  # its start/stop lines go to swarm.log; failures are raised here
        swarm = Swarm(config, out=swarm_log)
        print(
            f"demo: {len(config.processes)} node processes (arena, 6 agents, learner, recorder) -> {run_dir}"
        )
        print(f"demo: every node's output goes to {swarm_log_path}")
        t_launch = time.monotonic()
        swarm.start()  # every fork happens before rclpy starts its threads in this process
        mon = None
        try:
            rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
            mon = make_monitor(red)
            executor = SingleThreadedExecutor()
            executor.add_node(mon)
            figures = _supervise(opts, swarm, mon, executor, console, budget, stop_requests, t_launch)
        except DemoError as e:
            console.done()
            swarm.stop()
            raise DemoError(f"{e}\n--- last lines of {swarm_log_path} ---\n{_tail(swarm_log_path)}") from None
        finally:
            console.done()
            swarm.stop()  # what is still running: SIGINT, SIGKILL after grace_s, everything reaped
            if mon is not None:
                mon.destroy_node()
            rclpy.try_shutdown()
            swarm_logger.removeHandler(file_handler)
            swarm_logger.propagate = True
            for s, h in old_handlers.items():
                signal.signal(s, h)
    codes = {c.spec.name: c.popen.returncode for c in swarm.children}
    bad = {k: v for k, v in codes.items() if v != 0}
    if bad:
        log.warning("nodes that exited non-zero at the stop: %s (see %s)", bad, swarm_log_path)
    figures["exit_codes"] = codes
    return _finish(opts, run_dir, figures)


def _supervise(
    opts: DemoOptions,
    swarm: Swarm,
    mon: Any,
    executor: Any,
    console: _Console,
    budget: float | None,
    stop_requests: list[int],
    t_launch: float,
) -> dict[str, Any]:
    """Gate, train, end at an episode boundary; returns the live figures. DemoError when a node dies."""
    arena = next(c for c in swarm.children if c.spec.role == "arena")
    phase = "gate"  # gate -> run -> ending (deadline passed: stop at the next episode end) -> done
    t_train = None
    ending_after = 0  # episodes done when the deadline passed
    gate_msg_at = 0.0
    reason = ""
    while True:
        executor.spin_once(timeout_sec=0.05)
        now = time.monotonic()
        for child in swarm.children:
            rc = child.popen.poll()
            if rc is None or (child is arena and rc == 0):
                continue
            raise DemoError(f"{child.spec.name} (pid {child.pid}) exited with code {rc} during the demo")
        if len(stop_requests) > 1:
            raise DemoError("stopped by a second Ctrl-C: no report")
        if phase == "gate":
            if mon.ready():
                mon.open_gate()
            if mon.arena_started_at is not None:
                phase, t_train = "run", mon.arena_started_at
                mon.close_gate()
                console.done()
                if budget is not None:  # what the start-up and the report reserve leave of the budget
                    budget = max(MIN_TRAIN_S, budget - (t_train - t_launch) - REPORT_RESERVE_S)
                print(
                    f"demo: learner and agents up after {now - t_launch:.0f} s; training "
                    + (
                        f"for {_fmt_s(budget)} (of {opts.minutes:g} min in all)"
                        if budget
                        else f"for {opts.episodes} episodes"
                    )
                    + " (the first episodes are the learner's warm-up: the untrained policy)",
                    flush=True,
                )
            elif stop_requests:
                raise DemoError("stopped by Ctrl-C before the arena started")
            elif now - t_launch > GATE_TIMEOUT_S:
                raise DemoError(f"still waiting for {mon.waiting_for()} after {GATE_TIMEOUT_S:.0f} s")
            elif now - gate_msg_at > 10.0:
                gate_msg_at = now
                console.show(f"[demo] waiting for {mon.waiting_for()} ({now - t_launch:.0f} s)", force=True)
            continue
        assert t_train is not None
        console.show(status_line(mon, now - t_train, budget, opts.episodes))
        if arena.popen.poll() is not None:  # played its episodes (or stopped below)
            reason = reason or f"{opts.episodes} episodes played"
            break
        if phase == "run":
            if stop_requests:
                reason = "stopped by Ctrl-C"
                arena.signal_group(signal.SIGINT)
                phase = "ending"
            elif budget is not None and now - t_train >= budget:
                phase, ending_after = "ending", len(mon.results)
                reason = f"time budget of {opts.minutes:g} min: {_fmt_s(budget)} of training"
        elif phase == "ending" and len(mon.results) > ending_after and arena.popen.poll() is None:
            arena.signal_group(signal.SIGINT)  # right after an episode end: the bag holds whole episodes
            ending_after = 1 << 62
    t_end = time.monotonic()
    console.show(status_line(mon, t_end - t_train, budget, opts.episodes), force=True)
    console.done()
    # Let the learner take the last batch and episode result before it is stopped.
    steps = mon.arena_counters.get("steps", 0)
    deadline = time.monotonic() + END_WAIT_S
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)
        tr = mon.training
        if tr is not None and tr.episodes >= len(mon.results) and tr.env_steps >= steps:
            break
    tr = mon.training
    train_s = t_end - t_train
    return {
        "reason": reason,
        "train_wall_s": round(train_s, 1),
        "startup_s": round(t_train - t_launch, 1),
        "episodes_seen": len(mon.results),
        "arena_steps": int(mon.arena_counters.get("steps", 0)),
        "arena_actions_defaulted": int(mon.arena_counters.get("actions_defaulted", 0)),
        "steps_per_s": round(mon.arena_counters.get("steps", 0) / max(train_s, 1e-9), 1),
        "learner_updates": int(tr.updates) if tr is not None else 0,
        "updates_per_s": round((tr.updates if tr is not None else 0) / max(train_s, 1e-9), 2),
        "learner_episodes": int(tr.episodes) if tr is not None else 0,
        "learner_env_steps": int(tr.env_steps) if tr is not None else 0,
        "learner_w200_final": float(tr.win_rate) if tr is not None else float("nan"),
        "tau_exp_final": float(tr.tau_exp) if tr is not None else float("nan"),
        "weights_version_final": int(max(tr.policy_versions))
        if tr is not None and len(tr.policy_versions)
        else 0,
        "learner_counters": dict(mon.learner_counters),
        "agent_versions_seen": {n: list(v) for n, v in mon.versions_seen.items()},
        "agent_weights_accepted": {
            n: int(c.get("weights_accepted", 0)) for n, c in mon.agent_counters.items()
        },
        "agent_weights_rejected": {
            n: int(c.get("weights_rejected", 0)) for n, c in mon.agent_counters.items()
        },
    }


def win_rates(wins: list[int], window: int = COMPARE_WINDOW) -> tuple[int, float, float]:
    """(k, win rate of the first k episodes, of the last k): k = window, or half the episodes if fewer."""
    k = min(window, len(wins) // 2) or len(wins)
    if not wins:
        return 0, float("nan"), float("nan")
    return k, sum(wins[:k]) / k, sum(wins[-k:]) / k


def _export_policy(run_dir: Path, opts: DemoOptions) -> Path:
    """The red actors of the learner's last checkpoint as a policy file (the learner node's export)."""
    from uav_duel_sim.core.params import N_ACTIONS

    from .learner_node import load_learner_config
    from .node_core import DistributedLearner, NodeSettings, export_policy, latest_checkpoint, load_checkpoint

    ckpt = latest_checkpoint(run_dir / "checkpoints")
    if ckpt is None:
        raise DemoError(f"the learner wrote no checkpoint into {run_dir / 'checkpoints'}")
    cfg = load_learner_config(str(run_dir / "learner.yaml"), ALGORITHM, -1.0)
    p = ArenaParams()
    core = DistributedLearner(cfg, p.n_red, p.n_blue, p.obs_dim, N_ACTIONS, NodeSettings(), opts.seed)
    load_checkpoint(ckpt, core)
    red = uav_names(p.n_red, p.n_blue)[: p.n_red]
    return export_policy(run_dir / "policy.safetensors", core, red, command=opts.command)


def _baselines(
    policy: Path, blue: str, seed: int, t_max: int | None, episodes: int = 400
) -> dict[str, float]:
    """Win rates of fixed red teams and of the exported policy (greedy) vs the blue pilot, in the core."""
    from .evaluation import evaluate
    from .opponents import file_policy, pilot_policy

    params = ArenaParams(**({"t_max": t_max} if t_max else {}))
    opp = pilot_policy(blue, params)
    out = {
        f"{name}_red": evaluate(pilot_policy(name, params), opp, episodes, seed + 1, params)["win_rate"]
        for name in ("random", "idle", "scripted")
    }
    out["demo_policy_greedy"] = evaluate(file_policy(policy, greedy=True), opp, episodes, seed + 1, params)[
        "win_rate"
    ]
    return out


def _finish(opts: DemoOptions, run_dir: Path, figures: dict[str, Any]) -> DemoResult:
    """Report from the bag, the policy file from the checkpoint, the printed figures, demo.json."""
    from uav_duel_sim.bag import analyze

    bag, report = run_dir / "bag", run_dir / "report"
    report.mkdir(parents=True, exist_ok=True)
    with (report / "table.txt").open("w") as f, contextlib.redirect_stdout(f):
        rc = analyze.main(
            [str(bag), "--out", str(report), "--window", str(COMPARE_WINDOW), "--table-limit", "0"]
        )
    if rc != 0:
        raise DemoError(f"analyze {bag} failed (exit code {rc}); see {report / 'table.txt'}")
    rows = json.loads((report / "episodes.json").read_text())["episodes"]
    wins = [int(r["red_win"]) for r in rows]
    k, start, end = win_rates(wins)
    p = ArenaParams()
    names = uav_names(p.n_red, p.n_blue)
    hits_red = sum(int(r[f"hits_{n}"]) for r in rows for n in names[: p.n_red])
    hits_blue = sum(int(r[f"hits_{n}"]) for r in rows for n in names[p.n_red :])
    policy = _export_policy(run_dir, opts)
    from uav_duel_agents.policy_file import load_policy

    figures.update(
        policy_version=int(load_policy(policy).metadata.get("policy_version", 0)),
        bag_episodes=len(rows),
        compare_window=k,
        win_rate_start=start,
        win_rate_end=end,
        win_rate_all=sum(wins) / len(wins) if wins else float("nan"),
        red_hits=hits_red,
        blue_hits=hits_blue,
        load_average=os.getloadavg()[0],
    )
    if opts.baselines:
        figures["core_baselines"] = _baselines(policy, opts.blue, opts.seed, opts.t_max)
    (run_dir / "demo.json").write_text(json.dumps(figures, indent=1, default=str))
    _print_figures(opts, run_dir, figures, bag, report, policy)
    return DemoResult(run_dir, figures, bag, report, policy)


def _print_figures(
    opts: DemoOptions, run_dir: Path, f: dict[str, Any], bag: Path, report: Path, policy: Path
) -> None:
    def rel(p: Path) -> str:
        """Relative to the working directory when under it (the README's runs/...), else absolute."""
        try:
            return str(p.resolve().relative_to(Path.cwd().resolve()))
        except ValueError:
            return str(p)

    n, k = f["bag_episodes"], f["compare_window"]
    print(f"\ndemo done ({f['reason']}): {n} episodes in {f['train_wall_s']:.0f} s of training "
          f"(+{f['startup_s']:.0f} s start-up), load average {f['load_average']:.1f} on {os.cpu_count()} CPUs")  # fmt: skip
    print(f"  red win rate vs {opts.blue} blue: first {k} episodes {f['win_rate_start']:.2f}  ->  "
          f"last {k} episodes {f['win_rate_end']:.2f}   (learner's W200 at the end {f['learner_w200_final']:.2f})")  # fmt: skip
    if f["learner_updates"] == 0:
        print("  (the learner was still in its warm-up: no update yet, so any difference is chance)")
    elif n >= 2 and not f["win_rate_end"] > f["win_rate_start"] + 0.1:
        print("  (no clear improvement in this run: a longer run shows more, e.g. --minutes 10)")
    b = f.get("core_baselines")
    if b:
        print(f"  for comparison, 400 episodes in the core vs {opts.blue} blue: random red {b['random_red']:.2f}, "
              f"idle (HOLD) red {b['idle_red']:.2f}, scripted red {b['scripted_red']:.2f}; "
              f"the final policy flown greedily {b['demo_policy_greedy']:.2f}")  # fmt: skip
    print(f"  throughput: {f['steps_per_s']:.0f} arena steps/s, {f['updates_per_s']:.1f} learner updates/s "
          f"({f['learner_updates']} updates, {f['learner_env_steps']} transitions learned from, "
          f"{f['learner_counters'].get('batches_lost', 0)} batches lost, "
          f"{f['learner_counters'].get('updates_skipped', 0)} updates written off)")  # fmt: skip
    flown = ", ".join(
        f"{a} {len(v)} versions (last v{v[-1] if v else 0})" for a, v in f["agent_versions_seen"].items()
    )
    print(f"  weights: red agents flew {flown}; the policy file holds v{f['policy_version']}; "
          f"hits red {f['red_hits']} / blue {f['blue_hits']}")  # fmt: skip
    print(f"  bag:     {rel(bag)}")
    print(
        f"  report:  {rel(report)}/ (win_rate.png, uav_rewards.png, trajectory_*.png, episodes.csv, table.txt)"
    )
    print(f"  policy:  {rel(policy)}   fly it: python -m uav_duel_agents.fly --policy {rel(policy)}")
    print(f"  figures: {rel(run_dir / 'demo.json')}")


# --- CLI --------------------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m uav_duel_learner.demo", description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--minutes",
        type=float,
        default=DEFAULT_MINUTES,
        help="wall-time budget of the whole run, start-up and report included (default 5)",
    )
    ap.add_argument(
        "--episodes", type=int, default=0, help="play exactly N episodes instead of a time budget"
    )
    ap.add_argument("--out", type=Path, default=None, help="run directory (default runs/demo-<timestamp>)")
    ap.add_argument("--seed", type=int, default=0, help="arena spawns, agents, learner (default 0)")
    ap.add_argument("--blue", choices=("random", "scripted", "idle"), default="random", help="blue pilot")
    ap.add_argument("--t-max", type=int, default=None, help="steps per episode (default the arena's 100)")
    ap.add_argument("--learner-config", type=Path, default=None,
                    help="YAML of LearnerConfig fields on top of the demo's schedule (DEMO_LEARNER)")  # fmt: skip
    ap.add_argument(
        "--publish-every", type=int, default=PUBLISH_EVERY_UPDATES, help="updates per weights version"
    )
    ap.add_argument("--no-baselines", action="store_true", help="skip the comparison runs in the core")
    ap.add_argument("--no-progress", action="store_true", help="periodic status lines instead of a live line")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    if not (math.isfinite(args.minutes) and args.minutes > 0):
        ap.error(f"--minutes {args.minutes}: must be > 0")
    if args.episodes < 0 or args.seed < 0 or args.publish_every < 1:
        ap.error("--episodes and --seed must be >= 0, --publish-every >= 1")
    learner: dict[str, Any] = {}
    if args.learner_config is not None:
        try:
            learner = yaml.safe_load(args.learner_config.read_text()) or {}
        except (OSError, yaml.YAMLError) as e:
            ap.error(f"--learner-config {args.learner_config}: {e}")
        if not isinstance(learner, dict):
            ap.error(f"--learner-config {args.learner_config}: expected a mapping of LearnerConfig fields")
    opts = DemoOptions(
        minutes=args.minutes,
        episodes=args.episodes,
        out=args.out,
        seed=args.seed,
        blue=args.blue,
        t_max=args.t_max,
        learner=learner,
        publish_every_updates=args.publish_every,
        baselines=not args.no_baselines,
        progress=False if args.no_progress else None,
        command=shlex.join(
            ["python", "-m", "uav_duel_learner.demo", *(sys.argv[1:] if argv is None else argv)]
        ),
    )
    try:
        run_demo(opts)
    except ValueError as e:  # a bad learner config value or swarm field: named by the message
        log.error("bad configuration: %s", e)
        return 2
    except DemoError as e:
        log.error("demo failed: %s", e)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
