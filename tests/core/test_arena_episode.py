"""Episodes, the win rule, batching, seeding, team sizes and bad input (docs/arena-spec.md §8-§11)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from arena_reference import RefState, ref_step, single_arena, step1

from uav_duel_sim.core.arena import BatchArena
from uav_duel_sim.core.params import DRAW, WIN_BLUE, WIN_RED, ArenaParams
from uav_duel_sim.core.pilots import PILOTS

POS = [[-0.5, -0.6], [-0.5, 0.0], [-0.5, 0.6], [0.5, -0.6], [0.5, 0.0], [0.5, 0.6]]
YAW = [0.0, 0.0, 0.0, math.pi, math.pi, math.pi]


def test_truncation_at_t_max_and_step_after_raises() -> None:
    arena = BatchArena(ArenaParams(), n_envs=2, seed=0)
    arena.reset()
    zeros = np.zeros((2, 6), dtype=np.int64)
    for t in range(1, 101):
        res = arena.step(zeros)
        assert res.truncated.tolist() == [t == 100] * 2
        assert not res.terminated.any()
        assert arena.t.tolist() == [t, t]
    with pytest.raises(RuntimeError, match="t_max"):
        arena.step(zeros)
    arena.reset()
    assert arena.t.tolist() == [0, 0] and not arena.step(zeros).truncated.any()


def test_short_episodes_and_set_t() -> None:
    arena = BatchArena(ArenaParams(t_max=3), n_envs=1, seed=0)
    arena.reset()
    arena.set_state(t=2)
    assert arena.step(np.zeros((1, 6), dtype=int)).truncated[0]
    with pytest.raises(RuntimeError):
        arena.step(np.zeros((1, 6), dtype=int))


def test_step_before_reset_raises() -> None:
    with pytest.raises(RuntimeError, match="reset"):
        BatchArena().step(np.zeros((1, 6), dtype=int))


def test_win_rule_red_blue_draw() -> None:
    arena = BatchArena(ArenaParams(), n_envs=5, seed=0)
    arena.reset()
    returns = np.array(
        [
            [1.0, 0.0, 0.0, 0.2, 0.2, 0.2],  # red 1.0 > blue 0.6
            [-1.0, 0.0, 0.0, 0.0, 0.0, -0.5],  # red -1.0 < blue -0.5
            [0.3, 0.3, 0.4, 0.5, 0.5, 0.0],  # equal: draw
            [10.0, -10.0, 0.0, 0.0, 0.0, 1e-12],  # within draw_tol: draw
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ]
    )
    arena.set_state(returns=returns)
    assert arena.winner().tolist() == [WIN_RED, WIN_BLUE, DRAW, DRAW, DRAW]
    np.testing.assert_allclose(arena.team_returns()[0], [1.0, 0.6])
    strict = BatchArena(ArenaParams(draw_tol=0.0), n_envs=5)
    strict.reset()
    strict.set_state(returns=returns)
    assert strict.winner()[3] == WIN_BLUE  # the paper's strict comparison


def test_returns_are_sums_of_rewards_and_winner_follows() -> None:
    arena = BatchArena(ArenaParams(), n_envs=64, seed=1)
    obs = arena.reset()
    rng = np.random.default_rng(2)
    total = np.zeros((64, 6))
    teams = np.asarray(arena.params.teams)
    for _ in range(100):
        st = arena.state
        red = PILOTS["scripted"](obs, rng, cooldown=st.cooldown)
        blue = PILOTS["random"](obs, rng, cooldown=st.cooldown)
        res = arena.step(np.where(teams == 0, red, blue))
        obs = res.obs
        total += res.rewards
    np.testing.assert_allclose(arena.state.returns, total, atol=1e-4)
    red, blue = total[:, :3].sum(1), total[:, 3:].sum(1)
    expect = np.where(red > blue, WIN_RED, WIN_BLUE)
    assert np.array_equal(arena.winner(), expect)
    assert arena.state.hits.sum() == arena.state.times_hit.sum() > 0


def test_seeded_resets_are_reproducible() -> None:
    a, b = BatchArena(n_envs=8, seed=11), BatchArena(n_envs=8, seed=11)
    np.testing.assert_array_equal(a.reset(), b.reset())
    np.testing.assert_array_equal(a.reset(), b.reset())  # the stream continues identically
    first = BatchArena(n_envs=8).reset(seed=11)
    np.testing.assert_array_equal(BatchArena(n_envs=8, seed=11).reset(), first)
    assert not np.array_equal(BatchArena(n_envs=8).reset(seed=12), first)
    # Arena k's spawn does not depend on N: arena 0 of 8 is the single arena of the same seed.
    np.testing.assert_array_equal(BatchArena(n_envs=1).reset(seed=11)[0], first[0])


def test_spawn_follows_the_spec() -> None:
    p = ArenaParams()
    arena = BatchArena(p, n_envs=500, seed=3)
    arena.reset()
    st = arena.state
    x, y = st.pos[..., 0], st.pos[..., 1]
    assert np.all((x[:, :3] >= -0.85) & (x[:, :3] <= -0.5)) and np.all((x[:, 3:] >= 0.5) & (x[:, 3:] <= 0.85))
    np.testing.assert_allclose(y.mean(0), [-0.7, 0.0, 0.7, -0.7, 0.0, 0.7], atol=0.01)
    assert np.all(np.abs(y - [-0.7, 0.0, 0.7, -0.7, 0.0, 0.7]) <= 0.05)
    assert np.all(np.abs(st.yaw[:, :3]) <= 0.3)
    assert np.all(np.cos(st.yaw[:, 3:]) <= -math.cos(0.3) + 1e-12)  # blue faces -x
    np.testing.assert_array_equal(st.speed, 0.5)
    assert not st.cooldown.any() and not st.returns.any() and not st.t.any()


def _copy_into_singles(batch: BatchArena) -> list[BatchArena]:
    st = batch.state
    singles = []
    for k in range(batch.n_envs):
        one = BatchArena(batch.params, n_envs=1)
        one.set_state(
            pos=st.pos[k : k + 1],
            yaw=st.yaw[k : k + 1],
            speed=st.speed[k : k + 1],
            cooldown=st.cooldown[k : k + 1],
        )
        singles.append(one)
    return singles


@pytest.mark.parametrize(
    ("n_red", "n_blue", "timing"), [(3, 3, "after_move"), (5, 5, "before_move"), (2, 3, "after_move")]
)
def test_batched_equals_singles_bit_for_bit(n_red: int, n_blue: int, timing: str) -> None:
    p = ArenaParams(n_red=n_red, n_blue=n_blue, fire_timing=timing)
    batch = BatchArena(p, n_envs=5, seed=9)
    batch.reset()
    singles = _copy_into_singles(batch)
    rng = np.random.default_rng(4)
    for _ in range(p.t_max):
        act = rng.integers(0, 6, (5, p.n_agents))
        res = batch.step(act)
        for k, one in enumerate(singles):
            r1 = one.step(act[k : k + 1])
            np.testing.assert_array_equal(r1.obs[0], res.obs[k])
            np.testing.assert_array_equal(r1.rewards[0], res.rewards[k])
            assert r1.truncated[0] == res.truncated[k]
            for key in r1.info:
                np.testing.assert_array_equal(r1.info[key][0], res.info[key][k], err_msg=key)
    st = batch.state
    for k, one in enumerate(singles):
        np.testing.assert_array_equal(one.state.returns[0], st.returns[k])
        np.testing.assert_array_equal(one.winner()[0], batch.winner()[k])


@pytest.mark.parametrize(
    "params",
    [
        ArenaParams(),
        ArenaParams(n_red=5, n_blue=5),
        ArenaParams(n_red=2, n_blue=3),
        ArenaParams(n_red=1, n_blue=1),
        ArenaParams(fire_timing="before_move", omega_mode="per_step", cooldown_starts_on="hit"),
    ],
    ids=["3v3", "5v5", "2v3", "1v1", "variants"],
)
def test_agrees_with_the_naive_reference(params: ArenaParams) -> None:
    """Random episodes against a per-UAV loop transcription of the spec (tests/core/arena_reference.py).

    Actions are biased toward FIRE and the pilots' pursuit so that hits actually happen.
    """
    p = params
    arena = BatchArena(p, n_envs=1, seed=21)
    obs = arena.reset()
    st = arena.state
    ref = RefState(st.pos[0].tolist(), st.yaw[0].tolist(), st.speed[0].tolist(), [0] * p.n_agents)
    rng = np.random.default_rng(8)
    teams = np.asarray(p.teams)
    events = 0
    for _ in range(p.t_max):
        chase = PILOTS["scripted"](obs[0], rng, p, team=teams, cooldown=np.asarray(ref.cooldown))
        act = np.where(rng.random(p.n_agents) < 0.5, chase, rng.integers(0, 6, p.n_agents))
        res = step1(arena, act.tolist())
        obs = res.obs
        ref, r_ref, ev = ref_step(p, ref, act.tolist())
        st = arena.state
        np.testing.assert_allclose(st.pos[0], ref.pos, atol=1e-12)
        np.testing.assert_allclose(np.cos(st.yaw[0] - np.asarray(ref.yaw)), 1.0, atol=1e-12)
        np.testing.assert_allclose(st.speed[0], ref.speed, atol=1e-12)
        assert st.cooldown[0].tolist() == ref.cooldown
        np.testing.assert_allclose(res.rewards[0], r_ref, rtol=1e-6, atol=1e-6)
        for key, value in ev.items():
            assert res.info[key][0].tolist() == value, key
        events += sum(ev["hits"]) + sum(ev["missed"])
    np.testing.assert_allclose(arena.state.returns[0], ref.returns, atol=1e-9)
    assert events > 0


@pytest.mark.parametrize("chunk", [1, 2, 3, None])
def test_chunking_does_not_change_results(chunk: int | None) -> None:
    """A batch stepped as several engines equals the same batch in one engine, bit for bit."""
    p = ArenaParams(fire_timing="before_move")
    one = BatchArena(p, n_envs=5, seed=3, chunk=None)
    many = BatchArena(p, n_envs=5, seed=3, chunk=chunk)
    np.testing.assert_array_equal(one.reset(), many.reset())
    rng = np.random.default_rng(1)
    for _ in range(p.t_max):
        act = rng.integers(0, 6, (5, 6))
        r1, r2 = one.step(act), many.step(act)
        np.testing.assert_array_equal(r1.obs, r2.obs)
        np.testing.assert_array_equal(r1.rewards, r2.rewards)
        for key in r1.info:
            np.testing.assert_array_equal(r1.info[key], r2.info[key], err_msg=key)
    for name in ("pos", "yaw", "speed", "cooldown", "returns", "hits", "times_hit", "shots"):
        np.testing.assert_array_equal(getattr(one.state, name), getattr(many.state, name), err_msg=name)
    np.testing.assert_array_equal(one.winner(), many.winner())
    np.testing.assert_array_equal(one.cooldown, many.cooldown)
    returns = rng.normal(size=(5, 6))
    np.testing.assert_array_equal(
        one.set_state(returns=returns, t=[0, 1, 2, 3, 4]), many.set_state(returns=returns, t=[0, 1, 2, 3, 4])
    )
    np.testing.assert_array_equal(one.team_returns(), many.team_returns())


def test_5v5_shapes() -> None:
    p = ArenaParams(n_red=5, n_blue=5)
    arena = BatchArena(p, n_envs=7, seed=0)
    obs = arena.reset()
    assert obs.shape == (7, 10, 22) and obs.dtype == np.float32
    res = arena.step(np.zeros((7, 10), dtype=np.int64))
    assert res.obs.shape == (7, 10, 22) and res.rewards.shape == (7, 10) and res.rewards.dtype == np.float32
    assert res.truncated.shape == (7,) and res.info["terms"].shape == (7, 10, 9)
    assert arena.state.pos.shape == (7, 10, 2) and arena.winner().shape == (7,)


@pytest.mark.parametrize(
    ("actions", "match"),
    [
        (np.full((2, 6), 6), r"\[0, 6\)"),
        (np.full((2, 6), -1), r"\[0, 6\)"),
        (np.zeros((2, 5), dtype=int), "shape"),
        (np.zeros((6,), dtype=int), "shape"),
        (np.zeros((2, 6)), "integers"),
        (np.zeros((2, 6), dtype=bool), "integers"),
        (np.full((2, 6), 300, dtype=np.int16), r"\[0, 6\)"),
    ],
)
def test_invalid_actions_raise_and_change_nothing(actions: np.ndarray, match: str) -> None:
    arena = BatchArena(n_envs=2, seed=0)
    obs = arena.reset()
    before = arena.state
    with pytest.raises(ValueError, match=match):
        arena.step(actions)
    after = arena.state
    np.testing.assert_array_equal(arena.obs, obs)
    for name in ("pos", "yaw", "speed", "cooldown", "t", "returns"):
        np.testing.assert_array_equal(getattr(after, name), getattr(before, name))
    arena.step(np.ones((2, 6), dtype=np.uint8))  # any integer dtype in range is fine


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"pos": np.full((1, 6, 2), 1.5)}, "pos"),
        ({"pos": np.zeros((1, 6, 3))}, "pos"),
        ({"yaw": [math.nan] * 6}, "yaw"),
        ({"speed": np.full((1, 6), 2.0)}, "speed"),
        ({"cooldown": np.full((1, 6), 0.5)}, "cooldown"),
        ({"cooldown": np.full((1, 6), 6)}, "cooldown"),
        ({"t": -1}, "t must"),
        ({"t": 101}, "t must"),
        ({"returns": "x"}, "returns"),
    ],
)
def test_set_state_validates(kwargs: dict, match: str) -> None:
    arena = single_arena(POS, YAW, 0.5)
    before = arena.state
    with pytest.raises(ValueError, match=match):
        arena.set_state(**kwargs)
    np.testing.assert_array_equal(arena.state.pos, before.pos)


def test_constructor_validation() -> None:
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="n_envs"):
            BatchArena(n_envs=bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="params"):
        BatchArena(params={"dt": 0.1})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="pos, yaw and speed"):
        BatchArena().set_state(pos=np.zeros((1, 6, 2)))
    for bad in (0, 2.5, True):
        with pytest.raises(ValueError, match="chunk"):
            BatchArena(chunk=bad)  # type: ignore[arg-type]


def test_info_is_a_read_only_snapshot() -> None:
    arena = single_arena(POS, YAW, 0.5)
    res = step1(arena, [0] * 6)
    assert set(res.info) == set(res.info.keys()) and len(res.info) == 10
    with pytest.raises(KeyError):
        res.info["nope"]
    with pytest.raises(ValueError):
        res.info["dmin"][0, 0] = 5.0  # the arena keeps it as the next chase reference
    dmin = res.info["dmin"].copy()
    step1(arena, [0] * 6)
    np.testing.assert_array_equal(res.info["dmin"], dmin)  # later steps do not overwrite it
