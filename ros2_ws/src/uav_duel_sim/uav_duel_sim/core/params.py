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


def _field(
    default: float | str,
    description: str,
    *,
    range: tuple[float | None, float | None] | None = None,
    choices: tuple[str, ...] = (),
) -> Any:
    """A field with its description and its range (inclusive, None: unbounded) or choices as metadata.

    The metadata is the one definition: `_validate` checks the range and the choices, and the nodes
    declare each field as a ROS parameter with that description and range (uav_duel_sim.node_params).
    """
    meta: dict[str, Any] = {"description": description}
    if range is not None:
        meta["range"] = range
    if choices:
        meta["choices"] = choices
    return dataclasses.field(default=default, metadata=meta)


@dataclasses.dataclass(frozen=True)
class ArenaParams:
    """Arena constants; defaults are the paper's (docs/arena-spec.md §2, §7, §12).

    Construct directly with keywords or from a mapping with `from_dict`; both validate every field and
    raise ValueError naming the field. Frozen so that one params object can be shared by the arena,
    the pilots and the observation function without anybody changing it underneath.
    """

    # --- domain and time (paper §1.1-1.2) ---
    half_size: float = _field(1.0, "S: the domain is [-S, S]^2", range=(0.0, None))
    dt: float = _field(0.1, "Δt, seconds per step", range=(0.0, None))
    t_max: int = _field(100, "steps per episode", range=(1, None))
    # --- dynamics (paper §1.2-1.3) ---
    v_min: float = _field(0.0, "minimum speed", range=(0.0, None))
    v_max: float = _field(1.0, "maximum speed")
    omega_max: float = _field(
        2.0,
        'rad/s when omega_mode == "rate" (turn per step = omega_max*dt), else rad/step',
        range=(0.0, None),
    )
    a_max: float = _field(0.2, "speed change per step", range=(0.0, None))
    # --- firing and geometry (paper §1.2, §1.4) ---
    r_hit: float = _field(0.15, "hit distance threshold", range=(0.0, None))
    c_min: float = _field(0.75, "alignment threshold for a valid shot", range=(-1.0, 1.0))
    s_safe: float = _field(
        0.92, "boundary safety factor: penalty when max(|x|,|y|) > s_safe * half_size", range=(0.0, 1.0)
    )
    d_team: float = _field(0.25, "formation penalty when a teammate is closer than this", range=(0.0, None))
    t_cool: int = _field(5, "steps after a shot during which FIRE is refused", range=(0, None))
    # --- team sizes ---
    n_red: int = _field(3, "red team size (adv1..advN)", range=(1, None))
    n_blue: int = _field(3, "blue team size (agt1..agtM)", range=(1, None))
    # --- rewards (paper Table 1) ---
    reward_base: float = _field(-0.003, "reward of every step")
    reward_chase_gain: float = _field(0.015, "times dmin(t-1) - dmin(t)")
    reward_align_gain: float = _field(0.008, "times a_i(t)")
    reward_boundary: float = _field(-0.012, "per step outside s_safe * half_size")
    reward_formation: float = _field(-0.012, "per step with a teammate closer than d_team")
    reward_hit: float = _field(10.0, "to the shooter, per hit")
    reward_victim: float = _field(-10.0, "to the victim, per hit received")
    reward_miss: float = _field(-0.12, "a shot taken (FIRE while ready) that hits nobody")
    reward_cooldown_fire: float = _field(-0.012, "FIRE pressed while cooling: 0.1 x reward_miss in the paper")
    # --- choices where the paper is silent (docs/arena-spec.md §12) ---
    omega_mode: str = _field(
        "rate", '"rate": turn step = omega_max*dt (0.2 rad); "per_step": omega_max rad', choices=OMEGA_MODES
    )
    fire_timing: str = _field(
        "after_move", 'judge shots on the state after the move ("before_move": before)', choices=FIRE_TIMINGS
    )
    cooldown_starts_on: str = _field(
        "shot", 'cooldown starts on every shot taken ("hit": only on a hit)', choices=COOLDOWN_STARTS
    )
    draw_tol: float = _field(
        1e-9, "|R_red - R_blue| <= draw_tol is a draw (0 = the paper's strict comparison)", range=(0.0, None)
    )
    # spawn (docs/arena-spec.md §9): red at x in [-far, -near], blue mirrored at x in [near, far]
    spawn_x_near: float = _field(
        0.5, "red spawns at x in [-spawn_x_far, -spawn_x_near], blue mirrored", range=(0.0, None)
    )
    spawn_x_far: float = _field(0.85, "blue spawns at x <= spawn_x_far, red mirrored (at most half_size)")
    spawn_y_span: float = _field(
        0.7, "a team's UAVs sit at y evenly spaced in [-span, span]", range=(0.0, None)
    )
    spawn_y_jitter: float = _field(0.05, "plus uniform noise in [-jitter, jitter]", range=(0.0, None))
    spawn_yaw_jitter: float = _field(
        0.3, "rad, around facing the other side (red 0, blue pi)", range=(0.0, None)
    )
    spawn_speed: float = _field(0.5, "speed at spawn")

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
            choices = f.metadata.get("choices")
            if f.type == "int":
                if isinstance(value, bool) or not isinstance(value, int):
                    raise ValueError(f"ArenaParams.{f.name} must be an int, got {value!r}")
            elif choices:
                if value not in choices:
                    raise ValueError(f"ArenaParams.{f.name} must be one of {choices}, got {value!r}")
            else:
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise ValueError(f"ArenaParams.{f.name} must be a number, got {value!r}")
                if not math.isfinite(value):
                    raise ValueError(f"ArenaParams.{f.name} must be finite, got {value!r}")
                # Normalise ints to float so that equal params compare and hash equal.
                object.__setattr__(self, f.name, float(value))
            lo, hi = f.metadata.get("range", (None, None))
            if (lo is not None and value < lo) or (hi is not None and value > hi):
                what = (
                    f"must be >= {lo:g}"
                    if hi is None
                    else f"must be <= {hi:g}"
                    if lo is None
                    else f"must be in [{lo:g}, {hi:g}]"
                )
                raise ValueError(f"ArenaParams.{f.name} {what}, got {value!r}")

        def need(ok: bool, name: str, what: str) -> None:
            if not ok:
                raise ValueError(f"ArenaParams.{name} {what}, got {getattr(self, name)!r}")

        need(self.half_size > 0, "half_size", "must be > 0")
        need(self.dt > 0, "dt", "must be > 0")
        need(self.v_max >= self.v_min, "v_max", "must be >= v_min")
        need(self.s_safe > 0, "s_safe", "must be in (0, 1]")
        need(0 <= self.spawn_x_near <= self.spawn_x_far, "spawn_x_near", "must be in [0, spawn_x_far]")
        need(self.spawn_x_far <= self.half_size, "spawn_x_far", "must be <= half_size")
        need(
            self.spawn_y_span + self.spawn_y_jitter <= self.half_size,
            "spawn_y_span",
            "plus spawn_y_jitter must be <= half_size",
        )
        need(self.v_min <= self.spawn_speed <= self.v_max, "spawn_speed", "must be in [v_min, v_max]")
