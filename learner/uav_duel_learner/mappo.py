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

from uav_duel_sim.core.params import WIN_BLUE, WIN_RED

from . import torch_state
from .config import PPOConfig
from .export import fold_actor
from .networks import BatchedMLP

__all__ = [
    "MAPPO",
    "Rollout",
    "concat_rollouts",
    "gae",
    "global_state",
    "global_state_dim",
    "input_map",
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


def input_map(n_team: int, n_opp: int, relative: bool) -> np.ndarray:
    """The fixed linear map M (O, O) the actor applies to its observation first: f = M o.

    relative=True replaces every other UAV's (x, y) by its position relative to the observer (x_k - x_self,
    y_k - y_self) and keeps the rest; the actor no longer has to learn the subtraction. Being linear, M folds
    into the exported fc0 (W0 M), so the agents' forward pass is unchanged.
    """
    o = 2 * (n_team + n_opp) + 2
    m = np.eye(o, dtype=np.float32)
    if relative:
        for k in range(1, n_team + n_opp):
            m[2 * k, 0] = -1.0
            m[2 * k + 1, 1] = -1.0
    return m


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
    """

    obs: np.ndarray
    state: np.ndarray
    actions: np.ndarray
    logp: np.ndarray
    rewards: np.ndarray
    done: np.ndarray
    last_state: np.ndarray
    valid: np.ndarray | None = None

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
        if self.valid is not None:
            want["valid"] = (t, e, n_red)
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
    return Rollout(cat("obs"), cat("state"), cat("actions"), cat("logp"), cat("rewards"), cat("done"),
                   cat("last_state", 0), valid)  # fmt: skip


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
) -> tuple[Tensor, Tensor, dict[str, Tensor]]:
    """The clipped surrogate (to minimise) and the mean entropy over the valid samples.

    logits (..., nA), actions/old_logp/adv/valid (...). adv is used as given (normalise before). old_logp is
    the log-probability the ratio is clipped around: the behaviour policy's (standard PPO) or, decoupled, the
    update's starting weights', with `weight` = pi_prox / mu per sample (no gradient).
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
    return policy_loss, entropy, {"approx_kl": approx_kl, "clip_frac": clip_frac}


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
        self, cfg: PPOConfig, n_red: int, n_blue: int, obs_dim: int, n_actions: int, seed: int = 0
    ) -> None:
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
        self.actor = BatchedMLP(self.n_actor_models, (obs_dim + self.id_dim, *cfg.actor_hidden, n_actions))
        self.critic = BatchedMLP(1, (self.state_dim, *cfg.critic_hidden, n_red))
        _orthogonal_(self.actor, 0.01, init_gen)
        _orthogonal_(self.critic, 1.0, init_gen)
        self.in_map = torch.from_numpy(input_map(n_red, n_blue, cfg.relative_inputs))
        self.ids = torch.eye(n_red)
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
    def _features(self, obs: Tensor) -> Tensor:
        """obs (..., R, O) -> actor input (..., R, O + id): the fixed map M, then the one-hot agent id."""
        f = obs @ self.in_map.T
        if self.id_dim:
            f = torch.cat([f, self.ids.expand(*obs.shape[:-1], self.n_red)], -1)
        return f

    def logits(self, obs: Tensor) -> Tensor:
        """Red logits (B, R, nA) for red observations (B, R, O)."""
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
    def act(self, obs_red: np.ndarray, greedy: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Actions (E, R) int64 and their log-probabilities (E, R) float32 for red observations (E, R, O):
        a sample of pi (or its argmax: greedy)."""
        obs = np.asarray(obs_red, dtype=np.float32)
        if obs.ndim != 3 or obs.shape[1:] != (self.n_red, self.obs_dim):
            raise ValueError(f"obs_red: shape {obs.shape}, expected (E, {self.n_red}, {self.obs_dim})")
        logp_all = torch.log_softmax(self.logits(torch.from_numpy(obs)), -1)
        if greedy:
            a = logp_all.argmax(-1)
        else:
            u = torch.rand(logp_all.shape, generator=self.act_gen).clamp_(min=1e-12)
            a = (logp_all - torch.log(-torch.log(u))).argmax(-1)  # Gumbel-max: a sample of pi
        logp = logp_all.gather(-1, a.unsqueeze(-1)).squeeze(-1)
        return a.numpy().astype(np.int64), logp.numpy().astype(np.float32)

    # --- learning ---------------------------------------------------------------------------------------
    def advantages(self, ro: Rollout) -> tuple[np.ndarray, np.ndarray]:
        """(advantages, returns) (T, E, R) with the current critic, in reward units."""
        c = self.cfg
        mean, std = self.value_norm.stats
        with torch.no_grad():
            v = self.values(torch.from_numpy(ro.state.reshape(-1, self.state_dim))).numpy()
            v_last = self.values(torch.from_numpy(ro.last_state)).numpy()
        t, e = ro.done.shape
        v = v.reshape(t, e, self.n_red) * std + mean
        v_last = v_last * std + mean
        rew = ro.rewards.sum(-1, keepdims=True).repeat(self.n_red, -1) if c.team_reward else ro.rewards
        adv = gae(rew.astype(np.float32), v, ro.done, v_last, c.gamma, c.gae_lambda)
        return adv, adv + v

    def learn(self, ro: Rollout) -> dict[str, float]:
        """One PPO update (epochs x minibatches) on a rollout; returns mean losses and diagnostics."""
        c = self.cfg
        ro.validate(self.n_red, self.obs_dim, self.state_dim, self.n_actions)
        adv, ret = self.advantages(ro)
        self.value_norm.update(ret)
        mean, std = self.value_norm.stats
        n = ro.steps
        obs = torch.from_numpy(np.ascontiguousarray(ro.obs.reshape(n, self.n_red, self.obs_dim)))
        state = torch.from_numpy(np.ascontiguousarray(ro.state.reshape(n, self.state_dim)))
        act = torch.from_numpy(ro.actions.reshape(n, self.n_red).astype(np.int64))
        old_logp = torch.from_numpy(ro.logp.reshape(n, self.n_red).astype(np.float32))
        weight = None
        if c.decoupled_clip:  # clip around the weights as they are now; weight by pi_prox / mu
            with torch.no_grad():
                prox = torch.log_softmax(self.logits(obs), -1).gather(-1, act.unsqueeze(-1)).squeeze(-1)
            weight = (prox - old_logp).exp().clamp(max=c.behaviour_weight_cap)
            old_logp = prox
        adv_t = torch.from_numpy(adv.reshape(n, self.n_red))
        ret_n = torch.from_numpy(((ret - mean) / std).reshape(n, self.n_red).astype(np.float32))
        valid = (
            torch.ones(n, self.n_red, dtype=torch.bool)
            if ro.valid is None
            else torch.from_numpy(ro.valid.reshape(n, self.n_red))
        )
        mb = max(1, min(c.minibatch_size, n))
        sums: dict[str, float] = {}
        n_mb = 0
        for _ in range(c.epochs):
            perm = torch.randperm(n, generator=self.update_gen)
            for start in range(0, n - mb + 1, mb):  # drop the ragged tail: equal-sized minibatches
                idx = perm[start : start + mb]
                a_mb = adv_t[idx]
                v_mb = valid[idx]
                if c.normalize_advantages:
                    sel = a_mb[v_mb]
                    if sel.numel() > 1:
                        a_mb = (a_mb - sel.mean()) / (sel.std() + 1e-8)
                pl, ent, diag = ppo_losses(self.logits(obs[idx]), act[idx], old_logp[idx], a_mb, v_mb, c.clip,
                                           None if weight is None else weight[idx])  # fmt: skip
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
        self.updates += 1
        self.env_steps += n
        out = {k: v / max(n_mb, 1) for k, v in sums.items()}
        out.update(value_mean=float(mean), value_std=float(std), minibatches=float(n_mb))
        return out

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
            ws = [w.numpy() for w in self.actor.weights]
            bs = [b.numpy() for b in self.actor.biases]
        shared = self.n_actor_models == 1
        return fold_actor(ws, bs, 0 if shared else i, self.in_map.numpy(), i if shared else None)

    @property
    def actor_sizes(self) -> list[int]:
        """Layer sizes of the exported (folded) actor."""
        return [self.obs_dim, *self.cfg.actor_hidden, self.n_actions]

    # --- checkpoint state -------------------------------------------------------------------------------
    def _torch_parts(self) -> tuple[dict, dict, dict]:
        mods = {"actor": self.actor, "critic": self.critic}
        opts = {"actor_opt": (self.actor_opt, list(self.actor.parameters())),
                "critic_opt": (self.critic_opt, list(self.critic.parameters()))}  # fmt: skip
        return mods, opts, {"update_gen": self.update_gen, "act_gen": self.act_gen}

    def state_tensors(self) -> dict[str, Tensor]:
        """Networks, Adam states and generators: everything to continue bit-for-bit."""
        return torch_state.state_tensors(*self._torch_parts())

    def state_json(self) -> dict[str, Any]:
        """JSON-able counters, config, shapes and the value normaliser."""
        return {
            "config": self.cfg.to_dict(),
            "algorithm": "mappo",
            "n_red": self.n_red,
            "n_blue": self.n_blue,
            "obs_dim": self.obs_dim,
            "n_actions": self.n_actions,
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
