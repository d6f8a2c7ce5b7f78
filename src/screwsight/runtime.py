"""Process-wide settings for a process that runs screwsight: the ``screwsight`` command sets them.

A library must not change its host process behind its back, so nothing in
screwsight calls these on import or inside an algorithm; ``screwsight.cli.main``
(the command) and the benchmarks (which time what the command does) call
:func:`keep_freed_memory` once. A program that calls the library directly (a
ROS node locating on every teach) gets the same by calling it once at start,
or by setting glibc's ``MALLOC_MMAP_THRESHOLD_=33554432`` and
``MALLOC_TRIM_THRESHOLD_=134217728`` in its environment.
"""

from __future__ import annotations

import ctypes
import functools

__all__ = ["keep_freed_memory", "HEAP_ARRAY_MAX_BYTES", "HEAP_KEEP_BYTES"]

#: Arrays up to this size (bytes) come from glibc malloc's heap instead of a fresh mmap each time (the most
#: ``mallopt(M_MMAP_THRESHOLD)`` accepts on 64 bit).
HEAP_ARRAY_MAX_BYTES = 32 << 20
#: Freed heap memory (bytes) glibc keeps for reuse before returning any to the system (``M_TRIM_THRESHOLD``).
HEAP_KEEP_BYTES = 128 << 20
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc <malloc.h>


@functools.cache
def keep_freed_memory() -> bool:
    """Have glibc's malloc reuse the memory numpy frees instead of returning it to the system; once per process.

    A locate makes thousands of temporary arrays, the stereo searches' of
    0.1-6 MB. By default glibc serves those over its mmap threshold by a
    fresh ``mmap`` (until a free raises the threshold) and returns a freed
    heap top over its trim threshold to the system, so the pages of each new
    array fault in (zero-filled by the kernel) again: on the 2-core VM of
    21 Dec 2026 that was 15-25 % of a locate's CPU time (Table 1 seed 0,
    B 4 104-110 -> 90-97 ms, pair 3 41-43 -> 34 ms, the same computations).
    With arrays up to ``HEAP_ARRAY_MAX_BYTES`` from the heap and up to
    ``HEAP_KEEP_BYTES`` of it kept, the process holds on to its largest heap
    (a few tens of MB for a locate). A setting of the whole process: every
    later allocation of it is served this way.

    Returns
    -------
    bool
        Whether both settings took (False where the C library is not glibc:
        nothing is changed there).
    """
    try:
        libc = ctypes.CDLL("libc.so.6")
        return bool(libc.mallopt(_M_MMAP_THRESHOLD, HEAP_ARRAY_MAX_BYTES)
                    and libc.mallopt(_M_TRIM_THRESHOLD, HEAP_KEEP_BYTES))
    except (OSError, AttributeError):
        return False
