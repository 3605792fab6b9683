"""Per-run keys, per-link tags and the learner's signatures (uav_duel_sim.auth, pure)."""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

import pytest

from uav_duel_sim import auth

UAVS = ["adv1", "adv2", "agt1"]


def _run_keys(d: Path) -> dict[str, auth.Keyring]:
    needs = {
        "arena1/arena": auth.KeyNeeds([auth.action_label("/arena1", u) for u in UAVS]),
        **{f"arena1/{u}": auth.KeyNeeds([auth.action_label("/arena1", u)], verify=True) for u in UAVS},
        "learner": auth.KeyNeeds(sign=True),
    }
    paths = auth.make_run_keys(d, needs)
    rings = {name: auth.load_keyring(path) for name, path in paths.items()}
    assert all(r is not None for r in rings.values())
    return rings  # type: ignore[return-value]


def test_each_process_gets_only_what_it_needs_owner_only(tmp_path: Path) -> None:
    d = tmp_path / "keys"
    rings = _run_keys(d)
    assert stat.S_IMODE(d.stat().st_mode) == 0o700
    for f in d.iterdir():
        assert stat.S_IMODE(f.stat().st_mode) == 0o600, f
    arena, adv1, learner = rings["arena1/arena"], rings["arena1/adv1"], rings["learner"]
    assert len({r.run_id for r in rings.values()}) == 1  # one run
    assert sorted(arena.hmac_keys) == sorted(auth.action_label("/arena1", u) for u in UAVS)
    assert list(adv1.hmac_keys) == ["action:/arena1/adv1"]
    assert adv1.hmac_keys["action:/arena1/adv1"] == arena.hmac_keys["action:/arena1/adv1"]
    assert adv1.signing_key is None and adv1.verify_key is not None  # the learner's public key only
    assert arena.signing_key is None and arena.verify_key is None
    assert learner.signing_key is not None and not learner.hmac_keys
    # a second run of the same swarm: all new keys
    again = _run_keys(tmp_path / "keys2")
    assert again["arena1/adv1"].run_id != adv1.run_id
    assert again["arena1/adv1"].hmac_keys != adv1.hmac_keys
    assert again["arena1/adv1"].verify_key != adv1.verify_key


def test_keyring_sources_and_refusals(tmp_path: Path) -> None:
    assert auth.load_keyring(None, env={}) is None
    rings = _run_keys(tmp_path / "k")
    path = tmp_path / "k" / auth.keyring_file_name("arena1/adv1")
    assert auth.load_keyring(None, env={auth.KEYRING_ENV: str(path)}) == rings["arena1/adv1"]
    os.chmod(path, 0o640)
    with pytest.raises(auth.KeyringError, match="owner-only"):
        auth.load_keyring(path)
    with pytest.raises(auth.KeyringError, match="No such file"):
        auth.load_keyring(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    for text, match in (
        ("not json", "not JSON"),
        ('{"format": "x"}', "not a uav_duel-keyring/1"),
        (json.dumps({"format": auth.FORMAT, "run_id": "00"}), "run_id: 1 bytes"),
        (json.dumps({"format": auth.FORMAT, "run_id": "00" * 16, "extra": 1}), "unknown fields"),
    ):
        bad.unlink(missing_ok=True)
        bad.write_text(text)
        os.chmod(bad, 0o600)
        with pytest.raises(auth.KeyringError, match=match):
            auth.load_keyring(bad)
    with pytest.raises(auth.KeyringError, match="no key for link"):
        rings["arena1/adv1"].hmac_key("action:/arena1/adv2")


def test_action_tags_bind_run_uav_step_and_content(tmp_path: Path) -> None:
    rings = _run_keys(tmp_path / "k")
    arena, adv1, adv2 = rings["arena1/arena"], rings["arena1/adv1"], rings["arena1/adv2"]
    lab1, lab2 = auth.action_label("/arena1", "adv1"), auth.action_label("/arena1", "adv2")
    run = adv1.run_id

    def payload(label: str = lab1, step: int = 7, action: int = 5, run_id: bytes = run) -> bytes:
        return auth.action_payload(run_id, label, 3, step, action, 12)

    good = auth.tag(adv1.hmac_key(lab1), payload())
    auth.check_tag(arena.hmac_key(lab1), payload(), good)  # the arena verifies adv1's own tag
    refused = {
        "untagged": (payload(), b""),
        "another step (replay)": (payload(step=8), good),
        "another action": (payload(action=4), good),
        "another run": (payload(run_id=bytes(16)), good),
        "adv2 forging adv1": (payload(), auth.tag(adv2.hmac_key(lab2), payload())),
        "adv1's tag as adv2's": (payload(label=lab2), good),
    }
    for what, (p, t) in refused.items():
        key = arena.hmac_key(lab2 if "as adv2" in what else lab1)
        with pytest.raises(auth.AuthError) as e:
            auth.check_tag(key, p, t)
        assert e.value.reason == ("untagged" if what == "untagged" else "bad_tag"), what
    # the batch payload covers each array and their boundaries
    b = auth.action_batch_payload(run, lab1, 3, 7, 12, b"", b"\x01\x02", b"")
    assert b != auth.action_batch_payload(run, lab1, 3, 7, 12, b"", b"\x01", b"\x02")
    assert b != auth.action_batch_payload(run, lab1, 3, 7, 12, b"", b"\x01\x03", b"")


def test_only_the_learner_can_sign(tmp_path: Path) -> None:
    rings = _run_keys(tmp_path / "k")
    learner, adv1 = rings["learner"], rings["arena1/adv1"]
    sig = learner.sign(b"weights")
    assert len(sig) == auth.SIGNATURE_SIZE
    assert adv1.signature_valid(b"weights", sig)
    assert not adv1.signature_valid(b"weights!", sig)
    assert not adv1.signature_valid(b"weights", sig[:-1] + bytes([sig[-1] ^ 1]))
    assert not adv1.signature_valid(b"weights", b"")
    other = _run_keys(tmp_path / "k2")["learner"]  # another run's learner (or a rogue's own key pair)
    assert not adv1.signature_valid(b"weights", other.sign(b"weights"))
    with pytest.raises(auth.KeyringError, match="no signing key"):
        adv1.sign(b"weights")  # an agent holds no private key


def _state_rings(d: Path) -> dict[str, auth.Keyring]:
    """Keys as the swarm runner hands them out (uav_duel_agents.swarm.key_needs): the arena every UAV's state
    key and its feed key, each agent its own state key, the learner the feed key."""
    feed = auth.feed_label("/arena1")
    paths = auth.make_run_keys(
        d,
        {
            "arena": auth.KeyNeeds([*(auth.state_label("/arena1", u) for u in UAVS), feed], verify=True),
            **{u: auth.KeyNeeds([auth.state_label("/arena1", u)]) for u in UAVS},
            "learner": auth.KeyNeeds([feed], sign=True),
        },
    )
    return {name: auth.load_keyring(path) for name, path in paths.items()}  # type: ignore[misc]


INC, CTR = auth.new_incarnation(), 41  # a state's freshness as the arena would tag it


def test_state_tags_one_per_uav_each_checked_with_its_own_key(tmp_path: Path) -> None:
    np = pytest.importorskip("numpy")
    rings = _state_rings(tmp_path / "k")
    arena = rings["arena"]
    labels = [auth.state_label("/arena1", u) for u in UAVS]
    macs: list[auth.Gmac | None] = [auth.Gmac(arena.hmac_key(lb), arena.run_id, lb) for lb in labels]
    macs[2] = None  # agt1 flown by the arena's pilot: no tag (zeros)
    state = np.arange(len(UAVS) * 4, dtype=np.float64).reshape(len(UAVS), 4) + 0.5
    cool = np.array([0, 3, 1])
    tags = auth.state_tags(arena.run_id, macs, False, INC, CTR, 7, 11, 100, 0, state, cool)
    assert len(tags) == auth.FRESH_SIZE + len(UAVS) * auth.GMAC_SIZE
    assert tags[auth.FRESH_SIZE + 2 * auth.GMAC_SIZE :] == bytes(auth.GMAC_SIZE)
    # the same state tagged again under the same counter (what a re-send carries) is the same bytes
    assert auth.state_tags(arena.run_id, macs, False, INC, CTR, 7, 11, 100, 0, state.copy(), cool) == tags
    own = {u: auth.Gmac(rings[u].hmac_key(labels[i]), rings[u].run_id, labels[i]) for i, u in enumerate(UAVS)}
    for i, u in enumerate(UAVS[:2]):
        args = (i, tags, False, 7, 11, 100, 0, state, cool)
        assert auth.check_state_tag(own[u], *args) == (INC, CTR)  # its own tag verifies

    def refused(tags_: bytes, mac: auth.Gmac = own["adv1"], index: int = 0, **change: object) -> str:
        a = {
            "batched": False,
            "episode": 7,
            "step": 11,
            "t_max": 100,
            "phase": 0,
            "state": state,
            "cooldown": cool,
        }
        with pytest.raises(auth.AuthError) as e:
            auth.check_state_tag(mac, index, tags_, **{**a, **change})  # type: ignore[arg-type]
        return e.value.reason

    assert refused(b"") == "untagged"
    assert refused(tags[: auth.FRESH_SIZE + 8]) == "bad_tag"  # too short for a tag
    assert refused(tags, step=12) == "bad_tag"  # a captured state replayed into another step
    assert refused(tags, episode=8) == "bad_tag"
    assert refused(tags, t_max=101) == "bad_tag"
    assert refused(tags, phase=1) == "bad_tag"  # another opponent phase
    assert refused(tags, batched=True) == "bad_tag"  # not an ArenaStateBatch's tag
    # the freshness head is inside the tag (the counter is the nonce, the incarnation picks the key): a
    # recorded state with a raised counter or incarnation does not verify
    for head in (auth.fresh_head(INC, CTR + 1), auth.fresh_head(INC + 1, CTR)):
        assert refused(head + tags[auth.FRESH_SIZE :]) == "bad_tag"
    # each field of the state alone (x, y, yaw, speed of another UAV, a cooldown)
    for col in range(4):
        moved = state.copy()
        moved[1, col] += 1e-9
        assert refused(tags, state=moved) == "bad_tag", col
    assert refused(tags, cooldown=cool + 1) == "bad_tag"
    assert refused(tags, state=state[None], cooldown=cool[None], env_ids=[1]) == "bad_tag"  # env_ids
    # adv1 (holding only its own state key) forges a state for adv2: adv2's slot does not verify
    at = auth.FRESH_SIZE + auth.GMAC_SIZE
    moved = state.copy()
    moved[0, 0] += 100.0
    plain, aad = auth.state_parts(arena.run_id, False, INC, CTR, 7, 11, 100, 0, moved, cool)
    forged = tags[:at] + own["adv1"].tag(INC, CTR, aad, plain) + tags[at + auth.GMAC_SIZE :]
    assert refused(forged, own["adv2"], 1, state=moved) == "bad_tag"
    # another run's keys: the same state does not verify
    other = _state_rings(tmp_path / "k2")["adv1"]
    assert refused(tags, auth.Gmac(other.hmac_key(labels[0]), other.run_id, labels[0])) == "bad_tag"


def test_gmac_keys_are_per_link_run_uav_and_incarnation(tmp_path: Path) -> None:
    """GCM's rule is one (key, nonce) for one message: the key is derived per (link key, run, UAV,
    incarnation) and the nonce is the arena's counter (test_arena_auth: one counter, never reused)."""
    ring = _state_rings(tmp_path / "k")["arena"]
    label = auth.state_label("/arena1", "adv1")
    key = ring.hmac_key(label)
    derived = {
        auth.gmac_key(key, ring.run_id, label, INC),
        auth.gmac_key(key, ring.run_id, label, INC + 1),  # a restarted arena
        auth.gmac_key(key, bytes(16), label, INC),
        auth.gmac_key(key, ring.run_id, auth.state_label("/arena1", "adv2"), INC),
        auth.gmac_key(bytes(32), ring.run_id, label, INC),
    }
    assert len(derived) == 5 and all(len(k) == 32 for k in derived)
    # the nonce is the counter (uint64 LE, zero-padded to 96 bits), under the incarnation's derived key
    from cryptography.hazmat.primitives.ciphers.aead import AESGCM

    mac, gcm = auth.Gmac(key, ring.run_id, label), AESGCM(auth.gmac_key(key, ring.run_id, label, INC))
    for counter in (1, CTR, 1 << 40):
        want = gcm.encrypt(counter.to_bytes(8, "little") + bytes(4), b"plain", b"aad")[-16:]
        assert mac.tag(INC, counter, b"aad", b"plain") == want, counter
    with pytest.raises(auth.KeyringError, match="expected 32"):
        auth.Gmac(b"short", ring.run_id, label)


def _refused(fresh: auth.Freshness, inc: int, counter: int) -> str:
    with pytest.raises(auth.AuthError) as e:
        fresh.check(inc, counter)
    return e.value.reason


def test_state_freshness_refuses_anything_not_newer_than_taken() -> None:
    order = auth.Freshness(repeat_ok=True)  # an agent's: the arena re-sends the state it waits on
    order.check(INC, 300)
    order.check(INC, 300)  # a re-sent state: fine
    order.check(INC, 301)
    assert _refused(order, INC, 300) == "replayed"  # one step back
    assert _refused(order, INC, 299) == "replayed"
    order.check(INC, 301 + 64 * 101)  # 64 episodes of 100 steps later ...
    assert _refused(order, INC, 300) == "replayed"  # ... the first one, > 64 episodes back
    assert _refused(order, INC - 1, 10**9) == "replayed"  # an earlier arena incarnation, however high
    restarted = auth.new_incarnation()  # the arena restarted: a later incarnation, counting from 1
    assert restarted > INC
    order.check(restarted, 1)
    assert _refused(order, INC, 301 + 64 * 101 + 1) == "replayed"  # the earlier incarnation is left for good
    order.check(restarted, 2)
    feed = auth.Freshness()  # the learner's: a feed message is never legitimately sent twice
    feed.check(INC, 5)
    assert _refused(feed, INC, 5) == "replayed"
    feed.check(INC, 9)  # a gap (lost messages) is fine
    # the floor survives a JSON round trip (a learner checkpoint), and a malformed one is refused
    back = auth.Freshness()
    back.load_json(json.loads(json.dumps(feed.to_json())))
    assert back.floor == (INC, 9) and _refused(back, INC, 9) == "replayed"
    for bad in ([1], [1, -1], ["1", 2], [True, 2], {"a": 1}, [0, 1 << 64]):
        with pytest.raises(ValueError, match="incarnation, counter"):
            back.load_json(bad)


def test_incarnations_rise_and_differ() -> None:
    ids = [auth.new_incarnation() for _ in range(20)]
    ms = [i >> 22 for i in ids]  # the wall clock part: a later start's is never smaller
    assert ms == sorted(ms) and ms[0] > 1_767_225_600_000  # (after 2026-01-01)
    assert len(set(ids)) > 1 and all(0 < i < 1 << 64 for i in ids)  # random below the clock


def test_feed_tags_bind_type_run_arena_freshness_and_every_field(tmp_path: Path) -> None:
    from uav_duel_msgs.msg import EpisodeResult, TransitionBatch

    rings = _state_rings(tmp_path / "k")
    arena, learner = rings["arena"], rings["learner"]
    label = auth.feed_label("/arena1")
    msg = TransitionBatch(arena="/arena1/arena", seq=3, episode=2, first_step=0, n_steps=1, n_agents=1)
    msg.obs, msg.rewards, msg.terminated = [0.1, 0.2], [0.30000001], [False]
    msg.auth = auth.feed_tag(auth.Gmac(arena.hmac_key(label), arena.run_id, label), msg, INC, CTR)
    mac = auth.Gmac(learner.hmac_key(label), learner.run_id, label)
    assert auth.check_feed_tag(mac, msg) == (INC, CTR)

    def reason(m: object, lab: str = label) -> str:
        with pytest.raises(auth.AuthError) as e:
            auth.check_feed_tag(auth.Gmac(mac.key, mac.run_id, lab), m)
        return e.value.reason

    fields = msg.get_fields_and_field_types()
    for field, value in (("arena", "/arena2/arena"), ("seq", 4), ("episode", 3), ("first_step", 1),
                         ("terminated", [True]), ("obs", [0.1, 0.25])):  # fmt: skip
        changed = TransitionBatch(**{f: getattr(msg, f) for f in fields})
        setattr(changed, field, value)
        assert reason(changed) == "bad_tag", field
    changed = TransitionBatch(**{f: getattr(msg, f) for f in fields})
    changed.rewards = [0.3]  # float32 on the wire: 0.3 is 0.30000001 there
    assert auth.check_feed_tag(mac, changed)  # what the receiver decodes verifies
    changed.rewards = [0.3001]
    assert reason(changed) == "bad_tag"
    for head in (auth.fresh_head(INC, CTR + 1), auth.fresh_head(INC + 1, CTR)):  # freshness inside the tag
        changed = TransitionBatch(**{f: getattr(msg, f) for f in fields})
        changed.auth = head + bytes(msg.auth)[auth.FRESH_SIZE :]
        assert reason(changed) == "bad_tag"
    assert reason(msg, auth.feed_label("/arena2")) == "bad_tag"  # another arena's link
    assert reason(TransitionBatch()) == "untagged"
    assert reason(EpisodeResult(episode=2, auth=msg.auth)) == "bad_tag"  # a tag of another type


def test_training_status_payload_binds_sequence_and_run(tmp_path: Path) -> None:
    from uav_duel_msgs.msg import TrainingStatus

    rings = _state_rings(tmp_path / "k")
    learner, arena = rings["learner"], rings["arena"]
    label = auth.training_status_label("learner")
    msg = TrainingStatus(sequence=5, update_backlog=3, policy_versions=[2, 2])
    sig = learner.sign(auth.training_status_payload(learner.run_id, label, msg))
    assert arena.signature_valid(auth.training_status_payload(arena.run_id, label, msg), sig)
    msg.sequence = 6
    assert not arena.signature_valid(auth.training_status_payload(arena.run_id, label, msg), sig)
    msg.sequence = 5
    other = auth.training_status_label("learner2")
    assert not arena.signature_valid(auth.training_status_payload(arena.run_id, other, msg), sig)


def test_fail_closed_names_what_a_node_lacks(tmp_path: Path) -> None:
    rings = _state_rings(tmp_path / "k")
    arena_need = auth.arena_key_needs("/arena1", UAVS)
    assert auth.missing_keys(rings["arena"], arena_need) == [auth.action_label("/arena1", u) for u in UAVS]
    assert auth.missing_keys(None, auth.learner_key_needs(["/arena1"])) == ["feed:/arena1/", "signing key"]
    assert auth.missing_keys(rings["learner"], auth.learner_key_needs(["/arena1"])) == []
    assert auth.missing_keys(rings["adv1"], auth.agent_key_needs("/arena1", "adv1")) == [
        auth.action_label("/arena1", "adv1"),
        "verify key",
    ]
    with pytest.raises(auth.KeyringError, match="no keyring"):
        auth.require_keys(None, arena_need, "/arena1/arena")
    with pytest.raises(auth.KeyringError, match="lacks what this node's links need: action:/arena1/adv1"):
        auth.require_keys(rings["arena"], arena_need, "/arena1/arena")
    auth.require_keys(rings["learner"], auth.learner_key_needs(["/arena1/"]), "/learner")  # "/arena1/" alike
    assert auth.insecure_by_env({auth.INSECURE_ENV: "1"})
    assert not auth.insecure_by_env({}) and not auth.insecure_by_env({auth.INSECURE_ENV: "0"})


def test_secret_files_are_read_from_what_was_opened_owner_only_no_link(tmp_path: Path) -> None:
    rings = _run_keys(tmp_path / "k")
    path = tmp_path / "k" / auth.keyring_file_name("arena1/adv1")
    link = tmp_path / "link.json"
    link.symlink_to(path)
    with pytest.raises(auth.KeyringError, match="symbolic link"):
        auth.load_keyring(link)  # a link planted in place of the keyring is not followed
    with pytest.raises(auth.KeyringError, match="not a regular file"):
        auth.read_private_file(tmp_path / "k", "keyring", 100)
    big = tmp_path / "big.json"
    big.write_bytes(b" " * 200)
    big.chmod(0o600)
    with pytest.raises(auth.KeyringError, match="200 bytes, more than 100"):
        auth.read_private_file(big, "keyring", 100)
    if os.geteuid() == 0:  # (as root the test can hand the file to another user)
        os.chown(path, 12345, -1)
        with pytest.raises(auth.KeyringError, match="owned by uid 12345"):
            auth.load_keyring(path)
        os.chown(path, 0, -1)
    assert auth.load_keyring(path) == rings["arena1/adv1"]


def test_a_feed_message_too_large_is_refused_before_it_is_hashed(monkeypatch: pytest.MonkeyPatch) -> None:
    from uav_duel_msgs.msg import TransitionBatch

    msg = TransitionBatch(n_steps=1, n_agents=1)
    msg.obs = [0.0] * 300  # float32: 1,200 bytes
    auth.check_feed_size(msg, limit=1200)
    monkeypatch.setattr(auth, "message_chunks", lambda *_: pytest.fail("hashed before the size check"))
    with pytest.raises(auth.AuthError) as e:
        auth.check_feed_size(msg, limit=1199)
    assert e.value.reason == auth.OVERSIZED


def test_the_size_check_counts_strings_by_their_characters() -> None:
    """A string (a feed message's arena name) and each string[] entry are hashed whole: their characters count
    (a megabyte-long name must not pass as 8 bytes)."""
    from uav_duel_msgs.msg import EpisodeResult

    msg = EpisodeResult(arena="a" * 1000)
    assert auth.message_bytes(msg) == 1000
    msg.names = ["b" * 500, "c"]
    assert auth.message_bytes(msg) == 1000 + 2 * 8 + 501
    auth.check_feed_size(msg, limit=1517)
    with pytest.raises(auth.AuthError, match="oversized"):
        auth.check_feed_size(msg, limit=1516)
