"""Learner configuration: Table 3 of the paper as defaults, plus every choice the paper leaves open.

One dataclass (`LearnerConfig`) is shared by the headless trainer and the learner node, so a distributed run
follows the same schedule as a headless one. Each field that fills a gap of the paper says so in its comment
and in docs/learner.md ("Choices where the paper is silent"). `from_dict` / `from_yaml` reject unknown keys
and bad values with a ValueError that names the field: a typo in a YAML file must not silently train with a
default.

The four algorithms of the paper are names for combinations of the two switches `critic` and `meta`
(see `ALGORITHMS`); there is one code path, not four copies.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import yaml

from uav_duel_sim.core.features import FEATURE_SETS, RAW
from uav_duel_sim.core.pilots import PILOTS
from uav_duel_sim.core.schedule import Phase, parse_schedule, schedule_to_data

#: algorithm name -> (critic, meta). The only definition of the four names.
ALGORITHMS: dict[str, tuple[str, bool]] = {
    "maddpg": ("mlp", False),
    "critic-maddpg": ("attention", False),
    "meta-maddpg": ("mlp", True),
    "cm-maddpg": ("attention", True),
}

CRITICS = ("mlp", "attention")
ACTIVATIONS = ("relu", "leaky_relu", "sigmoid", "tanh")


def algorithm_name(critic: str, meta: bool) -> str:
    """The paper's name of a switch combination (inverse of ALGORITHMS)."""
    for name, combo in ALGORITHMS.items():
        if combo == (critic, bool(meta)):
            return name
    raise ValueError(f"critic={critic!r}, meta={meta!r} is not one of the four algorithms")


@dataclass(frozen=True)
class LearnerConfig:
    """Hyperparameters of the learner. Defaults: Table 3 where the paper gives a value, else our choice."""

    # --- the two switches -------------------------------------------------------------------------------
    critic: str = "attention"  # "mlp" (MADDPG critic) | "attention" (section 2.2.1, with twin critics)
    meta: bool = True  # Reptile meta-update + adaptive schedule (section 2.2.2)
    twin_q: bool | None = None  # None: twin critics iff critic == "attention" (the paper's pairing)

    # --- Table 3 ----------------------------------------------------------------------------------------
    gamma: float = 0.95
    tau: float = 0.02  # soft target update: theta_t <- tau*theta + (1-tau)*theta_t
    batch_size: int = 1024
    actor_lr: float = 1e-3
    critic_lr: float = 1e-3
    attention_dim: int = 32  # d of z_j, q, k, v
    k_meta: int = 1000  # episodes between Reptile meta-updates (use ~100 in 1,000-episode runs)
    meta_beta: float = 3e-3  # Reptile outer step size beta

    # --- network sizes (paper silent) -------------------------------------------------------------------
    actor_hidden: tuple[int, ...] = (64, 64)  # ReLU MLP, logits out
    critic_hidden: tuple[int, ...] = (64, 64)  # MLP critic hidden layers
    attention_head_hidden: tuple[int, ...] = (64,)  # f([z_i; c_i]) hidden layers of the attention critic
    attention_activation: str = "relu"  # the sigma of z_j = sigma(W_o o_j + W_a a_j)

    # --- policy gradient (paper silent) -----------------------------------------------------------------
    gumbel_tau: float = 1.0  # straight-through Gumbel-softmax temperature (gradient only)
    entropy_coef: float = 0.01  # lambda of Eq. (22) as we define it: L_actor = -Q - lambda * H(pi)
    grad_clip: float = 0.5  # per-network (per agent, per twin) gradient norm clip; 0 disables

    # --- exploration schedule, Eq. (25) (paper silent on tau_0, rho, eta) --------------------------------
    tau0: float = 1.0  # tau_exp when meta is off; the scale of Eq. (25) when on
    rho: float = 4.0
    eta: float = 0.5
    tau_exp_min: float = 0.05  # clip of Eq. (25)'s output, guards against a degenerate rho/eta
    tau_exp_max: float = 2.0
    win_window: int = 200  # W200

    # --- loss weights from the TD-error variance (paper names the input, not the rule) -------------------
    var_ema: float = 0.01  # rate of the running mean of Var(delta) the batch variance is compared to
    entropy_weight_min: float = 0.5  # lambda_t = entropy_coef * clip(Var(delta)/EMA, min, max)
    entropy_weight_max: float = 2.0

    # --- Reptile inner loop (paper silent) ---------------------------------------------------------------
    meta_inner_steps: int = 8  # gradient steps of the inner loop from a copy of theta
    meta_inner_lr: float = 1e-3  # plain SGD on the same actor + critic losses
    meta_recent_episodes: int = 100  # inner loop trains on transitions of the most recent episodes

    # --- data flow (paper silent) -----------------------------------------------------------------------
    buffer_size: int = 200_000  # joint transitions (all UAVs of one arena step)
    warmup_steps: int = 5_000  # transitions collected before the first update
    updates_per_step: float = 0.25  # updates per collected joint transition (ratio, not per vector step)

    # --- beyond the paper: what might get the family past "stop firing" (issue 16; off by default) ---------
    n_step: int = 1  # n-step TD targets sum_k gamma^k r_{t+k} + gamma^n Q'(o_{t+n}) (headless trainer only)
    explore_epsilon: float = 0.0  # exploration floor: a uniform random action with this probability

    def __post_init__(self) -> None:
        _validate(self)

    # ------------------------------------------------------------------------------------------------
    @property
    def twin(self) -> bool:
        """Whether twin critics with the min target are used."""
        return self.critic == "attention" if self.twin_q is None else bool(self.twin_q)

    @property
    def algorithm(self) -> str:
        """The paper's name of this configuration's switches."""
        return algorithm_name(self.critic, self.meta)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> LearnerConfig:
        """Build from a plain dict (e.g. parsed YAML); unknown keys and bad values raise ValueError."""
        return cls(**_fields_from(cls, data, "learner"))

    @classmethod
    def for_algorithm(cls, name: str, overrides: dict[str, Any] | None = None) -> LearnerConfig:
        """Config of one of the four algorithm names; overrides may not contradict the name's switches."""
        if name not in ALGORITHMS:
            raise ValueError(f"algorithm: {name!r} is not one of {sorted(ALGORITHMS)}")
        critic, meta = ALGORITHMS[name]
        data = dict(overrides or {})
        for key, val in (("critic", critic), ("meta", meta)):
            if key in data and data[key] != val:
                raise ValueError(f"{key}: {data[key]!r} contradicts algorithm {name!r} ({key}={val!r})")
            data[key] = val
        return cls.from_dict(data)

    def to_dict(self) -> dict[str, Any]:
        """JSON/YAML-able dict (tuples become lists) that from_dict reads back."""
        out = dataclasses.asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in out.items()}

    def replace(self, **changes: Any) -> LearnerConfig:
        """A copy with some fields changed (validated)."""
        return dataclasses.replace(self, **changes)


def _fields_from(cls: type, data: Any, what: str) -> dict[str, Any]:
    """A config dataclass's keyword arguments from a plain mapping: unknown keys refused, YAML-natural
    types coerced (`_coerce`), both naming the field."""
    if not isinstance(data, dict):
        raise ValueError(f"{what} config must be a mapping, got {type(data).__name__}")
    known = {f.name: f for f in fields(cls)}
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise ValueError(f"unknown {what} config key(s): {', '.join(map(str, unknown))}")
    return {k: _coerce(known[k], v) for k, v in data.items()}


def _coerce(f: dataclasses.Field, value: Any) -> Any:
    """Convert YAML-natural types (lists for tuples, ints for floats); reject the rest, naming the field."""
    name = f.name
    default = f.default
    if isinstance(default, bool) or name == "meta":
        if not isinstance(value, bool):
            raise ValueError(f"{name}: expected true/false, got {value!r}")
        return value
    if name == "twin_q":
        if value is not None and not isinstance(value, bool):
            raise ValueError(f"{name}: expected true/false/null, got {value!r}")
        return value
    if isinstance(default, tuple):
        if not isinstance(value, list | tuple) or not all(
            isinstance(v, int) and not isinstance(v, bool) for v in value
        ):
            raise ValueError(f"{name}: expected a list of integers, got {value!r}")
        return tuple(value)
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{name}: expected an integer, got {value!r}")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"{name}: expected a number, got {value!r}")
        return float(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ValueError(f"{name}: expected a string, got {value!r}")
        return value
    return value


def _checker(c: Any) -> Any:
    """`need(cond, field, why)` for a config: a ValueError naming the field and its value; every float
    field is checked finite first."""

    def need(cond: bool, name: str, why: str) -> None:
        if not cond:
            raise ValueError(f"{name}: {getattr(c, name)!r} {why}")

    for name in (f.name for f in fields(c)):
        v = getattr(c, name)
        if isinstance(v, float) and not math.isfinite(v):
            raise ValueError(f"{name}: {v!r} is not finite")
    return need


def _validate(c: LearnerConfig) -> None:
    need = _checker(c)
    need(c.critic in CRITICS, "critic", f"must be one of {CRITICS}")
    need(isinstance(c.meta, bool), "meta", "must be true or false")
    need(c.twin_q is None or isinstance(c.twin_q, bool), "twin_q", "must be true, false or null")
    need(0.0 <= c.gamma < 1.0, "gamma", "must be in [0, 1)")
    need(0.0 < c.tau <= 1.0, "tau", "must be in (0, 1]")
    need(isinstance(c.batch_size, int) and c.batch_size >= 1, "batch_size", "must be a positive integer")
    for name in ("actor_lr", "critic_lr", "gumbel_tau", "tau0", "meta_inner_lr", "tau_exp_min"):
        need(getattr(c, name) > 0.0, name, "must be > 0")
    need(c.attention_dim >= 1, "attention_dim", "must be >= 1")
    need(c.k_meta >= 1, "k_meta", "must be >= 1")
    need(0.0 <= c.meta_beta <= 1.0, "meta_beta", "must be in [0, 1]")
    for name in ("actor_hidden", "critic_hidden", "attention_head_hidden"):
        v = getattr(c, name)
        need(isinstance(v, tuple) and all(isinstance(h, int) and h >= 1 for h in v), name,
             "must be a list of positive integers")  # fmt: skip
    need(len(c.actor_hidden) >= 1, "actor_hidden", "must have at least one hidden layer")
    need(c.attention_activation in ACTIVATIONS, "attention_activation", f"must be one of {ACTIVATIONS}")
    need(c.entropy_coef >= 0.0, "entropy_coef", "must be >= 0")
    need(c.grad_clip >= 0.0, "grad_clip", "must be >= 0 (0 disables)")
    need(c.rho >= 0.0, "rho", "must be >= 0")
    need(c.tau_exp_max >= c.tau_exp_min, "tau_exp_max", "must be >= tau_exp_min")
    need(c.win_window >= 1, "win_window", "must be >= 1")
    need(0.0 < c.var_ema <= 1.0, "var_ema", "must be in (0, 1]")
    need(0.0 < c.entropy_weight_min <= c.entropy_weight_max, "entropy_weight_min",
         "must be in (0, entropy_weight_max]")  # fmt: skip
    need(c.meta_inner_steps >= 1, "meta_inner_steps", "must be >= 1")
    need(c.meta_recent_episodes >= 1, "meta_recent_episodes", "must be >= 1")
    need(c.buffer_size >= c.batch_size, "buffer_size", "must be >= batch_size")
    need(c.warmup_steps >= 0, "warmup_steps", "must be >= 0")
    need(c.updates_per_step >= 0.0, "updates_per_step", "must be >= 0")
    need(isinstance(c.n_step, int) and 1 <= c.n_step <= 255, "n_step", "must be an integer in [1, 255]")
    need(0.0 <= c.explore_epsilon <= 1.0, "explore_epsilon", "must be in [0, 1]")


@dataclass(frozen=True)
class PPOConfig:
    """Hyperparameters of MAPPO, the on-policy CTDE learner (beyond the paper; docs/learner.md "MAPPO").

    Defaults: CleanRL's PPO and the MAPPO paper where they agree, tuned here where they did not fit
    (each such field says so; docs/learner.md has the measurements).
    """

    actor_hidden: tuple[int, ...] = (128, 128)  # ReLU MLP, logits out (exported as the agents' policy file)
    critic_hidden: tuple[int, ...] = (128, 128)
    share_actor: bool = (
        True  # one actor for the team with a one-hot agent id input (folded into fc0 at export)
    )
    relative_inputs: bool = True  # other UAVs' positions relative to the observer (a linear map, folded too)
    # The actor's feature function (uav_duel_sim.core.features; the policy file names it, format version 2):
    # "raw" = the observation (through the linear map above), "ego-v1" = heading as cos/sin, body-frame
    # offset, range and bearing of every other UAV, own cooldown (issue 24). relative_inputs is unused then.
    actor_features: str = RAW
    team_reward: bool = False  # every red UAV learns the team's summed reward instead of its own
    # Beyond the paper's rewards: at an episode's end every red UAV gets +win_bonus if red won the episode
    # (the arena's win rule), -win_bonus if blue won, 0 for a draw. The win rule compares summed returns, so
    # the paper's rewards alone value many hits in some games over a few in every game (docs/learner.md).
    win_bonus: float = 0.0
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip: float = 0.2  # epsilon of the clipped surrogate
    epochs: int = 4  # passes over each rollout
    minibatch_size: int = 800  # arena-steps per gradient step (x n_red actor samples)
    actor_lr: float = 3e-4
    critic_lr: float = 1e-3
    entropy_coef: float = 0.01
    max_grad_norm: float = 0.5
    normalize_advantages: bool = True  # per minibatch, over the valid samples
    # Data from older weights (the learner node: agents fly weights one or two updates old while it learns).
    # False: standard PPO, the clip is around the behaviour policy mu, so stale samples start clipped and
    # teach little. True (decoupled PPO, Hilton et al. 2021): the clip is around pi_prox, the weights at the
    # start of this update, and each sample's surrogate is weighted by pi_prox / mu, capped at
    # behaviour_weight_cap. On on-policy data (the headless trainer) pi_prox = mu: the same objective.
    decoupled_clip: bool = False
    behaviour_weight_cap: float = 2.0
    # Rollouts that carry a teacher's action per sample (`Rollout.teacher`): the actor loss gains
    # teacher_coef x the cross-entropy -log pi(teacher | o) over the valid samples. 0: no such term.
    teacher_coef: float = 0.0

    def __post_init__(self) -> None:
        _validate_ppo(self)

    @property
    def algorithm(self) -> str:
        return "mappo"

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PPOConfig:
        """Build from a plain dict; unknown keys and bad values raise ValueError naming the field."""
        return cls(**_fields_from(cls, data, "mappo"))

    def to_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in out.items()}

    def replace(self, **changes: Any) -> PPOConfig:
        return dataclasses.replace(self, **changes)


def _validate_ppo(c: PPOConfig) -> None:
    need = _checker(c)
    for name in ("actor_hidden", "critic_hidden"):
        v = getattr(c, name)
        need(isinstance(v, tuple) and len(v) >= 1 and all(isinstance(h, int) and h >= 1 for h in v), name,
             "must be a non-empty list of positive integers")  # fmt: skip
    for name in ("share_actor", "relative_inputs", "team_reward", "normalize_advantages", "decoupled_clip"):
        need(isinstance(getattr(c, name), bool), name, "must be true or false")
    need(c.actor_features in FEATURE_SETS, "actor_features", f"must be one of {list(FEATURE_SETS)}")
    need(0.0 <= c.gamma <= 1.0, "gamma", "must be in [0, 1]")
    need(0.0 <= c.gae_lambda <= 1.0, "gae_lambda", "must be in [0, 1]")
    need(0.0 < c.clip < 1.0, "clip", "must be in (0, 1)")
    need(isinstance(c.epochs, int) and c.epochs >= 1, "epochs", "must be a positive integer")
    need(
        isinstance(c.minibatch_size, int) and c.minibatch_size >= 1,
        "minibatch_size",
        "must be a positive integer",
    )
    need(c.actor_lr > 0.0, "actor_lr", "must be > 0")
    need(c.critic_lr > 0.0, "critic_lr", "must be > 0")
    need(c.entropy_coef >= 0.0, "entropy_coef", "must be >= 0")
    need(c.max_grad_norm > 0.0, "max_grad_norm", "must be > 0")
    need(c.win_bonus >= 0.0, "win_bonus", "must be >= 0")
    need(c.behaviour_weight_cap >= 1.0, "behaviour_weight_cap", "must be >= 1")
    need(c.teacher_coef >= 0.0, "teacher_coef", "must be >= 0")


# The core's pilots: random, scripted, idle and the panel's styles (docs/arena-spec.md §10).
OPPONENTS = tuple(PILOTS)
# A frozen policy file as the opponent: flown on blue's observation as is, or in the mirror-image game
# (`opponents.file_policy`, docs/arena-spec.md §4 "Mirror": what a red-trained file needs to fly blue as red).
POLICY_PREFIX = "policy:"
MIRRORED_PREFIX = "policy-mirrored:"
SELF_PLAY = "self-play"  # a curriculum's opponent: a member of the pool of the learner's past selves

#: The on-policy family beside the paper's four (the MADDPG family, `ALGORITHMS`).
ON_POLICY_ALGORITHMS = ("mappo",)
ALL_ALGORITHMS = (*ALGORITHMS, *ON_POLICY_ALGORITHMS)
FLIGHT_CHOICES = ("auto", "greedy", "sample")


def is_opponent_spec(spec: Any, self_play: bool = False) -> bool:
    """A pilot name, policy:FILE, policy-mirrored:FILE (or, in a curriculum, self-play)."""
    return isinstance(spec, str) and (
        spec in OPPONENTS
        or (self_play and spec == SELF_PLAY)
        or any(spec.startswith(pre) and len(spec) > len(pre) for pre in (POLICY_PREFIX, MIRRORED_PREFIX))
    )


def parse_curriculum(data: Any) -> tuple[Phase, ...] | None:
    """A curriculum from YAML: a list of {episodes: N | null, opponents: SPEC | {SPEC: weight, ...}}
    (`uav_duel_sim.core.schedule`: the same schedules a batched blue agent flies). The E arenas of a block are
    split among a phase's opponents by weight; only the last phase may be open-ended (null). None or an
    empty list: no curriculum."""
    return parse_schedule(
        data, lambda spec: is_opponent_spec(spec, self_play=True), "curriculum",
        f"one of {OPPONENTS}, {POLICY_PREFIX}FILE, {MIRRORED_PREFIX}FILE or {SELF_PLAY}", gates=True,
    )  # fmt: skip


def curriculum_to_data(phases: tuple[Phase, ...] | None) -> list[dict[str, Any]] | None:
    """The YAML/JSON form parse_curriculum reads back."""
    return schedule_to_data(phases)


@dataclass(frozen=True)
class TrainConfig:
    """Options of the headless trainer (`python -m uav_duel_learner.train`); the CLI flags override them.

    A YAML file for `--config` has the trainer fields at the top level plus two optional sections:
    `learner:` (LearnerConfig fields for the MADDPG family, PPOConfig fields for mappo) and `arena:`
    (ArenaParams fields, validated by the core).
    """

    algo: str = "cm-maddpg"
    episodes: int = 1000
    seed: int = 0
    n_envs: int = 16  # parallel arenas stepped in one BatchArena call
    opponent: str = "random"  # a pilot (OPPONENTS) | policy:FILE | policy-mirrored:FILE
    curriculum: tuple[Phase, ...] | None = None  # opponents by phase (overrides `opponent`), see Phase
    pool_every: int = 20  # blocks (rollouts) between snapshots into the self-play pool (curriculum only)
    pool_size: int = 8  # past selves kept in the pool
    # Fixed members of the self-play pool (issue 24's league): opponent specs (pilots, policy-mirrored:FILE)
    # that PFSP draws beside the past selves and that never leave the pool.
    pool_fixed: tuple[str, ...] = ()
    pool_draws: int = 1  # pool members drawn (PFSP) per block; the self-play arenas are split among them
    rollout_steps: int = 100  # on-policy: arena steps per rollout (divides t_max or a multiple of it)
    eval_every: int = 0  # episodes between evaluations against scripted blue, greedy and sampled (0: off)
    eval_episodes: int = 200
    flight: str = "auto"  # how the exported team is to be flown: greedy | sample | auto (the better of the
    #                       two against scripted blue at the end; the MADDPG family's default is greedy)
    checkpoint_every: int = 500  # episodes between checkpoints (0: only at the end)
    keep_buffer_in_checkpoint: bool = False  # the replay buffer is optional in checkpoints (large)
    torch_threads: int = 1  # intra-op threads; 1 was fastest for batch-1024 updates on 2 shared cores
    device: str = "cpu"  # MAPPO's torch device: cpu, cuda or cuda:N (torch_state.resolve_device)
    tensorboard: bool = True
    # MAPPO only. A warm start (issue 24): DAgger (Ross et al. 2011) from a pilot of the core before the first
    # PPO update: round 0 the pilot flies red and the actor clones its actions; each later round the actor
    # flies (sampled) against the first phase's opponents and the pilot labels the states it visits; each
    # round trains on everything gathered so far. "" = off. Its arena-steps are counted apart (provenance).
    warm_start_pilot: str = ""
    warm_start_rounds: int = 4
    warm_start_episodes: int = 512  # per round (whole blocks of n_envs)
    warm_start_epochs: int = 4
    # MAPPO only: start the actor from a policy file's actors (same feature function and sizes; a team-shared
    # actor takes the file's per-UAV first-layer biases as its agent-id weights). "" = fresh weights.
    init_policy: str = ""
    # MAPPO only. Hunting starts (learner/uav_duel_learner/starts.py): this share of each block's training
    # arenas starts from a merge, an enemy behind or an enemy at a wall instead of the paper's spawn.
    hunt_starts: float = 0.0
    # MAPPO only. Potential-based posture shaping (learner/uav_duel_learner/shaping.py) on the training
    # reward: weight x (gamma Phi(s') - Phi(s)), the weight annealed linearly to 0 over
    # shaping_anneal_episodes (0: constant). The arena's returns and winner are unchanged.
    shaping_weight: float = 0.0
    shaping_anneal_episodes: int = 0
    learner: LearnerConfig | PPOConfig = field(default_factory=LearnerConfig)
    arena: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.algo not in ALL_ALGORITHMS:
            raise ValueError(f"algo: {self.algo!r} is not one of {sorted(ALL_ALGORITHMS)}")
        if self.learner.algorithm != self.algo:
            raise ValueError(f"learner: switches give {self.learner.algorithm!r}, but algo is {self.algo!r}")
        for name in ("episodes", "n_envs", "torch_threads", "pool_every", "pool_size", "rollout_steps",
                     "eval_episodes", "pool_draws"):  # fmt: skip
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name}: {v!r} must be a positive integer")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed: {self.seed!r} must be a non-negative integer")
        for name in ("checkpoint_every", "eval_every"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"{name}: {v!r} must be an integer >= 0")
        if not is_opponent_spec(self.opponent):
            raise ValueError(
                f"opponent: {self.opponent!r} must be one of {OPPONENTS}, {POLICY_PREFIX}FILE or {MIRRORED_PREFIX}FILE"
            )
        if self.curriculum is not None:
            object.__setattr__(self, "curriculum", parse_curriculum(self.curriculum))
            if self.opponent != "random":
                raise ValueError("opponent: give either `opponent` or a `curriculum`, not both")
        if self.flight not in FLIGHT_CHOICES:
            raise ValueError(f"flight: {self.flight!r} must be one of {FLIGHT_CHOICES}")
        if not isinstance(self.arena, dict):
            raise ValueError("arena: must be a mapping of ArenaParams fields")
        if isinstance(self.pool_fixed, list | tuple):
            object.__setattr__(self, "pool_fixed", tuple(self.pool_fixed))
        if not isinstance(self.pool_fixed, tuple) or not all(is_opponent_spec(s) for s in self.pool_fixed):
            raise ValueError(f"pool_fixed: {self.pool_fixed!r} must be a list of opponent specs")
        if self.warm_start_pilot and self.warm_start_pilot not in OPPONENTS:
            raise ValueError(f"warm_start_pilot: {self.warm_start_pilot!r} must be '' or one of {OPPONENTS}")
        for name in ("warm_start_rounds", "warm_start_episodes", "warm_start_epochs"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name}: {v!r} must be a positive integer")
        if not (isinstance(self.hunt_starts, int | float) and 0.0 <= self.hunt_starts <= 1.0):
            raise ValueError(f"hunt_starts: {self.hunt_starts!r} must be a share in [0, 1]")
        if not (isinstance(self.shaping_weight, int | float) and math.isfinite(self.shaping_weight)
                and self.shaping_weight >= 0):  # fmt: skip
            raise ValueError(f"shaping_weight: {self.shaping_weight!r} must be a finite number >= 0")
        v = self.shaping_anneal_episodes
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise ValueError(f"shaping_anneal_episodes: {v!r} must be an integer >= 0")
        beyond_paper = ("warm_start_pilot", "init_policy", "hunt_starts", "shaping_weight")
        if any(getattr(self, k) for k in beyond_paper) and not self.on_policy:
            raise ValueError(f"{', '.join(beyond_paper)}: MAPPO only")
        if self.device != "cpu" and self.algo != "mappo":
            raise ValueError(f"device: {self.device!r}: only MAPPO runs off the CPU")

    @property
    def on_policy(self) -> bool:
        return self.algo in ON_POLICY_ALGORITHMS

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        """Build from a dict with optional `learner:`/`arena:` sections; unknown keys raise ValueError."""
        if not isinstance(data, dict):
            raise ValueError(f"train config must be a mapping, got {type(data).__name__}")
        data = dict(data)
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown train config key(s): {', '.join(map(str, unknown))}")
        algo = data.get("algo", cls.algo)
        if not isinstance(algo, str) or algo not in ALL_ALGORITHMS:
            raise ValueError(f"algo: {algo!r} is not one of {sorted(ALL_ALGORITHMS)}")
        learner = data.pop("learner", None) or {}
        if isinstance(learner, LearnerConfig | PPOConfig):
            learner = learner.to_dict()
        try:
            if algo in ON_POLICY_ALGORITHMS:
                data["learner"] = PPOConfig.from_dict(learner)
            else:
                data["learner"] = LearnerConfig.for_algorithm(algo, learner)
        except ValueError as e:
            raise ValueError(f"learner.{e}") from None
        data["curriculum"] = parse_curriculum(data.get("curriculum"))
        return cls(**data)

    @classmethod
    def from_yaml(cls, path: str | Path, overrides: dict[str, Any] | None = None) -> TrainConfig:
        """Read a YAML file (safe_load) and apply CLI overrides on top."""
        text = Path(path).read_text()
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as e:
            raise ValueError(f"{path}: not valid YAML: {e}") from None
        data = {} if data is None else data
        if not isinstance(data, dict):
            raise ValueError(f"{path}: top level must be a mapping")
        data.update(overrides or {})
        return cls.from_dict(data)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict that from_dict reads back."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["learner"] = self.learner.to_dict()
        out["arena"] = dict(self.arena)
        out["curriculum"] = curriculum_to_data(self.curriculum)
        out["pool_fixed"] = list(self.pool_fixed)
        return out
