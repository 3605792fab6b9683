"""The PettingZoo-parallel wrapper (docs/arena-spec.md §11)."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium import spaces
from pettingzoo.test import parallel_api_test

from uav_duel_sim.core.params import TEAM_BLUE, ArenaParams
from uav_duel_sim.envs import UavDuelParallelEnv, parallel_env


@pytest.mark.parametrize("kwargs", [{}, {"opponent": "random"}, {"opponent": "scripted", "team": TEAM_BLUE}])
def test_pettingzoo_parallel_api(kwargs: dict) -> None:
    parallel_api_test(UavDuelParallelEnv(**kwargs), num_cycles=150)


def test_spaces_and_observations() -> None:
    env = parallel_env()
    assert env.possible_agents == ["adv1", "adv2", "adv3", "agt1", "agt2", "agt3"]
    obs, infos = env.reset(seed=1)
    space = env.observation_space("adv1")
    assert isinstance(space, spaces.Box) and space.shape == (14,) and space.dtype == np.float32
    assert env.action_space("agt3") == spaces.Discrete(6)
    rng = np.random.default_rng(0)
    while env.agents:
        for name, o in obs.items():
            assert space.contains(o), name
        obs, rew, term, trunc, infos = env.step({a: int(rng.integers(6)) for a in env.agents})
        assert set(rew) == set(obs) == set(term) == set(trunc)
    assert all(trunc.values()) and not any(term.values())
    assert infos["adv1"]["winner"] in ("red", "blue", "draw")
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})


def test_single_team_view_and_reproducible_seed() -> None:
    def episode(seed: int) -> list[float]:
        env = UavDuelParallelEnv(opponent="random")
        assert env.possible_agents == ["adv1", "adv2", "adv3"]
        env.reset(seed=seed)
        total = []
        while env.agents:
            _, rew, *_ = env.step(dict.fromkeys(env.agents, 0))
            total.append(sum(rew.values()))
        return total

    assert episode(3) == episode(3)
    assert episode(3) != episode(4)


def test_5v5_env() -> None:
    env = UavDuelParallelEnv(ArenaParams(n_red=5, n_blue=5), opponent="scripted")
    obs, _ = env.reset(seed=0)
    assert len(obs) == 5 and obs["adv5"].shape == (22,)
    assert env.state().shape == (50,)


@pytest.mark.parametrize(
    ("actions", "match"),
    [
        ({"adv1": 0, "adv2": 0}, "missing"),
        ({"adv1": 0, "adv2": 0, "adv3": 0, "agt1": 0}, "unknown"),
        ({"adv1": 6, "adv2": 0, "adv3": 0}, "adv1"),
        ({"adv1": 1.5, "adv2": 0, "adv3": 0}, "adv1"),
        ({"adv1": "x", "adv2": 0, "adv3": 0}, "adv1"),
    ],
)
def test_bad_actions(actions: dict, match: str) -> None:
    env = UavDuelParallelEnv(opponent="idle")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(actions)
    assert env.arena.t[0] == 0


def test_constructor_errors() -> None:
    with pytest.raises(ValueError, match="opponent"):
        UavDuelParallelEnv(opponent="nobody")
    with pytest.raises(ValueError, match="team"):
        UavDuelParallelEnv(opponent="idle", team=2)
