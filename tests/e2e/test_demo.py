"""`make demo` end to end: the demo's own code path starts the real processes (arena, six agents, learner,
recorder) and trains online over DDS for a few short episodes.

What must hold, and is checked against what the nodes themselves published or recorded:
- every transition the arena produced reached the learner (its TrainingStatus counts, no lost batch);
- weights with rising versions reached every red agent, and were flown: the red agents' actions in the bag
  carry the versions, never 0 (the start gate: no episode without the learner's weights), rising mid-run;
- the bag holds every episode (one EpisodeResult per episode played);
- the report (analysis CSV/JSON/plots) and the final policy file were written, the policy at least as new as
  what the agents flew.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml
from rclpy.serialization import deserialize_message

from uav_duel_agents.policy_file import load_policy
from uav_duel_msgs.msg import EpisodeResult, UavAction
from uav_duel_sim.bag.mcap_bag import iter_raw_messages

# 6 x 80 steps: the learner's first updates (torch warms up: ~0.5 s at load 15) land well before the end
EPISODES, T_MAX = 6, 80
RED = ("adv1", "adv2", "adv3")


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.timeout(240)
def test_the_maddpg_demo_trains_online_over_ros(ros, tmp_path: Path) -> None:
    # A tiny schedule: learning starts with the first episode's batch (warm-up 0, batch 16), a new
    # weights version every 2 updates, so new versions reach the agents while the later episodes run.
    learner_cfg = tmp_path / "learner.yaml"
    learner_cfg.write_text(
        yaml.safe_dump(
            {
                "batch_size": 16,
                "warmup_steps": 0,
                "updates_per_step": 0.5,
                "buffer_size": 1000,
                "k_meta": 2,
                "meta_recent_episodes": 2,
            }
        )
    )
    out = tmp_path / "run"
    demo = ros.python(
        "-m", "uav_duel_learner.demo", "--algo", "cm-maddpg", "--episodes", str(EPISODES), "--t-max", str(T_MAX),
        "--out", str(out), "--learner-config", str(learner_cfg), "--publish-every", "2",
        "--no-baselines", "--no-progress", "--seed", "3",
        name="demo",
    )  # fmt: skip
    rc = demo.popen.wait(timeout=220)
    log = demo.output()
    assert rc == 0, log
    assert "demo done" in log, log
    fig = json.loads((out / "demo.json").read_text())

    # Transitions: every step of every episode reached the learner, none lost or rejected.
    assert fig["arena_steps"] == EPISODES * T_MAX
    assert fig["learner_env_steps"] == EPISODES * T_MAX, fig
    assert fig["learner_episodes"] == EPISODES, fig
    assert fig["learner_updates"] > 0
    assert fig["learner_counters"].get("batches_lost", 0) == 0
    assert fig["learner_counters"].get("batches_rejected", 0) == 0

    # Weights: every red agent accepted rising versions (its own counters) and flew them (the bag).
    bag = out / "bag"
    flown: dict[str, dict[tuple[int, int], tuple[int, int]]] = {u: {} for u in RED}
    for m in iter_raw_messages(bag, topics=["/arena1/actions"]):
        a = deserialize_message(m.data, UavAction)
        if a.name in flown:
            answer = (int(a.action), int(a.policy_version))
            # An agent answers a state the arena re-sent (a lockstep wait) again, with the same action and
            # version: a second message for a step is allowed, a different answer is not.
            first = flown[a.name].setdefault((a.episode, a.step), answer)  # the step's first answer
            assert first == answer, (a.name, a.episode, a.step)
    for uav in RED:
        seen = fig["agent_versions_seen"][uav]
        assert len(seen) >= 2 and seen == sorted(set(seen)), (uav, seen)
        assert fig["agent_weights_rejected"][uav] == 0
        v = [version for _, version in (flown[uav][k] for k in sorted(flown[uav]))]
        # one answered step per step; the recorder may miss a few on busy cores (publisher keep-last depth)
        assert 0.9 * EPISODES * T_MAX <= len(v) <= EPISODES * T_MAX, (uav, len(v))
        assert min(v) >= 1, f"{uav} flew without the learner's weights"
        assert v == sorted(v), f"{uav}: versions not rising"
        assert max(v) > v[0], f"{uav} never flew a newer version than {v[0]}"

    # The bag holds every episode.
    results = [
        deserialize_message(m.data, EpisodeResult).episode
        for m in iter_raw_messages(bag, topics=["/arena1/episode_result"])
    ]
    assert sorted(results) == list(range(EPISODES))

    # Report and policy file.
    report = out / "report"
    for name in ("episodes.csv", "episodes.json", "win_rate.png", "uav_rewards.png", "table.txt"):
        assert (report / name).stat().st_size > 0, name
    assert json.loads((report / "episodes.json").read_text())["summary"]["episodes"] == EPISODES
    assert fig["bag_episodes"] == EPISODES
    pol = load_policy(out / "policy.safetensors")
    assert list(pol.actors) == list(RED)
    assert pol.metadata["algorithm"] == "cm-maddpg"
    assert pol.metadata["policy_version"] >= max(version for f in flown.values() for _, version in f.values())
    assert "uav_duel_learner.demo" in pol.metadata["provenance"]["command"]
