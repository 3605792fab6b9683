"""Safe checkpoints: safetensors for tensors, JSON for everything else, never pickle.

A checkpoint is a directory:

    state.json             {"format": "uav-duel-checkpoint", "format_version": 1, "files": {name: sha256},
                            "state": {...}}   counters, config, schedule, numpy RNG states (JSON-able)
    tensors.safetensors    networks, target networks, Adam states (flattened "actor_opt.<i>.exp_avg"...),
                           torch generator states (uint8 tensors)
    buffer.safetensors     optional: the replay buffer's rows (oldest first) + its ring metadata in JSON

Why this shape: safetensors cannot execute code on load (torch.load of a pickle can), JSON keeps the
non-tensor state readable, and the SHA-256 of every data file in state.json turns a truncated or
bit-flipped file into a clear refusal instead of a silently different run. Writes go to a temporary
directory that is renamed into place, so a crash mid-write never leaves a half checkpoint under the name.
A resumed run with the buffer included continues bit-for-bit (tests/learner/test_checkpoint.py).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

FORMAT_NAME = "uav-duel-checkpoint"
FORMAT_VERSION = 1
STATE_FILE = "state.json"
TENSORS_FILE = "tensors.safetensors"
BUFFER_FILE = "buffer.safetensors"
MAX_STATE_BYTES = 64 * 1024 * 1024


class CheckpointError(ValueError):
    """A checkpoint that cannot be used: missing, corrupt, foreign or inconsistent (message says which)."""


@dataclass
class Checkpoint:
    """What `load_checkpoint` returns: tensors, JSON state, and the buffer arrays if they were saved."""

    path: Path
    tensors: dict[str, torch.Tensor]
    state: dict[str, Any]
    buffer: dict[str, np.ndarray] | None


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def save_checkpoint(
    path: str | Path,
    tensors: dict[str, torch.Tensor],
    state: dict[str, Any],
    buffer: dict[str, np.ndarray] | None = None,
) -> Path:
    """Write a checkpoint directory atomically (replacing an existing one of the same name)."""
    from safetensors.numpy import save_file as save_np
    from safetensors.torch import save_file as save_torch

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
    try:
        save_torch({k: v.detach().contiguous() for k, v in tensors.items()}, str(tmp / TENSORS_FILE))
        files = {TENSORS_FILE: _sha256(tmp / TENSORS_FILE)}
        if buffer is not None:
            save_np({k: np.ascontiguousarray(v) for k, v in buffer.items()}, str(tmp / BUFFER_FILE))
            files[BUFFER_FILE] = _sha256(tmp / BUFFER_FILE)
        doc = {"format": FORMAT_NAME, "format_version": FORMAT_VERSION, "files": files, "state": state}
        (tmp / STATE_FILE).write_text(json.dumps(doc, indent=1, allow_nan=True))
        if path.exists():
            old = path.with_name(f".{path.name}.old")
            if old.exists():
                shutil.rmtree(old)
            os.replace(path, old)
            os.replace(tmp, path)
            shutil.rmtree(old)
        else:
            os.replace(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return path


def load_checkpoint(path: str | Path) -> Checkpoint:
    """Read and verify a checkpoint directory; CheckpointError on anything missing, corrupt or foreign."""
    from safetensors import SafetensorError
    from safetensors.numpy import load as load_np
    from safetensors.torch import load as load_torch

    path = Path(path)
    state_path = path / STATE_FILE
    if not state_path.is_file():
        raise CheckpointError(f"{path}: no {STATE_FILE}: not a checkpoint directory")
    if state_path.stat().st_size > MAX_STATE_BYTES:
        raise CheckpointError(f"{state_path}: larger than {MAX_STATE_BYTES} bytes")
    try:
        doc = json.loads(state_path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise CheckpointError(f"{state_path}: not valid JSON: {e}") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT_NAME:
        raise CheckpointError(f"{state_path}: format is not {FORMAT_NAME!r}")
    if doc.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"{state_path}: format_version {doc.get('format_version')!r}, expected {FORMAT_VERSION}"
        )
    files, state = doc.get("files"), doc.get("state")
    if not isinstance(files, dict) or TENSORS_FILE not in files or not isinstance(state, dict):
        raise CheckpointError(f"{state_path}: missing 'files' (with {TENSORS_FILE}) or 'state'")
    unknown = sorted(set(files) - {TENSORS_FILE, BUFFER_FILE})
    if unknown:
        raise CheckpointError(f"{state_path}: unknown data files {unknown}")
    blobs: dict[str, bytes] = {}
    for name, digest in files.items():
        fp = path / name
        if not fp.is_file():
            raise CheckpointError(f"{path}: {name} is listed but missing")
        data = fp.read_bytes()
        if hashlib.sha256(data).hexdigest() != digest:
            raise CheckpointError(f"{fp}: SHA-256 mismatch: the file is corrupt or was changed")
        blobs[name] = data
    try:
        tensors = load_torch(blobs[TENSORS_FILE])
        buffer = load_np(blobs[BUFFER_FILE]) if BUFFER_FILE in blobs else None
    except (SafetensorError, ValueError, TypeError) as e:
        raise CheckpointError(f"{path}: not valid safetensors: {e}") from None
    return Checkpoint(path=path, tensors=tensors, state=state, buffer=buffer)


def rng_state(rng: np.random.Generator) -> dict[str, Any]:
    """JSON-able state of a numpy Generator (its bit generator's state dict)."""
    return rng.bit_generator.state


def restore_rng(state: Any, what: str) -> np.random.Generator:
    """A numpy Generator in `state` (from `rng_state`); CheckpointError naming `what` if it is malformed."""
    if not isinstance(state, dict) or state.get("bit_generator") != "PCG64":
        raise CheckpointError(f"{what}: expected a PCG64 generator state")
    rng = np.random.default_rng()
    try:
        rng.bit_generator.state = state
    except (TypeError, ValueError, KeyError) as e:
        raise CheckpointError(f"{what}: invalid generator state: {e}") from None
    return rng
