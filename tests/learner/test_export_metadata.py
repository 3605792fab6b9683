"""One way out of the learner: the headless trainer, the learner node and the demo's export from a checkpoint
write the same policy-file metadata for the same config (uav_duel_learner.export, docs/policy-file.md)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from uav_duel_agents.policy_file import load_policy
from uav_duel_learner import node_core
from uav_duel_learner.checkpoint import CheckpointError, save_checkpoint
from uav_duel_learner.config import TrainConfig
from uav_duel_learner.demo.report import export_from_checkpoint
from uav_duel_learner.demo.spec import DemoOptions
from uav_duel_learner.export import export_policy, read_checkpoint_policy
from uav_duel_learner.maddpg import MADDPG
from uav_duel_learner.mappo import MAPPO
from uav_duel_learner.train import make_trainer
from uav_duel_sim.core.observation import ACTION_MAP, OBS_LAYOUT
from uav_duel_sim.core.params import N_ACTIONS, ArenaParams, uav_names

T_MAX = 20
# Run-specific, so not compared: how the file came to be (command, date, counters) and the flight mode each
# runner chooses its own way (the node: by family; the trainer: its `flight`; the demo: by evaluation).
RUN_SPECIFIC = {"provenance", "flight"}

LEARNERS: dict[str, dict[str, Any]] = {
    "cm-maddpg": {"batch_size": 16, "warmup_steps": 40, "buffer_size": 1000, "actor_hidden": [16],
                  "critic_hidden": [16], "attention_dim": 8, "attention_head_hidden": [16]},
    "mappo": {"actor_hidden": [16], "critic_hidden": [16], "minibatch_size": 8},
}  # fmt: skip


def _train_cfg(algo: str) -> TrainConfig:
    return TrainConfig.from_dict({
        "algo": algo, "episodes": 4, "n_envs": 2, "seed": 5, "tensorboard": False, "checkpoint_every": 0,
        "flight": "greedy", "arena": {"t_max": T_MAX}, "learner": LEARNERS[algo],
        **({"rollout_steps": 10} if algo == "mappo" else {}),
    })  # fmt: skip


def _node_core(cfg: TrainConfig, params: ArenaParams) -> node_core.LearnerCore:
    family = node_core.OnPolicyLearner if cfg.on_policy else node_core.OffPolicyLearner
    settings = node_core.NodeSettings(min_rollout_steps=T_MAX, t_max=T_MAX, t_cool=params.t_cool)
    return family(
        cfg.learner, params.n_red, params.n_blue, params.obs_dim, N_ACTIONS, settings, seed=cfg.seed
    )


@pytest.mark.parametrize("algo", sorted(LEARNERS))
def test_trainer_node_and_checkpoint_exports_write_the_same_metadata(
    tmp_path: Path, algo: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    cfg = _train_cfg(algo)
    params = ArenaParams(t_max=T_MAX)
    red = uav_names(params.n_red, params.n_blue)[: params.n_red]

    trainer = make_trainer(cfg, None, command="pytest trainer")
    from_trainer = load_policy(
        export_policy(tmp_path / "trainer.safetensors", trainer.policy_file())
    ).metadata

    core = _node_core(cfg, params)
    from_node = load_policy(
        export_policy(
            tmp_path / "node.safetensors",
            node_core.policy_file(core, red, "pytest", params.to_dict()),
        )
    ).metadata

    run_dir = tmp_path / "demo"
    node_core.save_checkpoint(run_dir / "checkpoints", core)

    def no_learner(*_: object, **__: object) -> None:
        raise AssertionError("an export from a checkpoint built a learner")

    for cls in (node_core.LearnerCore, MADDPG, MAPPO):  # it reads tensors: no learner, no algorithm
        monkeypatch.setattr(cls, "__init__", no_learner)
    opts = DemoOptions(algo=algo, seed=cfg.seed, t_max=T_MAX, command="pytest demo")
    path, _ = export_from_checkpoint(run_dir, opts, params)
    from_checkpoint = load_policy(path).metadata

    # the three agree key for key and value for value, bar the named run-specific entries
    shared = {k: v for k, v in from_trainer.items() if k not in RUN_SPECIFIC}
    assert {k: v for k, v in from_checkpoint.items() if k not in RUN_SPECIFIC} == shared
    assert {k: v for k, v in from_node.items() if k not in RUN_SPECIFIC} == shared
    # what they agree on is the core's own definition, not a copy of it (JSON turns int keys into strings)
    assert shared["obs_layout"] == OBS_LAYOUT
    assert shared["action_map"] == {str(k): v for k, v in ACTION_MAP.items()}
    assert shared["algorithm"] == algo and shared["learner_config"] == cfg.learner.to_dict()
    assert shared["arena_params"] == params.to_dict()
    assert from_checkpoint["provenance"]["checkpoint"].startswith(node_core.CKPT_PREFIX)


@pytest.mark.parametrize("algo", sorted(LEARNERS))
def test_a_checkpoint_export_reads_the_actors_the_learner_exports(tmp_path: Path, algo: str) -> None:
    cfg = _train_cfg(algo)
    params = ArenaParams(t_max=T_MAX)
    core = _node_core(cfg, params)
    saved = node_core.save_checkpoint(tmp_path / "node", core)
    trainer = make_trainer(cfg, None, command="pytest")
    for ck, live in ((saved, core.actor_tensors()),
                     (trainer.checkpoint(tmp_path / "trainer"),
                      [trainer.algo.export_actor_tensors(i) for i in range(params.n_red)])):  # fmt: skip
        cp = read_checkpoint_policy(ck)
        assert cp.algorithm == algo and cp.learner_config == cfg.learner.to_dict()
        assert cp.policy_version == 0 and cp.counters["checkpoint"] == Path(ck).name
        assert len(cp.actors) == len(live) == params.n_red
        for got, want in zip(cp.actors, live, strict=True):
            assert got.keys() == want.keys()
            for k in want:
                np.testing.assert_allclose(got[k], want[k], rtol=1e-6, atol=1e-6)


def test_a_checkpoint_that_does_not_hold_a_policy_is_refused(tmp_path: Path) -> None:
    core = _node_core(_train_cfg("cm-maddpg"), ArenaParams(t_max=T_MAX))
    tensors, algo = core.algo.state_tensors(), core.algo.state_json()
    cases = {
        "no algorithm state": ({"kind": "x"}, tensors),
        "no learner config": ({"kind": "x", "algo": algo, "node": {"version": 0}}, tensors),
        "no policy version": ({"kind": "x", "algo": algo, "learner_config": {}, "node": {}}, tensors),
        "no actor tensors": ({"kind": "x", "algo": algo, "learner_config": {}, "node": {"version": 0}}, {}),
    }
    for k, (reason, (state, t)) in enumerate(cases.items()):
        # (a directory named after its case would put the reason's words into every message's path)
        path = save_checkpoint(tmp_path / f"case{k}", t, state)
        with pytest.raises(CheckpointError, match=f": {reason}"):
            read_checkpoint_policy(path)
