"""How the demo runs: the swarm started, the start gate, the time budget, the stop at an episode boundary.

Start gate, and why: the learner needs seconds to import torch, far longer than the agents and the arena.
An arena that started at once would play its first episodes against a learner that is not listening (lost
transitions) with red agents that have no weights yet (HOLD, which wins ~90% against random blue: a fake
"start" win rate). The arena therefore waits for `start_min_subscribers` = six agents + the recorder + one
more: the demo subscribes to the arena's state only once the learner reports in and every red agent flies
the learner's first weights. So the first episodes are flown by the untrained learner policy, and the bag
and the learner see every episode.

End: by default when the minutes of the budget are nearly used up - the budget covers the whole run: what
the start-up took and REPORT_RESERVE_S for the report are taken from it, the rest is training - at the next
episode end (a round's end with N arenas): the arena is stopped first (so the bag holds whole episodes),
then the rest (the learner writes its shutdown checkpoint, the recorder closes the bag). `--episodes N`
plays exactly N episodes instead.
"""

from __future__ import annotations

import datetime as _dt
import logging
import signal
import sys
import time
from pathlib import Path
from typing import Any

from uav_duel_agents.swarm import Swarm

from .monitor import Console, DemoMonitor, fmt_s, status_line
from .spec import DemoOptions, red_names, write_run_files

log = logging.getLogger("uav_duel_learner.demo")

GATE_TIMEOUT_S = 300.0  # the learner (torch import) and the agents must be up by then
END_WAIT_S = 20.0  # after the arena stopped: time for the learner to take the last batch and result
# Of the time budget, kept for stopping, the analysis, the export and the final team's games in the core:
# measured 95-105 s after the MAPPO demo's training on 2 cores (60 s made a 10-minute run last 10:45).
REPORT_RESERVE_S = 110.0
MIN_TRAIN_S = 30.0  # training time even when the start-up ate the budget


class DemoError(RuntimeError):
    """The demo could not run to its end; the text says what failed and where its log is."""


def _tail(path: Path, lines: int = 25) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
    except OSError:
        return ""


def run_swarm(opts: DemoOptions) -> tuple[Path, dict[str, Any]]:
    """Write the run files, run the swarm to its end; (run directory, the live figures). DemoError if a node
    died or never came up."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    run_dir = (opts.out or Path("runs") / f"demo-{_dt.datetime.now().strftime('%Y%m%d-%H%M%S')}").resolve()
    if (run_dir / "bag").exists():
        raise DemoError(f"{run_dir}/bag exists already: choose another --out")
    config = write_run_files(opts, run_dir)
    swarm_log_path = run_dir / "swarm.log"
    budget = None if opts.episodes > 0 else opts.budget_minutes * 60.0
    live = sys.stdout.isatty() if opts.progress is None else opts.progress
    console = Console(live)

    # Our own signal handling: Ctrl-C ends the training early but still writes the report and the policy;
    # a second Ctrl-C stops at once.
    stop_requests: list[int] = []
    old_handlers = {
        s: signal.signal(s, lambda sig, _f: stop_requests.append(sig))
        for s in (signal.SIGINT, signal.SIGTERM)
    }
    swarm_logger = logging.getLogger("uav_duel_agents.swarm")
    with swarm_log_path.open("w") as swarm_log:
        file_handler = logging.StreamHandler(swarm_log)
        file_handler.setFormatter(logging.Formatter("[swarm] %(message)s"))
        swarm_logger.addHandler(file_handler)
        swarm_logger.propagate = False  # its start/stop lines go to swarm.log; failures are raised here
        swarm = Swarm(config, out=swarm_log, keys_dir=run_dir / "keys", insecure=opts.insecure)
        what = f"{opts.envs} arenas" if opts.envs > 1 else "one arena"
        print(f"demo: {opts.algo}, {len(config.processes)} node processes (arena of {what}, 6 agents, learner, "
              f"recorder) -> {run_dir}")  # fmt: skip
        print(f"demo: every node's output goes to {swarm_log_path}")
        t_launch = time.monotonic()
        swarm.start()  # every fork happens before rclpy starts its threads in this process
        mon = None
        try:
            rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
            mon = DemoMonitor(red_names(), batched=opts.envs > 1)
            executor = SingleThreadedExecutor()
            executor.add_node(mon)
            figures = _supervise(opts, swarm, mon, executor, console, budget, stop_requests, t_launch)
        except DemoError as e:
            console.done()
            swarm.stop()
            raise DemoError(f"{e}\n--- last lines of {swarm_log_path} ---\n{_tail(swarm_log_path)}") from None
        finally:
            console.done()
            swarm.stop()  # what is still running: SIGINT, SIGKILL after grace_s, everything reaped
            if mon is not None:
                mon.destroy_node()
            rclpy.try_shutdown()
            swarm_logger.removeHandler(file_handler)
            swarm_logger.propagate = True
            for s, h in old_handlers.items():
                signal.signal(s, h)
    codes = {c.spec.name: c.popen.returncode for c in swarm.children}
    bad = {k: v for k, v in codes.items() if v != 0}
    if bad:
        log.warning("nodes that exited non-zero at the stop: %s (see %s)", bad, swarm_log_path)
    figures["exit_codes"] = codes
    return run_dir, figures


def _supervise(
    opts: DemoOptions,
    swarm: Swarm,
    mon: DemoMonitor,
    executor: Any,
    console: Console,
    budget: float | None,
    stop_requests: list[int],
    t_launch: float,
) -> dict[str, Any]:
    """Gate, train, end at an episode boundary; returns the live figures. DemoError when a node dies."""
    arena = next(c for c in swarm.children if c.spec.role == "arena")
    phase = "gate"  # gate -> run -> ending (deadline passed: stop at the next episode end) -> done
    t_train = None
    ending_after = 0  # episodes done when the deadline passed
    gate_msg_at = 0.0
    reason = ""
    while True:
        executor.spin_once(timeout_sec=0.05)
        now = time.monotonic()
        for child in swarm.children:
            rc = child.popen.poll()
            if rc is None or (child is arena and rc == 0):
                continue
            raise DemoError(f"{child.spec.name} (pid {child.pid}) exited with code {rc} during the demo")
        if len(stop_requests) > 1:
            raise DemoError("stopped by a second Ctrl-C: no report")
        if phase == "gate":
            if mon.ready():
                mon.open_gate()
            if mon.arena_started_at is not None:
                phase, t_train = "run", mon.arena_started_at
                mon.close_gate()
                console.done()
                if budget is not None:  # what the start-up and the report reserve leave of the budget
                    budget = max(MIN_TRAIN_S, budget - (t_train - t_launch) - REPORT_RESERVE_S)
                length = f"for {fmt_s(budget)} (of {opts.budget_minutes:g} min in all)" if budget else ""
                print(
                    f"demo: learner and agents up after {now - t_launch:.0f} s; training "
                    + (length or f"for {opts.episodes} episodes")
                    + " (the first episodes are flown by the untrained policy)",
                    flush=True,
                )
            elif stop_requests:
                raise DemoError("stopped by Ctrl-C before the arena started")
            elif now - t_launch > GATE_TIMEOUT_S:
                raise DemoError(f"still waiting for {mon.waiting_for()} after {GATE_TIMEOUT_S:.0f} s")
            elif now - gate_msg_at > 10.0:
                gate_msg_at = now
                console.show(f"[demo] waiting for {mon.waiting_for()} ({now - t_launch:.0f} s)", force=True)
            continue
        assert t_train is not None
        console.show(status_line(mon, now - t_train, budget, opts.episodes))
        if arena.popen.poll() is not None:  # played its episodes (or stopped below)
            reason = reason or f"{opts.episodes} episodes played"
            break
        if phase == "run":
            if stop_requests:
                reason = "stopped by Ctrl-C"
                arena.signal_group(signal.SIGINT)
                phase = "ending"
            elif budget is not None and now - t_train >= budget:
                phase, ending_after = "ending", mon.episodes_seen
                reason = f"time budget of {opts.budget_minutes:g} min: {fmt_s(budget)} of training"
        elif phase == "ending" and mon.episodes_seen > ending_after and arena.popen.poll() is None:
            arena.signal_group(signal.SIGINT)  # right after an episode end: the bag holds whole episodes
            ending_after = 1 << 62
    t_end = time.monotonic()
    console.show(status_line(mon, t_end - t_train, budget, opts.episodes), force=True)
    console.done()
    # Let the learner take the last batch and episode result before it is stopped.
    steps = mon.arena_counters.get("steps", 0)
    deadline = time.monotonic() + END_WAIT_S
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)
        tr = mon.training
        if tr is not None and tr.episodes >= mon.episodes_seen and tr.env_steps >= steps * mon.n_envs:
            break
    tr = mon.training
    train_s = t_end - t_train
    arena_steps = int(mon.arena_counters.get("steps", 0)) * mon.n_envs
    wr, hits, k = mon.recent(1024 if opts.envs > 1 else 200)
    return {
        "algorithm": opts.algo,
        "n_envs": opts.envs,
        "reason": reason,
        "train_wall_s": round(train_s, 1),
        "startup_s": round(t_train - t_launch, 1),
        "episodes_seen": mon.episodes_seen,
        "arena_steps": arena_steps,
        "arena_actions_defaulted": int(mon.arena_counters.get("actions_defaulted", 0)),
        "arena_steps_per_s": round(arena_steps / max(train_s, 1e-9), 1),
        "opponent_phase_final": int(mon.arena_counters.get("opponent_phase", 0)),
        "training_win_rate_recent": wr,
        "training_red_hits_recent": hits,
        "training_recent_episodes": k,
        "learner_updates": int(tr.updates) if tr is not None else 0,
        "updates_per_s": round((tr.updates if tr is not None else 0) / max(train_s, 1e-9), 3),
        "learner_episodes": int(tr.episodes) if tr is not None else 0,
        "learner_env_steps": int(tr.env_steps) if tr is not None else 0,
        "learner_w200_final": float(tr.win_rate) if tr is not None else float("nan"),
        "tau_exp_final": float(tr.tau_exp) if tr is not None else float("nan"),
        "weights_version_final": int(max(tr.policy_versions))
        if tr is not None and len(tr.policy_versions)
        else 0,
        "learner_counters": dict(mon.learner_counters),
        "agent_versions_seen": {n: list(v) for n, v in mon.versions_seen.items()},
        "agent_weights_accepted": {
            n: int(c.get("weights_accepted", 0)) for n, c in mon.agent_counters.items()
        },
        "agent_weights_rejected": {
            n: int(c.get("weights_rejected", 0)) for n, c in mon.agent_counters.items()
        },
    }
