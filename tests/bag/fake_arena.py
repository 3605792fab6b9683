"""A stand-in for the arena and its agents: the core stepped with random actions, published on the real topics.

It publishes what the lockstep loop publishes - ArenaState at every step 0..t_max, one UavAction per UAV
and one TransitionBatch per step, an EpisodeResult per episode, /clock - plus a NodeStatus and a
TrainingStatus per episode, with the QoS of ros_topics. Content is deterministic in the seed, so a test can
regenerate exactly what was sent (`message_stream`) and compare it with a bag byte for byte.

    python tests/bag/fake_arena.py --episodes 5 --seed 1 [--namespace /a1] [--rate 0] [--summary F.json]

Actions go out through one publisher per UAV, as from six agent nodes. It waits until every topic has a
subscriber (the recorder), publishes as fast as it can (or at --rate steps/s) - faster than the
lockstep loop, which waits for the agents every step - prints and writes the per-topic counts, exits.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from uav_duel_sim import convert, ros_topics
from uav_duel_sim.core.arena import BatchArena
from uav_duel_sim.core.params import ArenaParams

ARENA_NAME = "/fake_arena"


def message_stream(
    episodes: int, seed: int, params: ArenaParams | None = None, arena: str = ARENA_NAME
) -> Iterator[tuple[str, Any]]:
    """(topic, message) in publication order; arena topics relative, the learner's absolute."""
    from rosgraph_msgs.msg import Clock

    from uav_duel_msgs.msg import NodeStatus, TrainingStatus, UavAction

    p = params or ArenaParams()
    names = p.names
    core = BatchArena(p, n_envs=1, seed=seed)
    rng = np.random.default_rng(seed + 1)
    seq = 0
    for ep in range(episodes):
        obs = core.reset()
        offset = ep * (p.t_max + 1) * p.dt
        for step in range(p.t_max + 1):
            st = core.state
            stamp = convert.sim_time(step, p.dt, offset)
            yield ros_topics.CLOCK_TOPIC, Clock(clock=stamp)
            yield ros_topics.ARENA_STATE_TOPIC, convert.make_state_msgs(
                names, p.n_red, p.t_max, ep, step, stamp,
                st.pos[0], st.yaw[0], st.speed[0], st.cooldown[0], st.returns[0], st.hits[0], st.times_hit[0],
            )  # fmt: skip
            if step == p.t_max:
                break
            actions = rng.integers(0, 6, size=(1, p.n_agents))
            for i, name in enumerate(names):
                a = UavAction(episode=ep, step=step, name=name, action=int(actions[0, i]), policy_version=0)
                a.header.stamp = stamp
                yield ros_topics.ACTIONS_TOPIC, a
            res = core.step(actions)
            t = convert.TransitionArrays(
                arena=arena, seq=seq, episode=ep, first_step=step,
                obs=obs[:, :, :], actions=actions, rewards=res.rewards, next_obs=res.obs,
                terminated=res.terminated, truncated=res.truncated,
                policy_versions=np.zeros((1, p.n_agents), np.uint32), defaulted=np.zeros((1, p.n_agents), bool),
            )  # fmt: skip
            yield ros_topics.TRANSITIONS_TOPIC, convert.transitions_to_msg(t, stamp)
            seq += 1
            obs = res.obs
        st = core.state
        yield ros_topics.EPISODE_RESULT_TOPIC, convert.episode_result_to_msg(
            arena, ep, p.t_max, names, p.n_red, st.returns[0], st.hits[0],
            st.misses[0] + st.cooldown_fires[0], st.times_hit[0],  # EpisodeResult.misses: cooling shots too
            np.zeros(p.n_agents, np.int64), int(core.winner()[0]), stamp,
        )  # fmt: skip
        status = NodeStatus(node=arena, counter_names=["episodes"], counter_values=[ep + 1])
        yield ros_topics.ARENA_STATUS_TOPIC, status
        ts = TrainingStatus(
            algorithm="none", episodes=ep + 1, env_steps=(ep + 1) * p.t_max, agents=names[: p.n_red]
        )
        ts.policy_versions = [ep] * p.n_red
        yield ros_topics.training_status_topic(), ts


def topic_specs(names: list[str]) -> dict[str, ros_topics.TopicSpec]:
    specs = {s.name: s for s in ros_topics.arena_topic_specs(names)}
    specs.update({s.name: s for s in ros_topics.learner_topic_specs(names)})
    return specs


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--namespace", default="")
    ap.add_argument("--rate", type=float, default=0.0, help="steps/s (0 = as fast as possible)")
    ap.add_argument("--summary", default="")
    ap.add_argument(
        "--depth", type=int, default=0, help="override every publisher's history depth (0 = ros_topics')"
    )
    ap.add_argument(
        "--lockstep",
        action="store_true",
        help="before each step, wait until every subscriber acknowledged the previous one (as the arena "
        "waits for its agents' actions, which need the state)",
    )
    ap.add_argument("--wait", type=float, default=20.0, help="s to wait for subscribers")
    ap.add_argument(
        "--go-file",
        default="",
        help="once matched, print 'fake_arena: matched {topic: writers}' and start when this file exists",
    )
    args = ap.parse_args()

    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from uav_duel_msgs.msg import UavAction
    from uav_duel_sim.bag.schema import message_class

    rclpy.init()
    node = rclpy.create_node("fake_arena")
    p = ArenaParams()
    specs = topic_specs(p.names)
    used = [ros_topics.CLOCK_TOPIC, ros_topics.ARENA_STATE_TOPIC, ros_topics.TRANSITIONS_TOPIC,
            ros_topics.EPISODE_RESULT_TOPIC, ros_topics.ARENA_STATUS_TOPIC, ros_topics.training_status_topic()]  # fmt: skip
    pubs = {}

    def qos_of(q: Any) -> Any:
        if not args.depth:
            return q
        from rclpy.qos import QoSProfile

        return QoSProfile(
            depth=args.depth, reliability=q.reliability, durability=q.durability, history=q.history
        )

    for t in used:
        s = specs[t]
        pubs[t] = node.create_publisher(
            message_class(s.type_name), ros_topics.arena_topic(args.namespace, t), qos_of(s.qos)
        )
    # One action publisher per UAV, as each agent node has its own (each with ACTION_QOS's depth).
    action_topic = ros_topics.arena_topic(args.namespace, ros_topics.ACTIONS_TOPIC)
    agent_pubs = {
        name: node.create_publisher(UavAction, action_topic, qos_of(ros_topics.ACTION_QOS))
        for name in p.names
    }
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    deadline = time.monotonic() + args.wait
    every = [*pubs.values(), *agent_pubs.values()]
    while any(pub.get_subscription_count() == 0 for pub in every) and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
    unmatched = [t for t, pub in pubs.items() if pub.get_subscription_count() == 0]
    if unmatched:
        print(f"fake_arena: no subscriber on {unmatched}", file=sys.stderr)
    if args.go_file:
        # Our writers matched; the readers may not have matched us yet (discovery runs both ways), and a
        # volatile reader misses what was sent before. The test says go once the recorder's status
        # counts every writer named here.
        writers: dict[str, int] = {}
        for t in [*pubs, *(ros_topics.ACTIONS_TOPIC for _ in agent_pubs)]:
            name = ros_topics.arena_topic(args.namespace, t)
            writers[name] = writers.get(name, 0) + 1
        print(f"fake_arena: matched {json.dumps(writers)}", flush=True)
        go = Path(args.go_file)
        while not go.exists() and time.monotonic() < deadline + args.wait:
            ex.spin_once(timeout_sec=0.05)
        if not go.exists():
            print(f"fake_arena: no go ({go}) within {2 * args.wait:.0f} s", file=sys.stderr)
            return 3
    counts = {ros_topics.arena_topic(args.namespace, t): 0 for t in [*used, ros_topics.ACTIONS_TOPIC]}
    period = 1.0 / args.rate if args.rate > 0 else 0.0
    from rclpy.duration import Duration

    step_timeout = Duration(seconds=2)
    t0 = time.perf_counter()
    steps = 0
    for topic, msg in message_stream(args.episodes, args.seed):
        (agent_pubs[msg.name] if topic == ros_topics.ACTIONS_TOPIC else pubs[topic]).publish(msg)
        counts[ros_topics.arena_topic(args.namespace, topic)] += 1
        if topic == ros_topics.CLOCK_TOPIC:
            steps += 1
            if args.lockstep and steps > 1:
                # Like the arena waiting for its agents: the previous step reached every subscriber.
                for pub in every:
                    pub.wait_for_all_acked(step_timeout)
            if period:
                while time.perf_counter() < t0 + steps * period:
                    time.sleep(min(period, 0.001))
    elapsed = time.perf_counter() - t0
    summary = {
        "counts": counts,
        "steps": steps,
        "elapsed_s": elapsed,
        "unmatched": unmatched,
        "rate": args.rate,
    }
    print(json.dumps(summary))
    if args.summary:
        with open(args.summary, "w") as fh:
            json.dump(summary, fh)
    for pub in every:  # reliable delivery of the tail before the writers go away
        pub.wait_for_all_acked(Duration(seconds=10))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
