"""Validation and signature check of the learner's live updates (ActorWeights and Exploration).

An agent flies whatever weights arrive on its weights topic, and the Fast DDS of the pip wheels has no DDS
security: anyone who can reach the DDS domain could publish to that topic. So every update is checked
before it is flown, and nothing of a rejected update is applied (the agent keeps its last good policy):

- ``wrong_agent``: the message names another UAV;
- ``unsigned`` / ``bad_signature``: the agent holds this run's keyring (the learner's Ed25519 public key)
  and the message carries no signature, or one that is not the learner's signature of the run id and the
  canonical payload (``signed_payload``): only the learner holds the private key, so neither an agent nor
  an arena nor anyone else can make weights or a temperature that an agent flies;
- ``stale_version``: the version is not newer than the one flown (also stops replays of old updates);
- ``architecture``: an unknown architecture, or obs_dim / n_actions other than the agent's;
- ``size``: the data length is not the sum of the tensor shapes' sizes (or exceeds the limits below);
- ``nan``: a NaN or infinite value;
- ``shape``: the tensors do not form the actor network (names, order, chained shapes);
- ``tau``: an exploration temperature that is not finite and > 0.

The canonical payload is a deterministic byte string over every field that decides what is flown (see
``weights_payload`` / ``exploration_payload``): length-prefixed UTF-8 strings, little-endian integers and the
little-endian float32 data, after a domain tag, so that one message type's signature can never verify
another's. The header (stamp) is not covered: it decides nothing.

The keyring (``uav_duel_sim.auth``) comes from the ``keyring`` parameter or ``UAV_DUEL_KEYRING``; the swarm
runner, the launch file and the make targets make one per process and run. The messages' ``auth_tag`` is
left empty and not read: it held the HMAC of a shared key, retired because that key bound no run id.

Pure: imports no rclpy; messages are duck-typed (anything with the fields works), and ``uav_duel_msgs`` is
imported only where a message is built.
"""

from __future__ import annotations

import array
import math
import struct
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from uav_duel_agents.policy_file import ARCHITECTURE as ARCHITECTURE_MLP_RELU
from uav_duel_agents.policy_file import NumpyActor
from uav_duel_sim.auth import Keyring

# The architectures an agent can fly; "mlp-relu" is policy_file.NumpyActor: fc0..fc{L-1}, ReLU between.
SUPPORTED_ARCHITECTURES = frozenset({ARCHITECTURE_MLP_RELU})

MAX_TENSORS = 64
MAX_NDIM = 4
MAX_FLOATS = 16 * 1024 * 1024  # 64 MiB of float32: far above any actor, far below what hurts a drone
MAX_STRING = 256

_WEIGHTS_DOMAIN = b"uav_duel/ActorWeights/v1\x00"
_EXPLORATION_DOMAIN = b"uav_duel/Exploration/v1\x00"
_SIGNED_DOMAIN = b"uav_duel/learner-signed/v1\x00"

REASONS = (
    "wrong_agent",
    "unsigned",
    "bad_signature",
    "stale_version",
    "architecture",
    "size",
    "nan",
    "shape",
    "tau",
)


class WeightsRejected(ValueError):
    """An update that failed validation; ``reason`` is one of ``REASONS``, the text says why."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


# --- signatures ---------------------------------------------------------------------------------------
def signed_payload(run_id: bytes, payload: bytes) -> bytes:
    """What the learner's Ed25519 signature covers: a domain string, the run id and a canonical payload
    (``weights_payload`` / ``exploration_payload``, each with its own domain)."""
    return _SIGNED_DOMAIN + run_id + payload


def _check_signature(ring: Keyring | None, payload_fn: Any, msg: Any) -> None:
    if ring is None or ring.verify_key is None:
        return  # no keyring: signatures are neither required nor checked (the node said so at start)
    got = bytes(msg.signature)
    if not got:
        raise WeightsRejected("unsigned", "this run's keyring is configured but the message has no signature")
    if not ring.signature_valid(signed_payload(ring.run_id, payload_fn(msg)), got):
        raise WeightsRejected(
            "bad_signature", "the signature is not the learner's Ed25519 signature for this run"
        )


def _sign(ring: Keyring | None, payload_fn: Any, msg: Any) -> None:
    if ring is not None and ring.signing_key is not None:
        msg.signature = array.array("B", ring.sign(signed_payload(ring.run_id, payload_fn(msg))))


# --- canonical payloads -------------------------------------------------------------------------------
def _str(s: str) -> bytes:
    b = s.encode("utf-8")
    return struct.pack("<I", len(b)) + b


def _data_bytes(data: Any) -> bytes:
    """The float32 data as little-endian bytes, whatever container holds it (array.array, numpy, list)."""
    if isinstance(data, array.array) and data.typecode == "f":
        arr = np.frombuffer(data, dtype=np.float32)
    else:
        arr = np.asarray(data, dtype=np.float32)
    return arr.astype("<f4", copy=False).tobytes()


def weights_payload(msg: Any) -> bytes:
    """The canonical byte string of an ActorWeights message (what the learner's signature covers)."""
    parts = [
        _WEIGHTS_DOMAIN,
        _str(msg.agent),
        struct.pack("<I", int(msg.version)),
        _str(msg.algorithm),
        _str(msg.architecture),
        struct.pack("<II", int(msg.obs_dim), int(msg.n_actions)),
        struct.pack("<I", len(msg.tensors)),
    ]
    for t in msg.tensors:
        shape = [int(d) for d in t.shape]
        parts.append(_str(t.name))
        parts.append(struct.pack(f"<I{len(shape)}I", len(shape), *shape))
    data = _data_bytes(msg.data)
    parts.append(struct.pack("<Q", len(data) // 4))
    parts.append(data)
    return b"".join(parts)


def exploration_payload(msg: Any) -> bytes:
    """The canonical byte string of an Exploration message: sequence and the float32 bits of tau_exp."""
    return _EXPLORATION_DOMAIN + struct.pack("<If", int(msg.sequence), float(msg.tau_exp))


# --- ActorWeights -------------------------------------------------------------------------------------
def weights_to_msg(
    agent: str,
    version: int,
    algorithm: str,
    tensors: Mapping[str, np.ndarray],
    architecture: str = ARCHITECTURE_MLP_RELU,
    stamp: Any = None,
    ring: Keyring | None = None,
) -> Any:
    """An ActorWeights message for one actor (tensors in network order: fc0.weight, fc0.bias, ...).

    obs_dim and n_actions are read off the network itself, and the tensors are validated like a receiver
    would, so that a learner cannot publish what every agent would reject. Signed when ``ring`` holds the
    learner's signing key.
    """
    from uav_duel_msgs.msg import ActorWeights, TensorInfo

    if not 0 < int(version) < 2**32:
        raise ValueError(f"version={version} must be in [1, 2**32)")
    arrays = {name: np.ascontiguousarray(t, dtype=np.float32) for name, t in tensors.items()}
    actor = NumpyActor(arrays)  # ValueError for a malformed network or non-finite values
    msg = ActorWeights()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.agent = agent
    msg.version = int(version)
    msg.algorithm = algorithm
    msg.architecture = architecture
    msg.obs_dim = int(actor.obs_dim)
    msg.n_actions = int(actor.n_actions)
    msg.tensors = [TensorInfo(name=name, shape=[int(d) for d in a.shape]) for name, a in arrays.items()]
    data = array.array("f")
    for a in arrays.values():
        data.frombytes(a.astype("<f4", copy=False).tobytes())
    msg.data = data
    _sign(ring, weights_payload, msg)
    return msg


def weights_from_msg(
    msg: Any,
    expected_agent: str,
    expected_obs_dim: int,
    expected_n_actions: int,
    current_version: int = 0,
    ring: Keyring | None = None,
) -> tuple[int, dict[str, np.ndarray]]:
    """Validate an ActorWeights message; returns (version, tensors) or raises WeightsRejected.

    The tensors are fresh arrays (the message's buffer is not aliased) in the message's order, and they
    build a ``NumpyActor`` of the expected observation and action sizes.
    """
    if msg.agent != expected_agent:
        raise WeightsRejected(
            "wrong_agent", f"weights are for {msg.agent!r}, this agent is {expected_agent!r}"
        )
    # Structure and sizes first (issue 22): a forged message is refused before its canonical payload (all of
    # its data) is built for the signature check.
    for what in (msg.algorithm, msg.architecture, *(t.name for t in msg.tensors[: MAX_TENSORS + 1])):
        if len(what) > MAX_STRING:
            raise WeightsRejected("size", f"a name of {len(what)} characters (at most {MAX_STRING})")
    infos: Sequence[Any] = msg.tensors
    if not 0 < len(infos) <= MAX_TENSORS:
        raise WeightsRejected("shape", f"{len(infos)} tensors (1..{MAX_TENSORS} allowed)")
    names = [t.name for t in infos]
    if len(set(names)) != len(names):
        raise WeightsRejected("shape", f"duplicate tensor names in {names}")
    shapes = []
    total = 0
    for t in infos:
        shape = tuple(int(d) for d in t.shape)
        if not 0 < len(shape) <= MAX_NDIM or min(shape) < 1:
            raise WeightsRejected("shape", f"tensor {t.name!r} has shape {list(shape)}")
        shapes.append(shape)
        total += math.prod(shape)
        if total > MAX_FLOATS:
            raise WeightsRejected("size", f"tensors hold more than {MAX_FLOATS} values")
    n_data = len(msg.data)
    if n_data != total:
        raise WeightsRejected("size", f"data has {n_data} values, the tensor shapes need {total}")
    _check_signature(ring, weights_payload, msg)
    version = int(msg.version)
    if version <= current_version:
        raise WeightsRejected(
            "stale_version", f"version {version} is not newer than the flown {current_version}"
        )
    if msg.architecture not in SUPPORTED_ARCHITECTURES:
        raise WeightsRejected(
            "architecture",
            f"architecture {msg.architecture!r} is not one of {sorted(SUPPORTED_ARCHITECTURES)}",
        )
    if int(msg.obs_dim) != expected_obs_dim or int(msg.n_actions) != expected_n_actions:
        raise WeightsRejected(
            "architecture",
            f"obs_dim={msg.obs_dim}, n_actions={msg.n_actions}; "
            f"this agent needs obs_dim={expected_obs_dim}, n_actions={expected_n_actions}",
        )
    if isinstance(msg.data, array.array) and msg.data.typecode == "f":
        flat = np.frombuffer(msg.data, dtype=np.float32).copy()
    else:
        flat = np.asarray(msg.data, dtype=np.float32).copy()
    if not np.isfinite(flat).all():
        raise WeightsRejected("nan", f"data holds {int((~np.isfinite(flat)).sum())} NaN or infinite values")
    tensors: dict[str, np.ndarray] = {}
    offset = 0
    for name, shape in zip(names, shapes, strict=True):
        n = math.prod(shape)
        tensors[name] = flat[offset : offset + n].reshape(shape)
        offset += n
    try:
        actor = NumpyActor(tensors)
    except ValueError as e:
        raise WeightsRejected("shape", f"tensors do not form a {msg.architecture} actor: {e}") from None
    if actor.obs_dim != expected_obs_dim or actor.n_actions != expected_n_actions:
        raise WeightsRejected(
            "architecture",
            f"the network maps {actor.obs_dim} -> {actor.n_actions}, "
            f"this agent needs {expected_obs_dim} -> {expected_n_actions}",
        )
    return version, tensors


# --- Exploration --------------------------------------------------------------------------------------
def exploration_to_msg(
    sequence: int,
    tau_exp: float,
    stamp: Any = None,
    ring: Keyring | None = None,
) -> Any:
    """An Exploration message, signed when ``ring`` holds the learner's signing key."""
    from uav_duel_msgs.msg import Exploration

    if not (math.isfinite(tau_exp) and tau_exp > 0):
        raise ValueError(f"tau_exp={tau_exp} must be finite and > 0")
    if not 0 < int(sequence) < 2**32:
        raise ValueError(f"sequence={sequence} must be in [1, 2**32)")
    msg = Exploration()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.sequence = int(sequence)
    msg.tau_exp = float(tau_exp)
    _sign(ring, exploration_payload, msg)
    return msg


def exploration_from_msg(
    msg: Any, current_sequence: int = 0, ring: Keyring | None = None
) -> tuple[int, float]:
    """Validate an Exploration message; returns (sequence, tau_exp) or raises WeightsRejected."""
    _check_signature(ring, exploration_payload, msg)
    sequence = int(msg.sequence)
    if sequence <= current_sequence:
        raise WeightsRejected(
            "stale_version",
            f"exploration sequence {sequence} is not newer than the applied {current_sequence}",
        )
    tau = float(msg.tau_exp)
    if not (math.isfinite(tau) and tau > 0):
        raise WeightsRejected("tau", f"tau_exp={tau} must be finite and > 0")
    # The float32 that the signature covers, not a float64 that differs in the last bits.
    return sequence, float(np.float32(tau))
