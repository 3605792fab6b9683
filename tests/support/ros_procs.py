"""Start real node processes for tests, each test on its own ROS domain, and stop them cleanly.

Executables are taken from the built workspace exactly as `ros2 run PKG EXE` would run them:
`ros2_ws/install/PKG/lib/PKG/EXE`.
"""

from __future__ import annotations

import itertools
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
INSTALL = REPO / "ros2_ws" / "install"

_domain_counter = itertools.count()


def next_domain_id() -> int:
    """A ROS_DOMAIN_ID that no other test of this run uses (1..100, offset by the pid for parallel runs)."""
    return 1 + (os.getpid() * 7 + next(_domain_counter)) % 100


def ros_env(domain_id: int, extra: dict[str, str] | None = None) -> dict[str, str]:
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["RMW_IMPLEMENTATION"] = "rmw_fastrtps_cpp"
    env["PYTHONUNBUFFERED"] = "1"
    env.update(extra or {})
    return env


def executable(pkg: str, exe: str) -> Path:
    path = INSTALL / pkg / "lib" / pkg / exe
    if not path.exists():
        raise FileNotFoundError(f"{path} is missing: run `bash setup/setup.sh` (colcon build) first")
    return path


class Proc:
    """One child process with its output captured to a log file (read it with .output())."""

    def __init__(self, argv: Sequence[str], env: dict[str, str], log: Path, name: str) -> None:
        self.name = name
        self.log = log
        self._fh = open(log, "wb")  # noqa: SIM115 - closed in stop()
        # A session of its own, so that stop() reaches the node and anything it started.
        self.popen = subprocess.Popen(
            list(argv), env=env, stdout=self._fh, stderr=subprocess.STDOUT, start_new_session=True
        )

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen.poll() is None

    def output(self) -> str:
        if not self._fh.closed:
            self._fh.flush()
        return self.log.read_text(errors="replace")

    def signal(self, sig: int) -> None:
        if self.alive():
            os.killpg(self.popen.pid, sig)

    def kill9(self) -> None:
        self.signal(signal.SIGKILL)
        self.popen.wait(10)

    def stop(self, timeout: float = 30.0) -> int | None:
        """SIGINT, then SIGKILL after `timeout`; returns the exit code.

        30 s: on the loaded two-core machine a learner took more than 10 s from its summary line to its
        exit (torch and DDS teardown), and the SIGKILL then failed a test that asserts exit code 0."""
        if self.alive():
            self.signal(signal.SIGINT)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                self.signal(signal.SIGKILL)
                self.popen.wait(10)
        self._fh.close()
        return self.popen.returncode


class RosProcesses:
    """Factory for node processes on one ROS domain; everything started is stopped at the end."""

    def __init__(self, tmp_path: Path, domain_id: int | None = None) -> None:
        self.domain_id = next_domain_id() if domain_id is None else domain_id
        self.tmp_path = tmp_path
        self.procs: list[Proc] = []

    def env(self, extra: dict[str, str] | None = None) -> dict[str, str]:
        return ros_env(self.domain_id, extra)

    def run(
        self, pkg: str, exe: str, *args: str, name: str | None = None, env: dict[str, str] | None = None
    ) -> Proc:
        """Start `ros2 run pkg exe args...`."""
        return self.start([str(executable(pkg, exe)), *args], name=name or exe, env=env)

    def python(self, *args: str, name: str, env: dict[str, str] | None = None) -> Proc:
        """Start `python args...` (a module or a test support script) with this domain's environment."""
        return self.start([sys.executable, *args], name=name, env=env)

    def start(self, argv: Sequence[str], name: str, env: dict[str, str] | None = None) -> Proc:
        log = self.tmp_path / f"{name}-{len(self.procs)}.log"
        proc = Proc(argv, self.env(env), log, name)
        self.procs.append(proc)
        return proc

    def stop_all(self) -> None:
        for proc in reversed(self.procs):
            proc.stop()

    def logs(self) -> str:
        return "\n".join(f"----- {p.name} (pid {p.pid}) -----\n{p.output()}" for p in self.procs)


def wait_for(predicate: Callable[[], bool], timeout: float, what: str, interval: float = 0.05) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(interval)
    raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}")


@contextmanager
def ros_context(domain_id: int) -> Iterator[object]:
    """An rclpy context of this test process on `domain_id` (for a test that is itself a node)."""
    import rclpy
    from rclpy.context import Context

    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    try:
        yield ctx
    finally:
        ctx.try_shutdown()
