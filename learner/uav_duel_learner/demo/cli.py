"""`python -m uav_duel_learner.demo`: the command line over DemoOptions (spec.py)."""

from __future__ import annotations

import argparse
import logging
import math
import shlex
import sys
from pathlib import Path
from typing import Any

import yaml

from ..config import ALL_ALGORITHMS
from . import __doc__ as doc
from . import run_demo
from .run import DemoError
from .spec import DEFAULT_ALGO, DEFAULT_MINUTES, DemoOptions

log = logging.getLogger("uav_duel_learner.demo")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m uav_duel_learner.demo", description=(doc or "").split("\n\n")[0]
    )
    ap.add_argument(
        "--algo", choices=sorted(ALL_ALGORITHMS), default=DEFAULT_ALGO, help=f"default {DEFAULT_ALGO}"
    )
    ap.add_argument("--minutes", type=float, default=None,
                    help=f"wall-time budget of the whole run, start-up and report included (default: mappo "
                         f"{DEFAULT_MINUTES['mappo']:g}, the MADDPG family {DEFAULT_MINUTES['maddpg-family']:g})")  # fmt: skip
    ap.add_argument(
        "--episodes", type=int, default=0, help="play exactly N episodes instead of a time budget"
    )
    ap.add_argument("--out", type=Path, default=None, help="run directory (default runs/demo-<timestamp>)")
    ap.add_argument("--seed", type=int, default=0, help="arena spawns, agents, learner (default 0)")
    ap.add_argument("--blue", choices=("random", "scripted", "idle"), default=None,
                    help="one blue pilot throughout (default: mappo the opponents' schedule, else random)")  # fmt: skip
    ap.add_argument("--opponents", type=Path, default=None,
                    help="mappo: YAML of the opponents' schedule (uav_duel_sim.core.schedule; default spec.MAPPO_OPPONENTS)")  # fmt: skip
    ap.add_argument("--n-envs", type=int, default=None, help="arenas per round (default: mappo 256, else 1)")
    ap.add_argument("--t-max", type=int, default=None, help="steps per episode (default the arena's, 100)")
    ap.add_argument("--learner-config", type=Path, default=None,
                    help="YAML of learner config fields over the recipe's (PPOConfig for mappo, else LearnerConfig)")  # fmt: skip
    ap.add_argument("--publish-every", type=int, default=None, help="updates per weights version")
    ap.add_argument("--no-baselines", action="store_true", help="skip the evaluation runs in the core")
    ap.add_argument("--no-progress", action="store_true", help="periodic status lines instead of a live line")
    ap.add_argument("--insecure", action="store_true",
                    help="make no keys for the run: nothing is authenticated (docs/faults.md)")  # fmt: skip
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    if args.minutes is not None and not (math.isfinite(args.minutes) and args.minutes > 0):
        ap.error(f"--minutes {args.minutes}: must be > 0")
    if args.episodes < 0 or args.seed < 0 or (args.publish_every is not None and args.publish_every < 1):
        ap.error("--episodes and --seed must be >= 0, --publish-every >= 1")
    if args.n_envs is not None and args.n_envs < 1:
        ap.error("--n-envs must be >= 1")
    learner: dict[str, Any] = {}
    if args.learner_config is not None:
        try:
            learner = yaml.safe_load(args.learner_config.read_text()) or {}
        except (OSError, yaml.YAMLError) as e:
            ap.error(f"--learner-config {args.learner_config}: {e}")
        if not isinstance(learner, dict):
            ap.error(f"--learner-config {args.learner_config}: expected a mapping of learner config fields")
    opponents = None
    if args.opponents is not None:
        try:
            opponents = yaml.safe_load(args.opponents.read_text())
        except (OSError, yaml.YAMLError) as e:
            ap.error(f"--opponents {args.opponents}: {e}")
    opts = DemoOptions(
        opponents=opponents,
        algo=args.algo,
        minutes=args.minutes,
        episodes=args.episodes,
        out=args.out,
        insecure=args.insecure,
        seed=args.seed,
        blue=args.blue,
        n_envs=args.n_envs,
        t_max=args.t_max,
        learner=learner,
        publish_every_updates=args.publish_every,
        baselines=not args.no_baselines,
        progress=False if args.no_progress else None,
        command=shlex.join(
            ["python", "-m", "uav_duel_learner.demo", *(sys.argv[1:] if argv is None else argv)]
        ),
    )
    try:
        run_demo(opts)
    except ValueError as e:  # a bad learner config value or swarm field: named by the message
        log.error("bad configuration: %s", e)
        return 2
    except DemoError as e:
        log.error("demo failed: %s", e)
        return 1
    return 0
