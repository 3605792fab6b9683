"""`make play` with a scripted person: a Foxglove client that flies adv1 the way a player would (docs/play.md).

    python benchmarks/play_scripted.py [--episodes 2] [--speed 1.0] [--out runs/play-scripted]

It runs `python -m uav_duel_agents.play --no-keyboard` (the arena on the wall clock, the shipped team as
adv2/adv3, scripted blue, the viewer, the recorder) and connects to the viewer as the Foxglove app would
(tests/support/foxglove_client.py): it subscribes to the arena's state, and every 50 ms sends a Teleop-like
Twist on /arena1/uav/adv1/cmd_vel that turns adv1 toward the nearest blue UAV, and presses fire
(std_msgs/Bool on .../fire, as the layout's Publish panel does) when that UAV is within the firing cone.
play's own output (the score line of each episode, the bag's summary) is printed as it comes. The bag it
leaves is the "real game" docs/play.md's picture is drawn from (`python -m uav_duel_sim.viewer.picture`).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))

from websockets.exceptions import ConnectionClosed  # noqa: E402

from support.foxglove_client import FoxgloveClient  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=2)
    ap.add_argument("--speed", type=float, default=1.0)
    ap.add_argument("--port", type=int, default=8799)
    ap.add_argument("--out", type=Path, default=REPO / "runs" / "play-scripted")
    args = ap.parse_args()
    from uav_duel_sim.core.params import ArenaParams

    p = ArenaParams()
    cos_min = p.c_min
    play = subprocess.Popen(
        [sys.executable, "-m", "uav_duel_agents.play", "--no-keyboard", "--episodes", str(args.episodes),
         "--speed", str(args.speed), "--port", str(args.port), "--out", str(args.out)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    assert play.stdout is not None
    lines: list[str] = []

    def relay() -> None:
        assert play.stdout is not None
        for line in play.stdout:
            lines.append(line)
            print(line, end="", flush=True)

    threading.Thread(target=relay, daemon=True).start()
    deadline = time.monotonic() + 120
    while not any(re.search(r"serving on ws://", ln) for ln in lines):
        if play.poll() is not None or time.monotonic() > deadline:
            print("play did not start its viewer", file=sys.stderr)
            return 1
        time.sleep(0.1)
    client = FoxgloveClient(f"ws://127.0.0.1:{args.port}")
    state_topic = "/arena1/arena/state"
    client.subscribe(state_topic)
    decode = client.decoder(state_topic)
    client.advertise(1, "/arena1/uav/adv1/cmd_vel", "geometry_msgs/msg/Twist")
    client.advertise(2, "/arena1/uav/adv1/fire", "std_msgs/msg/Bool")
    next_send, fired_at = 0.0, -1.0
    while play.poll() is None:
        try:
            client.pump(0.01)
        except ConnectionClosed:
            break  # play stopped its viewer: the game is over
        msgs = client.messages[state_topic]
        now = time.monotonic()
        if not msgs or now < next_send:
            continue
        next_send = now + 0.05
        s = decode(msgs[-1][1])
        client.messages[state_topic] = msgs[-1:]
        me = s.uavs[0]
        best = None
        for u in s.uavs:
            if u.team == 1:
                dx, dy = u.pose.x - me.pose.x, u.pose.y - me.pose.y
                d = math.hypot(dx, dy)
                if best is None or d < best[0]:
                    best = (d, math.atan2(dy, dx))
        if best is None:
            continue
        off = math.remainder(best[1] - me.pose.theta, 2 * math.pi)
        turn = 0.0 if abs(off) < 0.1 else math.copysign(1.0, off)
        client.publish(
            1, json.dumps({"linear": {"x": 1.0 if turn == 0.0 else 0.0}, "angular": {"z": turn}}).encode()
        )
        if (
            best[0] <= p.r_hit * 1.5
            and math.cos(off) >= cos_min
            and me.cooldown == 0
            and now - fired_at > 0.3
        ):
            client.publish(2, json.dumps({"data": True}).encode())
            fired_at = now
    with contextlib.suppress(Exception):
        client.close()
    return play.wait()


if __name__ == "__main__":
    sys.exit(main())
