"""A minimal agent process for arena tests and the lockstep benchmark: arena/state in, UavAction out.

    python tests/support/lockstep_agent.py adv1 [agt2 ...] [--pilot scripted|random|idle] [--version N]
        [--wait-subscribers N] [--ros-args -r __ns:=/arena1]

It flies one or more UAVs with a core pilot on the core's observation (core.observation.local_observations)
and answers every state of an episode that is not over (step < t_max); a re-sent state gets the same
action again. It prints "answered N" on exit. The real agent is uav_duel_agents' `agent` node; this one
exists so that the arena's tests and benchmark can tell the arena's cost from the agent's.
"""

from __future__ import annotations

import argparse
import signal

import numpy as np
import rclpy
import rclpy.experimental
from rclpy.signals import SignalHandlerOptions

from uav_duel_msgs.msg import ArenaState, UavAction, UavState
from uav_duel_sim import convert, ros_topics
from uav_duel_sim.core.observation import local_observations
from uav_duel_sim.core.params import ArenaParams
from uav_duel_sim.core.pilots import PILOTS


def main() -> None:
    args_ros = rclpy.utilities.remove_ros_args()
    ap = argparse.ArgumentParser()
    ap.add_argument("names", nargs="+")
    ap.add_argument("--pilot", default="scripted", choices=sorted(PILOTS))
    ap.add_argument("--version", type=int, default=0, help="policy_version to put on the actions")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--wait-subscribers", type=int, default=0,
                    help="say 'flying' only once the action publisher has matched N subscriptions")  # fmt: skip
    args = ap.parse_args(args_ros[1:])
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop: list[int] = []
    signal.signal(signal.SIGINT, lambda s, _f: stop.append(s))
    signal.signal(signal.SIGTERM, lambda s, _f: stop.append(s))
    node = rclpy.create_node("lockstep_agent_" + "_".join(args.names))
    pub = node.create_publisher(UavAction, ros_topics.ACTIONS_TOPIC, ros_topics.ACTION_QOS)
    pilot, rng = PILOTS[args.pilot], np.random.default_rng(args.seed)
    last: dict[tuple[int, int], list[UavAction]] = {}
    answered = [0]
    sizes: dict[tuple[int, int], tuple[ArenaParams, np.ndarray]] = {}  # (n_red, A) -> params, teams

    def on_state(msg: ArenaState) -> None:
        if msg.step >= msg.t_max:
            return
        key = (msg.episode, msg.step)
        if key not in last:
            st = convert.state_from_msg(msg)
            n_red = sum(u.team == UavState.TEAM_RED for u in msg.uavs)
            if (n_red, len(msg.uavs)) not in sizes:
                params = ArenaParams(n_red=n_red, n_blue=len(msg.uavs) - n_red)
                sizes[n_red, len(msg.uavs)] = params, np.asarray(params.teams)
            params, teams = sizes[n_red, len(msg.uavs)]
            obs = local_observations(st.pos, st.yaw, st.speed, n_red)
            acts = pilot(obs, rng, params, team=teams, cooldown=st.cooldown)
            out = []
            for name in args.names:
                a = UavAction(episode=msg.episode, step=msg.step, name=name, policy_version=args.version)
                a.action = int(acts[st.names.index(name)])
                out.append(a)
            last.clear()
            last[key] = out
            answered[0] += 1
        for a in last[key]:
            pub.publish(a)

    node.create_subscription(ArenaState, ros_topics.ARENA_STATE_TOPIC, on_state, ros_topics.STATE_QOS)
    node.create_timer(0.1, lambda: None)  # lets Python run the signal handler promptly
    executor = rclpy.experimental.EventsExecutor(context=node.context)
    executor.add_node(node)
    while pub.get_subscription_count() < args.wait_subscribers and not stop:
        executor.spin_once(timeout_sec=0.05)
    node.get_logger().info(f"flying {args.names} with the {args.pilot} pilot")
    while not stop:
        executor.spin_once(timeout_sec=0.1)
    print(f"answered {answered[0]}", flush=True)
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
