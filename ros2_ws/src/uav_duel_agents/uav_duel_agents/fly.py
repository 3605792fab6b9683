"""Fly a swarm file with a recorder, then print the win rate and the hits from the bag (`make swarm`).

    python -m uav_duel_agents.fly [SWARM_FILE] [--policy FILE] [--blue PILOT]
        [--episodes N] [--out runs/fly-<timestamp>]

Default SWARM_FILE: the installed config/fly_shipped.yaml, which flies the shipped hunting red team
(policies/hunter_red.safetensors, flown as its file says, no learner) against the scripted pursuit pilot. The options change
the file's settings without editing it: `--policy` gives every red UAV that policy file (the actor of
the same name), `--blue` the blue team's pilot, `--episodes` the number of episodes. Every arena gets a
recorder writing to OUT/bag (OUT/bag_<arena> with several arenas); the effective swarm file is written to
OUT/swarm.yaml and run with the swarm runner (`uav_duel_agents.swarm.Swarm`, every node its own process),
the nodes' output goes to OUT/swarm.log. At the end `uav_duel_sim.bag.analyze` reads the bag: the
per-episode table and summary go to OUT/report/ (with the plots), and the red win rate, the draws and
each team's and UAV's hits are printed. The numbers come from the recorded EpisodeResults, so they are
what the arena decided, not what the agents believe.
"""

from __future__ import annotations

import argparse
import copy
import datetime as _dt
import json
import logging
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import yaml

from .swarm import POLICIES, Swarm, SwarmFileError, load_swarm_file, shipped_swarm_file

log = logging.getLogger("uav_duel_agents.fly")


def default_fly_file() -> Path:
    """config/fly_shipped.yaml as installed (share/uav_duel_agents/config), else the source tree's copy."""
    return shipped_swarm_file("fly_shipped.yaml")


def apply_overrides(
    data: dict[str, Any],
    out: Path,
    base_dir: Path,
    policy: str | None = None,
    blue: str | None = None,
    episodes: int | None = None,
) -> dict[str, Any]:
    """The swarm file `data` with the fly options applied and a recorder into `out` for every arena.

    Relative paths of the original file are made absolute (from `base_dir`, its folder), because the
    result is written elsewhere (out/swarm.yaml). Returns a new dict; `data` is not changed.
    """
    if not isinstance(data, dict) or not isinstance(data.get("arenas"), list) or not data["arenas"]:
        raise SwarmFileError("swarm file: needs a non-empty arenas: list")
    d = copy.deepcopy(data)
    if episodes is not None:
        d["episodes"] = episodes
    arenas = d["arenas"]
    for i, arena in enumerate(arenas):
        if not isinstance(arena, dict):
            raise SwarmFileError(f"arenas[{i}]: expected a mapping")
        for team in ("red", "blue"):
            _absolute_policy_file(arena.get(team), base_dir)
        for settings in (arena.get("agents") or {}).values():
            _absolute_policy_file(settings, base_dir)
        if policy is not None:
            arena["red"] = {
                "policy": "actor",
                "policy_file": str(Path(policy).resolve()),
                "live_weights": False,
            }
            # per-UAV overrides of red UAVs would fly something else: the option is for the whole team
            agents = arena.get("agents") or {}
            for uav in [u for u in agents if str(u).startswith("adv")]:
                del agents[uav]
        if blue is not None:
            if blue not in POLICIES or blue == "actor":
                raise SwarmFileError(
                    f"--blue {blue!r}: a pilot, one of {sorted(set(POLICIES) - {'actor', 'schedule'})}"
                )
            arena["blue"] = {"policy": blue}
        ns = str(arena.get("namespace", f"arena{i + 1}")).strip("/")
        bag = out / ("bag" if len(arenas) == 1 else f"bag_{ns.replace('/', '_')}")
        rec = arena.get("recorder") or {}
        params = dict(rec.get("params") or {}) if isinstance(rec, dict) else {}
        params["output"] = str(bag)
        arena["recorder"] = {"params": params}
        # The arena waits for its agents; make it wait for the recorder too, so the bag has episode 0.
        arena_params = arena.setdefault("params", {}) or {}
        n_uavs = int(arena.get("n_red", 3)) + int(arena.get("n_blue", 3))
        arena_params.setdefault("start_min_subscribers", n_uavs + 1)
        arena["params"] = arena_params
    return d


def _absolute_policy_file(settings: Any, base_dir: Path) -> None:
    if isinstance(settings, dict) and isinstance(settings.get("policy_file"), str):
        settings["policy_file"] = str((base_dir / os.path.expanduser(settings["policy_file"])).resolve())


def bags_of(data: dict[str, Any]) -> list[Path]:
    return [Path(a["recorder"]["params"]["output"]) for a in data["arenas"]]


def panel_lines(policy_files: set[str]) -> list[str]:
    """For each red policy file with a recorded panel result ("panel" metadata, written by
    `python -m uav_duel_learner.panel --write-metadata`), the line saying how it fared there."""
    from .policy_file import load_policy, panel_of

    out = []
    for f in sorted(policy_files):
        try:
            line = panel_of(load_policy(f).metadata)
        except (OSError, ValueError):
            continue  # the swarm itself reports a file it cannot fly
        if line is not None:
            out.append(f"{f}: {line}")
    return out


def team_summary(rows: list[dict[str, Any]], names: list[str], n_red: int) -> dict[str, Any]:
    """Red win/draw/loss rates and the hits of each team and UAV, from analyze's episode rows."""
    n = len(rows)
    out: dict[str, Any] = {
        "episodes": n,
        "red_win_rate": sum(int(r["red_win"]) for r in rows) / n if n else float("nan"),
        "draw_rate": sum(r["winner"] == "draw" for r in rows) / n if n else float("nan"),
        "blue_win_rate": sum(r["winner"] == "blue" for r in rows) / n if n else float("nan"),
    }
    hits = {u: sum(int(r.get(f"hits_{u}", 0)) for r in rows) for u in names}
    out["red_hits"] = sum(hits[u] for u in names[:n_red])
    out["blue_hits"] = sum(hits[u] for u in names[n_red:])
    out["hits"] = hits
    return out


def prepare_run(
    src: Path,
    data: dict[str, Any],
    out: Path,
    policy: str | None = None,
    blue: str | None = None,
    episodes: int | None = None,
) -> tuple[dict[str, Any], Any]:
    """`data` (the swarm file `src`) with the options and the recorders, written to OUT/swarm.yaml and
    loaded from there: (the effective swarm file, its SwarmConfig). Refuses a bag that exists already."""
    d = apply_overrides(data, out, src.resolve().parent, policy, blue, episodes)
    for bag in bags_of(d):
        if bag.exists():
            raise SwarmFileError(f"{bag} exists already: choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    (out / "swarm.yaml").write_text(
        f"# {src} with the options applied\n" + yaml.safe_dump(d, sort_keys=False)
    )
    return d, load_swarm_file(out / "swarm.yaml")


def report_bags(arenas: list[Any], bags: list[Path], out: Path) -> list[dict[str, Any]] | None:
    """Analyze each arena's bag into OUT/report[_<bag>]/ and print its win rate and hits (None: failed)."""
    from uav_duel_sim.bag import analyze
    from uav_duel_sim.core.params import uav_names

    summaries = []
    for spec, bag in zip(arenas, bags, strict=True):
        report = out / "report" if len(arenas) == 1 else out / f"report_{bag.name}"
        try:
            rows = analyze.write_report(bag, report).rows
        except ValueError as e:
            log.error("analyze %s failed: %s", bag, e)
            return None
        n_red, n_blue = int(spec.params["n_red"]), int(spec.params["n_blue"])
        s = team_summary(rows, uav_names(n_red, n_blue), n_red)
        summaries.append(s)
        hits = ", ".join(f"{u} {h}" for u, h in s["hits"].items())
        print(f"{spec.namespace}: {s['episodes']} episodes: red win rate {s['red_win_rate']:.2f} "
              f"(draws {s['draw_rate']:.2f}, blue wins {s['blue_win_rate']:.2f}); hits red {s['red_hits']} / "
              f"blue {s['blue_hits']} ({hits})")  # fmt: skip
        print(f"  bag {bag}, report {report}/")
    return summaries


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m uav_duel_agents.fly", description=__doc__.split("\n\n")[0])
    ap.add_argument("swarm_file", nargs="?", help="default: the installed config/fly_shipped.yaml")
    ap.add_argument("--policy", help="policy file for every red UAV (greedy, no learner)")
    ap.add_argument("--blue", choices=sorted(set(POLICIES) - {"actor", "schedule"}), help="blue team's pilot")
    ap.add_argument("--episodes", type=int, help="episodes per arena")
    ap.add_argument("--out", type=Path, help="run directory (default runs/fly-<timestamp>)")
    ap.add_argument("--insecure", action="store_true", help="make no keys: nothing is authenticated")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="[fly] %(message)s", stream=sys.stdout)
    if args.episodes is not None and args.episodes < 1:
        ap.error("--episodes must be >= 1")
    src = Path(args.swarm_file) if args.swarm_file else default_fly_file()
    out = (args.out or Path("runs") / f"fly-{_dt.datetime.now().strftime('%Y%m%d-%H%M%S')}").resolve()
    try:
        data = yaml.safe_load(src.read_text())
        d, config = prepare_run(src, data, out, args.policy, args.blue, args.episodes)
    except OSError as e:
        log.error("%s: %s", src, e)
        return 2
    except (SwarmFileError, yaml.YAMLError) as e:
        log.error("%s", e)
        return 2
    arenas = [p for p in config.processes if p.role == "arena"]
    red = {p.params.get("policy_file") or p.params["policy"] for p in config.processes
           if p.role == "agent" and str(p.params["uav"]).startswith("adv")}  # fmt: skip
    blue = {
        p.params["policy"]
        for p in config.processes
        if p.role == "agent" and str(p.params["uav"]).startswith("agt")
    }
    log.info("flying red %s vs blue %s, %d episodes per arena -> %s", ", ".join(sorted(red)),
             ", ".join(sorted(blue)), arenas[0].params["episodes"], out)  # fmt: skip
    for line in panel_lines({f for f in red if f.endswith(".safetensors")}):
        print(line)
    return run_and_report(config, d, out, args.insecure)


def run_and_report(
    config: Any,
    d: dict[str, Any],
    out: Path,
    insecure: bool = False,
    stream: Callable[[IO[str]], Any] = lambda f: f,
    result: str = "fly.json",
) -> int:
    """Run the swarm (every node's output into OUT/swarm.log, through `stream`), then report its bags
    (`report_bags`) into OUT/`result`; the exit code (the swarm's, or 1 if a report failed)."""
    arenas = [p for p in config.processes if p.role == "arena"]
    with (out / "swarm.log").open("w") as f:
        rc = Swarm(config, out=stream(f), keys_dir=out / "keys", insecure=insecure).run()
    if rc != 0:
        log.error("the swarm exited with code %d: see %s", rc, out / "swarm.log")
        return rc
    summaries = report_bags(arenas, bags_of(d), out)
    if summaries is None:
        return 1
    (out / result).write_text(json.dumps(summaries, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
