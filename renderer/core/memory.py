"""The rendering process's heap: freed frame-sized arrays kept for the next frame (glibc's mallopt).

glibc serves an allocation above its mmap threshold (128 KiB at first, raised as such blocks are
freed) with fresh pages from the kernel, and returns them when freed: each touch of such a page then
faults, and the kernel zeroes it. A frame allocates the same few large arrays every time (the readback
of the display and linear images, 9.6 MB at 800x800; the VPL and RSM arrays of a coherent set), so
they kept faulting: glibc's own raised threshold serves them from the heap, but it trims the heap's
top past twice that threshold free, so at 800x800 the pages went back and came again every frame. On
llvmpipe the readback of a Cornell frame at 800x800 with 1024 VPLs, the light moving, took 10.6-14.0 ms;
served from the heap below MMAP_THRESHOLD, the heap trimmed only past TRIM_THRESHOLD free at its top,
4.2-4.7 ms (three runs each, alternated with the tree before; the frames 852 against 886 ms in all, the
other passes within the machine's drift). At 512x512 the readback was 1.6-2.0 ms either way. The cost
is up to TRIM_THRESHOLD of resident memory kept after a peak.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging

log = logging.getLogger(__name__)

M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3  # glibc's malloc.h
MMAP_THRESHOLD = 32 * 2**20  # larger blocks (a 4096x4096 float image) still come from mmap
TRIM_THRESHOLD = 128 * 2**20
_done = False


def keep_freed_memory() -> bool:
    """Set the heap's thresholds once per process; False where the C library has no mallopt (musl)."""
    global _done
    if _done:
        return True
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        log.debug("no mallopt here: frame-sized arrays come from mmap")
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    _done = bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD))
    return _done
