"""Checkpoints: a resumed run continues bit-for-bit; corrupt or hostile checkpoints are refused."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest
import torch
from learner_helpers import make_algo

from uav_duel_learner.buffer import ReplayBuffer
from uav_duel_learner.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from uav_duel_learner.config import TrainConfig
from uav_duel_learner.export import export_policy
from uav_duel_learner.train import Trainer


def _fill(buf: ReplayBuffer, n: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    a, o = buf.n_agents, buf.obs_dim
    buf.add(rng.standard_normal((n, a, o)).astype(np.float32), rng.integers(0, 6, (n, a)),
            rng.standard_normal((n, a)).astype(np.float32), rng.standard_normal((n, a, o)).astype(np.float32),
            np.zeros(n, bool), rng.random(n) < 0.1)  # fmt: skip


def _steps(algo, buf: ReplayBuffer, rng: np.random.Generator, k: int) -> None:
    for i in range(k):
        algo.update(buf.sample(32, rng))
        if i % 2:
            algo.end_episode(i % 3 == 0)
            algo.maybe_meta_update(lambda: buf.sample(32, rng, recent=100))


def _assert_same(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> None:
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k


def test_algorithm_resume_is_bit_for_bit(tmp_path: Path, algo_name: str) -> None:
    algo = make_algo(algo_name, k_meta=2, meta_inner_steps=2)
    buf = ReplayBuffer(1000, 6, 14)
    _fill(buf, 500, 0)
    rng = np.random.default_rng(1)
    _steps(algo, buf, rng, 6)
    save_checkpoint(tmp_path / "ck", algo.state_tensors(), {"algo": algo.state_json(),
                    "rng": rng.bit_generator.state})  # fmt: skip
    _steps(algo, buf, rng, 5)  # the uninterrupted run

    resumed = make_algo(algo_name, k_meta=2, meta_inner_steps=2, seed=99)  # different init: all overwritten
    ck = load_checkpoint(tmp_path / "ck")
    resumed.load_state(ck.tensors, ck.state["algo"])
    rng2 = np.random.default_rng()
    rng2.bit_generator.state = ck.state["rng"]
    _steps(resumed, buf, rng2, 5)
    _assert_same(algo.state_tensors(), resumed.state_tensors())
    assert algo.state_json() == resumed.state_json()
    assert algo.meta_updates >= 1 or not algo.cfg.meta


def _small_train_cfg() -> TrainConfig:
    return TrainConfig.from_dict({
        "algo": "cm-maddpg", "episodes": 8, "n_envs": 4, "seed": 3, "tensorboard": False,
        "learner": {"batch_size": 64, "warmup_steps": 200, "updates_per_step": 0.05, "k_meta": 4,
                    "meta_inner_steps": 2, "buffer_size": 5000, "actor_hidden": [32], "attention_dim": 8,
                    "attention_head_hidden": [16]},
        "arena": {"t_max": 60},
    })  # fmt: skip


def test_trainer_resume_is_bit_for_bit(tmp_path: Path) -> None:
    cfg = _small_train_cfg()
    a = Trainer(cfg, None, command="test")
    a.run_block()
    a.checkpoint(tmp_path / "ck", include_buffer=True)
    rows_a = a.run_block()
    b = Trainer(cfg, None, command="test")
    b.restore(tmp_path / "ck")
    rows_b = b.run_block()
    _assert_same(a.algo.state_tensors(), b.algo.state_tensors())
    assert [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows_a] == [
        {k: v for k, v in r.items() if k != "wall_time_s"} for r in rows_b
    ]
    assert a.algo.updates > 0 and a.algo.meta_updates >= 1
    other = Trainer(TrainConfig.from_dict({**cfg.to_dict(), "seed": 4}), None)
    with pytest.raises(CheckpointError, match="seed"):
        other.restore(tmp_path / "ck")


def test_corrupt_and_hostile_checkpoints_are_refused(tmp_path: Path) -> None:
    algo = make_algo("maddpg")
    ck = save_checkpoint(tmp_path / "ck", algo.state_tensors(), {"algo": algo.state_json()})
    tensors = ck / "tensors.safetensors"
    data = bytearray(tensors.read_bytes())
    data[-3] ^= 0xFF  # one flipped bit in the weights
    tensors.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="SHA-256"):
        load_checkpoint(ck)

    # a pickle where the tensors should be, with a matching hash: still refused, never unpickled
    class Boom:
        def __reduce__(self):
            return (exec, ("raise SystemExit('executed')",))

    evil = pickle.dumps(Boom())
    tensors.write_bytes(evil)
    doc = json.loads((ck / "state.json").read_text())
    import hashlib

    doc["files"]["tensors.safetensors"] = hashlib.sha256(evil).hexdigest()
    (ck / "state.json").write_text(json.dumps(doc))
    with pytest.raises(CheckpointError, match="safetensors"):
        load_checkpoint(ck)

    (ck / "state.json").write_text("{not json")
    with pytest.raises(CheckpointError, match="JSON"):
        load_checkpoint(ck)
    (ck / "state.json").write_text(json.dumps({"format": "something-else"}))
    with pytest.raises(CheckpointError, match="format"):
        load_checkpoint(ck)
    with pytest.raises(CheckpointError, match="not a checkpoint"):
        load_checkpoint(tmp_path / "missing")


def test_inconsistent_state_is_refused_before_anything_is_loaded(tmp_path: Path) -> None:
    algo = make_algo("cm-maddpg")
    algo.update(__import__("learner_helpers").random_batch())
    t = algo.state_tensors()
    before = make_algo("cm-maddpg", seed=5)
    snapshot = before.state_tensors()
    bad = dict(t)
    bad["actors.mlp.weights.0"] = bad["actors.mlp.weights.0"][:, :5]
    with pytest.raises(ValueError, match=r"actors\.mlp\.weights\.0"):
        before.load_state(bad, algo.state_json())
    nan = dict(t)
    nan["critics.w_q"] = torch.full_like(t["critics.w_q"], float("nan"))
    with pytest.raises(ValueError, match="non-finite"):
        before.load_state(nan, algo.state_json())
    missing = {k: v for k, v in t.items() if k != "rng.act_gen"}
    with pytest.raises(ValueError, match="missing"):
        before.load_state(missing, algo.state_json())
    other_cfg = make_algo("maddpg")
    with pytest.raises(ValueError, match="config"):
        other_cfg.load_state(t, algo.state_json())
    _assert_same(before.state_tensors(), snapshot)  # nothing half-loaded


def test_export_before_any_episode_has_no_win_rate(tmp_path: Path) -> None:
    # An untrained trainer exports a valid file: the empty window's win rate is None, not NaN.
    from uav_duel_agents.policy_file import load_policy

    t = Trainer(_small_train_cfg(), None, command="test")
    meta = load_policy(export_policy(tmp_path / "p.safetensors", t.policy_file())).metadata
    assert meta["provenance"]["final_win_rate_200"] is None
