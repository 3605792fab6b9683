"""How a swarm runs: the supervisor that starts a SwarmConfig's processes, hands each its keyring, relays
their output, and stops them.

Process handling, and why:
- every child is started from the install tree exactly as ``ros2 run PKG EXE`` would (its prefix from
  ament_index), in a session of its own, so that the terminal's Ctrl-C reaches only the swarm and the swarm
  stops the children in order; on Linux each child also gets PR_SET_PDEATHSIG=SIGTERM, so that even a
  swarm killed with SIGKILL leaves no orphan nodes behind;
- each child's output is prefixed with its name (``[arena1/adv2] ...``);
- children get OPENBLAS_NUM_THREADS, OMP_NUM_THREADS and MKL_NUM_THREADS = 1 unless the environment sets
  them (``uav_duel_sim.threads``): one BLAS thread per node, or their spinning threads starve each other;
- Ctrl-C / SIGTERM: SIGINT to every child's process group, SIGKILL after ``grace_s``, every child reaped;
- a child that dies unexpectedly is reported with its exit code; ``on_failure: stop`` stops the swarm,
  ``continue`` keeps the rest flying; either way the swarm then exits 1. ``restart`` (as ROS 2 launch's
  ``respawn``): a dead agent is started again with the same command line and its own keyring after
  ``restart_delay_s``, doubling with each restart of it; an agent dead again after ``restart_limit`` restarts
  stops the swarm (exit 1), and any other child's death stops it as with ``stop``. An agent restarted is a
  new incarnation for the freshness rules (uav_duel_sim.auth.Freshness); the arena defaults its missing
  steps (counted). A swarm whose restarts all came back exits 0;
- the swarm exits (0) when every arena has finished its episodes (exit code 0);
- keys (uav_duel_sim.auth, docs/faults.md): before the first child starts, the swarm makes a fresh key set
  for the run (a new run id, the per-UAV and per-arena keys, the learner's Ed25519 key pair) in an
  owner-only key directory (``keys_dir``: the demo's and ``make swarm``'s run directory; else a temporary
  one) and hands each child the path of its own keyring in ``UAV_DUEL_KEYRING``: each
  node gets only the keys ``keys.key_needs`` names for it (the learner its private key, the recorder
  nothing). When the run ends its keyrings are deleted (a temporary directory with them): no key of a run
  outlives it. Every protocol node refuses to start without its keys (``require_auth``, fail closed);
  ``--insecure`` makes no keys and sets ``UAV_DUEL_INSECURE=1`` for the children, which turns that default
  off (with a warning on every start): the one way out.
"""

from __future__ import annotations

import contextlib
import logging
import os
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import IO, Any

from uav_duel_sim import auth
from uav_duel_sim.threads import pin_env

from .keys import make_keys
from .spec import ProcessSpec, SwarmConfig, SwarmFileError

# One logger for the whole swarm runner, by name: the demo and `make swarm` send its lines to swarm.log.
log = logging.getLogger("uav_duel_agents.swarm")


def executable_path(package: str, executable: str) -> Path:
    """What `ros2 run PACKAGE EXECUTABLE` runs: <prefix>/lib/<package>/<executable> (prefix from ament_index)."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        prefix = get_package_prefix(package)
    except PackageNotFoundError:
        raise SwarmFileError(
            f"package {package} is not installed (source setup/env.sh, or build the workspace)"
        ) from None
    path = Path(prefix) / "lib" / package / executable
    if not os.access(path, os.X_OK):
        raise SwarmFileError(f"{path}: executable {executable} of package {package} is missing")
    return path


# --- running the swarm --------------------------------------------------------------------------------
def _pdeathsig() -> Callable[[], None] | None:
    """A preexec_fn making the child get SIGTERM when the swarm dies (Linux), else None."""
    if not sys.platform.startswith("linux"):
        return None
    import ctypes

    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    pr_set_pdeathsig = 1

    def preexec() -> None:
        prctl(pr_set_pdeathsig, signal.SIGTERM, 0, 0, 0)

    return preexec


class _Child:
    def __init__(self, spec: ProcessSpec, argv: list[str], env: Mapping[str, str], restarts: int = 0) -> None:
        self.spec = spec
        self.argv = argv
        self.env = dict(env)
        self.restarts = restarts  # how many times this process was restarted before this one
        self.popen = subprocess.Popen(
            argv,
            env=dict(env),
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            start_new_session=True,  # its own process group: signals reach the node and anything it started
            preexec_fn=_pdeathsig(),
        )
        self.reader: threading.Thread | None = None
        self.reported = False

    @property
    def pid(self) -> int:
        return self.popen.pid

    def signal_group(self, sig: int) -> None:
        with contextlib.suppress(ProcessLookupError):  # the group is gone already
            os.killpg(self.popen.pid, sig)


class Swarm:
    """Runs the processes of a SwarmConfig (see the module docstring for the behaviour)."""

    def __init__(
        self,
        config: SwarmConfig,
        out: IO[str] | None = None,
        env: Mapping[str, str] | None = None,
        resolve: Callable[[str, str], str | os.PathLike[str]] = executable_path,
        keys_dir: str | os.PathLike[str] | None = None,
        insecure: bool = False,
    ) -> None:
        self.config = config
        self.keys_dir = None if keys_dir is None else Path(keys_dir)
        self.insecure = insecure
        self._temp_keys: Path | None = None
        self._rings: dict[str, Path] = {}  # this run's keyring files, removed when the run ends
        self.resolve = resolve  # (package, executable) -> path; executable_path = what `ros2 run` runs
        self.out = out or sys.stdout
        self.env = dict(os.environ if env is None else env)
        self.env.setdefault("PYTHONUNBUFFERED", "1")
        # One BLAS/OpenMP thread per node (unless set): spinning BLAS threads of several nodes starve each
        # other on a few cores (uav_duel_sim.threads); the nodes' own guard does the same for `ros2 run`.
        pin_env(self.env)
        self.children: list[_Child] = []
        self._lock = threading.Lock()
        self._stop_signal: int | None = None
        self.failed: list[str] = []
        self.restarted: dict[str, int] = {}  # process name -> restarts (on_failure: restart)
        self._due: list[tuple[float, _Child]] = []  # dead children to start again: (monotonic time, the dead)

    def _write(self, text: str) -> None:
        with self._lock:
            self.out.write(text)
            self.out.flush()

    def _pump(self, child: _Child) -> None:
        prefix = f"[{child.spec.name}] "
        stream = child.popen.stdout
        assert stream is not None
        for raw in iter(stream.readline, b""):
            self._write(prefix + raw.decode("utf-8", "replace").rstrip("\n") + "\n")
        stream.close()

    def start(self) -> None:
        """Resolve every executable first (nothing starts if one is missing), then start all children."""
        argvs = [spec.argv(self.resolve(spec.package, spec.executable)) for spec in self.config.processes]
        rings = self._rings = self._make_keys()
        try:
            for spec, argv in zip(self.config.processes, argvs, strict=True):
                env = dict(self.env)
                env.pop(auth.KEYRING_ENV, None)  # only the keyring of this run and child
                # fail closed (require_auth) unless --insecure: the one way out, said by this run, not inherited
                env.pop(auth.INSECURE_ENV, None)
                if self.insecure:
                    env[auth.INSECURE_ENV] = "1"
                if spec.name in rings:
                    env[auth.KEYRING_ENV] = str(rings[spec.name])
                child = _Child(spec, argv, env)
                self.children.append(child)
                log.info("started %s (pid %d): %s", spec.name, child.pid, shlex.join(argv))
        finally:
            # Readers start after the last fork, so that no thread runs while a child's preexec_fn does.
            for child in self.children:
                child.reader = threading.Thread(target=self._pump, args=(child,), daemon=True)
                child.reader.start()

    def _make_keys(self) -> dict[str, Path]:
        if self.insecure:
            log.warning(
                "INSECURE: no keys for this run: actions are not authenticated and weights not signed; "
                "anything that reaches this DDS domain can fly the UAVs and feed the agents (docs/faults.md)"
            )
            return {}
        if self.keys_dir is None:
            self._temp_keys = Path(tempfile.mkdtemp(prefix="uav_duel_keys-"))  # mode 0700
        d = self.keys_dir or self._temp_keys
        assert d is not None
        rings = make_keys(self.config, d)
        log.info("keys of this run: %s (%d keyrings, owner-only)", d, len(rings))
        return rings

    def _on_signal(self, signum: int, _frame: Any) -> None:
        if self._stop_signal is None:
            self._stop_signal = signum

    def run(self) -> int:
        """Start, supervise, stop; returns the swarm's exit code (0: arenas done or stopped on request)."""
        old = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            self.start()
            return self._supervise()
        finally:
            self.stop()
            for s, handler in old.items():
                signal.signal(s, handler)
            # The run's keys are of no use after it (the next run makes new ones): none is left on disk, the
            # learner's private key included (the key directory itself stays, empty).
            for path in self._rings.values():
                path.unlink(missing_ok=True)
            if self._temp_keys is not None:
                shutil.rmtree(self._temp_keys, ignore_errors=True)

    def _supervise(self) -> int:
        arenas = [c for c in self.children if c.spec.role == "arena"]
        while True:
            if self._stop_signal is not None:
                log.info("%s: stopping the swarm", signal.Signals(self._stop_signal).name)
                return 1 if self.failed else 0
            for child in self.children:
                rc = child.popen.poll()
                if rc is None or child.reported:
                    continue
                child.reported = True
                if child.spec.role != "agent" and rc == 0:
                    # an arena done with its episodes, a learner at max_updates: finished, not failed
                    log.info("%s finished (exit code 0)", child.spec.name)
                    continue
                log.error("%s (pid %d) died unexpectedly with exit code %d", child.spec.name, child.pid, rc)
                if self.config.on_failure == "restart" and child.spec.role == "agent":
                    if child.restarts < self.config.restart_limit:
                        delay = self.config.restart_delay_s * 2**child.restarts
                        log.warning(
                            "on_failure: restart -> %s again in %.1f s (restart %d of %d)",
                            child.spec.name, delay, child.restarts + 1, self.config.restart_limit,
                        )  # fmt: skip
                        self._due.append((time.monotonic() + delay, child))
                        continue
                    log.error("%s: restarted %d times, died again", child.spec.name, child.restarts)
                self.failed.append(child.spec.name)
                if self.config.on_failure != "continue":
                    log.error("on_failure: %s -> stopping the swarm", self.config.on_failure)
                    return 1
            self._restart_due()
            if arenas and all(c.popen.poll() is not None for c in arenas):
                log.info("every arena has finished: stopping the swarm")
                return 1 if self.failed else 0
            if all(c.popen.poll() is not None for c in self.children):
                log.info("every child has exited")
                return 1 if self.failed else 0
            time.sleep(0.1)

    def _restart_due(self) -> None:
        """Start the dead children whose restart delay has passed, in place of the dead ones."""
        now, due = time.monotonic(), []
        for at, dead in self._due:
            if at > now:
                due.append((at, dead))
                continue
            child = _Child(dead.spec, dead.argv, dead.env, dead.restarts + 1)
            dead.popen.wait()
            if dead.reader is not None:
                dead.reader.join(timeout=2.0)
            self.children[self.children.index(dead)] = child
            child.reader = threading.Thread(target=self._pump, args=(child,), daemon=True)
            child.reader.start()
            self.restarted[child.spec.name] = child.restarts
            log.info("restarted %s (pid %d, restart %d)", child.spec.name, child.pid, child.restarts)
        self._due = due

    def stop(self) -> None:
        """SIGINT to every live child's process group, SIGKILL after the grace period; reap them all."""
        live = [c for c in self.children if c.popen.poll() is None]
        for child in live:
            child.signal_group(signal.SIGINT)
        deadline = time.monotonic() + self.config.grace_s
        for child in live:
            try:
                child.popen.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                log.warning(
                    "%s (pid %d) ignored SIGINT for %.1f s: SIGKILL",
                    child.spec.name,
                    child.pid,
                    self.config.grace_s,
                )
                child.signal_group(signal.SIGKILL)
                child.popen.wait()
        for child in self.children:
            child.popen.wait()  # reaped (no zombies)
            # Anything the node started in its group (it should have stopped it): no orphan survives.
            child.signal_group(signal.SIGKILL)
            if child.reader is not None:
                child.reader.join(timeout=2.0)
        if live:
            codes = ", ".join(f"{c.spec.name}={c.popen.returncode}" for c in live)
            log.info("stopped %d children (exit codes: %s)", len(live), codes)
