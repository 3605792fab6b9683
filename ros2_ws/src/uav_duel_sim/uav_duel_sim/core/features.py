"""Actor input features: what a trained actor computes from its own observation before its MLP.

A policy file names its feature function (docs/policy-file.md, format version 2), and every place that
flies an actor (agent nodes, the evaluation, the learner's training) calls `FeatureSpec.apply` on the UAV's
14-D local observation (observation.py) and its own weapon cooldown. Pure numpy: the learner computes
the features of a rollout here too, so training and flight share one definition.

- ``raw``: the observation itself (format version 1 files; the MADDPG family, MAPPO by default).
- ``ego-v1`` (issue 24, "actor inputs a UAV can compute itself and a linear map cannot"): own x, y (the
  walls are absolute), cos and sin of the own heading (no jump at +-pi, where a UAV flies after a U-turn),
  own speed, own cooldown / t_cool (clipped to [0, 1]), then for every other UAV, teammates then opponents
  in the observation's order: its offset in the body frame (forward, left), its range, and the cosine and
  sine of its bearing (forward / range, left / range; 0 and 0 for a coincident UAV). The cosine of the
  bearing of an opponent is the arena's alignment a_i. 6 + 5 (n_team + n_opp - 1) numbers: 31 for 3v3.

The episode clock t / t_max is not among the inputs (choice): it is not part of the observation, and the
agents' policy call sites pass only the observation and the cooldown; the centralised critic sees it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["EGO", "FEATURE_SETS", "RAW", "FeatureSpec", "ego_features", "feature_dim"]

RAW = "raw"
EGO = "ego-v1"
FEATURE_SETS: tuple[str, ...] = (RAW, EGO)
_OWN = 6  # x, y, cos yaw, sin yaw, speed, cooldown fraction
_PER_OTHER = 5  # forward, left, range, cos bearing, sin bearing


def feature_dim(name: str, n_team: int, n_opp: int) -> int:
    """Length of the feature vector of `name` for a UAV of a team of n_team against n_opp."""
    if name == RAW:
        return 2 * (n_team + n_opp) + 2
    if name == EGO:
        return _OWN + _PER_OTHER * (n_team + n_opp - 1)
    raise ValueError(f"features: {name!r} is not one of {FEATURE_SETS}")


def ego_features(obs: ArrayLike, cool_frac: ArrayLike, n_team: int, n_opp: int) -> NDArray[np.float32]:
    """`ego-v1` features (..., 6 + 5 (n_team + n_opp - 1)) of observations (..., obs_dim) and the own
    cooldown as a fraction of t_cool (broadcastable to obs.shape[:-1]); see the module docstring."""
    o = np.asarray(obs, dtype=np.float32)
    n_pos = n_team + n_opp
    if o.shape[-1] != 2 * n_pos + 2:
        raise ValueError(f"obs: last dimension {o.shape[-1]}, expected {2 * n_pos + 2} for {n_team}v{n_opp}")
    lead = o.shape[:-1]
    out = np.empty((*lead, feature_dim(EGO, n_team, n_opp)), np.float32)
    yaw = o[..., -1]
    c, s = np.cos(yaw), np.sin(yaw)
    out[..., 0:2] = o[..., 0:2]
    out[..., 2] = c
    out[..., 3] = s
    out[..., 4] = o[..., -2]
    out[..., 5] = np.clip(np.broadcast_to(np.asarray(cool_frac, np.float32), lead), 0.0, 1.0)
    rel = o[..., 2 : 2 * n_pos].reshape(*lead, n_pos - 1, 2) - o[..., None, 0:2]
    fwd = c[..., None] * rel[..., 0] + s[..., None] * rel[..., 1]
    left = c[..., None] * rel[..., 1] - s[..., None] * rel[..., 0]
    rng = np.sqrt(fwd * fwd + left * left)
    inv = np.divide(1.0, rng, out=np.zeros_like(rng), where=rng > 0)
    per = out[..., _OWN:].reshape(*lead, n_pos - 1, _PER_OTHER)
    per[..., 0] = fwd
    per[..., 1] = left
    per[..., 2] = rng
    per[..., 3] = fwd * inv
    per[..., 4] = left * inv
    return out


@dataclass(frozen=True)
class FeatureSpec:
    """A named feature function with the sizes it was trained for (a policy file's "features" entry)."""

    name: str = RAW
    n_team: int = 3
    n_opp: int = 3
    t_cool: int = 5

    def __post_init__(self) -> None:
        if self.name not in FEATURE_SETS:
            raise ValueError(f"features.name: {self.name!r} is not one of {FEATURE_SETS}")
        for k in ("n_team", "n_opp", "t_cool"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, int) or v < (0 if k == "t_cool" else 1):
                raise ValueError(f"features.{k}: {v!r} must be an integer >= {0 if k == 't_cool' else 1}")

    @property
    def obs_dim(self) -> int:
        """Length of the raw local observation the function reads."""
        return 2 * (self.n_team + self.n_opp) + 2

    @property
    def dim(self) -> int:
        """Length of the features (the actor's first layer input)."""
        return feature_dim(self.name, self.n_team, self.n_opp)

    def apply(self, obs: ArrayLike, cooldown: ArrayLike | None = None) -> NDArray[np.float32]:
        """Features (..., dim) of observations (..., obs_dim) and the raw cooldown in steps (None: ready)."""
        if self.name == RAW:
            return np.asarray(obs, dtype=np.float32)
        frac = 0.0 if cooldown is None else np.asarray(cooldown, np.float32) / np.float32(max(self.t_cool, 1))
        return ego_features(obs, frac, self.n_team, self.n_opp)

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "n_team": self.n_team, "n_opp": self.n_opp, "t_cool": self.t_cool}

    @classmethod
    def from_dict(cls, data: Any) -> FeatureSpec:
        """From a policy file's "features" object; ValueError naming what is wrong."""
        if not isinstance(data, dict):
            raise ValueError(f"features: {data!r} must be an object")
        unknown = sorted(set(data) - {"name", "n_team", "n_opp", "t_cool"})
        if unknown:
            raise ValueError(f"features: unknown key(s) {unknown}")
        return cls(**data)
