"""`BatchArena.packed_state`: the batched arena node's per-step state is `state`'s, in the observation's layout."""

from __future__ import annotations

import numpy as np
import pytest

from uav_duel_sim.core.arena import BatchArena
from uav_duel_sim.core.observation import gather_observations, observation_index
from uav_duel_sim.core.params import ArenaParams


@pytest.mark.parametrize("chunk", [None, 7])
def test_packed_state_is_the_state_and_gathers_to_the_observations(chunk: int | None) -> None:
    arena = BatchArena(ArenaParams(n_red=2, n_blue=3), n_envs=19, seed=1, chunk=chunk)
    rng = np.random.default_rng(1)
    obs = arena.reset()
    out = np.zeros((19, 5, 4))
    for _ in range(30):
        st = arena.state
        packed = arena.packed_state(out)
        assert packed is out
        np.testing.assert_array_equal(packed[..., :2], st.pos)
        np.testing.assert_array_equal(packed[..., 2], st.yaw)
        np.testing.assert_array_equal(packed[..., 3], st.speed)
        np.testing.assert_array_equal(gather_observations(packed, observation_index(2, 3)), obs)
        obs = arena.step(rng.integers(0, 6, (19, 5))).obs
    with pytest.raises(RuntimeError, match="reset"):
        BatchArena(ArenaParams(), n_envs=2).packed_state()
