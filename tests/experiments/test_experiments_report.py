"""experiments/report.py on synthetic run directories: tables, partial runs, doc blocks, figures."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import paperlib as pl
import pytest
import report
import yaml

NAMES = ["adv1", "adv2", "adv3", "agt1", "agt2", "agt3"]


def make_run(rdir: Path, wins: np.ndarray, done: bool) -> None:
    rdir.mkdir(parents=True)
    header = ["episode", "win", "result", "red_return", "blue_return", *(f"return_{n}" for n in NAMES),
              "red_hits", "blue_hits", "red_misses", "tau_exp", "win_rate_200", "updates", "wall_time_s"]  # fmt: skip
    lines = [",".join(header)]
    ma = pl.moving_average(wins, 200)
    for i, w in enumerate(wins):
        red = 3.0 if w else -1.0
        lines.append(",".join(map(str, [i + 1, int(w), "red" if w else "blue", red, -red, red / 3, red / 3,
                                        red / 3, -red / 3, -red / 3, -red / 3, 0, 0, 0, 1.0, ma[i], 10 * i,
                                        0.5 * i])))  # fmt: skip
    (rdir / "episodes.csv").write_text("\n".join(lines) + "\n")
    if done:
        (rdir / "done.json").write_text(json.dumps({"episodes": int(wins.size)}))


@pytest.fixture
def setup(tmp_path: Path) -> tuple[Path, Path]:
    proto = tmp_path / "p.yaml"
    proto.write_text(yaml.safe_dump({"name": "syn", "algorithms": ["maddpg", "cm-maddpg"], "seeds": [0, 1, 2],
                                     "train": {"episodes": 600}}))  # fmt: skip
    res = tmp_path / "results"
    step = np.array([0] * 300 + [1] * 300)
    for seed in (0, 1, 2):
        make_run(res / "syn" / "cm-maddpg" / f"seed{seed}", step, done=True)
    make_run(res / "syn" / "maddpg" / "seed0", np.zeros(600), done=True)
    make_run(res / "syn" / "maddpg" / "seed1", np.zeros(250), done=False)  # a run cut off by the session end
    (res / "syn" / "eval.json").write_text(json.dumps({
        "episodes": 100, "seed": 1,
        "baselines": {"idle": {"win_rate": 0.9, "draw_rate": 0, "red_return": -6.0, "blue_return": -9.0,
                               "episodes": 100}},
        "trained": {f"cm-maddpg/seed{k}": {"random": {"win_rate": 0.5 + 0.1 * k}, "scripted": {"win_rate": 0.1}}
                    for k in range(3)}}))  # fmt: skip
    return proto, res


def test_tables(setup: tuple[Path, Path], tmp_path: Path) -> None:
    proto, res = setup
    doc = tmp_path / "RESULTS.md"
    doc.write_text(
        "# Results\n\nprose that must stay\n\n<!-- BEGIN syn:table4 -->\nold\n<!-- END syn:table4 -->\n"
    )
    assert (
        report.main(["--protocol", str(proto), "--results", str(res), "--doc", str(doc), "--no-figures"]) == 0
    )
    text = doc.read_text()
    assert "prose that must stay" in text and "\nold\n" not in text
    t4 = text.split("<!-- BEGIN syn:table4 -->")[1].split("<!-- END syn:table4 -->")[0]
    # cm-maddpg: the last 1/6 (100 episodes) are all wins in every seed; paper's 0.97 beside it
    assert "| cm-maddpg | 3 | 600 | 1.00 ± 0.00 | 0.60 ± 0.25 (3) | 3.00 ± 0.00 |" in t4
    assert "| 0.97 | 1.08 |" in t4
    # maddpg: seed 1 stopped at 250 episodes; the table says so instead of hiding it
    assert "| maddpg | 2 | 250/600 of 600 |" in t4
    assert "idle) already wins 90%" in t4 and "(last 100 of 600;" in t4
    conv = text.split("<!-- BEGIN syn:convergence -->")[1]
    assert "| cm-maddpg | 440 / 440 / 440 (3/3) | 480 / 480 / 480 (3/3) | 490 / 490 / 490 (3/3) |" in conv
    assert "| maddpg | n.r. / n.r. (0/2) |" in conv
    assert "W200 >= idle baseline (0.900)" in conv and "(3/3) | 480 / 480 / 480 (3/3) | > 0.95" in conv
    assert "no (resumable)" in text.split("<!-- BEGIN syn:runs -->")[1]
    # regenerating replaces the blocks instead of appending them again
    assert (
        report.main(["--protocol", str(proto), "--results", str(res), "--doc", str(doc), "--no-figures"]) == 0
    )
    assert doc.read_text().count("<!-- BEGIN syn:table4 -->") == 1


def test_figures_are_written_and_small(setup: tuple[Path, Path], tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    proto, res = setup
    figs = tmp_path / "figs"
    assert report.main(["--protocol", str(proto), "--results", str(res), "--doc", str(tmp_path / "R.md"),
                        "--figures", str(figs)]) == 0  # fmt: skip
    names = sorted(p.name for p in figs.glob("*.png"))
    assert names == ["syn_fig1_overlay.png", "syn_fig1_panels.png", "syn_rewards_cm-maddpg.png",
                     "syn_rewards_maddpg.png"]  # fmt: skip
    assert all(0 < (figs / n).stat().st_size < 150_000 for n in names)
