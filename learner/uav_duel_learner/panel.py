"""The panel: a policy file against a fixed set of opponents of every style, the headline metric (issue 24).

    python -m uav_duel_learner.panel POLICY [--games 500] [--seed 0] [--json OUT] [--write-metadata]

The team (a red-trained policy file) plays every panel member on both sides (as red; mirrored as blue),
greedy and sampled (at its file's tau), `games` games a cell on common seeds (every cell's arenas start
from the same states). The members (`panel_members`):

- pilots: the core's fixed pilots of every style (`PANEL_PILOTS`: pursuit, random, idle, flee, circle,
  wall turret, hit and run; docs/arena-spec.md §10);
- shipped: the shipped red teams (`SHIPPED_TEAMS`), mirrored on the other side, flown as their files say;
- held-out: earlier teams of other seeds and recipes (`HELD_OUT_TEAMS`) that no training run may play
  against (`refuse_held_out`): the worst case on them is reported on its own;
- self: the team itself (excluded from the headline).

Per cell: the win rate with its Wilson 95% interval, draws, hits both ways, both returns split by reward
term, which term decided the hitless games, and the share of UAV-steps pinned at a wall. Headline: the
worst case over the panel of the better flight per cell (self excluded), the same on the held-out group,
and per side. `--json` writes everything; `--write-metadata` records the headline in the policy file
("panel" metadata: docs/policy-file.md), which `make swarm` prints.
"""

from __future__ import annotations

if __name__ == "__main__":  # one BLAS thread, before numpy loads: 500-row matmuls on 2 busy cores ran 10x
    from uav_duel_sim.threads import pin_blas_threads  # slower with OpenBLAS's threads spinning

    pin_blas_threads()

import argparse
import json
import logging
import math
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from uav_duel_agents.policy_file import FLIGHT_MODES, flight_of, load_policy, set_metadata
from uav_duel_sim.core.params import ArenaParams
from uav_duel_sim.threads import one_blas_thread

from .config import MIRRORED_PREFIX, POLICY_PREFIX
from .evaluation import play_side
from .export import git_commit, now_utc
from .opponents import TeamPolicy, file_policy, pilot_policy

log = logging.getLogger(__name__)

REPO = Path(__file__).resolve().parents[2]
_POLICIES = "ros2_ws/src/uav_duel_agents/policies"
#: The core's pilots on the panel: one of every style (pursuit, random, idle, staying away, circling, wall
#: turret, hit and run).
PANEL_PILOTS: tuple[str, ...] = ("scripted", "random", "idle", "flee", "circle", "turret", "evader")
#: The shipped red teams (repository paths).
SHIPPED_TEAMS: dict[str, str] = {
    "hunter-shipped": f"{_POLICIES}/hunter_red.safetensors",
    "mappo-shipped": f"{_POLICIES}/mappo_red.safetensors",
    "cm-maddpg-shipped": f"{_POLICIES}/cm_maddpg_red.safetensors",
}
#: Teams held out of every training run (repository paths): other seeds and recipes than the shipped teams.
#: A run that trains against one of them (`refuse_held_out`) would make the held-out worst case meaningless.
HELD_OUT_TEAMS: dict[str, str] = {
    "mappo-fight-s0": "experiments/results/mappo_fight/mappo/seed0/policy.safetensors",
    "mappo-fight-s1": "experiments/results/mappo_fight/mappo/seed1/policy.safetensors",
    "cm-maddpg-vs-scripted-s0": "experiments/results/vs_scripted/cm-maddpg/seed0/policy.safetensors",
    "maddpg-selfplay-g3-s0": "experiments/results/selfplay_g3/maddpg/seed0/policy.safetensors",
    "cm-maddpg-dense-s0": "experiments/results/dense/cm-maddpg/seed0/policy.safetensors",
}
GROUPS = ("pilots", "shipped", "held-out", "self")
SIDES = ("red", "blue")
FLIGHTS = FLIGHT_MODES  # each cell is played greedy and sampled
Z95 = 1.959963984540054  # the standard normal's 97.5% quantile


def held_out_paths(root: Path = REPO) -> set[Path]:
    """The held-out teams' files, resolved."""
    return {(root / p).resolve() for p in HELD_OUT_TEAMS.values()}


def refuse_held_out(specs: Iterable[str], root: Path = REPO) -> None:
    """ValueError if an opponent spec (policy:FILE / policy-mirrored:FILE) names a held-out team's file."""
    held = held_out_paths(root)
    for spec in specs:
        for pre in (MIRRORED_PREFIX, POLICY_PREFIX):
            if isinstance(spec, str) and spec.startswith(pre):
                if Path(spec[len(pre) :]).resolve() in held:
                    raise ValueError(f"opponent {spec!r} is held out of training (uav_duel_learner.panel)")
                break


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k / n (z = 1.96: 95%); (0, 1) for n = 0."""
    if n <= 0:
        return 0.0, 1.0
    p = k / n
    den = 1.0 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4 * n * n)) / den
    return (0.0 if k == 0 else max(0.0, mid - half)), (1.0 if k == n else min(1.0, mid + half))


@dataclass(frozen=True)
class Member:
    """One panel opponent: a pilot name or a policy file (flown as its file says, mirrored as blue)."""

    name: str
    group: str  # one of GROUPS
    pilot: str | None = None
    path: Path | None = None


def _same_actors(a: Path, b: Path) -> bool:
    """The two policy files hold the same actors (tensors equal), whatever their metadata."""
    import numpy as np

    pa, pb = load_policy(a).actors, load_policy(b).actors
    if list(pa) != list(pb):
        return False
    for name, actor in pa.items():
        ta, tb = actor.tensors(), pb[name].tensors()
        if ta.keys() != tb.keys() or not all(np.array_equal(ta[k], tb[k]) for k in ta):
            return False
    return True


def panel_members(policy: str | Path, root: Path = REPO, include_self: bool = True) -> list[Member]:
    """The panel of a team: pilots, shipped teams, held-out teams and (include_self) the team itself. A
    member's file that is missing is an error (the panel is fixed: a smaller one would hide a worst case);
    a member with the team's own actors (the shipped team judged itself) is left to "self"."""
    out = [Member(p, "pilots", pilot=p) for p in PANEL_PILOTS]
    for group, teams in (("shipped", SHIPPED_TEAMS), ("held-out", HELD_OUT_TEAMS)):
        for name, rel in teams.items():
            path = (root / rel).resolve()
            if not path.is_file():
                raise FileNotFoundError(f"panel member {name}: {path} does not exist")
            if _same_actors(path, Path(policy)):
                log.info("panel member %s holds the team's own actors: it is the 'self' cell", name)
                continue
            out.append(Member(name, group, path=path))
    if include_self:
        out.append(Member("self", "self", path=Path(policy).resolve()))
    return out


def _opponent(m: Member, side: str, params: ArenaParams) -> TeamPolicy:
    """A member flying the side opposite the team's: a pilot as is; a (red-trained) file raw as red, mirrored
    as blue, the way its file says."""
    if m.pilot is not None:
        return pilot_policy(m.pilot, params)
    assert m.path is not None
    return file_policy(m.path, None, mirrored=side == "red", params=params)


def decided_by(margin: dict[str, float]) -> str:
    """The reward term with the largest |margin| (the team's return minus the opponent's, by term)."""
    return max(margin, key=lambda k: abs(margin[k]))


def run_panel(
    policy: str | Path,
    games: int = 500,
    seed: int = 0,
    params: ArenaParams | None = None,
    members: list[Member] | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Play the team of `policy` against every member, both sides, greedy and sampled; cells and headline.

    `progress(label)` is called after each cell. Every cell is seeded with `seed` (common seeds)."""
    if isinstance(games, bool) or not isinstance(games, int) or games < 1:
        raise ValueError(f"games: {games!r} must be a positive integer")
    p = params or ArenaParams()
    members = panel_members(policy) if members is None else members
    pf = load_policy(policy)
    _, tau = flight_of(pf.metadata)
    team = {(side, fl): file_policy(policy, fl == "greedy", mirrored=side == "blue", params=p)
            for side in SIDES for fl in FLIGHTS}  # fmt: skip
    t0 = time.perf_counter()
    cells: list[dict[str, Any]] = []
    with one_blas_thread():
        _play_cells(members, team, p, games, seed, cells, progress)
    out = {"policy": str(policy), "games": games, "seed": seed, "tau": tau, "cells": cells,
           "headline": headline(cells), "wall_s": time.perf_counter() - t0, "date": now_utc(),
           "commit": git_commit()}  # fmt: skip
    return out


def _play_cells(
    members: list[Member], team: dict[tuple[str, str], TeamPolicy], p: ArenaParams, games: int, seed: int,
    cells: list[dict[str, Any]], progress: Callable[[str], None] | None,
) -> None:  # fmt: skip
    for m in members:
        for side in SIDES:
            opp = _opponent(m, side, p)
            for fl in FLIGHTS:
                r = play_side(team[side, fl], opp, side, games, seed, p, n_envs=games, detail=True)
                k = round(r["win"] * r["episodes"])
                cells.append({"member": m.name, "group": m.group, "side": side, "flight": fl,
                              "wilson": list(wilson(k, r["episodes"])),
                              "decided_by": decided_by(r["hitless_margin"]) if r["hitless"] else None,
                              **r})  # fmt: skip
                if progress is not None:
                    progress(f"{m.name} {side} {fl}")


def best_cells(cells: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (member, side) the cell of the better flight (higher win; ties: greedy)."""
    best: dict[tuple[str, str], dict[str, Any]] = {}
    for c in cells:
        key = (c["member"], c["side"])
        if key not in best or c["win"] > best[key]["win"]:
            best[key] = c
    return list(best.values())


def headline(cells: list[dict[str, Any]]) -> dict[str, Any]:
    """Worst case over the panel of the better flight per cell, self excluded; on the held-out group; per side."""
    best = [c for c in best_cells(cells) if c["group"] != "self"]
    if not best:
        raise ValueError("headline: no cell besides self")

    def worst(cs: list[dict[str, Any]]) -> dict[str, Any] | None:
        return min(cs, key=lambda c: c["win"]) if cs else None

    w = worst(best)
    assert w is not None
    held = worst([c for c in best if c["group"] == "held-out"])
    out: dict[str, Any] = {
        "worst": w["win"], "worst_wilson": w["wilson"], "worst_cell": f"{w['member']}/{w['side']}/{w['flight']}",
        "held_out_worst": None if held is None else held["win"],
        "held_out_cell": None if held is None else f"{held['member']}/{held['side']}/{held['flight']}",
        "side_worst": {s: min(c["win"] for c in best if c["side"] == s) for s in SIDES},
        "max_wall": max(c["wall"] for c in best),
    }  # fmt: skip
    selves = [c for c in best_cells(cells) if c["group"] == "self"]
    if selves:
        out["self"] = {c["side"]: {"win": c["win"], "hits": c["hits"]} for c in selves}
    return out


def metadata_entry(result: dict[str, Any]) -> dict[str, Any]:
    """The compact "panel" metadata a policy file records (docs/policy-file.md)."""
    h = result["headline"]
    return {"worst": h["worst"], "worst_wilson": h["worst_wilson"], "worst_cell": h["worst_cell"],
            "held_out_worst": h["held_out_worst"], "side_worst": h["side_worst"], "games": result["games"],
            "members": len({c["member"] for c in result["cells"]}), "date": result["date"],
            "commit": result["commit"]}  # fmt: skip


def _rate(x: float | None) -> str:
    return "-" if x is None else f"{x:.2f}"


def format_table(result: dict[str, Any]) -> str:
    """The readable table: one row per member and side, greedy | sampled, then the headline."""
    by = {(c["member"], c["side"], c["flight"]): c for c in result["cells"]}
    rows = []
    head = (f"{'member':26s} {'group':8s} {'side':4s} | {'greedy win [95%]':19s} {'hits':>5s} {'opp':>5s} "
            f"{'wall':>4s} | {'sampled win [95%]':19s} {'hits':>5s} {'opp':>5s} {'wall':>4s} | hitless: decided by")  # fmt: skip
    rows.append(head)
    rows.append("-" * len(head))
    seen: list[tuple[str, str]] = []
    for c in result["cells"]:
        if (c["member"], c["side"]) not in seen:
            seen.append((c["member"], c["side"]))
    for member, side in seen:
        g, s = by[member, side, "greedy"], by[member, side, "sample"]
        best = s if s["win"] > g["win"] else g
        parts = []
        for c in (g, s):
            lo, hi = c["wilson"]
            parts.append(f"{c['win']:.2f} [{lo:.2f}, {hi:.2f}]    {c['hits']:5.2f} {c['opp_hits']:5.2f} "
                         f"{c['wall']:4.2f}")  # fmt: skip
        why = "-"
        if best["decided_by"] is not None:
            margin = best["hitless_margin"][best["decided_by"]]
            why = f"{best['hitless']:.2f} of games, {best['decided_by']} {margin:+.3f}"
        rows.append(f"{member:26s} {g['group']:8s} {side:4s} | {parts[0]} | {parts[1]} | {why}")
    h = result["headline"]
    lo, hi = h["worst_wilson"]
    rows.append("")
    rows.append(f"worst case (better flight per cell, self excluded): {h['worst']:.2f} [{lo:.2f}, {hi:.2f}] "
                f"at {h['worst_cell']}; held-out worst {_rate(h['held_out_worst'])} ({h['held_out_cell']}); "
                f"per side red {h['side_worst']['red']:.2f}, blue {h['side_worst']['blue']:.2f}; "
                f"most wall-pinned {h['max_wall']:.2f}")  # fmt: skip
    rows.append(f"{result['games']} games a cell, seed {result['seed']}, {result['wall_s']:.0f} s")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m uav_duel_learner.panel", description=__doc__.split("\n\n")[0]
    )
    ap.add_argument("policy", type=Path, help="the team's policy file (red-trained)")
    ap.add_argument("--games", type=int, default=500, help="games a cell (default 500)")
    ap.add_argument("--seed", type=int, default=0, help="common seed of every cell (default 0)")
    ap.add_argument("--json", type=Path, help="write every cell and the headline here")
    ap.add_argument("--write-metadata", action="store_true", help='record the headline in the file ("panel")')
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="[panel] %(message)s", stream=sys.stderr)
    if args.games < 1:
        ap.error("--games must be >= 1")
    try:
        members = panel_members(args.policy)
        load_policy(args.policy)
    except (OSError, ValueError) as e:
        log.error("%s", e)
        return 2
    bar = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(total=len(members) * len(SIDES) * len(FLIGHTS), unit="cell", dynamic_ncols=True)

    def tick(label: str) -> None:
        if bar is not None:
            bar.set_postfix_str(label)
            bar.update(1)

    try:
        result = run_panel(args.policy, args.games, args.seed, members=members, progress=tick)
    except ValueError as e:
        log.error("%s", e)
        return 2
    finally:
        if bar is not None:
            bar.close()
    print(format_table(result))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=1))
        print(f"cells and headline: {args.json}")
    if args.write_metadata:
        set_metadata(args.policy, "panel", metadata_entry(result))
        print(f'recorded "panel" in {args.policy}')
    return 0


if __name__ == "__main__":
    sys.exit(main())
