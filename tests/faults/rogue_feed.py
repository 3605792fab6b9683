"""A rogue node on a keyed swarm's domain: forges and replays states, the arena's feed and the learner's status.

    python rogue_feed.py NAMESPACE KEYRING N_ENVS LEARNER_PREFIX ARENA_KEYRING [--ros-args ...]

KEYRING is an agent's keyring (a compromised agent: its own action and state keys, the learner's public key,
the run id), ARENA_KEYRING the arena's (a compromised arena: its feed key); N_ENVS picks the messages (1: ArenaState, TransitionBatch, EpisodeResult; > 1: the batched ones).
The moment a real message appears it publishes, on the same topic:
- states (to every agent): ``untagged`` (a moved UAV, no tags), ``moved`` (a moved UAV under the real tags),
  ``mine`` (a moved UAV, the first UAV's slot tagged with this agent's own state key over that UAV's
  payload: an agent forging a team mate's states), ``replay`` (the real state of one step before: the same
  episode, counter - 1), ``replay_first`` (the first state the rogue saw, at every state of a later episode);
- the feed (to the learner): ``untagged`` (a copy, seq + 1000, no tag), ``changed`` (rewards or the winner
  changed under the real tag), ``mine`` (a copy tagged with this agent's state key), ``replay`` (the real
  message again, unchanged), ``wrong_arena`` (a copy that names an arena of another namespace, tagged with
  the arena's own feed key: a compromised arena marking another arena's batches duplicate);
- the learner's status (to the arena): ``unsigned`` (a huge backlog, no signature), ``bad_signature`` (the
  real one with a raised sequence), ``replay`` (the real one again).
It prints what it sent and "rogue done" on SIGINT (the test is done with it) or when the arena has been
silent for 20 s.
"""

from __future__ import annotations

import array
import copy
import signal
import sys
import time

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from uav_duel_msgs.msg import (
    ArenaState,
    ArenaStateBatch,
    EpisodeResult,
    EpisodeResultBatch,
    RolloutBatch,
    TrainingStatus,
    TransitionBatch,
)
from uav_duel_sim import auth, ros_topics


def _copy(m):
    return copy.deepcopy(m)


def _state_arrays(m) -> tuple:
    """(state, cooldown, env_ids) of a state message, as the agents check them."""
    if isinstance(m, ArenaStateBatch):
        n, a = m.n_envs, len(m.names)
        st = np.frombuffer(m.state, np.float64).reshape(n, a, 4)
        return st, np.frombuffer(m.cooldown, np.uint8).reshape(n, a), np.asarray(m.env_ids)
    st = np.array([(u.pose.x, u.pose.y, u.pose.theta, u.speed) for u in m.uavs], np.float64)
    return st, [u.cooldown for u in m.uavs], b""


def _move(m) -> None:
    if isinstance(m, ArenaStateBatch):
        st = np.frombuffer(m.state, np.float64).copy()
        st[0 :: 4 * len(m.names)] += 0.25
        m.state = array.array("d", st.tobytes())
    else:
        m.uavs[0].pose.x += 0.25


def main() -> int:
    ns, keyring, n_envs, prefix = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
    ring, arena_ring = auth.load_keyring(keyring), auth.load_keyring(sys.argv[5])
    assert ring is not None and arena_ring is not None
    feed_mac = auth.Gmac(arena_ring.hmac_key(auth.feed_label(ns)), ring.run_id, auth.feed_label(ns))
    (my_state_label,) = (lb for lb in ring.hmac_keys if lb.startswith("state:"))
    my_key = ring.hmac_keys[my_state_label]
    batched = n_envs > 1
    rclpy.init(args=sys.argv, signal_handler_options=SignalHandlerOptions.NO)
    stop: list[int] = []
    signal.signal(signal.SIGINT, lambda s, _f: stop.append(s))
    node = rclpy.create_node("rogue_feed")
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    t = ros_topics.arena_topic
    if batched:
        kinds = (
            (ArenaStateBatch, t(ns, ros_topics.ARENA_STATE_BATCH_TOPIC), ros_topics.STATE_BATCH_WRITER_QOS, ros_topics.STATE_QOS),
            (RolloutBatch, t(ns, ros_topics.ROLLOUT_TOPIC), ros_topics.ROLLOUT_QOS, ros_topics.ROLLOUT_QOS),
            (EpisodeResultBatch, t(ns, ros_topics.EPISODE_RESULT_BATCH_TOPIC), ros_topics.RESULT_QOS, ros_topics.RESULT_QOS),
        )  # fmt: skip
    else:
        kinds = (
            (ArenaState, t(ns, ros_topics.ARENA_STATE_TOPIC), ros_topics.STATE_WRITER_QOS, ros_topics.STATE_QOS),
            (TransitionBatch, t(ns, ros_topics.TRANSITIONS_TOPIC), ros_topics.TRANSITIONS_QOS, ros_topics.TRANSITIONS_QOS),
            (EpisodeResult, t(ns, ros_topics.EPISODE_RESULT_TOPIC), ros_topics.RESULT_QOS, ros_topics.RESULT_QOS),
        )  # fmt: skip
    kinds += (
        (
            TrainingStatus,
            ros_topics.training_status_topic(prefix),
            ros_topics.STATUS_QOS,
            ros_topics.STATUS_QOS,
        ),
    )
    inbox: list[tuple[type, object]] = []
    pubs = {}
    mine: set[bytes] = set()  # what the rogue sent (its own messages come back to it)

    def fingerprint(m) -> bytes:
        return (
            bytes(m.signature if isinstance(m, TrainingStatus) else m.auth)
            + str(getattr(m, "seq", getattr(m, "step", getattr(m, "sequence", 0)))).encode()
        )

    for mtype, topic, wqos, rqos in kinds:
        pubs[mtype] = node.create_publisher(mtype, topic, wqos)
        node.create_subscription(mtype, topic, lambda m, mt=mtype: inbox.append((mt, m)), rqos)

    sent: dict[str, int] = {}
    states: dict[tuple[int, int], object] = {}
    last = time.monotonic() + 90.0  # the arena's first state may take a while (agents starting)

    def send(kind: str, m) -> None:
        mine.add(fingerprint(m))
        pubs[type(m)].publish(m)
        sent[kind] = sent.get(kind, 0) + 1

    while time.monotonic() - last < 20.0 and not stop:
        ex.spin_once(timeout_sec=0.01)
        todo, inbox[:] = list(inbox), []
        for mtype, m in todo:
            if fingerprint(m) in mine:
                continue
            if mtype in (ArenaState, ArenaStateBatch):
                last = time.monotonic()
                key = (m.episode, m.step)
                if key in states:
                    continue  # a re-sent state
                states[key] = m
                u = _copy(m)
                _move(u)
                u.auth = array.array("B")
                send("state_untagged", u)
                moved = _copy(m)
                _move(moved)
                send("state_moved", moved)
                forged = _copy(moved)
                label0 = auth.state_label(ns, m.names[0] if batched else m.uavs[0].name)
                inc, counter = auth.read_fresh_head(bytes(m.auth), "state", auth.GMAC_SIZE)
                plain, aad = auth.state_parts(
                    ring.run_id, batched, inc, counter, m.episode, m.step, m.t_max,
                    m.opponent_phase if batched else 0, *_state_arrays(forged),
                )  # fmt: skip
                own = auth.Gmac(my_key, ring.run_id, label0).tag(inc, counter, aad, plain)
                head, rest = bytes(forged.auth)[: auth.FRESH_SIZE], bytes(forged.auth)[auth.FRESH_SIZE :]
                forged.auth = array.array("B", head + own + rest[auth.GMAC_SIZE :])
                send("state_mine", forged)
                old = states.get((m.episode, m.step - 1))
                if old is not None:
                    send("state_replay", old)
                first = next(iter(states.values()))
                if first.episode != m.episode:
                    send("state_replay_first", first)
            elif mtype is TrainingStatus:
                u = _copy(m)
                u.update_backlog, u.signature = 2**40, array.array("B")
                u.sequence += 10**6
                send("status_unsigned", u)
                raised = _copy(m)
                raised.sequence += 10**6
                send("status_bad_signature", raised)
                send("status_replay", m)
            else:  # the feed
                u = _copy(m)
                if hasattr(u, "seq"):
                    u.seq += 1000
                else:
                    u.episode += 1000
                u.auth = array.array("B")
                send("feed_untagged", u)
                changed = _copy(m)
                if hasattr(changed, "rewards"):
                    changed.rewards = array.array("f", [1.0] * len(changed.rewards))
                elif mtype is EpisodeResultBatch:
                    changed.winner = array.array("B", [0] * len(changed.winner))
                else:
                    changed.winner = 1 - changed.winner if changed.winner < 2 else 0
                send("feed_changed", changed)
                own = _copy(m)
                inc, counter = auth.read_fresh_head(bytes(m.auth), mtype.__name__, auth.GMAC_SIZE)
                own.auth = array.array(
                    "B",
                    auth.feed_tag(auth.Gmac(my_key, ring.run_id, auth.feed_label(ns)), own, inc, counter + 1),
                )
                send("feed_mine", own)
                wrong = _copy(m)
                wrong.arena = "/arena2/arena"
                wrong.auth = array.array("B", auth.feed_tag(feed_mac, wrong, inc, counter + 1))
                send("feed_wrong_arena", wrong)
                send("feed_replay", m)
    print(f"rogue: sent {dict(sorted(sent.items()))}", flush=True)
    print("rogue done", flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
