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
from rclpy.parameter import Parameter

from support.arena_in_process import arena_with_writer
from support.ros_procs import RosProcesses, ros_context
from uav_duel_msgs.msg import UavAction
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
        with arena_with_writer(ctx, "/deadline", params) as (arena, pub):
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
