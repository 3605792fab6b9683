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

from uav_duel_msgs.msg import (
    ActionBatch,
    ArenaState,
    ArenaStateBatch,
    EpisodeResult,
    EpisodeResultBatch,
    RolloutBatch,
    TransitionBatch,
    UavState,
)
from uav_duel_sim.core.observation import (
    STATE_SPEED,
    STATE_X,
    STATE_Y,
    STATE_YAW,
    gather_observations,
    observation_index,
)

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
# An arena node with n_envs > 1 (N arenas) speaks these instead of the four above (docs/arena-node.md).
ARENA_STATE_BATCH_TOPIC = "arena/state_batch"  # ArenaStateBatch: all UAVs of N arenas, one message per step
ACTION_BATCH_TOPIC = "action_batch"  # ActionBatch: one agent's N actions, one message per agent per step
ROLLOUT_TOPIC = "rollouts"  # RolloutBatch: steps of N arenas, for the learner
EPISODE_RESULT_BATCH_TOPIC = "episode_result_batch"  # EpisodeResultBatch: the N episodes of a round
DEFAULT_LEARNER_PREFIX = "/learner"
EPISODE_IDS = 2**32  # episode ids are uint32 in the messages: they wrap around there


def uav_state_topic(name: str, env: int = 0) -> str:
    """Per-UAV state topic (UavState), e.g. ``uav/adv1/state``; arena k > 0 of a batched node: ``env<k>/...``."""
    return f"uav/{name}/state" if env == 0 else f"env{env}/uav/{name}/state"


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
# Batched arenas: a state is ~100 KB and a rollout megabytes, so the writers keep fewer of them than the
# single-arena ones (a writer holds up to `depth` unacknowledged samples in memory). 200 states are over a
# second at the batched step rate; 32 rollouts are 32 episodes of a learner that stopped reading.
STATE_BATCH_WRITER_QOS = QoSProfile(
    depth=200, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST
)
ROLLOUT_QOS = QoSProfile(depth=32, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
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
_U32X2 = struct.Struct("<II")
_U32X3 = struct.Struct("<III")
_U32X5 = struct.Struct("<IIIII")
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
        self.auth = b""  # the last message's auth field as sent (uav_duel_sim.auth checks it)
        self._fast: _FixedLayout | None = None
        self._fast_auth = (0, 0)  # (offset in the message, length) of the auth bytes in the learnt layout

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
                at, k = self._fast_auth
                self.auth = bytes(data[at : at + k])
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
            pos = (pos + 3) & ~3
            (n,) = u32(buf, pos)  # auth (uint8[]): its length is part of the skeleton, its bytes are not
            layout.append((pos, "4s", True))
            auth, auth_at = bytes(buf[pos + 4 : pos + 4 + n]), (4 + pos + 4, n)
            if len(auth) != n:
                raise MessageError("ArenaState: the serialized message is truncated")
            pos += 4 + n
        except (struct.error, IndexError):
            raise MessageError("ArenaState: the serialized message is truncated") from None
        left = len(buf) - pos
        if left < 0:
            raise MessageError("ArenaState: the serialized message is truncated")
        if left > 3:  # CDR pads the end to 4 bytes at most
            raise MessageError(f"ArenaState: {left} bytes after the last UAV, the layout is not ArenaState's")
        self._fast = _learn_layout(layout, data)
        self.auth, self._fast_auth = auth, auth_at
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


def action_from_bytes(data: bytes) -> tuple[int, int, str, int, int, bytes]:
    """(episode, step, name, action, policy_version, auth) of a serialized UavAction (a raw subscription's
    bytes); ``auth`` is the tag as sent (b"" when none; uav_duel_sim.auth checks it).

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
        return m.episode, m.step, m.name, m.action, m.policy_version, bytes(m.auth)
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
        version, k = _U32X2.unpack_from(buf, pos)  # policy_version, len(auth)
        pos += 8
        auth = bytes(buf[pos : pos + k])
        pos += k
        if len(auth) != k:
            raise IndexError
    except (struct.error, IndexError):
        raise MessageError("UavAction: the serialized message is truncated") from None
    except UnicodeDecodeError:
        raise MessageError("UavAction: the name is not UTF-8") from None
    if not 0 <= len(buf) - pos <= 3:  # CDR pads the end to 4 bytes at most
        raise MessageError("UavAction: the serialized message does not end where UavAction ends")
    return episode, step, name, action, version, auth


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
    red, blue = team_returns(returns, n_red)
    msg.red_return, msg.blue_return = float(red), float(blue)
    if not winners_valid(winner):
        raise ValueError(f"winner={winner} is not one of EpisodeResult's constants")
    msg.winner = int(winner)
    return msg


def team_returns(returns: np.ndarray, n_red: int) -> tuple[np.ndarray, np.ndarray]:
    """Red's and blue's summed returns of UAV returns (..., A), in float64 (the results' team returns)."""
    r = np.asarray(returns)
    return r[..., :n_red].sum(axis=-1, dtype=np.float64), r[..., n_red:].sum(axis=-1, dtype=np.float64)


def winners_valid(winner: Any) -> bool:
    """Every value is one of EpisodeResult's WINNER_RED / WINNER_BLUE / DRAW."""
    return bool(
        np.isin(winner, (EpisodeResult.WINNER_RED, EpisodeResult.WINNER_BLUE, EpisodeResult.DRAW)).all()
    )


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
    if not winners_valid(msg.winner):
        raise MessageError(f"EpisodeResult.winner={msg.winner} is not one of its constants")
    return EpisodeOutcome(
        arena=msg.arena, episode=int(msg.episode), steps=int(msg.steps), winner=int(msg.winner)
    )


# --- batched arenas (an arena node with n_envs = N > 1): states, actions, rollouts, results -------------
# Arrays in these messages are arena-major (N rows) and built from / read into numpy in one go: assigning
# numpy arrays to a message field iterates them value by value, array.array from the raw bytes is a copy.
def env_rows(env_ids: Sequence[int], n_envs: int, what: str) -> np.ndarray:
    """The arena index of each of `n_envs` rows: `env_ids` (validated) or 0..n_envs-1 when it is empty."""
    if len(env_ids) == 0:
        return np.arange(n_envs, dtype=np.int64)
    ids = np.asarray(env_ids, dtype=np.int64)
    if ids.shape != (n_envs,):
        raise MessageError(f"{what}.env_ids has {ids.size} values, expected {n_envs} (or none)")
    if ids.size > 1 and not (np.diff(ids) > 0).all():
        raise MessageError(f"{what}.env_ids must rise strictly (arena order)")
    return ids


def round_episodes(episode: int, env_ids: np.ndarray) -> np.ndarray:
    """Episode id of each arena of a round whose arena 0 plays `episode`: (episode + k) mod 2**32."""
    return (int(episode) + np.asarray(env_ids, dtype=np.int64)) % EPISODE_IDS


def _sized(what: str, field: str, values: Sequence[Any], want: int) -> None:
    if len(values) != want:
        raise MessageError(f"{what}.{field} has {len(values)} values, expected {want}")


def _finite(what: str, field: str, arr: np.ndarray) -> None:
    if not np.isfinite(arr).all():
        raise MessageError(f"{what}.{field} holds NaN or inf")


def _check_log_probs(what: str, arr: np.ndarray) -> None:
    """Behaviour log-probabilities: finite and <= 0 (a probability is at most 1)."""
    _finite(what, "log_probs", arr)
    if arr.size and float(arr.max()) > 0.0:
        raise MessageError(f"{what}.log_probs has a value > 0 (log of a probability above 1)")


def make_state_batch(names: Sequence[str], n_red: int, t_max: int, n_envs: int) -> ArenaStateBatch:
    """An ArenaStateBatch for these UAVs and N arenas; `fill_state_batch` sets a step's values."""
    msg = ArenaStateBatch()
    msg.header.frame_id = "arena"
    msg.t_max, msg.n_envs, msg.n_red = t_max, n_envs, n_red
    msg.names = list(names)
    return msg


def fill_state_batch(
    msg: ArenaStateBatch,
    episode: int,
    step: int,
    stamp: Time,
    state: np.ndarray,
    cooldown: np.ndarray,
    opponent_phase: int = 0,
) -> ArenaStateBatch:
    """One step into a message of `make_state_batch`: `state` (N, A, 4) float64, `cooldown` (N, A), the
    phase of the arena's opponent schedule."""
    msg.header.stamp = stamp
    msg.episode, msg.step, msg.opponent_phase = episode, step, opponent_phase
    msg.state = _typed_array("d", state, np.float64)
    msg.cooldown = _typed_array("B", cooldown, np.uint8)
    return msg


@dataclass
class StateBatchArrays:
    """An ArenaStateBatch as arrays (validated)."""

    episode: int
    step: int
    t_max: int
    names: list[str]
    n_red: int
    env_ids: np.ndarray  # (N,) int64
    state: np.ndarray  # (N, A, 4) float64: x, y, yaw, speed (core.observation.STATE_*)
    cooldown: np.ndarray  # (N, A) int64
    opponent_phase: int = 0
    auth: bytes = b""  # the per-UAV tags as sent (uav_duel_sim.auth checks them)

    def episodes(self) -> np.ndarray:
        """(N,) int64: the episode id of each arena row."""
        return round_episodes(self.episode, self.env_ids)


def state_batch_from_msg(
    msg: ArenaStateBatch, expected_names: Sequence[str] | None = None
) -> StateBatchArrays:
    """Arrays from an ArenaStateBatch: names, team split, sizes and finite values checked (MessageError)."""
    w = "ArenaStateBatch"
    names, n, a = list(msg.names), int(msg.n_envs), len(msg.names)
    if expected_names is not None and names != list(expected_names):
        raise MessageError(f"{w}.names {names} != expected {list(expected_names)}")
    if a < 2 or not 1 <= msg.n_red < a:
        raise MessageError(f"{w}: n_red={msg.n_red} does not split {a} UAVs into two teams")
    _sized(w, "state", msg.state, n * a * 4)
    _sized(w, "cooldown", msg.cooldown, n * a)
    state = np.frombuffer(msg.state, dtype=np.float64).reshape(n, a, 4)
    _finite(w, "state", state)
    return StateBatchArrays(
        episode=int(msg.episode),
        step=int(msg.step),
        t_max=int(msg.t_max),
        names=names,
        n_red=int(msg.n_red),
        env_ids=env_rows(msg.env_ids, n, w),
        state=state.copy(),
        cooldown=np.frombuffer(msg.cooldown, dtype=np.uint8).reshape(n, a).astype(np.int64),
        opponent_phase=int(msg.opponent_phase),
        auth=bytes(msg.auth),
    )


class StateBatchDecoder:
    """Reads a serialized ArenaStateBatch (the agents' raw subscription) into numpy views, validated.

    Why: the batched agents' per-step path; like ``ArenaStateDecoder`` it reads the bytes rmw_fastrtps wrote
    (plain CDR, little endian) without building rclpy's message, and checks the names (arena order), the
    team split, the array sizes, finite states and the end of the message. Another encapsulation raises
    UnsupportedEncoding (the caller deserializes and uses `state_batch_from_msg`); tests check that the two
    agree field for field.
    """

    def __init__(self, expected_names: Sequence[str], n_red: int) -> None:
        self.names = list(expected_names)
        self.n_red = n_red
        self._name_fields = [n.encode("utf-8") + b"\x00" for n in self.names]
        # the last message's env_ids (uint32 view, empty = rows 0..N-1): agents ignore it, the viewer
        # finds arena k's row with it (a replayed recorder's subset)
        self.env_ids: np.ndarray = np.zeros(0, np.uint32)
        self.auth = b""  # the last message's auth field as sent (uav_duel_sim.auth checks it)

    def decode(self, data: bytes) -> tuple[int, int, int, np.ndarray, np.ndarray, int]:
        """(episode, step, t_max, state (N, A, 4) float64, cooldown (N, A) uint8, opponent_phase): the
        arrays are read-only views of `data`; ``self.env_ids`` is set too."""
        if data[:4] != _CDR_LE:
            raise UnsupportedEncoding(
                f"ArenaStateBatch: CDR encapsulation {bytes(data[:4]).hex()} is not 00010000"
            )
        buf = memoryview(data)[4:]
        u32 = _U32.unpack_from
        a = len(self.names)
        try:
            (n,) = u32(buf, 8)  # header: stamp, then frame_id (length with the NUL)
            pos = (12 + n + 3) & ~3
            episode, step, t_max, n_envs, phase = _U32X5.unpack_from(buf, pos)
            (k,) = u32(buf, pos + 20)  # env_ids
            if k not in (0, n_envs):
                raise MessageError(f"ArenaStateBatch.env_ids has {k} values, expected {n_envs} (or none)")
            env_ids = np.frombuffer(data, np.uint32, k, 4 + pos + 24)
            pos += 24 + 4 * k
            (count,) = u32(buf, pos)
            if count != a:
                raise MessageError(f"ArenaStateBatch has {count} UAVs, expected {a}")
            pos += 4
            for j, want in enumerate(self._name_fields):
                pos = (pos + 3) & ~3
                (n,) = u32(buf, pos)
                if buf[pos + 4 : pos + 4 + n] != want:
                    raise MessageError(f"ArenaStateBatch.names[{j}] is not {self.names[j]!r} (arena order)")
                pos += 4 + n
            pos = (pos + 1) & ~1
            if buf[pos] | (buf[pos + 1] << 8) != self.n_red:
                raise MessageError(f"ArenaStateBatch.n_red is not {self.n_red}")
            pos = (pos + 2 + 3) & ~3
            (count,) = u32(buf, pos)
            if count != n_envs * a * 4 or count == 0:
                raise MessageError(f"ArenaStateBatch.state has {count} values, expected {n_envs * a * 4}")
            pos = (pos + 4 + 7) & ~7
            state = np.frombuffer(data, np.float64, count, 4 + pos).reshape(n_envs, a, 4)
            pos = (pos + 8 * count + 3) & ~3
            (count,) = u32(buf, pos)
            if count != n_envs * a:
                raise MessageError(f"ArenaStateBatch.cooldown has {count} values, expected {n_envs * a}")
            cooldown = np.frombuffer(data, np.uint8, count, 8 + pos).reshape(n_envs, a)
            pos = (pos + 4 + count + 3) & ~3
            (count,) = u32(buf, pos)  # auth
            auth = bytes(buf[pos + 4 : pos + 4 + count])
            if len(auth) != count:
                raise MessageError("ArenaStateBatch: the serialized message is truncated")
            pos += 4 + count
        except (struct.error, IndexError, ValueError) as exc:
            if isinstance(exc, MessageError):
                raise
            raise MessageError("ArenaStateBatch: the serialized message is truncated") from None
        if not 0 <= len(buf) - pos <= 3:  # CDR pads the end to 4 bytes at most
            raise MessageError("ArenaStateBatch: the serialized message does not end where its layout ends")
        if not np.isfinite(state).all():
            raise MessageError("ArenaStateBatch.state holds NaN or inf")
        self.env_ids, self.auth = env_ids, auth
        return episode, step, t_max, state, cooldown, phase


def fill_action_batch(
    msg: ActionBatch,
    episode: int,
    step: int,
    version: int,
    actions: np.ndarray,
    log_probs: np.ndarray | None = None,
) -> ActionBatch:
    """An agent's answer to a state batch: `actions` (N,) ints in [0, 6), `log_probs` (N,) or None."""
    msg.episode, msg.step, msg.policy_version = episode, step, version
    msg.actions = _typed_array("B", actions, np.uint8)
    msg.log_probs = _typed_array("f", log_probs, np.float32) if log_probs is not None else array.array("f")
    return msg


@dataclass
class ActionBatchArrays:
    """An ActionBatch's fields (`actions` and `log_probs` are read-only views of the bytes when decoded)."""

    episode: int
    step: int
    name: str
    policy_version: int
    env_ids: np.ndarray  # (k,) uint32: empty unless a recorder kept a subset of arenas
    actions: np.ndarray  # (N,) uint8, as sent (range checks are the caller's)
    log_probs: np.ndarray  # (N,) or (0,) float32, as sent
    auth: bytes = b""  # the tag as sent (uav_duel_sim.auth checks it)


def action_batch_from_bytes(data: bytes) -> ActionBatchArrays:
    """A serialized ActionBatch (the arena's raw subscription) read without building rclpy's message.

    The layout is ActionBatch.msg in plain CDR, as ``action_from_bytes`` reads UavAction; another
    encapsulation falls back to ``deserialize_message``. Bytes that do not fit the layout raise MessageError;
    values are returned as sent (the arena checks sizes, ranges and log-probabilities and counts each reason).
    """
    if data[:4] != _CDR_LE:
        from rclpy.serialization import deserialize_message

        try:
            m = deserialize_message(data, ActionBatch)
        except Exception as exc:  # whatever rclpy raises for bytes it cannot read
            raise MessageError(f"ActionBatch: not deserializable ({exc})") from None
        return ActionBatchArrays(
            m.episode, m.step, m.name, m.policy_version,
            np.asarray(m.env_ids, np.uint32), np.frombuffer(m.actions, np.uint8),
            np.asarray(m.log_probs, np.float32), bytes(m.auth),
        )  # fmt: skip
    buf = memoryview(data)[4:]
    u32 = _U32.unpack_from
    try:
        (n,) = u32(buf, 8)
        pos = (12 + n + 3) & ~3
        episode, step, n = _U32X3.unpack_from(buf, pos)  # episode, step, len(name) + 1
        end = pos + 12 + n
        if n == 0 or buf[end - 1] != 0:
            raise MessageError("ActionBatch: the name is not a NUL-terminated CDR string")
        name = str(buf[pos + 12 : end - 1], "utf-8")
        pos = (end + 3) & ~3
        version, k = _U32X2.unpack_from(buf, pos)
        env_ids = np.frombuffer(data, np.uint32, k, 4 + pos + 8)
        pos += 8 + 4 * k
        (k,) = u32(buf, pos)
        actions = np.frombuffer(data, np.uint8, k, 4 + pos + 4)
        pos = (pos + 4 + k + 3) & ~3
        (k,) = u32(buf, pos)
        log_probs = np.frombuffer(data, np.float32, k, 4 + pos + 4)
        pos += 4 + 4 * k
        (k,) = u32(buf, pos)
        auth = bytes(buf[pos + 4 : pos + 4 + k])
        pos += 4 + k
        if len(auth) != k:
            raise IndexError
    except UnicodeDecodeError:
        raise MessageError("ActionBatch: the name is not UTF-8") from None
    except (struct.error, IndexError, ValueError) as exc:
        if isinstance(exc, MessageError):
            raise
        raise MessageError("ActionBatch: the serialized message is truncated") from None
    if not 0 <= len(buf) - pos <= 3:
        raise MessageError("ActionBatch: the serialized message does not end where ActionBatch ends")
    return ActionBatchArrays(episode, step, name, version, env_ids, actions, log_probs, auth)


@dataclass
class RolloutArrays:
    """A RolloutBatch as arrays: S steps of N arenas, every UAV (the joint view), validated.

    What an on-policy learner needs per step t and arena n, and how to get it:
    every UAV's local observation ``observations()`` (S + 1, N, A, O); a global state ``states`` (S + 1, N,
    A, 4) with ``cooldowns``; ``actions`` and ``rewards`` (S, N, A); the behaviour log-probability of each
    red action ``log_probs`` (S, N, R); ``policy_versions`` and ``defaulted`` per agent and step (S, A);
    ``terminated`` / ``truncated`` (S,); the step index ``steps()`` (S,); the state after the last step
    ``states[-1]`` (bootstrapping); each arena's episode id ``episodes()`` (N,).
    """

    arena: str
    seq: int
    episode: int  # of arena 0; arena k: (episode + k) mod 2**32
    first_step: int
    n_red: int
    env_ids: np.ndarray  # (N,) int64 arena index of each row
    states: np.ndarray  # (S + 1, N, A, 4) float32 x, y, yaw, speed
    cooldowns: np.ndarray  # (S + 1, N, A) int64
    actions: np.ndarray  # (S, N, A) int64
    rewards: np.ndarray  # (S, N, A) float32
    log_probs: np.ndarray  # (S, N, R) float32
    policy_versions: np.ndarray  # (S, A) uint32
    defaulted: np.ndarray  # (S, A) bool
    terminated: np.ndarray  # (S,) bool
    truncated: np.ndarray  # (S,) bool

    @property
    def n_steps(self) -> int:
        return int(self.actions.shape[0])

    @property
    def n_envs(self) -> int:
        return int(self.actions.shape[1])

    @property
    def n_agents(self) -> int:
        return int(self.actions.shape[2])

    def steps(self) -> np.ndarray:
        """(S,) int64: the step index t of each step (first_step + s)."""
        return self.first_step + np.arange(self.n_steps, dtype=np.int64)

    def episodes(self) -> np.ndarray:
        """(N,) int64: the episode id of each arena row."""
        return round_episodes(self.episode, self.env_ids)

    def observations(self) -> np.ndarray:
        """(S + 1, N, A, O) float32: every UAV's local observation at every state of the rollout.

        The core's gather (``core.observation.gather_observations`` with ``observation_index``) of the
        float32 states, so bit for bit the arena's own observations: the states hold the core's wrapped
        yaw, and float32 rounding commutes with a gather. (``local_observations`` would wrap the float32 yaw
        once more, which moves a yaw within 1e-7 below pi to -pi.)
        """
        a = self.n_agents
        return gather_observations(self.states, observation_index(self.n_red, a - self.n_red, 4))

    def as_transitions(self) -> TransitionArrays:
        """The rollout as S * N joint transitions (step-major: row s * N + n), for a replay buffer."""
        s, n, a = self.actions.shape
        obs = self.observations()
        o = obs.shape[-1]

        def per_step(x: np.ndarray) -> np.ndarray:  # (S, A) shared by the N arenas -> (S * N, A)
            return np.broadcast_to(x[:, None], (s, n, *x.shape[1:])).reshape(s * n, *x.shape[1:])

        return TransitionArrays(
            arena=self.arena,
            seq=self.seq,
            episode=self.episode,
            first_step=self.first_step,
            obs=obs[:-1].reshape(s * n, a, o),
            actions=self.actions.reshape(s * n, a),
            rewards=self.rewards.reshape(s * n, a),
            next_obs=obs[1:].reshape(s * n, a, o),
            terminated=np.repeat(self.terminated, n),
            truncated=np.repeat(self.truncated, n),
            policy_versions=per_step(self.policy_versions),
            defaulted=per_step(self.defaulted),
        )


def rollout_to_msg(r: RolloutArrays, stamp: Time | None = None) -> RolloutBatch:
    msg = RolloutBatch()
    if stamp is not None:
        msg.header.stamp = stamp
    s, n, a = r.actions.shape
    msg.arena, msg.seq, msg.episode, msg.first_step = r.arena, r.seq, r.episode, r.first_step
    msg.n_steps, msg.n_envs, msg.n_agents, msg.n_red = s, n, a, r.n_red
    if not np.array_equal(r.env_ids, np.arange(n)):
        msg.env_ids = _typed_array("I", r.env_ids, np.uint32)
    msg.states = _typed_array("f", r.states, np.float32)
    msg.cooldowns = _typed_array("B", r.cooldowns, np.uint8)
    msg.actions = _typed_array("B", r.actions, np.uint8)
    msg.rewards = _typed_array("f", r.rewards, np.float32)
    msg.log_probs = _typed_array("f", r.log_probs, np.float32)
    msg.policy_versions = _typed_array("I", r.policy_versions, np.uint32)
    msg.defaulted = np.asarray(r.defaulted, dtype=bool).ravel().tolist()
    msg.terminated = np.asarray(r.terminated, dtype=bool).tolist()
    msg.truncated = np.asarray(r.truncated, dtype=bool).tolist()
    return msg


def rollout_from_msg(
    msg: RolloutBatch, n_agents: int | None = None, n_red: int | None = None, n_actions: int = 6
) -> RolloutArrays:
    """Arrays from a RolloutBatch; every size, range and value is checked (MessageError otherwise)."""
    w = "RolloutBatch"
    s, n, a, r = int(msg.n_steps), int(msg.n_envs), int(msg.n_agents), int(msg.n_red)
    if s == 0 or n == 0 or a == 0:
        raise MessageError(f"{w} has an empty dimension (n_steps={s}, n_envs={n}, n_agents={a})")
    if not 1 <= r < a:
        raise MessageError(f"{w}: n_red={r} does not split {a} UAVs into two teams")
    if n_agents is not None and a != n_agents:
        raise MessageError(f"{w}.n_agents={a}, expected {n_agents}")
    if n_red is not None and r != n_red:
        raise MessageError(f"{w}.n_red={r}, expected {n_red}")
    sizes = {
        "states": (s + 1) * n * a * 4,
        "cooldowns": (s + 1) * n * a,
        "actions": s * n * a,
        "rewards": s * n * a,
        "log_probs": s * n * r,
        "policy_versions": s * a,
        "defaulted": s * a,
        "terminated": s,
        "truncated": s,
    }
    for field, want in sizes.items():
        _sized(w, field, getattr(msg, field), want)
    states = np.frombuffer(msg.states, dtype=np.float32).reshape(s + 1, n, a, 4)
    rewards = np.frombuffer(msg.rewards, dtype=np.float32).reshape(s, n, a)
    log_probs = np.frombuffer(msg.log_probs, dtype=np.float32).reshape(s, n, r)
    _finite(w, "states", states)
    _finite(w, "rewards", rewards)
    _check_log_probs(w, log_probs)
    actions = np.frombuffer(bytes(msg.actions), dtype=np.uint8)
    if actions.max(initial=0) >= n_actions:
        raise MessageError(f"{w}.actions has a value >= {n_actions}")
    return RolloutArrays(
        arena=msg.arena,
        seq=int(msg.seq),
        episode=int(msg.episode),
        first_step=int(msg.first_step),
        n_red=r,
        env_ids=env_rows(msg.env_ids, n, w),
        states=states.copy(),
        cooldowns=np.frombuffer(bytes(msg.cooldowns), dtype=np.uint8).reshape(s + 1, n, a).astype(np.int64),
        actions=actions.astype(np.int64).reshape(s, n, a),
        rewards=rewards.copy(),
        log_probs=log_probs.copy(),
        policy_versions=np.asarray(msg.policy_versions, dtype=np.uint32).reshape(s, a),
        defaulted=np.asarray(msg.defaulted, dtype=bool).reshape(s, a),
        terminated=np.asarray(msg.terminated, dtype=bool),
        truncated=np.asarray(msg.truncated, dtype=bool),
    )


@dataclass
class EpisodeResultArrays:
    """An EpisodeResultBatch as arrays (validated): the N episodes of one round."""

    arena: str
    episode: int  # of arena 0
    steps: int
    env_ids: np.ndarray  # (N,) int64
    names: list[str]
    returns: np.ndarray  # (N, A) float32
    hits: np.ndarray  # (N, A) int64
    misses: np.ndarray
    times_hit: np.ndarray
    defaulted_actions: np.ndarray
    red_return: np.ndarray  # (N,) float32
    blue_return: np.ndarray
    winner: np.ndarray  # (N,) int64: EpisodeResult.WINNER_RED / WINNER_BLUE / DRAW

    def episodes(self) -> np.ndarray:
        return round_episodes(self.episode, self.env_ids)

    def outcomes(self) -> list[EpisodeOutcome]:
        """One EpisodeOutcome per arena (what a learner needs of each episode)."""
        return [
            EpisodeOutcome(self.arena, int(e), self.steps, int(w))
            for e, w in zip(self.episodes().tolist(), self.winner.tolist(), strict=True)
        ]


def episode_results_to_msg(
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
    winner: np.ndarray,
    stamp: Time | None = None,
) -> EpisodeResultBatch:
    """EpisodeResultBatch of a round: per-arena arrays (N, A) (`defaulted` may be (A,), shared by all N),
    `winner` (N,) from the core (BatchArena.winner(): the one win rule)."""
    returns = np.asarray(returns)
    n, a = returns.shape
    msg = EpisodeResultBatch()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.arena, msg.episode, msg.steps, msg.n_envs = arena, episode, steps, n
    msg.names = list(names)
    msg.returns = _typed_array("f", returns, np.float32)
    msg.hits = _typed_array("H", hits, np.uint16)
    msg.misses = _typed_array("H", misses, np.uint16)
    msg.times_hit = _typed_array("H", times_hit, np.uint16)
    msg.defaulted_actions = _typed_array("H", np.broadcast_to(defaulted, (n, a)), np.uint16)
    red, blue = team_returns(returns, n_red)
    msg.red_return, msg.blue_return = _typed_array("f", red, np.float32), _typed_array("f", blue, np.float32)
    if not winners_valid(winner):
        raise ValueError("winner holds a value that is not one of EpisodeResult's constants")
    msg.winner = _typed_array("B", winner, np.uint8)
    return msg


def episode_results_from_msg(
    msg: EpisodeResultBatch, expected_names: Sequence[str] | None = None
) -> EpisodeResultArrays:
    """Arrays from an EpisodeResultBatch, validated (names, sizes, finite returns, winner constants)."""
    w = "EpisodeResultBatch"
    names, n = list(msg.names), int(msg.n_envs)
    if expected_names is not None and names != list(expected_names):
        raise MessageError(f"{w}.names {names} != expected {list(expected_names)}")
    a = len(names)
    for field in ("returns", "hits", "misses", "times_hit", "defaulted_actions"):
        _sized(w, field, getattr(msg, field), n * a)
    for field in ("red_return", "blue_return", "winner"):
        _sized(w, field, getattr(msg, field), n)
    win = np.frombuffer(bytes(msg.winner), dtype=np.uint8).astype(np.int64)
    if not winners_valid(win):
        raise MessageError(f"{w}.winner holds a value that is not one of EpisodeResult's constants")
    returns = np.asarray(msg.returns, dtype=np.float32).reshape(n, a)
    red, blue = np.asarray(msg.red_return, np.float32), np.asarray(msg.blue_return, np.float32)
    for field, arr in (("returns", returns), ("red_return", red), ("blue_return", blue)):
        _finite(w, field, arr)

    def counts(field: str) -> np.ndarray:
        return np.asarray(getattr(msg, field), dtype=np.int64).reshape(n, a)

    return EpisodeResultArrays(
        arena=msg.arena,
        episode=int(msg.episode),
        steps=int(msg.steps),
        env_ids=env_rows(msg.env_ids, n, w),
        names=names,
        returns=returns,
        hits=counts("hits"),
        misses=counts("misses"),
        times_hit=counts("times_hit"),
        defaulted_actions=counts("defaulted_actions"),
        red_return=red,
        blue_return=blue,
        winner=win,
    )


# Fields with an arena axis, per batched type: field -> the axis before it (0: none; "s": n_steps; "s+1").
_ENV_AXIS_FIELDS: dict[str, dict[str, int | str]] = {
    "ArenaStateBatch": {"state": 0, "cooldown": 0},
    "ActionBatch": {"actions": 0, "log_probs": 0},
    "RolloutBatch": {"states": "s+1", "cooldowns": "s+1", "actions": "s", "rewards": "s", "log_probs": "s"},
    "EpisodeResultBatch": {
        **dict.fromkeys(("returns", "hits", "misses", "times_hit", "defaulted_actions"), 0),
        **dict.fromkeys(("red_return", "blue_return", "winner"), 0),
    },
}
BATCHED_TYPES = tuple(f"uav_duel_msgs/msg/{t}" for t in _ENV_AXIS_FIELDS)


def select_envs(msg: Any, envs: Sequence[int]) -> Any:
    """The rows of arenas `envs` of a batched message (a copy of its type; `env_ids` says which they are).

    For a recorder that keeps a subset of the arenas: the bag stays a sensible size and its messages stay
    valid messages of their types. Raises MessageError when the message's arrays do not fit its sizes.
    """
    kind = type(msg).__name__
    fields = _ENV_AXIS_FIELDS[kind]
    n = int(msg.n_envs) if hasattr(msg, "n_envs") else len(msg.actions)
    ids = env_rows(msg.env_ids, n, kind)
    keep = np.flatnonzero(np.isin(ids, np.asarray(list(envs), dtype=np.int64)))
    out = type(msg)()
    for name in msg.get_fields_and_field_types():
        setattr(out, name, getattr(msg, name))
    lead = {0: 1, "s": int(getattr(msg, "n_steps", 0)), "s+1": int(getattr(msg, "n_steps", 0)) + 1}
    for name, axis in fields.items():
        values = getattr(msg, name)
        if name == "log_probs" and kind == "ActionBatch" and len(values) == 0:
            continue
        rows = lead[axis]
        per = len(values) // max(rows * n, 1)
        if per * rows * n != len(values) or (len(values) == 0 and n):
            raise MessageError(f"{kind}.{name} has {len(values)} values, not a multiple of {rows} x {n}")
        arr = np.asarray(values).reshape(rows, n, per)[:, keep]
        if isinstance(values, array.array):
            picked = array.array(values.typecode)
            picked.frombytes(np.ascontiguousarray(arr).tobytes())
        else:  # bool[] fields are lists
            picked = arr.ravel().tolist()
        setattr(out, name, picked)
    if hasattr(out, "n_envs"):
        out.n_envs = int(keep.size)
    out.env_ids = _typed_array("I", ids[keep], np.uint32)
    return out


# --- the system's topics with their types and QoS (recorder, replay, tools) ---------------------------
RECORDER_STATUS_TOPIC = "recorder/status"  # NodeStatus: the recorder's per-topic received/written counts
# /clock: best effort and shallow, as rclpy's own time source subscribes; the recorder's request must
# match any offer, and a reliable request would not match a best-effort clock publisher.
CLOCK_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST)


@dataclass(frozen=True)
class TopicSpec:
    """One topic of the system: its name as its publisher uses it, its type and its QoS.

    `group` lets a tool pick topics by role: "states", "actions", "results", "transitions", "status",
    "markers", "clock", "learner", "weights". `arena_messages` says which arena nodes publish it: "single"
    (n_envs = 1), "batched" (n_envs > 1) or "both".
    """

    name: str
    type_name: str  # e.g. "uav_duel_msgs/msg/ArenaState"
    qos: QoSProfile
    group: str
    arena_messages: str = "both"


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
    pkg, one, batched = "uav_duel_msgs/msg", "single", "batched"
    return [
        TopicSpec(ARENA_STATE_TOPIC, "uav_duel_msgs/msg/ArenaState", STATE_WRITER_QOS, "states", one),
        *(TopicSpec(uav_state_topic(n), state, STATE_WRITER_QOS, "states") for n in names),
        TopicSpec(ACTIONS_TOPIC, "uav_duel_msgs/msg/UavAction", ACTION_QOS, "actions", one),
        TopicSpec(EPISODE_RESULT_TOPIC, "uav_duel_msgs/msg/EpisodeResult", RESULT_QOS, "results", one),
        TopicSpec(
            TRANSITIONS_TOPIC, "uav_duel_msgs/msg/TransitionBatch", TRANSITIONS_QOS, "transitions", one
        ),
        TopicSpec(ARENA_STATUS_TOPIC, status, STATUS_QOS, "status"),
        *(TopicSpec(agent_status_topic(n), status, STATUS_QOS, "status") for n in names),
        TopicSpec(MARKERS_TOPIC, "visualization_msgs/msg/MarkerArray", MARKERS_QOS, "markers"),
        TopicSpec(CLOCK_TOPIC, "rosgraph_msgs/msg/Clock", CLOCK_QOS, "clock"),
        # an arena node with n_envs > 1: the same roles, batched
        TopicSpec(
            ARENA_STATE_BATCH_TOPIC, f"{pkg}/ArenaStateBatch", STATE_BATCH_WRITER_QOS, "states", batched
        ),
        TopicSpec(ACTION_BATCH_TOPIC, f"{pkg}/ActionBatch", ACTION_QOS, "actions", batched),
        TopicSpec(EPISODE_RESULT_BATCH_TOPIC, f"{pkg}/EpisodeResultBatch", RESULT_QOS, "results", batched),
        TopicSpec(ROLLOUT_TOPIC, f"{pkg}/RolloutBatch", ROLLOUT_QOS, "transitions", batched),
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
