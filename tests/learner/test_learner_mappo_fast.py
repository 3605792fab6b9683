"""MAPPO's fast update against its plain oracle: the hand-written MLP backward, the closed-form loss gradient,
the flat Adam and a whole update (`MAPPO.learn` vs `MAPPO.learn_reference`), on fixed inputs; the teacher
term; the benchmark's plumbing on a tiny size."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn

from uav_duel_learner.config import PPOConfig
from uav_duel_learner.flat_adam import FlatAdam
from uav_duel_learner.mappo import (
    MAPPO,
    Rollout,
    concat_rollouts,
    global_state_dim,
    ppo_loss_grad,
    ppo_losses,
)
from uav_duel_learner.networks import NARROW, BatchedMLP, mlp_backward, mlp_forward_train

R, B, OBS, NA = 3, 3, 14, 6
TOL = {"rtol": 1e-5, "atol": 1e-6}


@pytest.mark.parametrize("models,sizes", [(1, (17, 20, 8, NA)), (3, (17, 16, 20, 3))])
def test_hand_written_mlp_backward_equals_autograd(models: int, sizes: tuple[int, ...]) -> None:
    assert min(sizes[1:]) < NARROW <= max(sizes[1:])  # both the plain and the transposed matmuls
    g = torch.Generator().manual_seed(0)
    mlp = BatchedMLP(models, sizes, g)
    x = torch.randn(models, 50, sizes[0], generator=g)
    dout = torch.randn(models, 50, sizes[-1], generator=g)
    out = mlp(x)
    grads = torch.autograd.grad(out, mlp.ordered_params(), dout)
    with torch.no_grad():
        ws, bs = [w.detach() for w in mlp.weights], [b.detach() for b in mlp.biases]
        acts = mlp_forward_train(ws, bs, x)
        gws, gbs = [torch.empty_like(w) for w in ws], [torch.empty_like(b) for b in bs]
        mlp_backward(ws, acts, dout, gws, gbs)
    torch.testing.assert_close(acts[-1], out.detach(), **TOL)
    for mine, ref in zip([*gws, *gbs], grads, strict=True):
        torch.testing.assert_close(mine, ref, **TOL)


@pytest.mark.parametrize("decoupled,teacher", [(False, False), (True, False), (False, True), (True, True)])
def test_closed_form_loss_gradient_equals_autograd_through_ppo_losses(decoupled: bool, teacher: bool) -> None:
    g = torch.Generator().manual_seed(1)
    n, clip, c_h, c_t = 400, 0.2, 0.01, 0.3
    logits = torch.randn(n, NA, generator=g).requires_grad_(True)
    act = torch.randint(0, NA, (n,), generator=g)
    # behaviour log-probs near the current ones so that both clipped and unclipped samples occur
    with torch.no_grad():
        old = torch.log_softmax(logits, -1).gather(-1, act[:, None])[:, 0] + 0.3 * torch.randn(n, generator=g)
    adv = torch.randn(n, generator=g)
    valid = torch.rand(n, generator=g) > 0.2
    weight = torch.rand(n, generator=g) * 2 if decoupled else None
    tch = torch.randint(0, NA, (n,), generator=g) if teacher else None
    pl, ent, diag = ppo_losses(logits, act, old, adv, valid, clip, weight, tch, c_t)
    (ref,) = torch.autograd.grad(pl - c_h * ent, logits)
    wn = valid.float() / valid.sum()
    dz, st = ppo_loss_grad(logits.detach(), act, old, adv, wn, clip, c_h, weight, tch, c_t)
    assert 0.05 < diag["clip_frac"].item() < 0.95  # both branches of the surrogate are exercised
    torch.testing.assert_close(dz, ref, **TOL)
    torch.testing.assert_close(st["policy_loss"], pl.detach(), **TOL)
    torch.testing.assert_close(st["entropy"], ent.detach(), **TOL)
    assert sorted(st) == sorted(["policy_loss", "entropy", *diag])
    for k, v in diag.items():
        torch.testing.assert_close(st[k], v, **TOL)


def test_flat_adam_is_clip_grad_norm_then_torch_adam() -> None:
    g = torch.Generator().manual_seed(2)
    ref, fast = BatchedMLP(1, (7, 9, 4), g), BatchedMLP(1, (7, 9, 4))
    fast.load_state_dict(ref.state_dict())
    opt_r = torch.optim.Adam(ref.parameters(), lr=1e-2, eps=1e-5, foreach=True)
    opt_f = torch.optim.Adam(fast.parameters(), lr=1e-2, eps=1e-5, foreach=True)
    grads = [[torch.randn(p.shape, generator=g) * 3 for p in ref.parameters()] for _ in range(5)]
    for k, gs in enumerate(grads):
        for p, gr in zip(ref.parameters(), gs, strict=True):
            p.grad = gr.clone()
        norm_r = nn.utils.clip_grad_norm_(ref.parameters(), 0.5)
        opt_r.step()
        flat = FlatAdam(opt_f, list(fast.parameters()))  # a fresh one every other step: state round trip
        for mine, gr in zip(flat.g, gs, strict=True):
            mine.copy_(gr)
        norm_f = flat.clip_and_step(0.5)
        torch.testing.assert_close(norm_f, norm_r, **TOL)
        flat.write_back()
        assert k > 0 or norm_r > 0.5  # the clip acts
    for p, q in zip(ref.parameters(), fast.parameters(), strict=True):
        torch.testing.assert_close(q, p, **TOL)
        for key in ("step", "exp_avg", "exp_avg_sq"):
            torch.testing.assert_close(opt_f.state[q][key], opt_r.state[p][key], **TOL)


def _rollout(t: int = 6, e: int = 8, seed: int = 0, extras: bool = False) -> Rollout:
    rng = np.random.default_rng(seed)
    s = global_state_dim(R + B)
    done = np.zeros((t, e), bool)
    done[-1] = True
    done[2, :3] = True
    ro = Rollout(rng.standard_normal((t, e, R, OBS)).astype(np.float32), rng.standard_normal((t, e, s)).astype(np.float32),
                 rng.integers(0, NA, (t, e, R)), -rng.uniform(0.1, 3.0, (t, e, R)).astype(np.float32),
                 rng.standard_normal((t, e, R)).astype(np.float32), done, rng.standard_normal((e, s)).astype(np.float32))  # fmt: skip
    if extras:
        ro.valid = rng.random((t, e, R)) > 0.2
        ro.teacher = rng.integers(0, NA, (t, e, R))
    return ro


@pytest.mark.parametrize(
    "cfg,extras",
    [({}, False), ({}, True), ({"share_actor": False}, True), ({"decoupled_clip": True}, False),
     ({"teacher_coef": 0.5, "normalize_advantages": False}, True)],
)  # fmt: skip
def test_fast_update_equals_the_reference_update(cfg: dict, extras: bool) -> None:
    c = PPOConfig.from_dict({"actor_hidden": [20, 8], "critic_hidden": [24], "minibatch_size": 10, **cfg})
    fast, ref = MAPPO(c, R, B, OBS, NA, seed=3), MAPPO(c, R, B, OBS, NA, seed=3)
    for k in range(2):  # the second update starts from Adam moments the first left
        ro = _rollout(seed=k, extras=extras)
        sf, sr = fast.learn(ro), ref.learn_reference(ro)
        assert sorted(sf) == sorted(sr) and ("teacher_ce" in sf) == extras
        for key in sr:
            assert sf[key] == pytest.approx(sr[key], rel=1e-4, abs=1e-6), key
    ts_f, ts_r = fast.state_tensors(), ref.state_tensors()
    assert sorted(ts_f) == sorted(ts_r)
    for key in ts_r:
        if key.startswith("rng."):
            assert torch.equal(ts_f[key], ts_r[key]), key  # the same minibatch permutations were drawn
        else:
            torch.testing.assert_close(ts_f[key], ts_r[key], rtol=1e-4, atol=1e-6, msg=key)
    js_f, js_r = fast.state_json(), ref.state_json()
    vn_f, vn_r = js_f.pop("value_norm"), js_r.pop("value_norm")  # from the critics' (equal) values
    assert js_f == js_r and vn_f == pytest.approx(vn_r, rel=1e-5)


def test_teacher_term_is_the_cross_entropy_of_the_teacher_action_over_valid_samples() -> None:
    logits = torch.log(torch.tensor([[0.25, 0.75], [0.5, 0.5], [0.9, 0.1]]))
    act, old, adv = torch.tensor([0, 0, 0]), torch.log(torch.tensor([0.25, 0.5, 0.9])), torch.zeros(3)
    valid = torch.tensor([True, True, False])
    teacher = torch.tensor([1, 0, 1])
    base, _, diag0 = ppo_losses(logits, act, old, adv, valid, 0.2)
    pl, _, diag = ppo_losses(logits, act, old, adv, valid, 0.2, teacher=teacher, teacher_coef=2.0)
    ce = -(np.log(0.75) + np.log(0.5)) / 2  # the third sample is not valid
    assert diag["teacher_ce"].item() == pytest.approx(ce, rel=1e-6)
    assert pl.item() == pytest.approx(base.item() + 2.0 * ce, rel=1e-6)
    assert "teacher_ce" not in diag0
    with pytest.raises(ValueError, match="teacher_coef"):
        PPOConfig(teacher_coef=-0.1)


def test_teacher_actions_are_validated_and_concatenated() -> None:
    a, b = _rollout(e=2, extras=True), _rollout(e=3, seed=1, extras=True)
    both = concat_rollouts([a, b])
    assert both.teacher is not None and both.teacher.shape == (6, 5, R)
    np.testing.assert_array_equal(both.teacher[:, 2:], b.teacher)
    b.teacher = None
    with pytest.raises(ValueError, match="teacher"):
        concat_rollouts([a, b])
    a.teacher = a.teacher + NA
    with pytest.raises(ValueError, match="rollout teacher"):
        a.validate(R, OBS, global_state_dim(R + B), NA)


def test_a_teacher_term_teaches_the_teacher_action() -> None:
    c = PPOConfig.from_dict({"actor_hidden": [16], "critic_hidden": [16], "minibatch_size": 16,
                             "teacher_coef": 1.0, "entropy_coef": 0.0})  # fmt: skip
    algo = MAPPO(c, R, B, OBS, NA, seed=0)
    ro = _rollout(t=8, e=8)
    ro.teacher = np.full_like(ro.actions, 2)
    first = algo.learn(ro)["teacher_ce"]
    for _ in range(10):
        last = algo.learn(ro)["teacher_ce"]
    assert last < 0.5 * first, (first, last)


def test_the_device_is_validated_and_cpu_is_the_default() -> None:
    from uav_duel_learner.config import TrainConfig

    assert MAPPO(PPOConfig(), R, B, OBS, NA).device == torch.device("cpu")
    for bad in ("gpu", "cuda:x", "", "cpu:0"):
        with pytest.raises(ValueError, match=r"device: .* must be 'cpu', 'cuda' or 'cuda:N'"):
            MAPPO(PPOConfig(), R, B, OBS, NA, device=bad)
    n_gpu = torch.cuda.device_count() if torch.cuda.is_available() else 0
    with pytest.raises(ValueError, match=f"torch sees {n_gpu} CUDA device"):
        MAPPO(PPOConfig(), R, B, OBS, NA, device=f"cuda:{n_gpu}")
    with pytest.raises(ValueError, match="only MAPPO runs off the CPU"):
        TrainConfig.from_dict({"algo": "maddpg", "device": "cuda"})
    assert TrainConfig.from_dict({"algo": "mappo", "device": "cuda"}).device == "cuda"


def test_the_benchmark_runs_on_a_tiny_size(capsys: pytest.CaptureFixture[str]) -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    import bench_learn_flops
    from torch.utils.flop_counter import FlopCounterMode

    algo = MAPPO(PPOConfig(minibatch_size=8), R, B, OBS, NA)
    ro = bench_learn_flops.recipe_rollout(4, 8)
    rec = bench_learn_flops.GemmRecorder()
    with rec:
        algo.learn(ro)
    with FlopCounterMode(display=False) as counter:
        algo.learn(ro)
    assert rec.flops == counter.get_total_flops() > 0  # the recorder counts what torch's counter counts
    res = bench_learn_flops.run([1], reps=1, e2e_rollouts=0, tiny=True)
    assert sorted(res) == ["cm@1", "mappo@1", "mappo_ref@1"]
    for r in res.values():
        assert r["mflop"] > 0 and r["ms"] > 0 and r["ratio"] > 0
    assert "CM-MADDPG / naive" in capsys.readouterr().out
