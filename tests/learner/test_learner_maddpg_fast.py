"""The MADDPG family's fast update against its plain-autograd oracle (`networks.plain_autograd`,
`MADDPG.update_reference`), on fixed inputs: the hand-written MLP node, the attention step, the losses and
gradients of all four algorithms, one whole update, a Reptile step, and checkpoints across the two paths."""

from __future__ import annotations

import platform

import pytest
import torch
from learner_helpers import ALGOS, make_algo, random_batch

from uav_duel_learner.heap import retain_freed_memory
from uav_duel_learner.maddpg import MADDPG
from uav_duel_learner.networks import NARROW, AttentionCritic, BatchedMLP, _Attend, plain_autograd

TOL = {"rtol": 1e-5, "atol": 1e-6}


def _all_nets(algo: MADDPG) -> tuple[torch.nn.Module, ...]:
    return algo.actors, algo.critics, algo.actor_targets, algo.critic_targets


@pytest.mark.parametrize("shared_input", [False, True])
@pytest.mark.parametrize("detached", [False, True])
def test_hand_mlp_node_equals_autograd_of_the_plain_layers(shared_input: bool, detached: bool) -> None:
    g = torch.Generator().manual_seed(0)
    sizes = (17, 20, 8, 1)
    assert min(sizes[1:]) < NARROW <= max(sizes[1:])  # both the plain and the transposed matmuls
    mlp = BatchedMLP(4, sizes, g)
    x0 = torch.randn(*((40,) if shared_input else (2, 40)), sizes[0], generator=g)
    dout = torch.randn(2, 40, 1, generator=g)
    models = slice(1, 3)  # a slice of the stacked models, as the twins' and the policy's calls use

    def grads(hand: bool) -> list[torch.Tensor]:
        mlp.hand_backward = hand
        x = x0.clone().requires_grad_(True)
        params = [p.detach() for p in mlp.ordered_params()] if detached else None
        out = mlp(x, models, params)
        wrt = [x] if detached else [x, *mlp.ordered_params()]
        return [out.detach(), *torch.autograd.grad(out, wrt, dout)]

    for mine, ref in zip(grads(True), grads(False), strict=True):
        torch.testing.assert_close(mine, ref, **TOL)


def test_attention_step_backward_equals_autograd_of_its_formula() -> None:
    g = torch.Generator().manual_seed(1)
    # scores of order 1, as 1/sqrt(d) scales them in the critic (float32 rounding of a peaked softmax
    # backward is all that larger ones add)
    u = (0.4 * torch.randn(50, 3, 8, generator=g)).requires_grad_(True)
    z = (0.4 * torch.randn(50, 6, 8, generator=g)).requires_grad_(True)
    dzeta = torch.randn(50, 3, 8, generator=g)
    zeta, alpha = _Attend.apply(u, z)
    mine = torch.autograd.grad(zeta, [u, z], dzeta)
    alpha_ref = torch.softmax(u @ z.transpose(1, 2), -1)
    zeta_ref = alpha_ref @ z
    ref = torch.autograd.grad(zeta_ref, [u, z], dzeta)
    torch.testing.assert_close(alpha, alpha_ref.detach(), **TOL)
    torch.testing.assert_close(zeta, zeta_ref, **TOL)
    for a, b in zip(mine, ref, strict=True):
        torch.testing.assert_close(a, b, **TOL)


def test_plain_autograd_switches_every_fast_module_and_restores_it() -> None:
    algo = make_algo("cm-maddpg")
    mods = [m for net in _all_nets(algo) for m in net.modules()]
    fast = [m for m in mods if isinstance(m, BatchedMLP | AttentionCritic)]
    assert len(fast) == 6 and all(m.hand_backward for m in fast)  # 2 actor banks, 2 critics + their heads
    with pytest.raises(RuntimeError), plain_autograd(*_all_nets(algo)):
        assert not any(m.hand_backward for m in fast)
        raise RuntimeError
    assert all(m.hand_backward for m in fast)


@pytest.mark.parametrize("algo_name", ALGOS)
def test_losses_and_gradients_equal_the_plain_path(algo_name: str) -> None:
    algo = make_algo(algo_name, seed=3)
    algo.schedule.var_ema = 0.7  # meta on: the entropy weight then depends on the TD-error variance
    batch = random_batch(64, seed=4)
    gen = algo.update_gen.get_state()

    def losses_and_grads() -> list[torch.Tensor]:
        algo.update_gen.set_state(gen)  # the same Gumbel noise on both paths
        c_loss, a_loss, st = algo._losses(batch)
        grads = torch.autograd.grad(c_loss + a_loss, algo._online_params)
        return [c_loss.detach(), a_loss.detach(), st["q_mean"], st["lam"], *grads]

    mine = losses_and_grads()
    with plain_autograd(*_all_nets(algo)):
        ref = losses_and_grads()
    assert all(g.abs().sum() > 0 for g in ref[4:])  # every parameter gets a gradient: none is compared at 0
    for a, b in zip(mine, ref, strict=True):
        torch.testing.assert_close(a, b, **TOL)


def _state_close(a: MADDPG, b: MADDPG) -> None:
    ta, tb = a.state_tensors(), b.state_tensors()
    assert sorted(ta) == sorted(tb)
    for k in ta:
        torch.testing.assert_close(ta[k], tb[k], **TOL, msg=k)


@pytest.mark.parametrize("algo_name", ALGOS)
def test_one_update_equals_the_reference_update(algo_name: str) -> None:
    fast, ref = make_algo(algo_name, seed=5), make_algo(algo_name, seed=5)
    for step in range(3):  # the Adam moments and the TD-variance EMA of earlier steps take part
        batch = random_batch(64, seed=10 + step)
        st_fast, st_ref = fast.update(batch), ref.update_reference(batch)
        assert st_fast.keys() == st_ref.keys()
        for k in st_fast:
            assert st_fast[k] == pytest.approx(st_ref[k], rel=1e-5, abs=1e-6), k
    _state_close(fast, ref)
    assert fast.updates == ref.updates == 3


def test_a_reptile_step_equals_the_plain_path() -> None:
    fast, ref = (make_algo("cm-maddpg", seed=6, k_meta=1, meta_inner_steps=2) for _ in range(2))
    for algo in (fast, ref):
        algo.update(random_batch(64, seed=7))
        algo.end_episode(True)
    assert fast.maybe_meta_update(lambda: random_batch(64, seed=8))
    with plain_autograd(*_all_nets(ref)):
        assert ref.maybe_meta_update(lambda: random_batch(64, seed=8))
    _state_close(fast, ref)


def test_a_checkpoint_of_the_plain_path_continues_on_the_fast_one() -> None:
    """The fast path changes no parameter or state key: what the plain path (and the code before it) wrote
    loads, and the next updates agree."""
    ref = make_algo("cm-maddpg", seed=9)
    ref.update_reference(random_batch(64, seed=11))
    fast = make_algo("cm-maddpg", seed=0)
    fast.load_state(ref.state_tensors(), ref.state_json())
    _state_close(fast, ref)
    batch = random_batch(64, seed=12)
    fast.update(batch)
    ref.update_reference(batch)
    _state_close(fast, ref)


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="mallopt is glibc's")
def test_retain_freed_memory_sets_the_thresholds_and_changes_no_result() -> None:
    a, b = make_algo("cm-maddpg", seed=13), make_algo("cm-maddpg", seed=13)
    batch = random_batch(64, seed=14)
    a.update(batch)
    assert retain_freed_memory()
    b.update(batch)
    _state_close(a, b)
