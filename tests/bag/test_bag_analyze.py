"""Analysis: the per-episode table, CSV/JSON, plots and the Tacview export, from a bag and from CSV rows."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from bag_helpers import fake_stream, reference_episodes, write_fake_bag
from rclpy.serialization import serialize_message

from uav_duel_msgs.msg import ArenaState, EpisodeResult, UavState
from uav_duel_sim import convert
from uav_duel_sim.bag import analysis
from uav_duel_sim.bag.analyze import episode_rows, shots_from_actions, write_report
from uav_duel_sim.bag.analyze import main as analyze_main
from uav_duel_sim.bag.mcap_bag import BagWriter, TopicInfo

PNG = b"\x89PNG\r\n\x1a\n"


def test_analyze_a_bag(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "b"
    write_fake_bag(bag, episodes=3, seed=6)
    out = tmp_path / "out"
    acmi = tmp_path / "fight.acmi"
    assert (
        analyze_main([str(bag), "--out", str(out), "--episodes", "0,2", "--acmi", str(acmi), "--window", "2"])
        == 0
    )
    printed = capsys.readouterr().out
    assert "winner" in printed and "adv1 R/h/m" in printed and "episodes=3" in printed

    rows = analysis.read_csv(out / "episodes.csv")
    assert [r["episode"] for r in rows] == [0, 1, 2]
    # Against what happened, by the spec's naive oracle stepped with the actions the bag's arena sent.
    truth = reference_episodes(fake_stream(3, seed=6))
    names = analysis.names_of(rows)
    assert names == ["adv1", "adv2", "adv3", "agt1", "agt2", "agt3"]
    for r in rows:
        t = truth[r["episode"]]
        assert r["winner"] == t["winner"] and r["red_win"] == int(t["winner"] == "red"), (r, t["winner"])
        assert r["red_return"] == pytest.approx(t["red_return"], abs=1e-4)
        assert r["blue_return"] == pytest.approx(t["blue_return"], abs=1e-4)
        for i, n in enumerate(names):
            assert r[f"return_{n}"] == pytest.approx(t["returns"][i], abs=1e-4), n
            assert (r[f"hits_{n}"], r[f"misses_{n}"], r[f"times_hit_{n}"]) == (
                t["hits"][i], t["misses"][i], t["times_hit"][i]), n  # fmt: skip
    assert sum(sum(t["hits"]) + sum(t["misses"]) for t in truth.values()) > 0  # shots were taken
    assert rows == episode_rows(bag)[0]  # the CSV round-trips to what the bag gives

    doc = json.loads((out / "episodes.json").read_text())
    assert doc["summary"]["episodes"] == 3 and doc["summary"]["red_wins"] == sum(r["red_win"] for r in rows)
    for name in ("win_rate.png", "uav_rewards.png", "trajectory_root_ep0.png", "trajectory_root_ep2.png"):
        assert (out / name).read_bytes()[:8] == PNG, name
    assert not (out / "trajectory_root_ep1.png").exists()

    lines = acmi.read_text().splitlines()
    assert lines[:2] == ["FileType=text/acmi/tacview", "FileVersion=2.1"]
    assert lines[2].startswith("0,ReferenceTime=")
    frames = [ln for ln in lines if ln.startswith("#")]
    assert len(frames) == 2 * 101 + 2  # two episodes of 101 states, each followed by its removal frame
    first_objects = [ln for ln in lines if ",Type=Air+FixedWing" in ln]
    assert len(first_objects) == 12 and "Color=Red" in first_objects[0] and "Color=Blue" in first_objects[5]
    removals = [ln for ln in lines if ln.startswith("-")]
    assert len(removals) == 12
    x = float(lines[lines.index("#0") + 1].split("T=")[1].split("|")[0])
    assert -0.01 < x < 0  # red spawns west of the centre: 0.5..0.85 arena lengths = 500..850 m


def test_a_drawn_and_a_lost_episode_are_tabled_as_the_arena_published_them(tmp_path: Path) -> None:
    """Rows from EpisodeResults as an arena publishes them: a draw (equal team returns) is no red win."""
    names = ["adv1", "adv2", "adv3", "agt1", "agt2", "agt3"]
    zeros = np.zeros(6, np.int64)
    results = [  # (returns, winner): a mirror-image draw, then blue ahead
        (np.array([-1.0, 0.5, 0.25, 0.25, 0.5, -1.0]), EpisodeResult.DRAW),
        (np.array([-2.0, 0.0, 0.0, 0.0, 0.0, 1.0]), EpisodeResult.WINNER_BLUE),
    ]
    with BagWriter(tmp_path / "b") as w:
        w.add_topic(TopicInfo("/episode_result", "uav_duel_msgs/msg/EpisodeResult"))
        for ep, (returns, winner) in enumerate(results):
            msg = convert.episode_result_to_msg("/arena", ep, 100, names, 3, returns, zeros + ep, zeros + 2, zeros,
                                               zeros, winner)  # fmt: skip
            w.write("/episode_result", serialize_message(msg), log_time=10**18 + ep)
    rows, _ = episode_rows(tmp_path / "b")
    assert [(r["winner"], r["red_win"]) for r in rows] == [("draw", 0), ("blue", 0)]
    assert [(r["red_return"], r["blue_return"]) for r in rows] == [(-0.25, -0.25), (-2.0, 1.0)]
    assert rows[1]["hits_adv1"] == 1 and rows[1]["misses_agt3"] == 2
    assert analysis.summary(rows)["win_rate"] == 0.0


def test_analyze_refuses_unknown_episodes_and_missing_bags(tmp_path: Path) -> None:
    write_fake_bag(tmp_path / "b", episodes=1, seed=1)
    assert analyze_main([str(tmp_path / "b"), "--episodes", "7", "--no-plots"]) == 2
    assert analyze_main([str(tmp_path / "nope")]) == 2


def test_write_report_is_the_library_form_the_demo_and_the_swarm_runner_call(tmp_path: Path) -> None:
    write_fake_bag(tmp_path / "b", episodes=3, seed=6)
    res = write_report(tmp_path / "b", tmp_path / "report", window=2)
    assert [r["episode"] for r in res.rows] == [0, 1, 2] and res.summary["episodes"] == 3
    table = (tmp_path / "report" / "table.txt").read_text().splitlines()
    assert "winner" in table[0] and table[-1].startswith("episodes=3")
    assert {p.name for p in res.written} >= {"episodes.csv", "episodes.json", "win_rate.png", "table.txt"}
    assert all(p.exists() for p in res.written)
    with pytest.raises(ValueError, match="nope"):  # a BagError, as the ValueError the callers catch
        write_report(tmp_path / "nope", tmp_path / "r2")


def _rows(n: int, seed: int = 0) -> list[dict]:
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(n):
        red, blue = rng.normal(size=2)
        row = {"index": i, "arena": "/", "episode": i, "steps": 100,
               "winner": "red" if red > blue else "blue", "red_win": int(red > blue),
               "red_return": float(red), "blue_return": float(blue)}  # fmt: skip
        for name in ("adv1", "agt1"):
            row.update({f"return_{name}": float(rng.normal()), f"hits_{name}": 1, f"misses_{name}": 2,
                        f"times_hit_{name}": 0, f"defaulted_{name}": 0})  # fmt: skip
        rows.append(row)
    return rows


def test_plots_and_tables_work_on_csv_records(tmp_path: Path) -> None:
    rows = _rows(500)
    analysis.write_csv(rows, tmp_path / "r.csv")
    back = analysis.read_csv(tmp_path / "r.csv")
    assert back == rows
    assert analysis.plot_win_rate(back, tmp_path / "w.png", window=200).read_bytes()[:8] == PNG
    assert analysis.plot_uav_rewards(back, tmp_path / "u.png", window=50).read_bytes()[:8] == PNG
    s = analysis.summary(back)
    assert s["episodes"] == 500 and s["win_rate"] == pytest.approx(np.mean([r["red_win"] for r in rows]))
    table = analysis.format_table(back, limit=10)
    assert table.count("\n") == 2 + 10 and "490 episodes" in table
    (tmp_path / "bad.csv").write_text("index,arena,episode\n0,/,x\n")
    with pytest.raises(ValueError, match="episode"):
        analysis.read_csv(tmp_path / "bad.csv")


def test_moving_average() -> None:
    assert analysis.moving_average([1, 0, 1, 1], 2).tolist() == [1.0, 0.5, 0.5, 1.0]
    assert analysis.moving_average([], 200).size == 0
    x = np.arange(1000.0)
    assert analysis.moving_average(x, 200)[-1] == pytest.approx(np.mean(x[-200:]))


def _state(step: int, cooldowns: list[int], hits: list[int], times_hit: list[int]) -> ArenaState:
    s = ArenaState(step=step)
    for i in range(4):
        s.uavs.append(
            UavState(
                index=i, team=0 if i < 2 else 1, cooldown=cooldowns[i], hits=hits[i], times_hit=times_hit[i]
            )
        )
    return s


def test_shots_are_read_from_fire_actions_and_counters() -> None:
    s0 = _state(0, [0, 3, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0])
    s1 = _state(1, [5, 2, 5, 0], [1, 0, 0, 0], [0, 0, 1, 0])  # adv1 hit UAV 2; UAV 2 fired and missed
    shots = shots_from_actions([s0, s1], {0: np.array([5, 5, 5, 0])})
    assert [(s.shooter, s.kind, s.victim) for s in shots] == [
        (0, "hit", 2),
        (1, "cooling", -1),
        (2, "miss", -1),
    ]
