"""The `swarm` command: ``ros2 run uav_duel_agents swarm [FILE.yaml] [--print | --make-keys DIR | ...]``.

Exit codes: 0 (every arena finished, or stopped on request; --print / --make-keys done), 1 (a node died
unexpectedly), 2 (an invalid swarm file, or a node that cannot be started).
"""

from __future__ import annotations

import argparse
import logging
import shlex
import sys

from uav_duel_sim import auth

from .keys import make_keys
from .run import Swarm, executable_path, log
from .spec import SwarmFileError, default_swarm_file, load_swarm_file


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="swarm", description="Start a uav-duel swarm from a YAML swarm file."
    )
    parser.add_argument(
        "swarm_file", nargs="?", help="the swarm file (default: the installed config/swarm.yaml)"
    )
    parser.add_argument(
        "--print", action="store_true", help="validate, print the command lines, start nothing"
    )
    parser.add_argument(
        "--keys-dir", help="where to write this run's keyrings (default: a temporary directory)"
    )
    parser.add_argument(
        "--insecure", action="store_true", help="make no keys: nothing is authenticated (docs/faults.md)"
    )
    parser.add_argument(
        "--make-keys",
        metavar="DIR",
        help="write a key set for this swarm file into DIR (one keyring per node), print them, start nothing: "
        "for nodes started by hand or on other hosts (docs/faults.md)",
    )
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="[swarm] %(message)s", stream=sys.stdout)
    path = args.swarm_file or str(default_swarm_file())
    try:
        config = load_swarm_file(path)
        if args.print:
            for spec in config.processes:
                print(f"{spec.name}: {shlex.join(spec.argv(executable_path(spec.package, spec.executable)))}")
            return 0
        if args.make_keys:
            for name, ring in make_keys(config, args.make_keys).items():
                print(f"{name}: {auth.KEYRING_ENV}={ring}")
            return 0
        return Swarm(config, keys_dir=args.keys_dir, insecure=args.insecure).run()
    except SwarmFileError as e:
        log.error("%s", e)
        return 2
    except OSError as e:  # a child that cannot be executed at all (the ones started are stopped already)
        log.error("cannot start the swarm: %s", e)
        return 2
