"""Raw CDR decoding: the per-message hot paths read serialized bytes with struct, not rclpy's messages.

Each reader validates like its typed counterpart in ``convert`` (tests check that the two agree field for
field) and raises ``MessageError`` for bytes that do not fit the layout; another encapsulation than plain
little-endian CDR is ``UnsupportedEncoding`` (the caller deserializes instead) or falls back to rclpy.
"""

from __future__ import annotations

import math
import operator
import struct
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from uav_duel_msgs.msg import ActionBatch
from uav_duel_sim.convert import MAX_ENVS, MessageError
from uav_duel_sim.core.observation import STATE_SPEED, STATE_X, STATE_Y, STATE_YAW


class UnsupportedEncoding(MessageError):
    """Serialized data in an encoding ArenaStateDecoder does not read (the caller may deserialize instead)."""


_U32 = struct.Struct("<I")
_U32X2 = struct.Struct("<II")
_U32X3 = struct.Struct("<III")
_U32X5 = struct.Struct("<IIIII")
_F64X3 = struct.Struct("<ddd")
_F32 = struct.Struct("<f")
_F32U16X2 = struct.Struct("<fHH")
_CDR_LE = b"\x00\x01\x00\x00"  # encapsulation: plain CDR (XCDR1), little endian, no options
_POSE_COLUMNS = [STATE_X, STATE_Y, STATE_YAW, STATE_SPEED]


@dataclass(frozen=True)
class _FixedLayout:
    """One struct over a whole ArenaState whose string lengths are known: the decoder's fast path."""

    size: int  # the message's length in bytes
    struct: struct.Struct  # every field the decoder reads, padding and stamps skipped
    skeleton: Callable[[tuple[Any, ...]], Any]  # the fields that must not change (lengths, names, ...)
    expected: Any  # their values in the message the layout was learnt from
    values: Callable[[tuple[Any, ...]], tuple[Any, ...]]  # episode, step, t_max, then 8 values per UAV


class ArenaStateDecoder:
    """Reads a serialized ArenaState (a raw subscription's bytes) straight into the agents' packed state.

    Why: rclpy turns every received ArenaState into 1 + 4 * A Python message objects (about 100-200 us for
    3v3 on the project's machine), more than everything else an agent does per step; this decoder reads
    the few fields an agent needs with struct from the bytes (about 6x faster) and validates like
    ``pack_state_into``: the UAV count, each name and index in arena order, finite poses and speeds, and
    that the message ends where the last UAV ends.

    The layout is ArenaState.msg / UavState.msg in plain CDR as rmw_fastrtps writes it (4-byte
    encapsulation header 00 01 00 00, then fields aligned to their size relative to its end). Any other
    encapsulation raises UnsupportedEncoding, so a caller can fall back to ``rclpy.serialization.
    deserialize_message`` + ``pack_state_into``; tests check the two paths agree field for field, so a change
    to the messages that this decoder does not follow fails there.

    Fast path: one arena's messages all have the same frame ids and names, so every field sits at the
    same offset. A message walked and validated field by field teaches the decoder that layout; a later
    message of the same length whose lengths, names, teams and indices (the skeleton) are the same bytes is
    then read with one struct call. Anything else is walked again (and teaches the new layout).
    """

    def __init__(self, expected_names: Sequence[str]) -> None:
        self.names = list(expected_names)
        self._name_fields = [n.encode("utf-8") + b"\x00" for n in self.names]
        self.cooldown = np.zeros(len(self.names), dtype=np.int64)  # each UAV's cooldown, from decode()
        # ... and its episode return, hits and times hit (the viewer's scene; agents ignore them)
        self.returns = np.zeros(len(self.names), dtype=np.float64)
        self.hits = np.zeros(len(self.names), dtype=np.int64)
        self.times_hit = np.zeros(len(self.names), dtype=np.int64)
        self.auth = b""  # the last message's auth field as sent (uav_duel_sim.auth checks it)
        self._fast: _FixedLayout | None = None
        self._fast_auth = (0, 0)  # (offset in the message, length) of the auth bytes in the learnt layout

    def decode(self, data: bytes, out: np.ndarray) -> tuple[int, int, int]:
        """Fill ``out`` (A, >=4) like ``pack_state_into``, and ``self.cooldown``, ``.returns``, ``.hits``,
        ``.times_hit``; returns (episode, step, t_max)."""
        v = self._fast_values(data)
        return self._walk(data, out) if v is None else self._apply(v, out)

    def _fast_values(self, data: bytes) -> tuple[Any, ...] | None:
        """The values by the learnt layout, or None when `data` is laid out otherwise (walk it)."""
        if data[:4] != _CDR_LE:
            raise UnsupportedEncoding(
                f"ArenaState: CDR encapsulation {bytes(data[:4]).hex()} is not 00010000"
            )
        fast = self._fast
        if fast is not None and len(data) == fast.size:
            fields = fast.struct.unpack_from(data, 4)
            if fast.skeleton(fields) == fast.expected:
                at, k = self._fast_auth
                self.auth = bytes(data[at : at + k])
                return fast.values(fields)
        return None

    def decode_fields(self, data: bytes) -> tuple[Any, ...]:
        """The state as one flat tuple, validated as `decode`: episode, step, t_max, then for each UAV x, y,
        yaw, speed, cooldown, episode return, hits, times hit (8 values; UAV k's start at 3 + 8 k).

        The viewer's per-state path: no arrays are filled, so a state costs one struct call and a check.
        """
        v = self._fast_values(data)
        if v is not None:
            if not all(map(math.isfinite, v[3::8] + v[4::8] + v[5::8] + v[6::8])):
                raise MessageError("ArenaState holds a non-finite pose or speed")
            return v
        out = np.empty((len(self.names), 4))
        head = self._walk(data, out)
        rows = zip(
            out[:, STATE_X].tolist(), out[:, STATE_Y].tolist(), out[:, STATE_YAW].tolist(),
            out[:, STATE_SPEED].tolist(), self.cooldown.tolist(), self.returns.tolist(), self.hits.tolist(),
            self.times_hit.tolist(), strict=True,
        )  # fmt: skip
        return head + tuple(x for row in rows for x in row)

    def _apply(self, v: tuple[Any, ...], out: np.ndarray) -> tuple[int, int, int]:
        a = len(self.names)
        out[:a, STATE_X] = v[3::8]
        out[:a, STATE_Y] = v[4::8]
        out[:a, STATE_YAW] = v[5::8]
        out[:a, STATE_SPEED] = v[6::8]
        if not np.isfinite(out[:a, _POSE_COLUMNS]).all():
            raise MessageError("ArenaState holds a non-finite pose or speed")
        self.cooldown[:] = v[7::8]
        self.returns[:] = v[8::8]
        self.hits[:] = v[9::8]
        self.times_hit[:] = v[10::8]
        return v[0], v[1], v[2]

    def _walk(self, data: bytes, out: np.ndarray) -> tuple[int, int, int]:
        """Field by field, validating; a valid message's layout becomes the fast path."""
        buf = memoryview(data)[4:]
        u32 = _U32.unpack_from
        finite = math.isfinite
        names = self._name_fields
        layout: list[tuple[int, str, bool]] = []  # (offset in buf, struct code, part of the skeleton)
        try:
            (n,) = u32(buf, 8)  # header: stamp sec, nanosec, then frame_id (length with the NUL, bytes)
            layout.append((8, f"{4 + n}s", True))
            pos = (12 + n + 3) & ~3
            episode, step, t_max = _U32X3.unpack_from(buf, pos)
            (count,) = u32(buf, pos + 12)
            layout += [(pos, "III", False), (pos + 12, "4s", True)]
            pos += 16
            if count != len(names):
                raise MessageError(f"ArenaState has {count} UAVs, expected {len(names)}")
            cooldown, returns, hits, times_hit = self.cooldown, self.returns, self.hits, self.times_hit
            for k in range(count):
                pos = (pos + 3) & ~3
                (n,) = u32(buf, pos + 8)  # UavState.header.frame_id
                layout.append((pos + 8, f"{4 + n}s", True))
                pos = ((pos + 12 + n + 3) & ~3) + 8  # + episode, step
                (n,) = u32(buf, pos)
                if buf[pos + 4 : pos + 4 + n] != names[k]:
                    raise MessageError(f"ArenaState.uavs[{k}] is not {self.names[k]!r} (arena order)")
                layout.append((pos, f"{4 + n}s", True))
                pos += 4 + n
                if buf[pos + 1] != k:  # team, index
                    raise MessageError(f"ArenaState.uavs[{k}] has index {buf[pos + 1]}")
                layout.append((pos, "2s", True))
                pos = (pos + 2 + 7) & ~7
                x, y, theta = _F64X3.unpack_from(buf, pos)
                (v,) = _F32.unpack_from(buf, pos + 24)
                cooldown[k] = buf[pos + 28]
                layout.append((pos, "dddfB", False))  # pose, speed, cooldown: no gap between them
                pos = (pos + 29 + 3) & ~3  # episode_return (float32), then hits, times_hit (uint16): no gap
                returns[k], hits[k], times_hit[k] = _F32U16X2.unpack_from(buf, pos)
                layout.append((pos, "fHH", False))
                pos += 8
                if not (finite(x) and finite(y) and finite(theta) and finite(v)):
                    raise MessageError("ArenaState holds a non-finite pose or speed")
                row = out[k]
                row[STATE_X] = x
                row[STATE_Y] = y
                row[STATE_YAW] = theta
                row[STATE_SPEED] = v
            pos = (pos + 3) & ~3
            (n,) = u32(buf, pos)  # auth (uint8[]): its length is part of the skeleton, its bytes are not
            layout.append((pos, "4s", True))
            auth, auth_at = bytes(buf[pos + 4 : pos + 4 + n]), (4 + pos + 4, n)
            if len(auth) != n:
                raise MessageError("ArenaState: the serialized message is truncated")
            pos += 4 + n
        except (struct.error, IndexError):
            raise MessageError("ArenaState: the serialized message is truncated") from None
        left = len(buf) - pos
        if left < 0:
            raise MessageError("ArenaState: the serialized message is truncated")
        if left > 3:  # CDR pads the end to 4 bytes at most
            raise MessageError(f"ArenaState: {left} bytes after the last UAV, the layout is not ArenaState's")
        self._fast = _learn_layout(layout, data)
        self.auth, self._fast_auth = auth, auth_at
        return episode, step, t_max


def _learn_layout(layout: list[tuple[int, str, bool]], data: bytes) -> _FixedLayout:
    """The fast path's struct for messages laid out like `data` (fields at the offsets of `layout`)."""
    codes, cursor, item = ["<"], 0, 0
    skeleton: list[int] = []
    values: list[int] = []
    for offset, code, fixed in layout:
        if offset > cursor:
            codes.append(f"{offset - cursor}x")
        one = struct.Struct("<" + code)
        items = len(one.unpack(bytes(one.size)))
        (skeleton if fixed else values).extend(range(item, item + items))
        codes.append(code)
        item, cursor = item + items, offset + one.size
    st = struct.Struct("".join(codes))
    skel = operator.itemgetter(*skeleton)
    return _FixedLayout(len(data), st, skel, skel(st.unpack_from(data, 4)), operator.itemgetter(*values))


def take_serialized(sub: Any, limit: int) -> Iterator[tuple[bytes, dict[str, Any]]]:
    """Up to `limit` messages a raw subscription holds, oldest first, as (serialized bytes, message info).

    Why: rclpy's executor takes one message per ready subscription per wait, and a wait costs more than a
    take; a reader that drains its subscription in a loop pays a take per message.
    """
    for _ in range(limit):
        with sub.handle:
            taken = sub.handle.take_message(sub.msg_type, True)
        if taken is None:
            return
        yield taken[0], taken[1]


def deserialize_or_none(data: bytes, msg_type: type) -> object | None:
    """`msg_type` from serialized bytes, or None if they are no valid CDR of it.

    For the offline readers of bags (resim, analyze): a bag records what was on the wire, a rogue
    publisher's garbage included, and one undecodable message must not stop a whole bag's analysis.
    """
    from rclpy.serialization import deserialize_message

    try:
        return deserialize_message(data, msg_type)
    except Exception:  # rclpy raises RMWError (a RuntimeError) for bytes it cannot read
        return None


def action_from_bytes(data: bytes) -> tuple[int, int, str, int, int, bytes]:
    """(episode, step, name, action, policy_version, auth) of a serialized UavAction (a raw subscription's
    bytes); ``auth`` is the tag as sent (b"" when none; uav_duel_sim.auth checks it).

    The arena's per-message path: rclpy's typed take builds a UavAction with its header (about 20-40 us on
    the project's machine, six per step); this reads the fields with struct (a few us). The layout is
    UavAction.msg in plain CDR, as ``ArenaStateDecoder`` reads ArenaState; another encapsulation falls back
    to ``deserialize_message``. A message that does not fit the layout raises MessageError. The action is
    returned as sent (range checks are the caller's: an out-of-range action is counted, not malformed).
    """
    if data[:4] != _CDR_LE:
        from rclpy.serialization import deserialize_message

        from uav_duel_msgs.msg import UavAction

        try:
            m = deserialize_message(data, UavAction)
        except Exception as exc:  # whatever rclpy raises for bytes it cannot read
            raise MessageError(f"UavAction: not deserializable ({exc})") from None
        return m.episode, m.step, m.name, m.action, m.policy_version, bytes(m.auth)
    buf = memoryview(data)[4:]
    try:
        (n,) = _U32.unpack_from(buf, 8)  # header: stamp sec, nanosec, then frame_id (length with the NUL)
        pos = (12 + n + 3) & ~3
        episode, step, n = _U32X3.unpack_from(buf, pos)  # episode, step, len(name) + 1
        end = pos + 12 + n
        if n == 0 or buf[end - 1] != 0:
            raise MessageError("UavAction: the name is not a NUL-terminated CDR string")
        name = str(buf[pos + 12 : end - 1], "utf-8")
        action = buf[end]
        pos = (end + 1 + 3) & ~3
        version, k = _U32X2.unpack_from(buf, pos)  # policy_version, len(auth)
        pos += 8
        auth = bytes(buf[pos : pos + k])
        pos += k
        if len(auth) != k:
            raise IndexError
    except (struct.error, IndexError):
        raise MessageError("UavAction: the serialized message is truncated") from None
    except UnicodeDecodeError:
        raise MessageError("UavAction: the name is not UTF-8") from None
    if not 0 <= len(buf) - pos <= 3:  # CDR pads the end to 4 bytes at most
        raise MessageError("UavAction: the serialized message does not end where UavAction ends")
    return episode, step, name, action, version, auth


class StateBatchDecoder:
    """Reads a serialized ArenaStateBatch (the agents' raw subscription) into numpy views, validated.

    Why: the batched agents' per-step path; like ``ArenaStateDecoder`` it reads the bytes rmw_fastrtps wrote
    (plain CDR, little endian) without building rclpy's message, and checks the names (arena order), the
    team split, the array sizes, finite states and the end of the message. Another encapsulation raises
    UnsupportedEncoding (the caller deserializes and uses `state_batch_from_msg`); tests check that the two
    agree field for field.
    """

    def __init__(self, expected_names: Sequence[str], n_red: int) -> None:
        self.names = list(expected_names)
        self.n_red = n_red
        self._name_fields = [n.encode("utf-8") + b"\x00" for n in self.names]
        # the last message's env_ids (uint32 view, empty = rows 0..N-1): agents ignore it, the viewer
        # finds arena k's row with it (a replayed recorder's subset)
        self.env_ids: np.ndarray = np.zeros(0, np.uint32)
        self.auth = b""  # the last message's auth field as sent (uav_duel_sim.auth checks it)

    def decode(self, data: bytes) -> tuple[int, int, int, np.ndarray, np.ndarray, int]:
        """(episode, step, t_max, state (N, A, 4) float64, cooldown (N, A) uint8, opponent_phase): the
        arrays are read-only views of `data`; ``self.env_ids`` is set too."""
        if data[:4] != _CDR_LE:
            raise UnsupportedEncoding(
                f"ArenaStateBatch: CDR encapsulation {bytes(data[:4]).hex()} is not 00010000"
            )
        buf = memoryview(data)[4:]
        u32 = _U32.unpack_from
        a = len(self.names)
        try:
            (n,) = u32(buf, 8)  # header: stamp, then frame_id (length with the NUL)
            pos = (12 + n + 3) & ~3
            episode, step, t_max, n_envs, phase = _U32X5.unpack_from(buf, pos)
            if n_envs > MAX_ENVS:  # before any view, finite check or hash of its arrays
                raise MessageError(f"ArenaStateBatch.n_envs is {n_envs}, more than {MAX_ENVS}")
            (k,) = u32(buf, pos + 20)  # env_ids
            if k not in (0, n_envs):
                raise MessageError(f"ArenaStateBatch.env_ids has {k} values, expected {n_envs} (or none)")
            env_ids = np.frombuffer(data, np.uint32, k, 4 + pos + 24)
            pos += 24 + 4 * k
            (count,) = u32(buf, pos)
            if count != a:
                raise MessageError(f"ArenaStateBatch has {count} UAVs, expected {a}")
            pos += 4
            for j, want in enumerate(self._name_fields):
                pos = (pos + 3) & ~3
                (n,) = u32(buf, pos)
                if buf[pos + 4 : pos + 4 + n] != want:
                    raise MessageError(f"ArenaStateBatch.names[{j}] is not {self.names[j]!r} (arena order)")
                pos += 4 + n
            pos = (pos + 1) & ~1
            if buf[pos] | (buf[pos + 1] << 8) != self.n_red:
                raise MessageError(f"ArenaStateBatch.n_red is not {self.n_red}")
            pos = (pos + 2 + 3) & ~3
            (count,) = u32(buf, pos)
            if count != n_envs * a * 4 or count == 0:
                raise MessageError(f"ArenaStateBatch.state has {count} values, expected {n_envs * a * 4}")
            pos = (pos + 4 + 7) & ~7
            state = np.frombuffer(data, np.float64, count, 4 + pos).reshape(n_envs, a, 4)
            pos = (pos + 8 * count + 3) & ~3
            (count,) = u32(buf, pos)
            if count != n_envs * a:
                raise MessageError(f"ArenaStateBatch.cooldown has {count} values, expected {n_envs * a}")
            cooldown = np.frombuffer(data, np.uint8, count, 8 + pos).reshape(n_envs, a)
            pos = (pos + 4 + count + 3) & ~3
            (count,) = u32(buf, pos)  # auth
            auth = bytes(buf[pos + 4 : pos + 4 + count])
            if len(auth) != count:
                raise MessageError("ArenaStateBatch: the serialized message is truncated")
            pos += 4 + count
        except (struct.error, IndexError, ValueError) as exc:
            if isinstance(exc, MessageError):
                raise
            raise MessageError("ArenaStateBatch: the serialized message is truncated") from None
        if not 0 <= len(buf) - pos <= 3:  # CDR pads the end to 4 bytes at most
            raise MessageError("ArenaStateBatch: the serialized message does not end where its layout ends")
        if not np.isfinite(state).all():
            raise MessageError("ArenaStateBatch.state holds NaN or inf")
        self.env_ids, self.auth = env_ids, auth
        return episode, step, t_max, state, cooldown, phase


@dataclass
class ActionBatchArrays:
    """An ActionBatch's fields (`actions` and `log_probs` are read-only views of the bytes when decoded)."""

    episode: int
    step: int
    name: str
    policy_version: int
    env_ids: np.ndarray  # (k,) uint32: empty unless a recorder kept a subset of arenas
    actions: np.ndarray  # (N,) uint8, as sent (range checks are the caller's)
    log_probs: np.ndarray  # (N,) or (0,) float32, as sent
    auth: bytes = b""  # the tag as sent (uav_duel_sim.auth checks it)


def action_batch_from_bytes(data: bytes) -> ActionBatchArrays:
    """A serialized ActionBatch (the arena's raw subscription) read without building rclpy's message.

    The layout is ActionBatch.msg in plain CDR, as ``action_from_bytes`` reads UavAction; another
    encapsulation falls back to ``deserialize_message``. Bytes that do not fit the layout raise MessageError;
    values are returned as sent (the arena checks sizes, ranges and log-probabilities and counts each reason).
    """
    if data[:4] != _CDR_LE:
        from rclpy.serialization import deserialize_message

        try:
            m = deserialize_message(data, ActionBatch)
        except Exception as exc:  # whatever rclpy raises for bytes it cannot read
            raise MessageError(f"ActionBatch: not deserializable ({exc})") from None
        return ActionBatchArrays(
            m.episode, m.step, m.name, m.policy_version,
            np.asarray(m.env_ids, np.uint32), np.frombuffer(m.actions, np.uint8),
            np.asarray(m.log_probs, np.float32), bytes(m.auth),
        )  # fmt: skip
    buf = memoryview(data)[4:]
    u32 = _U32.unpack_from
    try:
        (n,) = u32(buf, 8)
        pos = (12 + n + 3) & ~3
        episode, step, n = _U32X3.unpack_from(buf, pos)  # episode, step, len(name) + 1
        end = pos + 12 + n
        if n == 0 or buf[end - 1] != 0:
            raise MessageError("ActionBatch: the name is not a NUL-terminated CDR string")
        name = str(buf[pos + 12 : end - 1], "utf-8")
        pos = (end + 3) & ~3
        version, k = _U32X2.unpack_from(buf, pos)
        env_ids = np.frombuffer(data, np.uint32, k, 4 + pos + 8)
        pos += 8 + 4 * k
        (k,) = u32(buf, pos)
        actions = np.frombuffer(data, np.uint8, k, 4 + pos + 4)
        pos = (pos + 4 + k + 3) & ~3
        (k,) = u32(buf, pos)
        log_probs = np.frombuffer(data, np.float32, k, 4 + pos + 4)
        pos += 4 + 4 * k
        (k,) = u32(buf, pos)
        auth = bytes(buf[pos + 4 : pos + 4 + k])
        pos += 4 + k
        if len(auth) != k:
            raise IndexError
    except UnicodeDecodeError:
        raise MessageError("ActionBatch: the name is not UTF-8") from None
    except (struct.error, IndexError, ValueError) as exc:
        if isinstance(exc, MessageError):
            raise
        raise MessageError("ActionBatch: the serialized message is truncated") from None
    if not 0 <= len(buf) - pos <= 3:
        raise MessageError("ActionBatch: the serialized message does not end where ActionBatch ends")
    return ActionBatchArrays(episode, step, name, version, env_ids, actions, log_probs, auth)
