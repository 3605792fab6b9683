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
  receivers that must not be able to forge it (the learner's weights and exploration): the receivers hold
  only the public key.

Pure: no rclpy; ``cryptography`` is imported only where an Ed25519 key is made or used.
"""

from __future__ import annotations

import functools
import hmac
import json
import os
import secrets
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

FORMAT = "uav_duel-keyring/1"
KEYRING_ENV = "UAV_DUEL_KEYRING"
TAG_SIZE = 32  # HMAC-SHA256
SIGNATURE_SIZE = 64  # Ed25519
RUN_ID_SIZE = 16
KEY_SIZE = 32
MAX_KEYRING_BYTES = 1 << 20

REASONS = ("untagged", "bad_tag")  # the receivers' refusal reasons for a tagged link

_ACTION_DOMAIN = b"uav_duel/UavAction/v1\x00"
_ACTION_BATCH_DOMAIN = b"uav_duel/ActionBatch/v1\x00"
_LABEL_DOMAIN = b"uav_duel/link-key/v1\x00"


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
    p = Path(chosen)
    try:
        st = p.stat()
        if st.st_mode & 0o077:
            raise KeyringError(
                f"keyring {chosen}: permissions {st.st_mode & 0o777:o}, it must be owner-only (chmod 600)"
            )
        if st.st_size > MAX_KEYRING_BYTES:
            raise KeyringError(f"keyring {chosen}: {st.st_size} bytes, not a keyring")
        data = json.loads(p.read_text(encoding="utf-8"))
    except OSError as e:
        raise KeyringError(f"keyring {chosen}: {e.strerror or e}") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise KeyringError(f"keyring {chosen}: not JSON ({e})") from None
    return keyring_from_json(data, chosen)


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
