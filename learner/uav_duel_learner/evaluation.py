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
from uav_duel_sim.core.params import DRAW, REWARD_TERMS, WIN_RED, Action, ArenaParams
from uav_duel_sim.core.pilots import shot_would_count

from .opponents import TeamPolicy

FIRE = int(Action.FIRE)
#: A UAV is pinned at a wall when |x| or |y| >= WALL_PINNED * half_size (positions clip there, the yaw turns).
WALL_PINNED = 0.99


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


def evaluate(
    red: TeamPolicy,
    blue: TeamPolicy,
    episodes: int,
    seed: int,
    params: ArenaParams | None = None,
    n_envs: int = 50,
    detail: bool = False,
) -> dict[str, Any]:
    """Win/draw rates, mean team returns, hits and shots per episode of two fixed team policies, plus red's
    fire diagnostics. The baseline a win rate must be compared with (e.g. idle or random red vs random blue).

    `detail` adds, per team ("red_"/"blue_" prefix): "terms", the mean episode return split by reward term
    ({REWARD_TERMS name: mean}, summing to the team's return), and "wall", the share of its UAV-steps pinned
    at a wall (|x| or |y| >= WALL_PINNED * half_size, after each step); and "hitless": the share of episodes
    without a hit either way, with "hitless_margin", red's return minus blue's by term over those episodes
    (the term with the largest |margin| decided them; all zero when there is none).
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
    weights = p.reward_weights
    n_terms = len(REWARD_TERMS)
    terms_sum = np.zeros((2, n_terms))  # per team, over episodes
    margin_sum = np.zeros(n_terms)  # red - blue, over hitless episodes
    wall_steps = np.zeros(2)
    hitless = 0
    while n < episodes:
        obs = arena.reset()
        fs.reset()
        ep_terms = np.zeros((n_envs, 2, n_terms))
        ep_wall = np.zeros((n_envs, 2))
        for _ in range(p.t_max):
            cool = arena.cooldown
            a_red = red(obs[:, :r], rng, cool[:, :r])
            act = np.concatenate([a_red, blue(obs[:, r:], rng, cool[:, r:])], axis=1)
            if p.n_red == p.n_blue:
                fs.add(obs[:, :r], cool[:, :r], a_red, p)
            res = arena.step(act)
            obs = res.obs
            if detail:
                wt = res.info["terms"] * weights  # (E, A, T)
                ep_terms[:, 0] += wt[:, :r].sum(1)
                ep_terms[:, 1] += wt[:, r:].sum(1)
                pinned = (np.abs(obs[:, :, 0:2]) >= WALL_PINNED * p.half_size).any(-1)  # own (x, y)
                ep_wall[:, 0] += pinned[:, :r].sum(1)
                ep_wall[:, 1] += pinned[:, r:].sum(1)
        take = min(n_envs, episodes - n)
        if detail:
            st = arena.state
            none = st.hits[:take].sum(1) == 0
            hitless += int(none.sum())
            terms_sum += ep_terms[:take].sum(0)
            margin_sum += (ep_terms[:take, 0] - ep_terms[:take, 1])[none].sum(0)
            wall_steps += ep_wall[:take].sum(0)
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
    if detail:
        for t, team in enumerate(("red", "blue")):
            out[f"{team}_terms"] = dict(zip(REWARD_TERMS, (terms_sum[t] / n).tolist(), strict=True))
            size = p.n_red if t == 0 else p.n_blue
            out[f"{team}_wall"] = float(wall_steps[t] / (n * p.t_max * size))
        out["hitless"] = hitless / n
        margin = margin_sum / hitless if hitless else np.zeros(n_terms)
        out["hitless_margin"] = dict(zip(REWARD_TERMS, margin.tolist(), strict=True))
    return out


def play_side(
    team: TeamPolicy,
    opponent: TeamPolicy,
    side: str,
    episodes: int,
    seed: int,
    params: ArenaParams | None = None,
    n_envs: int = 250,
    detail: bool = False,
) -> dict[str, Any]:
    """A team against an opponent with the team on `side` ("red" or "blue"), from the team's view: its win
    rate, its hits and the opponent's hits per episode. A red-trained team flies blue through
    `file_policy(mirrored=True)` / `actors_policy(mirrored=True)` (the caller builds it so).

    `detail` (see `evaluate`) adds "draw", "return" / "opp_return", "terms" / "opp_terms", "wall" / "opp_wall",
    "hitless" and "hitless_margin" (the team's return minus the opponent's by term, hitless episodes)."""
    if side not in ("red", "blue"):
        raise ValueError(f"side: {side!r} is not red or blue")
    red, blue = (team, opponent) if side == "red" else (opponent, team)
    ev = evaluate(red, blue, episodes, seed, params, n_envs=n_envs, detail=detail)
    own, opp = ("red", "blue") if side == "red" else ("blue", "red")
    win = ev["win_rate"] if side == "red" else 1.0 - ev["win_rate"] - ev["draw_rate"]
    out: dict[str, Any] = {"win": win, "hits": ev[f"{own}_hits"], "opp_hits": ev[f"{opp}_hits"]}
    if detail:
        sign = 1.0 if side == "red" else -1.0
        out.update({
            "episodes": ev["episodes"], "draw": ev["draw_rate"],
            "return": ev[f"{own}_return"], "opp_return": ev[f"{opp}_return"],
            "terms": ev[f"{own}_terms"], "opp_terms": ev[f"{opp}_terms"],
            "wall": ev[f"{own}_wall"], "opp_wall": ev[f"{opp}_wall"], "hitless": ev["hitless"],
            "hitless_margin": {k: sign * v for k, v in ev["hitless_margin"].items()},
        })  # fmt: skip
    return out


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
