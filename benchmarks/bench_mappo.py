"""End-to-end MAPPO training throughput in the core: arena-steps/s of rollout + update, no ROS.

    python benchmarks/bench_mappo.py [--n-envs 256] [--rollouts 6] [--threads 1 2] [--config FILE.yaml]

Runs the headless `PPOTrainer` (the recipe's learner config unless --config gives another) for a few
rollouts against the scripted pilot and prints, per torch thread count, the arena-steps per second of the
whole loop (collection + `MAPPO.learn`), and how the time splits between the two. Target (issue 16):
>= 20,000 arena-steps/s on the project's 2-core machine. The first rollout (warm-up) is not counted. The
machine's load average is printed with the figures: other work on the two cores slows both parts.
"""

from __future__ import annotations

import argparse
import os
import time

import yaml

from uav_duel_learner.config import TrainConfig
from uav_duel_learner.train import PPOTrainer

RECIPE = os.path.join(os.path.dirname(__file__), "..", "experiments", "protocols", "mappo_fight.yaml")


def measure(n_envs: int, rollouts: int, threads: int, learner: dict) -> dict[str, float]:
    """Arena-steps/s of `rollouts` rollouts + updates of the headless trainer (after one warm-up); prints one
    line. Also benchmarks/bench_learn_flops.py's end-to-end figure."""
    cfg = TrainConfig.from_dict({
        "algo": "mappo", "episodes": 10**9, "n_envs": n_envs, "opponent": "scripted",
        "torch_threads": threads, "tensorboard": False, "learner": learner,
    })  # fmt: skip
    tr = PPOTrainer(cfg, None, command="bench")
    tr.run_block()  # warm-up
    roll = learn = 0.0
    steps = 0
    t0 = time.perf_counter()
    for _ in range(rollouts):
        a = time.perf_counter()
        ro, _ = tr.collect()
        b = time.perf_counter()
        tr.algo.learn(ro)
        roll += b - a
        learn += time.perf_counter() - b
        steps += ro.steps
    wall = time.perf_counter() - t0
    print(f"threads {threads}: {steps / wall:,.0f} arena-steps/s end to end over {steps:,} steps "
          f"(rollout {steps / roll:,.0f}/s, {roll / wall:.0%} of the time; learn {learn / wall:.0%}); "
          f"load average {os.getloadavg()[0]:.1f}")  # fmt: skip
    return {"steps_per_s": steps / wall, "learn_share": learn / wall}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n-envs", type=int, default=256)
    ap.add_argument("--rollouts", type=int, default=6)
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument(
        "--config", default=RECIPE, help="a protocol or train config whose learner section to use"
    )
    args = ap.parse_args()
    with open(args.config) as f:
        learner = (yaml.safe_load(f) or {}).get("learner") or {}
    for threads in args.threads:
        measure(args.n_envs, args.rollouts, threads, learner)


if __name__ == "__main__":
    main()
