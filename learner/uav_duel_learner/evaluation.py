"""Judging a team the way an opponent would: win rate, hits both ways, and the fire diagnostics.

`evaluate(red, blue, ...)` plays fixed TeamPolicies against each other in the core and returns the win and
draw rates, the mean team returns, hits per episode of each team, shots, and the fire diagnostics of
`FireStats` for red. The trainers record the same `FireStats` for their behaviour play, so a CSV row and an
evaluation speak the same language (docs/learner.md "Fire diagnostics").
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from uav_duel_sim.core.arena import BatchArena
from uav_duel_sim.core.params import DRAW, WIN_RED, Action, ArenaParams
from uav_duel_sim.core.pilots import shot_would_count

from .opponents import TeamPolicy

FIRE = int(Action.FIRE)


@dataclass
class FireStats:
    """Per-arena counts over an episode for one team (K UAVs summed):

    opportunities  steps at which a UAV could have landed a shot (`shot_would_count`: ready, nearest
                   opponent within r_hit and aligned >= c_min on the observed state)
    taken          of those, steps where it pressed FIRE (P(FIRE | opportunity) = taken / opportunities)
    fires          FIRE presses (shots + cooldown fires)
    The arena counts shots, hits and misses itself (ArenaState).
    """

    n_envs: int
    opportunities: np.ndarray = field(init=False)
    taken: np.ndarray = field(init=False)
    fires: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.opportunities = np.zeros(self.n_envs, np.int64)
        self.taken = np.zeros(self.n_envs, np.int64)
        self.fires = np.zeros(self.n_envs, np.int64)

    def add(self, obs: np.ndarray, cooldown: np.ndarray, actions: np.ndarray, params: ArenaParams) -> None:
        """One step of the team: its observations (E, K, O), cooldowns (E, K), chosen actions (E, K)."""
        opp = shot_would_count(obs, params, cooldown=cooldown)
        fire = np.asarray(actions) == FIRE
        self.opportunities += opp.sum(1)
        self.taken += (opp & fire).sum(1)
        self.fires += fire.sum(1)


def fire_summary(stats: FireStats, take: int | None = None) -> dict[str, float]:
    """Means per episode over the first `take` arenas, and P(FIRE | opportunity) over all their steps."""
    sl = slice(0, take)
    opp = stats.opportunities[sl]
    return {
        "fire_opportunities": float(opp.mean()),
        "p_fire_opportunity": float(stats.taken[sl].sum() / opp.sum()) if opp.sum() else float("nan"),
        "fires": float(stats.fires[sl].mean()),
    }


def evaluate(
    red: TeamPolicy,
    blue: TeamPolicy,
    episodes: int,
    seed: int,
    params: ArenaParams | None = None,
    n_envs: int = 50,
) -> dict[str, float]:
    """Win/draw rates, mean team returns, hits and shots per episode of two fixed team policies, plus red's
    fire diagnostics. The baseline a win rate must be compared with (e.g. idle or random red vs random blue).
    """
    p = params or ArenaParams()
    n_envs = min(n_envs, episodes)
    arena = BatchArena(p, n_envs=n_envs, seed=seed)
    rng = np.random.default_rng([seed, 7])
    r = p.n_red
    acc: dict[str, list[float]] = {k: [] for k in ("red_return", "blue_return", "red_hits", "blue_hits",
                                                   "red_shots", "blue_shots", "red_misses")}  # fmt: skip
    wins = draws = n = 0
    fs = FireStats(n_envs)
    opp_sum = taken_sum = 0
    fire_means: list[float] = []
    while n < episodes:
        obs = arena.reset()
        fs.reset()
        for _ in range(p.t_max):
            cool = arena.cooldown
            a_red = red(obs[:, :r], rng, cool[:, :r])
            act = np.concatenate([a_red, blue(obs[:, r:], rng, cool[:, r:])], axis=1)
            if p.n_red == p.n_blue:
                fs.add(obs[:, :r], cool[:, :r], a_red, p)
            obs = arena.step(act).obs
        take = min(n_envs, episodes - n)
        w = arena.winner()[:take]
        wins += int((w == WIN_RED).sum())
        draws += int((w == DRAW).sum())
        st = arena.state
        tr = arena.team_returns()[:take]
        acc["red_return"] += tr[:, 0].tolist()
        acc["blue_return"] += tr[:, 1].tolist()
        acc["red_hits"] += st.hits[:take, :r].sum(1).tolist()
        acc["blue_hits"] += st.hits[:take, r:].sum(1).tolist()
        acc["red_shots"] += st.shots[:take, :r].sum(1).tolist()
        acc["blue_shots"] += st.shots[:take, r:].sum(1).tolist()
        acc["red_misses"] += st.misses[:take, :r].sum(1).tolist()
        opp_sum += int(fs.opportunities[:take].sum())
        taken_sum += int(fs.taken[:take].sum())
        fire_means += fs.fires[:take].tolist()
        n += take
    out: dict[str, float] = {"win_rate": wins / n, "draw_rate": draws / n, "episodes": n}
    out.update({k: float(np.mean(v)) for k, v in acc.items()})
    out["fire_opportunities"] = opp_sum / n
    out["p_fire_opportunity"] = taken_sum / opp_sum if opp_sum else float("nan")
    out["red_fires"] = float(np.mean(fire_means))
    return out


def play_side(
    team: TeamPolicy,
    opponent: TeamPolicy,
    side: str,
    episodes: int,
    seed: int,
    params: ArenaParams | None = None,
    n_envs: int = 250,
) -> dict[str, float]:
    """A team against an opponent with the team on `side` ("red" or "blue"), from the team's view: its win
    rate, its hits and the opponent's hits per episode. A red-trained team flies blue through
    `file_policy(mirrored=True)` / `actors_policy(mirrored=True)` (the caller builds it so)."""
    if side not in ("red", "blue"):
        raise ValueError(f"side: {side!r} is not red or blue")
    red, blue = (team, opponent) if side == "red" else (opponent, team)
    ev = evaluate(red, blue, episodes, seed, params, n_envs=n_envs)
    if side == "red":
        return {"win": ev["win_rate"], "hits": ev["red_hits"], "opp_hits": ev["blue_hits"]}
    return {
        "win": 1.0 - ev["win_rate"] - ev["draw_rate"],
        "hits": ev["blue_hits"],
        "opp_hits": ev["red_hits"],
    }


def choose_flight(
    team: Any,
    opponent: TeamPolicy,
    episodes: int,
    seed: int,
    params: ArenaParams | None = None,
    tau: float = 1.0,
) -> tuple[dict[str, Any], dict[str, dict[str, float]]]:
    """Fly a team the way it wins: `team(greedy, tau)` -> TeamPolicy, played greedy and sampled (at tau)
    against `opponent` (the scripted pilot); the better win rate is the flight (ties: greedy). Returns the
    policy file's `flight` metadata and both results."""
    res = {mode: play_side(team(mode == "greedy", tau), opponent, "red", episodes, seed, params)
           for mode in ("greedy", "sample")}  # fmt: skip
    best = "sample" if res["sample"]["win"] > res["greedy"]["win"] else "greedy"
    return ({"mode": "sample", "tau": tau} if best == "sample" else {"mode": "greedy"}), res
