"""Table 4 arithmetic of experiments/paperlib.py on synthetic series with known answers."""

from __future__ import annotations

import math

import numpy as np
import paperlib as pl
import pytest


def test_convergence_episode_on_a_step_series() -> None:
    # 300 losses then wins: the trailing 200-window at episode e >= 300 holds e - 300 wins.
    wins = np.array([0] * 300 + [1] * 300)
    assert pl.convergence_episode(wins, 0.7) == 440
    assert pl.convergence_episode(wins, 0.9) == 480
    assert pl.convergence_episode(wins, 0.95) == 490
    assert pl.convergence_episode(wins, 1.0) == 500


def test_convergence_needs_a_full_window() -> None:
    # One lucky first win is a 100% partial window; it must not count as converged.
    wins = np.array([1] + [0] * 250)
    assert pl.convergence_episode(wins, 0.7) is None
    assert pl.convergence_episode(np.ones(150), 0.7) is None  # shorter than one window
    assert pl.convergence_episode(np.ones(200), 0.95) == 200


def test_convergence_not_reached() -> None:
    rng = np.random.default_rng(0)
    wins = (rng.random(2000) < 0.6).astype(float)
    assert pl.convergence_episode(wins, 0.9) is None


def test_moving_average_matches_the_bag_analysis_definition() -> None:
    analysis = pytest.importorskip("uav_duel_sim.bag.analysis")
    x = np.random.default_rng(1).random(500)
    np.testing.assert_allclose(pl.moving_average(x, 200), analysis.moving_average(x, 200))


def test_final_mean_takes_the_last_fraction() -> None:
    x = np.concatenate([np.zeros(500), np.ones(100)])
    assert pl.final_mean(x, 1 / 6) == pytest.approx(1.0)
    assert pl.final_mean(x, 1 / 3) == pytest.approx(0.5)
    assert math.isnan(pl.final_mean([], 0.5))


def test_mean_ci_is_the_student_t_interval() -> None:
    m, half, n = pl.mean_ci([1.0, 2.0, 3.0])
    assert (m, n) == (2.0, 3)
    assert half == pytest.approx(4.303 / math.sqrt(3), rel=1e-4)  # sd = 1, t(0.975, 2) = 4.303
    m, half, n = pl.mean_ci([0.5])
    assert m == 0.5 and n == 1 and math.isnan(half)
    assert pl.mean_ci([])[2] == 0
    assert pl.mean_ci([1.0, math.nan, 3.0])[2] == 2  # a missing seed is left out, not averaged as 0


@pytest.mark.parametrize(("dof", "exact"), [(1, 12.706), (2, 4.303), (11, 2.201), (25, 2.060), (40, 2.021),
                                            (60, 2.000), (120, 1.980)])  # fmt: skip
def test_t_quantile(dof: int, exact: float) -> None:
    assert pl.t_quantile_975(dof) == pytest.approx(exact, abs=0.004)


def test_band_over_seeds_cuts_to_the_shortest_run() -> None:
    mean, lo, hi = pl.band_over_seeds([np.array([0.0, 1.0, 2.0]), np.array([2.0, 3.0])])
    np.testing.assert_allclose(mean, [1.0, 2.0])
    np.testing.assert_allclose(lo, [0.0, 1.0])
    np.testing.assert_allclose(hi, [2.0, 3.0])


def test_fmt_ci() -> None:
    assert pl.fmt_ci(0.8123, 0.0456) == "0.81 ± 0.05"
    assert pl.fmt_ci(0.8, math.nan) == "0.80"
    assert pl.fmt_ci(math.nan, math.nan) == "-"


def _expected_games(elo: np.ndarray, n: float) -> tuple[np.ndarray, np.ndarray]:
    """Scores exactly as the Bradley-Terry model expects them for ratings `elo`, n games per pair."""
    p = 1.0 / (1.0 + 10.0 ** ((elo[None, :] - elo[:, None]) / 400.0))
    games = np.full(p.shape, float(n))
    np.fill_diagonal(games, 0.0)
    return games * p, games


def test_elo_ratings_recover_the_ratings_that_made_the_scores() -> None:
    truth = np.array([1000.0, 1250.0, 800.0, 1600.0])
    score, games = _expected_games(truth, 1e6)
    elo = pl.elo_ratings(score, games, anchor=0, anchor_elo=1000.0, prior_draws=0.0)
    np.testing.assert_allclose(elo, truth, atol=1e-6)
    # The prior pulls toward equal ratings, so with it every gap shrinks, and less with more games.
    few = pl.elo_ratings(*_expected_games(truth, 20), anchor=0, prior_draws=1.0)
    many = pl.elo_ratings(*_expected_games(truth, 2000), anchor=0, prior_draws=1.0)
    assert np.all(np.abs(few - 1000) < np.abs(truth - 1000) + 1e-9)
    assert np.all(np.abs(many - truth) < np.abs(few - truth) + 1e-9)


def test_elo_ratings_keep_a_perfect_record_finite_and_ordered() -> None:
    # A beats B 400-0 and B beats C 400-0: no finite MLE without the virtual draw.
    score = np.array([[0, 400, 400], [0, 0, 400], [0, 0, 0]], dtype=float)
    games = np.array([[0, 400, 400], [400, 0, 400], [400, 400, 0]], dtype=float)
    elo = pl.elo_ratings(score, games, anchor=2)
    assert np.all(np.isfinite(elo)) and elo[0] > elo[1] > elo[2] == 1000.0
    # one virtual draw: 400.5 of 401 points -> about 400 log10(801) ~ 1,160 points per perfect pairing
    assert 1000 < elo[1] - elo[2] < 1300


def test_elo_ratings_refuse_inconsistent_tables() -> None:
    games = np.array([[0, 10], [10, 0]], dtype=float)
    with pytest.raises(ValueError, match="score"):
        pl.elo_ratings(np.array([[0, 8], [3, 0]], dtype=float), games)  # 8 + 3 != 10
    with pytest.raises(ValueError, match="square"):
        pl.elo_ratings(np.zeros((2, 3)), np.zeros((2, 3)))


def _round_robin(win: np.ndarray, n: int = 100) -> tuple[np.ndarray, np.ndarray]:
    """(score, games) of n games a pair, i taking win[i, j] of the points against j."""
    games = np.full(win.shape, float(n))
    np.fill_diagonal(games, 0.0)
    return win * games, games


def test_nash_averaging_of_rock_paper_scissors_is_uniform_and_a_clone_changes_nothing() -> None:
    from uav_duel_learner.ratings import nash_average

    rps = np.array([[0.5, 1.0, 0.0], [0.0, 0.5, 1.0], [1.0, 0.0, 0.5]])
    skill, p, gap = nash_average(*_round_robin(rps))
    np.testing.assert_allclose(p, 1 / 3, atol=1e-3)
    np.testing.assert_allclose(skill, 0.0, atol=1e-3)
    assert gap < 1e-3
    # Add many copies of player 2 (2 beats 0, loses to 1): a plain mean over opponents now favours player 1,
    # who beats all the clones; the Nash average is unchanged.
    k = 6
    big = np.full((3 + k, 3 + k), 0.5)
    big[:3, :3] = rps
    for c in range(3, 3 + k):
        big[c, :3] = rps[2]
        big[:3, c] = rps[:, 2]
    skill, p, gap = nash_average(*_round_robin(big))
    mean = (big.sum(1) - 0.5) / (len(big) - 1)
    assert mean[1] > mean[0] + 0.3
    np.testing.assert_allclose(skill, 0.0, atol=2e-3)
    assert gap < 2e-3


def test_nash_averaging_puts_no_mass_on_a_dominated_player_and_ranks_a_dominant_one_first() -> None:
    from uav_duel_learner.ratings import nash_average

    # 0 beats everyone; 1 and 2 play rock-paper-scissors with 3; 4 loses to everyone.
    w = np.full((5, 5), 0.5)
    w[0, 1:] = 0.9
    w[1:, 0] = 0.1
    w[1, 2], w[2, 3], w[3, 1] = 0.8, 0.8, 0.8
    w[2, 1], w[3, 2], w[1, 3] = 0.2, 0.2, 0.2
    w[4, 1:4], w[1:4, 4] = 0.2, 0.8
    skill, p, gap = nash_average(*_round_robin(w))
    assert p[0] > 0.99 and gap < 1e-3
    assert int(np.argmax(skill)) == 0 and skill[0] == pytest.approx(0.0, abs=1e-3)
    np.testing.assert_allclose(skill[1:], -0.8, atol=1e-2)  # everyone else loses 0.1-0.9 to the Nash player
