"""Run uav_duel_agents.swarm.Swarm on a swarm file whose processes are stand-ins (fake_node.py), or mixed.

    python swarm_fake_run.py SWARM.yaml FAKE_SPEC.json
FAKE_SPEC maps process names ("a1/arena", "a1/adv1", ...) to extra parameters for a fake_node.py stand-in;
processes not named there run their real executables (what `ros2 run` runs).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import sys
from pathlib import Path

from uav_duel_agents.swarm import Swarm, executable_path, load_swarm_file

FAKE = Path(__file__).resolve().parent / "fake_node.py"


def main() -> int:
    logging.basicConfig(level=logging.INFO, format="[swarm] %(message)s", stream=sys.stdout)
    config = load_swarm_file(sys.argv[1])
    fakes: dict[str, dict[str, object]] = json.loads(Path(sys.argv[2]).read_text())
    procs = []
    for spec in config.processes:
        if spec.name in fakes:
            params = {**spec.params, "role": spec.role, **fakes[spec.name]}
            spec = dataclasses.replace(spec, package="fake", executable=spec.name, params=params)
        procs.append(spec)
    config = dataclasses.replace(config, processes=procs)

    def resolve(package: str, exe: str) -> str:
        return str(FAKE) if package == "fake" else str(executable_path(package, exe))

    return Swarm(config, resolve=resolve).run()


if __name__ == "__main__":
    sys.exit(main())
