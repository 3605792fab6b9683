"""cdr.ArenaStateDecoder (the agents' raw-bytes fast path) against rclpy's own deserialization."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from uav_duel_msgs.msg import ArenaState
from uav_duel_sim import cdr, convert
from uav_duel_sim.core.params import uav_names


def random_state(rng: np.random.Generator, n_red: int, n_blue: int) -> ArenaState:
    names = uav_names(n_red, n_blue)
    a = len(names)
    msg = convert.make_state_msgs(
        names,
        n_red,
        int(rng.integers(1, 1000)),
        int(rng.integers(0, 2**32)),
        int(rng.integers(0, 2**32)),
        convert.sim_time(int(rng.integers(0, 10**6)), 0.1),
        rng.uniform(-1, 1, (a, 2)),
        rng.uniform(-math.pi, math.pi, a),
        rng.uniform(0, 1, a),
        rng.integers(0, 6, a),
        rng.normal(size=a),
        rng.integers(0, 100, a),
        rng.integers(0, 100, a),
    )
    # frame ids of every length move the alignment of everything after them
    msg.header.frame_id = "x" * int(rng.integers(0, 9))
    for u in msg.uavs:
        u.header.frame_id = "y" * int(rng.integers(0, 9))
    return msg


@pytest.mark.parametrize(("n_red", "n_blue"), [(3, 3), (1, 2), (5, 5), (12, 10)])
def test_decoder_equals_deserialize_then_pack(n_red: int, n_blue: int) -> None:
    rng = np.random.default_rng(n_red * 31 + n_blue)
    names = uav_names(n_red, n_blue)
    dec = cdr.ArenaStateDecoder(names)
    for _ in range(50):
        msg = random_state(rng, n_red, n_blue)
        msg.auth = rng.integers(0, 256, 32 * len(names) * int(rng.integers(0, 2))).astype(np.uint8).tolist()
        data = serialize_message(msg)
        slow = deserialize_message(data, ArenaState)
        want = np.zeros((len(names), 4))
        convert.pack_state_into(slow, want, names)
        got = np.full((len(names), 4), np.nan)
        assert dec.decode(data, got) == (slow.episode, slow.step, slow.t_max)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(dec.cooldown, [u.cooldown for u in slow.uavs])
        np.testing.assert_array_equal(dec.returns, [u.episode_return for u in slow.uavs])
        np.testing.assert_array_equal(dec.hits, [u.hits for u in slow.uavs])
        np.testing.assert_array_equal(dec.times_hit, [u.times_hit for u in slow.uavs])
        assert dec.auth == bytes(slow.auth)  # the per-UAV tags as sent (empty without keys)


def test_decoder_rejects_what_pack_state_into_rejects() -> None:
    rng = np.random.default_rng(5)
    names = uav_names(3, 3)
    dec = cdr.ArenaStateDecoder(names)
    out = np.zeros((6, 4))
    good = random_state(rng, 3, 3)
    data = serialize_message(good)
    with pytest.raises(convert.MessageError, match="5 UAVs"):
        dec.decode(serialize_message(random_state(rng, 3, 2)), out)
    swapped = random_state(rng, 3, 3)
    swapped.uavs[0].name, swapped.uavs[1].name = "adv2", "adv1"
    with pytest.raises(convert.MessageError, match="arena order"):
        dec.decode(serialize_message(swapped), out)
    bad_index = random_state(rng, 3, 3)
    bad_index.uavs[2].index = 4
    with pytest.raises(convert.MessageError, match="index"):
        dec.decode(serialize_message(bad_index), out)
    for field in ("x", "theta"):
        nan = random_state(rng, 3, 3)
        setattr(nan.uavs[3].pose, field, math.nan)
        with pytest.raises(convert.MessageError, match="non-finite"):
            dec.decode(serialize_message(nan), out)
    with pytest.raises(cdr.UnsupportedEncoding):
        dec.decode(b"\x00\x07\x00\x00" + data[4:], out)
    # every truncation, and trailing garbage, is a MessageError (never an IndexError or a wrong state)
    for cut in range(len(data)):
        with pytest.raises(convert.MessageError):
            dec.decode(data[:cut], out)
    with pytest.raises(convert.MessageError, match="after the last UAV"):
        dec.decode(data + b"\x00" * 8, out)


def test_fast_path_for_a_stream_of_one_layout_and_back_on_any_change() -> None:
    """One arena's states share a layout: after the first, one struct call reads each (the fast path);
    a message of another layout, or of the same length with a different skeleton, is walked again."""
    rng = np.random.default_rng(11)
    names = uav_names(3, 3)
    dec = cdr.ArenaStateDecoder(names)

    def check(msg: ArenaState) -> None:
        data = serialize_message(msg)
        want = np.zeros((6, 4))
        convert.pack_state_into(deserialize_message(data, ArenaState), want, names)
        got = np.full((6, 4), np.nan)
        assert dec.decode(data, got) == (msg.episode, msg.step, msg.t_max)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(dec.hits, [u.hits for u in msg.uavs])
        np.testing.assert_array_equal(dec.times_hit, [u.times_hit for u in msg.uavs])
        np.testing.assert_array_equal(dec.cooldown, [u.cooldown for u in msg.uavs])
        np.testing.assert_array_equal(dec.returns, np.float32([u.episode_return for u in msg.uavs]))
        assert dec.auth == bytes(
            msg.auth
        )  # the fast path reads the tags of this message, not the learnt one's
        fields = dec.decode_fields(data)  # the same state as one flat tuple
        assert fields[:3] == (msg.episode, msg.step, msg.t_max)
        for k, u in enumerate(msg.uavs):
            row = fields[3 + 8 * k : 11 + 8 * k]
            assert row == (
                u.pose.x, u.pose.y, u.pose.theta, np.float32(u.speed), u.cooldown,
                np.float32(u.episode_return), u.hits, u.times_hit,
            )  # fmt: skip

    base = random_state(rng, 3, 3)
    for _ in range(30):  # the same frame ids and names, new values: the fast path after the first
        m = random_state(rng, 3, 3)
        m.header.frame_id = base.header.frame_id
        for u, b in zip(m.uavs, base.uavs, strict=True):
            u.header.frame_id = b.header.frame_id
        m.auth = rng.integers(0, 256, 6 * 32).astype(np.uint8).tolist()  # new tags, the same length
        check(m)
        assert dec._fast is not None and dec._fast.size == len(serialize_message(m))
    for _ in range(10):  # other frame id lengths: walked, then fast again
        check(random_state(rng, 3, 3))
    same_len = random_state(rng, 3, 3)
    check(same_len)
    swapped = random_state(rng, 3, 3)  # same length as the learnt layout, names out of order
    swapped.header.frame_id = same_len.header.frame_id
    for u, b in zip(swapped.uavs, same_len.uavs, strict=True):
        u.header.frame_id = b.header.frame_id
    swapped.uavs[0].name, swapped.uavs[1].name = "adv2", "adv1"
    with pytest.raises(convert.MessageError, match="arena order"):
        dec.decode(serialize_message(swapped), np.zeros((6, 4)))
    nan = random_state(rng, 3, 3)
    nan.header.frame_id = same_len.header.frame_id
    for u, b in zip(nan.uavs, same_len.uavs, strict=True):
        u.header.frame_id = b.header.frame_id
    check(nan)  # the learnt layout still serves
    nan.uavs[5].speed = math.nan
    with pytest.raises(convert.MessageError, match="non-finite"):
        dec.decode(serialize_message(nan), np.zeros((6, 4)))  # the fast path validates too
    with pytest.raises(convert.MessageError, match="non-finite"):
        dec.decode_fields(serialize_message(nan))
    fresh = cdr.ArenaStateDecoder(names)  # decode_fields walks (and learns) the first message too
    assert fresh.decode_fields(serialize_message(same_len)) == dec.decode_fields(serialize_message(same_len))
