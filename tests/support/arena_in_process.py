"""An arena node in the test's own rclpy context, with an action writer beside it, for tests that hold the
arena's executor still and run its timer callbacks themselves (tests/sim/test_arena_deadline.py,
tests/sim/test_arena_newest_wins.py)."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from support.ros_procs import wait_for
from uav_duel_msgs.msg import UavAction
from uav_duel_sim import ros_topics
from uav_duel_sim.arena_node import ArenaNode


@contextmanager
def arena_with_writer(ctx: Any, namespace: str, params: dict[str, Any]) -> Iterator[tuple[ArenaNode, Any]]:
    """(the arena, a UavAction writer matched to it) once the arena's step 0 is open; nothing spins after."""
    arena = ArenaNode(
        context=ctx,
        namespace=namespace,
        parameter_overrides=[Parameter(k, value=v) for k, v in params.items()],
    )
    pilot = Node("test_pilot", context=ctx, namespace=namespace)
    pub = pilot.create_publisher(UavAction, ros_topics.ACTIONS_TOPIC, ros_topics.ACTION_QOS)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(arena)
    ex.add_node(pilot)
    try:

        def step_open() -> bool:
            ex.spin_once(timeout_sec=0.05)
            return arena._open and pub.get_subscription_count() >= 1

        wait_for(step_open, 60, "step 0 and the test's writer matched", interval=0.0)
        yield arena, pub
    finally:
        ex.shutdown()
        pilot.destroy_node()
        arena.destroy_node()
