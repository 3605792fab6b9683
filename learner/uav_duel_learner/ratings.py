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


def nash_average(
    score: np.ndarray, games: np.ndarray, iterations: int = 20000
) -> tuple[np.ndarray, np.ndarray, float]:
    """Nash averaging (Balduzzi et al. 2018, "Re-evaluating evaluation") of a round robin.

    The antisymmetric payoff A[i, j] = (score[i, j] - score[j, i]) / games[i, j] (0 for pairs that never met)
    is a symmetric zero-sum game; its Nash mixture p* says which players matter, and player i's Nash-averaged
    skill is (A p*)_i: its expected margin against the equilibrium mixture (<= 0 for everyone; 0 for the
    players that no mixture of others beats). Unlike a mean over opponents it cannot be inflated by adding
    opponents that a player happens to beat (copies of one style, say). p* comes from self-play optimistic
    multiplicative weights (Rakhlin and Sridharan 2013; Daskalakis and Panageas 2019: its last iterate
    converges in zero-sum games) over `iterations` rounds from the uniform mixture: the last iterate or the
    running average, whichever is closer to a Nash equilibrium. Where the game has several equilibria this
    is one of them, not necessarily the maximum-entropy one that Balduzzi et al. prescribe (the skills of the
    players in every equilibrium's support agree). Returns (skill, p*, exploitability max_i (A p*)_i: 0 at a
    Nash equilibrium, the residual here).
    """
    s = np.asarray(score, np.float64)
    n = np.asarray(games, np.float64)
    met = n > 0
    a = np.zeros_like(s)
    a[met] = (s - s.T)[met] / n[met]
    k = a.shape[0]
    eta = 0.1  # payoffs lie in [-1, 1]
    w, g_prev, total = np.zeros(k), np.zeros(k), np.zeros(k)
    p = np.full(k, 1.0 / k)
    for _ in range(iterations):
        p = np.exp(w - w.max())
        p /= p.sum()
        g = a @ p
        w += eta * (2.0 * g - g_prev)  # optimistic: the last payoff counted twice, the one before taken back
        g_prev = g
        total += p
    p_star = min((p, total / iterations), key=lambda q: float((a @ q).max()))
    skill = a @ p_star
    return skill, p_star, float(skill.max())
