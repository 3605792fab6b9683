"""A picture of `make play`'s Foxglove layout at one step of a recorded game, drawn with matplotlib.

    python -m uav_duel_sim.viewer.picture BAG [--namespace /arena1] [--episode E] [--step T] [--uav adv1]
        [--out play_layout.png]

For docs/play.md, where no browser can render the app: the panels of `layout.play_layout` drawn from the
bag's ArenaStates and EpisodeResults: the 3D panel seen from above (each UAV an arrow in its team's colour
with its name and its last steps' track, the firing cone of each shot taken in the last steps, in yellow
if it hit: `drawing`'s colours and cone geometry, the viewer's own shot reading, a restarted cooldown), the
Teleop panel and the fire button of the person's UAV, and the score panel (the viewer's score record,
`score.Tally`, of the last episode that ended before episode E). A picture of the layout, not a screenshot
of the app.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from uav_duel_sim import drawing, ros_topics
from uav_duel_sim.core.params import ArenaParams

TRACK = 15  # steps of track drawn behind each UAV
SHOTS = 3  # shots of the last this many steps are drawn


def load_game(bag: Path, namespace: str) -> tuple[dict[tuple[int, int], Any], list[Any]]:
    """The bag's ArenaStates by (episode, step) and its EpisodeResults of arena `namespace`."""
    from rclpy.serialization import deserialize_message

    from uav_duel_msgs.msg import ArenaState, EpisodeResult
    from uav_duel_sim.bag.mcap_bag import iter_raw_messages

    st_topic = ros_topics.arena_topic(namespace, ros_topics.ARENA_STATE_TOPIC)
    res_topic = ros_topics.arena_topic(namespace, ros_topics.EPISODE_RESULT_TOPIC)
    states: dict[tuple[int, int], Any] = {}
    results: list[Any] = []
    for m in iter_raw_messages(bag, topics=[st_topic, res_topic]):
        if m.topic == st_topic:
            s = deserialize_message(m.data, ArenaState)
            states[(s.episode, s.step)] = s
        else:
            results.append(deserialize_message(m.data, EpisodeResult))
    return states, results


def draw(
    states: dict[tuple[int, int], Any],
    results: list[Any],
    episode: int,
    step: int,
    uav: str,
    namespace: str,
    out: Path,
    params: ArenaParams | None = None,
) -> Path:
    from uav_duel_sim.bag.analysis import _pyplot
    from uav_duel_sim.viewer.score import Tally

    p = params or ArenaParams()
    plt = _pyplot()
    fig = plt.figure(figsize=(13, 7.5), dpi=100, facecolor="#1b1b24")
    grid = fig.add_gridspec(6, 5, wspace=0.25, hspace=0.5)
    ax = fig.add_subplot(grid[:, :3], facecolor="#15151c")
    now = states[(episode, step)]
    s = p.half_size
    ax.plot([-s, s, s, -s, -s], [-s, -s, s, s, -s], color="0.8", linewidth=1.2)
    q = p.s_safe * s
    ax.plot([-q, q, q, -q, -q], [-q, -q, q, q, -q], color="0.45", linewidth=0.8, linestyle="--")
    for k in range(1, 10):
        v = -s + 2 * s * k / 10
        ax.axhline(v, color="#ffffff14", linewidth=0.6)
        ax.axvline(v, color="#ffffff14", linewidth=0.6)
    for i, u in enumerate(now.uavs):
        rgb = drawing.TEAM_RGB[u.team]
        track = [
            states[(episode, t)].uavs[i]
            for t in range(max(0, step - TRACK), step + 1)
            if (episode, t) in states
        ]
        ax.plot([w.pose.x for w in track], [w.pose.y for w in track], color=rgb, alpha=0.5, linewidth=1.5)
        x, y, yaw = u.pose.x, u.pose.y, u.pose.theta
        ax.arrow(
            x,
            y,
            0.09 * math.cos(yaw),
            0.09 * math.sin(yaw),
            width=0.018,
            color=rgb,
            length_includes_head=True,
        )
        who = f"{u.name} (you)" if u.name == uav else u.name
        ax.text(
            x, y + 0.06, who, color="white", fontsize=9, ha="center", weight="bold" if u.name == uav else None
        )
        for t in range(max(1, step - SHOTS + 1), step + 1):
            cur, prev = states.get((episode, t)), states.get((episode, t - 1))
            if cur is None or prev is None or cur.uavs[i].cooldown != p.t_cool:
                continue  # the viewer's reading: a shot restarts the cooldown at t_cool
            hit = cur.uavs[i].hits > prev.uavs[i].hits
            w = cur.uavs[i]
            arc = drawing.cone_arc(p, w.pose.x, w.pose.y, w.pose.theta)
            xs = [w.pose.x, *(a for a, _ in arc), w.pose.x]
            ys = [w.pose.y, *(b for _, b in arc), w.pose.y]
            ax.fill(xs, ys, color=drawing.SHOT_HIT_RGB if hit else drawing.SHOT_MISS_RGB, alpha=0.45)
    red = sum(u.hits for u in now.uavs if u.team == 0)
    blue = sum(u.hits for u in now.uavs if u.team == 1)
    ax.text(-s, s * 1.04, f"{namespace.strip('/')}  episode {episode}  step {step}/{now.t_max}  hits red {red} - {blue} blue",
            color="white", fontsize=10)  # fmt: skip
    ax.set_xlim(-1.08 * s, 1.08 * s)
    ax.set_ylim(-1.08 * s, 1.12 * s)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title("3D  (arena/scene, seen from above)", color="0.85", fontsize=10, loc="left")

    cmd = ros_topics.arena_topic(namespace, ros_topics.uav_cmd_vel_topic(uav))
    fire = ros_topics.arena_topic(namespace, ros_topics.uav_fire_topic(uav))
    tele = fig.add_subplot(grid[0:2, 3:], facecolor="#22222c")
    tele.set_xlim(-1.6, 1.6)
    tele.set_ylim(-1.2, 1.2)
    tele.set_aspect("equal")
    tele.axis("off")
    tele.set_title(f"Teleop: fly {uav}  ({cmd})", color="0.85", fontsize=9, loc="left")
    for (bx, by, label) in ((0, 0.75, "^ linear.x +1"), (0, -0.75, "v linear.x -1"), (-1.0, 0, "< angular.z +1"),
                             (1.0, 0, "> angular.z -1"), (0, 0, "stop")):  # fmt: skip
        tele.add_patch(plt.Circle((bx, by), 0.3, color="#3b3b4a"))
        tele.text(bx, by, label, color="white", fontsize=7, ha="center", va="center")
    btn = fig.add_subplot(grid[2, 3:], facecolor="#22222c")
    btn.axis("off")
    btn.set_title(f"Publish: fire  ({fire}, std_msgs/msg/Bool)", color="0.85", fontsize=9, loc="left")
    btn.add_patch(plt.Rectangle((0.3, 0.1), 0.4, 0.8, color="#d62728", transform=btn.transAxes))
    btn.text(0.5, 0.5, "FIRE", color="white", fontsize=12, ha="center", va="center", transform=btn.transAxes)
    score = fig.add_subplot(grid[3:, 3:], facecolor="#22222c")
    score.axis("off")
    score.set_title(f"score (last episode)  ({ros_topics.arena_topic(namespace, ros_topics.SCORE_TOPIC)})",
                    color="0.85", fontsize=9, loc="left")  # fmt: skip
    tally, rec = Tally(), None
    for r in results:
        if r.episode < episode:
            rec = tally.record(r, p.n_red)
    text = json.dumps(rec, indent=None) if rec is not None else "(no episode has ended yet)"
    if rec is not None:
        lines = [f"{k}: {json.dumps(rec[k])}" for k in ("episode", "winner", "red_hits", "blue_hits")]
        for k in ("hits", "times_hit", "defaulted"):
            lines.append(f"{k}:")
            items = list(rec[k].items())
            for team in (items[: p.n_red], items[p.n_red :]):
                lines.append("    " + ", ".join(f"{json.dumps(n)}: {v}" for n, v in team))
        lines.append(f"games: {json.dumps(rec['games'])}")
        text = "\n".join(lines)
    score.text(
        0.02, 0.95, text, color="white", fontsize=8.5, family="monospace", va="top", transform=score.transAxes
    )
    fig.savefig(out, facecolor=fig.get_facecolor())
    plt.close(fig)
    return out


def last_hit(states: dict[tuple[int, int], Any], episode: int, uav: str, default: int = 60) -> int:
    """The last step of `episode` whose state shows a hit by `uav` (its hits rose), else `default`."""
    hit = [
        t
        for (e, t), m in states.items()
        if e == episode and (e, t - 1) in states
        and next(u.hits for u in m.uavs if u.name == uav) > next(u.hits for u in states[(e, t - 1)].uavs if u.name == uav)
    ]  # fmt: skip
    return max(hit) if hit else default


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("bag", type=Path)
    ap.add_argument("--namespace", default="/arena1")
    ap.add_argument("--episode", type=int, help="default: the bag's last episode")
    ap.add_argument("--step", type=int, help="default: the person's last hit in the episode (else step 60)")
    ap.add_argument("--uav", default="adv1", help="the person's UAV")
    ap.add_argument("--out", type=Path, default=Path("play_layout.png"))
    args = ap.parse_args(argv)
    states, results = load_game(args.bag, args.namespace)
    if not states:
        ap.error(f"{args.bag}: no ArenaState on {args.namespace}")
    episode = args.episode if args.episode is not None else max(e for e, _ in states)
    step = args.step if args.step is not None else last_hit(states, episode, args.uav)
    if (episode, step) not in states:
        ap.error(f"{args.bag}: no state of episode {episode} step {step}")
    print(draw(states, results, episode, step, args.uav, args.namespace, args.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
