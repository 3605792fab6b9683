"""What a Foxglove client may publish into the ROS graph through the viewer: a person's UAV commands only.

No rclpy (the viewer node forwards what this accepts). The viewer advertises the SDK's client-publish
capability only when it is given UAVs to take commands for (``command_uavs``, docs/play.md); then a client
may advertise a channel on exactly those UAVs' ``uav/<name>/cmd_vel`` (geometry_msgs/Twist) and
``uav/<name>/fire`` (std_msgs/Bool) topics, in ``json`` (the Foxglove app's Teleop and Publish panels on a
non-ROS server) or ``cdr`` encoding. Every other advertisement is refused with its reason, and every
message on a refused or unknown channel is dropped; each is counted (`ClientCommands.counts`).

A payload must decode to the advertised type with finite numbers; json fields that are absent are 0 / false,
as the app leaves them out; a bad payload is refused and counted, never forwarded.
"""

from __future__ import annotations

import json
import math
import struct
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from uav_duel_sim import ros_topics

ENCODINGS = ("json", "cdr")  # what the viewer tells clients it accepts (the app picks the first it speaks)
# The schema names a client may give for each type: ROS 2's and ROS 1's spelling (the app's Teleop panel
# and Publish panel use either, by data source).
SCHEMA_NAMES = {
    ros_topics.TWIST_TYPE: ("geometry_msgs/msg/Twist", "geometry_msgs/Twist"),
    ros_topics.BOOL_TYPE: ("std_msgs/msg/Bool", "std_msgs/Bool"),
}
REASONS = ("topic", "schema", "encoding", "channel", "payload")
_TWIST_CDR = struct.Struct("<6d")  # Vector3 linear, Vector3 angular; after the 4-byte encapsulation header
_TWIST_CDR_BE = struct.Struct(">6d")


class CommandRefused(ValueError):
    """A client's advertisement or message that is not forwarded; `reason` is one of REASONS."""

    def __init__(self, reason: str, text: str) -> None:
        super().__init__(text)
        self.reason = reason


@dataclass(frozen=True)
class Twist:
    linear: tuple[float, float, float]
    angular: tuple[float, float, float]


@dataclass(frozen=True)
class Bool:
    data: bool


Command = Twist | Bool


def command_topics(
    namespaces: Iterable[str], uavs: Iterable[str], node_namespace: str = "/"
) -> dict[str, str]:
    """Absolute command topic -> its type name, for every UAV in `uavs` of every arena namespace."""
    out: dict[str, str] = {}
    for ns in namespaces:
        for uav in uavs:
            out[ros_topics.arena_topic(ns, ros_topics.uav_cmd_vel_topic(uav), node_namespace)] = (
                ros_topics.TWIST_TYPE
            )
            out[ros_topics.arena_topic(ns, ros_topics.uav_fire_topic(uav), node_namespace)] = (
                ros_topics.BOOL_TYPE
            )
    return out


def _finite(values: tuple[float, ...], what: str) -> tuple[float, ...]:
    if not all(math.isfinite(v) for v in values):
        raise CommandRefused("payload", f"{what}: a value is not a finite number: {values}")
    return values


def _json_number(obj: Any, key: str, what: str) -> float:
    v = obj.get(key, 0.0)
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise CommandRefused("payload", f"{what}.{key}: {v!r} is not a number")
    return float(v)


def _json_vector(msg: dict[str, Any], key: str) -> tuple[float, float, float]:
    vec = msg.get(key, {})
    if not isinstance(vec, dict):
        raise CommandRefused("payload", f"Twist.{key}: {vec!r} is not an object")
    x, y, z = (_json_number(vec, k, f"Twist.{key}") for k in "xyz")
    return x, y, z


def decode(type_name: str, encoding: str, data: bytes) -> Command:
    """The command in a client's payload (raises CommandRefused, reason payload)."""
    if encoding == "json":
        try:
            msg = json.loads(data)
        except (UnicodeDecodeError, ValueError) as e:
            raise CommandRefused("payload", f"not JSON: {e}") from None
        if not isinstance(msg, dict):
            raise CommandRefused("payload", f"expected a JSON object, got {type(msg).__name__}")
        if type_name == ros_topics.TWIST_TYPE:
            lin, ang = _json_vector(msg, "linear"), _json_vector(msg, "angular")
            _finite((*lin, *ang), "Twist")
            return Twist(lin, ang)
        v = msg.get("data", False)
        if not isinstance(v, bool):
            raise CommandRefused("payload", f"Bool.data: {v!r} is not true or false")
        return Bool(v)
    # cdr: 4-byte encapsulation header (00 01 little endian, 00 00 big endian), then the fields
    if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
        raise CommandRefused("payload", "not CDR (no plain CDR encapsulation header)")
    if type_name == ros_topics.TWIST_TYPE:
        fmt = _TWIST_CDR if data[1] == 1 else _TWIST_CDR_BE
        if len(data) < 4 + fmt.size:
            raise CommandRefused("payload", f"a Twist is {4 + fmt.size} bytes of CDR, got {len(data)}")
        v = _finite(fmt.unpack_from(data, 4), "Twist")
        return Twist((v[0], v[1], v[2]), (v[3], v[4], v[5]))
    if len(data) < 5 or data[4] > 1:
        raise CommandRefused("payload", "a Bool is one byte 0 or 1 after the CDR header")
    return Bool(bool(data[4]))


class ClientCommands:
    """The client channels accepted for forwarding, and the counts of what was refused and why.

    Called from the SDK's thread (its listener); the viewer node publishes what `message` returns.
    """

    def __init__(self, topics: dict[str, str]) -> None:
        self.topics = dict(topics)  # absolute topic -> type name
        self._channels: dict[
            tuple[int, int], tuple[str, str, str]
        ] = {}  # (client, channel) -> topic, type, enc
        self.counts: dict[str, int] = {"advertised": 0, "forwarded": 0}
        self.counts.update({f"refused_{r}": 0 for r in REASONS})

    def refused(self) -> int:
        return sum(self.counts[f"refused_{r}"] for r in REASONS)

    def _refuse(self, reason: str, text: str) -> CommandRefused:
        self.counts[f"refused_{reason}"] += 1
        return CommandRefused(reason, text)

    def advertise(self, client: int, channel: int, topic: str, encoding: str, schema_name: str) -> None:
        """Accept a client's channel, or raise CommandRefused saying why (counted)."""
        type_name = self.topics.get(topic)
        if type_name is None:
            allowed = ", ".join(sorted(self.topics)) or "none (no command_uavs)"
            raise self._refuse("topic", f"{topic!r} takes no client messages (allowed: {allowed})")
        if schema_name not in SCHEMA_NAMES[type_name]:
            raise self._refuse("schema", f"{topic} takes {type_name}, not {schema_name!r}")
        if encoding not in ENCODINGS:
            raise self._refuse(
                "encoding", f"{topic}: encoding {encoding!r} is not one of {', '.join(ENCODINGS)}"
            )
        self._channels[(client, channel)] = (topic, type_name, encoding)
        self.counts["advertised"] += 1

    def unadvertise(self, client: int, channel: int) -> None:
        self._channels.pop((client, channel), None)

    def message(self, client: int, channel: int, data: bytes) -> tuple[str, Command]:
        """The topic and command of a client's message, or CommandRefused (counted)."""
        entry = self._channels.get((client, channel))
        if entry is None:
            raise self._refuse("channel", f"client {client} channel {channel}: not an accepted channel")
        topic, type_name, encoding = entry
        try:
            cmd = decode(type_name, encoding, data)
        except CommandRefused as e:
            raise self._refuse(e.reason, f"{topic}: {e}") from None
        self.counts["forwarded"] += 1
        return topic, cmd
