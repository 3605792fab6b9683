"""Cost of one learner update (all red agents: critics, actors, targets) for each of the four algorithms.

    python benchmarks/bench_update.py [--batch 1024 256] [--threads 1 2] [--reps 40] [--naive]

Prints, per algorithm and batch size, the median and minimum wall time and the median process CPU time
of `MADDPG.update` on a random batch, and its arithmetic floor: the update's floating-point operations
(counted by torch's FlopCounterMode: matmuls only) at the rate this core reaches on one large 1024^3
matmul, measured at start. The ratio of the two is what per-op overhead and memory traffic cost.
Target (issue 5): CM-MADDPG <= 15 ms at batch 1024 on the 2-core machine. The machine is shared: wall
times include waiting for a core, CPU times include cache and memory-bandwidth contention from the
neighbours, so both are noisy; the load average is printed with them.

--naive also times a straightforward per-agent implementation of the CM-MADDPG critic step (a Python
loop over 3 agents x 2 twin attention critics built from nn.Linear), the reference the batched networks
replace. The last line times the agents' numpy forward pass (`NumpyActor.logits`) for one observation.
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np
import torch
from torch import nn

from uav_duel_agents.policy_file import NumpyActor
from uav_duel_learner.config import ALGORITHMS, LearnerConfig
from uav_duel_learner.heap import retain_freed_memory
from uav_duel_learner.maddpg import MADDPG

N_RED, N_BLUE, OBS, N_ACT = 3, 3, 14, 6


def batch_of(b: int, seed: int = 0) -> dict[str, torch.Tensor]:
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


def time_fn(fn, reps: int) -> tuple[float, float, float]:
    for _ in range(5):
        fn()
    wall, cpu = [], []
    for _ in range(reps):
        t, c = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return float(np.median(wall)) * 1e3, float(np.min(wall)) * 1e3, float(np.median(cpu)) * 1e3


class NaiveAttentionCritic(nn.Module):
    """One agent's attention critic, unbatched (the reference implementation)."""

    def __init__(self, d: int = 32) -> None:
        super().__init__()
        self.emb_red = nn.Linear(OBS + N_ACT, d)
        self.emb_blue = nn.Linear(OBS, d)
        self.q, self.k, self.v = (nn.Linear(d, d, bias=False) for _ in range(3))
        self.f = nn.Sequential(nn.Linear(2 * d, 64), nn.ReLU(), nn.Linear(64, 1))
        self.d = d

    def forward(self, obs: torch.Tensor, act: torch.Tensor, i: int) -> torch.Tensor:
        z = torch.cat([torch.relu(self.emb_red(torch.cat([obs[:, :N_RED], act], -1))),
                       torch.relu(self.emb_blue(obs[:, N_RED:]))], 1)  # fmt: skip
        q = self.q(z[:, i])
        alpha = torch.softmax((self.k(z) @ q.unsqueeze(-1)).squeeze(-1) / math.sqrt(self.d), -1)
        c = (alpha.unsqueeze(-1) * self.v(z)).sum(1)
        return self.f(torch.cat([z[:, i], c], -1)).squeeze(-1)


def gemm_rate(n: int = 1024, reps: int = 20) -> float:
    """FLOP/s of one n^3 float32 matmul on the current threads (the best of `reps`: the core's peak here)."""
    a, b = torch.randn(n, n), torch.randn(n, n)
    for _ in range(3):
        a @ b
    best = math.inf
    for _ in range(reps):
        t = time.perf_counter()
        a @ b
        best = min(best, time.perf_counter() - t)
    return 2 * n**3 / best


def update_flops(algo: MADDPG, batch: dict[str, torch.Tensor]) -> int:
    """Matmul FLOPs of one `algo.update(batch)` (forward and backward)."""
    from torch.utils.flop_counter import FlopCounterMode

    with FlopCounterMode(display=False) as counter:
        algo.update(batch)
    return int(counter.get_total_flops())


def naive_cm_step(b: int, reps: int) -> tuple[float, float, float]:
    """Per-agent loop: for each red agent, twin-min target, both twin critics' losses, actor loss; Adam."""
    crit = [[NaiveAttentionCritic() for _ in range(2)] for _ in range(N_RED)]
    targ = [[NaiveAttentionCritic() for _ in range(2)] for _ in range(N_RED)]
    actors = [nn.Sequential(nn.Linear(OBS, 64), nn.ReLU(), nn.Linear(64, 64), nn.ReLU(), nn.Linear(64, N_ACT))
              for _ in range(N_RED)]  # fmt: skip
    params = [p for c in crit for m in c for p in m.parameters()] + [
        p for a in actors for p in a.parameters()
    ]
    opt = torch.optim.Adam(params, lr=1e-3)
    bt = batch_of(b)
    obs, nobs = bt["obs"], bt["next_obs"]
    act = torch.nn.functional.one_hot(bt["actions"][:, :N_RED], N_ACT).float()

    def step() -> None:
        opt.zero_grad()
        loss = 0.0
        with torch.no_grad():
            na = torch.stack([torch.nn.functional.gumbel_softmax(actors[j](nobs[:, j]), hard=True)
                              for j in range(N_RED)], 1)  # fmt: skip
        for i in range(N_RED):
            with torch.no_grad():
                y = bt["rewards"][:, i] + 0.95 * torch.minimum(
                    targ[i][0](nobs, na, i), targ[i][1](nobs, na, i)
                )
            for m in range(2):
                loss = loss + ((crit[i][m](obs, act, i) - y) ** 2).mean()
            a_i = torch.nn.functional.gumbel_softmax(actors[i](obs[:, i]), hard=True)
            joint = torch.cat([act[:, :i], a_i.unsqueeze(1), act[:, i + 1 :]], 1)
            loss = loss - crit[i][0](obs, joint, i).mean()
        loss.backward()
        opt.step()
        with torch.no_grad():
            for i in range(N_RED):
                for m in range(2):
                    for pt, p in zip(targ[i][m].parameters(), crit[i][m].parameters(), strict=True):
                        pt.lerp_(p, 0.02)

    return time_fn(step, reps)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--batch", type=int, nargs="+", default=[1024, 256])
    ap.add_argument("--threads", type=int, nargs="+", default=[1])
    ap.add_argument("--reps", type=int, default=40)
    ap.add_argument("--naive", action="store_true")
    args = ap.parse_args()
    heap = retain_freed_memory()  # as the trainer and the learner node do
    print(f"torch {torch.__version__}, {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} at start, "
          f"freed memory retained: {heap}")  # fmt: skip
    for threads in args.threads:
        torch.set_num_threads(threads)
        rate = gemm_rate()
        print(f"{threads} thread(s): 1024^3 matmul at {rate / 1e9:.0f} GFLOP/s (the floor's rate)")
        print(
            f"{'algorithm':<15} {'batch':>5} {'thr':>3} {'wall med ms':>11} {'wall min':>8} {'cpu med':>8} "
            f"{'MFLOP':>6} {'floor ms':>8}"
        )
        for b in args.batch:
            for name in ALGORITHMS:
                cfg = LearnerConfig.for_algorithm(name, {"batch_size": b})
                algo = MADDPG(cfg, N_RED, N_BLUE, OBS, N_ACT, seed=0)
                bt = batch_of(b)
                med, mn, cpu = time_fn(lambda: algo.update(bt), args.reps)  # noqa: B023
                flops = update_flops(algo, bt)
                print(
                    f"{name:<15} {b:>5} {threads:>3} {med:>11.1f} {mn:>8.1f} {cpu:>8.1f} "
                    f"{flops / 1e6:>6.0f} {flops / rate * 1e3:>8.1f}"
                )
            if args.naive:
                med, mn, cpu = naive_cm_step(b, max(5, args.reps // 4))
                print(f"{'naive-loop cm':<15} {b:>5} {threads:>3} {med:>11.1f} {mn:>8.1f} {cpu:>8.1f}")
    torch.set_num_threads(1)
    algo = MADDPG(LearnerConfig.for_algorithm("cm-maddpg"), N_RED, N_BLUE, OBS, N_ACT)
    actor = NumpyActor(algo.export_actor_tensors(0))
    o = np.random.default_rng(0).standard_normal(OBS).astype(np.float32)
    for _ in range(200):
        actor.logits(o)
    n = 20000
    t = time.perf_counter()
    for _ in range(n):
        actor.logits(o)
    print(f"NumpyActor.logits, one observation: {(time.perf_counter() - t) / n * 1e6:.1f} us")
    print(f"load average {os.getloadavg()[0]:.1f} at end")


if __name__ == "__main__":
    main()
