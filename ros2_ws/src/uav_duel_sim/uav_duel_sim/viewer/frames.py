"""State messages -> ArenaFrame: one small function per message type the viewer can draw from.

Each function takes the serialized message (a raw subscription's bytes), the index of the arena to draw
and the per-arena decoding state, and returns that arena's frame, or None if the message does not hold
that arena. ``STATE_DECODERS`` maps a type name to its function; the viewer draws from the state topic of
each arena namespace whose type is in it (``ros_io.arena_topic_specs``, group "states"). A message type
that carries many arenas per step adds its function here and its TopicSpec to ros_io: nothing else.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from rclpy.serialization import deserialize_message

from uav_duel_msgs.msg import ArenaState
from uav_duel_sim import ros_io
from uav_duel_sim.core.observation import STATE_SPEED, STATE_X, STATE_Y, STATE_YAW
from uav_duel_sim.viewer.scene import ArenaFrame

ARENA_STATE_TYPE = "uav_duel_msgs/msg/ArenaState"


def frame_from_arena_state(data: bytes, arena_index: int, dec: ros_io.ArenaStateDecoder) -> ArenaFrame | None:
    """ArenaState holds one arena (index 0). Read with ros_io's struct decoder (validated: names in
    arena order, finite poses); another CDR encapsulation falls back to rclpy's deserialization."""
    if arena_index != 0:
        return None
    packed = np.empty((len(dec.names), 4))
    try:
        episode, step, t_max = dec.decode(data, packed)
    except ros_io.UnsupportedEncoding:
        try:
            msg = deserialize_message(data, ArenaState)
        except Exception as exc:  # rclpy raises RMWError (a RuntimeError) for bytes it cannot read
            raise ros_io.MessageError(f"ArenaState: not deserializable ({exc})") from None
        ros_io.pack_state_into(msg, packed, dec.names)
        uavs = msg.uavs
        return ArenaFrame(
            int(msg.episode), int(msg.step), int(msg.t_max), packed[:, [STATE_X, STATE_Y]],
            packed[:, STATE_YAW], packed[:, STATE_SPEED], np.array([u.cooldown for u in uavs]),
            np.array([u.episode_return for u in uavs]), np.array([u.hits for u in uavs]),
            np.array([u.times_hit for u in uavs]),
        )  # fmt: skip
    # Views of `packed` (new per message) for the pose; copies of the decoder's reused arrays.
    return ArenaFrame(
        episode, step, t_max, packed[:, STATE_X : STATE_Y + 1], packed[:, STATE_YAW], packed[:, STATE_SPEED],
        dec.cooldown.copy(), dec.returns.copy(), dec.hits.copy(), dec.times_hit.copy(),
    )  # fmt: skip


StateDecoder = Callable[[bytes, int, ros_io.ArenaStateDecoder], "ArenaFrame | None"]
STATE_DECODERS: dict[str, StateDecoder] = {
    ARENA_STATE_TYPE: frame_from_arena_state,
}
