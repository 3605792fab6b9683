"""PettingZoo-parallel wrapper around one arena, for other MARL libraries (docs/arena-spec.md §11).

Pure (no ROS): it wraps `BatchArena(params, n_envs=1)` - the same simulator the arena node and the
learner use - in the real `pettingzoo.ParallelEnv` API with `gymnasium.spaces`:

    env = UavDuelParallelEnv()                      # all six UAVs are agents
    env = UavDuelParallelEnv(opponent="random")     # only red is controlled; blue flies a pilot
    obs, infos = env.reset(seed=0)
    obs, rewards, terminations, truncations, infos = env.step({name: action, ...})

An episode ends by truncation at t_max (no terminal state in the paper's game); then `agents` is empty
and `step` raises until `reset`. Infos carry this step's per-UAV events and, at the end, the winner.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from .core.arena import BatchArena
from .core.params import DRAW, N_ACTIONS, TEAM_BLUE, TEAM_RED, WIN_BLUE, WIN_RED, ArenaParams
from .core.pilots import PILOTS

__all__ = ["UavDuelParallelEnv", "parallel_env"]

_WINNER_NAMES = {WIN_RED: "red", WIN_BLUE: "blue", DRAW: "draw"}


class UavDuelParallelEnv(ParallelEnv[str, np.ndarray, int]):
    """The uav-duel arena as a PettingZoo ParallelEnv (one arena).

    params:   ArenaParams (default: the paper's 3v3)
    opponent: None (every UAV is an agent) or a name of core.pilots.PILOTS flying the other team
    team:     TEAM_RED or TEAM_BLUE, the controlled team when `opponent` is given
    """

    metadata: ClassVar[dict[str, Any]] = {
        "name": "uav_duel_v0",
        "render_modes": [],
        "is_parallelizable": True,
    }

    def __init__(
        self, params: ArenaParams | None = None, opponent: str | None = None, team: int = TEAM_RED
    ) -> None:
        self.params = p = params if params is not None else ArenaParams()
        if opponent is not None and opponent not in PILOTS:
            raise ValueError(f"opponent must be None or one of {sorted(PILOTS)}, got {opponent!r}")
        if team not in (TEAM_RED, TEAM_BLUE):
            raise ValueError(f"team must be TEAM_RED (0) or TEAM_BLUE (1), got {team!r}")
        self._arena = BatchArena(p, n_envs=1)
        names = p.names
        teams = np.asarray(p.teams)
        if opponent is None:
            self._controlled = np.arange(p.n_agents)
        else:
            self._controlled = np.flatnonzero(teams == team)
        self._others = np.setdiff1d(np.arange(p.n_agents), self._controlled)
        self._others_team = teams[self._others]
        self._pilot = PILOTS[opponent] if opponent is not None else None
        self._pilot_rng = np.random.default_rng()
        self.possible_agents = [names[i] for i in self._controlled]
        self.agents: list[str] = []
        self._index = {names[i]: int(i) for i in self._controlled}
        lim = p.half_size
        low = np.full(p.obs_dim, -lim, dtype=np.float32)
        high = np.full(p.obs_dim, lim, dtype=np.float32)
        low[-2], high[-2] = p.v_min, p.v_max
        # Yaw: [-pi, pi) up to rounding; widened by a float32 ulp so every value passes contains().
        low[-1], high[-1] = (
            np.nextafter(np.float32(-math.pi), np.float32(-4)),
            np.nextafter(np.float32(math.pi), np.float32(4)),
        )
        self._obs_space = spaces.Box(low=low, high=high, dtype=np.float32)
        self._act_space = spaces.Discrete(N_ACTIONS)
        self._obs = np.zeros((1, p.n_agents, p.obs_dim), dtype=np.float32)

    def observation_space(self, agent: str) -> spaces.Box:
        """Box(obs_dim) float32: the local observation of docs/arena-spec.md §4 (one shared object)."""
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Discrete:
        """Discrete(6): core.params.Action (one shared object)."""
        return self._act_space

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """New episode; `seed` makes the spawn and the opponent pilot reproducible."""
        if seed is not None:
            self._pilot_rng = np.random.default_rng([seed, 1])  # a stream apart from the spawn's
            self._act_space.seed(seed)
        self._obs = self._arena.reset(seed=seed)
        self.agents = list(self.possible_agents)
        obs = {name: self._obs[0, i] for name, i in self._index.items()}
        return obs, {name: {} for name in self.agents}

    def step(
        self, actions: dict[str, int]
    ) -> tuple[
        dict[str, np.ndarray],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """One arena step; `actions` must name every live agent exactly once (ValueError otherwise)."""
        if not self.agents:
            raise RuntimeError("UavDuelParallelEnv.step: the episode is over; call reset()")
        unknown = sorted(set(actions) - set(self.agents))
        missing = sorted(set(self.agents) - set(actions))
        if unknown or missing:
            raise ValueError(f"actions: unknown agents {unknown}, missing agents {missing}")
        act = np.zeros((1, self.params.n_agents), dtype=np.int64)
        for name, a in actions.items():
            try:
                value = int(a)
            except (TypeError, ValueError):
                raise ValueError(f"action for {name} must be an int in [0, {N_ACTIONS}), got {a!r}") from None
            if value != a or not 0 <= value < N_ACTIONS:
                raise ValueError(f"action for {name} must be an int in [0, {N_ACTIONS}), got {a!r}")
            act[0, self._index[name]] = value
        if self._pilot is not None:
            cooldown = self._arena.cooldown[0, self._others]
            act[0, self._others] = self._pilot(
                self._obs[0, self._others],
                self._pilot_rng,
                self.params,
                team=self._others_team,
                cooldown=cooldown,
            )
        res = self._arena.step(act)
        self._obs = res.obs
        info = res.info
        hits, times_hit, shot = info["hits"][0], info["times_hit"][0], info["shot"][0]
        truncated = bool(res.truncated[0])
        obs, rewards, infos = {}, {}, {}
        for name, i in self._index.items():
            obs[name] = res.obs[0, i]
            rewards[name] = float(res.rewards[0, i])
            infos[name] = {"hit": bool(hits[i]), "times_hit": int(times_hit[i]), "shot": bool(shot[i])}
        if truncated:
            winner = _WINNER_NAMES[int(self._arena.winner()[0])]
            for name in infos:
                infos[name]["winner"] = winner
        terminations = dict.fromkeys(self._index, False)
        truncations = dict.fromkeys(self._index, truncated)
        if truncated:
            self.agents = []
        return obs, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        """Global state: x, y, yaw, speed, cooldown of every UAV in arena order (float32, 5*A)."""
        st = self._arena.state
        return np.concatenate(
            [st.pos[0].ravel(), st.yaw[0], st.speed[0], st.cooldown[0].astype(np.float64)]
        ).astype(np.float32)

    @property
    def arena(self) -> BatchArena:
        """The wrapped single arena (read state, winner, returns)."""
        return self._arena

    def close(self) -> None:
        """Nothing to release."""


def parallel_env(**kwargs: Any) -> UavDuelParallelEnv:
    """PettingZoo-style constructor: `parallel_env(opponent="random")`."""
    return UavDuelParallelEnv(**kwargs)
