"""setup/setup.sh fails loudly, naming the step, and leaves no half-finished state behind."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SETUP = REPO / "setup" / "setup.sh"
TOOLS = [
    "bash",
    "dirname",
    "sha256sum",
    "cut",
    "cat",
    "mkdir",
    "rm",
    "grep",
    "find",
    "sort",
    "xargs",
    "touch",
]


def run_setup(env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["bash", str(SETUP)], env=env, capture_output=True, text=True, timeout=600)


def test_no_suitable_python_names_the_step(tmp_path: Path) -> None:
    # A PATH whose only python3 is too old (a fake that reports 3.9).
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    for tool in TOOLS:
        os.symlink(shutil.which(tool), bin_dir / tool)
    fake = bin_dir / "python3"
    fake.write_text("#!/bin/bash\nexit 1\n")  # fails the 3.10-3.13 check, like a 3.9 would
    fake.chmod(0o755)
    env = {"PATH": str(bin_dir), "HOME": str(tmp_path), "UAV_DUEL_VENV": str(tmp_path / "venv")}
    res = run_setup(env)
    assert res.returncode != 0
    assert "FAILED at step 'find Python 3.10-3.13'" in res.stderr
    assert not (tmp_path / "venv").exists()


def test_a_package_that_does_not_install_fails_and_leaves_no_stamp(tmp_path: Path) -> None:
    reqs = tmp_path / "requirements.txt"
    reqs.write_text("uav-duel-no-such-package-xyz==0.0.1\n")
    env = dict(os.environ, UAV_DUEL_VENV=str(tmp_path / "venv"), UAV_DUEL_REQUIREMENTS=str(reqs))
    res = run_setup(env)
    assert res.returncode != 0
    assert "FAILED at step 'install" in res.stderr
    assert not (tmp_path / "venv" / ".uav_duel" / "requirements").exists()  # next run retries
