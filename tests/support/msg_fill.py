"""Fill any ROS 2 message with deterministic, type-correct values, and compare two messages field by field."""

from __future__ import annotations

import math
from typing import Any

from rosidl_parser import definition as d

INT_RANGES = {
    "int8": (-128, 127), "uint8": (0, 255), "int16": (-32768, 32767), "uint16": (0, 65535),
    "int32": (-(2**31), 2**31 - 1), "uint32": (0, 2**32 - 1), "int64": (-(2**63), 2**63 - 1),
    "uint64": (0, 2**64 - 1), "octet": (0, 255), "char": (0, 255),
}  # fmt: skip


def _import(ns_type: d.NamespacedType) -> type:
    module = __import__(".".join(ns_type.namespaces), fromlist=[ns_type.name])
    return getattr(module, ns_type.name)


def _value(t: d.AbstractType, seed: int) -> Any:
    if isinstance(t, d.BasicType):
        name = t.typename
        if name == "boolean":
            return seed % 2 == 0
        if name in ("float", "double"):
            return float(seed) * 0.25 - 3.5  # exact in float32
        lo, hi = INT_RANGES[name]
        return lo + (seed * 37) % (hi - lo + 1) if name not in ("octet",) else bytes([seed % 256])
    if isinstance(t, (d.UnboundedString, d.BoundedString)):
        return f"s{seed}_é"
    if isinstance(t, d.NamespacedType):
        return fill(_import(t)(), seed)
    raise TypeError(f"unsupported type {t}")


def fill(msg: Any, seed: int = 1) -> Any:
    """Set every field of `msg` (recursively) to values derived from `seed`; returns msg."""
    for i, (name, slot) in enumerate(zip(msg.get_fields_and_field_types(), msg.SLOT_TYPES, strict=True)):
        s = seed * 11 + i
        if isinstance(slot, d.Array):
            value = [_value(slot.value_type, s + k) for k in range(slot.size)]
        elif isinstance(slot, d.AbstractSequence):
            n = 3 if not isinstance(slot, d.BoundedSequence) else min(3, slot.maximum_size)
            value = [_value(slot.value_type, s + k) for k in range(n)]
        else:
            value = _value(slot, s)
        setattr(msg, name, value)
    return msg


def to_plain(value: Any) -> Any:
    """A message as nested dicts/lists of Python scalars (numpy arrays become lists)."""
    if hasattr(value, "get_fields_and_field_types"):
        return {f: to_plain(getattr(value, f)) for f in value.get_fields_and_field_types()}
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [to_plain(v) for v in value]
    if isinstance(value, float) and math.isnan(value):
        return "nan"
    return value
