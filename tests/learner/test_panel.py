"""The panel (uav_duel_learner.panel): Wilson intervals, the headline rules, a tiny panel end to end."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from uav_duel_agents.policy_file import load_policy, panel_of
from uav_duel_learner import panel
from uav_duel_learner.panel import Member, headline, refuse_held_out, run_panel, wilson
from uav_duel_sim.core.params import REWARD_TERMS

SHIPPED = panel.REPO / panel.SHIPPED_TEAMS["mappo-shipped"]


def test_wilson_against_a_hand_computation() -> None:
    # 8 of 10: p = 0.8, z^2/n = 0.384146; centre (0.8 + 0.192073) / 1.384146 = 0.716738,
    # half-width 1.96 sqrt(0.016 + 0.009604) / 1.384146 = 0.226587: [0.4902, 0.9433] (the textbook values).
    lo, hi = wilson(8, 10)
    assert lo == pytest.approx(0.4902, abs=5e-5) and hi == pytest.approx(0.9433, abs=5e-5)
    # 0 of 500: [0, z^2 / (n + z^2)]; 500 of 500: the mirror image.
    z2 = panel.Z95**2
    assert wilson(0, 500) == pytest.approx((0.0, z2 / (500 + z2)))
    assert wilson(500, 500) == pytest.approx((500 / (500 + z2), 1.0))
    assert wilson(0, 0) == (0.0, 1.0)


def _cell(member: str, group: str, side: str, flight: str, win: float) -> dict[str, object]:
    return {"member": member, "group": group, "side": side, "flight": flight, "win": win,
            "wilson": [win - 0.01, win + 0.01], "hits": 1.0, "wall": 0.1}  # fmt: skip


def test_headline_takes_the_better_flight_per_cell_and_leaves_self_out() -> None:
    cells = []
    for side in ("red", "blue"):
        cells += [
            _cell("scripted", "pilots", side, "greedy", 0.9),
            _cell("scripted", "pilots", side, "sample", 0.95),
        ]
        cells += [_cell("self", "self", side, "greedy", 0.1), _cell("self", "self", side, "sample", 0.2)]
    # flee: greedy loses, sampled wins: the better flight (0.8) counts, on each side; blue worse than red.
    cells += [_cell("flee", "pilots", "red", "greedy", 0.3), _cell("flee", "pilots", "red", "sample", 0.8)]
    cells += [_cell("flee", "pilots", "blue", "greedy", 0.7), _cell("flee", "pilots", "blue", "sample", 0.6)]
    cells += [_cell("old", "held-out", s, f, 0.85) for s in ("red", "blue") for f in ("greedy", "sample")]
    h = headline(cells)
    assert h["worst"] == 0.7 and h["worst_cell"] == "flee/blue/greedy"
    assert h["side_worst"] == {"red": 0.8, "blue": 0.7}
    assert h["held_out_worst"] == 0.85 and h["held_out_cell"].startswith("old/")
    assert h["self"]["red"]["win"] == 0.2


def test_held_out_teams_are_refused_as_training_opponents() -> None:
    rel = next(iter(panel.HELD_OUT_TEAMS.values()))
    with pytest.raises(ValueError, match="held out"):
        refuse_held_out(["scripted", f"policy-mirrored:{panel.REPO / rel}"])
    refuse_held_out(["scripted", f"policy-mirrored:{SHIPPED}", "self-play"])  # not held out: fine
    for rel in panel.HELD_OUT_TEAMS.values():  # the held-out group exists in the repository
        assert (panel.REPO / rel).is_file(), rel


def test_a_tiny_panel_end_to_end(tmp_path: Path) -> None:
    team = tmp_path / "team.safetensors"
    shutil.copyfile(SHIPPED, team)
    members = panel.panel_members(team)
    assert "mappo-shipped" not in {m.name for m in members}  # the team's own actors: the "self" cell
    assert {m.group for m in members} == set(panel.GROUPS)
    held = next(m for m in members if m.group == "held-out")
    few = [Member("idle", "pilots", pilot="idle"), held, Member("self", "self", path=team)]
    res = run_panel(team, games=6, seed=3, members=few)
    assert len(res["cells"]) == 3 * 2 * 2
    for c in res["cells"]:
        assert c["episodes"] == 6 and 0.0 <= c["wall"] <= 1.0 and 0.0 <= c["opp_wall"] <= 1.0
        lo, hi = c["wilson"]
        assert lo <= c["win"] <= hi
        assert set(c["terms"]) == set(REWARD_TERMS)
        # The split by term adds up to the team's return, both teams.
        assert sum(c["terms"].values()) == pytest.approx(c["return"], abs=1e-9)
        assert sum(c["opp_terms"].values()) == pytest.approx(c["opp_return"], abs=1e-9)
        assert c["terms"]["hit"] == pytest.approx(10.0 * c["hits"])  # reward_hit per hit
    assert res["headline"]["held_out_worst"] is not None
    before = {k: a.tensors() for k, a in load_policy(team).actors.items()}
    panel.set_metadata(team, "panel", panel.metadata_entry(res))
    pf = load_policy(team)
    assert pf.metadata["panel"]["games"] == 6 and pf.metadata["panel"]["worst"] == res["headline"]["worst"]
    assert pf.metadata["flight"] == load_policy(SHIPPED).metadata["flight"]  # the rest is kept
    for k, a in pf.actors.items():
        for name, v in a.tensors().items():
            np.testing.assert_array_equal(v, before[k][name])
    line = panel_of(pf.metadata)
    assert line is not None and "worst case" in line and "6 games" in line
    assert panel_of({}) is None and panel_of({"panel": {"worst": 1}}) == "panel: malformed metadata entry"
    assert math.isfinite(res["wall_s"])


def test_make_swarm_prints_the_recorded_panel_result(tmp_path: Path) -> None:
    from uav_duel_agents.fly import panel_lines

    team = tmp_path / "team.safetensors"
    shutil.copyfile(SHIPPED, team)
    assert panel_lines({str(team)}) == []  # nothing recorded
    entry = {"worst": 0.25, "worst_wilson": [0.2, 0.3], "worst_cell": "flee/red/greedy", "held_out_worst": 0.5,
             "side_worst": {"red": 0.25, "blue": 0.3}, "games": 40, "members": 14, "date": "2026-12-22",
             "commit": "abcdef0123456789"}  # fmt: skip
    panel.set_metadata(team, "panel", entry)
    (line,) = panel_lines({str(team), str(tmp_path / "missing.safetensors")})
    assert "worst case 0.25 [0.20, 0.30] (flee/red/greedy)" in line and "held-out worst 0.50" in line
    assert "40 games a cell" in line and "commit abcdef0123" in line


def test_the_table_reads_a_panel_result() -> None:
    team_cells = [_cell(m, g, s, f, w) for m, g, w in (("scripted", "pilots", 1.0), ("self", "self", 0.5))
                  for s in ("red", "blue") for f in ("greedy", "sample")]  # fmt: skip
    for c in team_cells:
        c.update(opp_hits=0.5, hitless=0.0 if c["member"] == "scripted" else 0.9, decided_by=None,
                 hitless_margin={"formation": -1.5, "miss": 0.2})  # fmt: skip
        if c["member"] == "self":
            c["decided_by"] = "formation"
    res = {"cells": team_cells, "headline": headline(team_cells), "games": 10, "seed": 0, "wall_s": 1.0}
    text = panel.format_table(res)
    assert (
        "0.90 of games, formation -1.500" in text
        and "worst case (better flight per cell, self excluded): 1.00" in text
    )


def test_the_command_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    team = tmp_path / "team.safetensors"
    shutil.copyfile(SHIPPED, team)
    few = [Member("idle", "pilots", pilot="idle"), Member("self", "self", path=team)]
    monkeypatch.setattr(
        panel, "panel_members", lambda policy: few
    )  # the whole panel: test_a_tiny_panel_end_to_end
    out = tmp_path / "panel.json"
    assert (
        panel.main([str(team), "--games", "2", "--json", str(out), "--write-metadata", "--no-progress"]) == 0
    )
    text = capsys.readouterr().out
    assert "worst case (better flight per cell, self excluded)" in text and "idle" in text
    import json

    res = json.loads(out.read_text())
    assert len(res["cells"]) == 2 * 4 and res["games"] == 2
    assert load_policy(team).metadata["panel"] == panel.metadata_entry(res)
    monkeypatch.undo()
    assert panel.main([str(tmp_path / "none.safetensors"), "--games", "2"]) == 2


def test_the_panel_games_run_on_one_blas_thread() -> None:
    """threads.one_blas_thread: one OpenBLAS thread inside, the process's own count restored after."""
    import os
    import subprocess
    import sys

    code = ("from uav_duel_sim.threads import blas_threads, one_blas_thread\n"
            "b = blas_threads()\nwith one_blas_thread():\n    i = blas_threads()\nprint(b, i, blas_threads())")  # fmt: skip
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "2", "OMP_NUM_THREADS": "2"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["2", "1", "2"], out.stderr
