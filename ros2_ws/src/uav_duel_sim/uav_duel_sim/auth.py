"""Authentication of the topics that steer or teach: per-run keys, HMAC tags per link, Ed25519 signatures.

The Fast DDS of the pip wheels has no DDS security, so anything that reaches the DDS domain can publish on
any topic. This module is the one definition of what the nodes check (docs/faults.md, Security, has the
threat model):

- **keyrings**: one small JSON file per process (``uav_duel-keyring/1``), owner-only (0600) in an owner-only
  directory (0700), holding exactly the keys that process needs: the run id (16 random bytes, fresh per
  run), HMAC keys by link label, the learner's Ed25519 private key (the learner's file only) or its public
  key (the agents'). The swarm runner makes a fresh set for every run (``make_run_keys``) and hands each
  child the path of its own file in ``UAV_DUEL_KEYRING``; a node started by hand is pointed at its file
  with the ``keyring`` parameter or that variable. Keys never appear on a command line (``ps`` shows
  those to every user of the machine).
- **per-link HMAC-SHA256** (``tag`` / ``check_tag``): every link has its own key, derived by the runner
  from a master secret that is never written down, so a process holding one link's key cannot tag for
  another link. The link of an agent's actions is ``action:<arena namespace>/<uav>``: the arena holds the
  keys of all its UAVs, an agent only its own, so an agent cannot forge another UAV's actions.
- **canonical payloads**: a domain string (one per message type, so that no tag verifies as another type's),
  the run id, the link label (the sender's role and UAV), the ids that place the message (episode, step),
  then the fields that decide what is done, arrays as their little-endian bytes: a captured message
  verifies neither in another step nor in another run.
- **Ed25519** (``sign`` / ``signature_valid``, from ``cryptography``): what one sender broadcasts to many
  receivers that must not be able to forge it (the learner's weights, exploration and training status): the
  receivers hold only the public key.
- **states** (``state_tags`` / ``check_state_tag``): one GMAC tag (AES-256-GCM over the state as
  associated data, ``Gmac``; why GMAC and why its nonces never repeat: the comment above ``Gmac``) per UAV in the message, each under that UAV's state key (``state:<ns>/<uav>``,
  derived anew per arena incarnation), its nonce the freshness counter: an agent checks only its own and
  cannot forge the others'. GMAC because every agent checks every state on the lockstep's critical path and
  it costs a quarter of SHA-256 per byte here; an Ed25519 signature per step would cost the arena ~50 us and
  every agent ~130 us to verify (docs/faults.md, Security).
- **the feed** (``feed_tag`` / ``check_feed_tag``): transitions, rollouts and episode results, one GMAC tag
  under the arena's feed key (``feed:<ns>/``) over every field (``message_chunks``, duck-typed on the
  generated message class, no rclpy import), the freshness counter its nonce.
- **freshness** (``Freshness``): a state's and a feed message's ``auth`` field starts with the arena's
  incarnation (``new_incarnation``: fresh at every arena start, its wall clock in the high bits so that a
  later start's id is larger) and a counter (rising by one per state or feed message the arena tags), both
  inside the tag; a receiver refuses anything not newer than what it took on that link: a state or batch of
  an earlier incarnation, and any older counter (a state one step back, or one recorded 65 episodes ago).
  The learner keeps its floors in its checkpoint, so a restarted learner does not take the old feed again;
  a restarted agent takes its first valid state as its floor (a recording can then be answered once, for a
  step the arena has left, which it refuses as stale; it cannot lock out the live states, which are newer).
  The TrainingStatus ``sequence`` (an arena: rising) is the learner -> arena link's.

Pure: no rclpy; ``cryptography`` is imported only where an Ed25519 key is made or used.
"""

from __future__ import annotations

import errno
import functools
import hashlib
import hmac
import json
import os
import secrets
import stat
import struct
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

FORMAT = "uav_duel-keyring/1"
KEYRING_ENV = "UAV_DUEL_KEYRING"
INSECURE_ENV = "UAV_DUEL_INSECURE"  # "1": require_auth is off (the runner's --insecure)
TAG_SIZE = 32  # HMAC-SHA256 (actions); a state's and a feed message's tags are GMAC_SIZE
SIGNATURE_SIZE = 64  # Ed25519
RUN_ID_SIZE = 16
KEY_SIZE = 32
MAX_KEYRING_BYTES = 1 << 20
FRESH_SIZE = 16  # the head of a state's or feed message's auth field: incarnation, counter (uint64 LE each)
_FRESH = struct.Struct("<QQ")

REASONS = ("untagged", "bad_tag")  # the receivers' refusal reasons for a tagged link
REPLAYED = "replayed"  # a valid tag on a message already taken (or older than one already taken)
RECEIVE_REASONS = (*REASONS, REPLAYED)  # states, feeds and training status: each receiver counts all three
SIGNATURE_REASONS = ("unsigned", "bad_signature", REPLAYED)  # TrainingStatus (Ed25519, learner -> arenas)

_ACTION_DOMAIN = b"uav_duel/UavAction/v1\x00"
_ACTION_BATCH_DOMAIN = b"uav_duel/ActionBatch/v1\x00"
_LABEL_DOMAIN = b"uav_duel/link-key/v1\x00"
_STATE_DOMAIN = b"uav_duel/ArenaState/v1\x00"
_STATE_BATCH_DOMAIN = b"uav_duel/ArenaStateBatch/v1\x00"
_TRAINING_STATUS_DOMAIN = b"uav_duel/TrainingStatus/v1\x00"
# The arena -> learner messages: one domain per type (a tag verifies as no other type's).
FEED_TYPES = ("TransitionBatch", "RolloutBatch", "EpisodeResult", "EpisodeResultBatch")


class AuthError(ValueError):
    """A message that fails authentication; ``reason`` is one of ``REASONS``."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


class KeyringError(ValueError):
    """A keyring file that cannot be used (missing, unreadable, too open, malformed, lacking a key)."""


# --- link labels ----------------------------------------------------------------------------------------
def action_label(namespace: str, uav: str) -> str:
    """The link of one UAV's actions in the arena of ``namespace`` ("/" or "" for the root, "/arena1")."""
    return f"action:{namespace.rstrip('/')}/{uav}"


def state_label(namespace: str, uav: str) -> str:
    """The link of the states the arena of ``namespace`` sends to UAV ``uav``'s agent (its tag in the state)."""
    return f"state:{namespace.rstrip('/')}/{uav}"


def feed_label(namespace: str) -> str:
    """The link arena -> learner of the arena of ``namespace``: its transitions/rollouts and episode results."""
    return f"feed:{namespace.rstrip('/')}/"


def training_status_label(learner_prefix: str) -> str:
    """What the learner of topic prefix ``learner_prefix`` signs its TrainingStatus as (Ed25519)."""
    return f"training_status:{learner_prefix}"


# --- keyrings ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Keyring:
    """The keys one process holds (what ``load_keyring`` reads)."""

    run_id: bytes
    process: str = ""
    hmac_keys: Mapping[str, bytes] = field(default_factory=dict)
    signing_key: bytes | None = None  # Ed25519 private key (raw 32 bytes): the learner only
    verify_key: bytes | None = None  # Ed25519 public key (raw 32 bytes) of the learner
    source: str = ""

    def hmac_key(self, label: str) -> bytes:
        """The HMAC key of link ``label``; KeyringError when this process was not given it."""
        key = self.hmac_keys.get(label)
        if key is None:
            raise KeyringError(f"keyring {self.source or self.process!r} holds no key for link {label!r}")
        return key

    @functools.cached_property
    def _signer(self) -> Any:
        from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

        if self.signing_key is None:
            raise KeyringError(f"keyring {self.source or self.process!r} holds no signing key")
        return Ed25519PrivateKey.from_private_bytes(self.signing_key)

    @functools.cached_property
    def _verifier(self) -> Any:
        from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PublicKey

        if self.verify_key is None:
            raise KeyringError(f"keyring {self.source or self.process!r} holds no verify key")
        return Ed25519PublicKey.from_public_bytes(self.verify_key)

    def sign(self, payload: bytes) -> bytes:
        """Ed25519 signature of ``payload`` with this keyring's signing key (64 bytes)."""
        return bytes(self._signer.sign(payload))

    def signature_valid(self, payload: bytes, signature: bytes) -> bool:
        """Whether ``signature`` is the learner's Ed25519 signature of ``payload``."""
        from cryptography.exceptions import InvalidSignature

        if len(signature) != SIGNATURE_SIZE:
            return False
        try:
            self._verifier.verify(signature, payload)
        except InvalidSignature:
            return False
        return True

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "format": FORMAT,
            "run_id": self.run_id.hex(),
            "process": self.process,
            "hmac": {label: key.hex() for label, key in sorted(self.hmac_keys.items())},
        }
        if self.signing_key is not None:
            out["ed25519_private"] = self.signing_key.hex()
        if self.verify_key is not None:
            out["ed25519_public"] = self.verify_key.hex()
        return out


def _hex(value: Any, what: str, size: int) -> bytes:
    if not isinstance(value, str):
        raise KeyringError(f"{what}: expected a hex string")
    try:
        raw = bytes.fromhex(value)
    except ValueError:
        raise KeyringError(f"{what}: not hex") from None
    if len(raw) != size:
        raise KeyringError(f"{what}: {len(raw)} bytes, expected {size}")
    return raw


def keyring_from_json(data: Any, source: str = "") -> Keyring:
    """A Keyring from its parsed JSON; KeyringError naming the field that is wrong."""
    where = source or "keyring"
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise KeyringError(f"{where}: not a {FORMAT} file")
    unknown = set(data) - {"format", "run_id", "process", "hmac", "ed25519_private", "ed25519_public"}
    if unknown:
        raise KeyringError(f"{where}: unknown fields {sorted(unknown)}")
    keys = data.get("hmac", {})
    if not isinstance(keys, dict):
        raise KeyringError(f"{where}: hmac: expected a mapping of link -> hex key")
    process = data.get("process", "")
    if not isinstance(process, str):
        raise KeyringError(f"{where}: process: expected a string")
    return Keyring(
        run_id=_hex(data.get("run_id"), f"{where}: run_id", RUN_ID_SIZE),
        process=process,
        hmac_keys={str(k): _hex(v, f"{where}: hmac.{k}", KEY_SIZE) for k, v in keys.items()},
        signing_key=None
        if data.get("ed25519_private") is None
        else _hex(data["ed25519_private"], f"{where}: ed25519_private", KEY_SIZE),
        verify_key=None
        if data.get("ed25519_public") is None
        else _hex(data["ed25519_public"], f"{where}: ed25519_public", KEY_SIZE),
        source=source,
    )


def load_keyring(
    path: str | os.PathLike[str] | None = None, env: Mapping[str, str] | None = None
) -> Keyring | None:
    """The process's keyring: ``path`` if given (non-empty), else the file named by ``UAV_DUEL_KEYRING``;
    None when neither is set (the node then runs unauthenticated, and says so).

    A file that others can read or write (any group/other permission bit) is refused: keys in a
    world-readable file protect nothing.
    """
    env = os.environ if env is None else env
    chosen = str(path) if path else env.get(KEYRING_ENV, "")
    if not chosen:
        return None
    raw = read_private_file(chosen, "keyring", MAX_KEYRING_BYTES)
    try:
        data = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise KeyringError(f"keyring {chosen}: not JSON ({e})") from None
    return keyring_from_json(data, chosen)


def read_private_file(path: str | os.PathLike[str], what: str, max_bytes: int) -> bytes:
    """The bytes of a secret file (a keyring, an HMAC key file), checked on the file actually opened: no
    symbolic link as its last component (O_NOFOLLOW), a regular file, owned by this process's user, no
    group/other permission bit, at most ``max_bytes``. KeyringError naming the rule otherwise.

    One open, then fstat: a stat then a re-open by name could read another file swapped in between.
    """
    name = os.fspath(path)
    try:
        fd = os.open(name, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
    except OSError as e:
        why = "a symbolic link (refused)" if e.errno == errno.ELOOP else (e.strerror or str(e))
        raise KeyringError(f"{what} {name}: {why}") from None
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise KeyringError(f"{what} {name}: not a regular file")
    with os.fdopen(fd, "rb") as f:
        if st.st_uid != os.geteuid():
            raise KeyringError(f"{what} {name}: owned by uid {st.st_uid}, not by this user ({os.geteuid()})")
        if st.st_mode & 0o077:
            raise KeyringError(
                f"{what} {name}: permissions {st.st_mode & 0o777:o}, it must be owner-only (chmod 600)"
            )
        if st.st_size > max_bytes:
            raise KeyringError(f"{what} {name}: {st.st_size} bytes, more than {max_bytes}: not a {what}")
        return f.read(max_bytes + 1)[:max_bytes]


def _write_private(path: Path, text: str) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(text)


@dataclass(frozen=True)
class KeyNeeds:
    """What one process of a run needs: HMAC keys of these links, the signing key, the verify key."""

    hmac_labels: Sequence[str] = ()
    sign: bool = False
    verify: bool = False


def arena_key_needs(namespace: str, names: Sequence[str]) -> KeyNeeds:
    """An arena's keys: the action and state keys of its UAVs (it checks their actions, tags each one's
    states), its feed key (it tags transitions/rollouts and episode results) and the learner's public key
    (it checks the learner's status)."""
    labels = [action_label(namespace, u) for u in names] + [state_label(namespace, u) for u in names]
    return KeyNeeds([*labels, feed_label(namespace)], verify=True)


def agent_key_needs(namespace: str, uav: str) -> KeyNeeds:
    """An agent's keys: its own action and state keys (it tags its actions, checks its tag in the states) and
    the learner's public key (weights and exploration)."""
    return KeyNeeds([action_label(namespace, uav), state_label(namespace, uav)], verify=True)


def learner_key_needs(namespaces: Sequence[str]) -> KeyNeeds:
    """The learner's keys: the signing key and the feed key of every arena it learns from."""
    return KeyNeeds([feed_label(ns) for ns in namespaces], sign=True)


def missing_keys(ring: Keyring | None, need: KeyNeeds) -> list[str]:
    """What ``ring`` lacks of ``need``: link labels, "signing key", "verify key" (all of it without a ring)."""
    held = {} if ring is None else ring.hmac_keys
    out = [label for label in need.hmac_labels if label not in held]
    if need.sign and (ring is None or ring.signing_key is None):
        out.append("signing key")
    if need.verify and (ring is None or ring.verify_key is None):
        out.append("verify key")
    return out


def require_keys(ring: Keyring | None, need: KeyNeeds, node: str) -> None:
    """A protocol node's start-up check with ``require_auth`` (fail closed): KeyringError naming what is
    missing, unless ``ring`` holds all of ``need``."""
    if ring is None:
        raise KeyringError(
            f"{node}: require_auth is on and there is no keyring (parameter keyring / ${KEYRING_ENV}): the "
            f"swarm runner makes one per process; to run unauthenticated on purpose use the runner's --insecure "
            f"(or require_auth:=false, ${INSECURE_ENV}=1)"
        )
    if lacking := missing_keys(ring, need):
        raise KeyringError(
            f"{node}: require_auth is on and keyring {ring.source or ring.process!r} lacks what this node's "
            f"links need: {', '.join(lacking)}"
        )


def insecure_by_env(env: Mapping[str, str] | None = None) -> bool:
    """Whether ``UAV_DUEL_INSECURE=1``: what the swarm runner's --insecure sets for its children (and the test
    suite for the nodes it starts without keys); it turns a protocol node's ``require_auth`` off."""
    return (os.environ if env is None else env).get(INSECURE_ENV, "") == "1"


def keyring_file_name(process: str) -> str:
    """The file of process ``process`` (e.g. ``arena1/adv2``) in a run's key directory."""
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in process)
    return f"{safe}.keyring.json"


def derive_link_key(master: bytes, label: str) -> bytes:
    """The HMAC key of link ``label`` under a run's master secret (HMAC-SHA256 as a KDF)."""
    return hmac.digest(master, _LABEL_DOMAIN + label.encode("utf-8"), "sha256")


def make_run_keys(directory: str | os.PathLike[str], needs: Mapping[str, KeyNeeds]) -> dict[str, Path]:
    """A fresh key set for one run: a new run id, master secret and learner key pair; one keyring file per
    process of ``needs`` in ``directory`` (created owner-only; it must not hold keyrings already).

    Returns process -> its keyring path. The master secret and the private key exist only in this call
    and in the files of the processes that need them.
    """
    from cryptography.hazmat.primitives import serialization
    from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True, mode=0o700)
    os.chmod(d, 0o700)
    run_id = secrets.token_bytes(RUN_ID_SIZE)
    master = secrets.token_bytes(KEY_SIZE)
    private = Ed25519PrivateKey.generate()
    raw = serialization.Encoding.Raw
    private_raw = private.private_bytes(raw, serialization.PrivateFormat.Raw, serialization.NoEncryption())
    public_raw = private.public_key().public_bytes(raw, serialization.PublicFormat.Raw)
    paths: dict[str, Path] = {}
    for process, need in needs.items():
        ring = Keyring(
            run_id=run_id,
            process=process,
            hmac_keys={label: derive_link_key(master, label) for label in need.hmac_labels},
            signing_key=private_raw if need.sign else None,
            verify_key=public_raw if need.verify else None,
        )
        path = d / keyring_file_name(process)
        _write_private(path, json.dumps(ring.to_json(), indent=1) + "\n")
        paths[process] = path
    return paths


# --- tags -------------------------------------------------------------------------------------------------
def tag(key: bytes, payload: bytes) -> bytes:
    """HMAC-SHA256 of a canonical payload (32 bytes)."""
    return hmac.digest(key, payload, "sha256")


def check_tag(key: bytes, payload: bytes, got: bytes) -> None:
    """Raise AuthError unless ``got`` is the tag of ``payload`` under ``key`` (constant-time compare)."""
    if not got:
        raise AuthError("untagged", "the message carries no auth tag (a sender without this run's keys?)")
    if not hmac.compare_digest(got, hmac.digest(key, payload, "sha256")):
        raise AuthError(
            "bad_tag", "the auth tag is not this run's tag of the message for its sender and step"
        )


def _label(label: str) -> bytes:
    b = label.encode("utf-8")
    return struct.pack("<I", len(b)) + b


def action_payload(run_id: bytes, label: str, episode: int, step: int, action: int, version: int) -> bytes:
    """The canonical bytes of a UavAction: run, link (the sending UAV), episode, step, action, version."""
    return b"".join(
        (_ACTION_DOMAIN, run_id, _label(label), struct.pack("<IIBI", episode, step, action, version))
    )


def action_batch_payload(
    run_id: bytes,
    label: str,
    episode: int,
    step: int,
    version: int,
    env_ids: bytes,
    actions: bytes,
    log_probs: bytes,
) -> bytes:
    """The canonical bytes of an ActionBatch: as ``action_payload``, then the three arrays' little-endian
    bytes (uint32 env_ids, uint8 actions, float32 log_probs), each after its length: the bytes the message
    carries, so that a receiver tags what it decoded without converting anything."""
    head = struct.pack("<IIIIII", episode, step, version, len(env_ids), len(actions), len(log_probs))
    return b"".join((_ACTION_BATCH_DOMAIN, run_id, _label(label), head, env_ids, actions, log_probs))


# --- GMAC: what the arena sends (states to agents, the feed to the learner) ---------------------------------
# GMAC (AES-256-GCM as a MAC: the message goes in as associated data, or its few small fields as a plaintext
# whose ciphertext is dropped) and not HMAC-SHA256: with the CPU's AES and carry-less multiply instructions
# it costs a quarter of SHA-256 with its SHA instructions
# per byte (49 KB, a state at N = 256: 7 vs 31 us; a 3.7 MB rollout: 0.5 vs 2.4 ms), and every agent checks
# every state on the lockstep's critical path (docs/faults.md, Security: cost).
#
# GCM must never see one nonce twice under one key with different data. The rule that makes it so:
# - the key of a tag is derived per (link key, run, link label, arena incarnation) (``gmac_key``): a
#   restarted arena (a new incarnation) tags under new keys, and no two links (UAVs' states, the feed)
#   share one;
# - the nonce is the arena's freshness counter (``ArenaAuth._next``), which rises by one for every message
#   the arena tags in one incarnation (states and feed alike) and never goes back (it lives in the process
#   only; nothing restores it);
# - a re-sent state is the same message object with the same auth bytes: nothing is tagged again.
# So within one key every nonce tags one message. Two incarnations collide only when two arena processes
# holding the same keyring start in the same millisecond and draw the same 22 random bits
# (``new_incarnation``); the runner gives each arena its own keys.
GMAC_SIZE = 16
_GMAC_KEY_DOMAIN = b"uav_duel/link-gmac-key/v1\x00"


def gmac_key(key: bytes, run_id: bytes, label: str, incarnation: int) -> bytes:
    """The AES-256 key of link ``label``'s tags in one arena incarnation (HMAC-SHA256 of its link key)."""
    msg = b"".join((_GMAC_KEY_DOMAIN, run_id, _label(label), struct.pack("<Q", incarnation)))
    return hmac.digest(key, msg, "sha256")


def _nonce(counter: int) -> bytes:
    return struct.pack("<Q4x", counter)  # 96 bits: the counter, zero-padded


class Gmac:
    """One link the arena tags with GMAC (a UAV's states, an arena's feed): its key, run and label, and the
    derived key of the newest incarnation seen (derived once per incarnation: an arena keeps one, a receiver
    sees a new one only when the arena restarts)."""

    def __init__(self, key: bytes, run_id: bytes, label: str) -> None:
        if len(key) != KEY_SIZE:
            raise KeyringError(f"key of link {label!r}: {len(key)} bytes, expected {KEY_SIZE}")
        # imported here, at the node's start, not in its first lockstep step (~20 ms)
        from cryptography.hazmat.primitives.ciphers.aead import AESGCM

        self._aesgcm = AESGCM
        self.key, self.run_id, self.label = key, run_id, label
        self._incarnation: int | None = None
        self._derived = b""
        self._gcm: Any = None

    def _key_of(self, incarnation: int) -> bytes:
        if incarnation != self._incarnation:
            self._derived = gmac_key(self.key, self.run_id, self.label, incarnation)
            self._gcm, self._incarnation = self._aesgcm(self._derived), incarnation
        return self._derived

    def tag(self, incarnation: int, counter: int, aad: Any, plain: bytes = b"") -> bytes:
        """The tag (16 bytes) of ``aad`` and ``plain`` under this incarnation's key, nonce ``counter``. GCM's
        tag covers its associated data and its ciphertext, which a receiver makes again from the same
        plaintext under the same key and nonce: ``plain`` carries the small fields, so that ``aad`` can be a
        view of a message's large array as it is (one buffer: nothing copied). The ciphertext is dropped."""
        self._key_of(incarnation)
        return bytes(self._gcm.encrypt(_nonce(counter), plain, aad)[-GMAC_SIZE:])

    def tag_chunks(self, incarnation: int, counter: int, chunks: Iterable[Any]) -> bytes:
        """``tag`` of the chunks' concatenation, fed one by one (a feed message's megabytes are not copied)."""
        from cryptography.hazmat.primitives.ciphers import Cipher, algorithms, modes  # (loaded with AESGCM)

        enc = Cipher(algorithms.AES(self._key_of(incarnation)), modes.GCM(_nonce(counter))).encryptor()
        for chunk in chunks:
            enc.authenticate_additional_data(chunk)
        enc.finalize()
        return bytes(enc.tag)


# --- states (arena -> agents): one GMAC tag per receiving UAV ----------------------------------------------
def state_parts(
    run_id: bytes, batched: bool, incarnation: int, counter: int, episode: int, step: int, t_max: int,
    phase: int, state: Any, cooldown: Any, env_ids: Any = b"",
) -> tuple[bytes, memoryview]:  # fmt: skip
    """What a state's tags cover, as ``Gmac.tag``'s two inputs, made once per state (the UAVs' tags differ in
    their keys only): the plaintext, with its type, the run, the freshness head, the ids that place it
    (episode, step, t_max, opponent phase), the arrays' sizes, the cooldowns (..., A) as uint8 and the env_ids
    as uint32; and the associated data, the packed state (..., A, 4) as float64 (x, y, yaw, speed: an
    ArenaState's float32 speed widened exactly), a view of the array (not copied when it is float64 already,
    as an ArenaStateBatch's is)."""
    import numpy as np

    st = np.ascontiguousarray(state, dtype="<f8")
    cool = np.ascontiguousarray(cooldown, dtype=np.uint8)
    ids = np.ascontiguousarray(np.frombuffer(env_ids, np.uint32) if isinstance(env_ids, bytes) else env_ids,
                               dtype="<u4")  # fmt: skip
    head = struct.pack("<QQIIIIIII", incarnation, counter, episode, step, t_max, phase, st.size, cool.size,
                       ids.size)  # fmt: skip
    domain = _STATE_BATCH_DOMAIN if batched else _STATE_DOMAIN
    plain = b"".join((domain, run_id, head, memoryview(cool).cast("B"), memoryview(ids).cast("B")))
    return plain, memoryview(st).cast("B")


def new_incarnation() -> int:
    """The id of one arena start: its wall clock in milliseconds in the high bits (a later start's id is larger:
    receivers refuse an earlier incarnation's messages), 22 random bits below (two starts in one millisecond
    differ). Fits uint64 until the year 2248."""
    return ((time.time_ns() // 1_000_000) << 22) | secrets.randbits(22)


def fresh_head(incarnation: int, counter: int) -> bytes:
    """The first ``FRESH_SIZE`` bytes of a state's or feed message's auth field."""
    return _FRESH.pack(incarnation, counter)


def read_fresh_head(got: bytes, what: str, tag_size: int = TAG_SIZE) -> tuple[int, int]:
    """(incarnation, counter) of an auth field; AuthError("untagged") when it is empty, ("bad_tag") when it is
    too short to hold them and one tag."""
    if not got:
        raise AuthError("untagged", f"the {what} carries no auth tag (a sender without this run's keys?)")
    if len(got) < FRESH_SIZE + tag_size:
        raise AuthError("bad_tag", f"the {what}'s auth field has {len(got)} bytes, too few for its tag")
    inc, counter = _FRESH.unpack_from(got)
    return inc, counter


def state_tags(
    run_id: bytes, macs: Sequence[Gmac | None], batched: bool, incarnation: int, counter: int,
    episode: int, step: int, t_max: int, phase: int, state: Any, cooldown: Any, env_ids: Any = b"",
) -> bytes:  # fmt: skip
    """The ``auth`` field of a state: the freshness head (incarnation, counter), then one 16-byte tag per UAV
    in arena order (zeros where ``macs`` has None: a UAV flown by the arena's own pilot has no agent to check
    it)."""
    plain, aad = state_parts(
        run_id, batched, incarnation, counter, episode, step, t_max, phase, state, cooldown, env_ids
    )
    out = [fresh_head(incarnation, counter)]
    out += [bytes(GMAC_SIZE) if m is None else m.tag(incarnation, counter, aad, plain) for m in macs]
    return b"".join(out)


def check_state_tag(
    mac: Gmac, index: int, got: bytes, batched: bool, episode: int, step: int, t_max: int, phase: int,
    state: Any, cooldown: Any, env_ids: Any = b"",
) -> tuple[int, int]:  # fmt: skip
    """Raise AuthError unless UAV ``index``'s tag in a state's ``auth`` field ``got`` is this run's tag of the
    state under ``mac``; returns the state's (incarnation, counter) for the receiver's ``Freshness``."""
    inc, counter = read_fresh_head(got, "state", GMAC_SIZE)
    at = FRESH_SIZE + index * GMAC_SIZE
    mine = got[at : at + GMAC_SIZE]
    plain, aad = state_parts(
        mac.run_id, batched, inc, counter, episode, step, t_max, phase, state, cooldown, env_ids
    )
    if len(mine) != GMAC_SIZE or not hmac.compare_digest(mine, mac.tag(inc, counter, aad, plain)):
        raise AuthError(
            "bad_tag", "this UAV's tag in the state is not this run's tag of it (forged or replayed?)"
        )
    return inc, counter


class Freshness:
    """One link's replay guard at its receiver: the (incarnation, counter) of the newest message taken. A
    message of an earlier incarnation, or of this one with an older counter, is refused; the same counter
    again only where ``repeat_ok`` (states: the arena re-sends the state it waits on; the tag binds the
    counter to that one state). A later incarnation (the arena restarted) starts over from its counter.

    This replaces "no older step of the episode, no episode of the last 64 left": one state recorded 65
    episodes back passed that rule as a new episode and then shut out every real state of the episode.
    """

    def __init__(self, repeat_ok: bool = False) -> None:
        self.repeat_ok = repeat_ok
        self.floor: tuple[int, int] | None = None

    def check(self, incarnation: int, counter: int) -> None:
        """Raise AuthError("replayed") unless (incarnation, counter) is newer than the floor; else take it."""
        if self.floor is not None:
            inc, last = self.floor
            if incarnation < inc:
                raise AuthError(
                    REPLAYED,
                    f"a message of arena incarnation {incarnation:x}, after {inc:x}: an earlier start's, re-sent",
                )
            if incarnation == inc and (counter < last or (counter == last and not self.repeat_ok)):
                raise AuthError(
                    REPLAYED, f"counter {counter} after {last} (one taken): a captured message re-sent"
                )
        self.floor = (incarnation, counter)

    def to_json(self) -> list[int] | None:
        return None if self.floor is None else list(self.floor)

    def load_json(self, value: Any) -> None:
        """Restore ``to_json()`` (a checkpoint's); ValueError for anything else."""
        if value is None:
            self.floor = None
            return
        if not (
            isinstance(value, list)
            and len(value) == 2
            and all(isinstance(v, int) and not isinstance(v, bool) and 0 <= v < 1 << 64 for v in value)
        ):
            raise ValueError(f"freshness floor {value!r}: expected [incarnation, counter] (uint64 each)")
        self.floor = (value[0], value[1])


# --- whole messages (arena -> learner feed, TrainingStatus) ------------------------------------------------
_SCALARS = {
    "boolean": "<?", "octet": "<B", "uint8": "<B", "int8": "<b", "uint16": "<H", "int16": "<h",
    "uint32": "<I", "int32": "<i", "uint64": "<Q", "int64": "<q", "float": "<f", "double": "<d",
}  # fmt: skip
_ARRAYS = {"float": "f", "double": "d", "uint8": "B", "octet": "B", "uint16": "H", "uint32": "I", "uint64": "Q",
           "int8": "b", "int16": "h", "int32": "i", "int64": "q"}  # fmt: skip


def message_chunks(msg: Any, skip: Sequence[str] = ("header", "auth", "signature")) -> Iterator[Any]:
    """A generated ROS message's fields in declaration order (``skip`` left out) as bytes-like chunks: each
    field's name, then its value's little-endian bytes (strings UTF-8, sequences after their length), as the
    message carries them (a float32 field as float32): what the sender set and what the receiver decoded
    give the same bytes. Duck-typed on ``get_fields_and_field_types`` (no rclpy import); nested messages are
    refused."""
    import numpy as np

    for name, kind in msg.get_fields_and_field_types().items():
        if name in skip:
            continue
        value = getattr(msg, name)
        yield _label(name)
        if kind in _SCALARS:
            yield struct.pack(_SCALARS[kind], value)
        elif kind == "string":
            yield _label(value)
        elif kind.startswith("sequence<") and kind.endswith(">"):
            inner = kind[len("sequence<") : -1]
            yield struct.pack("<Q", len(value))
            if inner == "string":
                yield from map(_label, value)
            elif inner == "boolean":
                yield np.asarray(value, dtype=np.bool_).tobytes()
            elif inner in _ARRAYS:
                a = np.asarray(value, dtype=np.dtype(_ARRAYS[inner]).newbyteorder("<"))
                yield memoryview(np.ascontiguousarray(a)).cast("B")
            else:
                raise TypeError(f"message_chunks: field {name} of type {kind} is not supported")
        else:
            raise TypeError(f"message_chunks: field {name} of type {kind} is not supported")


def message_digest(msg: Any, skip: Sequence[str] = ("header", "auth", "signature")) -> bytes:
    """SHA-256 of ``message_chunks`` (what the learner signs of a TrainingStatus)."""
    h = hashlib.sha256()
    for chunk in message_chunks(msg, skip):
        h.update(chunk)
    return h.digest()


MAX_FEED_BYTES = 256 << 20  # a feed message's arrays, in all: ~50x a RolloutBatch of 512 arenas x 100 steps
OVERSIZED = "oversized"  # a feed message too large to be hashed for its tag (refused before the hash)
# A TrainingStatus's arrays and strings (message_bytes): 64 bytes of signature, then about 12 per learned UAV
MAX_STATUS_BYTES = 1 << 16


def message_bytes(msg: Any) -> int:
    """The bytes of a message's arrays and strings, in all, from their lengths only: what ``message_digest``
    would hash (an array.array's item size; 8 for an entry of a list, bool[] and string[], a string[] entry
    plus its characters; the header is not counted, nor hashed)."""
    total = 0
    for name, kind in msg.get_fields_and_field_types().items():
        value = getattr(msg, name)
        if kind == "string":
            total += len(value)
        elif kind == "sequence<string>":
            total += 8 * len(value) + sum(map(len, value))
        elif kind.startswith("sequence<"):
            total += len(value) * getattr(value, "itemsize", 8)
    return total


def check_feed_size(msg: Any, limit: int = MAX_FEED_BYTES) -> None:
    """Raise AuthError("oversized") when the arrays and strings of a message hold more than ``limit`` bytes
    (``message_bytes``): checked before ``message_digest`` hashes all of it (the learner's ``max_feed_bytes``,
    the arena's ``MAX_STATUS_BYTES`` of a TrainingStatus)."""
    total = message_bytes(msg)
    if total > limit:
        raise AuthError(OVERSIZED, f"{total} bytes of arrays, more than {limit}: not hashed, not taken")


def _feed_head(run_id: bytes, label: str, msg_type: str, incarnation: int, counter: int) -> bytes:
    """What a feed tag covers before the message's fields: its type (``FEED_TYPES``), the run, the arena's
    link, its freshness (incarnation, counter)."""
    if msg_type not in FEED_TYPES:
        raise ValueError(f"feed tag: {msg_type!r} is not one of {FEED_TYPES}")
    domain = b"uav_duel/" + msg_type.encode() + b"/v3\x00"
    return b"".join((domain, run_id, _label(label), fresh_head(incarnation, counter)))


def _feed_gmac(mac: Gmac, msg: Any, incarnation: int, counter: int) -> bytes:
    head = _feed_head(mac.run_id, mac.label, type(msg).__name__, incarnation, counter)
    return mac.tag_chunks(incarnation, counter, (head, *message_chunks(msg)))


def feed_tag(mac: Gmac, msg: Any, incarnation: int, counter: int) -> bytes:
    """The ``auth`` field of a feed message (its type's name is the message class's): the freshness head,
    then the GMAC tag of its type, run, link, freshness and every field (seq, episode and first step
    included: the ids that place it) under the arena's feed key; the counter is the nonce (see ``Gmac``)."""
    return fresh_head(incarnation, counter) + _feed_gmac(mac, msg, incarnation, counter)


def check_feed_tag(mac: Gmac, msg: Any) -> tuple[int, int]:
    """Raise AuthError unless ``msg.auth`` is this run's tag of ``msg`` on the feed link of ``mac``; returns
    its (incarnation, counter) for the receiver's ``Freshness``."""
    got = bytes(msg.auth)
    inc, counter = read_fresh_head(got, type(msg).__name__, GMAC_SIZE)
    if len(got) != FRESH_SIZE + GMAC_SIZE or not hmac.compare_digest(
        got[FRESH_SIZE:], _feed_gmac(mac, msg, inc, counter)
    ):
        raise AuthError("bad_tag", "not this run's tag for this message (forged, replayed or another run's)")
    return inc, counter


def training_status_payload(run_id: bytes, label: str, msg: Any) -> bytes:
    """The canonical bytes the learner signs of a TrainingStatus (its sequence field included)."""
    return b"".join((_TRAINING_STATUS_DOMAIN, run_id, _label(label), message_digest(msg)))
