"""Bradley-Terry ratings on the Elo scale: the league's fit (experiments/league.py) and the self-play pool's."""

from __future__ import annotations

import math

import numpy as np

ELO_SCALE = 400.0 / math.log(10.0)  # Elo points per unit of the Bradley-Terry log-strength


def elo_ratings(
    score: np.ndarray,
    games: np.ndarray,
    anchor: int = 0,
    anchor_elo: float = 1000.0,
    prior_draws: float = 1.0,
) -> np.ndarray:
    """Bradley-Terry ratings on the Elo scale from a round robin: the maximum-likelihood fit of
    P(i beats j) = 1 / (1 + 10 ** ((R_j - R_i) / 400)), with a draw as half a win.

    `score[i, j]`: the points i took from its games against j (win 1, draw 0.5), `games[i, j]` their number
    (symmetric; score[i, j] + score[j, i] == games[i, j]). A perfect record has no finite maximum, so every
    pair that met also gets `prior_draws` virtual drawn games (1 caps a 400-0 record at ~1,160 points).
    Unlike sequential Elo updates the result does not depend on the order the games were played in.
    Player `anchor` is pinned at `anchor_elo`. Newton's method on the concave log-likelihood.
    """
    s = np.asarray(score, dtype=np.float64)
    n = np.asarray(games, dtype=np.float64)
    k = s.shape[0]
    if s.shape != (k, k) or n.shape != (k, k):
        raise ValueError(f"score and games must be square and alike, got {s.shape} and {n.shape}")
    if not np.allclose(n, n.T) or not np.allclose(s + s.T, n) or (s < 0).any():
        raise ValueError("games must be symmetric and score[i, j] + score[j, i] == games[i, j], scores >= 0")
    met = (n > 0) & ~np.eye(k, dtype=bool)
    s = s + 0.5 * prior_draws * met
    n = n + prior_draws * met
    free = np.arange(k) != anchor
    beta = np.zeros(k)
    for _ in range(100):
        p = 1.0 / (1.0 + np.exp(beta[None, :] - beta[:, None]))  # p[i, j] = P(i beats j)
        grad = (s - n * p).sum(axis=1)
        w = n * p * (1.0 - p)
        hess = w - np.diag(w.sum(axis=1))  # negative semi-definite; pinned player removed below
        step = np.linalg.lstsq(hess[np.ix_(free, free)], -grad[free], rcond=None)[0]
        beta[free] += step
        if np.abs(step).max() < 1e-10:
            break
    return anchor_elo + ELO_SCALE * (beta - beta[anchor])
