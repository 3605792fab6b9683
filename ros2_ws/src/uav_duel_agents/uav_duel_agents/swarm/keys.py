"""Which keys each process of a swarm needs, and the fresh key set of one run (uav_duel_sim.auth,
docs/faults.md). One definition for the swarm runner, ``--make-keys`` and the launch file."""

from __future__ import annotations

import os
from pathlib import Path

from uav_duel_sim import auth
from uav_duel_sim.core.params import uav_names

from .spec import SwarmConfig


def key_needs(config: SwarmConfig) -> dict[str, auth.KeyNeeds]:
    """The keys each process of the swarm needs (process name -> KeyNeeds); absent: none (the recorder).

    An arena: the action and state keys of its UAVs (it checks their actions, tags each one's states), its
    feed key (it tags transitions/rollouts and episode results) and the learner's public key (it checks the
    learner's status); an agent: its own action and state keys (it tags its actions, checks its tag in the
    states) and the learner's public key (weights and exploration); the learner: the signing key and every
    arena's feed key (uav_duel_sim.auth.arena_key_needs, agent_key_needs, learner_key_needs: what each node
    itself requires at start with require_auth). One definition for the swarm runner and the launch file.
    """
    needs: dict[str, auth.KeyNeeds] = {}
    arenas: list[str] = []
    for spec in config.processes:
        if spec.role == "arena":
            names = uav_names(int(spec.params["n_red"]), int(spec.params["n_blue"]))  # type: ignore[arg-type]
            arenas.append(spec.namespace)
            needs[spec.name] = auth.arena_key_needs(spec.namespace, names)
        elif spec.role == "agent":
            needs[spec.name] = auth.agent_key_needs(spec.namespace, str(spec.params["uav"]))
    for spec in config.processes:
        if spec.role == "learner":
            needs[spec.name] = auth.learner_key_needs(arenas)
    return needs


def make_keys(config: SwarmConfig, keys_dir: str | os.PathLike[str]) -> dict[str, Path]:
    """A fresh key set for one run of ``config`` in ``keys_dir`` (keyrings of an earlier run are replaced);
    returns process name -> its keyring file."""
    d = Path(keys_dir)
    if d.is_dir():
        for old in d.glob("*.keyring.json"):
            old.unlink()
    return auth.make_run_keys(d, key_needs(config))
