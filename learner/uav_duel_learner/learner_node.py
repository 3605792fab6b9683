"""`ros2 run uav_duel_learner learner`: the central learner of a distributed run (docs/learner-node.md).

Transitions in, weights out. The node subscribes to the TransitionBatch and EpisodeResult topics of one or
more arenas, stores the joint view in the replay buffer, runs gradient updates of the red team with the
headless trainer's algorithm code (MADDPG over LearnerConfig: the same config file gives the same
schedule), and publishes every red actor's weights every `publish_every_updates` updates with a rising
version on a latched topic, plus the exploration temperature (whenever it changes), training status and
its counters. The rules a distributed run needs (sequence gaps, stale data, the update ratio, versions
across restarts) live in `node_core` (`OffPolicyLearner` for the MADDPG family, `OnPolicyLearner` for
MAPPO: RolloutBatches of an arena node with n_envs > 1, one PPO update per `min_rollout_steps` arena-steps,
weights after every `publish_every_updates` updates); this module is the ROS adapter.

Threads: ROS callbacks (a single-threaded executor) only validate messages and append to the buffer under
a lock; one worker thread does every gradient update, episode-end schedule step, Reptile step, publication
of weights and checkpoint, so the algorithm has a single writer and the subscriptions are never starved by
torch work (torch releases the GIL; `torch_threads` caps its intra-op threads because the arena and the
agents need the same few cores).
"""

from __future__ import annotations

import array
import dataclasses
import math
import sys
import threading
import time
import traceback
from pathlib import Path
from typing import Any

import torch
import yaml
from rclpy.node import Node
from rclpy.parameter_client import AsyncParameterClient

from uav_duel_agents import weights as wmod
from uav_duel_msgs.msg import (
    ActorWeights,
    EpisodeResult,
    EpisodeResultBatch,
    Exploration,
    NodeStatus,
    RolloutBatch,
    TrainingStatus,
    TransitionBatch,
)
from uav_duel_sim import auth, convert, node_params, ros_topics
from uav_duel_sim.core.observation import observation_index
from uav_duel_sim.core.params import N_ACTIONS, ArenaParams, uav_names
from uav_duel_sim.node_params import Param, arena_param
from uav_duel_sim.node_runner import EXIT_FAILURE, EXIT_OK, Refusal, run_node

from .config import ALL_ALGORITHMS, ON_POLICY_ALGORITHMS, LearnerConfig, PPOConfig
from .export import export_policy
from .heap import retain_freed_memory
from .mappo import WIN_WINDOW
from .node_core import (
    LearnerCore,
    NodeSettings,
    OffPolicyLearner,
    OnPolicyLearner,
    latest_checkpoint,
    load_checkpoint,
    policy_file,
    read_versions_file,
    save_checkpoint,
    write_versions_file,
)

ARENA_NODE_NAME = "arena"  # the arena node's name in its namespace: where its ArenaParams are asked
ARENA_PARAMS_WAIT_S = 5.0  # per try, for the service and for the answer
ARENA_PARAMS_TRIES = 3  # a service's first answer can be lost before it matched the client's reader


# --- configuration ------------------------------------------------------------------------------------
def load_learner_config(
    config_file: str, algorithm: str, updates_per_step: float
) -> LearnerConfig | PPOConfig:
    """LearnerConfig (the MADDPG family) or PPOConfig (mappo) from a YAML file and/or an algorithm name;
    ValueError naming the field otherwise.

    The file is either the config's mapping (its fields at the top level) or a headless trainer config
    (`algo:` and a `learner:` section, as `python -m uav_duel_learner.train --config` reads), so one file
    drives both. `algorithm` (if given) must agree with the file's switches; `updates_per_step` >= 0
    overrides the file's value (the MADDPG family only).
    """
    data: dict[str, Any] = {}
    file_algo = ""
    if config_file:
        try:
            raw = yaml.safe_load(Path(config_file).read_text())
        except OSError as e:
            raise ValueError(f"config_file: cannot read {config_file}: {e.strerror}") from None
        except yaml.YAMLError as e:
            raise ValueError(f"config_file: {config_file} is not valid YAML: {e}") from None
        raw = {} if raw is None else raw
        if not isinstance(raw, dict):
            raise ValueError(f"config_file: {config_file} must hold a mapping at the top level")
        if "learner" in raw or "algo" in raw:  # a headless trainer config: take its learner part
            section = raw.get("learner") or {}
            if not isinstance(section, dict):
                raise ValueError(f"config_file: {config_file}: learner: must be a mapping")
            data = dict(section)
            file_algo = raw.get("algo", "")
            if file_algo and file_algo not in ALL_ALGORITHMS:
                raise ValueError(
                    f"algo: {file_algo!r} in {config_file} is not one of {sorted(ALL_ALGORITHMS)}"
                )
        else:
            data = dict(raw)
    if algorithm and file_algo and algorithm != file_algo:
        raise ValueError(f"algorithm: {algorithm!r} contradicts algo: {file_algo!r} of {config_file}")
    name = algorithm or file_algo
    try:
        if name in ON_POLICY_ALGORITHMS:
            if updates_per_step >= 0:
                raise ValueError("updates_per_step: the on-policy learner makes one update per rollout")
            return PPOConfig.from_dict(data)
        if updates_per_step >= 0:
            data["updates_per_step"] = float(updates_per_step)
        if name:
            return LearnerConfig.for_algorithm(name, data)
        return LearnerConfig.from_dict(data)
    except ValueError as e:
        where = f" (in {config_file})" if config_file else ""
        raise ValueError(f"{e}{where}") from None


PARAMETERS: dict[str, Param] = {
    "config_file": Param("", "LearnerConfig YAML (or a headless trainer config with a learner: section)"),
    "algorithm": Param("", "maddpg | critic-maddpg | meta-maddpg | cm-maddpg | mappo ('' = from config_file, else cm-maddpg)", choices=("", *sorted(ALL_ALGORITHMS))),
    "updates_per_step": Param(-1.0, "MADDPG family: gradient updates per stored transition (< 0: the config's value)"),
    "min_rollout_steps": Param(NodeSettings.min_rollout_steps, "mappo: arena-steps of rollouts gathered for one PPO update", 1),
    "t_max": arena_param("t_max", "mappo: the arenas' steps per episode, the critic's clock"),
    # >= 1 here (the arena allows 0): the critic's weapon state is scaled by t_cool
    "t_cool": dataclasses.replace(arena_param("t_cool", "mappo: the critic's weapon state; >= 1 here"), lo=1),
    "arena_namespaces": Param([""], "absolute namespaces of the arenas to learn from: '' and '/' = the root namespace (never the learner's own), 'arena1' = '/arena1'"),
    "n_red": arena_param("n_red", "the red team is the learned one"),
    "n_blue": arena_param("n_blue"),
    "learner_prefix": Param(ros_topics.DEFAULT_LEARNER_PREFIX, "absolute prefix of the learner's topics"),
    "publish_every_updates": Param(50, "publish every red actor's weights every K updates", 1),
    "max_policy_lag": Param(0, "drop transitions (mappo: whole rollouts) whose red weights are > L versions old (0: keep all)", 0),
    "max_update_backlog": Param(1000, "update credit kept when updates fall behind the data (0: unbounded)", 0),
    "max_feed_bytes": Param(auth.MAX_FEED_BYTES, "a feed message (transitions, rollouts, results) whose arrays and strings hold more bytes is refused before any other check ('oversized'); with the feed readers' depths it bounds what the learner holds (docs/faults.md, Readers)", 1),
    "keyring": Param("", "this run's keyring file (else $UAV_DUEL_KEYRING): weights/exploration signed with its Ed25519 key (none: unsigned)"),
    "require_auth": Param(
        True,
        "fail closed: refuse to start without this run's keyring or with one lacking the signing key or an "
        "arena's feed key (uav_duel_sim.auth.learner_key_needs); false only on purpose (${auth.INSECURE_ENV}=1, "
        "which the runner's --insecure sets, turns it off too)",
    ),
    "checkpoint_dir": Param("", "checkpoints are written here and resumed from at start ('' = no checkpoints)"),
    "checkpoint_every_updates": Param(5000, "checkpoint every N updates (0: off)", 0),
    "checkpoint_every_s": Param(300.0, "checkpoint every S seconds of wall time (0: off)", 0.0),
    "checkpoint_buffer": Param(False, "include the replay buffer in checkpoints (large)"),
    "max_updates": Param(0, "stop after this many updates: final checkpoint + policy export, exit 0 (0: forever)", 0),
    "max_episodes": Param(0, "stop after this many episodes, like max_updates (0: forever)", 0),
    "export_path": Param("", "policy file written when max_updates/max_episodes is reached ('' = none)"),
    "torch_threads": Param(1, "torch intra-op threads for the updates", 1),
    "seed": Param(0, "seed of the networks' init, Gumbel noise and batch sampling", 0),
    "status_period": Param(
        1.0, "seconds between TrainingStatus/NodeStatus publications (> 0)", 0.0, lo_open=True
    ),
}  # fmt: skip


class LearnerNode(Node):
    """TransitionBatch/EpisodeResult in, ActorWeights/Exploration/TrainingStatus/NodeStatus out."""

    def __init__(self, node_name: str = "learner", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        p = node_params.declare(self, PARAMETERS)
        self.p = p
        torch.set_num_threads(int(p["torch_threads"]))
        retain_freed_memory()  # warm pages for every update's tensors (heap.py)
        self.cfg = load_learner_config(p["config_file"], p["algorithm"], float(p["updates_per_step"]))
        n_red, n_blue = int(p["n_red"]), int(p["n_blue"])
        self.names = uav_names(n_red, n_blue)
        self.red_names = self.names[:n_red]
        self.obs_dim = int(observation_index(n_red, n_blue).shape[1])
        settings = NodeSettings(
            publish_every_updates=int(p["publish_every_updates"]),
            max_policy_lag=int(p["max_policy_lag"]),
            max_update_backlog=int(p["max_update_backlog"]),
            max_updates=int(p["max_updates"]),
            max_episodes=int(p["max_episodes"]),
            min_rollout_steps=int(p["min_rollout_steps"]),
            t_max=int(p["t_max"]),
            t_cool=int(p["t_cool"]),
        )
        family = OnPolicyLearner if isinstance(self.cfg, PPOConfig) else OffPolicyLearner
        self.core: LearnerCore = family(
            self.cfg, n_red, n_blue, self.obs_dim, N_ACTIONS, settings, int(p["seed"])
        )
        self.ring = auth.load_keyring(p["keyring"] or None)
        # One subscription per distinct arena (a namespace listed twice would deliver every batch twice).
        # The learner's entries are absolute: '' is the root (node_namespace="/"), whatever namespace the
        # learner runs in; the recorder's and the viewer's '' is their own namespace instead.
        namespaces = list(
            dict.fromkeys(
                ros_topics.arena_topic(ns, "", node_namespace="/") for ns in p["arena_namespaces"] or [""]
            )
        )
        # The exported file's arena_params come from the arenas' parameter services; the clients are made
        # now, since a service client made mid-run costs a moment of DDS discovery work.
        self._arena_clients = (
            [AsyncParameterClient(self, f"{ns.rstrip('/')}/{ARENA_NODE_NAME}") for ns in namespaces]
            if p["export_path"]
            else []
        )
        required = p["require_auth"] and not auth.insecure_by_env()
        if required:  # fail closed, before anything is published
            need = auth.learner_key_needs(namespaces)
            auth.require_keys(self.ring, need, self.get_fully_qualified_name())
        if self.ring is not None and self.ring.signing_key is None:
            raise auth.KeyringError(f"keyring {self.ring.source}: no signing key (it is not the learner's)")
        self.ckpt_dir = Path(p["checkpoint_dir"]) if p["checkpoint_dir"] else None
        prefix = p["learner_prefix"]
        if err := ros_topics.learner_prefix_error(prefix):
            raise ValueError(err)

        self._weights_pubs = {
            name: self.create_publisher(
                ActorWeights, ros_topics.weights_topic(name, prefix), ros_topics.LATCHED_QOS
            )
            for name in self.red_names
        }
        self._exploration_pub = self.create_publisher(
            Exploration, ros_topics.exploration_topic(prefix), ros_topics.LATCHED_QOS
        )
        self._training_pub = self.create_publisher(
            TrainingStatus, ros_topics.training_status_topic(prefix), ros_topics.STATUS_QOS
        )
        self._status_pub = self.create_publisher(
            NodeStatus, ros_topics.learner_node_status_topic(prefix), ros_topics.STATUS_QOS
        )

        self.resumed_from = self._resume()
        with self.core.lock:  # (after the resume: the mode is this process's, not the checkpoint's)
            self.core.counters["auth_required"] = int(required)  # 1 fail closed, 0 --insecure
            self.core.counters["auth_keyring"] = int(self.ring is not None)
        self._publish_lock = threading.Lock()
        self._status_lock = threading.Lock()
        self._publish_weights()  # at once: version 1 on a fresh start, last + 1 after a resume
        self._publish_exploration()

        self._wake = threading.Event()
        self._stop = threading.Event()
        self.done = threading.Event()
        self.exit_code = EXIT_OK
        self._last_ckpt_time = time.monotonic()
        self._last_ckpt_updates = self.core.algo.updates
        self._t_start = time.monotonic()
        self._updates_at_start = self.core.algo.updates
        # The feed of each arena (uav_duel_sim.auth.feed_label): checked when this keyring holds its key (the
        # swarm runner's does, for every arena of the run); a replayed message is refused by its freshness
        # (core.check_feed_fresh: the floors come back from the checkpoint).
        self._feed: dict[str, auth.Gmac] = {}
        if self.ring is not None:
            for ns in namespaces:
                label = auth.feed_label(ns)
                if key := self.ring.hmac_keys.get(label, b""):
                    self._feed[ns] = auth.Gmac(key, self.ring.run_id, label)
        self._max_feed_bytes = int(p["max_feed_bytes"])
        self._status_label = auth.training_status_label(prefix)
        self._status_seq = time.time_ns() // 1000  # TrainingStatus.sequence: rises across restarts
        # Results before transitions: a participant announces its readers in creation order, so an arena
        # that waits for a transitions reader (start_min_transition_subscribers) has matched the results
        # reader too. An arena node with n_envs > 1 sends the batched kinds instead. Per arena the four readers
        # hold at most the sum of their depths x max_feed_bytes (docs/faults.md, Readers).
        inputs = (
            (EpisodeResult, ros_topics.EPISODE_RESULT_TOPIC, self._on_episode_result, ros_topics.RESULT_QOS),
            (
                EpisodeResultBatch,
                ros_topics.EPISODE_RESULT_BATCH_TOPIC,
                self._on_episode_result,
                ros_topics.RESULT_QOS,
            ),
            (
                TransitionBatch,
                ros_topics.TRANSITIONS_TOPIC,
                self._on_transitions,
                ros_topics.TRANSITIONS_READER_QOS,
            ),
            (RolloutBatch, ros_topics.ROLLOUT_TOPIC, self._on_transitions, ros_topics.ROLLOUT_QOS),
        )
        for ns in namespaces:
            for msg_type, topic, callback, qos in inputs:
                self.create_subscription(
                    msg_type,
                    ros_topics.arena_topic(ns, topic),
                    lambda msg, ns=ns, cb=callback: cb(msg, ns),
                    qos,
                )
        self.create_timer(float(p["status_period"]), self.publish_status)
        self._worker = threading.Thread(target=self._work, name="learner-updates", daemon=True)
        c = self.cfg
        schedule = (
            f"one PPO update per {settings.min_rollout_steps} arena-steps of rollouts (lag <= {settings.max_policy_lag or 'any'})"
            if isinstance(c, PPOConfig)
            else f"batch {c.batch_size}, warm-up {c.warmup_steps}, {c.updates_per_step} updates/transition"
        )
        self.get_logger().info(
            f"{c.algorithm} for {self.red_names} from arenas {[ros_topics.arena_topic(ns, '') for ns in namespaces]}: "
            f"{schedule}, weights every {settings.publish_every_updates} updates (version {self.core.version}), "
            f"signed {'on (run ' + self.ring.run_id.hex()[:8] + ')' if self.ring else 'OFF'}, "
            f"feeds checked {len(self._feed)}/{len(namespaces)}, "
            + (f"resumed from {self.resumed_from}" if self.resumed_from else "fresh start")
        )
        node_params.refuse_changes(self)  # no change through the (unauthenticated) parameter services

    # --- resume / checkpoint ------------------------------------------------------------------------
    def _resume(self) -> str:
        """Load the newest checkpoint of checkpoint_dir (if any) and raise versions above the sidecar's."""
        if self.ckpt_dir is None:
            return ""
        path = latest_checkpoint(self.ckpt_dir)
        if path is not None:
            load_checkpoint(path, self.core)
        v, e = read_versions_file(self.ckpt_dir)
        self.core.raise_versions_to(v, e)
        return str(path) if path is not None else ""

    def checkpoint(self, reason: str) -> Path | None:
        if self.ckpt_dir is None:
            return None
        t0 = time.perf_counter()
        path = save_checkpoint(self.ckpt_dir, self.core, include_buffer=bool(self.p["checkpoint_buffer"]))
        with self.core.lock:
            self.core.counters["checkpoints_written"] += 1
        self._last_ckpt_time = time.monotonic()
        self._last_ckpt_updates = self.core.algo.updates
        self.get_logger().info(
            f"checkpoint ({reason}) at update {self.core.algo.updates}, version {self.core.version}: "
            f"{path} ({time.perf_counter() - t0:.2f} s)"
        )
        return path

    # --- publications -------------------------------------------------------------------------------
    def _publish_weights(self) -> None:
        with self._publish_lock:
            version = self.core.next_version()
            stamp = self.get_clock().now().to_msg()
            msgs = [
                wmod.weights_to_msg(name, version, self.cfg.algorithm, tensors, stamp=stamp, ring=self.ring)
                for name, tensors in zip(self.red_names, self.core.actor_tensors(), strict=True)
            ]
            if self.ckpt_dir is not None:  # before the messages leave: a crash can never reuse this version
                write_versions_file(self.ckpt_dir, version, self.core.exploration_sequence)
            for name, msg in zip(self.red_names, msgs, strict=True):
                self._weights_pubs[name].publish(msg)
            self.core.mark_published(version)

    def _publish_exploration(self) -> None:
        with self._publish_lock:
            seq, tau = self.core.next_exploration()
            msg = wmod.exploration_to_msg(seq, tau, stamp=self.get_clock().now().to_msg(), ring=self.ring)
            if self.ckpt_dir is not None:
                write_versions_file(self.ckpt_dir, self.core.version, seq)
            self._exploration_pub.publish(msg)
            self.core.mark_exploration(seq, tau)

    def training_status_msg(self) -> TrainingStatus:
        counters, _ = self.core.snapshot()
        algo = self.core.algo
        msg = TrainingStatus()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.algorithm = self.cfg.algorithm
        msg.episodes = algo.episodes
        msg.env_steps = self.core.env_steps
        msg.updates = algo.updates
        wr, tau = self.core.schedule_snapshot()
        msg.win_rate = float(wr) if math.isfinite(wr) else 0.0  # 0 with episodes == 0: no data yet
        msg.win_window = getattr(self.cfg, "win_window", WIN_WINDOW)
        msg.tau_exp = tau
        msg.agents = list(self.red_names)
        msg.policy_versions = [int(self.core.version)] * len(self.red_names)
        msg.batches_received = counters["batches_received"]
        msg.batches_lost = counters["batches_lost"]
        msg.batches_rejected = counters["batches_rejected"]
        msg.transitions_stale = counters["transitions_stale"]
        msg.update_backlog = max(int(counters["update_backlog"]), 0)
        self._status_seq += 1  # (publish_training_status holds _status_lock: sequences go out in order)
        msg.sequence = self._status_seq
        if self.ring is not None:
            payload = auth.training_status_payload(self.ring.run_id, self._status_label, msg)
            msg.signature = array.array("B", self.ring.sign(payload))
        return msg

    def node_status_msg(self) -> NodeStatus:
        counters, last = self.core.snapshot()
        msg = NodeStatus()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.node = self.get_fully_qualified_name()
        msg.counter_names = list(counters)
        msg.counter_values = [int(v) for v in counters.values()]
        msg.last_rejection = last
        return msg

    def publish_training_status(self) -> None:
        """Build and publish under one lock (the timer and the worker both publish): an arena refuses a
        sequence not above the last it took, so they must leave in the order they were numbered."""
        with self._status_lock:
            self._training_pub.publish(self.training_status_msg())

    def publish_status(self) -> None:
        self.publish_training_status()
        self._status_pub.publish(self.node_status_msg())

    # --- callbacks (executor thread) ----------------------------------------------------------------
    def _on_transitions(self, msg: TransitionBatch | RolloutBatch, ns: str) -> None:
        """A TransitionBatch, or a RolloutBatch (N arenas): its S * N joint transitions, the same rules
        (MADDPG family); the rollout itself (mappo, which learns from RolloutBatches only)."""
        if not self._authentic(msg, ns, "batches"):
            return
        on_policy = isinstance(self.core, OnPolicyLearner)
        try:
            if isinstance(msg, RolloutBatch):
                r = convert.rollout_from_msg(msg, n_agents=len(self.names), n_red=len(self.red_names))
                t = r if on_policy else r.as_transitions()
            elif on_policy:
                raise convert.MessageError(
                    "mappo learns from RolloutBatch (an arena node with n_envs > 1 and the actions' log-probs)"
                )
            else:
                t = convert.transitions_from_msg(
                    msg, n_agents=len(self.names), obs_dim=self.obs_dim, n_actions=N_ACTIONS
                )
        except convert.MessageError as e:
            arena = msg.arena or ros_topics.arena_topic(ns, "")
            reason = f"{type(msg).__name__} from {arena!r} seq {msg.seq}: {e}"
            self.core.reject_batch(arena, int(msg.seq), reason)
            self.get_logger().warning(f"rejected {reason}", throttle_duration_sec=1.0)
            return
        if not t.arena:
            t.arena = ros_topics.arena_topic(ns, "")
        res = self.core.ingest(t)
        if res.status == "rejected":
            self.get_logger().warning(f"rejected {res.reason}", throttle_duration_sec=1.0)
        self._wake.set()

    def _on_episode_result(self, msg: EpisodeResult | EpisodeResultBatch, ns: str) -> None:
        """An EpisodeResult, or an EpisodeResultBatch: N episodes, each one episode of the schedule."""
        if not self._authentic(msg, ns, "episode_results"):
            return
        try:
            if isinstance(msg, EpisodeResultBatch):
                outcomes = convert.episode_results_from_msg(msg, self.names).outcomes()
            else:
                outcomes = [convert.episode_outcome_from_msg(msg, self.names)]
        except convert.MessageError as e:
            self.core.reject("episode_results_rejected", f"{type(msg).__name__}: {e}")
            self.get_logger().warning(f"rejected {type(msg).__name__}: {e}", throttle_duration_sec=1.0)
            return
        for out in outcomes:
            self.core.add_episode_result(
                out.arena or ros_topics.arena_topic(ns, ""), out.episode, out.steps, out.red_won
            )
        self._wake.set()

    def _authentic(self, msg: Any, ns: str, kind: str) -> bool:
        """Whether a feed message's arrays fit ``max_feed_bytes`` (in every mode) and it carries its arena's tag
        of this run, is newer than the last one taken of its type from that arena (auth.Freshness) and names an
        arena node of the namespace it came on (those three always, for an arena whose key this keyring lacks);
        a refused one is counted as ``<kind>_rejected_<reason>``."""
        feed = self._feed.get(ns)
        try:
            # lengths only, before the hash of all of it (and, without keys, before its conversion)
            auth.check_feed_size(msg, self._max_feed_bytes)
            if feed is None:
                return True
            fresh = auth.check_feed_tag(feed, msg)
            # msg.arena keys the sequence tracking and the results' de-duplication: bound to the namespace,
            # so that an arena's key cannot mark another arena's batches duplicate
            if msg.arena and msg.arena.rpartition("/")[0] + "/" != ns:
                raise auth.AuthError("wrong_arena", f"arena {msg.arena!r} is not a node of {ns!r}")
            self.core.check_feed_fresh(f"{ns} {type(msg).__name__}", *fresh)
        except auth.AuthError as e:
            text = f"{type(msg).__name__} on {ros_topics.arena_topic(ns, '')} ({e.reason}): {e.detail}"
            self.core.reject(f"{kind}_rejected_{e.reason}", text)
            self.get_logger().warning(f"refused {text}", throttle_duration_sec=1.0)
            return False
        return True

    # --- worker thread ------------------------------------------------------------------------------
    def start(self) -> None:
        self._worker.start()

    def stop(self, timeout: float = 30.0) -> None:
        self._stop.set()
        self._wake.set()
        if self._worker.is_alive():
            self._worker.join(timeout)

    def _work(self) -> None:
        try:
            while not self._stop.is_set():
                if self._work_once():
                    self._finish()
                    return
        except Exception:
            self.get_logger().fatal(f"learner worker failed:\n{traceback.format_exc()}")
            self.exit_code = EXIT_FAILURE
            self.done.set()

    def _work_once(self) -> bool:
        """One round of the worker loop; True when max_updates/max_episodes is reached."""
        core, did = self.core, False
        for red_won in core.pop_episode_results():
            if core.end_episode(red_won):
                self._publish_weights()  # a Reptile step moved the actors: let the agents fly them
            if core.exploration_due():
                self._publish_exploration()
            self.publish_training_status()
            did = True
            if core.finished():
                return True
        if core.update_ready():
            core.update_once()
            did = True
            if core.publish_due():
                self._publish_weights()
                # at once, not at the next status period: an arena with wait_for_weights holds for it
                self.publish_training_status()
            if core.finished():
                return True
            every = int(self.p["checkpoint_every_updates"])
            if every and core.algo.updates - self._last_ckpt_updates >= every:
                self.checkpoint("every_updates")
        every_s = float(self.p["checkpoint_every_s"])
        if every_s and time.monotonic() - self._last_ckpt_time >= every_s:
            self.checkpoint("every_s")
        if not did:
            self._wake.wait(0.1)
            self._wake.clear()
        return False

    def _finish(self) -> None:
        """max_updates/max_episodes reached: newest weights out, final checkpoint, policy export, exit 0."""
        algo = self.core.algo
        self.get_logger().info(f"done: {algo.updates} updates, {algo.episodes} episodes")
        self._publish_weights()
        self.checkpoint("final")
        if self.p["export_path"]:
            arena = self._arena_params()
            path = export_policy(
                Path(self.p["export_path"]), policy_file(self.core, self.red_names, arena_params=arena)
            )
            self.get_logger().info(f"exported the red actors (version {self.core.version}) to {path}")
        self.publish_status()
        self.done.set()

    def _arena_params(self) -> dict[str, Any] | None:
        """The arenas' ArenaParams for the exported file (every field is an arena node parameter), asked of
        their parameter services from the worker thread while the executor spins; None (logged) unless
        every arena answers, all with the same."""
        answers: set[ArenaParams] = set()
        for client in self._arena_clients:
            params = None
            for _ in range(ARENA_PARAMS_TRIES):
                if not client.wait_for_services(timeout_sec=ARENA_PARAMS_WAIT_S):
                    break
                answered = threading.Event()
                got: list[tuple[ArenaParams | None, str]] = []

                def done(
                    prm: ArenaParams | None, _values: Any, why: str, box: list = got, ev: Any = answered
                ) -> None:
                    box.append((prm, why))
                    ev.set()

                node_params.ask_arena_params(client, done)
                if not answered.wait(ARENA_PARAMS_WAIT_S):
                    continue
                params, problem = got[0]
                if params is None:  # not an arena of this project, or a failed request
                    self.get_logger().warning(
                        f"no arena_params: {client.remote_node_name}'s are unusable ({problem})"
                    )
                    return None
                break
            if params is None:
                self.get_logger().warning(f"no arena_params: {client.remote_node_name} did not answer")
                return None
            answers.add(params)
        if len(answers) != 1:
            self.get_logger().warning(f"no arena_params: the arenas answered {len(answers)} different sets")
            return None
        return answers.pop().to_dict()

    def summary(self) -> str:
        c, _ = self.core.snapshot()
        dt = max(time.monotonic() - self._t_start, 1e-9)
        mean_ms = c["update_ns_total"] / max(1, c["updates"] - self._updates_at_start) / 1e6
        return (
            f"{c['updates']} updates ({(c['updates'] - self._updates_at_start) / dt:.1f}/s, {mean_ms:.1f} ms mean), "
            f"{c['updates_skipped']} skipped, {c['episodes']} episodes, {self.core.env_steps} transitions, "
            f"batches {c['batches_received']} received / {c['batches_lost']} lost / {c['batches_rejected']} "
            f"rejected, {c['transitions_stale']} stale, weights version {self.core.version}"
        )


def _finish(node: LearnerNode, _stopped: bool) -> int:
    """Stop the worker; unless done (its own final checkpoint), a shutdown checkpoint: exit 1 if it fails."""
    code = node.exit_code
    node.stop()
    if not node.done.is_set() and node.exit_code == EXIT_OK:
        try:
            node.checkpoint("shutdown")
        except Exception as e:
            node.get_logger().error(f"shutdown checkpoint failed: {e}")
            code = EXIT_FAILURE
    return code


def main(argv: list[str] | None = None) -> int:
    """Run the node; exit 0 when stopped (SIGINT/SIGTERM: final checkpoint) or done, 2 on a bad config.

    The runner's own SIGINT/SIGTERM handling: the worker stops and the shutdown checkpoint is written while
    the context is still valid (rclpy's handler would shut the context down under the worker's feet).
    """
    return run_node(
        LearnerNode,
        name="learner",
        argv=argv,
        refusals=(Refusal((ValueError, OSError), "cannot start: ", fatal=True),),
        start=LearnerNode.start,
        done=lambda node: node.done.is_set(),
        finish=_finish,
        summary=lambda node, _stopped: node.summary(),
    )


if __name__ == "__main__":
    sys.exit(main())
