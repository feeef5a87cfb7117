"""glibc's allocator set up so that a long-running node's memory stays flat.

Every plan a node receives, builds or records is a few megabytes of
buffers of its own size, allocated and freed by several threads (the
executor's, numba's, the controller's plan intake). With glibc's
defaults each thread gets an arena of its own (up to 8 per core) and the
threshold above which a buffer is mapped (and unmapped when freed) rises
with every large buffer freed, so plan-sized buffers come from the arenas'
heaps and leave them fragmented: a planner answering about 20 re-plans a
minute grew by about 1 MB/min. With at most two arenas and a fixed
mapping threshold of 128 KiB the same run stays flat
(``bench/soak_bench.py``, docs/faults.md).

Each setting is left to the environment where the environment names it
(``MALLOC_ARENA_MAX``, ``MALLOC_MMAP_THRESHOLD_``: glibc reads them at
start-up). Other C libraries are left alone.
"""

from __future__ import annotations

import ctypes
import os

#: mallopt's parameters (malloc.h)
M_MMAP_THRESHOLD = -3
M_ARENA_MAX = -8

#: (environment variable, mallopt parameter, value)
SETTINGS = (('MALLOC_ARENA_MAX', M_ARENA_MAX, 2),
            ('MALLOC_MMAP_THRESHOLD_', M_MMAP_THRESHOLD, 128 * 1024))


def limit_heap_growth(environ=os.environ) -> dict:
    """Applies :data:`SETTINGS` through glibc's ``mallopt``, except those
    ``environ`` sets; returns {variable: value} of what it applied (empty
    where the C library has no ``mallopt``)."""
    try:
        mallopt = ctypes.CDLL(None).mallopt     # the process's own libc
    except (OSError, AttributeError):
        return {}
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    applied = {}
    for variable, parameter, value in SETTINGS:
        if variable not in environ and mallopt(parameter, value) == 1:
            applied[variable] = value
    return applied
