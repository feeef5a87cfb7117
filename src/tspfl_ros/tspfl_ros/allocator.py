"""glibc's allocator settings under which a long-running node's memory
stays flat, for the environment of the processes that run the nodes.

Every plan a node receives, builds or records is a few megabytes of
buffers of its own size, allocated and freed by several threads (the
executor's, numba's, the controller's plan intake). Under glibc's
defaults each thread may get an arena of its own and the threshold above
which a buffer is mapped (and unmapped when freed) rises with every large
buffer freed, so plan-sized buffers come from the arenas' heaps and leave
them fragmented: in a 14-minute soak answering about 20 re-plans a
minute the planner grew by 1.1 to 1.6 MB/min and the controller by 0.7 to
1.0. Started with at most two arenas and a fixed mapping threshold of
128 KiB the same run stayed flat (``bench/soak_bench.py``; figures in
docs/benchmarks.md). glibc reads the settings from the environment at
start-up; set later from inside the process (``mallopt``) they did not
help, so they are given to the processes' environment: ``tspfl_bringup``
starts its children with them.
"""

from __future__ import annotations

from typing import Mapping

#: variable -> value (glibc's names; a value the environment already has
#: is kept)
SETTINGS = {'MALLOC_ARENA_MAX': '2', 'MALLOC_MMAP_THRESHOLD_': '131072'}


def environment(base: Mapping[str, str]) -> dict:
    """``base`` with :data:`SETTINGS` added where it does not set them."""
    return {**SETTINGS, **base}
