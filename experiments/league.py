"""A league: every trained red team and the fixed pilots play each other, rated by Elo (Bradley-Terry).

    python experiments/league.py [--results experiments/results] [--protocols budget,dense,...,selfplay_g3]
        [--episodes 300] [--seed 4242] [--doc docs/RESULTS.md] [--figure docs/results/league_elo.png]

Players: every pilot of the core (`core.pilots.PILOTS`: random, scripted, idle and the styles of issue 24) and
every finished 3v3 run (done.json and policy file)
of the given protocols, named `<protocol>/<algo>/seed<k>`. Every ordered pair (A, B), A != B, plays
`--episodes` games with A flying red and B flying blue, so each pair meets on both sides; a policy trained
as red flies blue on the mirrored observation (`file_policy(mirrored=True)`, docs/arena-spec.md §4), a pilot
flies blue natively. Every pairing uses the same evaluation seed (the same spawns and the same random
pilots' draws: common random numbers), greedy actions. The ratings are the maximum-likelihood
Bradley-Terry fit of all games (`paperlib.elo_ratings`, a draw is half a win, one virtual draw per pairing
so a perfect record stays finite), anchored at random = 1000, and beside it the Nash average (Balduzzi et al. 2018, `ratings.nash_average`):
each player's expected margin against the Nash mixture of the league, which adding many players of one style
cannot inflate (0 for the players no mixture beats).

Writes `<results>/league/league.json` (players, the score matrix, ratings), the block `league:table` of the
doc and a bar chart of the ratings.
"""

from __future__ import annotations

import argparse
import itertools
import json
import logging
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import paperlib as pl
from report import COLORS, ROOT, compact_png, git_commit, headless_pyplot, replace_block

from uav_duel_learner.evaluation import evaluate
from uav_duel_learner.opponents import TeamPolicy, file_policy, pilot_policy
from uav_duel_learner.ratings import nash_average
from uav_duel_sim.core.params import ArenaParams
from uav_duel_sim.core.pilots import PILOTS as CORE_PILOTS

log = logging.getLogger("league")
HERE = Path(__file__).resolve().parent
PILOTS = tuple(CORE_PILOTS)


def find_players(results: Path, protocols: list[str]) -> dict[str, Path | None]:
    """Pilots (path None) and the policy file of every finished 3v3 run of the protocols, in a fixed order."""
    players: dict[str, Path | None] = {f"pilot:{p}": None for p in PILOTS}
    for proto, algo, seed, pol in pl.finished_policies(results, protocols, HERE / "protocols"):
        players[f"{proto}/{algo}/seed{seed}"] = pol
    return players


def as_red(path: Path | None, name: str, params: ArenaParams) -> TeamPolicy:
    return pilot_policy(name.removeprefix("pilot:"), params) if path is None else file_policy(path)


def as_blue(path: Path | None, name: str, params: ArenaParams) -> TeamPolicy:
    if path is None:
        return pilot_policy(name.removeprefix("pilot:"), params)
    return file_policy(path, mirrored=True, params=params)


def play(players: dict[str, Path | None], episodes: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Every ordered pair: (score, games) matrices, score[i, j] = points of i against j over both sides."""
    from tqdm import tqdm

    params = ArenaParams()
    names = list(players)
    red = {n: as_red(players[n], n, params) for n in names}
    blue = {n: as_blue(players[n], n, params) for n in names}
    k = len(names)
    score, games = np.zeros((k, k)), np.zeros((k, k))
    pairs = list(itertools.permutations(range(k), 2))
    for i, j in tqdm(pairs, desc="league", unit="pairing"):
        r = evaluate(red[names[i]], blue[names[j]], episodes, seed, params=params, n_envs=min(episodes, 100))
        pts = episodes * (r["win_rate"] + 0.5 * r["draw_rate"])
        score[i, j] += pts
        score[j, i] += episodes - pts
        games[i, j] += episodes
        games[j, i] += episodes
    return score, games


def group_of(name: str) -> str:
    """`budget/cm-maddpg/seed3` -> `budget/cm-maddpg`; a pilot is its own group."""
    return name if name.startswith("pilot:") else name.rsplit("/", 1)[0]


def table(names: list[str], elo: np.ndarray, score: np.ndarray, games: np.ndarray, nash: np.ndarray) -> str:
    idx = {n: i for i, n in enumerate(names)}
    pilots = [f"pilot:{p}" for p in PILOTS]

    groups: dict[str, list[int]] = {}
    for i, n in enumerate(names):
        groups.setdefault(group_of(n), []).append(i)
    head = (
        "| player | players | Elo: mean ± 95% interval over seeds (min-max) | Nash average (min) | mean score vs all | "
        + " | ".join(f"score vs {p.removeprefix('pilot:')}" for p in pilots)
    )
    lines = [head + " |", "|---" * (5 + len(pilots)) + "|"]
    for g, members in sorted(groups.items(), key=lambda kv: -np.mean(elo[kv[1]])):
        e = elo[members]
        rng = f" ({e.min():.0f}-{e.max():.0f})" if len(members) > 1 else ""
        mean = pl.fmt_ci(*pl.mean_ci(e.tolist())[:2], digits=0)
        others = [
            score[i, j] / games[i, j] for i in members for j in range(len(names)) if j != i and games[i, j]
        ]
        cells = []
        for p in pilots:
            vals = [score[i, idx[p]] / games[i, idx[p]] for i in members if i != idx[p]]
            cells.append(f"{np.mean(vals):.2f}" if vals else "-")
        lines.append(
            f"| {g} | {len(members)} | {mean}{rng} | {np.mean(nash[members]):+.3f} ({nash[members].min():+.3f}) | "
            f"{np.mean(others):.2f} | " + " | ".join(cells) + " |"
        )
    return "\n".join(lines)


def figure(names: list[str], elo: np.ndarray, path: Path) -> Path:
    plt = headless_pyplot()
    order = np.argsort(elo)
    fig, ax = plt.subplots(figsize=(7, max(3.0, 0.18 * len(names))))
    colors = []
    for i in order:
        algo = names[i].split("/")[1] if "/" in names[i] else ""
        colors.append(COLORS.get(algo, "black"))
    ax.barh(range(len(order)), elo[order], color=colors)
    ax.set_yticks(range(len(order)), [names[i] for i in order], fontsize=6)
    ax.set_xlabel("Elo (Bradley-Terry fit, random pilot = 1000)")
    ax.set_xlim(min(elo.min() - 50, 900), elo.max() + 50)
    ax.set_title("League: trained red teams and fixed pilots, both sides")
    from matplotlib.patches import Patch

    handles = [Patch(color=c, label=a) for a, c in COLORS.items()] + [Patch(color="black", label="pilot")]
    ax.legend(handles=handles, loc="lower right", fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return compact_png(path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--results", default=str(HERE / "results"))
    ap.add_argument(
        "--protocols",
        default="budget,dense,faithful,vs_scripted,selfplay_g1,selfplay_g2,selfplay_g3,paper_3m,mappo_fight,hunt",
        help="comma-separated protocol names (experiments/protocols/NAME.yaml) or .yaml paths",
    )
    ap.add_argument("--episodes", type=int, default=300, help="games per ordered pairing")
    ap.add_argument("--seed", type=int, default=4242, help="evaluation seed (not a training seed)")
    ap.add_argument("--doc", default=str(ROOT / "docs" / "RESULTS.md"))
    ap.add_argument("--figure", default=str(ROOT / "docs" / "results" / "league_elo.png"))
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")
    if args.episodes < 1:
        ap.error("--episodes must be >= 1")
    results = Path(args.results)
    players = find_players(results, [p for p in args.protocols.split(",") if p])
    names = list(players)
    log.info("%d players: %d pilots, %d trained red teams", len(names), len(PILOTS), len(names) - len(PILOTS))
    t0 = time.time()
    score, games = play(players, args.episodes, args.seed)
    elo = pl.elo_ratings(score, games, anchor=names.index("pilot:random"))
    nash, mix, gap = nash_average(score, games)
    wall = time.time() - t0
    out = {"players": names, "episodes_per_pairing": args.episodes, "seed": args.seed,
           "score": score.tolist(), "games": games.tolist(), "elo": elo.round(1).tolist(),
           "nash_average": nash.round(4).tolist(), "nash_mixture": mix.round(4).tolist(),
           "nash_exploitability": round(gap, 5), "wall_s": round(wall, 1)}  # fmt: skip
    out_path = results / "league" / "league.json"
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_text(json.dumps(out, indent=1) + "\n")
    fig = figure(names, elo, Path(args.figure))
    support = ", ".join(f"{names[i]} {mix[i]:.2f}" for i in np.argsort(-mix) if mix[i] >= 0.01)
    body = (
        table(names, elo, score, games, nash)
        + (f"\n\nNash mixture of the league (mass >= 0.01; exploitability {gap:.4f}): {support}.")
        + (
            f"\n\n_Generated by `python experiments/league.py --protocols {args.protocols} --episodes "
            f"{args.episodes}` at commit {git_commit()}: {len(names)} players, {len(names) * (len(names) - 1)} "
            f"ordered pairings x {args.episodes} games, {wall / 60:.1f} min; figure {fig.name}._"
        )
    )
    doc_path = Path(args.doc)
    doc = doc_path.read_text() if doc_path.exists() else "# Results\n"
    doc_path.write_text(replace_block(doc, "league:table", body))
    for i in np.argsort(-elo):
        log.info("%7.0f  %+.3f  %s", elo[i], nash[i], names[i])
    log.info("wrote %s, %s and the league block of %s in %.0f s", out_path, fig, doc_path, wall)
    return 0


if __name__ == "__main__":
    sys.exit(main())
