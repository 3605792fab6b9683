"""A rogue node on a keyed swarm's domain: forges one UAV's actions for the very step the arena waits on.

    python rogue_actions.py NAMESPACE UAV KEYRING [--ros-args ...]

KEYRING is another agent's keyring (a compromised agent: it holds that UAV's action key and the run id).
For every new state of the arena it publishes, at once, actions named UAV for that episode and step:
- ``untagged``: no tag (an attacker without keys, or an agent started without its keyring);
- ``other_key``: tagged with the other UAV's key over UAV's payload (an agent forging a team mate);
- ``other_label``: the other UAV's own valid tag, sent in UAV's name;
- ``replay``: UAV's real action of the step before, with its tag, re-addressed to this step;
and it re-sends each captured real action of UAV unchanged (a replay into a step that is over). It prints a
line per state answered and "rogue done" when the arena has been silent for 10 s after its first state.

Before it reads any state it waits until its writer has matched the arena's action reader, publishes the
three forgeries for step 0 of episode 0 and waits until the arena's reader has acknowledged them; only
then does it subscribe to the states, which is what the arena's start gate (``start_min_subscribers``)
waits for. So the arena holds forgeries of every keyed kind before its first step, whatever the load (a
run of 50 lockstep steps takes a quarter of a second: forgeries sent only on reading states may all
arrive after the arena's final counters, as they once did in CI).
"""

from __future__ import annotations

import array
import signal
import sys
import time

import rclpy
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from uav_duel_msgs.msg import ArenaState, UavAction
from uav_duel_sim import auth, ros_topics
from uav_duel_sim.core.params import Action


def main() -> int:
    ns, uav, keyring = sys.argv[1], sys.argv[2], sys.argv[3]
    ring = auth.load_keyring(keyring)
    assert ring is not None
    (other_label,) = (lb for lb in ring.hmac_keys if lb.startswith("action:"))  # (and its state key)
    other_key = ring.hmac_keys[other_label]
    other = other_label.rsplit("/", 1)[1]
    label = auth.action_label(ns, uav)
    rclpy.init(args=sys.argv, signal_handler_options=SignalHandlerOptions.NO)
    stop: list[int] = []  # SIGINT: the test is done with the rogue
    signal.signal(signal.SIGINT, lambda s, _f: stop.append(s))
    node = rclpy.create_node("rogue_actions")
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    pub = node.create_publisher(UavAction, f"{ns}/{ros_topics.ACTIONS_TOPIC}", ros_topics.ACTION_QOS)
    # the arena's action reader (the only one: the rogue's own reader is created after this)
    deadline = time.monotonic() + 120.0
    while pub.get_subscription_count() < 1 and not stop:
        if time.monotonic() > deadline:
            print("rogue: the arena's action reader never matched", flush=True)
            return 1
        ex.spin_once(timeout_sec=0.05)
    real: list[UavAction] = []
    seen: set[tuple[int, int, int, bytes]] = set()  # UAV's real actions and everything the rogue sent

    def key(m: UavAction) -> tuple[int, int, int, bytes]:
        return (m.episode, m.step, m.action, bytes(m.auth))

    def on_action(m: UavAction) -> None:  # each real action of UAV once (not the rogue's own messages)
        if m.name == uav and key(m) not in seen:
            seen.add(key(m))
            real.append(m)

    def action(episode: int, step: int, a: int, tag: bytes, name: str = uav) -> UavAction:
        return UavAction(episode=episode, step=step, name=name, action=a, auth=array.array("B", tag))

    answered: set[tuple[int, int]] = set()
    sent = dict.fromkeys(("untagged", "other_key", "other_label", "replay", "stale"), 0)

    def forge(ep: int, step: int) -> dict[str, UavAction]:
        forged = int(Action.FIRE)
        payload = auth.action_payload(ring.run_id, label, ep, step, forged, 0)
        other_payload = auth.action_payload(ring.run_id, other_label, ep, step, forged, 0)
        return {
            "untagged": action(ep, step, forged, b""),
            "other_key": action(ep, step, forged, auth.tag(other_key, payload)),
            "other_label": action(ep, step, forged, auth.tag(other_key, other_payload)),
        }

    def send(msgs: dict[str, UavAction]) -> None:
        for kind, m in msgs.items():
            seen.add(key(m))
            pub.publish(m)
            sent[kind] += 1

    # before the arena can start (it waits for this rogue's state reader): forgeries it has taken in
    send(forge(0, 0))
    if not pub.wait_for_all_acked(Duration(seconds=60)):
        print("rogue: the arena never acknowledged the first forgeries", flush=True)
        return 1
    states: list[tuple[int, int]] = []
    node.create_subscription(UavAction, f"{ns}/{ros_topics.ACTIONS_TOPIC}", on_action, ros_topics.ACTION_QOS)
    node.create_subscription(
        ArenaState, f"{ns}/{ros_topics.ARENA_STATE_TOPIC}", lambda m: states.append((m.episode, m.step)),
        ros_topics.STATE_QOS,
    )  # fmt: skip
    last = time.monotonic() + 60.0  # the arena's first state may take a while (agents starting)
    replayed = 0

    def loop() -> None:
        nonlocal last, replayed
        while time.monotonic() - last < 10.0 and not stop:
            ex.spin_once(timeout_sec=0.01)
            for ep, step in states:
                last = time.monotonic()
                if (ep, step) in answered:
                    continue
                answered.add((ep, step))
                msgs = forge(ep, step)
                if real:
                    r = real[-1]
                    msgs["replay"] = action(ep, step, r.action, bytes(r.auth))
                    msgs["replay"].policy_version = r.policy_version
                send(msgs)
            states.clear()
            while replayed < len(real):  # the real actions again, unchanged, as soon as their step is over
                pub.publish(real[replayed])
                sent["stale"] += 1
                replayed += 1

    loop()
    print(f"rogue: forged for {other} as {uav}: {sent}", flush=True)
    print("rogue done", flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
