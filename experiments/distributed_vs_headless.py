"""One training run through the distributed ROS system beside headless runs of the same schedule.

    python experiments/distributed_vs_headless.py                    # 600 episodes, seed 0, 5 headless seeds
    python experiments/distributed_vs_headless.py --episodes 1000 --headless-seeds 0 1 2

The distributed run is `make demo` with a fixed episode count (`uav_duel_learner.demo --episodes N`): the
arena, six agent processes, the learner node and the recorder, CM-MADDPG learned online over DDS. The
headless runs are `uav_duel_learner.train` on the very same learner schedule (the demo's learner.yaml:
batch 256, 1/8 update per joint transition, K_meta 100, warm-up 5,000) with one arena (`--n-envs 1`,
as the demo has one), the same number of episodes, seed 0 and a few more seeds for a band.

What "the same seed" does not make equal: the distributed agents sample their exploration with their own
generators and fly weights published every 25 updates (the headless actors are always the newest), and
the learner node takes its updates as transitions arrive, whole batches at a time, rather than after
every step. So the curves are compared as samples of one distribution: does the distributed run lie in
the headless seeds' range?

Resumable: a finished part (demo.json / a complete episodes.csv) is not rerun. Writes into --out:
distributed/ (the demo's run directory), headless-seed<k>/, comparison.json, comparison.png; prints a table.
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import yaml

from uav_duel_sim.bag import analysis
from uav_duel_sim.bag.analysis import moving_average

REPO = Path(__file__).resolve().parents[1]
WINDOW = 200
EDGE = 50  # episodes at the start and the end compared (the demo's COMPARE_WINDOW)
EARLIER = "distributed-no-backpressure"  # demo.json + report/episodes.csv of a run without back-pressure


def run(cmd: list[str]) -> float:
    print("$ " + " ".join(cmd), flush=True)
    t = time.monotonic()
    subprocess.run(cmd, check=True, cwd=REPO)
    return time.monotonic() - t


def distributed(out: Path, episodes: int, seed: int, name: str = "distributed") -> tuple[np.ndarray, dict]:
    """The demo's run directory out/NAME (run here if it has no demo.json): per-episode red wins, figures."""
    d = out / name
    if not (d / "demo.json").exists():
        run([sys.executable, "-m", "uav_duel_learner.demo", "--episodes", str(episodes), "--seed", str(seed),
             "--out", str(d), "--no-baselines", "--no-progress"])  # fmt: skip
    rows = analysis.read_csv(d / "report" / "episodes.csv")
    fig = json.loads((d / "demo.json").read_text())
    wins = np.array([int(r["red_win"]) for r in rows], dtype=float)
    lc = fig.get("learner_counters", {})
    return wins, {"updates": fig.get("learner_updates"), "updates_skipped": lc.get("updates_skipped"),
                  "wall_s": fig.get("train_wall_s"), "steps_per_s": fig.get("steps_per_s")}  # fmt: skip


def headless(out: Path, episodes: int, seed: int, schedule: dict) -> tuple[np.ndarray, dict]:
    d = out / f"headless-seed{seed}"
    csv_path = d / "episodes.csv"
    info_path = d / "run.json"
    if not info_path.exists():
        d.mkdir(parents=True, exist_ok=True)
        cfg = d / "config.yaml"
        cfg.write_text(yaml.safe_dump({"opponent": "random", "learner": schedule}, sort_keys=True))
        csv_path.unlink(missing_ok=True)  # an interrupted run starts over (a minute)
        wall = run([sys.executable, "-m", "uav_duel_learner.train", "--algo", "cm-maddpg", "--episodes",
                    str(episodes), "--seed", str(seed), "--n-envs", "1", "--config", str(cfg), "--out", str(d),
                    "--no-progress"])  # fmt: skip
        info_path.write_text(json.dumps({"wall_s": wall}))
    with csv_path.open() as f:
        rows = list(csv.DictReader(f))
    wins = np.array([int(r["win"]) for r in rows], dtype=float)
    info = json.loads(info_path.read_text())
    return wins[:episodes], {"updates": int(rows[episodes - 1]["updates"]), "updates_skipped": 0, **info}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=600)
    ap.add_argument("--seed", type=int, default=0, help="the distributed run's seed")
    ap.add_argument("--headless-seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--out", type=Path, default=REPO / "experiments" / "results" / "distributed_vs_headless")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)

    dist, dist_info = distributed(args.out, args.episodes, args.seed)
    schedule = yaml.safe_load((args.out / "distributed" / "learner.yaml").read_text())
    runs = {"distributed": (dist, dist_info)}
    # An earlier distributed run kept beside it (the same command before back-pressure existed), if present.
    if (args.out / EARLIER / "demo.json").exists():
        runs["distributed, no back-pressure"] = distributed(args.out, args.episodes, args.seed, EARLIER)
    for s in args.headless_seeds:
        runs[f"headless seed {s}"] = headless(args.out, args.episodes, s, schedule)

    summary = {}
    print(f"\n{'run':<31} {'episodes':>8} {'first 50':>9} {'last 50':>8} {'last 200':>9} {'W200 max':>9} "
          f"{'updates':>8} {'written off':>11} {'wall s':>7}")  # fmt: skip
    for name, (w, info) in runs.items():
        ma = moving_average(w, WINDOW)
        full = ma[WINDOW - 1 :] if w.size >= WINDOW else ma[-1:]
        row = {
            "episodes": int(w.size),
            "first50": float(w[:EDGE].mean()),
            "last50": float(w[-EDGE:].mean()),
            "last200": float(w[-WINDOW:].mean()),
            "w200_max": float(full.max()),
            **info,
        }
        summary[name] = row
        print(f"{name:<31} {row['episodes']:>8} {row['first50']:>9.2f} {row['last50']:>8.2f} "
              f"{row['last200']:>9.2f} {row['w200_max']:>9.2f} {row.get('updates') or 0:>8} "
              f"{row.get('updates_skipped') or 0:>11} {row.get('wall_s') or 0:>7.0f}")  # fmt: skip
    head = [v for k, v in summary.items() if k.startswith("headless")]
    lo, hi = min(h["last200"] for h in head), max(h["last200"] for h in head)
    d = summary["distributed"]["last200"]
    verdict = "inside" if lo <= d <= hi else "outside"
    print(
        f"\ndistributed last-200 win rate {d:.2f} is {verdict} the headless seeds' range [{lo:.2f}, {hi:.2f}]"
    )
    summary["verdict"] = {"distributed_last200": d, "headless_range": [lo, hi], "inside": verdict == "inside"}
    (args.out / "comparison.json").write_text(json.dumps(summary, indent=1))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5), dpi=110)
    for name, (w, _) in runs.items():
        x = np.arange(1, w.size + 1)
        if name == "distributed":
            ax.plot(
                x,
                moving_average(w, WINDOW),
                color="tab:red",
                linewidth=2.2,
                label=f"distributed (ROS), seed {args.seed}",
            )
        elif name.startswith("distributed"):
            ax.plot(x, moving_average(w, WINDOW), color="tab:orange", linewidth=1.6, linestyle="--",
                    label=f"{name}, seed {args.seed}")  # fmt: skip
        else:
            ax.plot(x, moving_average(w, WINDOW), color="tab:blue", alpha=0.5, linewidth=1.0,
                    label="headless, seeds " + " ".join(map(str, args.headless_seeds)) if name.endswith(f" {args.headless_seeds[0]}") else None)  # fmt: skip
    ax.set_xlabel("episode")
    ax.set_ylabel(f"red win rate, trailing {WINDOW}-episode mean")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    ax.set_title("CM-MADDPG vs random blue: distributed ROS run vs headless, same schedule")
    fig.tight_layout()
    fig.savefig(args.out / "comparison.png")
    print(f"wrote {args.out / 'comparison.json'} and {args.out / 'comparison.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
