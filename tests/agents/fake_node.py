#!/usr/bin/env python3
"""A stand-in node process for the swarm runner's tests (no ROS): behaviour set by its --ros-args parameters.

-p exit_after:=S     exit by itself after S seconds (with -p exit_code:=N, default 0)
-p exit_when:=PATH   exit by itself once PATH exists (a test creates it when it has seen what it waits for)
-p ignore_sigint:=true   ignore SIGINT (the swarm must SIGKILL it after its grace period)
-p grandchild:=true  start a child process of its own (sleep) and print its pid
Prints "fake <name> pid <pid>" at start; SIGINT/SIGTERM: exit 0.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path


def main() -> int:
    params = {}
    args = sys.argv[1:]
    for k, a in enumerate(args[:-1]):
        if a == "-p":
            key, _, value = args[k + 1].partition(":=")
            params[key] = value.strip('"')
    name = params.get("uav", params.get("role", "node"))
    print(f"fake {name} pid {__import__('os').getpid()}", flush=True)
    if params.get("ignore_sigint") == "true":
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    else:
        signal.signal(signal.SIGINT, lambda *_: sys.exit(0))
        signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    if params.get("grandchild") == "true":
        child = subprocess.Popen(["sleep", "300"])
        print(f"grandchild pid {child.pid}", flush=True)
    deadline = time.monotonic() + float(params.get("exit_after", "1e9"))
    exit_when = params.get("exit_when")
    while time.monotonic() < deadline and not (exit_when and Path(exit_when).exists()):
        time.sleep(0.05)
    print(f"fake {name} exiting", flush=True)
    return int(params.get("exit_code", "0"))


if __name__ == "__main__":
    sys.exit(main())
