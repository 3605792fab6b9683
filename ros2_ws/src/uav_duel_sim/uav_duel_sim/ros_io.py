"""Node start-up and parameters: one clear error for a bad command line, parameters file or value.

(Topics and QoS are ``ros_topics``'s, message conversion ``convert``'s, raw CDR decoding ``cdr``'s.)
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rclpy.node import Node


# --- node start-up: one clear error for a bad command line or parameters file --------------------------
def init_or_error(args: list[str] | None, logger: str, **kwargs: object) -> bool:
    """`rclpy.init`; False, after one error line, when the command line or a params file is unusable.

    Why: rcl refuses a params file that is not YAML (or an unknown --ros-args flag) by raising RCLError out
    of rclpy.init, a traceback that names the file at its very end. The nodes' mains turn False into exit 2.
    """
    import rclpy
    from rclpy.exceptions import InvalidNamespaceException, InvalidNodeNameException

    try:
        rclpy.init(args=args, **kwargs)
    except (RuntimeError, InvalidNamespaceException, InvalidNodeNameException) as exc:  # RCLError
        text = str(exc).split(", at /")[0]  # rcl appends its source locations
        rclpy.logging.get_logger(logger).error(f"bad command line or parameters file: {text}")
        return False
    return True


def unknown_parameters(node: Node) -> list[str]:
    """Parameters given to `node` (command line, params file) that it never declared: typos, sorted.

    rclpy keeps them silently (nothing reads them), so a misspelt `-p polcy:=actor` would change nothing
    and say nothing; each node refuses to start with them instead (its own ConfigError / ValueError).
    """
    overrides = set(getattr(node, "_parameter_overrides", {}))
    return sorted(k for k in overrides if not node.has_parameter(k) and not k.startswith("qos_overrides."))


class ConfigError(ValueError):
    """A bad parameter value; the text names the parameter (the nodes' mains turn it into exit 2)."""


@dataclass(frozen=True)
class ParamOpt:
    """One node parameter: default (its type is the parameter's), description, range or choices."""

    default: Any
    text: str
    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = True


def param_descriptor(name: str, opt: ParamOpt) -> Any:
    """The rcl_interfaces ParameterDescriptor of `opt` (type, range, choices in the constraints text)."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType

    d = ParameterDescriptor(name=name, description=opt.text, read_only=opt.read_only)
    if opt.choices:
        d.additional_constraints = "one of: " + ", ".join(opt.choices)
    if isinstance(opt.default, bool):
        d.type = ParameterType.PARAMETER_BOOL
    elif isinstance(opt.default, int):
        d.type = ParameterType.PARAMETER_INTEGER
        if opt.lo is not None:
            d.integer_range = [IntegerRange(from_value=int(opt.lo), to_value=int(opt.hi), step=1)]
    elif isinstance(opt.default, float):
        # Dynamic typing so that `-p action_timeout_s:=1` (an integer) is accepted; checked in check_param.
        d.type = ParameterType.PARAMETER_DOUBLE
        d.dynamic_typing = True
        if opt.lo is not None:
            d.floating_point_range = [FloatingPointRange(from_value=opt.lo, to_value=opt.hi, step=0.0)]
    elif isinstance(opt.default, list):  # the element type is the default's first entry's (str if empty)
        ints = bool(opt.default) and isinstance(opt.default[0], int)
        d.type = ParameterType.PARAMETER_INTEGER_ARRAY if ints else ParameterType.PARAMETER_STRING_ARRAY
    else:
        d.type = ParameterType.PARAMETER_STRING
    return d


def check_param(name: str, value: Any, opt: ParamOpt) -> Any:
    """The value of a node parameter, validated against its ParamOpt (ConfigError names the parameter)."""
    default = opt.default
    if isinstance(default, bool):
        ok = isinstance(value, bool)
    elif isinstance(default, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(default, float):
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
        value = float(value) if ok else value
    elif isinstance(default, list):  # a string or integer array, as the default's first entry
        item = int if default and isinstance(default[0], int) else str
        value = list(value) if isinstance(value, (list, tuple)) else value
        ok = isinstance(value, list) and all(isinstance(v, item) and not isinstance(v, bool) for v in value)
    else:
        ok = isinstance(value, str)
    if not ok:
        raise ConfigError(f"parameter '{name}': expected a {type(default).__name__}, got {value!r}")
    for v in (
        value if isinstance(value, list) else [value]
    ):  # an array's choices and range apply to each entry
        if opt.choices and v not in opt.choices:
            raise ConfigError(f"parameter '{name}': {v!r} is not one of {', '.join(opt.choices)}")
        if opt.lo is not None and not (opt.lo <= v <= opt.hi):
            raise ConfigError(f"parameter '{name}': {v!r} is outside [{opt.lo}, {opt.hi}]")
    return value


def pilot_schedule_param(name: str, text: str, gates: bool = False) -> Any:
    """A node's schedule parameter (YAML text) as core.schedule phases; ConfigError naming the parameter."""
    import yaml

    from uav_duel_sim.core.schedule import parse_pilot_schedule

    try:
        return parse_pilot_schedule(yaml.safe_load(text), gates=gates, what=f"parameter '{name}'")
    except yaml.YAMLError as e:
        raise ConfigError(f"parameter '{name}': not YAML: {e}") from None
    except ValueError as e:
        raise ConfigError(str(e)) from None


def declare_params(node: Node, table: Mapping[str, ParamOpt]) -> dict[str, Any]:
    """Declare every parameter of `table` on `node` and return their checked values.

    Refuses parameters the node was given but does not declare (a typo): ConfigError, like a bad value.
    """
    from rclpy.exceptions import ParameterException

    values: dict[str, Any] = {}
    try:
        for name, opt in table.items():
            value = node.declare_parameter(name, opt.default, param_descriptor(name, opt)).value
            values[name] = check_param(name, value, opt)
    except ParameterException as exc:
        raise ConfigError(f"parameter error: {exc}") from None
    unknown = unknown_parameters(node)
    if unknown:
        raise ConfigError(f"unknown parameter(s): {', '.join(unknown)} (a typo?)")
    return values
