"""The local observation: layout, blue's relative order, yaw wrapping (docs/arena-spec.md §4)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uav_duel_sim.core.arena import BatchArena
from uav_duel_sim.core.observation import (
    local_observations,
    mirror_observations,
    observation_index,
    wrap_angle,
)
from uav_duel_sim.core.params import ArenaParams

POS = np.array([[-0.5, -0.6], [-0.4, 0.1], [-0.3, 0.6], [0.5, -0.5], [0.6, 0.05], [0.7, 0.55]])
YAW = np.array([0.1, 0.2, 0.3, 3.0, -3.0, 1.0])
SPEED = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])


def test_layout_red_and_blue() -> None:
    obs = local_observations(POS, YAW, SPEED, n_red=3)
    assert obs.shape == (6, 14) and obs.dtype == np.float32
    f32 = np.float32
    # adv2 (index 1): itself, adv1, adv3, then agt1..agt3, then its speed and yaw.
    expect = np.concatenate([POS[1], POS[0], POS[2], POS[3], POS[4], POS[5], [SPEED[1], YAW[1]]])
    np.testing.assert_array_equal(obs[1], expect.astype(f32))
    # agt3 (index 5): itself, agt1, agt2, then adv1..adv3: the same relative order as red.
    expect = np.concatenate([POS[5], POS[3], POS[4], POS[0], POS[1], POS[2], [SPEED[5], YAW[5]]])
    np.testing.assert_array_equal(obs[5], expect.astype(f32))


def test_unequal_teams_layout() -> None:
    pos, yaw, speed = POS[:5], YAW[:5], SPEED[:5]  # 2 red, 3 blue
    obs = local_observations(pos, yaw, speed, n_red=2)
    assert obs.shape == (5, 12)
    expect = np.concatenate([pos[2], pos[3], pos[4], pos[0], pos[1], [speed[2], yaw[2]]])
    np.testing.assert_array_equal(obs[2], expect.astype(np.float32))
    assert observation_index(2, 3).shape == (5, 12)


def test_yaw_is_wrapped() -> None:
    yaw = np.array([math.pi, -math.pi, 3 * math.pi + 0.5, -7.0, 0.0, 2 * math.pi])
    obs = local_observations(POS, yaw, SPEED, n_red=3)
    got = obs[:, -1].astype(np.float64)
    np.testing.assert_allclose(
        got, [-math.pi, -math.pi, -math.pi + 0.5, -7.0 + 2 * math.pi, 0.0, 0.0], atol=1e-6
    )
    w = wrap_angle(np.linspace(-20, 20, 2001))
    assert np.all(w >= -math.pi - 1e-12) and np.all(w < math.pi + 1e-12)
    np.testing.assert_allclose(np.cos(w), np.cos(np.linspace(-20, 20, 2001)), atol=1e-12)


def test_batched_leading_axes() -> None:
    pos = np.broadcast_to(POS, (4, 2, 6, 2))
    obs = local_observations(pos, np.broadcast_to(YAW, (4, 2, 6)), np.broadcast_to(SPEED, (4, 2, 6)), 3)
    assert obs.shape == (4, 2, 6, 14)
    np.testing.assert_array_equal(obs[3, 1], local_observations(POS, YAW, SPEED, 3))


def test_arena_observation_is_the_observation_function() -> None:
    arena = BatchArena(ArenaParams(), n_envs=3, seed=4)
    arena.reset()
    rng = np.random.default_rng(0)
    for _ in range(30):
        res = arena.step(rng.integers(0, 6, (3, 6)))
        st = arena.state
        np.testing.assert_array_equal(res.obs, local_observations(st.pos, st.yaw, st.speed, 3))
    np.testing.assert_array_equal(arena.obs, res.obs)


def test_errors() -> None:
    with pytest.raises(ValueError, match="pos"):
        local_observations(POS[:, :1], YAW, SPEED, 3)
    with pytest.raises(ValueError, match="yaw"):
        local_observations(POS, YAW[:5], SPEED, 3)
    with pytest.raises(ValueError, match="n_red"):
        local_observations(POS, YAW, SPEED, 6)


@pytest.mark.parametrize(("n_red", "n_blue"), [(3, 3), (5, 5), (2, 3)])
def test_mirror_is_what_red_sees_in_the_mirror_image_game(n_red: int, n_blue: int) -> None:
    """Blue UAV k, mirrored, sees exactly what red UAV n-1-k sees in the game turned by 180 degrees with
    the teams swapped (spawn slot k <-> n-1-k); mirroring twice gives the observation back."""
    rng = np.random.default_rng(4)
    a = n_red + n_blue
    pos, yaw, speed = rng.uniform(-1, 1, (a, 2)), rng.uniform(-math.pi, math.pi, a), rng.uniform(0.1, 0.3, a)
    obs = local_observations(pos, yaw, speed, n_red)
    # the mirror-image game: blue (reversed) becomes red, red (reversed) becomes blue; turned by pi
    order = [*range(a - 1, n_red - 1, -1), *range(n_red - 1, -1, -1)]
    twin = local_observations(-pos[order], yaw[order] + math.pi, speed[order], n_blue)
    mirrored = mirror_observations(obs[n_red:], n_blue, n_red)
    np.testing.assert_allclose(mirrored, twin[:n_blue][::-1], atol=1e-6)
    np.testing.assert_allclose(mirror_observations(mirrored, n_blue, n_red), obs[n_red:], atol=1e-6)
    with pytest.raises(ValueError, match="last dimension"):
        mirror_observations(obs[:, :-1], n_blue, n_red)
