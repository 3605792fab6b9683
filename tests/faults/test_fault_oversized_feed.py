"""Issue 22: a forged feed message just over the learner's `max_feed_bytes` is refused before any other check.

A keyed learner (this run's feed key of /ov1) is started with `max_feed_bytes` at the size of the larger of a
real TransitionBatch and a real RolloutBatch, both tagged by the test with the arena's feed key. The test
publishes a forged copy of each, its arrays one byte over the cap (the real tag, a padded `auth`), then the
two real ones: the forgeries are counted ``oversized`` (without the size check they would reach the tag check
and be counted ``bad_tag``), the real ones are taken whole, and nothing else is refused.
"""

from __future__ import annotations

import array
import copy
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fault_support import NAMES, START_TIMEOUT, Watch, start_learner, write_config

from support.ros_procs import RosProcesses, ros_context
from uav_duel_msgs.msg import RolloutBatch, TransitionBatch
from uav_duel_sim import auth, convert, ros_topics
from uav_duel_sim.core.observation import observation_index

pytestmark = pytest.mark.ros

NS, STEPS = "/ov1", 10


def _real_feed(ring: auth.Keyring, inc: int) -> tuple[TransitionBatch, RolloutBatch]:
    """A TransitionBatch and a RolloutBatch (two arenas) of /ov1's arena, tagged as the arena tags them."""
    rng = np.random.default_rng(3)
    a, obs_dim = len(NAMES), int(observation_index(3, 3).shape[1])
    t = convert.transitions_to_msg(
        convert.TransitionArrays(
            arena=f"{NS}/arena", seq=0, episode=0, first_step=0,
            obs=rng.normal(size=(STEPS, a, obs_dim)).astype(np.float32),
            actions=rng.integers(0, 6, size=(STEPS, a)),
            rewards=rng.normal(size=(STEPS, a)).astype(np.float32),
            next_obs=rng.normal(size=(STEPS, a, obs_dim)).astype(np.float32),
            terminated=np.zeros(STEPS, bool), truncated=np.zeros(STEPS, bool),
            policy_versions=np.zeros((STEPS, a), np.uint32), defaulted=np.zeros((STEPS, a), bool),
        )
    )  # fmt: skip
    n = 2
    r = convert.rollout_to_msg(
        convert.RolloutArrays(
            arena=f"{NS}/arena", seq=1, episode=0, first_step=STEPS, n_red=3, env_ids=np.arange(n),
            states=rng.uniform(-1.0, 1.0, size=(STEPS + 1, n, a, 4)).astype(np.float32),
            cooldowns=np.zeros((STEPS + 1, n, a), np.int64),
            actions=rng.integers(0, 6, size=(STEPS, n, a)),
            rewards=rng.normal(size=(STEPS, n, a)).astype(np.float32),
            log_probs=np.full((STEPS, n, 3), -1.0, np.float32),
            policy_versions=np.zeros((STEPS, a), np.uint32), defaulted=np.zeros((STEPS, a), bool),
            terminated=np.zeros(STEPS, bool), truncated=np.zeros(STEPS, bool),
        )
    )  # fmt: skip
    mac = auth.Gmac(ring.hmac_key(auth.feed_label(NS)), ring.run_id, auth.feed_label(NS))
    for counter, m in enumerate((t, r), start=1):
        m.auth = array.array("B", auth.feed_tag(mac, m, inc, counter))
    return t, r


def _over(m: TransitionBatch | RolloutBatch, limit: int) -> TransitionBatch | RolloutBatch:
    """A forged copy of a real message, its arrays one byte over `limit` (the real tag, padded)."""
    forged = copy.deepcopy(m)
    forged.auth = array.array("B", bytes(m.auth) + bytes(limit + 1 - auth.message_bytes(m)))
    assert auth.message_bytes(forged) == limit + 1
    return forged


def test_a_forged_feed_message_over_max_feed_bytes_is_refused_as_oversized(
    ros: RosProcesses, tmp_path: Path
) -> None:
    rings = auth.make_run_keys(
        tmp_path / "keys",
        {"arena": auth.arena_key_needs(NS, NAMES), "learner": auth.learner_key_needs([NS])},
    )
    arena_ring = auth.load_keyring(rings["arena"])
    assert arena_ring is not None
    real = _real_feed(arena_ring, auth.new_incarnation())
    limit = max(auth.message_bytes(m) for m in real)  # each real one at or under the cap
    st = ros_topics.learner_node_status_topic()
    with ros_context(ros.domain_id) as ctx:
        w = Watch(ctx)
        w.watch_status(st)
        pubs = {
            TransitionBatch: w.publisher(
                TransitionBatch, f"{NS}/{ros_topics.TRANSITIONS_TOPIC}", ros_topics.TRANSITIONS_QOS
            ),
            RolloutBatch: w.publisher(
                RolloutBatch, f"{NS}/{ros_topics.ROLLOUT_TOPIC}", ros_topics.ROLLOUT_QOS
            ),
        }
        learner = start_learner(
            ros, write_config(tmp_path / "learner.yaml"), keyring=rings["learner"],
            arena_namespaces=f"['{NS}']", max_feed_bytes=limit,
        )  # fmt: skip
        w.spin_until(lambda: st in w.status, START_TIMEOUT, "the learner", [learner])
        for pub in pubs.values():
            w.wait_matched(pub, 1, 30, "the learner's feed readers", [learner])
        for m in real:  # the forgeries first: a refused message leaves the real ones' floors as they were
            pubs[type(m)].publish(_over(m, limit))
        for m in real:
            pubs[type(m)].publish(m)

        def refused() -> dict[str, int]:
            got = w.counters(st)
            return {
                r: got.get(f"batches_rejected_{r}", 0) for r in (*auth.REASONS, "wrong_arena", "oversized")
            }

        w.spin_until(
            lambda: sum(refused().values()) == 2 and w.counters(st).get("batches_accepted") == 2,
            30, "two forgeries refused and two real batches taken", [learner],
        )  # fmt: skip
        got, by_reason = w.counters(st), refused()
        assert learner.stop() == 0, learner.output()[-3000:]
        w.close()
    assert by_reason == {**dict.fromkeys(by_reason, 0), "oversized": 2}, got  # and no real message refused
    assert got["batches_rejected"] == got["batches_duplicate"] == got["batches_lost"] == 0, got
    # taken whole: the TransitionBatch's S and the rollout's S * N (two arenas)
    assert got["transitions_accepted"] == STEPS + 2 * STEPS, got
    assert "oversized" in learner.output()
