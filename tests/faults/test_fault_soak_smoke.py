"""benchmarks/soak.py, shortened: two arenas with six agents each feeding one learner, every batch counted.

The real soak runs for ten minutes (docs/faults.md has its figures); here it runs for 20 s so that the
script itself cannot rot and its delivery check (every reliable TransitionBatch an arena published is
received by the learner, none lost, no process died: exit status 0) is exercised on every CI run.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_soak_for_20_s_every_batch_arrives_and_every_process_lives(tmp_path: Path) -> None:
    out = tmp_path / "soak.json"
    cmd = [sys.executable, str(REPO / "benchmarks" / "soak.py"), "--arenas", "2", "--duration", "20",
           "--sample", "5", "--warmup", "5", "--t-max", "50", "--json", str(out)]  # fmt: skip
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=280)
    log = run.stdout + run.stderr
    assert run.returncode == 0, log
    summary = json.loads(out.read_text())["summary"]
    sent = sum(summary["sent"].values())
    assert sent > 0, log  # the arenas did run: 50-step episodes, one batch each
    assert summary["learner"]["batches_received"] == sent and summary["learner"]["batches_lost"] == 0, log
    assert sum(summary["monitor_received"].values()) == sent, log  # the script's own count agrees
    for ns in ("/soak1", "/soak2"):
        assert summary[f"rate{ns}"]["min"] > 0, log  # each arena stepped in every interval
    assert {"learner", "soak1/arena", "soak2/adv1"} <= set(summary["rss"]), log
