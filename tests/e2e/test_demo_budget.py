"""The demo's `--minutes` stop (README, learner/uav_duel_learner/demo/run.py): the budget covers the whole
run, the start-up and REPORT_RESERVE_S are taken from it, and the arena is stopped at the first episode end
after the rest has been trained, never before.

The demo's own supervisor loop (`run._supervise`) runs in process against stand-ins for the swarm, the
monitor and the executor, on a clock the test moves: an end-to-end run would take the budget's minutes and
could only check the stop against a loaded machine's wall clock.
"""

from __future__ import annotations

import signal
from types import SimpleNamespace
from typing import Any

import pytest

from uav_duel_learner.demo import run
from uav_duel_learner.demo.spec import DemoOptions


class World:
    """The fake clock and what happens on it: the arena starts `startup_s` after launch once the gate is
    open, then one episode ends every `episode_s`; a SIGINT to the arena ends it."""

    def __init__(self, startup_s: float, episode_s: float) -> None:
        self.now = 0.0
        self.startup_s, self.episode_s = startup_s, episode_s
        self.gate_open = False
        self.arena_started_at: float | None = None
        self.episode_ends: list[float] = []
        self.sigint_at: float | None = None
        self.sigint_after_episodes = -1

    def monotonic(self) -> float:
        return self.now

    def spin_once(self, timeout_sec: float = 0.0) -> None:
        self.now += timeout_sec
        if self.gate_open and self.arena_started_at is None and self.now >= self.startup_s:
            self.arena_started_at = self.now
        if self.arena_started_at is not None and self.sigint_at is None:
            while self.arena_started_at + (len(self.episode_ends) + 1) * self.episode_s <= self.now:
                self.episode_ends.append(
                    self.arena_started_at + (len(self.episode_ends) + 1) * self.episode_s
                )


class Monitor:
    """What `_supervise` reads of the DemoMonitor, from the world."""

    n_envs = 1
    batched = False

    def __init__(self, world: World) -> None:
        self.w = world
        self.arena_counters: dict[str, int] = {}
        self.learner_counters: dict[str, int] = {}
        self.agent_counters: dict[str, dict[str, int]] = {}
        self.versions_seen: dict[str, list[int]] = {}
        self.training = None

    @property
    def arena_started_at(self) -> float | None:
        return self.w.arena_started_at

    @property
    def episodes_seen(self) -> int:
        return len(self.w.episode_ends)

    def ready(self) -> bool:
        return True

    def open_gate(self) -> None:
        self.w.gate_open = True

    def close_gate(self) -> None:
        pass

    def waiting_for(self) -> str:
        return "nothing"

    def recent(self, k: int) -> tuple[float, float, int]:
        return 0.0, 0.0, 0


class Child:
    def __init__(self, world: World, role: str) -> None:
        self.w, self.pid = world, 1000
        self.spec = SimpleNamespace(role=role, name=f"a1/{role}")
        self.popen = SimpleNamespace(poll=self.poll)

    def poll(self) -> int | None:
        return 0 if self.spec.role == "arena" and self.w.sigint_at is not None else None

    def signal_group(self, sig: int) -> None:
        assert self.spec.role == "arena" and sig == signal.SIGINT and self.w.sigint_at is None
        self.w.sigint_at = self.w.now
        self.w.sigint_after_episodes = len(self.w.episode_ends)


def supervise(
    monkeypatch: pytest.MonkeyPatch, minutes: float, startup_s: float, episode_s: float
) -> tuple[World, dict[str, Any]]:
    world = World(startup_s, episode_s)
    monkeypatch.setattr(run, "time", world)  # the module's time.monotonic is the world's clock
    monkeypatch.setattr(run, "status_line", lambda *_a: "")
    console = SimpleNamespace(show=lambda *_a, **_k: None, done=lambda: None)
    swarm = SimpleNamespace(children=[Child(world, "arena"), Child(world, "learner")])
    opts = DemoOptions(minutes=minutes, algo="maddpg")
    figures = run._supervise(opts, swarm, Monitor(world), world, console, minutes * 60.0, [], 0.0)
    return world, figures


@pytest.mark.parametrize(("minutes", "startup_s", "episode_s"), [(5.0, 40.0, 7.0), (10.0, 12.5, 3.3)])
def test_the_budget_ends_training_at_the_first_episode_end_after_it(
    monkeypatch: pytest.MonkeyPatch, minutes: float, startup_s: float, episode_s: float
) -> None:
    world, figures = supervise(monkeypatch, minutes, startup_s, episode_s)
    t_train = world.arena_started_at
    assert t_train is not None and t_train == pytest.approx(startup_s, abs=0.1)
    train_s = minutes * 60.0 - t_train - run.REPORT_RESERVE_S  # the start-up and the report's reserve
    deadline = t_train + train_s
    assert world.sigint_at is not None
    # Stopped right after an episode end (the bag holds whole episodes), the first one past the deadline.
    last = world.episode_ends[world.sigint_after_episodes - 1]
    # (an end in the supervisor's turn that sees the deadline pass counts as before it: one 0.05 s turn)
    earlier = world.episode_ends[: world.sigint_after_episodes - 1]
    assert last >= deadline and all(t < deadline + 0.05 for t in earlier)
    assert world.sigint_at - last < 0.2  # the supervisor's next turn, not a later episode
    assert figures["reason"] == f"time budget of {minutes:g} min: {run.fmt_s(train_s)} of training"
    assert figures["episodes_seen"] == world.sigint_after_episodes
    assert figures["startup_s"] == pytest.approx(t_train, abs=0.1)


def test_a_start_up_that_ate_the_budget_still_trains_min_train_s(monkeypatch: pytest.MonkeyPatch) -> None:
    world, figures = supervise(monkeypatch, minutes=2.0, startup_s=100.0, episode_s=4.0)
    assert world.arena_started_at is not None and world.sigint_at is not None
    first_after = next(t for t in world.episode_ends if t >= world.arena_started_at + run.MIN_TRAIN_S)
    assert world.episode_ends[world.sigint_after_episodes - 1] == first_after
    assert figures["reason"] == f"time budget of 2 min: {run.fmt_s(run.MIN_TRAIN_S)} of training"
