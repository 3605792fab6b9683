"""The fixed pilots on the local observation (docs/arena-spec.md §10)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uav_duel_sim.core.arena import BatchArena
from uav_duel_sim.core.observation import local_observations
from uav_duel_sim.core.params import WIN_BLUE, Action, ArenaParams
from uav_duel_sim.core.pilots import PILOTS

H, L, R, ACC, DEC, FIRE = (int(a) for a in Action)


def obs_of(pos, yaw, speed=0.5, n_red=3):  # type: ignore[no-untyped-def]
    pos = np.asarray(pos, dtype=float)
    return local_observations(pos, np.asarray(yaw, dtype=float), np.full(len(pos), speed), n_red)


FAR = [[-0.5, -0.7], [-0.5, 0.0], [-0.5, 0.7], [0.5, -0.7], [0.5, 0.0], [0.5, 0.7]]


def test_idle_always_holds() -> None:
    obs = BatchArena(n_envs=4, seed=0).reset()
    act = PILOTS["idle"](obs, np.random.default_rng(0))
    assert act.shape == (4, 6) and act.dtype == np.int64 and not act.any()


def test_random_is_uniform_and_never_fires_while_cooling() -> None:
    obs = np.zeros((20000, 14), dtype=np.float32)
    cool = np.where(np.arange(20000) % 2 == 0, 0, 3)
    act = PILOTS["random"](obs, np.random.default_rng(1), cooldown=cool)
    ready, cooling = act[cool == 0], act[cool > 0]
    assert not np.any(cooling == FIRE)
    np.testing.assert_allclose(np.bincount(ready, minlength=6) / ready.size, 1 / 6, atol=0.015)
    np.testing.assert_allclose(np.bincount(cooling, minlength=6)[:5] / cooling.size, 1 / 5, atol=0.015)
    again = PILOTS["random"](obs, np.random.default_rng(1), cooldown=cool)
    np.testing.assert_array_equal(act, again)  # reproducible from the generator
    assert np.any(PILOTS["random"](obs, np.random.default_rng(2)) == FIRE)  # no cooldown given: ready


def test_scripted_turns_toward_the_nearest_enemy() -> None:
    # adv1 heads +x and its nearest enemy agt1 is above-right: turn left (counter-clockwise).
    # adv3's nearest, agt3, is below-right: turn right. adv2's nearest, agt2, is dead ahead: hold.
    pos = [[-0.5, -0.6], [0.2, 0.0], [-0.5, 0.6], [-0.2, -0.3], [0.5, 0.0], [-0.2, 0.3]]
    yaw = [0.0, 0.0, 0.0, math.pi, math.pi, math.pi]
    act = PILOTS["scripted"](obs_of(pos, yaw), None)
    assert act[:3].tolist() == [L, H, R]
    # agt1 heads -x and its nearest red, adv1, is down-left (bearing 225 deg): counter-clockwise.
    assert act[3] == L
    # A small bearing error (below half a turn step) is not corrected.
    assert PILOTS["scripted"](obs_of(pos, [0.05, 0.09, 0.0, *yaw[3:]]), None)[1] == H


def test_scripted_fires_only_in_range_aligned_and_ready() -> None:
    pos = [[-0.1, 0.0], [-0.5, -0.7], [-0.5, 0.7], [0.0, 0.0], [0.6, -0.7], [0.6, 0.7]]
    yaw = [0.0, 0.0, 0.0, math.pi, math.pi, math.pi]
    o = obs_of(pos, yaw)
    act = PILOTS["scripted"](o, None)
    assert act[0] == FIRE and act[3] == FIRE
    cooling = PILOTS["scripted"](o, None, cooldown=[2, 0, 0, 0, 0, 0])
    assert cooling[0] != FIRE and cooling[3] == FIRE
    far = obs_of([[-0.3, 0.0], *pos[1:3], [0.0, 0.0], *pos[4:]], yaw)
    assert PILOTS["scripted"](far, None)[0] != FIRE
    off = obs_of(pos, [math.radians(50), *yaw[1:]])  # cos 50deg = 0.64 < c_min
    assert PILOTS["scripted"](off, None)[0] == R


def test_scripted_shots_count_in_the_arena() -> None:
    """With fire_timing="before_move" the arena judges shots on the state the pilot saw: every
    scripted FIRE taken when ready must hit (up to float32 rounding of the observation)."""
    p = ArenaParams(fire_timing="before_move")
    arena = BatchArena(p, n_envs=64, seed=5)
    obs = arena.reset()
    rng = np.random.default_rng(0)
    shots = 0
    for _ in range(100):
        act = PILOTS["scripted"](obs, rng, p, cooldown=arena.cooldown)
        res = arena.step(act)
        obs = res.obs
        shots += res.info["shot"].sum()
        assert res.info["hits"].sum() == res.info["shot"].sum()
    assert shots > 20


def test_scripted_beats_random() -> None:
    """The scripted pilot is a real opponent: as blue it beats the paper's random red team."""
    arena = BatchArena(ArenaParams(), n_envs=128, seed=2)
    obs = arena.reset()
    rng = np.random.default_rng(3)
    teams = np.asarray(arena.params.teams)
    for _ in range(100):
        cool = arena.state.cooldown
        act = np.where(
            teams == 0, PILOTS["random"](obs, rng, cooldown=cool), PILOTS["scripted"](obs, rng, cooldown=cool)
        )
        obs = arena.step(act).obs
    assert np.mean(arena.winner() == WIN_BLUE) > 0.8


@pytest.mark.parametrize("name", ["scripted", "flee", "circle", "turret", "evader"])
def test_unequal_teams_need_team(name: str) -> None:
    p = ArenaParams(n_red=2, n_blue=3)
    arena = BatchArena(p, n_envs=3, seed=0)
    obs = arena.reset()
    with pytest.raises(ValueError, match="team"):
        PILOTS[name](obs, None, p)
    act = PILOTS[name](obs, None, p, team=np.asarray(p.teams))
    assert act.shape == (3, 5)
    # Row by row with a scalar team gives the same answer.
    for i, t in enumerate(p.teams):
        np.testing.assert_array_equal(PILOTS[name](obs[:, i], None, p, team=t), act[:, i])


def test_bad_obs_shape() -> None:
    with pytest.raises(ValueError, match="14"):
        PILOTS["random"](np.zeros((3, 13)), np.random.default_rng(0))
    with pytest.raises(ValueError, match="22"):
        PILOTS["idle"](np.zeros((3, 14)), None, ArenaParams(n_red=5, n_blue=5))


def test_pilots_take_a_single_observation() -> None:
    # An agent node flies a pilot on its own 1-D observation: the result is a 0-d action.
    obs = BatchArena(n_envs=1, seed=3).reset()[0]  # (A, obs_dim)
    for name, pilot in PILOTS.items():
        batched = pilot(obs, np.random.default_rng(0))
        # One generator for the rows in order: the random pilot's draws are then the batched call's.
        rng = np.random.default_rng(0)
        single = [pilot(obs[i], rng) for i in range(len(obs))]
        assert all(np.ndim(a) == 0 for a in single), name
        assert [int(a) for a in single] == batched.tolist(), name
    assert len(set(PILOTS["random"](np.repeat(obs[:1], 60, 0), np.random.default_rng(1)).tolist())) == 6


# --- the panel's pilots of other styles (flee, circle, turret, evader) on hand-made states -------------------
# adv1 at the centre heading +x; its nearest enemy agt1 is placed by each test; the others are far away.
def centre_obs(enemy, yaw=0.0, speed=0.5, me=(0.0, 0.0)):  # type: ignore[no-untyped-def]
    pos = [list(me), [-0.8, -0.8], [-0.8, 0.8], list(enemy), [0.8, 0.8], [0.8, -0.8]]
    return obs_of(pos, [yaw, 0.0, 0.0, math.pi, math.pi, math.pi], speed)[0]


def test_flee_turns_away_then_runs_at_full_speed() -> None:
    flee = PILOTS["flee"]
    assert flee(centre_obs([0.3, 0.2]), None) == R  # enemy ahead-left: turn right, away from it
    assert flee(centre_obs([0.3, -0.2]), None) == L  # ahead-right: turn left
    assert flee(centre_obs([-0.3, 0.0], speed=0.5), None) == ACC  # dead behind: accelerate ...
    assert flee(centre_obs([-0.3, 0.0], speed=1.0), None) == H  # ... up to v_max, then hold
    # On the course away from an enemy up-left (bearing -33.7 deg): at the centre it runs straight on ...
    course = math.atan2(-0.3, 0.45)
    assert flee(centre_obs([-0.45, 0.3], yaw=course), None) == ACC
    # ... near the east wall the same geometry would run into the wall: it turns back inward (to the right).
    assert flee(centre_obs([0.5, 0.3], me=(0.95, 0.0), yaw=course), None) == R
    # A shot that counts is taken: the enemy 0.1 ahead.
    assert flee(centre_obs([0.1, 0.0]), None) == FIRE
    assert flee(centre_obs([0.1, 0.0]), None, cooldown=2) != FIRE


def test_circle_keeps_its_turn_at_half_speed() -> None:
    circle = PILOTS["circle"]
    for enemy in ([0.5, 0.5], [-0.5, 0.0], [0.0, -0.5]):
        for yaw in (0.0, 2.0, -2.5):
            assert circle(centre_obs(enemy, yaw=yaw, speed=0.5), None) == L
    assert circle(centre_obs([0.5, 0.5], speed=0.8), None) == DEC
    assert circle(centre_obs([0.5, 0.5], speed=0.2), None) == ACC
    assert circle(centre_obs([0.5, 0.5], speed=0.59), None) == L  # within half a speed step a_max of 0.5
    assert circle(centre_obs([0.1, 0.0]), None) == FIRE
    # Flown in the arena it stays on one circle: every UAV turns left at every step after the speed is set.
    arena = BatchArena(ArenaParams(spawn_speed=0.5), n_envs=2, seed=1)
    obs = arena.reset()
    for _ in range(30):
        act = circle(obs, None, cooldown=np.full(obs.shape[:2], 5))  # never ready: no FIRE
        assert (act == L).all()
        obs = arena.step(act).obs


def test_turret_flies_to_its_corner_then_faces_the_enemy() -> None:
    turret = PILOTS["turret"]
    # At (0.3, 0.2) heading +x the nearest corner (1, 1) is up-left: turn left, whatever the enemy does.
    assert turret(centre_obs([0.6, -0.1], me=(0.3, 0.2)), None) == L
    # Heading -y from (0.3, -0.2) the nearest corner (1, -1) is to the left (bearing -45 deg vs -90 deg).
    assert turret(centre_obs([0.6, 0.5], me=(0.3, -0.2), yaw=-math.pi / 2), None) == L
    # Heading straight at its corner: hold.
    assert turret(centre_obs([0.0, -0.5], me=(0.5, 0.5), yaw=math.pi / 4), None) == H
    # In the corner (|x|, |y| >= 0.9) it turns toward the nearest enemy instead: enemy to its right.
    assert turret(centre_obs([0.6, 0.95], me=(0.98, 0.98), yaw=math.pi / 2), None) == L
    assert turret(centre_obs([0.95, 0.6], me=(0.98, 0.98), yaw=math.pi), None) == L
    assert turret(centre_obs([0.95, 0.6], me=(0.98, 0.98), yaw=0.0), None) == R
    assert turret(centre_obs([0.9, 0.95], me=(0.98, 0.98), yaw=math.pi), None) == FIRE


def test_evader_hunts_ahead_and_breaks_away_from_behind() -> None:
    evader, scripted = PILOTS["evader"], PILOTS["scripted"]
    ahead = centre_obs([0.3, 0.2])
    assert evader(ahead, None) == scripted(ahead, None) == L  # ahead-left: pursue (turn toward)
    close_behind = centre_obs([-0.2, 0.1])  # within 3 r_hit, behind-left: break away to the right
    assert evader(close_behind, None) == R and scripted(close_behind, None) == L
    far_behind = centre_obs([-0.7, 0.1])  # behind but far: turn to hunt it
    assert evader(far_behind, None) == scripted(far_behind, None) == L
    assert evader(centre_obs([-0.2, 0.0], speed=0.5), None) == ACC  # dead behind and close: run
    assert evader(centre_obs([0.1, 0.0]), None) == FIRE
