"""Helpers of the bag tests: a bag written straight from the fake arena's stream, and field-by-field
comparison of messages decoded by different libraries (rclpy, rosbags, mcap-ros2)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
from fake_arena import message_stream, topic_specs
from rclpy.serialization import serialize_message

from uav_duel_sim import ros_io
from uav_duel_sim.bag.mcap_bag import BagWriter, TopicInfo
from uav_duel_sim.bag.qos import profile_dict
from uav_duel_sim.core.params import ArenaParams


def norm(value: Any) -> Any:
    """A decoded message as nested dicts/lists of Python scalars, whichever library decoded it."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):  # rosbags
        # Field names are lower case in ROS 2; rosbags also lists the constants (upper case) as fields.
        return {
            f.name: norm(getattr(value, f.name))
            for f in dataclasses.fields(value)
            if f.name != "__msgtype__" and not f.name.isupper()
        }
    if hasattr(value, "get_fields_and_field_types"):  # rclpy
        return {f: norm(getattr(value, f)) for f in value.get_fields_and_field_types()}
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if isinstance(value, np.ndarray):
        return norm(value.tolist())
    if hasattr(value, "tolist"):  # array.array, numpy scalars
        return norm(value.tolist())
    if isinstance(value, (list, tuple)):
        return [norm(v) for v in value]
    if isinstance(value, (bool, int, float, str)) or value is None:
        return value
    slots = getattr(type(value), "__slots__", None)  # mcap_ros2's dynamic classes
    if slots:
        return {s: norm(getattr(value, s)) for s in slots}
    raise TypeError(f"cannot normalise {type(value)}")


def fake_stream(episodes: int, seed: int, namespace: str = "") -> list[tuple[str, Any]]:
    """(absolute topic, message) of the fake arena, in publication order."""
    return [(ros_io.arena_topic(namespace, t), m) for t, m in message_stream(episodes, seed)]


def write_fake_bag(bag: Path, episodes: int, seed: int, **writer_kw: Any) -> list[tuple[str, bytes]]:
    """The fake arena's messages written directly (no DDS) with the specs' QoS; returns (topic, bytes)."""
    specs = topic_specs(ArenaParams().names)
    sent: list[tuple[str, bytes]] = []
    with BagWriter(bag, **writer_kw) as w:
        for k, (topic, msg) in enumerate(message_stream(episodes, seed)):
            full = ros_io.arena_topic("", topic)
            spec = specs[topic]
            w.add_topic(TopicInfo(full, spec.type_name, [profile_dict(spec.qos)]))
            data = serialize_message(msg)
            w.write(full, data, log_time=1_700_000_000_000_000_000 + k * 100_000)
            sent.append((full, data))
    return sent
