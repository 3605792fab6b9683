"""Issue 13 part 2: every per-step link of a keyed swarm against a rogue holding an agent's keys.

A swarm started by the runner (keys on by default: uav_duel_agents.swarm.key_needs) runs one arena (one arena,
or four in lockstep: the batched messages), six scripted agents and the learner, while ``rogue_feed.py`` with
adv2's keyring (its action and state keys, the learner's public key, the run id) answers every real message
with forgeries and replays (see its docstring): states to the agents, transitions/rollouts and episode
results to the learner, the learner's TrainingStatus to the arena (which holds every episode for a valid
one: ``max_learner_backlog``). Each receiver refuses each kind and counts it by reason, and the feed that
verifies (the learner's keys; what the learner takes), transitions/rollouts and episode results, is bit for
bit that of the same arena and seed flown without agents, learner or rogue.
"""

from __future__ import annotations

import signal
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fault_support import START_TIMEOUT, Watch, agent_status_topic, arena_status_topic, ros_args

from support.ros_procs import RosProcesses, ros_context, wait_for
from uav_duel_msgs.msg import EpisodeResult, EpisodeResultBatch, RolloutBatch, TransitionBatch
from uav_duel_sim import auth, convert, ros_topics

HERE = Path(__file__).resolve().parent
ROUNDS, T_MAX = 2, 20  # rounds compared (each one batch: whole-episode batches), steps per episode
NS = "/arena1"
FIELDS = {
    TransitionBatch: ("obs", "actions", "rewards", "next_obs", "terminated", "truncated", "defaulted"),
    RolloutBatch: ("states", "cooldowns", "actions", "rewards", "log_probs", "defaulted", "truncated"),
}


def _arrays(msgs: list, n_agents: int = 6) -> list[dict[str, np.ndarray]]:
    """The first ROUNDS batches (by episode) as arrays: what must not change."""
    out = []
    for m in sorted(msgs, key=lambda m: (m.episode, m.first_step))[:ROUNDS]:
        t = (
            convert.rollout_from_msg(m, n_agents=n_agents, n_red=3)
            if isinstance(m, RolloutBatch)
            else convert.transitions_from_msg(m)
        )
        out.append({"episode": np.asarray(t.episode), **{f: getattr(t, f) for f in FIELDS[type(m)]}})
    return out


@pytest.mark.ros
@pytest.mark.parametrize("n_envs", [1, 4])
def test_forged_and_replayed_states_feed_and_status_are_refused(
    ros: RosProcesses, tmp_path: Path, n_envs: int
) -> None:
    batched = n_envs > 1
    feed_type = RolloutBatch if batched else TransitionBatch
    feed_topic = ros_topics.arena_topic(
        NS, ros_topics.ROLLOUT_TOPIC if batched else ros_topics.TRANSITIONS_TOPIC
    )
    feed_qos = ros_topics.ROLLOUT_QOS if batched else ros_topics.TRANSITIONS_QOS
    result_type = EpisodeResultBatch if batched else EpisodeResult
    result_topic = ros_topics.arena_topic(
        NS, ros_topics.EPISODE_RESULT_BATCH_TOPIC if batched else ros_topics.EPISODE_RESULT_TOPIC
    )
    common = {"t_max": T_MAX, "action_timeout_s": 0.0, "n_envs": n_envs}
    keys = tmp_path / "keys"
    swarm = {
        "episodes": 500 * n_envs,  # more than the test waits for: it stops the swarm when it has seen enough
        "arenas": [
            {
                "namespace": "arena1",
                "seed": 7,
                "params": {
                    **common,
                    # the six agents and the rogue read the states; the learner, the rogue and the test the feed
                    "start_min_subscribers": 7,
                    "start_min_transition_subscribers": 3,
                    "max_learner_backlog": 1_000_000,  # each episode waits for a (valid) learner status
                },
                "red": {"policy": "scripted"},
                "blue": {"policy": "scripted"},
            }
        ],
        "learner": {"params": {"status_period": 0.2, "torch_threads": 1}},
    }
    f = tmp_path / "swarm.yaml"
    f.write_text(yaml.safe_dump(swarm))
    rogue_ring = keys / auth.keyring_file_name("arena1/adv2")
    learner_ring_path = keys / auth.keyring_file_name("learner")
    learner_status = ros_topics.learner_node_status_topic("/learner")
    with ros_context(ros.domain_id) as ctx:
        w = Watch(ctx)
        feed = w.collect(feed_type, feed_topic, feed_qos)
        results = w.collect(result_type, result_topic, ros_topics.RESULT_QOS)
        arena_st, adv1_st = arena_status_topic(NS), agent_status_topic(NS, "adv1")
        w.watch_status(arena_st, adv1_st, learner_status)
        swarm_proc = ros.run("uav_duel_agents", "swarm", str(f), "--keys-dir", str(keys), name="swarm")
        wait_for(learner_ring_path.exists, START_TIMEOUT, "the run's keyrings")
        rogue = ros.python(
            str(HERE / "rogue_feed.py"), NS, str(rogue_ring), str(n_envs), "/learner",
            str(keys / auth.keyring_file_name("arena1/arena")), name="rogue",
        )  # fmt: skip
        learner_ring = auth.load_keyring(learner_ring_path)
        assert learner_ring is not None
        label = auth.feed_label(NS)
        mac = auth.Gmac(learner_ring.hmac_key(label), learner_ring.run_id, label)

        def verified(got: list) -> list:
            """The feed messages the learner's keys take (each once), in arrival order."""
            out = []
            for _, m in got:
                try:
                    auth.check_feed_tag(mac, m)
                except auth.AuthError:
                    continue
                if m.arena == "/arena2/arena":  # the compromised arena's: the learner refuses the name
                    continue
                if bytes(m.auth) not in {bytes(x.auth) for x in out}:
                    out.append(m)
            return out

        def all_refused() -> bool:
            a, g, lr = w.counters(arena_st), w.counters(adv1_st), w.counters(learner_status)
            need = [
                *(g.get(f"states_rejected_{r}", 0) for r in auth.RECEIVE_REASONS),
                *(lr.get(f"batches_rejected_{r}", 0) for r in (*auth.RECEIVE_REASONS, "wrong_arena")),
                *(lr.get(f"episode_results_rejected_{r}", 0) for r in (*auth.RECEIVE_REASONS, "wrong_arena")),
                *(a.get(f"training_status_rejected_{r}", 0) for r in auth.SIGNATURE_REASONS),
            ]
            # (each node reports on its own period: wait until each has reported the rounds compared)
            flown = g.get("actions_sent", 0) >= ROUNDS * T_MAX and a.get("steps", 0) >= ROUNDS * T_MAX
            return all(need) and flown and lr.get("batches_accepted", 0) >= ROUNDS + 1

        w.spin_until(all_refused, 240, "every forgery refused and the learner's batches", [swarm_proc, rogue])
        got = {t: w.counters(t) for t in (arena_st, adv1_st, learner_status)}
        swarm_proc.signal(signal.SIGINT)
        rogue.signal(signal.SIGINT)
        assert swarm_proc.popen.wait(60) == 0, swarm_proc.output()[-3000:]
        rogue.popen.wait(30)
        accepted, accepted_results = verified(feed), verified(results)
        w.close()
    assert "rogue done" in rogue.output(), rogue.output()[-3000:]
    assert not list(keys.glob("*.keyring.json"))  # the run's keys end with it (the private key included)
    arena, adv1, learner = got[arena_st], got[adv1_st], got[learner_status]
    # nothing forged got through: no malformed or duplicate batch reached the learner's checks, every real
    # one was taken, and the arena took the learner's statuses (it starts no episode without one)
    assert learner["batches_rejected"] == 0 and learner["batches_duplicate"] == 0, learner
    assert learner["batches_lost"] == 0 and learner["episode_results_duplicate"] == 0, learner
    assert arena["training_status_accepted"] >= 1 and arena["actions_rejected"] == 0, arena
    assert adv1["actions_sent"] >= ROUNDS * T_MAX, adv1
    # the runner's keys: every protocol node fails closed (require_auth), whatever the suite's environment
    assert arena["auth_required"] == adv1["auth_required"] == learner["auth_required"] == 1
    out = ros.logs()
    assert "rejected ArenaState" in out and "refused " in out and "learner status refused" in out
    # the same arena and seed, flown by its own pilots, no learner, no rogue: the same feed
    ref_args = ros_args(
        "/ref", seed=7, episodes=ROUNDS * n_envs, red_pilot="scripted", blue_pilot="scripted",
        start_min_transition_subscribers=1, **common,
    )  # fmt: skip
    with ros_context(ros.domain_id) as ctx:
        w = Watch(ctx)
        ref_topic = feed_topic.replace(NS, "/ref")
        clean = w.collect(feed_type, ref_topic, feed_qos)
        clean_results = w.collect(result_type, result_topic.replace(NS, "/ref"), ros_topics.RESULT_QOS)
        ref = ros.run("uav_duel_sim", "arena", *ref_args, name="ref")
        w.spin_until(
            lambda: not ref.alive() and len(clean) >= ROUNDS and len(clean_results) >= ROUNDS,
            120, "the reference run",
        )  # fmt: skip
        w.close()
    want, have = _arrays([m for _, m in clean]), _arrays(accepted)
    assert len(have) == ROUNDS and len(want) == ROUNDS
    for a, b in zip(have, want, strict=True):
        for field in a:
            np.testing.assert_array_equal(a[field], b[field], err_msg=field)
    # and the episode results that verify are the reference run's (every field but the arena's name)
    fields = (
        "episode",
        "steps",
        "returns",
        "hits",
        "misses",
        "times_hit",
        "red_return",
        "blue_return",
        "winner",
    )

    def firsts(msgs: list) -> list[dict[str, np.ndarray]]:
        ms = sorted(msgs, key=lambda m: m.episode)[:ROUNDS]
        return [{f: np.asarray(getattr(m, f)) for f in fields} for m in ms]

    want_r, have_r = firsts([m for _, m in clean_results]), firsts(accepted_results)
    assert len(have_r) == ROUNDS and len(want_r) == ROUNDS
    for a, b in zip(have_r, want_r, strict=True):
        for field in fields:
            np.testing.assert_array_equal(a[field], b[field], err_msg=field)
