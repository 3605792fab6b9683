"""Tables, plots and Tacview export of episodes, from plain records: no bag, no ROS.

The experiments, the demo and `analyze` share these functions. Their inputs are plain data, so they work
on a bag (`analyze.episode_rows`, `analyze.trajectories`), a CSV written by `write_csv` (`read_csv`)
or anything an experiment computes itself:

* an episode row is a flat dict (one CSV line): ``index, arena, episode, steps, winner ("red" | "blue" |
  "draw"), red_win (1/0), red_return, blue_return`` and per UAV ``return_<name>, hits_<name>,
  misses_<name>, times_hit_<name>, defaulted_<name>``; `names_of(rows)` gives the UAVs in arena order;
* a `Trajectory` is one episode's positions (T, A, 2), yaws and times, with its shots and hits.

Plots (PNG, matplotlib's Agg backend): `plot_win_rate` (the paper's Figure 1: raw per-episode results
and the 200-episode moving average), `plot_uav_rewards` (Figures 6-9: per-UAV return curves, red vs
blue), `plot_trajectory` (one episode, shots and hits marked). `write_acmi` writes Tacview's ACMI 2.1 text.
"""

from __future__ import annotations

import csv
import datetime
import json
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "Shot",
    "Trajectory",
    "format_table",
    "moving_average",
    "names_of",
    "plot_trajectory",
    "plot_uav_rewards",
    "plot_win_rate",
    "read_csv",
    "summary",
    "write_acmi",
    "write_csv",
    "write_json",
]

WINNERS = ("red", "blue", "draw")  # EpisodeResult.WINNER_RED / WINNER_BLUE / DRAW
PER_UAV = ("return", "hits", "misses", "times_hit", "defaulted")
_INT_COLS = {"index", "episode", "steps", "red_win"}


# ---------------------------------------------------------------------- rows
def names_of(rows: Sequence[dict[str, Any]]) -> list[str]:
    """UAV names in arena order, from the ``return_<name>`` columns of the first row."""
    if not rows:
        return []
    return [k[len("return_") :] for k in rows[0] if k.startswith("return_")]


def write_csv(rows: Sequence[dict[str, Any]], path: str | os.PathLike[str]) -> None:
    if not rows:
        Path(path).write_text("")
        return
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def read_csv(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """Rows of a `write_csv` file with their types back (ints, floats, strings)."""
    rows: list[dict[str, Any]] = []
    with open(path, newline="") as fh:
        for i, raw in enumerate(csv.DictReader(fh)):
            row: dict[str, Any] = {}
            for k, v in raw.items():
                if k in ("arena", "winner"):
                    row[k] = v
                elif (
                    k in _INT_COLS
                    or k.split("_", 1)[0] in ("hits", "misses", "defaulted")
                    or k.startswith("times_hit_")
                ):
                    try:
                        row[k] = int(v)
                    except (TypeError, ValueError):
                        raise ValueError(
                            f"{path} line {i + 2}: column {k} = {v!r} is not an integer"
                        ) from None
                else:
                    try:
                        row[k] = float(v)
                    except (TypeError, ValueError):
                        raise ValueError(f"{path} line {i + 2}: column {k} = {v!r} is not a number") from None
            rows.append(row)
    return rows


def write_json(
    rows: Sequence[dict[str, Any]], path: str | os.PathLike[str], extra: dict[str, Any] | None = None
) -> None:
    Path(path).write_text(
        json.dumps({"summary": summary(rows), "episodes": list(rows), **(extra or {})}, indent=1)
    )


def summary(rows: Sequence[dict[str, Any]], window: int = 200) -> dict[str, Any]:
    """Win/draw/loss counts, the win rate overall and over the last `window` episodes, mean returns."""
    n = len(rows)
    wins = [int(r["red_win"]) for r in rows]
    out: dict[str, Any] = {
        "episodes": n,
        "red_wins": sum(wins),
        "blue_wins": sum(1 for r in rows if r["winner"] == "blue"),
        "draws": sum(1 for r in rows if r["winner"] == "draw"),
        "win_rate": sum(wins) / n if n else float("nan"),
        f"win_rate_last_{window}": float(np.mean(wins[-window:])) if n else float("nan"),
        "mean_red_return": float(np.mean([r["red_return"] for r in rows])) if n else float("nan"),
        "mean_blue_return": float(np.mean([r["blue_return"] for r in rows])) if n else float("nan"),
    }
    for name in names_of(rows):
        out[f"mean_return_{name}"] = float(np.mean([r[f"return_{name}"] for r in rows]))
        out[f"hits_{name}"] = int(sum(r[f"hits_{name}"] for r in rows))
        out[f"misses_{name}"] = int(sum(r[f"misses_{name}"] for r in rows))
    return out


def format_table(rows: Sequence[dict[str, Any]], limit: int = 0) -> str:
    """A fixed-width text table: episode, winner, team returns, then return/hits/misses per UAV."""
    names = names_of(rows)
    head = f"{'arena':<10} {'ep':>5} {'winner':<6} {'red':>8} {'blue':>8} " + " ".join(
        f"{n + ' R/h/m':>17}" for n in names
    )
    lines = [head, "-" * len(head)]
    shown = rows if limit <= 0 or len(rows) <= limit else [*rows[: limit // 2], None, *rows[-(limit // 2) :]]
    for r in shown:
        if r is None:
            lines.append(f"... {len(rows) - 2 * (limit // 2)} episodes ...")
            continue
        cells = " ".join(
            f"{r[f'return_{n}']:>8.2f}/{r[f'hits_{n}']:>3d}/{r[f'misses_{n}']:>4d}" for n in names
        )
        lines.append(
            f"{str(r['arena'])[-10:]:<10} {r['episode']:>5d} {r['winner']:<6} {r['red_return']:>8.2f} "
            f"{r['blue_return']:>8.2f} {cells}"
        )
    return "\n".join(lines)


def moving_average(x: Sequence[float] | np.ndarray, window: int = 200) -> np.ndarray:
    """Trailing mean over `window` values; the first window-1 points average what exists so far."""
    a = np.asarray(x, dtype=np.float64)
    if a.size == 0:
        return a
    c = np.cumsum(np.insert(a, 0, 0.0))
    idx = np.arange(1, a.size + 1)
    lo = np.maximum(0, idx - int(window))
    return (c[idx] - c[lo]) / (idx - lo)


# ---------------------------------------------------------------------- plots
def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")  # files only; never a display
    import matplotlib.pyplot as plt

    return plt


def plot_win_rate(
    rows: Sequence[dict[str, Any]],
    path: str | os.PathLike[str],
    window: int = 200,
    title: str = "Red win rate",
    label: str = "",
) -> Path:
    """The paper's Figure 1: per-episode red wins (faint) and their `window`-episode moving average."""
    plt = _pyplot()
    wins = np.array([float(r["red_win"]) for r in rows])
    x = np.arange(1, wins.size + 1)
    fig, ax = plt.subplots(figsize=(8, 4.5), dpi=110)
    ax.plot(x, wins, color="tab:blue", alpha=0.25, linewidth=0.6, label="per episode (1 = red win)")
    ax.plot(
        x,
        moving_average(wins, window),
        color="tab:orange",
        linewidth=2.0,
        label=f"{window}-episode moving average",
    )
    ax.set_xlabel("episode")
    ax.set_ylabel("win rate")
    ax.set_ylim(-0.05, 1.05)
    ax.set_title(f"{title}{' - ' + label if label else ''}")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def _team_colors(names: Sequence[str]) -> list[Any]:
    plt = _pyplot()
    reds = [n for n in names if n.startswith("adv")]
    blues = [n for n in names if not n.startswith("adv")]
    out = []
    for n in names:
        team = reds if n in reds else blues
        cmap = plt.get_cmap("Reds" if n in reds else "Blues")
        out.append(cmap(0.5 + 0.45 * (team.index(n) / max(1, len(team) - 1))))
    return out


def plot_uav_rewards(
    rows: Sequence[dict[str, Any]],
    path: str | os.PathLike[str],
    window: int = 200,
    title: str = "Per-UAV return",
) -> Path:
    """The paper's Figures 6-9: each UAV's episode return, `window`-episode moving average, red vs blue."""
    plt = _pyplot()
    names = names_of(rows)
    x = np.arange(1, len(rows) + 1)
    fig, ax = plt.subplots(figsize=(8, 4.5), dpi=110)
    for name, color in zip(names, _team_colors(names), strict=True):
        y = np.array([float(r[f"return_{name}"]) for r in rows])
        ax.plot(x, y, color=color, alpha=0.12, linewidth=0.5)
        ax.plot(
            x, moving_average(y, window), color=color, linewidth=1.8,
            linestyle="-" if name.startswith("adv") else "--", label=name,
        )  # fmt: skip
    ax.set_xlabel("episode")
    ax.set_ylabel(f"episode return ({window}-episode moving average)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(ncol=2, fontsize="small")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


@dataclass
class Shot:
    """A FIRE at `step` by UAV `shooter` (arena index): a shot (ready) that hit `victim`, missed, or a
    FIRE while cooling (no shot)."""

    step: int
    shooter: int
    kind: str  # "hit" | "miss" | "cooling"
    victim: int = -1


@dataclass
class Trajectory:
    """One episode: states at steps[k] (positions after k steps), the UAVs, their shots."""

    arena: str
    episode: int
    names: list[str]
    teams: list[int]  # 0 red, 1 blue
    steps: np.ndarray  # (T,)
    times: np.ndarray  # (T,) s of sim time from the episode's first state
    pos: np.ndarray  # (T, A, 2)
    yaw: np.ndarray  # (T, A)
    shots: list[Shot] = field(default_factory=list)
    half_size: float = 1.0


def plot_trajectory(traj: Trajectory, path: str | os.PathLike[str], title: str = "") -> Path:
    """Paths of every UAV in the arena square; o start, ^ end, x missed shot, * hit (line to the victim)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 6.5), dpi=110)
    s = traj.half_size
    ax.plot([-s, s, s, -s, -s], [-s, -s, s, s, -s], color="0.3", linewidth=1)
    colors = _team_colors(traj.names)
    step_index = {int(st): k for k, st in enumerate(traj.steps)}
    for i, (name, color) in enumerate(zip(traj.names, colors, strict=True)):
        p = traj.pos[:, i]
        ax.plot(p[:, 0], p[:, 1], color=color, linewidth=1.4, label=name)
        ax.plot(p[0, 0], p[0, 1], "o", color=color, markersize=6)
        ax.plot(
            p[-1, 0], p[-1, 1], marker=(3, 0, math.degrees(traj.yaw[-1, i]) - 90), color=color, markersize=9
        )
    labelled: set[str] = set()
    for sh in traj.shots:
        k = step_index.get(sh.step + 1, step_index.get(sh.step))
        if k is None:
            continue
        x, y = traj.pos[k, sh.shooter]
        if sh.kind == "hit":
            lab = None if "hit" in labelled else "hit"
            ax.plot(x, y, "*", color="gold", markeredgecolor="k", markersize=13, zorder=5, label=lab)
            if sh.victim >= 0:
                vx, vy = traj.pos[k, sh.victim]
                ax.plot([x, vx], [y, vy], color="k", linewidth=0.8, linestyle=":")
                ax.plot(vx, vy, "X", color="k", markersize=8, zorder=5)
        elif sh.kind == "miss":
            lab = None if "miss" in labelled else "missed shot"
            ax.plot(x, y, "x", color="0.35", markersize=6, zorder=4, label=lab)
        labelled.add(sh.kind)
    ax.set_xlim(-1.05 * s, 1.05 * s)
    ax.set_ylim(-1.05 * s, 1.05 * s)
    ax.set_aspect("equal")
    ax.set_title(title or f"episode {traj.episode} ({traj.arena})")
    ax.legend(fontsize="small", loc="upper right", ncol=2)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


# ---------------------------------------------------------------------- Tacview ACMI
_EARTH_M_PER_DEG = 111_320.0


def write_acmi(
    trajs: Iterable[Trajectory],
    path: str | os.PathLike[str],
    scale_m: float = 1000.0,
    ref_lat: float = 0.0,
    ref_lon: float = 0.0,
    altitude_m: float = 1000.0,
    reference_time: str = "2026-01-01T00:00:00Z",
    gap_s: float = 2.0,
) -> Path:
    """Tacview ACMI 2.1 text: the episodes one after another on one time line.

    The arena square maps onto a small lat/lon box around (ref_lat, ref_lon): x (east) and y (north)
    in arena lengths times `scale_m` metres, at a constant `altitude_m` (the game is 2-D). Yaw (math
    convention, counter-clockwise from east) becomes a compass heading. Shots and hits are Tacview
    "Message" events on the shooter.
    """
    datetime.datetime.fromisoformat(reference_time.replace("Z", "+00:00"))  # validates the format
    m_per_deg_lon = _EARTH_M_PER_DEG * math.cos(math.radians(ref_lat))
    lines = [
        "FileType=text/acmi/tacview",
        "FileVersion=2.1",
        f"0,ReferenceTime={reference_time}",
        f"0,ReferenceLongitude={ref_lon:.6f}",
        f"0,ReferenceLatitude={ref_lat:.6f}",
        "0,DataSource=uav-duel",
        f"0,Title=uav-duel episodes (1 arena length = {scale_m:g} m)",
    ]
    frames: dict[float, list[str]] = {}
    offset = 0.0
    for n, tr in enumerate(trajs):
        ids = [f"{(n + 1) * 0x100 + i + 1:x}" for i in range(len(tr.names))]
        step_index = {int(st): k for k, st in enumerate(tr.steps)}
        for k in range(len(tr.steps)):
            t = round(offset + float(tr.times[k]), 3)
            out = frames.setdefault(t, [])
            for i, oid in enumerate(ids):
                lon = tr.pos[k, i, 0] * scale_m / m_per_deg_lon
                lat = tr.pos[k, i, 1] * scale_m / _EARTH_M_PER_DEG
                heading = (90.0 - math.degrees(tr.yaw[k, i])) % 360.0
                line = f"{oid},T={lon:.7f}|{lat:.7f}|{altitude_m:.1f}|0|0|{heading:.1f}"
                if k == 0:
                    red = tr.teams[i] == 0
                    line += (
                        f",Type=Air+FixedWing,Name=UAV,Pilot={tr.names[i]},CallSign={tr.names[i]}"
                        f",Group=episode {tr.episode},Color={'Red' if red else 'Blue'},Coalition={'Red' if red else 'Blue'}"
                    )
                out.append(line)
        for sh in tr.shots:
            k = step_index.get(sh.step + 1)
            if k is None or sh.kind == "cooling":
                continue
            t = round(offset + float(tr.times[k]), 3)
            text = f"hits {tr.names[sh.victim]}" if sh.kind == "hit" and sh.victim >= 0 else sh.kind
            frames.setdefault(t, []).append(
                f"0,Event=Message|{ids[sh.shooter]}|{tr.names[sh.shooter]} {text}"
            )
        end = round(offset + float(tr.times[-1]) + gap_s / 2, 3)
        frames.setdefault(end, []).extend(f"-{oid}" for oid in ids)
        offset = end + gap_s / 2
    for t in sorted(frames):
        lines.append(f"#{t:g}")
        lines.extend(frames[t])
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")
    return Path(path)
