"""The learners' updates as a fraction of what the same matmuls do alone: achieved GFLOP/s beside the GEMM rate.

    python benchmarks/bench_learn_flops.py [--threads 1 2] [--reps 3] [--e2e-rollouts 3] [--tiny]

For MAPPO's update (`MAPPO.learn`, the fast path, and `MAPPO.learn_reference`, the autograd oracle) on a
rollout of the recipe's shape (100 steps x 256 arenas, experiments/protocols/mappo_fight.yaml's learner) and
for the CM-MADDPG update (`MADDPG.update`, batch 1024), at each torch thread count, it prints:

- MFLOP: the update's floating-point operations, counted as the matmuls it issues (forward and backward):
  every aten mm / addmm / bmm / baddbmm call is recorded during one update (a TorchDispatchMode) and
  counts 2 x batch x m x k x n, the rule of torch's FlopCounterMode. Element-wise work (activations,
  softmax, Adam) is not counted: it is the overhead the ratio exposes.
- ms and GFLOP/s of the update (median of --reps, wall clock).
- GEMM GFLOP/s: the same matmul shapes (batch, m, k, n), each timed alone in the same run on contiguous
  operands in the faster of its two orientations (C = A B or C^T = B^T A^T), summed over the update's
  calls: the arithmetic floor on this machine at this moment.
- ratio = update GFLOP/s / GEMM GFLOP/s (1.0: the update costs only its matmuls). Target (issue 21): MAPPO
  >= 0.5 at 2 threads.

For CM-MADDPG it also prints the naive per-agent loop's time (benchmarks/bench_update.py's reference)
and the ratio update / naive (target <= 0.15 at batch 1024, 1 thread). Last, end to end: the headless
trainer's arena-steps/s (rollout + learn, benchmarks/bench_mappo.py's loop). The machine is shared: the load
average is printed beside every figure, and both sides of a ratio come from the same run.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from torch.utils._python_dispatch import TorchDispatchMode

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_mappo
import bench_update

from uav_duel_learner.config import LearnerConfig, PPOConfig
from uav_duel_learner.heap import retain_freed_memory
from uav_duel_learner.maddpg import MADDPG
from uav_duel_learner.mappo import MAPPO, Rollout, global_state_dim

N_RED, N_BLUE, OBS, N_ACT = bench_update.N_RED, bench_update.N_BLUE, bench_update.OBS, bench_update.N_ACT
_aten = torch.ops.aten
# op -> (index of A, index of B) in its arguments; A (..., m, k) @ B (..., k, n)
_GEMMS = {_aten.mm.default: (0, 1), _aten.bmm.default: (0, 1), _aten.addmm.default: (1, 2),
          _aten.baddbmm.default: (1, 2), _aten.mm.out: (0, 1), _aten.bmm.out: (0, 1)}  # fmt: skip


class GemmRecorder(TorchDispatchMode):
    """Counts every matmul dispatched while active: shapes[(batch, m, k, n)] = calls."""

    def __init__(self) -> None:
        super().__init__()
        self.shapes: Counter[tuple[int, int, int, int]] = Counter()

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        ia = _GEMMS.get(func)
        if ia is not None:
            a, b = args[ia[0]], args[ia[1]]
            batch = a.shape[0] if a.dim() == 3 else 1
            self.shapes[(batch, a.shape[-2], a.shape[-1], b.shape[-1])] += 1
        return func(*args, **(kwargs or {}))

    @property
    def flops(self) -> int:
        return sum(2 * bt * m * k * n * c for (bt, m, k, n), c in self.shapes.items())


def time_of(fn: Callable[[], object], reps: int) -> float:
    """Median wall seconds of `reps` calls after one warm-up call."""
    fn()
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


def gemm_floor(shapes: Counter[tuple[int, int, int, int]], reps: int = 30, show: bool = False) -> float:
    """Seconds the recorded matmuls take alone: each shape's best orientation, median of `reps`. `show`
    prints each shape's two times (why networks.NARROW layers run transposed)."""
    total = 0.0
    for (bt, m, k, n), calls in sorted(shapes.items()):
        a, b = torch.randn(bt, m, k), torch.randn(bt, k, n)
        at, bt_ = a.transpose(1, 2).contiguous(), b.transpose(1, 2).contiguous()
        plain, trans = time_of(lambda: torch.bmm(a, b), reps), time_of(lambda: torch.bmm(bt_, at), reps)  # noqa: B023
        if show:
            print(f"    {calls:>5} x ({bt}) {m} x {k} @ {k} x {n}: {plain * 1e6:7.0f} us, transposed "
                  f"{trans * 1e6:7.0f} us")  # fmt: skip
        total += min(plain, trans) * calls
    return total


def recipe_rollout(t: int, e: int, seed: int = 0) -> Rollout:
    """A random rollout of the recipe's shape (what the update's cost depends on)."""
    rng = np.random.default_rng(seed)
    s = global_state_dim(N_RED + N_BLUE)
    done = np.zeros((t, e), bool)
    done[-1] = True
    return Rollout(obs=rng.standard_normal((t, e, N_RED, OBS)).astype(np.float32),
                   state=rng.standard_normal((t, e, s)).astype(np.float32),
                   actions=rng.integers(0, N_ACT, (t, e, N_RED)),
                   logp=-rng.uniform(0.1, 3.0, (t, e, N_RED)).astype(np.float32),
                   rewards=rng.standard_normal((t, e, N_RED)).astype(np.float32), done=done,
                   last_state=rng.standard_normal((e, s)).astype(np.float32))  # fmt: skip


def measure(name: str, fn: Callable[[], object], reps: int, show: bool = False) -> dict[str, float]:
    """One update's matmul FLOPs, its median time and the same matmuls' time alone; prints one line."""
    rec = GemmRecorder()
    with rec:
        fn()
    sec = time_of(fn, reps)
    floor = gemm_floor(rec.shapes, show=show)
    flops = rec.flops
    out = {"mflop": flops / 1e6, "ms": sec * 1e3, "gflops": flops / sec / 1e9,
           "gemm_gflops": flops / floor / 1e9, "ratio": floor / sec}  # fmt: skip
    print(f"{name:<28} {torch.get_num_threads():>3} {out['mflop']:>8.0f} {out['ms']:>9.1f} {out['gflops']:>8.1f} "
          f"{out['gemm_gflops']:>8.1f} {out['ratio']:>6.2f}   load {os.getloadavg()[0]:.1f}")  # fmt: skip
    return out


def run(
    threads: list[int], reps: int, e2e_rollouts: int, tiny: bool, shapes: bool = False
) -> dict[str, dict[str, float]]:
    """Every figure of the module docstring; returns them keyed by "<what>@<threads>"."""
    t_len, n_envs, batch = (4, 8, 64) if tiny else (100, 256, 1024)
    ppo = PPOConfig(minibatch_size=8) if tiny else PPOConfig()
    ro = recipe_rollout(t_len, n_envs)
    res: dict[str, dict[str, float]] = {}
    heap = retain_freed_memory()  # as the trainer and the learner node do
    print(f"torch {torch.__version__}, {os.cpu_count()} CPUs; MAPPO rollout {t_len} x {n_envs}, "
          f"CM-MADDPG batch {batch}; freed memory retained: {heap}")  # fmt: skip
    print(f"{'update':<28} {'thr':>3} {'MFLOP':>8} {'ms':>9} {'GFLOP/s':>8} {'GEMM':>8} {'ratio':>6}")
    for th in threads:
        torch.set_num_threads(th)
        algo = MAPPO(ppo, N_RED, N_BLUE, OBS, N_ACT, seed=0)
        res[f"mappo@{th}"] = measure("MAPPO.learn", lambda: algo.learn(ro), reps, shapes)  # noqa: B023
        res[f"mappo_ref@{th}"] = measure("MAPPO.learn_reference", lambda: algo.learn_reference(ro), reps)  # noqa: B023
        cm = MADDPG(
            LearnerConfig.for_algorithm("cm-maddpg", {"batch_size": batch}), N_RED, N_BLUE, OBS, N_ACT
        )
        bt = bench_update.batch_of(batch)
        # both sides of the ratio over the same 20 repetitions at least (5 let one slow round move the naive
        # loop's median by 3x: a ratio of 0.13 once, 0.32 around it)
        cm_reps = max(reps, 20)
        res[f"cm@{th}"] = measure("CM-MADDPG update", lambda: cm.update(bt), cm_reps)  # noqa: B023
        naive_ms = bench_update.naive_cm_step(batch, cm_reps)[0]
        res[f"cm@{th}"]["naive_ms"] = naive_ms
        print(f"{'  naive per-agent loop':<28} {th:>3} {'':>8} {naive_ms:>9.1f}   CM-MADDPG / naive = "
              f"{res[f'cm@{th}']['ms'] / naive_ms:.2f}   load {os.getloadavg()[0]:.1f}")  # fmt: skip
    for th in threads if e2e_rollouts else []:
        e2e = bench_mappo.measure(n_envs=8 if tiny else 256, rollouts=e2e_rollouts, threads=th,
                                  learner={"minibatch_size": 8} if tiny else {})  # fmt: skip
        res[f"e2e@{th}"] = e2e
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--e2e-rollouts", type=int, default=3, help="rollouts of the end-to-end run (0: none)")
    ap.add_argument("--tiny", action="store_true", help="tiny sizes: the plumbing only (tests)")
    ap.add_argument(
        "--shapes", action="store_true", help="print MAPPO.learn's matmul shapes, both orientations"
    )
    args = ap.parse_args()
    run(args.threads, args.reps, args.e2e_rollouts, args.tiny, args.shapes)


if __name__ == "__main__":
    main()
