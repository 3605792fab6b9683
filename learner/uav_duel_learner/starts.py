"""Start states that need hunting (issue 24), for a share of the training episodes.

From the paper's spawn (the two teams in bands facing each other, docs/arena-spec.md §9) a team can win by
waiting: the opponents come to it. These starts put the red team where it has to hunt, set through the
arena's own state setter (`BatchArena.set_state`) right after a reset; the arena's rules, rewards and
winner are unchanged, and only training uses them (evaluations start from the paper's spawn).

kinds (one per arena, uniformly):
- ``merge``: every UAV at a uniform position in [-0.8, 0.8]^2 with a uniform heading, as after a head-on
  pass: friends and enemies mixed, facing anywhere;
- ``behind``: as merge, but each blue UAV sits 0.1-0.3 behind a red UAV (within +-0.5 rad of its tail),
  heading as it does: an enemy on red's tail that red must turn to face;
- ``wall``: as merge, but each blue UAV is pinned at a wall (|x| or |y| in [0.92, 1.0] * half_size),
  heading along it: the opponent red must go and get out of a corner.
Speeds start at `spawn_speed`, cooldowns at 0 (the arena's reset).
"""

from __future__ import annotations

import math

import numpy as np

from uav_duel_sim.core.params import ArenaParams

__all__ = ["START_KINDS", "hunting_starts"]

START_KINDS = ("merge", "behind", "wall")


def hunting_starts(
    rng: np.random.Generator, n: int, p: ArenaParams
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(pos (n, A, 2), yaw (n, A), kind (n,) index into START_KINDS) of n hunting starts."""
    a, r, s = p.n_agents, p.n_red, p.half_size
    pos = rng.uniform(-0.8 * s, 0.8 * s, (n, a, 2))
    yaw = rng.uniform(-math.pi, math.pi, (n, a))
    kind = rng.integers(0, len(START_KINDS), n)
    behind = kind == START_KINDS.index("behind")
    if behind.any():
        k = int(behind.sum())
        host = rng.integers(0, r, (k, p.n_blue))  # the red UAV each blue UAV sits behind
        h_pos = np.take_along_axis(pos[behind, :r], host[..., None], axis=1)
        h_yaw = np.take_along_axis(yaw[behind, :r], host, axis=1)
        ang = h_yaw + math.pi + rng.uniform(-0.5, 0.5, host.shape)
        dist = rng.uniform(0.1, 0.3, host.shape)
        b_pos = h_pos + dist[..., None] * np.stack([np.cos(ang), np.sin(ang)], -1)
        pos[behind, r:] = np.clip(b_pos, -s, s)
        yaw[behind, r:] = h_yaw
    wall = kind == START_KINDS.index("wall")
    if wall.any():
        k = int(wall.sum())
        axis = rng.integers(0, 2, (k, p.n_blue))  # 0: at x = +-wall, 1: at y = +-wall
        edge = rng.choice([-1.0, 1.0], (k, p.n_blue)) * rng.uniform(0.92 * s, s, (k, p.n_blue))
        along = rng.uniform(-0.95 * s, 0.95 * s, (k, p.n_blue))
        b = np.where(axis[..., None] == 0, np.stack([edge, along], -1), np.stack([along, edge], -1))
        pos[wall, r:] = b
        # heading along the wall: +-y for a UAV at an x wall, +-x for one at a y wall
        sign = rng.choice([0.0, math.pi], (k, p.n_blue))
        yaw[wall, r:] = np.where(axis == 0, math.pi / 2 + sign, sign)
    return pos, (yaw + math.pi) % (2 * math.pi) - math.pi, kind
