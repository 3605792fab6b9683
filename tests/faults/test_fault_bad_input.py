"""Malformed messages on every subscription of every node, from this test process as a rogue publisher.

Each node must survive (alive and still stepping / acting / learning afterwards), apply nothing of what it
refused (the arena's states still follow the core with the real agents' actions; the agent still flies
its good weights; the learner's buffer holds only the good batches), and count every refusal under its
reason on its status topic. The recorder records what was on the wire, garbage included, and the bag
tools read such a bag.

Not counted anywhere (the middleware drops them before a node sees them): bytes that are no valid CDR of
a typed subscription's type (the learner's, and the agents' weights/exploration). The arena and the
agents read their per-step topics raw and count such bytes (`malformed`, `states_rejected`).
"""

from __future__ import annotations

import struct
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fault_support import (
    RED,
    START_TIMEOUT,
    Watch,
    agent_status_topic,
    arena_status_topic,
    ros_args,
    start_agent,
    start_learner,
    write_config,
)
from rclpy.serialization import deserialize_message, serialize_message

from support.ros_procs import RosProcesses, ros_context
from uav_duel_agents import weights as wmod
from uav_duel_msgs.msg import (
    ActorWeights,
    ArenaState,
    EpisodeResult,
    Exploration,
    TensorInfo,
    TransitionBatch,
    UavAction,
)
from uav_duel_sim import auth, cdr, convert, ros_topics
from uav_duel_sim.bag.mcap_bag import iter_raw_messages
from uav_duel_sim.core.params import Action

pytestmark = pytest.mark.ros

CDR = b"\x00\x01\x00\x00"
HUGE_NAME = "x" * 1_000_000


def garbage_bytes() -> list[bytes]:
    """Not the type's CDR: another encapsulation, a truncated body, the right header with junk."""
    return [b"garbage!", CDR + b"\xff\xff\xff\x7f", CDR + b"\x00" * 3]


# ------------------------------------------------------------------------------------------ the arena
def test_arena_and_recorder_take_fuzzed_actions_and_apply_none(ros: RosProcesses, tmp_path: Path) -> None:
    ns, t_max, bag = "/z1", 30, tmp_path / "bag"
    recorder = ros.run(
        "uav_duel_sim", "recorder", *ros_args(ns, output=bag, flush_period=0.5, arena_namespaces=f"['{ns}']")
    )
    agents = [start_agent(ros, ns, u, policy="scripted") for u in RED]
    arena = ros.run(
        "uav_duel_sim", "arena",
        *ros_args(ns, t_max=t_max, first_episode=1000, blue_pilot="random", action_timeout_s=2.0,
                  transition_batch_steps=10, status_period_s=0.2, start_min_subscribers=4,
                  start_wait_s=START_TIMEOUT, markers_rate_hz=0.0),
    )  # fmt: skip
    alive = [arena, recorder, *agents]
    with ros_context(ros.domain_id) as ctx:
        w = Watch(ctx)
        status = arena_status_topic(ns)
        w.watch_status(status, f"{ns}/recorder/status")
        pub = w.publisher(UavAction, f"{ns}/actions", ros_topics.ACTION_QOS)
        w.spin_until(lambda: w.counters(status).get("steps", 0) > 5, 60, "the arena stepping", alive)
        w.wait_matched(pub, 2, 20, "the arena and the recorder", alive)
        current = w.counters(status)["episodes"] + 1000

        def act(name: str, episode: int, step: int, action: int, version: int = 0) -> UavAction:
            return UavAction(episode=episode, step=step, name=name, action=action, policy_version=version)

        typed = {
            "unknown_uav": [act("zeppelin", current, 0, 1), act("", current, 0, 1), act(HUGE_NAME, 0, 0, 1)],
            "out_of_range": [act("adv1", current, 0, 6), act("adv2", current, 0, 255)],
            # stale (before the run's first episode id) and future episodes
            "wrong_episode": [act("adv1", 999, 3, 1), act("adv1", 2**32 - 1, 0, 1)],
            # steps no episode has (t_max is 30)
            "wrong_step": [act("adv3", current, 10**6, 1, 2**32 - 1), act("adv3", current, 2**32 - 1, 1)],
        }
        for msgs in typed.values():
            for m in msgs:
                pub.publish(m)
        for data in garbage_bytes():
            pub.publish(data)
        sent = sum(len(v) for v in typed.values()) + len(garbage_bytes())

        def counted() -> bool:
            c = w.counters(status)
            return (
                c.get("rejected_malformed", 0) == len(garbage_bytes())
                and c.get("actions_rejected", 0) >= sent
            )

        w.spin_until(counted, 30, "every refusal counted", alive)
        c = w.counters(status)
        for reason in ("unknown_uav", "out_of_range"):
            assert c[f"rejected_{reason}"] == len(typed[reason]), (reason, c)
        # (a rogue action of the running episode is a wrong_episode if the episode ended meanwhile; the real
        # agents' late answers, if any, are wrong_step too)
        assert (
            c["rejected_wrong_episode"] >= 2 and c["rejected_wrong_episode"] + c["rejected_wrong_step"] >= 4
        )
        assert len(w.status[status].last_rejection) < 1000  # the megabyte name is not echoed whole
        steps = c["steps"]
        w.spin_until(lambda: w.counters(status)["steps"] >= steps + 2 * t_max, 60, "more steps", alive)
        w.close()
    out = arena.output()
    assert "action rejected (unknown_uav)" in out and max(len(line) for line in out.splitlines()) < 2000
    assert arena.stop() == 0 and recorder.stop(30) == 0, recorder.output()

    # Nothing of the rogue's was applied: each applied red action is the real agent's for that step, and
    # every finished episode re-simulates bit for bit from the bag (the states follow the core).
    from uav_duel_sim.bag.resim import resimulate

    raw_actions = list(iter_raw_messages(bag, [f"{ns}/actions"]))
    for g in garbage_bytes():  # recorded as sent (the middleware pads a payload to 4 bytes)
        assert any(r.data[: len(g)] == g and len(r.data) - len(g) < 4 for r in raw_actions), g
    real = {}
    for r in raw_actions:
        a = cdr.deserialize_or_none(r.data, UavAction)
        if a is not None and a.name in RED and a.policy_version == 0 and a.action < 6:
            real.setdefault((a.episode, a.step, a.name), a.action)
    batches = [
        convert.transitions_from_msg(deserialize_message(r.data, TransitionBatch))
        for r in iter_raw_messages(bag, [f"{ns}/transitions"])
    ]
    rows = 0
    for b in batches:
        for k in range(b.n_steps):
            for i, name in enumerate(RED):
                if not b.defaulted[k, i]:
                    assert b.actions[k, i] == real[(b.episode, b.first_step + k, name)]
                    rows += 1
    assert rows >= 3 * 2 * t_max
    checks = resimulate(bag)
    assert sum(ch.status == "ok" for ch in checks) >= 2 and not [
        ch for ch in checks if ch.status == "diverged"
    ]


# ------------------------------------------------------------------------------------------ an agent
def biased(action: int, obs_dim: int = 14, hidden: int = 8) -> dict[str, np.ndarray]:
    """An actor whose greedy action is `action` by a margin no exploration temperature <= 1 overcomes."""
    bias = np.zeros(6, np.float32)
    bias[action] = 60.0
    return {
        "fc0.weight": np.zeros((hidden, obs_dim), np.float32),
        "fc0.bias": np.zeros(hidden, np.float32),
        "fc1.weight": np.zeros((6, hidden), np.float32),
        "fc1.bias": bias,
    }


def resign(msg: ActorWeights | Exploration, ring: auth.Keyring) -> ActorWeights | Exploration:
    """Sign a (doctored) message with the learner's key: a compromised sender, so the checks behind the
    signature run."""
    payload = wmod.weights_payload if isinstance(msg, ActorWeights) else wmod.exploration_payload
    msg.signature = list(ring.sign(wmod.signed_payload(ring.run_id, payload(msg))))
    return msg


def signed_tau_bytes(sequence: int, tau: float, ring: auth.Keyring) -> bytes:
    """A serialized Exploration with any float32 tau (rclpy's setter refuses inf) and the right signature."""
    import types

    payload = wmod.exploration_payload(types.SimpleNamespace(sequence=sequence, tau_exp=tau))
    signature = ring.sign(wmod.signed_payload(ring.run_id, payload))
    data = serialize_message(Exploration(sequence=sequence, tau_exp=0.5, signature=list(signature)))
    mark = struct.pack("<If", sequence, 0.5)
    assert data.count(mark) == 1
    return data.replace(mark, struct.pack("<If", sequence, tau))


def big_weights(version: int, n: int, ring: auth.Keyring | None) -> ActorWeights:
    """An ActorWeights of `n` float32 (n * 4 bytes) whose one tensor claims exactly that shape."""
    m = ActorWeights(
        agent="adv1", version=version, algorithm="x", architecture="mlp-relu", obs_dim=14, n_actions=6
    )
    m.tensors = [TensorInfo(name="fc0.weight", shape=[n // 14, 14])]
    m.data = np.zeros(n // 14 * 14, np.float32)
    return resign(m, ring) if ring else m


def test_agent_refuses_fuzzed_states_weights_and_exploration_and_keeps_flying(
    ros: RosProcesses, tmp_path: Path
) -> None:
    ns = "/z2"
    needs = {
        "learner": auth.KeyNeeds(sign=True),
        "adv1": auth.KeyNeeds([auth.action_label(ns, "adv1")], verify=True),
    }
    paths = auth.make_run_keys(tmp_path / "keys", needs)
    signer, other = (
        auth.load_keyring(paths["learner"]),
        auth.load_keyring(auth.make_run_keys(tmp_path / "other", needs)["learner"]),
    )
    assert signer is not None and other is not None  # this run's learner, and another run's
    agent = ros.run(
        "uav_duel_agents", "agent",
        *ros_args(ns, uav="adv1", policy="actor", explore=True, tau_default=1.0, status_period=0.2, seed=1),
        env={auth.KEYRING_ENV: str(paths["adv1"])},
    )  # fmt: skip
    from agent_harness import state_msg

    with ros_context(ros.domain_id) as ctx:
        w = Watch(ctx)
        st_topic = agent_status_topic(ns, "adv1")
        w.watch_status(st_topic)
        actions = w.collect(UavAction, f"{ns}/actions", ros_topics.ACTION_QOS)
        states = w.publisher(ArenaState, f"{ns}/arena/state", ros_topics.STATE_QOS)
        weights = w.publisher(ActorWeights, ros_topics.weights_topic("adv1"), ros_topics.LATCHED_QOS)
        exploration = w.publisher(Exploration, ros_topics.exploration_topic(), ros_topics.LATCHED_QOS)
        w.wait_matched(states, 1, START_TIMEOUT, "the agent", [agent])
        w.wait_matched(exploration, 1, 10, "the agent's exploration subscription", [agent])
        w.wait_matched(weights, 1, 10, "the agent's weights subscription", [agent])

        def counters() -> dict[str, int]:
            return w.counters(st_topic)

        weights.publish(wmod.weights_to_msg("adv1", 5, "cm-maddpg", biased(Action.TURN_RIGHT), ring=signer))
        exploration.publish(wmod.exploration_to_msg(1, 0.5, ring=signer))
        w.spin_until(
            lambda: counters().get("policy_version") == 5 and counters().get("exploration_sequence") == 1,
            20, "the good weights and temperature", [agent],
        )  # fmt: skip
        step = [0]

        def still_flies_the_good_policy() -> None:
            """A valid state is answered with the good weights (TURN_RIGHT, version 5)."""
            step[0] += 1
            n = len(actions)
            msg = state_msg(0, step[0])
            w.spin_until(
                lambda: (states.publish(msg), w.spin(0.1), len(actions) > n)[-1], 20, "an answer", [agent]
            )  # fmt: skip
            got = actions[-1][1]
            assert (got.step, got.action, got.policy_version) == (step[0], Action.TURN_RIGHT, 5), got

        still_flies_the_good_policy()

        # --- ArenaState: wrong sizes, order, names, NaN and inf, oversized, undecodable bytes
        bad_states = []
        for edit in (
            lambda m: m.uavs.pop(),  # 5 UAVs
            lambda m: m.uavs.append(m.uavs[0]),  # 7
            lambda m: m.uavs.reverse(),  # not in arena order
            lambda m: setattr(m.uavs[2], "name", "zeppelin"),  # an unknown UAV
            lambda m: setattr(m.uavs[1].pose, "x", float("nan")),
            lambda m: setattr(m.uavs[4], "speed", float("inf")),
            lambda m: setattr(m, "uavs", m.uavs * 20_000),  # 120 000 UAVs (~10 MB)
        ):
            m = state_msg(0, 50)
            edit(m)
            bad_states.append(serialize_message(m))
        bad_states += garbage_bytes()
        for data in bad_states:
            states.publish(data)
        w.spin_until(
            lambda: counters().get("states_rejected", 0) >= len(bad_states), 30, "states refused", [agent]
        )
        assert counters()["states_rejected"] == len(bad_states) and not any(a.step == 50 for _, a in actions)
        still_flies_the_good_policy()

        # --- ActorWeights: unsigned and signed 50 MB, sizes that lie, NaN, wrong network, stale, forged
        nan = wmod.weights_to_msg("adv1", 9, "x", biased(Action.HOLD), ring=signer)
        nan.data[3] = float("nan")
        lying = big_weights(9, 14, signer)
        lying.tensors[0].shape = [2**31 - 1, 2**31 - 1]  # claims 4.6e18 values, carries 14
        resign(lying, signer)
        wrong_obs = wmod.weights_to_msg("adv1", 9, "x", biased(Action.HOLD, obs_dim=13), ring=signer)
        bad_weights = [
            ("unsigned", big_weights(9, 12_500_000, None)),  # 50 MB, no signature
            ("shape", big_weights(9, 12_500_000, signer)),  # 50 MB, signed: no actor of that width
            ("size", lying),
            ("nan", resign(nan, signer)),
            ("architecture", wrong_obs),
            ("stale_version", wmod.weights_to_msg("adv1", 4, "x", biased(Action.HOLD), ring=signer)),
            ("bad_signature", wmod.weights_to_msg("adv1", 9, "x", biased(Action.HOLD), ring=other)),
            ("wrong_agent", wmod.weights_to_msg("adv2", 9, "x", biased(Action.HOLD), ring=signer)),
        ]
        for k, (reason, msg) in enumerate(bad_weights, start=1):
            weights.publish(msg)
            w.spin_until(
                lambda k=k: counters().get("weights_rejected") == k, 60, f"weights {reason}", [agent]
            )
            assert counters()[f"weights_rejected_{reason}"] >= 1, (reason, counters())
        for data in garbage_bytes():
            weights.publish(data)
        still_flies_the_good_policy()

        # --- Exploration: NaN, inf, zero, negative (signed: the checks behind the signature), unsigned, forged
        bad_tau: list[Exploration | bytes] = [
            signed_tau_bytes(7, tau, signer) for tau in (float("nan"), float("inf"), 0.0, -1.0)
        ]
        bad_tau += [
            Exploration(sequence=7, tau_exp=100.0),  # unsigned: would flatten the policy
            wmod.exploration_to_msg(7, 100.0, ring=other),
            wmod.exploration_to_msg(1, 100.0, ring=signer),  # an old sequence
        ]
        for k, msg in enumerate(bad_tau, start=1):
            exploration.publish(msg)
            w.spin_until(lambda k=k: counters().get("exploration_rejected") == k, 30, "exploration", [agent])
        assert counters()["exploration_sequence"] == 1 and counters()["exploration_accepted"] == 1
        for _ in range(5):  # tau stayed 0.5: sampling still picks the policy's action every time
            still_flies_the_good_policy()
        c = counters()
        assert c["weights_accepted"] == 1 and c["policy_version"] == 5
        assert len(w.status[st_topic].last_rejection) <= 500
        w.close()
    assert agent.alive(), agent.output()
    out = agent.output()
    assert "Traceback" not in out and max(len(line) for line in out.splitlines()) < 2000


# ------------------------------------------------------------------------------------------ the learner
def test_learner_refuses_fuzzed_batches_and_results_and_learns_from_the_good_ones(
    ros: RosProcesses, tmp_path: Path
) -> None:
    from learner_probe import batch_arrays, batch_msg, result_msg

    ns = "/z3"
    learner = start_learner(
        ros, write_config(tmp_path / "learner.yaml"), arena_namespaces=f"['{ns}']", publish_every_updates=10
    )
    with ros_context(ros.domain_id) as ctx:
        w = Watch(ctx)
        st = ros_topics.learner_node_status_topic()
        w.watch_status(st)
        versions = w.collect(ActorWeights, ros_topics.weights_topic("adv1"), ros_topics.LATCHED_QOS)
        trans = w.publisher(TransitionBatch, f"{ns}/transitions", ros_topics.TRANSITIONS_QOS)
        results = w.publisher(EpisodeResult, f"{ns}/episode_result", ros_topics.RESULT_QOS)
        w.wait_matched(trans, 1, START_TIMEOUT, "the learner", [learner])
        w.wait_matched(results, 1, 10, "the learner's results subscription", [learner])
        arena = "/z3/arena"

        def c() -> dict[str, int]:
            return w.counters(st)

        for seq in range(4):  # 200 good transitions
            trans.publish(batch_msg(seq, arena=arena))
        w.spin_until(lambda: c().get("batches_accepted") == 4, 30, "the good batches", [learner])

        def bad(number: int, **edit: object) -> TransitionBatch:
            m = batch_msg(number, arena=arena)
            for k, v in edit.items():
                setattr(m, k, v)
            return m

        nan_obs, inf_next, ninf_r = (batch_arrays(seq, arena=arena) for seq in (5, 6, 7))
        nan_obs.obs[3, 2, 1] = np.nan
        inf_next.next_obs[0, 0, 0] = np.inf
        ninf_r.rewards[5, 5] = -np.inf
        big_wrong = batch_arrays(11, steps=20_000, arena=arena)  # ~15 MB of a 7-UAV arena: this one is 3v3
        big_wrong.obs = np.zeros((20_000, 7, 14), np.float32)
        big_wrong.next_obs = big_wrong.obs
        big_wrong.actions = np.zeros((20_000, 7), np.int64)
        big_wrong.rewards = np.zeros((20_000, 7), np.float32)
        big_wrong.policy_versions = np.zeros((20_000, 7), np.uint32)
        big_wrong.defaulted = np.zeros((20_000, 7), bool)
        # Sequence numbers 4..11 in order: a refused batch still advances its arena's tracking, so no gap.
        rejected = [
            bad(4, n_steps=65535),  # claims 65535 steps, carries 50
            convert.transitions_to_msg(nan_obs),
            convert.transitions_to_msg(inf_next),
            convert.transitions_to_msg(ninf_r),
            bad(8, actions=bytes([200]) * (50 * 6)),  # no such action
            bad(9, n_agents=4),
            bad(10, obs_dim=0),
            convert.transitions_to_msg(big_wrong),
            bad(12, seq=10**15),  # a future sequence number: believing it would drop every later batch
            batch_msg(0, arena=HUGE_NAME),  # a megabyte arena name
        ]
        for m in rejected:
            trans.publish(m)
        trans.publish(batch_msg(2, arena=arena))  # stale: a duplicate
        for data in garbage_bytes():
            trans.publish(data)
        w.spin_until(
            lambda: c().get("batches_rejected", 0) >= len(rejected), 60, "batches refused", [learner]
        )

        bad_results = [result_msg(0, EpisodeResult.WINNER_RED, arena=arena) for _ in range(4)]
        bad_results[0].returns = bad_results[0].returns[:5]
        bad_results[1].names = ["a", "b", "c", "d", "e", "f"]
        bad_results[2].winner = 9
        bad_results[3].arena = HUGE_NAME
        for m in bad_results:
            results.publish(m)
        for data in garbage_bytes():
            results.publish(data)
        w.spin_until(lambda: c().get("episode_results_rejected") == 4, 30, "results refused", [learner])

        # Learning goes on from the good data only: two more good batches and two good results.
        for seq in (12, 13):
            trans.publish(batch_msg(seq, arena=arena))
        for ep in (0, 1):
            results.publish(result_msg(ep, EpisodeResult.WINNER_BLUE, arena=arena))
        # 300 good transitions, 1 update per transition once 100 are stored (that batch included): 250.
        w.spin_until(
            lambda: c().get("updates") == 250 and c().get("episodes") == 2, 90, "learning", [learner]
        )
        w.spin(0.5)
        got = c()
        assert (
            got["batches_accepted"] == 6 and got["buffer_size"] == 300 and got["transitions_accepted"] == 300
        )
        assert got["batches_rejected"] == len(rejected) and got["batches_duplicate"] == 1, got
        assert got["batches_lost"] == 0 and got["arena_restarts"] == 0, got
        assert got["episode_results_rejected"] == 4 and got["updates"] == 250, got
        assert len(w.status[st].last_rejection) <= 500
        assert [m.version for _, m in versions] == sorted({m.version for _, m in versions})
        assert versions[-1][1].version == 1 + 250 // 10
        w.close()
    assert learner.alive(), learner.output()
    out = learner.output()
    assert "Traceback" not in out and max(len(line) for line in out.splitlines()) < 3000
    assert learner.stop() == 0


def test_cdr_garbage_is_what_the_tests_think_it_is() -> None:
    """The garbage above is really undecodable for every type it is sent as (else a test proves less)."""
    for msg_type in (UavAction, ArenaState, ActorWeights, Exploration, TransitionBatch, EpisodeResult):
        for data in garbage_bytes():
            assert cdr.deserialize_or_none(data, msg_type) is None, (msg_type, data)
    assert struct.calcsize("<I") == 4
