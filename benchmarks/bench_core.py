"""Throughput of the pure arena core (uav_duel_sim.core.BatchArena): prints figures, asserts nothing.

    python benchmarks/bench_core.py [--sizes 1 64 1024 4096] [--seconds 2] [--pilots]

For each N it steps whole episodes (reset excluded from the timing, actions drawn beforehand so that
only the arena is measured; --pilots adds the random/scripted pilots' cost) and prints arena-steps/s
and agent-steps/s (arena-steps x UAVs), from wall-clock time and from this thread's CPU time. The
best of several timed episodes is reported, because on a shared machine the slower ones measure the
neighbours. Targets (issue 3): >= 1,000,000 arena-steps/s at N = 4096 and < 30 us per single-arena step.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from uav_duel_sim.core.arena import BatchArena
from uav_duel_sim.core.params import ArenaParams
from uav_duel_sim.core.pilots import PILOTS


def bench(n_envs: int, seconds: float, pilots: bool, params: ArenaParams) -> dict[str, float]:
    arena = BatchArena(params, n_envs=n_envs, seed=0)
    rng = np.random.default_rng(0)
    a = params.n_agents
    steps = params.t_max
    actions = rng.integers(0, 6, (steps, n_envs, a))
    teams = np.asarray(params.teams)
    best_wall = best_cpu = float("inf")
    total_wall, episodes = 0.0, 0
    while total_wall < seconds or episodes < 3:
        obs = arena.reset()
        w0, c0 = time.perf_counter(), time.thread_time()
        if pilots:
            for _ in range(steps):
                cool = arena.cooldown
                red = PILOTS["scripted"](obs, rng, params, cooldown=cool)
                blue = PILOTS["random"](obs, rng, params, cooldown=cool)
                obs = arena.step(np.where(teams == 0, red, blue)).obs
        else:
            for k in range(steps):
                arena.step(actions[k])
        wall, cpu = time.perf_counter() - w0, time.thread_time() - c0
        best_wall, best_cpu = min(best_wall, wall / steps), min(best_cpu, cpu / steps)
        total_wall += wall
        episodes += 1
    return {"n": n_envs, "wall": best_wall, "cpu": best_cpu, "episodes": episodes}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 1024, 4096])
    ap.add_argument("--seconds", type=float, default=2.0, help="minimum timed seconds per size")
    ap.add_argument("--pilots", action="store_true", help="include the pilots (scripted red vs random blue)")
    ap.add_argument("--teams", type=int, nargs=2, default=[3, 3], metavar=("N_RED", "N_BLUE"))
    args = ap.parse_args()
    params = ArenaParams(n_red=args.teams[0], n_blue=args.teams[1])
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(
        f"uav_duel_sim core benchmark: {params.n_red}v{params.n_blue}, numpy {np.__version__}, "
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, load avg {load:.2f}"
        f"{', with pilots' if args.pilots else ''}"
    )
    print(
        f"{'N':>6} {'us/step':>10} {'arena-steps/s':>15} {'agent-steps/s':>15}   {'(CPU: us/step':>14} {'arena-steps/s)':>15}"
    )
    for n in args.sizes:
        r = bench(n, args.seconds, args.pilots, params)
        a = params.n_agents
        print(
            f"{n:>6} {r['wall'] * 1e6:>10.1f} {n / r['wall']:>15,.0f} {n * a / r['wall']:>15,.0f}   "
            f"{r['cpu'] * 1e6:>14.1f} {n / r['cpu']:>15,.0f}"
        )
    print("best episode of each size; the machine is shared, so figures are noisy (see load avg).")


if __name__ == "__main__":
    main()
