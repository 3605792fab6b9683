"""The system's topics: names, name builders, QoS profiles (each with its reason) and the TopicSpec tables.

Every node takes its topics and QoS from here, so that the arena, the agents, the learner, the recorder and
the tests cannot drift apart. Topic names are relative: a node started in a namespace
(``--ros-args -r __ns:=/arena1``) gets its own copy of every arena topic, so several arenas run side by
side. The learner's topics live under one absolute prefix (default ``/learner``) because one learner serves
many arenas.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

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
SCORE_TOPIC = "arena/score"  # JSON: the last episode's score and hits (from EpisodeResult), for a person
# An arena node with n_envs > 1 (N arenas) speaks these instead of the four above (docs/arena-node.md).
ARENA_STATE_BATCH_TOPIC = "arena/state_batch"  # ArenaStateBatch: all UAVs of N arenas, one message per step
ACTION_BATCH_TOPIC = "action_batch"  # ActionBatch: one agent's N actions, one message per agent per step
ROLLOUT_TOPIC = "rollouts"  # RolloutBatch: steps of N arenas, for the learner
EPISODE_RESULT_BATCH_TOPIC = "episode_result_batch"  # EpisodeResultBatch: the N episodes of a round
DEFAULT_LEARNER_PREFIX = "/learner"


def uav_state_topic(name: str, env: int = 0) -> str:
    """Per-UAV state topic (UavState), e.g. ``uav/adv1/state``; arena k > 0 of a batched node: ``env<k>/...``."""
    return f"uav/{name}/state" if env == 0 else f"env{env}/uav/{name}/state"


def uav_cmd_vel_topic(name: str) -> str:
    """A person's steering of one UAV (geometry_msgs/Twist), e.g. ``uav/adv1/cmd_vel`` (docs/play.md)."""
    return f"uav/{name}/cmd_vel"


def uav_fire_topic(name: str) -> str:
    """A person's fire presses for one UAV (std_msgs/Bool, true = fire once), e.g. ``uav/adv1/fire``."""
    return f"uav/{name}/fire"


# The human pilot's command types (docs/play.md): what the viewer accepts from a Foxglove client.
TWIST_TYPE = "geometry_msgs/msg/Twist"
BOOL_TYPE = "std_msgs/msg/Bool"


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
# A person's commands (docs/play.md). Steering is a level that the next Twist replaces, so its reader keeps
# only the newest and is best effort: it matches any Twist publisher (teleop_twist_keyboard's reliable one
# too), and a lost sample is replaced by the stream's next. A fire press is an event: reliable, kept until
# taken. The command writers (the viewer, the keyboard) are reliable, as ROS tools' defaults are, which
# matches both readers.
CMD_VEL_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST)
FIRE_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
COMMAND_WRITER_QOS = QoSProfile(
    depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST
)
MARKERS_QOS = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)

# Readers' own depths (depth is not part of QoS matching). A reader's history holds up to `depth` samples
# before its node looks at any of them, so a reader of a message with unbounded sequences holds at most
# depth x the largest message a sender puts there; each depth below is chosen with that product in mind
# (docs/faults.md, "Readers": every reader of every node, with its bound). The writers above keep their
# deep histories for the recorder; these readers need far less.
# The arena's action reader: lockstep keeps at most one answer per UAV and step in flight (plus a re-sent
# state's answers), so 256 holds every answer of 128 UAVs twice; x a real ActionBatch (9 bytes per arena,
# at most 148 KB at MAX_ENVS) that is 38 MB.
ACTION_READER_QOS = QoSProfile(
    depth=256, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST
)
# The learner's (and the viewer's) TransitionBatch reader: 100 batches are 100 episodes of a learner that
# stopped reading (at the default one batch per episode); x the learner's max_feed_bytes.
TRANSITIONS_READER_QOS = QoSProfile(
    depth=100, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST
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
    "markers", "clock", "learner", "weights". `arena_messages` says which arena nodes publish it: "single"
    (n_envs = 1), "batched" (n_envs > 1) or "both".
    """

    name: str
    type_name: str  # e.g. "uav_duel_msgs/msg/ArenaState"
    qos: QoSProfile
    group: str
    arena_messages: str = "both"


def arena_topic(namespace: str, topic: str, node_namespace: str = "/") -> str:
    """Absolute name of `topic` in `namespace`: the one namespace rule of every node, tool and test.

    An absolute `topic` is itself. `namespace` "" is `node_namespace` (a tool's own namespace for its
    `arena_namespaces` entries; the root namespace by default); "/" is the root; "arena1", "/arena1/" and
    " arena1 " all mean "/arena1". `topic` "" names the namespace itself ("/arena1/", root "/"): the learner's
    key of an arena. A recorded (absolute) name moves under a namespace as a relative one: replay resolves
    ``arena_topic(ns, recorded.lstrip("/"))``.
    """
    if topic.startswith("/"):
        return topic
    ns = (node_namespace if namespace == "" else namespace).strip().strip("/")
    return f"/{ns}/{topic}" if ns else f"/{topic}"


def topic_namespace(topic: str, suffix: str) -> str | None:
    """The namespace in which the relative `suffix` resolves to `topic` (the inverse of `arena_topic`), or None.

    ("/a1/arena/state", "arena/state") -> "/a1"; the root namespace is "/"; a topic that does not end in
    "/" + suffix is None (so "/a1arena/state" is no arena's state topic).
    """
    tail = "/" + suffix
    if not topic.endswith(tail):
        return None
    return topic[: -len(tail)] or "/"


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
