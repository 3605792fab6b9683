"""Discrete-action MADDPG with two switches: critic = mlp | attention(+twin), meta = off | on.

The four algorithms of the paper (MADDPG, Critic-, Meta-, CM-MADDPG) are the four combinations of
`LearnerConfig.critic` and `LearnerConfig.meta` over this one code path. The learned team is red; blue is
the opponent (a fixed pilot or a frozen policy), so only red agents have actors and critics.

The update of every red agent i (all agents and both twins in the same batched ops, see networks.py; the
MLPs and the attention step with hand-written backwards, `update_reference` the plain-autograd oracle):

    a'_j ~ softmax(target_actor_j(o'_j))                       (TARGET actors, one-hot sample)
    y_i  = r_i + gamma * (1 - terminated) * min_m Q^{m,target}_i(o', a')   (min over twins; 1 critic: itself)
    L_critic = sum_{i,m} mean_B (Q^m_i(o, a) - y_i)^2           (both twins regress to the same y_i)
    a~_i = straight-through Gumbel-softmax(actor_i(o_i), gumbel_tau): one-hot forward, soft gradient
    L_actor = sum_i [ -mean_B Q^1_i(o, a_1..a~_i..a_R) - lambda_t * H(softmax(actor_i(o_i))) ]   (Eq. 22, ours)
    theta_target <- tau * theta + (1 - tau) * theta_target     (soft update, every update)

Truncation at t_max bootstraps (only `terminated` stops it). The exploration temperature tau_exp of the
behaviour policy (`act`) is separate from gumbel_tau, which shapes only the policy gradient. The actor loss
uses the critic before this update's critic step (one backward pass for both losses; the critic weights
are detached in the actor path so the actor loss puts no gradient into the critic).
"""

from __future__ import annotations

import copy
import logging
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from uav_duel_sim.core.features import RAW, FeatureSpec

from . import torch_state
from .config import LearnerConfig
from .meta import AdaptiveSchedule, entropy_weight_rule, reptile_step
from .networks import ActorBank, AttentionCritic, MLPCritic, plain_autograd

log = logging.getLogger(__name__)

Batch = dict[str, Tensor]


def gumbel_noise(shape: tuple[int, ...], gen: torch.Generator) -> Tensor:
    """Standard Gumbel samples -log(-log U), U clamped away from 0 so the noise is always finite."""
    u = torch.rand(shape, generator=gen).clamp_(min=1e-12)
    return -torch.log(-torch.log(u))


def straight_through_gumbel(logits: Tensor, temperature: float, noise: Tensor) -> Tensor:
    """One-hot sample of softmax(logits) in the forward pass, d softmax((logits+g)/T) in the backward pass."""
    soft = torch.softmax((logits + noise) / temperature, dim=-1)
    hard = F.one_hot(soft.argmax(-1), logits.shape[-1]).to(soft.dtype)
    return hard - soft.detach() + soft


class MADDPG:
    """All red learners of one team: actors, critics, targets, optimisers, schedule and counters."""

    features = FeatureSpec(RAW)  # the actors read the observation itself (policy file "features": raw)

    def __init__(
        self,
        cfg: LearnerConfig,
        n_red: int,
        n_blue: int,
        obs_dim: int,
        n_actions: int,
        seed: int = 0,
    ) -> None:
        self.cfg = cfg
        self.n_red, self.n_blue, self.n_agents = n_red, n_blue, n_red + n_blue
        self.obs_dim, self.n_actions = obs_dim, n_actions
        self.n_twin = 2 if cfg.twin else 1
        self.seed = int(seed)
        s_init, s_update, s_act = np.random.SeedSequence(self.seed).generate_state(3)
        init_gen = torch.Generator().manual_seed(int(s_init))
        self.update_gen = torch.Generator().manual_seed(int(s_update))  # Gumbel noise of updates
        self.act_gen = torch.Generator().manual_seed(int(s_act))  # behaviour sampling

        self.actors = ActorBank(n_red, obs_dim, n_actions, cfg.actor_hidden, init_gen)
        if cfg.critic == "mlp":
            self.critics: MLPCritic | AttentionCritic = MLPCritic(
                self.n_twin, self.n_agents, n_red, obs_dim, n_actions, cfg.critic_hidden, init_gen
            )
        else:
            self.critics = AttentionCritic(
                self.n_twin, self.n_agents, n_red, obs_dim, n_actions, cfg.attention_dim,
                cfg.attention_head_hidden, cfg.attention_activation, init_gen,
            )  # fmt: skip
        self.actor_targets = copy.deepcopy(self.actors)
        self.critic_targets = copy.deepcopy(self.critics)
        for p in [*self.actor_targets.parameters(), *self.critic_targets.parameters()]:
            p.requires_grad_(False)
        self._actor_params = list(self.actors.parameters())
        self._critic_params = list(self.critics.parameters())
        self._critic_ordered = self.critics.ordered_params()
        self._target_params = [*self.actor_targets.parameters(), *self.critic_targets.parameters()]
        self._online_params = [*self._actor_params, *self._critic_params]
        # fused: one C++ kernel per tensor, ~0.3 ms less per optimiser step than foreach here (same formulas)
        self.actor_opt = torch.optim.Adam(self._actor_params, lr=cfg.actor_lr, fused=True)
        self.critic_opt = torch.optim.Adam(self._critic_params, lr=cfg.critic_lr, fused=True)

        self.schedule = AdaptiveSchedule(cfg)
        self._loss_fn = self._loss_terms  # torch.compile of it was tried: no faster here, 60 s warm-up
        self.updates = 0
        self.episodes = 0
        self.meta_updates = 0
        self.episodes_at_last_meta = 0

    # --- acting --------------------------------------------------------------------------------------
    @property
    def tau_exp(self) -> float:
        """Current exploration temperature of the behaviour policy."""
        return self.schedule.tau_exp

    @torch.no_grad()
    def act(self, obs_red: np.ndarray, tau: float | None = None, greedy: bool = False) -> np.ndarray:
        """Behaviour actions for red: obs (E, n_red, O) -> int64 (E, n_red), sampled from softmax(logits/tau).

        tau defaults to the schedule's tau_exp; greedy takes the argmax (evaluation).
        """
        obs = np.asarray(obs_red, dtype=np.float32)
        if obs.ndim != 3 or obs.shape[1:] != (self.n_red, self.obs_dim):
            raise ValueError(f"obs_red: shape {obs.shape}, expected (E, {self.n_red}, {self.obs_dim})")
        logits = self.actors(torch.from_numpy(np.ascontiguousarray(obs.transpose(1, 0, 2))))
        if greedy:
            a = logits.argmax(-1)
        else:
            t = self.tau_exp if tau is None else float(tau)
            if not t > 0:
                raise ValueError(f"tau: {t} must be > 0")
            a = (logits / t + gumbel_noise(tuple(logits.shape), self.act_gen)).argmax(-1)
            eps = self.cfg.explore_epsilon
            if eps > 0:  # the exploration floor: a uniform action now and then, whatever the actor says
                u = torch.rand(a.shape, generator=self.act_gen)
                a = torch.where(u < eps, torch.randint(0, self.n_actions, a.shape, generator=self.act_gen), a)
        return a.t().numpy().astype(np.int64)

    # --- learning ------------------------------------------------------------------------------------
    def _losses(self, batch: Batch, fixed_entropy_weight: bool = False) -> tuple[Tensor, Tensor, dict]:
        """Losses of one batch; draws the Gumbel noise here (eager, from update_gen) for `_loss_terms`."""
        b, r, na = batch["obs"].shape[0], self.n_red, self.n_actions
        g_next = gumbel_noise((r, b, na), self.update_gen)
        g_pi = gumbel_noise((r, b, na), self.update_gen)
        ema = 0.0 if fixed_entropy_weight or self.schedule.var_ema is None else self.schedule.var_ema
        out = self._loss_fn(
            batch["obs"], batch["next_obs"], batch["actions"], batch["rewards"], batch["terminated"],
            g_next, g_pi, torch.tensor(ema, dtype=torch.float32), batch.get("horizons"),
        )  # fmt: skip
        critic_loss, actor_loss, q_mean, entropy, td_var, lam = out
        return critic_loss, actor_loss, {"q_mean": q_mean, "entropy": entropy, "td_var": td_var, "lam": lam}

    @torch.no_grad()
    def td_target(
        self, nobs: Tensor, rew: Tensor, not_term: Tensor, g_next: Tensor, horizons: Tensor | None = None
    ) -> Tensor:
        """y_i = r_i + gamma (1 - terminated) min_m Q^{m,target}_i(o', a'), a'_j ~ softmax(target actor_j(o'_j))
        sampled with the Gumbel noise g_next (R, B, nA). nobs (B, A, O), rew (R, B), not_term (B,) -> (R, B).
        Only TARGET networks are used; with one critic the min is over that one."""
        r, na, t, b = self.n_red, self.n_actions, self.n_twin, nobs.shape[0]
        tlog = self.actor_targets(nobs[:, :r].transpose(0, 1))  # (R, B, nA)
        a_next = (tlog + g_next).argmax(-1)  # a sample of softmax(target logits)
        a_next_oh = F.one_hot(a_next.t(), na).to(torch.float32)  # (B, R, nA)
        q_next = self.critic_targets(nobs, a_next_oh).view(t, r, b).amin(0)  # min over twins
        discount = self.cfg.gamma if horizons is None else self.cfg.gamma**horizons  # n-step rows: gamma^n
        return rew + discount * not_term * q_next

    def _loss_terms(
        self,
        obs: Tensor,
        nobs: Tensor,
        actions: Tensor,
        rewards: Tensor,
        terminated: Tensor,
        g_next: Tensor,
        g_pi: Tensor,
        ema: Tensor,
        horizons: Tensor | None = None,
    ) -> tuple[Tensor, ...]:
        """Pure tensor function (no Python state, no host sync) so that it can be torch.compile'd."""
        cfg, r, na, t = self.cfg, self.n_red, self.n_actions, self.n_twin
        b = obs.shape[0]
        act_oh = F.one_hot(actions[:, :r], na).to(torch.float32)  # (B, R, nA)
        rew = rewards[:, :r].t()  # (R, B)
        not_term = 1.0 - terminated  # truncated deliberately ignored: time limits bootstrap
        y = self.td_target(nobs, rew, not_term, g_next, horizons)
        cache: dict[str, Tensor] = {}
        q = self.critics(obs, act_oh, cache=cache).view(t, r, b)
        td = q - y  # both twins against the same y
        critic_loss = td.pow(2).mean(-1).sum()

        logits = self.actors(obs[:, :r].transpose(0, 1))  # (R, B, nA)
        a_st = straight_through_gumbel(logits, cfg.gumbel_tau, g_pi)
        detached = [p.detach() for p in self._critic_ordered]
        q_pi = self.critics.forward_policy(obs, act_oh, a_st, params=detached, cache=cache)  # Q^1_i, (R, B)
        logp = torch.log_softmax(logits, dim=-1)
        entropy = -(logp.exp() * logp).sum(-1).mean(-1)  # (R,)
        with torch.no_grad():
            td_var = td[0].var(dim=-1).mean()
            lam = entropy_weight_rule(td_var, ema, cfg) if cfg.meta else torch.tensor(cfg.entropy_coef)
        actor_loss = (-q_pi.mean(-1) - lam * entropy).sum()
        return critic_loss, actor_loss, q.detach().mean(), entropy.detach().mean(), td_var, lam

    def _clip(self) -> None:
        if self.cfg.grad_clip > 0:
            _clip_per_model(self._actor_params, self.n_red, self.cfg.grad_clip)
            _clip_per_model(self._critic_params, self.critics.clip_groups, self.cfg.grad_clip)

    def update(self, batch: Batch) -> dict[str, float]:
        """One gradient step of all critics and actors of the red team, then the soft target update."""
        critic_loss, actor_loss, st = self._losses(batch)
        td_var = float(st["td_var"])
        self.actor_opt.zero_grad(set_to_none=True)
        self.critic_opt.zero_grad(set_to_none=True)
        (critic_loss + actor_loss).backward()
        self._clip()
        self.critic_opt.step()
        self.actor_opt.step()
        with torch.no_grad():
            torch._foreach_lerp_(self._target_params, self._online_params, self.cfg.tau)
        self.schedule.observe_td_var(td_var)
        self.updates += 1
        return {
            "critic_loss": float(critic_loss.detach()),
            "actor_loss": float(actor_loss.detach()),
            "q_mean": float(st["q_mean"]),
            "entropy": float(st["entropy"]),
            "td_var": td_var,
            "entropy_weight": float(st["lam"]),
        }

    def update_reference(self, batch: Batch) -> dict[str, float]:
        """`update` with autograd recording every op (no hand-written backward, networks.plain_autograd):
        the oracle the fast update is tested against; same result to float tolerance."""
        with plain_autograd(self.actors, self.critics, self.actor_targets, self.critic_targets):
            return self.update(batch)

    @property
    def win_rate(self) -> float:
        """The W200 of the training episodes (NaN before the first)."""
        return self.schedule.win_rate

    def end_episode(self, win: bool) -> dict[str, float]:
        """Record one finished episode; returns the schedule after it (Eq. 25 with meta on)."""
        self.schedule.end_episode(win)
        self.episodes += 1
        return {"tau_exp": self.tau_exp, "win_rate": self.schedule.win_rate}

    def maybe_meta_update(self, sample_recent: Callable[[], Batch]) -> bool:
        """Reptile every k_meta episodes (meta on only): inner SGD steps on recent data, then
        theta <- theta + beta (theta_fast - theta) for actors and critics. Targets and Adam states stay."""
        cfg = self.cfg
        if not cfg.meta or self.episodes - self.episodes_at_last_meta < cfg.k_meta:
            return False
        sgd = torch.optim.SGD(self._online_params, lr=cfg.meta_inner_lr)

        def inner() -> None:
            for _ in range(cfg.meta_inner_steps):
                c_loss, a_loss, _ = self._losses(sample_recent(), fixed_entropy_weight=True)
                sgd.zero_grad(set_to_none=True)
                (c_loss + a_loss).backward()
                self._clip()
                sgd.step()

        deltas = reptile_step(self._online_params, inner, cfg.meta_beta)
        for p in self._online_params:
            p.grad = None
        self.meta_updates += 1
        self.episodes_at_last_meta = self.episodes
        moved = float(sum(float(d.pow(2).sum()) for d in deltas) ** 0.5) * cfg.meta_beta
        log.info(
            "Reptile meta-update %d at episode %d (|step| = %.3g)", self.meta_updates, self.episodes, moved
        )
        return True

    # --- actor weights under the agents' naming contract ----------------------------------------------
    def export_actor_tensors(self, agent_index: int) -> dict[str, np.ndarray]:
        """Red agent i's actor as {"fc0.weight": (h0, O), "fc0.bias": (h0,), ...}: float32, C-contiguous."""
        self._check_index(agent_index)
        return {
            k: np.ascontiguousarray(v.numpy(), dtype=np.float32)
            for k, v in self.actors.export_agent(agent_index).items()
        }

    def load_actor_tensors(
        self, agent_index: int, tensors: dict[str, np.ndarray], also_target: bool = True
    ) -> None:
        """Set red agent i's actor (and by default its target) from contract-named arrays."""
        self._check_index(agent_index)
        t = {k: torch.as_tensor(np.asarray(v, dtype=np.float32)) for k, v in tensors.items()}
        self.actors.load_agent(agent_index, t)
        if also_target:
            self.actor_targets.load_agent(agent_index, t)

    def _check_index(self, i: int) -> None:
        if not (isinstance(i, int | np.integer) and 0 <= int(i) < self.n_red):
            raise ValueError(f"agent_index: {i!r} not in [0, {self.n_red})")

    @property
    def architecture(self) -> dict[str, Any]:
        """Actor architecture for policy files and weights messages."""
        return {"type": "mlp", "activation": "relu", "output": "logits", "sizes": list(self.actors.sizes)}

    # --- checkpoint state ----------------------------------------------------------------------------
    def _torch_parts(self) -> tuple[dict, dict, dict]:
        mods = {"actors": self.actors, "critics": self.critics, "actor_targets": self.actor_targets,
                "critic_targets": self.critic_targets}  # fmt: skip
        opts = {
            "actor_opt": (self.actor_opt, self._actor_params),
            "critic_opt": (self.critic_opt, self._critic_params),
        }
        return mods, opts, {"update_gen": self.update_gen, "act_gen": self.act_gen}

    def state_tensors(self) -> dict[str, Tensor]:
        """Every tensor needed to continue bit-for-bit: networks, targets, optimiser states, generators."""
        return torch_state.state_tensors(*self._torch_parts())

    def state_json(self) -> dict[str, Any]:
        """JSON-able counters, schedule and shapes."""
        return {
            "config": self.cfg.to_dict(),
            "algorithm": self.cfg.algorithm,
            "n_red": self.n_red,
            "n_blue": self.n_blue,
            "obs_dim": self.obs_dim,
            "n_actions": self.n_actions,
            "seed": self.seed,
            "updates": self.updates,
            "episodes": self.episodes,
            "meta_updates": self.meta_updates,
            "episodes_at_last_meta": self.episodes_at_last_meta,
            "schedule": self.schedule.state(),
        }

    def load_state(self, tensors: dict[str, Tensor], meta: dict[str, Any]) -> None:
        """Restore from `state_tensors()` / `state_json()`; every expected key must be present with the
        right shape and dtype, else ValueError (nothing is half-loaded: all checks run before any copy)."""
        torch_state.check_shapes(meta, self)
        if meta.get("config") != self.cfg.to_dict():
            raise ValueError("config: checkpoint was written with a different learner config")
        counters = torch_state.counters_from(
            meta, ("updates", "episodes", "meta_updates", "episodes_at_last_meta")
        )
        sched = AdaptiveSchedule(self.cfg)
        sched.load_state(meta["schedule"])
        torch_state.check_and_load(tensors, *self._torch_parts())
        self.schedule = sched
        for k, v in counters.items():
            setattr(self, k, v)
        if isinstance(meta.get("seed"), int):
            self.seed = meta["seed"]  # informational: the generators' states were restored above


def _clip_per_model(params: list[Tensor], n_models: int, max_norm: float) -> None:
    """Clip each of `n_models` stacked networks' gradient norm separately. Every parameter has a leading
    dim that is a multiple of n_models, ordered so that reshape(n_models, -1) groups rows by network."""
    grads = [p.grad for p in params if p.grad is not None]
    if not grads:
        return
    # one (n_models, total) copy and two foreach calls instead of three ops per tensor (~0.15 ms less)
    sq = torch.cat([g.reshape(n_models, -1) for g in grads], 1).pow(2).sum(1)
    coef = (max_norm / (sq.sqrt() + 1e-6)).clamp_(max=1.0).view(n_models, 1)
    torch._foreach_mul_([g.view(n_models, -1) for g in grads], [coef] * len(grads))
