"""Issue 22: replays that a restart must not open, through the real nodes of a keyed run.

- **A restarted learner and the recorded feed.** A keyed arena (its own pilots) feeds a keyed learner while
  the test records every TransitionBatch and EpisodeResult; the learner is stopped (its shutdown
  checkpoint holds its freshness floors) and started again from that checkpoint; the test then replays the
  whole recorded feed at it: every message is refused as ``replayed``, and no count of what it learnt or
  took changes. A new arena start (a later incarnation) is then taken whole, and the recording replayed
  once more (now of an earlier incarnation) is refused again.
- **A restarted agent and a restarted arena.** One agent flies adv1 against the arena's own pilots while
  the test records the states. A state of episode 0 replayed more than 64 episodes later is refused and
  the episode is flown whole (the rule this replaced took such a state as a new episode and refused every
  real state after it). The agent is killed -9 and started again: once it has taken a live state, states
  recorded before its restart (the run's first, and the ten just before its first answer) are refused. The arena is stopped and started again with the same keys: states of its earlier incarnation
  (its first and its last ten) are refused too, and the agent flies the new one's. No real state is
  refused (every refusal counted is ``replayed``).
"""

from __future__ import annotations

import re
import signal
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fault_support import (
    NAMES,
    START_TIMEOUT,
    Watch,
    agent_status_topic,
    ros_args,
    sent_ns,
    start_agent,
    start_learner,
    write_config,
)

from support.ros_procs import RosProcesses, ros_context
from uav_duel_msgs.msg import ArenaState, EpisodeResult, TransitionBatch, UavAction
from uav_duel_sim import auth, ros_topics

pytestmark = pytest.mark.ros

# What a replay must leave as it was at the restarted learner (its checkpoint's counts; the buffer is not in
# the checkpoint, and its size is refreshed only by the next batch taken).
LEARNT = (
    "batches_received", "batches_accepted", "batches_duplicate", "batches_rejected", "transitions_received",
    "transitions_accepted", "episode_results_received", "episode_results_duplicate",
    "episodes", "arena_restarts",
)  # fmt: skip


def _arena(ros: RosProcesses, ns: str, ring: Path, name: str, **params: object):
    args = ros_args(
        ns, keyring=ring, first_episode=-1, status_period_s=0.2, markers_rate_hz=0.0, publish_uav_topics=False,
        publish_clock=False, **params,
    )  # fmt: skip
    return ros.run("uav_duel_sim", "arena", *args, name=name)


def test_the_recorded_feed_replayed_at_a_restarted_learner_is_refused(
    ros: RosProcesses, tmp_path: Path
) -> None:
    ns, episodes = "/rr1", 3
    rings = auth.make_run_keys(
        tmp_path / "keys", {"arena": auth.arena_key_needs(ns, NAMES), "learner": auth.learner_key_needs([ns])}
    )
    ckpt = tmp_path / "ckpt"
    config = write_config(tmp_path / "learner.yaml", warmup_steps=20)

    def learner(name: str):
        return start_learner(
            ros, config, name=name, keyring=rings["learner"], arena_namespaces=f"['{ns}']",
            checkpoint_dir=ckpt, checkpoint_every_s=0.0, checkpoint_every_updates=0,
        )  # fmt: skip

    arena_params = {
        "t_max": 10, "episodes": episodes, "red_pilot": "scripted", "blue_pilot": "random",
        "start_min_subscribers": 0, "start_min_transition_subscribers": 2,  # the learner and this test
    }  # fmt: skip
    st = ros_topics.learner_node_status_topic()
    with ros_context(ros.domain_id) as ctx:
        w = Watch(ctx)
        w.watch_status(st)
        # the recording: every feed message of the arena, as a recorder (or any reader) gets it
        batches = w.collect(TransitionBatch, f"{ns}/transitions", ros_topics.TRANSITIONS_QOS)
        results = w.collect(EpisodeResult, f"{ns}/episode_result", ros_topics.RESULT_QOS)
        # the replaying writers exist before the learner that must refuse them starts: its readers then match
        # them while it starts, not while the replay is on its way (a sample that reaches a reader before
        # the reader knows its writer is dropped)
        feed_pub = w.publisher(TransitionBatch, f"{ns}/transitions", ros_topics.TRANSITIONS_QOS)
        result_pub = w.publisher(EpisodeResult, f"{ns}/episode_result", ros_topics.RESULT_QOS)

        def c() -> dict[str, int]:
            return w.counters(st)

        first = learner("learner_1")
        w.spin_until(lambda: st in w.status, START_TIMEOUT, "the learner", [first])
        arena1 = _arena(ros, ns, rings["arena"], "arena_1", **arena_params)
        w.spin_until(
            lambda: not arena1.alive() and len(results) == episodes and c().get("episodes") == episodes
            and c().get("batches_accepted") == len(batches) >= episodes,
            120, "the first arena run, taken whole", [first],
        )  # fmt: skip
        assert arena1.popen.wait(10) == 0, arena1.output()[-3000:]
        assert first.stop() == 0, first.output()[-3000:]  # the shutdown checkpoint, floors included
        recorded = [m for _, m in batches] + [m for _, m in results]
        n_batches, n_results = len(batches), len(results)
        old = {bytes(m.auth) for m in recorded}  # (this test's readers get its replays too)

        def new_batches() -> int:
            return sum(bytes(m.auth) not in old for _, m in batches)

        # (this test's own readers are subscribers too: one each, once the stopped learner's are gone)
        w.spin_until(
            lambda: feed_pub.get_subscription_count() == result_pub.get_subscription_count() == 1, 30,
            "the stopped learner's readers gone",
        )  # fmt: skip
        w.status.pop(st)
        second = learner("learner_2")
        w.spin_until(lambda: st in w.status, START_TIMEOUT, "the restarted learner", [second])
        before = {k: c()[k] for k in LEARNT}
        assert before["batches_accepted"] == n_batches and before["episodes"] == episodes, before
        w.wait_matched(feed_pub, 2, START_TIMEOUT, "the learner's transitions reader", [second])
        w.wait_matched(result_pub, 2, START_TIMEOUT, "the learner's results reader", [second])

        def replay(n: int) -> None:
            """The whole recording at the learner: the n-th time, n times its size refused as replayed (so
            none of it was taken: a message is refused or taken)."""
            for m in recorded:
                (feed_pub if isinstance(m, TransitionBatch) else result_pub).publish(m)
            try:
                w.spin_until(
                    lambda: c().get("batches_rejected_replayed") == n * n_batches
                    and c().get("episode_results_rejected_replayed") == n * n_results,
                    60, f"replay {n} refused", [second],
                )  # fmt: skip
            except TimeoutError as e:
                raise AssertionError(f"{e}: {n_batches} batches, {n_results} results; {c()}") from None

        replay(1)
        assert {k: c()[k] for k in LEARNT} == before, c()
        # a new arena start (a later incarnation) is taken whole: the floors shut out only the old feed
        arena2 = _arena(ros, ns, rings["arena"], "arena_2", **arena_params)
        w.spin_until(
            lambda: not arena2.alive() and c().get("episodes") == 2 * episodes
            and c().get("batches_accepted") == n_batches + new_batches(),
            120, "the second arena run, taken whole", [second],
        )  # fmt: skip
        assert arena2.popen.wait(10) == 0, arena2.output()[-3000:]
        replay(2)  # the first run's feed again: now an earlier incarnation's
        got = c()
        w.close()
    assert new_batches() >= episodes and got["batches_accepted"] == n_batches + new_batches(), got
    assert got["batches_rejected"] == 0 and got["batches_duplicate"] == 0 and got["batches_lost"] == 0, got
    assert got["episode_results_duplicate"] == got["episode_results_rejected"] == 0, got
    for reason in (*auth.REASONS, "wrong_arena", "oversized"):  # nothing real refused, no other reason
        assert got[f"batches_rejected_{reason}"] == got[f"episode_results_rejected_{reason}"] == 0, got
    # logged (throttled: the first refusal of a second, a batch or a result, whichever DDS delivered first)
    assert re.search(r"refused (TransitionBatch|EpisodeResult) on \S+ \(replayed\)", second.output())
    assert second.stop() == 0


def test_states_from_long_ago_before_an_agent_restart_and_of_an_earlier_arena_are_refused(
    ros: RosProcesses, tmp_path: Path
) -> None:
    ns, uav, k = "/rr2", "adv1", NAMES.index("adv1")
    rings = auth.make_run_keys(
        tmp_path / "keys",
        {
            "arena": auth.arena_key_needs(ns, NAMES),
            uav: auth.agent_key_needs(ns, uav),
            "learner": auth.learner_key_needs([ns]),  # (the agents' verify key is the learner's)
        },
    )
    arena_params = {
        "t_max": 3, "red_pilot": "scripted", "blue_pilot": "random", f"pilot.{uav}": "agent",
        "start_min_subscribers": 2,  # the agent and this test
        "action_timeout_s": 3.0,  # a loaded machine's slow answer is no default; a dead agent's is
    }  # fmt: skip
    agent_st = agent_status_topic(ns, uav)
    with ros_context(ros.domain_id) as ctx:
        w = Watch(ctx)
        w.watch_status(agent_st)
        results = w.collect(EpisodeResult, f"{ns}/episode_result", ros_topics.RESULT_QOS)
        actions = w.collect(UavAction, f"{ns}/{ros_topics.ACTIONS_TOPIC}", ros_topics.ACTION_QOS)
        state_pub = w.publisher(
            ArenaState, f"{ns}/{ros_topics.ARENA_STATE_TOPIC}", ros_topics.STATE_WRITER_QOS
        )
        states = w.collect(ArenaState, f"{ns}/{ros_topics.ARENA_STATE_TOPIC}", ros_topics.STATE_QOS)
        mine: set[bytes] = set()  # the replays this test sent (its reader gets them too)

        def real() -> list[ArenaState]:
            return [m for _, m in states if bytes(m.auth) not in mine]

        def replayed() -> int:
            return w.counters(agent_st).get("states_rejected_replayed", 0)

        def replay(msgs: list[ArenaState], what: str) -> None:
            """Each of `msgs` again, one at a time, until the agent has refused it: its reader keeps the 10
            newest states, and the live states of a fast lockstep arena can push a replay out of it before
            it is read (a copy that is read after all counts once more: the counts are lower bounds)."""
            for m in msgs:
                mine.add(bytes(m.auth))
                base = replayed()
                for _ in range(10):
                    state_pub.publish(m)
                    try:
                        w.spin_until(lambda base=base: replayed() > base, 3, what, alive)
                        break
                    except TimeoutError:
                        continue
                else:
                    raise AssertionError(f"{what}: never refused; {w.counters(agent_st)}")

        def newest() -> int:
            return max(m.episode for m in real())

        def flown_whole(first: int, n: int, what: str, alive: list) -> None:
            """n episodes from id `first` on end, adv1's every step in them answered by the agent."""
            w.spin_until(lambda: sum(m.episode >= first for _, m in results) >= n, 120, what, alive)
            got = [m for _, m in results if m.episode >= first]
            assert all(m.defaulted_actions[k] == 0 for m in got), [list(m.defaulted_actions) for m in got]

        agent = start_agent(ros, ns, uav, rings[uav], policy="scripted", live_weights=False)
        arena1 = _arena(ros, ns, rings["arena"], "arena_1", **arena_params)
        alive = [agent, arena1]
        # 1. a state of the first episode, replayed 66 episodes later: refused; the episodes go on whole
        w.spin_until(lambda: len(results) >= 66, 240, "66 episodes", alive)
        first_ep = min(m.episode for m in real())
        now = newest()
        replay(
            [next(m for m in real() if m.episode == first_ep and m.step == 1)],
            "the state of 66 episodes back",
        )
        flown_whole(now, 3, "the episodes after the replay", alive)

        # 2. the agent killed and started again: its first live state taken, every state before it refused
        agent.kill9()
        restart_ns = time.time_ns()
        w.status.pop(agent_st, None)
        agent = start_agent(
            ros, ns, uav, rings[uav], policy="scripted", live_weights=False, name="adv1_restarted"
        )
        alive = [agent, arena1]
        w.spin_until(
            lambda: any(a.name == uav and sent_ns(a) > restart_ns for _, a in actions), START_TIMEOUT,
            "the restarted agent's first answer", alive,
        )  # fmt: skip
        a0 = next(a for _, a in actions if a.name == uav and sent_ns(a) > restart_ns)
        before = [m for m in real() if (m.episode, m.step) < (a0.episode, a0.step)]
        before = before[:1] + before[-10:]  # the run's first state and the ten just before (one step back)
        # (its status is the restarted process's once it counts no replay of the first process)
        w.spin_until(
            lambda: agent_st in w.status and replayed() == 0, 30, "the restarted agent's status", alive
        )
        now = newest() + 1  # (the episode it died in has defaulted steps)
        replay(before, "the states before the restart")
        flown_whole(now, 3, "the episodes after the replay", alive)

        # 3. the arena stopped and started again with the same keys (a new incarnation): its earlier
        # incarnation's states refused, the new one's flown
        arena1.signal(signal.SIGINT)
        assert arena1.popen.wait(30) == 0, arena1.output()[-3000:]
        inc1 = {auth.read_fresh_head(bytes(m.auth), "state")[0] for m in real()}
        old = real()
        old = old[:1] + old[-10:]  # its first state and its last ten
        now = newest() + 1  # (the new arena's episode ids are from its start's wall clock: larger)
        arena2 = _arena(ros, ns, rings["arena"], "arena_2", **arena_params)
        alive = [agent, arena2]
        flown_whole(now, 1, "the new arena's first episode", alive)
        now = newest()
        replay(old, "the earlier arena's states")
        flown_whole(now, 3, "the episodes after the replay", alive)

        def new_incarnations() -> set[int]:
            return {auth.read_fresh_head(bytes(m.auth), "state")[0] for m in real()} - inc1

        # (this reader keeps the 10 newest states and can lag a fast arena on a loaded machine: CI once held none
        # of the new arena's states here although its episodes had been flown)
        w.spin_until(lambda: bool(new_incarnations()), 120, "a state of the new arena", alive)
        got = w.counters(agent_st)
        new = new_incarnations()
        w.close()
    assert len(inc1) == 1 and len(new) == 1 and new.pop() > inc1.pop()  # a later start's id is larger
    # nothing real refused: every refusal is a replay, and no replayed state was answered
    assert got["states_rejected"] == got["states_rejected_replayed"] >= len(before) + len(old), got
    assert got["states_rejected_bad_tag"] == got["states_rejected_untagged"] == 0, got
    arena2.signal(signal.SIGINT)
    assert arena2.popen.wait(30) == 0
