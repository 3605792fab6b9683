"""Fixtures of the learner tests."""

from __future__ import annotations

import pytest
import torch
from learner_helpers import ALGOS

# One intra-op thread: the updates here are small, and two threads on a shared 2-core machine spin-wait
# each other into 10x slower runs (benchmarks/bench_update.py measures both).
torch.set_num_threads(1)


@pytest.fixture(params=ALGOS)
def algo_name(request: pytest.FixtureRequest) -> str:
    return request.param
