"""A game's score for a person: each EpisodeResult as a flat JSON record and a terminal line (no rclpy).

The viewer serves the record on ``<ns>/arena/score`` (the layout's score panel) and, with ``log_scores``,
logs the line at every episode's end (``make play`` prints it; docs/play.md). The numbers are the arena's
own (its EpisodeResult), plus the games won so far in this viewer's run.
"""

from __future__ import annotations

from typing import Any

from uav_duel_sim.core.params import DRAW, WIN_BLUE, WIN_RED

WINNERS = {WIN_RED: "red", WIN_BLUE: "blue", DRAW: "draw"}

SCORE_SCHEMA: dict[str, Any] = {
    "title": "uav_duel.Score",
    "type": "object",
    "properties": {
        "episode": {"type": "integer"},
        "steps": {"type": "integer"},
        "winner": {"type": "string", "description": "red | blue | draw (the arena's win rule: team returns)"},
        "red_hits": {"type": "integer"},
        "blue_hits": {"type": "integer"},
        "red_return": {"type": "number"},
        "blue_return": {"type": "number"},
        "hits": {"type": "object", "description": "UAV name -> shots that hit"},
        "times_hit": {"type": "object", "description": "UAV name -> times hit"},
        "defaulted": {"type": "object", "description": "UAV name -> steps the arena defaulted to HOLD"},
        "games": {"type": "object", "description": "games won so far: red, blue, draw"},
    },
}


class Tally:
    """Games won so far by each side (one viewer run)."""

    def __init__(self) -> None:
        self.games = dict.fromkeys(WINNERS.values(), 0)

    def record(self, result: Any, n_red: int) -> dict[str, Any]:
        """The score record of one EpisodeResult (any object with its fields), counted in the tally."""
        names = list(result.names)
        hits = {n: int(h) for n, h in zip(names, result.hits, strict=False)}
        winner = WINNERS.get(int(result.winner), "draw")
        self.games[winner] += 1
        return {
            "episode": int(result.episode),
            "steps": int(result.steps),
            "winner": winner,
            "red_hits": sum(hits[n] for n in names[:n_red]),
            "blue_hits": sum(hits[n] for n in names[n_red:]),
            "red_return": round(float(result.red_return), 4),
            "blue_return": round(float(result.blue_return), 4),
            "hits": hits,
            "times_hit": {n: int(h) for n, h in zip(names, result.times_hit, strict=False)},
            "defaulted": {n: int(d) for n, d in zip(names, result.defaulted_actions, strict=False)},
            "games": dict(self.games),
        }


def score_line(rec: dict[str, Any], label: str = "") -> str:
    """One terminal line: the episode's hits by team and UAV, the winner, and the games so far."""
    g = rec["games"]
    hits = ", ".join(f"{n} {h}" for n, h in rec["hits"].items())
    verdict = "a draw" if rec["winner"] == "draw" else f"{rec['winner']} wins"
    defaulted = sum(rec["defaulted"].values())
    parts = [
        f"episode {rec['episode']}: hits red {rec['red_hits']} - {rec['blue_hits']} blue ({hits})",
        f"{verdict} (returns {rec['red_return']:.2f} / {rec['blue_return']:.2f})",
        f"games red {g['red']} - {g['blue']} blue, {g['draw']} drawn",
    ]
    if defaulted:
        parts.append(
            f"{defaulted} steps defaulted ({', '.join(f'{n} {d}' for n, d in rec['defaulted'].items() if d)})"
        )
    return (f"{label}: " if label else "") + "; ".join(parts)
