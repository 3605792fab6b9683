"""Every row of Table 1 on hand-computed cases, firing and cooldown (docs/arena-spec.md §5-§7)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from arena_reference import single_arena, step1

from uav_duel_sim.core.params import REWARD_TERMS, Action, ArenaParams

H, L, R, ACC, DEC, FIRE = (int(a) for a in Action)
T = {name: k for k, name in enumerate(REWARD_TERMS)}
BASE, ALIGN, CHASE = -0.003, 0.008, 0.015
# Quiet layout: red i faces blue i at distance 1.0, nobody near a wall or a teammate.
POS = [[-0.5, -0.6], [-0.5, 0.0], [-0.5, 0.6], [0.5, -0.6], [0.5, 0.0], [0.5, 0.6]]
YAW = [0.0, 0.0, 0.0, math.pi, math.pi, math.pi]
# Duel layout: red0 just behind blue0 (0.1 away, dead ahead), everybody else far away.
DUEL = [[-0.1, 0.0], [-0.5, -0.7], [-0.5, 0.7], [0.0, 0.0], [0.6, -0.7], [0.6, 0.7]]


def rewards(arena, actions):  # type: ignore[no-untyped-def]
    res = step1(arena, actions)
    np.testing.assert_allclose(
        res.rewards[0], res.info["terms"][0] @ np.array(arena.params.reward_weights), rtol=1e-6
    )
    return res.rewards[0].astype(np.float64), res


def test_base_and_alignment() -> None:
    r, res = rewards(single_arena(POS, YAW, 0.0), [H] * 6)
    np.testing.assert_allclose(r, BASE + ALIGN * 1.0, atol=1e-7)
    np.testing.assert_allclose(res.info["alignment"][0], 1.0, atol=1e-12)
    np.testing.assert_allclose(res.info["dmin"][0], 1.0, atol=1e-12)
    yaw = [math.pi / 2, math.pi / 3, math.pi, math.pi, -math.pi / 2, math.pi]
    r, res = rewards(single_arena(POS, yaw, 0.0), [H] * 6)
    np.testing.assert_allclose(res.info["alignment"][0], [0.0, 0.5, -1.0, 1.0, 0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(
        r, [BASE, BASE + ALIGN * 0.5, BASE - ALIGN, BASE + ALIGN, BASE, BASE + ALIGN], atol=1e-7
    )


def test_chase_reward_both_ways() -> None:
    speed = [0.5, 0, 0, 0, 0, 0]
    r, res = rewards(single_arena(POS, YAW, speed), [H] * 6)  # red0 closes 0.05 on blue0
    chase = CHASE * 0.05
    np.testing.assert_allclose(
        r, [BASE + ALIGN + chase, 0.005, 0.005, BASE + ALIGN + chase, 0.005, 0.005], atol=1e-7
    )
    np.testing.assert_allclose(res.info["terms"][0, :, T["chase"]], [0.05, 0, 0, 0.05, 0, 0], atol=1e-12)
    yaw = [math.pi, *YAW[1:]]  # red0 flies away, facing away
    r, _ = rewards(single_arena(POS, yaw, speed), [H] * 6)
    np.testing.assert_allclose(r[[0, 3]], [BASE - chase - ALIGN, BASE - chase + ALIGN], atol=1e-7)


def test_chase_reference_is_the_state_before_the_step() -> None:
    """dmin(t-1) of the first step after reset/set_state is the spawned/set state's dmin."""
    arena = single_arena(POS, YAW, 0.5)
    res = step1(arena, [H] * 6)
    np.testing.assert_allclose(res.info["terms"][0, :, T["chase"]], 0.1, atol=1e-12)  # both close 0.05
    arena.set_state(pos=np.asarray(POS)[None])
    res = step1(arena, [H] * 6)
    np.testing.assert_allclose(res.info["terms"][0, :, T["chase"]], 0.1, atol=1e-12)


def test_boundary_penalty() -> None:
    pos = [[-0.5, -0.6], [-0.5, 0.92], [-0.93, 0.6], [0.5, -0.6], [0.5, -0.95], [0.5, 0.6]]
    r, res = rewards(single_arena(pos, YAW, 0.0), [H] * 6)
    np.testing.assert_array_equal(res.info["terms"][0, :, T["boundary"]], [0, 0, 1, 0, 1, 0])
    np.testing.assert_allclose(r[2], BASE + ALIGN - 0.012, atol=1e-7)  # red2 still faces blue2 dead ahead
    wide = ArenaParams(half_size=2.0)  # the threshold scales with S: 0.92 * 2
    _, res = rewards(single_arena([[x * 2, y * 2] for x, y in pos], YAW, 0.0, params=wide), [H] * 6)
    np.testing.assert_array_equal(res.info["terms"][0, :, T["boundary"]], [0, 0, 1, 0, 1, 0])


def test_formation_penalty() -> None:
    pos = [[-0.5, -0.6], [-0.5, 0.0], [-0.5, 0.2], [0.5, -0.6], [0.5, 0.0], [0.5, 0.25]]
    r, res = rewards(single_arena(pos, YAW, 0.0), [H] * 6)
    # red1-red2 are 0.2 apart: both penalised; blue1-blue2 exactly 0.25 apart: not "closer than".
    np.testing.assert_array_equal(res.info["terms"][0, :, T["formation"]], [0, 1, 1, 0, 0, 0])
    assert r[1] == pytest.approx(BASE + ALIGN - 0.012, abs=1e-7)
    pos = [[-0.5, 0.1], [-0.5, 0.0], [-0.5, -0.1], [0.5, -0.6], [0.5, 0.0], [0.5, 0.6]]
    _, res = rewards(single_arena(pos, YAW, 0.0), [H] * 6)
    # Two close teammates still cost the penalty once.
    np.testing.assert_array_equal(res.info["terms"][0, :, T["formation"]], [1, 1, 1, 0, 0, 0])


def test_hit_victim_and_cooldown_start() -> None:
    arena = single_arena(DUEL, YAW, 0.0)
    r, res = rewards(arena, [FIRE, H, H, H, H, H])
    assert r[0] == pytest.approx(BASE + ALIGN + 10.0, abs=1e-6)
    assert r[3] == pytest.approx(BASE + ALIGN - 10.0, abs=1e-6)
    info = res.info
    assert info["fired"][0].tolist() == [True, False, False, False, False, False]
    assert info["shot"][0, 0] and info["hits"][0, 0] and not info["missed"][0, 0]
    assert info["times_hit"][0].tolist() == [0, 0, 0, 1, 0, 0]
    assert info["target"][0, 0] == 3
    st = arena.state
    assert st.cooldown[0].tolist() == [5, 0, 0, 0, 0, 0]
    np.testing.assert_array_equal(arena.cooldown, st.cooldown)
    assert st.hits[0, 0] == 1 and st.times_hit[0, 3] == 1 and st.shots[0, 0] == 1


def test_miss_out_of_range_and_out_of_alignment() -> None:
    far = [DUEL[0], *DUEL[1:3], [0.06, 0.0], *DUEL[4:]]  # 0.16 > r_hit
    arena = single_arena(far, YAW, 0.0)
    r, res = rewards(arena, [FIRE, H, H, H, H, H])
    assert r[0] == pytest.approx(BASE + ALIGN - 0.12, abs=1e-6)
    assert res.info["missed"][0, 0] and not res.info["hits"][0, 0]
    assert res.info["times_hit"][0, 3] == 0 and arena.state.cooldown[0, 0] == 5  # a miss also starts it
    edge = math.acos(0.75)
    for off, hit in ((-1e-3, True), (1e-3, False)):
        arena = single_arena(DUEL, [edge + off, *YAW[1:]], 0.0)
        _, res = rewards(arena, [FIRE, H, H, H, H, H])
        assert bool(res.info["hits"][0, 0]) is hit


def test_firing_while_cooling() -> None:
    arena = single_arena(DUEL, YAW, 0.0, cooldown=[3, 0, 0, 0, 0, 0])
    r, res = rewards(arena, [FIRE, H, H, H, H, H])
    assert r[0] == pytest.approx(BASE + ALIGN - 0.012, abs=1e-7)
    assert res.info["cooldown_fire"][0, 0] and not res.info["shot"][0, 0] and not res.info["hits"][0, 0]
    assert res.info["times_hit"][0, 3] == 0
    assert arena.state.cooldown[0, 0] == 2 and arena.state.cooldown_fires[0, 0] == 1


def test_cooldown_sequence() -> None:
    """After a shot, FIRE is refused for exactly t_cool = 5 steps."""
    far = [[-0.5, 0.0], [-0.5, -0.7], [-0.5, 0.7], [0.5, 0.0], [0.6, -0.7], [0.6, 0.7]]
    arena = single_arena(far, YAW, 0.0)
    shots, cool_fires, cooldowns = [], [], []
    for _ in range(7):
        res = step1(arena, [FIRE, H, H, H, H, H])
        shots.append(bool(res.info["shot"][0, 0]))
        cool_fires.append(bool(res.info["cooldown_fire"][0, 0]))
        cooldowns.append(int(arena.state.cooldown[0, 0]))
    assert shots == [True, False, False, False, False, False, True]
    assert cool_fires == [False, True, True, True, True, True, False]
    assert cooldowns == [5, 4, 3, 2, 1, 0, 5]
    # cooldown_starts_on="hit": a miss leaves the gun ready.
    arena = single_arena(far, YAW, 0.0, params=ArenaParams(cooldown_starts_on="hit"))
    for _ in range(3):
        res = step1(arena, [FIRE, H, H, H, H, H])
        assert res.info["missed"][0, 0] and arena.state.cooldown[0, 0] == 0


def test_each_hit_on_one_victim_counts() -> None:
    pos = [[-0.14, 0.0], [0.14, 0.0], [-0.5, 0.7], [0.0, 0.0], [0.6, -0.7], [0.6, 0.7]]
    yaw = [0.0, math.pi, 0.0, math.pi, math.pi, math.pi]
    arena = single_arena(pos, yaw, 0.0)
    r, res = rewards(arena, [FIRE, FIRE, H, H, H, H])
    assert res.info["hits"][0, :2].tolist() == [True, True]
    assert res.info["times_hit"][0, 3] == 2
    assert r[3] == pytest.approx(BASE + ALIGN - 20.0, abs=1e-5)
    assert r[0] == pytest.approx(BASE + ALIGN + 10.0, abs=1e-5) and r[1] == pytest.approx(r[0])


def test_shot_goes_to_the_nearest_opponent_only() -> None:
    # blue0 is nearest (0.1) but 90 degrees off; blue1 is in range (0.12) and dead ahead: a miss.
    pos = [[0.0, 0.0], [-0.5, -0.7], [-0.5, 0.7], [0.0, 0.1], [0.12, 0.0], [0.6, 0.7]]
    arena = single_arena(pos, [0.0, 0.0, 0.0, math.pi, math.pi, math.pi], 0.0)
    _, res = rewards(arena, [FIRE, H, H, H, H, H])
    assert res.info["target"][0, 0] == 3 and res.info["missed"][0, 0]
    assert res.info["times_hit"][0].tolist() == [0] * 6


@pytest.mark.parametrize(("timing", "hit"), [("after_move", True), ("before_move", False)])
def test_fire_timing(timing: str, hit: bool) -> None:
    # red0 is 0.2 from blue0 before the move and 0.1 after it.
    pos = [[-0.2, 0.0], [-0.5, -0.7], [-0.5, 0.7], [0.0, 0.0], [0.6, -0.7], [0.6, 0.7]]
    arena = single_arena(pos, YAW, [1.0, 0, 0, 0, 0, 0], params=ArenaParams(fire_timing=timing))
    _, res = rewards(arena, [FIRE, H, H, H, H, H])
    assert bool(res.info["hits"][0, 0]) is hit
    assert res.info["times_hit"][0, 3] == int(hit)


def test_custom_weights_are_used() -> None:
    p = ArenaParams(reward_base=-1.0, reward_align_gain=0.0, reward_hit=2.0, reward_victim=-3.0)
    arena = single_arena(DUEL, YAW, 0.0, params=p)
    r, _ = rewards(arena, [FIRE, H, H, H, H, H])
    assert r[0] == pytest.approx(1.0) and r[3] == pytest.approx(-4.0)


def test_hit_at_exactly_r_hit() -> None:
    """'distance <= r_hit' is inclusive (docs/arena-spec.md §6)."""
    pos = [[-0.15, 0.0], *DUEL[1:]]
    arena = single_arena(pos, YAW, 0.0)
    res = step1(arena, [FIRE, H, H, H, H, H])
    assert res.info["dmin"][0, 0] == 0.15
    assert res.info["hits"][0, 0]


@pytest.mark.parametrize("params", [{"n_red": 2, "n_blue": 3}, {"fire_timing": "before_move"}, {}])
def test_shot_test_is_the_steps_firing_test(params: dict[str, object]) -> None:
    """shot_test() on the state a step's shots were judged on (after it; before it with "before_move"),
    chunked (7 arenas in engines of 3), says what they did: a shot hit iff in_cone, against `target`."""
    from uav_duel_sim.core.arena import BatchArena

    p = ArenaParams(r_hit=0.6, c_min=0.2, **params)  # wide cones: random flyers hit now and then
    arena, rng = BatchArena(p, n_envs=7, seed=4, chunk=3), np.random.default_rng(4)
    arena.reset()
    reader = BatchArena(p, n_envs=7, seed=9, chunk=3)  # judges published states: shot_test(packed)
    reader.reset()
    compared, before = 0, arena.shot_test()
    for _ in range(60):
        res = arena.step(rng.integers(0, 6, (7, p.n_agents)))
        if p.fire_timing == "before_move":
            in_cone, target = before
        else:
            in_cone, target = arena.shot_test()
        shot = res.info["shot"]
        np.testing.assert_array_equal(in_cone[shot], res.info["hits"][shot])
        np.testing.assert_array_equal(target, res.info["target"])
        compared += int(res.info["hits"].sum())
        before = arena.shot_test()  # what the next step's shots are judged on with "before_move"
        got = reader.shot_test(arena.packed_state())
        np.testing.assert_array_equal(got[0], before[0])
        np.testing.assert_array_equal(got[1], before[1])
    assert compared > 0
