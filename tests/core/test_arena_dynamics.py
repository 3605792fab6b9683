"""Dynamics with hard clipping and the action mapping (docs/arena-spec.md §2, §3)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from arena_reference import single_arena, step1

from uav_duel_sim.core.params import Action, ArenaParams

H, L, R, ACC, DEC, FIRE = (int(a) for a in Action)
# A quiet layout: teams facing each other, no one near a wall or a teammate.
POS = [[-0.5, -0.6], [-0.5, 0.0], [-0.5, 0.6], [0.5, -0.6], [0.5, 0.0], [0.5, 0.6]]
YAW = [0.0, 0.0, 0.0, math.pi, math.pi, math.pi]


def test_hold_moves_along_heading() -> None:
    yaw = [0.3, -1.0, 2.0, 3.0, 0.5, -2.5]
    speed = [0.5, 1.0, 0.0, 0.2, 0.7, 0.3]
    arena = single_arena(POS, yaw, speed)
    step1(arena, [H] * 6)
    st = arena.state
    for i in range(6):
        expect = [
            POS[i][0] + speed[i] * math.cos(yaw[i]) * 0.1,
            POS[i][1] + speed[i] * math.sin(yaw[i]) * 0.1,
        ]
        np.testing.assert_allclose(st.pos[0, i], expect, atol=1e-15)
    np.testing.assert_allclose(st.speed[0], speed)
    np.testing.assert_allclose(st.yaw[0], yaw, atol=1e-15)


def test_turns_are_omega_times_dt_and_move_uses_old_heading() -> None:
    arena = single_arena(POS, YAW, 0.5)
    step1(arena, [L, R, H, L, R, H])
    st = arena.state
    # The position of this step used psi(t) = 0 (red) / pi (blue), before the turn.
    np.testing.assert_allclose(st.pos[0, 0], [-0.45, -0.6], atol=1e-15)
    np.testing.assert_allclose(st.pos[0, 3], [0.45, -0.6], atol=1e-15)
    np.testing.assert_allclose(st.yaw[0, :3], [0.2, -0.2, 0.0], atol=1e-15)
    np.testing.assert_allclose(st.yaw[0, 3:], [-math.pi + 0.2, math.pi - 0.2, -math.pi], atol=1e-15)
    # The next step moves along the new heading.
    step1(arena, [H] * 6)
    np.testing.assert_allclose(
        arena.state.pos[0, 0], [-0.45 + 0.05 * math.cos(0.2), -0.6 + 0.05 * math.sin(0.2)], atol=1e-15
    )


def test_per_step_omega_mode() -> None:
    arena = single_arena(POS, YAW, 0.5, params=ArenaParams(omega_mode="per_step"))
    step1(arena, [L, R, H, H, H, H])
    np.testing.assert_allclose(arena.state.yaw[0, :2], [2.0, -2.0], atol=1e-15)


def test_accelerate_decelerate_and_speed_clipping() -> None:
    arena = single_arena(POS, YAW, [0.5, 0.5, 0.95, 0.1, 0.0, 1.0])
    step1(arena, [ACC, DEC, ACC, DEC, DEC, ACC])
    st = arena.state
    np.testing.assert_allclose(st.speed[0], [0.7, 0.3, 1.0, 0.0, 0.0, 1.0], atol=1e-15)
    # The move used v(t), not v(t+1).
    np.testing.assert_allclose(st.pos[0, 0], [-0.45, -0.6], atol=1e-15)
    np.testing.assert_allclose(st.pos[0, 3], [0.49, -0.6], atol=1e-15)
    np.testing.assert_allclose(st.pos[0, 4], [0.5, 0.0], atol=1e-15)


def test_positions_clip_at_the_walls_and_stay() -> None:
    pos = [[0.98, 0.0], [-0.99, 0.5], [-0.5, 0.97], [0.5, -0.6], [0.5, 0.0], [0.5, 0.6]]
    yaw = [0.0, math.pi, math.pi / 4, math.pi, math.pi, math.pi]
    arena = single_arena(pos, yaw, [1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
    step1(arena, [H] * 6)
    st = arena.state
    assert st.pos[0, 0, 0] == 1.0 and st.pos[0, 0, 1] == 0.0
    assert st.pos[0, 1, 0] == -1.0
    assert st.pos[0, 2, 1] == 1.0
    np.testing.assert_allclose(st.pos[0, 2, 0], -0.5 + 0.1 * math.cos(math.pi / 4), atol=1e-15)
    step1(arena, [H] * 6)
    st = arena.state
    assert st.pos[0, 0, 0] == 1.0 and st.pos[0, 1, 0] == -1.0 and st.pos[0, 2, 1] == 1.0
    assert st.speed[0, 0] == 1.0  # clipping the position does not touch the speed


def test_yaw_wraps_to_minus_pi_pi() -> None:
    arena = single_arena(POS, [math.pi - 0.1, -math.pi + 0.1, 0.0, 0.0, 0.0, 0.0], 0.0)
    step1(arena, [L, R, H, H, H, H])
    np.testing.assert_allclose(arena.state.yaw[0, :2], [-math.pi + 0.1, math.pi - 0.1], atol=1e-12)


def test_carried_cos_sin_stay_exact_over_an_episode() -> None:
    """The core rotates cos/sin by the turn instead of recomputing them: check the drift."""
    rng = np.random.default_rng(5)
    arena = single_arena(POS, YAW, 0.5)
    for _ in range(100):
        step1(arena, rng.choice([L, R], size=6).tolist())
    st = arena.state
    drift = np.max(np.abs(arena._engines[0]._cs3[:2] - np.stack([np.cos(st.yaw.T), np.sin(st.yaw.T)])))
    assert drift < 1e-13


def test_unknown_fields_keep_values() -> None:
    arena = single_arena(POS, YAW, 0.5)
    arena.set_state(speed=np.full((1, 6), 0.25))
    st = arena.state
    np.testing.assert_array_equal(st.pos[0], POS)
    np.testing.assert_array_equal(st.speed[0], 0.25)


@pytest.mark.parametrize("timing", ["after_move", "before_move"])
def test_hit_uav_stays_in_play(timing: str) -> None:
    """A victim is not removed: it keeps flying and can shoot back the next step."""
    pos = [[-0.1, 0.0], [-0.5, -0.7], [-0.5, 0.7], [0.0, 0.0], [0.6, -0.7], [0.6, 0.7]]
    yaw = [0.0, 0.0, 0.0, math.pi, math.pi, math.pi]
    arena = single_arena(pos, yaw, 0.0, params=ArenaParams(fire_timing=timing))
    r1 = step1(arena, [FIRE, H, H, H, H, H])
    assert r1.info["hits"][0, 0] and r1.info["times_hit"][0, 3] == 1
    np.testing.assert_array_equal(arena.state.pos[0], pos)
    r2 = step1(arena, [H, H, H, FIRE, H, H])
    assert r2.info["hits"][0, 3] and r2.info["times_hit"][0, 0] == 1
