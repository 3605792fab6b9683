"""One `main` for every node: rclpy init, the spin loop, signals, refusals, exit code, the summary line.

A node's `main` is one call of ``run_node`` with its builder and the hooks it needs:

* start-up: `rclpy.init` with a clear error for an unusable command line or params file (exit 2);
  building the node, where each ``Refusal`` (ConfigError by default) becomes one error line and its exit
  code instead of a traceback;
* the loop: ``executor.spin_once`` until a stop signal, ``done(node)``, or the context going down;
  ``between_spins(node)`` runs before each spin (the arena's internal lockstep steps there) and returns
  that spin's timeout;
* SIGINT/SIGTERM: by default the runner's own handlers only set a flag, so the node still has a valid
  context to publish what is pending, drain, checkpoint; ``own_signals=False`` keeps rclpy's handlers
  (a node that blocks outside the executor and watches ``rclpy.ok``);
* the end: ``finish(node, stopped)`` (the node's last words; it may return the exit code), the summary
  line ``summary(node, stopped)`` at INFO, then ``close(node)`` (default: destroy it) and shutdown.
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

import rclpy
import rclpy.executors
import rclpy.experimental
from rclpy.exceptions import InvalidNamespaceException, InvalidNodeNameException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from uav_duel_sim.node_params import ConfigError

__all__ = ["EXIT_BAD_CONFIG", "EXIT_FAILURE", "EXIT_OK", "Refusal", "init_or_error", "run_node"]

EXIT_OK, EXIT_FAILURE, EXIT_BAD_CONFIG = 0, 1, 2
EXECUTORS = ("events", "single")

N = TypeVar("N", bound=Node)


@dataclass(frozen=True)
class Refusal:
    """Exceptions that mean "this node cannot run so": one log line `prefix + str(exc)`, exit `code`.

    ``running``: also while the node runs (the recorder's and replay's bag errors), not only while it is
    built. ``fatal``: logged at FATAL (the level the node used before the runner), else ERROR.
    """

    errors: tuple[type[BaseException], ...] = (ConfigError,)
    prefix: str = ""
    code: int = EXIT_BAD_CONFIG
    fatal: bool = False
    running: bool = False


def init_or_error(args: list[str] | None, logger: str, **kwargs: Any) -> bool:
    """`rclpy.init`; False, after one error line, when the command line or a params file is unusable.

    Why: rcl refuses a params file that is not YAML (or an unknown --ros-args flag) by raising RCLError out
    of rclpy.init, a traceback that names the file at its very end.
    """
    try:
        rclpy.init(args=args, **kwargs)
    except (RuntimeError, InvalidNamespaceException, InvalidNodeNameException) as exc:  # RCLError
        text = str(exc).split(", at /")[0]  # rcl appends its source locations
        rclpy.logging.get_logger(logger).error(f"bad command line or parameters file: {text}")
        return False
    return True


def _refusal(exc: BaseException, refusals: Sequence[Refusal], running: bool) -> Refusal | None:
    for r in refusals:
        if isinstance(exc, r.errors) and (r.running or not running):
            return r
    return None


def _make_executor(kind: str, node: Node) -> rclpy.executors.Executor:
    if kind == "events":
        # EventsExecutor: rclpy's default executor costs about a third of the lockstep rate.
        return rclpy.experimental.EventsExecutor(context=node.context)
    if kind == "single":
        return rclpy.executors.SingleThreadedExecutor(context=node.context)
    raise ConfigError(f"executor {kind!r} is not one of {', '.join(EXECUTORS)}")


def run_node(
    build: Callable[[], N],
    *,
    name: str,
    argv: list[str] | None = None,
    refusals: Sequence[Refusal] = (Refusal(),),
    executor: str | Callable[[N], str] = "single",
    own_signals: bool = True,
    spin_timeout: float = 0.1,
    between_spins: Callable[[N], float] | None = None,
    done: Callable[[N], bool] | None = None,
    start: Callable[[N], None] | None = None,
    after_stop: Callable[[N, rclpy.executors.Executor], None] | None = None,
    body: Callable[[N], None] | None = None,
    finish: Callable[[N, bool], int | None] | None = None,
    summary: Callable[[N, bool], str] | None = None,
    summary_logger: str | None = None,
    close: Callable[[N], None] | None = None,
) -> int:
    """Run the node that `build` makes until it is done or stopped; its exit code.

    `name`: the logger of start-up errors. `executor`: "events" | "single" (or a function of the node
    that says which). `start`: after the node joined the executor, before the first spin. `after_stop`:
    after the loop ended normally (the recorder drains there). `body`: replaces the spin loop (a node that
    works in its own loop: replay). `finish`/`summary`/`close`: see the module docstring; they run
    whenever the node was built, also after an error, and `finish` returning an int sets the exit code
    (a refusal's code wins).
    """
    argv = sys.argv if argv is None else argv
    handlers = SignalHandlerOptions.NO if own_signals else SignalHandlerOptions.ALL
    if not init_or_error(argv, name, signal_handler_options=handlers):
        return EXIT_BAD_CONFIG
    stop = threading.Event()
    if own_signals:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())
    node: N | None = None
    ex: rclpy.executors.Executor | None = None
    code: int | None = None
    refused: Refusal | None = None
    try:
        try:
            node = build()
            ex = _make_executor(executor(node) if callable(executor) else executor, node)
        except (KeyboardInterrupt, ExternalShutdownException):
            stop.set()  # rclpy's handlers (own_signals=False): stopped while starting, a clean stop
        except Exception as exc:
            if (refused := _refusal(exc, refusals, running=False)) is None:
                raise
            log = rclpy.logging.get_logger(name)
            (log.fatal if refused.fatal else log.error)(refused.prefix + str(exc))
            return refused.code
        if node is None or ex is None:
            return EXIT_OK
        ex.add_node(node)
        try:
            if start is not None:
                start(node)
            if body is not None:
                body(node)
            else:
                # Not executor.spin() nor spin_until_future_complete(): in the Jazzy wheels (rclpy 7.1.x)
                # EventsExecutor.spin() runs no callback at all and spin_until_future_complete() busy-loops,
                # while spin_once() works; a signal sets `stop`, seen within one spin's timeout.
                while not stop.is_set() and rclpy.ok(context=node.context):
                    if done is not None and done(node):
                        break
                    timeout = spin_timeout if between_spins is None else between_spins(node)
                    ex.spin_once(timeout_sec=timeout)
            if after_stop is not None and rclpy.ok(context=node.context):
                after_stop(node, ex)
        except (KeyboardInterrupt, ExternalShutdownException):
            stop.set()
        except Exception as exc:
            if (refused := _refusal(exc, refusals, running=True)) is None:
                raise
            log = rclpy.logging.get_logger(name)
            (log.fatal if refused.fatal else log.error)(refused.prefix + str(exc))
    finally:
        if node is not None:
            try:
                if finish is not None:
                    code = finish(node, stop.is_set())
                if summary is not None:
                    # Not the node's logger: the context may already be down (no rosout publisher left).
                    rclpy.logging.get_logger(summary_logger or node.get_name()).info(
                        summary(node, stop.is_set())
                    )
            finally:
                if ex is not None:
                    ex.shutdown()
                (close or Node.destroy_node)(node)
        rclpy.try_shutdown()
    if refused is not None:
        return refused.code
    return EXIT_OK if code is None else code
