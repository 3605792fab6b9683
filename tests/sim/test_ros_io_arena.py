"""The convert conversions on the arena's per-step and per-batch paths (pure: no DDS, no node)."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from uav_duel_msgs.msg import ArenaState, TransitionBatch, UavAction
from uav_duel_sim import cdr, convert
from uav_duel_sim.core.params import uav_names

NAMES = uav_names(3, 3)


def wire(msg: ArenaState) -> ArenaState:
    """What goes out: float32 fields round on the wire."""
    return deserialize_message(serialize_message(msg), ArenaState)


def random_state(rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    a = len(NAMES)
    return (
        rng.uniform(-1, 1, (a, 2)),
        rng.uniform(-np.pi, np.pi, a),
        rng.uniform(0, 1, a),
        rng.integers(0, 6, a),
        rng.normal(size=a),
        rng.integers(0, 9, a),
        rng.integers(0, 9, a),
    )


def test_refilled_state_message_equals_a_fresh_one() -> None:
    rng = np.random.default_rng(1)
    msg = convert.make_state_msgs(NAMES, 3, 100, 0, 0, convert.sim_time(0, 0.1), *random_state(rng))
    for step in (1, 2, 57):
        arrays = random_state(rng)
        stamp = convert.sim_time(step, 0.1, 10.1)
        fresh = convert.make_state_msgs(NAMES, 3, 100, 4, step, stamp, *arrays)
        refilled = convert.fill_state_msgs(msg, 4, step, stamp, *arrays)
        assert refilled is msg
        assert wire(refilled) == wire(fresh)


def test_transition_batch_round_trips_through_cdr_and_passes_the_field_checks() -> None:
    rng = np.random.default_rng(2)
    s, a, o = 37, 6, 14
    t = convert.TransitionArrays(
        arena="/arena1/arena",
        seq=3,
        episode=2,
        first_step=5,
        obs=rng.random((s, a, o), dtype=np.float32),
        actions=rng.integers(0, 6, (s, a)),
        rewards=rng.normal(size=(s, a)).astype(np.float32),
        next_obs=rng.random((s, a, o), dtype=np.float32),
        terminated=rng.random(s) < 0.5,
        truncated=rng.random(s) < 0.5,
        policy_versions=rng.integers(0, 2**32 - 1, (s, a)).astype(np.uint32),
        defaulted=rng.random((s, a)) < 0.5,
    )
    msg = convert.transitions_to_msg(t)
    checked = TransitionBatch(check_fields=True)  # the generated setters' type checks accept every field
    for field in msg.get_fields_and_field_types():
        setattr(checked, field, getattr(msg, field))
    back = convert.transitions_from_msg(deserialize_message(serialize_message(msg), TransitionBatch))
    for field in ("obs", "actions", "rewards", "next_obs", "terminated", "truncated", "policy_versions"):
        np.testing.assert_array_equal(getattr(back, field), getattr(t, field), err_msg=field)
    np.testing.assert_array_equal(back.defaulted, t.defaulted)
    assert (back.arena, back.seq, back.episode, back.first_step) == ("/arena1/arena", 3, 2, 5)


def test_action_bytes_decode_like_rclpy_and_bad_bytes_are_refused() -> None:
    rng = np.random.default_rng(3)
    for _ in range(300):
        m = UavAction(
            episode=int(rng.integers(0, 2**32)),
            step=int(rng.integers(0, 2**32)),
            name="".join(rng.choice(list("adv1gtzé漢"), size=int(rng.integers(0, 12)))),
            action=int(rng.integers(0, 256)),
            policy_version=int(rng.integers(0, 2**32)),
            auth=rng.integers(0, 256, 32 if rng.random() < 0.5 else 0).tolist(),  # a tag, or none
        )
        m.header.frame_id = "x" * int(rng.integers(0, 7))  # moves every later field's alignment
        m.header.stamp.sec = int(rng.integers(-(2**31), 2**31))
        data = serialize_message(m)
        assert cdr.action_from_bytes(data) == (
            m.episode, m.step, m.name, m.action, m.policy_version, bytes(m.auth),
        )  # fmt: skip
        for cut in (0, 5, len(data) // 2, len(data) - 1):
            with pytest.raises(convert.MessageError):
                cdr.action_from_bytes(data[:cut])
    with pytest.raises(convert.MessageError, match="does not end"):
        cdr.action_from_bytes(data + bytes(8))
