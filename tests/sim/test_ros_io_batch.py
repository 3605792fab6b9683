"""The batched messages' conversions (n_envs > 1), pure: no DDS, no node.

Each fast path has its naive oracle beside it: the raw decoders against rclpy's deserialization, the
rollout's observations against the core's own, a rollout's joint transitions against the rows written out
one by one, the recorder's arena subset against the full message.
"""

from __future__ import annotations

import array

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from uav_duel_msgs.msg import ActionBatch, ArenaStateBatch, EpisodeResultBatch, RolloutBatch
from uav_duel_sim import cdr, convert
from uav_duel_sim.core.arena import BatchArena
from uav_duel_sim.core.params import ArenaParams, uav_names

NAMES = uav_names(3, 3)


def arr(code: str, values: np.ndarray) -> array.array:
    """A message's sequence field: array.array of `code` holding `values`."""
    out = array.array(code)
    out.frombytes(np.ascontiguousarray(values, dtype=np.dtype(code)).tobytes())
    return out


def state_batch(
    rng: np.random.Generator, n: int, frame: str = "arena"
) -> tuple[bytes, np.ndarray, np.ndarray]:
    msg = convert.make_state_batch(NAMES, 3, 100, n)
    msg.header.frame_id = frame  # moves every later field's alignment
    state = rng.normal(size=(n, 6, 4))
    cool = rng.integers(0, 6, (n, 6))
    convert.fill_state_batch(
        msg, int(rng.integers(0, 2**32)), int(rng.integers(0, 100)), convert.sim_time(3, 0.1), state, cool,
        opponent_phase=n % 3,
    )  # fmt: skip
    msg.auth = rng.integers(0, 256, 32 * 6 * (n % 2)).astype(np.uint8).tolist()  # tags (or none) as sent
    return serialize_message(msg), state, cool


def test_state_batch_decoder_agrees_with_rclpy_and_refuses_what_does_not_fit() -> None:
    rng = np.random.default_rng(1)
    dec = cdr.StateBatchDecoder(NAMES, 3)
    for n in (1, 2, 7, 256):
        for frame in ("", "a", "ab", "abc", "arena"):
            data, state, cool = state_batch(rng, n, frame)
            episode, step, t_max, got, got_cool, phase = dec.decode(data)
            slow = convert.state_batch_from_msg(deserialize_message(data, ArenaStateBatch), NAMES)
            assert (episode, step, t_max, phase) == (slow.episode, slow.step, slow.t_max, slow.opponent_phase)
            assert phase == n % 3  # state_batch() sets it: the field between n_envs and env_ids is read
            np.testing.assert_array_equal(got, state)
            np.testing.assert_array_equal(slow.state, state)
            np.testing.assert_array_equal(got_cool, cool)
            np.testing.assert_array_equal(slow.cooldown, cool)
            assert dec.auth == slow.auth and len(dec.auth) == 32 * 6 * (n % 2)
            assert slow.env_ids.tolist() == list(range(n)) and slow.episodes().tolist() == [
                (episode + k) % 2**32 for k in range(n)
            ]
            assert dec.env_ids.size == 0  # none in the message: rows 0..N-1
    # A recorder's subset (convert.select_envs): the decoder keeps its env_ids (the viewer finds arena k)
    sub = convert.select_envs(deserialize_message(data, ArenaStateBatch), [1, 5, 200])
    _, _, _, got, _, _ = dec.decode(serialize_message(sub))
    assert dec.env_ids.tolist() == [1, 5, 200]
    np.testing.assert_array_equal(got, state[[1, 5, 200]])
    for cut in (0, 5, 40, len(data) // 2, len(data) - 1):
        with pytest.raises(convert.MessageError):
            dec.decode(data[:cut])
    with pytest.raises(convert.MessageError, match="does not end"):
        dec.decode(data + bytes(8))
    with pytest.raises(convert.MessageError, match="names"):
        cdr.StateBatchDecoder(uav_names(3, 3)[::-1], 3).decode(data)
    with pytest.raises(convert.MessageError, match="n_red"):
        cdr.StateBatchDecoder(NAMES, 2).decode(data)
    msg = deserialize_message(data, ArenaStateBatch)
    msg.state[5] = float("nan")
    with pytest.raises(convert.MessageError, match="NaN"):
        dec.decode(serialize_message(msg))
    with pytest.raises(convert.MessageError, match="NaN"):
        convert.state_batch_from_msg(msg)
    msg.n_envs += 1
    with pytest.raises(convert.MessageError, match="state has"):
        convert.state_batch_from_msg(msg)
    # more arenas than any arena node steps: refused on n_envs alone, before the arrays are looked at
    msg.n_envs = convert.MAX_ENVS + 1
    with pytest.raises(convert.MessageError, match="n_envs"):
        convert.state_batch_from_msg(msg)
    with pytest.raises(convert.MessageError, match="n_envs"):
        dec.decode(serialize_message(msg))


def test_action_batch_bytes_decode_like_rclpy_and_bad_bytes_are_refused() -> None:
    rng = np.random.default_rng(2)
    for _ in range(200):
        n = int(rng.integers(0, 40))
        m = ActionBatch(
            episode=int(rng.integers(0, 2**32)),
            step=int(rng.integers(0, 2**32)),
            name="".join(rng.choice(list("adv1gtzé漢"), size=int(rng.integers(0, 12)))),
            policy_version=int(rng.integers(0, 2**32)),
        )
        m.header.frame_id = "x" * int(rng.integers(0, 7))
        logp = -rng.random(n) if rng.random() < 0.5 else None
        convert.fill_action_batch(m, m.episode, m.step, m.policy_version, rng.integers(0, 256, n), logp)
        if rng.random() < 0.3:
            m.env_ids = arr("I", np.arange(n) * 2)
        if rng.random() < 0.5:
            m.auth = arr("B", rng.integers(0, 256, 32))
        data = serialize_message(m)
        got = cdr.action_batch_from_bytes(data)
        assert got.auth == bytes(m.auth)
        assert (got.episode, got.step, got.name, got.policy_version) == (
            m.episode, m.step, m.name, m.policy_version,
        )  # fmt: skip
        assert got.actions.tolist() == list(m.actions) and got.env_ids.tolist() == list(m.env_ids)
        np.testing.assert_array_equal(got.log_probs, np.asarray(m.log_probs, np.float32))
        for cut in (0, 5, len(data) // 2, len(data) - 1):
            with pytest.raises(convert.MessageError):
                cdr.action_batch_from_bytes(data[:cut])
    with pytest.raises(convert.MessageError, match="does not end"):
        cdr.action_batch_from_bytes(data + bytes(8))


def rollout(
    rng: np.random.Generator, s: int = 5, n: int = 4, a: int = 6, r: int = 3
) -> convert.RolloutArrays:
    return convert.RolloutArrays(
        arena="/arena1/arena", seq=7, episode=2**32 - 2, first_step=10, n_red=r, env_ids=np.arange(n),
        states=rng.normal(size=(s + 1, n, a, 4)).astype(np.float32),
        cooldowns=rng.integers(0, 6, (s + 1, n, a)), actions=rng.integers(0, 6, (s, n, a)),
        rewards=rng.normal(size=(s, n, a)).astype(np.float32), log_probs=-rng.random((s, n, r)).astype(np.float32),
        policy_versions=rng.integers(0, 2**32 - 1, (s, a)).astype(np.uint32), defaulted=rng.random((s, a)) < 0.3,
        terminated=rng.random(s) < 0.5, truncated=rng.random(s) < 0.5,
    )  # fmt: skip


def test_rollout_round_trips_through_cdr_and_every_field_is_checked() -> None:
    rng = np.random.default_rng(3)
    r = rollout(rng)
    msg = convert.rollout_to_msg(r)
    checked = RolloutBatch(check_fields=True)  # the generated setters' type checks accept every field
    for field in msg.get_fields_and_field_types():
        setattr(checked, field, getattr(msg, field))
    back = convert.rollout_from_msg(deserialize_message(serialize_message(msg), RolloutBatch), 6, 3)
    for field in ("env_ids", "states", "cooldowns", "actions", "rewards", "log_probs", "policy_versions",
                  "defaulted", "terminated", "truncated"):  # fmt: skip
        np.testing.assert_array_equal(getattr(back, field), getattr(r, field), err_msg=field)
    assert (back.arena, back.seq, back.episode, back.first_step, back.n_red) == (
        "/arena1/arena", 7, 2**32 - 2, 10, 3,
    )  # fmt: skip
    assert back.steps().tolist() == list(range(10, 15))
    assert back.episodes().tolist() == [2**32 - 2, 2**32 - 1, 0, 1]  # ids wrap around at 2**32

    def bad(**change: object) -> str:
        m = deserialize_message(serialize_message(msg), RolloutBatch)
        for k, v in change.items():
            setattr(m, k, v)
        with pytest.raises(convert.MessageError) as e:
            convert.rollout_from_msg(m, 6, 3)
        return str(e.value)

    assert "rewards holds NaN" in bad(rewards=arr("f", np.full(5 * 4 * 6, np.nan)))
    assert "log_probs has a value > 0" in bad(log_probs=arr("f", np.ones(60)))
    assert "actions has a value >= 6" in bad(actions=arr("B", np.full(120, 6)))
    assert "states has" in bad(n_envs=5)
    assert "n_agents=4" in bad(n_agents=4, n_red=2)
    assert "does not split" in bad(n_red=6)
    assert "env_ids must rise" in bad(env_ids=arr("I", np.array([0, 2, 1, 3])))


def test_rollout_observations_are_the_cores_and_its_transitions_are_its_rows() -> None:
    """The learner's view of a rollout (observations from the packed states) is bit for bit the core's."""
    p = ArenaParams(t_max=30)
    n, s = 16, 30
    arena = BatchArena(p, n_envs=n, seed=4)
    rng = np.random.default_rng(4)
    obs = [arena.reset()]
    packed, cools, acts, rews = [], [], [], []

    def snap() -> None:
        st = arena.state
        packed.append(np.concatenate([st.pos, st.yaw[..., None], st.speed[..., None]], -1).astype(np.float32))
        cools.append(st.cooldown)

    snap()
    for _ in range(s):
        a = rng.integers(0, 6, (n, 6))
        res = arena.step(a)
        obs.append(res.obs)
        acts.append(a)
        rews.append(res.rewards)
        snap()
    r = convert.RolloutArrays(
        "/a/arena", 0, 5, 0, 3, np.arange(n), np.stack(packed), np.stack(cools), np.stack(acts),
        np.stack(rews), np.zeros((s, n, 3), np.float32), np.ones((s, 6), np.uint32), np.zeros((s, 6), bool),
        np.zeros(s, bool), np.arange(s) == s - 1,
    )  # fmt: skip
    np.testing.assert_array_equal(r.observations(), np.stack(obs))  # bit for bit, yaw near pi included
    t = r.as_transitions()
    assert t.obs.shape == (s * n, 6, 14) and t.n_steps == s * n
    for step in (0, 7, s - 1):
        for k in (0, 5, n - 1):
            row = step * n + k
            np.testing.assert_array_equal(t.obs[row], obs[step][k])
            np.testing.assert_array_equal(t.next_obs[row], obs[step + 1][k])
            np.testing.assert_array_equal(t.actions[row], acts[step][k])
            np.testing.assert_array_equal(t.rewards[row], rews[step][k])
            assert t.truncated[row] == (step == s - 1) and not t.terminated[row]
            assert t.policy_versions[row].tolist() == [1] * 6 and not t.defaulted[row].any()


def test_episode_results_round_trip_and_give_one_outcome_per_arena() -> None:
    rng = np.random.default_rng(5)
    n = 5
    returns = rng.normal(size=(n, 6))
    winner = rng.integers(0, 3, n)
    msg = convert.episode_results_to_msg(
        "/a/arena", 2**32 - 1, 100, NAMES, 3, returns, rng.integers(0, 9, (n, 6)), rng.integers(0, 9, (n, 6)),
        rng.integers(0, 9, (n, 6)), np.arange(6), winner,
    )  # fmt: skip
    back = convert.episode_results_from_msg(
        deserialize_message(serialize_message(msg), EpisodeResultBatch), NAMES
    )
    np.testing.assert_array_equal(back.returns, returns.astype(np.float32))
    np.testing.assert_array_equal(back.red_return, returns[:, :3].sum(1).astype(np.float32))
    assert (back.defaulted_actions == np.arange(6)).all()  # one row per UAV, shared by the N arenas
    outs = back.outcomes()
    assert [(o.arena, o.episode, o.steps, o.winner) for o in outs] == [
        ("/a/arena", (2**32 - 1 + k) % 2**32, 100, int(winner[k])) for k in range(n)
    ]
    msg.winner = arr("B", np.full(n, 3))
    with pytest.raises(convert.MessageError, match="winner"):
        convert.episode_results_from_msg(msg)


def test_a_subset_of_arenas_is_a_valid_message_of_the_same_type() -> None:
    rng = np.random.default_rng(6)
    keep = [1, 3]
    data, state, cool = state_batch(rng, 4)
    sub = convert.state_batch_from_msg(convert.select_envs(deserialize_message(data, ArenaStateBatch), keep))
    assert sub.env_ids.tolist() == keep and sub.n_red == 3
    np.testing.assert_array_equal(sub.state, state[keep])
    np.testing.assert_array_equal(sub.cooldown, cool[keep])
    r = rollout(rng)
    rs = convert.rollout_from_msg(convert.select_envs(convert.rollout_to_msg(r), keep))
    assert rs.env_ids.tolist() == keep and rs.episodes().tolist() == r.episodes()[keep].tolist()
    for field in ("states", "cooldowns", "actions", "rewards", "log_probs"):
        np.testing.assert_array_equal(getattr(rs, field), getattr(r, field)[:, keep], err_msg=field)
    np.testing.assert_array_equal(rs.policy_versions, r.policy_versions)  # no arena axis: kept whole
    a = convert.fill_action_batch(ActionBatch(name="adv1"), 0, 0, 1, np.array([1, 2, 3, 4]), -np.arange(4.0))
    sa = cdr.action_batch_from_bytes(serialize_message(convert.select_envs(a, keep)))
    assert sa.env_ids.tolist() == keep and sa.actions.tolist() == [2, 4] and sa.log_probs.tolist() == [-1, -3]
    e = convert.episode_results_to_msg(
        "/a", 0, 9, NAMES, 3, np.ones((4, 6)), *[np.zeros((4, 6))] * 4, np.arange(4) % 3
    )
    es = convert.episode_results_from_msg(convert.select_envs(e, keep))
    assert es.episodes().tolist() == keep and es.winner.tolist() == [1, 0]
