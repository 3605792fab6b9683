"""Keep freed memory in the process (glibc malloc), so that an update's tensors reuse warm pages.

Each learner update allocates and frees the same few-MB activations. With glibc's defaults, blocks above
the (dynamic) mmap threshold are returned to the kernel when freed and the heap's top is trimmed, so
the next update page-faults them in again: ~400-2,000 minor faults per CM-MADDPG update measured here,
and ~15% of its wall time. Fixed thresholds stop both: blocks up to 32 MiB come from the heap, and up
to 256 MiB of free heap is kept (the learner's peak is far below it). No effect on what is computed;
a no-op where the C library has no `mallopt` (not glibc).
"""

from __future__ import annotations

import ctypes
import ctypes.util

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc malloc.h
MMAP_THRESHOLD = 32 << 20
TRIM_THRESHOLD = 256 << 20


def retain_freed_memory() -> bool:
    """Set glibc's mmap and trim thresholds (see the module docstring); True where they were set."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c"))
        mallopt = libc.mallopt
    except (OSError, AttributeError, TypeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    mmap_set = bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD))
    return bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD)) and mmap_set
