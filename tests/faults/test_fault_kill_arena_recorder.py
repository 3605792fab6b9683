"""kill -9 of the arena, then of the recorder: new episode ids after the restart, a bag that is recovered.

The arena flies both teams with its internal pilots (no agents to wait for), `first_episode: -1`, so a
restarted arena numbers its episodes from the wall clock: the learner then takes every episode of both
runs (none is dropped as a duplicate of the earlier run's), counts the restart, loses no batch; the
recorder, killed -9 during the second run, leaves a bag that `recover` makes whole, with every episode it
had flushed, each re-simulating bit for bit.
"""

from __future__ import annotations

import sys
import time
from collections import Counter
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fault_support import Watch, arena_status_topic, ros_args, start_learner, write_config
from rclpy.serialization import deserialize_message

from support.ros_procs import RosProcesses, ros_context
from uav_duel_msgs.msg import ArenaState, EpisodeResult, TransitionBatch
from uav_duel_sim import ros_topics
from uav_duel_sim.bag.mcap_bag import BagError, iter_raw_messages
from uav_duel_sim.bag.recover import recover_bag
from uav_duel_sim.bag.resim import resimulate

pytestmark = pytest.mark.ros

NS, T_MAX = "/f2", 10


def test_kill9_arena_restarts_with_new_ids_and_a_killed_recorders_bag_is_recovered(
    ros: RosProcesses, tmp_path: Path
) -> None:
    t0 = time.monotonic()

    def phase(what: str) -> None:  # progress in the captured output: where the time went
        print(f"[{time.monotonic() - t0:6.1f} s] {what}")

    bag = tmp_path / "bag"
    learner_proc = start_learner(
        ros, write_config(tmp_path / "learner.yaml", updates_per_step=0.05), arena_namespaces=f"['{NS}']"
    )
    recorder = ros.run(
        "uav_duel_sim", "recorder",
        *ros_args(NS, output=bag, flush_period=0.2, status_period=0.2, arena_namespaces=f"['{NS}']"),
    )  # fmt: skip
    # Realtime (one step per dt = 0.1 s of wall time). Each arena run starts only once the three
    # transitions readers (learner, recorder, this test) have matched it: discovery of a new process takes
    # seconds under CI load, and a reader that matched late would miss the first episodes (a CI run did:
    # this test's own EpisodeResult reader had seen none of the first run's episodes at the kill).
    arena_args = ros_args(
        NS, t_max=T_MAX, first_episode=-1, mode="realtime", red_pilot="scripted", blue_pilot="random",
        status_period_s=0.2, start_min_subscribers=1, start_min_transition_subscribers=3,
        markers_rate_hz=0.0, publish_uav_topics=False,
    )  # fmt: skip
    with ros_context(ros.domain_id) as ctx:
        w = Watch(ctx)
        results = w.collect(EpisodeResult, f"{NS}/episode_result")
        batches = w.collect(TransitionBatch, f"{NS}/transitions")
        states = w.collect(ArenaState, f"{NS}/arena/state")
        learner_st, recorder_st = ros_topics.learner_node_status_topic(), f"{NS}/recorder/status"
        w.watch_status(learner_st, arena_status_topic(NS), recorder_st)

        def learner(key: str) -> int:
            return w.counters(learner_st).get(key, 0)

        w.spin_until(lambda: learner_st in w.status, 60, "the learner", [learner_proc, recorder])
        phase("learner up")
        t_start = time.time_ns() // 1_000_000
        first = ros.run("uav_duel_sim", "arena", *arena_args, name="arena_1")
        w.spin_until(
            lambda: learner("episode_results_received") >= 2 and len(results) >= 2, 60, "episodes",
            [first, learner_proc],
        )  # fmt: skip

        # Kill mid-episode: once a state early in the episode after the last result has arrived (realtime:
        # at least T_MAX / 2 steps of 0.1 s are left before that episode can end).
        def early_in_next_episode() -> bool:
            st = states[-1][1] if states else None
            return st is not None and st.episode == results[-1][1].episode + 1 and 1 <= st.step <= T_MAX // 2

        w.spin_until(early_in_next_episode, 60, "a state early in an episode", [first])
        partial = states[-1][1].episode  # the episode the kill interrupts
        first.kill9()
        phase("arena 1 killed")
        # What this test saw of the first run reaches the learner and the recorder. (Waits for counts to
        # reach what this test saw: a message still in flight from the killed process could only add to
        # them, and the checks below count the first run from this test's readers, not from a snapshot.)
        n1_batches = len(batches)
        w.spin_until(
            lambda: learner("episode_results_received") >= len(results) and learner("batches_received") >= n1_batches
            and w.counters(recorder_st).get(f"received:{NS}/episode_result", 0) >= len(results),
            60, "the first run in the learner and the recorder", [learner_proc, recorder],
        )  # fmt: skip
        at_kill = w.counters(learner_st)
        run1 = [m.episode for _, m in results]
        assert run1 == list(range(run1[0], partial)), (run1, partial)
        since_start = (run1[0] - t_start) % 2**32  # the wall clock in ms modulo 2**32
        assert since_start <= time.time_ns() // 1_000_000 - t_start, "first_episode -1 is not the clock"

        second = ros.run("uav_duel_sim", "arena", *arena_args, name="arena_2")
        # (The recorder's "episodes" counts what it has written, which lags by up to its 2 s reorder
        # window: this means "two episodes of the second run written and flushed".)
        w.spin_until(
            lambda: learner("episode_results_received") >= len(run1) + 2
            and w.counters(recorder_st).get("episodes", 0) >= len(run1) + 2,
            60, "episodes of the second run in the learner and the bag", [second, learner_proc, recorder],
        )  # fmt: skip
        recorder.kill9()
        phase("recorder killed")
        n = len(results)
        w.spin_until(lambda: len(results) >= n + 1, 30, "one more episode", [second, learner_proc])
        second.stop()
        assert second.popen.returncode == 0, second.output()

        # The stopped run's last messages (its last results, the partial batch of the episode SIGINT
        # interrupted) are in flight: wait until the learner's account (every batch received or counted
        # lost, every result) agrees with what this test received, and take both views at that moment.
        def learner_agrees() -> bool:
            run2_seqs = [m.seq for _, m in batches if m.episode not in run1]
            sent = n1_batches + (max(run2_seqs) + 1 if run2_seqs else 0)
            return (learner("batches_received") + learner("batches_lost") == sent
                    and learner("episode_results_received") == len(results))  # fmt: skip

        w.spin_until(learner_agrees, 60, "the learner's account of the second run", [learner_proc])
        end, batches, results = w.counters(learner_st), list(batches), list(results)
        w.close()
        run2 = [m.episode for _, m in results][len(run1) :]
        assert min(run2) > max(run1) and not set(run2) & set(run1), (run1, run2)
        assert run2 == list(range(run2[0], run2[0] + len(run2)))
    assert learner_proc.stop() == 0, learner_proc.output()
    phase("learner stopped")

    # The learner took every episode of the second run (none is a "duplicate" of the first run's ids),
    # saw one restart, and accounts for every batch of the second run: received, or counted lost (sent
    # before it had discovered the new arena process).
    assert end["episode_results_duplicate"] == 0 and end["batches_duplicate"] == 0, end
    assert end["arena_restarts"] == 1 and end["batches_rejected"] == 0 and at_kill["batches_lost"] == 0, end
    # (the first run's batches all reached it: none was in flight at the kill, mid-episode)
    assert at_kill["batches_received"] == n1_batches == sum(m.episode in run1 for _, m in batches), at_kill
    run2_batches = [m.seq for _, m in batches if m.episode in set(run2) | {run2[-1] + 1}]
    got = end["batches_received"] - n1_batches
    missed = end["batches_lost"] - at_kill["batches_lost"]
    assert got + missed == run2_batches[-1] + 1, (got, missed, run2_batches)
    # The killed run's unfinished episode never reached a batch (transition_batch_steps 0: one per
    # episode); every finished episode did, exactly once (+ the stopped run's interrupted episode:
    # SIGINT sends its steps as a last, partial batch).
    per_episode = Counter(m.episode for _, m in batches)
    assert all(per_episode[e] == 1 for e in run1 + run2), per_episode
    assert set(per_episode) - set(run1 + run2) <= {run2[-1] + 1}, per_episode

    # The bag of the killed recorder: refused until recovered, then every flushed episode is in it.
    with pytest.raises(BagError, match="recover"):
        list(iter_raw_messages(bag))
    reports = recover_bag(bag)
    phase("bag recovered")
    assert [r.status for r in reports] == ["recovered"]
    got = [
        deserialize_message(r.data, EpisodeResult).episode
        for r in iter_raw_messages(bag, [f"{NS}/episode_result"])
    ]
    # (the arena started once the recorder had matched: it has the first run from its first episode)
    assert got == sorted(set(got)) and set(run1) <= set(got), (got, run1, run2)
    # Both episodes of the second run that the recorder reported written (each is flushed at its
    # EpisodeResult) before the kill.
    assert len(set(got) & set(run2)) >= 2, (got, run2)
    checks = {c.episode: c for c in resimulate(bag)}
    phase("resimulated")
    for ep in got:  # every finished episode of both runs re-simulates bit for bit from the bag
        assert checks[ep].status == "ok", checks[ep]
    # The killed arena's last episode: its states are in the bag, its result and actions died with it.
    bag_states = [
        deserialize_message(r.data, ArenaState) for r in iter_raw_messages(bag, [f"{NS}/arena/state"])
    ]
    assert partial not in got and partial not in [m.episode for _, m in results], partial
    assert any(st.episode == partial for st in bag_states), partial
    assert checks[partial].status == "incomplete", checks[partial]
