"""The ROS side of uav-duel in one place: topic names, QoS profiles and message <-> numpy conversion.

Every node imports its topics, QoS and conversions from here, so that the arena, the agents, the learner,
the recorder and the tests cannot drift apart. Topic names are relative: a node started in a namespace
(``--ros-args -r __ns:=/arena1``) gets its own copy of every arena topic, so several arenas run side by
side. The learner's topics live under one absolute prefix (default ``/learner``) because one learner serves
many arenas.

Conversions validate what they read: a malformed message raises ``MessageError`` with the reason, and the
caller counts and logs it (nothing is applied from a message that failed validation).
"""

from __future__ import annotations

import array
import math
import operator
import struct
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from builtin_interfaces.msg import Time
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from uav_duel_msgs.msg import ArenaState, EpisodeResult, TransitionBatch, UavState
from uav_duel_sim.core.observation import STATE_SPEED, STATE_X, STATE_Y, STATE_YAW

if TYPE_CHECKING:
    from rclpy.node import Node

# --- topic names --------------------------------------------------------------------------------------
ARENA_STATE_TOPIC = "arena/state"  # ArenaState: all UAVs, one message per step (what agents use)
ARENA_STATUS_TOPIC = "arena/status"  # NodeStatus: the arena's counters (timeouts, rejections)
ACTIONS_TOPIC = "actions"  # UavAction: every agent of the arena publishes here
TRANSITIONS_TOPIC = "transitions"  # TransitionBatch: for the learner
EPISODE_RESULT_TOPIC = "episode_result"  # EpisodeResult: one per finished episode
MARKERS_TOPIC = "arena/markers"  # visualization_msgs/MarkerArray for RViz / Foxglove
CLOCK_TOPIC = "clock"  # rosgraph_msgs/Clock: "/clock" in the root namespace
# Channels of the viewer's Foxglove WebSocket server (not DDS topics; docs/viewer.md):
SCENE_TOPIC = "arena/scene"  # foxglove.SceneUpdate drawing one arena, beside the arena's own topics
DEFAULT_LEARNER_PREFIX = "/learner"


def uav_state_topic(name: str) -> str:
    """Per-UAV state topic (UavState), e.g. ``uav/adv1/state``."""
    return f"uav/{name}/state"


def weights_topic(name: str, learner_prefix: str = DEFAULT_LEARNER_PREFIX) -> str:
    """ActorWeights for one UAV, published by the learner, e.g. ``/learner/weights/adv1``."""
    return f"{learner_prefix.rstrip('/')}/weights/{name}"


def exploration_topic(learner_prefix: str = DEFAULT_LEARNER_PREFIX) -> str:
    return f"{learner_prefix.rstrip('/')}/exploration"


def learner_prefix_error(learner_prefix: str) -> str | None:
    """Why `learner_prefix` (a parameter of the learner, the agents and the arena) is unusable, or None.

    It must be absolute: a relative prefix would resolve inside each node's own namespace, so the agents of
    /arena1 would look for /arena1/learner/... while the learner publishes on /learner/...
    """
    if not learner_prefix.startswith("/"):
        return f"parameter 'learner_prefix': {learner_prefix!r} must be absolute (start with '/')"
    return None


def training_status_topic(learner_prefix: str = DEFAULT_LEARNER_PREFIX) -> str:
    return f"{learner_prefix.rstrip('/')}/status"


def learner_progress_topic(learner_prefix: str = DEFAULT_LEARNER_PREFIX) -> str:
    """The viewer's JSON channel of TrainingStatus plus the rates it derives (updates/s), for Plot panels."""
    return f"{learner_prefix.rstrip('/')}/progress"


def learner_node_status_topic(learner_prefix: str = DEFAULT_LEARNER_PREFIX) -> str:
    return f"{learner_prefix.rstrip('/')}/node_status"


def agent_status_topic(name: str) -> str:
    """NodeStatus of one agent node (its counters: weights accepted/rejected, actions sent)."""
    return f"uav/{name}/agent_status"


# --- QoS, stated on purpose ---------------------------------------------------------------------------
# Lockstep traffic is reliable: a lost state or action costs a whole timeout.
STATE_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
# The writers of states and actions keep a deep history: a reliable keep-last writer drops a sample that its
# slowest reader (the recorder) has not acknowledged once `depth` newer ones exist, so the depth is how far
# a recorder may fall behind (1000 steps: seconds at any lockstep rate) before a bag has a gap. Depth is not
# part of QoS matching; the agents still read states with STATE_QOS (a few newest are all they need).
STATE_WRITER_QOS = QoSProfile(
    depth=1000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST
)
ACTION_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
# Learning data: reliable with a deep queue, so a busy learner does not lose batches (gaps are counted).
TRANSITIONS_QOS = QoSProfile(
    depth=1000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST
)
RESULT_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
# Latched: a late or restarted agent gets the newest weights / temperature at once.
LATCHED_QOS = QoSProfile(
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
    history=HistoryPolicy.KEEP_LAST,
)
STATUS_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
MARKERS_QOS = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)


class MessageError(ValueError):
    """A message that failed validation; the text says which field and why."""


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
    elif isinstance(opt.default, list):
        d.type = ParameterType.PARAMETER_STRING_ARRAY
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
    elif isinstance(default, list):  # a string array (rclpy hands over a list of str)
        value = list(value) if isinstance(value, (list, tuple)) else value
        ok = isinstance(value, list) and all(isinstance(v, str) for v in value)
    else:
        ok = isinstance(value, str)
    if not ok:
        raise ConfigError(f"parameter '{name}': expected a {type(default).__name__}, got {value!r}")
    for v in value if isinstance(value, list) else [value]:
        if opt.choices and v not in opt.choices:
            raise ConfigError(f"parameter '{name}': {v!r} is not one of {', '.join(opt.choices)}")
    if opt.lo is not None and not (opt.lo <= value <= opt.hi):
        raise ConfigError(f"parameter '{name}': {value!r} is outside [{opt.lo}, {opt.hi}]")
    return value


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


# --- time ---------------------------------------------------------------------------------------------
def sim_time(step: int, dt: float, episode_offset_s: float = 0.0) -> Time:
    """Sim time of a step as builtin_interfaces/Time."""
    ns = round((episode_offset_s + step * dt) * 1e9)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


# --- arena state --------------------------------------------------------------------------------------
@dataclass
class StateArrays:
    """One arena's UAV states as arrays in arena order (see docs/arena-spec.md)."""

    episode: int
    step: int
    names: list[str]
    pos: np.ndarray  # (A, 2)
    yaw: np.ndarray  # (A,)
    speed: np.ndarray  # (A,)
    cooldown: np.ndarray  # (A,)


def make_state_msgs(
    names: list[str],
    n_red: int,
    t_max: int,
    episode: int,
    step: int,
    stamp: Time,
    pos: np.ndarray,
    yaw: np.ndarray,
    speed: np.ndarray,
    cooldown: np.ndarray,
    returns: np.ndarray,
    hits: np.ndarray,
    times_hit: np.ndarray,
) -> ArenaState:
    """Build the packed ArenaState; its ``uavs`` are the per-UAV UavState messages too."""
    packed = ArenaState()
    packed.header.stamp = stamp
    packed.header.frame_id = "arena"
    packed.episode = episode
    packed.step = step
    packed.t_max = t_max
    pos_l, yaw_l, speed_l = pos.tolist(), yaw.tolist(), speed.tolist()
    cool_l, ret_l, hits_l, hit_l = cooldown.tolist(), returns.tolist(), hits.tolist(), times_hit.tolist()
    uavs = []
    for i, name in enumerate(names):
        s = UavState()
        s.header = packed.header
        s.episode = episode
        s.step = step
        s.name = name
        s.team = UavState.TEAM_RED if i < n_red else UavState.TEAM_BLUE
        s.index = i
        s.pose.x, s.pose.y = pos_l[i]
        s.pose.theta = yaw_l[i]
        s.speed = speed_l[i]
        s.cooldown = int(cool_l[i])
        s.episode_return = ret_l[i]
        s.hits = int(hits_l[i])
        s.times_hit = int(hit_l[i])
        uavs.append(s)
    packed.uavs = uavs
    return packed


def fill_state_msgs(
    packed: ArenaState,
    episode: int,
    step: int,
    stamp: Time,
    pos: np.ndarray,
    yaw: np.ndarray,
    speed: np.ndarray,
    cooldown: np.ndarray,
    returns: np.ndarray,
    hits: np.ndarray,
    times_hit: np.ndarray,
) -> ArenaState:
    """Refill, in place, an ArenaState built by `make_state_msgs` for the same UAVs (names, teams kept).

    The arena's per-step path: setting fields on existing messages costs a fraction of building new
    ones. Publishing serializes at once, so one message object can be refilled and published every step.
    """
    packed.header.stamp = stamp
    packed.episode = episode
    packed.step = step
    rows = zip(
        packed.uavs,
        pos.tolist(),
        yaw.tolist(),
        speed.tolist(),
        cooldown.tolist(),
        returns.tolist(),
        hits.tolist(),
        times_hit.tolist(),
        strict=True,
    )
    for s, (x, y), theta, v, cool, ret, n_hits, n_hit in rows:
        s.header.stamp = stamp
        s.episode = episode
        s.step = step
        pose = s.pose
        pose.x = x
        pose.y = y
        pose.theta = theta
        s.speed = v
        s.cooldown = int(cool)
        s.episode_return = ret
        s.hits = int(n_hits)
        s.times_hit = int(n_hit)
    return packed


def state_from_msg(msg: ArenaState, expected_names: list[str] | None = None) -> StateArrays:
    """Arrays from a packed ArenaState, validated (count, order, finite values)."""
    uavs = msg.uavs
    names = [u.name for u in uavs]
    if expected_names is not None and names != expected_names:
        raise MessageError(f"ArenaState.uavs names {names} != expected {expected_names}")
    if any(u.index != i for i, u in enumerate(uavs)):
        raise MessageError("ArenaState.uavs are not in arena order (index field)")
    pos = np.array([(u.pose.x, u.pose.y) for u in uavs], dtype=np.float64).reshape(len(uavs), 2)
    yaw = np.array([u.pose.theta for u in uavs], dtype=np.float64)
    speed = np.array([u.speed for u in uavs], dtype=np.float64)
    if not (np.isfinite(pos).all() and np.isfinite(yaw).all() and np.isfinite(speed).all()):
        raise MessageError("ArenaState holds a non-finite pose or speed")
    cooldown = np.array([u.cooldown for u in uavs], dtype=np.int64)
    return StateArrays(msg.episode, msg.step, names, pos, yaw, speed, cooldown)


def pack_state_into(msg: ArenaState, out: np.ndarray, expected_names: Sequence[str]) -> None:
    """Fill a preallocated (A, >=4) float64 array with each UAV's x, y, yaw, speed, validated.

    The columns are the core's packed-state layout (core.observation.STATE_X/Y/YAW/SPEED), so the result
    feeds ``gather_observations`` directly. This is the per-step path of the agent nodes: the same checks
    as ``state_from_msg`` (names in arena order, finite values) without allocating arrays per message.
    """
    uavs = msg.uavs
    if len(uavs) != len(expected_names):
        raise MessageError(f"ArenaState has {len(uavs)} UAVs, expected {len(expected_names)}")
    for k, u in enumerate(uavs):
        if u.name != expected_names[k] or u.index != k:
            raise MessageError(
                f"ArenaState.uavs[{k}] is {u.name!r} (index {u.index}), expected {expected_names[k]!r}"
            )
        pose = u.pose
        row = out[k]
        row[STATE_X] = pose.x
        row[STATE_Y] = pose.y
        row[STATE_YAW] = pose.theta
        row[STATE_SPEED] = u.speed
    if not np.isfinite(out[: len(uavs)]).all():
        raise MessageError("ArenaState holds a non-finite pose or speed")


class UnsupportedEncoding(MessageError):
    """Serialized data in an encoding ArenaStateDecoder does not read (the caller may deserialize instead)."""


_U32 = struct.Struct("<I")
_U32X3 = struct.Struct("<III")
_F64X3 = struct.Struct("<ddd")
_F32 = struct.Struct("<f")
_F32U16X2 = struct.Struct("<fHH")
_CDR_LE = b"\x00\x01\x00\x00"  # encapsulation: plain CDR (XCDR1), little endian, no options
_POSE_COLUMNS = [STATE_X, STATE_Y, STATE_YAW, STATE_SPEED]


@dataclass(frozen=True)
class _FixedLayout:
    """One struct over a whole ArenaState whose string lengths are known: the decoder's fast path."""

    size: int  # the message's length in bytes
    struct: struct.Struct  # every field the decoder reads, padding and stamps skipped
    skeleton: Callable[[tuple[Any, ...]], Any]  # the fields that must not change (lengths, names, ...)
    expected: Any  # their values in the message the layout was learnt from
    values: Callable[[tuple[Any, ...]], tuple[Any, ...]]  # episode, step, t_max, then 8 values per UAV


class ArenaStateDecoder:
    """Reads a serialized ArenaState (a raw subscription's bytes) straight into the agents' packed state.

    Why: rclpy turns every received ArenaState into 1 + 4 * A Python message objects (about 100-200 us for
    3v3 on the project's machine), more than everything else an agent does per step; this decoder reads
    the few fields an agent needs with struct from the bytes (about 6x faster) and validates like
    ``pack_state_into``: the UAV count, each name and index in arena order, finite poses and speeds, and
    that the message ends where the last UAV ends.

    The layout is ArenaState.msg / UavState.msg in plain CDR as rmw_fastrtps writes it (4-byte
    encapsulation header 00 01 00 00, then fields aligned to their size relative to its end). Any other
    encapsulation raises UnsupportedEncoding, so a caller can fall back to ``rclpy.serialization.
    deserialize_message`` + ``pack_state_into``; tests check the two paths agree field for field, so a change
    to the messages that this decoder does not follow fails there.

    Fast path: one arena's messages all have the same frame ids and names, so every field sits at the
    same offset. A message walked and validated field by field teaches the decoder that layout; a later
    message of the same length whose lengths, names, teams and indices (the skeleton) are the same bytes is
    then read with one struct call. Anything else is walked again (and teaches the new layout).
    """

    def __init__(self, expected_names: Sequence[str]) -> None:
        self.names = list(expected_names)
        self._name_fields = [n.encode("utf-8") + b"\x00" for n in self.names]
        self.cooldown = np.zeros(len(self.names), dtype=np.int64)  # each UAV's cooldown, from decode()
        # ... and its episode return, hits and times hit (the viewer's scene; agents ignore them)
        self.returns = np.zeros(len(self.names), dtype=np.float64)
        self.hits = np.zeros(len(self.names), dtype=np.int64)
        self.times_hit = np.zeros(len(self.names), dtype=np.int64)
        self._fast: _FixedLayout | None = None

    def decode(self, data: bytes, out: np.ndarray) -> tuple[int, int, int]:
        """Fill ``out`` (A, >=4) like ``pack_state_into``, and ``self.cooldown``, ``.returns``, ``.hits``,
        ``.times_hit``; returns (episode, step, t_max)."""
        v = self._fast_values(data)
        return self._walk(data, out) if v is None else self._apply(v, out)

    def _fast_values(self, data: bytes) -> tuple[Any, ...] | None:
        """The values by the learnt layout, or None when `data` is laid out otherwise (walk it)."""
        if data[:4] != _CDR_LE:
            raise UnsupportedEncoding(
                f"ArenaState: CDR encapsulation {bytes(data[:4]).hex()} is not 00010000"
            )
        fast = self._fast
        if fast is not None and len(data) == fast.size:
            fields = fast.struct.unpack_from(data, 4)
            if fast.skeleton(fields) == fast.expected:
                return fast.values(fields)
        return None

    def decode_fields(self, data: bytes) -> tuple[Any, ...]:
        """The state as one flat tuple, validated as `decode`: episode, step, t_max, then for each UAV x, y,
        yaw, speed, cooldown, episode return, hits, times hit (8 values; UAV k's start at 3 + 8 k).

        The viewer's per-state path: no arrays are filled, so a state costs one struct call and a check.
        """
        v = self._fast_values(data)
        if v is not None:
            if not all(map(math.isfinite, v[3::8] + v[4::8] + v[5::8] + v[6::8])):
                raise MessageError("ArenaState holds a non-finite pose or speed")
            return v
        out = np.empty((len(self.names), 4))
        head = self._walk(data, out)
        rows = zip(
            out[:, STATE_X].tolist(), out[:, STATE_Y].tolist(), out[:, STATE_YAW].tolist(),
            out[:, STATE_SPEED].tolist(), self.cooldown.tolist(), self.returns.tolist(), self.hits.tolist(),
            self.times_hit.tolist(), strict=True,
        )  # fmt: skip
        return head + tuple(x for row in rows for x in row)

    def _apply(self, v: tuple[Any, ...], out: np.ndarray) -> tuple[int, int, int]:
        a = len(self.names)
        out[:a, STATE_X] = v[3::8]
        out[:a, STATE_Y] = v[4::8]
        out[:a, STATE_YAW] = v[5::8]
        out[:a, STATE_SPEED] = v[6::8]
        if not np.isfinite(out[:a, _POSE_COLUMNS]).all():
            raise MessageError("ArenaState holds a non-finite pose or speed")
        self.cooldown[:] = v[7::8]
        self.returns[:] = v[8::8]
        self.hits[:] = v[9::8]
        self.times_hit[:] = v[10::8]
        return v[0], v[1], v[2]

    def _walk(self, data: bytes, out: np.ndarray) -> tuple[int, int, int]:
        """Field by field, validating; a valid message's layout becomes the fast path."""
        buf = memoryview(data)[4:]
        u32 = _U32.unpack_from
        finite = math.isfinite
        names = self._name_fields
        layout: list[tuple[int, str, bool]] = []  # (offset in buf, struct code, part of the skeleton)
        try:
            (n,) = u32(buf, 8)  # header: stamp sec, nanosec, then frame_id (length with the NUL, bytes)
            layout.append((8, f"{4 + n}s", True))
            pos = (12 + n + 3) & ~3
            episode, step, t_max = _U32X3.unpack_from(buf, pos)
            (count,) = u32(buf, pos + 12)
            layout += [(pos, "III", False), (pos + 12, "4s", True)]
            pos += 16
            if count != len(names):
                raise MessageError(f"ArenaState has {count} UAVs, expected {len(names)}")
            cooldown, returns, hits, times_hit = self.cooldown, self.returns, self.hits, self.times_hit
            for k in range(count):
                pos = (pos + 3) & ~3
                (n,) = u32(buf, pos + 8)  # UavState.header.frame_id
                layout.append((pos + 8, f"{4 + n}s", True))
                pos = ((pos + 12 + n + 3) & ~3) + 8  # + episode, step
                (n,) = u32(buf, pos)
                if buf[pos + 4 : pos + 4 + n] != names[k]:
                    raise MessageError(f"ArenaState.uavs[{k}] is not {self.names[k]!r} (arena order)")
                layout.append((pos, f"{4 + n}s", True))
                pos += 4 + n
                if buf[pos + 1] != k:  # team, index
                    raise MessageError(f"ArenaState.uavs[{k}] has index {buf[pos + 1]}")
                layout.append((pos, "2s", True))
                pos = (pos + 2 + 7) & ~7
                x, y, theta = _F64X3.unpack_from(buf, pos)
                (v,) = _F32.unpack_from(buf, pos + 24)
                cooldown[k] = buf[pos + 28]
                layout.append((pos, "dddfB", False))  # pose, speed, cooldown: no gap between them
                pos = (pos + 29 + 3) & ~3  # episode_return (float32), then hits, times_hit (uint16): no gap
                returns[k], hits[k], times_hit[k] = _F32U16X2.unpack_from(buf, pos)
                layout.append((pos, "fHH", False))
                pos += 8
                if not (finite(x) and finite(y) and finite(theta) and finite(v)):
                    raise MessageError("ArenaState holds a non-finite pose or speed")
                row = out[k]
                row[STATE_X] = x
                row[STATE_Y] = y
                row[STATE_YAW] = theta
                row[STATE_SPEED] = v
        except (struct.error, IndexError):
            raise MessageError("ArenaState: the serialized message is truncated") from None
        left = len(buf) - pos
        if left < 0:
            raise MessageError("ArenaState: the serialized message is truncated")
        if left > 3:  # CDR pads the end to 4 bytes at most
            raise MessageError(f"ArenaState: {left} bytes after the last UAV, the layout is not ArenaState's")
        self._fast = _learn_layout(layout, data)
        return episode, step, t_max


def _learn_layout(layout: list[tuple[int, str, bool]], data: bytes) -> _FixedLayout:
    """The fast path's struct for messages laid out like `data` (fields at the offsets of `layout`)."""
    codes, cursor, item = ["<"], 0, 0
    skeleton: list[int] = []
    values: list[int] = []
    for offset, code, fixed in layout:
        if offset > cursor:
            codes.append(f"{offset - cursor}x")
        one = struct.Struct("<" + code)
        items = len(one.unpack(bytes(one.size)))
        (skeleton if fixed else values).extend(range(item, item + items))
        codes.append(code)
        item, cursor = item + items, offset + one.size
    st = struct.Struct("".join(codes))
    skel = operator.itemgetter(*skeleton)
    return _FixedLayout(len(data), st, skel, skel(st.unpack_from(data, 4)), operator.itemgetter(*values))


def take_serialized(sub: Any, limit: int) -> Iterator[tuple[bytes, dict[str, Any]]]:
    """Up to `limit` messages a raw subscription holds, oldest first, as (serialized bytes, message info).

    Why: rclpy's executor takes one message per ready subscription per wait, and a wait costs more than a
    take; a reader that drains its subscription in a loop pays a take per message.
    """
    for _ in range(limit):
        with sub.handle:
            taken = sub.handle.take_message(sub.msg_type, True)
        if taken is None:
            return
        yield taken[0], taken[1]


def deserialize_or_none(data: bytes, msg_type: type) -> object | None:
    """`msg_type` from serialized bytes, or None if they are no valid CDR of it.

    For the offline readers of bags (resim, analyze): a bag records what was on the wire, a rogue
    publisher's garbage included, and one undecodable message must not stop a whole bag's analysis.
    """
    from rclpy.serialization import deserialize_message

    try:
        return deserialize_message(data, msg_type)
    except Exception:  # rclpy raises RMWError (a RuntimeError) for bytes it cannot read
        return None


def action_from_bytes(data: bytes) -> tuple[int, int, str, int, int]:
    """(episode, step, name, action, policy_version) of a serialized UavAction (a raw subscription's bytes).

    The arena's per-message path: rclpy's typed take builds a UavAction with its header (about 20-40 us on
    the project's machine, six per step); this reads the fields with struct (a few us). The layout is
    UavAction.msg in plain CDR, as ``ArenaStateDecoder`` reads ArenaState; another encapsulation falls back
    to ``deserialize_message``. A message that does not fit the layout raises MessageError. The action is
    returned as sent (range checks are the caller's: an out-of-range action is counted, not malformed).
    """
    if data[:4] != _CDR_LE:
        from rclpy.serialization import deserialize_message

        from uav_duel_msgs.msg import UavAction

        try:
            m = deserialize_message(data, UavAction)
        except Exception as exc:  # whatever rclpy raises for bytes it cannot read
            raise MessageError(f"UavAction: not deserializable ({exc})") from None
        return m.episode, m.step, m.name, m.action, m.policy_version
    buf = memoryview(data)[4:]
    try:
        (n,) = _U32.unpack_from(buf, 8)  # header: stamp sec, nanosec, then frame_id (length with the NUL)
        pos = (12 + n + 3) & ~3
        episode, step, n = _U32X3.unpack_from(buf, pos)  # episode, step, len(name) + 1
        end = pos + 12 + n
        if n == 0 or buf[end - 1] != 0:
            raise MessageError("UavAction: the name is not a NUL-terminated CDR string")
        name = str(buf[pos + 12 : end - 1], "utf-8")
        action = buf[end]
        pos = (end + 1 + 3) & ~3
        (version,) = _U32.unpack_from(buf, pos)
    except (struct.error, IndexError):
        raise MessageError("UavAction: the serialized message is truncated") from None
    except UnicodeDecodeError:
        raise MessageError("UavAction: the name is not UTF-8") from None
    if not 0 <= len(buf) - pos - 4 <= 3:  # CDR pads the end to 4 bytes at most
        raise MessageError("UavAction: the serialized message does not end where UavAction ends")
    return episode, step, name, action, version


# --- transitions --------------------------------------------------------------------------------------
@dataclass
class TransitionArrays:
    """A TransitionBatch as arrays: S steps of the joint (all-UAV) view."""

    arena: str
    seq: int
    episode: int
    first_step: int
    obs: np.ndarray  # (S, A, O) float32
    actions: np.ndarray  # (S, A) int64
    rewards: np.ndarray  # (S, A) float32
    next_obs: np.ndarray  # (S, A, O) float32
    terminated: np.ndarray  # (S,) bool
    truncated: np.ndarray  # (S,) bool
    policy_versions: np.ndarray  # (S, A) uint32
    defaulted: np.ndarray  # (S, A) bool

    @property
    def n_steps(self) -> int:
        return int(self.actions.shape[0])


def transitions_to_msg(t: TransitionArrays, stamp: Time | None = None) -> TransitionBatch:
    msg = TransitionBatch()
    if stamp is not None:
        msg.header.stamp = stamp
    s, a, o = t.obs.shape
    msg.arena = t.arena
    msg.seq = t.seq
    msg.episode = t.episode
    msg.first_step = t.first_step
    msg.n_steps, msg.n_agents, msg.obs_dim = s, a, o
    # array.array from the raw bytes: assigning a numpy array makes the message iterate it value by value
    # (~5 ms for a 100-step batch, a stall of the lockstep loop at every episode end).
    msg.obs = _typed_array("f", t.obs, np.float32)
    msg.actions = _typed_array("B", t.actions, np.uint8)
    msg.rewards = _typed_array("f", t.rewards, np.float32)
    msg.next_obs = _typed_array("f", t.next_obs, np.float32)
    msg.terminated = np.asarray(t.terminated, dtype=bool).tolist()
    msg.truncated = np.asarray(t.truncated, dtype=bool).tolist()
    msg.policy_versions = _typed_array("I", t.policy_versions, np.uint32)
    msg.defaulted = np.asarray(t.defaulted, dtype=bool).ravel().tolist()
    return msg


def _typed_array(code: str, values: np.ndarray, dtype: type) -> array.array:
    """A flat array.array of `code` holding `values` cast to `dtype` (C order), copied as bytes."""
    out = array.array(code)
    if out.itemsize != np.dtype(dtype).itemsize:  # 'I' is 4 bytes on every platform ROS supports
        raise RuntimeError(f"array typecode {code!r} is {out.itemsize} bytes, {np.dtype(dtype)} needs more")
    out.frombytes(np.ascontiguousarray(values, dtype=dtype).tobytes())
    return out


def transitions_from_msg(
    msg: TransitionBatch, n_agents: int | None = None, obs_dim: int | None = None, n_actions: int = 6
) -> TransitionArrays:
    """Arrays from a TransitionBatch; every size, range and value is checked (MessageError otherwise)."""
    s, a, o = int(msg.n_steps), int(msg.n_agents), int(msg.obs_dim)
    if s == 0 or a == 0 or o == 0:
        raise MessageError(f"TransitionBatch has an empty dimension (n_steps={s}, n_agents={a}, obs_dim={o})")
    if n_agents is not None and a != n_agents:
        raise MessageError(f"TransitionBatch.n_agents={a}, expected {n_agents}")
    if obs_dim is not None and o != obs_dim:
        raise MessageError(f"TransitionBatch.obs_dim={o}, expected {obs_dim}")
    sizes = {
        "obs": (len(msg.obs), s * a * o),
        "next_obs": (len(msg.next_obs), s * a * o),
        "actions": (len(msg.actions), s * a),
        "rewards": (len(msg.rewards), s * a),
        "policy_versions": (len(msg.policy_versions), s * a),
        "defaulted": (len(msg.defaulted), s * a),
        "terminated": (len(msg.terminated), s),
        "truncated": (len(msg.truncated), s),
    }
    for field, (got, want) in sizes.items():
        if got != want:
            raise MessageError(f"TransitionBatch.{field} has {got} values, expected {want}")
    obs = np.asarray(msg.obs, dtype=np.float32).reshape(s, a, o)
    next_obs = np.asarray(msg.next_obs, dtype=np.float32).reshape(s, a, o)
    rewards = np.asarray(msg.rewards, dtype=np.float32).reshape(s, a)
    for field, arr in (("obs", obs), ("next_obs", next_obs), ("rewards", rewards)):
        if not np.isfinite(arr).all():
            raise MessageError(f"TransitionBatch.{field} holds NaN or inf")
    actions = np.frombuffer(bytes(msg.actions), dtype=np.uint8).astype(np.int64).reshape(s, a)
    if actions.max(initial=0) >= n_actions:
        raise MessageError(f"TransitionBatch.actions has a value >= {n_actions}")
    return TransitionArrays(
        arena=msg.arena,
        seq=int(msg.seq),
        episode=int(msg.episode),
        first_step=int(msg.first_step),
        obs=obs,
        actions=actions,
        rewards=rewards,
        next_obs=next_obs,
        terminated=np.asarray(msg.terminated, dtype=bool),
        truncated=np.asarray(msg.truncated, dtype=bool),
        policy_versions=np.asarray(msg.policy_versions, dtype=np.uint32).reshape(s, a),
        defaulted=np.asarray(msg.defaulted, dtype=bool).reshape(s, a),
    )


# --- episode results ----------------------------------------------------------------------------------
def episode_result_to_msg(
    arena: str,
    episode: int,
    steps: int,
    names: list[str],
    n_red: int,
    returns: np.ndarray,
    hits: np.ndarray,
    misses: np.ndarray,
    times_hit: np.ndarray,
    defaulted: np.ndarray,
    winner: int,
    stamp: Time | None = None,
) -> EpisodeResult:
    """EpisodeResult; `winner` comes from the core (BatchArena.winner(): the one win rule)."""
    msg = EpisodeResult()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.arena = arena
    msg.episode = episode
    msg.steps = steps
    msg.names = list(names)
    msg.returns = np.asarray(returns, dtype=np.float32)
    msg.hits = [int(x) for x in hits]
    msg.misses = [int(x) for x in misses]
    msg.times_hit = [int(x) for x in times_hit]
    msg.defaulted_actions = [int(x) for x in defaulted]
    msg.red_return = float(np.sum(returns[:n_red], dtype=np.float64))
    msg.blue_return = float(np.sum(returns[n_red:], dtype=np.float64))
    if winner not in (EpisodeResult.WINNER_RED, EpisodeResult.WINNER_BLUE, EpisodeResult.DRAW):
        raise ValueError(f"winner={winner} is not one of EpisodeResult's constants")
    msg.winner = int(winner)
    return msg


@dataclass
class EpisodeOutcome:
    """What a learner needs of an EpisodeResult: which arena, which episode, how long, who won."""

    arena: str
    episode: int
    steps: int
    winner: int  # EpisodeResult.WINNER_RED / WINNER_BLUE / DRAW

    @property
    def red_won(self) -> bool:
        return self.winner == EpisodeResult.WINNER_RED


def episode_outcome_from_msg(
    msg: EpisodeResult, expected_names: Sequence[str] | None = None
) -> EpisodeOutcome:
    """The outcome of an EpisodeResult, validated (names, per-UAV array sizes, winner constant)."""
    names = list(msg.names)
    if expected_names is not None and names != list(expected_names):
        raise MessageError(f"EpisodeResult.names {names} != expected {list(expected_names)}")
    for field in ("returns", "hits", "misses", "times_hit", "defaulted_actions"):
        if len(getattr(msg, field)) != len(names):
            raise MessageError(
                f"EpisodeResult.{field} has {len(getattr(msg, field))} values, expected {len(names)}"
            )
    if msg.winner not in (EpisodeResult.WINNER_RED, EpisodeResult.WINNER_BLUE, EpisodeResult.DRAW):
        raise MessageError(f"EpisodeResult.winner={msg.winner} is not one of its constants")
    return EpisodeOutcome(
        arena=msg.arena, episode=int(msg.episode), steps=int(msg.steps), winner=int(msg.winner)
    )


# --- the system's topics with their types and QoS (recorder, replay, tools) ---------------------------
RECORDER_STATUS_TOPIC = "recorder/status"  # NodeStatus: the recorder's per-topic received/written counts
# /clock: best effort and shallow, as rclpy's own time source subscribes; the recorder's request must
# match any offer, and a reliable request would not match a best-effort clock publisher.
CLOCK_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST)


@dataclass(frozen=True)
class TopicSpec:
    """One topic of the system: its name as its publisher uses it, its type and its QoS.

    `group` lets a tool pick topics by role: "states", "actions", "results", "transitions", "status",
    "markers", "clock", "learner", "weights".
    """

    name: str
    type_name: str  # e.g. "uav_duel_msgs/msg/ArenaState"
    qos: QoSProfile
    group: str


def arena_topic(namespace: str, topic: str) -> str:
    """Absolute name of an arena topic: "" is the root namespace, "arena1" and "/arena1/" mean "/arena1"."""
    if topic.startswith("/"):
        return topic
    ns = namespace.strip().strip("/")
    return f"/{ns}/{topic}" if ns else f"/{topic}"


def resolve_arena_topic(namespace: str, topic: str, node_namespace: str) -> str:
    """An arena topic for a tool's `arena_namespaces` entry: '' = the tool node's own namespace, '/' = root."""
    if topic.startswith("/"):
        return topic
    ns = node_namespace if namespace == "" else ("" if namespace.strip("/") == "" else namespace)
    return arena_topic(ns, topic)


def arena_topic_specs(names: Sequence[str]) -> list[TopicSpec]:
    """Every topic one arena and its agents publish (relative names: resolve them with `arena_topic`)."""
    state, status = "uav_duel_msgs/msg/UavState", "uav_duel_msgs/msg/NodeStatus"
    return [
        TopicSpec(ARENA_STATE_TOPIC, "uav_duel_msgs/msg/ArenaState", STATE_WRITER_QOS, "states"),
        *(TopicSpec(uav_state_topic(n), state, STATE_WRITER_QOS, "states") for n in names),
        TopicSpec(ACTIONS_TOPIC, "uav_duel_msgs/msg/UavAction", ACTION_QOS, "actions"),
        TopicSpec(EPISODE_RESULT_TOPIC, "uav_duel_msgs/msg/EpisodeResult", RESULT_QOS, "results"),
        TopicSpec(TRANSITIONS_TOPIC, "uav_duel_msgs/msg/TransitionBatch", TRANSITIONS_QOS, "transitions"),
        TopicSpec(ARENA_STATUS_TOPIC, status, STATUS_QOS, "status"),
        *(TopicSpec(agent_status_topic(n), status, STATUS_QOS, "status") for n in names),
        TopicSpec(MARKERS_TOPIC, "visualization_msgs/msg/MarkerArray", MARKERS_QOS, "markers"),
        TopicSpec(CLOCK_TOPIC, "rosgraph_msgs/msg/Clock", CLOCK_QOS, "clock"),
    ]


def learner_topic_specs(
    names: Sequence[str], learner_prefix: str = DEFAULT_LEARNER_PREFIX
) -> list[TopicSpec]:
    """The learner's topics (absolute names); `names` are the UAVs it publishes weights for."""
    status = "uav_duel_msgs/msg/NodeStatus"
    return [
        TopicSpec(
            training_status_topic(learner_prefix), "uav_duel_msgs/msg/TrainingStatus", STATUS_QOS, "learner"
        ),
        TopicSpec(learner_node_status_topic(learner_prefix), status, STATUS_QOS, "learner"),
        TopicSpec(exploration_topic(learner_prefix), "uav_duel_msgs/msg/Exploration", LATCHED_QOS, "learner"),
        *(
            TopicSpec(
                weights_topic(n, learner_prefix), "uav_duel_msgs/msg/ActorWeights", LATCHED_QOS, "weights"
            )
            for n in names
        ),
    ]
