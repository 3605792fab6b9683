"""The swarm runner's process handling: start, prefix output, finish with the arena, stop on Ctrl-C or a
dead child, and leave no process behind (every child pid, and a grandchild, checked in /proc).

Stand-ins (fake_node.py) play the nodes whose behaviour a test needs to force (an arena that finishes, a
node that ignores SIGINT or crashes); the agents are the real `ros2 run uav_duel_agents agent` processes.
The whole real system (arena + six agents from a swarm file) is in test_agent_in_arena.py.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml

from support.ros_procs import RosProcesses, wait_for

HERE = Path(__file__).resolve().parent
RUNNER = HERE / "swarm_fake_run.py"


def pid_alive(pid: int) -> bool:
    """True while the pid exists and is not a zombie (a reaped or never-reaped child both count as gone)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


class SwarmRun:
    def __init__(self, ros: RosProcesses, tmp: Path, swarm: dict[str, Any], fakes: dict[str, Any]) -> None:
        f, spec = tmp / "swarm.yaml", tmp / "fakes.json"
        f.write_text(yaml.safe_dump(swarm))
        spec.write_text(json.dumps(fakes))
        self.proc = ros.python(str(RUNNER), str(f), str(spec), name="swarm")

    def output(self) -> str:
        return self.proc.output()

    def child_pids(self) -> dict[str, int]:
        return {m[0]: int(m[1]) for m in re.findall(r"\[swarm\] started (\S+) \(pid (\d+)\)", self.output())}

    def wait_started(self, n: int, timeout: float = 60) -> dict[str, int]:
        wait_for(lambda: len(self.child_pids()) >= n, timeout, f"{n} children started\n{self.output()}")
        return self.child_pids()

    def wait_exit(self, timeout: float = 60) -> int:
        try:
            return self.proc.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"swarm still running after {timeout} s\n{self.output()}") from None


def swarm_file(episodes: int = 1, **top: Any) -> dict[str, Any]:
    data: dict[str, Any] = {
        "episodes": episodes,
        "grace_s": 2.0,
        "arenas": [{"namespace": "a1", "n_red": 1, "n_blue": 1, "red": {"policy": "scripted"}}],
    }
    data.update(top)
    return data


@pytest.mark.ros
def test_swarm_exits_when_the_arena_finishes_and_leaves_nothing(ros: RosProcesses, tmp_path: Path) -> None:
    arena_done = tmp_path / "arena.exit"
    run = SwarmRun(ros, tmp_path, swarm_file(), {"a1/arena": {"exit_when": str(arena_done)}})
    pids = run.wait_started(3)
    assert sorted(pids) == ["a1/adv1", "a1/agt1", "a1/arena"]
    wait_for(lambda: "adv1: policy scripted" in run.output(), 60, "the real agent up")
    arena_done.touch()  # the arena finishes once the real agent is up
    rc = run.wait_exit()
    out = run.output()
    assert rc == 0, out
    assert "a1/arena finished (exit code 0)" in out and "every arena has finished" in out
    assert re.search(r"^\[a1/arena\] fake arena pid \d+$", out, re.M), out  # prefixed child output
    assert re.search(r"^\[a1/adv1\] \[INFO\] .*adv1: policy scripted", out, re.M), out  # a real agent
    assert not [n for n, p in pids.items() if pid_alive(p)]


@pytest.mark.ros
def test_ctrl_c_stops_every_child_sigkills_the_stubborn_and_leaves_no_orphan(
    ros: RosProcesses, tmp_path: Path
) -> None:
    fakes = {"a1/arena": {"grandchild": "true"}, "a1/agt1": {"ignore_sigint": "true"}}
    run = SwarmRun(ros, tmp_path, swarm_file(), fakes)
    pids = run.wait_started(3)
    wait_for(lambda: "grandchild pid" in run.output() and "fake agt1" in run.output(), 30, "fakes up")
    grandchild = int(re.search(r"grandchild pid (\d+)", run.output())[1])  # type: ignore[index]
    wait_for(lambda: "adv1: policy scripted" in run.output(), 60, "the real agent up")
    os.kill(run.proc.pid, signal.SIGINT)
    rc = run.wait_exit()
    out = run.output()
    assert rc == 0, out
    assert "SIGINT: stopping the swarm" in out
    assert "a1/agt1" in out and "ignored SIGINT" in out  # SIGKILLed after grace_s
    assert not [n for n, p in pids.items() if pid_alive(p)], out
    assert not pid_alive(grandchild)  # the node's own child went with its process group


@pytest.mark.ros
def test_a_child_that_dies_is_reported_and_stops_the_swarm(ros: RosProcesses, tmp_path: Path) -> None:
    agt1_dies = tmp_path / "agt1.exit"
    run = SwarmRun(
        ros,
        tmp_path,
        swarm_file(),
        {"a1/arena": {}, "a1/agt1": {"exit_when": str(agt1_dies), "exit_code": 3}},
    )
    pids = run.wait_started(3)
    wait_for(lambda: "fake agt1" in run.output(), 30, "the fake agt1 up")
    agt1_dies.touch()
    rc = run.wait_exit()
    out = run.output()
    assert rc == 1, out
    assert re.search(r"a1/agt1 \(pid \d+\) died unexpectedly with exit code 3", out), out
    assert "on_failure: stop" in out
    assert not [n for n, p in pids.items() if pid_alive(p)], out


@pytest.mark.ros
def test_on_failure_continue_keeps_flying_and_exits_nonzero_at_the_end(
    ros: RosProcesses, tmp_path: Path
) -> None:
    agt1_dies, arena_done = tmp_path / "agt1.exit", tmp_path / "arena.exit"
    fakes = {
        "a1/agt1": {"exit_when": str(agt1_dies), "exit_code": 4},
        "a1/arena": {"exit_when": str(arena_done)},
    }
    run = SwarmRun(ros, tmp_path, swarm_file(on_failure="continue"), fakes)
    pids = run.wait_started(3)
    wait_for(lambda: "fake agt1" in run.output() and "fake arena" in run.output(), 30, "the fakes up")
    agt1_dies.touch()
    wait_for(lambda: "died unexpectedly with exit code 4" in run.output(), 30, "the death reported")
    assert run.proc.alive(), run.output()  # on_failure: continue
    arena_done.touch()  # then the arena finishes
    rc = run.wait_exit()
    out = run.output()
    assert rc == 1, out
    died, finished = out.index("died unexpectedly with exit code 4"), out.index("a1/arena finished")
    assert died < finished, out  # the swarm went on after the death, until the arena was done
    assert not [n for n, p in pids.items() if pid_alive(p)], out


@pytest.mark.ros
def test_on_failure_restart_brings_a_killed_agent_back_and_stops_after_the_limit(
    ros: RosProcesses, tmp_path: Path
) -> None:
    """As ROS 2 launch's respawn: kill -9 of an agent, it comes back (same command line and keyring) and the
    swarm ends 0 with its arena; an agent that keeps dying stops the swarm after restart_limit restarts."""
    arena_done, agt1_dies = tmp_path / "arena.exit", tmp_path / "agt1.exit"
    fakes = {
        "a1/arena": {"exit_when": str(arena_done)},
        "a1/agt1": {"exit_when": str(agt1_dies), "exit_code": 3},
    }
    top = {"on_failure": "restart", "restart_limit": 2, "restart_delay_s": 0.1}
    run = SwarmRun(ros, tmp_path, swarm_file(**top), fakes)
    pids = run.wait_started(3)
    wait_for(lambda: "fake agt1" in run.output() and "fake arena" in run.output(), 30, "the fakes up")
    os.kill(pids["a1/agt1"], signal.SIGKILL)
    back = re.compile(r"restarted a1/agt1 \(pid (\d+), restart 1\)")
    wait_for(lambda: back.search(run.output()) is not None, 30, f"agt1 restarted\n{run.output()}")
    again = int(back.search(run.output()).group(1))  # type: ignore[union-attr]
    wait_for(lambda: run.output().count("fake agt1 pid") == 2, 30, "the restarted agt1 up")
    assert again != pids["a1/agt1"] and pid_alive(again) and run.proc.alive()
    assert re.search(r"a1/agt1 \(pid \d+\) died unexpectedly with exit code -9", run.output())
    agt1_dies.touch()  # from now on agt1 dies at every start: restart 2, then the limit
    rc = run.wait_exit()
    out = run.output()
    assert rc == 1, out
    assert "restart 2 of 2" in out and "a1/agt1: restarted 2 times, died again" in out, out
    assert "on_failure: restart -> stopping the swarm" in out, out
    assert not [p for p in (*pids.values(), again) if pid_alive(p)], out
    # the same with the agent killed once and the arena then done: the swarm ends 0
    arena_done.unlink(missing_ok=True)
    agt1_dies.unlink()
    run = SwarmRun(ros, tmp_path, swarm_file(**top), fakes)
    pids = run.wait_started(3)
    wait_for(lambda: "fake agt1" in run.output(), 30, "the fake agt1 up")
    os.kill(pids["a1/agt1"], signal.SIGKILL)
    wait_for(lambda: run.output().count("fake agt1 pid") == 2, 30, f"agt1 back\n{run.output()}")
    arena_done.touch()
    assert run.wait_exit() == 0, run.output()


@pytest.mark.ros
def test_a_swarm_killed_with_sigkill_takes_its_children_along(ros: RosProcesses, tmp_path: Path) -> None:
    run = SwarmRun(ros, tmp_path, swarm_file(), {"a1/arena": {}, "a1/agt1": {}})
    pids = run.wait_started(3)
    wait_for(lambda: "fake agt1" in run.output(), 30, "fakes up")
    os.kill(run.proc.pid, signal.SIGKILL)  # no handler runs: PR_SET_PDEATHSIG does the work
    run.proc.popen.wait(10)
    wait_for(lambda: not any(pid_alive(p) for p in pids.values()), 20, f"children gone: {pids}")


def test_invalid_swarm_file_starts_nothing_and_exits_2(tmp_path: Path) -> None:
    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump({"arenas": [{"red": {"policy": "kamikaze"}}]}))
    res = subprocess.run(
        [sys.executable, "-m", "uav_duel_agents.swarm", str(f)], capture_output=True, text=True, timeout=60
    )
    assert res.returncode == 2
    assert "arenas[0].red.policy: 'kamikaze' is not one of" in res.stdout
    assert "started" not in res.stdout


def test_print_shows_the_command_lines_of_the_default_swarm() -> None:
    res = subprocess.run(
        [sys.executable, "-m", "uav_duel_agents.swarm", "--print"], capture_output=True, text=True, timeout=60
    )
    assert res.returncode == 0, res.stdout + res.stderr
    lines = res.stdout.strip().splitlines()
    assert len(lines) == 7 and lines[0].startswith("arena1/arena: ") and "lib/uav_duel_sim/arena" in lines[0]
    assert "__node:=agent_adv1" in lines[1] and "lib/uav_duel_agents/agent --ros-args" in lines[1]
