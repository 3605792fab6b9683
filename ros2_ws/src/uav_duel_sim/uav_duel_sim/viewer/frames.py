"""State messages -> ArenaFrame: one small function per message type the viewer can draw from.

Each function takes the serialized message (a raw subscription's bytes), the index of the arena to draw
and the per-arena decoding state, and returns that arena's frame, or None if the message does not hold
that arena. ``STATE_DECODERS`` maps a type name to its StateReader (that function and how to make the
decoding state); the viewer draws from the state topic of
each arena namespace whose type is in it (``ros_io.arena_topic_specs``, group "states"). A message type
that carries many arenas per step adds its function here and its TopicSpec to ros_io: nothing else.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from rclpy.serialization import deserialize_message

from uav_duel_msgs.msg import ArenaState
from uav_duel_sim import ros_io
from uav_duel_sim.viewer.scene import ArenaFrame

ARENA_STATE_TYPE = "uav_duel_msgs/msg/ArenaState"


def frame_from_arena_state(data: bytes, arena_index: int, dec: ros_io.ArenaStateDecoder) -> ArenaFrame | None:
    """ArenaState holds one arena (index 0). Read with ros_io's struct decoder (validated: names in
    arena order, finite poses); another CDR encapsulation falls back to rclpy's deserialization."""
    if arena_index != 0:
        return None
    try:
        return ArenaFrame.from_fields(dec.decode_fields(data))
    except ros_io.UnsupportedEncoding:
        try:
            msg = deserialize_message(data, ArenaState)
        except Exception as exc:  # rclpy raises RMWError (a RuntimeError) for bytes it cannot read
            raise ros_io.MessageError(f"ArenaState: not deserializable ({exc})") from None
        st = ros_io.state_from_msg(msg, dec.names)  # validated: names in order, finite values
        u = msg.uavs
        return ArenaFrame(
            int(msg.episode), int(msg.step), int(msg.t_max), st.pos[:, 0].tolist(), st.pos[:, 1].tolist(),
            st.yaw.tolist(), st.speed.tolist(), st.cooldown.tolist(), [x.episode_return for x in u],
            [x.hits for x in u], [x.times_hit for x in u],
        )  # fmt: skip


@dataclass(frozen=True)
class StateReader:
    """How the viewer reads one state message type: per-arena decoding state, and the frame function."""

    make: Callable[[list[str]], Any]  # the decoding state of one arena, from its UAV names
    frame: Callable[[bytes, int, Any], ArenaFrame | None]  # (bytes, arena_index, state) -> frame or None


STATE_DECODERS: dict[str, StateReader] = {
    ARENA_STATE_TYPE: StateReader(ros_io.ArenaStateDecoder, frame_from_arena_state),
}
