"""Sanity baselines and stronger opponents: fixed red teams and every trained red team vs several blues.

    python experiments/evaluate_opponents.py [--protocol experiments/protocols/budget.yaml]
        [--results experiments/results] [--episodes 1000] [--seed 12345] [--frozen cm-maddpg/seed0]

Writes `<results>/<protocol>/eval.json`, which report.py turns into tables. Rows:
* baselines: red = random | idle | scripted pilot, blue = random (how much a win rate against random proves);
* every finished run's policy.safetensors flying red, greedy (argmax; training logged win rates at the
  exploration temperature), against blue = random, scripted pursuit, and a frozen trained policy
  (default: the CM-MADDPG seed-0 policy) flying blue.

A policy trained as red has only seen red's half of the arena: the observation is self-first in layout
but in absolute world coordinates (uav_duel_sim.core.observation), and blue spawns mirrored at x > 0.
So the frozen policy flies blue two ways: `raw` (the trainer's `--opponent policy:FILE` path, which feeds
blue's observation as is) and `mirrored` (`--opponent policy-mirrored:FILE`, `file_policy(mirrored=True)`:
the game turned by 180 degrees about the origin, which maps blue's spawn onto red's and keeps left/right
turns, with the UAV slots reversed, so the policy sees exactly the situations it was trained on;
docs/arena-spec.md §4 "Mirror").
Evaluation episodes use their own seed, not any training seed.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import paperlib as pl

from uav_duel_learner.evaluation import evaluate
from uav_duel_learner.opponents import TeamPolicy, file_policy, pilot_policy
from uav_duel_sim.core.params import ArenaParams

log = logging.getLogger("evaluate_opponents")
HERE = Path(__file__).resolve().parent


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--protocol", default=str(HERE / "protocols" / "budget.yaml"))
    ap.add_argument("--results", default=str(HERE / "results"))
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=12345, help="evaluation seed (not a training seed)")
    ap.add_argument("--frozen", default="cm-maddpg/seed0", help="ALGO/seedK whose policy flies blue")
    ap.add_argument("--skip-baselines", action="store_true")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")
    protocol = pl.load_protocol(args.protocol)
    params = ArenaParams.from_dict(protocol.arena)
    base = Path(args.results) / protocol.name
    out_path = base / "eval.json"
    out = json.loads(out_path.read_text()) if out_path.exists() else {}
    out.update(episodes=args.episodes, seed=args.seed, protocol=protocol.name)
    t0 = time.time()

    def run(red: TeamPolicy, blue: TeamPolicy) -> dict[str, float]:
        return evaluate(red, blue, args.episodes, args.seed, params=params)

    if not args.skip_baselines:
        out["baselines"] = {}
        for name in ("random", "idle", "scripted"):
            r = run(pilot_policy(name, params), pilot_policy("random", params))
            out["baselines"][name] = r
            log.info(
                "baseline red=%s vs blue=random: win %.3f draw %.3f", name, r["win_rate"], r["draw_rate"]
            )
    blues: dict[str, TeamPolicy] = {"random": pilot_policy("random", params),
                                    "scripted": pilot_policy("scripted", params)}  # fmt: skip
    frozen = base / args.frozen / "policy.safetensors"
    if frozen.is_file():
        blues[f"frozen {args.frozen} raw"] = file_policy(frozen)
        blues[f"frozen {args.frozen} mirrored"] = file_policy(frozen, mirrored=True, params=params)
        out["frozen"] = args.frozen
    else:
        log.warning("%s missing: no frozen-policy opponent", frozen)
    if not args.skip_baselines:  # the fixed red teams against every blue team too, for scale
        out["baselines_vs"] = {
            name: {b: run(pilot_policy(name, params), blue) for b, blue in blues.items()}
            for name in ("random", "idle", "scripted")
        }
    out["trained"] = {}
    for algo in protocol.algorithms:
        for seed in protocol.seeds:
            rdir = pl.run_dir(args.results, protocol.name, algo, seed)
            pol = rdir / "policy.safetensors"
            if not (rdir / pl.DONE_FILE).is_file() or not pol.is_file():
                continue
            red = file_policy(pol)
            res = {name: run(red, blue) for name, blue in blues.items()}
            out["trained"][f"{algo}/seed{seed}"] = res
            log.info("%s/seed%d: %s", algo, seed, {k: round(v["win_rate"], 3) for k, v in res.items()})
    out["wall_s"] = round(time.time() - t0, 1)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_text(json.dumps(out, indent=1) + "\n")
    log.info("wrote %s in %.0f s", out_path, out["wall_s"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
