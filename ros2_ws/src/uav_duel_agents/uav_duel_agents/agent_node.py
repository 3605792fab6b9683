"""`ros2 run uav_duel_agents agent`: one decentralised actor, one process per UAV (docs/agents.md).

The agent knows only its own UAV's name and the team sizes. For every ArenaState it builds its own local
observation with the core's observation table (the one definition of the layout, core.observation), picks
an action, and publishes a UavAction tagged with the state's episode and step and the version of the
weights that chose it. Everything happens in the subscription callback, on preallocated buffers: the arena
steps in lockstep and waits for all agents, so the agent's per-step work bounds the whole swarm's rate.

Policies: ``actor`` (a numpy MLP from a policy file and/or live weights from the learner; torch is never
imported), ``random``, ``scripted``, ``idle`` (the core's pilots, on this agent's observation), ``human``
(a person's Twist and fire commands on uav/<uav>/cmd_vel and uav/<uav>/fire, uav_duel_agents.human,
docs/play.md).

Batched arenas (an arena node with n_envs = N > 1): the agent also answers every ArenaStateBatch with one
ActionBatch of N actions, from one forward pass (or one pilot call) over the N observations of its UAV,
with the behaviour log-probabilities of an actor's actions. It needs no setting for that: it answers
whichever of the two state topics its arena publishes.

Live weights arrive on a reliable transient-local topic, so that a late or restarted agent gets the newest
weights at once. Every update goes through uav_duel_agents.weights: a rejected update is logged with its
reason and counted (NodeStatus on uav/<uav>/agent_status) and the agent keeps flying its last good policy.

Authentication (uav_duel_sim.auth, docs/faults.md): with this run's keyring (parameter ``keyring`` or
``UAV_DUEL_KEYRING``; the swarm runner hands each agent its own) every action carries the HMAC tag of its
run, UAV, episode, step and content under this UAV's own key, and weights and exploration must carry the
learner's Ed25519 signature. With this UAV's state key too, every state must carry this UAV's tag (one per
UAV in the state, uav_duel_sim.auth.check_state_tag) and be newer than the last one taken by its arena
incarnation and counter (auth.Freshness; the same state re-sent is taken again); a refused state is counted by reason and never observed or answered. Without a keyring the agent says so at
start and sends untagged actions, which an arena that holds the run's keys refuses.
"""

from __future__ import annotations

import array
import math
import sys
import time
from typing import Any

import numpy as np
from rclpy.node import Node
from rclpy.serialization import deserialize_message

from uav_duel_agents import weights as wmod
from uav_duel_agents.human import DEFAULT_TIMEOUT_S, HumanPilot
from uav_duel_agents.policy_file import FLIGHTS, POLICIES, NumpyActor, flight_of, load_policy
from uav_duel_msgs.msg import (
    ActionBatch,
    ActorWeights,
    ArenaState,
    ArenaStateBatch,
    Exploration,
    NodeStatus,
    UavAction,
)
from uav_duel_sim import auth, cdr, convert, node_params, ros_topics
from uav_duel_sim.core.observation import (
    STATE_YAW,
    gather_observations,
    mirror_observations,
    mirror_slot,
    observation_index,
    wrap_angle,
)
from uav_duel_sim.core.params import N_ACTIONS, TEAM_BLUE, TEAM_RED, Action, ArenaParams, uav_names
from uav_duel_sim.core.pilots import PILOTS, Pilot
from uav_duel_sim.core.schedule import assignments
from uav_duel_sim.node_params import ConfigError, Param, arena_param_table
from uav_duel_sim.node_runner import EXECUTORS, Refusal, run_node
from uav_duel_sim.threads import blas_threads

# An actor on live weights that has none yet (no policy file) does not answer states for up to this long
# after the first state it receives: a restarted agent's latched weights are on their way (discovery of the
# learner can finish after the arena's, so its publisher count says nothing yet), the arena re-sends the
# state, and the answer then flies the newest weights instead of HOLD with version 0. Without a learner
# this costs the first WEIGHTS_WAIT_S once (the arena defaults those steps).
WEIGHTS_WAIT_S = 3.0

# Counters published on the agent's NodeStatus topic, in this order (docs/agents.md).
COUNTERS = (
    "states_received",
    "states_rejected",
    # with this UAV's state key: states refused, by reason (uav_duel_sim.auth.RECEIVE_REASONS)
    *(f"states_rejected_{r}" for r in auth.RECEIVE_REASONS),
    "states_repeated",
    "states_slow_path",
    "actions_sent",
    "actions_without_policy",
    "states_deferred",
    "weights_accepted",
    "weights_rejected",
    *(f"weights_rejected_{r}" for r in wmod.REASONS),
    "exploration_accepted",
    "exploration_rejected",
    *(f"exploration_rejected_{r}" for r in wmod.REASONS),
    "policy_version",
    "exploration_sequence",
    "act_ns_total",
    "act_ns_max",
    "n_envs",  # arenas of the last state (1: ArenaState; N: ArenaStateBatch)
    "blas_threads",  # numpy's BLAS threads in this process (uav_duel_sim.threads: 1 unless the user set it)
    # policy human (uav_duel_agents.human): commands heard, refused (non-finite), shots fired, presses lapsed
    "human_twists",
    "human_fires",
    "human_refused",
    "human_fired",
    "human_lapsed",
    "human_reanswers",  # reanswer: answers sent again for the current step because a command changed them
)


def finish_observation(packed: np.ndarray, index: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Wrap the yaw column of a filled packed state (..., A, 4) and gather one UAV's observation into ``out``.

    ``index`` is this UAV's row of ``observation_index(n_red, n_blue, 4)`` (shape (1, obs_dim)), ``out``
    (..., 1, obs_dim) float32: one arena (A, 4) or N arenas (N, A, 4) at once. The result equals this UAV's
    row of ``core.observation.local_observations`` (the same gather table and yaw wrapping, the core's
    functions), without its per-call allocations.
    """
    yaw = packed[..., STATE_YAW]
    wrap_angle(yaw, out=yaw)
    return gather_observations(packed, index, out=out)


def choose_actions(
    obs: np.ndarray,
    actor: NumpyActor | None,
    pilot: Pilot | None,
    rng: np.random.Generator,
    *,
    explore: bool = False,
    tau: float = 1.0,
    params: ArenaParams | None = None,
    team: int = TEAM_RED,
    cooldown: Any = None,
    log_probs: bool = False,
) -> tuple[np.ndarray, np.ndarray | None]:
    """One UAV's actions (N,) for its observations (N, obs_dim), and their behaviour log-probabilities.

    The policy of docs/agents.md: an actor greedy (log-probability 0: the action had probability 1) or
    sampling softmax(logits / tau) (its log-probability); else the pilot on the observations and the UAV's
    `cooldown` (N,) (no log-probabilities: None); neither (an actor without weights yet): HOLD, None.
    One call for N arenas is N single calls (N = 1 each) in one: the same actions for the same generator.
    """
    n = obs.shape[0]
    if actor is not None:
        if explore:
            if log_probs:
                return actor.sample_with_log_prob(obs, tau, rng, cooldown)
            return np.asarray(actor.sample(obs, tau, rng, cooldown)), None
        return np.asarray(actor.greedy(obs, cooldown)), (np.zeros(n, np.float32) if log_probs else None)
    if pilot is None:
        return np.full(n, int(Action.HOLD), np.int64), None
    return pilot(obs, rng, params, team=team, cooldown=cooldown), None


def observe(
    msg: ArenaState, names: list[str], packed: np.ndarray, index: np.ndarray, out: np.ndarray
) -> np.ndarray:
    """One UAV's observation from a deserialized ArenaState (raises convert.MessageError)."""
    convert.pack_state_into(msg, packed, names)
    return finish_observation(packed, index, out)


PARAMS: dict[str, Param] = {
    "uav": Param("", "this agent's UAV (adv1..advN red, agt1..agtM blue)"),
    "policy": Param("scripted", "actor | a pilot of core.pilots.PILOTS | schedule | human", choices=POLICIES),
    "policy_file": Param("", "actor: policy file to fly until newer live weights arrive"),
    "actor_name": Param("", "actor: which actor of the policy file to fly (default: uav)"),
    "live_weights": Param(True, "actor: take live weights from the learner"),
    "mirror": Param(
        False,
        "actor on a blue UAV: fly a red-trained actor in the mirror-image game (its observation turned by 180 "
        "degrees, core.observation.mirror_observations; actor_name defaults to red UAV n-1-k's for blue UAV "
        "k); needs n_red = n_blue and live_weights false",
    ),
    "learner_prefix": Param(ros_topics.DEFAULT_LEARNER_PREFIX, "the learner's topic prefix"),
    "explore": Param(False, "actor: sample softmax(logits/tau_exp), tau_exp from the learner (training)"),
    "flight": Param(
        "file",
        "actor without explore: file (as the policy file's flight metadata says) | greedy | sample "
        "(at tau_default)",
        choices=FLIGHTS,
    ),
    "pilot_schedule": Param(
        "",
        "policy schedule: pilots by episode, YAML [{episodes: N|null, opponents: PILOT|{PILOT: weight}}]"
        " (uav_duel_sim.core.schedule: a round's arenas split between a phase's pilots by weight)",
    ),
    "command_timeout_s": Param(
        DEFAULT_TIMEOUT_S,
        "human: a Twist steers this long after it arrived, then HOLD; a fire press lapses after it (> 0)",
        0.0,
        lo_open=True,
    ),
    "reanswer": Param(
        False,
        "human: a command that changes the current step's answer sends that answer again at once (a realtime "
        "arena with realtime_newest_wins takes the newest before its tick, so a command counts at the next step)",
    ),
    "tau_default": Param(
        1.0, "actor+explore: tau_exp until the learner publishes one (> 0)", 0.0, lo_open=True
    ),
    "seed": Param(-1, "RNG seed for sampling and random pilots (-1: from the OS)", -1, 2**63 - 1),
    "keyring": Param(
        "", f"this run's keyring file (else ${auth.KEYRING_ENV}; none: actions untagged, weights unsigned)"
    ),
    "require_auth": Param(
        True,
        f"fail closed: refuse to start without this run's keyring or with one lacking a key of this agent's "
        f"links (uav_duel_sim.auth.agent_key_needs); false only on purpose (${auth.INSECURE_ENV}=1, which the runner's "
        f"--insecure sets, turns it off too)",
    ),
    "executor": Param(
        "events", "events (EventsExecutor, fast) | single (SingleThreadedExecutor)", choices=EXECUTORS
    ),
    "raw_state": Param(
        True, "read ArenaState from its serialized bytes (cdr.ArenaStateDecoder), not rclpy's objects"
    ),
    "status_period": Param(1.0, "seconds between NodeStatus publications (> 0)", 0.0, lo_open=True),
    # Every ArenaParams field too, with the arena node's names: n_red / n_blue fix the observation layout,
    # r_hit, c_min and the turn step steer the pilots (the swarm passes the arena's values to its agents).
    **arena_param_table(note="must match the arena's"),
}


class AgentNode(Node):
    """One UAV's actor: ArenaState in, UavAction out."""

    def __init__(self, node_name: str = "agent", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        cfg = node_params.declare(self, PARAMS)
        self.cfg = cfg
        self.uav: str = cfg["uav"]
        self.policy: str = cfg["policy"]
        self.explore: bool = cfg["explore"]
        self.tau: float = cfg["tau_default"]
        self.flight: str = cfg["flight"]
        seed: int = cfg["seed"]
        status_period: float = cfg["status_period"]
        self.arena_params = node_params.arena_params_from(cfg)  # ConfigError naming a bad field
        n_red, n_blue = self.arena_params.n_red, self.arena_params.n_blue
        self.names = uav_names(n_red, n_blue)
        if self.uav not in self.names:
            raise ConfigError(f"parameter 'uav': {self.uav!r} is not one of {self.names}")
        self._schedule = None
        if self.policy == "schedule":
            # gates allowed: a batched arena announces the phase it decided (ArenaStateBatch.opponent_phase)
            self._schedule = node_params.pilot_schedule("pilot_schedule", cfg["pilot_schedule"], gates=True)
        elif cfg["pilot_schedule"]:
            raise ConfigError("parameter 'pilot_schedule' needs policy:=schedule")
        self.index = self.names.index(self.uav)
        self.rng = np.random.default_rng(None if seed < 0 else seed)

        # Per-step buffers: packed state (A, 4) in the core's columns, and this UAV's row of the gather table.
        self._packed = np.zeros((len(self.names), 4), dtype=np.float64)
        self._index = observation_index(n_red, n_blue, 4)[self.index : self.index + 1]
        self.obs_dim = int(self._index.shape[1])
        if self.obs_dim != self.arena_params.obs_dim:
            raise ValueError(
                f"observation table gives {self.obs_dim} values, ArenaParams {self.arena_params.obs_dim}"
            )
        self._obs2 = np.zeros((1, self.obs_dim), dtype=np.float32)
        self.obs = self._obs2[0]
        # Batched states (N arenas): (N, A, 4) and (N, 1, obs_dim), sized by the first ArenaStateBatch.
        self._bpacked = np.zeros((0, len(self.names), 4), dtype=np.float64)
        self._bobs = np.zeros((0, 1, self.obs_dim), dtype=np.float32)

        self.counters = dict.fromkeys(COUNTERS, 0)
        self.counters["blas_threads"] = blas_threads()
        self.last_rejection = ""
        self.actor: NumpyActor | None = None
        self.version = 0
        self.exploration_sequence = 0
        self._last_key: tuple[int, int] | None = None
        self._last_action = int(Action.HOLD)
        self._last_version = 0  # the version that chose _last_action (a re-sent state gets both again)
        self._pilot = None if self.policy in ("actor", "schedule", "human") else PILOTS[self.policy]
        self._reanswer_on = cfg["reanswer"]
        self._last_n = 0  # arenas of the state last answered (reanswer: single arenas only)
        self._human = self._setup_human(cfg["command_timeout_s"]) if self.policy == "human" else None
        self._team = TEAM_RED if self.index < n_red else TEAM_BLUE
        self._cooldown = 0  # own weapon cooldown from the state (the pilots' `cooldown`, not in the obs)
        # This run's keyring: the action tags (this UAV's own key) and the learner's public key.
        self._ring = auth.load_keyring(cfg["keyring"] or None)
        required = cfg["require_auth"] and not auth.insecure_by_env()
        if required:
            need = auth.agent_key_needs(self.get_namespace(), self.uav)
            auth.require_keys(self._ring, need, self.get_fully_qualified_name())
        self.counters["auth_required"] = int(required)  # the mode: 1 fail closed, 0 --insecure
        self.counters["auth_keyring"] = int(self._ring is not None)
        self._action_key = b""
        self._action_label = auth.action_label(self.get_namespace(), self.uav)
        if self._ring is not None:
            self._action_key = self._ring.hmac_key(self._action_label)
        # The states' tag for this UAV (checked when this keyring holds its state key, as the swarm runner's do)
        label = auth.state_label(self.get_namespace(), self.uav)
        state_key = b"" if self._ring is None else self._ring.hmac_keys.get(label, b"")
        self._state_mac = auth.Gmac(state_key, self._ring.run_id, label) if state_key else None
        self._state_order = auth.Freshness(repeat_ok=True)  # the arena re-sends the state it waits on
        self._weights_sub: Any = None
        self._wait_weights_until: float | None = None  # set by the first state (WEIGHTS_WAIT_S)
        self._log_gate: dict[tuple[str, str], tuple[float, int]] = {}

        self._action = UavAction()
        self._action.name = self.uav
        self._pub = self.create_publisher(UavAction, ros_topics.ACTIONS_TOPIC, ros_topics.ACTION_QOS)
        self._batch_action = ActionBatch(name=self.uav)
        self._batch_pub = self.create_publisher(
            ActionBatch, ros_topics.ACTION_BATCH_TOPIC, ros_topics.ACTION_QOS
        )
        self._status_pub = self.create_publisher(
            NodeStatus, ros_topics.agent_status_topic(self.uav), ros_topics.STATUS_QOS
        )

        self._mirror = self._mirror_check(cfg)
        if self.policy == "actor":
            default_actor = self.names[mirror_slot(self.index - n_red, n_blue)] if self._mirror else self.uav
            file_flight = self._setup_actor(cfg["policy_file"], cfg["actor_name"] or default_actor)
            self._follow_learner_tau = self.explore  # training: the learner's exploration temperature
            if not self.explore and (
                self.flight == "sample" or (self.flight == "file" and file_flight[0] == "sample")
            ):
                # Fly the team the way it wins (its file's flight metadata): sampled, at the file's tau.
                self.explore = True
                self.tau = file_flight[1] if self.flight == "file" else self.tau
            prefix = cfg["learner_prefix"]
            if err := ros_topics.learner_prefix_error(prefix):
                raise ValueError(err)
            if cfg["live_weights"] and self._ring is not None and self._ring.verify_key is None:
                raise auth.KeyringError(f"{self._ring.source}: no learner public key for live weights")
            if cfg["live_weights"]:
                self._weights_sub = self.create_subscription(
                    ActorWeights,
                    ros_topics.weights_topic(self.uav, prefix),
                    self._on_weights,
                    ros_topics.LATCHED_QOS,
                )
            if self._follow_learner_tau:
                self.create_subscription(
                    Exploration,
                    ros_topics.exploration_topic(prefix),
                    self._on_exploration,
                    ros_topics.LATCHED_QOS,
                )
            if self.actor is None and not cfg["live_weights"]:
                raise ValueError("policy actor needs a policy_file or live_weights:=true")
        if cfg["raw_state"]:
            self._decoder = cdr.ArenaStateDecoder(self.names)
            self.create_subscription(
                ArenaState, ros_topics.ARENA_STATE_TOPIC, self._on_state_raw, ros_topics.STATE_QOS, raw=True
            )
        else:
            self.create_subscription(
                ArenaState, ros_topics.ARENA_STATE_TOPIC, self._on_state, ros_topics.STATE_QOS
            )
        # Batched arenas: always read raw (cdr.StateBatchDecoder; another encapsulation falls back).
        self._batch_decoder = cdr.StateBatchDecoder(self.names, n_red)
        self.create_subscription(
            ArenaStateBatch,
            ros_topics.ARENA_STATE_BATCH_TOPIC,
            self._on_state_batch_raw,
            ros_topics.STATE_QOS,
            raw=True,
        )
        self.create_timer(status_period, self.publish_status)
        if self._ring is None:
            self.get_logger().warning(
                f"{self.uav}: no keyring (parameter keyring / ${auth.KEYRING_ENV}): actions are sent "
                "untagged (an arena with this run's keys refuses them) and weights are not signature-checked"
            )
        self.get_logger().info(
            f"{self.uav}: policy {self.policy}"
            + (f" (version {self.version}, explore={self.explore})" if self.policy == "actor" else "")
            + f", auth {'on (run ' + self._ring.run_id.hex()[:8] + ')' if self._ring else 'OFF'}"
            + (", states checked" if self._state_mac else "")
        )
        node_params.refuse_changes(self)  # no change through the (unauthenticated) parameter services

    # --- policy ---------------------------------------------------------------------------------------
    def _mirror_check(self, cfg: dict[str, Any]) -> bool:
        """Whether this UAV flies through the mirror (parameter mirror); ConfigError where it cannot."""
        if not cfg["mirror"]:
            return False
        p = self.arena_params
        why = (
            "needs policy actor" if self.policy != "actor"
            else "is for a blue UAV (a red-trained actor flies red as it is)" if self._team != TEAM_BLUE
            else f"needs n_red = n_blue (here {p.n_red} and {p.n_blue})" if p.n_red != p.n_blue
            else "needs live_weights false (the learner's live weights are for the UAVs it trains)"
            if cfg["live_weights"]
            else ""
        )  # fmt: skip
        if why:
            raise ConfigError(f"parameter 'mirror': {why}")
        return True

    def _setup_human(self, timeout_s: float) -> HumanPilot:
        """Policy human: the person's commands on this UAV's cmd_vel / fire topics (docs/play.md)."""
        from geometry_msgs.msg import Twist
        from std_msgs.msg import Bool

        human = HumanPilot(timeout_s)

        def on_twist(m: Twist) -> None:
            if not human.on_twist(m.linear.x, m.angular.z, m.linear.z, time.monotonic()):
                self.get_logger().warning(f"refused a non-finite Twist: {m}", throttle_duration_sec=1.0)
            elif self._reanswer_on:
                self._reanswer()

        def on_fire(m: Bool) -> None:
            human.on_fire(m.data, time.monotonic())
            if self._reanswer_on:
                self._reanswer()

        self.create_subscription(
            Twist, ros_topics.uav_cmd_vel_topic(self.uav), on_twist, ros_topics.CMD_VEL_QOS
        )
        self.create_subscription(Bool, ros_topics.uav_fire_topic(self.uav), on_fire, ros_topics.FIRE_QOS)
        return human

    def _reanswer(self) -> None:
        """Policy human with reanswer: the answer of the step last answered (single arena), again, if the
        newest command changes it. The arena takes it if that step is still open (realtime_newest_wins) and
        counts it late otherwise; a FIRE that came too late is answered again (uav_duel_agents.human)."""
        if self._last_key is None or self._last_n != 1:
            return
        act = self._human_action(int(self._cooldown))
        if act != self._last_action:
            self._last_action = act
            self.counters["human_reanswers"] += 1
            self._answer(self._last_key, time.perf_counter_ns(), reanswer=True)

    def _human_action(self, cooldown: int) -> int:
        """Policy human: the person's action now (HumanPilot.action), its counters into NodeStatus's."""
        assert self._human is not None
        act = int(self._human.action(time.monotonic(), cooldown))
        self.counters.update({f"human_{k}": v for k, v in self._human.counts.items()})
        return act

    def _setup_actor(self, policy_file: str, actor_name: str) -> tuple[str, float]:
        """Load the policy file (if any); returns the (mode, tau) its flight metadata asks for."""
        if not policy_file:
            self.get_logger().info(f"{self.uav}: no policy file: HOLD (version 0) until live weights arrive")
            return "greedy", self.tau
        pf = load_policy(policy_file)
        if actor_name not in pf.actors:
            raise ValueError(
                f"policy file {policy_file} has no actor {actor_name!r} (it has {sorted(pf.actors)})"
            )
        actor = pf.actors[actor_name]
        if actor.obs_dim != self.obs_dim or actor.n_actions != N_ACTIONS:
            raise ValueError(
                f"policy file {policy_file}: actor {actor_name} maps {actor.obs_dim} -> {actor.n_actions}, "
                f"this arena needs {self.obs_dim} -> {N_ACTIONS}"
            )
        self.actor = actor
        version = pf.metadata.get("policy_version", 0)  # written by the learner's exporter
        if isinstance(version, bool) or not isinstance(version, int) or not 0 <= version < 2**32:
            self.get_logger().warning(
                f"policy file {policy_file}: policy_version {version!r} unusable, flying as 0"
            )
            version = 0
        self.version = version
        self.counters["policy_version"] = self.version
        try:
            return flight_of(pf.metadata)
        except ValueError as e:
            raise ValueError(f"policy file {policy_file}: {e}") from None

    def _choose(
        self, obs: np.ndarray, cooldown: Any, log_probs: bool, episode: int = 0, phase: int | None = None
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """This UAV's actions for observations (N, obs_dim) (N = 1: the single arena), see choose_actions.

        A pilot schedule flies each arena's pilot of the phase the arena announces (`phase`, batched arenas)
        or, a single arena, of the phase of `episode` by the episode count."""
        if self._schedule is not None:
            acts = np.empty(obs.shape[0], np.int64)
            cool = np.broadcast_to(np.asarray(cooldown), obs.shape[:1])
            for spec, sl in assignments(self._schedule, int(episode), obs.shape[0], phase):
                acts[sl] = PILOTS[spec](
                    obs[sl], self.rng, self.arena_params, team=self._team, cooldown=cool[sl]
                )
            return acts, None
        if self._human is not None:  # every arena of a batch gets the one person's action
            act = self._human_action(int(np.asarray(cooldown).flat[0]))
            return np.full(obs.shape[0], act, np.int64), None
        if self.actor is None and self._pilot is None:  # actor without weights yet
            self.counters["actions_without_policy"] += obs.shape[0]
        if self._mirror:  # the red-trained actor sees the game turned by 180 degrees (parameter mirror)
            n = self.arena_params.n_red
            obs = mirror_observations(obs, n, n)
        return choose_actions(
            obs, self.actor, self._pilot, self.rng, explore=self.explore, tau=self.tau,
            params=self.arena_params, team=self._team, cooldown=cooldown, log_probs=log_probs,
        )  # fmt: skip

    # --- callbacks ------------------------------------------------------------------------------------
    def _on_state(self, msg: ArenaState) -> None:
        """Typed path (``raw_state:=false``, or an encoding the decoder does not read)."""
        t0 = time.perf_counter_ns()
        self.counters["states_received"] += 1
        step, episode = msg.step, msg.episode
        try:
            convert.pack_state_into(msg, self._packed, self.names)
        except convert.MessageError as e:
            self._reject_state(e)
            return
        if self._state_mac and not self._state_authentic(
            bytes(msg.auth), False, episode, step, msg.t_max, 0, self._packed, [u.cooldown for u in msg.uavs]
        ):
            return
        if step >= msg.t_max:
            return  # the episode's last state: there is no step left to act on
        key = (episode, step)
        if key != self._last_key:
            finish_observation(self._packed, self._index, self._obs2)
            self._cooldown = msg.uavs[self.index].cooldown
        self._answer(key, t0)

    def _on_state_raw(self, data: bytes) -> None:
        """Fast path: the serialized ArenaState read by cdr.ArenaStateDecoder (no message objects)."""
        t0 = time.perf_counter_ns()
        try:
            episode, step, t_max = self._decoder.decode(data, self._packed)
        except cdr.UnsupportedEncoding:
            self.counters["states_slow_path"] += 1
            try:
                msg = deserialize_message(data, ArenaState)
            except RuntimeError as e:  # rclpy's RMWError: the bytes are no ArenaState at all
                self.counters["states_received"] += 1
                self._reject_state(convert.MessageError(f"ArenaState: not deserializable: {e}"))
                return
            self._on_state(msg)
            return
        except convert.MessageError as e:
            self.counters["states_received"] += 1
            self._reject_state(e)
            return
        self.counters["states_received"] += 1
        dec = self._decoder
        if self._state_mac and not self._state_authentic(
            dec.auth, False, episode, step, t_max, 0, self._packed, dec.cooldown
        ):
            return
        if step >= t_max:
            return
        finish_observation(self._packed, self._index, self._obs2)
        self._cooldown = dec.cooldown[self.index]
        self._answer((episode, step), t0)

    def _on_state_batch_raw(self, data: bytes) -> None:
        """N arenas: the serialized ArenaStateBatch (cdr.StateBatchDecoder), answered with one ActionBatch."""
        t0 = time.perf_counter_ns()
        c = self.counters
        try:
            episode, step, t_max, state, cooldown, phase = self._batch_decoder.decode(data)
        except cdr.UnsupportedEncoding:
            c["states_slow_path"] += 1
            try:
                msg = convert.state_batch_from_msg(deserialize_message(data, ArenaStateBatch), self.names)
            except (RuntimeError, convert.MessageError) as e:  # RMWError: no ArenaStateBatch at all
                c["states_received"] += 1
                self._reject_state(convert.MessageError(f"ArenaStateBatch: {e}"))
                return
            episode, step, t_max, state, cooldown = msg.episode, msg.step, msg.t_max, msg.state, msg.cooldown
            phase, tags, env_ids = msg.opponent_phase, msg.auth, msg.env_ids
        except convert.MessageError as e:
            c["states_received"] += 1
            self._reject_state(e)
            return
        else:
            tags, env_ids = self._batch_decoder.auth, self._batch_decoder.env_ids
        c["states_received"] += 1
        if self._state_mac and not self._state_authentic(
            tags, True, episode, step, t_max, phase, state, cooldown, env_ids
        ):
            return
        c["n_envs"] = state.shape[0]
        if self._schedule is not None and phase >= len(self._schedule):
            self._reject_state(convert.MessageError(
                f"ArenaStateBatch.opponent_phase {phase}: this agent's pilot_schedule has {len(self._schedule)} phases"
            ))  # fmt: skip
            return
        if step >= t_max:
            return
        self._answer((episode, step), t0, batch=(state, cooldown[:, self.index], phase))

    def _reject_state(self, err: Exception) -> None:
        self.counters["states_rejected"] += 1
        self.last_rejection = f"state: {err}"[:500]
        self.get_logger().warning(f"rejected ArenaState: {err}"[:500], throttle_duration_sec=1.0)

    def _state_authentic(
        self, tags: bytes, batched: bool, episode: int, step: int, t_max: int, phase: int, state: Any,
        cooldown: Any, env_ids: Any = b"",
    ) -> bool:  # fmt: skip
        """Whether this UAV's tag in a state is this run's (uav_duel_sim.auth.check_state_tag) and the state
        is not older than one taken; a refused state is counted by reason and logged (throttled)."""
        assert self._state_mac is not None
        try:
            fresh = auth.check_state_tag(
                self._state_mac, self.index, tags, batched, episode, step, t_max, phase, state, cooldown, env_ids
            )  # fmt: skip
            self._state_order.check(*fresh)
        except auth.AuthError as e:
            self.counters[f"states_rejected_{e.reason}"] += 1
            self._reject_state(e)
            return False
        return True

    def _waiting_for_weights(self) -> bool:
        now = time.monotonic()
        if self._wait_weights_until is None:
            self._wait_weights_until = now + WEIGHTS_WAIT_S
        return now < self._wait_weights_until

    def _answer(
        self,
        key: tuple[int, int],
        t0: int,
        batch: tuple[np.ndarray, np.ndarray, int] | None = None,
        reanswer: bool = False,
    ) -> None:
        """Choose (unless this state was answered already) and publish the action for state ``key``.

        `batch`: N arenas' (state (N, A, 4), this UAV's cooldown (N,), the opponent phase), answered with one
        ActionBatch.
        """
        c = self.counters
        if batch is None and self._schedule is not None and any(ph.until_red_hits for ph in self._schedule):
            # A gate is the arena's to decide; a single arena's ArenaState announces no phase.
            self._reject_state(
                convert.MessageError("a pilot_schedule with gates needs a batched arena (n_envs > 1)")
            )
            return
        if reanswer:
            pass  # _reanswer set the new action for this step
        elif key == self._last_key:
            # The same state again (the arena re-sent it): send the same action, do not re-sample.
            c["states_repeated"] += 1
        elif self.actor is None and self._weights_sub is not None and self._waiting_for_weights():
            c["states_deferred"] += 1  # the learner's latched weights are on their way: answer the re-send
            return
        else:
            self._last_version = self.version if self.actor is not None else 0
            if batch is None:
                self._last_action = int(self._choose(self._obs2, self._cooldown, False, key[0])[0][0])
            else:
                obs = self._observe_batch(batch[0])
                acts, logp = self._choose(obs, batch[1], True, key[0], batch[2])
                convert.fill_action_batch(self._batch_action, *key, self._last_version, acts, logp)
            self._last_key = key
        self._last_n = 1 if batch is None else batch[0].shape[0]
        if batch is None:
            c["n_envs"] = 1
            a = self._action
            a.episode, a.step = key
            a.action = self._last_action
            a.policy_version = self._last_version
            pub: Any = self._pub
        else:
            a, pub = self._batch_action, self._batch_pub
        if self._ring is not None:
            a.auth = self._tag(a, batch is not None)
        ns = time.time_ns()
        a.header.stamp.sec, a.header.stamp.nanosec = divmod(ns, 1_000_000_000)
        pub.publish(a)
        c["actions_sent"] += 1
        dt = time.perf_counter_ns() - t0
        c["act_ns_total"] += dt
        if dt > c["act_ns_max"]:
            c["act_ns_max"] = dt

    def _tag(self, a: Any, batched: bool) -> Any:
        """The action message's auth tag (uav_duel_sim.auth): run, this UAV, episode, step, content."""
        assert self._ring is not None
        run = self._ring.run_id
        if batched:
            payload = auth.action_batch_payload(
                run, self._action_label, a.episode, a.step, a.policy_version,
                a.env_ids.tobytes(), a.actions.tobytes(), a.log_probs.tobytes(),
            )  # fmt: skip
        else:
            payload = auth.action_payload(
                run, self._action_label, a.episode, a.step, a.action, a.policy_version
            )
        return array.array("B", auth.tag(self._action_key, payload))

    def _observe_batch(self, state: np.ndarray) -> np.ndarray:
        """This UAV's observations (N, obs_dim) in N arenas from their packed state (N, A, 4) (a view)."""
        if self._bpacked.shape[0] != state.shape[0]:  # the first batch (or another N): size the buffers
            self._bpacked = np.zeros(state.shape, dtype=np.float64)
            self._bobs = np.zeros((state.shape[0], 1, self.obs_dim), dtype=np.float32)
        np.copyto(self._bpacked, state)
        return finish_observation(self._bpacked, self._index, self._bobs)[:, 0]

    def _reject(self, kind: str, reason: str, err: Exception) -> None:
        c = self.counters
        c[f"{kind}_rejected"] += 1
        c[f"{kind}_rejected_{reason}"] += 1
        self.last_rejection = f"{kind}: {err}"[:500]  # (a forged name can be megabytes long)
        # Every rejection is logged, but a flood of one reason at most once a second (the counters are exact).
        now = time.monotonic()
        last, suppressed = self._log_gate.get((kind, reason), (-math.inf, 0))
        if now - last < 1.0:
            self._log_gate[(kind, reason)] = (last, suppressed + 1)
            return
        self._log_gate[(kind, reason)] = (now, 0)
        more = f" ({suppressed} more of this reason not logged)" if suppressed else ""
        self.get_logger().warning(
            f"rejected {kind} update ({reason}): {str(err.detail if isinstance(err, wmod.WeightsRejected) else err)[:500]}; "
            f"still flying version {self.version}{more}"
        )

    def _on_weights(self, msg: ActorWeights) -> None:
        try:
            version, tensors = wmod.weights_from_msg(
                msg,
                self.uav,
                self.obs_dim,
                N_ACTIONS,
                current_version=self.version,
                ring=self._ring,
            )
            actor = NumpyActor(tensors)
        except wmod.WeightsRejected as e:
            self._reject("weights", e.reason, e)
            self.publish_status()
            return
        self.actor, self.version = actor, version  # swapped between two state callbacks: no torn policy
        self.counters["weights_accepted"] += 1
        self.counters["policy_version"] = version
        self.get_logger().info(f"flying weights version {version} ({msg.algorithm})")
        self.publish_status()

    def _on_exploration(self, msg: Exploration) -> None:
        try:
            seq, tau = wmod.exploration_from_msg(msg, self.exploration_sequence, ring=self._ring)
        except wmod.WeightsRejected as e:
            self._reject("exploration", e.reason, e)
            return
        self.exploration_sequence, self.tau = seq, tau
        self.counters["exploration_accepted"] += 1
        self.counters["exploration_sequence"] = seq

    def status_msg(self) -> NodeStatus:
        msg = NodeStatus()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.node = self.get_fully_qualified_name()
        msg.counter_names = list(self.counters)
        msg.counter_values = [int(v) for v in self.counters.values()]
        msg.last_rejection = self.last_rejection
        return msg

    def publish_status(self) -> None:
        self._status_pub.publish(self.status_msg())

    def summary(self) -> str:
        c = self.counters
        mean_us = c["act_ns_total"] / max(1, c["actions_sent"]) / 1e3
        return (
            f"{self.uav}: {c['actions_sent'] - c['states_repeated']} states answered "
            f"(+{c['states_repeated']} re-sent), act {mean_us:.1f} us mean / {c['act_ns_max'] / 1e3:.0f} us max, "
            f"weights {c['weights_accepted']} accepted / {c['weights_rejected']} rejected, version {self.version}"
        )


def _node_name_from_args(argv: list[str]) -> str:
    """`agent_<uav>` when `-p uav:=X` is on the command line (unless `__node:=` renames it)."""
    uav = ""
    for k, arg in enumerate(argv[:-1]):
        if arg in ("-p", "--param") and argv[k + 1].startswith("uav:="):
            uav = argv[k + 1][len("uav:=") :].strip("'\"")
    return f"agent_{uav}" if uav.isidentifier() else "agent"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv if argv is None else argv
    return run_node(
        lambda: AgentNode(_node_name_from_args(argv)),
        name="agent",
        argv=argv,
        refusals=(Refusal((ValueError, OSError), "cannot start: ", fatal=True),),
        executor=lambda node: node.cfg["executor"],
        summary=lambda node, _stopped: node.summary(),
    )


if __name__ == "__main__":
    sys.exit(main())
