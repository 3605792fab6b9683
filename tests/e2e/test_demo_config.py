"""The demo's and the fly command's swarm files (pure: nothing is started)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from uav_duel_agents.fly import apply_overrides, team_summary
from uav_duel_agents.swarm import SwarmFileError, load_swarm_file
from uav_duel_learner.demo import DemoOptions, build_swarm, win_rates, write_run_files

REPO = Path(__file__).resolve().parents[2]
FLY = REPO / "ros2_ws" / "src" / "uav_duel_agents" / "config" / "fly_shipped.yaml"


def test_the_maddpg_demo_swarm_is_one_arena_six_agents_recorder_learner(tmp_path: Path) -> None:
    cfg = write_run_files(DemoOptions(algo="cm-maddpg", episodes=7, seed=5, t_max=40), tmp_path)
    roles = [p.role for p in cfg.processes]
    assert roles == ["arena"] + ["agent"] * 6 + ["recorder", "learner"]
    arena = cfg.processes[0]
    # six agents + the recorder + the demo's start gate
    assert arena.params["start_min_subscribers"] == 8
    assert arena.params["start_min_transition_subscribers"] == 2  # the learner and the recorder
    assert arena.params["episodes"] == 7 and arena.params["seed"] == 5 and arena.params["t_max"] == 40
    agents = {p.params["uav"]: p.params for p in cfg.processes if p.role == "agent"}
    for uav in ("adv1", "adv2", "adv3"):
        assert agents[uav]["policy"] == "actor" and agents[uav]["live_weights"] and agents[uav]["explore"]
        assert agents[uav]["t_max"] == 40  # the agents know the arena's episode length
    assert {agents[u]["policy"] for u in ("agt1", "agt2", "agt3")} == {"random"}
    learner = cfg.processes[-1].params
    assert learner["algorithm"] == "cm-maddpg" and learner["arena_namespaces"] == ["/arena1"]
    assert Path(learner["config_file"]) == (tmp_path / "learner.yaml").resolve()
    written = yaml.safe_load((tmp_path / "learner.yaml").read_text())
    assert written["batch_size"] == 256 and written["updates_per_step"] == 0.125
    rec = cfg.processes[-2].params
    assert Path(rec["output"]) == (tmp_path / "bag").resolve()


def test_the_mappo_demo_swarm_batches_arenas_and_schedules_the_opponents(tmp_path: Path) -> None:
    from uav_duel_learner.demo.spec import GATE_HITS, MAPPO_N_ENVS, MAPPO_OPPONENTS

    cfg = write_run_files(DemoOptions(seed=2), tmp_path)
    assert [p.role for p in cfg.processes] == ["arena"] + ["agent"] * 6 + ["recorder", "learner"]
    arena = cfg.processes[0].params
    assert arena["n_envs"] == MAPPO_N_ENVS and arena["wait_for_weights"] is True  # synchronous PPO
    assert yaml.safe_load(arena["opponent_schedule"]) == MAPPO_OPPONENTS  # the arena keeps the place
    assert MAPPO_OPPONENTS[0] == {"episodes": None, "until_red_hits": GATE_HITS, "opponents": "random"}
    agents = {p.params["uav"]: p.params for p in cfg.processes if p.role == "agent"}
    for uav in ("agt1", "agt2", "agt3"):  # ... and the blue agents fly the phase it announces
        assert (
            agents[uav]["policy"] == "schedule"
            and agents[uav]["pilot_schedule"] == arena["opponent_schedule"]
        )
    assert all(agents[u]["policy"] == "actor" and agents[u]["explore"] for u in ("adv1", "adv2", "adv3"))
    learner = cfg.processes[-1].params
    assert learner["algorithm"] == "mappo" and learner["min_rollout_steps"] == MAPPO_N_ENVS * 100
    assert learner["publish_every_updates"] == 1 and learner["max_policy_lag"] == 3
    assert yaml.safe_load((tmp_path / "learner.yaml").read_text()) == {}  # PPOConfig defaults: the recipe
    assert learner["torch_threads"] == 2  # the arena and the agents wait while it learns
    rec = cfg.processes[-2].params
    assert rec["record_envs"] == [0, MAPPO_N_ENVS - 1] and rec["arena_messages"] == "batched"
    with pytest.raises(ValueError, match="n_envs"):
        write_run_files(DemoOptions(n_envs=1), tmp_path / "x")
    with pytest.raises(ValueError, match="opponents"):
        write_run_files(DemoOptions(opponents=[{"opponents": "nobody"}]), tmp_path / "y")


def test_time_budget_leaves_episodes_to_the_demo(tmp_path: Path) -> None:
    data = build_swarm(DemoOptions(minutes=1.0), tmp_path)
    assert data["episodes"] >= 100_000  # the time budget ends the run, not the arena
    assert "t_max" not in data["arenas"][0]["params"]
    assert DemoOptions().budget_minutes == 10.0 and DemoOptions(algo="maddpg").budget_minutes == 5.0


def test_bad_learner_override_is_refused_naming_the_field(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="gamma"):
        write_run_files(DemoOptions(learner={"gamma": 1.5}), tmp_path)
    with pytest.raises(ValueError, match="batch_sise"):
        write_run_files(DemoOptions(algo="cm-maddpg", learner={"batch_sise": 3}), tmp_path)
    with pytest.raises(ValueError, match="batch_size"):  # a MADDPG field is no PPOConfig field
        write_run_files(DemoOptions(learner={"batch_size": 3}), tmp_path)
    assert not (tmp_path / "swarm.yaml").exists()


def test_win_rates_compare_first_and_last_episodes() -> None:
    assert win_rates([0] * 50 + [1] * 150) == (50, 0.0, 1.0)
    assert win_rates([0, 0, 1, 1, 1, 1]) == (3, 1 / 3, 1.0)  # fewer than 100: halves
    k, a, b = win_rates([])
    assert k == 0 and a != a and b != b  # NaN: no episodes


def test_fly_file_flies_the_shipped_policy(tmp_path: Path) -> None:
    data = yaml.safe_load(FLY.read_text())
    d = apply_overrides(data, tmp_path, FLY.parent)
    (tmp_path / "swarm.yaml").write_text(yaml.safe_dump(d))
    cfg = load_swarm_file(tmp_path / "swarm.yaml")
    red = [p.params for p in cfg.processes if p.role == "agent" and p.params["uav"].startswith("adv")]
    shipped = (FLY.parent.parent / "policies" / "hunter_red.safetensors").resolve()
    assert {Path(r["policy_file"]) for r in red} == {shipped}
    assert all(r["live_weights"] is False for r in red)
    assert [p.params["output"] for p in cfg.processes if p.role == "recorder"] == [str(tmp_path / "bag")]
    arena = next(p for p in cfg.processes if p.role == "arena")
    assert arena.params["start_min_subscribers"] == 7  # six agents and the recorder before step 0
    assert not any(p.role == "learner" for p in cfg.processes)


def test_fly_overrides_blue_policy_and_episodes(tmp_path: Path) -> None:
    data = yaml.safe_load(FLY.read_text())
    mine = tmp_path / "mine.safetensors"
    d = apply_overrides(data, tmp_path, FLY.parent, policy=str(mine), blue="scripted", episodes=3)
    assert d["episodes"] == 3
    assert d["arenas"][0]["red"]["policy_file"] == str(mine.resolve())
    assert d["arenas"][0]["blue"] == {"policy": "scripted"}
    assert data["episodes"] != 3  # the original is left alone
    with pytest.raises(SwarmFileError, match="--blue"):
        apply_overrides(data, tmp_path, FLY.parent, blue="actor")


def test_team_summary_counts_wins_and_hits() -> None:
    rows = [
        {"red_win": 1, "winner": "red", "hits_adv1": 2, "hits_agt1": 0},
        {"red_win": 0, "winner": "draw", "hits_adv1": 0, "hits_agt1": 1},
    ]
    s = team_summary(rows, ["adv1", "agt1"], 1)
    assert s["red_win_rate"] == 0.5 and s["draw_rate"] == 0.5 and s["blue_win_rate"] == 0.0
    assert (s["red_hits"], s["blue_hits"]) == (2, 1)
