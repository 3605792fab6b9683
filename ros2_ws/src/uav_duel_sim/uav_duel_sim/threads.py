"""One BLAS / OpenMP thread per node process: the variables, the guard and what the process really got.

Why: numpy's OpenBLAS splits a matmul over threads from ~128 rows on, and its threads spin while they
wait. Six batched agents and an arena on two cores then starve each other: a probe of the batched
lockstep fell from 154 to 25 steps/s at N = 128 (docs/arena-node.md, "Threads"). A node does one small
piece of work per message, so one thread per process is the right size; the OS schedules the processes.

The variables only act when the libraries load (OpenBLAS reads OPENBLAS_NUM_THREADS when numpy is first
imported), so the guard must run before numpy: the node executables' entry points are `pinned_main`
wrappers (each package's ``__init__``), and the swarm runner gives its children the same environment
(`pin_env`). A value the user set wins. This module imports nothing heavy (no numpy, no rclpy).
"""

from __future__ import annotations

import contextlib
import ctypes
import importlib
import logging
import os
import sys
from collections.abc import Callable, Iterator, MutableMapping

log = logging.getLogger(__name__)

# OpenBLAS (numpy's BLAS), OpenMP (torch, and OpenBLAS builds that use it), MKL (torch's BLAS on x86).
THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
# get_num_threads of the OpenBLAS builds numpy ships (scipy-openblas, 64-bit ints) and of a plain one.
_GET_THREADS = (
    "scipy_openblas_get_num_threads64_",
    "openblas_get_num_threads64_",
    "openblas_get_num_threads",
)


def pin_env(env: MutableMapping[str, str]) -> MutableMapping[str, str]:
    """Set every THREAD_VARS entry of `env` to "1" unless it is set already (the user's choice wins)."""
    for name in THREAD_VARS:
        env.setdefault(name, "1")
    return env


def pin_blas_threads() -> None:
    """The guard: pin this process's environment before numpy / torch load (a no-op for what is loaded)."""
    if "numpy" in sys.modules:  # too late for OpenBLAS: say so instead of pretending
        log.warning("numpy is already imported: its BLAS thread count is what it was at import")
    pin_env(os.environ)


def blas_threads() -> int:
    """Threads numpy's OpenBLAS uses in this process (its own get_num_threads), or -1 if it cannot tell."""
    fn = _openblas_call("get_num_threads")
    if fn is None:
        return -1
    fn.restype = ctypes.c_int
    return int(fn())


def _openblas_call(prefix: str) -> Callable[..., int] | None:
    """numpy's OpenBLAS function `<prefix>` of the loaded library (scipy-openblas or a plain build)."""
    import numpy  # noqa: F401  (loads OpenBLAS if it is not loaded yet)

    try:
        with open("/proc/self/maps", encoding="utf-8") as fh:
            libs = {line.split()[-1] for line in fh if "openblas" in line.lower() and "/" in line}
    except OSError:
        return None
    for path in sorted(libs):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for symbol in (f"scipy_openblas_{prefix}64_", f"openblas_{prefix}64_", f"openblas_{prefix}"):
            fn = getattr(lib, symbol, None)
            if fn is not None:
                return fn
    return None


@contextlib.contextmanager
def one_blas_thread() -> Iterator[None]:
    """Run a block with numpy's OpenBLAS on one thread (restored after), for a process that was not pinned
    at start: many small matmuls of a few hundred rows (evaluation games) ran ~10x slower with its threads
    spinning on 2 busy cores (uav_duel_learner.panel). A no-op when the library cannot be reached."""
    get, put = _openblas_call("get_num_threads"), _openblas_call("set_num_threads")
    if get is None or put is None:
        yield
        return
    get.restype = ctypes.c_int
    before = int(get())
    put(ctypes.c_int(1))
    try:
        yield
    finally:
        put(ctypes.c_int(before))


def pinned_main(module: str, func: str = "main") -> Callable[[], int]:
    """An entry point that pins the threads, then imports `module` and runs its `func` (a node's main)."""

    def entry() -> int:
        pin_blas_threads()
        return getattr(importlib.import_module(module), func)()

    entry.__name__ = entry.__qualname__ = f"pinned_{module.rsplit('.', 1)[-1]}_{func}"
    return entry
