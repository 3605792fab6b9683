"""`make swarm`'s own main (`python -m uav_duel_agents.fly`): a real swarm with its recorder, then the win
rate and the hits printed and written to fly.json, checked against the bag's EpisodeResults read here.

A 1v1 arena (four processes: arena, two agents, recorder) keeps it small on a loaded two-core machine.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml
from rclpy.serialization import deserialize_message

from support.ros_procs import RosProcesses
from uav_duel_msgs.msg import EpisodeResult
from uav_duel_sim import ros_topics
from uav_duel_sim.bag.mcap_bag import iter_raw_messages

pytestmark = pytest.mark.ros

EPISODES = 3


def test_fly_records_the_swarm_and_reports_what_the_bag_says(ros: RosProcesses, tmp_path: Path) -> None:
    swarm = {
        "episodes": 50,  # --episodes below overrides it
        "on_failure": "stop",
        "arenas": [
            {
                "namespace": "fly1",
                "seed": 7,
                "n_red": 1,
                "n_blue": 1,
                "red": {"policy": "scripted"},
                "blue": {"policy": "random"},  # --blue below overrides it
                "params": {"t_max": 100},
            }
        ],
    }
    src = tmp_path / "fly.yaml"
    src.write_text(yaml.safe_dump(swarm))
    out = tmp_path / "run"
    # In a session of its own (ros.python), so that the fixture stops its swarm too if it hangs.
    fly = ros.python("-m", "uav_duel_agents.fly", str(src), "--blue", "idle", "--episodes", str(EPISODES),
                     "--out", str(out), "--insecure", name="fly")  # fmt: skip
    rc = fly.popen.wait(600)
    log = (out / "swarm.log").read_text() if (out / "swarm.log").exists() else ""
    stdout = fly.output()
    assert rc == 0, stdout + log

    effective = yaml.safe_load((out / "swarm.yaml").read_text())
    assert effective["episodes"] == EPISODES and effective["arenas"][0]["blue"] == {"policy": "idle"}
    results = [
        deserialize_message(r.data, EpisodeResult)
        for r in iter_raw_messages(
            out / "bag", topics=[ros_topics.arena_topic("/fly1", ros_topics.EPISODE_RESULT_TOPIC)]
        )
    ]
    assert [r.episode for r in results] == sorted({r.episode for r in results}) and len(results) == EPISODES
    red_wins = sum(r.winner == EpisodeResult.WINNER_RED for r in results)
    draws = sum(r.winner == EpisodeResult.DRAW for r in results)
    hits = {name: sum(int(r.hits[i]) for r in results) for i, name in enumerate(results[0].names)}
    (summary,) = json.loads((out / "fly.json").read_text())
    assert summary["episodes"] == EPISODES
    assert summary["red_win_rate"] == pytest.approx(red_wins / EPISODES)
    assert summary["draw_rate"] == pytest.approx(draws / EPISODES)
    # the scripted pursuit pilot hits a blue UAV that holds its course: the hit counts are not all zero
    assert hits["adv1"] > 0 and red_wins > 0, results
    assert (
        summary["hits"] == hits
        and summary["red_hits"] == hits["adv1"]
        and summary["blue_hits"] == hits["agt1"]
    )
    line = f"fly1: {EPISODES} episodes: red win rate {red_wins / EPISODES:.2f}"
    assert line in stdout, stdout
    assert (out / "report" / "episodes.json").exists() and (out / "report" / "table.txt").stat().st_size > 0
