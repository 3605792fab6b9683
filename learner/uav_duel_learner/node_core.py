"""The learner node's logic without ROS: ingest transition batches, rate-limit updates, version the weights.

`learner_node.py` is a thin adapter around `OffPolicyLearner`: it turns messages into arrays (with
`uav_duel_sim.convert`, which validates them) and publishes what this class decides. Keeping the logic here
makes every rule below testable without DDS and keeps torch work out of the ROS callbacks.

The algorithm is the headless trainer's (`MADDPG` over `LearnerConfig`, `ReplayBuffer`); the rules the
node adds, because a distributed run has problems a headless one does not (docs/learner-node.md):

- **Sequence numbers** per arena (keyed by the batch's `arena` field): a gap counts the missing batches as
  lost, an old sequence number is a duplicate and is dropped, sequence 0 after a higher one is an arena
  restart (tracking starts again).
- **Staleness**: MADDPG is off-policy, so every valid transition is stored by default. With
  `max_policy_lag = L > 0`, a transition one of whose red actions came from weights more than L versions
  older than the newest published ones is counted as stale and dropped. Version 0 (a scripted or random
  pilot, or an actor without weights yet) is not a learned policy and is never stale.
- **Update ratio**: the headless trainer's rule, one definition (credit.py): every stored transition earns
  `updates_per_step` update credits once the buffer holds max(`warmup_steps`, `batch_size`) transitions; one
  gradient update spends one credit, so the node never updates ahead of the data. When the data comes
  faster than the CPU can update, the unspent credit (the backlog) grows; beyond `max_update_backlog`
  (0: unbounded) the excess is written off and counted as `updates_skipped`, so the policy the agents fly
  does not fall ever further behind the data. Both are reported in the node's status.
- **Versions** rise across restarts: the last published version is stored in every checkpoint and, at every
  publication, in a small sidecar file (`versions.json`) next to the checkpoints, so that a learner killed
  between two checkpoints still resumes above every version it ever published. If red transitions carry a
  version above the newest published one (agents still flying weights of an earlier learner run), the next
  publication jumps above it so that the agents accept the new weights.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import threading
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from uav_duel_sim import auth
from uav_duel_sim.core.features import RAW

from . import checkpoint as ckpt
from .buffer import ReplayBuffer
from .checkpoint import STATE_FILE
from .config import LearnerConfig, PPOConfig
from .credit import UpdateCredit
from .export import PolicyFile, policy_metadata
from .maddpg import MADDPG
from .mappo import MAPPO, Rollout, concat_rollouts, rollout_from_joint

log = logging.getLogger(__name__)

MAX_VERSION = 2**32 - 1  # ActorWeights.version / Exploration.sequence are uint32
# Versions seen in transitions above this are not honoured when choosing the next version (a forged
# batch must not push the learner's version counter to its end).
MAX_HONOURED_SEEN_VERSION = 2**31
MAX_TRACKED_ARENAS = 1024
# A batch this many sequence numbers ahead of its arena's next one is not believed: accepting it would make
# every later (real) batch of that arena look like a duplicate and be dropped (docs/faults.md).
MAX_SEQ_JUMP = 100_000
# An arena id is a fully qualified node name; a longer one is refused so that forged names cannot fill the
# per-arena tables (up to MAX_TRACKED_ARENAS sequences, 4096 episode keys) with megabytes each.
MAX_ARENA_NAME = 256
# Episode results remembered for de-duplication, (arena, episode) each: in every checkpoint (at most
# SEEN_RESULTS x MAX_ARENA_NAME characters), so that a result replayed at a restarted learner does not count
# again even where no feed key checks its freshness (auth off).
SEEN_RESULTS = 4096
MAX_REASON = 500  # characters of a rejection reason kept for NodeStatus.last_rejection
VERSIONS_FILE = "versions.json"

#: Counters of the node, in the order they are published in NodeStatus (docs/learner-node.md).
COUNTERS = (
    "batches_received",
    "batches_accepted",
    "batches_rejected",
    "batches_lost",
    "batches_duplicate",
    "arena_restarts",
    "transitions_received",
    "transitions_accepted",
    "transitions_stale",
    "transitions_future_version",
    "transitions_defaulted_actions",
    "episode_results_received",
    "episode_results_rejected",
    "episode_results_duplicate",
    # with this run's feed keys (uav_duel_sim.auth; "oversized" in every mode): refused before validation, by
    # reason; neither counts as received nor touches the arena's sequence tracking (a forged seq must not make
    # real batches duplicates)
    "batches_rejected_untagged",
    "batches_rejected_bad_tag",
    "batches_rejected_replayed",
    "batches_rejected_wrong_arena",  # tagged, but its `arena` is not a node of the namespace it came on
    "batches_rejected_oversized",  # over max_feed_bytes: not hashed, not converted (auth.check_feed_size)
    "episode_results_rejected_untagged",
    "episode_results_rejected_bad_tag",
    "episode_results_rejected_replayed",
    "episode_results_rejected_wrong_arena",
    "episode_results_rejected_oversized",
    "episodes",
    "updates",
    "updates_skipped",
    "update_backlog",
    "meta_updates",
    "weights_published",
    "policy_version",
    "exploration_sequence",
    "checkpoints_written",
    "buffer_size",
    "update_ns_total",
    "update_ns_max",
    "update_cpu_ns_total",
)


@dataclass(frozen=True)
class NodeSettings:
    """What the node adds to LearnerConfig (all ROS parameters of the same names)."""

    publish_every_updates: int = 50
    max_policy_lag: int = 0  # 0: accept every valid transition
    max_update_backlog: int = 1000  # 0: never write off update credit
    max_updates: int = 0  # 0: forever
    max_episodes: int = 0  # 0: forever
    min_rollout_steps: int = 25_600  # on-policy: arena-steps gathered before one update (256 arenas x 100)
    t_max: int = 100  # on-policy: the arenas' episode length and cooldown (the critic's state scales by them)
    t_cool: int = 5

    def __post_init__(self) -> None:
        if self.publish_every_updates < 1:
            raise ValueError(f"publish_every_updates: {self.publish_every_updates} must be >= 1")
        for name in ("min_rollout_steps", "t_max", "t_cool"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: {getattr(self, name)} must be >= 1")
        for name in ("max_policy_lag", "max_update_backlog", "max_updates", "max_episodes"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name}: {getattr(self, name)} must be >= 0")


class SeqTracker:
    """Per-arena sequence numbers: counts gaps (lost batches), drops duplicates, notices arena restarts."""

    def __init__(self, max_arenas: int = MAX_TRACKED_ARENAS) -> None:
        self.next_seq: dict[str, int] = {}
        self.last_episode: dict[str, int] = {}  # newest episode id seen per arena
        self.max_arenas = max_arenas
        # arenas restored from a checkpoint and not heard since: their next batch at or above the restored
        # sequence starts the tracking again ("new": what was sent while this learner was down is not counted
        # as lost, as for a learner started mid-run), one below it is a duplicate (a replay of what was taken)
        self._resumed: set[str] = set()

    def check(self, arena: str, seq: int, episode: int | None = None) -> tuple[str, int]:
        """("new" | "ok" | "restart" | "duplicate" | "too_many_arenas" | "implausible", batches lost).

        "implausible": more than MAX_SEQ_JUMP ahead of the arena's next sequence number; the tracking is
        left as it was (such a batch is dropped, and the arena's real batches keep coming through).
        A restart is sequence 0 after a higher one, or (given `episode`) a lower sequence number with an
        episode id above every one seen from that arena: an arena restarted with `first_episode: -1` whose
        first batches this learner missed (they count as lost) - without this rule all its batches would
        be "duplicates" until its sequence caught up with the old run's.
        """
        expected = self.next_seq.get(arena)
        if expected is None:
            if len(self.next_seq) >= self.max_arenas:
                return "too_many_arenas", 0
            self.next_seq[arena] = seq + 1
            self._saw(arena, episode)
            return "new", 0  # a learner (re)started mid-run: what came before is not ours to count
        if arena in self._resumed and seq >= expected:
            self._resumed.discard(arena)
            self.next_seq[arena] = seq + 1
            self._saw(arena, episode)
            return "new", 0
        if seq - expected > MAX_SEQ_JUMP:
            return "implausible", 0
        if seq >= expected:
            self.next_seq[arena] = seq + 1
            self._saw(arena, episode)
            return "ok", seq - expected
        last = self.last_episode.get(arena)
        if seq == 0 or (episode is not None and last is not None and episode > last):
            self.next_seq[arena] = seq + 1
            self.last_episode[arena] = episode if episode is not None else 0
            return "restart", seq
        return "duplicate", 0

    def _saw(self, arena: str, episode: int | None) -> None:
        if episode is not None:
            self.last_episode[arena] = max(self.last_episode.get(arena, episode), episode)

    def to_json(self) -> dict[str, dict[str, int]]:
        return {"next_seq": dict(self.next_seq), "last_episode": dict(self.last_episode)}

    def load_json(self, st: Any) -> None:
        """Restore `to_json()` (checked: at most max_arenas names of at most MAX_ARENA_NAME characters, each
        with a non-negative integer), so that a restarted learner takes an old batch as a duplicate, keys or
        not (with keys the feed's freshness floors refuse it first)."""
        parts = [st.get(k) if isinstance(st, dict) else None for k in ("next_seq", "last_episode")]
        for part in parts:
            if not (
                isinstance(part, dict)
                and len(part) <= self.max_arenas
                and all(_arena_count(k, v) for k, v in part.items())
            ):
                raise ValueError(
                    f"must be {{next_seq, last_episode}}, each at most {self.max_arenas} arena -> integer >= 0"
                )
        self.next_seq, self.last_episode = dict(parts[0]), dict(parts[1])
        self._resumed = set(self.next_seq)


def _arena_count(arena: Any, value: Any) -> bool:
    """Whether a checkpoint's (arena name, integer) entry is sound: a name of at most MAX_ARENA_NAME characters
    and an integer >= 0 (not a bool)."""
    return isinstance(arena, str) and len(arena) <= MAX_ARENA_NAME and type(value) is int and value >= 0


@dataclass
class IngestResult:
    status: str  # "ok" | "duplicate" | "rejected"
    accepted: int = 0
    stale: int = 0
    reason: str = ""


class LearnerCore:
    """The node's rules both algorithm families share: sequence tracking, counters, versions, episode results,
    exploration, stop conditions, node state. Thread use: `ingest`/`add_episode_result` from ROS callbacks,
    everything else from one worker thread; `lock` guards the family's data and the counters. A family adds
    `algo`, `ingest`, `update_ready`, `update_once`, `publish_due`, `end_episode` and `schedule_snapshot`."""

    algo: Any

    def __init__(
        self, n_red: int, n_blue: int, obs_dim: int, n_actions: int, settings: NodeSettings, seed: int
    ) -> None:
        self.settings = settings
        self.n_red, self.n_blue, self.obs_dim, self.n_actions = n_red, n_blue, obs_dim, n_actions
        self.rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0])
        self.lock = threading.Lock()
        self.counters: dict[str, int] = dict.fromkeys(COUNTERS, 0)
        self.last_rejection = ""
        self.seq = SeqTracker()
        self.version = 0  # last published weights version
        self.exploration_sequence = 0
        self.max_seen_version = 0
        # update credit not yet spent (credit.py; the off-policy learner's, the on-policy one earns none)
        self.credit = UpdateCredit(0.0, 0)
        self.env_steps = (
            0  # transitions stored / arena-steps learnt from, over the whole run (restored on resume)
        )
        self._pending_results: deque[bool] = deque()
        self._seen_results: deque[tuple[str, int]] = deque(maxlen=SEEN_RESULTS)
        self._seen_results_set: set[tuple[str, int]] = set()
        self.last_tau_published: float | None = None
        # The feed's freshness floors (uav_duel_sim.auth.Freshness), one per arena namespace and message type:
        # in every checkpoint, so that a restarted learner refuses the feed it took before (a recording of it).
        self._feed_fresh: dict[str, auth.Freshness] = {}

    # --- ingest (ROS callback thread) ---------------------------------------------------------------
    def check_feed_fresh(self, link: str, incarnation: int, counter: int) -> None:
        """Raise auth.AuthError("replayed") unless a feed message is newer than the last one taken on ``link``
        (an arena namespace and a message type); else take it."""
        with self.lock:
            self._feed_fresh.setdefault(link, auth.Freshness()).check(incarnation, counter)

    def reject(self, counter: str, reason: str) -> None:
        with self.lock:
            self.counters[counter] += 1
            self.last_rejection = reason[:MAX_REASON]

    def reject_batch(self, arena: str, seq: int, reason: str) -> None:
        """A batch that failed validation: counted and dropped. Its sequence number still advances the
        arena's tracking, so `batches_lost` counts only batches that never arrived."""
        with self.lock:
            self.counters["batches_received"] += 1
            self.counters["batches_rejected"] += 1
            self.last_rejection = reason[:MAX_REASON]
            if len(arena) > MAX_ARENA_NAME:
                return
            status, lost = self.seq.check(arena, seq)
            if status in ("ok", "restart"):
                self.counters["batches_lost"] += lost
                self.counters["arena_restarts"] += status == "restart"

    def _refuse(self, arena: str, seq: int, mismatch: str) -> IngestResult | None:
        """A batch refused before its data is looked at: an over-long arena name or a `mismatch` of its
        shape with this learner (counted as rejected); None when neither."""
        if len(arena) > MAX_ARENA_NAME:
            reason = f"batch's arena name has {len(arena)} characters (at most {MAX_ARENA_NAME})"
        elif mismatch:
            reason = f"batch of {arena!r} {mismatch}"
        else:
            return None
        self.reject_batch(arena, seq, reason)
        return IngestResult("rejected", reason=reason)

    def _admit(self, arena: str, seq: int, episode: int) -> IngestResult | None:
        """The sequence rules of one arriving batch (lock held): an IngestResult that ends its handling
        (rejected or duplicate), or None to go on (counted as received; lost batches and restarts counted)."""
        c = self.counters
        c["batches_received"] += 1
        status, lost = self.seq.check(arena, seq, episode)
        if status == "too_many_arenas":
            c["batches_rejected"] += 1
            self.last_rejection = f"more than {MAX_TRACKED_ARENAS} arenas: batch of {arena!r} dropped"
            return IngestResult("rejected", reason=self.last_rejection)
        if status == "implausible":
            c["batches_rejected"] += 1
            self.last_rejection = (
                f"batch of {arena!r} has seq {seq}, more than {MAX_SEQ_JUMP} ahead of the arena's "
                f"next ({self.seq.next_seq[arena]}): dropped"
            )
            return IngestResult("rejected", reason=self.last_rejection)
        if status == "duplicate":
            c["batches_duplicate"] += 1
            return IngestResult("duplicate")
        c["batches_lost"] += lost
        c["arena_restarts"] += status == "restart"
        return None

    def _saw_versions(self, red_versions: np.ndarray) -> None:
        """Versions agents flew (lock held): counted when ahead of ours, remembered for the next version."""
        self.counters["transitions_future_version"] += int((red_versions > self.version).any(axis=-1).sum())
        top = int(red_versions.max(initial=0))
        if top <= MAX_HONOURED_SEEN_VERSION:
            self.max_seen_version = max(self.max_seen_version, top)

    def add_episode_result(self, arena: str, episode: int, steps: int, red_won: bool) -> bool:
        """Queue one episode's outcome for the worker; False for a duplicate (same arena and episode)."""
        key = (arena, int(episode))
        with self.lock:
            self.counters["episode_results_received"] += 1
            if len(arena) > MAX_ARENA_NAME:
                self.counters["episode_results_rejected"] += 1
                self.last_rejection = f"EpisodeResult's arena name has {len(arena)} characters"
                return False
            if key in self._seen_results_set:
                self.counters["episode_results_duplicate"] += 1
                return False
            if len(self._seen_results) == self._seen_results.maxlen:
                self._seen_results_set.discard(self._seen_results[0])
            self._seen_results.append(key)
            self._seen_results_set.add(key)
            self._episode_steps(steps)
            self._pending_results.append(bool(red_won))
        return True

    def _episode_steps(self, steps: int) -> None:
        """A family's hook for an episode's length (lock held)."""

    # --- worker thread ------------------------------------------------------------------------------
    def next_version(self) -> int:
        """The version of the next publication: above everything published and everything agents fly."""
        v = max(self.version, self.max_seen_version) + 1
        if v > MAX_VERSION:
            raise RuntimeError("weights version counter exhausted (2**32 - 1)")
        return v

    def actor_tensors(self) -> list[dict[str, np.ndarray]]:
        return [self.algo.export_actor_tensors(i) for i in range(self.n_red)]

    def mark_published(self, version: int) -> None:
        with self.lock:
            self.version = version
            self.counters["weights_published"] += 1
            self.counters["policy_version"] = version

    def pop_episode_results(self) -> list[bool]:
        with self.lock:
            out = list(self._pending_results)
            self._pending_results.clear()
        return out

    def exploration_due(self) -> bool:
        """tau_exp changed (as the float32 the message carries) since the last publication."""
        tau = float(np.float32(self.algo.tau_exp))
        return self.last_tau_published is None or tau != self.last_tau_published

    def next_exploration(self) -> tuple[int, float]:
        seq = self.exploration_sequence + 1
        if seq > MAX_VERSION:
            raise RuntimeError("exploration sequence exhausted (2**32 - 1)")
        return seq, float(np.float32(self.algo.tau_exp))

    def mark_exploration(self, seq: int, tau: float) -> None:
        with self.lock:
            self.exploration_sequence = seq
            self.last_tau_published = tau
            self.counters["exploration_sequence"] = seq

    def finished(self) -> bool:
        s = self.settings
        return (s.max_updates > 0 and self.algo.updates >= s.max_updates) or (
            s.max_episodes > 0 and self.algo.episodes >= s.max_episodes
        )

    def _refresh_counters(self) -> None:
        """A family's hook: counters read off its data before a snapshot (lock held)."""

    def snapshot(self) -> tuple[dict[str, int], str]:
        with self.lock:
            self._refresh_counters()
            return dict(self.counters), self.last_rejection

    def schedule_snapshot(self) -> tuple[float, float]:
        """(win rate over the window, tau_exp), consistent with each other (NaN win rate: no episode yet)."""
        with self.lock:
            return self.algo.win_rate, float(self.algo.tau_exp)

    # --- checkpoint state ---------------------------------------------------------------------------
    def node_state(self) -> dict[str, Any]:
        """JSON-able state of the node's rules (the algorithm's own state is its state_json())."""
        with self.lock:
            return {
                "version": self.version,
                "exploration_sequence": self.exploration_sequence,
                "credit": self.credit.value,
                "env_steps": self.env_steps,
                "counters": dict(self.counters),
                "recent_episode_steps": self._recent_steps(),
                "rng": self.rng.bit_generator.state,
                "n_red": self.n_red,
                "n_blue": self.n_blue,
                "feed_freshness": {k: f.to_json() for k, f in self._feed_fresh.items()},
                "seen_results": [[arena, episode] for arena, episode in self._seen_results],
                "sequences": self.seq.to_json(),
            }

    def _recent_steps(self) -> list[int]:
        return []

    def load_node_state(self, st: dict[str, Any]) -> None:
        """Restore `node_state()` (validated); the weights version resumes above the stored one."""

        def nonneg_int(key: str) -> int:
            v = st.get(key)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"node.{key}: {v!r} is not a non-negative integer")
            return v

        version = nonneg_int("version")
        exp_seq = nonneg_int("exploration_sequence")
        env_steps = nonneg_int("env_steps")
        credit = UpdateCredit.checked(st.get("credit"), "node.credit")
        for key in ("n_red", "n_blue"):
            if st.get(key) != getattr(self, key):
                raise ValueError(
                    f"node.{key}: checkpoint has {st.get(key)!r}, this learner {getattr(self, key)!r}"
                )
        counters = st.get("counters", {})
        if not isinstance(counters, dict):
            raise ValueError("node.counters: must be a mapping")
        steps = st.get("recent_episode_steps", [])
        if not isinstance(steps, list) or not all(isinstance(x, int) and x >= 0 for x in steps):
            raise ValueError("node.recent_episode_steps: must be a list of non-negative integers")
        fresh_json = st.get("feed_freshness", {})
        if not isinstance(fresh_json, dict):
            raise ValueError("node.feed_freshness: must be a mapping of link -> [incarnation, counter]")
        feed_fresh: dict[str, auth.Freshness] = {}
        for link, floor in fresh_json.items():
            feed_fresh[str(link)] = f = auth.Freshness()
            try:
                f.load_json(floor)
            except ValueError as e:
                raise ValueError(f"node.feed_freshness[{link!r}]: {e}") from None
        seen = st.get("seen_results", [])  # (a checkpoint written before it was kept has none)
        if not (
            isinstance(seen, list)
            and len(seen) <= SEEN_RESULTS
            and all(isinstance(x, list) and len(x) == 2 and _arena_count(*x) for x in seen)
        ):
            raise ValueError(
                f"node.seen_results: must be a list of at most {SEEN_RESULTS} [arena, episode] pairs"
            )
        seq = SeqTracker()
        if "sequences" in st:  # (a checkpoint written before it was kept has none: tracking starts afresh)
            try:
                seq.load_json(st["sequences"])
            except ValueError as e:
                raise ValueError(f"node.sequences: {e}") from None
        rng = np.random.default_rng()
        try:
            rng.bit_generator.state = st["rng"]
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"node.rng: not a numpy generator state ({e})") from None
        with self.lock:
            self.version = version
            self.exploration_sequence = exp_seq
            self.env_steps = env_steps
            self.credit.value = credit
            for k, v in counters.items():
                if k.startswith(("update_ns_", "update_cpu_ns_")):
                    continue  # timings are this process's, not the run's
                if k in self.counters and isinstance(v, int) and not isinstance(v, bool) and v >= 0:
                    self.counters[k] = v
            self.counters["updates"] = self.algo.updates
            self.counters["episodes"] = self.algo.episodes
            self.counters["meta_updates"] = getattr(self.algo, "meta_updates", 0)
            self.counters["policy_version"] = version
            self.counters["exploration_sequence"] = exp_seq
            self._restore_recent_steps(steps)
            self._feed_fresh = feed_fresh
            self._seen_results = deque(((a, e) for a, e in seen), maxlen=SEEN_RESULTS)
            self._seen_results_set = set(self._seen_results)
            self.seq = seq
            self.rng = rng

    def _restore_recent_steps(self, steps: list[int]) -> None:
        """A family's hook (lock held)."""

    def raise_versions_to(self, version: int, exploration_sequence: int) -> None:
        """Never publish at or below these (from the versions sidecar file)."""
        with self.lock:
            self.version = max(self.version, int(version))
            self.exploration_sequence = max(self.exploration_sequence, int(exploration_sequence))

    def _timed(self, fn: Any) -> Any:
        """Run one update (worker thread), counting its wall and thread-CPU time."""
        t0, c0 = time.perf_counter_ns(), time.thread_time_ns()
        out = fn()
        dt, dc = time.perf_counter_ns() - t0, time.thread_time_ns() - c0
        with self.lock:
            c = self.counters
            c["updates"] = self.algo.updates
            c["update_ns_total"] += dt
            c["update_cpu_ns_total"] += dc
            c["update_ns_max"] = max(c["update_ns_max"], dt)
        return out


class OffPolicyLearner(LearnerCore):
    """The MADDPG family: replay buffer + MADDPG + the update-ratio credit (module docstring)."""

    def __init__(
        self,
        cfg: LearnerConfig,
        n_red: int,
        n_blue: int,
        obs_dim: int,
        n_actions: int,
        settings: NodeSettings,
        seed: int = 0,
    ) -> None:
        if cfg.n_step > 1:
            raise ValueError(
                f"n_step: {cfg.n_step}: n-step targets are a headless-trainer option (use 1 here)"
            )
        super().__init__(n_red, n_blue, obs_dim, n_actions, settings, seed)
        self.cfg = cfg
        self.algo = MADDPG(cfg, n_red, n_blue, obs_dim, n_actions, seed=seed)
        self.buffer = ReplayBuffer(cfg.buffer_size, n_red + n_blue, obs_dim)
        self.recent_episode_steps: deque[int] = deque(maxlen=cfg.meta_recent_episodes)
        self.credit = UpdateCredit.of(cfg)

    @property
    def learning_starts(self) -> int:
        """Buffer rows before stored transitions earn update credit (credit.learning_starts)."""
        return self.credit.starts

    def ingest(self, t: Any) -> IngestResult:
        """Store one validated batch (`convert.TransitionArrays`); sequence and staleness rules applied."""
        a = self.n_red + self.n_blue
        wrong = f"has shape {t.obs.shape[1:]}, this learner needs {(a, self.obs_dim)}"
        if bad := self._refuse(t.arena, t.seq, wrong if t.obs.shape[1:] != (a, self.obs_dim) else ""):
            return bad
        with self.lock:
            done = self._admit(t.arena, t.seq, t.episode)
            if done is not None:
                return done
            c = self.counters
            s = t.n_steps
            c["transitions_received"] += s
            red_versions = t.policy_versions[:, : self.n_red].astype(np.int64)
            keep = np.ones(s, dtype=bool)
            lag = self.settings.max_policy_lag
            if lag > 0 and self.version > 0:
                learned = red_versions > 0
                too_old = (self.version - red_versions > lag) & learned
                keep = ~too_old.any(axis=1)
            n_stale = int(s - keep.sum())
            c["transitions_stale"] += n_stale
            self._saw_versions(red_versions)
            c["transitions_defaulted_actions"] += int(t.defaulted.sum())
            n = int(keep.sum())
            if n:
                sel = slice(None) if n == s else keep
                self.buffer.add(
                    t.obs[sel], t.actions[sel], t.rewards[sel], t.next_obs[sel],
                    t.terminated[sel], t.truncated[sel], t.policy_versions[sel],
                )  # fmt: skip
                self._earn_credit(n)
            c["transitions_accepted"] += n
            c["batches_accepted"] += 1
            c["buffer_size"] = len(self.buffer)
        return IngestResult("ok", accepted=n, stale=n_stale)

    def _earn_credit(self, n: int) -> None:
        """n transitions were stored (lock held): they earn update credit once warm-up is over (credit.py,
        the headless trainer's rule), beyond `max_update_backlog` written off."""
        self.env_steps += n
        self.credit.earn(n, len(self.buffer))
        self.counters["updates_skipped"] += self.credit.write_off(self.settings.max_update_backlog)
        self.counters["update_backlog"] = self.credit.backlog

    def _episode_steps(self, steps: int) -> None:
        self.recent_episode_steps.append(max(int(steps), 1))

    def _recent_steps(self) -> list[int]:
        return list(self.recent_episode_steps)

    def _restore_recent_steps(self, steps: list[int]) -> None:
        self.recent_episode_steps.clear()
        self.recent_episode_steps.extend(steps)

    def _refresh_counters(self) -> None:
        self.counters["buffer_size"] = len(self.buffer)

    # --- worker thread ------------------------------------------------------------------------------
    def update_ready(self) -> bool:
        """Whether one gradient update may run now (credit left, warm-up done)."""
        with self.lock:
            return self.credit.ready(len(self.buffer))

    def sample(self, recent: int | None = None) -> dict[str, Any]:
        with self.lock:
            return self.buffer.sample(self.cfg.batch_size, self.rng, recent=recent)

    def update_once(self) -> dict[str, float]:
        """One gradient update on a fresh batch; spends one credit (wall and thread-CPU time counted)."""
        batch = self.sample()
        stats = self._timed(lambda: self.algo.update(batch))
        with self.lock:
            self.credit.spend()
            self.counters["update_backlog"] = self.credit.backlog
        return stats

    def publish_due(self) -> bool:
        return self.algo.updates > 0 and self.algo.updates % self.settings.publish_every_updates == 0

    def end_episode(self, red_won: bool) -> bool:
        """Feed one outcome to the schedule (Eq. 25) and run the Reptile step when due; True if it ran."""
        with self.lock:  # the status timer reads the schedule from the executor thread
            self.algo.end_episode(red_won)
            self.counters["episodes"] = self.algo.episodes
            recent = int(sum(self.recent_episode_steps))
            have_data = len(self.buffer) > 0
        ran = False
        if have_data:
            ran = self.algo.maybe_meta_update(lambda: self.sample(recent=recent))
        with self.lock:
            self.counters["meta_updates"] = self.algo.meta_updates
        return ran


class OnPolicyLearner(LearnerCore):
    """MAPPO over DDS: rollouts in, one PPO update per `min_rollout_steps` arena-steps, weights out after each.

    The staleness rule: a rollout any of whose red actions came from weights more than `max_policy_lag`
    versions older than the newest published ones is dropped whole (counted `transitions_stale`, in
    arena-steps); within the lag, the PPO ratio pi / mu with the behaviour log-probability each action
    carries corrects for the older weights, and the clip bounds the step. Red actions that no learned
    policy chose (version 0: an agent still without weights, or an action defaulted at the lockstep timeout)
    take no part in the policy loss (`Rollout.valid`); the value targets keep every step. Pending rollouts
    are not checkpointed: after a restart they would be another policy's data.
    """

    def __init__(
        self,
        cfg: PPOConfig,
        n_red: int,
        n_blue: int,
        obs_dim: int,
        n_actions: int,
        settings: NodeSettings,
        seed: int = 0,
    ) -> None:
        super().__init__(n_red, n_blue, obs_dim, n_actions, settings, seed)
        self.cfg = cfg
        if cfg.actor_features != RAW:  # ActorWeights carry an MLP on the observation, no feature function
            raise ValueError(f"actor_features: {cfg.actor_features!r}: the learner node's weights reach the "
                             f"agents as ActorWeights, which fly {RAW!r} actors only (train it headless)")  # fmt: skip
        self.algo = MAPPO(cfg, n_red, n_blue, obs_dim, n_actions, seed=seed)
        self.pending: list[Rollout] = []
        self.pending_steps = 0

    def ingest(self, ro: Any) -> IngestResult:
        """One validated rollout (`convert.RolloutArrays`): sequence and staleness rules, then queued."""
        a = self.n_red + self.n_blue
        wrong = f"has {ro.n_agents} UAVs ({ro.n_red} red), this learner {a} ({self.n_red})"
        if bad := self._refuse(ro.arena, ro.seq, wrong if (ro.n_agents, ro.n_red) != (a, self.n_red) else ""):
            return bad
        rollout = self._to_rollout(ro)  # outside the lock: the gather and the states cost a few ms
        steps = rollout.steps
        with self.lock:
            done = self._admit(ro.arena, ro.seq, ro.episode)
            if done is not None:
                return done
            c = self.counters
            c["transitions_received"] += steps
            red_versions = ro.policy_versions[:, : self.n_red].astype(np.int64)
            lag = self.settings.max_policy_lag
            learned = red_versions > 0
            stale = lag > 0 and bool(((self.version - red_versions > lag) & learned).any())
            self._saw_versions(red_versions)
            c["transitions_defaulted_actions"] += int(ro.defaulted.sum()) * ro.n_envs
            if stale:
                c["transitions_stale"] += steps
                c["batches_accepted"] += 1
                return IngestResult("ok", stale=steps)
            self.pending.append(rollout)
            self.pending_steps += steps
            c["transitions_accepted"] += steps
            c["batches_accepted"] += 1
            self._refresh_counters()
        return IngestResult("ok", accepted=steps)

    def _to_rollout(self, ro: Any) -> Rollout:
        s = self.settings
        obs_all = ro.observations()  # (S + 1, N, A, O): the arena's own observations, bit for bit
        red = ro.policy_versions[:, : self.n_red] > 0  # (S, R)
        valid = red & ~ro.defaulted[:, : self.n_red]
        return rollout_from_joint(
            obs_all, ro.cooldowns, ro.actions, ro.rewards, ro.log_probs, ro.steps(),
            ro.terminated | ro.truncated | (ro.steps() + 1 >= s.t_max), valid, self.n_red, s.t_max, s.t_cool,
        )  # fmt: skip

    def _refresh_counters(self) -> None:
        self.counters["buffer_size"] = self.pending_steps
        self.counters["update_backlog"] = self.pending_steps // self.settings.min_rollout_steps

    # --- worker thread ------------------------------------------------------------------------------
    def update_ready(self) -> bool:
        with self.lock:
            return self.pending_steps >= self.settings.min_rollout_steps

    def update_once(self) -> dict[str, float]:
        """One PPO update on the oldest `min_rollout_steps` of pending rollouts of one length (the length with
        the most data; rollouts of one length concatenate), which it consumes.

        One update per `min_rollout_steps`, as the headless trainer does per round: a learner slower than its
        arenas does not learn from ever bigger batches (the clip bounds each update's step, so fewer, bigger
        updates would move the policy less per arena-step); the arena's back-pressure on `update_backlog`
        keeps the queue short instead.
        """
        with self.lock:
            by_len: dict[int, list[Rollout]] = {}
            for r in self.pending:
                by_len.setdefault(r.obs.shape[0], []).append(r)
            t_len = max(by_len, key=lambda k: sum(r.steps for r in by_len[k]))
            take: list[Rollout] = []
            for r in by_len[t_len]:  # oldest first
                take.append(r)
                if sum(x.steps for x in take) >= self.settings.min_rollout_steps:
                    break
            taken = {id(r) for r in take}
            self.pending = [r for r in self.pending if id(r) not in taken]
            self.pending_steps = sum(r.steps for r in self.pending)
            self._refresh_counters()
        ro = concat_rollouts(take)
        stats = self._timed(lambda: self.algo.learn(ro))
        with self.lock:
            self.env_steps += ro.steps
        return stats

    def publish_due(self) -> bool:
        return self.algo.updates > 0 and self.algo.updates % self.settings.publish_every_updates == 0

    def end_episode(self, red_won: bool) -> bool:
        with self.lock:
            self.algo.end_episode(red_won)
            self.counters["episodes"] = self.algo.episodes
        return False  # no meta step: nothing to publish


# --- versions sidecar ---------------------------------------------------------------------------------
def write_versions_file(directory: Path, version: int, exploration_sequence: int) -> None:
    """Atomically record the newest published version and exploration sequence (a few bytes per call)."""
    directory.mkdir(parents=True, exist_ok=True)
    tmp = directory / (VERSIONS_FILE + ".tmp")
    tmp.write_text(json.dumps({"version": int(version), "exploration_sequence": int(exploration_sequence)}))
    os.replace(tmp, directory / VERSIONS_FILE)


def read_versions_file(directory: Path) -> tuple[int, int]:
    """(version, exploration_sequence) from the sidecar, (0, 0) if absent; a damaged file is an error."""
    path = directory / VERSIONS_FILE
    if not path.exists():
        return 0, 0
    try:
        data = json.loads(path.read_text())
        v, e = data["version"], data["exploration_sequence"]
    except (ValueError, KeyError, TypeError) as err:
        raise ValueError(f"{path}: not a versions file ({err})") from None
    for name, val in (("version", v), ("exploration_sequence", e)):
        if isinstance(val, bool) or not isinstance(val, int) or not 0 <= val <= MAX_VERSION:
            raise ValueError(f"{path}: {name}={val!r} is not a uint32")
    return v, e


# --- checkpoints and export ---------------------------------------------------------------------------
# The algorithm's safe checkpoint module writes them (a directory: safetensors + JSON with SHA-256s, renamed
# into place, never pickle); the node names them by update count and keeps the newest few.
CKPT_PREFIX = "ckpt-u"
CKPT_KIND = "learner-node"
KEEP_CHECKPOINTS = 3


def _checkpoint_dirs(directory: Path) -> list[Path]:
    if not directory.is_dir():
        return []
    return sorted(p for p in directory.glob(f"{CKPT_PREFIX}*") if p.is_dir() and (p / STATE_FILE).is_file())


def latest_checkpoint(directory: Path) -> Path | None:
    """The newest checkpoint directory in `directory` (the highest update count), or None."""
    found = _checkpoint_dirs(directory)
    return found[-1] if found else None


def save_checkpoint(directory: Path, core: LearnerCore, include_buffer: bool = False) -> Path:
    """Write the learner's whole state as `directory/ckpt-u<updates>`; older ones beyond the newest few go."""
    state: dict[str, Any] = {
        "kind": CKPT_KIND,
        "learner_config": core.cfg.to_dict(),
        "algo": core.algo.state_json(),
        "node": core.node_state(),
        "buffer": None,
    }
    buf = None
    if include_buffer and isinstance(core, OffPolicyLearner):
        with core.lock:
            buf = core.buffer.state_arrays()
            state["buffer"] = core.buffer.state_meta()
    path = ckpt.save_checkpoint(
        directory / f"{CKPT_PREFIX}{core.algo.updates:010d}", core.algo.state_tensors(), state, buf
    )
    for old in _checkpoint_dirs(directory)[:-KEEP_CHECKPOINTS]:
        shutil.rmtree(old, ignore_errors=True)
    return path


def load_checkpoint(path: Path, core: LearnerCore) -> None:
    """Restore a checkpoint written by save_checkpoint; CheckpointError (a ValueError) naming the problem."""
    ck = ckpt.load_checkpoint(path)
    st = ck.state
    if st.get("kind") != CKPT_KIND:
        raise ckpt.CheckpointError(f"{path}: not a learner node checkpoint (kind={st.get('kind')!r})")
    saved, mine = st.get("learner_config"), core.cfg.to_dict()
    if saved != mine:
        saved = saved if isinstance(saved, dict) else {}
        diff = sorted(k for k in set(saved) | set(mine) if saved.get(k) != mine.get(k))
        raise ckpt.CheckpointError(f"{path}: written with another learner config (fields {diff})")
    try:
        core.algo.load_state(ck.tensors, st["algo"])
        core.load_node_state(st["node"])
        if ck.buffer is not None and isinstance(core, OffPolicyLearner):
            if not isinstance(st.get("buffer"), dict):
                raise ValueError("buffer metadata missing")
            with core.lock:
                core.buffer.load_state(st["buffer"], ck.buffer)
                core.counters["buffer_size"] = len(core.buffer)
    except (KeyError, TypeError, ValueError) as e:
        raise ckpt.CheckpointError(f"{path}: inconsistent checkpoint: {e}") from None


def policy_file(
    core: LearnerCore, red_names: list[str], command: str = "", arena_params: dict[str, Any] | None = None
) -> PolicyFile:
    """The red actors for `export.export_policy` (`policy_metadata`, as the headless trainer's), tagged
    with the last published version so that an agent flying the file agrees with the live weights.
    `arena_params`: the arenas' ArenaParams as a dict (the node asks its arenas for them; None: unknown)."""
    actors = dict(zip(red_names, core.actor_tensors(), strict=True))
    prov = {
        "source": "uav_duel_learner learner node",
        "command": command,
        "updates": core.algo.updates,
        "episodes": core.algo.episodes,
        "env_steps": core.env_steps,
        "final_win_rate_200": core.algo.win_rate if core.algo.episodes else None,
    }
    # MAPPO's team is its stochastic policy (as it flew in training); the MADDPG family's is greedy.
    flight = {"mode": "sample", "tau": 1.0} if isinstance(core, OnPolicyLearner) else {"mode": "greedy"}
    meta = policy_metadata(
        core.cfg.algorithm, int(core.version), prov, core.cfg.to_dict(), arena_params, flight
    )
    return PolicyFile(actors, meta, core.algo.features)
