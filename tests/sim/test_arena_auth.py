"""The arena node's keys as one object (uav_duel_sim/arena_auth.py), without ROS: what it checks and tags, and
that each tag is what the receiving side (uav_duel_sim.auth) accepts. Through real nodes:
tests/faults/test_fault_auth*.py and test_fault_replay_restart.py."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from uav_duel_msgs.msg import ActionBatch, EpisodeResult, TrainingStatus
from uav_duel_sim import auth
from uav_duel_sim.arena_auth import ArenaAuth

NS, UAVS = "/arena1", ["adv1", "agt1"]


def _rings(d: Path, arena_links: list[str] | None = None) -> dict[str, auth.Keyring]:
    """The swarm runner's key set for a 1v1 arena: the arena every link's key, each agent its own two."""
    links = [f(NS, u) for f in (auth.action_label, auth.state_label) for u in UAVS]
    needs = {
        "arena": auth.KeyNeeds([*(links if arena_links is None else arena_links), auth.feed_label(NS)],
                               verify=True),
        **{u: auth.KeyNeeds([auth.action_label(NS, u), auth.state_label(NS, u)]) for u in UAVS},
        "learner": auth.KeyNeeds([auth.feed_label(NS)], sign=True),
    }  # fmt: skip
    return {n: auth.load_keyring(p) for n, p in auth.make_run_keys(d, needs).items()}  # type: ignore[misc]


def test_without_a_keyring_nothing_is_checked_or_tagged() -> None:
    a = ArenaAuth(None, NS, UAVS, [False, False], "/learner")
    assert not a.on and not a.tags_states and a.status_ring is None and a.describe() == "auth OFF"
    assert a.feed_tag(EpisodeResult(episode=1)) is None


def test_a_keyring_without_an_agent_flown_uavs_action_key_is_refused(tmp_path: Path) -> None:
    ring = _rings(tmp_path / "k", arena_links=[auth.action_label(NS, "adv1")])["arena"]
    with pytest.raises(auth.KeyringError, match="no action key for agt1"):
        ArenaAuth(ring, NS, UAVS, [False, False], "/learner")
    ArenaAuth(ring, NS, UAVS, [False, True], "/learner")  # agt1 flown by the arena's own pilot: no key needed


def test_actions_are_checked_against_each_uavs_own_key(tmp_path: Path) -> None:
    rings = _rings(tmp_path / "k")
    a = ArenaAuth(rings["arena"], NS, UAVS, [False, False], "/learner")
    assert a.on and a.describe().startswith("actions authenticated")
    key = rings["adv1"].hmac_key(auth.action_label(NS, "adv1"))
    good = auth.tag(key, auth.action_payload(a.run_id, auth.action_label(NS, "adv1"), 3, 7, 5, 12))
    assert a.action_problem(0, False, 3, 7, 5, 12, None, good) == ""
    assert a.action_problem(0, False, 3, 8, 5, 12, None, good) == "bad_tag"  # another step
    assert a.action_problem(1, False, 3, 7, 5, 12, None, good) == "bad_tag"  # as agt1's
    assert a.action_problem(0, False, 3, 7, 5, 12, None, b"") == "untagged"
    m = ActionBatch(env_ids=np.arange(2, dtype=np.uint32), actions=np.array([1, 2], np.uint8),
                    log_probs=np.zeros(2, np.float32))  # fmt: skip
    payload = auth.action_batch_payload(a.run_id, auth.action_label(NS, "adv1"), 3, 7, 12,
                                        m.env_ids.tobytes(), m.actions.tobytes(), m.log_probs.tobytes())  # fmt: skip
    tag = auth.tag(key, payload)
    assert a.action_problem(0, True, 3, 7, None, 12, m, tag) == ""
    m.actions = np.array([1, 3], np.uint8)  # another arena's action changed: refused
    assert a.action_problem(0, True, 3, 7, None, 12, m, tag) == "bad_tag"


def test_state_and_feed_tags_carry_one_incarnation_and_a_rising_counter(tmp_path: Path) -> None:
    rings = _rings(tmp_path / "k")
    a = ArenaAuth(rings["arena"], NS, UAVS, [False, False], "/learner")
    state, cool = np.zeros((2, 4)), np.zeros(2, np.int64)
    tags = a.state_tags(False, 3, 7, 100, 0, state, cool)
    label = auth.state_label(NS, "agt1")
    mac = auth.Gmac(rings["agt1"].hmac_key(label), a.run_id, label)
    got = auth.check_state_tag(mac, 1, tags, False, 3, 7, 100, 0, state, cool)
    assert got == (a.incarnation, 1)  # agt1 checks its own tag with its own key
    msg = EpisodeResult(episode=3)
    msg.auth = a.feed_tag(msg)
    learner = rings["learner"]
    fresh = auth.check_feed_tag(
        auth.Gmac(learner.hmac_key(auth.feed_label(NS)), learner.run_id, auth.feed_label(NS)), msg
    )
    assert fresh == (a.incarnation, 2)  # one counter over states and feed
    # The counter is the GMAC nonce: states and feed interleaved as the arena sends them, each its own
    heads, sent = {got, fresh}, 2
    for step in range(8, 60):
        heads.add(auth.read_fresh_head(a.state_tags(False, 3, step, 100, 0, state, cool), "state", 16))
        sent += 1
        if step % 10 == 0:
            heads.add(auth.read_fresh_head(bytes(a.feed_tag(msg)), "feed", 16))
            sent += 1
    assert heads == {(a.incarnation, c) for c in range(1, sent + 1)}
    assert ArenaAuth(rings["arena"], NS, UAVS, [False, False], "/learner").incarnation != a.incarnation


def test_the_learners_status_must_be_signed_and_newer(tmp_path: Path) -> None:
    rings = _rings(tmp_path / "k")
    a = ArenaAuth(rings["arena"], NS, UAVS, [False, False], "/learner")
    label = auth.training_status_label("/learner")

    def status(seq: int, signer: auth.Keyring = rings["learner"]) -> TrainingStatus:
        msg = TrainingStatus(sequence=seq)
        msg.signature = signer.sign(auth.training_status_payload(signer.run_id, label, msg))
        return msg

    assert a.status_problem(TrainingStatus(sequence=1))[0] == "unsigned"
    other = _rings(tmp_path / "other")["learner"]  # another run's learner
    assert a.status_problem(status(1, other))[0] == "bad_signature"
    assert a.status_problem(status(2)) is None
    assert a.status_problem(status(2))[0] == auth.REPLAYED
    assert a.status_problem(status(3)) is None
