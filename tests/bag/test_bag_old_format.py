"""Old bags stay readable: the single-arena bag of tests/bag/fixtures/single_arena_v1 (written by a real arena,
agent and recorder before the lockstep became one batched protocol) through analyze, resim and bag_scene."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import pytest

from uav_duel_sim.bag.analyze import analyze_bag
from uav_duel_sim.bag.mcap_bag import iter_raw_messages
from uav_duel_sim.bag.resim import main as resim_main
from uav_duel_sim.viewer.bag_scene import write_scene_bag

BAG = Path(__file__).parent / "fixtures" / "single_arena_v1"


def test_the_fixture_is_a_single_arena_bag() -> None:
    counts = Counter(r.topic for r in iter_raw_messages(BAG))
    assert counts["/arena/state"] == 42 and counts["/actions"] == 40 and counts["/episode_result"] == 2
    assert counts["/transitions"] == 2 and counts["/uav/agt3/state"] == 42
    assert not any("batch" in t or "rollout" in t for t in counts)


def test_analyze_reads_its_episodes_and_trajectories(tmp_path: Path) -> None:
    res = analyze_bag(BAG, tmp_path, plots=False, acmi=tmp_path / "fight.acmi")
    got = [(r["episode"], r["winner"], r["red_return"], r["blue_return"]) for r in res.rows]
    assert got == [
        (0, "red", pytest.approx(-0.36824, abs=1e-5), pytest.approx(-1.24610, abs=1e-5)),
        (1, "red", pytest.approx(-0.03052, abs=1e-5), pytest.approx(-0.78537, abs=1e-5)),
    ]
    acmi = (tmp_path / "fight.acmi").read_text()
    assert all(f"Pilot={u}" in acmi for u in ("adv1", "adv2", "adv3", "agt1", "agt2", "agt3"))


def test_resim_reproduces_it_and_bag_scene_draws_every_state(tmp_path: Path) -> None:
    assert resim_main([str(BAG)]) == 0
    assert write_scene_bag(BAG, tmp_path / "scene.mcap", rate_hz=0) == {"/": 42}
