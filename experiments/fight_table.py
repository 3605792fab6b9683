"""Do the trained teams fight? Every finished run against random and scripted, as red and as blue, greedy
and sampled: win rate, hits both ways, with 95% intervals over seeds.

    python experiments/fight_table.py [--protocols mappo_fight,paper_3m,budget] [--episodes 500]
        [--seed 31337] [--results experiments/results] [--doc docs/RESULTS.md]

For every finished run (done.json and policy.safetensors) of the protocols, the trained team plays
`--episodes` games against each pilot (random, scripted) on each side: as red (the side it trained on), and
as blue in the mirror-image game (`file_policy(mirrored=True)`, docs/arena-spec.md §4: the hard test of a
red-trained team, the same situations turned by 180 degrees), each greedy (argmax) and sampled (softmax at
the file's flight tau, 1 when it names none). Every cell uses the same evaluation seed (the same spawns and
pilot draws: common random numbers). Per protocol and algorithm: mean ± 95% t-interval over seeds of the win
rate, the team's hits per episode and the opponent's hits per episode. The pilots themselves are rows too.

Writes `<results>/fight/fight.json`, the block `fight:table` of the doc, and `docs/results/fight_curves.png`:
the periodic evaluations of the training runs (evals.csv: against scripted blue, greedy and sampled) and the
behaviour play's hits and P(FIRE | opportunity) (episodes.csv) over arena-steps, one line per seed.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import paperlib as pl
from report import compact_png, git_commit, headless_pyplot, replace_block

from uav_duel_agents.policy_file import flight_of
from uav_duel_learner.evaluation import evaluate
from uav_duel_learner.opponents import file_policy, pilot_policy
from uav_duel_sim.core.params import ArenaParams

log = logging.getLogger("fight_table")
HERE = Path(__file__).resolve().parent
OPPONENTS = ("random", "scripted")
SIDES = ("red", "blue")
MODES = ("greedy", "sample")


def play(
    policy: Path | str, opponent: str, side: str, mode: str, episodes: int, seed: int
) -> dict[str, float]:
    """One cell: the team (a policy file or a pilot name) against a pilot on a side; its own view."""
    params = ArenaParams()
    opp = pilot_policy(opponent, params)
    if isinstance(policy, Path):
        team = file_policy(policy, greedy=(mode == "greedy"), mirrored=(side == "blue"), params=params)
    else:
        team = pilot_policy(policy, params)
    red, blue = (team, opp) if side == "red" else (opp, team)
    ev = evaluate(red, blue, episodes, seed, params, n_envs=250)
    if side == "red":
        return {"win": ev["win_rate"], "hits": ev["red_hits"], "opp_hits": ev["blue_hits"]}
    win_blue = 1.0 - ev["win_rate"] - ev["draw_rate"]
    return {"win": win_blue, "hits": ev["blue_hits"], "opp_hits": ev["red_hits"]}


def find_runs(results: Path, protocols: list[str]) -> dict[str, dict[int, Path]]:
    """'<protocol>/<algo>' -> {seed: policy file} for every finished run."""
    out: dict[str, dict[int, Path]] = {}
    for proto, algo, seed, pol in pl.finished_policies(results, protocols, HERE / "protocols"):
        out.setdefault(f"{proto}/{algo}", {})[seed] = pol
    return out


def table(data: dict[str, dict[str, dict[str, list[dict[str, float]]]]], episodes: int) -> str:
    """Markdown: one row per team and mode, columns per (opponent, side): win, hits - opponent's hits."""
    head = (
        "| team | seeds | flown | " + " | ".join(f"vs {o}, as {s}" for o in OPPONENTS for s in SIDES) + " |"
    )
    lines = [
        f"Each cell: win rate, then the team's hits - the opponent's hits per episode; mean ± 95% t-interval "
        f"over seeds, {episodes} games per seed and cell (common evaluation spawns). As blue: the red-trained "
        "team flies the mirror-image game. Pilots are deterministic teams (one row, no interval).",
        "",
        head,
        "|" + "---|" * (3 + len(OPPONENTS) * len(SIDES)),
    ]
    for team, by_mode in data.items():
        for mode, cells in by_mode.items():
            n = len(next(iter(cells.values())))
            row = [team, str(n), mode]
            for o in OPPONENTS:
                for s in SIDES:
                    vals = cells[f"{o}/{s}"]
                    w = pl.mean_ci([v["win"] for v in vals])
                    h = pl.mean_ci([v["hits"] for v in vals])
                    oh = pl.mean_ci([v["opp_hits"] for v in vals])
                    row.append(
                        f"**{pl.fmt_ci(w[0], w[1])}**; {pl.fmt_ci(h[0], h[1], 1)} - {pl.fmt_ci(oh[0], oh[1], 1)}"
                    )
            lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def curves(results: Path, protocols: list[str], path: Path) -> Path | None:
    """Win rate vs scripted (evals.csv, sampled and greedy), red hits and P(FIRE | opportunity) (episodes.csv,
    per block of episodes) over arena-steps, for every run of the protocols that logged them."""
    import csv

    plt = headless_pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6), dpi=80)
    colors = plt.get_cmap("tab10")
    k = 0
    for name in protocols:
        proto = pl.load_protocol(HERE / "protocols" / f"{name}.yaml")
        for algo in proto.algorithms:
            for seed in proto.seeds:
                rdir = pl.run_dir(results, proto.name, algo, seed)
                ev, ep = rdir / "evals.csv", pl.episodes_path(rdir)
                if not ev.is_file() or ep is None:
                    continue
                c, label = colors(k % 10), f"{proto.name}/{algo}/seed{seed}"
                k += 1
                rows = list(csv.DictReader(ev.open()))
                for mode, style in (("sample", "-"), ("greedy", ":")):
                    sel = [r for r in rows if r["mode"] == mode and r["opponent"] == "scripted"]
                    axes[0].plot([int(r["env_steps"]) / 1e6 for r in sel], [float(r["win_rate"]) for r in sel],
                                 style, color=c, label=f"{label} {mode}")  # fmt: skip
                d = pl.read_episodes(ep)
                if "fire_opportunities" not in d:
                    continue
                n = 2560  # episodes per point: ten blocks of 256 arenas
                m = d["episode"].size // n
                x = (np.arange(1, m + 1) * n * 100) / 1e6
                hits = d["red_hits"][: m * n].reshape(m, n).mean(1)
                opp = d["fire_opportunities"][: m * n].reshape(m, n).sum(1)
                taken = d["fire_taken"][: m * n].reshape(m, n).sum(1)
                axes[1].plot(x, hits, color=c, label=label)
                axes[2].plot(x, np.where(opp > 0, taken / np.maximum(opp, 1), np.nan), color=c, label=label)
    if not k:
        plt.close(fig)
        return None
    axes[0].set_ylabel("win rate vs scripted blue (eval)")
    axes[1].set_ylabel("red hits per training episode")
    axes[2].set_ylabel("P(FIRE | opportunity), training")
    for ax in axes:
        ax.set_xlabel("arena-steps (millions)")
        ax.grid(alpha=0.3)
    axes[0].set_ylim(-0.03, 1.03)
    axes[2].set_ylim(-0.03, 1.03)
    axes[0].legend(fontsize=5, loc="lower right")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return compact_png(path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--protocols", default="mappo_fight,paper_3m,budget")
    ap.add_argument("--episodes", type=int, default=500)
    ap.add_argument("--seed", type=int, default=31337, help="evaluation seed (not a training seed)")
    ap.add_argument("--results", default=str(HERE / "results"))
    ap.add_argument("--doc", default=str(HERE.parent / "docs" / "RESULTS.md"))
    ap.add_argument("--figure", default=str(HERE.parent / "docs" / "results" / "fight_curves.png"))
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")
    results = Path(args.results)
    t0 = time.time()
    names = [p.strip() for p in args.protocols.split(",") if p.strip()]
    runs = find_runs(results, names)
    fig = curves(results, names, Path(args.figure))
    log.info("curves: %s", fig)
    data: dict[str, dict[str, dict[str, list[dict[str, float]]]]] = {}
    for pilot in ("scripted", "idle", "random"):
        data[f"pilot: {pilot}"] = {"-": {f"{o}/{s}": [play(pilot, o, s, "greedy", args.episodes, args.seed)]
                                         for o in OPPONENTS for s in SIDES}}  # fmt: skip
    for team, seeds in runs.items():
        data[team] = {}
        for mode in MODES:
            data[team][mode] = {
                f"{o}/{s}": [play(pol, o, s, mode, args.episodes, args.seed) for pol in seeds.values()]
                for o in OPPONENTS
                for s in SIDES
            }
        data[team]["flight"] = sorted({_flight(p) for p in seeds.values()})  # type: ignore[assignment]
        log.info("%s: %d seeds done (%.0f s)", team, len(seeds), time.time() - t0)
    out = results / "fight" / "fight.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"episodes": args.episodes, "seed": args.seed, "teams": data}, indent=1) + "\n")
    shown = {t: {m: c for m, c in d.items() if m != "flight"} for t, d in data.items()}
    body = table(shown, args.episodes) + (
        f"\n\n_Generated by `python experiments/fight_table.py --protocols {args.protocols} --episodes "
        f"{args.episodes}` at commit {git_commit()} in {time.time() - t0:.0f} s._"
    )
    doc = Path(args.doc)
    if doc.is_file():
        doc.write_text(replace_block(doc.read_text(), "fight:table", body))
    log.info("wrote %s and the doc block in %.0f s", out, time.time() - t0)
    return 0


def _flight(path: Path) -> str:
    from uav_duel_agents.policy_file import load_policy

    mode, tau = flight_of(load_policy(path).metadata)
    return mode if mode == "greedy" else f"{mode} (tau {tau:g})"


if __name__ == "__main__":
    sys.exit(main())
