"""Replay buffer: batched insert, ring wrap-around, recent-window sampling, shape checks."""

from __future__ import annotations

import numpy as np
import pytest

from uav_duel_learner.buffer import ReplayBuffer


def _rows(s: int, start: int, a: int = 2, o: int = 3) -> tuple[np.ndarray, ...]:
    ids = np.arange(start, start + s, dtype=np.float32)
    obs = np.broadcast_to(ids[:, None, None], (s, a, o)).copy()
    return (obs, np.zeros((s, a), np.int64), np.broadcast_to(ids[:, None], (s, a)).copy(), obs + 0.5,
            np.zeros(s, bool), ids % 2 == 1, np.full((s, a), 7, np.uint32))  # fmt: skip


def test_batched_insert_wraps_and_keeps_the_newest() -> None:
    buf = ReplayBuffer(10, 2, 3)
    buf.add(*_rows(6, 0))
    buf.add(*_rows(7, 6))  # 13 rows into 10 slots
    assert len(buf) == 10 and buf.total == 13
    kept = sorted(buf.obs[:, 0, 0].tolist())
    assert kept == list(map(float, range(3, 13)))
    b = buf.sample(500, np.random.default_rng(0))
    ids = b["obs"][:, 0, 0]
    assert set(ids.tolist()) == set(map(float, range(3, 13)))
    np.testing.assert_array_equal(b["rewards"][:, 0].numpy(), ids.numpy())  # rows stay together
    np.testing.assert_array_equal(b["next_obs"][:, 0, 0].numpy(), ids.numpy() + 0.5)
    np.testing.assert_array_equal(b["truncated"].numpy(), (ids.numpy() % 2 == 1).astype(np.float32))
    assert b["versions"].unique().tolist() == [7]
    recent = buf.sample(300, np.random.default_rng(1), recent=4)["obs"][:, 0, 0]
    assert set(recent.tolist()) == {9.0, 10.0, 11.0, 12.0}


def test_sampling_is_reproducible_from_the_generator() -> None:
    buf = ReplayBuffer(50, 2, 3)
    buf.add(*_rows(40, 0))
    a = buf.sample(16, np.random.default_rng(5))["obs"]
    b = buf.sample(16, np.random.default_rng(5))["obs"]
    assert (a == b).all()


def test_bad_shapes_and_values_are_refused() -> None:
    buf = ReplayBuffer(10, 2, 3)
    obs, act, rew, nobs, term, trunc, ver = _rows(4, 0)
    with pytest.raises(ValueError, match="next_obs"):
        buf.add(obs, act, rew, nobs[:, :1], term, trunc, ver)
    rew[0, 0] = np.nan
    with pytest.raises(ValueError, match="rewards"):
        buf.add(obs, act, rew, nobs, term, trunc, ver)
    with pytest.raises(ValueError, match="empty"):
        buf.sample(4, np.random.default_rng(0))
    assert len(buf) == 0  # nothing half-inserted


def test_state_round_trip_restores_ring_positions() -> None:
    buf = ReplayBuffer(10, 2, 3)
    buf.add(*_rows(13, 0))
    other = ReplayBuffer(10, 2, 3)
    other.load_state(buf.state_meta(), buf.state_arrays())
    for name in ("obs", "rewards", "truncated", "versions"):
        np.testing.assert_array_equal(getattr(other, name), getattr(buf, name))
    assert (other.pos, other.size, other.total) == (buf.pos, buf.size, buf.total)
    with pytest.raises(ValueError, match="capacity"):
        ReplayBuffer(11, 2, 3).load_state(buf.state_meta(), buf.state_arrays())


def test_nstep_rows_sum_discounted_rewards_and_flush_at_the_episode_end() -> None:
    from uav_duel_learner.buffer import NStepAccumulator

    g, e, a, o = 0.5, 2, 1, 1
    acc = NStepAccumulator(3, g)
    out = []
    for t in range(5):  # an episode of 5 steps, truncated after the last
        obs = np.full((e, a, o), t, np.float32)
        out += acc.push(obs, np.full((e, a), t), np.full((e, a), float(t + 1), np.float32), obs + 1,
                        np.zeros(e, bool), np.full(e, t == 4), np.zeros((e, a), np.uint32))  # fmt: skip
    assert [int(x["obs"][0, 0, 0]) for x in out] == [0, 1, 2, 3, 4]  # every step exactly once
    # step 0: 1 + 0.5*2 + 0.25*3 = 2.75 (bootstrap from o_3), step 1: 2 + 1.5 + 1; the tail: 4 + 0.5*5, then 5
    np.testing.assert_allclose([x["rewards"][0, 0] for x in out], [2.75, 4.5, 6.25, 6.5, 5.0])
    assert [int(x["horizons"][0]) for x in out] == [3, 3, 3, 2, 1]
    assert [int(x["next_obs"][0, 0, 0]) for x in out] == [3, 4, 5, 5, 5]
    assert [bool(x["truncated"][0]) for x in out] == [False, False, True, True, True]

    buf = ReplayBuffer(10, a, o)
    for x in out:
        buf.add(**x)
    b = buf.batch_at(np.arange(10))
    assert b["horizons"].tolist() == [3, 3, 3, 3, 3, 3, 2, 2, 1, 1]


def test_nstep_stops_the_sum_at_a_termination() -> None:
    from uav_duel_learner.buffer import NStepAccumulator

    acc = NStepAccumulator(3, 1.0)
    z = np.zeros((1, 1, 1), np.float32)
    rows = acc.push(z, np.zeros((1, 1)), np.ones((1, 1), np.float32), z, np.array([False]), np.array([False]),
                    np.zeros((1, 1), np.uint32))  # fmt: skip
    rows += acc.push(z, np.zeros((1, 1)), np.ones((1, 1), np.float32), z + 7, np.array([True]), np.array([False]),
                     np.zeros((1, 1), np.uint32))  # fmt: skip
    assert [float(x["rewards"][0, 0]) for x in rows] == [2.0, 1.0]
    assert all(bool(x["terminated"][0]) for x in rows) and [int(x["horizons"][0]) for x in rows] == [2, 1]
