"""Potential-based shaping of the training reward (issue 24; Ng, Harada and Russell 1999).

    F(s, s') = gamma Phi(s') - Phi(s),   Phi(s_end) = 0 at an episode's end

added to each red UAV's reward during training only, times a weight annealed to zero. Over an episode the
shaping sums to -Phi(s_0) (gamma = 1): it moves no policy's ranking, only how soon the learner sees what
leads to a shot. The arena's rewards, returns and winner stay those of Table 1 (the shaping never enters
the arena), and the trainer logs the shaping apart.

Phi_i is a posture term in the shape of LAG's (Light Aircraft Game) orientation x range reward, from the
joint state (every UAV's position and heading, which the centralised trainer has):

    Phi_i = max_j  (1 + cos ata_ij) / 2  *  (1 + cos aa_ij) / 2  *  exp(-d_ij / sigma)

over the opponents j, with ata_ij the angle between i's heading and the line of sight i -> j (0: pointing at
j), aa_ij the angle between j's heading and that same line (0: j flies away from i, i sits on its tail) and
d_ij the range. It is 1 on an opponent's tail, pointing at it, at range 0.
"""

from __future__ import annotations

import numpy as np

__all__ = ["posture_potential", "shaping_reward"]


def posture_potential(obs_all: np.ndarray, n_red: int, sigma: float = 0.3) -> np.ndarray:
    """Phi (E, R) of the red UAVs from every UAV's local observation (E, A, O): each UAV's own row holds its
    x, y (columns 0, 1) and its yaw (the last column)."""
    o = np.asarray(obs_all, np.float64)
    pos, yaw = o[..., 0:2], o[..., -1]
    head = np.stack([np.cos(yaw), np.sin(yaw)], -1)  # (E, A, 2)
    los = pos[:, None, n_red:] - pos[:, :n_red, None]  # (E, R, B, 2): red i -> blue j
    d = np.sqrt((los * los).sum(-1))
    u = los / np.maximum(d, 1e-9)[..., None]
    cos_ata = (head[:, :n_red, None] * u).sum(-1)
    cos_aa = (head[:, None, n_red:] * u).sum(-1)
    post = 0.25 * (1.0 + cos_ata) * (1.0 + cos_aa) * np.exp(-d / sigma)
    return post.max(-1)


def shaping_reward(phi: np.ndarray, phi_next: np.ndarray, done: np.ndarray, gamma: float) -> np.ndarray:
    """F = gamma Phi(s') - Phi(s) (E, R), with Phi(s') = 0 where the episode ended with the step (done (E,))."""
    keep = 1.0 - np.asarray(done, np.float64)[:, None]
    return gamma * phi_next * keep - phi
