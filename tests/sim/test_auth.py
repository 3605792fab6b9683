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
