"""`.ci/rehearse` with a stub `.ci/run`: its arguments, its refusals, its clones and its busy neighbour.

The real `.ci/run` takes the whole suite's time; the stub stands in for it in a throwaway repository, so
these tests check the script's own logic in about a second.
"""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

import pytest

REHEARSE = Path(__file__).resolve().parents[1] / ".ci" / "rehearse"
# The stub counts its runs in $STUB_COUNT and fails (exit 3) on run number $STUB_FAIL_AT.
STUB = """#!/usr/bin/env bash
n=$(( $(cat "$STUB_COUNT" 2>/dev/null || echo 0) + 1 ))
echo "$n" > "$STUB_COUNT"
echo "$PWD" >> "$STUB_COUNT.dirs"
echo "venv=${UAV_DUEL_VENV-unset} domain=${ROS_DOMAIN_ID-unset}" >> "$STUB_COUNT.env"
if [ "$n" = "${STUB_FAIL_AT:-0}" ]; then echo "1 failed, 2 passed in 0.02s"; exit 3; fi
echo "3 passed in 0.01s"
"""
GIT = ["git", "-c", "user.name=rehearse test", "-c", "user.email=rehearse@example.com"]


@pytest.fixture
def repo(tmp_path: Path) -> Path:
    root = tmp_path / "repo"
    (root / ".ci").mkdir(parents=True)
    (root / ".ci" / "run").write_text(STUB)
    (root / ".ci" / "run").chmod(0o755)
    (root / "README.md").write_text("stub\n")
    subprocess.run([*GIT, "init", "-q", str(root)], check=True)
    subprocess.run([*GIT, "-C", str(root), "add", "."], check=True)
    subprocess.run([*GIT, "-C", str(root), "commit", "-qm", "stub"], check=True)
    return root


def rehearse(tmp_path: Path, *args: str, fail_at: int = 0) -> subprocess.CompletedProcess[str]:
    env = {
        **os.environ,
        "TMPDIR": str(tmp_path),
        "STUB_COUNT": str(tmp_path / "count"),
        "STUB_FAIL_AT": str(fail_at),
    }
    return subprocess.run(
        ["bash", str(REHEARSE), *args], capture_output=True, text=True, env=env, timeout=120
    )


def stub_runs(tmp_path: Path) -> list[str]:
    dirs = tmp_path / "count.dirs"
    return dirs.read_text().splitlines() if dirs.exists() else []


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return Path(f"/proc/{pid}").exists() and "zombie" not in Path(f"/proc/{pid}/status").read_text()


def test_runs_in_fresh_clones_reports_and_cleans_up(repo: Path, tmp_path: Path) -> None:
    res = rehearse(tmp_path, "--runs", "2", str(repo))
    assert res.returncode == 0, res.stderr
    dirs = stub_runs(tmp_path)
    assert (
        len(dirs) == 2 and len(set(dirs)) == 2 and all(str(repo) not in d for d in dirs)
    )  # two fresh clones
    assert all(not Path(d).exists() for d in dirs)  # removed at exit
    head = subprocess.run(
        ["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True, text=True
    ).stdout
    assert f"run 2/2 of {head.strip()}" in res.stdout
    assert len(re.findall(r"run \d/2: 3 passed in 0\.01s", res.stdout)) == 2
    assert len(re.findall(r"wall [0-9.]+ s, load average [0-9.]+ [0-9.]+ [0-9.]+, exit 0", res.stdout)) == 2
    (busy,) = re.findall(r"busy loop pid\(s\) (\d+)", res.stdout)
    assert not alive(int(busy))  # the trap killed the busy neighbour


def test_stops_at_the_first_failure_with_its_exit_code(repo: Path, tmp_path: Path) -> None:
    res = rehearse(tmp_path, "--runs", "4", "--busy", "0", str(repo), fail_at=2)
    assert res.returncode == 3, res.stdout + res.stderr
    assert len(stub_runs(tmp_path)) == 2  # runs 3 and 4 did not start
    assert "run 2/4: 1 failed, 2 passed in 0.02s" in res.stdout and "exit 3" in res.stdout
    assert "busy loop" not in res.stdout


def test_keep_leaves_the_clone(repo: Path, tmp_path: Path) -> None:
    res = rehearse(tmp_path, "--keep", "--busy", "0", str(repo))
    assert res.returncode == 0, res.stderr
    (clone,) = stub_runs(tmp_path)
    assert (Path(clone) / ".ci" / "run").exists() and f"kept {clone}" in res.stdout


def test_uncommitted_changes_are_refused_untracked_files_named(repo: Path, tmp_path: Path) -> None:
    (repo / "README.md").write_text("changed\n")
    res = rehearse(tmp_path, str(repo))
    assert res.returncode == 2 and "uncommitted changes" in res.stderr and "README.md" in res.stderr
    subprocess.run(["git", "-C", str(repo), "add", "README.md"], check=True)
    res = rehearse(tmp_path, str(repo))  # staged is not committed either
    assert res.returncode == 2 and "uncommitted changes" in res.stderr
    assert stub_runs(tmp_path) == []
    subprocess.run(["git", "-C", str(repo), "reset", "-q", "--hard"], check=True)
    (repo / "new_test.py").write_text("")  # untracked: named, not refused, and not in the clone
    res = rehearse(tmp_path, "--busy", "0", str(repo))
    assert (
        res.returncode == 0
        and "untracked files are not in the clone" in res.stderr
        and "new_test.py" in res.stderr
    )
    assert len(stub_runs(tmp_path)) == 1 and "3 passed" in res.stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--runs", "0"], "--runs must be a whole number >= 1 (got '0')"),
        (["--runs", "two"], "--runs must be a whole number >= 1 (got 'two')"),
        (["--runs"], "--runs needs a number"),
        (["--busy", "-1"], "--busy must be a whole number >= 0"),
        (["--bogus"], "unknown option --bogus"),
        (["{tmp}/nowhere"], "no such directory: "),
        (["{tmp}"], "not a git repository: "),
        (["{tmp}", "{tmp}"], "one repository at most"),
    ],
)
def test_bad_arguments_and_unknown_paths_are_refused(tmp_path: Path, args: list[str], message: str) -> None:
    (tmp_path / "plain").mkdir()
    res = rehearse(tmp_path, *[a.replace("{tmp}", str(tmp_path / "plain")) for a in args])
    assert res.returncode == 2 and message in res.stderr, res.stderr
    assert stub_runs(tmp_path) == []


def test_a_closed_output_pipe_still_kills_the_busy_loop(repo: Path, tmp_path: Path) -> None:
    """`.ci/rehearse | head -1`: the script dies of the closed pipe and its busy neighbour with it."""
    env = {**os.environ, "TMPDIR": str(tmp_path), "STUB_COUNT": str(tmp_path / "count")}
    proc = subprocess.Popen(["bash", str(REHEARSE), str(repo)], stdout=subprocess.PIPE, text=True, env=env)
    assert proc.stdout is not None
    first = proc.stdout.readline()
    proc.stdout.close()  # the next line written (the run's) finds no reader
    assert proc.wait(timeout=120) != 0
    (busy,) = re.findall(r"busy loop pid\(s\) (\d+)", first)
    assert not alive(int(busy))


def test_the_clone_runs_without_this_projects_environment(
    tmp_path: Path, repo: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A newcomer has no UAV_DUEL_VENV (it would reuse this checkout's venv) and no ROS settings.
    monkeypatch.setenv("UAV_DUEL_VENV", "/somewhere/.venv")
    monkeypatch.setenv("ROS_DOMAIN_ID", "7")
    out = rehearse(tmp_path, "--busy", "0", str(repo))
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "count.env").read_text().splitlines() == ["venv=unset domain=unset"]
