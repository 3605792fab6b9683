"""The arena node's side of this run's keys, as one small object without ROS (uav_duel_sim.auth holds the
rules and the codecs; docs/faults.md the model).

With a keyring the arena checks every agent's action tag (one key per agent-flown UAV), tags each state once
per UAV under that UAV's state key, tags the feed to the learner (transitions/rollouts, episode results) and
checks the learner's signed TrainingStatus. Every state and feed tag carries this start's incarnation (random)
and a counter that rises by one per tagged message, so that a recording of an earlier start or of an earlier
message of this one is refused (auth.Freshness on the reading side). Each outgoing link is tagged when the
keyring holds its key (the swarm runner's keyrings hold them all, uav_duel_agents.swarm.key_needs).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from uav_duel_sim import auth


class ArenaAuth:
    """Keys, labels and replay guards of one arena node (`ring` None: auth off, nothing checked or tagged)."""

    def __init__(
        self, ring: auth.Keyring | None, namespace: str, names: Sequence[str], internal: Sequence[bool],
        learner_prefix: str,
    ) -> None:  # fmt: skip
        """`internal[i]`: UAV i is flown by the arena's own pilot (no agent, so no action key needed).
        KeyringError when the keyring lacks the action key of an agent-flown UAV."""
        self.run_id = ring.run_id if ring is not None else b""
        self.incarnation = auth.new_incarnation()
        self._counter = 0
        self._status_seq = 0  # the last TrainingStatus.sequence taken (replay guard)
        self._labels = [auth.action_label(namespace, nm) for nm in names]
        self._state_labels = [auth.state_label(namespace, nm) for nm in names]
        self._feed_label = auth.feed_label(namespace)
        self._status_label = auth.training_status_label(learner_prefix)
        keys = ring.hmac_keys if ring is not None else {}
        self.action_keys: list[bytes] | None = (
            [keys.get(label, b"") for label in self._labels] if ring is not None else None
        )
        self.state_macs = [
            auth.Gmac(keys[label], self.run_id, label) if keys.get(label) else None
            for label in self._state_labels
        ]
        feed_key = keys.get(self._feed_label, b"")
        self.feed_mac = auth.Gmac(feed_key, self.run_id, self._feed_label) if feed_key else None
        self.status_ring = ring if ring is not None and ring.verify_key is not None else None
        if self.action_keys is not None:
            missing = [nm for nm, k, i in zip(names, self.action_keys, internal, strict=True) if not (k or i)]
            if missing:
                raise auth.KeyringError(f"keyring {ring.source}: no action key for {', '.join(missing)}")

    @property
    def on(self) -> bool:
        """Whether actions are checked (a keyring was given)."""
        return self.action_keys is not None

    @property
    def tags_states(self) -> bool:
        return any(m is not None for m in self.state_macs)

    def describe(self) -> str:
        """The start-up log's words for the mode."""
        if not self.on:
            return "auth OFF"
        return (
            f"actions authenticated (run {self.run_id.hex()[:8]}), states tagged for "
            f"{sum(m is not None for m in self.state_macs)} UAVs, feed {'tagged' if self.feed_mac else 'UNTAGGED'}, "
            f"learner status {'signature-checked' if self.status_ring else 'NOT checked'}"
        )

    def _next(self) -> int:
        self._counter += 1
        return self._counter

    # --- agents -> arena ---------------------------------------------------------------------------------
    def action_problem(self, i: int, batched: bool, episode: int, step: int, a: Any, version: int, m: Any,
                       got: bytes) -> str:  # fmt: skip
        """The refusal reason (auth.REASONS) of an action that is not tagged for UAV i in this run, else "".
        `m`: the decoded ActionBatch (batched), whose arrays the tag covers; `a`: the action (single)."""
        assert self.action_keys is not None
        if batched:
            payload = auth.action_batch_payload(
                self.run_id, self._labels[i], episode, step, version,
                m.env_ids.tobytes(), m.actions.tobytes(), m.log_probs.tobytes(),
            )  # fmt: skip
        else:
            payload = auth.action_payload(self.run_id, self._labels[i], episode, step, a, version)
        try:
            auth.check_tag(self.action_keys[i], payload, got)
        except auth.AuthError as exc:
            return exc.reason
        return ""

    # --- arena -> agents, arena -> learner ----------------------------------------------------------------
    def state_tags(
        self, batched: bool, episode: int, step: int, t_max: int, phase: int, state: Any, cooldown: Any
    ) -> bytes:
        """One tag per UAV under its state key (auth.state_tags), with the next freshness counter (the GMAC
        nonce): each agent checks its own. A re-sent state keeps its tags: agents take the same counter again
        for a re-send, and nothing is tagged twice under one nonce."""
        return auth.state_tags(
            self.run_id, self.state_macs, batched, self.incarnation, self._next(), episode, step, t_max, phase,
            state, cooldown,
        )  # fmt: skip

    def feed_tag(self, msg: Any) -> bytes | None:
        """The tag of an arena -> learner message (auth.feed_tag), None without the feed key."""
        if self.feed_mac is None:
            return None
        return auth.feed_tag(self.feed_mac, msg, self.incarnation, self._next())

    # --- learner -> arena ----------------------------------------------------------------------------------
    def status_problem(self, msg: Any) -> tuple[str, str] | None:
        """(reason, text) when a TrainingStatus is not the learner's of this run, or not newer than one taken;
        None when it is (and then it is taken). Only with the learner's public key (`status_ring`)."""
        assert self.status_ring is not None
        try:  # lengths only, before the hash of all of it
            auth.check_feed_size(msg, auth.MAX_STATUS_BYTES)
        except auth.AuthError as e:
            return e.reason, e.detail
        sig = bytes(msg.signature)
        if not sig:
            return "unsigned", "no signature (a learner without this run's keyring?)"
        payload = auth.training_status_payload(self.run_id, self._status_label, msg)
        if not self.status_ring.signature_valid(payload, sig):
            return "bad_signature", "not this run's learner's signature (forged or another run's)"
        if msg.sequence <= self._status_seq:
            return (
                auth.REPLAYED,
                f"sequence {msg.sequence}, already took {self._status_seq} (re-sent capture)",
            )
        self._status_seq = msg.sequence
        return None
