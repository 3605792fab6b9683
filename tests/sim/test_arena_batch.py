"""The arena node with N arenas (n_envs > 1) over DDS, with real agent processes.

The fast path is checked against naive oracles: the arena's states, rewards, rollouts and results against
the core (`BatchArena`) stepped directly on the actions the agents sent, and each agent's batched answer
against N single-agent calls (one arena at a time, on the core's observation of the published state).
"""

from __future__ import annotations

import array
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from batch_listener import BatchListener
from test_arena_node import ros_args

from support.ros_procs import RosProcesses, ros_context
from uav_duel_agents.policy_file import load_policy
from uav_duel_msgs.msg import ActionBatch, EpisodeResult, UavState
from uav_duel_sim import auth, cdr, convert
from uav_duel_sim.core.arena import BatchArena
from uav_duel_sim.core.observation import local_observations
from uav_duel_sim.core.params import TEAM_BLUE, Action, ArenaParams, uav_names
from uav_duel_sim.core.pilots import random_pilot, scripted_pilot

pytestmark = pytest.mark.ros

NAMES = uav_names(3, 3)
REPO = Path(__file__).resolve().parents[2]
POLICY = REPO / "ros2_ws" / "src" / "uav_duel_agents" / "policies" / "cm_maddpg_red.safetensors"
# Who flies what in the oracle test: the red actors sample (with log-probabilities), agt3 flies adv1's
# network greedily, agt1 and agt2 are the scripted and the random pilot.
SEEDS = {uav: 10 + k for k, uav in enumerate(NAMES)}
TIE = 1e-4  # a batched and a one-row matmul may differ in the last bits: a closer choice is a tie


def start_agents(ros: RosProcesses, ns: str, **params: object) -> dict[str, object]:
    procs = {}
    for uav in NAMES:
        if uav.startswith("adv") or uav == "agt3":
            kind = {"policy": "actor", "policy_file": POLICY, "live_weights": False}
            kind.update({"explore": True} if uav.startswith("adv") else {"actor_name": "adv1"})
        else:
            kind = {"policy": "scripted" if uav == "agt1" else "random"}
        procs[uav] = ros.run(
            "uav_duel_agents", "agent", *ros_args(ns, uav=uav, seed=SEEDS[uav], **kind, **params), name=uav
        )
    return procs


def sent_by_key(lis: BatchListener) -> dict[tuple[int, int], dict[str, cdr.ActionBatchArrays]]:
    """Each agent's answer to each state; an answer to a re-sent state must repeat the first."""
    out: dict[tuple[int, int], dict[str, cdr.ActionBatchArrays]] = {}
    for a in lis.sent:
        first = out.setdefault((a.episode, a.step), {}).setdefault(a.name, a)
        assert first.actions.tobytes() == a.actions.tobytes() and first.policy_version == a.policy_version
    return out


def single_calls(uav: str, obs: np.ndarray, cooldown: np.ndarray, rng: np.random.Generator, net) -> list:  # type: ignore[no-untyped-def]
    """The naive oracle of one agent's batched answer: (action, log-prob or None, margin) per arena.

    The policies written out plainly, one arena at a time: Gumbel-max sampling from softmax(logits) for
    the exploring actors (the draws of `NumpyActor.sample` in row order), argmax for the greedy one, the
    core's pilots on (1, obs_dim). `margin` is how clearly the choice won (inf for the pilots).
    """
    p = ArenaParams()
    out = []
    for k in range(obs.shape[0]):
        o = obs[k : k + 1]
        if uav.startswith("adv"):
            z = net.logits(o)[0]  # tau_exp 1: no learner publishes one
            g = -np.log(-np.log(rng.random((1, 6), dtype=np.float32).clip(1e-12, None)))[0]
            s = z + g
            a = int(s.argmax())
            z64 = z.astype(np.float64)
            lp = z64[a] - z64.max() - np.log(np.exp(z64 - z64.max()).sum())
            out.append((a, lp, float(s[a] - np.partition(s, -2)[-2])))
        elif uav == "agt3":
            z = net.logits(o)[0]
            out.append((int(z.argmax()), 0.0, float(z.max() - np.partition(z, -2)[-2])))
        elif uav == "agt1":
            out.append(
                (int(scripted_pilot(o, None, p, team=TEAM_BLUE, cooldown=cooldown[k])[0]), None, np.inf)
            )
        else:
            out.append((int(random_pilot(o, rng, p, team=TEAM_BLUE, cooldown=cooldown[k])[0]), None, np.inf))
    return out


def test_batched_lockstep_agrees_with_the_core_and_with_single_agent_calls(ros: RosProcesses) -> None:
    ns, n, t_max, rounds, seed = "/bls", 8, 12, 2, 3
    start_agents(ros, ns, t_max=t_max)
    with ros_context(ros.domain_id) as ctx:
        lis = BatchListener(ctx, ns)
        uav_states: dict[int, list[UavState]] = {0: [], 5: []}
        for k, topic in ((0, "uav/agt2/state"), (5, "env5/uav/agt2/state")):
            lis.node.create_subscription(UavState, lis.topic(topic), uav_states[k].append, 10000)
        # Every agent's answer is compared: this reader must have matched all six writers before step 0.
        lis.spin_until(
            lambda: lis.sent_sub.get_publisher_count() >= 6, 120, "the six agents' ActionBatch writers"
        )
        arena = ros.run(
            "uav_duel_sim", "arena",
            *ros_args(ns, n_envs=n, episodes=n * rounds, t_max=t_max, seed=seed, transition_batch_steps=5,
                      start_min_subscribers=7, action_timeout_s=5.0, status_period_s=0.2,
                      uav_topic_envs="[0, 5]"),
        )  # fmt: skip
        lis.spin_until(lambda: arena.popen.poll() is not None, 120, "the arena to play its rounds")
        lis.drain(0.3)
        assert arena.popen.returncode == 0, arena.output()
    assert [r.episode for r in lis.results] == [
        0,
        n,
    ]  # a round's ids: base + k, the next round's from base + N
    answers = sent_by_key(lis)
    states = {(s.episode, s.step): s for s in lis.states}
    assert sorted(states) == [(e, t) for e in (0, n) for t in range(t_max + 1)], "a state is missing"

    # 1. The core stepped directly on the agents' actions reproduces every state, rollout and result.
    pf = load_policy(POLICY)
    version = pf.metadata["policy_version"]
    p = ArenaParams(t_max=t_max)
    core = BatchArena(p, n_envs=n, seed=seed)
    for base in (0, n):
        core.reset()  # the arena's generator goes on from round to round: the same spawns
        roll = lis.round_rollout(base)
        result = next(r for r in lis.results if r.episode == base)
        for t in range(t_max + 1):
            st = core.state
            packed = np.concatenate([st.pos, st.yaw[..., None], st.speed[..., None]], axis=-1)
            np.testing.assert_array_equal(states[base, t].state, packed, err_msg=f"round {base} step {t}")
            np.testing.assert_array_equal(states[base, t].cooldown, st.cooldown)
            np.testing.assert_array_equal(roll.states[t], packed.astype(np.float32))
            np.testing.assert_array_equal(roll.cooldowns[t], st.cooldown)
            if t == t_max:
                break
            sent = answers[base, t]
            acts = np.stack([sent[u].actions for u in NAMES], axis=1).astype(np.int64)
            res = core.step(acts)
            np.testing.assert_array_equal(roll.actions[t], acts)
            np.testing.assert_array_equal(roll.rewards[t], res.rewards)
            np.testing.assert_array_equal(
                roll.log_probs[t], np.stack([sent[u].log_probs for u in NAMES[:3]], 1)
            )
            assert roll.policy_versions[t].tolist() == [version] * 3 + [0, 0, version]
            assert [sent[u].log_probs.size for u in NAMES] == [n, n, n, 0, 0, n]
        assert not roll.defaulted.any() and not roll.terminated.any()
        assert roll.truncated.tolist() == [False] * (t_max - 1) + [True]
        st = core.state
        np.testing.assert_array_equal(result.returns, st.returns.astype(np.float32))
        np.testing.assert_array_equal(result.hits, st.hits)
        np.testing.assert_array_equal(result.misses, st.misses + st.cooldown_fires)
        np.testing.assert_array_equal(result.times_hit, st.times_hit)
        np.testing.assert_array_equal(result.winner, core.winner())
        assert not result.defaulted_actions.any() and result.steps == t_max
        assert set(result.winner.tolist()) <= {
            EpisodeResult.WINNER_RED,
            EpisodeResult.WINNER_BLUE,
            EpisodeResult.DRAW,
        }

    # 2. Each agent's batched answer is N single-agent calls on the core's observation of the state.
    rngs = {u: np.random.default_rng(SEEDS[u]) for u in NAMES}
    net = pf.actors["adv1"]
    nets = {u: pf.actors[u] for u in NAMES[:3]} | {"agt3": net}
    ties = 0
    for key in sorted(states):
        if key[1] == t_max:
            continue
        s = states[key].state
        obs = local_observations(s[..., :2], s[..., 2], s[..., 3], 3)  # the one definition
        for i, uav in enumerate(NAMES):
            got = answers[key][uav]
            want = single_calls(uav, obs[:, i], states[key].cooldown[:, i], rngs[uav], nets.get(uav))
            for k, (a, lp, margin) in enumerate(want):
                if got.actions[k] != a:
                    assert margin < TIE, (key, uav, k, int(got.actions[k]), a, margin)
                    ties += 1
                    continue
                if lp is not None:
                    assert got.log_probs[k] == pytest.approx(lp, abs=2e-5), (key, uav, k)
    assert ties <= 2

    # 3. The per-UAV topics of the chosen arenas (0 and 5) carry their rows of the state batches.
    for k, msgs in uav_states.items():
        assert len(msgs) == rounds * (t_max + 1)
        for u in msgs:
            row = states[(u.episode - k) % 2**32, u.step].state[k, 4]
            assert (u.name, u.index, u.pose.x, u.pose.y, u.pose.theta) == ("agt2", 4, *row[:3])
    c = lis.counters()
    assert c["steps"] == rounds * t_max and c["episodes"] == rounds * n and c["n_envs"] == n
    assert c["actions_accepted"] == 6 * rounds * t_max and c["actions_rejected"] == 0
    assert c["transition_batches"] == rounds * 3 and c["blas_threads"] == 1
    lis.close()


def test_killed_agent_is_defaulted_in_every_arena_and_the_rollouts_mark_it(ros: RosProcesses) -> None:
    """agt3 is killed at step 3 of the first round. The test flies adv1 itself, so the arena cannot run
    ahead of the kill (a batched arena plays these 30 steps in a fraction of a second)."""
    ns, n, t_max, rounds = "/bkill", 4, 10, 3
    agents = {}
    for uav in NAMES[1:]:
        policy = "scripted" if uav.startswith("adv") else "random"
        agents[uav] = ros.run(
            "uav_duel_agents", "agent", *ros_args(ns, uav=uav, policy=policy, seed=SEEDS[uav], t_max=t_max), name=uav
        )  # fmt: skip
    with ros_context(ros.domain_id) as ctx:
        lis = BatchListener(ctx, ns)
        arena = ros.run(
            "uav_duel_sim", "arena",
            # 1.5 s: above the stalls of every process at once seen on the shared CI machine (test_arena_node)
            *ros_args(ns, n_envs=n, episodes=n * rounds, t_max=t_max, action_timeout_s=1.5,
                      start_min_subscribers=6, transition_batch_steps=4),
        )  # fmt: skip
        lis.fly_until_exit(arena, "adv1", np.zeros(n, int), t_max, 240, (3, agents["agt3"].kill9))
        lis.drain(0.3)
        assert arena.popen.returncode == 0, arena.output()
    k = NAMES.index("agt3")
    rolls = [lis.round_rollout(base) for base in range(0, n * rounds, n)]
    missed = np.concatenate([r.defaulted[:, k] for r in rolls])
    first = int(np.argmax(missed))
    # agt3 may have answered step 3 just before it was killed
    assert first in (3, 4) and missed[first:].all() and not missed[:first].any(), missed
    acts = np.concatenate([r.actions[:, :, k] for r in rolls])  # (steps, N)
    assert (acts[missed] == Action.HOLD).all()  # every arena's action of a missing agent is the default
    assert all(not np.delete(r.defaulted, k, axis=1).any() for r in rolls), "a live agent was defaulted"
    assert all((r.policy_versions[r.defaulted] == 0).all() for r in rolls)
    for r, roll in zip(lis.results, rolls, strict=True):
        assert (r.defaulted_actions[:, k] == roll.defaulted[:, k].sum()).all()  # the same count in all N
        assert not np.delete(r.defaulted_actions, k, axis=1).any()
    assert lis.results[-1].defaulted_actions[0, k] == t_max  # the rounds go on without it
    assert lis.counters()["actions_defaulted"] == missed.sum()  # counted per agent message (N actions each)
    assert "HOLD applied" in arena.output()
    lis.close()


def test_bad_batched_actions_are_rejected_counted_and_lose_nothing_else(ros: RosProcesses) -> None:
    ns, n = "/bbad", 3
    with ros_context(ros.domain_id) as ctx:
        lis = BatchListener(ctx, ns)
        arena = ros.run(
            "uav_duel_sim", "arena",
            *ros_args(ns, n_envs=n, episodes=n, t_max=4, blue_pilot="idle", start_wait_s=0.5,
                      start_min_subscribers=1, action_timeout_s=0.0, transition_batch_steps=1,
                      status_period_s=0.1),
        )  # fmt: skip
        lis.spin_until(lambda: lis.states and lis.actions.get_subscription_count() > 0, 30, "step 0")
        from uav_duel_msgs.msg import ActionBatch

        # malformed: a frame_id longer than the message (DDS pads a payload to 4 bytes: a cut one may heal)
        lis.actions.publish(b"\x00\x01\x00\x00" + b"\xff" * 40)
        ids = ActionBatch(name="adv1", env_ids=[0, 1, 2])
        convert.fill_action_batch(ids, 0, 0, 0, np.ones(n, int))
        lis.actions.publish(ids)  # env_ids: an agent answers the whole state
        nan, plus = [-0.1, float("nan"), -0.2], [-0.1, 0.5, -0.2]
        for name, ep, step, acts, logp in [
            ("zeppelin1", 0, 0, [1, 1, 1], None),  # unknown UAV
            ("adv1", 0, 0, [1, 1], None),  # too few actions
            ("adv1", 0, 0, [1, 1, 1], [-0.5]),  # log_probs of the wrong size
            ("adv1", 0, 0, [1, 6, 1], None),  # out of range
            ("adv1", 0, 0, [1, 1, 1], nan),  # NaN log-probability
            ("adv1", 0, 0, [1, 1, 1], plus),  # a probability above 1
            ("adv1", 0, 3, [1, 1, 1], None),  # another step
            ("adv1", 7, 0, [1, 1, 1], None),  # another episode
            ("agt1", 0, 0, [1, 1, 1], None),  # flown by the arena's own pilot
            ("adv1", 0, 0, [1, 2, 5], [-0.1, -0.2, -0.3]),  # valid
            ("adv1", 0, 0, [1, 2, 4], [-0.1, -0.2, -0.3]),  # a different second answer: the first one wins
            ("adv1", 0, 0, [1, 2, 5], [-0.1, -0.2, -0.3]),  # the same again (a re-sent state's answer)
            ("adv2", 0, 0, [3, 3, 3], None),  # valid
        ]:
            lis.send(name, ep, step, acts, log_probs=logp)
        want = {
            "rejected_malformed": 1,
            "rejected_unknown_uav": 1,
            "rejected_wrong_size": 3,
            "rejected_out_of_range": 1,
            "rejected_bad_log_prob": 2,
            "rejected_wrong_step": 1,
            "rejected_wrong_episode": 1,
            "rejected_internal_uav": 1,
            "rejected_duplicate": 1,
            "actions_rejected": 12,
            "actions_accepted": 2,
            "actions_repeated": 1,
        }
        lis.spin_until(lambda: all(lis.counters().get(k) == v for k, v in want.items()), 20, f"{want}")
        lis.drain(0.3)
        assert lis.counters()["steps"] == 0 and not lis.rollouts, "stepped with an action missing"
        lis.send("adv3", 0, 0, [4, 4, 0])
        lis.spin_until(lambda: lis.rollouts, 20, "step 0 to be taken")
        (first,) = lis.rollouts
        assert first.actions[0].tolist() == [[1, 3, 4, 0, 0, 0], [2, 3, 4, 0, 0, 0], [5, 3, 0, 0, 0, 0]]
        np.testing.assert_array_equal(
            first.log_probs[0], np.float32([[-0.1, 0, 0], [-0.2, 0, 0], [-0.3, 0, 0]])
        )
        assert not first.defaulted.any()
        assert lis.status[-1].last_rejection.startswith("duplicate: adv1")
        arena.stop()
        assert "action rejected (malformed)" in arena.output()
        lis.close()


def test_a_keyed_arena_refuses_a_wrong_sized_action_batch_and_an_oversized_status_unhashed(
    ros: RosProcesses, tmp_path: Path
) -> None:
    """Sizes before tags and signatures (issue 22): a forged ActionBatch of any length is refused as
    ``wrong_size`` before its payload is hashed, a TrainingStatus over ``auth.MAX_STATUS_BYTES`` as
    ``oversized`` before its signature is checked; ones of the right size under a forged tag or signature are
    ``bad_tag`` and ``bad_signature``."""
    from uav_duel_msgs.msg import TrainingStatus
    from uav_duel_sim import ros_topics

    ns, n = "/bkey", 3
    rings = auth.make_run_keys(tmp_path / "keys", {"arena": auth.arena_key_needs(ns, NAMES)})
    with ros_context(ros.domain_id) as ctx:
        lis = BatchListener(ctx, ns)
        status = lis.node.create_publisher(
            TrainingStatus, ros_topics.training_status_topic(), ros_topics.STATUS_QOS
        )
        arena = ros.run(
            "uav_duel_sim", "arena",
            *ros_args(ns, keyring=rings["arena"], n_envs=n, episodes=n, t_max=4, blue_pilot="idle",
                      start_wait_s=0.5, start_min_subscribers=1, action_timeout_s=0.0, status_period_s=0.1,
                      max_learner_backlog=1_000_000),
        )  # fmt: skip
        lis.spin_until(
            lambda: lis.status and lis.actions.get_subscription_count() and status.get_subscription_count(),
            30, "the arena's readers",
        )  # fmt: skip
        for actions in (np.ones(1000 * n, int), np.ones(n, int)):  # far too many; the right number
            msg = convert.fill_action_batch(ActionBatch(name="adv1"), 0, 0, 0, actions)
            msg.auth = array.array("B", bytes(32))
            lis.actions.publish(msg)
        for agents in (["adv1" * (auth.MAX_STATUS_BYTES // 4)], ["adv1"]):  # over the cap; a real size
            status.publish(TrainingStatus(agents=agents, sequence=1, signature=array.array("B", bytes(64))))
        want = {
            "rejected_wrong_size": 1, "rejected_bad_tag": 1, "actions_rejected": 2,
            "training_status_rejected_oversized": 1, "training_status_rejected_bad_signature": 1,
        }  # fmt: skip
        lis.spin_until(lambda: all(lis.counters().get(k) == v for k, v in want.items()), 20, f"{want}")
        arena.stop()
        lis.close()
