"""Helpers of the fault tests: a watching node in the test process, the swarm's command lines, bag reading.

The fault tests start the real executables (`ros.run`) and look at them only from outside, the way an
operator would: their status topics (NodeStatus counters), their published data and the bag. Nothing here
reaches into a node.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from rclpy.qos import QoSProfile, ReliabilityPolicy

HERE = Path(__file__).resolve().parent
TESTS = HERE.parent
for sub in ("learner_node", "agents", "sim"):  # reuse the other suites' probes (no copies)
    if str(TESTS / sub) not in sys.path:
        sys.path.insert(0, str(TESTS / sub))

from learner_probe import write_config  # noqa: E402

from support.ros_procs import INSTALL, Proc, RosProcesses  # noqa: E402
from uav_duel_msgs.msg import NodeStatus  # noqa: E402
from uav_duel_sim import ros_topics  # noqa: E402
from uav_duel_sim.core.params import uav_names  # noqa: E402

NAMES = uav_names(3, 3)
RED = NAMES[:3]
LEARNER_PARAMS = INSTALL / "uav_duel_learner" / "share" / "uav_duel_learner" / "config" / "learner.yaml"
# Deep queues on the watching side: a busy test process must not lose what it was sent.
LISTEN_QOS = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
START_TIMEOUT = 60.0  # a cold start of torch / rclpy processes on 2 loaded cores

__all__ = ["Watch", "write_config"]


def ros_args(ns: str = "", **params: object) -> list[str]:
    """`--ros-args [-r __ns:=NS] -p k:=v ...` (booleans as true/false)."""
    args = ["--ros-args"]
    if ns:
        args += ["-r", f"__ns:={ns}"]
    for k, v in params.items():
        args += ["-p", f"{k}:={str(v).lower() if isinstance(v, bool) else v}"]
    return args


def start_agent(
    ros: RosProcesses, ns: str, uav: str, keyring: Path | None = None, name: str | None = None, **params: Any
) -> Proc:
    """The real agent node: red flies live weights from the learner (greedy), blue the random pilot; with
    `keyring` (this agent's own of the run) its actions are tagged and the learner's signatures checked."""
    if keyring is not None:
        params = {"keyring": keyring, **params}
    if uav in RED:
        params = {"policy": "actor", "live_weights": True, **params}
    else:
        params = {"policy": "random", "seed": NAMES.index(uav) + 1, **params}
    return ros.run(
        "uav_duel_agents", "agent", *ros_args(ns, uav=uav, status_period=0.2, **params), name=name or uav
    )


def start_learner(ros: RosProcesses, config: Path, name: str = "learner", **params: Any) -> Proc:
    args = ["--ros-args", "--params-file", str(LEARNER_PARAMS), "-p", f"config_file:={config}"]
    for k, v in {"status_period": 0.2, **params}.items():
        args += ["-p", f"{k}:={str(v).lower() if isinstance(v, bool) else v}"]
    return ros.run("uav_duel_learner", "learner", *args, name=name)


def counters_of(msg: NodeStatus | None) -> dict[str, int]:
    if msg is None:
        return {}
    return dict(zip(msg.counter_names, (int(v) for v in msg.counter_values), strict=True))


class Watch:
    """One node of the test process: collects messages of the topics it is asked to, keeps the newest
    NodeStatus of each status topic, and spins until a condition holds (failing fast when a process that
    must stay alive died)."""

    def __init__(self, ctx: Any, name: str = "watch") -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.node = rclpy.create_node(name, context=ctx)
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.node)
        self.status: dict[str, NodeStatus] = {}
        self.logs: dict[str, list[tuple[float, Any]]] = {}

    def watch_status(self, *topics: str) -> None:
        for topic in topics:
            self.node.create_subscription(
                NodeStatus, topic, lambda m, t=topic: self.status.__setitem__(t, m), LISTEN_QOS
            )

    def collect(self, msg_type: Any, topic: str, qos: QoSProfile = LISTEN_QOS, raw: bool = False) -> list:
        """Every message of `topic` as (arrival time.monotonic(), msg), in arrival order."""
        out: list[tuple[float, Any]] = self.logs.setdefault(topic, [])
        self.node.create_subscription(
            msg_type, topic, lambda m: out.append((time.monotonic(), m)), qos, raw=raw
        )
        return out

    def msgs(self, topic: str) -> list[Any]:
        return [m for _, m in self.logs.get(topic, [])]

    def counters(self, topic: str) -> dict[str, int]:
        return counters_of(self.status.get(topic))

    def publisher(self, msg_type: Any, topic: str, qos: QoSProfile) -> Any:
        return self.node.create_publisher(msg_type, topic, qos)

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.02)

    def spin_until(
        self, predicate: Callable[[], bool], timeout: float, what: str, alive: Iterable[Proc] = ()
    ) -> None:
        alive = list(alive)
        deadline = time.monotonic() + timeout
        while not predicate():
            for p in alive:
                if not p.alive():
                    raise AssertionError(f"{p.name} died while waiting for {what}:\n{p.output()[-3000:]}")
            if time.monotonic() > deadline:
                raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}")
            self.executor.spin_once(timeout_sec=0.02)

    def wait_matched(self, pub: Any, n: int, timeout: float, what: str, alive: Iterable[Proc] = ()) -> None:
        self.spin_until(lambda: pub.get_subscription_count() >= n, timeout, what, alive)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def arena_status_topic(ns: str) -> str:
    return ros_topics.arena_topic(ns, ros_topics.ARENA_STATUS_TOPIC)


def agent_status_topic(ns: str, uav: str) -> str:
    return ros_topics.arena_topic(ns, ros_topics.agent_status_topic(uav))


def sent_ns(m: Any) -> int:
    """When an agent sent a UavAction (its wall clock, on this host)."""
    return m.header.stamp.sec * 10**9 + m.header.stamp.nanosec


def wait_exit(proc: Proc, timeout: float) -> int:
    """The exit code of a process that was asked to stop (it must stop by itself within `timeout`)."""
    return proc.popen.wait(timeout)
