"""Protocols, run planning and resumability of experiments/run_paper.py (tiny real runs of the trainer)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import paperlib as pl
import pytest
import yaml

from uav_duel_learner.config import TrainConfig

# (not `from conftest import`: with several test folders on the command line another conftest wins)
EXPERIMENTS = Path(pl.__file__).resolve().parent
TINY_LEARNER = {"updates_per_step": 0.05, "warmup_steps": 64, "batch_size": 32, "buffer_size": 4000, "k_meta": 4,
                "actor_hidden": [16], "critic_hidden": [16], "attention_head_hidden": [16]}  # fmt: skip


def write_protocol(
    path: Path, episodes: int, checkpoint_every: int = 2, algos: tuple[str, ...] = ("cm-maddpg",)
) -> Path:
    doc = {"name": "tiny", "description": "test", "algorithms": list(algos), "seeds": [0],
           "train": {"episodes": episodes, "n_envs": 2, "checkpoint_every": checkpoint_every,
                     "keep_buffer_in_checkpoint": True, "tensorboard": False},
           "learner": TINY_LEARNER, "arena": {}}  # fmt: skip
    path.write_text(yaml.safe_dump(doc))
    return path


@pytest.mark.parametrize("name", ["budget", "faithful", "budget_5v5", "dense", "vs_scripted"])
def test_committed_protocols_give_valid_trainer_configs(name: str) -> None:
    proto = pl.load_protocol(EXPERIMENTS / "protocols" / f"{name}.yaml")
    assert proto.name == name
    for algo in proto.algorithms:
        cfg = TrainConfig.from_dict(pl.run_config(proto, algo, proto.seeds[0]))
        assert cfg.algo == algo and cfg.episodes >= 1000
        assert cfg.opponent == ("scripted" if name == "vs_scripted" else "random")  # the paper's: random
    if name == "faithful":  # the paper's update ratio and K_meta, unchanged
        assert proto.learner["updates_per_step"] == 1.0 and proto.learner["k_meta"] == 1000
    if name == "budget":
        assert len(proto.seeds) >= 3 and proto.train["episodes"] >= 2000


@pytest.mark.parametrize("gen", [1, 2, 3])
def test_selfplay_generations_train_against_the_previous_one_of_their_own_algorithm_and_seed(
    gen: int,
) -> None:
    proto = pl.load_protocol(EXPERIMENTS / "protocols" / f"selfplay_g{gen}.yaml")
    prev = "budget" if gen == 1 else f"selfplay_g{gen - 1}"
    prev_proto = pl.load_protocol(EXPERIMENTS / "protocols" / f"{prev}.yaml")
    assert set(proto.algorithms) <= set(prev_proto.algorithms) and set(proto.seeds) <= set(prev_proto.seeds)
    for algo in proto.algorithms:
        for seed in proto.seeds:
            cfg = TrainConfig.from_dict(pl.run_config(proto, algo, seed))
            want = pl.run_dir("experiments/results", prev, algo, seed) / "policy.safetensors"
            assert cfg.opponent == f"policy-mirrored:{want.as_posix()}"
    # the same learner and length as the budget protocol, so generation 0 is comparable
    budget = pl.load_protocol(EXPERIMENTS / "protocols" / "budget.yaml")
    assert proto.learner == budget.learner and proto.train["episodes"] == budget.train["episodes"]


def test_protocol_errors_name_the_field(tmp_path: Path) -> None:
    p = tmp_path / "p.yaml"
    p.write_text("name: x\nalgorithms: [maddpg]\nseeds: [0]\nepisodes: 5\n")
    with pytest.raises(ValueError, match=r"unknown protocol key.*episodes"):
        pl.load_protocol(p)
    p.write_text("name: x\nalgorithms: [maddpg]\nseeds: [-1]\n")
    with pytest.raises(ValueError, match="seeds"):
        pl.load_protocol(p)
    p.write_text("name: x\nalgorithms: [maddpg]\nseeds: [0]\ntrain: {seed: 3}\n")
    with pytest.raises(ValueError, match=r"train\.seed"):
        pl.load_protocol(p)


def _csv(path: Path, episodes: list[int]) -> None:
    lines = ["episode,win,result,red_return,blue_return,updates,wall_time_s,win_rate_200"]
    lines += [f"{e},1,red,1.0,0.5,{e},{e * 0.1:.1f},1.0" for e in episodes]
    path.write_text("\n".join(lines) + "\n")


def test_truncate_csv_drops_rows_after_the_checkpoint(tmp_path: Path) -> None:
    p = tmp_path / "episodes.csv"
    _csv(p, list(range(1, 11)))
    assert pl.truncate_csv(p, 6) == 6
    data = pl.read_episodes(p)
    assert data["episode"].tolist() == [1, 2, 3, 4, 5, 6]
    assert pl.truncate_csv(tmp_path / "missing.csv", 3) == 0


def test_read_episodes_refuses_duplicates_and_ignores_a_half_line(tmp_path: Path) -> None:
    p = tmp_path / "episodes.csv"
    _csv(p, [1, 2, 3, 2, 3])  # a resumed run whose CSV was not cut back
    with pytest.raises(ValueError, match="exactly once"):
        pl.read_episodes(p)
    _csv(p, [1, 2])
    with p.open("a") as f:
        f.write("3,1,re")  # the writer was killed mid-line
    assert pl.read_episodes(p)["episode"].tolist() == [1, 2]


def test_plan_run(tmp_path: Path) -> None:
    rdir = tmp_path / "run"
    assert pl.plan_run(rdir, 10).action == "fresh"
    (rdir / "checkpoints" / "ckpt-0000004").mkdir(parents=True)
    (rdir / "checkpoints" / "ckpt-0000004" / "state.json").write_text("{}")
    (rdir / "checkpoints" / "ckpt-0000008").mkdir()  # no state.json: incomplete, ignored
    (rdir / "checkpoints" / ".ckpt-0000012.tmp").mkdir()  # a write in progress, ignored
    plan = pl.plan_run(rdir, 10)
    assert (plan.action, plan.episode, plan.checkpoint.name) == ("resume", 4, "ckpt-0000004")
    (rdir / "done.json").write_text(json.dumps({"episodes": 10}))
    assert pl.plan_run(rdir, 10).action == "skip"
    assert pl.plan_run(rdir, 20).action == "resume"  # the protocol was made longer


def _run_paper(*args: str) -> int:
    import run_paper

    return run_paper.main(list(args))


@pytest.mark.slow
def test_sigterm_stops_the_runner_and_the_rerun_resumes_then_skips(tmp_path: Path) -> None:
    """Two real trainer processes: one stopped by SIGTERM mid-run, one resuming it to the end."""
    res = tmp_path / "results"
    proto = write_protocol(tmp_path / "p.yaml", episodes=400, checkpoint_every=4, algos=("maddpg",))
    rdir = res / "tiny" / "maddpg" / "seed0"
    proc = subprocess.Popen([sys.executable, str(EXPERIMENTS / "run_paper.py"), "--protocol", str(proto),
                             "--results", str(res)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT)  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        while pl.latest_checkpoint(rdir) is None:
            assert proc.poll() is None, proc.stdout.read().decode()
            assert time.monotonic() < deadline, "no checkpoint within 120 s"
            time.sleep(0.1)
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, out.decode()
    assert not (rdir / "done.json").exists()
    left = subprocess.run(["pgrep", "-f", f"--out {rdir}"], capture_output=True, text=True).stdout.split()
    assert [p for p in left if int(p) != os.getpid()] == []  # the trainer went with the runner
    ck, at = pl.latest_checkpoint(rdir)
    assert 4 <= at < 400
    # The killed trainer may have logged episodes after `at`; the rerun must cut them and log them again.
    proto = write_protocol(tmp_path / "p.yaml", episodes=at + 4, checkpoint_every=4, algos=("maddpg",))
    assert _run_paper("--protocol", str(proto), "--results", str(res)) == 0
    assert f"--resume {ck}" in (rdir / "train.log").read_text()
    assert not (rdir / "episodes.csv").exists()  # a finished run's log is kept compressed
    data = pl.read_episodes(rdir / "episodes.csv.gz")  # raises if an episode appears twice
    assert data["episode"].tolist() == list(range(1, at + 5))
    done = json.loads((rdir / "done.json").read_text())
    assert done["episodes"] == at + 4 and (rdir / "policy.safetensors").is_file()
    assert [p.name for p in (rdir / "checkpoints").iterdir()] == [f"ckpt-{at + 4:07d}"]  # older ones pruned
    mtime = (rdir / "episodes.csv.gz").stat().st_mtime_ns
    assert _run_paper("--protocol", str(proto), "--results", str(res)) == 0
    assert (rdir / "episodes.csv.gz").stat().st_mtime_ns == mtime  # finished: skipped, not retrained
