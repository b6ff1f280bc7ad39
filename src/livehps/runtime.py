"""Process-wide settings that make PyTorch fast on CPU.

glibc serves every allocation over 128 KiB-32 MiB (its adaptive mmap threshold) with a fresh
``mmap`` and returns it on free, so each large activation of a training step is page-faulted in
anew: on this project's 2-core machine a ReLU over a (131072, 128) float32 tensor took 47 ms
instead of 5 ms, and a small PointNet's forward and backward 453 ms instead of 264 ms
(``bench/train.py`` gives the stage figures). Keeping freed memory in the heap removes the faults;
the cost is that a process keeps its peak heap until it exits.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools

M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3  # <malloc.h>


@functools.cache
def keep_freed_memory() -> bool:
    """Serve large allocations from the heap and never trim it (glibc ``mallopt``); True when set,
    False where the C library is not glibc (then nothing changes). Idempotent."""
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    # 1 GiB; a C library that refuses it gets glibc's older cap (32 MiB)
    threshold_set = mallopt(M_MMAP_THRESHOLD, 1 << 30) == 1 or mallopt(M_MMAP_THRESHOLD, 32 << 20) == 1
    return threshold_set and mallopt(M_TRIM_THRESHOLD, (1 << 31) - 1) == 1
