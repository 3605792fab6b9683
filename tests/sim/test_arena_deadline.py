"""A deadline defaults only the actions that did not come: answers waiting in the reader are taken first.

In process (the arena node and a publisher in this test's rclpy context), so that the test can hold the
arena's executor still while the answers arrive, then run the timer callback past its deadline: what an
arena held up (starved of CPU, or blocked in a publish to a killed agent's shared-memory port) sees when it
wakes. The executor would run that timer before the action callbacks ready beside it; CI once defaulted a
live agent that way in the killed-agent test (tests/sim/test_arena_node.py).
"""

from __future__ import annotations

import pytest
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from support.ros_procs import RosProcesses, ros_context, wait_for
from uav_duel_msgs.msg import UavAction
from uav_duel_sim import ros_topics
from uav_duel_sim.arena_node import ArenaNode
from uav_duel_sim.core.params import Action

pytestmark = pytest.mark.ros


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_a_deadline_takes_the_answers_waiting_in_the_reader_before_it_defaults(
    ros: RosProcesses, mode: str
) -> None:
    with ros_context(ros.domain_id) as ctx:
        params = {
            "mode": mode,
            "episodes": 1,
            "t_max": 3,
            "blue_pilot": "idle",  # red is agent-flown: this test answers for it
            "action_timeout_s": 1.0,
            "start_wait_s": 0.0,
        }
        arena = ArenaNode(
            context=ctx,
            namespace="/deadline",
            parameter_overrides=[Parameter(k, value=v) for k, v in params.items()],
        )
        pilot = Node("deadline_pilot", context=ctx, namespace="/deadline")
        pub = pilot.create_publisher(UavAction, ros_topics.ACTIONS_TOPIC, ros_topics.ACTION_QOS)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(arena)
        ex.add_node(pilot)
        try:

            def step0_open() -> bool:
                ex.spin_once(timeout_sec=0.05)
                return arena._open and pub.get_subscription_count() >= 1

            wait_for(step0_open, 60, "step 0 and the test's writer matched", interval=0.0)
            # no parameter changes (node_params.refuse_changes): use_sim_time would stop the timers for good
            res = arena.set_parameters([Parameter("use_sim_time", value=True)])
            assert not res[0].successful and "fixed at start" in res[0].reason
            assert not arena.get_parameter("use_sim_time").value
            red = [nm for nm, internal in zip(arena.names, arena._internal, strict=True) if not internal]
            assert len(red) == 3
            # (realtime: its own timer may have stepped while the test spun; nothing runs from here on)
            t, before = arena.t, dict(arena.counters)
            for name in red:  # every answer in time ...
                pub.publish(UavAction(episode=arena.episode, step=t, name=name, action=int(Action.FIRE)))
            assert pub.wait_for_all_acked(Duration(seconds=60))  # ... and in the arena's reader
            arena._step_opened -= 10.0  # held up past its deadline before any action callback ran
            arena._on_tick() if mode == "lockstep" else arena._on_realtime_step()
            c = arena.counters
            got = (arena.t, c["actions_accepted"], c["actions_defaulted"])
            assert got == (t + 1, before["actions_accepted"] + 3, before["actions_defaulted"]), c
        finally:
            ex.shutdown()
            pilot.destroy_node()
            arena.destroy_node()
