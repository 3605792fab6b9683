"""Meta-strategy: Reptile step, Eq. (25) schedule, TD-variance loss weight, Reptile in the algorithm."""

from __future__ import annotations

import math

import pytest
import torch
from learner_helpers import make_algo, random_batch

from uav_duel_learner.config import LearnerConfig
from uav_duel_learner.meta import AdaptiveSchedule, entropy_weight_rule, reptile_step, tau_exp_from_win_rate


def test_reptile_step_on_a_quadratic_equals_the_formula() -> None:
    theta0 = torch.tensor([1.0, -2.0, 3.0])
    target = torch.tensor([0.5, 0.5, -1.0])
    p = torch.nn.Parameter(theta0.clone())
    lr, k, beta = 0.1, 5, 0.3
    opt = torch.optim.SGD([p], lr=lr)

    def inner() -> None:
        for _ in range(k):
            opt.zero_grad()
            (0.5 * (p - target).pow(2).sum()).backward()
            opt.step()

    reptile_step([p], inner, beta)
    fast = target + (1 - lr) ** k * (theta0 - target)  # closed form of k SGD steps
    torch.testing.assert_close(p.detach(), theta0 + beta * (fast - theta0))


@pytest.mark.parametrize("w", [0.0, 0.2, 0.5, 0.9, 1.0])
def test_schedule_matches_eq_25(w: float) -> None:
    tau0, rho, eta = 1.3, 4.0, 0.6
    assert tau_exp_from_win_rate(w, tau0, rho, eta) == pytest.approx(
        tau0 * 0.5 * (1 + math.exp(-rho * (w - eta)))
    )
    assert tau_exp_from_win_rate(w, tau0, rho, eta, lo=0.9, hi=1.0) == pytest.approx(
        min(max(tau0 * 0.5 * (1 + math.exp(-rho * (w - eta))), 0.9), 1.0)
    )


def test_adaptive_schedule_uses_the_sliding_window() -> None:
    cfg = LearnerConfig(win_window=4, tau0=1.0, rho=3.0, eta=0.5, tau_exp_max=10.0)
    s = AdaptiveSchedule(cfg)
    assert s.tau_exp == 1.0  # no episode yet: tau_0
    for w in (0, 0, 1, 1, 1, 1):  # the window keeps the last 4: W = 1.0
        s.end_episode(bool(w))
    assert s.win_rate == 1.0
    assert s.tau_exp == pytest.approx(0.5 * (1 + math.exp(-1.5)))
    off = AdaptiveSchedule(cfg.replace(meta=False))
    off.end_episode(True)
    assert off.tau_exp == cfg.tau0  # meta off: fixed temperature


def test_entropy_weight_rule_scales_with_td_variance() -> None:
    cfg = LearnerConfig(entropy_coef=0.01, entropy_weight_min=0.5, entropy_weight_max=2.0)
    f = lambda v, e: float(entropy_weight_rule(torch.tensor(v), torch.tensor(e), cfg))  # noqa: E731
    assert f(1.0, 0.0) == pytest.approx(0.01)  # no running mean yet
    assert f(1.5, 1.0) == pytest.approx(0.015)
    assert f(10.0, 1.0) == pytest.approx(0.02)  # clipped high
    assert f(0.1, 1.0) == pytest.approx(0.005)  # clipped low
    s = AdaptiveSchedule(cfg)
    s.observe_td_var(2.0)
    s.observe_td_var(4.0)
    assert s.var_ema == pytest.approx(2.0 + cfg.var_ema * 2.0)


def test_meta_update_fires_every_k_meta_episodes_and_is_a_small_pull() -> None:
    algo = make_algo("meta-maddpg", k_meta=3, meta_beta=0.5, meta_inner_steps=2, meta_inner_lr=0.01)
    sample = lambda: random_batch(32, seed=1)  # noqa: E731
    algo.end_episode(True)
    algo.end_episode(False)
    assert not algo.maybe_meta_update(sample)
    algo.end_episode(True)
    theta = [p.detach().clone() for p in algo._online_params]
    targets = [p.clone() for p in algo._target_params]
    adam = algo.actor_opt.state_dict()
    assert algo.maybe_meta_update(sample)
    assert algo.meta_updates == 1 and not algo.maybe_meta_update(sample)
    moved = [not torch.equal(a, b) for a, b in zip(theta, algo._online_params, strict=True)]
    assert all(moved)
    assert all(torch.equal(a, b) for a, b in zip(targets, algo._target_params, strict=True))
    assert algo.actor_opt.state_dict()["state"] == adam["state"]
    off = make_algo("maddpg", k_meta=1)
    off.end_episode(True)
    assert not off.maybe_meta_update(sample)
