"""kill -9 of an agent and of the learner in a running swarm: the arena, the agents and the data go on.

One swarm (arena, six agent processes with red flying the learner's live weights, the learner with
checkpoints and this run's keyrings, the recorder), two faults in a row, so that the processes start once:

1. an agent is killed mid-episode: the arena defaults it (HOLD, counted, logged) and keeps stepping; the
   restarted agent flies the newest weights (latched topic) and rejoins; the bag holds every step, the
   defaulted flags are set exactly for the steps it missed, and every episode re-simulates bit for bit.
2. the learner is killed: the agents keep flying their last good weights; the restarted learner resumes
   from its checkpoint, publishes above every version it ever published, and receives every batch the
   arena sent after it came back (no loss, no duplicate: what docs/learner-node.md promises).
"""

from __future__ import annotations

import json
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fault_support import (
    NAMES,
    RED,
    START_TIMEOUT,
    Watch,
    agent_status_topic,
    arena_status_topic,
    counters_of,
    ros_args,
    sent_ns,
    start_agent,
    start_learner,
    write_config,
)
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from support.ros_procs import RosProcesses, ros_context
from uav_duel_learner.node_core import latest_checkpoint
from uav_duel_msgs.msg import ActorWeights, ArenaState, EpisodeResult, NodeStatus, TransitionBatch, UavAction
from uav_duel_sim import auth, convert, ros_topics
from uav_duel_sim.bag.mcap_bag import iter_raw_messages
from uav_duel_sim.core.params import Action

pytestmark = pytest.mark.ros

NS, T_MAX, VICTIM = "/f1", 20, "adv2"
RELIABLE, TRANSIENT_LOCAL = ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL
K = NAMES.index(VICTIM)


def test_kill9_agent_then_learner_the_swarm_flies_on_and_loses_nothing(
    ros: RosProcesses, tmp_path: Path
) -> None:
    t0 = time.monotonic()

    def phase(what: str) -> None:  # progress in the captured output: where the time went
        print(f"[{time.monotonic() - t0:6.1f} s] {what}")

    # The learner signs its weights, the red agents check them (the arena and the feed stay untagged here).
    needs = {u: auth.KeyNeeds([auth.action_label(NS, u)], verify=True) for u in RED}
    rings = auth.make_run_keys(tmp_path / "keys", {"learner": auth.KeyNeeds(sign=True), **needs})
    cfg = write_config(tmp_path / "learner.yaml", updates_per_step=0.25)
    ckpt, bag = tmp_path / "ckpt", tmp_path / "bag"
    learner_params = {
        "arena_namespaces": f"['{NS}']",
        "keyring": rings["learner"],
        "publish_every_updates": 5,
        "checkpoint_dir": ckpt,
        "checkpoint_every_updates": 10,
    }
    learner = start_learner(ros, cfg, name="learner_1", **learner_params)
    recorder = ros.run(
        "uav_duel_sim", "recorder",
        *ros_args(NS, output=bag, flush_period=0.5, status_period=0.5, arena_namespaces=f"['{NS}']"),
    )  # fmt: skip
    agents = {u: start_agent(ros, NS, u, rings.get(u)) for u in NAMES}
    with ros_context(ros.domain_id) as ctx:
        w = Watch(ctx)
        actions = w.collect(UavAction, f"{NS}/actions", ros_topics.ACTION_QOS)
        batches = w.collect(TransitionBatch, f"{NS}/transitions")
        results = w.collect(EpisodeResult, f"{NS}/episode_result")
        latched_deep = QoSProfile(depth=1000, reliability=RELIABLE, durability=TRANSIENT_LOCAL)
        weights = w.collect(ActorWeights, ros_topics.weights_topic(VICTIM), latched_deep)
        arena_st, learner_st = arena_status_topic(NS), ros_topics.learner_node_status_topic()
        w.watch_status(arena_st, learner_st, *(agent_status_topic(NS, u) for u in NAMES))
        learner_statuses = w.collect(NodeStatus, learner_st)
        # the state reader last: the arena's start gate counts it, and readers are announced in creation
        # order, so the readers above are matched by then too
        states = w.collect(ArenaState, f"{NS}/arena/state")
        # 8 state subscribers before step 0: six agents, the recorder, this test.
        arena = ros.run(
            "uav_duel_sim", "arena",
            *ros_args(NS, t_max=T_MAX, transition_batch_steps=5, action_timeout_s=1.0, status_period_s=0.2,
                      start_min_subscribers=8, start_wait_s=START_TIMEOUT, markers_rate_hz=0.0,
                      publish_uav_topics=False),
        )  # fmt: skip
        everyone = [arena, learner, recorder, *agents.values()]

        def version(uav: str) -> int:
            return w.counters(agent_status_topic(NS, uav)).get("policy_version", 0)

        # --- the swarm flies learned weights (version 1 at start, version >= 2 after the first updates)
        w.spin_until(lambda: all(version(u) >= 2 for u in RED), 120, "red flying updated weights", everyone)

        phase("red flies updated weights")
        # --- fault 1: kill -9 an agent in the middle of an episode
        w.spin_until(lambda: 5 <= states[-1][1].step <= 12, 30, "mid-episode", everyone)
        agents[VICTIM].kill9()
        defaulted_at_kill = w.counters(arena_st).get("actions_defaulted", 0)
        everyone.remove(agents[VICTIM])
        w.spin_until(
            lambda: w.counters(arena_st).get("actions_defaulted", 0) >= defaulted_at_kill + 3,
            30, "the arena to default the dead agent", everyone,
        )  # fmt: skip
        assert f"no action from {VICTIM}" in arena.output() and "HOLD applied" in arena.output()
        phase("the arena defaults the killed agent")
        latest_at_restart = max(m.version for _, m in weights)
        n_actions_before = len(actions)
        # The killed agent's last actions can still be in this process's queue: the restarted agent's are
        # those sent (stamped with the sender's wall clock) after the killed process was reaped.
        restart_ns = time.time_ns()

        def from_restarted(m: UavAction) -> bool:
            return m.name == VICTIM and sent_ns(m) > restart_ns

        agents[VICTIM] = start_agent(ros, NS, VICTIM, rings[VICTIM], name=f"{VICTIM}_restarted")
        everyone.append(agents[VICTIM])
        w.spin_until(
            lambda: any(from_restarted(m) for _, m in actions[n_actions_before:]),
            START_TIMEOUT, "the restarted agent to act", everyone,
        )  # fmt: skip
        first = next(m for _, m in actions[n_actions_before:] if from_restarted(m))
        # The newest weights are on the latched topic: its very first action flies them.
        assert first.policy_version >= latest_at_restart > 1, (first, latest_at_restart)
        phase("the restarted agent acts")
        restarted_status = w.counters(agent_status_topic(NS, VICTIM))
        n_results = len(results)
        w.spin_until(lambda: len(results) >= n_results + 2, 60, "two more episodes", everyone)
        assert results[-1][1].defaulted_actions[K] == 0, "the restarted agent did not rejoin"

        phase("the restarted agent rejoined")
        # --- fault 2: kill -9 the learner
        w.spin_until(lambda: w.counters(learner_st).get("checkpoints_written", 0) >= 1, 60, "a checkpoint")
        before_kill = w.counters(learner_st)
        assert before_kill["batches_lost"] == 0 and before_kill["batches_duplicate"] == 0, before_kill
        assert before_kill["batches_rejected"] == 0, before_kill
        learner.kill9()
        kill_ns = time.time_ns()
        everyone.remove(learner)
        steps_at_kill = w.counters(arena_st)["steps"]
        n_actions = len(actions)

        def orphan(m: UavAction) -> bool:  # sent after the learner was reaped (this process's queue lags)
            return m.name in RED and sent_ns(m) > kill_ns

        w.spin_until(
            lambda: w.counters(arena_st)["steps"] >= steps_at_kill + 2 * T_MAX, 60, "steps", everyone
        )
        # (the status can overtake the actions in this process's queue: wait for them too)
        w.spin_until(
            lambda: sum(orphan(m) for _, m in actions[n_actions:]) >= len(RED) * T_MAX, 30, "red actions"
        )
        orphaned = [m for _, m in actions[n_actions:] if orphan(m)]
        # The newest version the learner published, from its sidecar file (written before each publication).
        last_published = json.loads((ckpt / "versions.json").read_text())["version"]
        # No new weights while the learner is dead: each agent flies one version, or changes once (to the
        # weights the learner had sent just before it died, still in flight at the kill). (Waiting a fixed
        # time for those to land, then reading the agents' status, was what this test did.)
        for u in RED:
            flown = [m.policy_version for m in orphaned if m.name == u]
            assert flown and flown == sorted(flown) and len(set(flown)) <= 2, (u, flown)
            assert flown[-1] <= last_published, (u, flown, last_published)
        v_flown = {u: next(m.policy_version for m in reversed(orphaned) if m.name == u) for u in RED}
        seen = max(m.version for _, m in weights)
        assert all(1 < v <= last_published for v in v_flown.values()) and seen <= last_published, (
            v_flown, seen, last_published,
        )  # fmt: skip

        phase("agents fly on without the learner")
        # The counters the restarted learner will resume with: its newest checkpoint's.
        newest = latest_checkpoint(ckpt)
        assert newest is not None
        restored = json.loads((newest / "state.json").read_text())["state"]["node"]["counters"]
        learner = start_learner(ros, cfg, name="learner_2", **learner_params)
        everyone.append(learner)
        n_weights = len(weights)
        w.spin_until(
            lambda: len(weights) > n_weights, START_TIMEOUT, "the restarted learner's weights", everyone
        )
        # Above every version it ever published (the first one is last_published + 1, but the weights topic
        # keeps only the newest sample for a late reader: under load this process may first see a later one;
        # test_learner_node checks the exact + 1 where nothing else makes the learner publish).
        resumed = weights[n_weights][1].version
        assert resumed > last_published, "a restarted learner publishes above every version it published"
        w.spin_until(lambda: "resumed from" in learner.output(), 10, "the learner's resume log line")
        # At start it publishes (the checkpoint's weights) at once: the agents switch to them.
        w.spin_until(
            lambda: all(version(u) >= resumed for u in RED), 30, "agents on the resumed weights", everyone
        )
        phase("agents fly the resumed learner's weights")
        # The restarted learner takes the arena's batches before the arena is stopped: it publishes its
        # weights at once, so the agents can switch before its reader has matched the arena's writer (seen
        # here: the arena stopped 4 ms after the learner's start line, and it received nothing).
        n_status = len(learner_statuses)
        w.spin_until(
            lambda: any(
                counters_of(m).get("batches_received", 0) > restored["batches_received"]
                for _, m in learner_statuses[n_status:]
            ),
            60, "the restarted learner's first batch", everyone,
        )  # fmt: skip

        # --- stop the data: the arena's final batch and status, then the learner's counts settle
        arena.stop()
        assert arena.popen.returncode == 0, arena.output()
        everyone.remove(arena)

        # The arena's final batch (the steps of the episode SIGINT interrupted) and the learner's status
        # after it are in flight. This test has every batch once they hold every step the arena says it
        # played; the learner acknowledged them before the arena exited (docs/arena-node.md, exit), and
        # three of its statuses later its count has them.
        total = int(arena.output().split("stopped by signal: ")[1].split(" steps")[0])
        w.spin_until(lambda: sum(m.n_steps for _, m in batches) >= total, 60, "the arena's last batch")
        n_status = len(learner_statuses)
        w.spin_until(lambda: len(learner_statuses) >= n_status + 3, 30, "the learner's status", everyone)
        final, batches = counters_of(learner_statuses[-1][1]), list(batches)
        assert sum(m.n_steps for _, m in batches) == total, (total, len(batches))
        sent = [m.seq for _, m in batches]
        assert sent == list(range(len(sent))), "the arena's own sequence has a gap"
        assert final["batches_lost"] == 0 and final["batches_duplicate"] == 0, final
        assert final["batches_rejected"] == 0 and final["arena_restarts"] == 0, final
        # What the second learner received is exactly the tail of what the arena sent: nothing lost.
        got = final["batches_received"] - restored["batches_received"]
        assert 0 < got < len(sent), (got, len(sent))
        tail_steps = sum(m.n_steps for _, m in batches[-got:])
        assert final["transitions_received"] - restored["transitions_received"] == tail_steps
        recorder.signal(signal.SIGINT)
        assert recorder.popen.wait(60) == 0, recorder.output()
        phase("recorder stopped")
        w.close()

    # --- the bag: every episode intact, defaulted flags exactly where the dead agent missed its step
    from uav_duel_sim.bag.resim import main as resim_main

    wanted = [f"{NS}/{t}" for t in ("arena/state", "actions", "transitions", "episode_result")]
    msgs = list(iter_raw_messages(bag, wanted))
    bag_states = [
        (r.log_time, deserialize_message(r.data, ArenaState)) for r in msgs if r.topic.endswith("/state")
    ]
    bag_actions = [
        (r.log_time, deserialize_message(r.data, UavAction)) for r in msgs if r.topic.endswith("/actions")
    ]
    bag_batches = [
        deserialize_message(r.data, TransitionBatch) for r in msgs if r.topic.endswith("/transitions")
    ]
    bag_results = [
        deserialize_message(r.data, EpisodeResult) for r in msgs if r.topic.endswith("/episode_result")
    ]
    assert [b.seq for b in bag_batches] == sent, "the bag and this test saw other transition batches"
    assert [r.episode for r in bag_results] == [m.episode for _, m in results]
    state_steps = {(st.episode, st.step) for _, st in bag_states}
    answered: dict[tuple[int, int], UavAction] = {}
    for _, a in bag_actions:
        if a.name == VICTIM:
            answered.setdefault((a.episode, a.step), a)
    # Every applied step in order: (episode, step), the victim's applied action, version, defaulted flag.
    trans = [convert.transitions_from_msg(b) for b in bag_batches]
    rows = [
        (
            (tr.episode, tr.first_step + k),
            int(tr.actions[k, K]),
            int(tr.policy_versions[k, K]),
            bool(tr.defaulted[k, K]),
        )
        for tr in trans
        for k in range(tr.n_steps)
    ]
    for r in bag_results:  # each finished episode: every state from 0 to t_max; the counts are the flags'
        assert all((r.episode, t) in state_steps for t in range(T_MAX + 1)), r.episode
        flags = np.concatenate([tr.defaulted for tr in trans if tr.episode == r.episode])
        assert list(r.defaulted_actions) == flags.sum(axis=0).tolist(), r.episode
    for key, action, ver, dflt in rows:
        if dflt:  # the default, and flagged as such
            assert (action, ver) == (Action.HOLD, 0), key
    # The steps the victim missed because it was dead: defaulted, and no action of it anywhere in the bag.
    # (Steps before the victim's first answer do not count: at a cold start the first state can come before
    # the learner's latched weights, and an actor without weights waits for them, docs/agents.md.)
    first_answer = next(i for i, (key, *_) in enumerate(rows) if key in answered)
    dead = [
        i for i, (key, _, _, dflt) in enumerate(rows) if dflt and key not in answered and i > first_answer
    ]
    assert len(dead) >= 3 and dead == list(range(dead[0], dead[-1] + 1)), dead
    # The restarted agent's first applied action (a cold process may answer its first states too late).
    back = next(i for i in range(dead[-1] + 1, len(rows)) if not rows[i][3])
    assert rows[back][2] >= latest_at_restart > 1, (
        "the restarted agent's first action is not the newest weights"
    )
    late = 0
    for i, (key, action, ver, dflt) in enumerate(rows):
        got = answered.get(key)
        if dflt:
            late += got is not None  # answered after the arena had moved on (an overloaded moment)
        elif got is not None:
            assert (action, ver) == (got.action, got.policy_version), key
        else:
            # Applied but not in the bag: only the restarted agent's first actions, sent before the
            # recorder had matched its new publisher (a volatile topic: a late reader misses the start).
            assert i >= back and all(rows[j][0] not in answered for j in range(back, i)), (key, i, back)
    phase(f"bag checked: {len(dead)} steps defaulted while {VICTIM} was dead, {late} late answers")
    assert restarted_status.get("weights_rejected", 0) == 0
    assert resim_main([str(bag)]) == 0, "an episode of the bag does not re-simulate bit for bit"
    phase("every finished episode re-simulates bit for bit")
    assert np.unique([st.episode for _, st in bag_states]).size == len(bag_results) + 1  # + the stopped one


def test_kill9_of_an_agent_under_the_runner_restarts_it_and_the_run_completes(
    ros: RosProcesses, tmp_path: Path
) -> None:
    """`on_failure: restart` (issue 22): kill -9 of an agent of a keyed swarm mid-episode; the runner starts it
    again with its own keyring (fail closed: without it the agent would refuse to start), the arena defaults
    the dead steps (counted), the new agent process takes the live states (a fresh freshness floor) and
    rejoins, and the swarm plays every episode and exits 0."""
    import re

    import yaml

    episodes, ns = 30, "/arena1"  # ~600 steps: the kill lands after the first episode, long before the end
    swarm = {
        "episodes": episodes,
        "on_failure": "restart",
        "restart_delay_s": 1.5,  # longer than the deadline: the arena defaults at least one dead step
        "arenas": [
            {
                "namespace": "arena1",
                # six agents and this test's state reader before step 0: the test's result reader (same
                # participant) has matched by then and misses no result (a loaded run missed the first ones
                # and waited for 30 results that could no longer come)
                "params": {"t_max": T_MAX, "action_timeout_s": 1.0, "start_min_subscribers": 7},
                "red": {"policy": "scripted"},
                "blue": {"policy": "scripted"},
            }
        ],
    }
    f = tmp_path / "swarm.yaml"
    f.write_text(yaml.safe_dump(swarm))
    with ros_context(ros.domain_id) as ctx:
        w = Watch(ctx)
        results = w.collect(EpisodeResult, f"{ns}/{ros_topics.EPISODE_RESULT_TOPIC}", ros_topics.RESULT_QOS)
        w.collect(ArenaState, f"{ns}/{ros_topics.ARENA_STATE_TOPIC}")  # counts toward the arena's start gate
        arena_st, victim_st = arena_status_topic(ns), agent_status_topic(ns, VICTIM)
        w.watch_status(arena_st, victim_st)
        run = ros.run("uav_duel_agents", "swarm", str(f), "--keys-dir", str(tmp_path / "keys"), name="swarm")
        w.spin_until(lambda: len(results) >= 1, START_TIMEOUT, "the first episode", [run])
        pid = int(re.search(rf"started arena1/{VICTIM} \(pid (\d+)\)", run.output()).group(1))  # type: ignore[union-attr]
        import os

        os.kill(pid, signal.SIGKILL)
        # Every result while the swarm runs (the test's reader is drained all along), then the swarm's exit.
        w.spin_until(lambda: len(results) >= episodes, 240, "every episode's result")
        w.spin_until(lambda: not run.alive(), 60, "the swarm to exit after its last episode")
        w.close()
    out = run.output()
    assert run.popen.returncode == 0, out[-4000:]
    assert re.search(rf"restarted arena1/{VICTIM} \(pid \d+, restart 1\)", out), out[-4000:]
    dead = [m.defaulted_actions[K] for _, m in sorted(results, key=lambda r: r[1].episode)]
    assert len(dead) == episodes and sum(dead) >= 1, dead  # the dead steps defaulted and counted ...
    assert dead[-1] == 0, dead  # ... and the restarted agent flew the last episode whole
    assert sum(m.defaulted_actions[j] for _, m in results for j in range(len(NAMES)) if j != K) == 0
