"""MAPPO: on-policy CTDE PPO for the red team (beyond the paper; docs/learner.md "MAPPO").

Read top to bottom, CleanRL style:

    actor   pi(a | o_i, i)   decentralised: UAV i's own 14-D local observation (plus its agent id when the
                             team shares one network); a ReLU MLP to logits, exported as the same policy
                             file the agents already fly (the id and the fixed input map fold into fc0)
    critic  V_i(s)           centralised: the joint state s of `global_state` (every UAV's x, y, cos/sin yaw,
                             speed, cooldown and the time t / t_max), one output per red UAV (each UAV's own
                             return; or the team's, `team_reward`)
    GAE     A_t = sum_k (gamma lambda)^k delta_{t+k},  delta_t = r_t + gamma V(s_{t+1}) (1 - done_t) - V(s_t)
    loss    L = -E[min(rho A, clip(rho, 1 -+ eps) A)] - c_H H(pi)      rho = pi(a|o) / mu(a|o)
            L_V = E[(V(s) - G)^2] on value-normalised returns (running mean/std of G, "ValueNorm")

Choices (all fields of `PPOConfig`, docs/learner.md):
- The episode's end at t_max is terminal here (no bootstrap through it): the game is finite, nothing is
  earned after t_max, and the critic sees t / t_max, so V is the value of a finite-horizon game (Pardo et
  al., "Time limits in RL"). A rollout cut inside an episode bootstraps from V(s_T).
- mu, the behaviour policy, is the actor that chose the action (its log-prob travels with the action); the
  ratio rho corrects for weights that are a few versions old in the distributed run.
- Actions replaced by a default (a lockstep timeout) were not chosen by the policy: `valid` masks them out
  of the policy loss; the value targets keep them (they happened).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from uav_duel_sim.core.features import RAW, FeatureSpec, ego_features
from uav_duel_sim.core.params import WIN_BLUE, WIN_RED

from . import torch_state
from .config import PPOConfig
from .flat_adam import FlatAdam
from .fold import fold_actor, input_map, unfold_actors
from .networks import BatchedMLP, mlp_backward, mlp_forward_train

__all__ = [
    "MAPPO",
    "Rollout",
    "concat_rollouts",
    "cooldown_fractions",
    "gae",
    "global_state",
    "global_state_dim",
    "ppo_loss_grad",
    "ppo_losses",
    "rollout_from_joint",
    "win_sign",
]

WIN_WINDOW = 200  # W200, as the MADDPG family's schedule
# Per-UAV columns of the critic's state: x, y, cos yaw, sin yaw, speed, cooldown / t_cool.
STATE_COLS = 6


def win_sign(winner: np.ndarray) -> np.ndarray:
    """+1 where red won, -1 where blue won, 0 for a draw (the arena's WIN_RED / WIN_BLUE / DRAW codes):
    the sign of `PPOConfig.win_bonus` at an episode's end."""
    w = np.asarray(winner)
    return np.where(w == WIN_RED, 1.0, np.where(w == WIN_BLUE, -1.0, 0.0)).astype(np.float32)


def global_state_dim(n_agents: int) -> int:
    """Length of `global_state`: STATE_COLS per UAV and the time."""
    return STATE_COLS * n_agents + 1


def global_state(
    obs: np.ndarray, cooldown: np.ndarray, t: np.ndarray | int, t_max: int, t_cool: int
) -> np.ndarray:
    """The critic's joint state from every UAV's local observation (E, A, O), cooldown (E, A) and step t.

    Each UAV's own row of the local observation holds its x, y (columns 0, 1), speed and yaw (the last two),
    so the joint observation carries every UAV's full kinematic state (docs/arena-spec.md §4). The yaw goes
    in as cos/sin (no wrap discontinuity), the cooldown scaled to [0, 1], the time as t / t_max.
    """
    obs = np.asarray(obs, dtype=np.float32)
    e, a = obs.shape[:2]
    out = np.empty((e, a, STATE_COLS), np.float32)
    out[..., 0:2] = obs[..., 0:2]
    yaw = obs[..., -1]
    out[..., 2] = np.cos(yaw)
    out[..., 3] = np.sin(yaw)
    out[..., 4] = obs[..., -2]
    out[..., 5] = np.asarray(cooldown, np.float32) / max(t_cool, 1)
    tt = np.broadcast_to(np.asarray(t, np.float32) / t_max, (e,))
    return np.concatenate([out.reshape(e, a * STATE_COLS), tt[:, None]], axis=1)


def cooldown_fractions(state: np.ndarray, n_red: int) -> np.ndarray:
    """Red UAVs' cooldown / t_cool (..., R) from `global_state` rows (..., S): the column the critic reads,
    which is what the actor's feature function reads too (`FeatureSpec.apply` scales by t_cool the same way)."""
    per = np.asarray(state)[..., : STATE_COLS * n_red]
    return per.reshape(*per.shape[:-1], n_red, STATE_COLS)[..., 5]


@dataclass
class Rollout:
    """T steps of E arenas for the red team (R UAVs), from the headless trainer or the learner node.

    obs (T, E, R, O) float32   red local observations at step t
    state (T, E, S) float32    `global_state` at step t
    actions (T, E, R) int64    red actions
    logp (T, E, R) float32     behaviour log-probability of each action (under the actor that chose it)
    rewards (T, E, R) float32  red rewards of the step
    done (T, E) bool           the episode ended with this step (t + 1 == t_max, or terminated)
    last_state (E, S) float32  `global_state` after the last step (bootstrap of a cut episode)
    valid (T, E, R) bool       the action was chosen by the policy (False: defaulted), or None = all valid
    teacher (T, E, R) int64    a teacher's action for each sample (the actor loss gains
                               `PPOConfig.teacher_coef` x its cross-entropy), or None = no teacher
    """

    obs: np.ndarray
    state: np.ndarray
    actions: np.ndarray
    logp: np.ndarray
    rewards: np.ndarray
    done: np.ndarray
    last_state: np.ndarray
    valid: np.ndarray | None = None
    teacher: np.ndarray | None = None

    def validate(self, n_red: int, obs_dim: int, state_dim: int, n_actions: int) -> None:
        """Shapes, dtypes ranges and finiteness; ValueError naming the array."""
        if self.obs.ndim != 4:
            raise ValueError(f"rollout obs: shape {self.obs.shape}, expected (T, E, R, O)")
        t, e = self.obs.shape[:2]
        want = {
            "obs": (t, e, n_red, obs_dim),
            "state": (t, e, state_dim),
            "actions": (t, e, n_red),
            "logp": (t, e, n_red),
            "rewards": (t, e, n_red),
            "done": (t, e),
            "last_state": (e, state_dim),
        }
        for name in ("valid", "teacher"):
            if getattr(self, name) is not None:
                want[name] = (t, e, n_red)
        for name, shape in want.items():
            arr = getattr(self, name)
            if not isinstance(arr, np.ndarray) or arr.shape != shape:
                raise ValueError(f"rollout {name}: shape {np.shape(arr)}, expected {shape}")
            if arr.dtype.kind == "f" and not np.isfinite(arr).all():
                raise ValueError(f"rollout {name}: non-finite values")
        if t < 1 or e < 1:
            raise ValueError(f"rollout: empty ({t} steps x {e} arenas)")
        if self.actions.min() < 0 or self.actions.max() >= n_actions:
            raise ValueError(f"rollout actions: outside [0, {n_actions})")
        tch = self.teacher
        if tch is not None and (tch.dtype.kind not in "iu" or tch.min() < 0 or tch.max() >= n_actions):
            raise ValueError(f"rollout teacher: must be integers in [0, {n_actions})")
        if (self.logp > 0).any():
            raise ValueError("rollout logp: log-probabilities must be <= 0")

    @property
    def steps(self) -> int:
        """Arena-steps in the rollout (T * E)."""
        return int(self.obs.shape[0] * self.obs.shape[1])


def rollout_from_joint(
    obs_all: np.ndarray,
    cooldowns: np.ndarray,
    actions: np.ndarray,
    rewards: np.ndarray,
    log_probs: np.ndarray,
    steps: np.ndarray,
    done: np.ndarray,
    valid: np.ndarray,
    n_red: int,
    t_max: int,
    t_cool: int,
) -> Rollout:
    """A Rollout from the joint view of S steps of N lockstep arenas (the learner node's RolloutBatch).

    obs_all (S + 1, N, A, O) every UAV's local observation at each state (the last: after the last step),
    cooldowns (S + 1, N, A), actions/rewards (S, N, A), log_probs (S, N, R), steps (S,) the step index t of
    each step, done (S,) the episodes ended with the step, valid (S, R) a learned policy chose red UAV r's N
    actions (shared by the N arenas: one agent acts for all of them).
    """
    s_len, n = actions.shape[:2]
    state = np.stack(
        [global_state(obs_all[k], cooldowns[k], int(steps[k]), t_max, t_cool) for k in range(s_len)]
    )
    last_t = int(steps[-1]) + 1 if s_len else 0
    last = global_state(obs_all[s_len], cooldowns[s_len], last_t, t_max, t_cool)
    return Rollout(
        obs=np.ascontiguousarray(obs_all[:s_len, :, :n_red]),
        state=state,
        actions=np.asarray(actions[:, :, :n_red], np.int64),
        logp=np.asarray(log_probs, np.float32),
        rewards=np.asarray(rewards[:, :, :n_red], np.float32),
        done=np.broadcast_to(np.asarray(done, bool)[:, None], (s_len, n)).copy(),
        last_state=last,
        valid=np.broadcast_to(np.asarray(valid, bool)[:, None, :], (s_len, n, n_red)).copy(),
    )


def concat_rollouts(parts: list[Rollout]) -> Rollout:
    """Rollouts of the same length side by side (along the arena axis): one update's data."""
    if len(parts) == 1:
        return parts[0]

    def cat(name: str, axis: int = 1) -> np.ndarray:
        return np.concatenate([getattr(p, name) for p in parts], axis=axis)

    valid = None
    if any(p.valid is not None for p in parts):
        valid = np.concatenate(
            [p.valid if p.valid is not None else np.ones(p.actions.shape, bool) for p in parts], axis=1
        )
    with_teacher = [p.teacher is not None for p in parts]
    if any(with_teacher) and not all(with_teacher):
        raise ValueError("rollout teacher: some rollouts carry teacher actions and some do not")
    return Rollout(cat("obs"), cat("state"), cat("actions"), cat("logp"), cat("rewards"), cat("done"),
                   cat("last_state", 0), valid, cat("teacher") if all(with_teacher) else None)  # fmt: skip


def gae(
    rewards: np.ndarray,
    values: np.ndarray,
    done: np.ndarray,
    last_values: np.ndarray,
    gamma: float,
    lam: float,
) -> np.ndarray:
    """Generalised advantage estimates (T, ...) (Schulman et al. 2016).

    rewards, values (T, E, K); done (T, E): the episode ended after step t (no bootstrap from t + 1);
    last_values (E, K): V of the state after the last step.
    """
    t_len = rewards.shape[0]
    adv = np.zeros_like(rewards, dtype=np.float32)
    running = np.zeros_like(rewards[0], dtype=np.float32)
    for t in reversed(range(t_len)):
        nxt = last_values if t == t_len - 1 else values[t + 1]
        keep = 1.0 - done[t].astype(np.float32)[..., None]
        delta = rewards[t] + gamma * nxt * keep - values[t]
        running = delta + gamma * lam * keep * running
        adv[t] = running
    return adv


def ppo_losses(
    logits: Tensor,
    actions: Tensor,
    old_logp: Tensor,
    adv: Tensor,
    valid: Tensor,
    clip: float,
    weight: Tensor | None = None,
    teacher: Tensor | None = None,
    teacher_coef: float = 0.0,
) -> tuple[Tensor, Tensor, dict[str, Tensor]]:
    """The actor's loss (to minimise) and the mean entropy over the valid samples.

    logits (..., nA), actions/old_logp/adv/valid (...). adv is used as given (normalise before). old_logp is
    the log-probability the ratio is clipped around: the behaviour policy's (standard PPO) or, decoupled, the
    update's starting weights', with `weight` = pi_prox / mu per sample (no gradient). The loss is the clipped
    surrogate, plus, with teacher actions (...), teacher_coef x their cross-entropy -log pi(teacher | o) over
    the valid samples (also returned as diag["teacher_ce"]). This is the reference the fast update
    (`ppo_loss_grad`) is tested against.
    """
    logp_all = torch.log_softmax(logits, -1)
    logp = logp_all.gather(-1, actions.unsqueeze(-1)).squeeze(-1)
    log_ratio = logp - old_logp
    ratio = log_ratio.exp()
    surr = torch.minimum(ratio * adv, ratio.clamp(1.0 - clip, 1.0 + clip) * adv)
    if weight is not None:
        surr = surr * weight
    w = valid.to(logits.dtype)
    n = w.sum().clamp(min=1.0)
    policy_loss = -(surr * w).sum() / n
    entropy = (-(logp_all.exp() * logp_all).sum(-1) * w).sum() / n
    with torch.no_grad():
        approx_kl = (((ratio - 1.0) - log_ratio) * w).sum() / n
        clip_frac = (((ratio - 1.0).abs() > clip).to(logits.dtype) * w).sum() / n
    diag = {"approx_kl": approx_kl, "clip_frac": clip_frac}
    if teacher is not None:
        ce = -(logp_all.gather(-1, teacher.unsqueeze(-1)).squeeze(-1) * w).sum() / n
        policy_loss = policy_loss + teacher_coef * ce
        diag["teacher_ce"] = ce.detach()
    return policy_loss, entropy, diag


def ppo_loss_grad(
    logits: Tensor,
    actions: Tensor,
    old_logp: Tensor,
    adv: Tensor,
    wn: Tensor,
    clip: float,
    entropy_coef: float,
    weight: Tensor | None = None,
    teacher: Tensor | None = None,
    teacher_coef: float = 0.0,
) -> tuple[Tensor, dict[str, Tensor]]:
    """`ppo_losses` and the gradient of `policy_loss - entropy_coef * entropy` with respect to the logits,
    in closed form (no autograd): the fast update's loss. Returns (dL/dlogits, stats of `ppo_losses`:
    policy_loss, entropy, approx_kl, clip_frac and teacher_ce with a teacher), all without gradient.

    logits (N, nA), the rest (N,); wn = valid / max(1, number valid), each sample's share of the mean.
    With p = softmax(z), g_a = dL/dlogp(a) = -wn * weight * rho * A * [surr takes the unclipped branch]
    (torch.minimum / clamp's own subgradients: rho A <= clip(rho) A), the gradient is
        g_a (e_a - p) + c_H wn p (log p + H) + c_T wn (p - e_teacher).
    """
    logp_all = torch.log_softmax(logits, -1)
    p = logp_all.exp()
    logp = logp_all.gather(-1, actions.unsqueeze(-1)).squeeze(-1)
    log_ratio = logp - old_logp
    ratio = log_ratio.exp()
    s1 = ratio * adv
    s2 = ratio.clamp(1.0 - clip, 1.0 + clip) * adv
    surr = torch.minimum(s1, s2)
    ww = wn if weight is None else wn * weight
    g_a = -(ww * ratio * adv) * (s1 <= s2)
    h = -(p * logp_all).sum(-1)
    stats = {
        "policy_loss": -(surr * ww).sum(),
        "entropy": (h * wn).sum(),
        "approx_kl": (((ratio - 1.0) - log_ratio) * wn).sum(),
        "clip_frac": (((ratio - 1.0).abs() > clip).to(logits.dtype) * wn).sum(),
    }
    ce_w = wn * teacher_coef if teacher is not None else None
    coef = (logp_all + h.unsqueeze(-1)).mul_((wn * entropy_coef).unsqueeze(-1))
    coef.sub_((g_a if ce_w is None else g_a - ce_w).unsqueeze(-1))
    dz = coef.mul_(p)
    dz.scatter_add_(-1, actions.unsqueeze(-1), g_a.unsqueeze(-1))
    if teacher is not None:
        ce = -(logp_all.gather(-1, teacher.unsqueeze(-1)).squeeze(-1) * wn).sum()
        stats["policy_loss"] = stats["policy_loss"] + teacher_coef * ce
        stats["teacher_ce"] = ce
        dz.scatter_add_(-1, teacher.unsqueeze(-1), -ce_w.unsqueeze(-1))
    return dz, stats


class ValueNorm:
    """Running mean and variance of the value targets (MAPPO's ValueNorm): the critic regresses normalised
    returns, so the +-10 of a hit and the 0.01 of the shaping terms share one well-scaled output."""

    def __init__(self, beta: float = 0.99999) -> None:
        self.mean = 0.0
        self.mean_sq = 0.0
        self.debias = 0.0
        self.beta = beta

    def update(self, x: np.ndarray) -> None:
        x = np.asarray(x, np.float64)
        b = self.beta**x.size  # one decay per sample: the rate does not depend on the batch size
        self.mean = b * self.mean + (1 - b) * float(x.mean())
        self.mean_sq = b * self.mean_sq + (1 - b) * float((x * x).mean())
        self.debias = b * self.debias + (1 - b)

    @property
    def stats(self) -> tuple[float, float]:
        """(mean, std) of the targets seen so far; (0, 1) before the first update."""
        if self.debias <= 0:
            return 0.0, 1.0
        m = self.mean / self.debias
        var = max(self.mean_sq / self.debias - m * m, 1e-4)
        return m, math.sqrt(var)

    def state(self) -> dict[str, float]:
        return {"mean": self.mean, "mean_sq": self.mean_sq, "debias": self.debias, "beta": self.beta}

    def load_state(self, st: dict[str, Any]) -> None:
        vals = {k: st.get(k) for k in ("mean", "mean_sq", "debias", "beta")}
        for k, v in vals.items():
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"value_norm.{k}: {v!r} is not a finite number")
        if not (0 <= vals["debias"] <= 1 and 0 < vals["beta"] <= 1 and vals["mean_sq"] >= 0):
            raise ValueError("value_norm: debias/beta/mean_sq out of range")
        self.mean, self.mean_sq, self.debias, self.beta = (float(vals[k]) for k in vals)


def _config_of(data: Any) -> PPOConfig | None:
    """A checkpoint's MAPPO config (fields added since it was written take their defaults), None if none."""
    try:
        return PPOConfig.from_dict(data) if isinstance(data, dict) else None
    except ValueError:
        return None


def _orthogonal_(mlp: BatchedMLP, out_gain: float, gen: torch.Generator) -> None:
    """CleanRL's PPO initialisation: orthogonal weights (gain sqrt 2 hidden, `out_gain` last), zero biases.
    A small last gain (0.01 for the actor) starts the policy near uniform."""
    n = len(mlp.weights)
    with torch.no_grad():
        for layer, (w, b) in enumerate(zip(mlp.weights, mlp.biases, strict=True)):
            gain = out_gain if layer == n - 1 else math.sqrt(2.0)
            for m in range(w.shape[0]):
                t = torch.empty(w.shape[2], w.shape[1])
                nn.init.orthogonal_(t, gain=gain, generator=gen)
                w[m].copy_(t.t())
            b.zero_()


class MAPPO:
    """The red team's actor(s), centralised critic, optimisers, value normaliser and counters."""

    family = "on-policy"

    def __init__(
        self,
        cfg: PPOConfig,
        n_red: int,
        n_blue: int,
        obs_dim: int,
        n_actions: int,
        seed: int = 0,
        t_cool: int = 5,
        device: str = "cpu",
    ) -> None:
        """`device` ("cpu", "cuda", "cuda:N"): where the networks live and learn. The weights are initialised
        and the generators draw on the CPU, so a seed gives the same start on every device; arrays in and out
        stay numpy on the CPU."""
        self.device = torch_state.resolve_device(device)
        self.cfg = cfg
        self.n_red, self.n_blue, self.n_agents = n_red, n_blue, n_red + n_blue
        self.obs_dim, self.n_actions = obs_dim, n_actions
        self.state_dim = global_state_dim(self.n_agents)
        self.seed = int(seed)
        s_init, s_update, s_act = np.random.SeedSequence([self.seed, 11]).generate_state(3)
        init_gen = torch.Generator().manual_seed(int(s_init))
        self.update_gen = torch.Generator().manual_seed(int(s_update))  # minibatch permutations
        self.act_gen = torch.Generator().manual_seed(int(s_act))  # behaviour sampling
        self.n_actor_models = 1 if cfg.share_actor else n_red
        self.id_dim = n_red if cfg.share_actor else 0
        # The actor's feature function: raw (the observation through the linear map M) or ego-v1 (numpy,
        # core.features: computed before the networks, in acting and in learning alike).
        self.features = FeatureSpec(cfg.actor_features, n_red, n_blue, int(t_cool))
        self._ego = self.features.name != RAW
        self.in_dim = self.features.dim if self._ego else obs_dim
        self.actor = BatchedMLP(
            self.n_actor_models, (self.in_dim + self.id_dim, *cfg.actor_hidden, n_actions)
        )
        self.critic = BatchedMLP(1, (self.state_dim, *cfg.critic_hidden, n_red))
        _orthogonal_(self.actor, 0.01, init_gen)
        _orthogonal_(self.critic, 1.0, init_gen)
        self.actor.to(self.device)
        self.critic.to(self.device)
        self.in_map = torch.from_numpy(
            np.eye(self.in_dim, dtype=np.float32)
            if self._ego
            else input_map(n_red, n_blue, cfg.relative_inputs)
        ).to(self.device)
        self.ids = torch.eye(n_red, device=self.device)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=cfg.actor_lr, eps=1e-5, foreach=True)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=cfg.critic_lr, eps=1e-5, foreach=True)
        self.value_norm = ValueNorm()
        self.wins: deque[int] = deque(maxlen=WIN_WINDOW)
        self.updates = 0  # learn() calls: one per rollout
        self.episodes = 0
        self.env_steps = 0

    @property
    def tau_exp(self) -> float:
        """The behaviour temperature: 1, the policy itself (the agents sample softmax(logits / 1))."""
        return 1.0

    # --- episodes -----------------------------------------------------------------------------------------
    @property
    def win_rate(self) -> float:
        """Win rate of the last WIN_WINDOW training episodes (NaN before the first)."""
        return sum(self.wins) / len(self.wins) if self.wins else float("nan")

    def end_episode(self, win: bool) -> dict[str, float]:
        """Record one finished training episode (the runners call this for every arena's episode)."""
        self.wins.append(1 if win else 0)
        self.episodes += 1
        return {"tau_exp": 1.0, "win_rate": self.win_rate}

    # --- the networks -----------------------------------------------------------------------------------
    def actor_inputs(self, obs_red: np.ndarray, cool_frac: np.ndarray | None) -> np.ndarray:
        """What `logits` takes, from red observations (..., R, O) and cooldown / t_cool (..., R) (None: ready):
        the observations themselves (raw features) or the ego-v1 features (..., R, F), float32."""
        if not self._ego:
            return np.asarray(obs_red, np.float32)
        return ego_features(obs_red, 0.0 if cool_frac is None else cool_frac, self.n_red, self.n_blue)

    def _features(self, obs: Tensor) -> Tensor:
        """actor inputs (..., R, I) -> (..., R, I + id): the fixed map M (raw features), then the one-hot id."""
        f = obs if self._ego else obs @ self.in_map.T
        if self.id_dim:
            f = torch.cat([f, self.ids.expand(*obs.shape[:-1], self.n_red)], -1)
        return f

    def logits(self, obs: Tensor) -> Tensor:
        """Red logits (B, R, nA) for red actor inputs (B, R, I) (`actor_inputs`: the observations when raw)."""
        x = self._features(obs)  # (B, R, in)
        if self.n_actor_models == 1:
            b = x.shape[0]
            return self.actor(x.reshape(1, b * self.n_red, -1)).reshape(b, self.n_red, -1)
        return self.actor(x.transpose(0, 1)).transpose(0, 1)  # one network per UAV: models first

    def values(self, state: Tensor) -> Tensor:
        """Normalised values (B, R) for joint states (B, S)."""
        return self.critic(state.unsqueeze(0))[0]

    # --- acting -----------------------------------------------------------------------------------------
    @torch.no_grad()
    def act(
        self, obs_red: np.ndarray, greedy: bool = False, cooldown: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Actions (E, R) int64 and their log-probabilities (E, R) float32 for red observations (E, R, O) and
        the red cooldowns (E, R) in steps (read by ego features; None: ready): a sample of pi (or greedy)."""
        obs = np.asarray(obs_red, dtype=np.float32)
        if obs.ndim != 3 or obs.shape[1:] != (self.n_red, self.obs_dim):
            raise ValueError(f"obs_red: shape {obs.shape}, expected (E, {self.n_red}, {self.obs_dim})")
        frac = None if cooldown is None else np.asarray(cooldown, np.float32) / max(self.features.t_cool, 1)
        logp_all = torch.log_softmax(self.logits(self._dev(self.actor_inputs(obs, frac))), -1)
        if greedy:
            a = logp_all.argmax(-1)
        else:
            u = torch.rand(logp_all.shape, generator=self.act_gen).clamp_(min=1e-12).to(self.device)
            a = (logp_all - torch.log(-torch.log(u))).argmax(-1)  # Gumbel-max: a sample of pi
        logp = logp_all.gather(-1, a.unsqueeze(-1)).squeeze(-1)
        return a.cpu().numpy().astype(np.int64), logp.cpu().numpy().astype(np.float32)

    def _dev(self, arr: np.ndarray) -> Tensor:
        """A numpy array as a tensor on the learner's device (no copy on the CPU)."""
        return torch.from_numpy(np.ascontiguousarray(arr)).to(self.device)

    # --- learning ---------------------------------------------------------------------------------------
    def advantages(self, ro: Rollout) -> tuple[np.ndarray, np.ndarray]:
        """(advantages, returns) (T, E, R) with the current critic, in reward units."""
        c = self.cfg
        mean, std = self.value_norm.stats
        with torch.no_grad():
            v = self.values(self._dev(ro.state.reshape(-1, self.state_dim))).cpu().numpy()
            v_last = self.values(self._dev(ro.last_state)).cpu().numpy()
        t, e = ro.done.shape
        v = v.reshape(t, e, self.n_red) * std + mean
        v_last = v_last * std + mean
        rew = ro.rewards.sum(-1, keepdims=True).repeat(self.n_red, -1) if c.team_reward else ro.rewards
        adv = gae(rew.astype(np.float32), v, ro.done, v_last, c.gamma, c.gae_lambda)
        return adv, adv + v

    def _prepare(self, ro: Rollout) -> tuple[dict[str, Tensor | None], float, float]:
        """One update's data as flat tensors over the n = T * E samples, the value normaliser updated with
        this rollout's returns; and its (mean, std). Shared by the fast and the reference update."""
        c = self.cfg
        ro.validate(self.n_red, self.obs_dim, self.state_dim, self.n_actions)
        adv, ret = self.advantages(ro)
        self.value_norm.update(ret)
        mean, std = self.value_norm.stats
        n, r = ro.steps, self.n_red
        x = self.actor_inputs(ro.obs, cooldown_fractions(ro.state, r) if self._ego else None)
        obs = self._dev(x.reshape(n, r, -1))
        act = self._dev(ro.actions.reshape(n, r).astype(np.int64))
        old_logp = self._dev(ro.logp.reshape(n, r).astype(np.float32))
        weight = None
        if c.decoupled_clip:  # clip around the weights as they are now; weight by pi_prox / mu
            with torch.no_grad():
                prox = torch.log_softmax(self.logits(obs), -1).gather(-1, act.unsqueeze(-1)).squeeze(-1)
            weight = (prox - old_logp).exp().clamp(max=c.behaviour_weight_cap)
            old_logp = prox
        data: dict[str, Tensor | None] = {
            "obs": obs,
            "state": self._dev(ro.state.reshape(n, self.state_dim)),
            "act": act,
            "old_logp": old_logp,
            "weight": weight,
            "adv": self._dev(adv.reshape(n, r)),
            "ret_n": self._dev(((ret - mean) / std).reshape(n, r).astype(np.float32)),
            "valid": torch.ones(n, r, dtype=torch.bool, device=self.device)
            if ro.valid is None
            else self._dev(ro.valid.reshape(n, r)),
            "teacher": None if ro.teacher is None else self._dev(ro.teacher.reshape(n, r).astype(np.int64)),
        }
        return data, mean, std

    def _finish(self, n: int, sums: dict[str, float], n_mb: int, mean: float, std: float) -> dict[str, float]:
        self.updates += 1
        self.env_steps += n
        out = {k: v / max(n_mb, 1) for k, v in sums.items()}
        out.update(value_mean=float(mean), value_std=float(std), minibatches=float(n_mb))
        return out

    def learn(self, ro: Rollout) -> dict[str, float]:
        """One PPO update (epochs x minibatches) on a rollout; returns mean losses and diagnostics.

        The fast form of `learn_reference` (the same minibatches, losses and steps; equal to float
        tolerance, tests/learner/test_learner_mappo_fast.py): the actor's input features computed once per
        update, each epoch's permutation gathered once into contiguous buffers, the losses' gradient in
        closed form (`ppo_loss_grad`, the value loss's by hand), the MLPs' backward hand-written
        (`mlp_backward`), gradient clipping and Adam over one flat buffer per network (`FlatAdam`).
        """
        c = self.cfg
        d, mean, std = self._prepare(ro)
        n, r = ro.steps, self.n_red
        shared = self.n_actor_models == 1
        mb = max(1, min(c.minibatch_size, n))
        n_mb_epoch = n // mb
        used = n_mb_epoch * mb  # the ragged tail is dropped: equal-sized minibatches
        feats = self._features(d["obs"]).contiguous()  # (n, R, in): no parameter in it
        a_opt = FlatAdam(self.actor_opt, list(self.actor.parameters()))
        c_opt = FlatAdam(self.critic_opt, list(self.critic.parameters()))
        n_a = len(self.actor.weights)
        n_c = len(self.critic.weights)
        aw, ab, agw, agb = a_opt.p[:n_a], a_opt.p[n_a:], a_opt.g[:n_a], a_opt.g[n_a:]
        cw, cb, cgw, cgb = c_opt.p[:n_c], c_opt.p[n_c:], c_opt.g[:n_c], c_opt.g[n_c:]
        names = ["policy_loss", "entropy", "value_loss", "actor_grad_norm", "approx_kl", "clip_frac"]
        if d["teacher"] is not None:
            names.append("teacher_ce")
        stats = torch.zeros(c.epochs * n_mb_epoch, len(names), device=self.device)
        keys = [k for k in ("feats", "state", "act", "old_logp", "weight", "adv", "ret_n", "valid", "teacher")
                if k == "feats" or d[k] is not None]  # fmt: skip
        src = {k: feats if k == "feats" else d[k] for k in keys}
        buf = {k: torch.empty((used, *v.shape[1:]), dtype=v.dtype) for k, v in src.items()}
        all_valid = bool(d["valid"].all())
        row = 0
        with torch.no_grad():
            for _ in range(c.epochs):
                perm = torch.randperm(n, generator=self.update_gen)[:used].to(self.device)
                for k, v in src.items():
                    torch.index_select(v, 0, perm, out=buf[k])
                for start in range(0, used, mb):
                    m = {k: v[start : start + mb] for k, v in buf.items()}
                    a_mb, v_mb = m["adv"], m["valid"]
                    if c.normalize_advantages:
                        sel = a_mb if all_valid else a_mb[v_mb]
                        if sel.numel() > 1:
                            a_mb = (a_mb - sel.mean()) / (sel.std() + 1e-8)
                    # actor: (mb, R, in) -> the models' layout -> logits (mb * R, nA)
                    x = m["feats"].view(1, mb * r, -1) if shared else m["feats"].transpose(0, 1)
                    acts = mlp_forward_train(aw, ab, x)
                    z = (
                        acts[-1].reshape(mb * r, -1)
                        if shared
                        else acts[-1].transpose(0, 1).reshape(mb * r, -1)
                    )
                    wv = v_mb.to(z.dtype).reshape(-1)
                    wn = wv / wv.sum().clamp(min=1.0)
                    dz, st = ppo_loss_grad(
                        z, m["act"].reshape(-1), m["old_logp"].reshape(-1), a_mb.reshape(-1), wn, c.clip,
                        c.entropy_coef, None if "weight" not in m else m["weight"].reshape(-1),
                        None if "teacher" not in m else m["teacher"].reshape(-1), c.teacher_coef,
                    )  # fmt: skip
                    dz = dz.view(1, mb * r, -1) if shared else dz.view(mb, r, -1).transpose(0, 1)
                    mlp_backward(aw, acts, dz, agw, agb)
                    a_norm = a_opt.clip_and_step(c.max_grad_norm)
                    # critic: V (1, mb, R) regressing the normalised returns, L = mean (V - G)^2
                    vacts = mlp_forward_train(cw, cb, m["state"].unsqueeze(0))
                    diff = vacts[-1][0] - m["ret_n"]
                    vl = diff.pow(2).mean()
                    mlp_backward(cw, vacts, diff.mul_(2.0 / diff.numel()).unsqueeze(0), cgw, cgb)
                    c_opt.clip_and_step(c.max_grad_norm)
                    st.update(value_loss=vl, actor_grad_norm=a_norm)
                    stats[row] = torch.stack([st[k] for k in names])
                    row += 1
        a_opt.write_back()
        c_opt.write_back()
        means = stats.sum(0).tolist()
        return self._finish(n, dict(zip(names, means, strict=True)), row, mean, std)

    def learn_reference(self, ro: Rollout) -> dict[str, float]:
        """The plain form of `learn` (autograd through `ppo_losses`, torch's Adam and clip_grad_norm_): the
        oracle the fast update is tested against. Same inputs, same minibatches, same result to float
        tolerance."""
        c = self.cfg
        d, mean, std = self._prepare(ro)
        obs, state, act, old_logp = d["obs"], d["state"], d["act"], d["old_logp"]
        weight, adv_t, ret_n, valid, teacher = d["weight"], d["adv"], d["ret_n"], d["valid"], d["teacher"]
        n = ro.steps
        mb = max(1, min(c.minibatch_size, n))
        sums: dict[str, float] = {}
        n_mb = 0
        for _ in range(c.epochs):
            perm = torch.randperm(n, generator=self.update_gen).to(self.device)
            for start in range(0, n - mb + 1, mb):  # drop the ragged tail: equal-sized minibatches
                idx = perm[start : start + mb]
                a_mb = adv_t[idx]
                v_mb = valid[idx]
                if c.normalize_advantages:
                    sel = a_mb[v_mb]
                    if sel.numel() > 1:
                        a_mb = (a_mb - sel.mean()) / (sel.std() + 1e-8)
                pl, ent, diag = ppo_losses(self.logits(obs[idx]), act[idx], old_logp[idx], a_mb, v_mb, c.clip,
                                           None if weight is None else weight[idx],
                                           None if teacher is None else teacher[idx], c.teacher_coef)  # fmt: skip
                self.actor_opt.zero_grad(set_to_none=True)
                (pl - c.entropy_coef * ent).backward()
                a_norm = nn.utils.clip_grad_norm_(self.actor.parameters(), c.max_grad_norm)
                self.actor_opt.step()
                vl = (self.values(state[idx]) - ret_n[idx]).pow(2).mean()
                self.critic_opt.zero_grad(set_to_none=True)
                vl.backward()
                nn.utils.clip_grad_norm_(self.critic.parameters(), c.max_grad_norm)
                self.critic_opt.step()
                for k, v in (("policy_loss", pl), ("entropy", ent), ("value_loss", vl), ("actor_grad_norm", a_norm),
                             *diag.items()):  # fmt: skip
                    sums[k] = sums.get(k, 0.0) + float(v.detach())
                n_mb += 1
        return self._finish(n, sums, n_mb, mean, std)

    # --- export: the agents' policy file ----------------------------------------------------------------
    def export_actor_tensors(self, agent_index: int) -> dict[str, np.ndarray]:
        """Red UAV i's actor as a plain ReLU MLP on the raw observation: {"fc0.weight": (h0, O), ...}.

        Folds the fixed input map M and (shared actor) the one-hot id of UAV i into the first layer:
        W0 [M o; e_i] + b0 = (W0_obs M) o + (b0 + W0_id[:, i]). The numpy forward pass of the agents gives
        the same logits as `logits` (tests/learner/test_learner_mappo.py).
        """
        if not (isinstance(agent_index, int | np.integer) and 0 <= int(agent_index) < self.n_red):
            raise ValueError(f"agent_index: {agent_index!r} not in [0, {self.n_red})")
        i = int(agent_index)
        with torch.no_grad():
            ws = [w.cpu().numpy() for w in self.actor.weights]
            bs = [b.cpu().numpy() for b in self.actor.biases]
        shared = self.n_actor_models == 1
        return fold_actor(ws, bs, 0 if shared else i, self.in_map.cpu().numpy(), i if shared else None)

    @property
    def actor_sizes(self) -> list[int]:
        """Layer sizes of the exported (folded) actor (its input: the observation, or the features)."""
        return [self.in_dim, *self.cfg.actor_hidden, self.n_actions]

    def init_actor(self, tensors: list[dict[str, np.ndarray]], features: FeatureSpec) -> None:
        """Set the actor from exported per-UAV actors (`export_actor_tensors`' form, e.g. a policy file's):
        `fold.unfold_actors`, the inverse of the fold, so the logits equal the file's. ValueError, with
        nothing changed, if the feature function or the sizes differ, or a team-shared actor would need
        per-UAV weights beyond fc0's bias."""
        if features.name != self.features.name or features.dim != self.features.dim:
            raise ValueError(
                f"init actor: features {features.to_dict()} differ from {self.features.to_dict()}"
            )
        if len(tensors) != self.n_red:
            raise ValueError(f"init actor: {len(tensors)} actors for {self.n_red} red UAVs")
        try:
            ws, bs = unfold_actors(tensors, self.in_map.cpu().numpy(), self.n_actor_models == 1)
        except (KeyError, ValueError) as e:
            raise ValueError(f"init actor: {e}") from None
        want = [tuple(w.shape) for w in self.actor.weights] + [tuple(b.shape) for b in self.actor.biases]
        got = [w.shape for w in ws] + [b.shape for b in bs]
        if got != want:
            raise ValueError(f"init actor: the actors' layers {got} do not fit this actor's {want}")
        with torch.no_grad():
            for w, nw in zip(self.actor.weights, ws, strict=True):
                w.copy_(torch.from_numpy(nw))
            for b, nb in zip(self.actor.biases, bs, strict=True):
                b.copy_(torch.from_numpy(nb))

    # --- warm start: behaviour cloning of a pilot ---------------------------------------------------------
    def imitate(
        self, inputs: np.ndarray, teacher: np.ndarray, epochs: int, minibatch: int, lr: float | None = None
    ) -> dict[str, float]:
        """Supervised steps of the actor toward a teacher's actions (behaviour cloning, one DAgger round):
        minimise the cross-entropy -log pi(teacher | o) over `inputs` (N, R, I) (`actor_inputs`) and
        `teacher` (N, R) int64. Its own Adam (the PPO optimiser's moments stay untouched); the critic is not
        trained here. Returns the final epoch's mean loss and the actor's greedy agreement with the teacher."""
        x = self._dev(np.ascontiguousarray(inputs, np.float32))
        y = self._dev(np.ascontiguousarray(teacher, np.int64))
        if x.ndim != 3 or x.shape[1:] != (self.n_red, self.in_dim) or y.shape != x.shape[:2]:
            raise ValueError(f"imitate: inputs {tuple(x.shape)}, teacher {tuple(y.shape)}; want (N, {self.n_red}, "
                             f"{self.in_dim}) and (N, {self.n_red})")  # fmt: skip
        opt = torch.optim.Adam(self.actor.parameters(), lr=lr or self.cfg.actor_lr, eps=1e-5, foreach=True)
        n = x.shape[0]
        mb = max(1, min(minibatch, n))
        loss_sum, count = 0.0, 0
        for _ in range(epochs):
            perm = torch.randperm(n, generator=self.update_gen).to(self.device)
            loss_sum, count = 0.0, 0
            for start in range(0, n, mb):
                idx = perm[start : start + mb]
                loss = torch.nn.functional.cross_entropy(
                    self.logits(x[idx]).reshape(-1, self.n_actions), y[idx].reshape(-1)
                )
                opt.zero_grad(set_to_none=True)
                loss.backward()
                nn.utils.clip_grad_norm_(self.actor.parameters(), self.cfg.max_grad_norm)
                opt.step()
                loss_sum += float(loss.detach()) * len(idx)
                count += len(idx)
        with torch.no_grad():
            agree = float((self.logits(x).argmax(-1) == y).float().mean())
        return {"bc_loss": loss_sum / max(count, 1), "bc_agreement": agree}

    # --- checkpoint state -------------------------------------------------------------------------------
    def _torch_parts(self) -> tuple[dict, dict, dict]:
        mods = {"actor": self.actor, "critic": self.critic}
        opts = {"actor_opt": (self.actor_opt, list(self.actor.parameters())),
                "critic_opt": (self.critic_opt, list(self.critic.parameters()))}  # fmt: skip
        return mods, opts, {"update_gen": self.update_gen, "act_gen": self.act_gen}

    def state_tensors(self) -> dict[str, Tensor]:
        """Networks, Adam states and generators: everything to continue bit-for-bit (CPU tensors)."""
        return {k: v.cpu() for k, v in torch_state.state_tensors(*self._torch_parts()).items()}

    def state_json(self) -> dict[str, Any]:
        """JSON-able counters, config, shapes and the value normaliser."""
        return {
            "config": self.cfg.to_dict(),
            "algorithm": "mappo",
            "n_red": self.n_red,
            "n_blue": self.n_blue,
            "obs_dim": self.obs_dim,
            "n_actions": self.n_actions,
            "t_cool": self.features.t_cool,  # the ego features scale the cooldown by it (export reads it)
            "seed": self.seed,
            "updates": self.updates,
            "episodes": self.episodes,
            "env_steps": self.env_steps,
            "wins": list(self.wins),
            "value_norm": self.value_norm.state(),
        }

    def load_state(self, tensors: dict[str, Tensor], meta: dict[str, Any]) -> None:
        """Restore `state_tensors()` / `state_json()`; ValueError before anything is changed if any part
        is missing, misshapen or non-finite."""
        torch_state.check_shapes(meta, self)
        if _config_of(meta.get("config")) != self.cfg:
            raise ValueError("config: checkpoint was written with a different MAPPO config")
        counters = torch_state.counters_from(meta, ("updates", "episodes", "env_steps"))
        vn = ValueNorm()
        vn.load_state(meta.get("value_norm") or {})
        wins = meta.get("wins", [])
        if not isinstance(wins, list) or not all(w in (0, 1) for w in wins):
            raise ValueError("wins: must be a list of 0/1")
        torch_state.check_and_load(tensors, *self._torch_parts())
        self.value_norm = vn
        self.wins = deque((int(w) for w in wins), maxlen=WIN_WINDOW)
        for k, v in counters.items():
            setattr(self, k, v)
