"""Helpers of the learner tests: small configs and random joint batches."""

from __future__ import annotations

import torch

from uav_duel_learner.config import LearnerConfig
from uav_duel_learner.maddpg import MADDPG

N_RED, N_BLUE, OBS, N_ACT = 3, 3, 14, 6


def random_batch(b: int = 32, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    a = N_RED + N_BLUE
    return {
        "obs": torch.randn(b, a, OBS, generator=g),
        "next_obs": torch.randn(b, a, OBS, generator=g),
        "actions": torch.randint(0, N_ACT, (b, a), generator=g),
        "rewards": torch.randn(b, a, generator=g),
        "terminated": torch.zeros(b),
        "truncated": torch.zeros(b),
    }


def make_algo(name: str, seed: int = 0, **overrides: object) -> MADDPG:
    cfg = LearnerConfig.for_algorithm(name, {"batch_size": 32, "buffer_size": 1000, **overrides})
    return MADDPG(cfg, N_RED, N_BLUE, OBS, N_ACT, seed=seed)


ALGOS = ["maddpg", "critic-maddpg", "meta-maddpg", "cm-maddpg"]
