"""Node parameters: one declarative table per node, one helper that declares, validates and refuses typos.

Each node lists its parameters as ``{name: Param(default, description, lo, hi, choices=..., read_only=...)}``
and calls ``declare(node, table)``: every entry is declared with a ParameterDescriptor (type, description,
range or choices, read-only), every value is checked (``ConfigError`` naming the parameter, the value and
what is allowed) and a parameter the node was given but does not declare (a typo) is refused, a retired one
(``RETIRED_PARAMETERS``, and the ``RETIRED_ENV`` variables) with what replaces it. The values
come back typed: an int for an integer, a float for a double (``-p rate:=1`` is accepted for a double), a
list for an array.

The ArenaParams fields are parameters of several nodes; ``arena_param`` / ``arena_param_table`` build their
entries from the dataclass's own field metadata (core.params stays ROS-free), so no node repeats a default,
a description or a range of the core's.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from uav_duel_sim.core.params import ArenaParams

if TYPE_CHECKING:
    from rclpy.node import Node

__all__ = [
    "RETIRED_ENV",
    "RETIRED_PARAMETERS",
    "ConfigError",
    "Param",
    "arena_param",
    "arena_param_table",
    "arena_params_from",
    "ask_arena_params",
    "check",
    "declare",
    "descriptor",
    "pilot_schedule",
    "retired_settings",
    "unknown_parameters",
]

INT64_MAX = 2**63 - 1

# Settings that were retired, with what replaces them. A node given one refuses to start with this text
# rather than ignore it: ignored, it would leave the user believing the protection it named was on.
_SHARED_KEY_RETIRED = (
    "the shared HMAC key for weights and exploration was retired (it bound no run id, so an earlier run's "
    "weights were accepted in a later run); the run's keyring authenticates them: parameter keyring or "
    "$UAV_DUEL_KEYRING, made by the swarm runner, the launch file and the make targets (docs/faults.md, Security)"
)
RETIRED_PARAMETERS = {"key_file": _SHARED_KEY_RETIRED}
RETIRED_ENV = {"UAV_DUEL_HMAC_KEY": _SHARED_KEY_RETIRED, "UAV_DUEL_HMAC_KEY_FILE": _SHARED_KEY_RETIRED}


class ConfigError(ValueError):
    """A bad parameter value; the text names the parameter (the node runner turns it into exit 2)."""


@dataclass(frozen=True)
class Param:
    """One node parameter: default (its type is the parameter's), description, range or choices.

    ``lo``/``hi``: an inclusive range of a number (None: unbounded on that side), ``lo_open``: ``lo`` itself
    is excluded (a period or a temperature > 0; the ROS descriptor's range stays inclusive, ``check`` excludes
    it); an array's range and choices apply to each entry. ``read_only``: set once at start (the default), else settable while the
    node runs (the node's own on-set callback decides, see ``check``).
    """

    default: Any
    description: str
    lo: float | None = None
    hi: float | None = None
    choices: tuple[Any, ...] = ()
    read_only: bool = True
    lo_open: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.default, (bool, int, float, str, list)):
            raise TypeError(f"Param default must be bool, int, float, str or list, got {self.default!r}")

    @property
    def kind(self) -> str:
        """ "bool", "int", "float", "str", "int[]" or "str[]" (an array's type is its default's first entry's)."""
        d = self.default
        if isinstance(d, list):
            return "int[]" if d and isinstance(d[0], int) and not isinstance(d[0], bool) else "str[]"
        return type(d).__name__


_KIND_WORDS = {
    "bool": "a bool",
    "int": "an integer",
    "float": "a number",
    "str": "a string",
    "int[]": "a list of integers",
    "str[]": "a list of strings",
}


def _bounds(opt: Param) -> str:
    lo = "-inf" if opt.lo is None else f"{opt.lo:g}"
    hi = "inf" if opt.hi is None else f"{opt.hi:g}"
    return f"{'(' if opt.lo_open else '['}{lo}, {hi}]"


def descriptor(name: str, opt: Param) -> Any:
    """The rcl_interfaces ParameterDescriptor of `opt` (type, range, choices in the constraints text).

    Dynamic typing: a value of the wrong type then reaches ``check`` (one clear ConfigError) instead of
    rclpy's exception, and an integer is accepted for a double.
    """
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType

    d = ParameterDescriptor(name=name, description=opt.description, read_only=opt.read_only)
    d.dynamic_typing = True
    if opt.choices:
        d.additional_constraints = "one of: " + ", ".join(map(str, opt.choices))
    kind = opt.kind
    ranged = opt.lo is not None or opt.hi is not None
    if kind == "bool":
        d.type = ParameterType.PARAMETER_BOOL
    elif kind == "int":
        d.type = ParameterType.PARAMETER_INTEGER
        if ranged:
            lo = -INT64_MAX - 1 if opt.lo is None else int(opt.lo)
            hi = INT64_MAX if opt.hi is None else int(opt.hi)
            d.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=1)]
    elif kind == "float":
        d.type = ParameterType.PARAMETER_DOUBLE
        if ranged:
            lo = -math.inf if opt.lo is None else float(opt.lo)
            hi = math.inf if opt.hi is None else float(opt.hi)
            d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    elif kind == "int[]":
        d.type = ParameterType.PARAMETER_INTEGER_ARRAY
    elif kind == "str[]":
        d.type = ParameterType.PARAMETER_STRING_ARRAY
    else:
        d.type = ParameterType.PARAMETER_STRING
    if ranged and kind.endswith("[]"):
        d.additional_constraints = f"each in {_bounds(opt)}"
    return d


def check(name: str, value: Any, opt: Param) -> Any:
    """`value` of parameter `name`, typed and validated against `opt`; ConfigError names what is wrong."""
    kind = opt.kind
    if kind == "bool":
        ok = isinstance(value, bool)
    elif kind == "int":
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif kind == "float":
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
        value = float(value) if ok else value
    elif kind.endswith("[]"):
        item = int if kind == "int[]" else str
        value = list(value) if isinstance(value, (list, tuple)) else value
        ok = isinstance(value, list) and all(isinstance(v, item) and not isinstance(v, bool) for v in value)
    else:
        ok = isinstance(value, str)
    if not ok:
        finite = " (finite)" if kind == "float" else ""
        raise ConfigError(f"parameter '{name}': expected {_KIND_WORDS[kind]}{finite}, got {value!r}")
    for v in value if isinstance(value, list) else [value]:
        if opt.choices and v not in opt.choices:
            raise ConfigError(f"parameter '{name}': {v!r} is not one of {', '.join(map(repr, opt.choices))}")
        low = opt.lo is not None and (v <= opt.lo if opt.lo_open else v < opt.lo)
        if low or (opt.hi is not None and v > opt.hi):
            raise ConfigError(f"parameter '{name}': {v!r} is outside {_bounds(opt)}")
    return value


def unknown_parameters(node: Node) -> list[str]:
    """Parameters given to `node` (command line, params file) that it never declared: typos, sorted.

    rclpy keeps them silently (nothing reads them), so a misspelt `-p polcy:=actor` would change nothing
    and say nothing; ``declare`` refuses to start with them instead.
    """
    overrides = set(getattr(node, "_parameter_overrides", {}))
    return sorted(k for k in overrides if not node.has_parameter(k) and not k.startswith("qos_overrides."))


def retired_settings(given: Iterable[str], env: Mapping[str, str]) -> str | None:
    """What to tell a node given a retired parameter (among `given`) or environment variable, else None."""
    if params := sorted(set(given) & RETIRED_PARAMETERS.keys()):
        return f"parameter '{params[0]}': {RETIRED_PARAMETERS[params[0]]}"
    if names := sorted(k for k in RETIRED_ENV if env.get(k)):
        return f"environment variable {names[0]}: {RETIRED_ENV[names[0]]}"
    return None


def declare(node: Node, table: Mapping[str, Param], *, refuse_unknown: bool = True) -> dict[str, Any]:
    """Declare every parameter of `table` on `node`; return their checked values, by name.

    ConfigError for a bad value, and (``refuse_unknown``, the default) for a parameter the node was given
    but declares nowhere, or a retired parameter or environment variable (``retired_settings``): a node
    that declares more parameters later (names that depend on other values) passes False to all but its
    last call.
    """
    from rclpy.exceptions import ParameterException

    values: dict[str, Any] = {}
    for name, opt in table.items():
        try:
            value = node.declare_parameter(name, opt.default, descriptor(name, opt)).value
        except ParameterException as exc:  # a value outside the descriptor's range, among others
            # Our own words for it (rclpy's name the int64 bound of a one-sided range), else rclpy's.
            given = getattr(node, "_parameter_overrides", {}).get(name)
            if given is not None:
                check(name, given.value, opt)
            raise ConfigError(f"parameter '{name}': {exc}") from None
        values[name] = check(name, value, opt)
    if refuse_unknown:
        unknown = unknown_parameters(node)
        if retired := retired_settings(unknown, os.environ):
            raise ConfigError(retired)
        if unknown:
            raise ConfigError(f"unknown parameter(s): {', '.join(unknown)} (a typo?)")
    return values


def refuse_changes(node: Node) -> None:
    """Refuse every parameter change on `node` from now on, rclpy's own ``use_sim_time`` included.

    For the protocol nodes (arena, agent, learner): the parameter services take no authentication, so anything
    on the DDS domain can call them, and flipping ``use_sim_time`` on stops a node's timers for good (an
    arena's deadline, re-send and start gate wait on a /clock nobody publishes). Reads still work. Call it at
    the end of the node's constructor (rclpy runs these callbacks for declarations too).
    """
    from rcl_interfaces.msg import SetParametersResult

    def refuse(params: list[Any]) -> Any:
        names = ", ".join(p.name for p in params)
        return SetParametersResult(
            successful=False,
            reason=f"{names}: the parameters of a protocol node are fixed at start (docs/faults.md, Security)",
        )

    node.add_on_set_parameters_callback(refuse)


# --- the ArenaParams fields as node parameters ---------------------------------------------------------
def arena_param(name: str, note: str = "") -> Param:
    """The node parameter of ArenaParams field `name`: the core's default, description, range, choices.

    `note` says what this node does with it. A node that needs a narrower range narrows this one
    (`dataclasses.replace(arena_param("t_cool"), lo=1)`), never writes a second default.
    """
    fields = {f.name: f for f in dataclasses.fields(ArenaParams)}
    if name not in fields:
        raise KeyError(f"ArenaParams has no field {name!r}")
    f = fields[name]
    meta = f.metadata
    lo, hi = meta.get("range", (None, None))
    text = f"ArenaParams.{name}: {meta.get('description', 'see docs/arena-spec.md')}"
    return Param(
        f.default,
        text + (f" ({note})" if note else ""),
        lo,
        hi,
        choices=tuple(meta.get("choices", ())),
    )


def arena_param_table(note: str = "", names: Iterable[str] | None = None) -> dict[str, Param]:
    """`arena_param` of every ArenaParams field (or of `names`), in the dataclass's order."""
    wanted = [f.name for f in dataclasses.fields(ArenaParams)] if names is None else list(names)
    return {name: arena_param(name, note) for name in wanted}


def arena_params_from(values: Mapping[str, Any]) -> ArenaParams:
    """ArenaParams from checked parameter values (its fields only); ConfigError naming the bad field."""
    fields = [f.name for f in dataclasses.fields(ArenaParams)]
    try:
        return ArenaParams.from_dict({k: values[k] for k in fields if k in values})
    except ValueError as exc:
        m = re.search(r"ArenaParams\.(\w+)", str(exc))
        raise ConfigError(f"parameter '{m.group(1) if m else '?'}': {exc}") from None


def ask_arena_params(client: Any, done: Callable[[ArenaParams | None, dict[str, Any], str], None]) -> Any:
    """Ask an arena node, through `client` (an rclpy AsyncParameterClient made for it), for its ArenaParams:
    every field is an arena node parameter. `done(params, values, problem)` runs in the executor with the
    ArenaParams and the values it was made of, or with None and why (not an arena of this project, a failed
    request). Returns the request's future. The recorder, the viewer and the learner's export ask this way;
    how often and how long each waits is its own."""
    from rclpy.parameter import parameter_value_to_python

    fields = [f.name for f in dataclasses.fields(ArenaParams)]

    def answered(future: Any) -> None:
        try:
            values = [parameter_value_to_python(v) for v in future.result().values]
            given = {k: v for k, v in zip(fields, values, strict=True) if v is not None}
            params = ArenaParams.from_dict(given)
        except Exception as exc:  # any failure of a remote answer: no usable params
            done(None, {}, str(exc) or type(exc).__name__)
            return
        done(params, given, "")

    return client.get_parameters(fields, answered)


def pilot_schedule(name: str, text: str, gates: bool = False) -> Any:
    """A node's schedule parameter (YAML text) as core.schedule phases; ConfigError naming the parameter."""
    import yaml

    from uav_duel_sim.core.schedule import parse_pilot_schedule

    try:
        return parse_pilot_schedule(yaml.safe_load(text), gates=gates, what=f"parameter '{name}'")
    except yaml.YAMLError as e:
        raise ConfigError(f"parameter '{name}': not YAML: {e}") from None
    except ValueError as e:
        raise ConfigError(str(e)) from None
