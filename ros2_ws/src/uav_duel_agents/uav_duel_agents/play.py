"""Fly against the team yourself (`make play`, docs/play.md): a person flies adv1, live, on the wall clock.

    python -m uav_duel_agents.play [--speed 0.5] [--blue scripted|random|idle|team] [--alone] [--episodes 5]
        [--policy FILE] [--port 8765] [--no-keyboard] [--out runs/play-<timestamp>] [--insecure]

It runs config/play.yaml through fly's machinery (`fly.prepare_run`: the options, a recorder into OUT/bag,
OUT/swarm.yaml; the swarm runner `Swarm`, every node its own process): a realtime arena at `--speed` of
real time, adv1 flown by the agent node's `human` policy (its commands on /arena1/uav/adv1/cmd_vel and
.../fire), adv2 and adv3 by the shipped team (`--alone`: the person is the only red UAV), blue by a core
pilot (`--blue team`: the red team's policy file mirrored, the agents' `mirror`), and the Foxglove viewer on 127.0.0.1:PORT, which takes the person's commands from the Foxglove app
(the layout OUT/foxglove_play_layout.json: 3D view, Teleop, fire button, score). With a terminal, the
keyboard controller (`uav_duel_agents.keyboard`) runs beside it in this terminal: arrows and space.

At every episode's end the viewer's score line (hits by team and UAV, the winner, the games so far) is
printed here and shown in the layout's score panel; every node's output goes to OUT/swarm.log. Ctrl-C
stops the swarm (the recorder closes the bag); the bag is then analysed as `make swarm` does.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as _dt
import logging
import subprocess
import sys
import threading
from pathlib import Path
from typing import IO, Any

import yaml

from .fly import prepare_run, run_and_report
from .swarm import SwarmFileError, shipped_swarm_file

log = logging.getLogger("uav_duel_agents.play")

HUMAN = "adv1"

SCORE_MARK = ": episode "  # the viewer's score lines (uav_duel_sim.viewer.score.score_line)


def default_play_file() -> Path:
    return shipped_swarm_file("play.yaml")


def play_overrides(
    data: dict[str, Any],
    speed: float | None = None,
    alone: bool = False,
    port: int | None = None,
    policy: str | None = None,
    blue_team: bool = False,
) -> dict[str, Any]:
    """`data` (config/play.yaml) with play's own options: the arena's speed, the team (the teammates' policy
    file, or none), the viewer's port, and `blue_team`: blue flies the red team's policy file in the mirror
    (so the person's teammates and the opponents are the same team). (fly's `--policy` would replace the
    person's UAV too.)

    (The play file's human UAV sets `reanswer: true`: it re-answers the open step when a command changes it
    and the realtime arena takes the newest answer before its tick, so a command counts at the next step.)"""
    if not isinstance(data, dict) or not isinstance(data.get("arenas"), list) or len(data["arenas"]) != 1:
        raise SwarmFileError("play file: needs exactly one arena under arenas:")
    arena = data["arenas"][0]
    if not isinstance(arena, dict):
        raise SwarmFileError("arenas[0]: expected a mapping")
    params = arena.setdefault("params", {}) or {}
    arena["params"] = params
    if params.get("mode") != "realtime":
        raise SwarmFileError("arenas[0].params.mode: play needs realtime (a person plays on the wall clock)")
    if speed is not None:
        params["realtime_speed"] = speed
    if alone:
        arena["n_red"] = 1
    if policy is not None:
        arena["red"] = {"policy": "actor", "policy_file": str(Path(policy).resolve()), "live_weights": False}
    if blue_team:
        red = arena.get("red")
        if alone:
            raise SwarmFileError("--blue team with --alone: a mirrored team needs as many red UAVs as blue")
        if not isinstance(red, dict) or red.get("policy") != "actor" or "policy_file" not in red:
            raise SwarmFileError("--blue team: arenas[0].red must fly a policy file (policy: actor)")
        arena["blue"] = {**red, "live_weights": False, "mirror": True}
    agents = arena.setdefault("agents", {}) or {}
    arena["agents"] = agents
    human = agents.get(HUMAN)
    if not isinstance(human, dict) or human.get("policy") != "human":
        raise SwarmFileError(f"arenas[0].agents.{HUMAN}: play needs {{policy: human}}")
    viewer = data.setdefault("viewer", {}) or {}
    data["viewer"] = viewer
    vparams = viewer.setdefault("params", {}) or {}
    viewer["params"] = vparams
    vparams["log_scores"] = True
    if port is not None:
        vparams["port"] = port
    return data


class PlayOutput:
    """The swarm's output: every line into the log file, the score lines (and errors) to the terminal too."""

    def __init__(self, log_file: IO[str], terminal: IO[str]) -> None:
        self.log_file, self.terminal = log_file, terminal
        self._buf = ""
        self._lock = threading.Lock()

    def write(self, text: str) -> int:
        self.log_file.write(text)
        with self._lock:
            self._buf += text
            *lines, self._buf = self._buf.split("\n")
        for line in lines:
            if line.startswith("[viewer]") and SCORE_MARK in line and "hits red" in line:
                self.terminal.write("\r" + line.split("]: ", 1)[-1] + "\n")
            elif "[ERROR]" in line or "died unexpectedly" in line or "serving on" in line:
                self.terminal.write("\r" + line + "\n")
        self.terminal.flush()
        return len(text)

    def flush(self) -> None:
        self.log_file.flush()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m uav_duel_agents.play", description=__doc__.split("\n\n")[0])
    ap.add_argument("play_file", nargs="?", help="default: the installed config/play.yaml")
    ap.add_argument("--speed", type=float, help="sim seconds per wall second (default 0.5: half speed)")
    ap.add_argument(
        "--blue",
        choices=("random", "scripted", "idle", "team"),
        help="blue team's pilot, or team: the red team's policy file flown mirrored",
    )
    ap.add_argument("--alone", action="store_true", help="fly alone against three (no red teammates)")
    ap.add_argument("--episodes", type=int, help="episodes (default 5)")
    ap.add_argument(
        "--policy", help="policy file of the red teammates (default: the shipped hunting team, hunter_red)"
    )
    ap.add_argument("--port", type=int, help="the viewer's WebSocket port (default 8765)")
    ap.add_argument("--no-keyboard", action="store_true", help="no keyboard controller in this terminal")
    ap.add_argument("--out", type=Path, help="run directory (default runs/play-<timestamp>)")
    ap.add_argument("--insecure", action="store_true", help="make no keys: nothing is authenticated")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="[play] %(message)s", stream=sys.stdout)
    if args.episodes is not None and args.episodes < 1:
        ap.error("--episodes must be >= 1")
    if args.speed is not None and not 0.01 <= args.speed <= 100:
        ap.error("--speed must be in [0.01, 100]")
    src = Path(args.play_file) if args.play_file else default_play_file()
    out = (args.out or Path("runs") / f"play-{_dt.datetime.now().strftime('%Y%m%d-%H%M%S')}").resolve()
    try:
        data = yaml.safe_load(src.read_text())
        data = play_overrides(data, args.speed, args.alone, args.port, args.policy, args.blue == "team")
        blue = None if args.blue == "team" else args.blue
        d, config = prepare_run(src, data, out, blue=blue, episodes=args.episodes)
    except OSError as e:
        log.error("%s: %s", src, e)
        return 2
    except (SwarmFileError, yaml.YAMLError) as e:
        log.error("%s", e)
        return 2
    from uav_duel_sim.viewer.layout import layout_json, play_layout

    arena = next(p for p in config.processes if p.role == "arena")
    viewer = next(p for p in config.processes if p.role == "viewer")
    layout = out / "foxglove_play_layout.json"
    layout.write_text(layout_json(play_layout(arena.namespace, HUMAN)))
    log.info(
        "you fly %s in %s at %.2fx real time, %s episodes; Foxglove: ws://127.0.0.1:%s, layout %s",
        HUMAN, arena.namespace, float(arena.params.get("realtime_speed", 1.0)), arena.params["episodes"],
        viewer.params.get("port", 8765), layout,
    )  # fmt: skip
    keyboard = None
    if not args.no_keyboard and sys.stdin.isatty():
        # Its own process on this terminal (not a swarm child: those have no terminal); Ctrl-C reaches both.
        keyboard = subprocess.Popen(
            [sys.executable, "-m", "uav_duel_agents.keyboard", "--namespace", arena.namespace, "--uav", HUMAN]
        )
    try:
        return run_and_report(
            config, d, out, args.insecure, stream=lambda f: PlayOutput(f, sys.stdout), result="play.json"
        )
    finally:
        if keyboard is not None:
            with contextlib.suppress(ProcessLookupError):
                keyboard.terminate()
            keyboard.wait()


if __name__ == "__main__":
    sys.exit(main())
