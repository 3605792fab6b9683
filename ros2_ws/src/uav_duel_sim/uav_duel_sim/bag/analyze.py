"""`ros2 run uav_duel_sim analyze BAG`: the episodes of a bag as a table, CSV/JSON, plots and Tacview ACMI.

    python -m uav_duel_sim.bag.analyze BAG [--out DIR] [--episodes 1,5] [--window 200] [--acmi FILE]

Prints the per-episode table (winner, team returns, per-UAV return/hits/misses) and writes into DIR
(default BAG/analysis): episodes.csv, episodes.json (with a summary), win_rate.png (the paper's
Figure 1), uav_rewards.png (Figures 6-9) and trajectory_<arena>_ep<N>.png for the chosen episodes
(default: the first and the last), with shots and hits marked. ``--acmi FILE`` writes those episodes
for Tacview (see `analysis.write_acmi` and docs/recording.md for the map projection).

The rows come from the EpisodeResult messages, the trajectories from the ArenaState messages and the
applied actions (TransitionBatch, else UavAction). Only the chosen episodes' states are decoded: each
episode is read through the chunk index between the previous and its own EpisodeResult.

Bags of a batched arena node (n_envs = N > 1) hold rounds of N episodes: each EpisodeResultBatch gives N
rows (one per arena, its own episode id), and an episode's trajectory is its arena's rows of the
ArenaStateBatch messages; its shots are the core's (`BatchArena` stepped from the recorded step-0 state on
the recorded actions, as `resim` does), because the batched state carries no hit counters.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from uav_duel_msgs.msg import ArenaState, EpisodeResult, EpisodeResultBatch, TransitionBatch, UavAction
from uav_duel_sim import cdr, convert, ros_topics
from uav_duel_sim.core.arena import BatchArena
from uav_duel_sim.core.params import Action, ArenaParams

from . import analysis
from .analysis import Shot, Trajectory
from .mcap_bag import BagError, bag_topics, iter_raw_messages
from .resim import bag_arena_params, load_rounds, round_actions, round_params

__all__ = [
    "Analysis",
    "analyze_bag",
    "episode_rows",
    "main",
    "shots_from_actions",
    "trajectories",
    "write_report",
]

log = logging.getLogger(__name__)


def _topics_of(bag: Path, suffix: str, type_name: str) -> dict[str, str]:
    """{topic: arena namespace} of the bag's `suffix` topics of `type_name`."""
    out = {}
    for name, info in bag_topics(bag).items():
        ns = ros_topics.topic_namespace(name, suffix)
        if ns is not None and info.type_name == type_name:
            out[name] = ns
    return out


def episode_rows(bag: str | Path) -> tuple[list[dict[str, Any]], list[int]]:
    """One row per episode in recorded order (see `analysis` for the columns), and their log times.

    An EpisodeResult is one row; an EpisodeResultBatch (a batched arena node) one row per arena.
    """
    bag = Path(bag)
    topics = _topics_of(bag, ros_topics.EPISODE_RESULT_TOPIC, "uav_duel_msgs/msg/EpisodeResult")
    batched = _topics_of(bag, ros_topics.EPISODE_RESULT_BATCH_TOPIC, "uav_duel_msgs/msg/EpisodeResultBatch")
    rows: list[dict[str, Any]] = []
    times: list[int] = []
    for m in iter_raw_messages(bag, topics=[*topics, *batched]):
        if m.topic in batched:
            b = cdr.deserialize_or_none(m.data, EpisodeResultBatch)
            if b is None:
                log.warning("%s: an EpisodeResultBatch that is not valid CDR: skipped", m.topic)
                continue
            res = convert.episode_results_from_msg(b)  # validated (MessageError)
            for k, ep in enumerate(res.episodes().tolist()):
                rows.append(
                    _row(len(rows), batched[m.topic], ep, res.steps, int(res.winner[k]), res.red_return[k],
                         res.blue_return[k], res.names, res.returns[k], res.hits[k], res.misses[k],
                         res.times_hit[k], res.defaulted_actions[k])
                )  # fmt: skip
                times.append(m.log_time)
            continue
        r = cdr.deserialize_or_none(m.data, EpisodeResult)
        if r is None:  # a rogue's garbage recorded from the wire: not an episode
            log.warning("%s: an EpisodeResult that is not valid CDR: skipped", m.topic)
            continue
        convert.episode_outcome_from_msg(r)  # validates sizes and the winner (MessageError)
        rows.append(
            _row(len(rows), topics[m.topic], r.episode, r.steps, r.winner, r.red_return, r.blue_return,
                 r.names, r.returns, r.hits, r.misses, r.times_hit, r.defaulted_actions)
        )  # fmt: skip
        times.append(m.log_time)
    return rows, times


def _row(
    index: int,
    arena: str,
    episode: int,
    steps: int,
    winner: int,
    red_return: float,
    blue_return: float,
    names: Sequence[str],
    *per_uav: Sequence[Any],
) -> dict[str, Any]:
    """One episode row: `per_uav` are the returns, hits, misses, times hit and defaults in names' order."""
    row: dict[str, Any] = {
        "index": index,
        "arena": arena,
        "episode": int(episode),
        "steps": int(steps),
        "winner": analysis.WINNERS[winner],
        "red_win": int(winner == EpisodeResult.WINNER_RED),
        "red_return": float(red_return),
        "blue_return": float(blue_return),
    }
    returns, hits, misses, times_hit, defaulted = per_uav
    for i, name in enumerate(names):
        row[f"return_{name}"] = float(returns[i])
        row[f"hits_{name}"] = int(hits[i])
        row[f"misses_{name}"] = int(misses[i])
        row[f"times_hit_{name}"] = int(times_hit[i])
        row[f"defaulted_{name}"] = int(defaulted[i])
    return row


def shots_from_actions(states: list[ArenaState], actions: dict[int, np.ndarray]) -> list[Shot]:
    """Shots from the applied FIRE actions: ready -> a shot, hit if the shooter's hit counter rose."""
    by_step = {int(s.step): s for s in states}
    out = []
    for step, act in sorted(actions.items()):
        before, after = by_step.get(step), by_step.get(step + 1)
        if before is None or after is None:
            continue
        for i, a in enumerate(act):
            if int(a) != Action.FIRE:
                continue
            if before.uavs[i].cooldown > 0:
                out.append(Shot(step, i, "cooling"))
            elif after.uavs[i].hits > before.uavs[i].hits:
                team = before.uavs[i].team
                victims = [
                    j
                    for j, u in enumerate(after.uavs)
                    if u.team != team and u.times_hit > before.uavs[j].times_hit
                ]
                out.append(Shot(step, i, "hit", victims[0] if victims else -1))
            else:
                out.append(Shot(step, i, "miss"))
    return out


def trajectories(
    bag: str | Path,
    wanted: Iterable[tuple[str, int]],
    result_times: dict[tuple[str, int], tuple[int | None, int | None]] | None = None,
    half_size: float = 1.0,
) -> list[Trajectory]:
    """Trajectories of the (arena, episode) pairs; `result_times` bounds each episode's log-time window."""
    bag = Path(bag)
    wanted = list(wanted)
    batched = set(
        _topics_of(bag, ros_topics.ARENA_STATE_BATCH_TOPIC, "uav_duel_msgs/msg/ArenaStateBatch").values()
    )
    stored = bag_arena_params(bag) if batched else {}
    states_t = _topics_of(bag, ros_topics.ARENA_STATE_TOPIC, "uav_duel_msgs/msg/ArenaState")
    trans_t = _topics_of(bag, ros_topics.TRANSITIONS_TOPIC, "uav_duel_msgs/msg/TransitionBatch")
    act_t = _topics_of(bag, ros_topics.ACTIONS_TOPIC, "uav_duel_msgs/msg/UavAction")
    out = []
    for arena, ep in wanted:
        lo, hi = (result_times or {}).get((arena, ep), (None, None))
        if arena in batched:
            params = stored.get(arena) or stored.get("*")
            tr = _batched_trajectory(bag, arena, ep, lo, hi, half_size, params)
            if tr is not None:
                out.append(tr)
                continue
        states: dict[int, ArenaState] = {}
        actions: dict[int, np.ndarray] = {}
        uav_actions: dict[int, dict[str, int]] = {}
        topics = [t for t, ns in {**states_t, **trans_t, **act_t}.items() if ns == arena]
        for m in iter_raw_messages(
            bag, topics=topics, start_time=lo, end_time=None if hi is None else hi + 1
        ):
            if m.topic in states_t:
                s = cdr.deserialize_or_none(m.data, ArenaState)
                if s is not None and s.episode == ep:
                    states[int(s.step)] = s
            elif m.topic in trans_t:
                b = cdr.deserialize_or_none(m.data, TransitionBatch)
                if b is not None and b.episode == ep:
                    t = convert.transitions_from_msg(b)
                    for k in range(t.n_steps):
                        actions[t.first_step + k] = t.actions[k]
            else:
                a = cdr.deserialize_or_none(m.data, UavAction)  # undecodable bytes (a rogue's): skipped
                if a is not None and a.episode == ep:
                    uav_actions.setdefault(int(a.step), {})[a.name] = int(a.action)
        if not states:
            log.warning("no ArenaState recorded for arena %s episode %d: no trajectory", arena, ep)
            continue
        seq = [states[k] for k in sorted(states)]
        names = [u.name for u in seq[0].uavs]
        if not actions:
            actions = {
                st: np.array([given.get(n, int(Action.HOLD)) for n in names])
                for st, given in uav_actions.items()
            }
        t0 = seq[0].header.stamp.sec + seq[0].header.stamp.nanosec * 1e-9
        out.append(
            Trajectory(
                arena=arena,
                episode=ep,
                names=names,
                teams=[int(u.team) for u in seq[0].uavs],
                steps=np.array([s.step for s in seq]),
                times=np.array([s.header.stamp.sec + s.header.stamp.nanosec * 1e-9 - t0 for s in seq]),
                pos=np.array([[(u.pose.x, u.pose.y) for u in s.uavs] for s in seq]),
                yaw=np.array([[u.pose.theta for u in s.uavs] for s in seq]),
                shots=shots_from_actions(seq, actions),
                half_size=half_size,
            )
        )
    return out


def _batched_trajectory(
    bag: Path,
    arena: str,
    ep: int,
    lo: int | None,
    hi: int | None,
    half_size: float,
    params: ArenaParams | None,
) -> Trajectory | None:
    """Episode `ep` of a batched arena node: its arena's rows of the state batches; shots from the core
    stepped on the recorded actions from the recorded step-0 state (None: its round is not in the bag)."""
    rounds = load_rounds(bag, [arena], lo, None if hi is None else hi + 1)
    for rec in rounds.values():
        first = rec.states.get(0)
        if first is None or ep not in first.episodes():
            continue
        k = int(np.flatnonzero(first.episodes() == ep)[0])
        env = first.env_ids[k : k + 1]
        p = round_params(first, params)
        core = BatchArena(p, n_envs=1)
        s0 = first.state[k : k + 1]
        core.set_state(
            pos=s0[..., :2], yaw=s0[..., 2], speed=s0[..., 3], cooldown=first.cooldown[k : k + 1], t=0
        )
        shots: list[Shot] = []
        for step in range(p.t_max):
            actions = round_actions(rec, step, env)
            if actions is None:
                break
            info = core.step(actions).info
            for i in np.flatnonzero(info["fired"][0]):
                if info["cooldown_fire"][0, i]:
                    shots.append(Shot(step, int(i), "cooling"))
                elif info["hits"][0, i]:
                    shots.append(Shot(step, int(i), "hit", int(info["target"][0, i])))
                else:
                    shots.append(Shot(step, int(i), "miss"))
        steps = sorted(s for s, b in rec.states.items() if (b.env_ids == env[0]).any())
        rows = [int(np.flatnonzero(rec.states[s].env_ids == env[0])[0]) for s in steps]
        state = np.stack([rec.states[s].state[r] for s, r in zip(steps, rows, strict=True)])
        return Trajectory(
            arena=arena,
            episode=ep,
            names=list(first.names),
            teams=[0] * first.n_red + [1] * (len(first.names) - first.n_red),
            steps=np.asarray(steps),
            times=np.asarray(steps, dtype=np.float64) * p.dt,
            pos=state[..., :2],
            yaw=state[..., 2],
            shots=shots,
            half_size=half_size,
        )
    return None


def _chosen(rows: list[dict[str, Any]], spec: str | None) -> list[tuple[str, int]]:
    if not rows:
        return []
    if not spec:
        picks = [rows[0], rows[-1]] if len(rows) > 1 else [rows[0]]
        return [(r["arena"], r["episode"]) for r in picks]
    try:
        numbers = [int(x) for x in spec.split(",") if x.strip()]
    except ValueError:
        raise ValueError(f"--episodes {spec!r}: expected comma-separated integers") from None
    chosen = [(r["arena"], r["episode"]) for r in rows if r["episode"] in numbers]
    missing = sorted(set(numbers) - {e for _, e in chosen})
    if missing:
        raise ValueError(f"--episodes: no EpisodeResult for episode(s) {missing} in the bag")
    return chosen


@dataclass
class Analysis:
    """What `analyze_bag` found and wrote."""

    rows: list[dict[str, Any]]  # one per episode (analysis.format_table's rows)
    summary: dict[str, Any]  # analysis.summary over the rows
    written: list[Path]  # the files written, in order


def analyze_bag(
    bag: str | Path,
    out: str | Path | None = None,
    episodes: str | None = None,
    window: int = 200,
    plots: bool = True,
    acmi: str | Path | None = None,
    acmi_scale: float = 1000.0,
    half_size: float = 1.0,
) -> Analysis:
    """The library form of the command (module docstring): the bag's episode rows, the CSV/JSON, the plots and
    the ACMI written into `out` (default BAG/analysis). `episodes`: "1,5" (default: the first and the last).
    BagError, ValueError or convert.MessageError when the bag cannot be read or holds no such episode."""
    bag = Path(bag)
    out = Path(out) if out else (bag if bag.is_dir() else bag.parent) / "analysis"
    rows, times = episode_rows(bag)
    chosen = _chosen(rows, episodes)
    out.mkdir(parents=True, exist_ok=True)
    analysis.write_csv(rows, out / "episodes.csv")
    analysis.write_json(rows, out / "episodes.json")
    windows: dict[tuple[str, int], tuple[int | None, int | None]] = {}
    last: dict[str, int] = {}  # the arena's newest result time, and the one before it
    before: dict[str, int | None] = {}
    for r, t in zip(rows, times, strict=True):
        a = r["arena"]
        if last.get(a) != t:  # (the rows of one EpisodeResultBatch share its time)
            before[a], last[a] = last.get(a), t
        windows[(a, r["episode"])] = (before[a], t)
    written = [out / "episodes.csv", out / "episodes.json"]
    if rows and plots:
        written.append(analysis.plot_win_rate(rows, out / "win_rate.png", window, label=bag.name))
        written.append(analysis.plot_uav_rewards(rows, out / "uav_rewards.png", window))
    trajs = trajectories(bag, chosen, windows, half_size) if (chosen and (plots or acmi)) else []
    if plots:
        for tr in trajs:
            tag = tr.arena.strip("/").replace("/", "_") or "root"
            written.append(analysis.plot_trajectory(tr, out / f"trajectory_{tag}_ep{tr.episode}.png"))
    if acmi:
        written.append(analysis.write_acmi(trajs, acmi, scale_m=acmi_scale))
    return Analysis(rows, analysis.summary(rows, window), written)


def summary_line(summ: dict[str, Any]) -> str:
    return " ".join(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}" for k, v in summ.items())


def write_report(bag: str | Path, out: str | Path, window: int = 200) -> Analysis:
    """`analyze_bag` into `out` plus out/table.txt (every row and the summary): the report of `make demo` and
    of the swarm runner (fly). ValueError for a bag that cannot be read (a BagError's text) or holds no
    finished episode."""
    try:
        res = analyze_bag(bag, out, window=window)
    except BagError as e:
        raise ValueError(str(e)) from None
    if not res.rows:
        raise ValueError(f"{bag}: the bag holds no finished episode")
    table = Path(out) / "table.txt"
    table.write_text(f"{analysis.format_table(res.rows, 0)}\n{summary_line(res.summary)}\n")
    res.written.append(table)
    return res


def main(argv: list[str] | None = None) -> int:
    """The command line over `analyze_bag`: the table and the summary printed; exit 2 for a bag without
    episodes or one that cannot be read."""
    ap = argparse.ArgumentParser(prog="analyze", description=__doc__.split("\n\n")[0])
    ap.add_argument("bag", help="bag directory or .mcap file")
    ap.add_argument("--out", help="output directory (default BAG/analysis)")
    ap.add_argument("--episodes", help="episode numbers to draw, e.g. 1,5 (default: first and last)")
    ap.add_argument("--window", type=int, default=200, help="moving-average window in episodes")
    ap.add_argument("--acmi", help="write the chosen episodes as Tacview ACMI 2.1 text to this file")
    ap.add_argument("--acmi-scale", type=float, default=1000.0, help="metres per arena length in the ACMI")
    ap.add_argument("--half-size", type=float, default=1.0, help="arena half size S (for the plots)")
    ap.add_argument("--no-plots", action="store_true")
    ap.add_argument("--table-limit", type=int, default=60, help="rows printed (0 = all; the CSV has all)")
    args = ap.parse_args([a for a in (sys.argv[1:] if argv is None else argv) if a != "--ros-args"])
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    try:
        res = analyze_bag(args.bag, args.out, args.episodes, args.window, not args.no_plots, args.acmi,
                          args.acmi_scale, args.half_size)  # fmt: skip
    except (BagError, ValueError, convert.MessageError) as e:
        log.error("analyze: %s", e)
        return 2
    print(analysis.format_table(res.rows, args.table_limit))
    print(summary_line(res.summary))
    log.info("analyze %s: %d episodes; wrote %s", args.bag, len(res.rows), ", ".join(map(str, res.written)))
    return 0 if res.rows else 2


if __name__ == "__main__":
    sys.exit(main())
