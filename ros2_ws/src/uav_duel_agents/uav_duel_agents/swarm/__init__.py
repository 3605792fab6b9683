"""Swarm execution: one command starts a whole swarm from a YAML swarm file, each node its own process.

    ros2 run uav_duel_agents swarm FILE.yaml          (or: python -m uav_duel_agents.swarm FILE.yaml)
    ros2 run uav_duel_agents swarm FILE.yaml --print  (validate and print the command lines, start nothing)

Launch / launch_ros are absent from the pip ROS wheels, so this runner is the tested path; the launch file
``launch/swarm.launch.py`` builds its nodes from the same ``parse_swarm`` so that the two cannot drift apart.
The format is documented in docs/agents.md and in config/swarm.yaml (the default swarm).

One module a question: ``spec`` (what to run: the swarm file's schema, validated, as ProcessSpecs),
``keys`` (which keys each process gets), ``run`` (how to run it: the supervisor, ``Swarm``), ``cli`` (the
command and its exit codes). The names below are the package's interface; import them from here.

Process handling, and why:
- every child is started from the install tree exactly as ``ros2 run PKG EXE`` would (its prefix from
  ament_index), in a session of its own, so that the terminal's Ctrl-C reaches only the swarm and the swarm
  stops the children in order; on Linux each child also gets PR_SET_PDEATHSIG=SIGTERM, so that even a
  swarm killed with SIGKILL leaves no orphan nodes behind;
- each child's output is prefixed with its name (``[arena1/adv2] ...``);
- children get OPENBLAS_NUM_THREADS, OMP_NUM_THREADS and MKL_NUM_THREADS = 1 unless the environment sets
  them (``uav_duel_sim.threads``): one BLAS thread per node, or their spinning threads starve each other;
- Ctrl-C / SIGTERM: SIGINT to every child's process group, SIGKILL after ``grace_s``, every child reaped;
- a child that dies unexpectedly is reported with its exit code; ``on_failure: stop`` stops the swarm,
  ``continue`` keeps the rest flying; either way the swarm then exits 1;
- the swarm exits (0) when every arena has finished its episodes (exit code 0);
- keys (uav_duel_sim.auth, docs/faults.md): before the first child starts, the swarm makes a fresh key set
  for the run (a new run id, one action key per UAV, the learner's Ed25519 key pair) in an owner-only key
  directory (``keys_dir``: the demo's and ``make swarm``'s run directory; else a temporary one, removed at
  the end) and hands each child the path of its own keyring in ``UAV_DUEL_KEYRING``: an agent gets only its
  own action key and the learner's public key, the arena its UAVs' action keys, the learner its private
  key, the recorder nothing. ``--insecure`` turns this off (with a warning on every start).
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
]
