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

FIELDS = ("obs", "actions", "rewards", "next_obs", "terminated", "truncated", "versions", "horizons")
OPTIONAL_FIELDS = {"horizons": 1}  # absent in older checkpoints: filled with this value on load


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
        # Reward steps summed into the row (n-step returns; 1 = a plain transition): the TD target
        # discounts the bootstrap by gamma ** horizon.
        self.horizons = np.ones((capacity,), np.uint8)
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
        horizons: np.ndarray | None = None,
    ) -> None:
        """Append S transitions: obs/next_obs (S, A, O), actions/rewards/versions (S, A), flags (S,), and
        horizons (S,) (reward steps summed into each row, default 1)."""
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
            "horizons": (s,),
        }
        arrays = {
            "obs": obs,
            "actions": actions,
            "rewards": rewards,
            "next_obs": next_obs,
            "terminated": terminated,
            "truncated": truncated,
            "versions": np.zeros((s, a), np.uint32) if versions is None else versions,
            "horizons": np.ones((s,), np.uint8) if horizons is None else horizons,
        }
        for name, shape in expect.items():
            if np.shape(arrays[name]) != shape:
                raise ValueError(f"{name}: shape {np.shape(arrays[name])}, expected {shape}")
        act = np.asarray(actions)
        if act.size and (act.min() < 0 or act.max() > 255):
            raise ValueError("actions: values must fit uint8")
        hor = np.asarray(arrays["horizons"])
        if hor.size and (hor.min() < 1 or hor.max() > 255):
            raise ValueError("horizons: values must be in [1, 255]")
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
            "horizons": torch.from_numpy(self.horizons[idx].astype(np.float32)),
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
        arrays = dict(arrays)
        for name, fill in OPTIONAL_FIELDS.items():
            if name not in arrays:
                arrays[name] = np.full(
                    (size, *getattr(self, name).shape[1:]), fill, getattr(self, name).dtype
                )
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


class NStepAccumulator:
    """n-step transitions from consecutive steps of E lockstep arenas (the headless trainer's collection).

    Push one step at a time (obs/next_obs (E, A, O), actions/rewards/versions (E, A), flags (E,)); once n
    steps are held, the oldest comes out as (o_t, a_t, sum_k gamma^k r_{t+k}, o_{t+n}, ...) with horizon n.
    The sum stops early at a terminated step (nothing after it), and at an episode end (terminated or
    truncated) every held step comes out with the horizon it has (the TD target bootstraps with gamma ** h,
    so a truncated episode still bootstraps). n = 1 is the plain transition.
    """

    def __init__(self, n: int, gamma: float) -> None:
        if n < 1 or n > 255:
            raise ValueError(f"n_step: {n} must be in [1, 255]")
        self.n, self.gamma = int(n), float(gamma)
        self.steps: list[tuple[np.ndarray, ...]] = []

    def push(
        self,
        obs: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        next_obs: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray,
        versions: np.ndarray,
    ) -> list[dict[str, np.ndarray]]:
        """Add one step; returns the transitions (batches of E rows, ReplayBuffer.add keywords) now due."""
        self.steps.append((obs, actions, rewards, next_obs, terminated, truncated, versions))
        if np.any(terminated) or np.any(truncated):  # lockstep arenas end together: flush all
            out = [self._emit(i) for i in range(len(self.steps))]
            self.steps = []
            return out
        if len(self.steps) < self.n:
            return []
        out = [self._emit(0)]
        self.steps.pop(0)
        return out

    def _emit(self, start: int) -> dict[str, np.ndarray]:
        obs, actions, rew0, _, _, _, versions = self.steps[start]
        e = rew0.shape[0]
        total = np.zeros_like(rew0, dtype=np.float64)
        alive = np.ones(e, bool)  # the sum goes on until the step after a termination
        horizon = np.zeros(e, np.int64)
        next_obs = np.array(self.steps[start][3])
        term = np.zeros(e, bool)
        trunc = np.zeros(e, bool)
        for k, (_, _, r, nobs, te, tr, _) in enumerate(self.steps[start : start + self.n]):
            total[alive] += (self.gamma**k) * r[alive]
            horizon[alive] = k + 1
            next_obs[alive] = nobs[alive]
            term[alive] = te[alive]
            trunc[alive] = tr[alive]
            alive &= ~np.asarray(te, bool)
        return {"obs": obs, "actions": actions, "rewards": total.astype(np.float32), "next_obs": next_obs,
                "terminated": term, "truncated": trunc, "versions": versions,
                "horizons": horizon.astype(np.uint8)}  # fmt: skip
