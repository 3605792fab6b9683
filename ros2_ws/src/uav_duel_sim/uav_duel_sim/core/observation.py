"""The local observation of paper §1.4, defined once (docs/arena-spec.md §4).

A UAV sees the (x, y) of every UAV and its own speed and yaw:

    [x_self, y_self, (x, y) of each teammate in arena order, (x, y) of each opponent in arena order,
     v_self, yaw_self]

so 2*(n_red + n_blue) + 2 numbers (14 for 3v3). Positions are absolute world coordinates, as in the
paper; the yaw is wrapped to [-pi, pi). A blue UAV uses the same relative order (itself, its
teammates, then the red team), so the same layout - and one policy - fits either side.

The arena and the agent nodes both go through `gather_observations`: the arena calls it on its packed
state, `local_observations` (the function for callers that hold separate pos/yaw/speed arrays) packs
its inputs into the same layout and calls it too.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .params import Action, ArenaParams

__all__ = [
    "ACTION_MAP",
    "OBS_LAYOUT",
    "STATE_SPEED",
    "STATE_X",
    "STATE_Y",
    "STATE_YAW",
    "gather_observations",
    "local_observations",
    "mirror_observations",
    "mirror_slot",
    "obs_dim",
    "observation_index",
    "wrap_angle",
]

#: The layout in words, for policy files and docs (the gather table below is its definition).
OBS_LAYOUT = (
    "[x_self, y_self, (x, y) of each teammate in arena order, (x, y) of each opponent in arena order, "
    "v_self, yaw_self] (uav_duel_sim.core.observation, docs/arena-spec.md)"
)

#: What a policy's output index means (its logits' order), for policy files: core.params.Action, in words.
ACTION_MAP: dict[int, str] = {int(a): a.name.lower() for a in Action}

# Column layout of a packed per-UAV state row (..., A, row_len): the arena's state array starts with
# these columns, `local_observations` packs exactly these four.
STATE_X = 0
STATE_Y = 1
STATE_YAW = 2
STATE_SPEED = 3

_TWO_PI = 2.0 * math.pi
# 0-d arrays: numpy converts them faster than Python floats (this runs every arena step).
_C_INV_TWO_PI, _C_HALF, _C_TWO_PI = np.array(1.0 / _TWO_PI), np.array(0.5), np.array(_TWO_PI)


def obs_dim(params: ArenaParams) -> int:
    """Observation length 2*(n_red + n_blue) + 2: 14 for the paper's 3v3 (docs/arena-spec.md §4)."""
    return params.obs_dim


def wrap_angle(
    angle: ArrayLike, out: NDArray[np.float64] | None = None, work: NDArray[np.float64] | None = None
) -> NDArray[np.float64]:
    """Wrap angles to [-pi, pi) (docs/arena-spec.md §4): angle - 2pi * floor((angle + pi) / 2pi).

    floor rather than np.remainder because remainder is ~100x slower in numpy; rounding can land a
    value a hair outside [-pi, pi), so consumers should accept the closed interval. `out` may be
    `angle` itself; `work` is an optional scratch array of the same shape (saves an allocation).
    """
    a = np.asarray(angle, dtype=np.float64)
    if a.ndim == 0:  # ufuncs return scalars, not arrays, for 0-d input: `out=` cannot be used
        return np.asarray(a - _TWO_PI * math.floor((float(a) + math.pi) / _TWO_PI))
    if out is None:
        out = np.empty_like(a)
    k = np.multiply(a, _C_INV_TWO_PI, out=work)
    np.add(k, _C_HALF, out=k)
    np.floor(k, out=k)
    np.multiply(k, _C_TWO_PI, out=k)
    np.subtract(a, k, out=out)
    return out


def observation_index(n_red: int, n_blue: int, row_len: int = 4) -> NDArray[np.intp]:
    """Gather table (A, obs_dim) into one arena's flattened packed state (A * row_len values).

    Row i lists, for UAV i, the flat positions of its observation entries in the order of the module
    docstring. This table is the single definition of the observation order.
    """
    if n_red < 1 or n_blue < 1:
        raise ValueError(f"n_red and n_blue must be >= 1, got n_red={n_red}, n_blue={n_blue}")
    if row_len < 4:
        raise ValueError(f"row_len must be >= 4 (x, y, yaw, speed), got {row_len}")
    red = list(range(n_red))
    blue = list(range(n_red, n_red + n_blue))
    rows = []
    for i in range(n_red + n_blue):
        mates, opponents = (red, blue) if i < n_red else (blue, red)
        order = [i] + [k for k in mates if k != i] + opponents
        row = []
        for k in order:
            row += [k * row_len + STATE_X, k * row_len + STATE_Y]
        row += [i * row_len + STATE_SPEED, i * row_len + STATE_YAW]
        rows.append(row)
    return np.asarray(rows, dtype=np.intp)


def gather_observations(
    packed: NDArray[np.float64], index: NDArray[np.intp], out: NDArray[np.float32] | None = None
) -> NDArray[np.float32]:
    """Observations (..., A, obs_dim) float32 from a packed state (..., A, row_len) with wrapped yaw.

    `index` is `observation_index(n_red, n_blue, row_len)`. The yaw column must already lie in
    [-pi, pi): the arena keeps it wrapped, `local_observations` wraps before calling.
    """
    lead = packed.shape[:-2]
    flat = packed.reshape((*lead, packed.shape[-2] * packed.shape[-1]))
    gathered = np.take(flat, index, axis=-1)
    if out is None:
        return gathered.astype(np.float32)
    np.copyto(out, gathered, casting="same_kind")
    return out


def mirror_slot(k: int, n_team: int) -> int:
    """The slot of UAV k of a team of n_team in the mirror-image game (spawn slot k lands on n_team-1-k): the
    red-trained actor that flies blue UAV k there (`mirror_observations`)."""
    return n_team - 1 - k


def mirror_observations(obs: ArrayLike, n_team: int, n_opp: int) -> NDArray[np.float32]:
    """Observations (..., obs_dim) as the same UAVs would see them in the game turned by 180 degrees.

    The turn about the domain's centre (the origin: the domain is [-S, S]^2) maps one team's spawn
    band onto the other's (docs/arena-spec.md §4, "mirror"): positions are negated, the yaw turned by pi
    (and wrapped), the speed kept; and since spawn slot k of one team lands on slot n-1-k of the other,
    the teammates and the opponents are listed in reverse order. The mirrored observation of blue UAV k
    is what red UAV n_team-1-k would see in the mirror-image game, so a red-trained actor n-1-k flies it
    as it flew red. `n_team`: the observer's team size (teammates + itself), `n_opp`: the other team's.
    Mirroring twice gives the observation back.
    """
    o = np.array(obs, dtype=np.float64, copy=True)
    npos = 2 * (n_team + n_opp)
    if o.shape[-1] != npos + 2:
        raise ValueError(f"obs: last dimension {o.shape[-1]}, expected {npos + 2} for {n_team}v{n_opp}")
    lead = o.shape[:-1]
    mates = o[..., 2 : 2 * n_team].reshape(*lead, n_team - 1, 2)[..., ::-1, :]
    opps = o[..., 2 * n_team : npos].reshape(*lead, n_opp, 2)[..., ::-1, :]
    o[..., 2 : 2 * n_team] = mates.reshape(*lead, 2 * (n_team - 1))
    o[..., 2 * n_team : npos] = opps.reshape(*lead, 2 * n_opp)
    o[..., :npos] *= -1.0
    wrap_angle(o[..., -1] + math.pi, out=o[..., -1])
    return o.astype(np.float32)


def local_observations(pos: ArrayLike, yaw: ArrayLike, speed: ArrayLike, n_red: int) -> NDArray[np.float32]:
    """THE observation function: (..., A, 2) positions, (..., A) yaw and speed -> (..., A, obs_dim).

    `n_red` splits the arena order into red (first n_red) and blue; n_blue = A - n_red. Agent nodes call
    this on the positions they received and take their own row (docs/arena-spec.md §4).
    """
    pos = np.asarray(pos, dtype=np.float64)
    yaw = np.asarray(yaw, dtype=np.float64)
    speed = np.asarray(speed, dtype=np.float64)
    if pos.ndim < 2 or pos.shape[-1] != 2:
        raise ValueError(f"pos must have shape (..., A, 2), got {pos.shape}")
    lead_a = pos.shape[:-1]
    if yaw.shape != lead_a or speed.shape != lead_a:
        raise ValueError(f"yaw and speed must have shape {lead_a}, got yaw {yaw.shape}, speed {speed.shape}")
    n_agents = lead_a[-1]
    if not 1 <= n_red < n_agents:
        raise ValueError(f"n_red must be in [1, {n_agents - 1}] for {n_agents} UAVs, got {n_red}")
    packed = np.empty((*lead_a, 4), dtype=np.float64)
    packed[..., STATE_X : STATE_Y + 1] = pos
    wrap_angle(yaw, out=packed[..., STATE_YAW])
    packed[..., STATE_SPEED] = speed
    return gather_observations(packed, observation_index(n_red, n_agents - n_red, 4))
