"""experiments/evaluate_opponents.py: the mirrored frame for a red-trained policy flying blue, and a tiny run."""

from __future__ import annotations

import json
import math
from pathlib import Path

import evaluate_opponents as ev
import numpy as np
import yaml

from support.mirror_game import heading_policy, linear_policy, mirror_game_blue_actions, random_states
from uav_duel_agents.policy_file import load_policy
from uav_duel_learner.config import TrainConfig
from uav_duel_learner.evaluation import evaluate
from uav_duel_learner.export import export_policy
from uav_duel_learner.opponents import file_policy, make_opponent
from uav_duel_learner.train import Trainer
from uav_duel_sim.core.arena import BatchArena
from uav_duel_sim.core.observation import local_observations, mirror_observations
from uav_duel_sim.core.params import ArenaParams


def _policy_file(path: Path) -> Path:
    cfg = TrainConfig.from_dict({"algo": "cm-maddpg", "n_envs": 2, "tensorboard": False,
                                 "learner": {"actor_hidden": [8], "buffer_size": 2048}})  # fmt: skip
    trainer = Trainer(cfg, None)
    trainer.run_block()  # 2 episodes, no update (warm-up): an untrained policy is enough here
    return export_policy(path, trainer.policy_file())


def test_mirrored_blue_observation_looks_like_a_red_spawn() -> None:
    """Blue spawns mirrored at x > 0 facing pi; turned by 180 degrees it must sit where red spawns."""
    p = ArenaParams()
    obs = BatchArena(p, n_envs=64, seed=3).reset()
    blue_as_red, red = mirror_observations(obs[:, p.n_red :], p.n_blue, p.n_red), obs[:, : p.n_red]
    for o in (blue_as_red, red):  # own x in red's spawn band, heading about +x
        assert np.all((o[..., 0] >= -p.spawn_x_far - 1e-6) & (o[..., 0] <= -p.spawn_x_near + 1e-6))
        assert np.all(np.abs(o[..., -1]) <= p.spawn_yaw_jitter + 1e-5)
        assert np.all(o[..., -1] >= -math.pi) and np.all(o[..., -1] < math.pi)
    n_own = 2 * p.n_blue  # opponents (the red team, seen from blue) are now on the far side
    assert np.all(blue_as_red[..., n_own : n_own + 2 * p.n_red : 2] > 0)
    np.testing.assert_allclose(blue_as_red[..., -2], obs[:, p.n_red :, -2])  # speed untouched


def test_a_policy_against_its_own_mirror_image_plays_a_symmetric_game(tmp_path: Path) -> None:
    """If the mirror (frame, slots, list orders) were wrong, one side would be systematically favoured.

    The policy must act on what it sees (an untrained one flies the same in any frame): every actor heads
    for +x and fires, which is "at the enemy" only in red's frame. Mirrored, blue meets red head on and
    both teams hit; shown its raw frame, blue would fly away and nobody would hit (measured: 0.04 - 0.00).
    """
    path = heading_policy(tmp_path / "policy.safetensors")
    res = evaluate(file_policy(path), file_policy(path, mirrored=True), 400, seed=5)
    assert abs(res["win_rate"] - 0.5) < 0.1, res  # binomial sd 0.025
    assert abs(res["red_return"] - res["blue_return"]) < 0.5 * max(1.0, abs(res["red_return"])), res
    assert res["red_hits"] > 0.2 and res["blue_hits"] > 0.2, res  # measured 0.37 - 0.39: an engagement
    assert abs(res["red_hits"] - res["blue_hits"]) < 0.15, res


def test_a_mirrored_policy_flies_blue_as_red_flies_the_mirror_image_game(tmp_path: Path) -> None:
    """Action by action: the mirrored file policy (and the `policy-mirrored:` opponent) on blue's raw
    observations does what red actor n-1-k does in the game turned by 180 degrees, built from the world
    state; with random linear actors (one per slot) every feature, the frame and the slot order count."""
    p = ArenaParams()
    path = linear_policy(tmp_path / "linear.safetensors", p.n_red)
    actors = list(load_policy(path).actors.values())
    pos, yaw, speed = random_states(500, p.n_red, p.n_blue, seed=2)
    blue_obs = local_observations(pos, yaw, speed, p.n_red)[:, p.n_red :]
    want = mirror_game_blue_actions(actors, pos, yaw, speed, p.n_red)
    raw = np.stack([actors[k].greedy(blue_obs[:, k]) for k in range(p.n_blue)], 1)
    assert (raw != want).mean() > 0.5  # the check can tell a raw (or unmirrored) frame from the mirror
    rng = np.random.default_rng(0)
    for pol in (file_policy(path, mirrored=True), make_opponent(f"policy-mirrored:{path}", p)):
        np.testing.assert_array_equal(pol(blue_obs, rng, None), want)


def test_evaluate_opponents_tiny(tmp_path: Path) -> None:
    proto = tmp_path / "p.yaml"
    proto.write_text(yaml.safe_dump({"name": "syn", "algorithms": ["cm-maddpg"], "seeds": [0]}))
    rdir = tmp_path / "results" / "syn" / "cm-maddpg" / "seed0"
    _policy_file(rdir / "policy.safetensors")
    (rdir / "done.json").write_text(json.dumps({"episodes": 1}))
    args = ["--protocol", str(proto), "--results", str(tmp_path / "results"), "--episodes", "20"]
    assert ev.main(args) == 0
    out = json.loads((tmp_path / "results" / "syn" / "eval.json").read_text())
    assert set(out["baselines"]) == {"random", "idle", "scripted"}
    res = out["trained"]["cm-maddpg/seed0"]
    assert set(res) == {"random", "scripted", "frozen cm-maddpg/seed0 raw", "frozen cm-maddpg/seed0 mirrored"}
    assert all(r["episodes"] == 20 and 0.0 <= r["win_rate"] <= 1.0 for r in res.values())


def test_league_tiny(tmp_path: Path) -> None:
    """Two untrained policies and the pilots: every ordered pairing is played, the table and JSON agree."""
    import league

    proto = tmp_path / "syn.yaml"
    proto.write_text(yaml.safe_dump({"name": "syn", "algorithms": ["cm-maddpg"], "seeds": [0, 1]}))
    for seed in (0, 1):
        rdir = tmp_path / "results" / "syn" / "cm-maddpg" / f"seed{seed}"
        _policy_file(rdir / "policy.safetensors")
        (rdir / "done.json").write_text(json.dumps({"episodes": 1}))
    doc = tmp_path / "RESULTS.md"
    doc.write_text("# R\n\nprose stays\n")
    args = ["--protocols", str(proto), "--results", str(tmp_path / "results"), "--episodes", "10",
            "--doc", str(doc), "--figure", str(tmp_path / "elo.png")]  # fmt: skip
    assert league.main(args) == 0
    out = json.loads((tmp_path / "results" / "league" / "league.json").read_text())
    pilots = [f"pilot:{p}" for p in league.PILOTS]
    assert pilots[:3] == ["pilot:random", "pilot:scripted", "pilot:idle"] and len(pilots) >= 7  # the core's
    assert out["players"] == [*pilots, "syn/cm-maddpg/seed0", "syn/cm-maddpg/seed1"]
    k = len(out["players"])
    score, games = np.array(out["score"]), np.array(out["games"])
    np.testing.assert_allclose(games, 20 * (1 - np.eye(k)))  # 10 games on each side of every pairing
    np.testing.assert_allclose(score + score.T, games)
    elo = dict(zip(out["players"], out["elo"], strict=True))
    assert elo["pilot:random"] == 1000.0 and elo["pilot:scripted"] > elo["syn/cm-maddpg/seed0"]
    nash = np.array(out["nash_average"])
    assert nash.shape == (k,) and nash.max() <= out["nash_exploitability"] + 1e-9 < 0.05
    assert abs(sum(out["nash_mixture"]) - 1.0) < 1e-3
    text = doc.read_text()
    assert "prose stays" in text and "| syn/cm-maddpg | 2 |" in text and (tmp_path / "elo.png").is_file()
