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

    An arena: the action keys of its UAVs (it checks their actions); an agent: its own action key (it tags
    its actions) and the learner's public key (it checks weights and exploration); the learner: the signing
    key. One definition for the swarm runner and the launch file.
    """
    needs: dict[str, auth.KeyNeeds] = {}
    for spec in config.processes:
        if spec.role == "arena":
            names = uav_names(int(spec.params["n_red"]), int(spec.params["n_blue"]))  # type: ignore[arg-type]
            needs[spec.name] = auth.KeyNeeds([auth.action_label(spec.namespace, u) for u in names])
        elif spec.role == "agent":
            label = auth.action_label(spec.namespace, str(spec.params["uav"]))
            needs[spec.name] = auth.KeyNeeds([label], verify=True)
        elif spec.role == "learner":
            needs[spec.name] = auth.KeyNeeds(sign=True)
    return needs


def make_keys(config: SwarmConfig, keys_dir: str | os.PathLike[str]) -> dict[str, Path]:
    """A fresh key set for one run of ``config`` in ``keys_dir`` (keyrings of an earlier run are replaced);
    returns process name -> its keyring file."""
    d = Path(keys_dir)
    if d.is_dir():
        for old in d.glob("*.keyring.json"):
            old.unlink()
    return auth.make_run_keys(d, key_needs(config))
