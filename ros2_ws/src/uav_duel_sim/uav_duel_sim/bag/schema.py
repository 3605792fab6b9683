"""What a rosbag2 MCAP bag says about its types and QoS, exactly as Jazzy's rosbag2 writes it.

Three things a full ROS 2 install (``ros2 bag info/play``), rosbags and Foxglove read from a bag:

* the schema: encoding ``ros2msg`` and the *full* definition text, built like rosbag2_cpp's
  ``LocalMessageDefinitionSource::get_full_text``: the type's installed ``.msg`` text, then for each
  dependency (sorted, depth first, each once) ``"\\n" + "=" * 80 + "\\nMSG: pkg/Type\\n" + its text``;
* the type description hash ``RIHS01_...`` from the type's installed ``share/<pkg>/msg/<Type>.json``;
* ``offered_qos_profiles``: a YAML list of the publishers' QoS in the metadata version 9 form (policy
  names as lower-case strings, durations as sec/nsec, "infinite" as 9223372036 s 854775807 ns).

This module imports no rclpy (ament_index_python only), so readers and tests can use it anywhere.
"""

from __future__ import annotations

import functools
import importlib
import json
import re
from pathlib import Path
from typing import Any

import yaml
from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

__all__ = [
    "DELIMITER",
    "INFINITE_DURATION",
    "SchemaError",
    "dump_qos_profiles",
    "full_definition_text",
    "message_class",
    "parse_qos_profiles",
    "split_type_name",
    "type_description_hash",
]

DELIMITER = "=" * 80 + "\n"
# RMW_DURATION_INFINITE as rosbag2 writes it: {sec: INT64_MAX // 1e9, nsec: INT64_MAX % 1e9}.
INFINITE_DURATION = {"sec": 9223372036, "nsec": 854775807}

# The same two patterns rosbag2_cpp uses to find the field types of a .msg (first word of each line).
_MSG_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = frozenset(
    [
        "bool",
        "byte",
        "char",
        "float32",
        "float64",
        "int8",
        "uint8",
        "int16",
        "uint16",
        "int32",
        "uint32",
        "int64",
        "uint64",
        "string",
    ]
)
_NAME = r"[a-zA-Z][a-zA-Z0-9_]*"
_TYPE_NAME = re.compile(rf"^({_NAME})/(?:({_NAME})/)?({_NAME})$")


class SchemaError(ValueError):
    """A type name that is malformed, or whose installed definition cannot be found."""


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """("pkg", "msg", "Type") from "pkg/msg/Type" or "pkg/Type" (the interface kind defaults to msg)."""
    m = _TYPE_NAME.match(type_name)
    if m is None:
        raise SchemaError(f"type name {type_name!r} is not of the form pkg/msg/Type or pkg/Type")
    pkg, kind, name = m.groups()
    return pkg, kind or "msg", name


def _share_file(type_name: str, suffix: str) -> Path:
    pkg, kind, name = split_type_name(type_name)
    try:
        share = Path(get_package_share_directory(pkg))
    except PackageNotFoundError:
        raise SchemaError(
            f"package {pkg!r} of type {type_name!r} is not installed (AMENT_PREFIX_PATH)"
        ) from None
    path = share / kind / f"{name}{suffix}"
    if not path.is_file():
        raise SchemaError(f"no {suffix} definition of {type_name!r}: {path} is missing")
    return path


def _dependencies(text: str, package: str) -> list[str]:
    deps: set[str] = set()
    for m in _MSG_FIELD_TYPE.finditer(text):
        t = m.group(1)
        if t in _PRIMITIVES:
            continue
        deps.add(t if "/" in t else f"{package}/{t}")
    return sorted(deps)  # std::set order in rosbag2_cpp: byte-wise ascending


@functools.cache
def _msg_text(type_name: str) -> str:
    return _share_file(type_name, ".msg").read_text(encoding="utf-8")


@functools.cache
def full_definition_text(type_name: str) -> str:
    """The ``ros2msg`` schema text of `type_name` with every dependency appended (see module doc)."""
    seen: set[str] = set()

    def append(t: str, depth: int) -> str:
        if depth <= 0:
            raise SchemaError(f"definition of {type_name!r} nests deeper than 50 levels")
        pkg, _, _ = split_type_name(t)
        text = _msg_text(t)
        out = text
        for dep in _dependencies(text, pkg):
            if dep not in seen:
                seen.add(dep)
                out += "\n" + DELIMITER + f"MSG: {dep}\n" + append(dep, depth - 1)
        return out

    return append(type_name, 50)


@functools.cache
def type_description_hash(type_name: str) -> str:
    """RIHS01 hash of `type_name` from its installed type description JSON ("" if the JSON lacks it)."""
    pkg, kind, name = split_type_name(type_name)
    data = json.loads(_share_file(type_name, ".json").read_text(encoding="utf-8"))
    want = f"{pkg}/{kind}/{name}"
    for entry in data.get("type_hashes", []):
        if entry.get("type_name") == want:
            return str(entry.get("hash_string", ""))
    return ""


@functools.cache
def message_class(type_name: str) -> type:
    """The generated Python class of `type_name` (e.g. uav_duel_msgs.msg.ArenaState)."""
    pkg, kind, name = split_type_name(type_name)
    try:
        return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
    except (ImportError, AttributeError):
        raise SchemaError(
            f"no Python class for {type_name!r} ({pkg}.{kind}.{name} cannot be imported)"
        ) from None


def dump_qos_profiles(profiles: list[dict[str, Any]]) -> str:
    """The ``offered_qos_profiles`` channel metadata string: the YAML list rosbag2 stores ("" if empty)."""
    if not profiles:
        return ""
    return yaml.safe_dump(profiles, sort_keys=False, default_flow_style=False)


def parse_qos_profiles(text: str) -> list[dict[str, Any]]:
    """Inverse of `dump_qos_profiles`; raises SchemaError naming the problem."""
    if not text.strip():
        return []
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise SchemaError(f"offered_qos_profiles is not YAML: {e}") from None
    if not isinstance(data, list) or not all(isinstance(p, dict) for p in data):
        raise SchemaError("offered_qos_profiles is not a list of mappings")
    return data
