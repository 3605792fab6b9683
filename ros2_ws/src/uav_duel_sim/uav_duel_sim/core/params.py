"""Every constant of the arena, defined once (docs/arena-spec.md §2 and §12).

`ArenaParams` holds the defaults of paper §1.2 and Table 1, the episode length and time step, the team
sizes, and one named field for each choice the paper leaves open (docs/arena-spec.md §12). Everything
else in the project imports these names instead of repeating a number.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from enum import IntEnum
from typing import Any

__all__ = [
    "COOLDOWN_STARTS",
    "DRAW",
    "FIRE_TIMINGS",
    "N_ACTIONS",
    "OMEGA_MODES",
    "REWARD_TERMS",
    "TEAM_BLUE",
    "TEAM_RED",
    "WIN_BLUE",
    "WIN_RED",
    "Action",
    "ArenaParams",
    "uav_names",
]


class Action(IntEnum):
    """The six discrete actions of paper §1.3 (docs/arena-spec.md §3)."""

    HOLD = 0
    TURN_LEFT = 1  # yaw += turn step (counter-clockwise, toward +y when heading +x)
    TURN_RIGHT = 2  # yaw -= turn step
    ACCELERATE = 3  # speed += a_max
    DECELERATE = 4  # speed -= a_max
    FIRE = 5  # shoot at the nearest opponent (no turn, no speed change)


N_ACTIONS: int = len(Action)

TEAM_RED: int = 0
TEAM_BLUE: int = 1

# Codes returned by BatchArena.winner() (docs/arena-spec.md §8).
WIN_RED: int = 0
WIN_BLUE: int = 1
DRAW: int = 2

# The reward terms of Table 1 in the order of the per-step "terms" matrix (docs/arena-spec.md §7):
# reward = terms @ ArenaParams.reward_weights.
REWARD_TERMS: tuple[str, ...] = (
    "base",  # 1 every step
    "chase",  # dmin(t-1) - dmin(t)
    "align",  # a_i(t)
    "boundary",  # 1 if max(|x|,|y|) > s_safe * half_size
    "formation",  # 1 if a teammate is closer than d_team
    "hit",  # 1 if this UAV's shot hit
    "victim",  # number of hits this UAV received
    "miss",  # 1 if this UAV shot and missed
    "cooldown_fire",  # 1 if this UAV pressed FIRE while cooling
)

OMEGA_MODES: tuple[str, ...] = ("rate", "per_step")
FIRE_TIMINGS: tuple[str, ...] = ("after_move", "before_move")
COOLDOWN_STARTS: tuple[str, ...] = ("shot", "hit")


def uav_names(n_red: int, n_blue: int) -> list[str]:
    """The UAV names in arena order: red `adv1..advN` then blue `agt1..agtM` (paper §1.2).

    This is the one definition of the names; topics, policy files and bags all use it.
    """
    if n_red < 1 or n_blue < 1:
        raise ValueError(f"n_red and n_blue must be >= 1, got n_red={n_red}, n_blue={n_blue}")
    return [f"adv{k + 1}" for k in range(n_red)] + [f"agt{k + 1}" for k in range(n_blue)]


_INT_FIELDS = frozenset({"t_max", "t_cool", "n_red", "n_blue"})
_STR_FIELDS = {"omega_mode": OMEGA_MODES, "fire_timing": FIRE_TIMINGS, "cooldown_starts_on": COOLDOWN_STARTS}


@dataclasses.dataclass(frozen=True)
class ArenaParams:
    """Arena constants; defaults are the paper's (docs/arena-spec.md §2, §7, §12).

    Construct directly with keywords or from a mapping with `from_dict`; both validate every field and
    raise ValueError naming the field. Frozen so that one params object can be shared by the arena,
    the pilots and the observation function without anybody changing it underneath.
    """

    # --- domain and time (paper §1.1-1.2) ---
    half_size: float = 1.0  # S: the domain is [-S, S]^2
    dt: float = 0.1  # Δt, seconds per step
    t_max: int = 100  # steps per episode
    # --- dynamics (paper §1.2-1.3) ---
    v_min: float = 0.0
    v_max: float = 1.0
    omega_max: float = 2.0  # rad/s when omega_mode == "rate" (turn per step = omega_max*dt), else rad/step
    a_max: float = 0.2  # speed change per step
    # --- firing and geometry (paper §1.2, §1.4) ---
    r_hit: float = 0.15  # hit distance threshold
    c_min: float = 0.75  # alignment threshold for a valid shot
    s_safe: float = 0.92  # boundary safety factor: penalty when max(|x|,|y|) > s_safe * half_size
    d_team: float = 0.25  # formation penalty when a teammate is closer than this
    t_cool: int = 5  # steps after a shot during which FIRE is refused
    # --- team sizes ---
    n_red: int = 3
    n_blue: int = 3
    # --- rewards (paper Table 1) ---
    reward_base: float = -0.003
    reward_chase_gain: float = 0.015  # times dmin(t-1) - dmin(t)
    reward_align_gain: float = 0.008  # times a_i(t)
    reward_boundary: float = -0.012
    reward_formation: float = -0.012
    reward_hit: float = 10.0  # to the shooter, per hit
    reward_victim: float = -10.0  # to the victim, per hit received
    reward_miss: float = -0.12  # a shot taken (FIRE while ready) that hits nobody
    reward_cooldown_fire: float = -0.012  # FIRE pressed while cooling: 0.1 x reward_miss in the paper
    # --- choices where the paper is silent (docs/arena-spec.md §12) ---
    omega_mode: str = "rate"  # "rate": turn step = omega_max*dt (0.2 rad); "per_step": omega_max rad
    fire_timing: str = "after_move"  # judge shots on the state after the move ("before_move": before)
    cooldown_starts_on: str = "shot"  # cooldown starts on every shot taken ("hit": only on a hit)
    draw_tol: float = 1e-9  # |R_red - R_blue| <= draw_tol is a draw (0 = the paper's strict comparison)
    # spawn (docs/arena-spec.md §9): red at x in [-far, -near], blue mirrored at x in [near, far]
    spawn_x_near: float = 0.5
    spawn_x_far: float = 0.85
    spawn_y_span: float = 0.7  # a team's UAVs sit at y evenly spaced in [-span, span]
    spawn_y_jitter: float = 0.05  # plus uniform noise in [-jitter, jitter]
    spawn_yaw_jitter: float = 0.3  # rad, around facing the other side (red 0, blue pi)
    spawn_speed: float = 0.5

    def __post_init__(self) -> None:
        self._validate()

    # ------------------------------------------------------------------ derived values
    @property
    def n_agents(self) -> int:
        """Number of UAVs, red first then blue."""
        return self.n_red + self.n_blue

    @property
    def names(self) -> list[str]:
        """`uav_names(n_red, n_blue)`."""
        return uav_names(self.n_red, self.n_blue)

    @property
    def teams(self) -> tuple[int, ...]:
        """TEAM_RED / TEAM_BLUE for each UAV in arena order."""
        return (TEAM_RED,) * self.n_red + (TEAM_BLUE,) * self.n_blue

    @property
    def obs_dim(self) -> int:
        """Length of a local observation: 2*(n_red+n_blue) + 2 (14 for 3v3, docs/arena-spec.md §4)."""
        return 2 * self.n_agents + 2

    @property
    def turn_step(self) -> float:
        """Yaw change of one TURN action in rad (docs/arena-spec.md §12.1)."""
        return self.omega_max * self.dt if self.omega_mode == "rate" else self.omega_max

    @property
    def boundary_limit(self) -> float:
        """Boundary penalty threshold on max(|x|,|y|): s_safe * half_size."""
        return self.s_safe * self.half_size

    @property
    def reward_weights(self) -> tuple[float, ...]:
        """Weights of the REWARD_TERMS, in that order: reward = terms @ reward_weights."""
        return (
            self.reward_base,
            self.reward_chase_gain,
            self.reward_align_gain,
            self.reward_boundary,
            self.reward_formation,
            self.reward_hit,
            self.reward_victim,
            self.reward_miss,
            self.reward_cooldown_fire,
        )

    # ------------------------------------------------------------------ (de)serialisation
    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> ArenaParams:
        """Build from a mapping (YAML, ROS parameters); unknown keys or bad values raise ValueError."""
        if not isinstance(values, Mapping):
            raise ValueError(f"ArenaParams.from_dict expects a mapping, got {type(values).__name__}")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(str(k) for k in values if k not in known)
        if unknown:
            raise ValueError(f"unknown ArenaParams field(s): {', '.join(unknown)}")
        return cls(**dict(values))

    def to_dict(self) -> dict[str, Any]:
        """Plain dict of every field (round-trips through from_dict)."""
        return dataclasses.asdict(self)

    def replace(self, **changes: Any) -> ArenaParams:
        """A copy with some fields changed (validated)."""
        return ArenaParams.from_dict({**self.to_dict(), **changes})

    # ------------------------------------------------------------------ validation
    def _validate(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name in _INT_FIELDS:
                if isinstance(value, bool) or not isinstance(value, int):
                    raise ValueError(f"ArenaParams.{f.name} must be an int, got {value!r}")
            elif f.name in _STR_FIELDS:
                if value not in _STR_FIELDS[f.name]:
                    raise ValueError(
                        f"ArenaParams.{f.name} must be one of {_STR_FIELDS[f.name]}, got {value!r}"
                    )
            else:
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise ValueError(f"ArenaParams.{f.name} must be a number, got {value!r}")
                if not math.isfinite(value):
                    raise ValueError(f"ArenaParams.{f.name} must be finite, got {value!r}")
                # Normalise ints to float so that equal params compare and hash equal.
                object.__setattr__(self, f.name, float(value))

        def need(ok: bool, name: str, what: str) -> None:
            if not ok:
                raise ValueError(f"ArenaParams.{name} {what}, got {getattr(self, name)!r}")

        need(self.half_size > 0, "half_size", "must be > 0")
        need(self.dt > 0, "dt", "must be > 0")
        need(self.t_max >= 1, "t_max", "must be >= 1")
        need(self.v_min >= 0, "v_min", "must be >= 0")
        need(self.v_max >= self.v_min, "v_max", "must be >= v_min")
        need(self.omega_max >= 0, "omega_max", "must be >= 0")
        need(self.a_max >= 0, "a_max", "must be >= 0")
        need(self.r_hit >= 0, "r_hit", "must be >= 0")
        need(-1.0 <= self.c_min <= 1.0, "c_min", "must be in [-1, 1]")
        need(0 < self.s_safe <= 1.0, "s_safe", "must be in (0, 1]")
        need(self.d_team >= 0, "d_team", "must be >= 0")
        need(self.t_cool >= 0, "t_cool", "must be >= 0")
        need(self.n_red >= 1, "n_red", "must be >= 1")
        need(self.n_blue >= 1, "n_blue", "must be >= 1")
        need(self.draw_tol >= 0, "draw_tol", "must be >= 0")
        need(0 <= self.spawn_x_near <= self.spawn_x_far, "spawn_x_near", "must be in [0, spawn_x_far]")
        need(self.spawn_x_far <= self.half_size, "spawn_x_far", "must be <= half_size")
        need(self.spawn_y_span >= 0, "spawn_y_span", "must be >= 0")
        need(self.spawn_y_jitter >= 0, "spawn_y_jitter", "must be >= 0")
        need(
            self.spawn_y_span + self.spawn_y_jitter <= self.half_size,
            "spawn_y_span",
            "plus spawn_y_jitter must be <= half_size",
        )
        need(self.spawn_yaw_jitter >= 0, "spawn_yaw_jitter", "must be >= 0")
        need(self.v_min <= self.spawn_speed <= self.v_max, "spawn_speed", "must be in [v_min, v_max]")
