"""Memory policy of the command-line process: keep freed heap memory for reuse.

The planner's batched numpy evaluations allocate and free megabytes of temporaries per call,
hundreds of times per plan (a GA generation is one call). glibc's ``free`` gives the top of
the heap back to the kernel whenever more than its trim threshold (128 KiB, adjusted upwards
by the first large frees) lies free there, so the next call takes page faults for the same
memory again: about 0.4 s of system time of a 300-generation GA on the paper scenario. Raising
the trim threshold (and fixing the mmap threshold, which glibc would otherwise also stop
adjusting) keeps that memory in the process; the peak resident size stays what it was.

Only the command line does this (it owns its process); the libraries never change the
allocator of the program that imports them.
"""

from __future__ import annotations

import ctypes
import sys

#: glibc ``mallopt`` parameters (malloc.h).
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
#: Free heap at the top kept instead of returned to the kernel, bytes.
TRIM_THRESHOLD_BYTES = 256 * 1024 * 1024
#: Allocations from this size on get their own mapping, bytes (glibc's dynamic maximum).
MMAP_THRESHOLD_BYTES = 32 * 1024 * 1024


def keep_freed_memory() -> bool:
    """Set the trim and mmap thresholds of glibc's allocator; True when they were set (False
    on another platform or C library, where nothing changes)."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):  # not glibc (musl has no mallopt)
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)) and bool(
        mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES)
    )
