"""The arena node over DDS: lockstep with six real agent processes, timeouts, rejections, namespaces.

Every test starts `ros2 run uav_duel_sim arena` as a real process (and real agent processes where the
test is about agents), and listens to it from the test process like any other node.
"""

from __future__ import annotations

import signal
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from arena_listener import ArenaListener

from support.ros_procs import RosProcesses, ros_context
from uav_duel_msgs.msg import EpisodeResult
from uav_duel_sim.core.observation import local_observations
from uav_duel_sim.core.params import Action, ArenaParams, uav_names

pytestmark = pytest.mark.ros

NAMES = uav_names(3, 3)
SUPPORT_AGENT = Path(__file__).resolve().parents[1] / "support" / "lockstep_agent.py"


def ros_args(ns: str, **params: object) -> list[str]:
    args = ["--ros-args", "-r", f"__ns:={ns}"]
    for k, v in params.items():
        args += ["-p", f"{k}:={str(v).lower() if isinstance(v, bool) else v}"]
    return args


def start_agents(ros: RosProcesses, ns: str, **params: object) -> dict[str, object]:
    """The real agent node, one process per UAV: red scripted, blue random."""
    procs = {}
    for k, uav in enumerate(NAMES):
        policy = "scripted" if uav.startswith("adv") else "random"
        args = ros_args(ns, uav=uav, policy=policy, seed=k + 1, **params)
        procs[uav] = ros.run("uav_duel_agents", "agent", *args, name=uav)
    return procs


def check_episode(lis: ArenaListener, result: EpisodeResult, t_max: int) -> dict[str, np.ndarray]:
    """The transitions of one episode agree with its result and with the states that were published."""
    ep = lis.episode_arrays(result.episode)
    assert ep["actions"].shape == (t_max, 6) and result.steps == t_max
    # The summed rewards are the returns (float32 rows vs the core's float64 sums).
    np.testing.assert_allclose(
        ep["rewards"].sum(axis=0, dtype=np.float64), result.returns, rtol=1e-5, atol=1e-4
    )
    assert result.red_return == pytest.approx(sum(result.returns[:3]), abs=1e-4)
    want = (
        EpisodeResult.WINNER_RED
        if result.red_return > result.blue_return
        else EpisodeResult.WINNER_BLUE
        if result.red_return < result.blue_return
        else EpisodeResult.DRAW
    )
    assert result.winner == want
    assert list(ep["truncated"]) == [False] * (t_max - 1) + [True] and not ep["terminated"].any()
    np.testing.assert_array_equal(ep["next_obs"][:-1], ep["obs"][1:])  # rows chain, across batches too
    assert list(result.defaulted_actions) == ep["defaulted"].sum(axis=0).tolist()
    # Observations are the core's observation of the published states, step by step.
    states = {s.step: s for s in lis.states if s.episode == result.episode}
    assert sorted(states) == list(range(t_max + 1)), "a state of the episode is missing"
    for step in (0, 1, t_max // 2, t_max):
        s = states[step]
        pos = np.array([(u.pose.x, u.pose.y) for u in s.uavs])
        obs = local_observations(pos, [u.pose.theta for u in s.uavs], [u.speed for u in s.uavs], 3)
        row = ep["obs"][step] if step < t_max else ep["next_obs"][-1]
        np.testing.assert_allclose(row, obs, atol=1e-6)
        assert [u.name for u in s.uavs] == NAMES and all(u.step == step for u in s.uavs)
        assert all(u.episode == result.episode for u in s.uavs) and s.t_max == t_max
    return ep


def test_lockstep_with_six_agent_processes(ros: RosProcesses) -> None:
    ns, t_max, episodes = "/ls", 30, 2
    start_agents(ros, ns, t_max=t_max)
    with ros_context(ros.domain_id) as ctx:
        lis = ArenaListener(ctx, ns, uav_topic="agt2")
        # 7 state subscribers: the six agents and this test (so that it sees step 0 of episode 0).
        arena = ros.run(
            "uav_duel_sim",
            "arena",
            *ros_args(
                ns,
                episodes=episodes,
                t_max=t_max,
                transition_batch_steps=12,
                start_min_subscribers=7,
                action_timeout_s=5.0,
                status_period_s=0.2,
            ),
        )
        lis.spin_until(lambda: arena.popen.poll() is not None, 90, "the arena to play its episodes")
        lis.drain(0.3)
        assert arena.popen.returncode == 0, arena.output()
        assert [r.episode for r in lis.results] == list(range(episodes))
        for r in lis.results:
            assert r.arena == f"{ns}/arena" and list(r.names) == NAMES
            assert list(r.defaulted_actions) == [0] * 6, "an agent missed the lockstep"
            ep = check_episode(lis, r, t_max)
            assert (ep["policy_versions"] == 0).all() and not ep["defaulted"].any()
        # Batches: 12 + 12 + 6 steps per episode, seq rising from 0 without a gap.
        assert [b.seq for b in lis.batches] == list(range(3 * episodes))
        assert [b.n_steps for b in lis.batches] == [12, 12, 6] * episodes
        assert all(b.arena == f"{ns}/arena" for b in lis.batches)
        # The per-UAV topic carries the same states as the packed one.
        packed = {(s.episode, s.step): s.uavs[4] for s in lis.states}
        assert len(lis.uav_states) == episodes * (t_max + 1)
        for u in lis.uav_states:
            p = packed[u.episode, u.step]
            assert (u.name, u.index, u.team, u.pose.x, u.speed) == ("agt2", 4, 1, p.pose.x, p.speed)
        c = lis.counters()
        assert c["steps"] == episodes * t_max and c["episodes"] == episodes
        assert c["actions_accepted"] == 6 * episodes * t_max
        assert c["actions_rejected"] == 0 and c["actions_defaulted"] == 0
        lis.close()


def test_killed_agent_is_defaulted_and_the_episode_goes_on(ros: RosProcesses) -> None:
    """agt3 is killed (SIGKILL) before the test answers step 3 of episode 0: the test flies adv1 itself, so
    the arena cannot run ahead of the kill (as in test_arena_batch's killed-agent test)."""
    ns, t_max, episodes = "/kill", 10, 2
    agents = {}
    for k, uav in enumerate(NAMES):
        if uav != "adv1":
            policy = "scripted" if uav.startswith("adv") else "random"
            agents[uav] = ros.run("uav_duel_agents", "agent", *ros_args(ns, uav=uav, policy=policy, seed=k + 1,
                                                                       t_max=t_max), name=uav)  # fmt: skip
    with ros_context(ros.domain_id) as ctx:
        lis = ArenaListener(ctx, ns)
        arena = ros.run(
            "uav_duel_sim",
            "arena",
            # 2 s: above the ~1 s stalls of every process at once seen on the shared CI machine (a shorter
            # timeout then defaults live agents too; an arena held up past a deadline takes the answers
            # already in its reader first: test_arena_deadline); the killed agent costs 2 s per step
            *ros_args(ns, episodes=episodes, t_max=t_max, action_timeout_s=2.0, start_min_subscribers=6),
        )
        lis.fly_until_exit(arena, "adv1", int(Action.HOLD), t_max, 240, (3, agents["agt3"].kill9))
        lis.drain(0.3)
        assert arena.popen.returncode == 0, arena.output()
        assert len(lis.results) == episodes
        k = NAMES.index("agt3")
        eps = [check_episode(lis, r, t_max) for r in lis.results]
        missed = np.concatenate([ep["defaulted"][:, k] for ep in eps])
        actions = np.concatenate([ep["actions"][:, k] for ep in eps])
        # agt3 answered every step until the kill (it may have answered step 3 just before) and none after
        # it; the defaults are HOLD and counted.
        first = int(np.argmax(missed))
        assert first in (3, 4) and missed[first:].all() and not missed[:first].any(), missed
        assert (actions[missed] == Action.HOLD).all()
        assert [r.defaulted_actions[k] for r in lis.results] == missed.reshape(episodes, t_max).sum(
            1
        ).tolist()
        assert lis.results[-1].defaulted_actions[k] == t_max  # the episodes go on without it
        others = [d for r in lis.results for i, d in enumerate(r.defaulted_actions) if i != k]
        assert others == [0] * 5 * episodes, "a live agent was defaulted"
        assert lis.counters()["actions_defaulted"] == missed.sum()
        assert "HOLD applied" in arena.output()
        lis.close()


def test_bad_actions_are_rejected_counted_and_never_applied(ros: RosProcesses) -> None:
    ns = "/bad"
    with ros_context(ros.domain_id) as ctx:
        lis = ArenaListener(ctx, ns)
        # The blue team is flown by the arena; red needs agents, and this test is the only one.
        # No timeout: step 0 waits until all red actions are in.
        arena = ros.run(
            "uav_duel_sim",
            "arena",
            *ros_args(
                ns,
                episodes=1,
                t_max=5,
                blue_pilot="idle",
                start_wait_s=0.5,
                start_min_subscribers=1,
                action_timeout_s=0.0,
                transition_batch_steps=1,
                status_period_s=0.1,
            ),
        )
        lis.spin_until(lambda: lis.states and lis.actions.get_subscription_count() > 0, 30, "step 0")
        from rclpy.serialization import serialize_message

        from uav_duel_msgs.msg import UavAction

        good = serialize_message(UavAction(episode=0, step=0, name="adv1", action=1))
        lis.actions.publish(good[:-6])  # truncated bytes: malformed
        for name, ep, step, action in [
            ("zeppelin1", 0, 0, 1),  # unknown UAV
            ("adv1", 0, 0, 6),  # out of range
            ("adv1", 0, 3, 1),  # another step
            ("adv1", 7, 0, 1),  # another episode
            ("agt1", 0, 0, 1),  # flown by the arena's own pilot
            ("adv1", 0, 0, int(Action.TURN_LEFT)),  # valid
            ("adv1", 0, 0, int(Action.FIRE)),  # a different second action: the first one wins
            ("adv2", 0, 0, int(Action.ACCELERATE)),  # valid
        ]:
            lis.send(name, ep, step, action)
        want = {
            "rejected_malformed": 1,
            "rejected_unknown_uav": 1,
            "rejected_out_of_range": 1,
            "rejected_wrong_step": 1,
            "rejected_wrong_episode": 1,
            "rejected_internal_uav": 1,
            "rejected_duplicate": 1,
            "actions_rejected": 7,
            "actions_accepted": 2,
        }
        lis.spin_until(lambda: all(lis.counters().get(k) == v for k, v in want.items()), 20, f"{want}")
        lis.drain(0.3)
        assert lis.counters()["steps"] == 0 and not lis.batches, "stepped with an action missing"
        lis.send("adv3", 0, 0, int(Action.DECELERATE))
        lis.spin_until(lambda: lis.batches, 20, "step 0 to be taken")
        (first,) = lis.transitions()
        assert first.actions[0].tolist() == [1, 3, 4, 0, 0, 0]  # adv1's first action; blue idles (HOLD)
        assert not first.defaulted.any()
        assert lis.status[-1].last_rejection.startswith("duplicate: adv1")
        arena.stop()
        out = arena.output()
        assert "action rejected (malformed)" in out  # the first one (the log is throttled, not the counters)
        lis.close()


BAD_PARAMETERS = [
    ("action_timeout_s", "-1.0"),  # the node's own range
    ("r_hit", "-0.5"),  # ArenaParams' validation
    ("mode", "fast"),  # not one of the choices
    ("t_max", "1.5"),  # an integer field given a float
    ("episdoes", "3"),  # a typo: unknown parameter
]


def test_a_bad_parameter_is_one_clear_error(ros: RosProcesses) -> None:
    procs = {
        param: ros.run("uav_duel_sim", "arena", "--ros-args", "-p", f"{param}:={value}", name=param)
        for param, value in BAD_PARAMETERS  # started together: each needs a second to start
    }
    for param, proc in procs.items():
        proc.popen.wait(60)
        out = proc.output()
        assert proc.popen.returncode == 2, (param, out)
        assert param in out and "Traceback" not in out, out
        assert len([line for line in out.splitlines() if "ERROR" in line]) == 1, out


def test_two_arenas_in_namespaces_do_not_collide(ros: RosProcesses) -> None:
    t_max = 20
    for ns, version in (("/a1", 11), ("/a2", 22)):
        # One agent-flown UAV per arena (adv1, by a support agent with its own policy version).
        ros.python(
            str(SUPPORT_AGENT), "adv1", "--version", str(version), *ros_args(ns), name=f"agent_{ns[1:]}"
        )
    with ros_context(ros.domain_id) as ctx:
        from rclpy.executors import SingleThreadedExecutor

        shared = SingleThreadedExecutor(context=ctx)
        listeners = {ns: ArenaListener(ctx, ns, f"lis_{ns[1:]}", executor=shared) for ns in ("/a1", "/a2")}
        arenas = {
            ns: ros.run(
                "uav_duel_sim",
                "arena",
                *ros_args(
                    ns,
                    episodes=2,
                    t_max=t_max,
                    seed=seed,
                    red_pilot="scripted",
                    blue_pilot="random",
                    **{"pilot.adv1": "agent"},
                    start_min_subscribers=2,
                ),
                name=f"arena_{ns[1:]}",
            )
            for ns, seed in (("/a1", 1), ("/a2", 2))
        }
        a1 = listeners["/a1"]
        a1.spin_until(
            lambda: (
                all(a.popen.poll() is not None for a in arenas.values())
                and all(len(lis.results) == 2 for lis in listeners.values())
            ),
            60,
            "both arenas to finish",
        )
        for ns, version in (("/a1", 11), ("/a2", 22)):
            lis = listeners[ns]
            lis.executor.spin_once(timeout_sec=0.1)
            assert arenas[ns].popen.returncode == 0, arenas[ns].output()
            assert [(r.arena, r.episode) for r in lis.results] == [(f"{ns}/arena", 0), (f"{ns}/arena", 1)]
            for r in lis.results:
                ep = check_episode(lis, r, t_max)
                assert ep["policy_versions"][:, 0].tolist() == [version] * t_max  # its own agent flew adv1
                assert (ep["policy_versions"][:, 1:] == 0).all() and r.defaulted_actions[0] == 0
            assert {b.arena for b in lis.batches} == {f"{ns}/arena"}
        r1, r2 = (listeners[ns].results[0].returns for ns in ("/a1", "/a2"))
        assert list(r1) != list(r2)  # different seeds, different fights
        for lis in listeners.values():
            lis.close()


def test_realtime_mode_steps_on_wall_time_with_defaults(ros: RosProcesses) -> None:
    t_max = 8  # dt: the default 0.1 s
    with ros_context(ros.domain_id) as ctx:
        lis = ArenaListener(ctx, "/rt")
        # adv1 is agent-flown but no agent runs: every one of its actions is the default.
        arena = ros.run(
            "uav_duel_sim",
            "arena",
            *ros_args(
                "/rt",
                mode="realtime",
                episodes=1,
                t_max=t_max,
                red_pilot="scripted",
                blue_pilot="random",
                **{"pilot.adv1": "agent"},
                start_min_subscribers=1,
                status_period_s=0.03,
            ),
        )
        lis.spin_until(lambda: arena.popen.poll() is not None, 30, "the realtime episode")
        lis.drain(0.2)
        assert arena.popen.returncode == 0, arena.output()
        (result,) = lis.results
        assert list(result.defaulted_actions) == [t_max, 0, 0, 0, 0, 0]
        ep = check_episode(lis, result, t_max)
        assert (ep["actions"][:, 0] == Action.HOLD).all()
        # One step per dt of wall time, paced, not in a burst: the arena's status timer (every 0.03 s)
        # runs between its step ticks (every dt = 0.1 s), so its statuses count the steps one by one. An
        # arena that ran its episode in one go would show none of the counts in between. (An order of
        # events, not a wall-clock bound: a late tick or a slow machine changes neither.)
        between = {c["steps"] for c in (dict(zip(m.counter_names, m.counter_values, strict=True))
                                        for m in lis.status)} & set(range(1, t_max))  # fmt: skip
        assert len(between) >= t_max // 2, (sorted(between), arena.output())
        assert len(lis.states) == t_max + 1
        lis.close()


def test_sigint_stops_cleanly_and_loses_no_transition(ros: RosProcesses) -> None:
    with ros_context(ros.domain_id) as ctx:
        lis = ArenaListener(ctx, "/sig")
        arena = ros.run(
            "uav_duel_sim",
            "arena",
            *ros_args(
                "/sig",
                episodes=0,
                red_pilot="scripted",
                blue_pilot="random",
                start_min_subscribers=1,
                transition_batch_steps=40,
            ),
        )
        lis.spin_until(lambda: len(lis.batches) >= 4, 30, "a few transition batches")
        arena.signal(signal.SIGINT)
        lis.spin_until(lambda: arena.popen.poll() is not None, 20, "the arena to stop")
        lis.drain(0.5)
        out = arena.output()
        assert arena.popen.returncode == 0, out
        assert "Traceback" not in out and "stopped by signal" in out
        c = lis.counters()
        assert sum(b.n_steps for b in lis.batches) == c["steps"] > 0  # every step taken was published
        assert [b.seq for b in lis.batches] == list(range(len(lis.batches)))
        lis.close()


def test_markers_and_clock(ros: RosProcesses) -> None:
    from rosgraph_msgs.msg import Clock
    from visualization_msgs.msg import MarkerArray

    from uav_duel_sim import ros_topics

    with ros_context(ros.domain_id) as ctx:
        lis = ArenaListener(ctx, "/viz")
        markers: list[MarkerArray] = []
        clocks: list[Clock] = []
        lis.node.create_subscription(
            MarkerArray, "/viz/" + ros_topics.MARKERS_TOPIC, markers.append, ros_topics.MARKERS_QOS
        )
        lis.node.create_subscription(
            Clock, "/viz/" + ros_topics.CLOCK_TOPIC, clocks.append, ros_topics.CLOCK_QOS
        )
        arena = ros.run(
            "uav_duel_sim",
            "arena",
            *ros_args(
                "/viz",
                mode="realtime",
                episodes=1,
                t_max=10,
                red_pilot="scripted",
                blue_pilot="random",
                markers_rate_hz=100.0,
                start_min_subscribers=1,
            ),
        )
        lis.spin_until(lambda: arena.popen.poll() is not None, 30, "the episode")
        lis.drain(0.2)
        assert arena.popen.returncode == 0, arena.output()
        assert markers and clocks
        p = ArenaParams()
        for ma in markers:
            by_ns: dict[str, list] = {}
            for m in ma.markers:
                by_ns.setdefault(m.ns, []).append(m)
                assert m.header.frame_id == "arena"
            assert {"uav", "label", "range", "cone", "shots", "hits"} <= set(by_ns)
            assert sorted(m.text for m in by_ns["label"]) == sorted(NAMES)
            arrows = {m.id: m.pose.position for m in by_ns["uav"]}
            assert sorted(arrows) == list(range(6))
            for ring in by_ns["range"]:  # the firing range circle around its UAV
                pts = np.array([(q.x, q.y) for q in ring.points])
                centre = (arrows[ring.id].x, arrows[ring.id].y)
                np.testing.assert_allclose(np.hypot(*(pts - centre).T), p.r_hit, rtol=1e-6)
        times = [c.clock.sec + c.clock.nanosec * 1e-9 for c in clocks]
        assert times == sorted(times) and len(set(times)) == len(times)
        lis.close()
