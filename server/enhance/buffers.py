"""Keeping freed image buffers in the process's heap, so the next preview reuses them.

A 1280x720 preview allocates and frees about 14 MB of arrays (the luminance, its blur, the result, the JPEG).
glibc's malloc hands such blocks back to the kernel when they are freed, and every page of the next preview's
arrays is then faulted in afresh: about 3,500 page faults per preview, which doubles its CPU time. Raising
malloc's mmap and trim thresholds keeps those blocks in the heap (the process holds on to its peak, a few tens of
megabytes), and a preview costs only its arithmetic.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

# mallopt(3) parameters and values: 32 MiB is the largest mmap threshold glibc accepts on 64-bit.
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD_BYTES = 32 * 1024 * 1024
TRIM_THRESHOLD_BYTES = 256 * 1024 * 1024


def keep_freed_image_buffers() -> bool:
    """Tune glibc's malloc as above; True when it took effect, False off glibc (macOS, musl), where it is moot."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        mallopt = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)) and bool(
        mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES)
    )
