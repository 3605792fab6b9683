"""Swarm execution: one command starts a whole swarm from a YAML swarm file, each node its own process.

    ros2 run uav_duel_agents swarm FILE.yaml          (or: python -m uav_duel_agents.swarm FILE.yaml)
    ros2 run uav_duel_agents swarm FILE.yaml --print  (validate and print the command lines, start nothing)

Launch / launch_ros are absent from the pip ROS wheels, so this runner is the tested path; the launch file
``launch/swarm.launch.py`` builds its nodes from the same ``parse_swarm`` so that the two cannot drift apart.
The format is documented in docs/agents.md and in config/swarm.yaml (the default swarm).

One module a question: ``spec`` (what to run: the swarm file's schema, validated, as ProcessSpecs),
``keys`` (which keys each process gets), ``run`` (how to run it: the supervisor, ``Swarm``), ``cli`` (the
command and its exit codes). The names below are the package's interface; import them from here.
How the supervisor treats its children (signals, exit codes, keys): ``run``'s docstring.
"""

from .cli import main
from .keys import key_needs, make_keys
from .run import Swarm, executable_path
from .spec import (
    AGENT_EXE,
    ARENA_EXE,
    FLIGHTS,
    LEARNER_EXE,
    ON_FAILURE,
    POLICIES,
    RECORDER_EXE,
    ParamValue,
    ProcessSpec,
    SwarmConfig,
    SwarmFileError,
    default_swarm_file,
    load_swarm_file,
    param_literal,
    parse_swarm,
    shipped_swarm_file,
)

__all__ = [
    "AGENT_EXE",
    "ARENA_EXE",
    "FLIGHTS",
    "LEARNER_EXE",
    "ON_FAILURE",
    "POLICIES",
    "RECORDER_EXE",
    "ParamValue",
    "ProcessSpec",
    "Swarm",
    "SwarmConfig",
    "SwarmFileError",
    "default_swarm_file",
    "executable_path",
    "key_needs",
    "load_swarm_file",
    "main",
    "make_keys",
    "param_literal",
    "parse_swarm",
    "shipped_swarm_file",
]
