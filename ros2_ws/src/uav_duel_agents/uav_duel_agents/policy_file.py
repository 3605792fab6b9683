"""The actor policy file: trained red actors in one safetensors file, flown with numpy alone.

Pure (numpy + safetensors, no torch, no ROS): an agent that only flies never imports torch. The format is
documented for users in docs/policy-file.md (with a numpy-only loader); in short:

- a safetensors file (8-byte little-endian header length, JSON header, raw little-endian data), so
  loading it never executes code from the file (unlike pickle / torch.load);
- tensor keys "<actor>/fc<l>.weight" (out, in) and "<actor>/fc<l>.bias" (out,), float32, for l = 0..L-1:
  a ReLU MLP from the local observation to action logits ("mlp-relu", the naming contract shared with the
  learner's `export_actor_tensors` and the ActorWeights messages);
- `__metadata__`: every value a JSON string. Required: "format" ("uav-duel-policy"), "format_version" (2;
  version 1 files still load), "actors" (the actor names in order), "architecture", and since version 2
  "features": the actor's feature function, applied to the local observation and the UAV's own cooldown
  before fc0 (`uav_duel_sim.core.features`: {"name": "raw"} = the observation itself, all a version 1 file
  can hold, or {"name": "ego-v1", "n_team", "n_opp", "t_cool"}); written by the learner's exporter: "algorithm",
  "obs_layout", "action_map", "provenance" (command, seed, episodes, git commit, date) and any other
  JSON-able entries.

Every malformed input (not safetensors, wrong format/version, unknown keys, shapes that do not chain,
non-float32 or non-finite values, bad metadata) raises `PolicyFileError` (a ValueError) naming what is wrong.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from uav_duel_sim.core.features import RAW, FeatureSpec
from uav_duel_sim.core.pilots import PILOTS

FORMAT_NAME = "uav-duel-policy"
FORMAT_VERSION = 2
READABLE_VERSIONS = (1, 2)  # version 1: no "features" entry, the actors read the raw observation
ARCHITECTURE = "mlp-relu"
MAX_FILE_BYTES = 256 * 1024 * 1024  # far above any actor; refuses to read an absurd file into memory
MAX_LAYERS = 16
MAX_WIDTH = 65536

_ACTOR_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_\-]{0,63}$")
_TENSOR_NAME = re.compile(r"^fc(0|[1-9][0-9]?)\.(weight|bias)$")


FLIGHT_MODES = ("greedy", "sample")
# An agent's `flight` (the agent node's parameter, the swarm file's key): as its file says, or forced.
FLIGHTS = ("file", *FLIGHT_MODES)
# What an agent flies (its `policy`): a learnt actor, any pilot of the core, a schedule, or a person's commands.
POLICIES = ("actor", *PILOTS, "schedule", "human")


def flight_of(metadata: dict[str, Any]) -> tuple[str, float]:
    """(mode, tau) a policy file asks its team to be flown with (its "flight" metadata: docs/policy-file.md);
    a file without it was trained to be flown greedily (the MADDPG family's evaluation). ValueError if the
    metadata is malformed."""
    fl = metadata.get("flight") if isinstance(metadata, dict) else None
    if fl is None:
        return "greedy", 1.0
    if not isinstance(fl, dict):
        raise ValueError(f"flight: {fl!r} must be an object")
    mode, tau = fl.get("mode", "greedy"), fl.get("tau", 1.0)
    if mode not in FLIGHT_MODES:
        raise ValueError(f"flight.mode: {mode!r} is not one of {FLIGHT_MODES}")
    if isinstance(tau, bool) or not isinstance(tau, int | float) or not (math.isfinite(tau) and tau > 0):
        raise ValueError(f"flight.tau: {tau!r} must be a finite number > 0")
    return mode, float(tau)


class PolicyFileError(ValueError):
    """A policy file or actor tensor set that cannot be flown (the message says what and where)."""


class NumpyActor:
    """A ReLU MLP actor: local observation -> (features ->) action logits, forward pass in numpy.

    `tensors` maps "fc0.weight" (h0, in_dim), "fc0.bias" (h0,), ..., "fc{L-1}.weight" (n_actions, h_{L-2}),
    "fc{L-1}.bias" (n_actions,). Validated on construction (names, chained shapes, finite float values);
    copies are kept transposed and C-contiguous so one forward pass is L small matmuls. `features` (None or
    "raw": in_dim is the observation's length) is applied to the observation and the UAV's cooldown first.
    """

    def __init__(self, tensors: dict[str, np.ndarray], features: FeatureSpec | None = None) -> None:
        if not isinstance(tensors, dict) or not tensors:
            raise PolicyFileError("actor tensors: expected a non-empty dict of name -> array")
        for name in tensors:
            if not isinstance(name, str) or not _TENSOR_NAME.match(name):
                raise PolicyFileError(
                    f"actor tensors: unexpected name {name!r} (want fc<l>.weight / fc<l>.bias)"
                )
        n_layers = len(tensors) // 2
        expected = {f"fc{l}.{k}" for l in range(n_layers) for k in ("weight", "bias")}  # noqa: E741
        if len(tensors) % 2 or set(tensors) != expected:
            missing = sorted(expected - set(tensors))
            raise PolicyFileError(
                f"actor tensors: names must be fc0..fc{n_layers - 1} weight+bias; missing {missing}"
            )
        if n_layers > MAX_LAYERS:
            raise PolicyFileError(f"actor tensors: {n_layers} layers, at most {MAX_LAYERS}")
        self._wt: list[np.ndarray] = []  # (in, out), C-contiguous: h @ wt
        self._b: list[np.ndarray] = []
        prev: int | None = None
        for layer in range(n_layers):
            w = _as_float32(tensors[f"fc{layer}.weight"], f"fc{layer}.weight")
            b = _as_float32(tensors[f"fc{layer}.bias"], f"fc{layer}.bias")
            if w.ndim != 2 or min(w.shape) < 1 or max(w.shape) > MAX_WIDTH:
                raise PolicyFileError(f"fc{layer}.weight: shape {w.shape}, expected (out, in)")
            if b.shape != (w.shape[0],):
                raise PolicyFileError(f"fc{layer}.bias: shape {b.shape}, expected ({w.shape[0]},)")
            if prev is not None and w.shape[1] != prev:
                raise PolicyFileError(f"fc{layer}.weight: input size {w.shape[1]} != previous output {prev}")
            prev = w.shape[0]
            self._wt.append(np.ascontiguousarray(w.T))
            self._b.append(b.copy())
        self._hidden = list(zip(self._wt[:-1], self._b[:-1], strict=True))
        self._out_wt, self._out_b = self._wt[-1], self._b[-1]
        self.in_dim = int(self._wt[0].shape[0])
        self.features = features if features is not None else FeatureSpec(RAW)
        self._feat = None if self.features.name == RAW else self.features
        if self._feat is not None and self._feat.dim != self.in_dim:
            raise PolicyFileError(
                f"fc0.weight: input size {self.in_dim}, but features {self._feat.name} give {self._feat.dim}"
            )
        self.obs_dim = self.in_dim if self._feat is None else self._feat.obs_dim
        self._obs_shape = (self.obs_dim,)
        self.n_actions = int(self._wt[-1].shape[1])
        self.sizes = (self.obs_dim, *(int(w.shape[1]) for w in self._wt))

    def tensors(self) -> dict[str, np.ndarray]:
        """The network under the naming contract (fresh float32 copies)."""
        out: dict[str, np.ndarray] = {}
        for layer, (wt, b) in enumerate(zip(self._wt, self._b, strict=True)):
            out[f"fc{layer}.weight"] = np.ascontiguousarray(wt.T)
            out[f"fc{layer}.bias"] = b.copy()
        return out

    def logits(self, obs: np.ndarray, cooldown: Any = None) -> np.ndarray:
        """Logits for one observation (obs_dim,) -> (n_actions,) or a batch (N, obs_dim) -> (N, n_actions);
        `cooldown`: the UAV's own cooldown in steps (scalar or (N,); None: ready), read by the features."""
        h = np.asarray(obs, dtype=np.float32)
        if h.shape != self._obs_shape and (h.ndim != 2 or h.shape[1] != self.obs_dim):
            raise ValueError(f"obs: shape {h.shape}, expected ({self.obs_dim},) or (N, {self.obs_dim})")
        if self._feat is not None:
            h = self._feat.apply(h, cooldown)
        dot, add, maximum = np.dot, np.add, np.maximum  # locals: this loop is the agent's hot path
        for wt, b in self._hidden:
            h = dot(h, wt)
            add(h, b, out=h)
            maximum(h, 0.0, out=h)
        h = dot(h, self._out_wt)
        add(h, self._out_b, out=h)
        return h

    def greedy(self, obs: np.ndarray, cooldown: Any = None) -> int | np.ndarray:
        """argmax of the logits: an int for one observation, an int64 array for a batch."""
        lg = self.logits(obs, cooldown)
        return int(lg.argmax()) if lg.ndim == 1 else lg.argmax(-1)

    def sample(
        self, obs: np.ndarray, tau: float, rng: np.random.Generator, cooldown: Any = None
    ) -> int | np.ndarray:
        """A sample of softmax(logits / tau) (Gumbel-max): an int for one observation, an array for a batch."""
        a, _ = self._draw(obs, tau, rng, with_log_prob=False, cooldown=cooldown)
        return int(a) if a.ndim == 0 else a

    def sample_with_log_prob(
        self, obs: np.ndarray, tau: float, rng: np.random.Generator, cooldown: Any = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """`sample` for a batch (N, obs_dim), with each action's log softmax(logits / tau) (N,) float32.

        The same draws as `sample` (the same actions for the same generator state); the log-probability
        is the behaviour policy's, for on-policy learners (<= 0: computed as z_a - logsumexp(z)).
        """
        a, log_prob = self._draw(obs, tau, rng, with_log_prob=True, cooldown=cooldown)
        return a, log_prob  # type: ignore[return-value]

    def _draw(
        self, obs: np.ndarray, tau: float, rng: np.random.Generator, with_log_prob: bool, cooldown: Any = None
    ) -> tuple[np.ndarray, np.ndarray | None]:
        if not (isinstance(tau, int | float) and math.isfinite(tau) and tau > 0):
            raise ValueError(f"tau: {tau!r} must be a finite number > 0")
        z = self.logits(obs, cooldown) / np.float32(tau)
        g = -np.log(-np.log(rng.random(z.shape, dtype=np.float32).clip(1e-12, None)))  # Gumbel noise
        # Actions first: numpy reduces a short last axis slowly, the leading axis in long elementwise loops
        # (the sampling of 512 observations took ~2x less). The noise is drawn in (..., actions) order.
        zt = np.ascontiguousarray(np.moveaxis(z, -1, 0))
        a = (zt + np.moveaxis(g, -1, 0)).argmax(0)
        if not with_log_prob:
            return a, None
        top = np.maximum.reduce(zt, axis=0)
        lse = top + np.log(np.add.reduce(np.exp(zt - top), axis=0))
        return a, np.take_along_axis(zt, a[None], 0)[0] - lse


def _as_float32(a: Any, name: str) -> np.ndarray:
    arr = np.asarray(a)
    if arr.dtype.kind != "f":
        raise PolicyFileError(f"{name}: dtype {arr.dtype}, expected floating point (float32)")
    arr = arr.astype(np.float32, copy=False)
    if not np.isfinite(arr).all():
        raise PolicyFileError(f"{name}: non-finite values (NaN or inf)")
    return arr


@dataclass
class PolicyFile:
    """A loaded policy file: actors by name, in file order, and the decoded metadata."""

    actors: dict[str, NumpyActor]
    metadata: dict[str, Any] = field(default_factory=dict)


def save_policy(
    path: str | Path,
    actors: dict[str, dict[str, np.ndarray]],
    metadata: dict[str, Any],
    features: FeatureSpec | None = None,
) -> None:
    """Write actors (name -> contract tensors) and metadata (JSON-able values) as a policy file.

    "format", "format_version", "actors", "architecture" and "features" (the actors' feature function;
    None: raw) are filled in here (a caller's value for them is refused rather than silently replaced). Written to a temporary name and renamed, so a crash never
    leaves a half-written policy under the final name.
    """
    from safetensors.numpy import save_file

    if not isinstance(actors, dict) or not actors:
        raise PolicyFileError("actors: expected a non-empty dict of name -> tensors")
    reserved = {"format", "format_version", "actors", "architecture", "features"}
    spec = features if features is not None else FeatureSpec(RAW)
    clash = sorted(reserved & set(metadata))
    if clash:
        raise PolicyFileError(f"metadata: {clash} are written by save_policy itself")
    flat: dict[str, np.ndarray] = {}
    arch: dict[str, Any] = {}
    for name, tensors in actors.items():
        if not isinstance(name, str) or not _ACTOR_NAME.match(name):
            raise PolicyFileError(f"actor name {name!r}: letters, digits, '_' or '-', starting with a letter")
        actor = NumpyActor(tensors, spec)  # validates (and the features against fc0)
        arch[name] = {"type": ARCHITECTURE, "sizes": list(actor.sizes)}
        for k, v in actor.tensors().items():
            flat[f"{name}/{k}"] = v
    meta = {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "actors": list(actors),
        "architecture": arch,
        "features": {"name": RAW} if spec.name == RAW else spec.to_dict(),
        **metadata,
    }
    try:
        header = {str(k): json.dumps(v, sort_keys=True, allow_nan=False) for k, v in meta.items()}
    except (TypeError, ValueError) as e:
        raise PolicyFileError(f"metadata: not JSON-able: {e}") from None
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    save_file(flat, str(tmp), metadata=header)
    tmp.replace(path)


def load_policy(path: str | Path) -> PolicyFile:
    """Read and validate a policy file; PolicyFileError on anything malformed (never executes file content)."""
    path = Path(path)
    try:
        size = path.stat().st_size
    except OSError as e:
        raise PolicyFileError(f"{path}: cannot read: {e.strerror}") from None
    if size > MAX_FILE_BYTES:
        raise PolicyFileError(f"{path}: {size} bytes, larger than the {MAX_FILE_BYTES} a policy may have")
    data = path.read_bytes()
    return parse_policy(data, str(path))


def parse_policy(data: bytes, where: str = "policy") -> PolicyFile:
    """Validate and decode policy-file bytes (see `load_policy`)."""
    from safetensors import SafetensorError
    from safetensors.numpy import load

    if len(data) < 8:
        raise PolicyFileError(f"{where}: {len(data)} bytes, too short for a safetensors file")
    n = int.from_bytes(data[:8], "little")
    if n < 2 or 8 + n > len(data):
        raise PolicyFileError(f"{where}: header length {n} does not fit the {len(data)}-byte file")
    try:
        header = json.loads(data[8 : 8 + n])
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise PolicyFileError(f"{where}: header is not JSON: {e}") from None
    if not isinstance(header, dict):
        raise PolicyFileError(f"{where}: header is not a JSON object")
    raw_meta = header.get("__metadata__")
    if not isinstance(raw_meta, dict) or not all(isinstance(v, str) for v in raw_meta.values()):
        raise PolicyFileError(f"{where}: no __metadata__ of strings: not a {FORMAT_NAME} file")
    meta: dict[str, Any] = {}
    for k, v in raw_meta.items():
        try:
            meta[k] = json.loads(v)
        except json.JSONDecodeError:
            raise PolicyFileError(f"{where}: metadata {k!r} is not a JSON string") from None
    if meta.get("format") != FORMAT_NAME:
        raise PolicyFileError(f"{where}: format {meta.get('format')!r}, expected {FORMAT_NAME!r}")
    version = meta.get("format_version")
    if isinstance(version, bool) or version not in READABLE_VERSIONS:
        raise PolicyFileError(
            f"{where}: format_version {version!r}, this reader knows {list(READABLE_VERSIONS)}"
        )
    spec = FeatureSpec(RAW)
    if version >= 2:
        feat = meta.get("features")
        try:
            spec = FeatureSpec(RAW) if feat == {"name": RAW} else FeatureSpec.from_dict(feat)
        except (TypeError, ValueError) as e:
            raise PolicyFileError(f"{where}: metadata 'features': {e}") from None
    names = meta.get("actors")
    if (
        not isinstance(names, list)
        or not names
        or not all(isinstance(a, str) and _ACTOR_NAME.match(a) for a in names)
    ):
        raise PolicyFileError(f"{where}: metadata 'actors' must be a non-empty list of actor names")
    if len(set(names)) != len(names):
        raise PolicyFileError(f"{where}: metadata 'actors' has duplicates")
    for key, info in header.items():
        if key == "__metadata__":
            continue
        if not isinstance(info, dict) or info.get("dtype") != "F32":
            raise PolicyFileError(f"{where}: tensor {key!r} is not float32")
    try:
        arrays = load(data)
    except (SafetensorError, ValueError, TypeError) as e:
        raise PolicyFileError(f"{where}: not a valid safetensors file: {e}") from None
    grouped: dict[str, dict[str, np.ndarray]] = {a: {} for a in names}
    for key, arr in arrays.items():
        actor, sep, tname = key.partition("/")
        if not sep or actor not in grouped:
            raise PolicyFileError(f"{where}: tensor {key!r} belongs to no listed actor {names}")
        grouped[actor][tname] = arr
    actors: dict[str, NumpyActor] = {}
    arch = meta.get("architecture")
    if not isinstance(arch, dict):
        raise PolicyFileError(f"{where}: metadata 'architecture' must be an object per actor")
    for name in names:
        try:
            actor = NumpyActor(grouped[name], spec)
        except PolicyFileError as e:
            raise PolicyFileError(f"{where}: actor {name!r}: {e}") from None
        info = arch.get(name)
        if (
            not isinstance(info, dict)
            or info.get("type") != ARCHITECTURE
            or info.get("sizes") != list(actor.sizes)
        ):
            raise PolicyFileError(
                f"{where}: actor {name!r}: architecture {info!r} does not match its tensors {list(actor.sizes)}"
            )
        actors[name] = actor
    return PolicyFile(actors=actors, metadata=meta)


def set_metadata(path: str | Path, key: str, value: Any) -> None:
    """Record one JSON-able metadata entry in an existing policy file (e.g. the panel's "panel" result).

    Every tensor and every other entry is kept byte for byte (whatever the format version); the file is
    validated before and after (`load_policy`) and replaced atomically (temporary name, then rename)."""
    from safetensors.numpy import load, save_file

    if key in ("format", "format_version", "actors", "architecture", "features"):
        raise PolicyFileError(f"metadata: {key!r} is the file's own")
    path = Path(path)
    load_policy(path)  # refuse to rewrite a file that is not a valid policy
    data = path.read_bytes()
    n = int.from_bytes(data[:8], "little")
    header = dict(json.loads(data[8 : 8 + n])["__metadata__"])
    try:
        header[key] = json.dumps(value, sort_keys=True, allow_nan=False)
    except (TypeError, ValueError) as e:
        raise PolicyFileError(f"metadata {key!r}: not JSON-able: {e}") from None
    tmp = path.with_name(path.name + ".tmp")
    save_file(load(data), str(tmp), metadata=header)
    load_policy(tmp)
    tmp.replace(path)


def panel_of(metadata: dict[str, Any]) -> str | None:
    """One line for the panel result a policy file records (its "panel" metadata, written by
    `python -m uav_duel_learner.panel --write-metadata`; docs/policy-file.md), None if it has none."""
    pan = metadata.get("panel") if isinstance(metadata, dict) else None
    if not isinstance(pan, dict):
        return None
    try:
        lo, hi = pan["worst_wilson"]
        return (f"panel ({pan['games']} games a cell, {pan['date']}, commit {str(pan['commit'])[:10]}): worst case "
                f"{pan['worst']:.2f} [{lo:.2f}, {hi:.2f}] ({pan['worst_cell']}), held-out worst "
                f"{pan['held_out_worst']:.2f}, per side red {pan['side_worst']['red']:.2f} / blue "
                f"{pan['side_worst']['blue']:.2f}")  # fmt: skip
    except (KeyError, TypeError, ValueError):
        return "panel: malformed metadata entry"
