"""ArenaParams: the paper's defaults, derived values and validation (docs/arena-spec.md §2, §12)."""

from __future__ import annotations

import dataclasses
import math

import pytest

from uav_duel_sim.core.observation import obs_dim
from uav_duel_sim.core.params import N_ACTIONS, REWARD_TERMS, Action, ArenaParams, uav_names


def test_defaults_are_the_papers() -> None:
    p = ArenaParams()
    # §1.1-1.2
    assert (p.half_size, p.dt, p.t_max) == (1.0, 0.1, 100)
    assert (p.v_min, p.v_max, p.omega_max, p.a_max) == (0.0, 1.0, 2.0, 0.2)
    assert (p.r_hit, p.c_min, p.s_safe, p.d_team, p.t_cool) == (0.15, 0.75, 0.92, 0.25, 5)
    assert (p.n_red, p.n_blue) == (3, 3)
    # Table 1
    assert p.reward_weights == (-0.003, 0.015, 0.008, -0.012, -0.012, 10.0, -10.0, -0.12, -0.012)
    assert p.reward_cooldown_fire == pytest.approx(0.1 * p.reward_miss)
    assert len(REWARD_TERMS) == len(p.reward_weights)


def test_derived_values() -> None:
    p = ArenaParams()
    assert p.n_agents == 6 and p.obs_dim == 14 and obs_dim(p) == 14
    assert p.turn_step == pytest.approx(0.2)
    assert ArenaParams(omega_mode="per_step").turn_step == 2.0
    assert p.boundary_limit == pytest.approx(0.92)
    assert ArenaParams(half_size=2.0).boundary_limit == pytest.approx(1.84)
    assert ArenaParams(n_red=5, n_blue=5).obs_dim == 22
    assert p.teams == (0, 0, 0, 1, 1, 1)


def test_actions_and_names() -> None:
    assert N_ACTIONS == 6
    assert [int(a) for a in Action] == [0, 1, 2, 3, 4, 5]
    assert Action.FIRE == 5 and Action.HOLD == 0
    assert uav_names(3, 3) == ["adv1", "adv2", "adv3", "agt1", "agt2", "agt3"]
    assert uav_names(2, 1) == ["adv1", "adv2", "agt1"]
    assert ArenaParams(n_red=5, n_blue=5).names[-1] == "agt5"
    with pytest.raises(ValueError, match="n_red"):
        uav_names(0, 3)


def test_round_trip_and_replace() -> None:
    p = ArenaParams(n_red=5, n_blue=5, reward_hit=3.0, omega_mode="per_step")
    assert ArenaParams.from_dict(p.to_dict()) == p
    q = p.replace(t_max=7)
    assert q.t_max == 7 and p.t_max == 100
    assert ArenaParams(dt=1) == ArenaParams(dt=1.0)  # ints normalised to float


def test_frozen() -> None:
    p = ArenaParams()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.dt = 0.2  # type: ignore[misc]


def test_unknown_key_is_named() -> None:
    with pytest.raises(ValueError, match="r_hitt"):
        ArenaParams.from_dict({"r_hitt": 0.1})
    with pytest.raises(ValueError, match="mapping"):
        ArenaParams.from_dict([("dt", 0.1)])  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("dt", 0.0),
        ("dt", -0.1),
        ("dt", math.nan),
        ("dt", "0.1"),
        ("half_size", 0),
        ("t_max", 0),
        ("t_max", 10.5),
        ("t_max", True),
        ("n_red", 0),
        ("n_blue", 2.0),
        ("v_min", -0.1),
        ("v_max", -1.0),
        ("c_min", 1.5),
        ("s_safe", 0.0),
        ("s_safe", 1.2),
        ("t_cool", -1),
        ("r_hit", -0.1),
        ("omega_mode", "degrees"),
        ("fire_timing", "sometimes"),
        ("cooldown_starts_on", "miss"),
        ("reward_hit", math.inf),
        ("reward_base", None),
        ("draw_tol", -1e-9),
        ("spawn_speed", 2.0),
        ("spawn_x_far", 1.5),
        ("spawn_x_near", 0.9),
        ("spawn_y_span", 0.99),
    ],
)
def test_bad_value_names_the_field(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        ArenaParams.from_dict({field: value})
    with pytest.raises(ValueError, match=field):
        ArenaParams(**{field: value})  # type: ignore[arg-type]
