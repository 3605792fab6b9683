"""State messages -> ArenaFrame: one small function per message type the viewer can draw from.

Each function takes the serialized message (a raw subscription's bytes), the index of the arena to draw
and the per-arena decoding state, and returns that arena's frame, or None if the message does not hold
that arena. ``STATE_DECODERS`` maps a type name to its StateReader (that function, how to make the
decoding state from the arena's ArenaParams, and what the last message held); the viewer draws from the
state topics of each arena namespace whose type is in it (``ros_topics.arena_topic_specs``, group "states"):
ArenaState (one arena) and ArenaStateBatch (N arenas, ``n_envs`` > 1).

ArenaStateBatch carries poses and cooldowns but no hit counters (docs/arena-node.md), so its reader keeps
them itself for the arena it draws: a shot (the cooldown restarted, as scene.py reads it) is judged by the
core's own firing test (``BatchArena.shot_test``) on the state it was judged on, and the hits and times hit
it adds make the frame's counters. That needs every step of the episode; a step the viewer did not take
(state_depth overflowed) loses its hits. Returns are not in the message: NaN (drawn as "n/a").
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from rclpy.serialization import deserialize_message

from uav_duel_msgs.msg import ArenaState, ArenaStateBatch
from uav_duel_sim import cdr, convert
from uav_duel_sim.core.arena import BatchArena
from uav_duel_sim.core.params import ArenaParams
from uav_duel_sim.viewer.scene import ArenaFrame

ARENA_STATE_TYPE = "uav_duel_msgs/msg/ArenaState"
ARENA_STATE_BATCH_TYPE = "uav_duel_msgs/msg/ArenaStateBatch"


def frame_from_arena_state(data: bytes, arena_index: int, dec: cdr.ArenaStateDecoder) -> ArenaFrame | None:
    """ArenaState holds one arena (index 0). Read with cdr's struct decoder (validated: names in
    arena order, finite poses); another CDR encapsulation falls back to rclpy's deserialization."""
    if arena_index != 0:
        return None
    try:
        return ArenaFrame.from_fields(dec.decode_fields(data))
    except cdr.UnsupportedEncoding:
        try:
            msg = deserialize_message(data, ArenaState)
        except Exception as exc:  # rclpy raises RMWError (a RuntimeError) for bytes it cannot read
            raise convert.MessageError(f"ArenaState: not deserializable ({exc})") from None
        st = convert.state_from_msg(msg, dec.names)  # validated: names in order, finite values
        u = msg.uavs
        return ArenaFrame(
            int(msg.episode), int(msg.step), int(msg.t_max), st.pos[:, 0].tolist(), st.pos[:, 1].tolist(),
            st.yaw.tolist(), st.speed.tolist(), st.cooldown.tolist(), [x.episode_return for x in u],
            [x.hits for x in u], [x.times_hit for x in u],
        )  # fmt: skip


class StateBatchFrames:
    """The decoding state of one drawn arena of an ArenaStateBatch: cdr's decoder (the agents'), and
    the hit counters of the drawn arena's episode, kept from the core's firing test (module docstring)."""

    def __init__(self, p: ArenaParams) -> None:
        self.p = p
        self.decoder = cdr.StateBatchDecoder(p.names, p.n_red)
        self.judge = BatchArena(p, n_envs=1)  # the core's test, on one arena's state
        self.judge.reset(seed=0)  # (any state: shot_test overwrites it with the judged one)
        # cooldown == t_cool after a step: its UAV shot (or, cooldown_starts_on "hit", hit) in that step
        self.cool = p.t_cool if p.t_cool > 0 else -1
        self.arena_ids: np.ndarray | None = None  # arenas the last message held (None: none decoded yet)
        self.key: tuple[int, int] | None = None  # (episode, step) of the drawn arena's last frame
        self.prev_state: np.ndarray | None = None  # its (A, 4) state: "before_move" judges on it
        self.hits = [0] * p.n_agents
        self.times_hit = [0] * p.n_agents
        self.unjudged = 0  # shot steps not judged: the state before them was not seen ("before_move")

    def read(self, data: bytes) -> tuple[int, int, int, np.ndarray, np.ndarray, np.ndarray]:
        """(episode of row 0, step, t_max, state (N, A, 4), cooldown (N, A), arena id of each row)."""
        try:
            episode, step, t_max, state, cooldown, _ = self.decoder.decode(data)
            n = state.shape[0]
            ids = self.decoder.env_ids
            return episode, step, t_max, state, cooldown, ids if ids.size else np.arange(n)
        except cdr.UnsupportedEncoding:
            try:
                msg = deserialize_message(data, ArenaStateBatch)
            except Exception as exc:  # rclpy raises RMWError (a RuntimeError) for bytes it cannot read
                raise convert.MessageError(f"ArenaStateBatch: not deserializable ({exc})") from None
            b = convert.state_batch_from_msg(msg, self.p.names)  # validated as the decoder validates
            if b.n_red != self.p.n_red:
                raise convert.MessageError(f"ArenaStateBatch.n_red is not {self.p.n_red}") from None
            return b.episode, b.step, b.t_max, b.state, b.cooldown, b.env_ids

    def frame(self, data: bytes, arena_index: int) -> ArenaFrame | None:
        episode, step, t_max, state, cooldown, ids = self.read(data)
        self.arena_ids = ids
        rows = np.flatnonzero(ids == arena_index)
        if rows.size == 0:
            return None
        s, cool = state[rows[0]], cooldown[rows[0]].tolist()
        ep = int(convert.round_episodes(episode, np.asarray([arena_index]))[0])
        key = (ep, step)
        if key != self.key:  # a re-sent state (the lockstep's) adds nothing
            if step == 0 or self.key is None or self.key[0] != ep:
                self.hits, self.times_hit = [0] * len(cool), [0] * len(cool)
            if step > 0 and self.cool in cool:
                before = self.p.fire_timing == "before_move"
                consecutive = self.key == (ep, step - 1)
                self._judge(self.prev_state if before else s, cool, before and not consecutive)
            self.key, self.prev_state = key, np.array(s)
        return ArenaFrame(
            ep, step, t_max, s[:, 0].tolist(), s[:, 1].tolist(), s[:, 2].tolist(), s[:, 3].tolist(), cool,
            [math.nan] * len(cool), list(self.hits), list(self.times_hit),
        )  # fmt: skip

    def _judge(self, s: np.ndarray | None, cool: list[int], missing: bool) -> None:
        """Add the hits of the shots in `cool` (their cooldown just restarted), judged on state `s`."""
        if missing or s is None:
            self.unjudged += 1  # the state they were judged on was not seen: drawn as misses
            return
        in_cone, target = self.judge.shot_test(s[None])
        for i, c in enumerate(cool):
            # with cooldown_starts_on "hit" only a hit restarts the cooldown: the test names the victim
            if c == self.cool and (in_cone[0, i] or self.p.cooldown_starts_on == "hit"):
                self.hits[i] += 1
                victim = int(target[0, i])
                if victim < len(self.times_hit):  # (always: the nearest opponent is a UAV)
                    self.times_hit[victim] += 1

    def holds(self) -> str:
        """What the last message held, for a warning."""
        ids = self.arena_ids
        if ids is None:
            return "no message yet"
        if ids.size and ids[-1] == ids.size - 1:  # env_ids rise strictly: this is 0..N-1
            return f"arenas 0..{ids.size - 1} (n_envs {ids.size})"
        return f"arenas {ids.tolist()}"

    def arenas(self) -> list[int] | None:
        """The arena ids the last message held (None before the first)."""
        return None if self.arena_ids is None else self.arena_ids.tolist()


def frame_from_state_batch(data: bytes, arena_index: int, dec: StateBatchFrames) -> ArenaFrame | None:
    """Arena `arena_index` of an ArenaStateBatch (None if the message does not hold it)."""
    return dec.frame(data, arena_index)


@dataclass(frozen=True)
class StateReader:
    """How the viewer reads one state message type: per-arena decoding state, and the frame function."""

    make: Callable[[ArenaParams], Any]  # the decoding state of one arena, from its ArenaParams
    frame: Callable[[bytes, int, Any], ArenaFrame | None]  # (bytes, arena_index, state) -> frame or None
    holds: Callable[[Any], str]  # what the last message held (the warning when it lacks the drawn arena)
    arenas: Callable[[Any], list[int] | None]  # the arenas it held (None: not known, any index is taken)


STATE_DECODERS: dict[str, StateReader] = {
    ARENA_STATE_TYPE: StateReader(
        lambda p: cdr.ArenaStateDecoder(p.names), frame_from_arena_state, lambda _d: "arena 0 only",
        lambda _d: None,
    ),
    ARENA_STATE_BATCH_TYPE: StateReader(
        StateBatchFrames, frame_from_state_batch, StateBatchFrames.holds, StateBatchFrames.arenas
    ),
}  # fmt: skip
