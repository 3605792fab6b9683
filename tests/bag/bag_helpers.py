"""Helpers of the bag tests: a bag written straight from the fake arena's stream, and field-by-field
comparison of messages decoded by different libraries (rclpy, rosbags, mcap-ros2)."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import Any

import numpy as np
from fake_arena import message_stream, topic_specs
from rclpy.serialization import serialize_message

from uav_duel_sim import convert, ros_topics
from uav_duel_sim.bag.mcap_bag import BagWriter, TopicInfo
from uav_duel_sim.bag.qos import profile_dict
from uav_duel_sim.core.params import ArenaParams

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "core"))  # the spec's naive oracle
from arena_reference import RefState, ref_step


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
    return [(ros_topics.arena_topic(namespace, t), m) for t, m in message_stream(episodes, seed)]


def write_fake_bag(bag: Path, episodes: int, seed: int, **writer_kw: Any) -> list[tuple[str, bytes]]:
    """The fake arena's messages written directly (no DDS) with the specs' QoS; returns (topic, bytes)."""
    specs = topic_specs(ArenaParams().names)
    sent: list[tuple[str, bytes]] = []
    with BagWriter(bag, **writer_kw) as w:
        for k, (topic, msg) in enumerate(message_stream(episodes, seed)):
            full = ros_topics.arena_topic("", topic)
            spec = specs[topic]
            w.add_topic(TopicInfo(full, spec.type_name, [profile_dict(spec.qos)]))
            data = serialize_message(msg)
            w.write(full, data, log_time=1_700_000_000_000_000_000 + k * 100_000)
            sent.append((full, data))
    return sent


def reference_episodes(stream: list[tuple[str, Any]], params: ArenaParams | None = None) -> dict[int, dict]:
    """What the spec says happened in each episode of a fake arena stream, independently of the core: the
    naive oracle (tests/core/arena_reference.py) stepped from the episode's first ArenaState with the
    UavActions sent. Per episode: "states" (a RefState after each step, step 0 first), per-UAV "returns",
    "hits", "misses" (cooling shots included, as EpisodeResult counts them), "times_hit", the team
    returns and the "winner" by the spec's rule (§8)."""
    p = params or ArenaParams()
    first: dict[int, Any] = {}
    actions: dict[tuple[int, int], dict[str, int]] = {}
    for topic, msg in stream:
        if topic.endswith(ros_topics.ARENA_STATE_TOPIC) and msg.step == 0:
            first[msg.episode] = convert.state_from_msg(msg, p.names)
        elif topic.endswith(ros_topics.ACTIONS_TOPIC):
            actions.setdefault((msg.episode, msg.step), {})[msg.name] = msg.action
    out: dict[int, dict] = {}
    for ep, st in first.items():
        ref = RefState(st.pos.tolist(), st.yaw.tolist(), st.speed.tolist(), st.cooldown.tolist())
        tot = {k: [0] * p.n_agents for k in ("hits", "misses", "times_hit")}
        states = [ref]
        for t in range(p.t_max):
            ref, _, ev = ref_step(p, ref, [actions[ep, t][n] for n in p.names])
            states.append(ref)
            for i in range(p.n_agents):
                tot["hits"][i] += ev["hits"][i]
                tot["misses"][i] += ev["missed"][i] + ev["cooldown_fire"][i]
                tot["times_hit"][i] += ev["times_hit"][i]
        red, blue = sum(ref.returns[: p.n_red]), sum(ref.returns[p.n_red :])
        winner = "red" if red - blue > p.draw_tol else "blue" if blue - red > p.draw_tol else "draw"
        out[ep] = {"states": states, "returns": ref.returns, **tot, "red_return": red, "blue_return": blue,
                   "winner": winner}  # fmt: skip
    return out
