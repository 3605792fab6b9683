"""LearnerConfig / TrainConfig: Table 3 defaults, the algorithm names, and refusal of bad input."""

from __future__ import annotations

from pathlib import Path

import pytest

from uav_duel_learner.config import ALGORITHMS, LearnerConfig, TrainConfig


def test_table_3_defaults() -> None:
    c = LearnerConfig()
    assert (c.gamma, c.tau, c.batch_size, c.actor_lr, c.critic_lr) == (0.95, 0.02, 1024, 1e-3, 1e-3)
    assert (c.attention_dim, c.k_meta, c.meta_beta) == (32, 1000, 3e-3)


def test_the_four_algorithms_are_switch_combinations() -> None:
    for name, (critic, meta) in ALGORITHMS.items():
        c = LearnerConfig.for_algorithm(name)
        assert (c.critic, c.meta, c.algorithm) == (critic, meta, name)
        assert c.twin == (critic == "attention")
    assert LearnerConfig.for_algorithm("maddpg", {"twin_q": True}).twin  # ablation switch
    with pytest.raises(ValueError, match="critic"):
        LearnerConfig.for_algorithm("maddpg", {"critic": "attention"})
    with pytest.raises(ValueError, match="algorithm"):
        LearnerConfig.for_algorithm("ppo")


@pytest.mark.parametrize(
    ("data", "field"),
    [
        ({"gama": 0.9}, "gama"),
        ({"gamma": 1.5}, "gamma"),
        ({"gamma": "0.9"}, "gamma"),
        ({"batch_size": 0}, "batch_size"),
        ({"batch_size": 3.5}, "batch_size"),
        ({"critic": "transformer"}, "critic"),
        ({"meta": "yes"}, "meta"),
        ({"actor_hidden": [64, -1]}, "actor_hidden"),
        ({"actor_hidden": "64"}, "actor_hidden"),
        ({"tau": float("nan")}, "tau"),
        ({"buffer_size": 10}, "buffer_size"),
        ({"tau_exp_min": 1.0, "tau_exp_max": 0.5}, "tau_exp_max"),
    ],
)
def test_bad_learner_config_names_the_field(data: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        LearnerConfig.from_dict(data)


def test_round_trip_and_yaml(tmp_path: Path) -> None:
    c = LearnerConfig.for_algorithm("meta-maddpg", {"actor_hidden": [32, 32], "k_meta": 50})
    assert LearnerConfig.from_dict(c.to_dict()) == c
    f = tmp_path / "run.yaml"
    f.write_text(
        "algo: critic-maddpg\nepisodes: 200\nn_envs: 8\nlearner:\n  batch_size: 256\narena:\n  t_max: 50\n"
    )
    t = TrainConfig.from_yaml(f, {"seed": 3})
    assert (t.algo, t.episodes, t.n_envs, t.seed, t.learner.batch_size, t.learner.critic) == (
        "critic-maddpg", 200, 8, 3, 256, "attention",
    )  # fmt: skip
    assert t.arena == {"t_max": 50}
    assert TrainConfig.from_dict(t.to_dict()) == t
    f.write_text("algo: maddpg\nlearner:\n  critic: attention\n")
    with pytest.raises(ValueError, match=r"learner\.critic"):
        TrainConfig.from_yaml(f)
    f.write_text("algo: maddpg\nepisods: 3\n")
    with pytest.raises(ValueError, match="episods"):
        TrainConfig.from_yaml(f)
    f.write_text("opponent: blue\n")
    with pytest.raises(ValueError, match="opponent"):
        TrainConfig.from_yaml(f)
    f.write_text("- a\n- b\n")
    with pytest.raises(ValueError, match="mapping"):
        TrainConfig.from_yaml(f)
