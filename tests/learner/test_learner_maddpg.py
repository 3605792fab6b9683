"""The algorithm: gradient flow, TD target (target networks, twin min, truncation), actor I/O."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from learner_helpers import N_ACT, N_RED, OBS, make_algo, random_batch

from uav_duel_agents.policy_file import NumpyActor
from uav_duel_learner.maddpg import MADDPG, gumbel_noise


def test_update_runs_and_moves_actors_and_critics(algo_name: str) -> None:
    algo = make_algo(algo_name)
    before = [p.detach().clone() for p in algo._online_params]
    m = algo.update(random_batch())
    assert set(m) >= {"critic_loss", "actor_loss", "q_mean", "entropy", "td_var", "entropy_weight"}
    assert all(np.isfinite(v) for v in m.values())
    assert all(not torch.equal(a, b) for a, b in zip(before, algo._online_params, strict=True))
    assert algo.updates == 1


def test_actor_gradient_flows_through_straight_through_gumbel(algo_name: str) -> None:
    algo = make_algo(algo_name, entropy_coef=0.0)  # only the -Q term: gradient must come via the critic
    critic_loss, actor_loss, _ = algo._losses(random_batch())
    actor_loss.backward()
    for p in algo.actors.parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0
    for p in algo.critics.parameters():  # the actor loss sees detached critic weights
        assert p.grad is None or p.grad.abs().sum() == 0
    critic_loss.backward()
    for p in algo.critics.parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0


def _noise(algo: MADDPG, b: int) -> torch.Tensor:
    return gumbel_noise((N_RED, b, N_ACT), torch.Generator().manual_seed(5))


@pytest.mark.parametrize("name", ["critic-maddpg", "cm-maddpg"])
def test_twin_target_is_min_of_target_critics_with_target_actions(name: str) -> None:
    algo = make_algo(name)
    batch = random_batch(16)
    nobs, rew = batch["next_obs"], batch["rewards"][:, :N_RED].t()
    not_term = torch.ones(16)
    g = _noise(algo, 16)
    with torch.no_grad():  # make the targets differ from the online networks
        for p in [*algo.actor_targets.parameters(), *algo.critic_targets.parameters()]:
            p.add_(0.3 * torch.randn_like(p))
    y = algo.td_target(nobs, rew, not_term, g)
    with torch.no_grad():
        tlog = algo.actor_targets(nobs[:, :N_RED].transpose(0, 1))
        a = F.one_hot((tlog + g).argmax(-1).t(), N_ACT).float()
        q = algo.critic_targets(nobs, a).view(2, N_RED, 16)
    expected = rew + algo.cfg.gamma * torch.minimum(q[0], q[1])
    torch.testing.assert_close(y, expected)
    assert not torch.allclose(q[0], q[1])  # the min actually chooses
    # the online networks do not enter the target
    with torch.no_grad():
        for p in [*algo.actors.parameters(), *algo.critics.parameters()]:
            p.mul_(-3.0)
    torch.testing.assert_close(algo.td_target(nobs, rew, not_term, g), y)


def test_both_twins_regress_to_the_same_target() -> None:
    algo = make_algo("critic-maddpg")
    batch = random_batch(16)
    g = _noise(algo, 16)
    y = algo.td_target(batch["next_obs"], batch["rewards"][:, :N_RED].t(), torch.ones(16), g)
    act = F.one_hot(batch["actions"][:, :N_RED], N_ACT).float()
    q = algo.critics(batch["obs"], act).view(2, N_RED, 16)
    loss = sum(((q[m] - y) ** 2).mean(-1).sum() for m in range(2))
    out = algo._loss_terms(batch["obs"], batch["next_obs"], batch["actions"], batch["rewards"],
                           batch["terminated"], g, g, torch.tensor(0.0))  # fmt: skip
    torch.testing.assert_close(out[0], loss)


def test_truncation_bootstraps_and_termination_does_not() -> None:
    algo = make_algo("maddpg")
    batch = random_batch(8)
    rew = batch["rewards"][:, :N_RED].t()
    g = _noise(algo, 8)
    term = torch.tensor([0, 0, 0, 0, 1, 1, 1, 1], dtype=torch.float32)
    trunc = torch.tensor([0, 1, 0, 1, 0, 1, 0, 1], dtype=torch.float32)
    batch["terminated"], batch["truncated"] = term, trunc
    y = algo.td_target(batch["next_obs"], rew, 1.0 - term, g)
    torch.testing.assert_close(y[:, 4:], rew[:, 4:])  # terminal: no bootstrap, truncated or not
    boot = algo.td_target(batch["next_obs"], rew, torch.ones(8), g)
    torch.testing.assert_close(y[:, :4], boot[:, :4])  # truncated or not: bootstrapped
    assert (y[:, :4] - rew[:, :4]).abs().min() > 0
    # the loss follows the same rule: only `terminated` enters it
    out_t = algo._loss_terms(batch["obs"], batch["next_obs"], batch["actions"], batch["rewards"], term, g, g,
                             torch.tensor(0.0))  # fmt: skip
    batch2 = dict(batch, truncated=torch.zeros(8))
    out_0 = algo._loss_terms(batch2["obs"], batch2["next_obs"], batch2["actions"], batch2["rewards"], term, g, g,
                             torch.tensor(0.0))  # fmt: skip
    torch.testing.assert_close(out_t[0], out_0[0])


def test_act_shapes_greedy_and_exploration_temperature() -> None:
    algo = make_algo("cm-maddpg")
    obs = np.random.default_rng(0).standard_normal((400, N_RED, OBS)).astype(np.float32)
    a = algo.act(obs, tau=1.0)
    assert a.shape == (400, N_RED) and a.dtype == np.int64 and a.min() >= 0 and a.max() < N_ACT
    greedy = algo.act(obs, greedy=True)
    with torch.no_grad():
        logits = algo.actors(torch.from_numpy(obs.transpose(1, 0, 2).copy()))
    np.testing.assert_array_equal(greedy, logits.argmax(-1).t().numpy())
    cold = algo.act(obs, tau=1e-4)  # a near-zero exploration temperature is greedy (up to near-ties)
    assert (cold == greedy).mean() > 0.99
    hot = np.concatenate([algo.act(obs, tau=100.0) for _ in range(5)])  # near uniform
    freq = np.bincount(hot.ravel(), minlength=N_ACT) / hot.size
    assert np.all(np.abs(freq - 1 / N_ACT) < 0.03)
    with pytest.raises(ValueError, match="obs_red"):
        algo.act(obs[:, :2])


def test_exported_actor_runs_identically_in_numpy_and_loads_back() -> None:
    algo = make_algo("maddpg", seed=3)
    obs = np.random.default_rng(1).standard_normal((10, N_RED, OBS)).astype(np.float32)
    with torch.no_grad():
        logits = algo.actors(torch.from_numpy(obs.transpose(1, 0, 2).copy())).numpy()
    for i in range(N_RED):
        t = algo.export_actor_tensors(i)
        assert all(v.dtype == np.float32 and v.flags.c_contiguous for v in t.values())
        np.testing.assert_allclose(NumpyActor(t).logits(obs[:, i]), logits[i], rtol=1e-5, atol=1e-5)
    other = make_algo("maddpg", seed=4)
    other.load_actor_tensors(2, algo.export_actor_tensors(2))
    for k, v in algo.export_actor_tensors(2).items():
        np.testing.assert_array_equal(other.export_actor_tensors(2)[k], v)
    bad = algo.export_actor_tensors(0)
    bad["fc0.weight"] = bad["fc0.weight"][:, :5]
    with pytest.raises(ValueError, match="fc0"):
        other.load_actor_tensors(0, bad)
    with pytest.raises(ValueError, match="agent_index"):
        other.export_actor_tensors(3)


def test_soft_update_moves_targets_by_tau() -> None:
    algo = make_algo("maddpg", tau=0.25)
    tgt0 = [p.clone() for p in algo._target_params]
    algo.update(random_batch())
    for t0, t1, p in zip(tgt0, algo._target_params, algo._online_params, strict=True):
        torch.testing.assert_close(t1, t0 + 0.25 * (p - t0))


def test_nstep_horizons_discount_the_bootstrap_by_gamma_to_the_n() -> None:
    algo = make_algo("maddpg")
    batch = random_batch(8)
    g = _noise(algo, 8)
    rew = batch["rewards"][:, :N_RED].t()
    one = algo.td_target(batch["next_obs"], rew, torch.ones(8), g)
    three = algo.td_target(batch["next_obs"], rew, torch.ones(8), g, torch.full((8,), 3.0))
    q_next = (one - rew) / algo.cfg.gamma
    torch.testing.assert_close(three, rew + algo.cfg.gamma**3 * q_next)


def test_exploration_floor_takes_uniform_actions() -> None:
    algo = make_algo("maddpg", explore_epsilon=1.0)
    obs = np.zeros((3000, N_RED, 14), np.float32)
    counts = np.bincount(algo.act(obs, tau=0.01).ravel(), minlength=N_ACT) / (3000 * N_RED)
    assert np.all(np.abs(counts - 1 / N_ACT) < 0.02), counts
    plain = make_algo("maddpg").act(obs, tau=1e-4)
    for i in range(N_RED):  # without the floor: (nearly) each actor's argmax
        assert np.bincount(plain[:, i], minlength=N_ACT).max() > 0.9 * 3000
