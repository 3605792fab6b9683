"""A short seeded CM-MADDPG run must beat the baselines measured in the same test.

Against the random blue team, a red team that never fires already wins ~90% (blue's misses cost it), so
the win rate alone proves little: the test also compares the red team return, and measures both baselines
(the untrained actors, flown greedily, and the random pilot as red) on the same evaluation seeds.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from support.mirror_game import linear_policy, mirror_game_blue_actions
from uav_duel_agents.policy_file import load_policy
from uav_duel_learner.config import TrainConfig
from uav_duel_learner.evaluation import evaluate
from uav_duel_learner.opponents import pilot_policy
from uav_duel_learner.train import Trainer


@pytest.mark.slow
def test_short_cm_maddpg_run_beats_untrained_and_random_red(tmp_path: Path) -> None:
    cfg = TrainConfig.from_dict({
        "algo": "cm-maddpg", "episodes": 48, "n_envs": 16, "seed": 1, "tensorboard": True,
        "checkpoint_every": 0,
        "learner": {"batch_size": 128, "warmup_steps": 800, "updates_per_step": 0.25, "k_meta": 32,
                    "buffer_size": 20000, "attention_dim": 16, "actor_hidden": [32, 32],
                    "attention_head_hidden": [32]},
    })  # fmt: skip
    trainer = Trainer(cfg, tmp_path / "run", command="pytest")
    rnd = pilot_policy("random")

    def greedy(obs: np.ndarray, rng: np.random.Generator, cooldown: np.ndarray | None = None) -> np.ndarray:
        return trainer.algo.act(obs, greedy=True)

    untrained = evaluate(greedy, rnd, 160, seed=11)
    random_red = evaluate(rnd, rnd, 160, seed=11)
    res = trainer.run(progress=False)
    trainer.close()
    trained = evaluate(greedy, rnd, 160, seed=11)
    assert res.episodes == 48 and res.updates > 500 and trainer.algo.meta_updates >= 1
    assert trained["win_rate"] >= random_red["win_rate"] + 0.25, (trained, random_red)
    assert trained["red_return"] >= untrained["red_return"] + 1.0, (trained, untrained)
    assert trained["red_return"] >= random_red["red_return"] + 1.0, (trained, random_red)

    # the run's outputs: CSV rows, TensorBoard events, a final checkpoint, the exported policy
    lines = (tmp_path / "run" / "episodes.csv").read_text().splitlines()
    assert len(lines) == 49 and lines[0].startswith("episode,win,result,red_return,blue_return,return_adv1")
    assert list((tmp_path / "run" / "tb").glob("events.out.tfevents.*"))
    assert (tmp_path / "run" / "checkpoints" / "ckpt-0000048" / "state.json").is_file()
    pf = load_policy(tmp_path / "run" / "policy.safetensors")
    assert list(pf.actors) == ["adv1", "adv2", "adv3"]
    prov = pf.metadata["provenance"]
    assert prov["command"] == "pytest" and prov["seed"] == 1 and prov["episodes"] == 48
    assert pf.metadata["algorithm"] == "cm-maddpg" and pf.metadata["action_map"]["5"] == "fire"
    obs = np.random.default_rng(0).standard_normal((5, 3, 14)).astype(np.float32)
    for i, name in enumerate(pf.actors):
        np.testing.assert_array_equal(
            pf.actors[name].greedy(obs[:, i]), trainer.algo.act(obs, greedy=True)[:, i]
        )


def test_cli_runs_resumes_and_refuses_bad_config(tmp_path: Path) -> None:
    from uav_duel_learner.train import main

    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(
        "n_envs: 4\ntensorboard: false\nlearner:\n  batch_size: 32\n  warmup_steps: 40\n"
        "  updates_per_step: 0.1\n  buffer_size: 1000\n  k_meta: 4\narena:\n  t_max: 20\n"
    )
    out = tmp_path / "out"
    assert (
        main(
            ["--algo", "maddpg", "--episodes", "8", "--config", str(cfg), "--out", str(out), "--no-progress"]
        )
        == 0
    )
    rows = (out / "episodes.csv").read_text().splitlines()
    assert len(rows) == 9
    ck = out / "checkpoints" / "ckpt-0000008"
    assert main(["--algo", "maddpg", "--episodes", "12", "--config", str(cfg), "--out", str(out),
                 "--resume", str(ck), "--no-progress"]) == 0  # fmt: skip
    rows = (out / "episodes.csv").read_text().splitlines()
    assert len(rows) == 13 and rows[-1].startswith("12,")
    assert main(["--algo", "cm-maddpg", "--episodes", "12", "--config", str(cfg), "--out", str(out),
                 "--resume", str(ck), "--no-progress"]) == 2  # another algorithm: refused  # fmt: skip
    bad_policy = ["--opponent", f"policy:{tmp_path / 'missing.safetensors'}", "--no-progress"]
    assert main(["--config", str(cfg), "--out", str(tmp_path / "o2"), *bad_policy]) == 2
    cfg.write_text("learner:\n  gama: 0.9\n")
    assert main(["--config", str(cfg), "--out", str(out), "--no-progress"]) == 2


def test_training_against_its_own_frozen_policy_mirrored(tmp_path: Path) -> None:
    """`--opponent policy-mirrored:FILE`: blue flies a red-trained file in the mirror-image game (the
    self-play step); the mirrored opponent needs one actor per blue UAV; a bare prefix is refused."""
    from uav_duel_learner.train import main

    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(
        "n_envs: 4\ntensorboard: false\nlearner:\n  batch_size: 32\n  warmup_steps: 40\n"
        "  updates_per_step: 0.1\n  buffer_size: 1000\narena:\n  t_max: 20\n"
    )
    first = tmp_path / "gen0"
    assert main(["--algo", "maddpg", "--episodes", "4", "--config", str(cfg), "--out", str(first),
                 "--no-progress"]) == 0  # fmt: skip
    frozen = first / "policy.safetensors"
    second = tmp_path / "gen1"
    assert main(["--algo", "maddpg", "--episodes", "4", "--config", str(cfg), "--out", str(second),
                 "--opponent", f"policy-mirrored:{frozen}", "--no-progress"]) == 0  # fmt: skip
    assert (
        load_policy(second / "policy.safetensors").metadata["provenance"]["opponent"]
        == f"policy-mirrored:{frozen}"
    )
    # Action by action: the blue actions the trainer stored are the file's actors flown in the mirror-image
    # game (built from the world state the stored observations hold), with actors that act on what they see.
    linear = linear_policy(tmp_path / "linear.safetensors")
    trainer = Trainer(TrainConfig.from_dict({"n_envs": 4, "tensorboard": False, "opponent":
                                             f"policy-mirrored:{linear}", "arena": {"t_max": 20}}), None)  # fmt: skip
    trainer.run_block()
    n, r = len(trainer.buffer), trainer.n_red
    obs, actions = trainer.buffer.obs[:n].astype(np.float64), trainer.buffer.actions[:n]
    assert n == 80
    pos, yaw, speed = obs[:, :, :2], obs[:, :, -1], obs[:, :, -2]  # each UAV's own row
    want = mirror_game_blue_actions(list(load_policy(linear).actors.values()), pos, yaw, speed, r)
    np.testing.assert_array_equal(actions[:, r:], want)
    assert len(np.unique(want)) > 3  # the actors' choices vary with what they see
    with pytest.raises(ValueError, match="policy-mirrored:FILE"):
        TrainConfig.from_dict({"opponent": "policy-mirrored:"})
    with pytest.raises(ValueError, match="the mirrored team needs 5"):
        Trainer(
            TrainConfig.from_dict(
                {"opponent": f"policy-mirrored:{frozen}", "arena": {"n_red": 5, "n_blue": 5}}
            ),
            None,
        )
