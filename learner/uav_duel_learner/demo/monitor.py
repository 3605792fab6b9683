"""The demo's own rclpy node: it only listens (and opens the arena's start gate), and the live console line.

`DemoMonitor` follows the learner's TrainingStatus and NodeStatus, the arena's and the red agents' counters
and the episode results (one EpisodeResult per episode of a single arena, one EpisodeResultBatch per round of
N arenas), and subscribes to the arena's state only to open its start gate (run.py says why).
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from rclpy.node import Node

from uav_duel_msgs.msg import (
    ArenaState,
    ArenaStateBatch,
    EpisodeResult,
    EpisodeResultBatch,
    NodeStatus,
    TrainingStatus,
)
from uav_duel_sim import ros_topics
from uav_duel_sim.viewer.progress import WindowRate

from .spec import ARENA_NS, LEARNER_PREFIX

STATUS_EVERY_S = 15.0  # console line period when stdout is not a terminal


def counters_of(msg: Any) -> dict[str, int]:
    return dict(zip(msg.counter_names, (int(v) for v in msg.counter_values), strict=False))


@dataclass
class Round:
    """The episodes an arena ended together (one for a single arena): who won, red's hits, the opponents'
    schedule phase the arena reported when they came in."""

    episode: int
    winners: np.ndarray  # (N,) EpisodeResult.WINNER_*
    red_hits: np.ndarray  # (N,)
    phase: int
    t: float


class DemoMonitor(Node):
    """Listens to the learner, the arena and the red agents; opens the arena's start gate."""

    def __init__(self, red: list[str], batched: bool) -> None:
        super().__init__("demo")
        self.red = red
        self.batched = batched
        self.training: Any = None  # last TrainingStatus
        self.learner_counters: dict[str, int] = {}
        self.arena_counters: dict[str, int] = {}
        self.agent_counters: dict[str, dict[str, int]] = {}
        self.versions_seen: dict[str, list[int]] = {n: [] for n in red}  # distinct, in arrival order
        self.rounds: dict[int, Round] = {}  # first episode id of the round -> its results
        self.arena_started_at: float | None = None
        self.steps_rate, self.updates_rate = WindowRate(), WindowRate()
        self._gate: Any = None
        qos = ros_topics.STATUS_QOS
        self.create_subscription(
            TrainingStatus, ros_topics.training_status_topic(LEARNER_PREFIX), self._on_training, qos
        )
        self.create_subscription(
            NodeStatus, ros_topics.learner_node_status_topic(LEARNER_PREFIX), self._on_learner, qos
        )
        self.create_subscription(
            NodeStatus, ros_topics.arena_topic(ARENA_NS, ros_topics.ARENA_STATUS_TOPIC), self._on_arena, qos
        )
        if batched:
            self.create_subscription(
                EpisodeResultBatch, ros_topics.arena_topic(ARENA_NS, ros_topics.EPISODE_RESULT_BATCH_TOPIC),
                self._on_results, ros_topics.RESULT_QOS,
            )  # fmt: skip
        else:
            self.create_subscription(
                EpisodeResult, ros_topics.arena_topic(ARENA_NS, ros_topics.EPISODE_RESULT_TOPIC), self._on_result,
                ros_topics.RESULT_QOS,
            )  # fmt: skip
        for name in red:
            self.create_subscription(
                NodeStatus,
                ros_topics.arena_topic(ARENA_NS, ros_topics.agent_status_topic(name)),
                lambda msg, name=name: self._on_agent(name, msg),
                qos,
            )

    # --- what the nodes say ---------------------------------------------------------------------------
    def _on_training(self, msg: Any) -> None:
        self.training = msg
        self.updates_rate.add(time.monotonic(), float(msg.updates))

    def _on_learner(self, msg: Any) -> None:
        self.learner_counters = counters_of(msg)

    def _on_arena(self, msg: Any) -> None:
        self.arena_counters = counters_of(msg)
        self.steps_rate.add(time.monotonic(), float(self.arena_counters.get("steps", 0)) * self.n_envs)

    @property
    def n_envs(self) -> int:
        return max(1, self.arena_counters.get("n_envs", 1))

    def _on_agent(self, name: str, msg: Any) -> None:
        c = counters_of(msg)
        self.agent_counters[name] = c
        v = c.get("policy_version", 0)
        seen = self.versions_seen[name]
        if v and (not seen or seen[-1] != v):
            seen.append(v)

    def _on_result(self, msg: Any) -> None:
        e = int(msg.episode)
        if e not in self.rounds:
            red_hits = sum(int(h) for n, h in zip(msg.names, msg.hits, strict=False) if n in self.red)
            self.rounds[e] = Round(e, np.array([int(msg.winner)]), np.array([red_hits]), 0, time.monotonic())

    def _on_results(self, msg: Any) -> None:
        e = int(msg.episode)
        if e not in self.rounds:
            n, a = int(msg.n_envs), len(msg.names)
            hits = np.asarray(msg.hits, np.int64).reshape(n, a)
            red = [i for i, name in enumerate(msg.names) if name in self.red]
            phase = self.arena_counters.get("opponent_phase", 0)
            self.rounds[e] = Round(
                e, np.asarray(msg.winner, np.int64), hits[:, red].sum(1), phase, time.monotonic()
            )

    # --- the start gate --------------------------------------------------------------------------------
    def ready(self) -> bool:
        """The learner reports in and every red agent flies its weights (version >= 1)."""
        return self.training is not None and all(
            self.agent_counters.get(n, {}).get("policy_version", 0) >= 1 for n in self.red
        )

    def waiting_for(self) -> str:
        missing = [] if self.training is not None else ["the learner"]
        missing += [n for n in self.red if self.agent_counters.get(n, {}).get("policy_version", 0) < 1]
        return ", ".join(missing) or "the arena"

    def open_gate(self) -> None:
        """Subscribe to the arena's state: the last subscriber the arena waits for before it starts."""
        if self._gate is None:
            kind, topic = (
                (ArenaStateBatch, ros_topics.ARENA_STATE_BATCH_TOPIC)
                if self.batched
                else (ArenaState, ros_topics.ARENA_STATE_TOPIC)
            )
            self._gate = self.create_subscription(
                kind, ros_topics.arena_topic(ARENA_NS, topic), self._on_state, ros_topics.STATE_QOS
            )

    def _on_state(self, _msg: Any) -> None:
        if self.arena_started_at is None:
            self.arena_started_at = time.monotonic()

    def close_gate(self) -> None:
        """Once the arena runs the gate has done its job (its every-step messages cost CPU)."""
        if self._gate is not None and self.arena_started_at is not None:
            self.destroy_subscription(self._gate)
            self._gate = False  # closed for good

    # --- figures ---------------------------------------------------------------------------------------
    @property
    def episodes_seen(self) -> int:
        return sum(r.winners.size for r in self.rounds.values())

    def recent(self, episodes: int = 1024) -> tuple[float, float, int]:
        """(red win rate, red hits per episode, episodes) over about the last `episodes` episodes."""
        rs = sorted(self.rounds.values(), key=lambda r: r.t)
        take, n = [], 0
        for r in reversed(rs):
            if n >= episodes:
                break
            take.append(r)
            n += r.winners.size
        if not take:
            return float("nan"), float("nan"), 0
        w = np.concatenate([r.winners for r in take])
        h = np.concatenate([r.red_hits for r in take])
        return float((w == EpisodeResult.WINNER_RED).mean()), float(h.mean()), int(w.size)


def fmt_s(s: float) -> str:
    s = max(0, round(s))
    return f"{s // 60}:{s % 60:02d}"


def status_line(mon: DemoMonitor, elapsed: float, budget: float | None, episodes_target: int) -> str:
    tr = mon.training
    n = mon.episodes_seen
    wr, hits, _ = mon.recent(1024 if mon.batched else 200)
    w = f"{wr:.3f}" if n else "  -  "
    h = f"{hits:.1f}" if n else "-"
    ver = max(tr.policy_versions) if tr is not None and len(tr.policy_versions) else 0
    when = f"{fmt_s(elapsed)}/{fmt_s(budget)}" if budget else fmt_s(elapsed)
    ep = f"{n}/{episodes_target}" if episodes_target else f"{n}"
    phase = f"  opponents phase {mon.arena_counters.get('opponent_phase', 0)}" if mon.batched else ""
    tau = f"  tau_exp {tr.tau_exp:.3f}" if tr is not None and not mon.batched else ""
    return (
        f"[demo {when}] episode {ep}  win {w}  red hits/ep {h}{phase}{tau}  weights v{ver}  "
        f"{mon.steps_rate.rate():,.0f} arena-steps/s  {mon.updates_rate.rate():.2f} updates/s"
    )


class Console:
    """The live line: refreshed in place on a terminal, else printed every STATUS_EVERY_S seconds."""

    def __init__(self, live: bool) -> None:
        self.live = live
        self.last = 0.0
        self.width = 0

    def show(self, text: str, force: bool = False) -> None:
        now = time.monotonic()
        if self.live:
            if force or now - self.last >= 0.5:
                sys.stdout.write("\r" + text.ljust(self.width))
                sys.stdout.flush()
                self.width = len(text)
                self.last = now
        elif force or now - self.last >= STATUS_EVERY_S:
            print(text, flush=True)
            self.last = now

    def done(self) -> None:
        if self.live and self.width:
            sys.stdout.write("\n")
            sys.stdout.flush()
            self.width = 0
