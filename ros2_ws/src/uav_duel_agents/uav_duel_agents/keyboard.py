"""Fly a UAV from the terminal: arrow keys and space -> Twist and fire commands (`make play`, docs/play.md).

    python -m uav_duel_agents.keyboard [--namespace arena1] [--uav adv1]

A small process of its own (pip installs have no teleop_twist_keyboard): it reads the terminal in
cbreak mode and publishes what each key means on the UAV's ``uav/<name>/cmd_vel`` (geometry_msgs/Twist)
and ``uav/<name>/fire`` (std_msgs/Bool), the topics the agent node's ``human`` policy reads. Where ROS is
installed, ``ros2 run teleop_twist_keyboard teleop_twist_keyboard --ros-args -r cmd_vel:=/arena1/uav/adv1/cmd_vel``
does the same (its letters are understood here too; ``t`` = linear.z up = fire).

==============  =======================  ==============
key             publishes                the UAV
==============  =======================  ==============
left, j         angular.z = +1           turns left
right, l        angular.z = -1           turns right
up, i           linear.x = +1            accelerates
down, ``,``     linear.x = -1            decelerates
k, s            all zero                 holds
space, t        fire: Bool true          fires once
q, Ctrl-C       (nothing)                (quit)
==============  =======================  ==============

Each key press publishes once; a held key repeats at the terminal's key-repeat rate. The human pilot
steers by a Twist for its ``command_timeout_s`` (0.5 s by default) and then holds.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import select
import signal
import sys
import termios
import threading
import tty
from collections.abc import Callable, Iterator
from dataclasses import dataclass

# key name -> (linear.x, angular.z) of the Twist it publishes; FIRE_KEYS publish a fire press instead
STEER_KEYS: dict[str, tuple[float, float]] = {
    "left": (0.0, 1.0),
    "right": (0.0, -1.0),
    "up": (1.0, 0.0),
    "down": (-1.0, 0.0),
    "stop": (0.0, 0.0),
}
FIRE_KEYS = ("fire",)
QUIT_KEYS = ("quit",)
# bytes of a key -> its name: ANSI arrows (normal and application cursor mode), space, the letters of
# teleop_twist_keyboard
_SEQUENCES: dict[bytes, str] = {
    b"\x1b[A": "up",
    b"\x1b[B": "down",
    b"\x1b[C": "right",
    b"\x1b[D": "left",
    b"\x1bOA": "up",
    b"\x1bOB": "down",
    b"\x1bOC": "right",
    b"\x1bOD": "left",
    b" ": "fire",
    b"t": "fire",
    b"j": "left",
    b"l": "right",
    b"i": "up",
    b",": "down",
    b"k": "stop",
    b"s": "stop",
    b"q": "quit",
    b"\x03": "quit",  # Ctrl-C in cbreak mode with ISIG off; with ISIG on it is SIGINT (same effect)
    b"\x04": "quit",  # Ctrl-D
}


@dataclass(frozen=True)
class KeyCommand:
    """What one key asks for: a Twist (linear.x, angular.z), a fire press, or to quit."""

    key: str
    twist: tuple[float, float] | None = None
    fire: bool = False
    quit: bool = False


def command_of(key: str) -> KeyCommand:
    if key in STEER_KEYS:
        return KeyCommand(key, twist=STEER_KEYS[key])
    if key in FIRE_KEYS:
        return KeyCommand(key, fire=True)
    return KeyCommand(key, quit=True)


class KeyDecoder:
    """Terminal bytes -> key names; an escape sequence split across reads is completed by the next read."""

    def __init__(self) -> None:
        self._pending = b""

    def feed(self, data: bytes) -> Iterator[str]:
        buf = self._pending + data
        i = 0
        while i < len(buf):
            if buf[i : i + 1] == b"\x1b":
                seq = buf[i : i + 3]
                if seq in (b"\x1b", b"\x1b[", b"\x1bO"):
                    break  # an incomplete escape sequence: wait for the rest
                if seq in _SEQUENCES:
                    yield _SEQUENCES[seq]
                    i += 3
                    continue
                i += 1  # a lone ESC or a sequence of no key of ours: skipped
                continue
            name = _SEQUENCES.get(buf[i : i + 1])
            if name is not None:
                yield name
            i += 1
        self._pending = buf[i:]


def read_keys(
    fd: int,
    on_command: Callable[[KeyCommand], None],
    stop: threading.Event,
    ready: threading.Event | None = None,
) -> None:
    """Read keys from terminal `fd` until a quit key or `stop`; call `on_command` for each key of ours.

    A terminal is put in cbreak mode (keys arrive as pressed, not echoed) and restored at the end (SIGTERM:
    set `stop`); `ready` is set once keys are read.
    """
    old = termios.tcgetattr(fd) if os.isatty(fd) else None
    decoder = KeyDecoder()
    try:
        if old is not None:
            tty.setcbreak(fd, termios.TCSANOW)  # keys typed before are kept
        if ready is not None:
            ready.set()
        while not stop.is_set():
            ready, _, _ = select.select([fd], [], [], 0.1)
            if not ready:
                continue
            data = os.read(fd, 64)
            if not data:
                return  # end of input
            for key in decoder.feed(data):
                cmd = command_of(key)
                if cmd.quit:
                    return
                on_command(cmd)
    finally:
        if old is not None:
            termios.tcsetattr(fd, termios.TCSADRAIN, old)


HELP = "arrows / j l i , : turn left, right, faster, slower; space / t: fire; k / s: hold; q: quit"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m uav_duel_agents.keyboard", description=__doc__.split("\n\n")[0]
    )
    ap.add_argument("--namespace", default="arena1", help="the arena's namespace (make play: arena1)")
    ap.add_argument("--uav", default="adv1", help="the UAV the human pilot flies (make play: adv1)")
    args = ap.parse_args(argv)
    if not sys.stdin.isatty():
        print("keyboard: stdin is not a terminal", file=sys.stderr)
        return 2

    import rclpy
    from geometry_msgs.msg import Twist
    from std_msgs.msg import Bool

    from uav_duel_sim import ros_topics

    rclpy.init()
    node = rclpy.create_node(f"keyboard_{args.uav}")
    cmd_topic = ros_topics.arena_topic(args.namespace, ros_topics.uav_cmd_vel_topic(args.uav))
    fire_topic = ros_topics.arena_topic(args.namespace, ros_topics.uav_fire_topic(args.uav))
    twist_pub = node.create_publisher(Twist, cmd_topic, ros_topics.COMMAND_WRITER_QOS)
    fire_pub = node.create_publisher(Bool, fire_topic, ros_topics.COMMAND_WRITER_QOS)

    def publish(cmd: KeyCommand) -> None:
        if cmd.fire:
            fire_pub.publish(Bool(data=True))
        elif cmd.twist is not None:
            msg = Twist()
            msg.linear.x, msg.angular.z = cmd.twist
            twist_pub.publish(msg)
        print(f"\r{cmd.key:>6}", end="", flush=True)

    print(f"keyboard -> {cmd_topic}, {fire_topic}\n{HELP}", flush=True)
    stop = threading.Event()
    # SIGTERM (make play at the game's end): leave the read loop, so the terminal gets its mode back
    signal.signal(signal.SIGTERM, lambda _s, _f: stop.set())
    try:
        read_keys(sys.stdin.fileno(), publish, stop)
    except KeyboardInterrupt:
        pass
    finally:
        print()
        with contextlib.suppress(Exception):
            node.destroy_node()
            rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
