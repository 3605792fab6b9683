"""Fixed, batched policies on the local observation: opponents and baselines (docs/arena-spec.md §10).

Every pilot has the signature

    pilot(obs, rng, params=None, *, team=None, cooldown=None) -> actions

obs      (..., obs_dim) local observations (observation.py layout), any leading shape
rng      np.random.Generator (only "random" draws from it)
params   ArenaParams (default: ArenaParams(), the paper's 3v3); obs_dim must match
team     TEAM_RED / TEAM_BLUE of each row, broadcastable to obs.shape[:-1]; needed only when the teams
         have different sizes (it tells where the opponents start in the observation)
cooldown (...,) the UAV's own cooldown (0 = may fire). It is not part of the paper's observation, but
         a UAV knows its own weapon state; the arena's UAV state carries it. None = assume ready.

They use nothing an agent could not see, so an agent node can fly them from its own observation, and
the learner can use them as the blue team of a BatchArena (obs of shape (N, A, obs_dim)).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .observation import wrap_angle
from .params import N_ACTIONS, TEAM_BLUE, TEAM_RED, Action, ArenaParams

__all__ = [
    "PILOTS",
    "Pilot",
    "idle_pilot",
    "nearest_opponent_geometry",
    "random_pilot",
    "scripted_pilot",
    "shot_would_count",
]

Pilot = Callable[..., NDArray[np.int64]]


def _prepare(
    obs: ArrayLike, params: ArenaParams | None, cooldown: ArrayLike | None
) -> tuple[NDArray[np.float64], ArenaParams, NDArray[np.bool_]]:
    p = params if params is not None else ArenaParams()
    o = np.asarray(obs, dtype=np.float64)
    if o.ndim < 1 or o.shape[-1] != p.obs_dim:
        raise ValueError(f"obs must have shape (..., {p.obs_dim}) for {p.n_red}v{p.n_blue}, got {o.shape}")
    if cooldown is None:
        ready = np.ones(o.shape[:-1], dtype=bool)
    else:
        try:
            ready = np.broadcast_to(np.asarray(cooldown) == 0, o.shape[:-1])
        except ValueError:
            raise ValueError(
                f"cooldown must be broadcastable to {o.shape[:-1]}, got {np.shape(cooldown)}"
            ) from None
    return o, p, ready


def idle_pilot(
    obs: ArrayLike,
    rng: np.random.Generator | None = None,
    params: ArenaParams | None = None,
    *,
    team: ArrayLike | None = None,
    cooldown: ArrayLike | None = None,
) -> NDArray[np.int64]:
    """Always HOLD: flies straight at constant speed (a sitting target; docs/arena-spec.md §10)."""
    o, _, _ = _prepare(obs, params, cooldown)
    return np.full(o.shape[:-1], int(Action.HOLD), dtype=np.int64)


def random_pilot(
    obs: ArrayLike,
    rng: np.random.Generator,
    params: ArenaParams | None = None,
    *,
    team: ArrayLike | None = None,
    cooldown: ArrayLike | None = None,
) -> NDArray[np.int64]:
    """The paper's blue team: random manoeuvres and random firing with cooldown constraints.

    Uniform over the six actions when the UAV may fire, uniform over the five others while it cools
    down, so it never wastes FIRE on the cooldown penalty (docs/arena-spec.md §10).
    """
    o, _, ready = _prepare(obs, params, cooldown)
    choices = np.where(ready, N_ACTIONS, N_ACTIONS - 1)  # FIRE is the last action
    return np.floor(rng.random(o.shape[:-1]) * choices).astype(np.int64)


def scripted_pilot(
    obs: ArrayLike,
    rng: np.random.Generator | None = None,
    params: ArenaParams | None = None,
    *,
    team: ArrayLike | None = None,
    cooldown: ArrayLike | None = None,
) -> NDArray[np.int64]:
    """Pursuit: turn toward the nearest opponent, hold speed, fire when a shot would count.

    FIRE when ready, the nearest opponent is within r_hit and the alignment is >= c_min; otherwise
    TURN toward it when the bearing error exceeds half a turn step, else HOLD (docs/arena-spec.md §10).
    """
    o, p, ready = _prepare(obs, params, cooldown)
    lead = o.shape[:-1]
    if p.n_red == p.n_blue:
        return _pursue(o, ready, p, p.n_red - 1, p.n_blue)
    if team is None:
        raise ValueError(
            "scripted_pilot: with unequal team sizes `team` is needed (TEAM_RED/TEAM_BLUE per row)"
        )
    try:
        team_b = np.broadcast_to(np.asarray(team), lead)
    except ValueError:
        raise ValueError(f"team must be broadcastable to {lead}, got {np.shape(team)}") from None
    if not np.all((team_b == TEAM_RED) | (team_b == TEAM_BLUE)):
        raise ValueError("team must hold TEAM_RED (0) or TEAM_BLUE (1)")
    out = np.empty(lead, dtype=np.int64)
    for t, n_own, n_opp in ((TEAM_RED, p.n_red, p.n_blue), (TEAM_BLUE, p.n_blue, p.n_red)):
        rows = team_b == t
        if np.any(rows):
            out[rows] = _pursue(o[rows], ready[rows], p, n_own - 1, n_opp)
    return out


def nearest_opponent_geometry(
    o: NDArray[np.float64], n_mates: int, n_opp: int
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """(distance, alignment a_i, bearing error) of each observer's nearest opponent, from local observations.

    The alignment exactly as the arena defines it (docs/arena-spec.md §5: 0 for a coincident opponent), the
    bearing error wrap(angle(p_j* - p_i) - yaw) in [-pi, pi); ties go to the lowest index, as in the arena.
    """
    first = 2 * (1 + n_mates)
    opp = o[..., first : first + 2 * n_opp].reshape(*o.shape[:-1], n_opp, 2)
    rel = opp - o[..., None, 0:2]
    d2 = np.einsum("...kc,...kc->...k", rel, rel)
    j = np.argmin(d2, axis=-1)
    vec = np.take_along_axis(rel, j[..., None, None], axis=-2)[..., 0, :]
    dist = np.sqrt(np.take_along_axis(d2, j[..., None], axis=-1)[..., 0])
    yaw = o[..., -1]
    err = wrap_angle(np.arctan2(vec[..., 1], vec[..., 0]) - yaw)
    align = (np.cos(yaw) * vec[..., 0] + np.sin(yaw) * vec[..., 1]) / np.maximum(dist, 1e-300)
    return dist, align, err


def shot_would_count(
    obs: ArrayLike, params: ArenaParams | None = None, *, cooldown: ArrayLike | None = None
) -> NDArray[np.bool_]:
    """A fire opportunity: ready, nearest opponent within r_hit and alignment >= c_min, judged on the observed
    state (the scripted pilot's firing rule; exact for `fire_timing="before_move"`, an estimate for
    "after_move", where the move of the step decides). Equal team sizes (the observer's team from the layout)."""
    o, p, ready = _prepare(obs, params, cooldown)
    if p.n_red != p.n_blue:
        raise ValueError("shot_would_count: needs equal team sizes")
    dist, align, _ = nearest_opponent_geometry(o, p.n_red - 1, p.n_blue)
    return ready & (dist <= p.r_hit) & (align >= p.c_min)


def _pursue(
    o: NDArray[np.float64], ready: NDArray[np.bool_], p: ArenaParams, n_mates: int, n_opp: int
) -> NDArray[np.int64]:
    dist, align, err = nearest_opponent_geometry(o, n_mates, n_opp)
    fire = ready & (dist <= p.r_hit) & (align >= p.c_min)
    half_turn = 0.5 * p.turn_step
    act = np.where(err > half_turn, int(Action.TURN_LEFT), int(Action.HOLD))
    act = np.where(err < -half_turn, int(Action.TURN_RIGHT), act)
    return np.where(fire, int(Action.FIRE), act).astype(np.int64)


PILOTS: dict[str, Pilot] = {"random": random_pilot, "scripted": scripted_pilot, "idle": idle_pilot}
