"""Keep freed memory in the process, so that large messages do not page-fault on every copy.

glibc hands blocks above its mmap threshold (128 KiB at first) straight back to the kernel
when they are freed and trims the heap's top above its trim threshold, so every 1 MB payload
copied out of Zenoh and every decoded cloud lands on fresh pages: on this kind of machine a
fresh 1 MB costs about 0.3 ms of page faults, more than the copy. With a queue between the
Zenoh thread and the consumer the blocks are not reused at once, and a subscriber that falls
behind for a moment never catches up again. Robot middleware tunes the allocator for the same
reason (ROS 2's real-time guidance does). `Node.open` calls `tune_malloc()` unless the config
says `[runtime] tune_malloc = false`.
"""

from __future__ import annotations

import ctypes
import sys

M_TRIM_THRESHOLD = -1
M_TOP_PAD = -2
M_MMAP_THRESHOLD = -3

MMAP_THRESHOLD = 32 << 20  # glibc's maximum: blocks below come from the heap and are reused
TRIM_THRESHOLD = 512 << 20  # keep up to this much free memory at the heap's top
TOP_PAD = 64 << 20  # grow the heap in steps of this much

_done = False


def tune_malloc() -> bool:
    """Set the thresholds above; True if the C library took them (glibc on Linux)."""
    global _done
    if _done:
        return True
    if not sys.platform.startswith("linux"):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):  # not glibc (musl has no mallopt)
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    ok = all(
        mallopt(param, value) == 1
        for param, value in (
            (M_MMAP_THRESHOLD, MMAP_THRESHOLD),
            (M_TRIM_THRESHOLD, TRIM_THRESHOLD),
            (M_TOP_PAD, TOP_PAD),
        )
    )
    _done = ok
    return ok
