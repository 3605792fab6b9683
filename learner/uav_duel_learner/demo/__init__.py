"""`make demo`: a team trained online across ROS nodes, then the bag, a report and the final policy file.

    python -m uav_duel_learner.demo [--minutes M] [--algo mappo|cm-maddpg|...] [--out runs/demo-<timestamp>]
        [--seed 0] [--episodes N] [--blue random|scripted|idle] [--n-envs N] [--t-max T] [--learner-config FILE]

The demo is just a swarm (docs/agents.md): it writes a swarm file into the run directory - one arena node,
six agent nodes, the learner node and the recorder - and runs it with the swarm runner's Python API, every
node its own process talking over DDS: rollouts flow to the learner, weights flow back, the agents pick
them up mid-episode. By default (`--algo mappo`) the arena node steps 256 arenas in lockstep and the red team
learns to fight: random blue until it hits, then the scripted pursuit pilot in half the arenas (spec.py).

Three parts, one question each: `spec` (what to run: options, recipes, the swarm file), `run` (how: the
swarm, the start gate, the time budget), `report` (what it means: the bag's report, the policy file, the
final team judged in the core). `monitor` is the listening rclpy node and the live line.

Outputs in the run directory: swarm.yaml, learner.yaml, swarm.log (every node's output), bag/,
checkpoints/, report/, policy.safetensors, demo.json (the printed figures).
"""

from __future__ import annotations

from .report import win_rates
from .spec import DEMO_LEARNER, DemoOptions, build_swarm, learner_config_dict, write_run_files

__all__ = ["DEMO_LEARNER", "DemoOptions", "build_swarm", "learner_config_dict", "run_demo", "win_rates",
           "write_run_files"]  # fmt: skip


def run_demo(opts: DemoOptions) -> dict:
    """The whole demo: the swarm run, then the report; returns the figures (also run_dir/demo.json)."""
    from .report import finish
    from .run import run_swarm

    run_dir, figures = run_swarm(opts)
    return finish(opts, run_dir, figures)
