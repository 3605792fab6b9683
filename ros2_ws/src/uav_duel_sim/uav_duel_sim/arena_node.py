"""`ros2 run uav_duel_sim arena`: N arenas (core.BatchArena, n_envs = N) stepped in lockstep over DDS.

The node is a thin adapter: the physics, rewards, observation and win rule are the core's
(docs/arena-spec.md); topic names and QoS are ros_topics', message conversions convert's. What lives here is the
protocol (docs/arena-node.md):

* Each step t it publishes the packed ``arena/state`` (what agents use) and, unless turned off, every
  UAV's ``uav/<name>/state``, with episode and step ids; sim time on ``clock``; throttled markers.
* **Lockstep**: step t advances once a valid ``UavAction`` for (episode, t) of every agent-flown UAV is in.
  Invalid actions are counted per reason and never applied; the first valid action of a UAV for a step
  wins. A UAV still missing after ``action_timeout_s`` gets the default action HOLD (counted, logged,
  flagged ``defaulted`` in the transitions) and the episode goes on. While actions are missing the state
  is re-sent every ``state_resend_s`` (agents answer a re-sent state with the same action), which covers
  an agent whose subscription matched a moment after the state went out.
* **Realtime** (``mode: realtime``): one step per ``dt / realtime_speed`` of wall time with whatever actions
  are in (``realtime_speed`` 0.5: half speed, for a person playing, docs/play.md). Until the tick a UAV's
  newer valid action for the step replaces its earlier one (``realtime_newest_wins``), so a person's command
  that comes late in a step still counts at that step.
* UAVs can be flown by the arena itself with a core pilot (``red_pilot``, ``blue_pilot``, ``pilot.<uav>``).
* Transitions of all UAVs go out in ``TransitionBatch`` messages (every ``transition_batch_steps`` steps and
  at episode end), an ``EpisodeResult`` at each episode end, counters in ``NodeStatus`` on ``arena/status``.
* With this run's keyring (``keyring`` / ``UAV_DUEL_KEYRING``, uav_duel_sim.auth, docs/faults.md): actions
  are checked (each UAV's action key), every state carries one tag per UAV under its state key, transitions,
  rollouts and results the feed key's tag, and the learner's TrainingStatus must carry its signature and a
  rising sequence (refusals counted by reason).
* **N arenas** (``n_envs`` > 1): one BatchArena of N arenas that step in lockstep and start and end their
  episodes together (a round of N episodes), with the batched messages: one ``ArenaStateBatch`` per step,
  one ``ActionBatch`` of N actions per agent per step, ``RolloutBatch`` and ``EpisodeResultBatch``. The
  protocol is the same one (timeouts, re-sends, rejections and back-pressure act per batch); only the
  messages differ. ``n_envs: 1`` (the default) is one arena with the messages above.

Every ``ArenaParams`` field is a node parameter (derived from the dataclass), plus the node's own below.
All are read-only. A bad value is one error line naming the parameter and exit code 2.
"""

from __future__ import annotations

import array
import sys
import time
from typing import Any

import numpy as np
import rclpy
import rclpy.duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from uav_duel_msgs.msg import (
    ActionBatch,
    ArenaState,
    ArenaStateBatch,
    EpisodeResult,
    EpisodeResultBatch,
    NodeStatus,
    RolloutBatch,
    TrainingStatus,
    TransitionBatch,
    UavAction,
    UavState,
)
from uav_duel_sim import auth, cdr, convert, markers, node_params, ros_topics
from uav_duel_sim.arena_auth import ArenaAuth
from uav_duel_sim.convert import EPISODE_IDS, MAX_ENVS
from uav_duel_sim.core.arena import BatchArena
from uav_duel_sim.core.observation import STATE_X, STATE_Y, STATE_YAW
from uav_duel_sim.core.params import N_ACTIONS, Action, ArenaParams
from uav_duel_sim.core.pilots import PILOTS
from uav_duel_sim.core.schedule import ScheduleState
from uav_duel_sim.node_params import ConfigError
from uav_duel_sim.node_params import Param as _Opt
from uav_duel_sim.node_runner import run_node
from uav_duel_sim.threads import blas_threads

DEFAULT_ACTION = int(Action.HOLD)  # applied for an action missing at the lockstep timeout


def wall_clock_episode_id() -> int:
    """`first_episode: -1`: the wall clock in milliseconds, modulo 2**32.

    Why: episode ids key the learner's de-duplication of EpisodeResults and the bag tools' episodes, so a
    restarted arena (same node name) must not reuse the ids of its earlier run. This start value is above
    every id of the earlier run unless that run averaged more than one episode per millisecond, or the
    restart falls exactly on the 49.7-day wrap-around.
    """
    return (time.time_ns() // 1_000_000) % EPISODE_IDS


MODES = ("lockstep", "realtime")
AGENT = "agent"  # pilot value: the UAV is flown by an agent node (alias "none": no internal pilot)
PILOT_CHOICES = (AGENT, "none", *sorted(PILOTS))

REJECT_REASONS = (
    "malformed",
    "unknown_uav",
    "out_of_range",
    "wrong_episode",
    "wrong_step",
    "internal_uav",
    "duplicate",
    "wrong_size",  # n_envs > 1: an ActionBatch whose actions / log_probs / env_ids do not fit the N arenas
    "bad_log_prob",  # n_envs > 1: a log-probability that is NaN, infinite or above 0
    "untagged",  # with a keyring: an action without an auth tag (its agent has no keys of this run)
    "bad_tag",  # with a keyring: a tag that is not this run's tag of the action for its UAV and step
)
COUNTERS = (
    "steps",
    "episodes",
    "actions_accepted",
    "actions_repeated",  # the same action again for the same step (the answer to a re-sent state)
    "actions_replaced",  # realtime_newest_wins: a newer, different action for the step replaced the earlier
    "actions_late",  # realtime_newest_wins: a newer, different action for the step that had just gone
    "actions_defaulted",
    "actions_rejected",
    *(f"rejected_{r}" for r in REJECT_REASONS),
    "states_resent",
    "transition_batches",
    "episodes_held",  # next episode held back while the learner was behind (max_learner_backlog)
    "held_ms",  # wall time spent holding, in ms
    "n_envs",  # arenas stepped together (a setting, reported so that a reader can scale the counters)
    "opponent_phase",  # the opponent schedule's current phase (0 without one)
    "blas_threads",  # numpy's BLAS threads in this process (uav_duel_sim.threads: 1 unless the user set it)
    "training_status_accepted",  # learner statuses taken (back-pressure / wait_for_weights)
    # with the learner's public key: statuses refused, by reason (uav_duel_sim.auth.SIGNATURE_REASONS)
    *(f"training_status_rejected_{r}" for r in auth.SIGNATURE_REASONS),
    "training_status_rejected_oversized",  # arrays and strings over auth.MAX_STATUS_BYTES: not hashed
)


# Every ArenaParams field, from the dataclass's metadata (description, range, choices), and the node's own.
ARENA_PARAMS: dict[str, _Opt] = node_params.arena_param_table()
NODE_PARAMS: dict[str, _Opt] = {
    "seed": _Opt(0, "seed of the spawn generator (and of the internal pilots)", 0, 2**31 - 1),
    "n_envs": _Opt(
        1,
        "arenas stepped together, in lockstep, starting and ending their episodes together: 1 = one arena "
        "with ArenaState/UavAction/TransitionBatch/EpisodeResult; N > 1 = the batched messages "
        "(ArenaStateBatch/ActionBatch/RolloutBatch/EpisodeResultBatch)",
        1,
        MAX_ENVS,
    ),
    "episodes": _Opt(
        0,
        "episodes to play before exiting 0 (0 = forever); with n_envs = N whole rounds of N episodes, "
        "so ceil(episodes / N) rounds",
        0,
        2**31 - 1,
    ),
    "opponent_schedule": _Opt(
        "",
        "n_envs > 1: the opponents' schedule, YAML [{episodes: N|null, until_red_hits: H, opponents: "
        "PILOT|{PILOT: weight}}] (uav_duel_sim.core.schedule): the arena keeps the place, gates on its own "
        "rounds' red hits, announces the phase in every ArenaStateBatch; blue agents with the same "
        "pilot_schedule fly it ('' = none)",
    ),
    "first_episode": _Opt(
        0,
        "id of this run's first episode (-1 = the wall clock in ms mod 2**32: a restarted arena never "
        "reuses the ids of its earlier run)",
        -1,
        EPISODE_IDS - 1,
    ),
    "mode": _Opt(
        "lockstep", "lockstep: step when all actions are in; realtime: one step per dt", choices=MODES
    ),
    "realtime_speed": _Opt(
        1.0,
        "realtime: sim seconds per wall second (one step per dt / realtime_speed; 0.5 = half speed)",
        0.01,
        100.0,
    ),
    "realtime_newest_wins": _Opt(
        True,
        "realtime: a UAV's newer valid action for the current step replaces its earlier one until the tick "
        "(false: the first wins, as in lockstep, where the step goes as soon as every action is in)",
    ),
    "action_timeout_s": _Opt(
        0.5, "lockstep: a missing action is replaced by HOLD after this (0 = wait forever)", 0.0, 3600.0
    ),
    "state_resend_s": _Opt(
        0.1, "lockstep: re-send the state while actions are missing, this often (0 = never)", 0.0, 3600.0
    ),
    "start_wait_s": _Opt(
        30.0,
        "wait up to this long for every agent to be matched before the first step (0 = no wait)",
        0.0,
        3600.0,
    ),
    "start_min_subscribers": _Opt(
        -1,
        "before the first step, wait (up to start_wait_s) for this many arena/state subscribers (-1 = one per agent-flown UAV)",
        -1,
        100000,
    ),
    "start_min_transition_subscribers": _Opt(
        0,
        "before the first step, also wait (up to start_wait_s) for this many transitions subscribers, e.g. "
        "1 for the learner: batches sent before it matched never reach it (0 = no wait)",
        0,
        100000,
    ),
    "max_learner_backlog": _Opt(
        0,
        "back-pressure: hold the next episode while the learner's TrainingStatus.update_backlog exceeds "
        "this, so that the learner keeps to its update ratio (0 = off)",
        0,
        2**31 - 1,
    ),
    "keyring": _Opt(
        "",
        f"this run's keyring file (else ${auth.KEYRING_ENV}; none: actions are not authenticated)",
    ),
    "require_auth": _Opt(
        True,
        f"fail closed: refuse to start without this run's keyring or with one lacking a key of this arena's "
        f"links (uav_duel_sim.auth.arena_key_needs); false only on purpose (${auth.INSECURE_ENV}=1, which the runner's "
        f"--insecure sets, turns it off too)",
    ),
    "wait_for_weights": _Opt(
        False,
        "on-policy back-pressure: hold each episode (round) until the learner has published weights newer "
        "than every red action of the last one (TrainingStatus.policy_versions), so each is flown by the "
        "weights learnt from the one before (synchronous PPO: no stale data)",
    ),
    "learner_prefix": _Opt(
        ros_topics.DEFAULT_LEARNER_PREFIX,
        "the learner's topic prefix (its training_status, for back-pressure)",
    ),
    "learner_status_timeout_s": _Opt(
        5.0,
        "back-pressure: a learner silent for this long is taken as gone and no longer waited for",
        0.1,
        3600.0,
    ),
    "transition_batch_steps": _Opt(
        0, "steps per TransitionBatch (0 = the whole episode, capped at 65535)", 0, 65535
    ),
    "exit_ack_wait_s": _Opt(
        1.0,
        "at exit, wait up to this long in all for the readers' acknowledgements of transitions, results, "
        "status and states (a repair of a large sample over a real network needs a few seconds)",
        0.0,
        3600.0,
    ),
    "publish_uav_topics": _Opt(True, "also publish each UAV's UavState on uav/<name>/state"),
    "uav_topic_envs": _Opt(
        [0],
        "n_envs > 1: the arenas whose UAVs get UavState topics (arena 0 on uav/<name>/state, arena k on "
        "env<k>/uav/<name>/state)",
        0,
        MAX_ENVS - 1,
    ),
    "publish_clock": _Opt(True, "publish sim time on clock (rosgraph_msgs/Clock)"),
    "markers_rate_hz": _Opt(
        10.0, "MarkerArray publications per second of wall time at most (0 = off)", 0.0, 1000.0
    ),
    "status_period_s": _Opt(
        1.0, "seconds between NodeStatus publications (also at every episode end)", 0.01, 3600.0
    ),
    "red_pilot": _Opt(
        AGENT, "who flies the red UAVs: agent (agent nodes) or a core pilot", choices=PILOT_CHOICES
    ),
    "blue_pilot": _Opt(
        AGENT, "who flies the blue UAVs: agent (agent nodes) or a core pilot", choices=PILOT_CHOICES
    ),
}
# Back-pressure: episodes an arena may begin on one learner status. Without such a bound a learner whose
# status comes late (its update thread holds the GIL on a loaded machine) would see many episodes played on
# an old, low backlog - measured: 200 updates written off in one test run under CI load.
EPISODES_PER_STATUS = 2
PILOT_PARAM_PREFIX = "pilot."  # pilot.<uav>: per-UAV override of red_pilot / blue_pilot ("" = the team's)


class _Rows:
    """Preallocated rows of the transitions message being filled (reused: the conversion copies them):
    what every step has once per agent or once, whatever the number of arenas."""

    def __init__(self, rows: int, n_agents: int) -> None:
        self.versions = np.zeros((rows, n_agents), np.uint32)
        self.defaulted = np.zeros((rows, n_agents), bool)
        self.terminated = np.zeros(rows, bool)
        self.truncated = np.zeros(rows, bool)
        self.first_step = 0
        self.n = 0


class _Batch(_Rows):
    """One TransitionBatch (n_envs = 1)."""

    def __init__(self, rows: int, n_agents: int, obs_dim: int) -> None:
        super().__init__(rows, n_agents)
        self.obs = np.zeros((rows, n_agents, obs_dim), np.float32)
        self.next_obs = np.zeros_like(self.obs)
        self.actions = np.zeros((rows, n_agents), np.int64)
        self.rewards = np.zeros((rows, n_agents), np.float32)


class _Rollout(_Rows):
    """One RolloutBatch of N arenas (n_envs > 1): S steps and S + 1 states."""

    def __init__(self, rows: int, n_envs: int, n_agents: int, n_red: int) -> None:
        super().__init__(rows, n_agents)
        self.states = np.zeros((rows + 1, n_envs, n_agents, 4), np.float32)
        self.cooldowns = np.zeros((rows + 1, n_envs, n_agents), np.uint8)
        self.actions = np.zeros((rows, n_envs, n_agents), np.uint8)
        self.rewards = np.zeros((rows, n_envs, n_agents), np.float32)
        self.log_probs = np.zeros((rows, n_envs, n_red), np.float32)


class ArenaNode(Node):
    """The arena: states out, actions in, transitions and results out (see the module docstring)."""

    def __init__(self, node_name: str = "arena", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self._cfg, self.params, self._pilot_of = self._read_parameters()
        p, cfg = self.params, self._cfg
        self.names = p.names
        self.n_agents = n = p.n_agents
        self.arena_id = self.get_fully_qualified_name()
        self._index = {name: i for i, name in enumerate(self.names)}
        self._internal = [self._pilot_of[name] != AGENT for name in self.names]
        self.n_external = n - sum(self._internal)
        self._teams = np.asarray(p.teams)
        self._pilot_groups = [
            (PILOTS[kind], [i for i, name in enumerate(self.names) if self._pilot_of[name] == kind])
            for kind in sorted(set(self._pilot_of.values()) - {AGENT})
        ]
        self._pilot_rng = np.random.default_rng([cfg["seed"], 1])
        self.n_envs = n_envs = cfg["n_envs"]
        self._batched = n_envs > 1  # the batched messages; the protocol below is the same for any N
        self._schedule: ScheduleState | None = None
        if cfg["opponent_schedule"]:
            if not self._batched:
                raise ConfigError(
                    "parameter 'opponent_schedule' needs n_envs > 1 (it rides on ArenaStateBatch)"
                )
            phases = node_params.pilot_schedule("opponent_schedule", cfg["opponent_schedule"], gates=True)
            self._schedule = ScheduleState(phases)
        self._arena = BatchArena(p, n_envs=n_envs, seed=cfg["seed"])
        self._lockstep = cfg["mode"] == "lockstep"
        self._newest_wins = not self._lockstep and cfg["realtime_newest_wins"]
        self._auth_required = cfg["require_auth"] and not auth.insecure_by_env()
        self._auth = self._make_auth(cfg["keyring"], self._auth_required)
        self._timeout = cfg["action_timeout_s"]
        self._resend = cfg["state_resend_s"]

        # --- publishers and subscriptions (relative names: a namespace keeps arenas apart)
        uav_envs = sorted(set(cfg["uav_topic_envs"])) if self._batched else [0]
        if uav_envs and uav_envs[-1] >= n_envs:
            raise ConfigError(
                f"parameter 'uav_topic_envs': {uav_envs[-1]} is not an arena of n_envs={n_envs}"
            )
        # arena -> its UAVs' publishers (n_envs = 1: arena 0 only, on uav/<name>/state)
        self._uav_pubs: dict[int, list[Any]] = {
            k: [
                self.create_publisher(
                    UavState, ros_topics.uav_state_topic(nm, k), ros_topics.STATE_WRITER_QOS
                )
                for nm in self.names
            ]
            for k in (uav_envs if cfg["publish_uav_topics"] else [])
        }
        self._clock_pub = (
            self.create_publisher(Clock, ros_topics.CLOCK_TOPIC, ros_topics.CLOCK_QOS)
            if cfg["publish_clock"]
            else None
        )
        self._markers = (
            markers.Markers(self, p, cfg["markers_rate_hz"]) if cfg["markers_rate_hz"] > 0 else None
        )
        if self._batched:
            self._state_pub = self.create_publisher(
                ArenaStateBatch, ros_topics.ARENA_STATE_BATCH_TOPIC, ros_topics.STATE_BATCH_WRITER_QOS
            )
            self._trans_pub = self.create_publisher(
                RolloutBatch, ros_topics.ROLLOUT_TOPIC, ros_topics.ROLLOUT_QOS
            )
            self._result_pub = self.create_publisher(
                EpisodeResultBatch, ros_topics.EPISODE_RESULT_BATCH_TOPIC, ros_topics.RESULT_QOS
            )
            self._action_sub = self.create_subscription(
                ActionBatch,
                ros_topics.ACTION_BATCH_TOPIC,
                self._on_action,
                ros_topics.ACTION_READER_QOS,
                raw=True,
            )
        else:
            self._state_pub = self.create_publisher(
                ArenaState, ros_topics.ARENA_STATE_TOPIC, ros_topics.STATE_WRITER_QOS
            )
            self._trans_pub = self.create_publisher(
                TransitionBatch, ros_topics.TRANSITIONS_TOPIC, ros_topics.TRANSITIONS_QOS
            )
            self._result_pub = self.create_publisher(
                EpisodeResult, ros_topics.EPISODE_RESULT_TOPIC, ros_topics.RESULT_QOS
            )
            self._action_sub = self.create_subscription(
                UavAction, ros_topics.ACTIONS_TOPIC, self._on_action, ros_topics.ACTION_READER_QOS, raw=True
            )  # raw: the typed take builds a message object per action, several times the decode's cost
        self._status_pub = self.create_publisher(
            NodeStatus, ros_topics.ARENA_STATUS_TOPIC, ros_topics.STATUS_QOS
        )
        # Back-pressure (max_learner_backlog > 0): the learner's status says how far its updates are behind.
        self._max_backlog = cfg["max_learner_backlog"]
        # The learner's last update_backlog (None: no status yet) and when it came (at first: the start, so
        # that an arena waits up to learner_status_timeout_s for the first status before it counts as gone).
        self._backlog: int | None = None
        self._backlog_at = time.monotonic()
        self._episodes_on_status = 0  # episodes begun since the last status (EPISODES_PER_STATUS)
        self._held_since: float | None = None  # the next episode is held back since then
        # wait_for_weights: the newest weights version the learner has published (TrainingStatus), and the
        # newest red version that has flown (the next episode waits for newer weights).
        self._wait_weights = bool(cfg["wait_for_weights"])
        self._learner_version = 0
        self._flown_version = 0
        if self._max_backlog > 0 or self._wait_weights:
            prefix = cfg["learner_prefix"]
            if err := ros_topics.learner_prefix_error(prefix):
                raise ConfigError(err)
            self.create_subscription(
                TrainingStatus,
                ros_topics.training_status_topic(prefix),
                self._on_training_status,
                ros_topics.STATUS_QOS,
            )

        # --- episode and step bookkeeping
        self.counters = dict.fromkeys(COUNTERS, 0)
        self.counters["n_envs"] = n_envs
        self.counters["blas_threads"] = blas_threads()
        self.counters["auth_required"] = int(self._auth_required)  # the mode: 1 fail closed, 0 --insecure
        self.counters["auth_keyring"] = int(self._auth.on)
        self._last_rejection = ""
        first = cfg["first_episode"]
        self.first_episode = wall_clock_episode_id() if first < 0 else first
        self.episode = self.first_episode
        self._episodes_begun = 0  # episodes started in this run: the sim clock counts these
        self.t = 0
        self.finished = False  # the run is over (episodes reached or stop requested)
        self._started = False
        self._open = False  # a step is waiting for actions
        # This step's actions (N, A) and, per UAV, its version, whether it is in, and what its agent sent
        self._act = np.full((n_envs, n), DEFAULT_ACTION, np.int64)
        self._logp = np.zeros((n_envs, n), np.float32)  # n_envs > 1: the behaviour log-probabilities
        self._ver = [0] * n
        self._have = [False] * n
        self._answer: list[tuple[Any, ...] | None] = [None] * n  # (action(s), version[, log-probs]) sent
        self._prev_key = (-1, -1)  # (episode, step) of the step before, and its agents' answers
        self._prev_answer = self._answer
        self._missing = 0
        self._step_opened = self._last_send = 0.0
        self._obs = np.zeros((n_envs, n, p.obs_dim), np.float32)
        self._ep_defaulted = np.zeros(n, np.int64)  # per UAV (a default acts on all N arenas alike)
        self._state_msg: ArenaState | ArenaStateBatch | None = None
        self._uav_msgs: dict[int, ArenaState] = {}  # n_envs > 1: per arena, for its UavState topics
        self._packed = np.zeros((n_envs, n, 4), np.float64)  # n_envs > 1: the published state
        self._cooldown = np.zeros((n_envs, n), np.int64)  # of the published state (the pilots' input)
        rows = min(cfg["transition_batch_steps"] or p.t_max, p.t_max, 65535)
        self._batch: _Rows = (
            _Rollout(rows, n_envs, n, p.n_red) if self._batched else _Batch(rows, n, p.obs_dim)
        )
        self._seq = 0
        self._t0 = time.monotonic()

        tick = min([0.05] + [x / 4 for x in (self._timeout, self._resend) if x > 0])
        self.create_timer(max(tick, 0.002), self._on_tick)
        self.create_timer(cfg["status_period_s"], self.publish_status)
        if not self._lockstep:
            self.create_timer(p.dt / cfg["realtime_speed"], self._on_realtime_step)
        pilots = ", ".join(f"{nm}={self._pilot_of[nm]}" for nm in self.names if self._pilot_of[nm] != AGENT)
        self.get_logger().info(
            f"arena {self.arena_id}: {p.n_red}v{p.n_blue}, t_max={p.t_max}, mode={cfg['mode']}, "
            + (f"{n_envs} arenas (batched messages), " if self._batched else "")
            + f"episodes={cfg['episodes'] or 'forever'} from id {self.first_episode}, "
            f"{self.n_external} agent-flown UAVs"
            + (f", internal pilots: {pilots}" if pilots else "")
            + f", {self.counters['blas_threads']} BLAS thread(s), "
            + self._auth.describe()
        )
        if not self._auth.on:
            self.get_logger().warning(
                f"no keyring (parameter keyring / ${auth.KEYRING_ENV}): actions are NOT authenticated; "
                "anything that reaches this DDS domain can fly this arena's UAVs (docs/faults.md)"
            )
        node_params.refuse_changes(self)  # use_sim_time included: it would stop the timers for good

    def _make_auth(self, keyring: str, required: bool) -> ArenaAuth:
        """This run's keys (arena_auth.ArenaAuth; auth off without a keyring); ``required`` (require_auth):
        ConfigError unless the keyring holds every key of this arena's links."""
        try:
            ring = auth.load_keyring(keyring or None)
            if required:
                need = auth.arena_key_needs(self.get_namespace(), self.names)
                auth.require_keys(ring, need, self.get_fully_qualified_name())
            return ArenaAuth(
                ring, self.get_namespace(), self.names, self._internal, self._cfg["learner_prefix"]
            )
        except auth.KeyringError as exc:
            raise ConfigError(str(exc)) from None

    # ------------------------------------------------------------------ parameters
    def _read_parameters(self) -> tuple[dict[str, Any], ArenaParams, dict[str, str]]:
        # pilot.<uav> names depend on n_red / n_blue: unknown names are refused after those are declared.
        values = node_params.declare(self, {**ARENA_PARAMS, **NODE_PARAMS}, refuse_unknown=False)
        params = node_params.arena_params_from(values)
        cfg = {name: values[name] for name in NODE_PARAMS}
        teams = {uav: "red_pilot" if i < params.n_red else "blue_pilot" for i, uav in enumerate(params.names)}
        pilot_params = {
            PILOT_PARAM_PREFIX + uav: _Opt(
                "", f"who flies {uav}: '' ({team}), agent, or a core pilot", choices=("", *PILOT_CHOICES)
            )
            for uav, team in teams.items()
        }
        pilots = node_params.declare(self, pilot_params)
        pilot_of: dict[str, str] = {}
        for uav, team in teams.items():
            kind = pilots[PILOT_PARAM_PREFIX + uav] or cfg[team]
            pilot_of[uav] = AGENT if kind == "none" else kind
        return cfg, params, pilot_of

    # ------------------------------------------------------------------ the protocol
    def _on_tick(self) -> None:
        """Start-up wait, lockstep timeout and state re-send (checked on a timer, off the hot path)."""
        if self.finished:
            return
        now = time.monotonic()
        if not self._started:
            want_subs = self._cfg["start_min_subscribers"]
            want_learners = self._cfg["start_min_transition_subscribers"]
            ready = (
                self._action_sub.get_publisher_count() >= self.n_external
                and self._state_pub.get_subscription_count()
                >= (self.n_external if want_subs < 0 else want_subs)
                and self._trans_pub.get_subscription_count() >= want_learners
            )
            waited = now - self._t0
            if ready or waited >= self._cfg["start_wait_s"]:
                counts = (
                    f"{self._action_sub.get_publisher_count()} action publishers and "
                    f"{self._state_pub.get_subscription_count()} state subscribers"
                    + (
                        f" and {self._trans_pub.get_subscription_count()} transitions subscribers"
                        if want_learners
                        else ""
                    )
                    + f" after {waited:.1f} s"
                )
                if ready:
                    self.get_logger().info(f"starting: {counts}")
                else:
                    self.get_logger().warning(f"starting anyway: only {counts} ({self.n_external} agents)")
                self._started = True
                self._maybe_begin_episode(now)  # back-pressure applies to the first episode too
            return
        if self._held_since is not None:
            self._maybe_begin_episode(now)
            return
        if not (self._lockstep and self._open):
            return
        if self._timeout > 0 and now - self._step_opened >= self._timeout:
            key = (self.episode, self.t)
            self._take_waiting_actions()
            if self._open and (self.episode, self.t) == key:  # (the answers taken may have stepped)
                self._default_missing()
                self._advance()
        elif self._resend > 0 and now - self._last_send >= self._resend:
            self._last_send = now
            self.counters["states_resent"] += 1
            self._state_pub.publish(self._state_msg)

    def _on_training_status(self, msg: TrainingStatus) -> None:
        if self._auth.status_ring is not None and (why := self._auth.status_problem(msg)):
            c = self.counters
            c[f"training_status_rejected_{why[0]}"] += 1
            self._last_rejection = f"training status {why[0]}: {why[1]}"[:300]
            self.get_logger().warning(
                f"learner status refused ({why[0]}): {why[1]}", throttle_duration_sec=2.0
            )
            return
        self.counters["training_status_accepted"] += 1
        self._backlog, self._backlog_at = int(msg.update_backlog), time.monotonic()
        self._episodes_on_status = 0
        self._learner_version = max(msg.policy_versions, default=0)

    @property
    def held(self) -> bool:
        """The next episode waits for the learner to catch up (back-pressure)."""
        return self._held_since is not None

    def _maybe_begin_episode(self, now: float) -> None:
        """Begin the next episode unless the learner is behind by more than max_learner_backlog updates.

        Why at episode boundaries: an episode's transitions reach the learner at its end (whole-episode
        batches by default), so a step-level hold would not change what the learner sees. At most
        EPISODES_PER_STATUS episodes begin on one status (the backlog it reported is old news after). Before the
        learner's first status the backlog is unknown and counts as behind (an arena joining a learner that
        is already far behind must not play its first episodes into a full backlog). A learner that has not
        reported for learner_status_timeout_s (dead, or none at all) is not waited for.
        """
        stale = now - self._backlog_at > self._cfg["learner_status_timeout_s"]
        behind = bool(self._max_backlog) and (
            self._backlog is None  # unknown counts as behind
            or self._backlog > self._max_backlog
            or self._episodes_on_status >= EPISODES_PER_STATUS  # old news: wait for the next status
        )
        # version 0 flew nothing learnt (pilots, or actors before their first weights): nothing to wait for
        behind = behind or (self._wait_weights and self._learner_version <= self._flown_version)
        if behind and not stale:
            if self._held_since is None:
                self._held_since = now
                self.counters["episodes_held"] += 1
            return
        if self._held_since is not None:
            self.counters["held_ms"] += int(1000 * (now - self._held_since))
            if stale and behind:
                self.get_logger().warning(
                    f"no learner status for {self._cfg['learner_status_timeout_s']} s: not waiting for it",
                    throttle_duration_sec=10.0,
                )
            self._held_since = None
        self._episodes_on_status += 1
        self._begin_episode()

    def _on_realtime_step(self) -> None:
        if self._open and not self.finished:
            self._take_waiting_actions()
            self._default_missing()
            self._advance()

    def _take_waiting_actions(self) -> None:
        """Take every action already in the reader before a deadline defaults the missing ones.

        The executor runs this timer before the action callbacks that are ready beside it, and takes one
        message per callback: an arena that was held up (starved of CPU, or blocked in a publish to a
        killed agent's shared-memory port) would otherwise default answers that came in time."""
        sub = self._action_sub
        with sub.handle:
            while (got := sub.handle.take_message(sub.msg_type, sub.raw)) is not None:
                self._on_action(got[0])

    def _on_action(self, data: bytes) -> None:
        """Validate one action message (raw bytes: UavAction, or ActionBatch with n_envs > 1, see cdr's
        action_from_bytes / action_batch_from_bytes); the last missing one steps."""
        try:
            if self._batched:
                m = cdr.action_batch_from_bytes(data)
                episode, step, name, a, version = m.episode, m.step, m.name, m.actions, m.policy_version
                tag = m.auth
            else:
                m = None
                episode, step, name, a, version, tag = cdr.action_from_bytes(data)
        except convert.MessageError as exc:
            return self._reject("malformed", str(exc))
        i = self._index.get(name)
        if i is None:
            return self._reject("unknown_uav", f"unknown UAV {name!r}")
        # A batch's sizes before its tag: one of any length is refused before its payload is hashed.
        if self._batched and (problem := self._batch_size_problem(name, m)):
            return self._reject(*problem)
        # Authentication first: a forged action must not count as the UAV's answer (nor make the real one a
        # duplicate); a refused one is counted and logged with its reason.
        if self._auth.on and (
            why := self._auth.action_problem(i, self._batched, episode, step, a, version, m, tag)
        ):
            return self._reject(
                why,
                f"{name}: step {step} of episode {episode}: "
                + (
                    "no auth tag (an agent started without this run's keyring?)"
                    if why == "untagged"
                    else "not this run's tag for this UAV and step (forged, replayed or another run's)"
                ),
            )
        if self._batched:
            if problem := self._batch_problem(name, m):
                return self._reject(*problem)
            answer: tuple[Any, ...] = (m.actions.tobytes(), version, m.log_probs.tobytes())
        else:
            if a >= N_ACTIONS:
                return self._reject("out_of_range", f"{name}: action {a} is not in [0, {N_ACTIONS})")
            answer = (a, version)
        if step != self.t or episode != self.episode or not self._open:
            if (episode, step) == self._prev_key and self._prev_answer[i] == answer:
                self.counters["actions_repeated"] += 1  # a late answer to a re-sent state
                return None
            if (episode, step) == self._prev_key and self._newest_wins:
                self.counters["actions_late"] += 1  # a newer answer for the step that just went: not an error
                return None
            if episode != self.episode:
                return self._reject("wrong_episode", f"{name}: episode {episode}, current {self.episode}")
            return self._reject("wrong_step", f"{name}: step {step}, current {self.t} (ep {self.episode})")
        if self._internal[i]:
            return self._reject(
                "internal_uav", f"{name} is flown by the arena's {self._pilot_of[name]} pilot"
            )
        replaced = bool(self._have[i])
        if replaced:
            if self._answer[i] == answer:
                self.counters["actions_repeated"] += 1
                return None
            if not self._newest_wins:
                return self._reject("duplicate", f"{name}: a different second action for step {self.t}")
        self._act[:, i] = a
        if self._batched:
            self._logp[:, i] = m.log_probs if m.log_probs.size else 0.0
        self._ver[i] = version
        self._have[i] = True
        self._answer[i] = answer
        if replaced:
            self.counters["actions_replaced"] += 1
            return None
        self.counters["actions_accepted"] += 1
        self._missing -= 1
        if self._missing == 0 and self._lockstep:
            self._advance()
        return None

    def _batch_size_problem(self, name: str, m: cdr.ActionBatchArrays) -> tuple[str, str] | None:
        """(reason, text) when an ActionBatch's sizes do not fit the N arenas."""
        n = self.n_envs
        if m.actions.size != n or m.log_probs.size not in (0, n) or m.env_ids.size:
            return (
                "wrong_size",
                f"{name}: {m.actions.size} actions, {m.log_probs.size} log_probs, {m.env_ids.size} env_ids "
                f"(want {n}, 0 or {n}, and none: an agent answers every arena of the state)",
            )
        return None

    def _batch_problem(self, name: str, m: cdr.ActionBatchArrays) -> tuple[str, str] | None:
        """(reason, text) when an ActionBatch of the right sizes has an action out of range or a bad
        log-probability."""
        if int(m.actions.max()) >= N_ACTIONS:
            return "out_of_range", f"{name}: action {int(m.actions.max())} is not in [0, {N_ACTIONS})"
        if m.log_probs.size and not (np.isfinite(m.log_probs).all() and float(m.log_probs.max()) <= 0.0):
            return "bad_log_prob", f"{name}: a log-probability is NaN, infinite or above 0"
        return None

    def _reject(self, reason: str, text: str) -> None:
        text = text[:300]  # a forged megabyte-long UAV name must not become a megabyte log line / status
        self.counters["actions_rejected"] += 1
        self.counters["rejected_" + reason] += 1
        self._last_rejection = f"{reason}: {text}"
        self.get_logger().warning(f"action rejected ({reason}): {text}", throttle_duration_sec=1.0)

    def _default_missing(self) -> None:
        missing = [self.names[i] for i in range(self.n_agents) if not self._have[i]]
        if not missing:
            return
        for nm in missing:  # all N actions of a missing agent (one message each step) are defaulted alike
            i = self._index[nm]
            self._act[:, i], self._logp[:, i], self._ver[i], self._have[i] = DEFAULT_ACTION, 0.0, 0, True
            self._ep_defaulted[i] += 1
            self._batch.defaulted[self.t - self._batch.first_step, i] = True
        self.counters["actions_defaulted"] += len(missing)
        self._missing = 0
        if self._lockstep:
            self.get_logger().warning(
                f"episode {self.episode} step {self.t}: no action from {', '.join(missing)} after "
                f"{self._timeout:g} s, HOLD applied ({self.counters['actions_defaulted']} defaulted so far)",
                throttle_duration_sec=2.0,
            )

    def _begin_episode(self) -> None:
        self._obs = self._arena.reset()
        self.t = 0
        self._ep_defaulted[:] = 0
        self._batch.first_step, self._batch.n = 0, 0
        self._publish_state()
        self._open_step()

    def _open_step(self) -> None:
        """Make step self.t wait for its actions; the internal pilots answer at once."""
        n = self.n_agents
        self._have = list(self._internal)
        self._answer = [None] * n
        self._act[:] = DEFAULT_ACTION
        if self._batched:
            self._logp[:] = 0.0
        self._ver = [0] * n
        self._batch.defaulted[self.t - self._batch.first_step] = False
        if self._pilot_groups:
            for pilot, rows in self._pilot_groups:  # on (N, A, O): every arena in one call
                acts = pilot(
                    self._obs, self._pilot_rng, self.params, team=self._teams, cooldown=self._cooldown
                )
                self._act[:, rows] = acts[:, rows]
        self._missing = self.n_external
        self._step_opened = self._last_send = time.monotonic()
        self._open = True

    def step_internal(self, max_steps: int) -> None:
        """Lockstep with every UAV flown by the arena: no actions to wait for, step at once."""
        for _ in range(max_steps):
            if self.finished or not self._open:
                return
            self._advance()

    def _advance(self) -> None:
        """Apply the actions of step t, record the transition, publish step t + 1."""
        self._open = False
        self._prev_key, self._prev_answer = (self.episode, self.t), self._answer
        acts = self._act
        res = self._arena.step(acts)
        b = self._batch
        row = self.t - b.first_step
        if isinstance(b, _Rollout):  # the state rows are recorded with each published state
            b.actions[row] = acts
            b.rewards[row] = res.rewards
            b.log_probs[row] = self._logp[:, : self.params.n_red]
        else:
            b.obs[row] = self._obs[0]
            b.actions[row] = acts[0]
            b.rewards[row] = res.rewards[0]
            b.next_obs[row] = res.obs[0]
        b.versions[row] = self._ver
        # wait_for_weights: the next episode waits for weights newer than any that flew (versions only rise)
        if self._wait_weights:
            self._flown_version = max(self._flown_version, *self._ver[: self.params.n_red])
        b.terminated[row] = res.terminated[0]  # the N arenas end together (fixed t_max)
        b.truncated[row] = res.truncated[0]
        b.n = row + 1
        self._obs = res.obs
        self.t += 1
        self.counters["steps"] += 1
        # n_envs > 1: the packed state is enough (the full `state` copies ten arrays of N arenas)
        self._publish_state(None if self._batched else self._arena.state, res.info)
        done = bool(res.truncated[0] or res.terminated[0])
        if done or b.n == b.actions.shape[0]:
            self._publish_batch()
        if done:
            self._end_episode()
        else:
            self._open_step()

    def _publish_state(self, st: Any = None, info: Any = None) -> None:
        """Publish step self.t (`st`: the core's state, None = ask; `info`: the step's, for the markers)."""
        p = self.params
        stamp = convert.sim_time(self.t, p.dt, self._episodes_begun * (p.t_max + 1) * p.dt)
        if self._batched:
            st = self._publish_state_batch(stamp)
        else:
            st = self._arena.state if st is None else st
            args = (
                st.pos[0],
                st.yaw[0],
                st.speed[0],
                st.cooldown[0],
                st.returns[0],
                st.hits[0],
                st.times_hit[0],
            )
            if self._state_msg is None:
                msg = convert.make_state_msgs(
                    self.names, p.n_red, p.t_max, self.episode, self.t, stamp, *args
                )
            else:  # one message object, refilled: a fraction of the cost of building it anew
                msg = convert.fill_state_msgs(self._state_msg, self.episode, self.t, stamp, *args)
            self._state_msg = msg
            if self._auth.tags_states:
                # what the agents read: x, y, yaw as sent (float64), the speed as sent (float32), cooldowns
                speed = st.speed[0].astype(np.float32).astype(np.float64)
                packed = np.column_stack((st.pos[0], st.yaw[0], speed))
                self._tag_state(msg, False, 0, packed, st.cooldown[0])
            self._state_pub.publish(msg)
            # Skipping topics nobody listens to saves most of their cost (a count is ~2 us, a publish ~15 us).
            for pub, uav in zip(self._uav_pubs.get(0, []), msg.uavs, strict=False):
                if pub.get_subscription_count():
                    pub.publish(uav)
            self._cooldown = st.cooldown
        if self._clock_pub is not None and self._clock_pub.get_subscription_count():
            self._clock_pub.publish(Clock(clock=stamp))
        if self._markers is not None:
            if info is not None:
                self._markers.note_shots(info, st)
            self._markers.maybe_publish(st, stamp)

    def _publish_state_batch(self, stamp: Any) -> Any:
        """n_envs > 1: one ArenaStateBatch of every arena, the rollout's state row, the chosen arenas' UAVs;
        returns what the markers read (positions and yaws of the N arenas)."""
        p = self.params
        packed = self._arena.packed_state(self._packed)
        self._cooldown = cool = self._arena.cooldown
        if self._state_msg is None:
            self._state_msg = convert.make_state_batch(self.names, p.n_red, p.t_max, self.n_envs)
        phase = self._schedule.phase if self._schedule is not None else 0
        msg = convert.fill_state_batch(self._state_msg, self.episode, self.t, stamp, packed, cool, phase)
        if self._auth.tags_states:
            self._tag_state(msg, True, phase, packed, cool)
        self._state_pub.publish(msg)
        b = self._batch
        b.states[self.t - b.first_step] = packed
        b.cooldowns[self.t - b.first_step] = cool
        st = None
        for k, pubs in self._uav_pubs.items():
            if not any(pub.get_subscription_count() for pub in pubs):
                continue
            st = self._arena.state if st is None else st  # returns and hits: only for these topics
            ep = (self.episode + k) % EPISODE_IDS
            args = (
                st.pos[k],
                st.yaw[k],
                st.speed[k],
                st.cooldown[k],
                st.returns[k],
                st.hits[k],
                st.times_hit[k],
            )
            if k in self._uav_msgs:
                one = convert.fill_state_msgs(self._uav_msgs[k], ep, self.t, stamp, *args)
            else:
                one = convert.make_state_msgs(self.names, p.n_red, p.t_max, ep, self.t, stamp, *args)
                self._uav_msgs[k] = one
            for pub, uav in zip(pubs, one.uavs, strict=True):
                if pub.get_subscription_count():
                    pub.publish(uav)
        return markers.Pose(packed[..., STATE_X : STATE_Y + 1], packed[..., STATE_YAW])

    def _tag_state(self, msg: Any, batched: bool, phase: int, packed: Any, cooldown: Any) -> None:
        msg.auth = array.array(
            "B",
            self._auth.state_tags(batched, self.episode, self.t, self.params.t_max, phase, packed, cooldown),
        )

    def _feed(self, msg: Any) -> Any:
        """Tag an arena -> learner message when this run has the feed key."""
        if (tag := self._auth.feed_tag(msg)) is not None:
            msg.auth = array.array("B", tag)
        return msg

    def _publish_batch(self) -> None:
        b = self._batch
        if b.n == 0:
            return
        k = b.n
        stamp = self._state_msg.header.stamp
        if isinstance(b, _Rollout):
            rollout = convert.RolloutArrays(
                arena=self.arena_id, seq=self._seq, episode=self.episode, first_step=b.first_step,
                n_red=self.params.n_red, env_ids=np.arange(self.n_envs), states=b.states[: k + 1],
                cooldowns=b.cooldowns[: k + 1], actions=b.actions[:k], rewards=b.rewards[:k],
                log_probs=b.log_probs[:k], policy_versions=b.versions[:k], defaulted=b.defaulted[:k],
                terminated=b.terminated[:k], truncated=b.truncated[:k],
            )  # fmt: skip
            self._trans_pub.publish(self._feed(convert.rollout_to_msg(rollout, stamp)))
            # The last state is the next rollout's first (an episode's end overwrites it at the reset).
            b.states[0], b.cooldowns[0] = b.states[k], b.cooldowns[k]
        else:
            arrays = convert.TransitionArrays(
                arena=self.arena_id, seq=self._seq, episode=self.episode, first_step=b.first_step,
                obs=b.obs[:k], actions=b.actions[:k], rewards=b.rewards[:k], next_obs=b.next_obs[:k],
                terminated=b.terminated[:k], truncated=b.truncated[:k], policy_versions=b.versions[:k],
                defaulted=b.defaulted[:k],
            )  # fmt: skip
            self._trans_pub.publish(self._feed(convert.transitions_to_msg(arrays, stamp)))
        self._seq += 1
        self.counters["transition_batches"] += 1
        b.first_step, b.n = self.t, 0

    def _end_episode(self) -> None:
        p, st = self.params, self._arena.state
        winner = self._arena.winner()
        stamp = self._state_msg.header.stamp
        misses = st.misses + st.cooldown_fires  # EpisodeResult.misses counts cooldown shots too
        if self._batched:
            self._result_pub.publish(self._feed(
                convert.episode_results_to_msg(
                    self.arena_id, self.episode, self.t, self.names, p.n_red, st.returns, st.hits, misses,
                    st.times_hit, self._ep_defaulted, winner, stamp,
                )
            ))  # fmt: skip
            wins = np.bincount(winner, minlength=3)
            text = (
                f"episodes {self.episode}..{(self.episode + self.n_envs - 1) % EPISODE_IDS} done: red won "
                f"{wins[EpisodeResult.WINNER_RED]}, blue {wins[EpisodeResult.WINNER_BLUE]}, draws "
                f"{wins[EpisodeResult.DRAW]} of {self.n_envs}"
            )
        else:
            result = convert.episode_result_to_msg(
                self.arena_id, self.episode, self.t, self.names, p.n_red, st.returns[0], st.hits[0],
                misses[0], st.times_hit[0], self._ep_defaulted, int(winner[0]), stamp,
            )  # fmt: skip
            self._result_pub.publish(self._feed(result))
            text = (
                f"episode {self.episode} done: red {result.red_return:.3f} blue {result.blue_return:.3f} "
                f"winner {('red', 'blue', 'draw')[result.winner]}"
            )
        self.counters["episodes"] += self.n_envs
        if self._schedule is not None:  # the round's red hits may open the opponents' next phase
            hits = float(st.hits[:, : p.n_red].sum(1).mean())
            if why := self._schedule.observe_block(self.counters["episodes"], hits):
                text += f"; opponents: phase {self._schedule.phase} from the next round ({why}, {hits:.2f} red hits)"
            self.counters["opponent_phase"] = self._schedule.phase
        self.publish_status()
        self.get_logger().info(f"{text}, defaulted {int(self._ep_defaulted.sum())}")
        if self._cfg["episodes"] and self.counters["episodes"] >= self._cfg["episodes"]:
            self.finished = True
            return
        self.episode = (self.episode + self.n_envs) % EPISODE_IDS
        self._episodes_begun += 1
        self._maybe_begin_episode(time.monotonic())

    def publish_status(self) -> None:
        msg = NodeStatus(node=self.arena_id, counter_names=list(self.counters))
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.counter_values = list(self.counters.values())
        msg.last_rejection = self._last_rejection
        self._status_pub.publish(msg)

    def close(self, ack_budget_s: float | None = None) -> None:
        """Stop: publish what is pending (partial transitions, the counters), wait a little for the acks.

        The data is on its way at publish(); waiting for acknowledgements only covers a retransmission.
        Fast DDS acknowledges on its heartbeat period (a second or more), so the wait is capped at
        `ack_budget_s` in all (default: the `exit_ack_wait_s` parameter; the per-UAV state topics too), and topics nobody reads are not
        waited for. A sample a reader still has to repair (a fragment of a large one lost on a real
        network) is lost with the writer: give such runs a longer budget.
        """
        self.finished = True
        if self._batch.n:
            self._publish_batch()  # the steps of an interrupted episode are valid transitions too
        self.publish_status()
        budget = self._cfg["exit_ack_wait_s"] if ack_budget_s is None else ack_budget_s
        deadline = time.monotonic() + budget
        uav_pubs = [pub for pubs in self._uav_pubs.values() for pub in pubs]
        for pub in (self._trans_pub, self._result_pub, self._status_pub, self._state_pub, *uav_pubs):
            left = deadline - time.monotonic()
            if pub.get_subscription_count() and not (
                left > 0 and pub.wait_for_all_acked(rclpy.duration.Duration(seconds=left))
            ):
                self.get_logger().warning(
                    f"exit: {pub.topic_name} not acknowledged by every reader within {budget:g} s "
                    "(exit_ack_wait_s): a reader may miss its newest samples"
                )


def _between_spins(node: ArenaNode) -> float:
    """Internal pilots only (lockstep): step here, between spins, so nothing waits on DDS."""
    if node.n_external == 0 and node._lockstep:
        node.step_internal(50)
        return 0.0 if node._started and not node.held else 0.05
    return 0.1


def _finish(node: ArenaNode, stopped: bool) -> None:
    node.get_logger().info(
        ("stopped by signal" if stopped else f"played {node.counters['episodes']} episodes")
        + f": {node.counters['steps']} steps, {node.counters['actions_defaulted']} defaulted, "
        f"{node.counters['actions_rejected']} rejected actions"
    )
    node.close()  # publishes what is pending: the runner's own signal handling keeps the context up


def main(argv: list[str] | None = None) -> int:
    return run_node(
        ArenaNode,
        name="arena",
        argv=argv,
        executor="events",
        between_spins=_between_spins,
        done=lambda node: node.finished,
        finish=_finish,
    )


if __name__ == "__main__":
    sys.exit(main())
