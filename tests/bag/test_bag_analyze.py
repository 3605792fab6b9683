"""Analysis: the per-episode table, CSV/JSON, plots and the Tacview export, from a bag and from CSV rows."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from bag_helpers import write_fake_bag

from uav_duel_msgs.msg import ArenaState, UavState
from uav_duel_sim.bag import analysis
from uav_duel_sim.bag.analyze import _shots, episode_rows
from uav_duel_sim.bag.analyze import main as analyze_main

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
    for r in rows:
        names = analysis.names_of(rows)
        assert names == ["adv1", "adv2", "adv3", "agt1", "agt2", "agt3"]
        red = sum(r[f"return_{n}"] for n in names[:3])
        assert r["red_return"] == pytest.approx(red, abs=1e-4)
        margin = r["red_return"] - r["blue_return"]
        assert r["winner"] == ("red" if margin > 1e-6 else "blue" if margin < -1e-6 else r["winner"])
        assert r["red_win"] == int(r["winner"] == "red")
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


def test_analyze_refuses_unknown_episodes_and_missing_bags(tmp_path: Path) -> None:
    write_fake_bag(tmp_path / "b", episodes=1, seed=1)
    assert analyze_main([str(tmp_path / "b"), "--episodes", "7", "--no-plots"]) == 2
    assert analyze_main([str(tmp_path / "nope")]) == 2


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
    shots = _shots([s0, s1], {0: np.array([5, 5, 5, 0])})
    assert [(s.shooter, s.kind, s.victim) for s in shots] == [
        (0, "hit", 2),
        (1, "cooling", -1),
        (2, "miss", -1),
    ]
