"""Issue 24's training options, exact: hunting starts are what they claim, the posture shaping is potential-
based (a closed loop sums to zero; the arena's returns and winner do not change with it), and the anneal."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from uav_duel_learner.config import TrainConfig
from uav_duel_learner.shaping import posture_potential, shaping_reward
from uav_duel_learner.starts import START_KINDS, hunting_starts
from uav_duel_learner.train import PPOTrainer
from uav_duel_sim.core.observation import local_observations
from uav_duel_sim.core.params import ArenaParams

P = ArenaParams()


def test_hunting_starts_put_blue_behind_red_or_at_a_wall() -> None:
    pos, yaw, kind = hunting_starts(np.random.default_rng(0), 600, P)
    assert pos.shape == (600, 6, 2) and yaw.shape == (600, 6) and set(kind) == {0, 1, 2}
    assert np.abs(pos).max() <= P.half_size and np.abs(yaw).max() <= math.pi
    behind = kind == START_KINDS.index("behind")
    # every blue UAV sits 0.1-0.3 behind some red UAV: the red UAV's heading points away from it
    rel = pos[behind, None, 3:] - pos[behind, :3, None]  # (k, red, blue, 2)
    d = np.linalg.norm(rel, axis=-1)
    head = np.stack([np.cos(yaw[behind, :3]), np.sin(yaw[behind, :3])], -1)[:, :, None]
    tail = ((rel * head).sum(-1) / np.maximum(d, 1e-9) < -0.8) & (d >= 0.1 - 1e-9) & (d <= 0.3 + 1e-9)
    clipped = np.abs(pos[behind, 3:]).max(-1) >= P.half_size - 1e-12  # a wall cut the offset short
    assert (tail.any(1) | clipped).all()
    wall = kind == START_KINDS.index("wall")
    assert (np.abs(pos[wall, 3:]).max(-1) >= 0.92 * P.half_size).all()
    assert (np.abs(pos[kind == START_KINDS.index("merge")]) <= 0.8).all()


def _obs(pos: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    return local_observations(pos, yaw, np.full(yaw.shape, 0.5), 3)


def test_posture_is_one_on_a_tail_pointing_at_it_and_small_head_on() -> None:
    pos = np.array([[[0.0, 0.0], [-0.9, -0.9], [-0.9, 0.9], [1e-6, 0.0], [0.9, -0.9], [0.9, 0.9]]])
    tail = posture_potential(_obs(pos, np.zeros((1, 6))), 3)[0, 0]
    head_on = np.zeros((1, 6))
    head_on[0, 3] = math.pi
    assert tail == pytest.approx(1.0, abs=1e-4)
    assert posture_potential(_obs(pos, head_on), 3)[0, 0] < 0.02  # what is left: the far opponents


def test_the_shaping_is_potential_based_a_closed_loop_sums_to_zero() -> None:
    rng = np.random.default_rng(1)
    states = [(rng.uniform(-1, 1, (4, 6, 2)), rng.uniform(-math.pi, math.pi, (4, 6))) for _ in range(5)]
    loop = [*states, states[0]]
    phis = [posture_potential(_obs(p, y), 3) for p, y in loop]
    f = sum(shaping_reward(a, b, np.zeros(4, bool), 1.0) for a, b in itertools.pairwise(phis))
    np.testing.assert_allclose(f, 0.0, atol=1e-12)
    # an episode: the sum telescopes to -Phi(s_0), whatever was flown in between
    done = [np.zeros(4, bool)] * 4 + [np.ones(4, bool)]
    ep = sum(shaping_reward(phis[k], phis[k + 1], done[k], 1.0) for k in range(5))
    np.testing.assert_allclose(ep, -phis[0], atol=1e-12)


def _cfg(**over: object) -> TrainConfig:
    return TrainConfig.from_dict({
        "algo": "mappo", "episodes": 8, "n_envs": 4, "seed": 3, "tensorboard": False, "checkpoint_every": 0,
        "rollout_steps": 20, "arena": {"t_max": 20}, "opponent": "scripted",
        "learner": {"actor_hidden": [16], "critic_hidden": [16], "minibatch_size": 8}, **over,
    })  # fmt: skip


def test_shaping_changes_the_training_reward_not_the_arenas_returns_or_winner() -> None:
    runs = {}
    for w in (0.0, 5.0):
        tr = PPOTrainer(_cfg(shaping_weight=w), None, "pytest")
        ro, rows = tr.collect()  # the same seed and weights: the same play, whatever the shaping
        runs[w] = (ro, rows, tr.shaping_sum)
    (ro0, rows0, s0), (ro5, rows5, s5) = runs[0.0], runs[5.0]
    np.testing.assert_array_equal(ro0.actions, ro5.actions)
    assert [(r["red_return"], r["blue_return"], r["result"]) for r in rows0] == [
        (r["red_return"], r["blue_return"], r["result"]) for r in rows5
    ]
    assert s0 == 0.0 and s5 != 0.0
    np.testing.assert_allclose(ro5.rewards.sum(), ro0.rewards.sum() + s5, rtol=1e-4, atol=1e-3)


def test_the_shaping_weight_anneals_to_zero() -> None:
    tr = PPOTrainer(_cfg(shaping_weight=2.0, shaping_anneal_episodes=8), None, "pytest")
    assert tr.shaping_weight == 2.0
    tr.algo.episodes = 4
    assert tr.shaping_weight == pytest.approx(1.0)
    tr.algo.episodes = 12
    assert tr.shaping_weight == 0.0
    with pytest.raises(ValueError, match="shaping_weight"):
        _cfg(shaping_weight=-1.0)
    with pytest.raises(ValueError, match="MAPPO only"):
        TrainConfig.from_dict({"algo": "maddpg", "hunt_starts": 0.5})


def test_hunting_starts_reach_the_arena_through_its_state_setter() -> None:
    tr = PPOTrainer(_cfg(hunt_starts=1.0, n_envs=64), None, "pytest")
    tr._start_block()
    x = tr.arena.state.pos[..., 0]
    assert (x[:, :3] > -0.5).any()  # the paper's spawn keeps red at x <= -spawn_x_near
    plain = PPOTrainer(_cfg(n_envs=64), None, "pytest")
    plain._start_block()
    assert (plain.arena.state.pos[:, :3, 0] <= -P.spawn_x_near + 1e-9).all()


def test_no_training_run_plays_a_held_out_team() -> None:
    from uav_duel_learner.panel import HELD_OUT_TEAMS, REPO

    held = f"policy-mirrored:{REPO / next(iter(HELD_OUT_TEAMS.values()))}"
    for over in ({"opponent": held}, {"pool_fixed": [held], "opponent": "random",
                 "curriculum": [{"episodes": None, "opponents": "self-play"}]}):  # fmt: skip
        with pytest.raises(ValueError, match="held out"):
            PPOTrainer(_cfg(**over), None, "pytest")
