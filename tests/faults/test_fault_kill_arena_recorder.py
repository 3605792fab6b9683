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
from uav_duel_sim import ros_io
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
        learner_st, recorder_st = ros_io.learner_node_status_topic(), f"{NS}/recorder/status"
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
        first.kill9()  # mid-episode (10 of every 11 states are)
        phase("arena 1 killed")
        w.spin(1.0)
        at_kill = w.counters(learner_st)
        # The first run as the recorder received it (its "episodes" counts what it has written, which
        # lags by up to its 2 s reorder window): the wait below then means "two episodes of the second
        # run written and flushed", whatever any other reader saw.
        recorded_at_kill = w.counters(recorder_st).get(f"received:{NS}/episode_result", 0)
        run1 = [m.episode for _, m in results]
        assert run1 == list(range(run1[0], run1[0] + len(run1)))
        since_start = (run1[0] - t_start) % 2**32  # the wall clock in ms modulo 2**32
        assert since_start <= time.time_ns() // 1_000_000 - t_start, "first_episode -1 is not the clock"
        partial = run1[-1] + 1  # the episode the kill interrupted (if it did not fall between two)

        second = ros.run("uav_duel_sim", "arena", *arena_args, name="arena_2")
        w.spin_until(
            lambda: learner("episode_results_received") >= at_kill["episode_results_received"] + 2
            and w.counters(recorder_st).get("episodes", 0) >= recorded_at_kill + 2,
            60, "episodes of the second run in the learner and the bag", [second, learner_proc, recorder],
        )  # fmt: skip
        recorder.kill9()
        phase("recorder killed")
        n = len(results)
        w.spin_until(lambda: len(results) >= n + 1, 30, "one more episode", [second, learner_proc])
        second.stop()
        assert second.popen.returncode == 0, second.output()
        w.spin(1.5)
        run2 = [m.episode for _, m in results][len(run1) :]
        assert min(run2) > max(run1) and not set(run2) & set(run1), (run1, run2)
        assert run2 == list(range(run2[0], run2[0] + len(run2)))
        end = w.counters(learner_st)
        w.close()
    assert learner_proc.stop() == 0, learner_proc.output()
    phase("learner stopped")

    # The learner took every episode of the second run (none is a "duplicate" of the first run's ids),
    # saw one restart, and accounts for every batch of the second run: received, or counted lost (sent
    # before it had discovered the new arena process).
    assert end["episode_results_duplicate"] == 0 and end["batches_duplicate"] == 0, end
    assert end["arena_restarts"] == 1 and end["batches_rejected"] == 0 and at_kill["batches_lost"] == 0, end
    run2_batches = [m.seq for _, m in batches if m.episode in set(run2) | {run2[-1] + 1}]
    got = end["batches_received"] - at_kill["batches_received"]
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
    # The killed arena's last episode: its states are in the bag, its actions died with it.
    bag_states = [
        deserialize_message(r.data, ArenaState) for r in iter_raw_messages(bag, [f"{NS}/arena/state"])
    ]
    if any(st.episode == partial for st in bag_states):  # the kill interrupted an episode (10 in 11 do)
        assert checks[partial].status == "incomplete", checks[partial]
