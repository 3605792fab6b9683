"""Hand-made policy files whose actions depend on what they see, and the mirror-image game built from the
world state (not from `mirror_observations`): what a mirrored opponent must do, action by action.

An untrained actor's argmax hardly depends on its input, so it flies the same whatever frame it is shown;
these actors do not: `heading_policy` steers towards psi = 0 (+x, where blue spawns: "towards the enemy"
only in red's frame), `linear_policy` has random logits W.obs + b, one distinct actor per slot.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from uav_duel_agents.policy_file import save_policy
from uav_duel_sim.core.observation import local_observations

TURN_LEFT, TURN_RIGHT, FIRE = 1, 2, 5


def heading_policy(path: Path, n_red: int = 3, obs_dim: int = 14, n_actions: int = 6) -> Path:
    """Every actor turns its heading towards +x (logits +-4 psi) and fires when it points there."""
    actors = {}
    for k in range(n_red):
        w, b = np.zeros((n_actions, obs_dim), np.float32), np.zeros(n_actions, np.float32)
        w[TURN_LEFT, -1], w[TURN_RIGHT, -1] = -4.0, 4.0
        b[FIRE] = 0.3
        actors[f"red{k}"] = {"fc0.weight": w, "fc0.bias": b}
    save_policy(path, actors, {})
    return path


def linear_policy(path: Path, n_red: int = 3, obs_dim: int = 14, n_actions: int = 6, seed: int = 0) -> Path:
    """Actor k: logits = W_k obs + b_k with random W_k, b_k (every feature and every slot matters)."""
    rng = np.random.default_rng(seed)
    actors = {
        f"red{k}": {"fc0.weight": rng.normal(size=(n_actions, obs_dim)).astype(np.float32),
                    "fc0.bias": rng.normal(size=n_actions).astype(np.float32)}
        for k in range(n_red)
    }  # fmt: skip
    save_policy(path, actors, {})
    return path


def random_states(n: int, n_red: int, n_blue: int, seed: int = 0) -> tuple[np.ndarray, ...]:
    """n world states (pos (n, A, 2) in the domain, yaw (n, A), speed (n, A))."""
    rng = np.random.default_rng(seed)
    a = n_red + n_blue
    pos = rng.uniform(-1.0, 1.0, (n, a, 2))
    return pos, rng.uniform(-math.pi, math.pi, (n, a)), rng.uniform(0.1, 0.3, (n, a))


def mirror_game_blue_actions(
    actors: list, pos: np.ndarray, yaw: np.ndarray, speed: np.ndarray, n_red: int
) -> np.ndarray:
    """What blue must fly when it flies red-trained `actors` mirrored: the game turned by 180 degrees
    about the origin with the teams swapped (blue slot k becomes red slot n-1-k), red actor j flying red
    UAV j of that game (docs/arena-spec.md §4). -> (n, n_blue) greedy actions of blue UAVs 0..n_blue-1."""
    a = pos.shape[1]
    n_blue = a - n_red
    order = [*range(a - 1, n_red - 1, -1), *range(n_red - 1, -1, -1)]
    twin = local_observations(-pos[:, order], yaw[:, order] + math.pi, speed[:, order], n_blue)
    out = np.empty((pos.shape[0], n_blue), np.int64)
    for k in range(n_blue):
        j = n_blue - 1 - k  # blue k is red j of the mirror-image game
        out[:, k] = actors[j].greedy(twin[:, j])
    return out
