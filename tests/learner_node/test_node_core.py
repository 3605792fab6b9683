"""The learner node's rules without ROS: sequence gaps, staleness, the update ratio, versions, resume."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from uav_duel_learner.config import LearnerConfig
from uav_duel_learner.node_core import (
    NodeSettings,
    OffPolicyLearner,
    SeqTracker,
    latest_checkpoint,
    load_checkpoint,
    read_versions_file,
    save_checkpoint,
    write_versions_file,
)
from uav_duel_sim.convert import TransitionArrays

N_RED, N_BLUE, OBS = 3, 3, 14
A = N_RED + N_BLUE


def small_cfg(**kw: object) -> LearnerConfig:
    base = {"batch_size": 16, "buffer_size": 1000, "warmup_steps": 40, "updates_per_step": 0.5,
            "actor_hidden": [16], "critic_hidden": [16], "attention_dim": 8, "attention_head_hidden": [16]}  # fmt: skip
    base.update(kw)
    return LearnerConfig.for_algorithm("maddpg", base)


def batch(
    seq: int, steps: int = 10, version: int = 0, arena: str = "/arena1/arena", seed: int = 0
) -> TransitionArrays:
    rng = np.random.default_rng(seed + seq)
    return TransitionArrays(
        arena=arena, seq=seq, episode=0, first_step=seq * steps,
        obs=rng.normal(size=(steps, A, OBS)).astype(np.float32),
        actions=rng.integers(0, 6, size=(steps, A)),
        rewards=rng.normal(size=(steps, A)).astype(np.float32),
        next_obs=rng.normal(size=(steps, A, OBS)).astype(np.float32),
        terminated=np.zeros(steps, bool), truncated=np.zeros(steps, bool),
        policy_versions=np.full((steps, A), version, np.uint32), defaulted=np.zeros((steps, A), bool),
    )  # fmt: skip


def learner(cfg: LearnerConfig | None = None, **settings: int) -> OffPolicyLearner:
    return OffPolicyLearner(cfg or small_cfg(), N_RED, N_BLUE, OBS, 6, NodeSettings(**settings), seed=1)


def test_seq_tracker_counts_gaps_drops_duplicates_and_sees_restarts() -> None:
    t = SeqTracker()
    assert t.check("a", 5) == ("new", 0)  # a learner that starts mid-run does not count what came before
    assert t.check("a", 6) == ("ok", 0)
    assert t.check("a", 9) == ("ok", 2)  # 7 and 8 lost
    assert t.check("a", 8) == ("duplicate", 0)
    assert t.check("b", 0) == ("new", 0)  # arenas are tracked apart
    assert t.check("a", 0) == ("restart", 0)
    assert t.check("a", 1) == ("ok", 0)


def test_ingest_counts_and_stores_the_joint_view() -> None:
    core = learner()
    for seq in (0, 1, 3, 3):
        core.ingest(batch(seq))
    c = core.counters
    assert c["batches_received"] == 4 and c["batches_accepted"] == 3
    assert c["batches_lost"] == 1 and c["batches_duplicate"] == 1
    assert len(core.buffer) == 30 and core.env_steps == 30
    np.testing.assert_array_equal(core.buffer.obs[20:30], batch(3).obs)  # all UAVs, red and blue


def test_wrong_shape_is_rejected_with_a_reason() -> None:
    core = learner()
    t = batch(0)
    t.obs = t.obs[:, :, :10]
    res = core.ingest(t)
    assert res.status == "rejected" and "shape" in res.reason
    assert core.counters["batches_rejected"] == 1 and len(core.buffer) == 0


def test_update_credit_follows_the_ratio_after_warmup_and_never_runs_ahead() -> None:
    core = learner(small_cfg(updates_per_step=0.5, warmup_steps=40))
    for seq in range(3):  # 30 transitions: still warming up, no credit
        core.ingest(batch(seq))
    assert not core.update_ready() and core.credit.value == 0
    core.ingest(batch(3))  # 40 stored: warm-up over, these 10 earn 5 updates
    assert core.credit.value == pytest.approx(5.0)
    done = 0
    while core.update_ready():
        core.update_once()
        done += 1
    assert done == 5 and core.algo.updates == 5
    core.ingest(batch(4, steps=3))  # 1.5 credits: one update now, half a credit kept
    assert core.update_ready()
    core.update_once()
    assert not core.update_ready() and core.credit.value == pytest.approx(0.5)


def test_backlog_beyond_the_limit_is_written_off_and_counted() -> None:
    core = learner(small_cfg(updates_per_step=1.0, warmup_steps=0, batch_size=10), max_update_backlog=25)
    for seq in range(4):
        core.ingest(batch(seq))  # 40 credits earned, never spent
    assert core.credit.value == pytest.approx(25.0)
    assert core.counters["updates_skipped"] == 15 and core.counters["update_backlog"] == 25


def test_stale_transitions_are_dropped_only_with_a_lag_limit_and_version_0_never() -> None:
    core = learner(max_policy_lag=2)
    core.mark_published(10)
    core.ingest(batch(0, version=7))  # 3 versions behind: stale
    core.ingest(batch(1, version=8))  # 2 behind: kept
    core.ingest(batch(2, version=0))  # a scripted pilot: not a learned policy, kept
    assert core.counters["transitions_stale"] == 10 and len(core.buffer) == 20
    keep_all = learner(max_policy_lag=0)
    keep_all.mark_published(10)
    keep_all.ingest(batch(0, version=1))
    assert keep_all.counters["transitions_stale"] == 0 and len(keep_all.buffer) == 10


def test_next_version_jumps_above_versions_the_agents_fly() -> None:
    core = learner()
    core.mark_published(3)
    assert core.next_version() == 4
    core.ingest(batch(0, version=41))  # agents still fly weights of an earlier learner run
    assert core.counters["transitions_future_version"] == 10
    assert core.next_version() == 42
    core.ingest(batch(1, version=2**31 + 5))  # absurd (forged) versions are not honoured
    assert core.next_version() == 42


def test_episode_results_are_deduplicated_and_drive_the_schedule() -> None:
    core = learner(small_cfg(), max_episodes=2)
    assert core.add_episode_result("a", 0, 100, True)
    assert not core.add_episode_result("a", 0, 100, True)
    assert core.add_episode_result("b", 0, 100, False)
    for won in core.pop_episode_results():
        core.end_episode(won)
    assert core.algo.episodes == 2 and core.algo.schedule.win_rate == 0.5
    assert core.counters["episode_results_duplicate"] == 1 and core.finished()


def test_versions_file_round_trip_and_damage(tmp_path: Path) -> None:
    assert read_versions_file(tmp_path) == (0, 0)
    write_versions_file(tmp_path, 17, 4)
    assert read_versions_file(tmp_path) == (17, 4)
    (tmp_path / "versions.json").write_text('{"version": -1, "exploration_sequence": 0}')
    with pytest.raises(ValueError, match="version"):
        read_versions_file(tmp_path)


def test_checkpoint_resume_restores_networks_counters_and_versions(tmp_path: Path) -> None:
    core = learner(small_cfg(updates_per_step=1.0, warmup_steps=0))
    for seq in range(3):
        core.ingest(batch(seq))
    for _ in range(7):
        core.update_once()
    core.mark_published(9)
    core.mark_exploration(4, 1.0)
    path = save_checkpoint(tmp_path, core, include_buffer=True)
    assert latest_checkpoint(tmp_path) == path

    again = learner(small_cfg(updates_per_step=1.0, warmup_steps=0))
    load_checkpoint(path, again)
    assert again.algo.updates == 7 and again.version == 9 and again.next_version() == 10
    assert again.exploration_sequence == 4 and again.env_steps == 30
    assert again.credit.value == pytest.approx(core.credit.value)
    for a, b in zip(core.actor_tensors(), again.actor_tensors(), strict=True):
        for k in a:
            np.testing.assert_array_equal(a[k], b[k])
    np.testing.assert_array_equal(again.buffer.state_arrays()["obs"], core.buffer.state_arrays()["obs"])
    # Continuing both gives the same update (same batch sampling RNG, same Gumbel noise, same Adam state).
    # The losses are computed before the optimiser step, so they cannot see the Adam moments: compare what
    # the step wrote, every network, target, optimiser state and generator, bit for bit, after two more
    # updates (the second one's losses come from weights the first one's Adam step moved).
    for _ in range(2):
        sa, sb = core.update_once(), again.update_once()
        assert sa == sb
    ta, tb = core.algo.state_tensors(), again.algo.state_tensors()
    assert ta.keys() == tb.keys() and any("opt" in k for k in ta)
    differ = [k for k in ta if not torch.equal(ta[k], tb[k])]
    assert differ == []


def test_a_restarted_learner_refuses_the_feed_it_took_before_its_checkpoint(tmp_path: Path) -> None:
    """The feed's freshness floors are in the checkpoint: a recording of the feed replayed at a learner resumed
    from it is refused, what the arena sends next is taken (issue 22, item 2)."""
    from uav_duel_sim import auth

    core, inc = learner(), auth.new_incarnation()
    link = "/arena1/ TransitionBatch"
    for counter in (1, 3, 7):
        core.check_feed_fresh(link, inc, counter)
    core.check_feed_fresh("/arena1/ EpisodeResult", inc, 5)  # another type: its own floor
    path = save_checkpoint(tmp_path, core)
    again = learner()
    load_checkpoint(path, again)
    for counter in (1, 3, 7):  # the whole recorded feed, replayed
        with pytest.raises(auth.AuthError, match="replayed"):
            again.check_feed_fresh(link, inc, counter)
    with pytest.raises(auth.AuthError, match="replayed"):
        again.check_feed_fresh(link, inc - 1, 100)  # an earlier arena incarnation's
    again.check_feed_fresh(link, inc, 8)  # the live feed goes on
    again.check_feed_fresh("/arena1/ EpisodeResult", inc, 6)
    fresh = learner()  # without the checkpoint the replay would be taken: the floors are what refuses it
    fresh.check_feed_fresh(link, inc, 1)


def test_a_result_replayed_at_a_restarted_learner_does_not_count_again(tmp_path: Path) -> None:
    """The results' de-duplication is in the checkpoint, so it holds with auth off too (no feed key, no
    freshness floor): a result taken before the checkpoint, replayed at the resumed learner, is a duplicate
    (issue 22); a checkpoint written before it was kept still loads."""
    core = learner()
    for episode in (0, 1):
        assert core.add_episode_result("/arena1/arena", episode, 100, True)
    assert core.add_episode_result("/arena2/arena", 0, 100, False)
    path = save_checkpoint(tmp_path, core)
    again = learner()
    load_checkpoint(path, again)
    for arena, episode in (("/arena1/arena", 0), ("/arena1/arena", 1), ("/arena2/arena", 0)):
        assert not again.add_episode_result(arena, episode, 100, True)  # the recorded results, replayed
    assert again.counters["episode_results_duplicate"] == 3 and not list(again.pop_episode_results())
    assert again.add_episode_result("/arena1/arena", 2, 100, True)  # the arena's next episode counts
    assert learner().add_episode_result("/arena1/arena", 0, 100, True)  # without the checkpoint: taken

    old = core.node_state()
    del old["seen_results"]
    before = learner()
    before.load_node_state(old)
    assert before.add_episode_result("/arena1/arena", 0, 100, True)
    for bad in ([["/arena1/arena", -1]], [["x" * 257, 0]], [["/a", 0]] * 4097, {"/a": 0}):
        with pytest.raises(ValueError, match="seen_results"):
            learner().load_node_state({**old, "seen_results": bad})


def test_a_batch_replayed_at_a_restarted_learner_is_a_duplicate(tmp_path: Path) -> None:
    """The sequence tracking is in the checkpoint too: with auth off (no freshness floor) a batch taken before
    the checkpoint, replayed at the resumed learner, is a duplicate; the arena's next batch is taken; a
    checkpoint written before it was kept still loads (tracking starts afresh). (Sequence 0 again reads as an
    arena restart, keys or not; with keys the freshness floors refuse a replayed one.)"""
    core = learner()
    for seq in (0, 1, 2, 3):
        core.ingest(batch(seq))
    path = save_checkpoint(tmp_path, core)
    again = learner()
    load_checkpoint(path, again)
    for seq in (1, 2, 3):  # the recorded feed, replayed
        assert again.ingest(batch(seq)).status == "duplicate"
    # what the arena sends next is taken; batches sent while the learner was down are not counted as lost
    assert again.ingest(batch(9)).status == "ok" and again.counters["batches_duplicate"] == 3
    assert again.counters["batches_lost"] == 0
    assert again.ingest(batch(11)).status == "ok" and again.counters["batches_lost"] == 1  # then gaps count
    old = core.node_state()
    del old["sequences"]
    before = learner()
    before.load_node_state(old)
    assert before.ingest(batch(1)).status == "ok"  # (a new arena to it)
    for bad in ({"next_seq": {"/a": -1}, "last_episode": {}}, {"next_seq": {"x" * 257: 0}, "last_episode": {}},
                {"next_seq": {}}, [1]):  # fmt: skip
        with pytest.raises(ValueError, match="sequences"):
            learner().load_node_state({**old, "sequences": bad})


def test_checkpoint_of_another_config_is_refused_naming_the_fields(tmp_path: Path) -> None:
    path = save_checkpoint(tmp_path, learner())
    other = learner(small_cfg(gamma=0.9))
    with pytest.raises(ValueError, match="gamma"):
        load_checkpoint(path, other)


def test_a_rejected_batch_is_not_counted_as_lost() -> None:
    core = learner()
    core.ingest(batch(0))
    core.reject_batch("/arena1/arena", 1, "NaN in rewards")
    core.ingest(batch(2))
    c = core.counters
    assert c["batches_rejected"] == 1 and c["batches_lost"] == 0 and c["batches_received"] == 3
    assert core.last_rejection == "NaN in rewards"


def test_meta_on_runs_reptile_every_k_meta_episodes_and_moves_tau_exp() -> None:
    cfg = LearnerConfig.for_algorithm(
        "meta-maddpg",
        {"batch_size": 16, "buffer_size": 1000, "warmup_steps": 0, "actor_hidden": [16], "critic_hidden": [16],
         "k_meta": 2, "meta_inner_steps": 2, "meta_recent_episodes": 2},
    )  # fmt: skip
    core = learner(cfg)
    core.ingest(batch(0))
    seq0 = core.next_exploration()[0]
    core.mark_exploration(*core.next_exploration())
    before = core.actor_tensors()[0]["fc0.weight"].copy()
    ran = []
    for ep, won in enumerate([True, True, False, True]):
        core.add_episode_result("a", ep, 10, won)
        for w in core.pop_episode_results():
            ran.append(core.end_episode(w))
    assert ran == [False, True, False, True] and core.algo.meta_updates == 2
    assert not np.array_equal(before, core.actor_tensors()[0]["fc0.weight"])  # Reptile moved the actors
    assert core.exploration_due()  # the win rate moved tau_exp (Eq. 25): a new temperature is due
    assert core.next_exploration()[0] == seq0 + 1


def test_the_node_follows_the_headless_trainers_update_schedule() -> None:
    """The same transitions in the same chunks give the node and train.Trainer the same number of updates
    (warm-up, the batch-size floor and fractional credit included): one schedule, two drivers."""
    from uav_duel_learner.config import TrainConfig
    from uav_duel_learner.train import Trainer

    lc = {"batch_size": 32, "buffer_size": 2000, "warmup_steps": 50, "updates_per_step": 0.3,
          "actor_hidden": [8], "critic_hidden": [8]}  # fmt: skip
    n_envs = 3
    tc = TrainConfig.from_dict({"algo": "maddpg", "n_envs": n_envs, "episodes": n_envs, "tensorboard": False,
                                "learner": lc, "arena": {"t_max": 40}})  # fmt: skip
    trainer = Trainer(tc)
    trainer.run_block()
    core = learner(LearnerConfig.for_algorithm("maddpg", lc))
    for step in range(40):  # one batch per arena step of the n_envs arenas, as the trainer stores them
        core.ingest(batch(step, steps=n_envs))
        while core.update_ready():
            core.update_once()
    assert trainer.algo.updates > 0
    assert core.algo.updates == trainer.algo.updates
    assert core.credit.value == pytest.approx(trainer.credit.value)
