"""Validation and signatures of live weights / exploration updates (uav_duel_agents.weights, pure)."""

from __future__ import annotations

import array
import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from uav_duel_agents.weights import (
    REASONS,
    WeightsRejected,
    exploration_from_msg,
    exploration_payload,
    exploration_to_msg,
    weights_from_msg,
    weights_payload,
    weights_to_msg,
)
from uav_duel_sim import auth

OBS, ACT = 14, 6


def tensors(seed: int = 0, hidden: int = 16) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {
        "fc0.weight": rng.normal(size=(hidden, OBS)).astype(np.float32),
        "fc0.bias": rng.normal(size=(hidden,)).astype(np.float32),
        "fc1.weight": rng.normal(size=(ACT, hidden)).astype(np.float32),
        "fc1.bias": rng.normal(size=(ACT,)).astype(np.float32),
    }


def check(msg, current: int = 0, ring: auth.Keyring | None = None, agent: str = "adv1"):
    return weights_from_msg(msg, agent, OBS, ACT, current_version=current, ring=ring)


def rejected(msg, **kw) -> str:
    with pytest.raises(WeightsRejected) as err:
        check(msg, **kw)
    assert err.value.reason in REASONS and str(err.value).startswith(err.value.reason)
    return err.value.reason


def test_round_trip_gives_back_the_same_tensors_unsigned_and_signed(tmp_path: Path) -> None:
    learner, agent, _ = _rings(tmp_path)
    t = tensors()
    for sender, receiver in ((None, None), (learner, agent)):
        msg = weights_to_msg("adv1", 3, "cm-maddpg", t, ring=sender)
        assert (msg.obs_dim, msg.n_actions, len(msg.data)) == (OBS, ACT, sum(a.size for a in t.values()))
        version, got = check(msg, ring=receiver)
        assert version == 3 and list(got) == list(t)
        for name in t:
            np.testing.assert_array_equal(got[name], t[name])
        assert not np.shares_memory(got["fc0.weight"], np.frombuffer(msg.data, dtype=np.float32))


def test_nan_and_inf_are_rejected() -> None:
    for bad in (math.nan, math.inf):
        t = tensors()
        msg = weights_to_msg("adv1", 1, "maddpg", t)
        msg.data[5] = bad
        assert rejected(msg) == "nan"


def test_wrong_shapes_are_rejected() -> None:
    msg = weights_to_msg("adv1", 1, "maddpg", tensors())
    # declared shapes that do not chain (fc0 maps 14 -> 16, fc1 expects 15 inputs); same total size
    msg.tensors[0].shape = [15, OBS]
    msg.tensors[1].shape = [15]
    msg.tensors[2].shape = [ACT, 16]
    msg.tensors[3].shape = [ACT + 1]
    assert rejected(msg) in ("shape", "size")
    # same sizes, transposed layer: the layers no longer chain
    transposed = weights_to_msg("adv1", 1, "maddpg", tensors())
    transposed.tensors[2].shape = [16, ACT]
    assert rejected(transposed) == "shape"
    # tensor names that are not the actor's
    renamed = weights_to_msg("adv1", 1, "maddpg", tensors())
    renamed.tensors[0].name = "net.0.weight"
    assert rejected(renamed) == "shape"
    # a network for another observation size
    other = weights_to_msg("adv1", 1, "maddpg", tensors())
    t = tensors()
    t["fc0.weight"] = t["fc0.weight"][:, :10].copy()
    wrong_obs = weights_to_msg("adv1", 1, "maddpg", t)
    assert rejected(wrong_obs) == "architecture"
    # the header claims the right obs_dim but the tensors disagree
    wrong_obs.obs_dim = OBS
    assert rejected(wrong_obs) == "architecture"
    # an empty dimension
    other.tensors[1].shape = [0]
    assert rejected(other) == "shape"


def test_data_length_must_be_the_sum_of_the_shapes() -> None:
    msg = weights_to_msg("adv1", 1, "maddpg", tensors())
    msg.data = array.array("f", list(msg.data)[:-1])
    assert rejected(msg) == "size"
    msg.data = array.array("f", [*list(weights_to_msg("adv1", 1, "m", tensors()).data), 0.0])
    assert rejected(msg) == "size"


def test_older_or_equal_version_is_rejected() -> None:
    msg = weights_to_msg("adv1", 5, "maddpg", tensors())
    assert rejected(msg, current=5) == "stale_version"
    assert rejected(msg, current=9) == "stale_version"
    assert check(msg, current=4)[0] == 5


def test_weights_for_another_uav_are_rejected() -> None:
    msg = weights_to_msg("adv2", 1, "maddpg", tensors())
    assert rejected(msg, agent="adv1") == "wrong_agent"


def test_unknown_architecture_is_rejected() -> None:
    msg = weights_to_msg("adv1", 1, "maddpg", tensors())
    msg.architecture = "transformer"
    assert rejected(msg) == "architecture"


def test_any_change_to_the_payload_breaks_the_signature(tmp_path: Path) -> None:
    learner, agent, _ = _rings(tmp_path)
    for mutate in (
        lambda m: setattr(m, "version", 3),
        lambda m: setattr(m, "algorithm", "other"),
        lambda m: setattr(m, "agent", "adv1 "),
        lambda m: m.data.__setitem__(0, m.data[0] + 1.0),
        lambda m: setattr(m.tensors[0], "name", "fc9.weight"),
    ):
        msg = weights_to_msg("adv1", 2, "maddpg", tensors(), ring=learner)
        mutate(msg)
        reason = rejected(msg, ring=agent, agent=msg.agent)
        assert reason == "bad_signature", reason
    # shapes are covered too: a reshape with the same total size changes the payload
    msg = weights_to_msg("adv1", 2, "maddpg", tensors(), ring=learner)
    p0 = weights_payload(msg)
    msg.tensors[0].shape = [OBS, 16]
    assert weights_payload(msg) != p0


def test_unsigned_update_is_rejected_when_the_keyring_is_held(tmp_path: Path) -> None:
    _, agent, _ = _rings(tmp_path)
    msg = weights_to_msg("adv1", 1, "maddpg", tensors())
    assert rejected(msg, ring=agent) == "unsigned"
    assert check(msg)[0] == 1  # no keyring: accepted (a node without one refuses to start unless insecure)


def test_an_earlier_runs_weights_are_refused_and_lock_nothing_out(tmp_path: Path) -> None:
    """Issue 22, item 4: a recording of an earlier run's weights (a high version, validly signed in that run)
    replayed into a later run is refused, and the later run's own weights, of low versions, are then flown."""
    earlier = auth.make_run_keys(tmp_path / "earlier", {"learner": auth.KeyNeeds(sign=True)})
    earlier_learner = auth.load_keyring(earlier["learner"])
    learner, agent, _ = _rings(tmp_path)
    old = weights_to_msg("adv1", 5000, "cm-maddpg", tensors(7), ring=earlier_learner)
    assert rejected(old, ring=agent) == "bad_signature"
    flown = 0  # the agent's version stays what it was: the refused message set nothing
    for version in (1, 2):
        flown, _ = check(
            weights_to_msg("adv1", version, "cm-maddpg", tensors(version), ring=learner), flown, agent
        )
        assert flown == version
    assert rejected(old, current=flown, ring=agent) == "bad_signature"  # again, later: still refused


def test_payload_is_deterministic() -> None:
    a = weights_to_msg("adv1", 7, "cm-maddpg", tensors(3))
    b = weights_to_msg("adv1", 7, "cm-maddpg", tensors(3))
    assert weights_payload(a) == weights_payload(b)
    assert weights_payload(a) != weights_payload(weights_to_msg("adv1", 7, "cm-maddpg", tensors(4)))


def test_sender_refuses_to_build_what_receivers_reject() -> None:
    t = tensors()
    t["fc1.bias"][0] = np.nan
    with pytest.raises(ValueError):
        weights_to_msg("adv1", 1, "maddpg", t)
    with pytest.raises(ValueError):
        weights_to_msg("adv1", 0, "maddpg", tensors())


def test_exploration_round_trip_and_rejections(tmp_path: Path) -> None:
    learner, agent, _ = _rings(tmp_path)
    msg = exploration_to_msg(4, 0.3, ring=learner)
    seq, tau = exploration_from_msg(msg, 3, ring=agent)
    assert seq == 4 and tau == pytest.approx(0.3)
    with pytest.raises(WeightsRejected, match="stale_version"):
        exploration_from_msg(msg, 4, ring=agent)
    forged = exploration_to_msg(5, 0.3, ring=learner)
    forged.tau_exp = 50.0
    with pytest.raises(WeightsRejected, match="bad_signature"):
        exploration_from_msg(forged, 0, ring=agent)
    for tau_bad in (0.0, -1.0, math.nan, math.inf):
        m = exploration_to_msg(6, 1.0)
        m.tau_exp = tau_bad
        with pytest.raises(WeightsRejected) as err:
            exploration_from_msg(m, 0)
        assert err.value.reason == "tau"
    with pytest.raises(ValueError):
        exploration_to_msg(1, 0.0)
    # the two payload kinds never collide (domain separation)
    assert exploration_payload(msg)[:10] != weights_payload(weights_to_msg("adv1", 4, "m", tensors()))[:10]


def test_weights_module_imports_no_ros() -> None:
    import subprocess

    code = "import sys, uav_duel_agents.weights; sys.exit(1 if 'rclpy' in sys.modules else 0)"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


def _rings(tmp_path: Path) -> tuple[auth.Keyring, auth.Keyring, auth.Keyring]:
    """This run's learner and agent keyrings, and another run's learner (a rogue's own key pair)."""
    needs = {"learner": auth.KeyNeeds(sign=True), "adv1": auth.KeyNeeds(["action:/adv1"], verify=True)}
    paths = auth.make_run_keys(tmp_path / "run", needs)
    other = auth.make_run_keys(tmp_path / "other", needs)
    rings = [auth.load_keyring(p) for p in (paths["learner"], paths["adv1"], other["learner"])]
    assert all(r is not None for r in rings)
    return rings[0], rings[1], rings[2]  # type: ignore[return-value]


def test_signed_weights_verify_with_the_public_key_only(tmp_path: Path) -> None:
    learner, agent, rogue = _rings(tmp_path)
    msg = weights_to_msg("adv1", 3, "cm-maddpg", tensors(), ring=learner)
    assert len(msg.signature) == auth.SIGNATURE_SIZE and not len(msg.auth_tag)
    assert check_signed(msg, agent)[0] == 3
    unsigned = weights_to_msg("adv1", 4, "x", tensors(1))
    agent_tagged = weights_to_msg(
        "adv1", 4, "x", tensors(1)
    )  # an HMAC under the agent's own key is no signature
    agent_tagged.auth_tag = array.array(
        "B", auth.tag(agent.hmac_key("action:/adv1"), weights_payload(agent_tagged))
    )
    other_run = weights_to_msg("adv1", 4, "x", tensors(1), ring=rogue)
    own_pair_this_run = weights_to_msg("adv1", 4, "x", tensors(1), ring=replace(rogue, run_id=agent.run_id))
    raised = weights_to_msg("adv1", 3, "cm-maddpg", tensors(), ring=learner)
    raised.version = 4  # keeps the learner's signature of version 3
    for msg, reason in (
        (unsigned, "unsigned"),
        (agent_tagged, "unsigned"),
        (other_run, "bad_signature"),
        (own_pair_this_run, "bad_signature"),
        (raised, "bad_signature"),
    ):
        with pytest.raises(WeightsRejected) as err:
            check_signed(msg, agent)
        assert err.value.reason == reason
    # the same run's signature verifies in no other run (the run id is signed)
    with pytest.raises(WeightsRejected, match="bad_signature"):
        check_signed(
            msg_v3 := weights_to_msg("adv1", 3, "x", tensors(), ring=learner),
            replace(agent, run_id=bytes(16)),
        )
    assert check_signed(msg_v3, agent)[0] == 3


def test_signed_exploration(tmp_path: Path) -> None:
    learner, agent, rogue = _rings(tmp_path)
    assert exploration_from_msg(exploration_to_msg(2, 0.5, ring=learner), ring=agent) == (2, 0.5)
    for msg, reason in (
        (exploration_to_msg(2, 0.5), "unsigned"),
        (exploration_to_msg(2, 0.5, ring=rogue), "bad_signature"),
    ):
        with pytest.raises(WeightsRejected) as err:
            exploration_from_msg(msg, ring=agent)
        assert err.value.reason == reason


def check_signed(msg, ring: auth.Keyring):
    return weights_from_msg(msg, "adv1", OBS, ACT, ring=ring)


def test_a_forged_oversized_message_is_refused_before_its_payload_is_built(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Sizes first (issue 22, item 9): with the keyring, a forged ActorWeights whose shapes or data are too large
    or inconsistent is refused by its structure before the canonical payload (all of its data) is made."""
    from uav_duel_agents import weights as wmod

    _, agent, _ = _rings(tmp_path)
    big = weights_to_msg("adv1", 4, "x", tensors())
    big.tensors[0].shape = [wmod.MAX_FLOATS, 2]  # claims more values than any actor
    lying = weights_to_msg("adv1", 4, "x", tensors())
    lying.data = array.array("f", [0.0] * (len(lying.data) + 1000))
    named = weights_to_msg("adv1", 4, "x" * (wmod.MAX_STRING + 1), tensors())

    def never(_msg: object) -> bytes:
        raise AssertionError("the payload was built before the size checks")

    monkeypatch.setattr(wmod, "weights_payload", never)
    for msg in (big, lying, named):
        with pytest.raises(WeightsRejected) as err:
            wmod.weights_from_msg(msg, "adv1", OBS, ACT, ring=agent)
        assert err.value.reason == "size"
