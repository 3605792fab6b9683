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
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .observation import wrap_angle
from .params import N_ACTIONS, TEAM_BLUE, TEAM_RED, Action, ArenaParams

__all__ = [
    "PILOTS",
    "Pilot",
    "circle_pilot",
    "evader_pilot",
    "flee_pilot",
    "idle_pilot",
    "nearest_opponent_geometry",
    "random_pilot",
    "scripted_pilot",
    "shot_would_count",
    "turret_pilot",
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


def _per_team(
    kernel: Callable[..., NDArray[np.int64]],
    o: NDArray[np.float64],
    ready: NDArray[np.bool_],
    p: ArenaParams,
    team: ArrayLike | None,
    who: str,
) -> NDArray[np.int64]:
    """Run `kernel(o, ready, p, n_mates, n_opp)` on each team's rows (the layout needs the team's sizes)."""
    lead = o.shape[:-1]
    if p.n_red == p.n_blue:
        return kernel(o, ready, p, p.n_red - 1, p.n_blue)
    if team is None:
        raise ValueError(f"{who}: with unequal team sizes `team` is needed (TEAM_RED/TEAM_BLUE per row)")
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
            out[rows] = kernel(o[rows], ready[rows], p, n_own - 1, n_opp)
    return out


def _team_pilot(kernel: Callable[..., NDArray[np.int64]], name: str, doc: str) -> Pilot:
    """A public pilot (the module's signature) from a kernel(o, ready, params, n_mates, n_opp)."""

    def pilot(
        obs: ArrayLike,
        rng: np.random.Generator | None = None,
        params: ArenaParams | None = None,
        *,
        team: ArrayLike | None = None,
        cooldown: ArrayLike | None = None,
    ) -> NDArray[np.int64]:
        o, p, ready = _prepare(obs, params, cooldown)
        return _per_team(kernel, o, ready, p, team, name)

    pilot.__name__ = pilot.__qualname__ = name
    pilot.__doc__ = doc
    return pilot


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
    return _counts(ready, p, dist, align)


#: The turret counts itself in its corner when |x| and |y| are both at least this share of S.
TURRET_CORNER = 0.9
#: The flee pilot is pulled toward the centre beyond FLEE_WALL * S, up to FLEE_PULL times its flight from the
#: opponent at the wall (2: at the wall it turns back inward unless the opponent is straight inward of it).
FLEE_WALL = 0.6
FLEE_PULL = 2.0
#: The evader breaks away from an opponent behind it within this many r_hit.
EVADER_BREAK = 3.0


def _turn_toward(err: NDArray[np.float64], p: ArenaParams) -> NDArray[np.int64]:
    """The scripted pilot's turn rule on a bearing error: TURN when |err| > ω/2 (toward it), else HOLD."""
    half_turn = 0.5 * p.turn_step
    act = np.where(err > half_turn, int(Action.TURN_LEFT), int(Action.HOLD))
    return np.where(err < -half_turn, int(Action.TURN_RIGHT), act).astype(np.int64)


def _counts(ready: NDArray[np.bool_], p: ArenaParams, dist: Any, align: Any) -> NDArray[np.bool_]:
    """The firing rule: ready, nearest opponent within r_hit and alignment >= c_min."""
    return ready & (dist <= p.r_hit) & (align >= p.c_min)


def _fire_or(
    act: NDArray[np.int64], ready: NDArray[np.bool_], p: ArenaParams, dist: Any, align: Any
) -> NDArray[np.int64]:
    """FIRE where a shot would count (`_counts`), else `act`."""
    return np.where(_counts(ready, p, dist, align), int(Action.FIRE), act).astype(np.int64)


def _pursue(
    o: NDArray[np.float64], ready: NDArray[np.bool_], p: ArenaParams, n_mates: int, n_opp: int
) -> NDArray[np.int64]:
    dist, align, err = nearest_opponent_geometry(o, n_mates, n_opp)
    return _fire_or(_turn_toward(err, p), ready, p, dist, align)


def _away(
    o: NDArray[np.float64], p: ArenaParams, n_mates: int, n_opp: int, err: NDArray[np.float64]
) -> NDArray[np.int64]:
    """Turn away from the nearest opponent (bearing error `err`), pulled back toward the centre near the walls
    (the flight direction: the unit vector away from it plus FLEE_PULL(r) times the unit vector to the
    centre, r = max(|x|, |y|) / S); full speed once on course."""
    x, y, yaw = o[..., 0], o[..., 1], o[..., -1]
    away = err + yaw + np.pi  # the direction straight away from the opponent
    r = np.maximum(np.abs(x), np.abs(y)) / p.half_size
    pull = np.clip((r - FLEE_WALL) / (1.0 - FLEE_WALL), 0.0, 1.0) * FLEE_PULL
    centre = np.arctan2(-y, -x)
    vx, vy = np.cos(away) + pull * np.cos(centre), np.sin(away) + pull * np.sin(centre)
    course = wrap_angle(np.arctan2(vy, vx) - yaw)
    speed = np.where(o[..., -2] < p.v_max, int(Action.ACCELERATE), int(Action.HOLD))
    return np.where(np.abs(course) > 0.5 * p.turn_step, _turn_toward(course, p), speed).astype(np.int64)


def _flee(
    o: NDArray[np.float64], ready: NDArray[np.bool_], p: ArenaParams, n_mates: int, n_opp: int
) -> NDArray[np.int64]:
    dist, align, err = nearest_opponent_geometry(o, n_mates, n_opp)
    return _fire_or(_away(o, p, n_mates, n_opp, err), ready, p, dist, align)


def _circle(
    o: NDArray[np.float64], ready: NDArray[np.bool_], p: ArenaParams, n_mates: int, n_opp: int
) -> NDArray[np.int64]:
    dist, align, _ = nearest_opponent_geometry(o, n_mates, n_opp)
    off = o[..., -2] - 0.5 * (p.v_min + p.v_max)
    act = np.where(off > 0.5 * p.a_max, int(Action.DECELERATE), int(Action.TURN_LEFT))
    act = np.where(off < -0.5 * p.a_max, int(Action.ACCELERATE), act)
    return _fire_or(act, ready, p, dist, align)


def _turret(
    o: NDArray[np.float64], ready: NDArray[np.bool_], p: ArenaParams, n_mates: int, n_opp: int
) -> NDArray[np.int64]:
    dist, align, err = nearest_opponent_geometry(o, n_mates, n_opp)
    x, y, yaw = o[..., 0], o[..., 1], o[..., -1]
    s = p.half_size
    corner_x, corner_y = np.where(x >= 0.0, s, -s), np.where(y >= 0.0, s, -s)
    in_corner = (np.abs(x) >= TURRET_CORNER * s) & (np.abs(y) >= TURRET_CORNER * s)
    to_corner = wrap_angle(np.arctan2(corner_y - y, corner_x - x) - yaw)
    act = _turn_toward(np.where(in_corner, err, to_corner), p)
    return _fire_or(act, ready, p, dist, align)


def _evade(
    o: NDArray[np.float64], ready: NDArray[np.bool_], p: ArenaParams, n_mates: int, n_opp: int
) -> NDArray[np.int64]:
    dist, align, err = nearest_opponent_geometry(o, n_mates, n_opp)
    threat = (np.abs(err) > 0.5 * np.pi) & (dist <= EVADER_BREAK * p.r_hit)
    act = np.where(threat, _away(o, p, n_mates, n_opp, err), _turn_toward(err, p))
    return _fire_or(act, ready, p, dist, align)


scripted_pilot = _team_pilot(
    _pursue,
    "scripted_pilot",
    """Pursuit: turn toward the nearest opponent, hold speed, fire when a shot would count.

    FIRE when ready, the nearest opponent is within r_hit and the alignment is >= c_min; otherwise
    TURN toward it when the bearing error exceeds half a turn step, else HOLD (docs/arena-spec.md §10).
    """,
)
flee_pilot = _team_pilot(
    _flee,
    "flee_pilot",
    """Staying away: fly away from the nearest opponent at full speed, clear of the walls, fire when a shot counts.

    FIRE on the scripted pilot's rule; else the course is the unit vector away from the opponent plus, beyond
    FLEE_WALL * S, a pull toward the centre (up to FLEE_PULL at the wall); TURN toward that course when it is
    more than ω/2 off, else ACCELERATE while below v_max, else HOLD (docs/arena-spec.md §10).
    """,
)
circle_pilot = _team_pilot(
    _circle,
    "circle_pilot",
    """A constant left turn at half speed ((v_min + v_max) / 2), firing when a shot would count.

    FIRE on the scripted pilot's rule; else ACCELERATE / DECELERATE when the speed is more than half a speed
    step a_max off half speed; else TURN_LEFT (docs/arena-spec.md §10).
    """,
)
turret_pilot = _team_pilot(
    _turret,
    "turret_pilot",
    """A wall turret: fly to the nearest corner, then turn on the spot to face the nearest opponent and fire.

    Positions clip at the walls and the yaw still turns there, so a UAV pinned in a corner is a turret (the
    style the shipped MAPPO team learnt). FIRE on the scripted pilot's rule; away from the corner
    (|x| or |y| < TURRET_CORNER * S) steer toward it (the scripted pilot's turn rule on the corner's
    bearing); in the corner, the scripted pilot's turn rule on the nearest opponent (§10).
    """,
)
evader_pilot = _team_pilot(
    _evade,
    "evader_pilot",
    """Hit and run: pursue the nearest opponent while it is ahead; break away when it is behind and close.

    FIRE on the scripted pilot's rule; when the nearest opponent is behind (|e| > pi/2) within
    EVADER_BREAK * r_hit, the flee pilot's rule (turn away, then full speed); otherwise the scripted
    pilot's pursuit (docs/arena-spec.md §10).
    """,
)

PILOTS: dict[str, Pilot] = {
    "random": random_pilot,
    "scripted": scripted_pilot,
    "idle": idle_pilot,
    "flee": flee_pilot,
    "circle": circle_pilot,
    "turret": turret_pilot,
    "evader": evader_pilot,
}
