"""Shared fixtures. ROS tests start real node processes, each test on its own ROS_DOMAIN_ID."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from support.ros_procs import RosProcesses
from uav_duel_sim.auth import INSECURE_ENV

# The protocol nodes fail closed (require_auth: no start without this run's keys). Most tests start nodes by
# hand without keys, so the suite runs them as --insecure would; the swarm runner sets this per run (unset
# with its keys), and the fail-closed tests (tests/faults/test_fault_auth.py) clear it for the nodes they start.
os.environ.setdefault(INSECURE_ENV, "1")


@pytest.fixture
def ros(tmp_path: Path, request: pytest.FixtureRequest) -> Iterator[RosProcesses]:
    """Start node processes with `ros.run(pkg, exe, *args)`; all are stopped after the test.

    On failure the processes' logs are printed, so a red test says what the nodes said.
    """
    procs = RosProcesses(tmp_path)
    yield procs
    procs.stop_all()
    rep = getattr(request.node, "rep_call", None)
    if rep is not None and rep.failed:
        print(procs.logs())


@pytest.hookimpl(wrapper=True, tryfirst=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]):  # type: ignore[no-untyped-def]
    rep = yield
    if rep.when == "call":
        item.rep_call = rep  # type: ignore[attr-defined]
    return rep
