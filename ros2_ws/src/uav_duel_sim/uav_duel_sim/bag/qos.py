"""rclpy QoS <-> the ``offered_qos_profiles`` entries rosbag2 stores (metadata version 9, Jazzy).

Kept apart from `schema` because it needs rclpy; `schema.dump_qos_profiles` turns the list into the
channel metadata string.
"""

from __future__ import annotations

from typing import Any

from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy

from .schema import INFINITE_DURATION, SchemaError

__all__ = ["profile_dict", "qos_from_profile_dict", "replay_qos"]

_INT64_MAX = 2**63 - 1


def _duration(d: Duration) -> dict[str, int]:
    ns = int(d.nanoseconds)
    if ns >= _INT64_MAX:
        return dict(INFINITE_DURATION)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def profile_dict(qos: QoSProfile) -> dict[str, Any]:
    """One offered QoS profile as rosbag2 writes it (keys in rosbag2's order)."""
    return {
        "history": qos.history.name.lower(),
        "depth": int(qos.depth),
        "reliability": qos.reliability.name.lower(),
        "durability": qos.durability.name.lower(),
        "deadline": _duration(qos.deadline),
        "lifespan": _duration(qos.lifespan),
        "liveliness": qos.liveliness.name.lower(),
        "liveliness_lease_duration": _duration(qos.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(qos.avoid_ros_namespace_conventions),
    }


def _policy(enum: Any, value: Any, field: str) -> Any:
    if isinstance(value, int) and not isinstance(value, bool):  # metadata version <= 8 wrote numbers
        return enum(value)
    try:
        return enum[str(value).upper()]
    except KeyError:
        raise SchemaError(f"offered_qos_profiles: unknown {field} {value!r}") from None


def _to_duration(value: Any, field: str) -> Duration:
    try:
        sec, nsec = int(value["sec"]), int(value["nsec"])
    except (TypeError, KeyError, ValueError):
        raise SchemaError(f"offered_qos_profiles: {field} must be a mapping with sec and nsec") from None
    if (sec, nsec) == (
        INFINITE_DURATION["sec"],
        INFINITE_DURATION["nsec"],
    ) or sec * 10**9 + nsec >= _INT64_MAX:
        return Duration(nanoseconds=_INT64_MAX)
    return Duration(seconds=sec, nanoseconds=nsec)


def qos_from_profile_dict(d: dict[str, Any]) -> QoSProfile:
    """A QoSProfile from one recorded profile (unknown history -> keep_last 1, as rosbag2 defaults)."""
    history = _policy(HistoryPolicy, d.get("history", "keep_last"), "history")
    depth = int(d.get("depth", 0))
    if history not in (HistoryPolicy.KEEP_LAST, HistoryPolicy.KEEP_ALL):
        history, depth = HistoryPolicy.KEEP_LAST, max(depth, 1)
    return QoSProfile(
        history=history,
        depth=max(depth, 1),
        reliability=_policy(ReliabilityPolicy, d.get("reliability", "reliable"), "reliability"),
        durability=_policy(DurabilityPolicy, d.get("durability", "volatile"), "durability"),
        deadline=_to_duration(d.get("deadline", {"sec": 0, "nsec": 0}), "deadline"),
        lifespan=_to_duration(d.get("lifespan", {"sec": 0, "nsec": 0}), "lifespan"),
        liveliness=_policy(LivelinessPolicy, d.get("liveliness", "automatic"), "liveliness"),
        liveliness_lease_duration=_to_duration(
            d.get("liveliness_lease_duration", {"sec": 0, "nsec": 0}), "liveliness_lease_duration"
        ),
        avoid_ros_namespace_conventions=bool(d.get("avoid_ros_namespace_conventions", False)),
    )


def replay_qos(profiles: list[dict[str, Any]], depth: int) -> QoSProfile:
    """The QoS a replay offers for a recorded topic, like rosbag2's adapt_offer_to_recorded_offers.

    Reliability and durability come from the recorded offers (reliable/transient-local only when every
    recorded publisher offered it, so no recorded subscriber is left unmatched); history is keep_last
    `depth`, because offers seen through discovery carry no history (they read "unknown", depth 0).
    """
    reliable = bool(profiles) and all(
        _policy(ReliabilityPolicy, p.get("reliability", "reliable"), "reliability")
        == ReliabilityPolicy.RELIABLE
        for p in profiles
    )
    latched = bool(profiles) and all(
        _policy(DurabilityPolicy, p.get("durability", "volatile"), "durability")
        == DurabilityPolicy.TRANSIENT_LOCAL
        for p in profiles
    )
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=max(1, int(depth)),
        reliability=ReliabilityPolicy.RELIABLE if reliable or not profiles else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )
