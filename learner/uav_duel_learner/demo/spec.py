"""What the demo runs: its options, the two recipes, the swarm file and the learner config it writes.

Two recipes, one per algorithm family (`DemoOptions.algo`):

- **mappo** (the default, issue 15/16): the recipe of experiments/protocols/mappo_fight.yaml through ROS.
  One arena node stepping `MAPPO_N_ENVS` arenas in lockstep, six agent processes each acting for its UAV in
  all of them (red: the learner's live weights, sampled; blue: the opponents' schedule the arena announces),
  the MAPPO learner node (one PPO update per round of rollouts, new weights after every update) and the
  recorder keeping `MAPPO_RECORD_ENVS` of the arenas. The opponents: random blue until the red team lands
  `GATE_HITS` hits per episode, then half the arenas against the scripted pursuit pilot and half against
  random (`MAPPO_OPPONENTS`). The learner: the recipe's PPOConfig; each round waits for the weights learnt
  from the one before (synchronous PPO, `wait_for_weights`).
- **the MADDPG family** (`--algo cm-maddpg` etc., the demo before MAPPO): one arena, the learner's replay
  buffer and update ratio (`DEMO_LEARNER`), blue flying one pilot.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from uav_duel_agents.swarm import SwarmConfig, load_swarm_file
from uav_duel_sim import ros_topics
from uav_duel_sim.core.params import ArenaParams, uav_names
from uav_duel_sim.core.schedule import parse_pilot_schedule

from ..config import ALGORITHMS, ON_POLICY_ALGORITHMS, LearnerConfig, PPOConfig

ARENA_NS = "/arena1"
LEARNER_PREFIX = ros_topics.DEFAULT_LEARNER_PREFIX
DEFAULT_ALGO = "mappo"
DEFAULT_MINUTES = {"mappo": 10.0, "maddpg-family": 5.0}
UNLIMITED_EPISODES = 1_000_000_000  # the swarm file needs a number; the time budget ends the run first

# --- the MAPPO recipe (experiments/protocols/mappo_fight.yaml, through ROS) ----------------------------
MAPPO_N_ENVS = 256  # arenas per arena node: 25,600 arena-steps per round of 100-step episodes
GATE_HITS = 4.0  # red hits per episode (a round's mean) that end the random-blue phase
# Unlike the headless recipe (at most 25,600 episodes of random blue), no cap on the first phase: a demo's
# budget ends before a cap would matter, and a team put against scripted blue before it has learned to hit
# learns to evade instead (docs/RESULTS.md "Learners that fight"; the demo's runs with the cap did that).
MAPPO_OPPONENTS: list[dict[str, Any]] = [
    {"episodes": None, "until_red_hits": GATE_HITS, "opponents": "random"},
    {"episodes": None, "opponents": {"scripted": 1, "random": 1}},
]
MAPPO_RECORD_ENVS = [0, MAPPO_N_ENVS - 1]  # arena 0: random, then scripted; the last: random throughout
# Synchronous PPO through ROS: the arena holds each round until the learner has published the weights learnt
# from the last one (`wait_for_weights`), so every round is flown by the newest weights, as in the headless
# trainer. The learner is the slower part on two cores either way; overlapping collection with learning
# (the arena one or two rounds ahead) made the data one or two versions stale and, in three 10-minute runs,
# none left "stop firing" by 25,000 episodes where the headless seeds had by 10,000-17,000. The learner gets
# two torch threads: while it learns, the arena and the agents wait. MAPPO_MAX_POLICY_LAG stays as a guard.
MAPPO_MAX_POLICY_LAG = 3
MAPPO_TORCH_THREADS = 2

# --- the MADDPG family's demo (one arena, replay buffer) ------------------------------------------------
#: Table 3 / LearnerConfig defaults except these (docs/learner.md). Chosen so that learning shows within five
#: minutes on two shared cores: batch 256 costs a third of batch 1024 per update (benchmarks/bench_update.py),
#: 1/8 update per transition keeps the learner within what is left of the CPU next to the arena and six
#: agents, K_meta 100 gives a few Reptile steps in a few hundred episodes. warmup_steps stays the default
#: 5,000: the first 50 episodes (100 steps each) are flown by the untrained policy, the honest "start".
DEMO_LEARNER: dict[str, Any] = {
    "batch_size": 256,
    "updates_per_step": 0.125,
    "k_meta": 100,
    "warmup_steps": 5000,
    "buffer_size": 100_000,
}
PUBLISH_EVERY_UPDATES = 25  # a new weights version about every episode at the single arena's rates
# Back-pressure (docs/learner-node.md): the arena holds its next episode while the learner is more than this
# many updates behind, so the run keeps the schedule's update ratio. 200 = 16 episodes of credit at 1/8 per
# transition; far below the learner's max_update_backlog (1000), so nothing is written off.
MAX_LEARNER_BACKLOG = 200
LEARNER_STATUS_PERIOD_S = 0.25  # the arena sees the backlog fall within this


@dataclass
class DemoOptions:
    """What `run_demo` does; the CLI flags map onto these fields one to one."""

    algo: str = DEFAULT_ALGO  # mappo | maddpg | critic-maddpg | meta-maddpg | cm-maddpg
    minutes: float | None = None  # wall-time budget of the whole run (None: the recipe's default)
    episodes: int = 0  # > 0: play this many episodes (whole rounds of n_envs) instead of a time budget
    out: Path | None = None  # run directory (default runs/demo-<timestamp>)
    seed: int = 0
    blue: str | None = None  # one blue pilot for the whole run (default: mappo the schedule, else random)
    opponents: list[dict[str, Any]] | None = None  # mappo: the opponents' schedule (default MAPPO_OPPONENTS)
    t_max: int | None = None  # steps per episode (default: the arena's, 100)
    n_envs: int | None = None  # arenas per round (default: mappo 256, the MADDPG family 1)
    learner: dict[str, Any] = field(default_factory=dict)  # learner config fields over the recipe's
    publish_every_updates: int | None = None
    baselines: bool = True  # evaluate fixed red teams and the exported policy in the core at the end
    progress: bool | None = None  # live console line: None = a refreshed line on a terminal, else periodic
    command: str = ""  # recorded in the exported policy's provenance
    insecure: bool = False  # no keys for the run (the swarm's --insecure): nothing is authenticated

    @property
    def on_policy(self) -> bool:
        return self.algo in ON_POLICY_ALGORITHMS

    @property
    def budget_minutes(self) -> float:
        if self.minutes is not None:
            return self.minutes
        return DEFAULT_MINUTES["mappo" if self.on_policy else "maddpg-family"]

    @property
    def envs(self) -> int:
        return self.n_envs if self.n_envs is not None else (MAPPO_N_ENVS if self.on_policy else 1)

    @property
    def params(self) -> ArenaParams:
        return ArenaParams(**({"t_max": self.t_max} if self.t_max else {}))

    def validate(self) -> None:
        if self.algo not in (*ALGORITHMS, *ON_POLICY_ALGORITHMS):
            raise ValueError(
                f"algo: {self.algo!r} is not one of {sorted((*ALGORITHMS, *ON_POLICY_ALGORITHMS))}"
            )
        if self.on_policy and self.envs < 2:
            raise ValueError("n_envs: mappo learns from the batched arena's rollouts (n_envs >= 2)")
        if self.blue is not None and self.blue not in ("random", "scripted", "idle"):
            raise ValueError(f"blue: {self.blue!r} is not a pilot (random, scripted, idle)")
        if self.opponents is not None:
            if not self.on_policy or self.blue is not None:
                raise ValueError("opponents: a schedule is the batched (mappo) demo's, without --blue")
            parse_pilot_schedule(self.opponents, gates=True, what="opponents")


def learner_config_dict(opts: DemoOptions) -> dict[str, Any]:
    """The demo's learner config fields (validated before anything starts; ValueError naming the field)."""
    if opts.on_policy:
        data = dict(opts.learner)  # PPOConfig defaults: the headless recipe's
        PPOConfig.from_dict(data)
        return data
    data = {**DEMO_LEARNER, **opts.learner}
    LearnerConfig.for_algorithm(opts.algo, data)
    return data


def red_names() -> list[str]:
    p = ArenaParams()
    return uav_names(p.n_red, p.n_blue)[: p.n_red]


def build_swarm(opts: DemoOptions, run_dir: Path) -> dict[str, Any]:
    """The demo's swarm file (a plain dict, as written to run_dir/swarm.yaml); paths are absolute."""
    opts.validate()
    run_dir = run_dir.resolve()
    n_agents = len(uav_names(ArenaParams().n_red, ArenaParams().n_blue))
    arena_params: dict[str, Any] = {
        # six agents + the recorder + the demo's start gate (see run.py)
        "start_min_subscribers": n_agents + 2,
        # and the learner + the recorder on the transitions: batches sent before the learner matched the
        # arena would never reach it (under load its reader can lag its state reader)
        "start_min_transition_subscribers": 2,
        "start_wait_s": 3600.0,  # the demo decides when to give up (run.GATE_TIMEOUT_S)
        "learner_prefix": LEARNER_PREFIX,
    }
    if opts.t_max is not None:
        arena_params["t_max"] = int(opts.t_max)
    learner_params: dict[str, Any] = {
        "algorithm": opts.algo,
        "config_file": str(run_dir / "learner.yaml"),
        "checkpoint_dir": str(run_dir / "checkpoints"),
        "checkpoint_every_s": 60.0,
        "status_period": LEARNER_STATUS_PERIOD_S,
        "seed": opts.seed,
    }
    arena: dict[str, Any] = {
        "namespace": ARENA_NS.strip("/"),
        "seed": opts.seed,
        "params": arena_params,
        "red": {"policy": "actor", "live_weights": True, "explore": True},
        "recorder": {"params": {"output": str(run_dir / "bag")}},
    }
    if opts.on_policy:
        n = opts.envs
        arena_params.update(n_envs=n, wait_for_weights=True)
        if opts.blue is None:
            arena["opponents"] = opts.opponents if opts.opponents is not None else MAPPO_OPPONENTS
            arena["blue"] = {"policy": "schedule"}
        else:
            arena["blue"] = {"policy": opts.blue}
        arena["recorder"]["params"]["record_envs"] = sorted({0, n - 1})
        t_max = opts.t_max or ArenaParams().t_max
        learner_params.update(
            min_rollout_steps=n * t_max,
            t_max=t_max,
            t_cool=ArenaParams().t_cool,
            max_policy_lag=MAPPO_MAX_POLICY_LAG,
            torch_threads=MAPPO_TORCH_THREADS,
            publish_every_updates=int(opts.publish_every_updates or 1),
        )
    else:
        if opts.envs > 1:
            arena_params["n_envs"] = opts.envs
        arena_params["max_learner_backlog"] = MAX_LEARNER_BACKLOG
        arena["blue"] = {"policy": opts.blue or "random"}
        learner_params["publish_every_updates"] = int(opts.publish_every_updates or PUBLISH_EVERY_UPDATES)
    return {
        "episodes": opts.episodes if opts.episodes > 0 else UNLIMITED_EPISODES,
        "on_failure": "stop",
        "grace_s": 20.0,  # the learner's shutdown checkpoint and the recorder's last chunk, on busy cores
        "learner_prefix": LEARNER_PREFIX,
        "arenas": [arena],
        "learner": {"params": learner_params},
    }


def write_run_files(opts: DemoOptions, run_dir: Path) -> SwarmConfig:
    """learner.yaml and swarm.yaml into the run directory; the swarm file validated by the swarm runner."""
    learner = learner_config_dict(opts)
    swarm = build_swarm(opts, run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    what = (
        "PPOConfig fields (mappo; docs/learner.md)"
        if opts.on_policy
        else "LearnerConfig fields over DEMO_LEARNER"
    )
    (run_dir / "learner.yaml").write_text(
        f"# the demo's learner config: {what} (uav_duel_learner.demo.spec, --learner-config)\n"
        + yaml.safe_dump(learner, sort_keys=True)
    )
    (run_dir / "swarm.yaml").write_text(
        "# The demo's swarm: python -m uav_duel_agents.swarm THIS (docs/agents.md); written by the demo\n"
        + yaml.safe_dump(swarm, sort_keys=False)
    )
    return load_swarm_file(run_dir / "swarm.yaml")
