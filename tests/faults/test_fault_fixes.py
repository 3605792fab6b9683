"""The faults found by the fault tests, each pinned by a small test without DDS (docs/faults.md).

- resim compared EpisodeResult.misses (shots that missed + shots pressed while cooling, as the arena
  writes it) with the core's misses alone: an episode with a FIRE during cooldown "diverged";
- the learner's sequence tracking believed any sequence number: one batch with a huge `seq` made every
  later batch of that arena a "duplicate"; and a restarted arena whose seq-0 batch the learner missed
  had all its batches dropped as duplicates until its sequence caught up with the old run's;
- overlong arena names (megabytes) were kept as keys of the learner's per-arena tables;
- `first_episode: -1`: the arena's first episode id from the wall clock (new ids after a restart).
"""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from uav_duel_learner.config import LearnerConfig
from uav_duel_learner.node_core import (
    MAX_ARENA_NAME,
    MAX_SEQ_JUMP,
    NodeSettings,
    OffPolicyLearner,
    SeqTracker,
)
from uav_duel_msgs.msg import ArenaState, EpisodeResult
from uav_duel_sim import arena_node, convert
from uav_duel_sim.arena_node import EPISODE_IDS, wall_clock_episode_id
from uav_duel_sim.bag.resim import EpisodeRecord, check_episode
from uav_duel_sim.core.arena import BatchArena
from uav_duel_sim.core.params import Action, ArenaParams

A, OBS = 6, 14


def test_resim_counts_shots_pressed_while_cooling_as_misses_like_the_arena() -> None:
    p = ArenaParams(t_max=6)
    core = BatchArena(p, n_envs=1, seed=3)
    core.reset()
    rec = EpisodeRecord("/", 0)

    def state_msg(step: int) -> ArenaState:
        st = core.state
        msg = convert.make_state_msgs(
            p.names, p.n_red, p.t_max, 0, step, convert.sim_time(step, p.dt),
            st.pos[0], st.yaw[0], st.speed[0], st.cooldown[0], st.returns[0], st.hits[0], st.times_hit[0],
        )  # fmt: skip
        return deserialize_message(serialize_message(msg), ArenaState)  # float32 fields as a bag has them

    for step in range(p.t_max):
        rec.states[step] = state_msg(step)
        actions = np.zeros(p.n_agents, np.int64)
        if step < 2:
            actions[0] = Action.FIRE  # a shot, then FIRE again during the cooldown
        rec.actions[step] = actions
        core.step(actions[None])
    rec.states[p.t_max] = state_msg(p.t_max)
    st = core.state
    assert st.cooldown_fires[0, 0] == 1, "the case is not exercised"
    z = np.zeros(p.n_agents)
    rec.result = convert.episode_result_to_msg(
        "/arena", 0, p.t_max, p.names, p.n_red, st.returns[0], st.hits[0],
        st.misses[0] + st.cooldown_fires[0],  # what the arena node publishes
        st.times_hit[0], z, int(core.winner()[0]),
    )  # fmt: skip
    rec.result = deserialize_message(serialize_message(rec.result), EpisodeResult)
    check = check_episode(rec, p)
    assert check.status == "ok", check


def test_an_implausible_sequence_jump_is_refused_and_changes_nothing() -> None:
    t = SeqTracker()
    assert t.check("a", 0, 10) == ("new", 0)
    assert t.check("a", 1 + MAX_SEQ_JUMP + 1, 10) == ("implausible", 0)
    assert t.check("a", 1, 10) == ("ok", 0)  # the real arena's batches still come through
    assert t.check("a", 2 + MAX_SEQ_JUMP, 11) == ("ok", MAX_SEQ_JUMP)  # a gap this big is still believed


def test_a_restart_is_seen_from_new_episode_ids_when_its_first_batches_were_missed() -> None:
    t = SeqTracker()
    for seq in range(50):
        t.check("a", seq, 1000 + seq)
    # The arena restarted with first_episode -1 (ids from the wall clock); batches 0..2 never arrived.
    assert t.check("a", 3, 90_000) == ("restart", 3)  # the three missed ones count as lost
    assert t.check("a", 4, 90_001) == ("ok", 0)
    assert t.check("a", 2, 1049) == ("duplicate", 0)  # an old batch again (a replay): still a duplicate
    # Without episode ids (or with first_episode 0: ids restart low) the old rule stands.
    assert t.check("a", 3, 5) == ("duplicate", 0)


def small_learner() -> OffPolicyLearner:
    cfg = LearnerConfig.for_algorithm(
        "maddpg",
        {"batch_size": 8, "buffer_size": 100, "warmup_steps": 50, "actor_hidden": [8], "critic_hidden": [8]},
    )
    return OffPolicyLearner(cfg, 3, 3, OBS, 6, NodeSettings(), seed=0)


def batch(arena: str, seq: int, episode: int, steps: int = 5) -> convert.TransitionArrays:
    rng = np.random.default_rng(seq)
    return convert.TransitionArrays(
        arena=arena, seq=seq, episode=episode, first_step=0,
        obs=rng.normal(size=(steps, A, OBS)).astype(np.float32), actions=rng.integers(0, 6, (steps, A)),
        rewards=np.zeros((steps, A), np.float32), next_obs=rng.normal(size=(steps, A, OBS)).astype(np.float32),
        terminated=np.zeros(steps, bool), truncated=np.zeros(steps, bool),
        policy_versions=np.zeros((steps, A), np.uint32), defaulted=np.zeros((steps, A), bool),
    )  # fmt: skip


def test_the_learner_ingests_a_restarted_arena_whose_first_batch_it_missed() -> None:
    core = small_learner()
    for seq in range(4):
        assert core.ingest(batch("/a/arena", seq, 100 + seq)).status == "ok"
    forged = core.ingest(batch("/a/arena", 10**12, 0))
    assert forged.status == "rejected" and "ahead" in forged.reason
    for seq in (2, 3, 4):  # the restarted run, seq 0 and 1 missed
        assert core.ingest(batch("/a/arena", seq, 7_000_000 + seq)).status == "ok"
    c = core.counters
    assert c["batches_accepted"] == 7 and c["arena_restarts"] == 1 and c["batches_lost"] == 2
    assert c["batches_duplicate"] == 0 and c["batches_rejected"] == 1 and len(core.buffer) == 35


def test_overlong_arena_names_are_refused_and_not_kept() -> None:
    core = small_learner()
    name = "/x" * (MAX_ARENA_NAME + 1)
    res = core.ingest(batch(name, 0, 0))
    assert res.status == "rejected" and "characters" in res.reason
    assert not core.add_episode_result(name, 0, 5, True)
    assert core.counters["episode_results_rejected"] == 1 and core.counters["batches_rejected"] == 1
    assert name not in core.seq.next_seq and not core._seen_results
    core.reject_batch("/y" * 10**6, 0, "z" * 10**6)  # a malformed batch with a huge name and reason
    assert len(core.last_rejection) <= 500 and len(core.seq.next_seq) == 0


def test_first_episode_from_the_wall_clock_is_a_uint32_that_rises_with_time(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # The clock is the test's: a sleep between two real readings proves nothing on a machine whose wall
    # clock may step (NTP), and a real reading cannot be put at the wrap-around.
    now_ns = [1_765_000_000_123_456_789]
    monkeypatch.setattr(arena_node.time, "time_ns", lambda: now_ns[0])
    a = wall_clock_episode_id()
    assert a == (now_ns[0] // 1_000_000) % EPISODE_IDS
    now_ns[0] += 10_000_000  # 10 ms later
    assert (wall_clock_episode_id() - a) % EPISODE_IDS == 10  # milliseconds
    now_ns[0] = EPISODE_IDS * 1_000_000 - 1  # the last millisecond before the 49.7-day wrap-around
    assert wall_clock_episode_id() == EPISODE_IDS - 1
    now_ns[0] += 1
    assert wall_clock_episode_id() == 0  # still a uint32
    monkeypatch.undo()
    assert 0 <= wall_clock_episode_id() < EPISODE_IDS  # the real clock's reading too
