"""The on-policy learner node's rules without ROS (node_core.OnPolicyLearner): rollouts of a real BatchArena
in, one PPO update per `min_rollout_steps`, the staleness rule, defaulted actions kept out of the policy loss,
sequence numbers and refusals as for the off-policy learner."""

from __future__ import annotations

import numpy as np
import pytest

from uav_duel_learner.config import PPOConfig
from uav_duel_learner.mappo import global_state
from uav_duel_learner.node_core import NodeSettings, OnPolicyLearner
from uav_duel_sim import convert
from uav_duel_sim.core.arena import BatchArena
from uav_duel_sim.core.params import ArenaParams
from uav_duel_sim.core.pilots import random_pilot

N, T_MAX = 8, 10
P = ArenaParams(t_max=T_MAX)


def _core(**settings: int) -> OnPolicyLearner:
    cfg = PPOConfig.from_dict({"actor_hidden": [16], "critic_hidden": [16], "minibatch_size": 20})
    s = NodeSettings(min_rollout_steps=N * T_MAX, t_max=T_MAX, t_cool=P.t_cool, **settings)
    return OnPolicyLearner(cfg, P.n_red, P.n_blue, P.obs_dim, 6, s, seed=0)


def _episode(core: OnPolicyLearner, seq: int, version: int = 1, seed: int = 0,
             defaulted_uav: int | None = None) -> tuple[convert.RolloutArrays, list[np.ndarray]]:  # fmt: skip
    """One whole episode of N arenas as the arena node sends it; also the arena's own observations."""
    arena = BatchArena(P, n_envs=N, seed=seed)
    obs = arena.reset()
    rng = np.random.default_rng(seed)
    a_n = P.n_agents
    states = np.zeros((T_MAX + 1, N, a_n, 4), np.float32)
    cools = np.zeros((T_MAX + 1, N, a_n), np.int64)
    acts = np.zeros((T_MAX, N, a_n), np.int64)
    rews = np.zeros((T_MAX, N, a_n), np.float32)
    logp = np.zeros((T_MAX, N, P.n_red), np.float32)
    seen = []
    for t in range(T_MAX + 1):
        st = arena.state
        states[t] = np.concatenate([st.pos, st.yaw[..., None], st.speed[..., None]], -1)
        cools[t] = st.cooldown
        seen.append(obs)
        if t == T_MAX:
            break
        a_red, lp = core.algo.act(obs[:, : P.n_red])
        a_blue = random_pilot(obs[:, P.n_red :], rng, P, cooldown=st.cooldown[:, P.n_red :])
        acts[t] = np.concatenate([a_red, a_blue], 1)
        logp[t] = lp
        res = arena.step(acts[t])
        rews[t] = res.rewards
        obs = res.obs
    versions = np.zeros((T_MAX, a_n), np.uint32)
    versions[:, : P.n_red] = version
    defaulted = np.zeros((T_MAX, a_n), bool)
    if defaulted_uav is not None:
        defaulted[3:, defaulted_uav] = True
        versions[3:, defaulted_uav] = 0
    trunc = np.zeros(T_MAX, bool)
    trunc[-1] = True
    ro = convert.RolloutArrays(
        arena="/arena1/arena", seq=seq, episode=seq * N, first_step=0, n_red=P.n_red, env_ids=np.arange(N),
        states=states, cooldowns=cools, actions=acts, rewards=rews, log_probs=logp, policy_versions=versions,
        defaulted=defaulted, terminated=np.zeros(T_MAX, bool), truncated=trunc,
    )  # fmt: skip
    return ro, seen


def test_a_rollout_becomes_the_arenas_own_observations_and_states_and_one_update() -> None:
    core = _core()
    ro, seen = _episode(core, 0)
    rollout = core._to_rollout(ro)
    for t in range(T_MAX):
        np.testing.assert_allclose(rollout.obs[t], seen[t][:, : P.n_red], atol=1e-6)
        np.testing.assert_allclose(rollout.state[t], global_state(seen[t], ro.cooldowns[t], t, T_MAX, P.t_cool),
                                   atol=1e-6)  # fmt: skip
    assert rollout.done[-1].all() and not rollout.done[:-1].any() and rollout.valid.all()
    assert not core.update_ready()
    assert core.ingest(ro).status == "ok" and core.update_ready()
    core.update_once()
    assert core.algo.updates == 1 and core.env_steps == N * T_MAX and not core.update_ready()
    c, _ = core.snapshot()
    assert c["transitions_accepted"] == N * T_MAX and c["buffer_size"] == 0 and c["update_backlog"] == 0


def test_one_update_takes_min_rollout_steps_oldest_first_and_leaves_the_rest() -> None:
    core = _core()
    rollouts = [_episode(core, k, seed=k)[0] for k in range(3)]
    for ro in rollouts:
        core.ingest(ro)
    c, _ = core.snapshot()
    assert c["buffer_size"] == 3 * N * T_MAX and c["update_backlog"] == 3
    core.update_once()  # one round's worth: the oldest rollout
    assert core.algo.updates == 1 and core.env_steps == N * T_MAX
    assert [r.obs.shape for r in core.pending] == [core._to_rollout(rollouts[1]).obs.shape] * 2
    np.testing.assert_array_equal(core.pending[0].actions, core._to_rollout(rollouts[1]).actions)
    c, _ = core.snapshot()
    assert c["buffer_size"] == 2 * N * T_MAX and c["update_backlog"] == 2
    core.update_once()
    core.update_once()
    assert core.algo.updates == 3 and not core.update_ready() and not core.pending


def test_a_stale_rollout_is_dropped_whole_and_counted() -> None:
    core = _core(max_policy_lag=2)
    core.mark_published(5)
    ok, _ = _episode(core, 0, version=3)  # lag 2: within the rule, the PPO ratio corrects it
    stale, _ = _episode(core, 1, version=2)  # lag 3
    assert core.ingest(ok).accepted == N * T_MAX
    res = core.ingest(stale)
    assert res.stale == N * T_MAX and res.accepted == 0
    c, _ = core.snapshot()
    assert c["transitions_stale"] == N * T_MAX and c["buffer_size"] == N * T_MAX


def test_defaulted_actions_take_no_part_in_the_policy_loss() -> None:
    core = _core()
    ro, _ = _episode(core, 0, defaulted_uav=1)
    r = core._to_rollout(ro)
    assert r.valid[:3].all() and r.valid[3:, :, 0].all() and not r.valid[3:, :, 1].any()
    c0 = core.counters["transitions_defaulted_actions"]
    core.ingest(ro)
    assert core.counters["transitions_defaulted_actions"] - c0 == (T_MAX - 3) * N


def test_duplicates_lost_rollouts_and_foreign_shapes() -> None:
    core = _core()
    a, _ = _episode(core, 1)  # (sequence 0 again would be an arena restart, not a duplicate)
    assert core.ingest(a).status == "ok" and core.ingest(a).status == "duplicate"
    b, _ = _episode(core, 4, seed=1)
    core.ingest(b)
    c, _ = core.snapshot()
    assert c["batches_lost"] == 2 and c["batches_duplicate"] == 1
    wrong = _core()
    wrong.n_red = 2  # a learner for another team size refuses it, naming why
    res = wrong.ingest(a)
    assert res.status == "rejected" and "UAVs" in res.reason
    bad = core._to_rollout(a)
    bad.logp = -np.ones((1,), np.float32)
    with pytest.raises(ValueError, match="logp: shape"):
        core.algo.learn(bad)
