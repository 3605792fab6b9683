"""Networks: shapes, gradient flow, and the batched attention critic against the paper's formula."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from learner_helpers import N_ACT, N_BLUE, N_RED, OBS

from uav_duel_learner.networks import ActorBank, AttentionCritic, MLPCritic

A = N_RED + N_BLUE


def _inputs(b: int = 16, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    obs = torch.randn(b, A, OBS, generator=g)
    act = F.one_hot(torch.randint(0, N_ACT, (b, N_RED), generator=g), N_ACT).float()
    return obs, act


def _reference_attention_q(c: AttentionCritic, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
    """Section 2.2.1 written out per twin m, agent i and sample, with explicit q, k, v (no tricks)."""
    b = obs.shape[0]
    out = torch.zeros(c.n_twin * N_RED, b)
    d = c.dim
    for m in range(c.n_twin):
        for s in range(b):
            z = []
            for j in range(A):
                if j < N_RED:
                    x = torch.cat([obs[s, j], act[s, j]])
                    z.append(torch.relu(x @ c.w_red[m] + c.b_red[m, 0]))
                else:
                    z.append(torch.relu(obs[s, j] @ c.w_blue[m] + c.b_blue[m, 0]))
            for i in range(N_RED):
                q = z[i] @ c.w_q[m]
                ks = [zj @ c.w_k[m] for zj in z]
                vs = [zj @ c.w_v[m] for zj in z]
                scores = torch.stack([q @ k / math.sqrt(d) for k in ks])
                alpha = torch.softmax(scores, 0)
                ctx = sum(alpha[j] * vs[j] for j in range(A))
                h = torch.cat([z[i], ctx])
                model = m * N_RED + i
                for layer, (w, bias) in enumerate(zip(c.head.weights, c.head.biases, strict=True)):
                    h = h @ w[model] + bias[model, 0]
                    if layer < len(c.head.weights) - 1:
                        h = torch.relu(h)
                out[model, s] = h[0]
    return out


def test_attention_critic_matches_the_paper_formula() -> None:
    torch.manual_seed(0)
    c = AttentionCritic(2, A, N_RED, OBS, N_ACT, 8, (16,))
    obs, act = _inputs(5)
    q = c(obs, act)
    assert q.shape == (2 * N_RED, 5)
    torch.testing.assert_close(q, _reference_attention_q(c, obs, act), rtol=1e-4, atol=1e-5)
    q1, alpha = c(obs, act, twins=slice(0, 1), return_alpha=True)
    torch.testing.assert_close(q1, q[:N_RED])
    assert alpha.shape == (1, 5, N_RED, A)
    torch.testing.assert_close(alpha.sum(-1), torch.ones(1, 5, N_RED))


def test_forward_policy_equals_forward_with_agent_i_action_replaced() -> None:
    torch.manual_seed(1)
    obs, act = _inputs(7)
    act_pi = F.one_hot(torch.randint(0, N_ACT, (N_RED, 7)), N_ACT).float()
    for critic in (
        AttentionCritic(2, A, N_RED, OBS, N_ACT, 8, (16,)),
        MLPCritic(2, A, N_RED, OBS, N_ACT, (16,)),
    ):
        got = critic.forward_policy(obs, act, act_pi)
        assert got.shape == (N_RED, 7)
        for i in range(N_RED):
            joint = act.clone()
            joint[:, i] = act_pi[i]
            want = critic(obs, joint, twins=slice(0, 1))[i]
            torch.testing.assert_close(got[i], want, rtol=1e-5, atol=1e-6)
        cache: dict = {}
        critic(obs, act, cache=cache)
        torch.testing.assert_close(critic.forward_policy(obs, act, act_pi, cache=cache), got)


def test_actor_bank_shapes_and_export_contract() -> None:
    bank = ActorBank(N_RED, OBS, N_ACT, (64, 32))
    obs = torch.randn(N_RED, 9, OBS)
    logits = bank(obs)
    assert logits.shape == (N_RED, 9, N_ACT)
    t = bank.export_agent(1)
    assert {k: tuple(v.shape) for k, v in t.items()} == {
        "fc0.weight": (64, OBS), "fc0.bias": (64,), "fc1.weight": (32, 64), "fc1.bias": (32,),
        "fc2.weight": (N_ACT, 32), "fc2.bias": (N_ACT,),
    }  # fmt: skip
    h = obs[1]
    for layer in range(3):
        h = h @ t[f"fc{layer}.weight"].T + t[f"fc{layer}.bias"]
        if layer < 2:
            h = torch.relu(h)
    torch.testing.assert_close(h, logits[1])


def test_critic_gradients_reach_every_parameter() -> None:
    obs, act = _inputs(16)
    for critic in (
        AttentionCritic(2, A, N_RED, OBS, N_ACT, 8, (16,)),
        MLPCritic(1, A, N_RED, OBS, N_ACT, (16,)),
    ):
        critic(obs, act).pow(2).mean().backward()
        for name, p in critic.named_parameters():
            assert p.grad is not None and p.grad.abs().sum() > 0, name
