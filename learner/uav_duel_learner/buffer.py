"""Replay buffer: a numpy ring of joint transitions (all UAVs of one arena step per row).

A row holds what the centralised critic needs (CTDE): the observations of every UAV, red and blue, at t
and t+1, every UAV's action and reward, the episode-end flags (terminated: no bootstrap; truncated: the
time limit, bootstrapped) and the policy version that chose each action (0 = a scripted/random pilot).
Insertion is batched (`add` takes S rows at once: one arena step of E parallel arenas, or one transition
batch message) because per-row Python would cost more than the update itself. Sampling draws indices from
a caller-owned `numpy.random.Generator`, so a checkpointed generator reproduces the same batches.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

FIELDS = ("obs", "actions", "rewards", "next_obs", "terminated", "truncated", "versions")


class ReplayBuffer:
    """Ring buffer of `capacity` joint transitions for `n_agents` UAVs with `obs_dim`-D observations."""

    def __init__(self, capacity: int, n_agents: int, obs_dim: int) -> None:
        if capacity < 1:
            raise ValueError(f"capacity: {capacity} must be >= 1")
        self.capacity, self.n_agents, self.obs_dim = int(capacity), int(n_agents), int(obs_dim)
        a, o = self.n_agents, self.obs_dim
        self.obs = np.zeros((capacity, a, o), np.float32)
        self.actions = np.zeros((capacity, a), np.uint8)
        self.rewards = np.zeros((capacity, a), np.float32)
        self.next_obs = np.zeros((capacity, a, o), np.float32)
        self.terminated = np.zeros((capacity,), np.bool_)
        self.truncated = np.zeros((capacity,), np.bool_)
        self.versions = np.zeros((capacity, a), np.uint32)
        self.pos = 0  # next row to write
        self.size = 0
        self.total = 0  # rows ever added (for "most recent" windows and stats)

    def __len__(self) -> int:
        return self.size

    def add(
        self,
        obs: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        next_obs: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray,
        versions: np.ndarray | None = None,
    ) -> None:
        """Append S transitions: obs/next_obs (S, A, O), actions/rewards/versions (S, A), flags (S,)."""
        s = int(np.shape(obs)[0])
        a, o = self.n_agents, self.obs_dim
        expect = {
            "obs": (s, a, o),
            "actions": (s, a),
            "rewards": (s, a),
            "next_obs": (s, a, o),
            "terminated": (s,),
            "truncated": (s,),
            "versions": (s, a),
        }
        arrays = {
            "obs": obs,
            "actions": actions,
            "rewards": rewards,
            "next_obs": next_obs,
            "terminated": terminated,
            "truncated": truncated,
            "versions": np.zeros((s, a), np.uint32) if versions is None else versions,
        }
        for name, shape in expect.items():
            if np.shape(arrays[name]) != shape:
                raise ValueError(f"{name}: shape {np.shape(arrays[name])}, expected {shape}")
        act = np.asarray(actions)
        if act.size and (act.min() < 0 or act.max() > 255):
            raise ValueError("actions: values must fit uint8")
        for name in ("obs", "rewards", "next_obs"):
            if not np.isfinite(arrays[name]).all():
                raise ValueError(f"{name}: non-finite values")
        if s == 0:
            return
        if s > self.capacity:  # only the last `capacity` rows survive anyway
            arrays = {k: np.asarray(v)[-self.capacity :] for k, v in arrays.items()}
            self.total += s - self.capacity
            s = self.capacity
        idx = (self.pos + np.arange(s)) % self.capacity
        for name in FIELDS:
            getattr(self, name)[idx] = arrays[name]
        self.pos = int((self.pos + s) % self.capacity)
        self.size = min(self.size + s, self.capacity)
        self.total += s

    def sample_indices(
        self, batch_size: int, rng: np.random.Generator, recent: int | None = None
    ) -> np.ndarray:
        """Uniform row indices; with `recent`, only among the `recent` newest rows."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty buffer")
        n = self.size if recent is None else max(1, min(int(recent), self.size))
        back = rng.integers(1, n + 1, size=batch_size)  # 1 = newest row
        return (self.pos - back) % self.capacity

    def sample(
        self, batch_size: int, rng: np.random.Generator, recent: int | None = None
    ) -> dict[str, torch.Tensor]:
        """A batch as torch tensors: obs/next_obs float32 (B, A, O), actions int64 (B, A),
        rewards float32 (B, A), terminated/truncated float32 (B,), versions int64 (B, A)."""
        idx = self.sample_indices(batch_size, rng, recent)
        return self.batch_at(idx)

    def batch_at(self, idx: np.ndarray) -> dict[str, torch.Tensor]:
        return {
            "obs": torch.from_numpy(self.obs[idx]),
            "actions": torch.from_numpy(self.actions[idx].astype(np.int64)),
            "rewards": torch.from_numpy(self.rewards[idx]),
            "next_obs": torch.from_numpy(self.next_obs[idx]),
            "terminated": torch.from_numpy(self.terminated[idx].astype(np.float32)),
            "truncated": torch.from_numpy(self.truncated[idx].astype(np.float32)),
            "versions": torch.from_numpy(self.versions[idx].astype(np.int64)),
        }

    # --- checkpoint support ------------------------------------------------------------------------------
    def state_arrays(self) -> dict[str, np.ndarray]:
        """The filled rows in insertion order (oldest first), for saving."""
        order = (self.pos - self.size + np.arange(self.size)) % self.capacity
        return {name: np.ascontiguousarray(getattr(self, name)[order]) for name in FIELDS}

    def state_meta(self) -> dict[str, Any]:
        return {"capacity": self.capacity, "n_agents": self.n_agents, "obs_dim": self.obs_dim,
                "size": self.size, "pos": self.pos, "total": self.total}  # fmt: skip

    def load_state(self, meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        """Restore exactly (same rows at the same ring positions), validating shapes."""
        for key in ("capacity", "n_agents", "obs_dim"):
            if meta.get(key) != getattr(self, key):
                raise ValueError(
                    f"buffer.{key}: checkpoint has {meta.get(key)!r}, buffer {getattr(self, key)!r}"
                )
        size, pos, total = meta.get("size"), meta.get("pos"), meta.get("total")
        if not (isinstance(size, int) and 0 <= size <= self.capacity):
            raise ValueError(f"buffer.size: {size!r} invalid")
        if not (isinstance(pos, int) and 0 <= pos < self.capacity):
            raise ValueError(f"buffer.pos: {pos!r} invalid")
        if not (isinstance(total, int) and total >= size):
            raise ValueError(f"buffer.total: {total!r} invalid")
        dtypes = {name: getattr(self, name).dtype for name in FIELDS}
        for name in FIELDS:
            arr = arrays.get(name)
            want = (size, *getattr(self, name).shape[1:])
            if arr is None or arr.shape != want or arr.dtype != dtypes[name]:
                got = None if arr is None else (arr.shape, arr.dtype)
                raise ValueError(f"buffer.{name}: checkpoint has {got}, expected {(want, dtypes[name])}")
        order = (pos - size + np.arange(size)) % self.capacity
        for name in FIELDS:
            getattr(self, name)[order] = arrays[name]
        self.size, self.pos, self.total = size, pos, total
