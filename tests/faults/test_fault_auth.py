"""Secure by default: the runner's per-run keys against rogue processes on the swarm's DDS domain.

- Actions: a swarm started by the runner (keys on by default) flies two episodes while a rogue holding
  another agent's keyring forges adv1's action for every step, the moment the arena publishes it
  (untagged, tagged with the other agent's key, the other agent's own tag in adv1's name, adv1's real tag
  of the step before, stale real actions). The arena refuses and counts each, and the run's transitions
  are exactly those of the same seed flown without any rogue.
- Weights: with this run's keyrings the learner signs (Ed25519; here the test process, with the
  learner's keyring) and the agent checks; a rogue holding the agent's keys (its action key, the learner's public key, the run id) forges weights and temperatures:
  unsigned, HMAC-tagged with the agent's key, signed with its own key, the real message with a raised
  version, a replay. The agent keeps the learner's version and temperature and counts every refusal.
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
from uav_duel_msgs.msg import ArenaState, TransitionBatch, UavAction
from uav_duel_sim import auth, convert, ros_topics

HERE = Path(__file__).resolve().parent
EPISODES, T_MAX = 2, 25


def _steps(batches: list[TransitionBatch]) -> dict[str, np.ndarray]:
    """The run's transitions (every episode, in order) as arrays: what must not change."""
    ts = sorted((convert.transitions_from_msg(b) for b in batches), key=lambda t: (t.episode, t.first_step))
    return {f: np.concatenate([getattr(t, f) for t in ts]) for f in ("obs", "actions", "rewards", "next_obs")}


def _collect_run(ros: RosProcesses, ns: str, start: object, timeout: float = 120.0) -> tuple[dict, dict]:
    """Start a run (``start()`` returns its processes, the first of which ends with it) and listen to its
    arena: (its transitions as arrays, the arena's final counters)."""
    with ros_context(ros.domain_id) as ctx:
        w = Watch(ctx)
        batches = w.collect(
            TransitionBatch, f"{ns}/{ros_topics.TRANSITIONS_TOPIC}", ros_topics.TRANSITIONS_QOS
        )
        w.watch_status(arena_status_topic(ns))
        procs = start()  # type: ignore[operator]
        w.spin_until(lambda: not procs[0].alive(), timeout, f"the run in {ns} to end")
        w.spin_until(
            lambda: w.counters(arena_status_topic(ns)).get("episodes") == EPISODES, 10, "final status"
        )
        w.close()
    assert procs[0].popen.returncode == 0, procs[0].output()[-3000:]
    assert len(batches) == EPISODES, len(batches)
    return _steps([m for _, m in batches]), w.counters(arena_status_topic(ns))


@pytest.mark.ros
def test_forged_actions_are_refused_and_the_run_is_unchanged(ros: RosProcesses, tmp_path: Path) -> None:
    common = {"t_max": T_MAX, "start_min_transition_subscribers": 1, "action_timeout_s": 0.0}
    keys = tmp_path / "keys"
    swarm = {
        "episodes": EPISODES,
        "arenas": [
            {
                "namespace": "arena1",
                "seed": 7,
                # the six agents and the rogue (it reads the states) before step 0
                "params": {**common, "start_min_subscribers": 7},
                "red": {"policy": "scripted"},
                "blue": {"policy": "scripted"},
            }
        ],
    }
    f = tmp_path / "swarm.yaml"
    f.write_text(yaml.safe_dump(swarm))
    rogue_ring = keys / auth.keyring_file_name("arena1/adv2")

    def start_swarm() -> list:
        proc = ros.run("uav_duel_agents", "swarm", str(f), "--keys-dir", str(keys), name="swarm")
        wait_for(rogue_ring.exists, START_TIMEOUT, "the run's keyrings")
        rogue = ros.python(str(HERE / "rogue_actions.py"), "/arena1", "adv1", str(rogue_ring), name="rogue")
        return [proc, rogue]

    attacked, counters = _collect_run(ros, "/arena1", start_swarm)
    rogue = next(p for p in ros.procs if p.name == "rogue")
    rogue.signal(signal.SIGINT)
    rogue.popen.wait(30)
    assert "rogue done" in rogue.output(), rogue.output()
    out = ros.logs()
    # every forgery refused and counted, by reason; no real action lost. The rogue's forgeries for step 0
    # are in the arena's reader before its start gate opens (rogue_actions.py); how many of those it sends
    # on reading states arrive before the final counters depends on the load (CI once counted none of
    # them: the run took 0.25 s); the run's transitions below are the exact claim
    assert counters["rejected_untagged"] >= 1 and counters["rejected_bad_tag"] >= 1, counters
    assert counters["actions_defaulted"] == 0 and counters["actions_accepted"] == 6 * EPISODES * T_MAX
    # (the arena logs one refusal a second, whatever its reason: the counters are exact)
    assert "action rejected (untagged)" in out or "action rejected (bad_tag)" in out
    assert "actions authenticated" in out
    # the same arena (seed, pilots) without any rogue: bit for bit the same run
    ref_args = ros_args(
        "/ref", seed=7, episodes=EPISODES, red_pilot="scripted", blue_pilot="scripted", **common
    )
    clean, _ = _collect_run(ros, "/ref", lambda: [ros.run("uav_duel_sim", "arena", *ref_args, name="ref")])
    for field in clean:
        np.testing.assert_array_equal(attacked[field], clean[field], err_msg=field)


@pytest.mark.ros
def test_weights_forged_with_an_agents_keys_are_refused(ros: RosProcesses, tmp_path: Path) -> None:
    """The test process publishes as the learner (its keyring, weights_to_msg: what the learner node calls;
    the demo's end-to-end test runs the real learner with the runner's keys)."""
    from agent_harness import biased_tensors, state_msg

    from uav_duel_agents import weights as wmod
    from uav_duel_msgs.msg import ActorWeights, Exploration
    from uav_duel_sim.core.params import Action

    rings = auth.make_run_keys(
        tmp_path / "keys",
        {
            "learner": auth.KeyNeeds(sign=True),
            "adv1": auth.KeyNeeds([auth.action_label("/s1", "adv1")], verify=True),
        },
    )
    learner = auth.load_keyring(rings["learner"])
    assert learner is not None
    agent = ros.run(
        "uav_duel_agents", "agent",
        *ros_args("/s1", uav="adv1", policy="actor", explore=True, status_period=0.2),
        name="agent", env={auth.KEYRING_ENV: str(rings["adv1"])},
    )  # fmt: skip
    with ros_context(ros.domain_id) as ctx:
        w = Watch(ctx)
        topic = agent_status_topic("/s1", "adv1")
        w.watch_status(topic)
        actions = w.collect(UavAction, "/s1/actions", ros_topics.ACTION_QOS)
        states = w.publisher(ArenaState, "/s1/arena/state", ros_topics.STATE_QOS)
        weights = w.publisher(ActorWeights, ros_topics.weights_topic("adv1"), ros_topics.LATCHED_QOS)
        exploration = w.publisher(Exploration, ros_topics.exploration_topic(), ros_topics.LATCHED_QOS)
        weights.publish(wmod.weights_to_msg("adv1", 1, "maddpg", biased_tensors(Action.FIRE), ring=learner))
        exploration.publish(wmod.exploration_to_msg(1, 0.01, ring=learner))

        def c() -> dict[str, int]:
            return w.counters(topic)

        w.spin_until(
            lambda: c().get("policy_version") == 1 and c().get("exploration_sequence") == 1,
            START_TIMEOUT, "the learner's signed weights (version 1) and temperature", [agent],
        )  # fmt: skip
        rogue = ros.python(str(HERE / "rogue_publisher.py"), "adv1", "2", str(rings["adv1"]), name="rogue")
        w.spin_until(lambda: "rogue done" in rogue.output(), 60, "the rogue's attempts", [agent])
        w.spin_until(
            lambda: c().get("weights_rejected_bad_signature", 0) >= 2 and c().get("exploration_rejected", 0) >= 4,
            10, "the last refusals",
        )  # fmt: skip
        got = c()
        # unsigned: no signature at all, or only an HMAC tag (the agent's own key or another)
        assert got["weights_rejected_unsigned"] >= 3, got
        assert got["weights_rejected_bad_signature"] >= 2, got  # its own key pair; the raised real copy
        assert got["weights_rejected_stale_version"] >= 1, got  # the replay
        assert got["weights_accepted"] == 1 and got["policy_version"] == 1, got
        assert got["exploration_accepted"] == 1 and got["exploration_sequence"] == 1, got
        for step in range(2):  # and it flies the learner's actor (FIRE at tau 0.01), its actions tagged
            n = len(actions)
            msg = state_msg(0, step)
            w.spin_until(
                lambda msg=msg, n=n: (states.publish(msg), w.spin(0.1), len(actions) > n)[-1],
                20, "an answer", [agent],
            )  # fmt: skip
            a = actions[-1][1]
            assert (a.action, a.policy_version, len(a.auth)) == (Action.FIRE, 1, auth.TAG_SIZE)
        w.close()
    assert agent.alive()
    log = agent.output()
    assert "(unsigned)" in log and "(bad_signature)" in log and "still flying version 1" in log


@pytest.mark.ros
def test_protocol_nodes_fail_closed_without_the_keys_their_links_need(
    ros: RosProcesses, tmp_path: Path
) -> None:
    """require_auth (the default; the suite's UAV_DUEL_INSECURE=1 cleared here): an arena without a keyring,
    an agent whose keyring lacks its state key and a learner whose keyring lacks an arena's feed key each
    refuse to start (exit 2) naming what is missing; the same agent with the switch off starts (issue 22)."""
    ns = "/closed"
    rings = auth.make_run_keys(
        tmp_path / "keys",
        {
            "adv1": auth.KeyNeeds([auth.action_label(ns, "adv1")], verify=True),  # no state key
            "learner": auth.KeyNeeds(sign=True),  # no feed key of /closed
        },
    )
    closed = {auth.INSECURE_ENV: "0"}
    quick = {"episodes": 1, "t_max": 3, "red_pilot": "idle", "blue_pilot": "idle"}
    arena = ros.run("uav_duel_sim", "arena", *ros_args(ns, **quick), name="arena", env=closed)
    agent_args = ros_args(ns, uav="adv1", policy="random")
    agent = ros.run(
        "uav_duel_agents", "agent", *agent_args, name="agent",
        env={**closed, auth.KEYRING_ENV: str(rings["adv1"])},
    )  # fmt: skip
    learner = ros.run(
        "uav_duel_learner", "learner", "--ros-args", "-p", f"arena_namespaces:=['{ns}']", name="learner",
        env={**closed, auth.KEYRING_ENV: str(rings["learner"])},
    )  # fmt: skip
    for proc, missing in (
        (arena, "there is no keyring"),
        (agent, f"lacks what this node's links need: {auth.state_label(ns, 'adv1')}"),
        (learner, f"lacks what this node's links need: {auth.feed_label(ns)}"),
    ):
        assert proc.popen.wait(START_TIMEOUT) == 2, proc.output()[-2000:]
        assert "require_auth is on" in proc.output() and missing in proc.output(), proc.output()[-2000:]
    opened = ros.run(
        "uav_duel_agents", "agent", *agent_args, "-p", "require_auth:=false", name="open",
        env={**closed, auth.KEYRING_ENV: str(rings["adv1"])},
    )  # fmt: skip
    with ros_context(ros.domain_id) as ctx:
        w = Watch(ctx)
        st = agent_status_topic(ns, "adv1")
        w.watch_status(st)
        w.spin_until(
            lambda: "auth_required" in w.counters(st), START_TIMEOUT, "the open agent's status", [opened]
        )
        assert w.counters(st)["auth_required"] == 0 and w.counters(st)["auth_keyring"] == 1
        w.close()
