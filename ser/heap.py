"""Keep freed memory for reuse instead of returning it to the kernel.

Feature extraction makes a few megabytes of short-lived arrays per file. With
glibc's default policy the top of the heap is trimmed after each file, so
the next file page-faults the same memory back in. On the project's 2-core
VM that was a fifth of extraction's CPU time, all of it in the kernel
(``bench/bench_features.py --default-allocator`` shows the difference).

:func:`retain_freed_memory` raises two malloc thresholds, once per process:
allocations under 32 MiB come from the heap rather than from fresh ``mmap``
calls, and up to 64 MiB of free heap is kept rather than trimmed. The cost is
at most that much idle memory. The project's commands call it at start; a
program that embeds the library may call it too, or not. It is a no-op where
the C library is not glibc.
"""

from __future__ import annotations

import ctypes
import platform

MMAP_THRESHOLD = 32 * 1024 * 1024  # glibc's ceiling for this setting on 64-bit
TRIM_THRESHOLD = 64 * 1024 * 1024
_M_TRIM_THRESHOLD = -1  # mallopt parameter numbers, from glibc's malloc.h
_M_MMAP_THRESHOLD = -3

_applied: bool | None = None


def retain_freed_memory() -> bool:
    """Raise glibc's mmap and trim thresholds (once); True where it took effect."""
    global _applied
    if _applied is None:
        _applied = False
        if platform.system() == "Linux" and platform.libc_ver()[0] == "glibc":
            try:
                process = ctypes.CDLL(None)  # the interpreter's own symbols, glibc's among them
                _applied = all(process.mallopt(ctypes.c_int(parameter), ctypes.c_int(value))
                               for parameter, value in ((_M_MMAP_THRESHOLD, MMAP_THRESHOLD),
                                                        (_M_TRIM_THRESHOLD, TRIM_THRESHOLD)))
            except (OSError, AttributeError):
                pass
    return _applied
