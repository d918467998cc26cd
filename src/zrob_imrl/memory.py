"""Keep the memory a take frees for the next take, instead of giving it back to the kernel.

A simulated take allocates and frees the same few megabytes every time (the STFT's spectra,
the rendered signal, the detector's arrays).  glibc's malloc serves blocks over its mmap
threshold (128 KiB at start, raised as such blocks are freed) with fresh ``mmap`` pages and
gives the free top of its heap back to the kernel once it exceeds its trim threshold (twice
the mmap threshold).  In a training loop, whose other work moves those thresholds and breaks
up the heap, that returned the detector's memory after most takes: 790 page faults a take,
each page zeroed by the kernel and missed by every cache, 1.4-1.9 ms of a take's 6.1-6.5 ms of
onset detection on this project's 2-core machine (against 165 faults and 3.3-4.1 ms for the
same takes detected in a loop alone; ``docs/performance.md``).

:func:`hold_freed_memory` fixes both thresholds for the process (``mallopt``), so that such
blocks come from the heap and freed ones stay in it for the next take.  It changes where
arrays live, not what is computed: every result is the same bit for bit.  The cost is that
the process keeps up to :data:`TRIM` of freed memory that it would have returned.  On a
C library other than glibc it does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import platform

MMAP = 32 << 20
"""Blocks up to this size come from the heap (glibc's largest allowed mmap threshold, 64-bit)."""
TRIM = 256 << 20
"""Free memory at the heap's top kept up to this much before any is returned to the kernel."""

_M_TRIM_THRESHOLD = -1  # glibc's <malloc.h>
_M_MMAP_THRESHOLD = -3
_done = False


def hold_freed_memory() -> bool:
    """Set glibc's mmap and trim thresholds for this process, once; True if they are set.

    Called where a process starts to loop over takes: every ``zrob`` command, ``Trainer.train``
    and ``rescore`` (a notebook that detects many takes itself may call it too).  Returns False
    (and changes nothing) where the C library is not glibc.
    """
    global _done
    if _done:
        return True
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    _done = bool(mallopt(_M_MMAP_THRESHOLD, MMAP)) and bool(mallopt(_M_TRIM_THRESHOLD, TRIM))
    return _done
