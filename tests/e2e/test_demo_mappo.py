"""`make demo`'s default (MAPPO over a batched arena) end to end, at toy size: the demo's own code path starts
the real processes (an arena node of N arenas, six agents, the MAPPO learner, the recorder) and trains over DDS.

What must hold, checked against what the nodes published or recorded:
- every arena-step of every round reached the learner as rollouts and was learned from (none lost, stale or
  rejected), one PPO update per round's worth of rollouts;
- new weights after every update reached every red agent and were flown: the agents' ActionBatches in the
  bag carry rising versions and the behaviour log-probabilities of sampled actions; each round waited for
  the weights learnt from the rounds before it (synchronous PPO);
- the arena's opponent schedule moved to its second phase after its first phase's episodes, and the blue
  agents flew it: from then on the recorded first arena's blue team flies the scripted pilot (its actions
  are the scripted pilot's on the recorded states);
- the bag holds the recorded arenas' episodes; the report and the policy file (MAPPO, a flight mode) exist.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from rclpy.serialization import deserialize_message

from uav_duel_agents.policy_file import flight_of, load_policy
from uav_duel_msgs.msg import ActionBatch, ArenaStateBatch, EpisodeResultBatch
from uav_duel_sim import convert, ros_topics
from uav_duel_sim.bag.mcap_bag import iter_raw_messages
from uav_duel_sim.core.observation import local_observations
from uav_duel_sim.core.params import ArenaParams
from uav_duel_sim.core.pilots import scripted_pilot

N, T_MAX, ROUNDS, SWITCH = 8, 20, 5, 16  # 2 rounds of random blue, then scripted in half the arenas
RED, BLUE = ("adv1", "adv2", "adv3"), ("agt1", "agt2", "agt3")


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.timeout(300)
def test_the_mappo_demo_trains_over_a_batched_arena(ros, tmp_path: Path) -> None:
    learner_cfg = tmp_path / "learner.yaml"
    learner_cfg.write_text(
        yaml.safe_dump({"actor_hidden": [16], "critic_hidden": [16], "minibatch_size": 40})
    )
    opponents = tmp_path / "opponents.yaml"
    # (listing order matters: the first half of the arenas flies the first opponent)
    opponents.write_text(yaml.safe_dump([{"episodes": SWITCH, "opponents": "random"},
                                         {"opponents": {"scripted": 1, "random": 1}}], sort_keys=False))  # fmt: skip
    out = tmp_path / "run"
    demo = ros.python(
        "-m", "uav_duel_learner.demo", "--n-envs", str(N), "--t-max", str(T_MAX), "--episodes", str(N * ROUNDS),
        "--opponents", str(opponents), "--learner-config", str(learner_cfg), "--out", str(out),
        "--no-baselines", "--no-progress", "--seed", "4", name="demo",
    )  # fmt: skip
    rc = demo.popen.wait(timeout=280)
    log = demo.output()
    assert rc == 0, log
    fig = json.loads((out / "demo.json").read_text())
    steps = N * T_MAX * ROUNDS
    assert fig["algorithm"] == "mappo" and fig["arena_steps"] == steps, fig
    c = fig["learner_counters"]
    assert fig["learner_env_steps"] == steps and c["transitions_accepted"] == steps, c
    assert c["batches_lost"] == 0 and c["batches_rejected"] == 0 and c["transitions_stale"] == 0, c
    assert 1 <= fig["learner_updates"] <= ROUNDS and fig["learner_episodes"] == N * ROUNDS, fig
    assert fig["opponent_phase_final"] == 1

    bag = out / "bag"
    # the recorded arenas' states (their rows only: record_envs [0, N-1]) and every agent's answers
    states: dict[tuple[int, int], convert.StateBatchArrays] = {}
    for m in iter_raw_messages(bag, topics=[f"/arena1/{ros_topics.ARENA_STATE_BATCH_TOPIC}"]):
        s = convert.state_batch_from_msg(deserialize_message(m.data, ArenaStateBatch))
        states[(s.episode, s.step)] = s
    assert {s.env_ids.tolist() == [0, N - 1] for s in states.values()} == {True}
    versions: dict[str, list[int]] = {u: [] for u in RED}
    round_versions: dict[int, set[int]] = {}
    scripted_checked = 0
    p = ArenaParams(t_max=T_MAX)
    for m in iter_raw_messages(bag, topics=[f"/arena1/{ros_topics.ACTION_BATCH_TOPIC}"]):
        a = deserialize_message(m.data, ActionBatch)
        acts = np.asarray(a.actions, np.int64)
        if a.name in RED:
            versions[a.name].append(int(a.policy_version))
            round_versions.setdefault(a.episode // N, set()).add(int(a.policy_version))
            lp = np.asarray(a.log_probs, np.float32)
            assert (
                lp.size == acts.size and (lp <= 0).all() and (lp < 0).any()
            )  # sampled, with their log-probs
        elif a.name == "agt1" and a.episode >= SWITCH and (a.episode, a.step) in states:
            # phase 1: arena 0 (the first half) flies scripted blue: its action is the pilot's on the state
            s = states[(a.episode, a.step)]
            obs = local_observations(s.state[:, :, :2], s.state[:, :, 2], s.state[:, :, 3], p.n_red)[0, 3]
            want = scripted_pilot(obs[None], None, p, cooldown=s.cooldown[0, 3:4])[0]
            assert acts[0] == want, (a.episode, a.step)
            scripted_checked += 1
    assert scripted_checked >= T_MAX
    for uav, v in versions.items():
        assert min(v) >= 1 and v == sorted(v) and max(v) > v[0], (uav, v[:5], v[-5:])
    # synchronous PPO (wait_for_weights): round k is flown by version k + 1, the weights learnt from rounds
    # 0..k-1 (version 1: the first weights); only its first steps may still see version k, before the new
    # weights reach an agent. An arena running ahead of the learner would fly older versions.
    assert sorted(round_versions) == list(range(ROUNDS))
    for k, vs in round_versions.items():
        assert max(vs) == k + 1 and vs <= {k, k + 1}, (k, vs)

    results = [deserialize_message(m.data, EpisodeResultBatch)
               for m in iter_raw_messages(bag, topics=[f"/arena1/{ros_topics.EPISODE_RESULT_BATCH_TOPIC}"])]  # fmt: skip
    assert len(results) == ROUNDS and fig["bag_episodes"] == 2 * ROUNDS
    for name in ("episodes.csv", "episodes.json", "win_rate.png", "table.txt"):
        assert (out / "report" / name).stat().st_size > 0, name
    pol = load_policy(out / "policy.safetensors")
    assert list(pol.actors) == list(RED) and pol.metadata["algorithm"] == "mappo"
    assert flight_of(pol.metadata)[0] in ("greedy", "sample")
    assert pol.metadata["policy_version"] >= max(max(v) for v in versions.values())
