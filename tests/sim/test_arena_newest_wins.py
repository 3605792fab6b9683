"""A realtime arena takes a UAV's newest answer before its tick (``realtime_newest_wins``, docs/arena-node.md).

In process, as tests/sim/test_arena_deadline.py: the arena node and a publisher in this test's rclpy
context, the realtime timer far off (realtime_speed 0.01: one step per 10 s, and it runs only while the test
spins), and the test runs the tick's callback itself once the answers are in the arena's reader. A person's
newer command must count at the step it came in (docs/play.md); with the switch off the first answer wins,
as in lockstep.
"""

from __future__ import annotations

import pytest
from rclpy.duration import Duration

from support.arena_in_process import arena_with_writer
from support.ros_procs import RosProcesses, ros_context
from uav_duel_msgs.msg import UavAction
from uav_duel_sim.core.params import Action

pytestmark = pytest.mark.ros


@pytest.mark.parametrize("newest_wins", [True, False])
def test_a_realtime_arena_takes_the_newest_answer_before_its_tick(
    ros: RosProcesses, newest_wins: bool
) -> None:
    with ros_context(ros.domain_id) as ctx:
        params = {
            "mode": "realtime",
            "realtime_speed": 0.01,
            "realtime_newest_wins": newest_wins,
            "episodes": 1,
            "t_max": 5,
            "red_pilot": "idle",
            "blue_pilot": "idle",
            "pilot.adv1": "agent",
            "start_wait_s": 0.0,
        }
        with arena_with_writer(ctx, "/newest", params) as (arena, pub):
            ep, t, before = arena.episode, arena.t, dict(arena.counters)
            first, newest = int(Action.TURN_RIGHT), int(Action.TURN_LEFT)
            for a in (first, newest):  # the first answer, then the person changed their mind
                pub.publish(UavAction(episode=ep, step=t, name="adv1", action=a))
            assert pub.wait_for_all_acked(Duration(seconds=60))  # both in the arena's reader
            arena._on_realtime_step()  # the tick
            assert arena.t == t + 1
            applied = int(arena._batch.actions[t - arena._batch.first_step, 0])
            c = arena.counters
            assert c["actions_accepted"] == before["actions_accepted"] + 1
            if newest_wins:
                assert applied == newest
                assert (c["actions_replaced"], c["rejected_duplicate"]) == (before["actions_replaced"] + 1, 0)
            else:
                assert applied == first
                assert (c["actions_replaced"], c["rejected_duplicate"]) == (
                    0,
                    before["rejected_duplicate"] + 1,
                )
            # A newer answer for the step that has just gone: late, not an error (newest wins); a rejection
            # (wrong_step) with the switch off.
            pub.publish(UavAction(episode=ep, step=t, name="adv1", action=int(Action.ACCELERATE)))
            assert pub.wait_for_all_acked(Duration(seconds=60))
            arena._take_waiting_actions()
            assert (c["actions_late"], c["rejected_wrong_step"]) == ((1, 0) if newest_wins else (0, 1))
            assert int(arena._batch.actions[t - arena._batch.first_step, 0]) == applied  # the step stands
