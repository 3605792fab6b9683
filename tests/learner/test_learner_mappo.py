"""MAPPO, exact and fast: GAE and the clipped loss against hand computations, the value targets, the
export folded into a plain MLP that the agents fly, rollout validation, the curriculum, and resume."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from uav_duel_agents.policy_file import NumpyActor, load_policy
from uav_duel_learner.checkpoint import load_checkpoint
from uav_duel_learner.config import PPOConfig, TrainConfig, parse_curriculum
from uav_duel_learner.export import actors_from_checkpoint
from uav_duel_learner.mappo import MAPPO, Rollout, gae, global_state, global_state_dim, ppo_losses
from uav_duel_learner.opponents import Curriculum
from uav_duel_learner.train import PPOTrainer
from uav_duel_sim.core.arena import BatchArena
from uav_duel_sim.core.params import ArenaParams
from uav_duel_sim.core.schedule import split_counts

R, B, OBS, NA = 3, 3, 14, 6


def _algo(**cfg: object) -> MAPPO:
    return MAPPO(
        PPOConfig.from_dict({"actor_hidden": [16, 16], "critic_hidden": [16], **cfg}), R, B, OBS, NA, seed=0
    )


def test_gae_matches_a_hand_computation_with_an_episode_end_inside() -> None:
    g, lam = 0.9, 0.5
    r = np.array([1.0, 2.0, 3.0], np.float32).reshape(3, 1, 1)
    v = np.array([0.5, 1.0, 1.5], np.float32).reshape(3, 1, 1)
    done = np.array([[False], [True], [False]])
    last = np.array([[2.0]], np.float32)
    # step 2: delta = 3 + 0.9*2 - 1.5 = 3.3, A2 = 3.3
    # step 1: the episode ends here: delta = 2 - 1 = 1, A1 = 1 (nothing flows back across the end)
    # step 0: delta = 1 + 0.9*1.0 - 0.5 = 1.4, A0 = 1.4 + 0.9*0.5*1 = 1.85
    adv = gae(r, v, done, last, g, lam)
    np.testing.assert_allclose(adv[:, 0, 0], [1.85, 1.0, 3.3], rtol=1e-6)


def test_clipped_loss_on_two_samples() -> None:
    # sample 0: ratio 2 with A = +1 -> clipped at 1.2; sample 1: ratio 0.5 with A = -1 -> min(-0.5, -0.8) = -0.8
    p_new = torch.tensor([[0.5, 0.5], [0.25, 0.75]])
    logits = torch.log(p_new)
    actions = torch.tensor([0, 0])
    old = torch.log(torch.tensor([0.25, 0.5]))
    adv = torch.tensor([1.0, -1.0])
    loss, ent, diag = ppo_losses(logits, actions, old, adv, torch.tensor([True, True]), clip=0.2)
    assert loss.item() == pytest.approx(-(1.2 + -0.8) / 2, rel=1e-6)
    h = [-(p * np.log(p)).sum() for p in (np.array([0.5, 0.5]), np.array([0.25, 0.75]))]
    assert ent.item() == pytest.approx(float(np.mean(h)), rel=1e-6)
    assert diag["clip_frac"].item() == pytest.approx(1.0)
    # a masked (defaulted) sample takes no part
    loss1, _, _ = ppo_losses(logits, actions, old, adv, torch.tensor([True, False]), clip=0.2)
    assert loss1.item() == pytest.approx(-1.2, rel=1e-6)


def test_decoupled_clip_weights_stale_samples_instead_of_clipping_them() -> None:
    # a sample whose behaviour probability mu = 0.25 is now pi = 0.5 (weights moved on since it was flown):
    # standard PPO has ratio 2, clipped at 1.2 with A > 0, so it gives no gradient; decoupled, the ratio is
    # pi / pi_prox = 1 at the update's start and the surrogate is weighted by pi_prox / mu = 2 (cap 2)
    logits = torch.log(torch.tensor([[0.5, 0.5]])).requires_grad_(True)
    actions, adv, valid = torch.tensor([0]), torch.tensor([1.0]), torch.tensor([True])
    mu = torch.log(torch.tensor([0.25]))
    loss, _, diag = ppo_losses(logits, actions, mu, adv, valid, clip=0.2)
    (g_std,) = torch.autograd.grad(loss, logits)
    assert diag["clip_frac"].item() == 1.0 and torch.count_nonzero(g_std) == 0
    prox = torch.log(torch.tensor([0.5]))
    loss_d, _, diag_d = ppo_losses(logits, actions, prox, adv, valid, clip=0.2, weight=torch.tensor([2.0]))
    (g_dec,) = torch.autograd.grad(loss_d, logits)
    assert loss_d.item() == pytest.approx(-2.0) and diag_d["clip_frac"].item() == 0.0
    # d(-2 pi_0 / pi_0,prox)/d logit_0 = -2 (1 - 0.5) = -1: the sample still teaches, twice as much
    assert g_dec[0].tolist() == pytest.approx([-1.0, 1.0])


def test_decoupled_clip_is_standard_ppo_on_on_policy_data() -> None:
    ro = _rollout(t=6, e=4)
    std = _algo()
    dec = _algo(decoupled_clip=True)
    dec.actor.load_state_dict(std.actor.state_dict())
    dec.critic.load_state_dict(std.critic.state_dict())
    with torch.no_grad():  # the rollout's log-probs are the current weights': what on-policy data carries
        lp = torch.log_softmax(std.logits(torch.from_numpy(ro.obs.reshape(-1, R, OBS))), -1)
        ro.logp = lp.gather(-1, torch.from_numpy(ro.actions.reshape(-1, R, 1))).reshape(ro.logp.shape).numpy()
    a, b = std.learn(ro), dec.learn(ro)
    assert a["policy_loss"] == pytest.approx(b["policy_loss"], rel=1e-4, abs=1e-6)
    for p, q in zip(std.actor.parameters(), dec.actor.parameters(), strict=True):
        torch.testing.assert_close(p, q, rtol=1e-4, atol=1e-6)
    # on stale data (behaviour log-probs of other weights) standard PPO starts clipped, decoupled does not
    stale = _rollout(t=6, e=4, seed=1)
    assert dec.learn(stale)["clip_frac"] < 0.5 * std.learn(stale)["clip_frac"]


def _rollout(t: int = 4, e: int = 5, seed: int = 0) -> Rollout:
    rng = np.random.default_rng(seed)
    s = global_state_dim(R + B)
    logp = -rng.uniform(0.1, 3.0, (t, e, R)).astype(np.float32)
    done = np.zeros((t, e), bool)
    done[-1] = True
    return Rollout(rng.standard_normal((t, e, R, OBS)).astype(np.float32), rng.standard_normal((t, e, s)).astype(np.float32),
                   rng.integers(0, NA, (t, e, R)), logp, rng.standard_normal((t, e, R)).astype(np.float32), done,
                   rng.standard_normal((e, s)).astype(np.float32))  # fmt: skip


def test_value_targets_are_gae_returns_with_the_current_critic_in_reward_units() -> None:
    algo = _algo(team_reward=False)
    ro = _rollout()
    algo.value_norm.update(np.array([3.0, 7.0, 5.0]))  # non-trivial mean/std to undo
    mean, std = algo.value_norm.stats
    with torch.no_grad():
        v = algo.values(torch.from_numpy(ro.state.reshape(-1, ro.state.shape[-1]))).numpy().reshape(4, 5, R)
        vl = algo.values(torch.from_numpy(ro.last_state)).numpy()
    adv, ret = algo.advantages(ro)
    expect = gae(ro.rewards, v * std + mean, ro.done, vl * std + mean, algo.cfg.gamma, algo.cfg.gae_lambda)
    np.testing.assert_allclose(adv, expect, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ret, expect + v * std + mean, rtol=1e-5, atol=1e-5)
    team = _algo(team_reward=True)  # every UAV learns the team's summed reward
    with torch.no_grad():
        v = team.values(torch.from_numpy(ro.state.reshape(-1, ro.state.shape[-1]))).numpy().reshape(4, 5, R)
        vl = team.values(torch.from_numpy(ro.last_state)).numpy()
    summed = np.repeat(ro.rewards.sum(-1, keepdims=True), R, axis=-1)
    adv_t, _ = team.advantages(ro)
    np.testing.assert_allclose(adv_t, gae(summed, v, ro.done, vl, 0.99, 0.95), rtol=1e-5, atol=1e-5)


def test_learning_lowers_the_value_loss_on_a_fixed_rollout() -> None:
    algo = _algo(epochs=8, minibatch_size=10)
    ro = _rollout(t=10, e=8)
    first = algo.learn(ro)["value_loss"]
    for _ in range(15):
        last = algo.learn(ro)["value_loss"]
    assert last < 0.5 * first, (first, last)
    assert algo.updates == 16 and algo.env_steps == 16 * 80


@pytest.mark.parametrize("share,relative", [(True, True), (True, False), (False, True)])
def test_export_folds_ids_and_input_map_into_a_plain_mlp_with_the_same_logits(
    share: bool, relative: bool
) -> None:
    algo = _algo(share_actor=share, relative_inputs=relative)
    for p in algo.actor.parameters():  # not the near-zero initial output layer: a real test
        torch.nn.init.normal_(p, std=0.5)
    obs = np.random.default_rng(1).standard_normal((7, R, OBS)).astype(np.float32)
    with torch.no_grad():
        want = algo.logits(torch.from_numpy(obs)).numpy()
    for i in range(R):
        got = NumpyActor(algo.export_actor_tensors(i)).logits(obs[:, i])
        np.testing.assert_allclose(got, want[:, i], rtol=1e-4, atol=1e-4)
    if share:  # the id matters: two UAVs on the same observation act differently
        same = np.repeat(obs[:, :1], R, axis=1)
        with torch.no_grad():
            lg = algo.logits(torch.from_numpy(same)).numpy()
        assert not np.allclose(lg[:, 0], lg[:, 1])


def test_rollout_validation_names_the_bad_array() -> None:
    algo = _algo()
    bad = _rollout()
    bad.rewards[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="rewards: non-finite"):
        algo.learn(bad)
    bad = _rollout()
    bad.actions[1, 1, 1] = NA
    with pytest.raises(ValueError, match="actions"):
        algo.learn(bad)
    bad = _rollout()
    bad.logp = bad.logp[:, :, :2]
    with pytest.raises(ValueError, match="logp: shape"):
        algo.learn(bad)
    assert algo.updates == 0


def test_global_state_carries_every_uav_and_the_time() -> None:
    p = ArenaParams()
    arena = BatchArena(p, n_envs=2, seed=3)
    obs = arena.reset()
    arena.step(np.full((2, 6), 5))  # everybody fires: cooldowns start
    st = arena.state
    gs = global_state(arena.obs, arena.cooldown, 1, p.t_max, p.t_cool)
    cols = gs[:, :-1].reshape(2, 6, 6)
    np.testing.assert_allclose(cols[..., 0:2], st.pos, atol=1e-6)
    np.testing.assert_allclose(cols[..., 2], np.cos(st.yaw), atol=1e-6)
    np.testing.assert_allclose(cols[..., 4], st.speed, atol=1e-6)
    np.testing.assert_allclose(cols[..., 5], st.cooldown / p.t_cool)
    assert np.allclose(gs[:, -1], 1 / p.t_max) and obs.shape == (2, 6, 14)


def test_curriculum_phases_and_splits() -> None:
    assert split_counts(10, [1, 1, 1]) == [4, 3, 3]
    assert split_counts(4, [100, 1]) == [3, 1]  # a named opponent is played at all
    phases = parse_curriculum([{"episodes": 20, "opponents": "random"},
                               {"episodes": None, "opponents": {"scripted": 3, "self-play": 1}}])  # fmt: skip
    cur = Curriculum(phases, ArenaParams())
    rng = np.random.default_rng(0)
    assert cur.mix(8, rng).names == ["random"]
    assert not cur.observe_block(16, 9.0) and cur.mix(8, rng).names == ["random"]
    assert cur.observe_block(20, 0.0) and cur.phase == 1 and cur.phase_start == 20
    m = cur.mix(8, rng)
    assert m.names == ["scripted", "scripted"]  # empty pool: its share flies the scripted pilot
    assert [s.stop - s.start for s in m.slices] == [6, 2]
    # a gate: the phase ends after the first block with this many red hits per episode, or at its length
    gated = Curriculum(parse_curriculum([{"episodes": 100, "until_red_hits": 3, "opponents": "random"},
                                         {"opponents": "scripted"}]), ArenaParams())  # fmt: skip
    assert not gated.observe_block(8, 2.9) and gated.observe_block(16, 3.0) and gated.phase_start == 16
    capped = Curriculum(parse_curriculum([{"episodes": 8, "until_red_hits": 3, "opponents": "random"},
                                          {"opponents": "scripted"}]), ArenaParams())  # fmt: skip
    assert capped.observe_block(8, 0.0)
    from uav_duel_sim.core.schedule import parse_schedule

    with pytest.raises(ValueError, match="until_red_hits"):  # no gate where only episode ids are seen
        parse_schedule([{"until_red_hits": 3, "opponents": "random"}, {"opponents": "idle"}], lambda s: True)
    for bad, msg in (([{"episodes": None, "opponents": "random"}, {"episodes": 3, "opponents": "idle"}], "open-ended"),
                     ([{"episodes": 3, "opponents": "nobody"}], "nobody"),
                     ([{"episodes": 3, "opponents": {"random": 0}}], "weight")):  # fmt: skip
        with pytest.raises(ValueError, match=msg):
            parse_curriculum(bad)
    with pytest.raises(ValueError, match="not both"):
        TrainConfig.from_dict(
            {"algo": "mappo", "opponent": "scripted", "curriculum": [{"opponents": "idle"}]}
        )


def _ppo_cfg(**over: object) -> TrainConfig:
    return TrainConfig.from_dict({
        "algo": "mappo", "episodes": 12, "n_envs": 4, "seed": 2, "tensorboard": False, "checkpoint_every": 0,
        "rollout_steps": 10, "pool_every": 1, "flight": "greedy", "arena": {"t_max": 20},
        "curriculum": [{"episodes": 4, "opponents": "random"}, {"opponents": {"scripted": 1, "self-play": 1}}],
        "learner": {"actor_hidden": [16], "critic_hidden": [16], "minibatch_size": 8}, **over,
    })  # fmt: skip


def test_resume_restores_everything_bit_for_bit(tmp_path: Path) -> None:
    full = PPOTrainer(_ppo_cfg(), tmp_path / "full", command="pytest")
    full.run(episodes=8, progress=False)
    ck = full.checkpoint(tmp_path / "ck")
    assert len(full.pool) == 2
    full.run(episodes=16, progress=False)

    resumed = PPOTrainer(_ppo_cfg(), tmp_path / "resumed", command="pytest")
    resumed.restore(ck)
    assert len(resumed.pool) == 2 and resumed.algo.episodes == 8
    resumed.run(episodes=16, progress=False)
    a, b = full.algo.state_tensors(), resumed.algo.state_tensors()
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    assert full.algo.state_json() == resumed.algo.state_json()
    assert full.history[8:] == [
        dict(r, wall_time_s=f["wall_time_s"]) for r, f in zip(resumed.history, full.history[8:], strict=True)
    ]
    with pytest.raises(Exception, match="n_envs differs"):
        PPOTrainer(_ppo_cfg(n_envs=2), tmp_path / "x").restore(ck)


def test_trainer_exports_a_policy_file_that_flies_like_the_learner(tmp_path: Path) -> None:
    tr = PPOTrainer(_ppo_cfg(flight="sample"), tmp_path / "run", command="pytest")
    res = tr.run(progress=False)
    pf = load_policy(res.policy_path)
    assert pf.metadata["algorithm"] == "mappo" and pf.metadata["flight"] == {"mode": "sample", "tau": 1.0}
    assert pf.metadata["provenance"]["curriculum"][1]["opponents"] == {"scripted": 1.0, "self-play": 1.0}
    obs = np.random.default_rng(0).standard_normal((5, R, OBS)).astype(np.float32)
    with torch.no_grad():
        want = tr.algo.logits(torch.from_numpy(obs)).numpy()
    for i, name in enumerate(pf.actors):
        np.testing.assert_allclose(pf.actors[name].logits(obs[:, i]), want[:, i], rtol=1e-4, atol=1e-4)
    # the export from the checkpoint's tensors alone (no learner built) gives the same actors
    ck = load_checkpoint(sorted((tmp_path / "run" / "checkpoints").iterdir())[-1])
    for i, t in enumerate(actors_from_checkpoint(ck.tensors, ck.state["algo"])):
        for k, v in t.items():
            np.testing.assert_array_equal(v, pf.actors[f"adv{i + 1}"].tensors()[k])
    rows = (tmp_path / "run" / "episodes.csv").read_text().splitlines()
    assert len(rows) == 13 and "fire_opportunities" in rows[0] and ",self-play:ep" in rows[-1]


def _ego_cooldowns(n: int) -> np.ndarray:
    return (np.arange(n * R).reshape(n, R) % 6).astype(np.float32)


def test_ego_features_export_with_their_feature_function_and_fly_like_the_learner(tmp_path: Path) -> None:
    algo = _algo(actor_features="ego-v1")
    for p in algo.actor.parameters():
        torch.nn.init.normal_(p, std=0.5)
    assert algo.actor_sizes[0] == 31 and algo.features.t_cool == 5
    obs = np.random.default_rng(2).standard_normal((7, R, OBS)).astype(np.float32)
    cool = _ego_cooldowns(7)
    with torch.no_grad():
        want = algo.logits(torch.from_numpy(algo.actor_inputs(obs, cool / 5))).numpy()
    a, _ = algo.act(obs, greedy=True, cooldown=cool)
    np.testing.assert_array_equal(a, want.argmax(-1))
    for i in range(R):
        got = NumpyActor(algo.export_actor_tensors(i), algo.features).logits(obs[:, i], cool[:, i])
        np.testing.assert_allclose(got, want[:, i], rtol=1e-4, atol=1e-4)
    # The cooldown matters (it is an input), so a caller that forgot it would fly another policy.
    no_cool = NumpyActor(algo.export_actor_tensors(0), algo.features).logits(obs[:, 0])
    assert not np.allclose(no_cool, want[:, 0], atol=1e-3)


@pytest.mark.parametrize("features", ["raw", "ego-v1"])
def test_init_actor_inverts_the_export(features: str) -> None:
    src = _algo(actor_features=features)
    for p in src.actor.parameters():
        torch.nn.init.normal_(p, std=0.5)
    dst = MAPPO(PPOConfig.from_dict({"actor_hidden": [16, 16], "critic_hidden": [16], "actor_features": features}),
                R, B, OBS, NA, seed=9)  # fmt: skip
    dst.init_actor([src.export_actor_tensors(i) for i in range(R)], src.features)
    obs = np.random.default_rng(3).standard_normal((6, R, OBS)).astype(np.float32)
    x = src.actor_inputs(obs, _ego_cooldowns(6) / 5)
    with torch.no_grad():
        np.testing.assert_allclose(dst.logits(torch.from_numpy(x)).numpy(), src.logits(torch.from_numpy(x)).numpy(),
                                   rtol=1e-4, atol=1e-4)  # fmt: skip
    other = "raw" if features == "ego-v1" else "ego-v1"
    with pytest.raises(ValueError, match="features"):
        _algo(actor_features=other).init_actor([src.export_actor_tensors(i) for i in range(R)], src.features)
    per_uav = _algo(actor_features=features, share_actor=False)
    for p in per_uav.actor.parameters():
        torch.nn.init.normal_(p, std=0.5)
    with pytest.raises(ValueError, match="team-shared actor"):
        dst.init_actor([per_uav.export_actor_tensors(i) for i in range(R)], per_uav.features)


def test_imitate_clones_a_teacher_and_leaves_the_ppo_optimiser_alone() -> None:
    algo = _algo(actor_features="ego-v1", actor_lr=3e-3)
    rng = np.random.default_rng(4)
    obs = rng.uniform(-1, 1, (600, R, OBS)).astype(np.float32)
    x = algo.actor_inputs(obs, np.zeros((600, R), np.float32))
    teacher = np.where(x[..., 3] > 0, 1, 2).astype(np.int64)  # turn left when heading has sin > 0, else right
    adam_before = {k: v.clone() for k, v in algo.state_tensors().items() if "actor_opt" in k}
    first = algo.imitate(x, teacher, epochs=1, minibatch=100)
    last = algo.imitate(x, teacher, epochs=30, minibatch=100)
    assert last["bc_loss"] < first["bc_loss"] and last["bc_agreement"] > 0.95
    for k, v in algo.state_tensors().items():
        if "actor_opt" in k:
            assert torch.equal(v, adam_before[k])
    with pytest.raises(ValueError, match="imitate"):
        algo.imitate(obs, teacher, 1, 10)  # raw observations, not the actor's inputs


def test_warm_start_clones_the_pilot_before_ppo_and_the_file_says_so(tmp_path: Path) -> None:
    cfg = _ppo_cfg(warm_start_pilot="scripted", warm_start_rounds=2, warm_start_episodes=4, warm_start_epochs=2,
                   learner={"actor_hidden": [16], "critic_hidden": [16], "minibatch_size": 8,
                            "actor_features": "ego-v1"}, episodes=4)  # fmt: skip
    tr = PPOTrainer(cfg, tmp_path / "run", command="pytest")
    res = tr.run(progress=False)
    info = tr.warm_start_info
    assert [r["flown_by"] for r in info["rounds"]] == ["pilot", "actor"]
    assert (
        info["rounds"][1]["samples"] == 2 * info["rounds"][0]["samples"] == 2 * 4 * 20 * 1
    )  # DAgger aggregates
    assert info["arena_steps"] == 2 * 4 * 20
    pf = load_policy(res.policy_path)
    assert pf.metadata["provenance"]["warm_start"]["pilot"] == "scripted"
    resumed = PPOTrainer(cfg, tmp_path / "resumed", command="pytest")  # the warm start survives a resume
    resumed.restore(sorted((tmp_path / "run" / "checkpoints").iterdir())[-1])
    assert resumed.warm_start_info == info
    assert pf.metadata["features"]["name"] == "ego-v1"
    # A second trainer starts from that file: the same actor.
    again = PPOTrainer(
        _ppo_cfg(init_policy=str(res.policy_path), learner=cfg.learner.to_dict()), None, "pytest"
    )
    obs = np.random.default_rng(5).standard_normal((3, R, OBS)).astype(np.float32)
    x = tr.algo.actor_inputs(obs, None)
    with torch.no_grad():
        np.testing.assert_allclose(again.algo.logits(torch.from_numpy(x)).numpy(),
                                   tr.algo.logits(torch.from_numpy(x)).numpy(), rtol=1e-4, atol=1e-4)  # fmt: skip
    with pytest.raises(ValueError, match="warm_start_pilot"):
        _ppo_cfg(warm_start_pilot="ace")


def test_the_pool_holds_fixed_members_beside_snapshots_and_checkpoints_them(tmp_path: Path) -> None:
    from uav_duel_learner.opponents import SelfPlayPool, pilot_policy

    p = ArenaParams()
    fixed = [("scripted", pilot_policy("scripted", p)), ("idle", pilot_policy("idle", p))]
    pool = SelfPlayPool(p, max_size=2, fixed=fixed)
    snap = [_algo().export_actor_tensors(i) for i in range(R)]
    for k in range(3):
        pool.add(f"ep{k}", snap)
    assert [m["name"] for m in pool.members] == [
        "scripted",
        "idle",
        "ep1",
        "ep2",
    ]  # ep0 left, the pilots stay
    pool.record("scripted", np.array([True] * 10))  # beaten: drawn less
    w = pool.weights()  # PFSP: (1 - win)^2 + 0.05, normalised; the beaten pilot's win is 0.1 * 1 + 0.9 * 0.5
    raw = np.array([(1 - 0.55) ** 2, 0.25, 0.25, 0.25]) + 0.05
    np.testing.assert_allclose(w, raw / raw.sum())
    drawn = {pool.draw(np.random.default_rng(s))[0] for s in range(40)}
    assert drawn == {"scripted", "idle", "ep1", "ep2"}
    meta, arrays = pool.state()
    assert not any(k.startswith(("pool.0.", "pool.1.")) for k in arrays)
    again = SelfPlayPool(p, max_size=2, fixed=fixed)
    again.load_state(meta, arrays)
    assert [m["name"] for m in again.members] == ["scripted", "idle", "ep1", "ep2"]
    assert again.members[0]["games"] == 10 and np.allclose(again.weights(), w)
    with pytest.raises(ValueError, match="fixed members"):
        SelfPlayPool(p, max_size=2).load_state(meta, arrays)


def test_pool_draws_split_the_self_play_arenas() -> None:
    from uav_duel_learner.opponents import SelfPlayPool, pilot_policy

    p = ArenaParams()
    pool = SelfPlayPool(p, fixed=[(n, pilot_policy(n, p)) for n in ("scripted", "random", "idle")])
    cur = Curriculum(
        parse_curriculum([{"opponents": {"self-play": 3, "scripted": 1}}]), p, pool, pool_draws=3
    )
    mix = cur.mix(16, np.random.default_rng(1))
    sizes = [s.stop - s.start for s in mix.slices]
    assert sum(sizes) == 16 and sorted(sizes) == [4, 4, 4, 4]
    assert sum(n.startswith("self-play:") for n in mix.names) == 3


def test_a_checkpoint_from_before_a_new_learner_field_still_resumes(tmp_path: Path) -> None:
    import json

    tr = PPOTrainer(_ppo_cfg(), tmp_path / "run", command="pytest")
    tr.run(episodes=4, progress=False)
    ck = tr.checkpoint(tmp_path / "ck")
    doc = json.loads((ck / "state.json").read_text())
    del doc["state"]["train_config"]["learner"]["teacher_coef"]  # as written before the field existed
    del doc["state"]["algo"]["config"]["teacher_coef"]
    (ck / "state.json").write_text(json.dumps(doc))
    again = PPOTrainer(_ppo_cfg(), tmp_path / "again", command="pytest")
    again.restore(ck)
    assert again.algo.episodes == 4
    changed = PPOTrainer(_ppo_cfg(learner={"actor_hidden": [8], "critic_hidden": [16], "minibatch_size": 8}),
                         tmp_path / "changed", command="pytest")  # fmt: skip
    with pytest.raises(Exception, match="learner differs"):
        changed.restore(ck)
