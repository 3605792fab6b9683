"""Print what one episode and one update of each algorithm cost here, and what a protocol would take.

    python experiments/time_algorithms.py [--protocol experiments/protocols/faithful.yaml] [--updates 30]

Figures only (no assertions): the machine is shared, so they are noisy. Used to size the protocols
(docs/RESULTS.md, "Budget"): time of one run ~ episodes * env_ms + updates * update_ms, with
updates = (episodes * t_max - warmup) * updates_per_step.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import paperlib as pl

from uav_duel_learner.config import TrainConfig
from uav_duel_learner.train import Trainer


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--protocol", default=str(Path(__file__).parent / "protocols" / "faithful.yaml"))
    ap.add_argument("--updates", type=int, default=30, help="updates timed per algorithm")
    args = ap.parse_args(argv)
    proto = pl.load_protocol(args.protocol)
    print(f"protocol {proto.name}: {proto.description}")
    total = 0.0
    for algo in proto.algorithms:
        d = pl.run_config(proto, algo, 0)
        lc = d["learner"]
        n_envs = int(d.get("n_envs", 16))
        timing = dict(d, tensorboard=False, episodes=2 * n_envs,
                      learner=dict(lc, warmup_steps=1024, updates_per_step=0.0, k_meta=10**6))  # fmt: skip
        tr = Trainer(TrainConfig.from_dict(timing), None)
        t0 = time.perf_counter()
        tr.run_block()
        tr.run_block()
        env_s = (time.perf_counter() - t0) / (2 * n_envs)
        t0 = time.perf_counter()
        for _ in range(args.updates):
            tr.algo.update(tr._sample())
        upd_s = (time.perf_counter() - t0) / args.updates
        cfg = TrainConfig.from_dict(d)
        steps = cfg.episodes * tr.params.t_max
        n_upd = max(0.0, steps - cfg.learner.warmup_steps) * cfg.learner.updates_per_step
        run_s = cfg.episodes * env_s + n_upd * upd_s
        total += run_s * len(proto.seeds)
        per100 = 100 * env_s + 100 * tr.params.t_max * cfg.learner.updates_per_step * upd_s
        print(f"{algo:14s} env+act {env_s * 1e3:6.1f} ms/episode, update {upd_s * 1e3:6.1f} ms "
              f"(batch {cfg.learner.batch_size}) -> 100 episodes ~{per100:6.0f} s, one run ~{run_s / 60:6.1f} min "
              f"({n_upd:.0f} updates)")  # fmt: skip
    print(f"all {len(proto.algorithms)} x {len(proto.seeds)} runs, one at a time: ~{total / 3600:.1f} h")
    return 0


if __name__ == "__main__":
    sys.exit(main())
