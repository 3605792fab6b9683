"""Figures and tables of docs/RESULTS.md from the logged runs (episodes.csv, done.json, eval.json).

    python experiments/report.py [--protocol experiments/protocols/budget.yaml] [--results experiments/results]
        [--figures docs/results] [--doc docs/RESULTS.md] [--final-fraction 0.1667]

Figures (PNG, kept small): `<protocol>_fig1_panels.png` (the paper's Figure 1: per-episode red wins, faint,
and the 200-episode moving average, one panel per algorithm, one line per seed), `<protocol>_fig1_overlay.png`
(the four algorithms' moving averages, mean over seeds with a min-max band), `<protocol>_rewards_<algo>.png`
(Figures 6-9: per-UAV returns, 200-episode moving average, mean over seeds; drawn by
uav_duel_sim.bag.analysis.plot_uav_rewards).

Tables (Markdown) replace the blocks between `<!-- BEGIN <protocol>:<name> -->` and `<!-- END ... -->`
in the doc, so the prose around them stays; a block that is missing is appended at the end.
Partial runs (a session that ended mid-protocol) are included and the tables say how many episodes and
seeds each number rests on.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import paperlib as pl

log = logging.getLogger("report")
HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
THRESHOLDS = (0.7, 0.9, 0.95)
COLORS = {
    "maddpg": "tab:gray",
    "critic-maddpg": "tab:blue",
    "meta-maddpg": "tab:green",
    "cm-maddpg": "tab:red",
}


# --- data ----------------------------------------------------------------------------------------------
def load_runs(protocol: pl.Protocol, results: Path) -> dict[str, dict[int, dict[str, Any]]]:
    """algo -> seed -> {"data": columns, "done": done.json or None} for every run that logged episodes."""
    out: dict[str, dict[int, dict[str, Any]]] = {}
    for algo in protocol.algorithms:
        for seed in protocol.seeds:
            rdir = pl.run_dir(results, protocol.name, algo, seed)
            csv_path = pl.episodes_path(rdir)
            if csv_path is None:
                continue
            data = pl.read_episodes(csv_path)
            if not data:
                continue
            done_path = rdir / pl.DONE_FILE
            done = json.loads(done_path.read_text()) if done_path.is_file() else None
            out.setdefault(algo, {})[seed] = {"data": data, "done": done}
    return out


def summarize_run(data: dict[str, np.ndarray], fraction: float, window: int = 200) -> dict[str, Any]:
    """The Table 4 numbers of one run."""
    wins = data["win"]
    return {
        "episodes": int(wins.size),
        "final_win": pl.final_mean(wins, fraction),
        "final_red_return": pl.final_mean(data["red_return"], fraction),
        "final_blue_return": pl.final_mean(data["blue_return"], fraction),
        "all_red_return": float(np.mean(data["red_return"])),
        "conv": {t: pl.convergence_episode(wins, t, window) for t in THRESHOLDS},
        "updates": int(data["updates"][-1]),
        "wall_s": float(data["wall_time_s"][-1]),
    }


# --- figures -------------------------------------------------------------------------------------------
def headless_pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def fig1_panels(runs: dict, path: Path, title: str, window: int = 200) -> Path:
    """One panel per algorithm: raw wins of every seed (faint dots) and each seed's moving average."""
    plt = headless_pyplot()
    algos = list(runs)
    ncol = 2 if len(algos) > 1 else 1
    nrow = math.ceil(len(algos) / ncol)
    fig, axes = plt.subplots(
        nrow, ncol, figsize=(9, 3.0 * nrow), dpi=80, sharex=True, sharey=True, squeeze=False
    )
    for ax, algo in zip(axes.flat, algos, strict=False):
        for k, (seed, run) in enumerate(sorted(runs[algo].items())):
            w = run["data"]["win"]
            x = np.arange(1, w.size + 1)
            if k == 0:  # the raw 0/1 series of one seed, as the paper's faint line (more would be a blur)
                ax.plot(x, w, color="tab:blue", alpha=0.15, linewidth=0.3, label=f"seed {seed} per episode")
            ax.plot(x, pl.moving_average(w, window), color=plt.get_cmap("autumn")(0.3 * k), linewidth=1.2,
                    label=f"seed {seed} {window}-ep. MA")  # fmt: skip
        ax.set_title(algo.upper().replace("-MADDPG", "-MADDPG"), fontsize=10)
        ax.set_ylim(-0.05, 1.08)
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize=6)
    for ax in axes.flat[len(algos) :]:
        ax.axis("off")
    for ax in axes[-1]:
        ax.set_xlabel("episode")
    for ax in axes[:, 0]:
        ax.set_ylabel("red win rate")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def fig1_overlay(
    runs: dict, path: Path, title: str, window: int = 200, baselines: dict | None = None
) -> Path:
    """The algorithms' moving-average win rates: mean over seeds, band = min..max over seeds."""
    plt = headless_pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.2), dpi=80)
    for algo, seeds in runs.items():
        curves = [pl.moving_average(r["data"]["win"], window) for r in seeds.values()]
        mean, lo, hi = pl.band_over_seeds(curves)
        x = np.arange(1, mean.size + 1)
        c = COLORS.get(algo)
        ax.fill_between(x, lo, hi, color=c, alpha=0.2, linewidth=0)
        ax.plot(x, mean, color=c, linewidth=1.6, label=f"{algo} ({len(curves)} seeds)")
    for name, res in (baselines or {}).items():
        ax.axhline(res["win_rate"], color="k", linestyle=":", linewidth=0.9)
        ax.text(1, res["win_rate"] + 0.01, f"{name} red vs random blue", fontsize=7)
    ax.set_xlabel("episode")
    ax.set_ylabel(f"red win rate ({window}-episode moving average)")
    ax.set_ylim(0.0, 1.05)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def fig_rewards(seeds: dict, path: Path, title: str, window: int = 200) -> Path:
    """Figures 6-9 through the bag analysis' plot_uav_rewards, on the per-episode mean over seeds."""
    from uav_duel_sim.bag.analysis import plot_uav_rewards

    datas = [r["data"] for r in seeds.values()]
    n = min(d["win"].size for d in datas)
    cols = [k for k in datas[0] if k.startswith("return_")]
    mean = {k: np.mean([d[k][:n] for d in datas], axis=0) for k in cols}
    rows = [{k: float(mean[k][i]) for k in cols} for i in range(n)]
    return plot_uav_rewards(rows, path, window=window, title=title)


def compact_png(path: Path, colors: int = 96) -> Path:
    """Re-save a PNG with an adaptive palette (3-4x smaller; the figures are committed, ~100 KB each)."""
    from PIL import Image  # matplotlib's own dependency

    with Image.open(path) as im:
        small = im.convert("RGB").quantize(colors=colors)
    small.save(path, optimize=True)
    return path


# --- tables --------------------------------------------------------------------------------------------
def conv_cell(values: list[int | None]) -> str:
    """'250 / 310 / n.r.' per seed, with how many seeds reached it."""
    txt = " / ".join("n.r." if v is None else str(v) for v in values)
    reached = sum(v is not None for v in values)
    return f"{txt} ({reached}/{len(values)})"


def _is_3v3(protocol: pl.Protocol) -> bool:
    """The paper's numbers are for 3v3 against the random blue team only."""
    arena = protocol.arena
    return (
        arena.get("n_red", 3) == 3
        and arena.get("n_blue", 3) == 3
        and protocol.train.get("opponent", "random") == "random"
    )


def table4(runs: dict, sums: dict, evals: dict, fraction: float, protocol: pl.Protocol) -> str:
    total = int(protocol.train.get("episodes", 0))
    is_3v3 = _is_3v3(protocol)
    done_eps = max((x["episodes"] for a in sums.values() for x in a.values()), default=total)
    lines = [
        f"Final = mean over the last {fraction:.3g} of each run's episodes (last {max(1, round(done_eps * fraction))} "
        f"of {done_eps}; the paper: last 5,000 of 30,000 = 1/6). Mean ± 95% t-interval over seeds. `greedy vs random`: the trained policy, argmax actions, "
        f"over {evals.get('episodes', '?')} fresh episodes (training win rates are at the exploration "
        f"temperature). Red team reward = the sum of the red UAVs' episode returns.",
        "",
        "| algorithm | seeds | episodes per seed | final win rate (training) | greedy vs random | "
        "red team reward (final) | red team reward (all episodes) | paper: win rate | paper: red reward |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for algo, seeds in runs.items():
        s = [sums[algo][k] for k in sorted(seeds)]
        eps = sorted({x["episodes"] for x in s})
        eps_txt = "/".join(str(e) for e in eps) + ("" if min(eps) >= total else f" of {total}")
        w = pl.mean_ci([x["final_win"] for x in s])
        rr = pl.mean_ci([x["final_red_return"] for x in s])
        ra = pl.mean_ci([x["all_red_return"] for x in s])
        g = [
            evals.get("trained", {}).get(f"{algo}/seed{k}", {}).get("random", {}).get("win_rate")
            for k in seeds
        ]
        g = [x for x in g if x is not None]
        gtxt = f"{pl.fmt_ci(*pl.mean_ci(g)[:2])} ({len(g)})" if g else "-"
        pw, pr = pl.PAPER_TABLE4.get(algo, (math.nan, math.nan))
        paper = f"{pw:.2f} | {pr:.2f}" if is_3v3 and not math.isnan(pw) else "- (not the paper's setting) | -"
        lines.append(
            f"| {algo} | {len(s)} | {eps_txt} | {pl.fmt_ci(w[0], w[1])} | {gtxt} | {pl.fmt_ci(rr[0], rr[1])} | "
            f"{pl.fmt_ci(ra[0], ra[1])} | {paper} |"
        )
    b = evals.get("baselines", {})
    for name in ("random", "idle", "scripted"):
        if name in b:
            r = b[name]
            lines.append(
                f"| *baseline: {name} red* | - | {r['episodes']} (eval) | {r['win_rate']:.3f} | "
                f"{r['win_rate']:.3f} | {r['red_return']:.2f} | - | - | - |"
            )
    if "idle" in b and b["idle"]["win_rate"] > 0.5:
        scripted = (
            f"; the scripted pursuit pilot wins {b['scripted']['win_rate']:.0%}" if "scripted" in b else ""
        )
        lines += ["", f"**A red team that never moves a control (idle) already wins {b['idle']['win_rate']:.0%} "
                  "of the games against the random blue team** (the winner is the team with the higher summed "
                  "return, and random blue loses return to the miss penalty of its random shots)"
                  f"{scripted}. A learned win rate against random is only worth what it adds over these."]  # fmt: skip
    return "\n".join(lines)


def conv_table(runs: dict, sums: dict, idle: float | None = None, is_3v3: bool = True) -> str:
    """Convergence episodes per seed; with the idle baseline's win rate, also when W200 first beats it."""
    extra = f" | W200 >= idle baseline ({idle:.3f})" if idle is not None else ""
    lines = [
        "Episode at which the trailing 200-episode win rate (training, exploration on) first reaches the "
        "threshold, per seed (n.r. = not reached within the run); full windows only (episode >= 200).",
        "",
        f"| algorithm | W200 >= 0.7 | W200 >= 0.9 | W200 >= 0.95{extra} | paper |",
        "|---|---|---|---|" + ("---|" if idle is not None else "") + "---|",
    ]
    paper = {"maddpg": "0.70 only after ~30,000", "critic-maddpg": "0.70 by 1,000",
             "meta-maddpg": "0.85 by 500", "cm-maddpg": "> 0.95 by 1,000"}  # fmt: skip
    for algo, seeds in runs.items():
        cells = [conv_cell([sums[algo][k]["conv"][t] for k in sorted(seeds)]) for t in THRESHOLDS]
        if idle is not None:
            cells.append(
                conv_cell([pl.convergence_episode(seeds[k]["data"]["win"], idle) for k in sorted(seeds)])
            )
        ref = paper.get(algo, "-") if is_3v3 else "- (not the paper's setting)"
        lines.append(f"| {algo} | {' | '.join(cells)} | {ref} |")
    return "\n".join(lines)


def opponents_table(runs: dict, evals: dict) -> str:
    tr = evals.get("trained", {})
    if not tr:
        return "_No evaluation yet: run experiments/evaluate_opponents.py._"
    blues = list(next(iter(tr.values())).keys())
    lines = [
        f"Greedy red policy vs each blue team, {evals.get('episodes', '?')} episodes per pair (evaluation seed "
        f"{evals.get('seed', '?')}); mean ± 95% t-interval over seeds (number of seeds in brackets). "
        "`frozen ... raw`: the frozen red-trained policy flies blue on blue's observation as is (the "
        "trainer's `--opponent policy:FILE` path; the observation is in absolute coordinates, so this is a "
        "side it never trained on); `mirrored`: the game turned by 180 degrees with the UAV slots reversed, "
        "so it flies blue exactly as it flew red (a policy against its own mirror wins ~0.5; see "
        "evaluate_opponents.py).",
        "",
        "| red algorithm | " + " | ".join(f"blue = {b}" for b in blues) + " |",
        "|---|" + "---|" * len(blues),
    ]
    for algo, seeds in runs.items():
        cells = []
        for b in blues:
            v = [tr[f"{algo}/seed{k}"][b]["win_rate"] for k in seeds if f"{algo}/seed{k}" in tr]
            cells.append(f"{pl.fmt_ci(*pl.mean_ci(v)[:2])} ({len(v)})" if v else "-")
        lines.append(f"| {algo} | " + " | ".join(cells) + " |")
    for name, res in evals.get("baselines_vs", {}).items():
        cells = [f"{res[b]['win_rate']:.3f}" if b in res else "-" for b in blues]
        lines.append(f"| *baseline: {name} red* | " + " | ".join(cells) + " |")
    b = evals.get("baselines", {})
    if b and not evals.get("baselines_vs"):
        lines += ["", "For scale: " + ", ".join(f"{k} red vs random blue wins {v['win_rate']:.3f}"
                                              for k, v in b.items()) + "."]  # fmt: skip
    return "\n".join(lines)


def runs_table(runs: dict, sums: dict) -> str:
    lines = ["| algorithm | seed | episodes | updates | training wall time (s) | final W200 | finished |",
             "|---|---|---|---|---|---|---|"]  # fmt: skip
    for algo, seeds in runs.items():
        for k, r in sorted(seeds.items()):
            s = sums[algo][k]
            fin = "yes" if r["done"] else "no (resumable)"
            lines.append(f"| {algo} | {k} | {s['episodes']} | {s['updates']} | {s['wall_s']:.0f} | "
                         f"{r['data']['win_rate_200'][-1]:.3f} | {fin} |")  # fmt: skip
    total = sum(s["wall_s"] for a in sums.values() for s in a.values())
    lines += ["", f"Sum of training wall time: {total:.0f} s ({total / 60:.1f} min), 2 shared CPU cores."]
    return "\n".join(lines)


def replace_block(doc: str, key: str, body: str) -> str:
    """Put `body` between the BEGIN/END markers of `key` (appending the block if absent)."""
    begin, end = f"<!-- BEGIN {key} -->", f"<!-- END {key} -->"
    block = f"{begin}\n{body.rstrip()}\n{end}"
    pat = re.compile(re.escape(begin) + r".*?" + re.escape(end), re.S)
    if pat.search(doc):
        return pat.sub(lambda _m: block, doc)
    return doc.rstrip() + "\n\n" + block + "\n"


def git_commit() -> str:
    try:
        r = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT,
                           timeout=5)  # fmt: skip
        return r.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--protocol", default=str(HERE / "protocols" / "budget.yaml"))
    ap.add_argument("--results", default=str(HERE / "results"))
    ap.add_argument("--figures", default=str(ROOT / "docs" / "results"))
    ap.add_argument("--doc", default=str(ROOT / "docs" / "RESULTS.md"))
    ap.add_argument("--final-fraction", type=float, default=1 / 6, help="last part of training for 'final'")
    ap.add_argument("--no-figures", action="store_true")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")
    protocol = pl.load_protocol(args.protocol)
    results = Path(args.results)
    runs = load_runs(protocol, results)
    if not runs:
        log.error("no runs of protocol %s under %s", protocol.name, results)
        return 1
    sums = {
        a: {k: summarize_run(r["data"], args.final_fraction) for k, r in s.items()} for a, s in runs.items()
    }
    eval_path = results / protocol.name / "eval.json"
    evals = json.loads(eval_path.read_text()) if eval_path.is_file() else {}
    name = protocol.name
    if not args.no_figures:
        figs = Path(args.figures)
        figs.mkdir(parents=True, exist_ok=True)
        fig1_panels(runs, figs / f"{name}_fig1_panels.png", f"Red win rate vs random blue (protocol {name})")
        fig1_overlay(runs, figs / f"{name}_fig1_overlay.png", f"200-episode win rate, mean and min-max over "
                     f"seeds - {name}", baselines=evals.get("baselines"))  # fmt: skip
        for algo, seeds in runs.items():
            fig_rewards(seeds, figs / f"{name}_rewards_{algo}.png",
                        f"{algo}: per-UAV return, mean of {len(seeds)} seeds ({name})")  # fmt: skip
        for png in figs.glob(f"{name}_*.png"):
            compact_png(png)
    ppath = Path(protocol.path).resolve() if protocol.path else None
    rel = ppath.relative_to(ROOT) if ppath and ppath.is_relative_to(ROOT) else ppath
    train_s = sum(x["wall_s"] for a in sums.values() for x in a.values())
    eval_s = evals.get("wall_s")
    stamp = (
        f"_Generated by `python experiments/report.py --protocol {rel}` at commit {git_commit()}; the "
        f"{sum(len(a) for a in sums.values())} runs took {train_s / 60:.0f} min of training (trainer clock)"
        + (f", the evaluation {eval_s / 60:.1f} min" if eval_s else "")
        + "._"
    )
    doc_path = Path(args.doc)
    doc = doc_path.read_text() if doc_path.exists() else "# Results\n"
    doc = replace_block(
        doc, f"{name}:table4", table4(runs, sums, evals, args.final_fraction, protocol) + "\n\n" + stamp
    )
    doc = replace_block(
        doc,
        f"{name}:convergence",
        conv_table(runs, sums, evals.get("baselines", {}).get("idle", {}).get("win_rate"), _is_3v3(protocol))
        + "\n\n"
        + stamp,
    )
    doc = replace_block(doc, f"{name}:opponents", opponents_table(runs, evals) + "\n\n" + stamp)
    doc = replace_block(doc, f"{name}:runs", runs_table(runs, sums) + "\n\n" + stamp)
    doc_path.parent.mkdir(parents=True, exist_ok=True)
    doc_path.write_text(doc)
    log.info("updated %s (%d algorithms, %d runs)", doc_path, len(runs), sum(len(s) for s in runs.values()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
