"""One way out of the learner: the policy file every runner writes (docs/policy-file.md).

`policy_metadata` builds the metadata of a policy file (algorithm, observation layout, action map, version,
flight mode, provenance, configs) for the headless trainer, the learner node and the demo alike; the layout
and the action map are the core's (uav_duel_sim.core.observation), never restated here. `export_policy`
writes a `PolicyFile` (actors, metadata, feature function): each runner builds its own, this writes them all.
`read_checkpoint_policy` reads a checkpoint (the learner node's or the headless trainer's) and
`actors_from_checkpoint` turns its actor tensors (either family) into the agents' per-UAV tensors, without
building a learner (no critic, no buffer, no optimiser).
"""

from __future__ import annotations

import datetime as _dt
import subprocess
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from uav_duel_sim.core.features import RAW, FeatureSpec
from uav_duel_sim.core.observation import ACTION_MAP, OBS_LAYOUT

from .fold import fold_actor, input_map


def git_commit() -> str:
    """The commit of the code that made a file ("unknown" outside a git checkout)."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5, cwd=Path(__file__).parent
        )
        return out.stdout.strip() if out.returncode == 0 else "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def now_utc() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def policy_metadata(
    algorithm: str,
    policy_version: int,
    provenance: dict[str, Any],
    learner_config: dict[str, Any],
    arena_params: dict[str, Any] | None = None,
    flight: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The metadata of a policy file. `flight`: how the team is meant to be flown ({"mode": "greedy"} or
    {"mode": "sample", "tau": 1.0}); agents, `make swarm` and the evaluation honour it. Provenance gets the
    git commit and the date unless the caller set them."""
    prov = {"git_commit": git_commit(), "date": now_utc(), **provenance}
    meta: dict[str, Any] = {
        "algorithm": algorithm,
        "obs_layout": OBS_LAYOUT,
        "action_map": ACTION_MAP,
        "policy_version": int(policy_version),
        "flight": dict(flight or {"mode": "greedy"}),
        "provenance": prov,
        "learner_config": learner_config,
    }
    if arena_params is not None:
        meta["arena_params"] = arena_params
    return meta


@dataclass(frozen=True)
class PolicyFile:
    """What a policy file holds: the actors (UAV name -> contract tensors), their `policy_metadata` and
    their feature function (None: raw). Each runner builds one its own way; `export_policy` writes it."""

    actors: dict[str, dict[str, np.ndarray]]
    metadata: dict[str, Any]
    features: FeatureSpec | None = None


def export_policy(path: str | Path, policy: PolicyFile) -> Path:
    """Write `policy` as a policy file at `path` (its directory made if missing); the one writer that the
    headless trainer, the learner node and the demo share."""
    from uav_duel_agents.policy_file import save_policy

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    save_policy(path, policy.actors, policy.metadata, policy.features)
    return path


def _stacked(tensors: dict[str, Any], prefix: str) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """A BatchedMLP's weights/biases from checkpoint tensors under `prefix` (e.g. "actor.")."""
    ws, bs = [], []
    while f"{prefix}weights.{len(ws)}" in tensors:
        ws.append(np.asarray(tensors[f"{prefix}weights.{len(ws)}"]))
    while f"{prefix}biases.{len(bs)}" in tensors:
        bs.append(np.asarray(tensors[f"{prefix}biases.{len(bs)}"]))
    if not ws or len(ws) != len(bs):
        raise ValueError(f"checkpoint: no actor tensors under {prefix!r}")
    return ws, bs


def actors_from_checkpoint(
    tensors: dict[str, Any], algo_state: dict[str, Any]
) -> list[dict[str, np.ndarray]]:
    """Per red UAV contract tensors from a checkpoint's tensors and its algorithm state (JSON), either
    family, without building a learner. ValueError if the checkpoint does not hold what it claims."""
    from .config import PPOConfig

    n_red, n_blue = algo_state.get("n_red"), algo_state.get("n_blue")
    if not all(isinstance(v, int) and v >= 1 for v in (n_red, n_blue)):
        raise ValueError("checkpoint: n_red/n_blue missing")
    if algo_state.get("algorithm") == "mappo":
        cfg = PPOConfig.from_dict(algo_state.get("config") or {})
        ws, bs = _stacked(tensors, "actor.")
        spec = mappo_features(cfg, n_red, n_blue, algo_state)
        m = (
            np.eye(spec.dim, dtype=np.float32)
            if spec.name != RAW
            else input_map(n_red, n_blue, cfg.relative_inputs)
        )
        shared = ws[0].shape[0] == 1
        return [fold_actor(ws, bs, 0 if shared else i, m, i if shared else None) for i in range(n_red)]
    ws, bs = _stacked(tensors, "actors.mlp.")
    eye = np.eye(ws[0].shape[1], dtype=np.float32)
    return [fold_actor(ws, bs, i, eye, None) for i in range(n_red)]


def mappo_features(cfg: Any, n_red: int, n_blue: int, algo_state: dict[str, Any]) -> FeatureSpec:
    """The feature function of a MAPPO checkpoint's actors (its config's actor_features; t_cool from the
    algorithm state, which MAPPO writes since the features need it)."""
    t_cool = algo_state.get("t_cool", 5)
    return FeatureSpec(cfg.actor_features, n_red, n_blue, int(t_cool))


def checkpoint_features(algo_state: dict[str, Any]) -> FeatureSpec:
    """The feature function of a checkpoint's actors: raw for the MADDPG family."""
    from .config import PPOConfig

    if algo_state.get("algorithm") != "mappo":
        return FeatureSpec(RAW)
    cfg = PPOConfig.from_dict(algo_state.get("config") or {})
    return mappo_features(cfg, int(algo_state["n_red"]), int(algo_state["n_blue"]), algo_state)


@dataclass(frozen=True)
class CheckpointPolicy:
    """A checkpoint's red actors and what its policy file's metadata takes from it (`policy_metadata`)."""

    actors: list[dict[str, np.ndarray]]  # per red UAV, in arena order (contract tensors)
    algorithm: str
    policy_version: int  # the learner node's last published version; a trainer's: its update count
    learner_config: dict[str, Any]
    counters: dict[str, Any]  # updates, episodes, env_steps, checkpoint (its directory name): for provenance
    features: FeatureSpec = field(default_factory=lambda: FeatureSpec(RAW))  # the actors' feature function


def read_checkpoint_policy(path: str | Path) -> CheckpointPolicy:
    """The red actors of a learner node's or a headless trainer's checkpoint, from its tensors and JSON
    alone. CheckpointError (a ValueError) if the checkpoint is unsafe, unknown or does not hold what it
    claims."""
    from . import checkpoint as ckpt

    path = Path(path)
    ck = ckpt.load_checkpoint(path)
    st, algo = ck.state, ck.state.get("algo")
    if not isinstance(algo, dict) or not isinstance(algo.get("algorithm"), str):
        raise ckpt.CheckpointError(f"{path}: no algorithm state")
    kind = st.get("kind")
    if kind == "headless-trainer":  # the trainer exports its update count as the version (train.py)
        learner_config = (st.get("train_config") or {}).get("learner")
        version, env_steps = algo.get("updates"), algo.get("env_steps")  # MAPPO's; None for MADDPG's
    else:  # the learner node's (node_core.save_checkpoint): the last published weights version
        node = st.get("node") or {}
        learner_config, version = st.get("learner_config"), node.get("version")
        env_steps = node.get("env_steps")
    if not isinstance(learner_config, dict):
        raise ckpt.CheckpointError(f"{path}: no learner config (kind={kind!r})")
    if isinstance(version, bool) or not isinstance(version, int) or version < 0:
        raise ckpt.CheckpointError(f"{path}: no policy version (kind={kind!r})")
    try:
        actors = actors_from_checkpoint(ck.tensors, algo)
        features = checkpoint_features(algo)
    except (KeyError, TypeError, ValueError) as e:
        raise ckpt.CheckpointError(f"{path}: {e}") from None
    counters = {
        "updates": algo.get("updates"),
        "episodes": algo.get("episodes"),
        "env_steps": env_steps,
        "checkpoint": path.name,
    }
    return CheckpointPolicy(actors, algo["algorithm"], version, learner_config, counters, features)
